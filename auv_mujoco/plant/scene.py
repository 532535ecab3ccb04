"""Compose a scene of M followers and L leaders from the single-vehicle MJCF files.

Every element is addressed by a prefixed name (`F1/hull`, `F1/x`, `L2/body`), never by a hard-coded index.
Each vehicle's bodies sit in a world frame (`<frame pos=...>`), so each follower's hull and each leader's
(mocap) body is a direct child of the world, as MuJoCo requires of mocap bodies.

The scene is one MJCF document written in one pass (:func:`compose_mjcf`) and parsed and compiled once: the
same model, byte for byte (``mj_saveModel``, tests/test_scene.py), as attaching each vehicle's file with
``MjSpec.attach(child, prefix="F1/", frame=...)``, which cost O(N) per vehicle (3.9 s for 1000 followers
against 0.4 s now). A vehicle file's default classes are written once, renamed ``auv/<class>`` and
``leader/<class>``, and each vehicle's frame takes its file's top-level defaults as ``childclass``: the defaults
resolve as they did in the attached copies (the compiled model keeps no default classes).
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from auv_mujoco.errors import ConfigError
from auv_mujoco.frames import DOF
from auv_mujoco.plant.contacts import PhysicsSpec, apply_contacts
from auv_mujoco.plant.hulls import resize_hulls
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
        xml: the composed MJCF (:func:`compose_mjcf`; compiling it gives ``model`` again).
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
        """True when the followers' dofs are 0 .. DOF * M - 1 in order (so qpos/qvel reshape to (M, DOF))."""
        n_dof = DOF * len(self.follower_names)
        return (
            self.model.nq == n_dof
            and self.model.nv == n_dof
            and np.array_equal(self.qpos_adr.ravel(), np.arange(n_dof))
            and np.array_equal(self.dof_adr.ravel(), np.arange(n_dof))
        )


_PREFIX = "@prefix@"
_MASS = "@mass@"
_INERTIA = "@inertia@"
"""Place-holders in a vehicle template, replaced per vehicle (a vehicle name matches NAME_RE, so it needs no
XML escaping)."""

_COMPOSED_TAGS = frozenset({"compiler", "default", "worldbody"})
"""The top-level elements of a vehicle file the composition carries over (the shipped files have no others)."""


@dataclass(frozen=True)
class VehicleTemplate:
    """A vehicle file prepared for composition.

    Attributes:
        kind: "auv" or "leader" (the file ``models/<kind>/<kind>.xml`` and the name of its default class).
        compiler: the file's ``<compiler>`` attributes.
        defaults: the file's ``<default>`` tree as ``<default class="<kind>">``, nested classes renamed
            ``<kind>/<class>``.
        bodies: the file's worldbody children as MJCF text, classes renamed, every name prefixed by a
            place-holder (and the hull's mass and inertia place-holders for the "auv" file).
    """

    kind: str
    compiler: dict[str, str]
    defaults: str
    bodies: str

    @classmethod
    def read(cls, kind: str, *, hull: str | None = None) -> VehicleTemplate:
        """Read ``models/<kind>/<kind>.xml``; ``hull`` names the body whose ``<inertial>`` takes the rigid mass.

        Raises:
            ConfigError: a file with top-level elements other than compiler, default and worldbody, or without
                the hull body and its ``<inertial>``.
        """
        path = model_path(kind)
        root = ET.fromstring(path.read_text())
        extra = sorted({el.tag for el in root} - _COMPOSED_TAGS)
        if extra:
            raise ConfigError(f"{path}: the scene composes only <compiler>, <default> and <worldbody>, found "
                              + ", ".join(f"<{t}>" for t in extra))

        def renamed(c: str) -> str:
            return kind if c == "main" else f"{kind}/{c}"

        compiler = root.find("compiler")
        top = root.find("default")
        defaults = ET.Element("default", {"class": kind})
        if top is not None:
            defaults.extend(top)
            for el in defaults.iter("default"):
                if el is not defaults and "class" in el.attrib:
                    el.set("class", renamed(el.get("class")))
        world = root.find("worldbody")
        bodies = list(world) if world is not None else []
        for body in bodies:
            for el in body.iter():
                for key in ("class", "childclass"):
                    if key in el.attrib:
                        el.set(key, renamed(el.get(key)))
                if "name" in el.attrib:
                    el.set("name", _PREFIX + el.get("name"))
        if hull is not None:
            inertial = next((b.find("inertial") for b in world.iter("body") if b.get("name") == _PREFIX + hull),
                            None) if world is not None else None
            if inertial is None:
                raise ConfigError(f"{path}: no body {hull!r} with an <inertial> element")
            inertial.set("mass", _MASS)
            inertial.set("diaginertia", _INERTIA)
        return cls(kind=kind, compiler=dict(compiler.attrib) if compiler is not None else {},
                   defaults=ET.tostring(defaults, encoding="unicode"),
                   bodies="".join(ET.tostring(b, encoding="unicode") for b in bodies))

    def instance(self, prefix: str, *, mass_kg: float | None = None, inertia_kgm2: float | None = None) -> str:
        """The bodies with every name prefixed by ``prefix`` (and the hull's rigid mass and inertia)."""
        text = self.bodies.replace(_PREFIX, prefix)
        if mass_kg is not None:
            i = repr(float(inertia_kgm2))
            text = text.replace(_MASS, repr(float(mass_kg))).replace(_INERTIA, f"{i} {i} {i}")
        return text


def compose_mjcf(
    follower_names: Sequence[str],
    leader_names: Sequence[str],
    params: Sequence[VehicleParams],
    *,
    timestep_s: float,
    integrator: str,
    initial_xy: np.ndarray | None = None,
) -> str:
    """The scene's MJCF: each follower's ``models/auv`` bodies and each leader's ``models/leader`` bodies in a
    world frame, names prefixed ``<name>/``, in O(M + L) (arguments checked by :func:`build_scene`).

    Floats are written with ``repr`` (the shortest text that reads back as the same float64), so the compiled
    model is the one the values give, bit for bit.
    """
    auv = VehicleTemplate.read("auv", hull="hull")
    leader = VehicleTemplate.read("leader")
    compiler = dict(auv.compiler)
    for key, value in leader.compiler.items():
        if compiler.setdefault(key, value) != value:
            raise ConfigError(f"models/leader: <compiler {key}={value!r}> differs from models/auv's "
                              f"{compiler[key]!r}; the scene has one compiler")
    attrs = "".join(f' {k}="{v}"' for k, v in compiler.items())
    parts = [
        '<mujoco model="auv_fleet">',
        f"<compiler{attrs}/>",
        (f'<option timestep="{float(timestep_s)!r}" gravity="0 0 0" integrator="{integrator}">'
         '<flag contact="disable"/></option>'),
        f"<default>{auv.defaults}{leader.defaults}</default>",
        '<worldbody><light pos="0 0 30" dir="0 0 -1"/>',
    ]
    for i, (name, p) in enumerate(zip(follower_names, params, strict=True)):
        pos = "0 0 0" if initial_xy is None else f"{float(initial_xy[i][0])!r} {float(initial_xy[i][1])!r} 0"
        parts.append(f'<frame pos="{pos}" childclass="auv">')
        parts.append(auv.instance(f"{name}/", mass_kg=p.rigid_mass_kg, inertia_kgm2=p.rigid_inertia_kgm2))
        parts.append("</frame>")
    for name in leader_names:
        parts.append(f'<frame childclass="leader">{leader.instance(f"{name}/")}</frame>')
    parts.append("</worldbody></mujoco>")
    return "\n".join(parts)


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
    physics: PhysicsSpec | None = None,
) -> Scene:
    """Compose the scene.

    Args:
        follower_names: M follower names (prefixes `name/`).
        leader_names: L leader names.
        params: per-follower parameters; MuJoCo's body mass/inertia are set to their rigid part.
        timestep_s: physics timestep.
        integrator: "RK4" (default, exact with per-stage force injection), "Euler" or "implicitfast".
        initial_xy: (M, 2) where to place the attachment frames (cosmetic: qpos is set by the plant).
        physics: contacts between the hulls (auv_mujoco.plant.contacts; None or off: none, the model untouched).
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

    xml = compose_mjcf(follower_names, leader_names, params, timestep_s=timestep_s, integrator=integrator,
                       initial_xy=initial_xy)
    xml = resize_hulls(xml, follower_names, params)
    if physics is not None:
        xml = apply_contacts(xml, follower_names, physics, timestep_s)
    model = mujoco.MjSpec.from_string(xml).compile()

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
        xml=xml,
    )
