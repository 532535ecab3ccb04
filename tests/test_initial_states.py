"""The laws' initial states are scenario keys ([controller.initial]) and decide the paper's comparison.

The initial-state table of docs/claims-robustness.md (paper scenario, first 20 s, PNDSC / NDSC ratios) is reproduced from the keys on the native
path, and the numpy reference path gives the same trajectories bit for bit on every new key (a short run: the
numpy loop is ~20x slower).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import fleet_fixtures as ff
import hand_reference as hr
import numpy as np
import pytest

from auv_mujoco import native
from auv_mujoco.analysis.summary import compute_summary
from auv_mujoco.errors import ConfigError
from auv_mujoco.loop.closed_loop import ClosedLoop
from auv_mujoco.scenario.load import load_scenario, loads_scenario
from controllers.gains import InitialState

RATIO_KEYS = ("tau_peak_N", "tau_l2", "w_hat_dot_l2", "f_rms_error_transient")


def _paper(kind: str, duration_s: float, **initial) -> object:
    sc = load_scenario("paper").with_overrides(duration_s=duration_s)
    return dataclasses.replace(
        sc, controller=dataclasses.replace(sc.controller, kind=kind, initial=InitialState(**initial))
    )


def _run(sc):
    r = ClosedLoop(sc).run()
    assert r.status == "ok", r.error
    return r


def _ratios(**initial) -> dict[str, float]:
    p, n = (compute_summary(_run(_paper(k, 20.0, **initial))) for k in ("pndsc", "ndsc"))
    return {k: p[k] / n[k] for k in RATIO_KEYS}


@pytest.mark.skipif(native.library() is None, reason="the native core is not built")
def test_the_initial_state_table_from_the_keys_on_the_native_path():
    assert native.native_mode() == "all"
    shipped = _ratios()  # nu_d(0) = alpha(0)
    zero = _ratios(nu_d="zero")
    # measured (this testbed, numpy and native alike): shipped 0.204 / 0.310 / 0.078 / 0.056,
    # zero 1.000 / 0.908 / 0.656 / 0.710. Tolerance 0.01 absolute on every ratio: far below the gaps the
    # claim is about (the smallest change between the columns is 0.6), far above run-to-run noise (none:
    # the runs are deterministic; the margin is for a libm or MuJoCo update)
    want_shipped = {
        "tau_peak_N": 0.204,
        "tau_l2": 0.310,
        "w_hat_dot_l2": 0.078,
        "f_rms_error_transient": 0.056,
    }
    want_zero = {"tau_peak_N": 1.000, "tau_l2": 0.908, "w_hat_dot_l2": 0.656, "f_rms_error_transient": 0.710}
    for k in RATIO_KEYS:
        assert shipped[k] == pytest.approx(want_shipped[k], abs=0.01), k
        assert zero[k] == pytest.approx(want_zero[k], abs=0.01), k
        assert zero[k] > shipped[k] + 0.5, f"{k}: nu_d(0) = 0 should weaken the claim"  # the direction
    # with nu_d(0) = 0 the peak is the first command, -k2 z2 + Mbar alpha(0) / gamma + 0 (What(0) = 0), which
    # the two laws share exactly: the ratio is 1 to round-off
    assert zero["tau_peak_N"] == pytest.approx(1.0, rel=1e-12)


CASES = [
    {},
    {"nu_d": "zero"},
    {"nu_hat": "zero"},
    {"weights": "random", "weights_std": 3.0, "weights_seed": 5},
]


@pytest.mark.skipif(native.library() is None, reason="the native core is not built")
@pytest.mark.parametrize("kind", ["pndsc", "ndsc"])
@pytest.mark.parametrize(
    "initial", CASES, ids=lambda d: ",".join(f"{k}={v}" for k, v in d.items()) or "shipped"
)
def test_numpy_and_native_agree_bit_for_bit_on_the_initial_keys(kind, initial):
    sc = ff.scenario(
        **{"controller.kind": kind, **{f"controller.initial.{k}": v for k, v in initial.items()}}
    )
    with native.override("all"):
        a = _run(sc).arrays
    with native.override("off"):
        b = _run(sc).arrays
    for key in ("eta", "nu", "tau", "f_hat", "nu_hat", "w_hat_dot_norm"):
        assert np.array_equal(a[key], b[key], equal_nan=True), key


def test_random_weights_follow_std_and_seed_and_the_hand_law():
    runs = {}
    for std, seed in ((1.0, 0), (4.0, 0), (1.0, 7)):
        sc = ff.scenario(
            **{
                "controller.initial.weights": "random",
                "controller.initial.weights_std": std,
                "controller.initial.weights_seed": seed,
            }
        )
        loop = ClosedLoop(sc)
        r = loop.run()
        assert r.status == "ok", r.error
        hr.check_law(r.arrays, sc, loop.controller.features)  # What(0) as documented, then eqs. (58)-(65)
        runs[std, seed] = r.arrays["f_hat"][0]
    # f_hat(0) = What(0)^T phi(xi(0)): linear in the std for one seed, another draw for another seed
    np.testing.assert_allclose(runs[4.0, 0], 4.0 * runs[1.0, 0], rtol=1e-12)
    assert not np.allclose(runs[1.0, 7], runs[1.0, 0])


def test_the_defaults_are_the_shipped_choices():
    sc = load_scenario("paper")
    assert sc.controller.initial == InitialState(nu_d="alpha", nu_hat="nu", weights="zero")
    loop = ClosedLoop(sc)
    loop.start()
    st = loop.controller.state
    assert not st.W_hat.any()
    np.testing.assert_array_equal(st.nu_hat, np.zeros((5, 3)))  # nu(0) = 0 in the paper scenario
    assert np.abs(st.nu_d).max() > 0.1  # alpha(0), not 0


@pytest.mark.parametrize(
    "table, message",
    [
        ('nu_d = "half"', "controller.initial.nu_d: unknown nu_d 'half' (known: alpha, zero)"),
        ("weights_std = -1.0", "controller.initial.weights_std: must be > 0"),
        ("weights_seed = -2", "controller.initial.weights_seed: must be an integer >= 0"),
        ('nu_dd = "zero"', "controller.initial.nu_dd: unknown key"),
    ],
)
def test_bad_initial_values_are_one_line_errors(table, message):
    doc = (
        Path(load_scenario("paper").source).read_text(encoding="utf-8") + f"\n[controller.initial]\n{table}\n"
    )
    with pytest.raises(ConfigError) as exc:
        loads_scenario(doc, source="paper.toml")
    assert message in str(exc.value) and "\n" not in str(exc.value)


@pytest.mark.slow
@pytest.mark.skipif(native.library() is None, reason="the native core is not built")
@pytest.mark.parametrize("kind", ["pndsc", "ndsc"])
@pytest.mark.parametrize("nu_d", ["alpha", "zero"])
def test_the_initial_state_table_runs_are_bit_identical_on_the_numpy_path(nu_d, kind):
    """Each 20 s run of the table, numpy loop against native loop (about 20 s of numpy each)."""
    sc = _paper(kind, 20.0, nu_d=nu_d)
    with native.override("all"):
        a = _run(sc).arrays
    with native.override("off"):
        b = _run(sc).arrays
    for key in ("tau", "f_hat", "w_hat_dot_norm", "eta"):
        assert np.array_equal(a[key], b[key]), key
