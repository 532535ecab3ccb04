"""Edge cases that the mutation run (docs/mutation-testing.md) found untested: argument validation of the laws
and the feature map, and the documented default tolerance of is_inside_hull."""

from __future__ import annotations

import re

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


@pytest.mark.parametrize("shape", [(3,), (2, 4), (2, 3, 1)])
def test_feature_map_refuses_a_regressor_of_the_wrong_shape(shape):
    """xi must be (M, n): a 1-D vector, a wrong width and an extra axis are each refused by name."""
    fm = FeatureMap(NeuralConfig(n_hidden=3), input_scale=[1.0, 0.5, 2.0])
    assert fm(np.ones((2, 3))).shape == (2, 4)
    with pytest.raises(ValueError, match=rf"xi: expected shape \(M, 3\), got {re.escape(str(shape))}"):
        fm(np.ones(shape))


def test_is_inside_hull_default_tolerance_is_1e_9_m():
    tri = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    pts = np.array([[[-0.95e-9, 0.5], [-1.05e-9, 0.5], [0.2, 0.2], [-1e-3, 0.5]]])
    assert is_inside_hull(pts, tri).tolist() == [[True, False, True, False]]
    assert is_inside_hull(pts, tri, tol=2e-9).tolist() == [[True, True, True, False]]


def test_hull_polygon_of_collinear_points_is_the_segment_between_the_extremes():
    """Qhull has no 2-D hull of collinear points: the ring is the two extreme points along their line."""
    from auv_mujoco.analysis.metrics import hull_polygon

    pts = np.array([[1.0, 1.0], [4.0, 7.0], [2.0, 3.0], [0.0, -1.0], [3.0, 5.0]])  # on y = 2x - 1
    ring = hull_polygon(pts)
    assert ring.shape == (3, 2) and np.array_equal(ring[0], ring[-1])
    assert {tuple(ring[0]), tuple(ring[1])} == {(0.0, -1.0), (4.0, 7.0)}
    # a horizontal line whose first point is the centroid: only the line's own direction ranks the points
    ring = hull_polygon(np.array([[2.0, 0.0], [0.0, 0.0], [4.0, 0.0], [1.0, 0.0], [3.0, 0.0]]))
    assert {tuple(ring[0]), tuple(ring[1])} == {(0.0, 0.0), (4.0, 0.0)}


def test_gauss_markov_defaults_are_the_documented_reconstruction():
    """Tens of newtons (paper.toml and docs/equations.md): mean (20, 10, 5), sigma (20, 20, 5), gamma_w 0.5 1/s."""
    from auv_mujoco.world.disturbance_kinds import DisturbanceParams

    p = DisturbanceParams()
    assert (p.mean, p.sigma, p.gamma_w, p.enabled) == ((20.0, 10.0, 5.0), (20.0, 20.0, 5.0), (0.5, 0.5, 0.5), True)


@pytest.mark.parametrize("kwargs", [{"sigma": (1.0, True, 1.0)}, {"mean": ("a", 1.0, 1.0)},
                                    {"gamma_w": (1.0, 1.0, float("inf"))}])
def test_gauss_markov_entries_must_be_finite_numbers(kwargs):
    from auv_mujoco.errors import ConfigError
    from auv_mujoco.world.disturbance_kinds import DisturbanceParams

    with pytest.raises(ConfigError, match=next(iter(kwargs))):
        DisturbanceParams(**kwargs)


@pytest.mark.parametrize("dt_s", [0.0, -0.01, float("inf"), float("nan")])
def test_gauss_markov_step_must_be_finite_and_positive(dt_s):
    from auv_mujoco.errors import ConfigError
    from auv_mujoco.world.disturbance_kinds import DisturbanceParams
    from auv_mujoco.world.disturbances import GaussMarkov

    with pytest.raises(ConfigError, match="step"):
        GaussMarkov(["A"], [DisturbanceParams()], dt_s=dt_s, seed=0)


def test_the_current_starts_from_its_stationary_law():
    """x_0 ~ N(mu, sigma^2) for speed and direction, not x_0 = mu: over n = 3000 seeds the first samples have
    mean mu (se sigma / sqrt(n)) and standard deviation sigma (se sigma / sqrt(2 n)); 4 se allowed."""
    from auv_mujoco.world.currents import Current, CurrentParams

    p = CurrentParams(speed_mps=0.6, direction_rad=0.8, speed_sigma_mps=0.05, direction_sigma_rad=0.2)
    n = 3000
    x = np.array([Current(p, dt_s=0.1, seed=s).speed_direction for s in range(n)])
    mu, sigma = np.array([0.6, 0.8]), np.array([0.05, 0.2])
    assert np.all(np.abs(x.mean(axis=0) - mu) < 4 * sigma / np.sqrt(n))
    assert np.all(np.abs(x.std(axis=0) - sigma) < 4 * sigma / np.sqrt(2 * n))
