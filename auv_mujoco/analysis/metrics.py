"""Metrics of recorded runs: pure functions of logged arrays (docs/run-directory.md lists them).

Shapes follow the log: K samples, M followers, L leaders. Poses are eta = [x north m, y east m,
psi rad]; planar quantities use only x and y.
"""

from __future__ import annotations

import itertools
from functools import lru_cache

import numpy as np

from auv_mujoco.errors import ConfigError
from auv_mujoco.frames import DOF, wrap_angle

__all__ = [
    "heading_error",
    "hull_distance",
    "is_inside_hull",
    "l2_norm",
    "norm_per_sample",
    "rms",
    "settle_time",
    "target_error",
    "total_variation",
    "turning_points",
]


@lru_cache(maxsize=64)
def _hull_index(n_vertices: int) -> tuple[tuple[tuple[int, int], ...], tuple[tuple[int, int], ...]]:
    """Segments (i, j) and fan triangles (0, j, k) that together describe the hull of n points."""
    if n_vertices == 1:
        return ((0, 0),), ()
    pairs = tuple(itertools.combinations(range(n_vertices), 2))
    fan = tuple(itertools.combinations(range(1, n_vertices), 2))
    return pairs, fan


def _cross(ax: np.ndarray, ay: np.ndarray, bx: np.ndarray, by: np.ndarray) -> np.ndarray:
    return ax * by - ay * bx


def hull_distance(points: np.ndarray, hull_vertices: np.ndarray) -> np.ndarray:
    """Planar distance from each point to the convex hull of the vertices of the same sample.

    Method (exact for any L, fully vectorised over samples and points, no per-sample hull build):

    * Outside the hull, the nearest hull point lies on a hull edge; every hull edge is a segment
      between two vertices and every such segment lies inside the hull, so the distance is the
      minimum point-segment distance over all L (L - 1) / 2 vertex pairs.
    * The point is inside (or on) the hull iff it lies in one of the fan triangles (v_0, v_j, v_k),
      1 <= j < k < L: the hull is star-shaped from v_0, so the ray from v_0 through the point
      leaves the hull on an edge (v_j, v_k) and the point lies in that triangle. The in-triangle
      test compares the signs of three cross products (either orientation; boundary counts as
      inside); triangles with zero area are skipped (their points are covered by the segments).

    So L = 1 (a point), L = 2 (a segment), collinear or repeated vertices need no special case; L = 3
    is one triangle and three segments (the fast path), and the cost grows as L^2. Non-finite
    input gives NaN.

    Args:
        points: (K, M, 2) follower positions [x, y], m; any leading shape (..., M, 2) works.
        hull_vertices: (K, L, 2) leader positions, m; leading shape broadcastable with ``points``'s
            (e.g. (L, 2) for one fixed hull).

    Returns:
        (K, M) distances, m, 0 inside or on the boundary.

    Raises:
        ConfigError: if the last axes are not 2 or L == 0.
    """
    p = np.asarray(points, dtype=float)
    v = np.asarray(hull_vertices, dtype=float)
    if p.ndim < 2 or p.shape[-1] != 2:
        raise ConfigError(f"hull_distance: points must have shape (K, M, 2), got {p.shape}")
    if v.ndim < 2 or v.shape[-1] != 2 or v.shape[-2] == 0:
        raise ConfigError(f"hull_distance: hull_vertices must have shape (K, L >= 1, 2), got {v.shape}")
    if p.ndim == 3 and v.ndim == 3 and p.shape[0] == v.shape[0] > _CHUNK_SAMPLES:
        # a long run in pieces that fit in the cache (every operation is per sample: the same values)
        out = np.empty(p.shape[:2])
        for k in range(0, p.shape[0], _CHUNK_SAMPLES):
            out[k:k + _CHUNK_SAMPLES] = _hull_distance(p[k:k + _CHUNK_SAMPLES], v[k:k + _CHUNK_SAMPLES])
        return out
    return _hull_distance(p, v)


_CHUNK_SAMPLES = 4096
"""hull_distance works on this many samples at a time (its temporaries then stay in the cache: half the time
of one pass over an 80 000-sample run)."""


def _hull_distance(p: np.ndarray, v: np.ndarray) -> np.ndarray:
    px, py = p[..., 0], p[..., 1]  # (..., M)
    vx, vy = v[..., 0], v[..., 1]  # (..., L)
    pairs, fan = _hull_index(v.shape[-2])
    # Column k of the vertices as (..., 1), broadcasting against the (..., M) points.
    cx = [vx[..., k, None] for k in range(v.shape[-2])]
    cy = [vy[..., k, None] for k in range(v.shape[-2])]

    d2 = None
    for i, j in pairs:
        ex, ey = cx[j] - cx[i], cy[j] - cy[i]
        qx, qy = px - cx[i], py - cy[i]
        len2 = ex * ex + ey * ey
        with np.errstate(invalid="ignore", divide="ignore"):
            s = np.where(len2 > 0.0, (qx * ex + qy * ey) / len2, 0.0)
        s = np.clip(s, 0.0, 1.0)
        rx, ry = qx - s * ex, qy - s * ey
        dij = rx * rx + ry * ry
        d2 = dij if d2 is None else np.minimum(d2, dij)

    inside = np.zeros(np.broadcast_shapes(px.shape, cx[0].shape), dtype=bool)
    for j, k in fan:
        ax, ay, bx, by, kx, ky = cx[0], cy[0], cx[j], cy[j], cx[k], cy[k]
        area2 = _cross(bx - ax, by - ay, kx - ax, ky - ay)
        c0 = _cross(bx - ax, by - ay, px - ax, py - ay)
        c1 = _cross(kx - bx, ky - by, px - bx, py - by)
        c2 = _cross(ax - kx, ay - ky, px - kx, py - ky)
        pos = (c0 >= 0.0) & (c1 >= 0.0) & (c2 >= 0.0)
        neg = (c0 <= 0.0) & (c1 <= 0.0) & (c2 <= 0.0)
        inside |= (pos | neg) & (area2 != 0.0)
    return np.where(inside, 0.0, np.sqrt(d2))


def is_inside_hull(points: np.ndarray, hull_vertices: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """Whether each point is within ``tol`` m of the hull: ``hull_distance(...) <= tol``.

    Args:
        points: (K, M, 2) positions, m.
        hull_vertices: (K, L, 2) hull vertices, m.
        tol: distance tolerance, m.

    Returns:
        (K, M) booleans (False for non-finite input).
    """
    return hull_distance(points, hull_vertices) <= tol


def norm_per_sample(x: np.ndarray) -> np.ndarray:
    """Stacked Euclidean norm ||x(t)|| over everything but the sample axis (Fig. 4 and 7).

    For z1 (K, M, 3) this is the paper's ||z1|| with all followers stacked; it mixes metres and
    radians as the paper does.

    Args:
        x: (K, ...) samples, e.g. (K, M, 3).

    Returns:
        (K,) norms.
    """
    a = np.asarray(x, dtype=float)
    if a.ndim < 1:
        raise ConfigError("norm_per_sample: x needs a sample axis")
    return np.sqrt(np.sum(a.reshape(a.shape[0], -1) ** 2, axis=1))


def _check_time(name: str, t_s: np.ndarray, k: int) -> np.ndarray:
    t = np.asarray(t_s, dtype=float)
    if t.shape != (k,):
        raise ConfigError(f"{name}: t_s must have shape ({k},) to match the signal, got {t.shape}")
    if k > 1 and np.any(np.diff(t) < 0.0):
        raise ConfigError(f"{name}: t_s must be non-decreasing")
    return t


def l2_norm(signal: np.ndarray, t_s: np.ndarray) -> float:
    """Truncated L2 norm sqrt(int_{t_0}^{t_{K-1}} ||s(t)||^2 dt) of a zero-order-held signal.

    Sample k is taken to hold over [t_k, t_{k+1}) (what a sampled controller applies), so the
    integral is the left rectangle rule ``sum_{k < K-1} ||s_k||^2 (t_{k+1} - t_k)``; the last sample
    starts an interval outside the record and does not count. Non-uniform steps are fine.

    Args:
        signal: (K, ...) samples; the norm at each sample is taken over all other axes
            (e.g. What_dot stacked over followers).
        t_s: (K,) non-decreasing sample times, s.

    Returns:
        The norm, in the signal's unit times sqrt(s); 0.0 for K < 2.
    """
    a = np.asarray(signal, dtype=float)
    t = _check_time("l2_norm", t_s, a.shape[0] if a.ndim else -1)
    if a.shape[0] < 2:
        return 0.0
    sq = np.sum(a.reshape(a.shape[0], -1) ** 2, axis=1)
    return float(np.sqrt(np.sum(sq[:-1] * np.diff(t))))


def settle_time(z1_norm: np.ndarray, t_s: np.ndarray, threshold: float) -> float:
    """First sample time from which the signal stays strictly below ``threshold`` to the end.

    Args:
        z1_norm: (K,) signal, e.g. ``norm_per_sample(z1)``; NaN counts as not settled.
        t_s: (K,) non-decreasing sample times, s.
        threshold: level in the signal's unit.

    Returns:
        The settling time, s: ``t_s[0]`` if the signal is below throughout, ``inf`` if its last
        sample is not below (never settles, or K == 0).
    """
    z = np.asarray(z1_norm, dtype=float)
    if z.ndim != 1:
        raise ConfigError(f"settle_time: z1_norm must have shape (K,), got {z.shape}")
    t = _check_time("settle_time", t_s, z.shape[0])
    above = np.flatnonzero(~(z < threshold))
    if z.size == 0 or (above.size and above[-1] == z.size - 1):
        return float("inf")
    return float(t[0] if above.size == 0 else t[above[-1] + 1])


def total_variation(x: np.ndarray) -> float:
    """Total variation sum_k |x_{k+1} - x_k| of a sampled scalar signal (K,), in its unit (0 for K < 2).

    Of ||tau(t)|| over a window it measures how much the command's size goes up and down (Fig. 7's
    "oscillations"), the initial rise or fall included: a monotone signal scores |x_end - x_0|.
    """
    a = np.asarray(x, dtype=float)
    if a.ndim != 1:
        raise ConfigError(f"total_variation: x must have shape (K,), got {a.shape}")
    return float(np.sum(np.abs(np.diff(a)))) if a.size > 1 else 0.0


def turning_points(x: np.ndarray, band: float) -> int:
    """How many times a sampled scalar signal reverses by at least ``band`` (a hysteresis count of extrema).

    Starting from the first sample, the signal's running maximum (or minimum) since the last reversal is
    tracked; a reversal is counted when the signal falls ``band`` below that maximum (or rises ``band`` above
    that minimum), and the tracking then goes the other way. So a sign change of dx/dt counts only when the
    swing around it is at least ``band``: ripple smaller than the band is ignored, and each full oscillation
    of amplitude > band / 2 counts twice (one peak, one trough). The first sample starts the count as an
    extremum: the first move of at least ``band`` sets the direction and is not itself a turn (so a signal
    that starts at its peak, as ||tau|| with nu_d(0) = 0 does, and falls, has no turn there). A monotone
    signal scores 0.

    Args:
        x: (K,) samples (NaN samples are skipped).
        band: the smallest swing that counts, in the signal's unit, > 0.

    Returns:
        The number of reversals.
    """
    a = np.asarray(x, dtype=float)
    if a.ndim != 1:
        raise ConfigError(f"turning_points: x must have shape (K,), got {a.shape}")
    if not (band > 0.0 and np.isfinite(band)):
        raise ConfigError(f"turning_points: band must be a finite number > 0, got {band!r}")
    a = a[np.isfinite(a)]
    if a.size < 2:
        return 0
    count, direction = 0, 0  # +1: rising (tracking a maximum), -1: falling, 0: not yet known
    hi = lo = float(a[0])
    for v in a[1:].tolist():
        if direction >= 0:
            if v > hi:
                hi = v
            elif hi - v >= band:
                count += direction == 1
                direction, lo = -1, v
                continue
        if direction <= 0:
            if v < lo:
                lo = v
            elif v - lo >= band:
                count += direction == -1
                direction, hi = 1, v
    return count


def rms(x: np.ndarray, axis: int | tuple[int, ...] | None = None) -> np.ndarray | float:
    """Root mean square sqrt(mean(x^2)) along ``axis`` (all axes when None)."""
    a = np.asarray(x, dtype=float)
    out = np.sqrt(np.mean(a * a, axis=axis))
    return float(out) if np.ndim(out) == 0 else out


def target_error(eta: np.ndarray, target_eta: np.ndarray) -> np.ndarray:
    """Planar distance ||[x, y] - [x_d, y_d]|| of each follower from its target.

    Args:
        eta: (K, M, 3) follower poses, m and rad.
        target_eta: (K, M, 3) targets (e.g. ``Graph.targets`` of the leaders' poses).

    Returns:
        (K, M) distances, m.
    """
    e, d = np.asarray(eta, dtype=float), np.asarray(target_eta, dtype=float)
    if e.shape[-1] != DOF or d.shape[-1] != DOF:
        raise ConfigError(f"target_error: poses must end with {DOF} (x, y, psi), got {e.shape} and {d.shape}")
    return np.hypot(e[..., 0] - d[..., 0], e[..., 1] - d[..., 1])


def heading_error(eta: np.ndarray, target_eta: np.ndarray) -> np.ndarray:
    """Yaw error psi - psi_d wrapped to (-pi, pi], rad, shape (K, M) for (K, M, 3) poses."""
    e, d = np.asarray(eta, dtype=float), np.asarray(target_eta, dtype=float)
    return wrap_angle(e[..., 2] - d[..., 2])


def hull_polygon(vertices: np.ndarray) -> np.ndarray:
    """The convex hull of (L, 2) planar points as a closed ring (n + 1, 2), counter-clockwise, for drawing.

    Non-finite rows are dropped. Fewer than three points, or collinear ones (for which Qhull has no 2-D hull),
    give the segment between the two extreme points, closed; no points give an empty (0, 2) array.
    """
    v = np.asarray(vertices, dtype=float).reshape(-1, 2)
    v = v[np.isfinite(v).all(axis=1)]
    if len(v) == 0:
        return np.zeros((0, 2))
    if len(v) == 1:
        return np.vstack([v, v])
    # imported here: only drawing needs it, and scipy.spatial costs 0.2 s to import
    from scipy.spatial import ConvexHull, QhullError

    try:
        ring = v[ConvexHull(v).vertices]
    except (QhullError, ValueError):  # < 3 points, or all on a line: the segment between the extremes
        d = v - v.mean(axis=0)
        axis = np.linalg.svd(d, full_matrices=False)[2][0]
        proj = d @ axis
        ring = v[[int(np.argmin(proj)), int(np.argmax(proj))]]
    return np.vstack([ring, ring[:1]])


def hull_polygons(vertices: np.ndarray) -> np.ndarray:
    """hull_polygon for every sample at once: (K, L, 2) -> (K, L + 1, 2) closed rings of equal length.

    Rings with fewer than L hull vertices are padded by repeating their closing point (which draws nothing
    extra). Three leaders (the paper's case) are handled without Qhull: a triangle is its own hull, put in
    counter-clockwise order.
    """
    v = np.asarray(vertices, dtype=float)
    k, n = v.shape[0], v.shape[1]
    out = np.empty((k, n + 1, 2))
    if n == 3 and np.isfinite(v).all():
        a, b, c = v[:, 0], v[:, 1], v[:, 2]
        cw = ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])) < 0
        out[:, :3] = v
        out[cw, 1], out[cw, 2] = v[cw, 2], v[cw, 1]
        out[:, 3] = v[:, 0]
        return out
    for j in range(k):
        ring = hull_polygon(v[j])
        if len(ring) == 0:
            out[j] = np.nan
            continue
        out[j, : len(ring)] = ring
        out[j, len(ring):] = ring[-1]
    return out


# ---------------------------------------------------------------------------------------------- thrusters
def thruster_axis_speed(nu: np.ndarray, position_m: np.ndarray, angle_rad: np.ndarray) -> np.ndarray:
    """Speed through the water of each thruster's point along its thrust axis (still water), m/s.

    The point (x, y) of a body moving with nu = [u, v, r] moves at (u - r y, v + r x) in the body frame; its
    component along the axis (cos a, sin a) is what the thrust does work against.

    Args:
        nu: (K, M, 3) body velocities.
        position_m: (M, n, 2) thruster positions; angle_rad: (M, n) their directions.

    Returns:
        (K, M, n).
    """
    u, v, r = (np.asarray(nu, dtype=float)[..., a, None] for a in range(3))
    x, y = position_m[None, ..., 0], position_m[None, ..., 1]
    return (u - r * y) * np.cos(angle_rad)[None] + (v + r * x) * np.sin(angle_rad)[None]


def thrust_energy(thrust_N: np.ndarray, axis_speed: np.ndarray, t_s: np.ndarray) -> float:
    """Sum over thrusters of int |T(t) v_axis(t)| dt, J: the mechanical work of the thrust (the thrusters' energy),
    left rectangle rule over the zero-order-held samples (as l2_norm). 0.0 for K < 2."""
    p = np.abs(np.asarray(thrust_N, dtype=float) * axis_speed)
    t = _check_time("thrust_energy", t_s, p.shape[0])
    if p.shape[0] < 2:
        return 0.0
    per_sample = p.reshape(p.shape[0], -1).sum(axis=1)
    return float(np.sum(per_sample[:-1] * np.diff(t)))


def saturation_fraction(saturated: np.ndarray, present: np.ndarray) -> tuple[float, np.ndarray]:
    """Fraction of the samples in which the allocation clipped each thruster, and over all thrusters.

    Args:
        saturated: (K, M, n) 1.0 where clipped.
        present: (M, n) bool, the real thrusters (not padding).

    Returns:
        (overall over the real thrusters, (M, n) per thruster; NaN for padding).
    """
    s = np.asarray(saturated, dtype=float)
    per = np.where(present, s.mean(axis=0), np.nan)
    return float(s[:, present].mean()) if present.any() else 0.0, per
