"""Thrusters (docs/thrusters.md): scenario keys and their validation, allocation, exact first-order
dynamics, the recorded achieved force, and the C loop against the numpy reference (bit for bit)."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import thruster_reference as hand
from hand_reference import check_plant

from auv_mujoco import native
from auv_mujoco.errors import ConfigError
from auv_mujoco.loop.closed_loop import ClosedLoop
from auv_mujoco.plant import allocation
from auv_mujoco.plant.fleet import Plant
from auv_mujoco.plant.params import VehicleParams
from auv_mujoco.plant.scene import build_scene
from auv_mujoco.plant.thrusters import ThrusterBank, ThrusterParams
from auv_mujoco.scenario.load import load_scenario, loads_scenario
from auv_mujoco.scenario.write import dump_scenario

ROOT = Path(__file__).resolve().parents[1]
PAPER = (ROOT / "scenarios" / "paper.toml").read_text()

LAYOUT = """
[[vehicle.thrusters]]
name = "port"
position_m = [-0.5, -0.35]
max_forward_N = 150.0
max_reverse_N = 115.0
time_constant_s = 0.15
[[vehicle.thrusters]]
name = "starboard"
position_m = [-0.5, 0.35]
max_forward_N = 150.0
max_reverse_N = 115.0
time_constant_s = 0.15
[[vehicle.thrusters]]
name = "lateral"
angle_rad = 1.5707963267948966
max_forward_N = 150.0
max_reverse_N = 115.0
time_constant_s = 0.15
"""


def with_thrusters(layout: str = LAYOUT, extra: str = "") -> str:
    return PAPER.replace("[disturbance]", layout + extra + "\n[disturbance]", 1)


def thr(**kw) -> ThrusterParams:
    base = {"max_forward_N": 150.0, "max_reverse_N": 115.0, "time_constant_s": 0.15}
    return ThrusterParams(**{**base, **kw})


THREE = (thr(name="port", position_m=(-0.5, -0.35)), thr(name="starboard", position_m=(-0.5, 0.35)),
         thr(name="lateral", angle_rad=math.pi / 2))


# ------------------------------------------------------------------------------------------- scenario keys
def test_thrusters_load_and_write_back():
    sc = loads_scenario(with_thrusters(), source="t.toml")
    ts = sc.followers[0].vehicle.thrusters
    assert [t.name for t in ts] == ["port", "starboard", "lateral"]
    assert ts[2].angle_rad == pytest.approx(math.pi / 2) and ts[0].rate_limit_Nps is None
    assert loads_scenario(dump_scenario(sc)).followers == sc.followers


def test_default_is_no_thrusters_and_the_written_file_has_no_thruster_key():
    sc = load_scenario("paper")
    assert all(f.vehicle.thrusters == () for f in sc.followers)
    assert "thrusters" not in dump_scenario(sc)


def test_follower_override_replaces_the_list():
    one = "{max_forward_N = 100.0, max_reverse_N = 100.0, time_constant_s = 0.1"
    lay = (f"[{one}, position_m = [0.0, -0.3]}}, {one}, position_m = [0.0, 0.3]}}, "
           f"{one}, angle_rad = 1.5707963267948966}}]")
    text = with_thrusters().replace('name = "F2"', f'name = "F2"\nvehicle = {{ thrusters = {lay} }}', 1)
    sc = loads_scenario(text)
    assert len(sc.followers[1].vehicle.thrusters) == 3
    assert sc.followers[1].vehicle.thrusters[0].max_forward_N == 100.0
    assert sc.followers[0].vehicle.thrusters == loads_scenario(with_thrusters()).followers[0].vehicle.thrusters
    none = with_thrusters().replace('name = "F3"', 'name = "F3"\nvehicle = { thrusters = [] }', 1)
    assert loads_scenario(none).followers[2].vehicle.thrusters == ()


@pytest.mark.parametrize(("change", "key", "what"), [
    (("max_reverse_N = 115.0", "max_reverse_N = -1.0"), "vehicle.thrusters[0].max_reverse_N", "must be >= 0"),
    (("max_forward_N = 150.0", "max_forward_N = -5.0"), "vehicle.thrusters[0].max_forward_N", "must be >= 0"),
    (("time_constant_s = 0.15", "time_constant_s = 0.0"), "vehicle.thrusters[0].time_constant_s", "must be > 0"),
    (("time_constant_s = 0.15", "time_constant_s = -0.1"), "vehicle.thrusters[0].time_constant_s", "must be > 0"),
    (("angle_rad = 1.5707963267948966", "angle_rad = 0.0"), "vehicle.thrusters", "rank 2 < 3"),
    (("max_reverse_N = 115.0", "max_reverse_N = 0.0"), "vehicle.thrusters", "cannot produce every"),
    (("name = \"port\"", "name = \"port\"\nrate_limit_Nps = 0.0"), "vehicle.thrusters[0].rate_limit_Nps",
     "must be > 0"),
    (("name = \"port\"", "name = \"port\"\npropeller = \"cubic\""), "vehicle.thrusters[0].propeller",
     "unknown propeller"),
    (("name = \"port\"", "name = \"port\"\nthrust = 3.0"), "vehicle.thrusters[0].thrust", "unknown key"),
])
def test_bad_thrusters_are_one_line_naming_the_key(change, key, what):
    old, new = change
    text = with_thrusters().replace(old, new) if "reverse_N = 0.0" in new or "angle" in old else \
        with_thrusters().replace(old, new, 1)
    with pytest.raises(ConfigError) as e:
        loads_scenario(text, source="t.toml")
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith(f"t.toml: {key}: ") and what in msg, msg


def test_missing_thruster_key_and_wrong_shape():
    with pytest.raises(ConfigError, match=r"vehicle\.thrusters\[0\]\.time_constant_s: required key missing"):
        loads_scenario(with_thrusters().replace("time_constant_s = 0.15\n", "", 1))
    with pytest.raises(ConfigError, match=r"vehicle\.thrusters: expected an array of tables"):
        loads_scenario(PAPER.replace("[disturbance]", "[vehicle.thrusters]\nmax_forward_N = 1.0\n\n[disturbance]"))


def test_bad_thrusters_exit_2_on_the_command_line(tmp_path, cli):
    bad = tmp_path / "bad.toml"
    bad.write_text(with_thrusters().replace("time_constant_s = 0.15", "time_constant_s = 0.0", 1))
    r = cli("run", bad, "--no-rrd", "--out", tmp_path / "out", cwd=ROOT)
    assert r.returncode == 2, r.stderr
    lines = [ln for ln in r.stderr.strip().splitlines() if ln.strip()]
    assert len(lines) == 1 and "vehicle.thrusters[0].time_constant_s: must be > 0" in lines[0], r.stderr


# ------------------------------------------------------------------------------------------- allocation
def test_allocation_matrix_columns():
    B = allocation.allocation_matrix(np.array([[-0.5, 0.35], [1.0, 0.0]]), np.array([0.0, math.pi / 2]))
    # surge thruster 0.35 m to starboard pushing forward: N = x Fy - y Fx = -0.35; lateral 1 m ahead: N = +1
    np.testing.assert_allclose(B, [[1.0, 0.0], [0.0, 1.0], [-0.35, 1.0]], atol=1e-15)


def _bank(thrusters, dt=0.001, m=1):
    return ThrusterBank([thrusters] * m, dt)


def test_unsaturated_commands_are_produced_exactly_and_saturated_ones_stay_in_range():
    rng = np.random.default_rng(3)
    b = _bank(THREE, m=200)
    small = rng.uniform([-80, -40, -15], [80, 40, 15], (200, 3))
    t = np.zeros((200, 3))
    sat = np.zeros((200, 3))
    allocation.allocate(small, b.count, b.B, b.P, b.lo, b.hi, t, sat)
    assert not sat.any()
    np.testing.assert_allclose(np.einsum("mij,mj->mi", b.B, t), small, rtol=0, atol=1e-9)
    big = rng.uniform([-2000, -2000, -500], [2000, 2000, 500], (200, 3))
    allocation.allocate(big, b.count, b.B, b.P, b.lo, b.hi, t, sat)
    assert sat.any(axis=1).all()
    assert (t <= b.hi + 0).all() and (t >= b.lo - 0).all()
    # against the independent hand allocation (its own pseudo-inverse per subset)
    for i in range(200):
        want, wsat = hand.allocate(big[i], THREE)
        np.testing.assert_allclose(t[i], want, rtol=1e-9, atol=1e-9)
        assert list(sat[i] == 1.0) == wsat


def test_redistribution_uses_the_thrusters_left():
    """Four thrusters (two lateral, at the bow and the stern): a sway-and-yaw demand that asks more than the bow
    thruster has is still met exactly, by moving the rest to the stern and the surge pair."""
    four = (*THREE[:2], thr(name="bow", position_m=(0.6, 0.0), angle_rad=math.pi / 2),
            thr(name="stern", position_m=(-0.6, 0.0), angle_rad=math.pi / 2))
    b = _bank(four)
    t, sat = np.zeros((1, 4)), np.zeros((1, 4))
    demand = [0.0, 280.0, 40.0]
    allocation.allocate(np.array([demand]), b.count, b.B, b.P, b.lo, b.hi, t, sat)
    np.testing.assert_allclose(b.B[0] @ t[0], demand, atol=1e-9)  # still exact
    assert sat[0].tolist() == [0.0, 0.0, 1.0, 0.0] and t[0, 2] == 150.0
    # plain clipping of the unconstrained solution (the bow asks 164.9 N) misses the demand by 15 N in sway
    raw = b.P[0, 15] @ demand
    assert np.abs(b.B[0] @ np.clip(raw, b.lo[0], b.hi[0]) - demand).max() > 10.0


def test_spanning_check():
    B = allocation.allocation_matrix(np.array([[0.0, -0.3], [0.0, 0.3], [0.0, 0.0]]),
                                     np.array([0.0, 0.0, math.pi / 2]))
    assert allocation.spans_every_direction(B, np.array([-1.0, -1, -1]), np.array([1.0, 1, 1]))[0]
    assert not allocation.spans_every_direction(B, np.zeros(3), np.ones(3))[0]  # no reverse: cannot brake
    with pytest.raises(ConfigError, match="thrusters: .*rank 1 < 3"):
        VehicleParams(thrusters=(thr(), thr()))


# ------------------------------------------------------------------------------------------- dynamics
def test_step_response_is_the_exact_first_order_solution():
    dt, tc = 0.001, 0.15
    b = _bank((thr(time_constant_s=tc, position_m=(0, -0.3)), thr(time_constant_s=tc, position_m=(0, 0.3)),
               thr(angle_rad=math.pi / 2)), dt=dt)
    cmd = np.array([[100.0, 0.0, 0.0]])  # 50 N on each surge thruster, within range
    k = np.arange(1, 2001)
    got = np.array([b.step(cmd)[0, 0] for _ in k])
    # T_k = 100 (1 - exp(-k dt / tc)) exactly in continuous time (the step is the exact ZOH solution);
    # round-off of 2000 recursions of a contraction: < 1e-12 N
    np.testing.assert_allclose(got, 100.0 * -np.expm1(-k * dt / tc), rtol=0, atol=1e-10)
    assert np.abs(b.thrust[0, 2]) < 1e-12


def test_rate_limit_and_bounds_hold_at_every_step():
    rng = np.random.default_rng(7)
    ts = tuple(replace(t, rate_limit_Nps=800.0, time_constant_s=0.05) for t in THREE)
    b = _bank(ts, dt=0.01, m=3)
    prev = np.zeros((3, 3))
    for _ in range(500):
        b.step(rng.uniform(-600, 600, (3, 3)))
        assert (np.abs(b.thrust - prev) <= 800.0 * 0.01 * (1 + 1e-12)).all()
        assert (b.thrust <= b.hi).all() and (b.thrust >= b.lo).all()
        prev = b.thrust.copy()


def test_quadratic_map_reaches_the_command_and_lags_the_propeller():
    dt, tc = 0.001, 0.2
    ts = tuple(replace(t, propeller="quadratic", time_constant_s=tc) for t in THREE)
    b = _bank(ts, dt=dt)
    cmd = np.array([[0.0, 100.0, 0.0]])  # 100 N on the lateral thruster: n_cmd = sqrt(100 / 150)
    n_cmd = math.sqrt(100.0 / 150.0)
    for k in range(1, 3001):
        b.step(cmd)
        n = n_cmd * -math.expm1(-k * dt / tc)
        assert b.thrust[0, 2] == pytest.approx(150.0 * n * n, rel=1e-9, abs=1e-9)
    assert b.tau[0, 1] == pytest.approx(100.0 * (1 - math.exp(-15)) ** 2, rel=1e-9)


def test_hand_reference_dynamics_agree_with_the_bank():
    rng = np.random.default_rng(11)
    ts = (replace(THREE[0], rate_limit_Nps=900.0), replace(THREE[1], propeller="quadratic"),
          replace(THREE[2], propeller="quadratic", rate_limit_Nps=400.0))
    cmds = np.repeat(rng.uniform([-400, -300, -60], [400, 300, 60], (40, 1, 3)), 25, axis=0)
    b = _bank(ts, dt=0.002)
    got = np.array([b.step(c).copy() for c in cmds])
    want = hand.replay(cmds, [ts], 0.002)
    np.testing.assert_allclose(got, want["tau"], rtol=1e-9, atol=1e-9)


# ------------------------------------------------------------------------------------------- the closed loop
def _scenario(duration_s: float = 1.0, name: str = "paper_thrusters"):
    sc = load_scenario(name)
    return replace(sc, simulation=replace(sc.simulation, duration_s=duration_s))


@pytest.fixture(scope="module")
def reference_run():
    with native.override("off"):
        loop = ClosedLoop(_scenario(1.0))
        return loop.run()


def test_recorded_arrays_and_limits(reference_run):
    a, sc = reference_run.arrays, reference_run.scenario
    K, M = a["eta"].shape[:2]
    assert a["tau_cmd"].shape == (K, M, 3) and a["thrust_N"].shape == (K, M, 3)
    ts = sc.followers[0].vehicle.thrusters
    hi = np.array([t.max_forward_N for t in ts])
    lo = -np.array([t.max_reverse_N for t in ts])
    assert (a["thrust_N"] <= hi).all() and (a["thrust_N"] >= lo).all()  # every step, every thruster
    assert set(np.unique(a["thrust_saturated"])) <= {0.0, 1.0}
    B = allocation.allocation_matrix(np.array([t.position_m for t in ts]), np.array([t.angle_rad for t in ts]))
    np.testing.assert_allclose(a["tau"], np.einsum("ij,kmj->kmi", B, a["thrust_N"]), rtol=0, atol=1e-9)
    # the transient of the paper's gains saturates: the command is far beyond what the thrusters give
    assert np.abs(a["tau_cmd"]).max() > 10 * np.abs(a["tau"]).max()


def test_independent_replay_of_thrusters_and_plant(reference_run):
    """Held-out style: the hand thrusters from the recorded commands give the recorded thrust and tau, and
    every recorded plant step is the hand eq. (3) integration with that tau."""
    a, sc = reference_run.arrays, reference_run.scenario
    n = 300  # 0.3 s, the whole saturated transient
    want = hand.replay(a["tau_cmd"][:n], [f.vehicle.thrusters for f in sc.followers],
                       sc.simulation.control_period_s)
    np.testing.assert_allclose(a["thrust_N"][:n], want["thrust_N"], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(a["tau"][:n], want["tau"], rtol=1e-9, atol=1e-9)
    assert np.array_equal(a["thrust_saturated"][:n], want["thrust_saturated"])
    check_plant({k: v[:60] for k, v in a.items()}, sc)


def test_resimulation_from_recorded_tau_reproduces_the_trajectory(reference_run):
    a, sc = reference_run.arrays, reference_run.scenario
    with native.override("off"):
        scene = build_scene(sc.follower_names, sc.leader_names, [f.vehicle for f in sc.followers])
        plant = Plant(scene, [VehicleParams()] * len(sc.followers))  # no thrusters: tau is applied as recorded
        plant.reset(np.array([f.eta0 for f in sc.followers]), np.array([f.nu0 for f in sc.followers]))
        assert np.array_equal(plant.state()[0], a["eta"][0])
        for k in range(len(a["t_s"]) - 1):
            plant.step(a["tau"][k], a["tau_w"][k], nstep=sc.simulation.substeps)
            eta, nu = plant.state()
            assert np.array_equal(eta, a["eta"][k + 1]) and np.array_equal(nu, a["nu"][k + 1]), k


def test_native_loop_is_bit_for_bit_the_reference(native_lib, reference_run):
    with native.override("all"):
        loop = ClosedLoop(_scenario(1.0))
        r = loop.run()
        assert loop.native == "loop"
    if not native_lib.bitwise:
        pytest.skip("numpy's float64 loops are not in use: the loop is exact only to round-off")
    for k, v in reference_run.arrays.items():
        assert np.array_equal(v, r.arrays[k], equal_nan=True), k


def test_native_bank_step_mixes_with_numpy(native_lib):
    from auv_mujoco.native.bindings import ThrusterBinding

    rng = np.random.default_rng(5)
    ts = (replace(THREE[0], rate_limit_Nps=900.0), replace(THREE[1], propeller="quadratic"), THREE[2])
    fleet = [ts, (), THREE]
    a, b = ThrusterBank(fleet, 0.001), ThrusterBank(fleet, 0.001)
    cb = ThrusterBinding(native_lib, b)
    for k in range(300):
        cmd = rng.uniform(-500, 500, (3, 3))
        ta = a.step(cmd)
        tb = cb.step(cmd) if k % 2 else b.step(cmd)
        assert np.array_equal(ta, tb) and np.array_equal(a.state, b.state) and np.array_equal(a.saturated, b.saturated)
    assert np.array_equal(a.tau[1], cmd[1])  # the follower without thrusters applies its command


def test_without_thrusters_nothing_changes():
    with native.override("off"):
        loop = ClosedLoop(_scenario(0.05, "paper"))
        assert loop.plant.thrusters is None and loop.plant.n_thrusters == 0
        tau = np.ones((5, 3))
        assert loop.plant.actuate(tau) is tau
        r = loop.run()
    assert not {"tau_cmd", "thrust_N", "thrust_saturated"} & set(r.arrays)


@pytest.mark.parametrize("duration_s", [2.0, pytest.param(20.0, marks=pytest.mark.slow)])
def test_twenty_seconds_of_thrusters_and_plant_against_the_independent_reference(duration_s):
    """The bound: from the recorded commands alone, the hand thrusters (thruster_reference) and the hand
    integration of eq. (3) (hand_reference.plant_step, free-running, never reset to the recording) stay within
    1e-6 m of the recorded 20 s trajectory. Measured: ~1e-13 m (round-off of a damped, open-loop replay)."""
    from hand_reference import plant_step, vehicle_dict

    sc = _scenario(duration_s)
    r = ClosedLoop(sc).run()
    a = r.arrays
    sim = sc.simulation
    ths = [f.vehicle.thrusters for f in sc.followers]
    want = hand.replay(a["tau_cmd"], ths, sim.control_period_s)
    np.testing.assert_allclose(a["tau"], want["tau"], rtol=1e-9, atol=1e-9)
    assert want["thrust_saturated"].mean() > 0.5  # saturation is exercised, not only the linear range
    worst = 0.0
    for i, f in enumerate(sc.followers):
        veh = vehicle_dict(f.vehicle)
        eta, nu = np.array(f.eta0, float), np.array(f.nu0, float)
        for k in range(len(a["t_s"]) - 1):
            eta, nu = plant_step(eta, nu, want["tau"][k, i], a["tau_w"][k, i], veh, h=sim.timestep_s,
                                 n=sim.substeps, integrator=sim.integrator)
            if k % 100 == 99 or k == len(a["t_s"]) - 2:
                worst = max(worst, float(np.hypot(*(eta[:2] - a["eta"][k + 1, i, :2]))))
    print(f"{duration_s:g} s with thrusters vs the independent reference: max position error {worst:.2e} m")
    assert worst <= 1e-6
