"""The C branch and bound of the hull clearance (auv_clearance_minimise, auv_clearance_dense) against the numpy
one (auv_mujoco.analysis.clearance._minimise).

Both are certified lower bounds within TOL_M of the true value (tests/test_clearance.py checks the default one,
the C kernel where it loads, against independent references), so on any poses they agree within TOL_M; they
need not agree bit for bit (their pruning orders differ). Checked on random fleets (overlapping and apart,
both the every-pair path of a small fleet and the neighbour-search path of a large one), random single pairs
and the poses of a recorded paper run.
"""

from __future__ import annotations

import numpy as np
import pytest

from auv_mujoco.analysis.clearance import DENSE_MAX, TOL_M, clearance_record, signed_distance

AUV = (1.0, 0.25)
DISC = (0.35, 0.35)


def _fleet(rng, k, m, nl, spread):
    eta = np.concatenate((rng.uniform(-spread, spread, (k, m, 2)), rng.uniform(-4, 4, (k, m, 1))), axis=2)
    lead = np.concatenate((rng.uniform(-spread, spread, (k, nl, 2)), rng.uniform(-4, 4, (k, nl, 1))), axis=2)
    semi_f, semi_l = np.tile(AUV, (m, 1)), np.tile(DISC, (nl, 1))
    semi_f[0] = (1.5, 0.4)
    return eta, lead, semi_f, semi_l


def _agree(c, n):
    """C and numpy within TOL_M (plus 1e-12 m of rounding in the two evaluations of g) wherever finite, and
    non-finite at the same places."""
    assert np.array_equal(np.isfinite(c), np.isfinite(n))
    f = np.isfinite(c)
    assert np.max(np.abs(c[f] - n[f])) <= TOL_M + 1e-12


@pytest.mark.parametrize(("m", "nl", "spread"), [(5, 3, 3.0), (6, 2, 8.0), (30, 3, 6.0), (30, 3, 40.0)])
def test_c_and_numpy_agree_on_random_fleets(native_lib, m, nl, spread):
    rng = np.random.default_rng(m * 100 + int(spread))
    eta, lead, semi_f, semi_l = _fleet(rng, 60, m, nl, spread)
    eta[3, 1] = np.nan  # a lost follower: NaN on both
    c = clearance_record(eta, lead, semi_f, semi_l, native=True)
    n = clearance_record(eta, lead, semi_f, semi_l, native=False)
    _agree(c, n)
    assert (m + nl <= DENSE_MAX) == (m == 5 or m == 6)  # both paths of the C kernel are covered
    if spread == 3.0:
        assert (c < 0).mean() > 0.2  # overlaps are exercised, deep ones too
        assert c[np.isfinite(c)].min() < -0.2


def test_c_and_numpy_agree_on_random_pairs(native_lib):
    rng = np.random.default_rng(7)
    p = 2000
    c1, c2 = rng.uniform(-2, 2, (p, 2)), rng.uniform(-2, 2, (p, 2))
    c2[:20] = c1[:20]  # concentric pairs
    psi1, psi2 = rng.uniform(-4, 4, p), rng.uniform(-4, 4, p)
    ab1 = np.sort(rng.uniform(0.1, 1.5, (p, 2)), axis=1)[:, ::-1]
    ab2 = rng.uniform(0.1, 1.5, (p, 2))  # either semi-axis the larger
    sd_c, bound_c = signed_distance(c1, psi1, ab1, c2, psi2, ab2, with_bound=True, native=True)
    sd_n = signed_distance(c1, psi1, ab1, c2, psi2, ab2, native=False)
    _agree(sd_c, sd_n)
    assert np.all((bound_c >= 0.0) & (bound_c <= TOL_M))  # each pair certified to TOL_M on its own
    assert (sd_c < 0).mean() > 0.3 and (sd_c > 0).mean() > 0.1


def test_c_and_numpy_agree_on_a_recorded_run(native_lib, tmp_path):
    """The poses of a 1.5 s paper run (its trajectory.npz): the recorded clearance_m is the C kernel's, and the
    numpy code gives it within TOL_M."""
    from test_clearance import recorded_paper_run

    d, semi_f, semi_l = recorded_paper_run(tmp_path / "run")
    c = clearance_record(d["eta"], d["leaders_eta"], semi_f, semi_l, native=True)
    assert np.array_equal(c, d["clearance_m"])
    _agree(c, clearance_record(d["eta"], d["leaders_eta"], semi_f, semi_l, native=False))


@pytest.mark.parametrize("native", [False, True])
def test_both_implementations_meet_the_bound_against_brute_force(request, native):
    """Each implementation on its own (the fallback too): within TOL_M below the brute-force clearance of
    tests/test_clearance.py (a dense grid of directions over every other vehicle, <= 3e-6 below the truth),
    never above it; a fleet of 6 (every pair in C) and of 14 followers with 3 leaders (the neighbour search)."""
    from test_clearance import _brute_clearance

    if native:
        request.getfixturevalue("native_lib")  # fails under CI=true, else skips loudly, without the core
    for m in (6, 14):
        rng = np.random.default_rng(m)
        eta, lead, semi_f, semi_l = _fleet(rng, 2, m, 3, 4.0)
        c = clearance_record(eta, lead, semi_f, semi_l, native=native)
        for s in range(2):
            ref = _brute_clearance(eta[s], lead[s], semi_f, semi_l)
            np.testing.assert_array_less(c[s], ref + 3e-6)
            np.testing.assert_array_less(ref - TOL_M - 1e-9, c[s])


def test_without_the_native_core_the_numpy_code_runs(monkeypatch):
    """No native core: the default is the numpy code (bit for bit native=False); asking for C is an error."""
    from auv_mujoco.analysis import clearance

    rng = np.random.default_rng(3)
    eta, lead, semi_f, semi_l = _fleet(rng, 5, 5, 3, 3.0)
    want = clearance_record(eta, lead, semi_f, semi_l, native=False)
    monkeypatch.setattr(clearance, "native_kernel", lambda: None)
    assert np.array_equal(clearance_record(eta, lead, semi_f, semi_l), want)
    with pytest.raises(RuntimeError, match="not available"):
        clearance_record(eta, lead, semi_f, semi_l, native=True)


def test_the_neighbour_search_with_the_c_kernel(native_lib, monkeypatch):
    """tests/test_clearance.py's fleets have at most DENSE_MAX vehicles, so the C kernel takes every pair there;
    its neighbour-search tests again with the search forced (DENSE_MAX = 0), the C kernel solving the pairs."""
    import test_clearance as tc

    from auv_mujoco.analysis import clearance

    monkeypatch.setattr(clearance, "DENSE_MAX", 0)
    dense = []
    monkeypatch.setattr(clearance, "_dense_native", lambda *a: dense.append(a))
    tc.test_a_nearest_vehicle_in_a_diagonal_cell_is_found()
    tc.test_clearance_record_is_the_minimum_over_all_vehicles(6.0, 10)
    tc.test_clearance_record_is_the_minimum_over_all_vehicles(40.0, 10)
    tc.test_non_finite_pose_gives_nan_and_others_ignore_it()
    assert not dense
