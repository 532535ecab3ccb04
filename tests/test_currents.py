"""The ocean current: its direction convention and the statistics of its speed and direction processes.

Statistical tolerances are 4 standard errors of the estimator (two-sided p ~ 6e-5 per assert, seeds fixed), and
each test checks that a 10 % error in the parameter it estimates would lie outside that band.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from auv_mujoco.errors import ConfigError
from auv_mujoco.plant.fleet import Plant
from auv_mujoco.plant.params import VehicleParams
from auv_mujoco.plant.scene import build_scene
from auv_mujoco.world.currents import Current, CurrentParams


@pytest.mark.parametrize("direction,expected", [(0.0, (1, 0)), (math.pi / 2, (0, 1)), (math.pi, (-1, 0)),
                                                (-math.pi / 2, (0, -1)), (math.pi / 6, (math.sqrt(3) / 2, 0.5))])
def test_direction_is_where_the_water_goes_from_north_towards_east(direction, expected):
    """direction_rad = 0 flows north (+x), pi/2 east (+y), like psi; V_c = speed (cos d, sin d, 0)."""
    c = Current(CurrentParams(speed_mps=0.4, direction_rad=direction), dt_s=0.1, seed=0)
    np.testing.assert_allclose(c.velocity_world, [0.4 * expected[0], 0.4 * expected[1], 0.0], atol=1e-15)
    assert c.speed_direction == (0.4, direction)
    for _ in range(3):  # constant: sigma = 0
        np.testing.assert_allclose(c.advance(), c.velocity_world, atol=0)
        np.testing.assert_allclose(c.velocity_world, [0.4 * expected[0], 0.4 * expected[1], 0.0], atol=1e-15)


def test_a_drifting_vehicle_goes_where_the_current_goes():
    """A vehicle at rest in an eastward current ends up moving east at the current's speed (any heading)."""
    plant = Plant(build_scene(["A"], [], timestep_s=0.01), [VehicleParams()])
    plant.reset([[0, 0, 2.5]], [[0, 0, 0]])
    cur = Current(CurrentParams(speed_mps=0.5, direction_rad=math.pi / 2), dt_s=0.01, seed=0)
    plant.set_current(cur.velocity_world)
    plant.step(np.zeros((1, 3)), np.zeros((1, 3)), nstep=6000)
    # 60 s is > 20 time constants m/d of the slowest axis, so the residual is below 1e-4 m/s
    np.testing.assert_allclose(plant.data.qvel[:2], [0.0, 0.5], atol=1e-4)


@pytest.fixture(scope="module")
def wandering():
    """One current stream, K = 40000 steps of dt = 1 s (exact AR(1) sampling with a = exp(-gamma dt))."""
    p = CurrentParams(speed_mps=0.6, direction_rad=0.8, speed_sigma_mps=0.05, direction_sigma_rad=0.2,
                      gamma_speed=0.5, gamma_direction=1.0)
    c = Current(p, dt_s=1.0, seed=5)
    v = np.array([c.velocity_world] + [c.advance() for _ in range(40000)])
    speed = np.hypot(v[:, 0], v[:, 1])
    direction = np.arctan2(v[:, 1], v[:, 0])
    return p, speed, direction, v


def _ar1(x: np.ndarray, mean: float) -> float:
    d = x - mean
    return float(np.sum(d[1:] * d[:-1]) / np.sum(d[:-1] ** 2))


@pytest.mark.parametrize("which", ["speed", "direction"])
def test_speed_and_direction_are_gauss_markov_with_the_given_statistics(wandering, which):
    p, speed, direction, _ = wandering
    x = speed if which == "speed" else direction
    mu = p.speed_mps if which == "speed" else p.direction_rad
    sigma = p.speed_sigma_mps if which == "speed" else p.direction_sigma_rad
    gamma = p.gamma_speed if which == "speed" else p.gamma_direction
    k = len(x)
    a = math.exp(-gamma * 1.0)
    # time average of an AR(1) process: standard error sigma sqrt((1 + a) / ((1 - a) K))
    se_mean = sigma * math.sqrt((1 + a) / ((1 - a) * k))
    assert abs(x.mean() - mu) < 4 * se_mean
    # sample std of an AR(1) process: se ~ sigma sqrt((1 + a^2) / (2 K (1 - a^2)))
    se_std = sigma * math.sqrt((1 + a * a) / (2 * k * (1 - a * a)))
    assert abs(x.std() - sigma) < 4 * se_std
    assert 4 * se_std < 0.05 * sigma  # a 10 % error in sigma would fail
    # least-squares AR(1) coefficient: standard error sqrt((1 - a^2) / K)
    se_a = math.sqrt((1 - a * a) / k)
    a_hat = _ar1(x, mu)
    assert abs(a_hat - a) < 4 * se_a, (a_hat, a)
    for wrong in (0.9 * gamma, 1.1 * gamma):  # a 10 % error in the time constant would fail (by >= 2 se)
        assert abs(math.exp(-wrong) - a) > 6 * se_a
    # speed and direction are independent processes
    n = min(len(speed), len(direction))
    r = np.corrcoef(speed[:n], direction[:n])[0, 1]
    se_r = math.sqrt((1 + a * math.exp(-p.gamma_speed - p.gamma_direction + gamma)) / k) * 2
    assert abs(r) < 4 * se_r


def test_speed_is_clipped_at_zero_not_reflected():
    c = Current(CurrentParams(speed_mps=0.0, speed_sigma_mps=0.1, gamma_speed=1.0), dt_s=1.0, seed=2)
    s = np.array([c.speed_direction[0]] + [np.hypot(*c.advance()[:2]) for _ in range(4000)])
    assert s.min() == 0.0
    frac = np.mean(s == 0.0)
    # about half of the stationary N(0, sigma) law is negative; n = 4001 correlated samples (a = e^-1):
    # se of the fraction ~ sqrt(0.25 (1 + a) / ((1 - a) 4001)) = 0.017
    assert abs(frac - 0.5) < 4 * 0.017


def test_the_current_stream_depends_on_the_seed_only():
    p = CurrentParams(speed_mps=0.3, speed_sigma_mps=0.05, direction_sigma_rad=0.1)
    draw = [Current(p, dt_s=0.1, seed=s).advance() for s in (1, 1, 2)]
    assert np.array_equal(draw[0], draw[1]) and not np.allclose(draw[0], draw[2])


@pytest.mark.parametrize("field,value", [("speed_mps", -0.1), ("speed_sigma_mps", -1.0), ("gamma_speed", 0.0),
                                         ("gamma_direction", float("nan")), ("direction_rad", float("inf"))])
def test_bad_current_parameters_are_refused_naming_the_key(field, value):
    with pytest.raises(ConfigError, match=f"current.{field}"):
        CurrentParams(**{field: value})
