"""The safety filter (controllers.safety): its QP against hand and enumerated solutions, and a scenario built
to collide run with and without it, the law unchanged."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from auv_mujoco.errors import ConfigError
from auv_mujoco.loop.closed_loop import ClosedLoop
from auv_mujoco.scenario.load import loads_scenario
from controllers.registry import resolve
from controllers.safety import SafetyParams, project

COLLIDE = """
name = "collide"
[simulation]
duration_s = {duration}
[[followers]]
name = "F1"
eta0 = [-4.0, 0.3, 0.0]
[[followers]]
name = "F2"
eta0 = [4.0, -0.3, 3.141592653589793]
[[leaders]]
name = "L1"
kind = "line"
start = [0.0, 0.0]
velocity = [0.0, 0.0]
heading = 0.0
{safety}
[network]
edges = ["F1 <- L1", "F2 <- L1", "F1 <- F2", "F2 <- F1"]
"""
SAFETY = "[controller.safety]\nmargin_m = 0.2\n"


def test_single_constraint_is_the_closed_form_projection():
    g, c = np.array([[2.0, 1.0]]), np.array([5.0])
    x, active = project(np.array([0.0, 0.0]), g, c)
    # the nearest point of the half-plane 2 x + y >= 5 to the origin: 5 / |g|^2 g = (2, 1)
    np.testing.assert_allclose(x, [2.0, 1.0], atol=1e-12)
    assert active == 1
    x0 = np.array([3.0, 3.0])  # feasible: returned as it is
    assert project(x0, g, c)[0] is x0


def test_parallel_constraints_keep_the_stricter():
    # x >= 1 and 2 x >= 3 (the same direction): the nearest feasible point to the origin is x = 1.5
    x, active = project(np.zeros(2), np.array([[1.0, 0.0], [2.0, 0.0]]), np.array([1.0, 3.0]))
    np.testing.assert_allclose(x, [1.5, 0.0], atol=1e-12)
    assert active == 1


def _enumerated_qp(x0, g, c):
    """min |x - x0|^2 s.t. g x >= c, by trying every set of active constraints (KKT: x = x0 + g_A^T lam,
    lam >= 0, g_A x = c_A) and keeping the feasible one nearest x0."""
    best, best_d = None, math.inf
    for k in range(len(c) + 1):
        for act in itertools.combinations(range(len(c)), k):
            a = g[list(act)]
            if k:
                try:
                    lam = np.linalg.solve(a @ a.T, c[list(act)] - a @ x0)
                except np.linalg.LinAlgError:
                    continue
                if np.any(lam < -1e-12):
                    continue
                x = x0 + a.T @ lam
            else:
                x = x0
            if np.all(g @ x >= c - 1e-9) and np.sum((x - x0) ** 2) < best_d:
                best, best_d = x, float(np.sum((x - x0) ** 2))
    return best


@pytest.mark.parametrize("seed", range(6))
def test_several_constraints_match_the_enumerated_qp(seed):
    rng = np.random.default_rng(seed)
    g = rng.normal(size=(3, 2))
    x_feasible = rng.normal(size=2)
    c = g @ x_feasible - rng.uniform(0, 1, 3)  # feasible set not empty
    x0 = rng.normal(scale=3.0, size=2)
    x, _ = project(x0, g, c)
    # both are exact up to the round-off of 2 x 2 solves of well-conditioned random constraints
    np.testing.assert_allclose(x, _enumerated_qp(x0, g, c), atol=1e-9)


def _run(safety: str, duration: float = 4.0):
    loop = ClosedLoop(loads_scenario(COLLIDE.format(duration=duration, safety=safety)))
    return loop, loop.run().arrays


@pytest.mark.slow  # two 4 s runs of per-vehicle PNDSC laws in Python: about 5 s of CPU
def test_the_filter_keeps_the_margin_on_a_scenario_built_to_collide():
    # both followers' Lemma 2 target is the one leader: the law drives them into each other
    _, plain = _run("")
    assert np.min(plain["clearance_m"]) < -0.3
    loop, safe = _run(SAFETY)
    # the barrier keeps the bounding discs (radius 1 m) 0.2 m apart, so the hulls (inside them) are at least that
    # far; sampled at dt = 0.01 s with closing speeds below 2 m/s, a step can overshoot by < 0.02 m
    assert np.min(safe["clearance_m"]) >= 0.2 - 0.02
    # the law is unchanged: the filter wraps the law the scenario names, built as without it, and changes
    # only the surge and sway forces of its command
    assert [type(law.inner) for law in loop.laws] == [resolve("pndsc")] * 2
    corr = safe["safety_correction"]
    assert np.all(corr[..., 2] == 0.0) and np.any(corr[..., :2] != 0.0)


def test_bad_safety_values_name_the_key():
    with pytest.raises(ConfigError, match=r"controller\.safety\.k1"):
        loads_scenario(COLLIDE.format(duration=1.0, safety="[controller.safety]\nk1 = -1.0\n"))
    with pytest.raises(ConfigError, match=r"controller\.safety"):
        loads_scenario(COLLIDE.format(duration=1.0, safety="[controller.safety]\nmargin = 1.0\n"))
    assert SafetyParams().margin_m == 0.2


DEAF = COLLIDE.replace('edges = ["F1 <- L1", "F2 <- L1", "F1 <- F2", "F2 <- F1"]', 'edges = ["F1 <- L1", "F2 <- L1"]')
SONAR = SAFETY + "sonar_range_m = 6.0\n"


def test_the_sonar_reads_ranges_and_bearings_of_the_vehicles_in_range():
    loop = ClosedLoop(loads_scenario(DEAF.format(duration=0.01, safety=SONAR.replace("6.0", "8.5"))))
    loop.start()  # the sonar reads once before the laws' reset
    r1, r2 = loop.laws[0].sonar, loop.laws[1].sonar
    # F1 at (-4, 0.3) heading 0 sees the leader at (0, 0) and F2 at (4, -0.3), both within 8.5 m; F2 (heading pi)
    # sees the same two; the noise is 0.02 m and 0.01 rad: 6 sigma bounds a draw (1e-9 to exceed)
    true1 = sorted([(math.hypot(4.0, 0.3), math.atan2(-0.3, 4.0)), (math.hypot(8.0, 0.6), math.atan2(-0.6, 8.0))])
    np.testing.assert_allclose(sorted(map(tuple, r1)), true1, atol=6 * 0.02)
    assert r2.shape == (2, 2)
    assert not np.allclose(sorted(map(tuple, r1)), true1, atol=1e-9)  # noisy, not the true values
    again = ClosedLoop(loads_scenario(DEAF.format(duration=0.01, safety=SONAR.replace("6.0", "8.5"))))
    again.start()
    np.testing.assert_array_equal(again.laws[0].sonar, r1)  # the stream is seeded: the same run, the same noise


@pytest.mark.slow  # two 4 s runs of per-vehicle laws in Python
def test_the_sonar_keeps_the_margin_from_vehicles_the_follower_does_not_hear():
    # the filter alone: F1 and F2 are not each other's in-neighbours, so it does not see the other coming
    assert np.min(_run_deaf(SAFETY)["clearance_m"]) < -0.3
    safe = _run_deaf(SONAR)
    assert np.min(safe["clearance_m"]) >= 0.2 - 0.02  # the margin less the sampled-data allowance (above)


def _run_deaf(safety: str, duration: float = 4.0):
    return ClosedLoop(loads_scenario(DEAF.format(duration=duration, safety=safety))).run().arrays


def test_the_sonar_runs_the_same_on_the_native_and_the_reference_paths():
    from auv_mujoco import native

    sc = loads_scenario(DEAF.format(duration=0.3, safety=SONAR))
    with native.override("off"):
        ref = ClosedLoop(sc).run().arrays
    loop = ClosedLoop(sc)
    got = loop.run().arrays
    assert loop.native  # the C loop around the Python laws
    for key in ("eta", "tau", "safety_correction", "clearance_m"):
        np.testing.assert_array_equal(got[key], ref[key], err_msg=key)
