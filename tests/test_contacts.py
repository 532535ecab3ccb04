"""MuJoCo contacts between hulls (`physics.contacts`, auv_mujoco.plant.contacts): off leaves the model alone; on,
a head-on collision conserves the rigid-body momentum and the hulls push each other apart."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from auv_mujoco.errors import ConfigError
from auv_mujoco.loop.closed_loop import ClosedLoop
from auv_mujoco.plant.contacts import PhysicsSpec
from auv_mujoco.plant.params import VehicleParams
from auv_mujoco.plant.scene import build_scene
from auv_mujoco.scenario.load import loads_scenario

HEAD_ON = """
name = "head_on"
[simulation]
duration_s = 8.0
[physics]
contacts = {contacts}
[vehicle]
d_lin = [0.0, 0.0, 0.0]
d_quad = [0.0, 0.0, 0.0]
m11_kg = 180.0
m22_kg = 180.0
rigid_mass_kg = 180.0
[disturbance]
kind = "none"
[[followers]]
name = "F1"
eta0 = [-2.0, 0.0, 0.0]
nu0 = [0.5, 0.0, 0.0]
[[followers]]
name = "F2"
eta0 = [2.0, 0.0, 3.141592653589793]
nu0 = [0.3, 0.0, 0.0]
vehicle = {{ m11_kg = 120.0, m22_kg = 120.0, rigid_mass_kg = 120.0 }}
[[leaders]]
name = "L1"
kind = "line"
start = [0.0, 60.0]
velocity = [0.0, 0.0]
heading = 0.0
[network]
edges = ["F1 <- L1", "F2 <- L1"]
"""


def _saved(model: mujoco.MjModel, tmp_path, name: str) -> bytes:
    path = tmp_path / name
    mujoco.mj_saveModel(model, str(path), None)
    return path.read_bytes()


def test_contacts_off_leave_the_model_unchanged(tmp_path):
    names, params = ("F1", "F2"), [VehicleParams()] * 2
    plain = build_scene(names, ("L1",), params)
    off = build_scene(names, ("L1",), params, physics=PhysicsSpec())
    on = build_scene(names, ("L1",), params, physics=PhysicsSpec(contacts=True))
    assert off.xml == plain.xml
    assert _saved(off.model, tmp_path, "off.mjb") == _saved(plain.model, tmp_path, "plain.mjb")
    hull = on.model.geom("F1/hull")
    assert (int(hull.contype[0]), int(hull.conaffinity[0]), int(hull.condim[0])) == (1, 1, 1)
    assert not on.model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT
    assert plain.model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT


def _momentum_run(contacts: bool):
    sc = loads_scenario(HEAD_ON.format(contacts="true" if contacts else "false"))
    loop = ClosedLoop(sc)
    loop.start()
    for _ in range(loop.n_steps):
        loop.step(lambda tau, eta, nu: np.zeros_like(tau))  # no thrust: the hulls coast into each other
    a = loop.result().arrays
    psi = a["eta"][..., 2]
    v_world_x = np.cos(psi) * a["nu"][..., 0] - np.sin(psi) * a["nu"][..., 1]
    rigid = np.array([f.vehicle.rigid_mass_kg for f in sc.followers])
    return a, v_world_x, v_world_x @ rigid


def test_head_on_collision_conserves_momentum():
    a, v, p = _momentum_run(True)
    # they close at 0.8 m/s from 2 m apart (4 m between centres less two 1 m half-lengths): contact at 2.5 s;
    # the momentum before is 180 * 0.5 - 120 * 0.3 = 54 kg m/s
    assert np.min(a["clearance_m"]) < 0.0
    # before the contact each coasts (no damping, no thrust, no disturbance); after it, each has been pushed
    np.testing.assert_allclose(v[0], [0.5, -0.3], atol=1e-12)
    assert v[-1, 0] < 0.5 - 0.1 and v[-1, 1] > -0.3 + 0.1
    # without added mass (m11 = m22 = rigid mass), eq. (3) is a free rigid body's, whose world-frame momentum
    # is constant even when the off-axis contact point of MuJoCo's convex collider turns it a little; the only
    # force between the two is MuJoCo's contact, equal and opposite: sum m v stays what it was. Tolerance:
    # round-off of 8000 RK4 steps of numbers near 50 kg m/s (1e-13 relative each) with ample margin, far
    # below the 40 kg m/s each vehicle's momentum changes by.
    np.testing.assert_allclose(p, p[0], rtol=1e-10, atol=0.0)
    assert abs((v[-1, 0] - v[0, 0]) * 180.0) > 10.0
    # the hulls separate again: the contact is soft but repulsive, not sticky
    assert a["clearance_m"][-1, 0] > 0.0


def test_without_contacts_the_hulls_pass_through():
    a, v, _ = _momentum_run(False)
    np.testing.assert_allclose(v[-1], [0.5, -0.3], atol=1e-12)
    assert np.min(a["clearance_m"]) < -0.2


def test_bad_physics_values_name_the_key():
    with pytest.raises(ConfigError, match="physics.contact_timeconst_s"):
        PhysicsSpec(contacts=True, contact_timeconst_s=0.0)
    with pytest.raises(ConfigError, match="physics.contact_timeconst_s"):
        build_scene(("F1",), ("L1",), physics=PhysicsSpec(contacts=True, contact_timeconst_s=0.0015))
