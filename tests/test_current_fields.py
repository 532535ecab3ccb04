"""Current fields that vary in space and time: the formulas against their closed forms and integral properties,
the loop's per-vehicle evaluation, a passive vehicle carried along a streamline, and the keys' errors.

The closed forms here are written from docs/equations.md ("Current fields"), not taken from the package.
"""

from __future__ import annotations

import math
import textwrap

import fleet_fixtures as ff
import hand_reference as hr
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from auv_mujoco.errors import ConfigError
from auv_mujoco.loop.closed_loop import ClosedLoop
from auv_mujoco.loop.recorder import force_arrays
from auv_mujoco.scenario.load import loads_scenario, parse_scenario
from auv_mujoco.world.current_fields import lamb_oseen_world, shear_world, tidal_world
from auv_mujoco.world.currents import CurrentParams, make_current


# ------------------------------------------------------------------------------------------- closed forms
def vortex_hand(x, y, t, *, c, gamma, rc, drift):
    """Lamb-Oseen: v_theta = Gamma / (2 pi r) (1 - exp(-r^2 / rc^2)) along e_theta = (-sin th, cos th), th from
    north towards east, about c + drift t, plus the drift."""
    dx, dy = x - (c[0] + drift[0] * t), y - (c[1] + drift[1] * t)
    r, th = math.hypot(dx, dy), math.atan2(dy, dx)
    vt = 0.0 if r == 0 else gamma / (2 * math.pi * r) * -math.expm1(-r * r / (rc * rc))
    return np.array([drift[0] - vt * math.sin(th), drift[1] + vt * math.cos(th)])


def test_lamb_oseen_is_its_closed_form_and_turns_like_psi():
    rng = np.random.default_rng(1)
    kw = {"centre_m": (3.0, -2.0), "circulation_m2ps": 12.0, "core_radius_m": 2.5, "drift_mps": (0.1, -0.05)}
    x, y = rng.uniform(-20, 20, 200), rng.uniform(-20, 20, 200)
    x[0], y[0] = 3.0 + 0.1 * 7.0, -2.0 - 0.05 * 7.0  # the centre itself at t = 7: the drift only
    x[1], y[1] = x[0] + 1e-7, y[0]  # next to it (the series branch)
    got = lamb_oseen_world(x, y, 7.0, **kw)
    want = np.array([vortex_hand(a, b, 7.0, c=(3.0, -2.0), gamma=12.0, rc=2.5, drift=(0.1, -0.05))
                     for a, b in zip(x, y, strict=True)])
    np.testing.assert_allclose(got[:, :2], want, rtol=1e-12, atol=1e-15)  # a few ulps of the closed form
    assert np.all(got[:, 2] == 0.0)
    # north of a still vortex of Gamma > 0 the water goes east (north towards east, the sense of psi)
    v = lamb_oseen_world(np.array([5.0]), np.array([0.0]), 0.0, centre_m=(0.0, 0.0), circulation_m2ps=1.0,
                         core_radius_m=1.0, drift_mps=(0.0, 0.0))
    assert v[0, 1] > 0 and abs(v[0, 0]) < 1e-18


def test_lamb_oseen_circulation_and_central_vorticity():
    """Around a circle of radius R the circulation is Gamma (1 - exp(-R^2 / rc^2)) (Stokes; the trapezoid rule
    on a periodic integrand is exact to rounding with 4096 points); the vorticity at the centre is
    Gamma / (pi rc^2) (central differences, h = 1e-4 rc: truncation ~ h^2 / rc^2 = 1e-8 relative)."""
    gamma, rc = 7.0, 1.5
    kw = {"centre_m": (0.0, 0.0), "circulation_m2ps": gamma, "core_radius_m": rc, "drift_mps": (0.0, 0.0)}
    for big_r in (0.5, 1.5, 6.0):
        th = np.linspace(0, 2 * math.pi, 4096, endpoint=False)
        v = lamb_oseen_world(big_r * np.cos(th), big_r * np.sin(th), 0.0, **kw)
        tangent = np.stack([-np.sin(th), np.cos(th)], axis=1) * big_r * (2 * math.pi / th.size)
        circ = float(np.sum(v[:, 0] * tangent[:, 0] + v[:, 1] * tangent[:, 1]))
        assert circ == pytest.approx(gamma * (1 - math.exp(-big_r**2 / rc**2)), rel=1e-12)
    h = 1e-4 * rc
    p = np.array([h, -h, 0.0, 0.0]), np.array([0.0, 0.0, h, -h])
    v = lamb_oseen_world(*p, 0.0, **kw)
    vorticity = (v[0, 1] - v[1, 1]) / (2 * h) - (v[2, 0] - v[3, 0]) / (2 * h)  # dvy/dx - dvx/dy
    assert vorticity == pytest.approx(gamma / (math.pi * rc**2), rel=1e-7)


def test_shear_layer_profile_and_no_divergence_across_it():
    kw = {"centre_m": (1.0, 2.0), "speed_mps": 0.4, "direction_rad": 0.3, "width_m": 3.0,
          "orientation_rad": 0.3 + math.pi / 2}
    rng = np.random.default_rng(2)
    x, y = rng.uniform(-30, 30, 100), rng.uniform(-30, 30, 100)
    s = (x - 1.0) * math.cos(0.3 + math.pi / 2) + (y - 2.0) * math.sin(0.3 + math.pi / 2)
    want = 0.4 * np.tanh(s / 3.0)[:, None] * np.array([math.cos(0.3), math.sin(0.3)])
    np.testing.assert_allclose(shear_world(x, y, 0.0, **kw)[:, :2], want, rtol=1e-12, atol=1e-16)
    # V is along e_dir and varies only across the layer, so div V = e_dir . grad u = 0: the water does not
    # change along its own direction (5 m downstream: equal to rounding of s, ~1e-15 m / w)
    d = 5.0 * np.array([math.cos(0.3), math.sin(0.3)])
    np.testing.assert_allclose(shear_world(x + d[0], y + d[1], 0.0, **kw), shear_world(x, y, 0.0, **kw),
                               rtol=0, atol=1e-14)


def test_tidal_hodograph_is_its_ellipse():
    """Over one period the tip of V - residual traces an ellipse of semi-axes A and |e| A: its area
    (shoelace) is pi e A^2 (signed: > 0 turns from north towards east), and at the phase 0 the flood is
    A along the axis."""
    a, e, T, axis = 0.8, 0.35, 600.0, 0.7
    kw = {"speed_mps": 0.1, "direction_rad": -1.0, "amplitude_mps": a, "period_s": T, "phase_rad": 0.0,
          "ellipse": e, "axis_rad": axis}
    res = 0.1 * np.array([math.cos(-1.0), math.sin(-1.0)])
    t = np.linspace(0, T, 20000, endpoint=False)
    v = np.array([tidal_world(ti, **kw)[:2] for ti in t]) - res
    area = 0.5 * float(np.sum(v[:, 0] * np.roll(v[:, 1], -1) - np.roll(v[:, 0], -1) * v[:, 1]))
    assert area == pytest.approx(math.pi * e * a * a, rel=1e-6)  # polygon of 20000 sides: 1e-7 relative
    np.testing.assert_allclose(v[0], a * np.array([math.cos(axis), math.sin(axis)]), atol=1e-15)
    np.testing.assert_allclose(np.hypot(v[:, 0], v[:, 1]).max(), a, rtol=1e-9)
    np.testing.assert_allclose(np.hypot(v[:, 0], v[:, 1]).min(), e * a, rtol=1e-6)


# ------------------------------------------------------------------------------------------- keys
@pytest.mark.parametrize("key,value", [("core_radius_m", 0.0), ("width_m", -1.0), ("ellipse", 1.5),
                                       ("period_s", 0.0), ("amplitude_mps", -0.1), ("centre_m", (1.0,)),
                                       ("kind", "eddy")])
def test_a_bad_key_names_itself(key, value):
    with pytest.raises(ConfigError, match=rf"^current\.{key}"):
        CurrentParams(**{key: value})


def test_a_key_its_kind_does_not_read_is_refused():
    text = textwrap.dedent("""
        name = "x"
        [current]
        kind = "vortex"
        circulation_m2ps = 1.0
        speed_sigma_mps = 0.1
        [[followers]]
        name = "F1"
        eta0 = [0.0, 0.0, 0.0]
        [[leaders]]
        name = "L1"
        [leaders.trajectory]
        kind = "line"
        [network]
        edges = ["F1 <- L1"]
    """)
    with pytest.raises(ConfigError, match=r"current\.speed_sigma_mps.*not read by kind 'vortex'"):
        loads_scenario(text)


# ------------------------------------------------------------------------------------------- the loop
VORTEX = {"kind": "vortex", "centre_m": [8.0, 1.0], "circulation_m2ps": 14.0, "core_radius_m": 4.0,
          "drift_mps": [0.05, -0.03]}


def _passive(current: dict, *, duration_s: float, dt_s: float = 0.01):
    """The heterogeneous fleet with no disturbance, its laws' commands replaced by zero (the tau_fn hook)."""
    sc = ff.scenario(**{"current": current, "disturbance": {"kind": "none"},
                        "simulation": {"duration_s": duration_s, "timestep_s": dt_s, "control_period_s": dt_s,
                                       "seed": 3},
                        **{f"followers.{i}.disturbance": None for i in range(4)}})
    loop = ClosedLoop(sc)
    loop.start()
    zero = np.zeros((len(sc.followers), 3))
    while not loop.done:
        loop.step(lambda tau, eta, nu: zero)
    return sc, loop, loop.result().arrays


def test_each_vehicle_gets_the_field_at_its_own_position_and_time():
    """The recorded current_world (K, M, 3) is the drifting vortex at each vehicle's recorded position at t_k
    (the closed form above), and each plant step is eq. (3) with that vehicle's own current (hand RK4)."""
    sc = ff.scenario(current=VORTEX, **{"simulation.duration_s": 0.05})
    loop = ClosedLoop(sc)
    arrays = loop.run().arrays
    assert loop.native in ("loop", "none")  # the C loop evaluates the vortex itself (or no C core at all)
    cur, eta, t = arrays["current_world"], arrays["eta"], arrays["t_s"]
    assert cur.shape == (len(t), 4, 3)
    kw = {"c": (8.0, 1.0), "gamma": 14.0, "rc": 4.0, "drift": (0.05, -0.03)}
    want = np.array([[vortex_hand(*eta[k, i, :2], t[k], **kw) for i in range(4)] for k in range(len(t))])
    np.testing.assert_allclose(cur[..., :2], want, rtol=1e-12, atol=1e-15)
    assert np.ptp(cur[0, :, 0]) > 0.05  # the vehicles do see different water
    hr.check_plant(arrays, sc)


def test_the_force_parts_use_each_vehicles_current():
    """force_current (K, M, 3) from a per-vehicle record equals the parts computed vehicle by vehicle with a
    uniform record of that vehicle's own current."""
    sc = ff.scenario(current=VORTEX, **{"simulation.duration_s": 0.01})
    arrays = ClosedLoop(sc).run().arrays
    fleet = ClosedLoop(sc).plant.fleet
    both = force_arrays(arrays, fleet)
    for i in range(4):
        one = dict(arrays, current_world=arrays["current_world"][:, i, :])
        alone = force_arrays(one, fleet)["force_current"][:, i]
        np.testing.assert_allclose(both["force_current"][:, i], alone, rtol=1e-13, atol=1e-12)


def test_a_passive_vehicle_in_a_shear_layer_follows_its_streamline():
    """No thrust, no disturbance, a steady shear layer: once the relative velocity has decayed (t0 = 12 s >
    4 m/d_lin of the slowest axis of the fleet, 3.5 s) each vehicle moves with the water. Its path over [t0,
    T] is the streamline through its position at t0, integrated independently (solve_ivp, DOP853, rtol 1e-11).
    The tolerance: the relative velocity decays at least as exp(-t d_lin / m) (the quadratic damping only
    speeds it up), so after t0 it adds at most tau_max |nu_r(t0)| <= tau_max exp(-t0 / tau_max) (|nu0| + U) to
    the path (tau_max = max m / d_lin); 20 % more for the change of the water's speed as that residual moves
    the vehicle across the layer. About 0.1 m, against paths of 5 to 9 m."""
    cur = {"kind": "shear", "centre_m": [-2.5, -4.5], "speed_mps": 0.5, "direction_rad": 0.0, "width_m": 2.0,
           "orientation_rad": math.pi / 2}
    sc, _, a = _passive(cur, duration_s=30.0)
    t, eta = a["t_s"], a["eta"]
    j0 = int(np.searchsorted(t, 12.0))

    def field(_t, p):
        return [0.5 * math.tanh((p[1] + 4.5) / 2.0), 0.0]

    tau_max = max(max(f.vehicle.m11_kg / f.vehicle.d_lin[0], f.vehicle.m22_kg / f.vehicle.d_lin[1])
                  for f in sc.followers)
    nu0 = max(math.hypot(*f.nu0[:2]) for f in sc.followers)
    bound = 1.2 * tau_max * math.exp(-t[j0] / tau_max) * (nu0 + 0.5)

    for i in range(4):
        sol = solve_ivp(field, (t[j0], t[-1]), eta[j0, i, :2], method="DOP853", rtol=1e-11, atol=1e-12,
                        t_eval=t[j0:], max_step=1.0)
        err = np.hypot(*(sol.y - eta[j0:, i, :2].T))
        travelled = np.hypot(*(eta[-1, i, :2] - eta[j0, i, :2]))
        assert travelled > 4.0, (i, travelled)
        assert err.max() < bound, (i, err.max(), bound)


def test_a_passive_vehicle_in_a_vortex_follows_its_streamline_within_the_inertial_lag():
    """A steady Lamb-Oseen vortex. On a curved streamline the vehicle needs a relative velocity to accelerate
    with the water: |nu_r| <= max_axis(m / d_lin) |a|, a = v_theta^2 / r the water's centripetal acceleration
    (the quadratic damping only makes it smaller). After t0 = 15 s (> 4 m/d of the slowest axis) the measured
    relative speed must stay within 1.2 times that (20 % for the residual transient and the zero-order hold),
    and the path must stay within the streamline's (solve_ivp) by Gronwall's bound int |nu_r| e^{L (T - t)} dt,
    L the largest velocity gradient on the path."""
    gamma, rc, c = 60.0, 6.0, (12.0, 30.0)
    cur = {"kind": "vortex", "centre_m": list(c), "circulation_m2ps": gamma, "core_radius_m": rc,
           "drift_mps": [0.0, 0.0]}
    sc, _, a = _passive(cur, duration_s=40.0)
    t, eta, nu = a["t_s"], a["eta"], a["nu"]
    j0 = int(np.searchsorted(t, 15.0))
    tau_max = max(max(f.vehicle.m11_kg / f.vehicle.d_lin[0], f.vehicle.m22_kg / f.vehicle.d_lin[1])
                  for f in sc.followers)
    kw = {"c": c, "gamma": gamma, "rc": rc, "drift": (0.0, 0.0)}
    for i in range(4):
        p = eta[j0:, i, :2]
        r = np.hypot(p[:, 0] - c[0], p[:, 1] - c[1])
        vt = gamma / (2 * np.pi * r) * (1 - np.exp(-r**2 / rc**2))
        a_max = float(np.max(vt**2 / r)) * 1.1  # the radius wanders a little off the recorded samples
        lag = 1.2 * tau_max * a_max
        water = np.array([vortex_hand(*q, 0.0, **kw) for q in p])
        psi = eta[j0:, i, 2]
        vel = np.stack([np.cos(psi) * nu[j0:, i, 0] - np.sin(psi) * nu[j0:, i, 1],
                        np.sin(psi) * nu[j0:, i, 0] + np.cos(psi) * nu[j0:, i, 1]], axis=1)
        rel = np.hypot(*(vel - water).T)
        assert rel.max() <= lag, (i, rel.max(), lag)
        sol = solve_ivp(lambda _t, q: vortex_hand(*q, 0.0, **kw), (t[j0], t[-1]), p[0], method="DOP853",
                        rtol=1e-11, atol=1e-12, t_eval=t[j0:])
        err = np.hypot(*(sol.y.T - p).T)
        big_l = float(np.max(vt / r)) * 2.0  # |grad V| <= |dv/dr| + v / r <= 2 v / r outside the core
        span = t[-1] - t[j0]
        bound = lag * (math.expm1(big_l * span) / big_l)
        travelled = float(np.sum(np.hypot(*np.diff(p, axis=0).T)))
        assert bound < 0.1 * travelled  # a bound that means something
        assert err.max() <= bound, (i, err.max(), bound)


def test_a_passive_vehicle_matches_an_independent_ode_of_eq3_in_the_field():
    """Tighter than the streamline: solve_ivp of eq. (3) (hand_reference.accel) with V_c = V(x(t)) evaluated
    continuously. The loop holds V_c over each 10 ms control step at the position at its start, so it lags the
    continuous current by ~dt/2: |dV/dt| dt / 2 <= 3e-3 m/s^2 * 5e-3 s = 1.5e-5 m/s, which over 20 s is
    3e-4 m; 2e-3 m leaves room for the RK4 error (dt^4 terms, far smaller)."""
    gamma, rc, c = 60.0, 6.0, (12.0, 30.0)
    cur = {"kind": "vortex", "centre_m": list(c), "circulation_m2ps": gamma, "core_radius_m": rc,
           "drift_mps": [0.02, 0.01]}
    sc, _, a = _passive(cur, duration_s=20.0)
    kw = {"c": c, "gamma": gamma, "rc": rc, "drift": (0.02, 0.01)}
    t, eta = a["t_s"], a["eta"]
    zero = np.zeros(3)
    for i in (0, 3):
        veh = hr.vehicle_dict(sc.followers[i].vehicle)

        def rhs(tt, s, veh=veh):
            q, qd = s[:3], s[3:]
            vc = vortex_hand(q[0], q[1], tt, **kw)
            return np.concatenate([qd, hr._world_acc(q, qd, zero, zero, veh, vc)])

        f = sc.followers[i]
        s0 = np.concatenate([f.eta0, hr.rot(f.eta0[2]) @ np.asarray(f.nu0)])
        sol = solve_ivp(rhs, (0.0, t[-1]), s0, method="DOP853", rtol=1e-10, atol=1e-12, t_eval=t)
        err = np.hypot(*(sol.y[:2].T - eta[:, i, :2]).T)
        assert err.max() < 2e-3, (i, err.max())
        assert np.hypot(*(eta[-1, i, :2] - eta[0, i, :2])) > 1.0


def test_a_user_field_from_a_file(tmp_path):
    """kind = "field.py:Class" next to the scenario: its velocity is what each vehicle gets."""
    (tmp_path / "field.py").write_text(textwrap.dedent("""
        import numpy as np

        class Ramp:
            def velocity_world(self, x_m, y_m, t_s):
                return np.stack([0.01 * y_m, 0.02 * x_m + 0.1 * t_s], axis=1)
    """))
    d = ff.data(current={"kind": "field.py:Ramp"}, **{"simulation.duration_s": 0.02})
    sc = parse_scenario(d, source=str(tmp_path / "s.toml"), base_dir=tmp_path)
    assert sc.current.kind == f"{tmp_path / 'field.py'}:Ramp"
    loop = ClosedLoop(sc)
    arrays = loop.run().arrays
    assert loop.native != "loop"  # a Python-only field stage: the reference stepper
    eta, t = arrays["eta"], arrays["t_s"]
    want = np.stack([0.01 * eta[..., 1], 0.02 * eta[..., 0] + 0.1 * t[:, None]], axis=-1)
    np.testing.assert_allclose(arrays["current_world"][..., :2], want, rtol=1e-14, atol=1e-16)
    (tmp_path / "field.py").chmod(0o666)
    with pytest.raises(ConfigError, match=r"^current\.kind: .*writable by every user"):
        parse_scenario(d, source=str(tmp_path / "s.toml"), base_dir=tmp_path)


def test_a_user_field_that_returns_nonsense_is_refused(tmp_path):
    (tmp_path / "bad.py").write_text("class Bad:\n    def velocity_world(self, x_m, y_m, t_s):\n"
                                     "        return [[1.0]]\n")
    p = CurrentParams(kind=f"{tmp_path / 'bad.py'}:Bad")
    field = make_current(p, dt_s=0.1, seed=0)
    with pytest.raises(ConfigError, match=r"^current\.kind: .*must return 2 finite rows"):
        field.velocity_world(np.zeros(2), np.zeros(2), 0.0)


def test_a_tidal_current_is_a_time_model_on_the_native_path():
    """tidal is uniform in space: the (K, 3) record of a uniform current, the native stepper allowed, and the
    values the closed form at t_k."""
    tide = {"kind": "tidal", "amplitude_mps": 0.4, "period_s": 0.03, "phase_rad": 0.5, "ellipse": -0.3,
            "axis_rad": 1.0, "speed_mps": 0.05, "direction_rad": 2.0}
    sc = ff.scenario(current=tide, **{"simulation.duration_s": 0.05})
    loop = ClosedLoop(sc)
    arrays = loop.run().arrays
    assert arrays["current_world"].shape == (len(arrays["t_s"]), 3)
    t = arrays["t_s"]
    th = 2 * np.pi * t / 0.03 + 0.5
    major, minor = 0.4 * np.cos(th), -0.3 * 0.4 * np.sin(th)
    vx = 0.05 * math.cos(2.0) + major * math.cos(1.0) - minor * math.sin(1.0)
    vy = 0.05 * math.sin(2.0) + major * math.sin(1.0) + minor * math.cos(1.0)
    np.testing.assert_allclose(arrays["current_world"][:, 0], vx, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(arrays["current_world"][:, 1], vy, rtol=1e-12, atol=1e-15)
    hr.check_plant(arrays, sc)


# ------------------------------------------------------------------------------------------- the C core
def _same(a, b, bitwise, what):
    """Bit for bit when the native core uses numpy's exp/tanh loops (native_lib.bitwise), else to 1e-13."""
    if bitwise:
        assert np.array_equal(a, b, equal_nan=True), (what, np.nanmax(np.abs(a - b)))
    else:
        np.testing.assert_allclose(a, b, rtol=1e-13, atol=1e-15, err_msg=what)


@pytest.mark.parametrize("kind", ["vortex", "shear"])
def test_the_c_field_is_the_python_field(native_lib, kind):
    """auv_field_eval (C) against vortex_world / shear_field (numpy) at random points, the centre itself and
    points on both sides of the series' threshold q = 1e-3."""
    p = CurrentParams(kind=kind, centre_m=(2.0, -1.0), circulation_m2ps=-9.0, core_radius_m=3.0,
                      drift_mps=(0.07, 0.02), speed_mps=0.6, direction_rad=0.4, width_m=2.5, orientation_rad=2.0)
    field = make_current(p, dt_s=0.01, seed=0)
    rng = np.random.default_rng(4)
    n = 257
    t = 3.7
    cx, cy = 2.0 + 0.07 * t, -1.0 + 0.02 * t
    r = np.concatenate([[0.0, 3.0 * math.sqrt(1e-3) * (1 - 1e-9), 3.0 * math.sqrt(1e-3) * (1 + 1e-9)],
                        rng.uniform(0, 30, n - 3)])
    th = rng.uniform(-math.pi, math.pi, n)
    x, y = cx + r * np.cos(th), cy + r * np.sin(th)
    out = np.zeros((n, 3))
    ffi, lib = native_lib.ffi, native_lib.lib
    scratch = np.zeros(2 * n)
    keep = [field.c_params, x, y, scratch, out]
    lib.auv_field_eval(native_lib.math, field.c_kind, ffi.cast("const double *", keep[0].ctypes.data),
                       ffi.cast("const double *", x.ctypes.data), ffi.cast("const double *", y.ctypes.data), t, n,
                       ffi.cast("double *", scratch.ctypes.data), ffi.cast("double *", out.ctypes.data))
    _same(out, field.velocity_world(x, y, t), native_lib.bitwise, kind)
    assert np.abs(out).max() > 0.1


@pytest.mark.parametrize("law", ["pndsc", "cre"])
def test_a_field_runs_in_c_as_in_the_reference(native_lib, law):
    """A drifting vortex through the native loop (batched PNDSC: NativeFleetStepper; per-vehicle CRE:
    NativeVehicleStepper), through step() and through the reference stepper: the same record."""
    from auv_mujoco import native

    sc = ff.scenario(current=VORTEX, **{"simulation.duration_s": 0.08, "controller.kind": law,
                                        **({"controller.gains": None, "controller.neural": None}
                                           if law == "cre" else {})})
    runs = {}
    for mode in ("all", "off"):
        with native.override(mode):
            loop = ClosedLoop(sc)
            runs[mode] = loop.run().arrays
            runs[mode + "-kind"] = loop.native
    assert runs["all-kind"] == "loop" and runs["off-kind"] == "none"
    with native.override("all"):
        loop = ClosedLoop(sc)
        loop.start()
        while not loop.done:
            loop.step()
        stepped = loop.result().arrays
    assert runs["all"]["current_world"].shape == (80, 4, 3)
    for key in runs["off"]:
        assert np.array_equal(stepped[key], runs["all"][key], equal_nan=True), key
        _same(runs["all"][key], runs["off"][key], native_lib.bitwise, key)


@pytest.mark.parametrize("current", [VORTEX, {"kind": "tidal", "amplitude_mps": 0.2, "period_s": 600.0},
                                     {"kind": "shear", "speed_mps": 0.3, "width_m": 4.0}, {}])
def test_a_written_scenario_reads_back_with_its_current(current):
    """dump_scenario writes the keys of the current's kind only (and no kind for the default uniform one), and
    loading that text gives the same CurrentParams."""
    from auv_mujoco.scenario.write import dump_scenario

    sc = ff.scenario(current=current)
    text = dump_scenario(sc)
    again = loads_scenario(text)
    assert again.current == sc.current
    if not current:
        assert "kind" not in text.split("[current]")[1].split("[")[0]
