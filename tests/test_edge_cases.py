"""Edge cases that the mutation run (docs/mutation-testing.md) found untested: argument validation of the laws
and the feature map, and the documented default tolerance of is_inside_hull."""

from __future__ import annotations

import numpy as np
import pytest

from auv_mujoco.analysis.metrics import is_inside_hull
from controllers import NDSC, PNDSC, GainError, Gains, NeuralConfig
from controllers.neural import FeatureMap


def _law(cls=PNDSC, **kw):
    args = {"gains": Gains(), "neural": NeuralConfig(), "M_bar": (200.0, 250.0, 80.0), "dt_s": 0.001,
            "n_followers": 2}
    args.update(kw)
    return cls(**args)


@pytest.mark.parametrize("cls", [PNDSC, NDSC])
def test_one_follower_is_a_valid_fleet(cls):
    assert _law(cls, n_followers=1).M_bar.shape == (1, 3)


@pytest.mark.parametrize("value", [0, -1, True, 2.0, "2"])
def test_bad_follower_counts_are_refused(value):
    with pytest.raises(GainError, match="n_followers"):
        _law(n_followers=value)


@pytest.mark.parametrize("value", [0.0, -0.001, float("nan"), float("inf"), True, "0.001", 0.04, 0.05])
def test_bad_control_periods_are_refused(value):
    """dt_s must be a finite number > 0 and < 2 gamma_s (0.04 s with the default gamma_s = 0.02 s)."""
    with pytest.raises(GainError, match="dt_s"):
        _law(dt_s=value)


def test_a_control_period_just_below_the_filter_limit_is_accepted():
    assert _law(dt_s=0.0399).dt_s == 0.0399


def test_feature_map_input_scale_must_be_positive_but_may_be_below_one():
    fm = FeatureMap(NeuralConfig(n_hidden=3), input_scale=[1.0, 0.5, 2.0])
    assert list(fm.input_scale) == [1.0, 0.5, 2.0] and fm.n_inputs == 3
    for bad in ([1.0, 0.0, 1.0], [1.0, -2.0, 1.0], [1.0, float("nan"), 1.0], [1.0]):
        with pytest.raises(GainError, match="input_scale"):
            FeatureMap(NeuralConfig(n_hidden=3), input_scale=bad)


def test_is_inside_hull_default_tolerance_is_1e_9_m():
    tri = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    pts = np.array([[[-0.95e-9, 0.5], [-1.05e-9, 0.5], [0.2, 0.2], [-1e-3, 0.5]]])
    assert is_inside_hull(pts, tri).tolist() == [[True, False, True, False]]
    assert is_inside_hull(pts, tri, tol=2e-9).tolist() == [[True, True, True, False]]
