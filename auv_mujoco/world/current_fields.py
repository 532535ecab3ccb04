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


VORTEX_SERIES_BELOW = 1e-3
"""Below this q = r^2 / r_c^2 the vortex uses the series of (1 - exp(-q)) / q (relative error < q^4 / 120, about
1e-14); above it the closed form loses less than 1e-16 / q, 1e-13."""


def vortex_params(*, centre_m: tuple[float, float], circulation_m2ps: float, core_radius_m: float,
                  drift_mps: tuple[float, float]) -> np.ndarray:
    """The numbers :func:`vortex_world` uses (the C core's ``field_p`` too): [c_x, c_y, V_dx, V_dy,
    Gamma / (2 pi r_c^2), r_c^2]."""
    return np.array([centre_m[0], centre_m[1], drift_mps[0], drift_mps[1],
                     circulation_m2ps / (2.0 * math.pi * core_radius_m * core_radius_m),
                     core_radius_m * core_radius_m])


def vortex_world(x_m: np.ndarray, y_m: np.ndarray, t_s: float, p: np.ndarray) -> np.ndarray:
    """The Lamb-Oseen vortex of parameters p (:func:`vortex_params`) at the positions, at time t_s.

    The water turns about the centre at the angular rate w = Gamma / (2 pi r^2) (1 - exp(-q)) = p[4] g(q),
    g(q) = (1 - exp(-q)) / q, q = r^2 / r_c^2; g(0) = 1 (solid-body rotation on the axis). The C core
    (``auv_field_eval``) repeats these operations in this order, with numpy's exp.
    """
    dx = np.asarray(x_m, dtype=float) - (p[0] + p[2] * t_s)
    dy = np.asarray(y_m, dtype=float) - (p[1] + p[3] * t_s)
    q = (dx * dx + dy * dy) / p[5]
    e = np.exp(-q)
    with np.errstate(divide="ignore", invalid="ignore"):
        g = np.where(q >= VORTEX_SERIES_BELOW, (1.0 - e) / q, 1.0 - q * (0.5 - q * (1.0 / 6.0 - q / 24.0)))
    w = p[4] * g
    return _out(p[2] - w * dy, p[3] + w * dx)


def lamb_oseen_world(x_m: np.ndarray, y_m: np.ndarray, t_s: float, *, centre_m: tuple[float, float],
                     circulation_m2ps: float, core_radius_m: float, drift_mps: tuple[float, float]) -> np.ndarray:
    """The Lamb-Oseen vortex's water velocity (M, 3) at the positions, at time t_s (see the module docstring)."""
    return vortex_world(x_m, y_m, t_s, vortex_params(centre_m=centre_m, circulation_m2ps=circulation_m2ps,
                                                     core_radius_m=core_radius_m, drift_mps=drift_mps))


def shear_params(*, centre_m: tuple[float, float], speed_mps: float, direction_rad: float, width_m: float,
                 orientation_rad: float) -> np.ndarray:
    """The numbers :func:`shear_world` uses (the C core's ``field_p`` too): [c_x, c_y, e_orient (2), w, U,
    e_dir (2)]."""
    ox, oy = _unit(orientation_rad)
    dx, dy = _unit(direction_rad)
    return np.array([centre_m[0], centre_m[1], ox, oy, width_m, speed_mps, dx, dy])


def shear_field(x_m: np.ndarray, y_m: np.ndarray, p: np.ndarray) -> np.ndarray:
    """The shear layer of parameters p (:func:`shear_params`): U tanh(s / w) e_dir, s = (x - c) . e_orient (the C
    core repeats these operations in this order, with numpy's tanh)."""
    s = (np.asarray(x_m, dtype=float) - p[0]) * p[2] + (np.asarray(y_m, dtype=float) - p[1]) * p[3]
    u = p[5] * np.tanh(s / p[4])
    return _out(u * p[6], u * p[7])


def shear_world(x_m: np.ndarray, y_m: np.ndarray, t_s: float, *, centre_m: tuple[float, float], speed_mps: float,
                direction_rad: float, width_m: float, orientation_rad: float) -> np.ndarray:
    """The shear layer's water velocity (M, 3): speed tanh(s / width) along direction_rad, s the distance from
    the centre along orientation_rad (steady: t_s is unused)."""
    del t_s
    return shear_field(x_m, y_m, shear_params(centre_m=centre_m, speed_mps=speed_mps, direction_rad=direction_rad,
                                              width_m=width_m, orientation_rad=orientation_rad))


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
