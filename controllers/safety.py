"""A control-barrier-function safety filter around any law (``[controller.safety]``; docs/bodies.md).

Each follower keeps its bounding disc (radius r_i, half its hull length) at least ``margin_m`` from each
in-neighbour's bounding disc (radius ``neighbour_radius_m``): with p = p_i - p_j (world, m),

    h = |p| - (r_i + r_j + margin_m) >= 0   (then the hulls' clearance is >= margin_m).

**Relative degree.** The state is second order: tau -> nu_dot (eq. 3) -> eta_dot = R(psi) nu. h depends on
the position only, so h_dot = n . v (n = p / |p|, v = v_i - v_j) does not contain tau either, and tau first
appears in

    h_ddot = n . (a_i - a_j) + (|v|^2 - (n . v)^2) / |p|,
    a_i = R(psi) (Mbar^-1 (tau - C(nu) nu - D(nu) nu) + r J nu)   (surge and sway rows; J a quarter turn),

so h has relative degree 2 with force input. It is handled as an exponential (high-order) barrier:
psi1 = h_dot + k1 h, and the filter enforces psi1_dot + k2 psi1 >= 0, i.e.

    h_ddot + (k1 + k2) h_dot + k1 k2 h >= 0,

which keeps psi1 >= 0 and then h >= 0 when both start non-negative (k1, k2 > 0: the roots of s^2 + (k1 + k2) s +
k1 k2 are -k1, -k2). The neighbour's acceleration a_j is unknown to the follower: it is bounded by
``neighbour_accel_mps2`` along n (the worst case is taken). The constraint is linear in the surge and sway
forces: g . tau_xy >= c with g = Mbar_xy^-1 R(psi)^T n.

**The QP.** The filtered command is the one closest to the law's, min |tau - tau_law|^2 subject to every
neighbour's g_k . tau_xy >= c_k (the yaw moment is never changed). One constraint has the closed-form
projection tau = tau_law + max(0, c - g . tau_law) / |g|^2 g; in the plane at most two constraints are active
at the optimum, so several are solved exactly by trying each one and each pair (:func:`project`: K + K (K - 1)
/ 2 tiny solves for K neighbours, microseconds; a QP solver's set-up alone costs more). When no constraint is
active the law's command is returned unchanged, bit for bit.

The filter sees only what the follower can know: its own state (``Measurement``), its inbox (each
neighbour's broadcast pose and world-frame rate) and, with ``sonar_range_m`` > 0, its sonar's noisy ranges
and bearings to the vehicles within range (``SafeLaw.sonar``, set by the testbed: auv_mujoco/loop/sonar.py),
each taken as a vehicle at rest. It never imports MuJoCo or the testbed.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from controllers.gains import GainError
from controllers.interface import Law, Measurement, Message, Signal

__all__ = ["MAX_SWEEPS", "SafeLaw", "SafetyParams", "barrier_rows", "project"]

MAX_SWEEPS = 200
"""Hildreth sweeps when the constraints have no common point (then the command is a compromise)."""


@dataclass(frozen=True)
class SafetyParams:
    """The safety filter's settings (``[controller.safety]``)."""

    margin_m: float = field(default=0.2, metadata={"doc": "Clearance kept between the bounding discs, >= 0.",
                                                    "unit": "m"})
    k1: float = field(default=1.0, metadata={"doc": "Barrier gain of h (psi1 = h_dot + k1 h), > 0.",
                                             "unit": "1/s"})
    k2: float = field(default=2.0, metadata={"doc": "Barrier gain of psi1 (psi1_dot + k2 psi1 >= 0), > 0.",
                                             "unit": "1/s"})
    neighbour_radius_m: float = field(
        default=1.0, metadata={"doc": "Bounding radius assumed for every neighbour's hull (a follower's: half its "
                                      "length; a leader's disc is smaller), > 0.", "unit": "m"})
    neighbour_accel_mps2: float = field(
        default=0.0, metadata={"doc": "Bound of a neighbour's acceleration towards the follower, >= 0.",
                               "unit": "m/s^2"})
    sonar_range_m: float = field(
        default=0.0, metadata={"doc": "Range of the follower's obstacle-avoidance sonar (ranges and bearings to "
                                      "every vehicle centre within it, each kept away from like a neighbour at "
                                      "rest); 0: no sonar, only the inbox's neighbours, >= 0.", "unit": "m"})
    sonar_range_sigma_m: float = field(
        default=0.02, metadata={"doc": "Standard deviation of the sonar's range noise, >= 0.", "unit": "m"})
    sonar_bearing_sigma_rad: float = field(
        default=0.01, metadata={"doc": "Standard deviation of the sonar's bearing noise, >= 0.", "unit": "rad"})

    def __post_init__(self) -> None:
        for name, positive in (("margin_m", False), ("k1", True), ("k2", True), ("neighbour_radius_m", True),
                               ("neighbour_accel_mps2", False), ("sonar_range_m", False),
                               ("sonar_range_sigma_m", False), ("sonar_bearing_sigma_rad", False)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0 or (
                    positive and v == 0):
                raise GainError(f"{name}: must be a finite number {'> 0' if positive else '>= 0'}, got {v!r}")
            object.__setattr__(self, name, float(v))


def barrier_rows(p_i: np.ndarray, v_i: np.ndarray, a0_i: np.ndarray, gain_world: np.ndarray,
                 p_j: np.ndarray, v_j: np.ndarray, distance_m: np.ndarray, s: SafetyParams
                 ) -> tuple[np.ndarray, np.ndarray]:
    """The constraints g_k . tau_xy >= c_k of the module docstring, one per neighbour.

    Args:
        p_i, v_i: (2,) own position and world velocity.
        a0_i: (2,) own world acceleration with tau = 0 (the drift).
        gain_world: (2, 2) d a_i / d tau_xy = R(psi) Mbar_xy^-1.
        p_j, v_j: (K, 2) neighbours' positions and world velocities.
        distance_m: (K,) the centre distance each barrier keeps (r_i + r_j + margin).

    Returns:
        (K, 2) g and (K,) c.
    """
    p = p_i - p_j
    d = np.sqrt(np.sum(p * p, axis=1))
    n = p / d[:, None]
    v = v_i - v_j
    nv = np.sum(n * v, axis=1)
    h = d - distance_m
    centripetal = (np.sum(v * v, axis=1) - nv * nv) / d
    # n . a_i >= -(k1 + k2) h_dot - k1 k2 h - centripetal + n . a_j, worst n . a_j = +bound
    c = -(s.k1 + s.k2) * nv - s.k1 * s.k2 * h - centripetal + s.neighbour_accel_mps2 - n @ a0_i
    return n @ gain_world, c


def project(tau_xy: np.ndarray, g: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, int]:
    """min |x - tau_xy|^2 s.t. g x >= c for x in the plane, and how many constraints are active (0: tau_xy
    itself, returned as it is).

    In the plane the optimum has at most two active constraints (linearly independent ones), so it is found in
    closed form: every single constraint's projection and every pair's corner (x = tau_xy + g_A^T lam with
    g_A x = c_A, lam >= 0) is tried, and the feasible one nearest tau_xy kept. With no feasible point (the
    neighbours' constraints contradict each other) Hildreth's method (MAX_SWEEPS sweeps) gives the least-squares
    compromise."""
    if len(c) == 0 or np.all(g @ tau_xy >= c):
        return tau_xy, 0
    # plain floats: a handful of 2-vectors, where numpy's per-call overhead would dominate
    t0, t1 = float(tau_xy[0]), float(tau_xy[1])
    rows = [(float(gx), float(gy), float(ck)) for (gx, gy), ck in zip(g, c, strict=True)]
    tol = [1e-9 * (1.0 + abs(ck)) for _, _, ck in rows]

    def feasible(x0: float, x1: float) -> bool:
        return all(gx * x0 + gy * x1 >= ck - e for (gx, gy, ck), e in zip(rows, tol, strict=True))

    best, best_d, n_act = None, math.inf, 0
    for gx, gy, ck in rows:
        n2 = gx * gx + gy * gy
        step = max(0.0, (ck - gx * t0 - gy * t1) / n2)
        x0, x1 = t0 + step * gx, t1 + step * gy
        d = (x0 - t0) ** 2 + (x1 - t1) ** 2
        if d < best_d and feasible(x0, x1):
            best, best_d, n_act = (x0, x1), d, 1
    for (ax, ay, ac), (bx, by, bc) in itertools.combinations(rows, 2):
        det = ax * by - ay * bx
        if not abs(det) > 1e-9 * math.sqrt((ax * ax + ay * ay) * (bx * bx + by * by)):  # parallel: no corner
            continue
        x0, x1 = (ac * by - ay * bc) / det, (ax * bc - ac * bx) / det  # a x = c by Cramer's rule
        r0, r1 = x0 - t0, x1 - t1  # = a^T lam
        lam_a, lam_b = (r0 * by - bx * r1) / det, (ax * r1 - r0 * ay) / det
        d = r0 * r0 + r1 * r1
        if d < best_d and lam_a >= 0.0 and lam_b >= 0.0 and feasible(x0, x1):
            best, best_d, n_act = (x0, x1), d, 2
    if best is not None:
        return np.array(best), n_act
    lam, x0, x1 = [0.0] * len(rows), t0, t1
    for _ in range(MAX_SWEEPS):
        for k, (gx, gy, ck) in enumerate(rows):
            step = max(-lam[k], (ck - gx * x0 - gy * x1) / (gx * gx + gy * gy))
            lam[k] += step
            x0, x1 = x0 + step * gx, x1 + step * gy
    return np.array([x0, x1]), len(rows)


class SafeLaw(Law):
    """Any law with the safety filter between its command and the actuation (a wrapper: the law is unchanged).

    Args:
        inner: the law whose commands are filtered.
        safety: the filter's settings.
        own_radius_m: the follower's bounding radius (half its hull length), m.
    """

    signals = (Signal("safety_correction", (3,), "N, N, N m", "filtered command minus the law's (0: inactive)"),)

    def __init__(self, inner: Law, safety: SafetyParams, own_radius_m: float) -> None:
        super().__init__(inner.params, inner.context)
        self.inner, self.safety, self.own_radius_m = inner, safety, float(own_radius_m)
        self.signals = (*inner.signals, *SafeLaw.signals)
        self.description = getattr(inner, "description", "")
        ctx = inner.context
        self._m = np.asarray(ctx.M_bar, dtype=float)
        self._d_lin = np.asarray(ctx.vehicle.d_lin, dtype=float)
        self._d_quad = np.asarray(ctx.vehicle.d_quad, dtype=float)
        self._correction = np.zeros(3)
        self.sonar: np.ndarray | None = None
        """The sonar's reading of this step, (K, 2) [range m, body-frame bearing rad], set by the testbed before
        each step when ``sonar_range_m`` > 0 (None: no sonar)."""

    def reset(self, own: Measurement, inbox: Sequence[Message]) -> None:
        self._correction = np.zeros(3)
        self.inner.reset(own, inbox)

    def step(self, own: Measurement, inbox: Sequence[Message]) -> np.ndarray:
        tau = np.asarray(self.inner.step(own, inbox), dtype=float)
        self._correction = np.zeros(3)
        sonar = self.sonar if self.sonar is not None else np.zeros((0, 2))
        if (not inbox and not len(sonar)) or tau.shape != (3,):
            return tau
        eta, nu = own.eta, own.nu
        c, s = math.cos(eta[2]), math.sin(eta[2])
        rot = np.array([[c, -s], [s, c]])
        m11, m22, _ = self._m
        u, v, r = nu
        cor = np.array([-m22 * v * r, m11 * u * r])  # C(nu) nu, surge and sway rows
        damp = (self._d_lin[:2] + self._d_quad[:2] * np.abs(nu[:2])) * nu[:2]
        nu_dot0 = -(cor + damp) / self._m[:2]
        a0 = rot @ (nu_dot0 + r * np.array([-v, u]))
        gain = rot / self._m[:2]  # R diag(1 / m11, 1 / m22)
        # the inbox's neighbours (pose and rate as broadcast) and the sonar's contacts (at rest: no rate measured)
        ang = eta[2] + sonar[:, 1]
        pj = np.concatenate((np.array([m.eta[:2] for m in inbox]).reshape(-1, 2),
                             eta[:2] + sonar[:, :1] * np.column_stack((np.cos(ang), np.sin(ang)))))
        vj = np.concatenate((np.array([m.eta_dot[:2] for m in inbox]).reshape(-1, 2), np.zeros((len(sonar), 2))))
        dist = np.full(len(pj), self.own_radius_m + self.safety.neighbour_radius_m + self.safety.margin_m)
        g, cc = barrier_rows(eta[:2], rot @ nu[:2], a0, gain, pj, vj, dist, self.safety)
        xy, active = project(tau[:2], g, cc)
        if active == 0:
            return tau
        out = tau.copy()
        out[:2] = xy
        self._correction = out - tau
        return out

    def signals_now(self) -> Mapping[str, Any]:
        return {**self.inner.signals_now(), "safety_correction": self._correction}
