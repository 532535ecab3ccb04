"""Leaders' analytic paths phi(t) = [x north m, y east m, psi rad] (Assumption 2).

Every trajectory returns phi, phi_dot and phi_ddot in closed form (no finite differences), all
bounded for all t, as Assumption 2 requires. Positions come from an analytic planar path p(t);
unless a fixed ``heading`` is given, the yaw is the path heading

    psi = atan2(y_dot, x_dot)                      wrapped to (-pi, pi]
    psi_dot = (x_dot y_ddot - y_dot x_ddot) / s^2,   s^2 = x_dot^2 + y_dot^2
    psi_ddot = (x_dot y_dddot - y_dot x_dddot) / s^2 - 2 psi_dot (x_dot x_ddot + y_dot y_ddot) / s^2

(the last by differentiating the second; it needs the path's jerk, which every path provides
analytically). The path heading is undefined where the speed is zero, so such paths are refused
unless a fixed heading is given.

:class:`Offset` places a leader at a point fixed (or smoothly morphing) in the body frame of a base
trajectory, so a leader triangle keeps its shape and turns with the path.
"""

from __future__ import annotations

import abc
import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from numbers import Real
from typing import Any

import numpy as np

from auv_mujoco.errors import ConfigError
from auv_mujoco.frames import DOF, wrap_angle

__all__ = [
    "TRAJECTORY_KINDS",
    "Circle",
    "Offset",
    "Sine",
    "StraightLine",
    "Trajectory",
    "WaypointSpline",
    "evaluate_all",
    "make_trajectory",
]

Derivatives = tuple[np.ndarray, np.ndarray, np.ndarray]


# ---------------------------------------------------------------------------------------------- checks
def _number(owner: str, name: str, value: Any, *, positive: bool = False, nonzero: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, Real) or not math.isfinite(float(value)):
        raise ConfigError(f"{owner}: {name} must be a finite number, got {value!r}")
    x = float(value)
    if positive and x <= 0.0:
        raise ConfigError(f"{owner}: {name} must be > 0, got {x}")
    if nonzero and x == 0.0:
        raise ConfigError(f"{owner}: {name} must be non-zero, got {x}")
    return x


def _vec2(owner: str, name: str, value: Any) -> tuple[float, float]:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        arr = None
    if arr is None or arr.shape != (2,) or not np.all(np.isfinite(arr)) or isinstance(value, str):
        raise ConfigError(f"{owner}: {name} must be 2 finite numbers (x north, y east), got {value!r}")
    return float(arr[0]), float(arr[1])


def _heading(owner: str, value: Any) -> float | None:
    return None if value is None else _number(owner, "heading", value)


def _times(t_s: np.ndarray | float) -> tuple[np.ndarray, bool]:
    t = np.asarray(t_s, dtype=float)
    if t.ndim > 1:
        raise ConfigError(f"trajectory: t_s must be a scalar or a (K,) array, got shape {t.shape}")
    return np.atleast_1d(t), t.ndim == 0


def _rot90(v: np.ndarray) -> np.ndarray:
    """J v with J = [[0, -1], [1, 0]] (d/dpsi R(psi) = R(psi) J), v (..., 2)."""
    return np.stack([-v[..., 1], v[..., 0]], axis=-1)


# ---------------------------------------------------------------------------------------------- base
class Trajectory(abc.ABC):
    """A leader's pose phi(t) with analytic first and second time derivatives."""

    @abc.abstractmethod
    def _evaluate(self, t: np.ndarray) -> Derivatives:
        """phi, phi_dot, phi_ddot, each (K, 3), for t (K,); psi already wrapped."""

    def evaluate(self, t_s: np.ndarray | float) -> Derivatives:
        """phi, phi_dot, phi_ddot at once (cheaper than three calls).

        Args:
            t_s: time in s, a scalar or (K,).

        Returns:
            Three arrays of shape (K, 3) (or (3,) for a scalar time): [x m, y m, psi rad in
            (-pi, pi]], [m/s, m/s, rad/s], [m/s^2, m/s^2, rad/s^2].
        """
        t, scalar = _times(t_s)
        out = self._evaluate(t)
        return tuple(o[0] for o in out) if scalar else out  # type: ignore[return-value]

    def phi(self, t_s: np.ndarray | float) -> np.ndarray:
        """Pose [x north m, y east m, psi rad], (K, 3) for t_s (K,), (3,) for a scalar."""
        return self.evaluate(t_s)[0]

    def phi_dot(self, t_s: np.ndarray | float) -> np.ndarray:
        """Pose rate [m/s, m/s, rad/s], (K, 3) for t_s (K,), (3,) for a scalar."""
        return self.evaluate(t_s)[1]

    def phi_ddot(self, t_s: np.ndarray | float) -> np.ndarray:
        """Pose acceleration [m/s^2, m/s^2, rad/s^2], (K, 3) for t_s (K,), (3,) for a scalar."""
        return self.evaluate(t_s)[2]


class _PlanarPath(Trajectory):
    """A trajectory defined by an analytic planar path; yaw from its heading or fixed."""

    heading: float | None

    @abc.abstractmethod
    def _planar(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Position, velocity, acceleration and jerk of the path, each (K, 2)."""

    def _evaluate(self, t: np.ndarray) -> Derivatives:
        p, v, a, j = self._planar(t)
        k = t.shape[0]
        phi, phi_dot, phi_ddot = np.empty((k, DOF)), np.empty((k, DOF)), np.empty((k, DOF))
        phi[:, :2], phi_dot[:, :2], phi_ddot[:, :2] = p, v, a
        if self.heading is None:
            speed2 = v[:, 0] ** 2 + v[:, 1] ** 2
            psi_dot = (v[:, 0] * a[:, 1] - v[:, 1] * a[:, 0]) / speed2
            phi[:, 2] = wrap_angle(np.arctan2(v[:, 1], v[:, 0]))
            phi_dot[:, 2] = psi_dot
            phi_ddot[:, 2] = (v[:, 0] * j[:, 1] - v[:, 1] * j[:, 0]) / speed2 - 2.0 * psi_dot * (
                v[:, 0] * a[:, 0] + v[:, 1] * a[:, 1]
            ) / speed2
        else:
            phi[:, 2] = wrap_angle(self.heading)
            phi_dot[:, 2] = 0.0
            phi_ddot[:, 2] = 0.0
        return phi, phi_dot, phi_ddot


# ---------------------------------------------------------------------------------------------- paths
@dataclass(frozen=True)
class StraightLine(_PlanarPath):
    """p(t) = start + velocity t.

    Attributes:
        start: (x, y) position at t = 0, m.
        velocity: (vx, vy), m/s; non-zero unless ``heading`` is given.
        heading: fixed yaw in rad, or None for the path heading atan2(vy, vx).
    """

    start: tuple[float, float] = field(metadata={"doc": "Position [x, y] at t = 0.", "unit": "m"})
    velocity: tuple[float, float] = field(
        metadata={"doc": "Constant velocity [vx, vy]; non-zero unless `heading` is given.", "unit": "m/s"}
    )
    heading: float | None = field(
        default=None, metadata={"doc": "Fixed yaw; absent: the path heading.", "unit": "rad"}
    )

    def __post_init__(self) -> None:
        """Validate the fields; raise ConfigError naming the one at fault."""
        object.__setattr__(self, "start", _vec2("line", "start", self.start))
        object.__setattr__(self, "velocity", _vec2("line", "velocity", self.velocity))
        object.__setattr__(self, "heading", _heading("line", self.heading))
        if self.heading is None and self.velocity == (0.0, 0.0):
            raise ConfigError("line: velocity is zero, so the path heading is undefined; give a heading")

    def _planar(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        v = np.broadcast_to(np.asarray(self.velocity), (t.shape[0], 2))
        p = np.asarray(self.start) + t[:, None] * v
        zero = np.zeros_like(p)
        return p, v.copy(), zero, zero


@dataclass(frozen=True)
class Circle(_PlanarPath):
    """p(t) = center + radius [cos(phase + w t), sin(phase + w t)].

    With x north and y east, w > 0 turns from north towards east, i.e. with positive yaw rate, so
    the path heading is phase + w t + pi/2 and psi_dot = w.

    Attributes:
        center: (x, y) centre, m.
        radius_m: radius, m, > 0.
        angular_rate_rad_s: w, rad/s, non-zero unless ``heading`` is given.
        phase_rad: polar angle of the position at t = 0, rad.
        heading: fixed yaw in rad, or None for the path heading.
    """

    center: tuple[float, float] = field(metadata={"doc": "Centre [x, y].", "unit": "m"})
    radius_m: float = field(metadata={"doc": "Radius, > 0.", "unit": "m"})
    angular_rate_rad_s: float = field(
        metadata={
            "doc": "Angular rate w (> 0 turns from north towards east); non-zero unless `heading` is given.",
            "unit": "rad/s",
        },
    )
    phase_rad: float = field(
        default=0.0, metadata={"doc": "Polar angle of the position at t = 0.", "unit": "rad"}
    )
    heading: float | None = field(
        default=None, metadata={"doc": "Fixed yaw; absent: the path heading.", "unit": "rad"}
    )

    def __post_init__(self) -> None:
        """Validate the fields; raise ConfigError naming the one at fault."""
        object.__setattr__(self, "center", _vec2("circle", "center", self.center))
        object.__setattr__(self, "radius_m", _number("circle", "radius_m", self.radius_m, positive=True))
        object.__setattr__(self, "heading", _heading("circle", self.heading))
        rate = _number("circle", "angular_rate_rad_s", self.angular_rate_rad_s, nonzero=self.heading is None)
        object.__setattr__(self, "angular_rate_rad_s", rate)
        object.__setattr__(self, "phase_rad", _number("circle", "phase_rad", self.phase_rad))

    def _planar(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        w, r = self.angular_rate_rad_s, self.radius_m
        th = self.phase_rad + w * t
        u = np.stack([np.cos(th), np.sin(th)], axis=-1)  # radial unit vector
        n = _rot90(u)
        return np.asarray(self.center) + r * u, r * w * n, -r * w**2 * u, -r * w**3 * n


@dataclass(frozen=True)
class Sine(_PlanarPath):
    """p(t) = start + velocity t + amplitude sin(2 pi t / period) n, n = velocity rotated by +90 deg.

    Attributes:
        start: (x, y) position at t = 0, m.
        velocity: (vx, vy) along-track velocity, m/s, non-zero (it defines the track direction).
        amplitude_m: lateral amplitude, m (a negative value flips the side).
        period_s: period of the lateral oscillation, s, > 0.
        heading: fixed yaw in rad, or None for the path heading.

    The path heading needs the speed to stay positive; it does because the along-track speed
    is constant and the lateral motion is orthogonal to it.
    """

    start: tuple[float, float] = field(metadata={"doc": "Position [x, y] at t = 0.", "unit": "m"})
    velocity: tuple[float, float] = field(
        metadata={
            "doc": "Along-track velocity [vx, vy], non-zero (it sets the track direction).",
            "unit": "m/s",
        },
    )
    amplitude_m: float = field(metadata={"doc": "Lateral amplitude (negative flips the side).", "unit": "m"})
    period_s: float = field(metadata={"doc": "Period of the lateral oscillation, > 0.", "unit": "s"})
    heading: float | None = field(
        default=None, metadata={"doc": "Fixed yaw; absent: the path heading.", "unit": "rad"}
    )

    def __post_init__(self) -> None:
        """Validate the fields; raise ConfigError naming the one at fault."""
        object.__setattr__(self, "start", _vec2("sine", "start", self.start))
        object.__setattr__(self, "velocity", _vec2("sine", "velocity", self.velocity))
        if self.velocity == (0.0, 0.0):
            raise ConfigError("sine: velocity must be non-zero (it sets the along-track direction)")
        object.__setattr__(self, "amplitude_m", _number("sine", "amplitude_m", self.amplitude_m))
        object.__setattr__(self, "period_s", _number("sine", "period_s", self.period_s, positive=True))
        object.__setattr__(self, "heading", _heading("sine", self.heading))

    def _planar(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        v = np.asarray(self.velocity)
        n = _rot90(v / np.hypot(*v))
        w = 2.0 * np.pi / self.period_s
        s, c = np.sin(w * t)[:, None], np.cos(w * t)[:, None]
        amp = self.amplitude_m
        p = np.asarray(self.start) + t[:, None] * v + amp * s * n
        return p, v + amp * w * c * n, -amp * w**2 * s * n, -amp * w**3 * c * n


@dataclass(frozen=True, eq=False)
class WaypointSpline(_PlanarPath):
    """A C2 cubic spline through waypoints, continued as a straight line outside its time span.

    The spline is ``scipy.interpolate.CubicSpline`` with the *natural* boundary condition (zero
    acceleration at the first and last waypoint). Before ``times_s[0]`` and after ``times_s[-1]``
    the path continues as the straight line with the end velocity. Because the natural spline's
    acceleration is zero at the ends, this continuation is itself C2: position, velocity and
    acceleration are continuous everywhere and bounded (Assumption 2), the leader neither stops
    abruptly (a clamped end would make it stand still with an undefined heading) nor follows the
    end cubic off to infinite acceleration (plain polynomial extrapolation). Only the jerk jumps,
    at the knots and the ends, so psi_ddot is bounded but piecewise continuous.

    Attributes:
        waypoints: (n, 2) positions, m, n >= 2.
        times_s: (n,) strictly increasing times at which they are passed, s.
        heading: fixed yaw in rad, or None for the path heading; then the spline's speed must stay
            above ``MIN_SPEED_M_S`` over [times_s[0], times_s[-1]] (checked on a dense grid).
    """

    waypoints: np.ndarray = field(
        metadata={
            "doc": "Positions [[x, y], ...] passed in turn (at least 2); a natural C2 cubic spline, "
            "continued as a straight line outside its time span.",
            "unit": "m",
        },
    )
    times_s: np.ndarray = field(
        metadata={
            "doc": "Strictly increasing times at which the waypoints are passed (one per waypoint).",
            "unit": "s",
        },
    )
    heading: float | None = field(
        default=None,
        metadata={
            "doc": "Fixed yaw; absent: the path heading (then the spline's speed must stay above "
            "MIN_SPEED_M_S = 1e-3 m/s).",
            "unit": "rad",
        },
    )
    _spline: Any = field(init=False, repr=False)  # scipy.interpolate.CubicSpline, imported when first needed

    MIN_SPEED_M_S = 1e-3
    """Smallest speed, m/s, for which the path heading is accepted."""

    def __eq__(self, other: object) -> bool:
        """Value equality (the arrays and the heading), so that scenarios compare and round-trip."""
        if not isinstance(other, WaypointSpline):
            return NotImplemented
        return (
            np.array_equal(self.waypoints, other.waypoints)
            and np.array_equal(self.times_s, other.times_s)
            and self.heading == other.heading
        )

    def __hash__(self) -> int:
        return hash((np.asarray(self.waypoints).tobytes(), np.asarray(self.times_s).tobytes(), self.heading))

    def __post_init__(self) -> None:
        """Validate the fields; raise ConfigError naming the one at fault."""
        try:
            wp = np.array(self.waypoints, dtype=float)
            ts = np.array(self.times_s, dtype=float)
        except (TypeError, ValueError):
            raise ConfigError("spline: waypoints and times_s must be numeric arrays") from None
        if wp.ndim != 2 or wp.shape[1] != 2 or wp.shape[0] < 2 or not np.all(np.isfinite(wp)):
            raise ConfigError(
                f"spline: waypoints must be an (n >= 2, 2) array of finite m, got shape {wp.shape}"
            )
        if ts.shape != (wp.shape[0],) or not np.all(np.isfinite(ts)):
            raise ConfigError(
                f"spline: times_s must be {wp.shape[0]} finite times (one per waypoint), got {ts.shape}"
            )
        if np.any(np.diff(ts) <= 0.0):
            raise ConfigError("spline: times_s must be strictly increasing")
        heading = _heading("spline", self.heading)
        wp.flags.writeable = False
        ts.flags.writeable = False
        from scipy.interpolate import CubicSpline  # here, so that a run without splines does not import it

        spline = CubicSpline(ts, wp, axis=0, bc_type="natural")
        object.__setattr__(self, "waypoints", wp)
        object.__setattr__(self, "times_s", ts)
        object.__setattr__(self, "heading", heading)
        object.__setattr__(self, "_spline", spline)
        if heading is None:
            grid = np.linspace(ts[0], ts[-1], 200 * (len(ts) - 1) + 1)
            speed = np.hypot(*spline(grid, 1).T)
            k = int(np.argmin(speed))
            if speed[k] < self.MIN_SPEED_M_S:
                raise ConfigError(
                    f"spline: speed falls to {speed[k]:.2g} m/s near t = {grid[k]:.3g} s, so the path "
                    "heading is undefined; respace the waypoints or times_s, or give a fixed heading"
                )

    def _planar(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        t0, t1 = self.times_s[0], self.times_s[-1]
        tc = np.clip(t, t0, t1)
        sp = self._spline
        p, v, a, j = sp(tc), sp(tc, 1), sp(tc, 2), sp(tc, 3)
        outside = (t < t0) | (t > t1)
        if np.any(outside):
            p = p + (t - tc)[:, None] * v  # v is the end velocity there
            a[outside] = 0.0
            j[outside] = 0.0
        return p, v, a, j


# ---------------------------------------------------------------------------------------------- offsets
@dataclass(frozen=True)
class Offset(Trajectory):
    """A point fixed, or smoothly morphing, in the body frame of a base trajectory.

    p(t) = p_b(t) + R(psi_b(t)) o(t), with R the planar rotation, o(t) the body-frame offset
    (x forward, y starboard: the body axes of nu) and

        o(t) = offset_body + (offset_end_body - offset_body) S((t - morph_start_s) / morph_duration_s),
        S(s) = 10 s^3 - 15 s^4 + 6 s^5 for s in [0, 1], 0 before, 1 after,

    the quintic smoothstep, which is C2, so phi_ddot stays continuous through the morph. Without
    ``offset_end_body`` the offset is constant and every leader built on the same base keeps the
    formation's shape exactly. Derivatives follow by the product and chain rules with
    d/dt R = psi_b_dot R J (J the +90 deg rotation):

        p_dot  = p_b_dot + psi_b_dot J R o + R o_dot
        p_ddot = p_b_ddot + psi_b_ddot J R o - psi_b_dot^2 R o + 2 psi_b_dot J R o_dot + R o_ddot

    The yaw is the base's yaw (the formation turns as one rigid body), not the offset point's own
    path heading: that heading is undefined where the offset point passes through the
    instantaneous centre of rotation of the base frame, and it would need the base's third yaw
    derivative. A fixed ``heading`` may be given instead.

    Attributes:
        base: the trajectory whose body frame carries the offset.
        offset_body: (dx, dy) body-frame offset, m (at and before ``morph_start_s`` when morphing).
        offset_end_body: (dx, dy) offset after the morph, m, or None for a constant offset.
        morph_start_s: when the morph starts, s.
        morph_duration_s: how long it lasts, s, > 0 when ``offset_end_body`` is given.
        heading: fixed yaw in rad, or None for the base's yaw.
    """

    base: Trajectory = field(
        metadata={"key": "path", "doc": "The trajectory whose body frame carries the offset."}
    )
    offset_body: tuple[float, float] = field(
        metadata={
            "key": "offset",
            "doc": "Body-frame offset [dx forward, dy starboard] from the shared path; the formation turns "
            "with the path.",
            "unit": "m",
        },
    )
    offset_end_body: tuple[float, float] | None = field(
        default=None,
        metadata={
            "key": "offset_end",
            "doc": "Morph the offset smoothly (quintic smoothstep, C2) to this one; absent: constant.",
            "unit": "m",
        },
    )
    morph_start_s: float = field(default=0.0, metadata={"doc": "When the morph starts.", "unit": "s"})
    morph_duration_s: float = field(
        default=0.0, metadata={"doc": "How long the morph lasts (> 0 with `offset_end`).", "unit": "s"}
    )
    heading: float | None = field(
        default=None, metadata={"doc": "Fixed yaw; absent: the shared path's yaw.", "unit": "rad"}
    )

    def __post_init__(self) -> None:
        """Validate the fields; raise ConfigError naming the one at fault."""
        if not isinstance(self.base, Trajectory):
            raise ConfigError(f"offset: base must be a Trajectory, got {type(self.base).__name__}")
        object.__setattr__(self, "offset_body", _vec2("offset", "offset_body", self.offset_body))
        object.__setattr__(self, "morph_start_s", _number("offset", "morph_start_s", self.morph_start_s))
        if self.offset_end_body is not None:
            end = _vec2("offset", "offset_end_body", self.offset_end_body)
            object.__setattr__(self, "offset_end_body", end)
            dur = _number("offset", "morph_duration_s", self.morph_duration_s, positive=True)
        else:
            dur = _number("offset", "morph_duration_s", self.morph_duration_s)
            if dur < 0.0:
                raise ConfigError(f"offset: morph_duration_s must be >= 0, got {dur}")
        object.__setattr__(self, "morph_duration_s", dur)
        object.__setattr__(self, "heading", _heading("offset", self.heading))

    def offset(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Body-frame offset o(t) and its first two derivatives, each (K, 2), m, m/s, m/s^2."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        o0 = np.asarray(self.offset_body)
        if self.offset_end_body is None:
            zero = np.zeros((t.shape[0], 2))
            return zero + o0, zero, zero.copy()
        big_t = self.morph_duration_s
        s = np.clip((t - self.morph_start_s) / big_t, 0.0, 1.0)[:, None]
        shape = s**3 * (10.0 - 15.0 * s + 6.0 * s**2)
        shape_dot = 30.0 * s**2 * (1.0 - s) ** 2 / big_t  # zero outside [0, 1] since s is clipped
        shape_ddot = 60.0 * s * (1.0 - s) * (1.0 - 2.0 * s) / big_t**2
        delta = np.asarray(self.offset_end_body) - o0
        return o0 + delta * shape, delta * shape_dot, delta * shape_ddot

    def _evaluate(self, t: np.ndarray) -> Derivatives:
        return self.on_base(t, self.base.evaluate(t))

    def on_base(self, t: np.ndarray, base: Derivatives) -> Derivatives:
        """phi, phi_dot, phi_ddot, each (K, 3), from the base's own values at the same times.

        Args:
            t: (K,) times, s.
            base: ``self.base.evaluate(t)`` (not modified), which several offsets of one base can share
                (:func:`evaluate_all` evaluates each distinct base once).
        """
        phi_b, dphi_b, ddphi_b = base
        psi, r, r_dot = phi_b[:, 2], dphi_b[:, 2:3], ddphi_b[:, 2:3]
        o, o_dot, o_ddot = self.offset(t)
        c, s = np.cos(psi)[:, None], np.sin(psi)[:, None]

        def rot(v: np.ndarray) -> np.ndarray:
            return np.concatenate([c * v[:, :1] - s * v[:, 1:], s * v[:, :1] + c * v[:, 1:]], axis=1)

        ro, ro_dot, ro_ddot = rot(o), rot(o_dot), rot(o_ddot)
        phi, phi_dot, phi_ddot = phi_b.copy(), dphi_b.copy(), ddphi_b.copy()
        phi[:, :2] += ro
        phi_dot[:, :2] += r * _rot90(ro) + ro_dot
        phi_ddot[:, :2] += r_dot * _rot90(ro) - r**2 * ro + 2.0 * r * _rot90(ro_dot) + ro_ddot
        if self.heading is not None:
            phi[:, 2] = wrap_angle(self.heading)
            phi_dot[:, 2] = 0.0
            phi_ddot[:, 2] = 0.0
        return phi, phi_dot, phi_ddot


# ---------------------------------------------------------------------------------------------- registry
TRAJECTORY_KINDS: dict[str, type[Trajectory]] = {
    "line": StraightLine,
    "circle": Circle,
    "sine": Sine,
    "spline": WaypointSpline,
}
"""Scenario-file names of the base path kinds. ``make_trajectory`` also accepts ``"offset"``."""


def make_trajectory(kind: str, params: Mapping[str, Any]) -> Trajectory:
    """Build a trajectory from a scenario entry.

    Args:
        kind: a key of :data:`TRAJECTORY_KINDS`, or ``"offset"``, whose ``base`` parameter is
            itself a Trajectory or a mapping ``{"kind": ..., **params}`` built recursively.
        params: the dataclass fields of that kind, by name (lists are accepted for tuples).

    Returns:
        The trajectory.

    Raises:
        ConfigError: for an unknown kind (listing the known ones), unknown or missing parameters
            (naming them), or a parameter value the trajectory refuses.
    """
    kinds = {**TRAJECTORY_KINDS, "offset": Offset}
    if kind not in kinds:
        raise ConfigError(f"trajectory: unknown kind {kind!r}; known kinds are {', '.join(sorted(kinds))}")
    if not isinstance(params, Mapping):
        raise ConfigError(f"trajectory {kind!r}: params must be a mapping, got {type(params).__name__}")
    cls = kinds[kind]
    fields = [f for f in dataclasses.fields(cls) if f.init]  # type: ignore[arg-type]
    names = {f.name for f in fields}
    unknown = sorted(set(params) - names)
    if unknown:
        raise ConfigError(
            f"trajectory {kind!r}: unknown parameter(s) {', '.join(unknown)}; "
            f"accepted: {', '.join(f.name for f in fields)}"
        )
    required = [
        f.name
        for f in fields
        if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING  # type: ignore[misc]
    ]
    missing = [n for n in required if n not in params]
    if missing:
        raise ConfigError(f"trajectory {kind!r}: missing parameter(s) {', '.join(missing)}")
    kwargs = dict(params)
    if kind == "offset" and isinstance(kwargs["base"], Mapping):
        base = dict(kwargs["base"])
        if "kind" not in base:
            raise ConfigError("trajectory 'offset': base needs a 'kind'")
        kwargs["base"] = make_trajectory(base.pop("kind"), base)
    return cls(**kwargs)


def evaluate_all(trajectories: Sequence[Trajectory], t_s: np.ndarray | float) -> Derivatives:
    """Stack several trajectories (e.g. the L leaders, in ``Graph.leader_names`` order).

    A long time grid (a whole run's leaders' table) is evaluated in pieces of ``_CHUNK_SAMPLES`` times, so
    that the temporaries stay in the cache; every operation is per time, so the values are the same.

    Args:
        trajectories: L trajectories.
        t_s: time in s, scalar or (K,).

    Returns:
        phi, phi_dot, phi_ddot, each (K, L, 3), or (L, 3) for a scalar time.
    """
    t, scalar = _times(t_s)
    if scalar or t.shape[0] <= _CHUNK_SAMPLES:
        parts = _evaluate_each(trajectories, t)
        if scalar:
            parts = [tuple(o[0] for o in out) for out in parts]
        return tuple(np.stack([p[d] for p in parts], axis=-2) for d in range(3))  # type: ignore[return-value]
    out = tuple(np.empty((t.shape[0], len(trajectories), DOF)) for _ in range(3))
    for k in range(0, t.shape[0], _CHUNK_SAMPLES):
        piece = slice(k, k + _CHUNK_SAMPLES)
        for j, values in enumerate(_evaluate_each(trajectories, t[piece])):
            for d in range(3):
                out[d][piece, j] = values[d]
    return out


_CHUNK_SAMPLES = 4096
"""evaluate_all works on this many times at a time (a multiple of every SIMD width, so that each time is computed
by the same instructions as in one pass; half the CPU and almost none of the page faults of one pass)."""


def _evaluate_each(trajectories: Sequence[Trajectory], t: np.ndarray) -> list[Derivatives]:
    """Each trajectory at the times t (K,); Offset leaders of one base share its evaluation."""
    bases: dict[object, Derivatives] = {}
    parts = []
    for traj in trajectories:
        if isinstance(traj, Offset):
            try:
                key: object = traj.base
                hash(key)
            except TypeError:  # an unhashable custom base: shared only with itself
                key = id(traj.base)
            if key not in bases:
                bases[key] = traj.base.evaluate(t)
            parts.append(traj.on_base(t, bases[key]))
        else:
            parts.append(traj.evaluate(t))
    return parts
