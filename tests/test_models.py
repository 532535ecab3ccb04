"""Every model compiles and steps without a MuJoCo warning; scenes of any size compose by name."""

import mujoco
import numpy as np
import pytest

from auv_mujoco.errors import ConfigError
from auv_mujoco.plant.fleet import Plant
from auv_mujoco.plant.params import VehicleParams
from auv_mujoco.plant.scene import build_scene
from auv_mujoco.resources import model_path, models_dir


@pytest.mark.parametrize("path", sorted(models_dir().glob("*/*.xml")), ids=lambda p: p.stem)
def test_each_model_compiles_and_steps_without_warning(path):
    model = mujoco.MjModel.from_xml_path(str(path))
    data = mujoco.MjData(model)
    mujoco.mj_step(model, data, 500)
    assert all(w.number == 0 for w in data.warning)
    assert (path.parent / "README.md").is_file(), "every model has a model card"


def test_auv_model_is_planar_and_contact_free():
    model = mujoco.MjModel.from_xml_path(str(model_path("auv")))
    assert [model.joint(i).name for i in range(model.njnt)] == ["x", "y", "yaw"]
    assert list(model.jnt_type) == [mujoco.mjtJoint.mjJNT_SLIDE, mujoco.mjtJoint.mjJNT_SLIDE,
                                    mujoco.mjtJoint.mjJNT_HINGE]
    assert np.allclose(model.jnt_axis, np.eye(3))
    assert (model.geom_contype == 0).all() and (model.geom_conaffinity == 0).all()
    assert {model.site(i).name for i in range(model.nsite)} >= {"center", "bow", "stern"}


def test_leader_model_is_mocap():
    model = mujoco.MjModel.from_xml_path(str(model_path("leader")))
    assert model.nmocap == 1 and model.nv == 0


@pytest.mark.parametrize("m,l", [(1, 1), (5, 3), (50, 4)])
def test_scenes_compose_by_name(m, l):
    followers = [f"F{i + 1}" for i in range(m)]
    leaders = [f"L{j + 1}" for j in range(l)]
    scene = build_scene(followers, leaders, [VehicleParams()] * m)
    model = scene.model
    assert model.nv == 3 * m and model.nmocap == l
    for name in followers:
        for el in ("x", "y", "yaw"):
            model.joint(f"{name}/{el}")
        model.body(f"{name}/hull")
        model.site(f"{name}/center")
    for name in leaders:
        assert model.body_mocapid[model.body(f"{name}/body").id] >= 0
    assert model.opt.gravity.tolist() == [0, 0, 0]
    plant = Plant(scene, [VehicleParams()] * m)
    rng = np.random.default_rng(0)
    plant.reset(rng.normal(size=(m, 3)), rng.normal(size=(m, 3)) * 0.3, rng.normal(size=(l, 3)))
    plant.step(rng.normal(size=(m, 3)) * 50, np.zeros((m, 3)), nstep=200)
    assert all(w.number == 0 for w in plant.data.warning)


def test_mujoco_mass_follows_the_rigid_part():
    p = VehicleParams(rigid_mass_kg=150.0, rigid_inertia_kgm2=40.0)
    scene = build_scene(["A"], [], [p])
    b = scene.model.body("A/hull").id
    assert scene.model.body_mass[b] == 150.0 and scene.model.body_inertia[b, 2] == 40.0


def test_state_conventions():
    """eta has wrapped yaw, nu is body frame: a vehicle turned by 3 pi moving along its nose has v = 0."""
    plant = Plant(build_scene(["A"], []), [VehicleParams()])
    plant.reset([[1.0, 2.0, 3 * np.pi - 0.1]], [[1.0, 0.0, 0.0]])
    eta, nu = plant.state()
    assert np.isclose(eta[0, 2], np.pi - 0.1) and np.allclose(nu, [[1.0, 0.0, 0.0]])
    # world velocity points along the heading
    assert np.allclose(plant.data.qvel[:2], [np.cos(np.pi - 0.1), np.sin(np.pi - 0.1)])


def test_leaders_follow_the_commanded_trajectory_exactly():
    plant = Plant(build_scene(["F1"], ["L1", "L2"]), [VehicleParams()])
    plant.reset(np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((2, 3)))
    for k in range(300):
        t = k * plant.timestep_s
        cmd = np.array([[3 * np.cos(t), 3 * np.sin(t), np.pi / 2 + t], [t, -2.0, -0.5]])
        cmd[:, 2] = (cmd[:, 2] + np.pi) % (2 * np.pi) - np.pi
        plant.set_leaders(cmd)
        plant.step(np.zeros((1, 3)), np.zeros((1, 3)))
        assert np.allclose(plant.leaders_pose(), cmd, atol=1e-12, rtol=0)


@pytest.mark.parametrize(
    "followers,leaders,match",
    [(["F1", "F1"], [], "unique"), (["F/1"], [], "follower name"), ([], ["L1"], "at least one follower"),
     (["A"], ["A"], "unique")],
)
def test_bad_scenes_are_refused(followers, leaders, match):
    with pytest.raises(ConfigError, match=match):
        build_scene(followers, leaders)
