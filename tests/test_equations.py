"""Eq. (3) and eqs. (58)-(65) term by term against the hand computation of tests/hand_reference.py.

Every case has distinct per-axis values and per-vehicle parameters (a swapped axis or vehicle cannot cancel),
and runs on both paths: the numpy reference (native.override("off")) and the native one ("all"). The hand
values are propagated from the same inputs, so the differences are round-off; each tolerance is ~1000x the
measured round-off (stated at the assert) and far below the effect of any wrong term (a 1 % change of one
parameter moves the compared quantity by >= 1e-6 relative).
"""

from __future__ import annotations

import fleet_fixtures as ff
import hand_reference as hr
import numpy as np
import pytest

from auv_mujoco import native
from auv_mujoco.loop.closed_loop import ClosedLoop
from auv_mujoco.plant.fleet import Plant
from auv_mujoco.plant.hydrodynamics import (
    coriolis_matrix,
    coriolis_times_nu,
    damping_matrix,
    damping_times_nu,
    hydro_force,
    nu_dot,
    unknown_dynamics,
)
from auv_mujoco.plant.params import FleetParams, VehicleParams
from auv_mujoco.plant.scene import build_scene
from controllers import NDSC, PNDSC, Gains, Messages, NeuralConfig
from controllers.neural import FeatureMap

VEHICLES = [
    VehicleParams(m11_kg=230.0, m22_kg=310.0, m33_kgm2=95.0, d_lin=(60.0, 130.0, 45.0), d_quad=(90.0, 240.0, 70.0),
                  rigid_mass_kg=190.0, rigid_inertia_kgm2=55.0),
    VehicleParams(m11_kg=170.0, m22_kg=205.0, m33_kgm2=62.0, d_lin=(85.0, 95.0, 58.0), d_quad=(120.0, 170.0, 115.0),
                  rigid_mass_kg=150.0, rigid_inertia_kgm2=40.0),
    VehicleParams(),
    VehicleParams(m11_kg=260.0, m22_kg=280.0, m33_kgm2=110.0, d_lin=(75.0, 105.0, 40.0), d_quad=(80.0, 210.0, 95.0),
                  rigid_mass_kg=120.0, rigid_inertia_kgm2=100.0),
]
HAND = [hr.vehicle_dict(v) for v in VEHICLES]
FLEET = FleetParams.stack(VEHICLES)
MODES = ["off", "all"]


def _states(rng, n=4):
    nu = rng.uniform(-1, 1, (n, 3)) * [1.2, 0.7, 0.5]
    tau = rng.uniform(-1, 1, (n, 3)) * [300, 200, 60]
    tau_w = rng.normal(0, 1, (n, 3)) * [30, 25, 8]
    return nu, tau, tau_w


# ------------------------------------------------------------------------------------------- eq. (3), numpy
@pytest.mark.parametrize("with_current", [False, True])
def test_acceleration_and_f_term_by_term(with_current):
    rng = np.random.default_rng(0)
    mbar = FLEET.mass * np.array([0.9, 1.15, 0.8]) * rng.uniform(0.8, 1.2, (len(VEHICLES), 1))
    for _ in range(20):
        nu, tau, tau_w = _states(rng)
        nu_c = np.zeros((len(VEHICLES), 3))
        nu_c[:, :2] = rng.uniform(-0.5, 0.5, (len(VEHICLES), 2))
        nc = nu_c if with_current else None
        got = nu_dot(nu, tau, tau_w, FLEET, nc)
        f = unknown_dynamics(nu, tau, tau_w, FLEET, mbar, nc)
        for i, veh in enumerate(HAND):
            want = hr.accel(nu[i], tau[i], tau_w[i], veh, None if nc is None else nc[i])
            # round-off of a sum of ~5 terms of size <= 1e3 divided by m >= 62: < 1e-13; 1e-11 relative allowed
            np.testing.assert_allclose(got[i], want, rtol=1e-11, atol=1e-12)
            fw = hr.f_unknown(nu[i], tau[i], tau_w[i], veh, mbar[i], None if nc is None else nc[i])
            np.testing.assert_allclose(f[i], fw, rtol=1e-11, atol=1e-9)


def test_coriolis_and_damping_matrices_are_table_1():
    rng = np.random.default_rng(1)
    nu = rng.normal(size=(4, 3))
    C = coriolis_matrix(nu, FLEET.mass)
    D = damping_matrix(nu, FLEET.d_lin, FLEET.d_quad)
    for i, veh in enumerate(HAND):
        u, v, _ = nu[i]
        want_c = np.array([[0, 0, -veh["m22"] * v], [0, 0, veh["m11"] * u], [veh["m22"] * v, -veh["m11"] * u, 0]])
        np.testing.assert_array_equal(C[i], want_c)
        want_d = np.diag([veh["dl"][k] + veh["dq"][k] * abs(nu[i, k]) for k in range(3)])
        np.testing.assert_allclose(D[i], want_d, rtol=1e-15)
    np.testing.assert_allclose(np.einsum("kij,kj->ki", C, nu), coriolis_times_nu(nu, FLEET.mass), rtol=1e-13)
    np.testing.assert_allclose(np.einsum("kij,kj->ki", D, nu), damping_times_nu(nu, FLEET.d_lin, FLEET.d_quad),
                               rtol=1e-13)


def test_still_water_hydro_force_is_c_plus_d_and_current_terms_vanish_at_zero_current():
    rng = np.random.default_rng(2)
    nu, _, _ = _states(rng)
    a = hydro_force(nu, FLEET)
    b = hydro_force(nu, FLEET, np.zeros_like(nu))
    np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)  # C_RB + C_A = C(nu) of Table 1


def test_fleet_params_keep_each_vehicle_in_its_row():
    assert np.array_equal(FLEET.mass[:, 0], [v.m11_kg for v in VEHICLES])
    assert np.array_equal(FLEET.mass[:, 2], [v.m33_kgm2 for v in VEHICLES])
    assert np.array_equal(FLEET.d_quad[:, 1], [v.d_quad[1] for v in VEHICLES])
    assert np.array_equal(FLEET.added[:, 1], [v.m22_kg - v.rigid_mass_kg for v in VEHICLES])
    assert np.array_equal(FLEET.added[:, 2], [v.m33_kgm2 - v.rigid_inertia_kgm2 for v in VEHICLES])


# ------------------------------------------------------------------------------------------- eq. (3), plant
@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("current", [None, (0.3, -0.25, 0.0)])
def test_heterogeneous_plant_steps_equal_the_hand_integrator(mode, current):
    """4 vehicles with their own masses and damping, 60 control steps of 2 x 0.5 ms RK4, random held inputs.

    Measured difference: <= 2e-15 (MuJoCo's RK4 and the hand RK4 are the same scheme); allowed 1e-11. A 1 %
    error in any one mass or damping coefficient moves nu by >= 1e-7 over these steps."""
    names = [f"V{i}" for i in range(len(VEHICLES))]
    with native.override(mode):
        plant = Plant(build_scene(names, [], VEHICLES, timestep_s=0.0005), VEHICLES)
    assert plant.native == (mode == "all" and native.library() is not None)
    rng = np.random.default_rng(3)
    eta = rng.uniform(-3, 3, (4, 3))
    nu, _, _ = _states(rng)
    plant.reset(eta, nu)
    plant.set_current(None if current is None else np.array(current))
    worst = 0.0
    for _ in range(60):
        _, tau, tau_w = _states(rng)
        eta0, nu0 = plant.state()
        acc = plant.acceleration(nu0, tau, tau_w)
        plant.step(tau, tau_w, nstep=2)
        eta1, nu1 = plant.state()
        for i in range(4):
            nc = None if current is None else hr.rot(eta0[i, 2]).T @ np.array(current)
            np.testing.assert_allclose(acc[i], hr.accel(nu0[i], tau[i], tau_w[i], HAND[i], nc), rtol=1e-11,
                                       atol=1e-12)
            e, n = hr.plant_step(eta0[i], nu0[i], tau[i], tau_w[i], HAND[i], h=0.0005, n=2, v_c_world=current)
            worst = max(worst, np.abs(e[:2] - eta1[i, :2]).max(), abs(hr.wrap(e[2] - eta1[i, 2])),
                        np.abs(n - nu1[i]).max())
    assert worst < 1e-11, worst


# ------------------------------------------------------------------------------------------- eqs. (58)-(65)
def _law_case(rng, kind, activation, t_d):
    m, n_l = 4, 3
    a = np.zeros((m, m + n_l))
    a[0, 4], a[0, 3] = 1.0, 0.7
    a[1, 5], a[1, 0] = 1.5, 1.0
    a[2, 6], a[2, 4], a[2, 1] = 0.8, 0.4, 1.0
    a[3, 2], a[3, 5] = 1.3, 1.0
    gains = Gains(k1=(4.0, 6.0, 3.0), k2=(900.0, 1300.0, 170.0), kappa=(1800.0, 2700.0, 750.0), Gamma=8000.0,
                  k_W=0.02, gamma_s=0.03)
    neural = NeuralConfig(n_hidden=6, activation=activation, sigmoid_a=1.7, bias=0.8, t_d_s=t_d,
                          nu_scale=(0.8, 0.6, 0.4), tau_scale=(900.0, 700.0, 150.0), weight_scale=1.2, seed=4)
    mbar = np.array([[180.0, 300.0, 70.0], [150.0, 230.0, 55.0], [210.0, 260.0, 90.0], [240.0, 320.0, 85.0]])
    cls = PNDSC if kind == "pndsc" else NDSC
    ctrl = cls(gains=gains, neural=neural, M_bar=mbar, dt_s=0.001, n_followers=m)
    K = 40
    eta = np.cumsum(rng.normal(0, 0.01, (K, m, 3)), axis=0) + rng.uniform(-3, 3, (m, 3))
    eta[..., 2] = np.array([hr.wrap(x) for x in (eta[..., 2] * 3).ravel()]).reshape(K, m)  # crosses +-pi
    nu = rng.normal(0, 0.3, (K, m, 3))
    phi_l = rng.uniform(-4, 4, (K, n_l, 3))
    phi_dot = rng.normal(0, 0.5, (K, n_l, 3))
    return ctrl, a, gains, neural, mbar, eta, nu, phi_l, phi_dot


@pytest.mark.parametrize("kind", ["pndsc", "ndsc"])
@pytest.mark.parametrize("activation,t_d", [("sigmoid", 0.003), ("tanh", 0.0), ("rbf", 0.002)])
def test_numpy_law_equals_the_hand_law_step_by_step(kind, activation, t_d):
    """40 steps of random measurements and messages: every recorded signal of the numpy law equals eqs.
    (58)-(65) written per follower. Measured difference <= 1e-12 of each signal's scale; allowed 1e-8."""
    rng = np.random.default_rng(7)
    ctrl, a, gains, neural, mbar, eta, nu, phi_l, phi_dot = _law_case(rng, kind, activation, t_d)
    law = hr.HandLaw(kind=kind, gains=gains, neural=neural, mbar=mbar, dt=0.001, adjacency=a,
                     feature_map=FeatureMap(neural))
    hand = law.replay(eta, nu, phi_l, phi_dot)
    got = {k: [] for k in hand}
    ctrl.reset(eta[0], nu[0], Messages(a, eta[0], nu[0], phi_l[0], phi_dot[0]))
    for k in range(len(eta)):
        tau = ctrl.step(eta[k], nu[k], Messages(a, eta[k], nu[k], phi_l[k], phi_dot[k]))
        for key in hand:
            got[key].append(np.array(tau if key == "tau" else getattr(ctrl, key)))
    for key, want in hand.items():
        hr._close(key, np.array(got[key]), want)
    assert np.nanmax(np.abs(hand["f_hat"])) > 1.0  # the network output really entered tau


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("kind", ["pndsc", "ndsc"])
@pytest.mark.parametrize("with_current", [False, True], ids=["still", "current"])
def test_closed_loop_records_what_the_equations_say(mode, kind, with_current):
    """The whole loop (numpy reference or native): the recorded law signals equal the hand law on the recorded
    measurements, each recorded step equals the hand eq. (3) integrator, and the recorded f equals eq. (5)
    with each follower's own M and Mbar = nominal_mass_scale * M (hand_reference: tolerances)."""
    changes = {"controller.kind": kind}
    if with_current:
        changes["current"] = ff.CURRENT
    sc = ff.scenario(**changes)
    with native.override(mode):
        loop = ClosedLoop(sc)
        r = loop.run()
    assert r.status == "ok", r.error
    if mode == "all" and native.library() is not None:
        assert loop.native == "loop"
    hr.check_law(r.arrays, sc, loop.controller.features)
    hr.check_plant(r.arrays, sc)
    hr.disturbance_innovations(r.arrays, sc)
    if with_current:
        hr.current_check(r.arrays, sc)


def test_kinetic_energy_for_any_leading_shape():
    from auv_mujoco.plant.hydrodynamics import kinetic_energy

    rng = np.random.default_rng(4)
    nu = rng.normal(size=(2, 4, 3))
    e = kinetic_energy(nu, FLEET.mass)
    assert e.shape == (2, 4)
    for k in range(2):
        for i, veh in enumerate(HAND):
            want = 0.5 * (veh["m11"] * nu[k, i, 0] ** 2 + veh["m22"] * nu[k, i, 1] ** 2 + veh["m33"] * nu[k, i, 2] ** 2)
            assert e[k, i] == pytest.approx(want, rel=1e-14)


@pytest.mark.parametrize("mode", MODES)
def test_leaders_are_posed_where_they_are_told(mode):
    """The mocap leaders (no dynamics) end up at the commanded (x, y, psi): a swapped coordinate fails."""
    with native.override(mode):
        plant = Plant(build_scene(["A"], ["L1", "L2"]), [VehicleParams()])
    plant.reset([[0.0, 0.0, 0.0]], [[0.0, 0.0, 0.0]], np.array([[1.5, -2.5, 0.7], [-3.25, 4.0, -2.9]]))
    np.testing.assert_allclose(plant.leaders_pose(), [[1.5, -2.5, 0.7], [-3.25, 4.0, -2.9]], atol=1e-12)
    plant.set_leaders(np.array([[7.0, 8.0, 3.0], [-1.0, -2.0, 1.0]]))
    plant.step(np.zeros((1, 3)), np.zeros((1, 3)))
    np.testing.assert_allclose(plant.leaders_pose(), [[7.0, 8.0, 3.0], [-1.0, -2.0, 1.0]], atol=1e-12)
    assert np.all(plant.data.mocap_pos[:, 2] == 0.0)


@pytest.mark.parametrize("mode", MODES)
def test_a_leader_heading_zero_or_pi_has_the_exact_quaternion(mode):
    """q = (cos(psi/2), 0, 0, sin(psi/2)) at psi = 0 and pi: the identity and the half turn about z, finite."""
    with native.override(mode):
        plant = Plant(build_scene(["A"], ["L1", "L2"]), [VehicleParams()])
    plant.reset([[0.0, 0.0, 0.0]], [[0.0, 0.0, 0.0]], np.array([[1.0, 2.0, 0.0], [3.0, 4.0, np.pi]]))
    q = plant.data.mocap_quat[plant.scene.leader_mocap]
    np.testing.assert_allclose(q, [[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]], atol=1e-15)
    np.testing.assert_allclose(plant.leaders_pose()[:, 2], [0.0, np.pi], atol=1e-12)


@pytest.mark.parametrize("cls", [PNDSC, NDSC])
def test_a_law_refuses_to_step_before_reset(cls):
    ctrl = cls(gains=Gains(), neural=NeuralConfig(), M_bar=(200.0, 250.0, 80.0), dt_s=0.001, n_followers=1)
    msg = Messages(np.array([[0.0, 1.0]]), np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 3)))
    with pytest.raises(RuntimeError, match="before reset"):
        ctrl.step(np.zeros((1, 3)), np.zeros((1, 3)), msg)


@pytest.mark.parametrize("mode", MODES)
def test_a_wide_network_is_still_the_hand_law(mode):
    """70 hidden units: sums over 213 terms in the weight-rate norm, where an order left to numpy's reductions would
    differ (pairwise blocks of 128)."""
    sc = ff.scenario(**{"controller.neural.n_hidden": 70, "simulation.duration_s": 0.03})
    with native.override(mode):
        loop = ClosedLoop(sc)
        r = loop.run()
    assert r.status == "ok", r.error
    hr.check_law(r.arrays, sc, loop.controller.features)


@pytest.mark.parametrize("mode", MODES)
def test_the_loop_poses_the_leaders_where_the_law_sees_them(mode):
    sc = ff.scenario(**{"simulation.duration_s": 0.02})
    with native.override(mode):
        loop = ClosedLoop(sc)
        r = loop.run()
    # the last control step posed the leaders at its phi before stepping the plant
    np.testing.assert_allclose(loop.plant.leaders_pose(), r.arrays["leaders_eta"][-1], atol=1e-12)


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("axis", [0, 1, 2])
def test_a_non_finite_command_on_any_axis_is_caught_before_the_plant(mode, axis):
    """A tau_fn hook that returns NaN in one axis of F2: the loop names F2's command, on every axis."""
    from auv_mujoco.errors import DivergenceError

    sc = ff.scenario(**{"simulation.duration_s": 0.01})
    with native.override(mode):
        loop = ClosedLoop(sc)
    loop.start()

    def bad(tau, eta, nu):
        out = tau.copy()
        if loop.k == 3:
            out[1, axis] = np.nan
        return out

    with pytest.raises(DivergenceError, match="the command of F2 is not finite"):
        while not loop.done:
            loop.step(bad)
    assert loop.k == 3
