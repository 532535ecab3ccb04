"""The agent's action: its spec and the check every action passes before anything is stepped.

Table of the action: :mod:`auv_mujoco.envs.containment`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from dm_env import specs

from auv_mujoco.errors import AuvMujocoError
from controllers.planar import DOF

__all__ = ["ActionError", "action_spec", "check_action"]

_AXES = ("surge tau_u", "sway tau_v", "yaw tau_r")
_UNITS = ("N", "N", "N m")


class ActionError(AuvMujocoError, ValueError):
    """An action the environment refuses: wrong shape, not finite, or beyond the limits (``"error"``)."""


def action_spec(n_agent: int, limit: np.ndarray) -> specs.BoundedArray:
    """(C, 3) body-frame thrust [tau_u N, tau_v N, tau_r N m] bounded by +-``limit`` (3,) per axis."""
    lim = np.broadcast_to(limit, (n_agent, DOF))
    return specs.BoundedArray((n_agent, DOF), np.float64, -lim, lim, name="tau")


def check_action(action: Any, names: tuple[str, ...], limit: np.ndarray, out_of_bounds: str) -> np.ndarray:
    """The action as a (C, 3) float64 array, clipped if ``out_of_bounds == "clip"``.

    Args:
        action: what the agent gave.
        names: the C agent followers, in the order of the rows.
        limit: (3,) the bound per axis [N, N, N m].
        out_of_bounds: "clip" or "error" (``agent.out_of_bounds``).

    Raises:
        ActionError: wrong shape, a non-finite entry, or beyond the limits with ``out_of_bounds =
            "error"``; the message names the follower, the axis and the limit.
    """
    shape = (len(names), DOF)
    try:
        kind = np.asarray(action).dtype.kind
        if kind not in "biuf":  # complex would lose its imaginary part, objects may hold anything
            raise TypeError(f"its entries are {np.asarray(action).dtype}, not real numbers")
        a = np.array(action, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise ActionError(
            f"action: expected a numeric array of shape {shape}, got {type(action).__name__} ({e})"
        ) from None
    if a.shape != shape:
        raise ActionError(
            f"action: expected shape {shape} (one row [tau_u N, tau_v N, tau_r N m] per agent follower "
            f"{', '.join(names)}), got {a.shape}"
        )
    bad = ~np.isfinite(a)
    if bad.any():
        c, j = np.argwhere(bad)[0]
        raise ActionError(f"action for {names[c]}: {_AXES[j]} is {float(a[c, j])!r}, not a finite number")
    over = np.abs(a) > limit
    if over.any():
        if out_of_bounds == "clip":
            return np.clip(a, -limit, limit)
        c, j = np.argwhere(over)[0]
        raise ActionError(
            f"action for {names[c]}: {_AXES[j]} = {a[c, j]:.6g} {_UNITS[j]} is beyond the limit "
            f'+-{limit[j]:.6g} {_UNITS[j]} (agent.action_limit; agent.out_of_bounds = "clip" clips)'
        )
    return a
