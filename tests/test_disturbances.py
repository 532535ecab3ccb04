"""Gauss-Markov disturbances: stationary statistics independent of the step, seeding, stream independence."""

import numpy as np
import pytest

from auv_mujoco.world.disturbances import GaussMarkov, GaussMarkovParams
from auv_mujoco.errors import ConfigError

P = GaussMarkovParams(mean=(20.0, -10.0, 5.0), sigma=(15.0, 30.0, 4.0), gamma_w=(0.5, 2.0, 0.1))


@pytest.mark.parametrize("dt_s", [0.001, 0.05, 1.0])
def test_stationary_mean_std_and_correlation_do_not_depend_on_the_step(dt_s):
    """n independent streams per axis: at a fixed time the n values are i.i.d. from the stationary law, so
    the sample mean has standard error sigma/sqrt(n) and the sample std about sigma/sqrt(2n); allow 4 of them.
    The lag-T correlation across streams must be exp(-gamma_w T) (standard error about 1/sqrt(n))."""
    n = 4000
    names = [f"V{i}" for i in range(n)]
    gm = GaussMarkov(names, [P] * n, dt_s=dt_s, seed=7, block=64)
    lag_s = 1.0
    lag_k = round(lag_s / dt_s)
    x0 = gm.value.copy()
    for _ in range(lag_k):
        gm.advance()
    x1 = gm.value.copy()
    mean, sigma, gamma = map(np.array, (P.mean, P.sigma, P.gamma_w))
    for x in (x0, x1):
        assert np.all(np.abs(x.mean(axis=0) - mean) < 4 * sigma / np.sqrt(n))
        assert np.all(np.abs(x.std(axis=0) - sigma) < 4 * sigma / np.sqrt(2 * n))
    corr = np.array([np.corrcoef(x0[:, j], x1[:, j])[0, 1] for j in range(3)])
    assert np.all(np.abs(corr - np.exp(-gamma * lag_s)) < 4 / np.sqrt(n))


def test_long_run_time_average_matches_the_mean():
    """One stream over many correlation times: the time average converges to the mean (AR(1) standard error)."""
    dt_s, k = 0.1, 200_000
    gm = GaussMarkov(["A"], [P], dt_s=dt_s, seed=3)
    xs = np.array([gm.advance()[0] for _ in range(k)])
    a = np.exp(-np.array(P.gamma_w) * dt_s)
    se = np.array(P.sigma) * np.sqrt((1 + a) / (1 - a) / k)
    assert np.all(np.abs(xs.mean(axis=0) - P.mean) < 4 * se)


def test_same_seed_is_bit_identical_and_other_seed_differs():
    def draw(seed, block):
        gm = GaussMarkov(["A", "B"], [P] * 2, dt_s=0.01, seed=seed, block=block)
        return np.array([gm.advance().copy() for _ in range(3000)])

    a, b = draw(1, 1024), draw(1, 1024)
    assert np.array_equal(a, b)
    assert np.array_equal(a, draw(1, 37))  # the block size is only a performance knob
    assert not np.allclose(a, draw(2, 1024))


def test_adding_a_vehicle_keeps_the_others_streams():
    def draw(names):
        gm = GaussMarkov(names, [P] * len(names), dt_s=0.01, seed=5)
        return np.array([gm.advance().copy() for _ in range(500)])

    two = draw(["F1", "F2"])
    three = draw(["F0", "F1", "F2"])
    assert np.array_equal(two, three[:, 1:])


def test_disabled_disturbance_is_zero():
    gm = GaussMarkov(["A"], [GaussMarkovParams(enabled=False)], dt_s=0.01, seed=0)
    assert not np.any(gm.advance()) and not np.any(gm.value)


@pytest.mark.parametrize(
    "kwargs,key",
    [({"sigma": (1.0, -1.0, 1.0)}, r"disturbance.sigma\[v\]"), ({"gamma_w": (0.0, 1.0, 1.0)}, r"gamma_w\[u\]"),
     ({"mean": (1.0, float("nan"), 1.0)}, r"mean\[v\]"), ({"sigma": (1.0, 2.0)}, "sigma")],
)
def test_bad_parameters_are_refused(kwargs, key):
    with pytest.raises(ConfigError, match=key):
        GaussMarkovParams(**kwargs)
