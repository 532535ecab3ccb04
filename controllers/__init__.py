"""Distributed containment control laws (pure numpy; never imports mujoco).

Public entry points: :class:`PNDSC` (eqs. 58-65), :class:`NDSC` (baseline), :func:`make_controller`,
the parameter objects :class:`Gains` / :class:`NeuralConfig`, and :class:`Messages`.
"""

from __future__ import annotations

from typing import Any

from controllers.dsc import NeuralDSC, coordinate_error, virtual_control, wrap_angle
from controllers.gains import GainError, Gains, InitialState, NeuralConfig
from controllers.messages import MessageError, Messages
from controllers.ndsc import NDSC
from controllers.neural import FeatureMap, build_xi
from controllers.pndsc import PNDSC

__all__ = [
    "CONTROLLER_KINDS",
    "FeatureMap",
    "GainError",
    "Gains",
    "InitialState",
    "MessageError",
    "Messages",
    "NDSC",
    "NeuralConfig",
    "NeuralDSC",
    "PNDSC",
    "build_xi",
    "coordinate_error",
    "make_controller",
    "virtual_control",
    "wrap_angle",
]

CONTROLLER_KINDS: dict[str, type[NeuralDSC]] = {"pndsc": PNDSC, "ndsc": NDSC}
"""Registered containment laws by name."""


def make_controller(kind: str, **kwargs: Any) -> NeuralDSC:
    """Build a containment controller by name.

    Args:
        kind: ``"pndsc"`` or ``"ndsc"`` (case-insensitive).
        **kwargs: keyword arguments of the constructor (gains, neural, M_bar, dt_s, n_followers).

    Returns:
        A :class:`PNDSC` or :class:`NDSC`.

    Raises:
        GainError: unknown kind (the message names it and the known kinds).
    """
    cls = CONTROLLER_KINDS.get(kind.lower()) if isinstance(kind, str) else None
    if cls is None:
        raise GainError(
            f"controller.kind: unknown controller {kind!r}; expected one of {sorted(CONTROLLER_KINDS)}"
        )
    return cls(**kwargs)
