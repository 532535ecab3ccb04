"""Thrusters of a follower: geometry, limits, first-order dynamics, and the bank that turns the law's body-frame
command into the force actually applied (docs/thrusters.md).

Per control step k (period dt) and vehicle, with the law's command tau_cmd,k (3,):

1. allocation (auv_mujoco.plant.allocation): thrust commands T_cmd,k within [-T_rev, T_fwd] by the
   redistributed weighted pseudo-inverse; a thruster whose share had to be clipped is *saturated* at step k;
2. dynamics, integrated exactly over the step for a command held over it (zero-order hold):
   linear map:    T_k = T_{k-1} + (1 - exp(-dt / T_c)) (T_cmd,k - T_{k-1});
   quadratic map: the lag acts on the normalised propeller command n in [-1, 1], with thrust
                  T = T_fwd n |n| (n >= 0) or T_rev n |n| (n < 0), so
                  n_k = n_{k-1} + (1 - exp(-dt / T_c)) (n_cmd,k - n_{k-1}),  n_cmd = map^-1(T_cmd);
   then the rate limit |T_k - T_{k-1}| <= R dt (when given; the propeller state follows a limited thrust) and
   the bounds [-T_rev, T_fwd];
3. the achieved body-frame force tau_k = B T_k, held over [t_k, t_k+1) like any ZOH input, so the plant's exact
   force injection (auv_mujoco.plant.fleet) is unchanged: it receives tau_k instead of tau_cmd,k.

T_k is the thrust reached at the end of step k, applied over the whole step: the thrusters respond within the
step they are commanded (no extra step of delay), and with T_c -> 0 they become pure saturation.

The bank's arrays belong to it and are written in place only: the C transcription (auv_native.c,
``auv_thrusters_step``) reads and advances the same arrays, so numpy and C steps can be mixed.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from auv_mujoco.errors import ConfigError
from auv_mujoco.frames import DOF
from auv_mujoco.plant import allocation

PROPELLER_MAPS = ("linear", "quadratic")


def _number(name: str, value: object, *, positive: bool = False) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(f"{name}: must be a finite number, got {value!r}")
    if positive and value <= 0:
        raise ConfigError(f"{name}: must be > 0, got {value!r}")
    if value < 0:
        raise ConfigError(f"{name}: must be >= 0, got {value!r}")


@dataclass(frozen=True)
class ThrusterParams:
    """One thruster in the body plane (SI units; docs/thrusters.md for the shipped numbers and their source)."""

    max_forward_N: float = field(
        metadata={"doc": "Largest thrust along the thruster's axis, >= 0.", "unit": "N"}
    )
    max_reverse_N: float = field(
        metadata={"doc": "Largest thrust against the axis (a magnitude), >= 0; max_forward_N or max_reverse_N "
                         "must be > 0.", "unit": "N"}
    )
    time_constant_s: float = field(
        metadata={"doc": "First-order time constant of the thrust (or, with the quadratic map, of the "
                         "propeller command), > 0.", "unit": "s"}
    )
    name: str = field(default="", metadata={"doc": "Label in metrics and plots; absent: T1, T2, ... in order."})
    position_m: tuple[float, float] = field(
        default=(0.0, 0.0),
        metadata={"doc": "Where it pushes, in the body frame [x forward, y starboard].", "unit": "m, m"},
    )
    angle_rad: float = field(
        default=0.0,
        metadata={"doc": "Direction of positive thrust in the body plane, from the surge axis towards sway "
                         "(0: forward, pi/2: starboard).", "unit": "rad"},
    )
    rate_limit_Nps: float | None = field(
        default=None,
        metadata={"doc": "Largest change of thrust per second, > 0; absent: no rate limit.", "unit": "N/s"},
    )
    propeller: str = field(
        default="linear",
        metadata={"doc": "Map from the propeller command to thrust: linear (the lag acts on the thrust) or "
                         "quadratic (T = T_max n|n|, the lag acts on the normalised command n)."},
    )

    def label(self, index: int) -> str:
        """The thruster's name in metrics and plots: its own, or T<index + 1> (index: its place on the vehicle)."""
        return self.name or f"T{index + 1}"

    def __post_init__(self) -> None:
        _number("max_forward_N", self.max_forward_N)
        _number("max_reverse_N", self.max_reverse_N)
        if self.max_forward_N == 0 and self.max_reverse_N == 0:
            raise ConfigError("max_forward_N: max_forward_N or max_reverse_N must be > 0 (a thruster that "
                              "cannot push)")
        _number("time_constant_s", self.time_constant_s, positive=True)
        pos = self.position_m
        if not isinstance(pos, (tuple, list)) or len(pos) != 2:
            raise ConfigError(f"position_m: must be 2 numbers [x, y], got {pos!r}")
        for k, v in zip("xy", pos, strict=True):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ConfigError(f"position_m[{k}]: must be a finite number, got {v!r}")
        object.__setattr__(self, "position_m", (float(pos[0]), float(pos[1])))
        a = self.angle_rad
        if isinstance(a, bool) or not isinstance(a, (int, float)) or not math.isfinite(a):
            raise ConfigError(f"angle_rad: must be a finite number, got {a!r}")
        if self.rate_limit_Nps is not None:
            _number("rate_limit_Nps", self.rate_limit_Nps, positive=True)
        if self.propeller not in PROPELLER_MAPS:
            raise ConfigError(f"propeller: must be one of {', '.join(PROPELLER_MAPS)}, got {self.propeller!r}")
        if not isinstance(self.name, str):
            raise ConfigError(f"name: must be a string, got {self.name!r}")


def check_thrusters(thrusters: Sequence[ThrusterParams]) -> None:
    """Refuse a set of thrusters that cannot produce every body-frame force direction (message keyed
    ``thrusters: ...``); an empty set is the ideal actuator (tau = tau_cmd) and is accepted."""
    if thrusters:
        _check_set(tuple(thrusters))


@functools.lru_cache(maxsize=256)
def _check_set(thrusters: tuple[ThrusterParams, ...]) -> None:
    """check_thrusters for one (hashable) set; cached, as a fleet repeats the same set many times."""
    if len(thrusters) > allocation.MAX_THRUSTERS:
        raise ConfigError(f"thrusters: at most {allocation.MAX_THRUSTERS} thrusters per vehicle, got "
                          f"{len(thrusters)}")
    names = [t.name for t in thrusters if t.name]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ConfigError(f"thrusters: repeated thruster name {', '.join(map(repr, dup))}")
    B = allocation_matrix_of(thrusters)
    lo = np.array([-t.max_reverse_N for t in thrusters])
    hi = np.array([t.max_forward_N for t in thrusters])
    ok, why = allocation.spans_every_direction(B, lo, hi)
    if not ok:
        raise ConfigError(f"thrusters: the {len(thrusters)} thrusters cannot produce every body-frame force "
                          f"direction: {why}")


def allocation_matrix_of(thrusters: Sequence[ThrusterParams]) -> np.ndarray:
    """B (3, n) of a vehicle's thrusters."""
    return allocation.allocation_matrix(np.array([t.position_m for t in thrusters], dtype=float).reshape(-1, 2),
                                        np.array([t.angle_rad for t in thrusters], dtype=float))


class ThrusterBank:
    """The thrusters of M followers, stacked and padded to n_max per vehicle (vehicles without thrusters: the
    ideal actuator, tau = tau_cmd).

    Args:
        thrusters: per follower, its thrusters (possibly none).
        dt_s: the control period over which a command is held.

    Attributes (written in place only; the C loop reads and advances the same arrays):
        count (M,) int32, B (M, 3, n), P (M, 2^n, n, 3), lo, hi, lag, max_step (M, n), quadratic (M, n) int32,
        state (M, n) (thrust, N; or the propeller command with the quadratic map), thrust (M, n) N,
        saturated (M, n) 0/1, tau (M, 3) the achieved body-frame force of the last step, t_cmd (M, n) the
        allocated thrust commands of the last step.
    """

    def __init__(self, thrusters: Sequence[Sequence[ThrusterParams]], dt_s: float) -> None:
        self.m = len(thrusters)
        self.dt_s = float(dt_s)
        self.per_vehicle = [tuple(t) for t in thrusters]
        self.n_max = max((len(t) for t in self.per_vehicle), default=0)
        m, n = self.m, self.n_max
        self.count = np.array([len(t) for t in self.per_vehicle], dtype=np.int32)
        self.B = np.zeros((m, DOF, n))
        self.lo, self.hi = np.zeros((m, n)), np.zeros((m, n))
        self.lag, self.max_step = np.zeros((m, n)), np.full((m, n), np.inf)
        self.quadratic = np.zeros((m, n), dtype=np.int32)
        tables: dict[tuple[ThrusterParams, ...], np.ndarray] = {}
        per = []
        for i, ts in enumerate(self.per_vehicle):
            k = len(ts)
            if not k:
                per.append(np.zeros((1, 0, DOF)))
                continue
            B = allocation_matrix_of(ts)
            self.B[i, :, :k] = B
            self.hi[i, :k] = [t.max_forward_N for t in ts]
            self.lo[i, :k] = [-t.max_reverse_N for t in ts]
            self.lag[i, :k] = [-math.expm1(-self.dt_s / t.time_constant_s) for t in ts]  # 1 - exp(-dt/T_c)
            self.max_step[i, :k] = [np.inf if t.rate_limit_Nps is None else t.rate_limit_Nps * self.dt_s
                                    for t in ts]
            self.quadratic[i, :k] = [t.propeller == "quadratic" for t in ts]
            if ts not in tables:
                w = np.maximum(self.hi[i, :k], -self.lo[i, :k]) ** 2
                tables[ts] = allocation.subset_pseudo_inverses(B, w)
            per.append(tables[ts])
        self.P = allocation.stack_tables(per, n)
        self.state, self.thrust, self.saturated = np.zeros((m, n)), np.zeros((m, n)), np.zeros((m, n))
        self.tau = np.zeros((m, DOF))
        self.t_cmd = np.zeros((m, n))

    @property
    def active(self) -> bool:
        """Whether any vehicle has thrusters."""
        return self.n_max > 0

    def reset(self) -> None:
        """Thrust and propeller state back to 0 (t = 0)."""
        self.state[...] = 0.0
        self.thrust[...] = 0.0
        self.saturated[...] = 0.0
        self.tau[...] = 0.0

    def step(self, tau_cmd: np.ndarray) -> np.ndarray:
        """One control step (numpy reference of auv_thrusters_step): allocate tau_cmd (M, 3), advance the
        thrusters over dt, and return the achieved body-frame force (the bank's `tau` array, (M, 3))."""
        tau_cmd = np.asarray(tau_cmd, dtype=float)
        allocation.allocate(tau_cmd, self.count, self.B, self.P, self.lo, self.hi, self.t_cmd, self.saturated)
        for j in range(self.n_max):
            self._advance(j, self.t_cmd[:, j])
        self.tau[...] = allocation.body_force(self.B, self.thrust)
        ideal = self.count == 0
        if ideal.any():
            self.tau[ideal] = tau_cmd[ideal]
        return self.tau

    def _advance(self, j: int, t_cmd: np.ndarray) -> None:
        """Exact ZOH step of thruster j on every vehicle (then rate limit and bounds)."""
        lo, hi, lag, dmax = self.lo[:, j], self.hi[:, j], self.lag[:, j], self.max_step[:, j]
        quad = self.quadratic[:, j] == 1
        s_old, t_old = self.state[:, j], self.thrust[:, j]
        s_cmd = np.where(quad, _inverse_map(t_cmd, lo, hi), t_cmd)
        s_new = s_old + lag * (s_cmd - s_old)
        t_new = np.where(quad, _forward_map(s_new, lo, hi), s_new)
        t_lim = np.where(t_new > t_old + dmax, t_old + dmax, np.where(t_new < t_old - dmax, t_old - dmax, t_new))
        t_lim = np.where(t_lim > hi, hi, np.where(t_lim < lo, lo, t_lim))
        limited = t_lim != t_new
        s_new = np.where(limited, np.where(quad, _inverse_map(t_lim, lo, hi), t_lim), s_new)
        self.state[:, j] = s_new
        self.thrust[:, j] = t_lim


def _forward_map(s: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Quadratic propeller map: T = hi s^2 for s >= 0, lo s^2 for s < 0 (lo = -T_rev)."""
    return np.where(s >= 0.0, hi * (s * s), lo * (s * s))


def _inverse_map(t: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """n = sqrt(T / hi) for T > 0, -sqrt(T / lo) for T < 0, 0 for T = 0 (T within [lo, hi])."""
    with np.errstate(divide="ignore", invalid="ignore"):
        pos = np.sqrt(np.where(t > 0.0, t / np.where(hi > 0.0, hi, 1.0), 0.0))
        neg = -np.sqrt(np.where(t < 0.0, t / np.where(lo < 0.0, lo, -1.0), 0.0))
    return np.where(t > 0.0, pos, np.where(t < 0.0, neg, 0.0))
