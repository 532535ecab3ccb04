"""Leader trajectories: analytic derivatives vs finite differences, geometry, validation."""

from __future__ import annotations

import numpy as np
import pytest

from auv_mujoco.errors import ConfigError
from auv_mujoco.frames import wrap_angle
from auv_mujoco.world.leaders import (
    TRAJECTORY_KINDS,
    Circle,
    Offset,
    Sine,
    StraightLine,
    Trajectory,
    WaypointSpline,
    evaluate_all,
    make_trajectory,
)

SPLINE_TIMES = np.array([0.0, 15.0, 30.0, 45.0, 70.0])
SPLINE = WaypointSpline(
    waypoints=np.array([[0.0, 0.0], [10.0, 5.0], [20.0, 0.0], [30.0, -8.0], [45.0, 0.0]]),
    times_s=SPLINE_TIMES,
)
CIRCLE = Circle(center=(5.0, -3.0), radius_m=10.0, angular_rate_rad_s=0.1, phase_rad=0.4)
SINE = Sine(start=(0.0, 0.0), velocity=(0.8, 0.3), amplitude_m=3.0, period_s=20.0)
MORPH = Offset(SINE, (-4.0, 2.0), offset_end_body=(-6.0, 5.0), morph_start_s=5.0, morph_duration_s=20.0)

CASES: dict[str, Trajectory] = {
    "line": StraightLine(start=(1.0, 2.0), velocity=(0.5, -0.3)),
    "line-fixed-heading": StraightLine(start=(0.0, 0.0), velocity=(0.0, 0.0), heading=0.3),
    "circle": CIRCLE,
    "circle-clockwise": Circle(center=(0.0, 0.0), radius_m=8.0, angular_rate_rad_s=-0.2, phase_rad=2.0),
    "circle-fixed-heading": Circle(center=(0.0, 0.0), radius_m=8.0, angular_rate_rad_s=0.2, heading=-1.0),
    "sine": SINE,
    "spline": SPLINE,
    "offset-circle": Offset(CIRCLE, (2.0, -3.0)),
    "offset-spline": Offset(SPLINE, (1.5, 1.0)),
    "offset-of-offset": Offset(Offset(SINE, (1.0, 0.5)), (-2.0, 1.0)),
    "offset-morph": MORPH,
    "offset-fixed-heading": Offset(CIRCLE, (2.0, 1.0), heading=0.7),
}

# Central differences with step h: truncation <= h^2 max|f'''| / 6 = 1.7e-9 max|f'''| (the third
# derivatives of these paths are below ~2 in SI units, so < 4e-9), rounding ~ eps max|f| / h = 2e-10 for
# |f| <= 100 m. Observed errors are <= 3e-9; ATOL = 1e-7 keeps a 30x margin while still catching any
# wrong or missing term (the smallest non-zero derivatives checked are ~1e-3).
H = 1e-4
ATOL = 1e-7


def _sample_times(rng: np.random.Generator) -> np.ndarray:
    t = rng.uniform(-10.0, 100.0, 200)
    # The spline's (and a morph's) jerk jumps at knots: keep the stencils away from them.
    kinks = np.concatenate([SPLINE_TIMES, [5.0, 25.0]])
    return t[np.min(np.abs(t[:, None] - kinks[None, :]), axis=1) > 10 * H]


def _central(f, t: np.ndarray) -> np.ndarray:
    hi, lo = f(t + H), f(t - H)
    d = (hi - lo) / (2 * H)
    d[:, 2] = wrap_angle(hi[:, 2] - lo[:, 2]) / (2 * H)  # yaw is wrapped
    return d


@pytest.mark.parametrize("name", list(CASES))
def test_derivatives_match_central_differences(name: str) -> None:
    traj = CASES[name]
    t = _sample_times(np.random.default_rng(0))
    phi, phi_dot, phi_ddot = traj.evaluate(t)
    assert phi.shape == phi_dot.shape == phi_ddot.shape == (t.size, 3)
    assert np.all(np.isfinite(phi_ddot))
    assert np.all((phi[:, 2] > -np.pi) & (phi[:, 2] <= np.pi))
    np.testing.assert_allclose(phi_dot, _central(traj.phi, t), rtol=0, atol=ATOL)
    fd2 = (traj.phi_dot(t + H) - traj.phi_dot(t - H)) / (2 * H)
    np.testing.assert_allclose(phi_ddot, fd2, rtol=0, atol=ATOL)


@pytest.mark.parametrize("name", [n for n in CASES if "fixed" not in n and "offset" not in n])
def test_yaw_is_path_heading(name: str) -> None:
    phi, phi_dot, _ = CASES[name].evaluate(np.linspace(0.0, 90.0, 301))
    path_heading = np.arctan2(phi_dot[:, 1], phi_dot[:, 0])
    np.testing.assert_allclose(wrap_angle(phi[:, 2] - path_heading), 0.0, atol=1e-12)


def test_fixed_heading_is_constant() -> None:
    phi, phi_dot, phi_ddot = CASES["circle-fixed-heading"].evaluate(np.linspace(0, 50, 11))
    np.testing.assert_array_equal(phi[:, 2], -1.0)
    np.testing.assert_array_equal(phi_dot[:, 2], 0.0)
    np.testing.assert_array_equal(phi_ddot[:, 2], 0.0)


def test_circle_geometry() -> None:
    t = np.linspace(0.0, 200.0, 1001)
    phi, phi_dot, phi_ddot = CIRCLE.evaluate(t)
    np.testing.assert_allclose(np.hypot(phi[:, 0] - 5.0, phi[:, 1] + 3.0), 10.0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.hypot(phi_dot[:, 0], phi_dot[:, 1]), 1.0, atol=1e-12)
    np.testing.assert_allclose(phi_dot[:, 2], 0.1, atol=1e-12)
    np.testing.assert_allclose(phi_ddot[:, 2], 0.0, atol=1e-12)
    np.testing.assert_allclose(phi[0], [5.0 + 10 * np.cos(0.4), -3.0 + 10 * np.sin(0.4), 0.4 + np.pi / 2])


def test_sine_lateral_offset() -> None:
    t = np.linspace(0.0, 40.0, 81)
    p = SINE.phi(t)[:, :2]
    e = np.array([0.8, 0.3]) / np.hypot(0.8, 0.3)
    n = np.array([-e[1], e[0]])
    np.testing.assert_allclose(p @ e, np.hypot(0.8, 0.3) * t, atol=1e-12)
    np.testing.assert_allclose(p @ n, 3.0 * np.sin(2 * np.pi * t / 20.0), atol=1e-12)


def _sides(vertices: np.ndarray) -> np.ndarray:
    """(K, 3, 2) triangle vertices -> (K, 3) side lengths."""
    return np.linalg.norm(vertices - np.roll(vertices, -1, axis=1), axis=-1)


@pytest.mark.parametrize("base", [CIRCLE, SINE, SPLINE], ids=["circle", "sine", "spline"])
def test_offset_triangle_keeps_its_shape_and_turns(base: Trajectory) -> None:
    body = np.array([[4.0, 0.0], [-2.0, 3.0], [-2.0, -3.0]])
    leaders = [Offset(base, tuple(o)) for o in body]
    t = np.linspace(-5.0, 95.0, 501)
    phi, _, _ = evaluate_all(leaders, t)
    assert phi.shape == (t.size, 3, 3)
    np.testing.assert_allclose(_sides(phi[..., :2]), np.tile(_sides(body[None]), (t.size, 1)), atol=1e-12)
    # The triangle turns with the base: the nose direction is the base heading.
    nose = phi[:, 0, :2] - phi[:, 1:, :2].mean(axis=1)
    psi_b = base.phi(t)[:, 2]
    np.testing.assert_allclose(wrap_angle(np.arctan2(nose[:, 1], nose[:, 0]) - psi_b), 0.0, atol=1e-12)
    np.testing.assert_array_equal(phi[:, 0, 2], psi_b)


def test_morphing_offset_changes_shape_smoothly() -> None:
    start = np.array([[4.0, 0.0], [-2.0, 3.0], [-2.0, -3.0]])
    end = np.array([[6.0, 0.0], [-3.0, 5.0], [-1.0, -2.0]])
    leaders = [
        Offset(CIRCLE, tuple(a), offset_end_body=tuple(b), morph_start_s=10.0, morph_duration_s=30.0)
        for a, b in zip(start, end, strict=True)
    ]
    phi, _, _ = evaluate_all(leaders, np.array([0.0, 9.99, 40.01, 80.0]))
    np.testing.assert_allclose(_sides(phi[:2, :, :2]), np.tile(_sides(start[None]), (2, 1)), atol=1e-12)
    np.testing.assert_allclose(_sides(phi[2:, :, :2]), np.tile(_sides(end[None]), (2, 1)), atol=1e-12)
    # C2 at the ends of the morph: phi_ddot continuous across t = 10 s and t = 40 s.
    for t_k in (10.0, 40.0):
        a = leaders[1].phi_ddot(np.array([t_k - 1e-7, t_k + 1e-7]))
        np.testing.assert_allclose(a[0], a[1], atol=1e-6)
    o, o_dot, o_ddot = leaders[1].offset(np.array([10.0, 25.0, 40.0]))
    np.testing.assert_allclose(o[1], (start[1] + end[1]) / 2)
    np.testing.assert_allclose(o_dot[[0, 2]], 0.0)
    np.testing.assert_allclose(o_ddot, 0.0, atol=1e-15)  # zero at both ends and, by symmetry, mid-way


def test_spline_through_waypoints_and_c2_continuation() -> None:
    np.testing.assert_allclose(SPLINE.phi(SPLINE_TIMES)[:, :2], SPLINE.waypoints, atol=1e-12)
    for t_end in (SPLINE_TIMES[0], SPLINE_TIMES[-1]):
        eps = 1e-8
        phi, phi_dot, phi_ddot = SPLINE.evaluate(np.array([t_end - eps, t_end + eps]))
        np.testing.assert_allclose(phi[0], phi[1], atol=1e-6)
        # psi_dot is continuous too (the end acceleration is 0); psi_ddot may jump, as the jerk does.
        np.testing.assert_allclose(phi_dot[0], phi_dot[1], atol=1e-6)
        np.testing.assert_allclose(phi_ddot[0, :2], phi_ddot[1, :2], atol=1e-6)
    t_out = np.array([80.0, 200.0, 1e4])
    phi, phi_dot, phi_ddot = SPLINE.evaluate(t_out)
    np.testing.assert_allclose(phi_ddot, 0.0, atol=1e-12)
    np.testing.assert_allclose(phi_dot, np.broadcast_to(SPLINE.phi_dot(70.0), (3, 3)), atol=1e-12)
    straight = SPLINE.phi(70.0)[:2] + (t_out - 70.0)[:, None] * phi_dot[:, :2]
    np.testing.assert_allclose(phi[:, :2], straight, atol=1e-8)


def test_scalar_time_gives_one_pose() -> None:
    phi, phi_dot, phi_ddot = CIRCLE.evaluate(3.0)
    assert phi.shape == phi_dot.shape == phi_ddot.shape == (3,)
    np.testing.assert_allclose(phi, CIRCLE.phi(np.array([3.0]))[0])
    assert evaluate_all([CIRCLE, SINE], 3.0)[0].shape == (2, 3)


def test_make_trajectory_builds_every_kind() -> None:
    params = {
        "line": {"start": [0, 0], "velocity": [1, 0]},
        "circle": {"center": [0, 0], "radius_m": 5, "angular_rate_rad_s": 0.1},
        "sine": {"start": [0, 0], "velocity": [1, 0], "amplitude_m": 2, "period_s": 10},
        "spline": {"waypoints": [[0, 0], [5, 5], [10, 0]], "times_s": [0, 10, 20]},
    }
    assert set(params) == set(TRAJECTORY_KINDS)
    for kind, p in params.items():
        traj = make_trajectory(kind, p)
        assert isinstance(traj, TRAJECTORY_KINDS[kind])
        assert np.all(np.isfinite(traj.phi(np.linspace(0, 30, 7))))
    off = make_trajectory("offset", {"base": {"kind": "circle", **params["circle"]}, "offset_body": [1, 2]})
    assert isinstance(off, Offset) and isinstance(off.base, Circle)


ORIGIN = {"center": [0, 0]}
LINE = {"start": [0, 0], "velocity": [1, 0]}
SINE_P = {"start": [0, 0], "velocity": [1, 0], "amplitude_m": 1}
SPL = [[0, 0], [1, 1]]


@pytest.mark.parametrize(
    ("kind", "params", "match"),
    [
        ("helix", {}, "unknown kind 'helix'; known kinds are circle, line, offset, sine, spline"),
        ("line", {**LINE, "speed": 2}, "unknown parameter.*speed"),
        ("circle", ORIGIN, "missing parameter.*radius_m, angular_rate_rad_s"),
        ("circle", {**ORIGIN, "radius_m": -1, "angular_rate_rad_s": 0.1}, "circle: radius_m must be > 0"),
        ("circle", {**ORIGIN, "radius_m": 1, "angular_rate_rad_s": 0}, "angular_rate_rad_s must be non-zero"),
        ("circle", {"center": [0, 0, 0], "radius_m": 1, "angular_rate_rad_s": 1}, "circle: center must be 2"),
        ("line", {"start": [0, 0], "velocity": [0, 0]}, "line: velocity is zero"),
        ("line", {"start": "ab", "velocity": [1, 0]}, "line: start must be 2"),
        ("line", {**LINE, "heading": float("nan")}, "line: heading must be a finite"),
        ("line", {**LINE, "heading": True}, "line: heading must be a finite"),
        ("sine", {**SINE_P, "period_s": 0}, "sine: period_s must be > 0"),
        ("sine", {**SINE_P, "velocity": [0, 0], "period_s": 5}, "sine: velocity must be non-zero"),
        ("spline", {"waypoints": SPL, "times_s": [0, 0]}, "spline: times_s must be strictly increasing"),
        ("spline", {"waypoints": [[0, 0]], "times_s": [0]}, "spline: waypoints must be an"),
        ("spline", {"waypoints": SPL, "times_s": [0, 1, 2]}, "spline: times_s must be 2 finite"),
        ("spline", {"waypoints": [[0, 0], [1, 0], [0, 0]], "times_s": [0, 1, 2]}, "spline: speed falls to"),
        ("offset", {"base": {"radius_m": 1}, "offset_body": [0, 0]}, "base needs a 'kind'"),
        ("offset", {"base": 3, "offset_body": [0, 0]}, "offset: base must be a Trajectory"),
        (
            "offset",
            {"base": {"kind": "line", **LINE}, "offset_body": [0, 0], "offset_end_body": [1, 1]},
            "offset: morph_duration_s must be > 0",
        ),
    ],
)
def test_make_trajectory_refusals(kind: str, params: dict, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        make_trajectory(kind, params)


def test_spline_with_a_stop_is_fine_with_fixed_heading() -> None:
    traj = WaypointSpline(np.array([[0, 0], [1, 0], [0, 0]]), np.array([0, 1, 2]), heading=0.5)
    assert np.all(traj.phi(np.linspace(0, 3, 7))[:, 2] == 0.5)
