"""disturbance.kind: the registry of disturbance models, each checked against an independent reference.

* ``sinusoid`` against its closed form, evaluated here element by element with ``math.sin`` in another order of
  operations (tolerance: the rounding bound of :func:`tolerance`);
* ``none`` is zero; ``gauss_markov`` through the registry is the Gauss-Markov model itself, bit for bit;
* followers of different kinds in one scenario: each follower's tau_w is what a scenario of its kind alone gives
  it, bit for bit (the streams are keyed by vehicle name);
* the recorded tau_w of a closed-loop run, numpy and native paths, is the closed form at the control steps;
* bad kinds and keys are one-line errors naming the key, and a written scenario reads back the same.
"""

from __future__ import annotations

import math

import fleet_fixtures as ff
import numpy as np
import pytest

from auv_mujoco import native
from auv_mujoco.errors import ConfigError
from auv_mujoco.loop.closed_loop import ClosedLoop
from auv_mujoco.scenario.load import loads_scenario, parse_scenario
from auv_mujoco.scenario.write import dump_scenario
from auv_mujoco.world.disturbance_kinds import KINDS, DisturbanceParams, Stacked, make_disturbance
from auv_mujoco.world.disturbances import GaussMarkov
from auv_mujoco.world.wave_disturbance import Sinusoid

WAVE = {"kind": "sinusoid", "mean": [5.0, -3.0, 1.0], "amplitude": [30.0, 12.0, 4.0],
        "period_s": [0.05, 0.03, 0.08], "phase_rad": [0.3, -1.2, 2.0]}
"""Periods of a few tens of control steps (the hetero scenario runs 120 steps of 1 ms)."""


def closed_form(p: dict, k: np.ndarray, dt_s: float) -> np.ndarray:
    """(len(k), 3) mean + amplitude sin(2 pi t / period + phase), t = k dt, with math.sin per element."""
    return np.array([[p["mean"][j] + p["amplitude"][j] * math.sin(2.0 * math.pi * (kk * dt_s) / p["period_s"][j]
                                                                    + p["phase_rad"][j]) for j in range(3)]
                     for kk in k])


def tolerance(p: dict, k_max: int, dt_s: float, want: np.ndarray) -> np.ndarray:
    """(3,) the error bound per axis: the code computes the argument as (2 pi / period) t + phase, the closed form
    as 2 pi t / period + phase, so the arguments differ by a few roundings, at most 4 ulps of the largest
    argument, which moves the value by up to amplitude x that; plus 4 ulps of the largest value for sin and the
    sum (measured: 5.3e-14 N at most, against a bound of 1.4e-13 N)."""
    arg = 2.0 * math.pi * k_max * dt_s / np.array(p["period_s"]) + np.abs(p["phase_rad"])
    return np.array(p["amplitude"]) * 4 * np.spacing(arg) + 4 * np.spacing(np.abs(want).max(axis=0))


def test_the_builtin_kinds_and_the_default():
    assert list(KINDS) == ["gauss_markov", "sinusoid", "none"]
    assert DisturbanceParams().kind == "gauss_markov"


def test_sinusoid_is_its_closed_form_and_advance_is_take_across_blocks():
    p = DisturbanceParams(**{k: tuple(v) if isinstance(v, list) else v for k, v in WAVE.items()})
    dt = 0.001
    a = Sinusoid(["A", "B"], [p, p], dt_s=dt, block=7)  # blocks of 7 steps: boundaries inside every take below
    b = Sinusoid(["A", "B"], [p, p], dt_s=dt, block=7)
    seq_a = [a.value.copy()] + [a.advance().copy() for _ in range(40)]
    seq_b = [b.value.copy()]
    for n in (3, 0, 11, 1, 25):
        got = b.take(n)
        seq_b += list(got)
        assert np.array_equal(b.value, seq_b[-1])
    assert np.array_equal(np.array(seq_a), np.array(seq_b))  # advance and take: the same bits
    want = closed_form(WAVE, np.arange(41), dt)
    got = np.array(seq_a)
    assert (np.abs(got[:, 0] - want) <= tolerance(WAVE, 40, dt, want)).all()
    np.testing.assert_array_equal(got[:, 0], got[:, 1])


def test_none_and_disabled_are_zero_and_gauss_markov_is_the_model_itself():
    names = ["F1", "F2"]
    zero = make_disturbance(names, [DisturbanceParams(kind="none")] * 2, dt_s=0.01, seed=3)
    assert not zero.value.any() and not zero.take(5).any() and not zero.advance().any()
    off = make_disturbance(names, [DisturbanceParams(kind="sinusoid", enabled=False)] * 2, dt_s=0.01, seed=3)
    assert not off.take(50).any()
    gm = make_disturbance(names, [DisturbanceParams()] * 2, dt_s=0.01, seed=3)
    ref = GaussMarkov(names, [DisturbanceParams()] * 2, dt_s=0.01, seed=3)
    assert type(gm) is GaussMarkov
    assert np.array_equal(gm.take(300), ref.take(300))


def test_followers_of_different_kinds_each_get_what_their_kind_alone_gives():
    names = ["F1", "F2", "F3", "F4"]
    gmp, wav = DisturbanceParams(), DisturbanceParams(kind="sinusoid", period_s=(0.3, 0.5, 0.7))
    kinds = [gmp, wav, DisturbanceParams(kind="none"), gmp]
    mixed = make_disturbance(names, kinds, dt_s=0.01, seed=9)
    assert isinstance(mixed, Stacked)
    gm_alone = GaussMarkov(["F1", "F4"], [gmp, gmp], dt_s=0.01, seed=9)
    wave_alone = Sinusoid(["F2"], [wav], dt_s=0.01)
    assert np.array_equal(mixed.value[[0, 3]], gm_alone.value)
    steps = np.concatenate([mixed.take(20), [mixed.advance().copy()], mixed.take(1500)])
    gm = np.concatenate([gm_alone.take(20), [gm_alone.advance().copy()], gm_alone.take(1500)])
    assert np.array_equal(steps[:, [0, 3]], gm)  # across GaussMarkov's refill at 1024 steps
    assert np.array_equal(steps[:, 1], wave_alone.take(1521)[:, 0])
    assert not steps[:, 2].any()
    assert np.array_equal(mixed.value, steps[-1])


@pytest.mark.parametrize("mode", ["off", "all"])
def test_a_closed_loop_records_the_closed_form_on_both_paths(mode):
    if mode == "all" and native.library() is None:
        pytest.skip("NATIVE CORE NOT TESTED: the native core is not built")
    d = ff.data(disturbance=WAVE)
    for f in d["followers"]:
        f.pop("disturbance", None)
    d["followers"][2]["disturbance"] = {"kind": "none"}
    sc = parse_scenario(d, source="wave")
    with native.override(mode):
        loop = ClosedLoop(sc)
        r = loop.run()
    assert r.status == "ok", r.error
    tau_w = r.arrays["tau_w"]
    k = np.rint(r.arrays["t_s"] / sc.simulation.control_period_s).astype(int)
    want = closed_form(WAVE, k, sc.simulation.control_period_s)
    for i in (0, 1, 3):
        assert (np.abs(tau_w[:, i] - want) <= tolerance(WAVE, k.max(), sc.simulation.control_period_s, want)).all()
    assert not tau_w[:, 2].any()


def test_native_and_numpy_paths_agree_bit_for_bit_with_a_sinusoid():
    if native.library() is None:
        pytest.skip("NATIVE CORE NOT TESTED: the native core is not built")
    sc = parse_scenario(ff.data(disturbance=WAVE, **{f"followers.{i}.disturbance": None for i in range(4)}),
                        source="wave")
    with native.override("all"):
        a = ClosedLoop(sc).run().arrays
    with native.override("off"):
        b = ClosedLoop(sc).run().arrays
    for key in ("eta", "nu", "tau", "tau_w"):
        assert np.array_equal(a[key], b[key]), key


@pytest.mark.parametrize(
    "top, follower, message",
    [
        ({"kind": "waves"}, None, "disturbance.kind: unknown kind 'waves' (known: gauss_markov, sinusoid, none)"),
        ({"kind": "none", "sigma": [1.0, 1.0, 1.0]}, None,
         "disturbance.sigma: not read by kind 'none' (its keys: none)"),
        (None, {"kind": "waves"}, "followers[2].disturbance.kind: unknown kind 'waves'"),
        (None, {"kind": "sinusoid", "sigma": [1.0, 1.0, 1.0]},
         ("followers[2].disturbance.sigma: not read by kind 'sinusoid' (its keys: mean, amplitude, period_s, "
          "phase_rad, enabled)")),
        (None, {"kind": "sinusoid", "period_s": [1.0, 0.0, 1.0]}, "followers[2].disturbance.period_s[v]: must be > 0"),
        (None, {"kind": 3}, "followers[2].disturbance.kind: expected a string"),
    ],
)
def test_bad_kinds_and_keys_are_one_line_errors(top, follower, message):
    d = ff.data()
    if top is not None:
        d["disturbance"] = top
        for f in d["followers"]:
            f.pop("disturbance", None)
    if follower is not None:
        d["followers"][2]["disturbance"] = follower
    with pytest.raises(ConfigError) as exc:
        parse_scenario(d, source="d.toml")
    assert message in str(exc.value) and "\n" not in str(exc.value), str(exc.value)


def test_a_scenario_of_mixed_kinds_is_written_and_read_back_the_same():
    d = ff.data()
    d["followers"][1]["disturbance"] = dict(WAVE)
    d["followers"][2]["disturbance"] = {"kind": "none"}
    sc = parse_scenario(d, source="mixed-kinds")
    text = dump_scenario(sc)
    again = loads_scenario(text, source="again.toml")
    assert [f.disturbance for f in again.followers] == [f.disturbance for f in sc.followers]
    assert [f.disturbance.kind for f in sc.followers] == ["gauss_markov", "sinusoid", "none", "gauss_markov"]
    assert "sigma" not in text.split('name = "F3"')[1].split("[[followers]]")[0]  # only a kind's own keys


@pytest.mark.parametrize("kind", ["gauss_markov", "sinusoid", "none", "mixed"])
def test_every_model_refuses_a_negative_count_and_a_wrong_buffer(kind):
    params = [DisturbanceParams(kind="none"), DisturbanceParams()] if kind == "mixed" else \
        [DisturbanceParams(kind=kind)] * 2
    model = make_disturbance(["F1", "F2"], params, dt_s=0.01, seed=1)
    name = type(model).__name__
    with pytest.raises(ValueError, match=rf"^{name}\.take: n_steps must be >= 0, got -1$"):
        model.take(-1)
    with pytest.raises(ValueError, match=rf"^{name}\.take: out must have shape \(4, 2, 3\), got \(4, 3, 3\)$"):
        model.take(4, out=np.empty((4, 3, 3)))
    before = model.value.copy()
    assert model.take(0).shape == (0, 2, 3) and np.array_equal(model.value, before)  # take(0) changes nothing
    buf = np.full((5, 2, 3), np.nan)
    assert model.take(5, out=buf) is buf and np.isfinite(buf).all()
