"""Metrics: hand-built cases with known answers and an independent reference for the hull distance."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.path import Path
from scipy.spatial import ConvexHull, QhullError

from auv_mujoco.analysis.metrics import (
    heading_error,
    hull_distance,
    is_inside_hull,
    l2_norm,
    norm_per_sample,
    rms,
    settle_time,
    target_error,
)
from auv_mujoco.errors import ConfigError

TRIANGLE = np.array([[0.0, 0.0], [4.0, 0.0], [0.0, 3.0]])


@pytest.mark.parametrize("order", [[0, 1, 2], [2, 1, 0], [1, 2, 0]], ids=["ccw", "cw", "rotated"])
def test_triangle_known_distances(order: list[int]) -> None:
    pts = np.array(
        [
            [2.0, -1.0],  # below edge (0,0)-(4,0): 1
            [5.0, -2.0],  # nearest is vertex (4,0): sqrt(5)
            [4.0, 3.0],  # beyond the hypotenuse 3x + 4y = 12: 12/5
            [-2.0, 1.0],  # left of edge x = 0: 2
            [-3.0, -4.0],  # nearest is vertex (0,0): 5
            [1.0, 1.0],  # inside
            [2.0, 0.0],  # on an edge
            [0.0, 3.0],  # on a vertex
        ]
    )
    d = hull_distance(pts[None], TRIANGLE[order][None])
    np.testing.assert_allclose(d[0], [1.0, np.sqrt(5.0), 2.4, 2.0, 5.0, 0.0, 0.0, 0.0], rtol=0, atol=1e-15)
    inside = is_inside_hull(pts[None], TRIANGLE[order][None])
    np.testing.assert_array_equal(inside[0], [False] * 5 + [True] * 3)


def test_degenerate_hulls() -> None:
    pts = np.array([[[3.0, 4.0], [0.0, 0.0], [1.0, 1.0], [5.0, 0.0], [1.0, 0.0]]])
    # L = 1: a point.
    np.testing.assert_allclose(hull_distance(pts, np.zeros((1, 1, 2))), [[5.0, 0.0, np.sqrt(2), 5.0, 1.0]])
    # L = 2: a segment from (0,0) to (2,0).
    seg = np.array([[[0.0, 0.0], [2.0, 0.0]]])
    np.testing.assert_allclose(hull_distance(pts, seg), [[np.hypot(1, 4), 0.0, 1.0, 3.0, 0.0]])
    # L = 2 repeated: a point again.
    np.testing.assert_allclose(hull_distance(pts, np.zeros((1, 2, 2))), [[5.0, 0.0, np.sqrt(2), 5.0, 1.0]])
    # L = 3 collinear (middle vertex listed last) = the segment (0,0)-(2,0).
    col = np.array([[[0.0, 0.0], [2.0, 0.0], [1.0, 0.0]]])
    np.testing.assert_allclose(hull_distance(pts, col), [[np.hypot(1, 4), 0.0, 1.0, 3.0, 0.0]])
    # L = 3 all equal: a point.
    expected = [[np.hypot(2, 3), np.sqrt(2), 0.0, np.hypot(4, 1), 1.0]]
    np.testing.assert_allclose(hull_distance(pts, np.ones((1, 3, 2))), expected)
    # L = 3 with two equal vertices: the segment (0,0)-(0,2).
    rep = np.array([[[0.0, 0.0], [0.0, 2.0], [0.0, 0.0]]])
    np.testing.assert_allclose(hull_distance(pts, rep), [[np.hypot(3, 2), 0.0, 1.0, 5.0, 1.0]])


def test_polygons_with_more_vertices() -> None:
    # A square listed in scrambled order, plus an interior vertex (L = 5): the hull is the square.
    square = np.array([[[2.0, 2.0], [0.0, 0.0], [1.0, 1.5], [2.0, 0.0], [0.0, 2.0]]])
    pts = np.array([[[1.0, 1.0], [3.0, 1.0], [3.0, 3.0], [1.0, -0.5], [0.1, 1.9], [2.0, 1.0]]])
    expected = [[0.0, 1.0, np.sqrt(2), 0.5, 0.0, 0.0]]
    np.testing.assert_allclose(hull_distance(pts, square), expected, atol=1e-15)


def test_broadcasting_and_batches() -> None:
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(10, 4, 2))
    hull = rng.normal(size=(10, 3, 2))
    full = hull_distance(pts, hull)
    assert full.shape == (10, 4)
    np.testing.assert_array_equal(full[3], hull_distance(pts[3], hull[3]))
    fixed = hull_distance(pts, hull[0])  # one hull for all samples
    np.testing.assert_array_equal(fixed[5], hull_distance(pts[5], hull[0]))


def test_nan_propagates_and_bad_shapes_refused() -> None:
    pts = np.array([[[np.nan, 0.0], [1.0, 1.0]]])
    d = hull_distance(pts, TRIANGLE[None])
    assert np.isnan(d[0, 0]) and d[0, 1] == 0.0
    assert not is_inside_hull(pts, TRIANGLE[None])[0, 0]
    with pytest.raises(ConfigError, match="points must have shape"):
        hull_distance(np.zeros((3, 4, 3)), TRIANGLE[None])
    with pytest.raises(ConfigError, match="hull_vertices must have shape"):
        hull_distance(np.zeros((3, 4, 2)), np.zeros((3, 0, 2)))


# ---------------------------------------------------------------- independent slow references
def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab, ap = b - a, p - a
    denom = float(ab @ ab)
    s = 0.0 if denom == 0.0 else min(max(float(ap @ ab) / denom, 0.0), 1.0)
    return float(np.linalg.norm(ap - s * ab))


def _reference_triangle(p: np.ndarray, tri: np.ndarray) -> float:
    """Barycentric coordinates by a 2x2 solve, then brute-force projection onto each edge."""
    lam12 = np.linalg.solve(np.column_stack([tri[1] - tri[0], tri[2] - tri[0]]), p - tri[0])
    lam = np.array([1.0 - lam12.sum(), *lam12])
    if np.all(lam >= -1e-12):
        return 0.0
    return min(_segment_distance(p, tri[i], tri[(i + 1) % 3]) for i in range(3))


def _reference_polygon(p: np.ndarray, verts: np.ndarray) -> float:
    """scipy's Qhull for the hull, matplotlib's point-in-polygon, distance to each hull edge."""
    ring = verts[ConvexHull(verts).vertices]
    if Path(ring).contains_point(p, radius=1e-9) or Path(ring[::-1]).contains_point(p, radius=1e-9):
        return 0.0
    return min(_segment_distance(p, ring[i], ring[(i + 1) % len(ring)]) for i in range(len(ring)))


def test_triangle_fast_path_against_barycentric_reference() -> None:
    rng = np.random.default_rng(42)
    k, m = 400, 5
    tri = rng.normal(size=(k, 3, 2)) * 10.0
    pts = rng.normal(size=(k, m, 2)) * 6.0
    d = hull_distance(pts, tri)
    ref = np.array([[_reference_triangle(pts[i, j], tri[i]) for j in range(m)] for i in range(k)])
    assert 0.1 < np.mean(ref == 0.0) < 0.9  # both inside and outside cases are exercised
    np.testing.assert_allclose(d, ref, rtol=0, atol=1e-9)


@pytest.mark.parametrize("n_vertices", [4, 5, 7])
def test_general_path_against_qhull_reference(n_vertices: int) -> None:
    rng = np.random.default_rng(n_vertices)
    k, m = 150, 4
    verts = rng.normal(size=(k, n_vertices, 2)) * 10.0
    pts = rng.normal(size=(k, m, 2)) * 6.0
    d = hull_distance(pts, verts)
    ref = np.array([[_reference_polygon(pts[i, j], verts[i]) for j in range(m)] for i in range(k)])
    assert 0.1 < np.mean(ref == 0.0) < 0.9
    np.testing.assert_allclose(d, ref, rtol=0, atol=1e-8)


def test_reference_rejects_collinear_which_ours_handles() -> None:
    col = np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 2.0], [3.0, 3.0]])
    with pytest.raises(QhullError):
        ConvexHull(col)
    pts = np.array([[[4.0, 4.0], [1.0, 0.0]]])
    np.testing.assert_allclose(hull_distance(pts, col[None]), [[np.sqrt(2), np.sqrt(0.5)]])


# ---------------------------------------------------------------- the other metrics
def test_norm_per_sample_stacks_followers() -> None:
    x = np.zeros((2, 5, 3))
    x[0, 0] = [3.0, 0.0, 0.0]
    x[0, 4] = [0.0, 4.0, 0.0]
    x[1, 2] = [0.0, 0.0, -2.0]
    np.testing.assert_allclose(norm_per_sample(x), [5.0, 2.0])


def test_l2_norm_rectangle_rule() -> None:
    t = np.linspace(0.0, 10.0, 1001)
    sig = np.full((t.size, 5, 3), 2.0)  # ||s|| = 2 sqrt(15) held over 10 s
    assert l2_norm(sig, t) == pytest.approx(np.sqrt(4.0 * 15.0 * 10.0), rel=1e-12)
    # Zero-order hold: each sample counts over the step that follows it; the last one not at all.
    t = np.array([0.0, 1.0, 3.0, 3.5])
    s = np.array([1.0, 2.0, 3.0, 100.0])
    assert l2_norm(s, t) == pytest.approx(np.sqrt(1.0 * 1.0 + 4.0 * 2.0 + 9.0 * 0.5), rel=1e-15)
    assert l2_norm(np.ones(1), np.zeros(1)) == 0.0
    with pytest.raises(ConfigError, match="non-decreasing"):
        l2_norm(s, t[::-1])
    with pytest.raises(ConfigError, match="shape"):
        l2_norm(s, t[:3])


def test_settle_time_cases() -> None:
    t = np.arange(6.0)
    assert settle_time(np.array([5.0, 3.0, 0.5, 0.2, 0.1, 0.1]), t, 1.0) == 2.0
    assert settle_time(np.array([5.0, 0.5, 2.0, 0.2, 0.1, 0.1]), t, 1.0) == 3.0  # re-crossing counts
    assert settle_time(np.array([0.5, 0.5, 0.5, 0.5, 0.5, 0.5]), t, 1.0) == 0.0
    assert settle_time(np.array([0.5, 0.5, 0.5, 0.5, 0.5, 2.0]), t, 1.0) == np.inf
    assert settle_time(np.array([5.0, 0.5, 1.0, 0.5, 0.5, 0.5]), t, 1.0) == 3.0  # "below" is strict
    assert settle_time(np.array([5.0, 0.5, np.nan, 0.5, 0.5, 0.5]), t, 1.0) == 3.0
    assert settle_time(np.array([]), np.array([]), 1.0) == np.inf


def test_rms_target_and_heading_error() -> None:
    assert rms(np.array([3.0, -3.0, 3.0, -3.0])) == pytest.approx(3.0)
    np.testing.assert_allclose(rms(np.array([[1.0, 1.0], [3.0, 4.0]]), axis=1), [1.0, np.sqrt(12.5)])
    eta = np.zeros((2, 2, 3))
    target = np.zeros((2, 2, 3))
    target[1, 0] = [3.0, 4.0, 1.0]
    eta[0, 1, 2] = np.pi - 0.1
    target[0, 1, 2] = -np.pi + 0.1
    np.testing.assert_allclose(target_error(eta, target), [[0.0, 0.0], [5.0, 0.0]])
    np.testing.assert_allclose(heading_error(eta, target), [[0.0, -0.2], [-1.0, 0.0]], atol=1e-12)


def test_hull_polygon_is_the_closed_convex_hull() -> None:
    from auv_mujoco.analysis.metrics import hull_polygon

    square = np.array([[0.0, 0.0], [2.0, 0.0], [1.0, 1.0], [2.0, 2.0], [0.0, 2.0]])  # (1, 1) is interior
    ring = hull_polygon(square)
    assert ring.shape == (5, 2) and np.array_equal(ring[0], ring[-1])
    x, y = ring[:, 0], ring[:, 1]
    assert np.isclose(0.5 * np.sum(x[:-1] * y[1:] - x[1:] * y[:-1]), 4.0)  # counter-clockwise, area 4
    collinear = hull_polygon(np.array([[0.0, 0.0], [1.0, 1.0], [3.0, 3.0]]))
    assert {tuple(p) for p in collinear} == {(0.0, 0.0), (3.0, 3.0)} and len(collinear) == 3
    assert hull_polygon(np.array([[1.0, 2.0]])).tolist() == [[1.0, 2.0], [1.0, 2.0]]
    assert hull_polygon(np.full((3, 2), np.nan)).shape == (0, 2)


def test_hull_polygons_match_hull_polygon_per_sample() -> None:
    from auv_mujoco.analysis.metrics import hull_polygon, hull_polygons

    rng = np.random.default_rng(3)
    for n_leaders in (3, 4, 6):
        v = rng.normal(size=(50, n_leaders, 2))
        rings = hull_polygons(v)
        assert rings.shape == (50, n_leaders + 1, 2)
        for j in range(50):
            ref = hull_polygon(v[j])
            ring = rings[j]
            assert np.array_equal(ring[0], ring[-1])
            # the same closed polygon: same vertex set, same signed area (counter-clockwise)
            assert {tuple(p) for p in ring} == {tuple(p) for p in ref}
            area = 0.5 * np.sum(ring[:-1, 0] * ring[1:, 1] - ring[1:, 0] * ring[:-1, 1])
            ref_area = 0.5 * np.sum(ref[:-1, 0] * ref[1:, 1] - ref[1:, 0] * ref[:-1, 1])
            assert np.isclose(area, ref_area) and area > 0
