"""Every scenario key that changes the physics or the law changes the run, and in the way the key says.

For each key a short run of the heterogeneous fleet (tests/fleet_fixtures.py) with one value changed is
checked by the oracle of tests/hand_reference.py *with the changed scenario*: the recorded law signals must be
eqs. (58)-(65) with the new gains/network/Mbar, every recorded step must be eq. (3) with the new vehicle
parameters, integrator and step, f must be eq. (5), and the recorded disturbance and current must be the
Gauss-Markov processes with the new parameters driven by the same seeded normals as the base run (exactly:
same seed, same names, so the innovations agree to round-off; a different seed must give other innovations).
A key the loop ignored would leave the run equal to the base run, or fail the oracle with the new values.
"""

from __future__ import annotations

import fleet_fixtures as ff
import hand_reference as hr
import numpy as np
import pytest

from auv_mujoco.loop.closed_loop import ClosedLoop

KEYS = {
    # vehicle (Table 1), fleet-wide and per follower (F3 takes the fleet-wide values)
    "vehicle.m11_kg": 215.0,
    "vehicle.m22_kg": 290.0,
    "vehicle.m33_kgm2": 70.0,
    "vehicle.d_lin": [50.0, 140.0, 65.0],
    "vehicle.d_quad": [130.0, 150.0, 60.0],
    "followers.0.vehicle.m11_kg": 250.0,
    "followers.1.vehicle.m22_kg": 260.0,
    "followers.3.vehicle.m33_kgm2": 90.0,
    "followers.0.vehicle.d_lin": [40.0, 160.0, 30.0],
    "followers.1.vehicle.d_quad": [60.0, 300.0, 150.0],
    # disturbance (Gauss-Markov), fleet-wide and per follower
    "disturbance.mean": [40.0, 5.0, -4.0],
    "disturbance.sigma": [5.0, 40.0, 1.0],
    "disturbance.gamma_w": [3.0, 0.1, 1.0],
    "disturbance.enabled": False,
    "followers.2.disturbance.sigma": [0.0, 12.0, 9.0],
    "followers.0.disturbance.gamma_w": [0.05, 4.0, 0.7],
    # initial state
    "followers.1.eta0": [-3.0, 0.5, 1.0],
    "followers.2.nu0": [0.5, -0.3, 0.2],
    # network weights
    "network.edges": ["F1 <- L1", ["F1", "F4", 2.0], ["F2", "L2", 0.5], "F2 <- F1", "F3 <- L3", ["F3", "L1", 0.4],
                      ["F3", "F2", 3.0], ["F4", "F3", 1.3], "F4 <- L2", "F4 <- F1"],
    # the law
    "controller.kind": "ndsc",
    "controller.nominal_mass_scale": [1.2, 0.7, 1.1],
    "controller.gains.k1": [2.0, 8.0, 5.0],
    "controller.gains.k2": [600.0, 1700.0, 120.0],
    "controller.gains.kappa": [500.0, 4000.0, 300.0],
    "controller.gains.Gamma": 20000.0,
    "controller.gains.k_W": 0.05,
    "controller.gains.gamma_s": 0.01,
    "controller.neural.n_hidden": 11,
    "controller.neural.activation": "tanh",
    "controller.neural.sigmoid_a": 3.0,
    "controller.neural.bias": -0.5,
    "controller.neural.t_d_s": 0.01,
    "controller.neural.nu_scale": [2.0, 1.0, 0.2],
    "controller.neural.tau_scale": [400.0, 1500.0, 80.0],
    "controller.neural.weight_scale": 0.4,
    "controller.neural.seed": 9,
    # the laws' initial states (reconstructed choices)
    "controller.initial.nu_d": "zero",
    "controller.initial.nu_hat": "zero",
    "controller.initial.weights": "random",
    # time
    "simulation.timestep_s": 0.001,
    "simulation.control_period_s": 0.002,
    "simulation.integrator": "Euler",
    "simulation.seed": 12,
}

CURRENT_KEYS = {
    "current.speed_mps": 0.6,
    "current.direction_rad": -1.0,
    "current.speed_sigma_mps": 0.1,
    "current.direction_sigma_rad": 0.4,
    "current.gamma_speed": 2.0,
    "current.gamma_direction": 3.0,
}

RBF = {"controller.neural.activation": "rbf"}


def _run(sc):
    loop = ClosedLoop(sc)
    r = loop.run()
    assert r.status == "ok", r.error
    return r.arrays, loop


@pytest.fixture(scope="module")
def base():
    sc = ff.scenario()
    arrays, _ = _run(sc)
    n = hr.disturbance_innovations(arrays, sc)
    # the innovations are i.i.d. N(0, 1): n = 120 x 4 x 3 = 1440 values, mean within 4/sqrt(n) = 0.11 of 0,
    # std within 4/sqrt(2n) = 0.075 of 1, lag-1 correlation within 4/sqrt(n) of 0 (a wrong sqrt(1 - a^2) scale
    # or a repeated sample in the block draw breaks these)
    flat = n.reshape(len(n), -1)
    assert abs(flat.mean()) < 4 / np.sqrt(flat.size) and abs(flat.std() - 1) < 4 / np.sqrt(2 * flat.size)
    lag1 = np.sum(flat[1:] * flat[:-1]) / np.sum(flat[:-1] ** 2)
    assert abs(lag1) < 4 / np.sqrt(flat[1:].size)
    return sc, arrays, n


@pytest.fixture(scope="module")
def current_base():
    sc = ff.scenario(current=ff.CURRENT)
    arrays, _ = _run(sc)
    return sc, arrays, hr.disturbance_innovations(arrays, sc), hr.current_check(arrays, sc)


def _oracle(sc, arrays, loop):
    hr.check_law(arrays, sc, loop.controller.features)
    hr.check_plant(arrays, sc)


def _same_normals(name, got, want, k=None):
    """Innovations recovered from two runs with the same seed: equal up to the round-off of recovering them
    (differences of O(sigma) numbers divided by sigma sqrt(1 - a^2) >= sigma * 0.004: measured <= 1e-9)."""
    k = min(len(got), len(want)) if k is None else k
    mask = (got[:k] != 0) & (want[:k] != 0)  # axes switched off in either run carry no innovation
    assert mask.any(), name
    err = np.abs(got[:k][mask] - want[:k][mask]).max()
    assert err < 1e-6, f"{name}: innovations differ by {err:.2e} (same seed must give the same normals)"


@pytest.mark.parametrize("key", list(KEYS))
def test_key_changes_the_run_as_it_says(key, base):
    _, a0, n0 = base
    sc = ff.scenario(**{key: KEYS[key]})
    arrays, loop = _run(sc)
    _oracle(sc, arrays, loop)
    n = hr.disturbance_innovations(arrays, sc)
    if key == "simulation.seed":
        assert np.abs(n - n0).max() > 0.1
    elif key == "simulation.control_period_s" or key != "disturbance.enabled":  # one draw per control step: the same normals, half as many
        _same_normals(key, n, n0)
    else:
        assert not arrays["tau_w"].any()
    if key.endswith("eta0"):
        assert np.array_equal(arrays["eta"][0, 1], KEYS[key])
    if key.endswith("nu0"):
        np.testing.assert_allclose(arrays["nu"][0, 2], KEYS[key], rtol=1e-14, atol=1e-15)
    if key == "simulation.control_period_s":
        assert len(arrays["t_s"]) == round(sc.simulation.duration_s / 0.002)
    k = min(len(arrays["t_s"]), len(a0["t_s"]))
    assert not np.array_equal(arrays["eta"][k - 1], a0["eta"][k - 1]), "the key did not change the motion"


@pytest.mark.parametrize("key", list(CURRENT_KEYS))
def test_current_key_changes_the_run_as_it_says(key, current_base):
    _, a0, n0, c0 = current_base
    sc = ff.scenario(current=ff.CURRENT, **{key: CURRENT_KEYS[key]})
    arrays, loop = _run(sc)
    _oracle(sc, arrays, loop)
    _same_normals(key, hr.disturbance_innovations(arrays, sc), n0)
    c = hr.current_check(arrays, sc)
    for j in range(2):
        if c0[:, j].any() and c[:, j].any():
            _same_normals(f"{key} (current)", c[:, j], c0[:, j])
    assert not np.array_equal(arrays["eta"][-1], a0["eta"][-1]), "the key did not change the motion"


def test_rbf_width_changes_the_rbf_network():
    sc_a = ff.scenario(**RBF, **{"controller.neural.rbf_width": 0.6})
    sc_b = ff.scenario(**RBF, **{"controller.neural.rbf_width": 1.4})
    (a, la), (b, lb) = _run(sc_a), _run(sc_b)
    _oracle(sc_a, a, la)
    _oracle(sc_b, b, lb)
    assert not np.array_equal(a["f_hat"][-1], b["f_hat"][-1])


@pytest.mark.parametrize("key,value", [("vehicle.rigid_mass_kg", 120.0), ("vehicle.rigid_inertia_kgm2", 30.0),
                                       ("followers.1.vehicle.rigid_mass_kg", 100.0)])
def test_rigid_added_split_does_not_change_the_run_even_in_a_current(key, value, current_base):
    """Not a key that changes the physics: with a uniform, irrotational current the planar forces depend on
    the split M = M_RB + M_A only through M (surge -m22 v r + (a22 - a11) r v_c with a22 - a11 = m22 - m11,
    and likewise in sway and yaw), so the run equals the base run to round-off (measured: bit for bit)."""
    _, a0, _, _ = current_base
    arrays, _ = _run(ff.scenario(current=ff.CURRENT, **{key: value}))
    assert np.abs(arrays["eta"] - a0["eta"]).max() < 1e-12


def test_constant_current_is_exactly_the_configured_vector():
    sc = ff.scenario(current={"speed_mps": 0.5, "direction_rad": np.pi / 2})
    arrays, _ = _run(sc)
    # direction pi/2: towards east (+y), not north
    np.testing.assert_allclose(arrays["current_world"], np.tile([0.0, 0.5, 0.0], (len(arrays["t_s"]), 1)),
                               atol=1e-15)
    hr.check_plant(arrays, sc)


def _sine_offset_leaders(d, t):
    """Hand evaluation of the fixture's leaders: a sine base path and body-frame offsets (leaders.py docs).

    Base p(t) = start + v t + A sin(w t) n (n = v / |v| turned +90 deg), heading psi = atan2(p_dot),
    leader = p + R(psi) o; rates p_dot + psi_dot J R o and psi_dot = (x' y'' - y' x'') / |p'|^2."""
    b = d["paths"]["base"]
    start, v = np.array(b["start"], float), np.array(b["velocity"], float)
    amp, w = b["amplitude_m"], 2 * np.pi / b["period_s"]
    n = np.array([-v[1], v[0]]) / np.hypot(*v)
    out, out_dot = [], []
    for ld in d["leaders"]:
        o = np.array(ld["offset"], float)
        rows, rows_dot = [], []
        for tk in t:
            p = start + v * tk + amp * np.sin(w * tk) * n
            pd = v + amp * w * np.cos(w * tk) * n
            pdd = -amp * w * w * np.sin(w * tk) * n
            psi = np.arctan2(pd[1], pd[0])
            r = (pd[0] * pdd[1] - pd[1] * pdd[0]) / (pd @ pd)
            R = np.array([[np.cos(psi), -np.sin(psi)], [np.sin(psi), np.cos(psi)]])
            ro = R @ o
            rows.append([*(p + ro), psi])
            rows_dot.append([*(pd + r * np.array([-ro[1], ro[0]])), r])
        out.append(rows)
        out_dot.append(rows_dot)
    return np.array(out).transpose(1, 0, 2), np.array(out_dot).transpose(1, 0, 2)


LEADER_KEYS = {
    "paths.base.start": [1.0, -2.0],
    "paths.base.velocity": [0.3, 0.6],
    "paths.base.amplitude_m": 9.0,
    "paths.base.period_s": 5.0,
    "leaders.1.offset": [-3.0, 1.0],
}


@pytest.mark.parametrize("key", [None, *LEADER_KEYS])
def test_leader_keys_move_the_leaders_the_law_sees(key, base):
    """The leaders' recorded poses and rates are the sine path with its offsets (hand-evaluated with the
    changed value; 1e-12 m covers the round-off of ~10 m numbers), and the law uses them (oracle)."""
    changes = {} if key is None else {key: LEADER_KEYS[key]}
    sc = ff.scenario(**changes)
    arrays, loop = _run(sc)
    phi, phi_dot = _sine_offset_leaders(ff.data(**changes), arrays["t_s"])
    np.testing.assert_allclose(arrays["leaders_eta"], phi, rtol=0, atol=1e-12)
    np.testing.assert_allclose(arrays["leaders_eta_dot"], phi_dot, rtol=0, atol=1e-12)
    hr.check_law(arrays, sc, loop.controller.features)
    if key is not None:
        assert not np.array_equal(arrays["tau"][-1], base[1]["tau"][-1])
