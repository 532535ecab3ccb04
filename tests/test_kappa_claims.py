"""The paper's claims about the predictor gain kappa, on the paper scenario (Section 5 gains, seed 1).

Remark 3: "by increasing lambda_min(kappa), one can further decrease the L2 norms of X~2 [the prediction error
nu_hat - nu] and What_dot; i.e., reduce the oscillations in neural adaptive control signals."
Remark 6: "kappa determines the damping of the NN learning" (its formula kappa = 2 sqrt(Gamma) - k2 is for a
unit inertia and |phi| = 1, as in Example 1, where test_example1 uses it; with the Section 5 gains it is
negative, 200 - k2 < 0, so here the damping statement is tested: the NN output oscillates less as kappa grows).

The first 10 s are run (the learning transient: 99.5 % of the 80 s L2 norms accrue there, measured) for
kappa = s * (2000, 2500, 800), s in {0.5, 1, 2, 4}. Measured L2 norms (seed 1):

    s                 0.5      1        2        4
    ||nu_hat - nu||   0.365    0.318    0.268    0.208
    ||What_dot||      13399    11720    9853     7598
    ||d f_hat/dt||    55133    44632    36861    27796

Each doubling of kappa lowers each norm by 12-25 %; the tests require a decrease of at least 5 % per doubling
(a quarter to a half of the measured drop), and that without kappa (s -> 0.01) the norms are larger still.
"""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest

from auv_mujoco.analysis import metrics
from auv_mujoco.loop.closed_loop import simulate
from auv_mujoco.scenario.load import load_scenario

SCALES = (0.01, 0.5, 1.0, 2.0, 4.0)


def _with_kappa(base, s):
    g = base.controller.gains
    return dataclasses.replace(base, controller=dataclasses.replace(
        base.controller, gains=dataclasses.replace(g, kappa=tuple(s * k for k in g.kappa))))


@pytest.fixture(scope="module")
def norms():
    base = load_scenario("paper").with_overrides(duration_s=10.0, controller="pndsc")
    out = {}
    for s in SCALES:
        r = simulate(_with_kappa(base, s))
        assert r.status == "ok", r.error
        a, t = r.arrays, r.arrays["t_s"]
        dt = np.diff(t)[:, None, None]
        out[s] = {
            "prediction_error": metrics.l2_norm(a["nu_hat"] - a["nu"], t),
            "w_hat_dot": metrics.l2_norm(a["w_hat_dot_norm"], t),
            "f_hat_rate": metrics.l2_norm(np.diff(a["f_hat"], axis=0) / dt, t[1:]),
        }
    return out


@pytest.mark.parametrize("what", ["prediction_error", "w_hat_dot"])
def test_remark3_a_larger_kappa_lowers_the_l2_norms(norms, what):
    values = [norms[s][what] for s in SCALES]
    for (lo, hi), (a, b) in zip(itertools.pairwise(SCALES), itertools.pairwise(values), strict=True):
        assert b < 0.95 * a, f"{what}: kappa x{hi} gives {b:.4g}, not 5 % below x{lo} ({a:.4g})"


def test_remark6_kappa_damps_the_learning(norms):
    values = [norms[s]["f_hat_rate"] for s in SCALES]
    for a, b in itertools.pairwise(values):
        assert b < 0.95 * a


def test_the_paper_kappa_sits_where_measured(norms):
    """Guard against a kappa that is silently dropped or rescaled: the Section 5 value's norms are the
    measured ones within 10 % (deterministic run; 10 % absorbs platform round-off many times over)."""
    assert norms[1.0]["prediction_error"] == pytest.approx(0.318, rel=0.1)
    assert norms[1.0]["w_hat_dot"] == pytest.approx(11720, rel=0.1)
