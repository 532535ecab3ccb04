"""Ocean current (beyond the paper): a world-frame water velocity V_c acting on each vehicle through its
relative velocity nu_r = nu - R(psi)^T V_c (docs/equations.md), and the registry of its kinds
(``[current] kind``, :data:`KINDS`).

``uniform`` (the default): the same V_c at every vehicle, whose speed and direction are each either constant or
a Gauss-Markov process (exact discretisation, seeded stream "current"). ``tidal`` is uniform too, a function of
time only. Both are a *time model* (:class:`Current`, :class:`~auv_mujoco.world.current_models.TimeCurrent`):
``velocity_world`` (3,) and ``advance()``, so the native steppers draw a block of it beforehand.

``vortex``, ``shear``, ``grid`` and a user's field (``kind = "file.py:Class"`` or ``"pkg.mod:Class"``) are
*spatial fields* (:mod:`auv_mujoco.world.current_models`): ``velocity_world(x_m, y_m, t_s)`` (M, 3) at each
vehicle's own position, evaluated by a Python stage of the loop.

Whatever the kind, V_c is held over each control step: the impulse M_A dV_c of a step change is neglected, which
is the zero-order-hold model of a slowly varying current.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from auv_mujoco.errors import ConfigError
from auv_mujoco.world import current_grid, current_models
from auv_mujoco.world.disturbances import stream


def _finite(name: str, v: float, *, nonnegative: bool = False, positive: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ConfigError(f"{name}: must be a finite number, got {v!r}")
    if nonnegative and v < 0:
        raise ConfigError(f"{name}: must be >= 0, got {v!r}")
    if positive and v <= 0:
        raise ConfigError(f"{name}: must be > 0, got {v!r}")
    return float(v)


def _pair(name: str, v: Any) -> tuple[float, float]:
    if not isinstance(v, (tuple, list)) or len(v) != 2:
        raise ConfigError(f"{name}: must be 2 numbers [x, y], got {v!r}")
    return (_finite(f"{name}[x]", v[0]), _finite(f"{name}[y]", v[1]))


@dataclass(frozen=True)
class CurrentKind:
    """One kind of current: its scenario name, a sentence for the reference, its keys and its factory.

    ``make(params, dt_s, seed)`` returns a time model (``spatial`` false: ``velocity_world`` (3,), ``advance()``)
    or a spatial field (``spatial`` true: ``velocity_world(x_m, y_m, t_s)`` (M, 3))."""

    name: str
    doc: str
    make: Callable[[Any, float, int], Any]
    keys: tuple[str, ...]
    spatial: bool


KINDS: dict[str, CurrentKind] = {}
"""The built-in kinds by name, in the order registered below; a user's field is named by an import path or a file
instead (:func:`auv_mujoco.world.current_models.user_field`)."""


def register(kind: CurrentKind) -> CurrentKind:
    """Add a kind (a name already taken is refused)."""
    if kind.name in KINDS:
        raise ValueError(f"current kind {kind.name!r} is already registered")
    KINDS[kind.name] = kind
    return kind


_UNIFORM_KEYS = ("speed_mps", "direction_rad", "speed_sigma_mps", "direction_sigma_rad", "gamma_speed",
                 "gamma_direction")
register(CurrentKind(
    "uniform", "the same V_c everywhere, speed and direction constant or Gauss-Markov (the default)",
    lambda p, dt_s, seed: Current(p, dt_s=dt_s, seed=seed), _UNIFORM_KEYS, False))
register(CurrentKind(
    "vortex", "a Lamb-Oseen vortex (`centre_m`, `circulation_m2ps`, `core_radius_m`) drifting with `drift_mps`",
    lambda p, dt_s, seed: current_models.Vortex(p), ("centre_m", "circulation_m2ps", "core_radius_m",
                                                     "drift_mps"), True))
register(CurrentKind(
    "shear", "a shear layer `speed_mps` tanh(s / `width_m`) towards `direction_rad`, s the distance from "
    "`centre_m` along `orientation_rad`",
    lambda p, dt_s, seed: current_models.Shear(p), ("centre_m", "speed_mps", "direction_rad", "width_m",
                                                    "orientation_rad"), True))
register(CurrentKind(
    "tidal", "a rotating tidal current, uniform in space: the residual `speed_mps` towards `direction_rad` plus "
    "the ellipse `amplitude_mps` along `axis_rad`, minor/major `ellipse`, `period_s`, `phase_rad`",
    lambda p, dt_s, seed: current_models.TimeCurrent(current_models.tidal_of(p), dt_s),
    ("speed_mps", "direction_rad", "amplitude_mps", "period_s", "phase_rad", "ellipse", "axis_rad"), False))


register(CurrentKind(
    "grid", "an ocean model's currents from a NetCDF file (`file`, `u_variable`, `v_variable`, `depth_m`, "
    "`origin_deg`, `start_time`, `out_of_grid`), linear in space and time (docs/currents.md)",
    lambda p, dt_s, seed: current_grid.GridField(p),
    ("file", "u_variable", "v_variable", "depth_m", "origin_deg", "start_time", "out_of_grid"), True))


def is_user_kind(kind: str) -> bool:
    """A user's field: ``"file.py:Class"`` or ``"pkg.mod:Class"``."""
    return ":" in kind


def kind_keys(kind: str) -> tuple[str, ...]:
    """The [current] keys (besides ``kind``) a kind reads; a user's field reads none."""
    return () if is_user_kind(kind) else KINDS[kind].keys


def _kinds_doc() -> str:
    return ("Which field: " + "; ".join(f"{k.name}: {k.doc}" for k in KINDS.values())
            + "; or a field of your own, `\"file.py:Class\"` (next to the scenario) or `\"pkg.mod:Class\"` "
            "(docs/currents.md).")


@dataclass(frozen=True)
class CurrentParams:
    """World-frame current. direction_rad is the direction the water flows *towards*, measured from north
    towards east (like psi). sigma = 0 makes a quantity constant. Each kind reads its own keys (:data:`KINDS`).

    Attributes:
        kind: which field (a name in :data:`KINDS`, or a user's import path or file).
        speed_mps: mean speed [m/s].
        direction_rad: mean direction [rad].
        speed_sigma_mps, direction_sigma_rad: stationary standard deviations.
        gamma_speed, gamma_direction: inverse correlation times [1/s].
    """

    kind: str = field(default="uniform", metadata={"doc": _kinds_doc()})
    speed_mps: float = field(
        default=0.0,
        metadata={
            "doc": "Mean speed of the uniform world-frame current, >= 0 (0: no current).",
            "unit": "m/s",
        },
    )
    direction_rad: float = field(
        default=0.0,
        metadata={"doc": "Mean direction the water flows towards, from north towards east.", "unit": "rad"},
    )
    speed_sigma_mps: float = field(
        default=0.0,
        metadata={
            "doc": "Stationary standard deviation of the speed (Gauss-Markov); 0: constant.",
            "unit": "m/s",
        },
    )
    direction_sigma_rad: float = field(
        default=0.0,
        metadata={"doc": "Stationary standard deviation of the direction; 0: constant.", "unit": "rad"},
    )
    gamma_speed: float = field(
        default=0.05, metadata={"doc": "Inverse correlation time of the speed, > 0.", "unit": "1/s"}
    )
    gamma_direction: float = field(
        default=0.05, metadata={"doc": "Inverse correlation time of the direction, > 0.", "unit": "1/s"}
    )
    centre_m: tuple[float, float] = field(
        default=(0.0, 0.0),
        metadata={"doc": "vortex: the centre at t = 0; shear: a point of the layer's mid-line [x north, y east].",
                  "unit": "m"},
    )
    circulation_m2ps: float = field(
        default=0.0,
        metadata={"doc": "vortex: circulation Gamma (> 0 turns from north towards east, like psi).",
                  "unit": "m^2/s"},
    )
    core_radius_m: float = field(
        default=10.0, metadata={"doc": "vortex: core radius r_c, > 0 (the swirl peaks at 1.12 r_c).", "unit": "m"}
    )
    drift_mps: tuple[float, float] = field(
        default=(0.0, 0.0),
        metadata={"doc": "vortex: the velocity the centre and the water around it drift with [vx, vy].",
                  "unit": "m/s"},
    )
    width_m: float = field(
        default=10.0, metadata={"doc": "shear: half-width w of the tanh profile, > 0.", "unit": "m"}
    )
    orientation_rad: float = field(
        default=math.pi / 2,
        metadata={"doc": "shear: the direction across the layer the profile varies along, from north towards east.",
                  "unit": "rad"},
    )
    amplitude_mps: float = field(
        default=0.0, metadata={"doc": "tidal: semi-major axis of the tidal ellipse, >= 0.", "unit": "m/s"}
    )
    period_s: float = field(
        default=44714.0, metadata={"doc": "tidal: period, > 0 (default: the M2 tide, 12.42 h).", "unit": "s"}
    )
    phase_rad: float = field(default=0.0, metadata={"doc": "tidal: phase at t = 0.", "unit": "rad"})
    ellipse: float = field(
        default=0.0,
        metadata={"doc": "tidal: semi-minor / semi-major, in [-1, 1] (> 0 turns from north towards east; 0: a "
                         "rectilinear tide)."},
    )
    axis_rad: float = field(
        default=0.0, metadata={"doc": "tidal: direction of the major axis (flood), from north towards east.",
                               "unit": "rad"}
    )

    file: str = field(
        default="",
        metadata={"doc": "grid: the NetCDF file (CF conventions), relative to the scenario's folder."},
    )
    u_variable: str = field(
        default="uo", metadata={"doc": "grid: the eastward velocity's variable (units m s-1)."}
    )
    v_variable: str = field(
        default="vo", metadata={"doc": "grid: the northward velocity's variable (units m s-1)."}
    )
    depth_m: float = field(
        default=0.0, metadata={"doc": "grid: the depth layer to read, by its value (the plant is planar).",
                               "unit": "m"}
    )
    origin_deg: tuple[float, float] = field(
        default=(0.0, 0.0),
        metadata={"doc": "grid: [latitude, longitude] of the world origin, for a file on longitude/latitude.",
                  "unit": "deg"},
    )
    start_time: str = field(
        default="", metadata={"doc": "grid: the file's time at t = 0, ISO 8601 (empty: its first time)."}
    )
    out_of_grid: str = field(
        default="error",
        metadata={"doc": "grid: a vehicle outside the grid (or a time outside the file): " + ", ".join(
            f"`{k}`" for k in current_grid.OUT_OF_GRID) + " (stop the run; the nearest edge; still water)."},
    )

    def __post_init__(self) -> None:
        if not isinstance(self.kind, str) or not (self.kind in KINDS or is_user_kind(self.kind)):
            raise ConfigError(f"current.kind: unknown kind {self.kind!r} (known: {', '.join(KINDS)}, or "
                              "'file.py:Class' or 'pkg.mod:Class')")
        object.__setattr__(self, "centre_m", _pair("current.centre_m", self.centre_m))
        object.__setattr__(self, "drift_mps", _pair("current.drift_mps", self.drift_mps))
        _finite("current.circulation_m2ps", self.circulation_m2ps)
        _finite("current.core_radius_m", self.core_radius_m, positive=True)
        _finite("current.width_m", self.width_m, positive=True)
        _finite("current.orientation_rad", self.orientation_rad)
        _finite("current.amplitude_mps", self.amplitude_mps, nonnegative=True)
        _finite("current.period_s", self.period_s, positive=True)
        _finite("current.phase_rad", self.phase_rad)
        _finite("current.axis_rad", self.axis_rad)
        for name in ("file", "u_variable", "v_variable", "start_time", "out_of_grid"):
            if not isinstance(getattr(self, name), str):
                raise ConfigError(f"current.{name}: must be a string, got {getattr(self, name)!r}")
        if self.out_of_grid not in current_grid.OUT_OF_GRID:
            raise ConfigError(f"current.out_of_grid: must be one of {', '.join(current_grid.OUT_OF_GRID)}, got "
                              f"{self.out_of_grid!r}")
        _finite("current.depth_m", self.depth_m)
        lat, lon = _pair("current.origin_deg", self.origin_deg)
        if abs(lat) >= 89.0 or abs(lon) > 360.0:
            raise ConfigError(f"current.origin_deg: latitude must be within (-89, 89) and longitude within "
                              f"[-360, 360] degrees, got {self.origin_deg!r}")
        object.__setattr__(self, "origin_deg", (lat, lon))
        if abs(_finite("current.ellipse", self.ellipse)) > 1:
            raise ConfigError(f"current.ellipse: must be in [-1, 1], got {self.ellipse!r}")
        _finite("current.speed_mps", self.speed_mps, nonnegative=True)
        _finite("current.direction_rad", self.direction_rad)
        _finite("current.speed_sigma_mps", self.speed_sigma_mps, nonnegative=True)
        _finite("current.direction_sigma_rad", self.direction_sigma_rad, nonnegative=True)
        _finite("current.gamma_speed", self.gamma_speed, positive=True)
        _finite("current.gamma_direction", self.gamma_direction, positive=True)

    @property
    def active(self) -> bool:
        """Whether there is a current at all (a uniform one of speed 0 and sigma 0 is still water)."""
        if self.kind != "uniform":
            return True
        return self.speed_mps > 0 or self.speed_sigma_mps > 0

    @property
    def spatial(self) -> bool:
        """Whether V_c differs between vehicles (evaluated at each one's position by a Python stage)."""
        return is_user_kind(self.kind) or KINDS[self.kind].spatial


def make_current(params: CurrentParams, *, dt_s: float, seed: int, base_dir: Path | None = None) -> Any:
    """The current model of a scenario, or None for still water: a time model (``uniform``, ``tidal``) or a
    spatial field (see the module docstring)."""
    if not params.active:
        return None
    if is_user_kind(params.kind):
        return current_models.user_field(params.kind, base_dir=base_dir)
    return KINDS[params.kind].make(params, dt_s, seed)


class Current:
    """Samples V_c (world [vx, vy, 0]) on a grid of step dt_s. Speed is clipped at 0."""

    def __init__(self, params: CurrentParams, *, dt_s: float, seed: int) -> None:
        self.params = params
        self._rng = stream(seed, "current")
        p = params
        self._a = np.exp(-np.array([p.gamma_speed, p.gamma_direction]) * dt_s)
        self._mu = np.array([p.speed_mps, p.direction_rad])
        self._sigma = np.array([p.speed_sigma_mps, p.direction_sigma_rad])
        self._x = self._mu + self._sigma * self._rng.standard_normal(2)

    @property
    def velocity_world(self) -> np.ndarray:
        """V_c = [vx, vy, 0] in m/s (3,)."""
        speed = max(self._x[0], 0.0)
        return np.array([speed * math.cos(self._x[1]), speed * math.sin(self._x[1]), 0.0])

    @property
    def speed_direction(self) -> tuple[float, float]:
        return max(float(self._x[0]), 0.0), float(self._x[1])

    def advance(self) -> np.ndarray:
        n = self._rng.standard_normal(2)
        self._x = self._mu + self._a * (self._x - self._mu) + self._sigma * np.sqrt(1 - self._a**2) * n
        return self.velocity_world
