"""Gauss-Markov disturbances: stationary statistics independent of the step, seeding, stream independence,
the block draw, and bit-identity of the AR(1) filter with scipy.signal.lfilter (which computed it before)."""

import numpy as np
import pytest
from scipy.signal import lfilter

from auv_mujoco.errors import ConfigError
from auv_mujoco.world.disturbance_kinds import DisturbanceParams
from auv_mujoco.world.disturbances import (
    AXES,
    GaussMarkov,
    NoDisturbance,
    _ar1_filter_lfilter_order,
    ar1_filter,
    stream,
)

P = DisturbanceParams(mean=(20.0, -10.0, 5.0), sigma=(15.0, 30.0, 4.0), gamma_w=(0.5, 2.0, 0.1))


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
    gm = GaussMarkov(["A"], [DisturbanceParams(enabled=False)], dt_s=0.01, seed=0)
    assert not np.any(gm.advance()) and not np.any(gm.value)


@pytest.mark.parametrize(
    "kwargs,key",
    [({"sigma": (1.0, -1.0, 1.0)}, r"disturbance.sigma\[v\]"), ({"gamma_w": (0.0, 1.0, 1.0)}, r"gamma_w\[u\]"),
     ({"mean": (1.0, float("nan"), 1.0)}, r"mean\[v\]"), ({"sigma": (1.0, 2.0)}, "sigma")],
)
def test_bad_parameters_are_refused(kwargs, key):
    with pytest.raises(ConfigError, match=key):
        DisturbanceParams(**kwargs)


# ------------------------------------------------------------------------------- bit-identity with lfilter
def _lfilter_streams(a, b, noise, y_prev):
    """The pre-change computation: one scipy.signal.lfilter call per stream, zi = a y_prev."""
    out = np.empty_like(noise)
    for idx in np.ndindex(a.shape):
        col = (slice(None), *idx)
        out[col], _ = lfilter([b[idx]], [1.0, -a[idx]], noise[col], zi=[a[idx] * y_prev[idx]])
    return out


def _ordinary_streams(rng, n):
    """n streams as the generator makes them (a = exp(-gamma h) in (0, 1), b = sigma sqrt(1 - a^2) > 0), over
    wide ranges of gamma h, sigma and the start value: no product is zero, so ar1_filter's two-operation
    loop is the one that runs (asserted by the tests that use these)."""
    a = np.exp(-np.exp(rng.uniform(np.log(1e-7), np.log(30.0), n)))
    b = np.exp(rng.uniform(np.log(1e-3), np.log(1e3), n)) * np.sqrt(1.0 - a**2)
    y_prev = rng.standard_normal(n) * np.exp(rng.uniform(np.log(1e-6), np.log(1e6), n))
    return a, b, y_prev


def _awkward_streams(rng, n):
    """n streams with poles from ~0 to ~1, gains from 0 (also -0.0) to large, start values with signed zeros
    and subnormals: the cases where lfilter's signed zeros matter (ar1_filter's exact fallback runs)."""
    a = np.exp(-rng.uniform(1e-6, 30.0, n))
    a[:4] = (1e-300, 0.5, 1.0 - 1e-12, np.nextafter(1.0, 0.0))
    b = rng.uniform(0.0, 50.0, n) * np.sqrt(1.0 - a**2)
    b[4:8] = (0.0, -0.0, 0.0, -0.0)
    y_prev = rng.standard_normal(n) * rng.choice([1e-3, 1.0, 1e3], n)
    y_prev[4:12] = (0.0, -0.0, -0.0, 0.0, -5e-324, 5e-324, -0.0, -0.0)
    return a, b, y_prev


def _no_zero_product(a, out):
    return bool((out[:-1] * a).all())


@pytest.mark.parametrize("t_len", [0, 1, 2, 7, 64, 1024])
def test_ar1_filter_is_bit_identical_to_lfilter(t_len):
    """Every output bit (tobytes, so also the sign of zeros) equals lfilter's, for 300 streams laid out as
    (100, 3) (the filter works on any stream shape) and blocks from empty to the generator's 1024 steps."""
    rng = np.random.default_rng(t_len)
    a, b, y_prev = (v.reshape(100, 3) for v in _ordinary_streams(rng, 300))
    noise = rng.standard_normal((t_len, 100, 3))
    got, want = ar1_filter(a, b, noise, y_prev), _lfilter_streams(a, b, noise, y_prev)
    assert _no_zero_product(a, got)  # the fast loop ran
    assert got.shape == want.shape and got.dtype == want.dtype
    assert got.tobytes() == want.tobytes()


@pytest.mark.parametrize("t_len", [1, 2, 7, 64, 1024])
def test_ar1_filter_with_zeros_and_subnormals_is_bit_identical_to_lfilter(t_len):
    rng = np.random.default_rng(100 + t_len)
    a, b, y_prev = (v.reshape(40, 5) for v in _awkward_streams(rng, 200))
    noise = rng.standard_normal((t_len, 40, 5))
    noise[:, :16] *= rng.choice([1e-300, 1.0, 1e300], (t_len, 16, 5))  # also tiny and huge inputs
    noise[0, 0, :3] = (0.0, -0.0, 5e-324)
    got, want = ar1_filter(a, b, noise, y_prev), _lfilter_streams(a, b, noise, y_prev)
    assert got.tobytes() == want.tobytes()
    # the fallback alone, also on ordinary streams
    ordinary = _ordinary_streams(rng, 30)
    noise = rng.standard_normal((t_len, 30))
    want = _lfilter_streams(*ordinary[:2], noise, ordinary[2])
    got = _ar1_filter_lfilter_order(*ordinary[:2], noise, ordinary[0] * ordinary[2])
    assert got.tobytes() == want.tobytes()


def test_ar1_filter_chained_blocks_are_bit_identical_to_chained_lfilter():
    """Blocks chained through the last output (as the generator does), 30 blocks of odd lengths, 60 streams."""
    rng = np.random.default_rng(11)
    a, b, y = _ordinary_streams(rng, 60)
    y_ref = y.copy()
    for t_len in rng.integers(1, 300, 30):
        noise = rng.standard_normal((t_len, 60))
        got, want = ar1_filter(a, b, noise, y), _lfilter_streams(a, b, noise, y_ref)
        assert got.tobytes() == want.tobytes()
        y, y_ref = got[-1], want[-1]


def _reference_gauss_markov(names, params, *, dt_s, seed, block, n_steps):
    """tau_w as the generator computed it before the change (per-stream lfilter, deviation chained through
    zi), rebuilt from the documented definition: the same streams, x_0 from their first normal, then blocks."""
    m = len(names)
    mean = np.array([p.mean if p.enabled else (0.0,) * 3 for p in params])
    sigma = np.array([p.sigma if p.enabled else (0.0,) * 3 for p in params])
    a = np.exp(-np.array([p.gamma_w for p in params]) * dt_s)
    b = sigma * np.sqrt(1.0 - a**2)
    rngs = [[stream(seed, "tau_w", name, ax) for ax in AXES] for name in names]
    dev = sigma * np.array([[r.standard_normal() for r in row] for row in rngs])
    out = [mean + dev]
    while len(out) < n_steps + 1:
        noise = np.array([[r.standard_normal(block) for r in row] for row in rngs]).transpose(2, 0, 1)
        ys = np.empty_like(noise)
        for i in range(m):
            for j in range(3):
                ys[:, i, j], _ = lfilter([b[i, j]], [1.0, -a[i, j]], noise[:, i, j], zi=[a[i, j] * dev[i, j]])
        dev = ys[-1]
        out.extend(ys + mean)
    return np.array(out[:n_steps + 1])


@pytest.mark.parametrize("params", [
    [P, DisturbanceParams(), DisturbanceParams(sigma=(1.0, 2.0, 3.0)), DisturbanceParams(gamma_w=(9.0, 1e-3, 2.0))],
    [P, DisturbanceParams(), DisturbanceParams(sigma=(0.0, 2.0, -0.0)), DisturbanceParams(enabled=False)],
], ids=["all-random", "with-zero-streams"])
def test_generator_is_bit_identical_to_the_lfilter_version(params):
    names = ["F1", "F2", "F3", "F4"]
    want = _reference_gauss_markov(names, params, dt_s=0.01, seed=9, block=100, n_steps=1000)
    gm = GaussMarkov(names, params, dt_s=0.01, seed=9, block=100)
    got = np.array([gm.value.copy()] + [gm.advance().copy() for _ in range(1000)])
    assert got.tobytes() == want.tobytes()


# ------------------------------------------------------------------------------------------ block draw
def test_take_equals_step_by_step_advance():
    names = ["F1", "F2", "F3"]
    params = [DisturbanceParams(), DisturbanceParams(sigma=(1.0, 2.0, 3.0)), DisturbanceParams(enabled=False)]
    one = GaussMarkov(names, params, dt_s=1e-3, seed=4, block=64)
    bulk = GaussMarkov(names, params, dt_s=1e-3, seed=4, block=64)
    want = np.array([one.advance() for _ in range(364)])
    parts, i = [], 0
    for n in (0, 1, 5, 63, 0, 64, 100, 67, 64):  # empty draws, and block boundaries crossed at odd places
        got = bulk.take(n)
        assert got.shape == (n, 3, 3)
        parts.append(got)
        i += n
        if n:
            assert np.array_equal(bulk.value, want[i - 1])
    assert np.array_equal(np.concatenate(parts), want)
    assert np.array_equal(bulk.advance(), one.advance())  # the state after take() is the same


def test_take_writes_into_out_and_checks_its_shape():
    gm = GaussMarkov(["A", "B"], [P] * 2, dt_s=0.01, seed=2, block=16)
    ref = GaussMarkov(["A", "B"], [P] * 2, dt_s=0.01, seed=2, block=16)
    buf = np.full((41, 2, 3), np.nan)
    assert gm.take(40, out=buf[1:]) is not None
    assert np.isnan(buf[0]).all() and np.array_equal(buf[1:], ref.take(40))
    with pytest.raises(ValueError, match="shape"):
        gm.take(3, out=np.empty((4, 2, 3)))
    with pytest.raises(ValueError, match=">= 0"):
        gm.take(-1)


def test_no_disturbance_takes_zeros():
    nd = NoDisturbance(2)
    assert nd.take(5).shape == (5, 2, 3) and not nd.take(5).any()
    out = np.ones((3, 2, 3))
    assert nd.take(3, out=out) is out and not out.any()
