"""The analytic current fields: each a pure function of the world position (x north, y east) and the time.

Every function takes the positions as ``x_m``, ``y_m`` (M,) and returns the world-frame water velocity
``[vx, vy, 0]`` (M, 3) in m/s; each formula is written here once (docs/equations.md, "Current fields").

* :func:`lamb_oseen_world`: a Lamb-Oseen vortex of circulation Gamma and core radius r_c, whose centre drifts
  with a uniform velocity that the water around it shares: V = V_d + Gamma / (2 pi r) (1 - exp(-r^2 / r_c^2))
  e_theta, r measured from c(t) = c_0 + V_d t. Gamma > 0 turns from north towards east (the sense of psi).
* :func:`shear_world`: a shear layer: V = U tanh(s / w) e_dir with s = (p - c) . e_orient the signed distance
  across the layer.
* :func:`tidal_world`: a rotating tidal current, the same everywhere: a residual V_0 plus the tidal ellipse
  A [cos(theta) e_a + epsilon sin(theta) e_a_perp], theta = 2 pi t / T + phase.
"""

from __future__ import annotations

import math

import numpy as np


def _unit(angle_rad: float) -> tuple[float, float]:
    """The world unit vector of a direction measured from north towards east."""
    return math.cos(angle_rad), math.sin(angle_rad)


def _out(vx: np.ndarray, vy: np.ndarray) -> np.ndarray:
    out = np.zeros((np.shape(vx)[0], 3))
    out[:, 0] = vx
    out[:, 1] = vy
    return out


def lamb_oseen_world(x_m: np.ndarray, y_m: np.ndarray, t_s: float, *, centre_m: tuple[float, float],
                     circulation_m2ps: float, core_radius_m: float, drift_mps: tuple[float, float]) -> np.ndarray:
    """The Lamb-Oseen vortex's water velocity (M, 3) at the positions, at time t_s (see the module docstring).

    At r = 0 the swirl is 0 (its limit); near the axis the series r / r_c^2 (1 - r^2 / (2 r_c^2)) is used, where
    1 - exp(-q) would lose digits.
    """
    dx = np.asarray(x_m, dtype=float) - (centre_m[0] + drift_mps[0] * t_s)
    dy = np.asarray(y_m, dtype=float) - (centre_m[1] + drift_mps[1] * t_s)
    r2 = dx * dx + dy * dy
    q = r2 / (core_radius_m * core_radius_m)
    # swirl / r = Gamma / (2 pi r^2) (1 - exp(-q)) = Gamma / (2 pi r_c^2) (1 - exp(-q)) / q
    with np.errstate(divide="ignore", invalid="ignore"):
        g = np.where(q > 1e-8, -np.expm1(-q) / np.where(q > 1e-8, q, 1.0), 1.0 - 0.5 * q)
    w = circulation_m2ps / (2.0 * math.pi * core_radius_m * core_radius_m) * g  # angular rate of the water, rad/s
    return _out(drift_mps[0] - w * dy, drift_mps[1] + w * dx)


def shear_world(x_m: np.ndarray, y_m: np.ndarray, t_s: float, *, centre_m: tuple[float, float], speed_mps: float,
                direction_rad: float, width_m: float, orientation_rad: float) -> np.ndarray:
    """The shear layer's water velocity (M, 3): speed tanh(s / width) along direction_rad, s the distance from
    the centre along orientation_rad (steady: t_s is unused)."""
    ox, oy = _unit(orientation_rad)
    s = (np.asarray(x_m, dtype=float) - centre_m[0]) * ox + (np.asarray(y_m, dtype=float) - centre_m[1]) * oy
    u = speed_mps * np.tanh(s / width_m)
    dx, dy = _unit(direction_rad)
    return _out(u * dx, u * dy)


def tidal_world(t_s: float, *, speed_mps: float, direction_rad: float, amplitude_mps: float, period_s: float,
                phase_rad: float, ellipse: float, axis_rad: float) -> np.ndarray:
    """The tidal current (3,) at time t_s, the same at every position: the residual speed_mps towards
    direction_rad plus the ellipse of semi-major amplitude_mps along axis_rad and semi-minor ellipse *
    amplitude_mps (ellipse > 0 turns from the major axis towards the one 90 degrees clockwise of it, seen from
    above: from north towards east)."""
    theta = 2.0 * math.pi * t_s / period_s + phase_rad
    a, b = amplitude_mps * math.cos(theta), ellipse * amplitude_mps * math.sin(theta)
    ax, ay = _unit(axis_rad)
    rx, ry = _unit(direction_rad)
    return np.array([speed_mps * rx + a * ax - b * ay, speed_mps * ry + a * ay + b * ax, 0.0])
