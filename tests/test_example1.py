"""Example 1 of the paper (Section 3): both laws regulate the scalar system; PNDSC's input is smoother.

The parameters are the reconstructed ones of docs/equations.md (``Example1Params()``); see
controllers/example1.py for why x2d(0) = 0 and what changes with x2d(0) = alpha(0).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from controllers.example1 import Example1Params, Example1Result, run_example1, true_f
from controllers.gains import GainError


@pytest.fixture(scope="module")
def runs() -> dict[str, Example1Result]:
    return {kind: run_example1(kind, Example1Params()) for kind in ("pndsc", "ndsc")}


def test_result_arrays_are_consistent(runs: dict[str, Example1Result]) -> None:
    p = Example1Params()
    for kind, r in runs.items():
        assert r.kind == kind
        for name in ("t_s", "x1", "x2", "x2d", "u", "f", "f_hat", "w_hat_dot_norm"):
            arr = getattr(r, name)
            assert arr.shape == (p.n_steps + 1,), name
            assert np.all(np.isfinite(arr)), name
        assert r.t_s[-1] == pytest.approx(p.duration_s)
        assert r.x1[0] == p.x1_0 and r.x2[0] == p.x2_0
        np.testing.assert_allclose(r.f, true_f(r.t_s, r.x1, r.x2), rtol=1e-12, atol=1e-12)
    assert np.all(np.isnan(runs["ndsc"].xhat2)) and runs["pndsc"].xhat2[0] == p.xhat2_0


@pytest.mark.parametrize("kind", ["pndsc", "ndsc"])
def test_both_laws_regulate_x1(runs: dict[str, Example1Result], kind: str) -> None:
    """|x1| < 0.02 for t >= 10 s.

    Near x = 0, z2 ~ (f - f_hat) / k2 and x1 ~ z2 / k1, so |x1| ~ |f - f_hat| / (k1 k2) = |f - f_hat| / 4.
    With the network error below 10 % of sup |sin t cos^2(t/2)| = 0.77 that is < 0.02. Measured:
    about 9e-4 (PNDSC, whose error is set by the leakage k_W) and 1e-5 (NDSC).
    """
    r = runs[kind]
    late = r.t_s >= 10.0
    assert np.max(np.abs(r.x1[late])) < 0.02


@pytest.mark.parametrize("kind", ["pndsc", "ndsc"])
def test_learning_converges(runs: dict[str, Example1Result], kind: str) -> None:
    """RMS(f - f_hat) over t >= 10 s is < 5 % of RMS f (measured 0.7 % PNDSC, 0.01 % NDSC)."""
    r = runs[kind]
    late = r.t_s >= 10.0
    err = np.sqrt(np.mean((r.f[late] - r.f_hat[late]) ** 2))
    assert err < 0.05 * np.sqrt(np.mean(r.f[late] ** 2))


def test_pndsc_input_is_smaller_and_smoother(runs: dict[str, Example1Result]) -> None:
    """Fig. 1(c): PNDSC's u has a smaller L2 norm, peak and L2 norm of du/dt; What_dot too (Theorem 2).

    Measured with the defaults (dt 1 ms, RK4; a 0.5 ms run agrees within 1 %):
    L2(u) 23.0 vs 49.5, L2(du/dt) 6.33e3 vs 1.30e4, max|u| 287 vs 480, L2(What_dot) 2.6e3 vs 5.1e3.
    The 20 % margin below is far from these ~2x ratios.
    """
    p, n = runs["pndsc"], runs["ndsc"]
    assert p.l2(p.u) < 0.8 * n.l2(n.u)
    assert p.l2(p.u_rate()) < 0.8 * n.l2(n.u_rate())
    assert np.max(np.abs(p.u)) < 0.8 * np.max(np.abs(n.u))
    assert p.l2(p.w_hat_dot_norm) < 0.8 * n.l2(n.w_hat_dot_norm)


def test_initial_prediction_error_drives_the_learning_transient() -> None:
    """Remarks 2 and 5: with xhat2(0) = x2(0) the PNDSC learning transient disappears.

    Measured over 5 s: L2(What_dot) ~ 10 with xhat2(0) = x2(0) against ~2.6e3 with xhat2(0) = 0.1.
    """
    base = Example1Params(duration_s=5.0)
    kicked = run_example1("pndsc", base)
    matched = run_example1("pndsc", dataclasses.replace(base, xhat2_0=base.x2_0))
    assert matched.l2(matched.w_hat_dot_norm) < 0.05 * kicked.l2(kicked.w_hat_dot_norm)
    assert matched.l2(matched.u_rate()) < 0.1 * kicked.l2(kicked.u_rate())


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("k1", -2.0),
        ("k2", math.nan),
        ("kappa", 0.0),
        ("Gamma", math.inf),
        ("k_W", -1.0),
        ("gamma_s", 0.0),
        ("dt_s", 0.0),
        ("duration_s", -1.0),
        ("x1_0", math.nan),
        ("x2d_0", math.inf),
        ("x_scale", (1.0,)),
    ],
)
def test_params_validation_names_the_field(field: str, value: object) -> None:
    with pytest.raises(GainError, match=rf"^example1\.{field}:"):
        Example1Params(**{field: value})


def test_unknown_kind_is_named() -> None:
    with pytest.raises(GainError, match="'mrac'"):
        run_example1("mrac")
