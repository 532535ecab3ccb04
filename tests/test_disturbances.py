"""Gauss-Markov disturbances: stationary statistics independent of the step, seeding, stream independence."""

import numpy as np
import pytest

from auv_mujoco.errors import ConfigError
from auv_mujoco.world.disturbances import GaussMarkov, GaussMarkovParams

P = GaussMarkovParams(mean=(20.0, -10.0, 5.0), sigma=(15.0, 30.0, 4.0), gamma_w=(0.5, 2.0, 0.1))


@pytest.mark.parametrize("dt_s", [0.001, 0.05, 1.0])
def test_stationary_mean_std_and_correlation_do_not_depend_on_the_step(dt_s):
    """n = 4000 independent streams per axis: at a fixed time the n values are i.i.d. from the stationary law,
    so the sample mean has standard error sigma/sqrt(n) and the sample std sigma/sqrt(2n); allow 4 of them
    (two-sided p ~ 6e-5 each, seeds fixed). The lag-T correlation across streams must be rho = exp(-gamma_w T);
    Pearson's r has standard error (1 - rho^2)/sqrt(n) (0.013 at rho = e^-0.5), allow 4 of them. (The 10 %
    time-constant check is test_ar1_coefficient_pins_the_time_constant, which has the samples for it.)"""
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
    rho = np.exp(-gamma * lag_s)
    assert np.all(np.abs(corr - rho) < 4 * (1 - rho**2) / np.sqrt(n))


def test_ar1_coefficient_pins_the_time_constant():
    """200 streams x 2000 steps of h = 1 s: the least-squares AR(1) coefficient, pooled over N = 200 x 2000
    pairs per axis, has standard error sqrt((1 - a^2) / N) (<= 0.0016), and must equal a = exp(-gamma_w h) within
    4 of them; a 10 % error in gamma_w moves a by >= 6 standard errors on every axis (asserted), so it fails."""
    n, k, h = 200, 2000, 1.0
    gm = GaussMarkov([f"S{i}" for i in range(n)], [P] * n, dt_s=h, seed=21)
    xs = np.empty((k, n, 3))
    xs[0] = gm.value
    for j in range(1, k):
        xs[j] = gm.advance()
    mean, sigma, gamma = map(np.array, (P.mean, P.sigma, P.gamma_w))
    d = xs - mean
    a_hat = np.sum(d[1:] * d[:-1], axis=(0, 1)) / np.sum(d[:-1] ** 2, axis=(0, 1))
    a = np.exp(-gamma * h)
    se = np.sqrt((1 - a**2) / (n * (k - 1)))
    assert np.all(np.abs(a_hat - a) < 4 * se), (a_hat, a, se)
    for wrong in (0.9, 1.1):
        assert np.all(np.abs(np.exp(-wrong * gamma * h) - a) > 6 * se)
    # and the innovations have the stationary scale: std of d_k - a d_(k-1) is sigma sqrt(1 - a^2)
    # (se of a sample std over N values: 1/sqrt(2N) relative = 0.0011)
    e = d[1:] - a * d[:-1]
    rel = e.std(axis=(0, 1)) / (sigma * np.sqrt(1 - a**2))
    assert np.all(np.abs(rel - 1) < 4 / np.sqrt(2 * n * (k - 1)))


def test_long_run_time_average_matches_the_mean():
    """One stream over many correlation times: the time average converges to the mean. Standard error of the
    mean of K = 200000 AR(1) samples: sigma sqrt((1 + a) / ((1 - a) K)); allow 4 of them (p ~ 6e-5)."""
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
