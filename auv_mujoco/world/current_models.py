"""The current models a scenario's ``[current] kind`` builds besides the uniform one (the registry is
:data:`auv_mujoco.world.currents.KINDS`).

* A *time model* (:class:`TimeCurrent`): V_c the same at every vehicle, a function of time sampled at t_k = k dt:
  ``velocity_world`` (3,) of the present step and ``advance()`` to the next (the interface of
  :class:`auv_mujoco.world.currents.Current`).
* A *spatial field* (:class:`Vortex`, :class:`Shear`, the grid, a user's field): ``velocity_world(x_m, y_m,
  t_s)``, the (M, 3) world-frame water velocity at each vehicle's position at t_s.

The formulas are :mod:`auv_mujoco.world.current_fields`'.
"""

from __future__ import annotations

import functools
import inspect
from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from auv_mujoco.errors import ConfigError
from auv_mujoco.world.current_fields import (
    shear_field,
    shear_params,
    tidal_world,
    vortex_params,
    vortex_world,
)

FIELD_IN_C = {"vortex": 1, "shear": 2, "grid": 3}
"""The fields the C core evaluates too (``auv_loop.field_kind``: AUV_FIELD_VORTEX, AUV_FIELD_SHEAR,
AUV_FIELD_GRID)."""


class CurrentField(Protocol):
    """A spatial field: the world-frame water velocity (M, 3) at the positions x_m, y_m (M,) at time t_s."""

    def velocity_world(self, x_m: np.ndarray, y_m: np.ndarray, t_s: float) -> np.ndarray: ...


class TimeCurrent:
    """V_c(t) the same everywhere, sampled at t_k = k dt_s (k = 0 at the start)."""

    def __init__(self, fn: Callable[[float], np.ndarray], dt_s: float) -> None:
        self._fn, self._dt_s, self._k = fn, dt_s, 0
        self.velocity_world = fn(0.0)
        """(3,) V_c of the present step."""

    def advance(self) -> np.ndarray:
        self._k += 1
        self.velocity_world = self._fn(self._k * self._dt_s)
        return self.velocity_world


def tidal_of(p: Any) -> Callable[[float], np.ndarray]:
    """The tidal current of ``[current]`` p as a function of time."""
    return functools.partial(tidal_world, speed_mps=p.speed_mps, direction_rad=p.direction_rad,
                             amplitude_mps=p.amplitude_mps, period_s=p.period_s, phase_rad=p.phase_rad,
                             ellipse=p.ellipse, axis_rad=p.axis_rad)


class Vortex:
    """The Lamb-Oseen vortex of ``[current]`` p (:func:`~auv_mujoco.world.current_fields.vortex_world`); the C core
    evaluates it too (``c_kind``, ``c_params``)."""

    c_kind = FIELD_IN_C["vortex"]

    def __init__(self, p: Any) -> None:
        self.c_params = vortex_params(centre_m=p.centre_m, circulation_m2ps=p.circulation_m2ps,
                                      core_radius_m=p.core_radius_m, drift_mps=p.drift_mps)

    def velocity_world(self, x_m: np.ndarray, y_m: np.ndarray, t_s: float) -> np.ndarray:
        return vortex_world(x_m, y_m, t_s, self.c_params)


class Shear:
    """The shear layer of ``[current]`` p (:func:`~auv_mujoco.world.current_fields.shear_field`); the C core
    evaluates it too."""

    c_kind = FIELD_IN_C["shear"]

    def __init__(self, p: Any) -> None:
        self.c_params = shear_params(centre_m=p.centre_m, speed_mps=p.speed_mps, direction_rad=p.direction_rad,
                                     width_m=p.width_m, orientation_rad=p.orientation_rad)

    def velocity_world(self, x_m: np.ndarray, y_m: np.ndarray, t_s: float) -> np.ndarray:
        return shear_field(x_m, y_m, self.c_params)


class UserField:
    """A user's field object, its answers checked: ``velocity_world(x_m, y_m, t_s)`` must give M rows of
    [vx, vy] or [vx, vy, 0], finite."""

    def __init__(self, obj: Any, kind: str) -> None:
        self._obj, self._kind = obj, kind

    def velocity_world(self, x_m: np.ndarray, y_m: np.ndarray, t_s: float) -> np.ndarray:
        m = np.shape(x_m)[0]
        try:
            v = np.asarray(self._obj.velocity_world(x_m.copy(), y_m.copy(), float(t_s)), dtype=float)
        except Exception as e:  # the user's code: any error is reported in one line
            raise ConfigError(f"current.kind: {self._kind!r} raised {type(e).__name__}: {e}") from e
        if v.shape not in ((m, 2), (m, 3)) or not np.isfinite(v).all():
            raise ConfigError(f"current.kind: {self._kind!r}: velocity_world must return {m} finite rows of "
                              f"[vx, vy], got shape {v.shape}")
        out = np.zeros((m, 3))
        out[:, :2] = v[:, :2]
        return out


def user_field(kind: str, *, base_dir: Path | None = None) -> UserField:
    """The field a user names as ``"file.py:Class"`` (relative to the scenario's folder; the file must be yours,
    as a law's: :func:`controllers.registry.resolve`'s checks) or ``"pkg.mod:Class"``; the class is built with
    no arguments and must have ``velocity_world(x_m, y_m, t_s)``."""
    from controllers.interface import LawError
    from controllers.registry import load_member

    try:
        cls = load_member(kind, base_dir=base_dir, key="current.kind")
    except LawError as e:
        raise ConfigError(str(e)) from None
    if not inspect.isclass(cls) or not callable(getattr(cls, "velocity_world", None)):
        raise ConfigError(f"current.kind: {kind!r} is not a class with velocity_world(x_m, y_m, t_s)")
    try:
        obj = cls()
    except Exception as e:
        raise ConfigError(f"current.kind: {kind!r}() raised {type(e).__name__}: {e}") from e
    return UserField(obj, kind)
