"""Compose a scene of M followers and L leaders from the single-vehicle MJCF files with `mujoco.MjSpec`.

Every element is addressed by a prefixed name (`F1/hull`, `F1/x`, `L2/body`), never by a hard-coded index.
`MjSpec.attach` to a world frame keeps each follower's hull and each leader's (mocap) body a direct child of
the world, so the mocap leaders can come from their own file (dm_control.mjcf's attachment-frame bodies would
make them non-world children, which MuJoCo refuses for mocap bodies).
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from auv_mujoco.errors import ConfigError
from auv_mujoco.plant.params import VehicleParams
from auv_mujoco.resources import model_path

NAME_RE = re.compile(r"^[A-Za-z][A-Za-z0-9_\-]*$")

INTEGRATORS = {
    "RK4": mujoco.mjtIntegrator.mjINT_RK4,
    "Euler": mujoco.mjtIntegrator.mjINT_EULER,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
}


@dataclass(frozen=True)
class Scene:
    """A compiled scene and the name -> index maps the plant needs.

    Attributes:
        model: the compiled MjModel.
        follower_names, leader_names: as given.
        qpos_adr: (M, 3) qpos addresses of [x, y, yaw] per follower.
        dof_adr: (M, 3) dof addresses of [x, y, yaw] per follower.
        hull_body: (M,) body ids of the followers' hulls.
        leader_mocap: (L,) mocap indices of the leaders.
        xml: the composed MJCF (for saving with a run).
    """

    model: mujoco.MjModel
    follower_names: tuple[str, ...]
    leader_names: tuple[str, ...]
    qpos_adr: np.ndarray
    dof_adr: np.ndarray
    hull_body: np.ndarray
    leader_mocap: np.ndarray
    xml: str

    @property
    def contiguous(self) -> bool:
        """True when the followers' dofs are exactly 0..3M-1 in order (so qpos/qvel reshape to (M, 3))."""
        m = len(self.follower_names)
        return (
            self.model.nq == 3 * m
            and self.model.nv == 3 * m
            and np.array_equal(self.qpos_adr.ravel(), np.arange(3 * m))
            and np.array_equal(self.dof_adr.ravel(), np.arange(3 * m))
        )


def check_name(name: str, what: str) -> None:
    if not isinstance(name, str) or not NAME_RE.match(name):
        raise ConfigError(
            f"{what} name {name!r}: must start with a letter and use only letters, digits, '_' or '-'"
        )


def build_scene(
    follower_names: Sequence[str],
    leader_names: Sequence[str],
    params: Sequence[VehicleParams] | None = None,
    *,
    timestep_s: float = 0.001,
    integrator: str = "RK4",
    initial_xy: np.ndarray | None = None,
) -> Scene:
    """Compose the scene.

    Args:
        follower_names: M follower names (prefixes `name/`).
        leader_names: L leader names.
        params: per-follower parameters; MuJoCo's body mass/inertia are set to their rigid part.
        timestep_s: physics timestep.
        integrator: "RK4" (default, exact with per-stage force injection), "Euler" or "implicitfast".
        initial_xy: (M, 2) where to place the attachment frames (cosmetic: qpos is set by the plant).
    """
    follower_names, leader_names = tuple(follower_names), tuple(leader_names)
    for n in follower_names:
        check_name(n, "follower")
    for n in leader_names:
        check_name(n, "leader")
    all_names = follower_names + leader_names
    if len(set(all_names)) != len(all_names):
        dup = sorted({n for n in all_names if all_names.count(n) > 1})
        raise ConfigError(f"vehicle names must be unique, repeated: {', '.join(dup)}")
    if not follower_names:
        raise ConfigError("a scene needs at least one follower")
    if integrator not in INTEGRATORS:
        raise ConfigError(f"integrator {integrator!r}: must be one of {', '.join(INTEGRATORS)}")
    if not (timestep_s > 0):
        raise ConfigError(f"timestep_s: must be > 0, got {timestep_s!r}")
    params = list(params) if params is not None else [VehicleParams()] * len(follower_names)
    if len(params) != len(follower_names):
        raise ConfigError("one VehicleParams per follower is required")

    arena = mujoco.MjSpec()
    arena.modelname = "auv_fleet"
    arena.option.timestep = float(timestep_s)
    arena.option.integrator = INTEGRATORS[integrator]
    arena.option.gravity = [0.0, 0.0, 0.0]
    arena.option.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    arena.worldbody.add_light(pos=[0, 0, 30], dir=[0, 0, -1])
    auv_xml = model_path("auv").read_text()
    leader_xml = model_path("leader").read_text()
    for i, (name, p) in enumerate(zip(follower_names, params, strict=True)):
        child = mujoco.MjSpec.from_string(auv_xml)
        hull = child.body("hull")
        hull.mass = p.rigid_mass_kg
        hull.inertia = [p.rigid_inertia_kgm2] * 3
        pos = [0.0, 0.0, 0.0] if initial_xy is None else [*map(float, initial_xy[i]), 0.0]
        arena.attach(child, prefix=f"{name}/", frame=arena.worldbody.add_frame(pos=pos))
    for name in leader_names:
        arena.attach(mujoco.MjSpec.from_string(leader_xml), prefix=f"{name}/", frame=arena.worldbody.add_frame())
    model = arena.compile()

    qpos_adr = np.array(
        [[model.jnt_qposadr[model.joint(f"{n}/{j}").id] for j in ("x", "y", "yaw")] for n in follower_names]
    )
    dof_adr = np.array(
        [[model.jnt_dofadr[model.joint(f"{n}/{j}").id] for j in ("x", "y", "yaw")] for n in follower_names]
    )
    hull_body = np.array([model.body(f"{n}/hull").id for n in follower_names])
    leader_mocap = np.array([model.body_mocapid[model.body(f"{n}/body").id] for n in leader_names], dtype=int)
    return Scene(
        model=model,
        follower_names=follower_names,
        leader_names=leader_names,
        qpos_adr=qpos_adr,
        dof_adr=dof_adr,
        hull_body=hull_body,
        leader_mocap=leader_mocap,
        xml=arena.to_xml(),
    )
