"""MuJoCo contacts between the followers' hulls (``[physics]``, off by default; docs/bodies.md).

With ``physics.contacts = true`` the scene turns each follower's ``hull`` geom (the 2 m x 0.5 m ellipsoid of
``models/auv``, or the vehicle table's ``hull_length_m`` x ``hull_beam_m``) into a colliding geom and enables
MuJoCo's contact constraint; with it false the composed model is not touched, so every run is the same, bit for
bit, as without this module.

The contact is MuJoCo's soft constraint: frictionless (``condim = 1``, a normal force only: the hulls slide on
each other, as two hulls in water do), with ``solref = [contact_timeconst_s, contact_dampratio]`` (a mass-spring-
damper of that time constant and damping ratio on the penetration) and ``solimp = [0.9, 0.95, 0.001, 0.5, 2]``
(MuJoCo's default impedance). The force acts on MuJoCo's rigid body (``rigid_mass_kg``,
``rigid_inertia_kgm2``): the plant's injected wrench gives eq. (3)'s acceleration on top of it, and the added
mass takes no part in the contact. Equal and opposite contact forces conserve the two hulls' rigid-body linear
momentum (tests/test_contacts.py). Leaders are virtual and never collide.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass, field

from auv_mujoco.errors import ConfigError

__all__ = ["SOLIMP", "PhysicsSpec", "apply_contacts"]

SOLIMP = (0.9, 0.95, 0.001, 0.5, 2.0)
"""MuJoCo's default contact impedance [d0, d_width, width m, midpoint, power]."""


@dataclass(frozen=True)
class PhysicsSpec:
    """What MuJoCo simulates beyond eq. (3): contacts between the followers' hulls."""

    contacts: bool = field(
        default=False,
        metadata={"doc": "MuJoCo contacts between the followers' hull geoms (frictionless soft contact, "
                         "docs/bodies.md); false: no contact is computed and the model is the one without this "
                         "table."},
    )
    contact_timeconst_s: float = field(
        default=0.02,
        metadata={"doc": "Time constant of the contact's spring-damper (MuJoCo solref[0]); at least 2 physics "
                         "timesteps.", "unit": "s"},
    )
    contact_dampratio: float = field(
        default=1.0,
        metadata={"doc": "Damping ratio of the contact's spring-damper (MuJoCo solref[1]; 1: critical, no "
                         "bounce beyond what the constraint's softness gives), > 0."},
    )

    def __post_init__(self) -> None:
        if not isinstance(self.contacts, bool):
            raise ConfigError(f"physics.contacts: expected true or false, got {self.contacts!r}")
        for name in ("contact_timeconst_s", "contact_dampratio"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise ConfigError(f"physics.{name}: must be a finite number > 0, got {v!r}")
            object.__setattr__(self, name, float(v))


def apply_contacts(xml: str, follower_names: Sequence[str], physics: PhysicsSpec, timestep_s: float) -> str:
    """The composed scene with contacts between the named followers' ``<name>/hull`` geoms (unchanged when
    ``physics.contacts`` is false).

    Raises:
        ConfigError: a contact time constant below two physics timesteps (MuJoCo's soft contact then
            oscillates at the integrator's step).
    """
    if not physics.contacts:
        return xml
    if physics.contact_timeconst_s < 2.0 * timestep_s:
        raise ConfigError(f"physics.contact_timeconst_s: must be >= 2 physics timesteps ({2 * timestep_s:g} s), "
                          f"got {physics.contact_timeconst_s:g}")
    root = ET.fromstring(xml)
    option = root.find("option")
    flag = option.find("flag") if option is not None else None
    if flag is not None:
        option.remove(flag)
    hulls = {f"{name}/hull" for name in follower_names}
    solref = f"{physics.contact_timeconst_s!r} {physics.contact_dampratio!r}"
    solimp = " ".join(repr(float(x)) for x in SOLIMP)
    for geom in root.iter("geom"):
        if geom.get("name") in hulls:
            geom.attrib.update({"contype": "1", "conaffinity": "1", "condim": "1", "solref": solref,
                                "solimp": solimp})
    return ET.tostring(root, encoding="unicode")
