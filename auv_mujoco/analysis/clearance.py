"""Hull-to-hull clearance: the signed distance between planar elliptic hulls, and each follower's clearance to
the nearest other vehicle at every recorded sample (docs/bodies.md).

**Signed distance.** For two convex sets A and B, let C = A - B (the Minkowski difference) and h_C its support
function. The signed distance is

    sd(A, B) = -min_{|n| = 1} h_C(n) = max_{|n| = 1} ( min_{q in B} n.q - max_{p in A} n.p ),

the widest gap between the two sets along any direction. When they are disjoint it is their Euclidean
distance (the origin lies outside C at that distance, and the nearest point gives the minimising n); when they
overlap it is minus the **penetration depth**, the length of the shortest translation of one hull that
separates it from the other (the origin then lies inside C, and min h_C is its distance to C's boundary). It is
zero when they touch and continuous across touching.

For an ellipse centred at c with semi-axes (a, b) along the directions of its heading psi and psi + pi / 2,
h(n) = n.c + s(theta - psi) with s(phi) = sqrt(a^2 cos^2 phi + b^2 sin^2 phi), n = (cos theta, sin theta). So

    g(theta) = h_C(n(theta)) = n.(c1 - c2) + s1(theta - psi1) + s2(theta - psi2),  sd = -min_theta g.

**Error bound.** g is the support function of a convex set with a smooth boundary, so g'' + g = rho, the
radius of curvature of C's boundary where its normal is n; rho = rho1 + rho2 >= b1^2 / a1 + b2^2 / a2 (an
ellipse's smallest radius of curvature is b^2 / a, a >= b) and g <= |c1 - c2| + a1 + a2, so g'' >= -m with
m = max(0, |c1 - c2| + a1 + a2 - b1^2 / a1 - b2^2 / a2). On a cell |theta - theta_k| <= h, Taylor's theorem gives

    g(theta) >= g(theta_k) - |g'(theta_k)| h - m h^2 / 2,

a certified lower bound of g on the cell. Where g is below rho_min = b1^2 / a1 + b2^2 / a2, g'' = rho - g > 0:
around the best point theta* found (a Newton step from the best cell), on the interval where the bound
g <= g* + |g'*| w + G w^2 / 2 (G >= g'', see :class:`_Star`) stays below rho_min, g is convex and lies above
its tangent at theta*; the cells inside that interval are bounded by it. That covers the minimum of every
pair apart or overlapping by less than rho_min (0.125 m for two 2 m x 0.5 m hulls) in one or two levels.

The search is a branch and bound on theta: 8 cells cover the circle, the upper bound U (the smallest g
evaluated, tightened by Newton steps) is kept per pair, every cell whose lower bound is below U - tol is split
in four, the others are dropped (the minimum cannot be in them by more than tol), until no cell is left. Then
min g lies in [U - tol, U], so the returned -U is at most ``tol_m`` below the true signed distance and never
above it: a clearance is never overstated. ``tests/test_clearance.py`` checks it against hand-computed pairs,
densely sampled boundaries and the shortest separating translation found by bisection.

**A follower's clearance** is the smallest signed distance to any other vehicle (followers and leaders). Its
pairs are first bounded in closed form (:func:`_minimise`): a pair whose lower bound is above the best upper
bound among the follower's pairs cannot be the smallest and is not solved, so in a dense fleet about one pair
per follower is. What makes that safe: each pair p of a follower gets a value r_p <= sd_p (any -U is a lower
bound), and r_p >= C - tol for the follower's clearance C, either because p was solved to tol (r_p >=
sd_p - tol >= C - tol) or because r_p >= H for an upper bound H of C (H: the smallest certified upper bound
of sd among the follower's pairs); then min_p r_p lies in [C - tol, C].

**The C kernel** (``auv_clearance_minimise`` and ``auv_clearance_dense`` in auv_mujoco/native/auv_native.c,
used whenever the native core loads: :func:`minimise_pairs`) runs the same cells, bounds and Newton steps pair
by pair, with the pruning per follower in order: its pairs sorted by the closed-form lower bound -g(theta_c)
of sd, each solved in turn (to tol, or until -U >= H, the branch and bound stopped early at the end of a
level) until the next pair's lower bound is at least H; H starts at the smallest closed-form upper bound of
the follower's pairs and drops to -L (L the pair's certified lower bound of min g) after each solve. Every
pair not solved has r_p = -g(theta_c) >= H, and every pair stopped early r_p = -U >= H at the time, so the
argument above holds. A pair shared by two followers stopped early for the first is solved again from the
start for the second when its r_p is below the second's H (the cells visited do not depend on where it
stops, so its U only drops: r_p only rises and stays >= the first's H). Up to DENSE_MAX vehicles it takes
every pair of each sample (no neighbour search); beyond, it solves the pairs the search below finds. Its
values agree with the numpy code's within tol, not bit for bit (tests/test_clearance_native.py).

Only pairs whose centres are within ``2 a_max + SEARCH_M`` are considered (a uniform grid of
cells of that size over a chunk of samples, :func:`grid_pairs`): a pair further apart has a signed distance above
SEARCH_M (each hull lies in the disc of its larger semi-axis). For a follower with none of its pairs within
SEARCH_M the search is repeated with twice the radius until it finds a vehicle (:func:`grid_neighbours`); then
any vehicle nearer than that one has its centre within its clearance + a_i + a_max, and the search goes on
until that lies within the radius.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["DENSE_MAX", "SEARCH_M", "TOL_M", "clearance_record", "collisions", "signed_distance"]

TOL_M = 1e-4
"""The error bound of every signed distance the clearance reports, m: the value is within TOL_M below the
true signed distance (never above it). 0.1 mm is 1/5000 of the 0.5 m beam; each tenfold tightening costs about
one more level of cells for the deep overlaps."""

SEARCH_M = 0.5
"""The clearance beyond which the neighbour search of the first pass stops looking, m (larger clearances are
found exactly by a second pass)."""

DENSE_MAX = 16
"""Up to this many vehicles, the C kernel takes every pair of each sample (no neighbour search)."""

_N0 = 8
"""Cells covering the circle of directions at the start of the branch and bound."""
_MAX_LEVELS = 24
"""Splits of a cell at most (its half width then pi / 8 / 4^24, far below any tolerance that matters)."""


def _terms(ct: np.ndarray, st: np.ndarray, p: dict[str, np.ndarray], idx: np.ndarray | slice
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """g, g' and g'' at the direction (cos theta, sin theta) = (ct, st) for the pairs ``idx``.

    With phi = theta - psi (cos phi, sin phi by the angle-difference formulas), each ellipse adds its support
    s = sqrt(a^2 cos^2 phi + b^2 sin^2 phi), s' = (b^2 - a^2) sin phi cos phi / s and its radius of curvature
    a^2 b^2 / s^3; g'' = rho1 + rho2 - g."""
    g = ct * p["dx"][idx] + st * p["dy"][idx]
    g1 = ct * p["dy"][idx] - st * p["dx"][idx]
    rho = 0.0
    for e in ("1", "2"):
        cp, sp = p["cp" + e][idx], p["sp" + e][idx]
        a2, b2 = p["aa" + e][idx], p["bb" + e][idx]
        c = ct * cp + st * sp
        s = st * cp - ct * sp
        sup = np.sqrt(a2 * c * c + b2 * s * s)
        g = g + sup
        g1 = g1 + (b2 - a2) * s * c / sup
        rho = rho + a2 * b2 / (sup * sup * sup)
    return g, g1, rho - g


def signed_distance(c1: np.ndarray, psi1: np.ndarray, ab1: np.ndarray, c2: np.ndarray, psi2: np.ndarray,
                    ab2: np.ndarray, *, tol_m: float = TOL_M, with_bound: bool = False,
                    native: bool | None = None) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """The signed distance between pairs of ellipses, m: the distance when apart, minus the penetration depth
    when overlapping (module docstring), within ``tol_m`` below the true value.

    Args:
        c1, c2: (P, 2) centres, m.
        psi1, psi2: (P,) headings (the direction of each first semi-axis), rad.
        ab1, ab2: (P, 2) semi-axes [a along the heading, b across it], m, > 0.
        tol_m: the error bound, m, > 0.
        with_bound: also return each pair's certified bound (<= tol_m).
        native: the implementation (:func:`minimise_pairs`).

    Returns:
        (P,) signed distances (and (P,) bounds: the true value lies in [sd, sd + bound]).
    """
    n = np.asarray(c1).shape[0]
    upper, lower = minimise_pairs(c1, psi1, ab1, c2, psi2, ab2, np.arange(n), np.full(n, n), n, tol_m,
                                  native=native)
    return (-upper, np.maximum(upper - lower, 0.0)) if with_bound else -upper


def native_kernel() -> object | None:
    """The loaded native core whose ``auv_clearance_minimise`` runs the branch and bound, or None (then the numpy
    code below runs). It is used whenever it loads, whatever AUV_MUJOCO_NATIVE says: the clearance is computed
    from the record after the loop, so the native and the reference loop paths get the same numbers."""
    from auv_mujoco.native.loader import NativeUnavailable, load

    try:
        return load()
    except NativeUnavailable:
        return None


def minimise_pairs(c1: np.ndarray, psi1: np.ndarray, ab1: np.ndarray, c2: np.ndarray, psi2: np.ndarray,
                   ab2: np.ndarray, owner1: np.ndarray, owner2: np.ndarray, n_owner: int, tol_m: float, *,
                   native: bool | None = None) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_minimise` of the pairs (c1, psi1, ab1) - (c2, psi2, ab2): by the C kernel when the native core
    loads (``native`` None) or when ``native`` is True, by numpy otherwise. Both return upper bounds U of min g
    whose smallest per owner is within ``tol_m`` of the smallest min g (module docstring); the two may differ by
    up to ``tol_m``, and where they prune differently, in the U of a pair that cannot hold its owner's clearance.

    Raises:
        RuntimeError: ``native`` is True and the native core does not load, or it ran out of memory.
    """
    core = native_kernel() if native is not False else None
    if native and core is None:
        raise RuntimeError("the native core is not available for the clearance")
    if core is None:
        return _minimise(_pairs(c1, psi1, ab1, c2, psi2, ab2), np.asarray(owner1), np.asarray(owner2), n_owner,
                         tol_m)
    n = np.asarray(c1).shape[0]
    arr = [np.ascontiguousarray(x, dtype=np.float64).reshape(shape) for x, shape in
           ((c1, (n, 2)), (psi1, (n,)), (ab1, (n, 2)), (c2, (n, 2)), (psi2, (n,)), (ab2, (n, 2)))]
    own = [np.ascontiguousarray(o, dtype=np.int64).reshape(n) for o in (owner1, owner2)]
    upper, lower = np.empty(n), np.empty(n)
    ffi = core.ffi
    rc = core.lib.auv_clearance_minimise(
        n, *(ffi.cast("const double *", a.ctypes.data) for a in arr),
        *(ffi.cast("const long long *", o.ctypes.data) for o in own), int(n_owner), float(tol_m),
        ffi.cast("double *", upper.ctypes.data), ffi.cast("double *", lower.ctypes.data))
    if rc != 0:
        raise RuntimeError("auv_clearance_minimise ran out of memory")
    return upper, lower


def _pairs(c1: np.ndarray, psi1: np.ndarray, ab1: np.ndarray, c2: np.ndarray, psi2: np.ndarray,
           ab2: np.ndarray) -> dict[str, np.ndarray]:
    """The per-pair numbers g is made of: the centre offset, cos and sin of each heading, the squared
    semi-axes, the larger and smaller semi-axes."""
    c1, c2 = np.asarray(c1, dtype=float), np.asarray(c2, dtype=float)
    ab1, ab2 = np.asarray(ab1, dtype=float), np.asarray(ab2, dtype=float)
    n = c1.shape[0]
    psi1 = np.asarray(psi1, dtype=float).reshape(n)
    psi2 = np.asarray(psi2, dtype=float).reshape(n)
    return {"dx": c1[:, 0] - c2[:, 0], "dy": c1[:, 1] - c2[:, 1],
            "cp1": np.cos(psi1), "sp1": np.sin(psi1), "cp2": np.cos(psi2), "sp2": np.sin(psi2),
            "aa1": ab1[:, 0] ** 2, "bb1": ab1[:, 1] ** 2, "aa2": ab2[:, 0] ** 2, "bb2": ab2[:, 1] ** 2,
            "big1": ab1.max(axis=1), "small1": ab1.min(axis=1), "big2": ab2.max(axis=1),
            "small2": ab2.min(axis=1)}


def _minimise(p: dict[str, np.ndarray], owner1: np.ndarray, owner2: np.ndarray, n_owner: int, tol_m: float
              ) -> tuple[np.ndarray, np.ndarray]:
    """min_theta g per pair whose signed distance may be its owner's clearance: (P,) upper bounds U >= min g
    (so -U <= sd) and (P,) lower bounds.

    Each pair belongs to one or two owners (``owner1``, ``owner2``; the index ``n_owner`` is nobody), and an
    owner's clearance is the smallest signed distance of its pairs. Each pair is first bounded in closed form:
    sd >= -g(theta_c), the gap along the line of the centres (theta_c from centre 1 towards centre 2), and
    sd <= min(|d| - b1 - b2, max(|d| - r1 - r2, 0)): the hulls contain their inscribed discs (radius b, the
    smaller semi-axis), and r1, r2 are where the line of the centres crosses each boundary (their gap bounds the
    distance when positive; when not, the hulls share a point of that line and sd <= 0). A pair whose lower
    bound is at least the smallest upper bound of each of its owners' pairs cannot be smaller than that owner's
    clearance: it keeps U = g(theta_c). Every other pair is solved to ``tol_m`` (the cells of the module
    docstring). So -U never exceeds a pair's sd, and the smallest -U of an owner's pairs is within ``tol_m``
    below its clearance.
    """
    n = len(owner1)
    lower = np.full(n, np.inf)
    if n == 0:
        return lower, lower.copy()
    d = np.hypot(p["dx"], p["dy"])
    safe = np.where(d > 0.0, d, 1.0)
    ct, st = np.where(d > 0.0, -p["dx"] / safe, 1.0), np.where(d > 0.0, -p["dy"] / safe, 0.0)
    upper, _, _ = _terms(ct, st, p, slice(None))  # g(theta_c)
    radial = 0.0
    for e in ("1", "2"):
        c = ct * p["cp" + e] + st * p["sp" + e]
        s = st * p["cp" + e] - ct * p["sp" + e]
        radial = radial + np.sqrt(p["aa" + e] * p["bb" + e] / (p["bb" + e] * c * c + p["aa" + e] * s * s))
    sd_high = np.minimum(d - p["small1"] - p["small2"], np.maximum(d - radial, 0.0))
    lower0 = -sd_high
    m = np.maximum(0.0, d + p["big1"] + p["big2"] - p["small1"] ** 2 / p["big1"] - p["small2"] ** 2 / p["big2"])

    high = np.full(n_owner + 1, np.inf)  # each owner's smallest upper bound of a pair's sd
    np.minimum.at(high, owner1, sd_high)
    np.minimum.at(high, owner2, sd_high)
    high[n_owner] = -np.inf
    live = np.flatnonzero((-upper < np.maximum(high[owner1], high[owner2])) & (upper - lower0 > tol_m))
    dead = np.setdiff1d(np.arange(n), live, assume_unique=True)
    lower[dead] = lower0[dead]
    if live.size == 0:
        return upper, lower
    high_dead = np.full(n_owner + 1, np.inf)  # each owner's best upper bound of sd from the pairs set aside
    np.minimum.at(high_dead, owner1[dead], -lower0[dead])
    np.minimum.at(high_dead, owner2[dead], -lower0[dead])
    high_dead[n_owner] = -np.inf
    o1, o2 = owner1[live], owner2[live]

    # level 0: _N0 cells of half width h on a regular grid (its cos and sin are constants)
    h = math.pi / _N0
    theta0 = (np.arange(_N0) + 0.5) * (2.0 * h)
    sub = {k: v[live, None] for k, v in p.items()}
    g, g1, g2 = _terms(np.cos(theta0), np.sin(theta0), sub, slice(None))
    best = np.argmin(g, axis=1)
    rows = np.arange(live.size)
    upper[live] = np.minimum(upper[live], g[rows, best])
    rho_min = p["small1"] ** 2 / p["big1"] + p["small2"] ** 2 / p["big2"]
    g2_max = p["big1"] ** 2 / p["small1"] + p["big2"] ** 2 / p["small2"] + d + p["big1"] + p["big2"]
    star = _Star(n)
    star.update(live, *_newton(theta0[best], g1[rows, best], g2[rows, best], h, live, p, upper), rho_min, g2_max)
    pair = np.repeat(live, _N0)
    theta = np.tile(theta0, live.size)
    g, g1 = g.ravel(), g1.ravel()
    for level in range(_MAX_LEVELS + 1):
        if level:
            g, g1, g2 = _terms(np.cos(theta), np.sin(theta), p, pair)
            np.minimum.at(upper, pair, g)
            b = _group_argmin(g, pair)
            star.update(pair[b], *_newton(theta[b], g1[b], g2[b], h, pair[b], p, upper), rho_min, g2_max)
        cell_lb = g - np.abs(g1) * h - 0.5 * m[pair] * h * h
        near = np.abs(np.remainder(theta - star.theta[pair] + math.pi, 2.0 * math.pi) - math.pi) + h
        convex = near <= star.width[pair]
        cell_lb = np.where(convex, np.maximum(cell_lb, star.lower[pair]), cell_lb)
        # a pair whose sd is surely not below the best upper bound of each of its owners is done
        pair_lb = lower[live]
        np.minimum.at(pair_lb, np.searchsorted(live, pair), cell_lb)
        high = high_dead.copy()
        np.minimum.at(high, o1, -pair_lb)
        np.minimum.at(high, o2, -pair_lb)
        high[n_owner] = -np.inf
        matters = np.zeros(n, dtype=bool)
        matters[live] = -upper[live] < np.maximum(high[o1], high[o2])
        keep = (cell_lb < upper[pair] - tol_m) & matters[pair]
        if level == _MAX_LEVELS:
            keep[:] = False
        drop = ~keep
        np.minimum.at(lower, pair[drop], cell_lb[drop])
        if not keep.any():
            break
        pair, theta, h = np.repeat(pair[keep], 4), _split(theta[keep], h), h / 4.0
    return upper, lower


class _Star:
    """Per pair, the lowest point theta* of g that Newton reached and the interval around it on which g is
    convex: with g'' <= G (G = the largest radius of curvature of C plus |d| + a1 + a2, a bound of -g),
    g <= g* + |g'*| w + G w^2 / 2 there, and where that stays <= rho_min, g'' = rho - g >= 0. So on
    |theta - theta*| <= width, g >= g* - |g'*| width (the tangent at theta*): the lower bound ``lower``."""

    def __init__(self, n: int) -> None:
        self.theta = np.zeros(n)
        self.g = np.full(n, np.inf)
        self.width = np.full(n, -1.0)
        self.lower = np.full(n, -np.inf)

    def update(self, idx: np.ndarray, t: np.ndarray, gv: np.ndarray, d1: np.ndarray, rho_min: np.ndarray,
               g2_max: np.ndarray) -> None:
        better = gv < self.g[idx]
        idx, t, gv, d1 = idx[better], t[better], gv[better], np.abs(d1[better])
        big = g2_max[idx]
        slack = rho_min[idx] - gv
        width = np.where(slack > 0.0, (np.sqrt(d1 * d1 + 2.0 * big * np.maximum(slack, 0.0)) - d1) / big, -1.0)
        self.theta[idx], self.g[idx], self.width[idx] = t, gv, width
        self.lower[idx] = np.where(width >= 0.0, gv - d1 * width, -np.inf)


def _group_argmin(x: np.ndarray, group: np.ndarray) -> np.ndarray:
    """The index of the first minimum of x in each group present (groups sorted, ascending)."""
    starts = np.flatnonzero(np.r_[True, group[1:] != group[:-1]])
    mins = np.minimum.reduceat(x, starts)
    hit = np.flatnonzero(x == np.repeat(mins, np.diff(np.r_[starts, len(x)])))
    first = np.r_[True, group[hit[1:]] != group[hit[:-1]]]
    return hit[first]


def _split(theta: np.ndarray, h: float) -> np.ndarray:
    """The centres of the four quarters of each cell [theta - h, theta + h], cell by cell."""
    return (theta[:, None] + np.array([-0.75, -0.25, 0.25, 0.75]) * h).ravel()


def _newton(t0: np.ndarray, d1: np.ndarray, d2: np.ndarray, h: float, idx: np.ndarray,
            p: dict[str, np.ndarray], upper: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Tighten ``upper`` (in place) by two Newton steps on g from each pair's best cell centre t0 (with g' = d1,
    g'' = d2 there), kept within that cell (every value it takes is a value of g, so it stays an upper bound
    of min g); returns the last point, g and g' there."""
    t = t0
    for _ in range(2):
        step = np.where(d2 > 0.0, -d1 / np.where(d2 > 0.0, d2, 1.0), 0.0)
        t = np.clip(t + step, t0 - h, t0 + h)
        gv, d1, d2 = _terms(np.cos(t), np.sin(t), p, idx)
        np.minimum.at(upper, idx, gv)
    return t, gv, d1


def clearance_record(eta: np.ndarray, leaders_eta: np.ndarray, semi_followers: np.ndarray,
                     semi_leaders: np.ndarray, *, tol_m: float = TOL_M, chunk_points: int = 1 << 13,
                     native: bool | None = None) -> np.ndarray:
    """Each follower's clearance at every sample: its smallest signed hull distance to any other vehicle, m.

    Args:
        eta: (K, M, 3) follower poses [x, y, psi], m and rad.
        leaders_eta: (K, L, 3) leader poses.
        semi_followers: (M, 2) follower hull semi-axes [along body x, along body y], m.
        semi_leaders: (L, 2) leader hull semi-axes, m.
        tol_m: the error bound of each value, m (it is within tol_m below the true clearance).
        chunk_points: about how many vehicle poses are searched at once (samples are taken in chunks).
        native: the implementation of the branch and bound (:func:`minimise_pairs`): None the C kernel when the
            native core loads, else numpy; True the C kernel; False numpy.

    Returns:
        (K, M) clearances, m (negative: minus the penetration depth of the deepest overlap). NaN where the
        follower's pose is not finite; +inf when there is no other vehicle.
    """
    eta = np.asarray(eta, dtype=float)
    lead = np.asarray(leaders_eta, dtype=float)
    k, m = eta.shape[:2]
    nl = lead.shape[1]
    out = np.full((k, m), np.inf)
    if k == 0:
        return out
    semi = np.concatenate((np.asarray(semi_followers, dtype=float).reshape(m, 2),
                           np.asarray(semi_leaders, dtype=float).reshape(nl, 2)))
    core = native_kernel() if native is not False else None
    if native and core is None:
        raise RuntimeError("the native core is not available for the clearance")
    if core is not None and m + nl <= DENSE_MAX:
        out = _dense_native(core, np.concatenate((eta, lead), axis=1), m, semi, tol_m)
        out[~np.isfinite(eta).all(axis=2)] = np.nan
        return out
    per = max(1, chunk_points // (m + nl))
    for s0 in range(0, k, per):
        poses = np.concatenate((eta[s0:s0 + per], lead[s0:s0 + per]), axis=1)  # (B, N, 3)
        out[s0:s0 + per] = _chunk_clearance(poses, m, semi, tol_m, native)
    out[~np.isfinite(eta).all(axis=2)] = np.nan
    return out


def _dense_native(core: object, poses: np.ndarray, m: int, semi: np.ndarray, tol_m: float) -> np.ndarray:
    """clearance_record by the C kernel over every pair of vehicles of each sample; poses (K, N, 3) followers
    first."""
    k, n = poses.shape[:2]
    poses = np.ascontiguousarray(poses, dtype=np.float64)
    semi = np.ascontiguousarray(semi, dtype=np.float64)
    out = np.empty((k, m))
    ffi = core.ffi
    rc = core.lib.auv_clearance_dense(k, n, m, ffi.cast("const double *", poses.ctypes.data),
                                      ffi.cast("const double *", semi.ctypes.data), float(tol_m),
                                      ffi.cast("double *", out.ctypes.data))
    if rc != 0:
        raise RuntimeError("auv_clearance_dense ran out of memory")
    return out


def _chunk_clearance(poses: np.ndarray, m: int, semi: np.ndarray, tol_m: float, native: bool | None
                     ) -> np.ndarray:
    """clearance_record for the samples of one chunk; poses (B, N, 3) followers first."""
    b, n = poses.shape[:2]
    out = np.full(b * m, np.inf)
    flat = poses.reshape(b * n, 3)
    rows = np.flatnonzero(np.isfinite(flat).all(axis=1))
    if rows.size < 2:
        return out.reshape(b, m)
    vid = np.tile(np.arange(n), b)  # the vehicle of each flat row
    a_max = float(semi.max())
    i, j = grid_pairs(flat[rows, :2], rows // n, 2.0 * a_max + SEARCH_M)
    _owner_minimum(flat, rows[i], rows[j], vid, n, m, semi, tol_m, out, both=True, native=native)

    # followers with no vehicle within SEARCH_M: search again, doubling the radius until a vehicle is found; then
    # every vehicle whose centre is within (that clearance + a_i + a_max) may be nearer, and is solved too
    fol = rows[vid[rows] < m]
    lone = fol[~(out[_owner(fol, vid, n, m)] <= SEARCH_M)]
    radius = 2.0 * (2.0 * a_max + SEARCH_M)
    while lone.size:
        qi, pj = grid_neighbours(flat[lone, :2], lone // n, flat[rows, :2], rows // n, radius)
        ii, jj = lone[qi], rows[pj]
        sel = ii != jj
        _owner_minimum(flat, ii[sel], jj[sel], vid, n, m, semi, tol_m, out, both=False, native=native)
        found = np.isfinite(out[_owner(lone, vid, n, m)])
        reach = out[_owner(lone, vid, n, m)] + tol_m + semi[vid[lone]].max(axis=1) + a_max
        done = found & (reach <= radius)
        alone = ~found & (radius > 4.0 * _spread(flat[rows, :2]) + 4.0 * a_max)  # no other vehicle at all
        lone = lone[~done & ~alone]
        radius *= 2.0
    return out.reshape(b, m)


def _spread(xy: np.ndarray) -> float:
    """The larger side of the points' bounding box, m."""
    return float(np.max(xy.max(axis=0) - xy.min(axis=0)))


def grid_neighbours(q: np.ndarray, q_group: np.ndarray, xy: np.ndarray, group: np.ndarray, radius_m: float
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Every pair (query i, point j) of the same group at most ``radius_m`` apart, by a uniform grid of cells of
    that size (the points of the query's cell and of the eight around it); O(queries + points + pairs)."""
    lo = np.minimum(q.min(axis=0), xy.min(axis=0))
    cell_p = np.floor((xy - lo) / radius_m).astype(np.int64)
    cell_q = np.floor((q - lo) / radius_m).astype(np.int64)
    ny = int(max(cell_p[:, 1].max(), cell_q[:, 1].max())) + 3
    nx = int(max(cell_p[:, 0].max(), cell_q[:, 0].max())) + 3
    key = (group.astype(np.int64) * nx + cell_p[:, 0] + 1) * ny + cell_p[:, 1] + 1
    qkey = (q_group.astype(np.int64) * nx + cell_q[:, 0] + 1) * ny + cell_q[:, 1] + 1
    order = np.argsort(key, kind="stable")
    skey = key[order]
    out_i, out_j = [], []
    for dx in (-1, 0, 1):
        for dy in (-1, 0, 1):
            nkey = qkey + dx * ny + dy
            first = np.searchsorted(skey, nkey, side="left")
            count = np.searchsorted(skey, nkey, side="right") - first
            src, dst = _runs(first, count)
            if src.size:
                pj = order[dst]
                d = q[src] - xy[pj]
                near = d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] <= radius_m * radius_m
                out_i.append(src[near])
                out_j.append(pj[near])
    if not out_i:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    return np.concatenate(out_i), np.concatenate(out_j)


def _runs(first: np.ndarray, count: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For runs [first_s, first_s + count_s): the run of each element and its index."""
    total = int(count.sum())
    src = np.repeat(np.arange(len(first)), count)
    return src, np.repeat(first - np.cumsum(count) + count, count) + np.arange(total)


def grid_pairs(xy: np.ndarray, group: np.ndarray, radius_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Every pair (i, j), i < j, of points of the same group whose distance is at most ``radius_m``, by a uniform
    grid of cells of that size: each point is compared with the points of its own cell and of the four
    neighbouring cells that follow it (the other four are covered from their side), O(points + pairs).

    Args:
        xy: (P, 2) finite points, m.
        group: (P,) the group of each point (a sample: points of two groups never pair).
        radius_m: the largest distance of a pair, m, > 0.

    Returns:
        Two (Q,) index arrays into ``xy``.
    """
    cell = np.floor((xy - xy.min(axis=0)) / radius_m).astype(np.int64)
    ny = int(cell[:, 1].max()) + 3  # a free column on each side: a neighbour's key never wraps to another row
    nx = int(cell[:, 0].max()) + 3
    key = (group.astype(np.int64) * nx + cell[:, 0] + 1) * ny + cell[:, 1] + 1
    order = np.argsort(key, kind="stable")
    skey = key[order]
    out_i, out_j = [], []
    for dx, dy in ((0, 0), (0, 1), (1, -1), (1, 0), (1, 1)):
        nkey = skey + dx * ny + dy
        lo = np.searchsorted(skey, nkey, side="left")
        hi = np.searchsorted(skey, nkey, side="right")
        if dx == 0 and dy == 0:
            lo = np.arange(len(skey)) + 1  # the same cell: only the points after this one
            hi = np.maximum(hi, lo)
        src, dst = _runs(lo, hi - lo)
        if src.size == 0:
            continue
        pi, pj = order[src], order[dst]
        d = xy[pi] - xy[pj]
        near = d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] <= radius_m * radius_m
        out_i.append(pi[near])
        out_j.append(pj[near])
    if not out_i:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    return np.concatenate(out_i), np.concatenate(out_j)


def _owner(rows: np.ndarray, vid: np.ndarray, n: int, m: int) -> np.ndarray:
    """The index in the (B * M,) clearances of each flat row (of a follower)."""
    return (rows // n) * m + vid[rows]


def _owner_minimum(flat: np.ndarray, i: np.ndarray, j: np.ndarray, vid: np.ndarray, n: int, m: int,
                   semi: np.ndarray, tol_m: float, out: np.ndarray, *, both: bool, native: bool | None) -> None:
    """Lower ``out`` ((B * M,) clearances) by the signed distances of the pairs of flat rows (i, j) of the same
    sample: for row i's follower, and with ``both`` for row j's too (leader-leader pairs are skipped)."""
    vi, vj = vid[i], vid[j]
    use = (vi < m) | ((vj < m) & both)
    i, j, vi, vj = i[use], j[use], vi[use], vj[use]
    if i.size == 0:
        return
    nobody = len(out)
    o1 = np.where(vi < m, _owner(i, vid, n, m) if m else 0, nobody)
    o2 = np.where((vj < m) & both, _owner(j, vid, n, m), nobody)
    upper, _ = minimise_pairs(flat[i, :2], flat[i, 2], semi[vi], flat[j, :2], flat[j, 2], semi[vj], o1, o2, nobody,
                              tol_m, native=native)
    best = np.full(nobody + 1, np.inf)
    np.minimum.at(best, o1, -upper)
    np.minimum.at(best, o2, -upper)
    np.minimum(out, best[:nobody], out=out)


def collisions(clearance_m: np.ndarray, t_s: np.ndarray) -> dict[str, float | int | None]:
    """The contact metrics of a (K, M) clearance record: ``min_clearance_m`` (None without finite values),
    ``collision_count`` (the contacts begun: a follower's clearance going from >= 0, or the record's start,
    to < 0; a contact between two followers counts for each), and ``overlap_time_s`` (the time during which
    some pair overlaps: the samples with any clearance < 0, each held until the next sample; the last sample
    holds for nothing, as in auv_mujoco.analysis.metrics.l2_norm)."""
    c = np.asarray(clearance_m, dtype=float)
    t = np.asarray(t_s, dtype=float)
    finite = c[np.isfinite(c)]
    if c.ndim != 2 or c.shape[0] == 0:
        return {"min_clearance_m": None, "collision_count": 0, "overlap_time_s": 0.0}
    over = c < 0.0
    begun = over.copy()
    begun[1:] &= ~over[:-1]
    any_over = over.any(axis=1)
    dt = np.diff(t)
    return {
        "min_clearance_m": float(finite.min()) if finite.size else None,
        "collision_count": int(begun.sum()),
        "overlap_time_s": float(np.sum(dt[any_over[:-1]])) if len(t) > 1 else 0.0,
    }
