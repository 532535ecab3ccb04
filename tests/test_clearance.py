"""The hull-to-hull clearance (auv_mujoco.analysis.clearance) against hand computations and brute force.

References, each independent of the code under test:
  * placed pairs whose distance or penetration depth is known by hand;
  * the distance of disjoint hulls as the smallest distance between densely sampled boundary points, refined
    around the best pair (its error bound in `_sampled_distance`);
  * the penetration depth of overlapping hulls from its definition, the shortest translation that separates
    them, by bisection along many directions with a closed-form point-in-ellipse test;
  * a follower's clearance as the minimum over every other vehicle (no neighbour search) of the signed
    distance from a dense grid of directions (`_grid_signed_distance`).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from auv_mujoco.analysis.clearance import TOL_M, clearance_record, collisions, signed_distance

AUV = (1.0, 0.25)  # models/auv: a 2 m x 0.5 m hull
DISC = (0.35, 0.35)  # models/leader: the marker disc


def _sd(c2, psi2=0.0, psi1=0.0, ab1=AUV, ab2=AUV, c1=(0.0, 0.0)) -> tuple[float, float]:
    sd, bound = signed_distance(np.array([c1], float), np.array([psi1]), np.array([ab1], float),
                                np.array([c2], float), np.array([psi2]), np.array([ab2], float), with_bound=True)
    return float(sd[0]), float(bound[0])


# ------------------------------------------------------------------------------------------- hand computed
@pytest.mark.parametrize(("c2", "psi2", "psi1", "ab2", "expected", "why"), [
    ((2.5, 0.0), 0.0, 0.0, AUV, 0.5, "nose to nose on one axis: 2.5 - 1 - 1"),
    ((2.5 * math.cos(1.0), 2.5 * math.sin(1.0)), 1.0, 1.0, AUV, 0.5, "the same, turned by 1 rad"),
    ((0.0, 0.8), 0.0, 0.0, AUV, 0.3, "side by side, parallel: 0.8 - 0.25 - 0.25"),
    ((0.0, 1.5), math.pi / 2, 0.0, AUV, 0.25, "a T: 1.5 - 0.25 (beam of 1) - 1 (nose of 2)"),
    ((0.0, 1.0), 0.0, 0.0, DISC, 0.4, "a leader's disc abeam: 1 - 0.25 - 0.35"),
    ((2.0, 0.0), 0.0, 0.0, DISC, 0.65, "a leader's disc ahead: 2 - 1 - 0.35"),
    # overlaps: two parallel copies of one ellipse differ by the doubled ellipse (2, 0.5) centred on the
    # offset, so the penetration depth is the offset point's distance to that ellipse's boundary
    ((1.9, 0.0), 0.0, 0.0, AUV, -0.1, ("nose in tail by 0.1 m: the vertex of (2, 0.5) is nearest "
                                       "(curvature radius there 0.5^2 / 2 = 0.125 > 0.1)")),
    ((0.0, 0.4), 0.0, 0.0, AUV, -0.1, "side by side 0.1 m into each other (co-vertex nearest)"),
    ((0.0, 0.0), 0.0, 0.0, AUV, -0.5, "one on top of the other: the doubled ellipse's half beam"),
])
def test_hand_computed_pairs(c2, psi2, psi1, ab2, expected, why):
    sd, bound = _sd(c2, psi2, psi1, ab2=ab2)
    # the value is at most TOL_M below the truth and never above it (the certified bound says by how much)
    assert expected - TOL_M - 1e-12 <= sd <= expected + 1e-12, why
    assert 0.0 <= bound <= TOL_M


def test_symmetric_and_translation_invariant():
    rng = np.random.default_rng(3)
    c1, c2 = rng.uniform(-2, 2, (50, 2)), rng.uniform(-2, 2, (50, 2))
    p1, p2 = rng.uniform(-4, 4, 50), rng.uniform(-4, 4, 50)
    ab = np.tile(AUV, (50, 1))
    a = signed_distance(c1, p1, ab, c2, p2, ab)
    b = signed_distance(c2 + 7.0, p2 + 2 * math.pi, ab, c1 + 7.0, p1, ab)
    np.testing.assert_allclose(a, b, atol=TOL_M)  # each is within TOL_M below the same value


# ------------------------------------------------------------------------------------------- brute force
def _boundary(c, psi, ab, t):
    """Points of the ellipse's boundary at parameters t (local (a cos t, b sin t), turned by psi)."""
    x, y = ab[0] * np.cos(t), ab[1] * np.sin(t)
    return np.stack((c[0] + x * math.cos(psi) - y * math.sin(psi), c[1] + x * math.sin(psi) + y * math.cos(psi)),
                    axis=-1)


def _sampled_distance(c1, p1, ab1, c2, p2, ab2, n=800):
    """Distance between two disjoint ellipses: the closest pair of n boundary samples each, then twice n samples
    within one step of that pair. A step moves a point by at most a * 2 pi / n (a: the larger semi-axis), so the
    true closest points are each within half a step of a sample and the value is at most (a1 + a2) pi / n above
    the truth, never below; after two refinements by 2/n each, that is 4 (a1 + a2) pi / n^3 (< 1e-8 m here)."""
    lo1, hi1, lo2, hi2 = 0.0, 2 * math.pi, 0.0, 2 * math.pi
    best = math.inf
    for _ in range(3):
        t1, t2 = np.linspace(lo1, hi1, n, endpoint=False), np.linspace(lo2, hi2, n, endpoint=False)
        q1, q2 = _boundary(c1, p1, ab1, t1), _boundary(c2, p2, ab2, t2)
        d = np.hypot(q1[:, None, 0] - q2[None, :, 0], q1[:, None, 1] - q2[None, :, 1])
        i, j = np.unravel_index(np.argmin(d), d.shape)
        best = min(best, float(d[i, j]))
        s1, s2 = (hi1 - lo1) / n, (hi2 - lo2) / n
        lo1, hi1, lo2, hi2 = t1[i] - s1, t1[i] + s1, t2[j] - s2, t2[j] + s2
    return best


def _inside(points, c, psi, ab):
    """Closed-form test of points strictly inside an ellipse."""
    d = points - np.asarray(c)
    x = d[..., 0] * math.cos(psi) + d[..., 1] * math.sin(psi)
    y = -d[..., 0] * math.sin(psi) + d[..., 1] * math.cos(psi)
    return (x / ab[0]) ** 2 + (y / ab[1]) ** 2 < 1.0


def _penetration_depth(c1, p1, ab1, c2, p2, ab2, n_dir=120, n_pts=600):
    """The shortest translation of ellipse 1 that leaves it no point in common with ellipse 2: along each
    direction, the bisected shift beyond which no sampled boundary point of either lies inside the other, then
    the smallest over the directions, refined around the best. Sources of error: the samples miss an overlap
    thinner than the sagitta between neighbours (b (1 - cos(pi / n)) < 2e-5 m), the bisection (5 m / 2^32) and
    the directions (refined twice by 2 / n_dir: the best direction is then within 3e-5 rad of one tried, where the
    shift is stationary, so it changes by ~ its second derivative (< 10 m) times (3e-5)^2 / 2).
    """
    t = np.linspace(0, 2 * math.pi, n_pts, endpoint=False)
    b1, b2 = _boundary(c1, p1, ab1, t), _boundary(c2, p2, ab2, t)

    def overlapping(shift):  # shift (D, 2): ellipse 1 moved by each
        pts1 = b1[None, :, :] + shift[:, None, :]
        one_in_two = _inside(pts1, c2, p2, ab2).any(axis=1)
        two_in_one = _inside(b2[None, :, :] - shift[:, None, :], c1, p1, ab1).any(axis=1)
        return one_in_two | two_in_one

    lo_a, hi_a, best = 0.0, 2 * math.pi, math.inf
    for _ in range(3):
        ang = np.linspace(lo_a, hi_a, n_dir, endpoint=False)
        u = np.stack((np.cos(ang), np.sin(ang)), axis=1)
        lo, hi = np.zeros(n_dir), np.full(n_dir, 2.0 * (max(ab1) + max(ab2)))
        for _ in range(32):
            mid = 0.5 * (lo + hi)
            ov = overlapping(u * mid[:, None])
            lo, hi = np.where(ov, mid, lo), np.where(ov, hi, mid)
        k = int(np.argmin(hi))
        best = min(best, float(hi[k]))
        step = (hi_a - lo_a) / n_dir
        lo_a, hi_a = ang[k] - step, ang[k] + step
    return best


def _random_pairs(rng, n, spread):
    c1, c2 = rng.uniform(-spread, spread, (n, 2)), rng.uniform(-spread, spread, (n, 2))
    p1, p2 = rng.uniform(-math.pi, math.pi, n), rng.uniform(-math.pi, math.pi, n)
    ab1 = rng.uniform(0.2, 1.2, (n, 2))
    ab2 = rng.uniform(0.2, 1.2, (n, 2))
    return c1, p1, ab1, c2, p2, ab2


def test_disjoint_pairs_match_sampled_boundaries():
    rng = np.random.default_rng(11)
    c1, p1, ab1, c2, p2, ab2 = _random_pairs(rng, 400, 2.5)
    sd = signed_distance(c1, p1, ab1, c2, p2, ab2)
    apart = np.flatnonzero(sd > 0.05)[:8]
    assert len(apart) == 8
    for k in apart:
        ref = _sampled_distance(c1[k], p1[k], ab1[k], c2[k], p2[k], ab2[k])
        # ref is within 1e-8 m above the truth; sd within TOL_M below it
        assert ref - TOL_M - 1e-8 <= sd[k] <= ref + 1e-12, (k, sd[k], ref)


def test_overlapping_pairs_match_the_shortest_separating_translation():
    rng = np.random.default_rng(12)
    c1, p1, ab1, c2, p2, ab2 = _random_pairs(rng, 400, 0.8)
    sd = signed_distance(c1, p1, ab1, c2, p2, ab2)
    deep = np.flatnonzero(sd < -0.05)[:3]
    assert len(deep) == 3
    for k in deep:
        depth = _penetration_depth(c1[k], p1[k], ab1[k], c2[k], p2[k], ab2[k])
        # the brute force's errors are below 1e-4 m (its docstring); sd is within TOL_M below -depth
        assert -depth - TOL_M - 1e-4 <= sd[k] <= -depth + 1e-4, (k, sd[k], -depth)


def _grid_signed_distance(ca, pa, aba, cb, pb, abb, n=6000):
    """max over n directions of the gap between the hulls' supports (closed form sqrt(a^2 cos^2 + b^2 sin^2)):
    the signed distance's definition on a grid. It is never above the maximum and at most G (pi / n)^2 / 2
    below it (the nearest grid direction is within pi / n of the best one, where the gap's slope is 0), with
    |gap''| <= G = the largest radii of curvature (a^2 / b) plus |d| + a1 + a2: below 20 m for the pairs that
    are a follower's nearest here, so < 3e-6 m."""
    th = np.linspace(0, 2 * math.pi, n, endpoint=False)
    nx, ny = np.cos(th), np.sin(th)

    def support(c, p, ab):
        phi = th - p
        return nx * c[0] + ny * c[1] + np.sqrt((ab[0] * np.cos(phi)) ** 2 + (ab[1] * np.sin(phi)) ** 2)

    def support_neg(c, p, ab):  # h(-n)
        phi = th - p
        return -(nx * c[0] + ny * c[1]) + np.sqrt((ab[0] * np.cos(phi)) ** 2 + (ab[1] * np.sin(phi)) ** 2)

    return float(np.max(-support(ca, pa, aba) - support_neg(cb, pb, abb)))


def _brute_clearance(eta_k, leaders_k, semi_f, semi_l):
    poses = np.concatenate((eta_k, leaders_k))
    semi = np.concatenate((semi_f, semi_l))
    out = np.full(len(eta_k), np.inf)
    for i in range(len(eta_k)):
        for j in range(len(poses)):
            if j != i:
                out[i] = min(out[i], _grid_signed_distance(poses[i, :2], poses[i, 2], semi[i], poses[j, :2],
                                                           poses[j, 2], semi[j]))
    return out


def test_grid_definition_agrees_with_the_brute_forces():
    """The dense-grid reference used below is the signed distance: checked against both brute forces."""
    ab = np.array(AUV)
    a = _grid_signed_distance(np.zeros(2), 0.3, ab, np.array([1.2, 1.1]), 2.0, ab)
    b = _sampled_distance(np.zeros(2), 0.3, ab, np.array([1.2, 1.1]), 2.0, ab)
    assert a > 0.05 and abs(a - b) < 3e-6
    a = _grid_signed_distance(np.zeros(2), 0.3, ab, np.array([0.9, 0.4]), 2.0, ab)
    b = _penetration_depth(np.zeros(2), 0.3, ab, np.array([0.9, 0.4]), 2.0, ab)
    assert a < -0.05 and abs(a + b) < 1e-4


@pytest.mark.parametrize(("spread", "m"), [(6.0, 10), (40.0, 10)])  # pairs found by the first search, and
def test_clearance_record_is_the_minimum_over_all_vehicles(spread, m):   # followers alone
    rng = np.random.default_rng(int(spread))
    k, nl = 2, 3
    eta = np.concatenate((rng.uniform(-spread, spread, (k, m, 2)), rng.uniform(-4, 4, (k, m, 1))), axis=2)
    lead = np.concatenate((rng.uniform(-spread, spread, (k, nl, 2)), np.zeros((k, nl, 1))), axis=2)
    semi_f, semi_l = np.tile(AUV, (m, 1)), np.tile(DISC, (nl, 1))
    semi_f[0] = (1.5, 0.4)  # one follower with another hull
    c = clearance_record(eta, lead, semi_f, semi_l, chunk_points=20)  # chunks of one sample and of several
    for s in range(k):
        ref = _brute_clearance(eta[s], lead[s], semi_f, semi_l)
        np.testing.assert_array_less(c[s], ref + 3e-6)  # never above the truth (the grid's: <= 3e-6 below it)
        np.testing.assert_array_less(ref - TOL_M - 1e-9, c[s])


def test_non_finite_pose_gives_nan_and_others_ignore_it():
    eta = np.array([[[0.0, 0.0, 0.0], [2.5, 0.0, 0.0], [np.nan, np.nan, np.nan]]])
    lead = np.array([[[100.0, 0.0, 0.0]]])
    c = clearance_record(eta, lead, np.tile(AUV, (3, 1)), np.tile(DISC, (1, 1)))
    assert np.isnan(c[0, 2])
    np.testing.assert_allclose(c[0, :2], 0.5, atol=TOL_M)


def test_collision_metrics_by_hand():
    t = np.array([0.0, 0.1, 0.2, 0.3, 0.4])
    c = np.array([[0.2, 1.0], [-0.1, 1.0], [-0.2, -0.05], [0.1, -0.05], [-0.3, 0.5]])
    out = collisions(c, t)
    assert out["min_clearance_m"] == -0.3
    assert out["collision_count"] == 3  # follower 0 at 0.1 s and 0.4 s, follower 1 at 0.2 s
    assert out["overlap_time_s"] == pytest.approx(0.3)  # samples 1, 2, 3 hold 0.1 s each; the last holds none


def recorded_paper_run(out):
    """A 1.5 s paper run written to ``out``: its trajectory.npz, and the followers' and leaders' hull semi-axes
    read here from the model files' XML (the hull ellipsoid's first two sizes, the leader marker's radius)."""
    import xml.etree.ElementTree as ET

    from auv_mujoco.apps.cli import main
    from auv_mujoco.resources import model_path

    assert main(["run", "paper", "--duration", "1.5", "--no-rrd", "--out", str(out), "--quiet"]) == 0
    d = np.load(out / "trajectory.npz")
    geoms = {g.get("name"): g for kind in ("auv", "leader") for g in ET.parse(model_path(kind)).iter("geom")}
    hull = [float(x) for x in geoms["hull"].get("size").split()]
    disc = float(geoms["marker"].get("size").split()[0])
    m, nl = d["eta"].shape[1], d["leaders_eta"].shape[1]
    return d, np.tile(hull[:2], (m, 1)), np.full((nl, 2), disc)


def test_recorded_clearance_recomputed_from_the_run_directory(tmp_path):
    """A shipped run's trajectory.npz holds clearance_m; recompute it for some samples from the recorded poses
    and the hulls of the model files (read here from the XML), and its metrics from the array."""
    import json

    out = tmp_path / "run"
    d, semi_f, semi_l = recorded_paper_run(out)
    c = d["clearance_m"]
    assert c.shape == d["hull_distance_m"].shape
    for k in (0, 400, len(c) - 1):
        ref = _brute_clearance(d["eta"][k], d["leaders_eta"][k], semi_f, semi_l)
        np.testing.assert_array_less(c[k], ref + 3e-6)
        np.testing.assert_array_less(ref - TOL_M - 1e-9, c[k])
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["min_clearance_m"] == float(np.min(c))
    over = (c < 0).any(axis=1)
    assert metrics["overlap_time_s"] == pytest.approx(float(np.sum(np.diff(d["t_s"])[over[:-1]])), rel=1e-12)


def test_hull_from_the_vehicle_table():
    from auv_mujoco.plant.hulls import follower_semi_axes
    from auv_mujoco.plant.params import VehicleParams

    semi = follower_semi_axes([VehicleParams(), VehicleParams(hull_length_m=3.0), VehicleParams(hull_beam_m=0.8)])
    np.testing.assert_array_equal(semi, [[1.0, 0.25], [1.5, 0.25], [1.0, 0.4]])


def test_a_nearest_vehicle_in_a_diagonal_cell_is_found():
    """The neighbour search's grid has cells of 2 a_max + SEARCH_M = 2.5 m from the smallest coordinate (here the
    leader's, -10 m, so 0 is a cell boundary): A and B face each other across the corner at the origin, in
    diagonally adjacent cells, 0.26 m apart; C, in the cell beside A's, is nearer than SEARCH_M but farther than B.
    A's clearance is its distance to B."""
    a, b, c = (-0.8, -0.8, math.pi / 4), (0.8, 0.8, math.pi / 4), (0.75, -1.2, 0.0)
    eta = np.array([[a, b, c]])
    lead = np.array([[[-10.0, -10.0, 0.0]]])
    got = clearance_record(eta, lead, np.tile(AUV, (3, 1)), np.tile(DISC, (1, 1)))
    ref = _brute_clearance(eta[0], lead[0], np.tile(AUV, (3, 1)), np.tile(DISC, (1, 1)))
    assert 0.26 < ref[0] < 0.27 and ref[0] < _grid_signed_distance(np.array(a[:2]), a[2], np.array(AUV),
                                                                  np.array(c[:2]), c[2], np.array(AUV)) < 0.5
    np.testing.assert_array_less(got[0], ref + 3e-6)
    np.testing.assert_array_less(ref - TOL_M - 1e-9, got[0])


def test_min_clearance_check_is_a_lower_limit():
    from auv_mujoco.analysis.summary import evaluate_checks

    ok, low = evaluate_checks({"status": "ok", "min_clearance_m": 0.3}, {"min_clearance_m": 0.2})[0], \
        evaluate_checks({"status": "ok", "min_clearance_m": -0.1}, {"min_clearance_m": 0.0})[0]
    assert ok.passed and not low.passed
