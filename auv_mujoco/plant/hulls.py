"""Each vehicle's hull in the plane: the ellipse its clearance is measured with (docs/bodies.md).

A follower's hull is the ``hull`` geom of ``models/auv/auv.xml``, an ellipsoid whose horizontal section through
its centre is an ellipse with semi-axes (size[0], size[1]) along body x (surge) and body y (sway): 1.0 m and
0.25 m, a 2 m x 0.5 m hull. ``hull_length_m`` and ``hull_beam_m`` of the vehicle table override it per follower.

A leader is a virtual reference vehicle, drawn by the ``marker`` geom of ``models/leader/leader.xml``: a vertical
cylinder of radius 0.35 m, so its hull is a disc of that radius (an ellipse with equal semi-axes). A leader is
not simulated; it is included in every follower's clearance because a real fleet's leader is a vehicle too.
"""

from __future__ import annotations

import functools
import xml.etree.ElementTree as ET
from collections.abc import Sequence

import numpy as np

from auv_mujoco.errors import ConfigError
from auv_mujoco.plant.params import VehicleParams
from auv_mujoco.resources import model_path

__all__ = ["follower_semi_axes", "leader_semi_axes", "model_semi_axes"]

HULL_GEOMS = {"auv": ("hull", "ellipsoid"), "leader": ("marker", "cylinder")}
"""The geom of each vehicle file that is its hull, and the geom type the reading expects."""


@functools.cache
def model_semi_axes(kind: str) -> tuple[float, float]:
    """(a, b): the semi-axes of the hull's horizontal section along body x and body y, m, read from the model.

    An ellipsoid of ``size="sx sy sz"`` gives (sx, sy); a cylinder of ``size="r h"`` gives (r, r).

    Raises:
        ConfigError: the file has no such geom, or it is of another type.
    """
    name, gtype = HULL_GEOMS[kind]
    path = model_path(kind)
    geom = next((g for g in ET.fromstring(path.read_text()).iter("geom") if g.get("name") == name), None)
    if geom is None or geom.get("type") != gtype:
        raise ConfigError(f"{path}: the hull is the {gtype} geom named {name!r}, not found")
    size = [float(x) for x in geom.get("size", "").split()]
    a, b = (size[0], size[1]) if gtype == "ellipsoid" else (size[0], size[0])
    if not (a > 0 and b > 0):
        raise ConfigError(f"{path}: geom {name!r} must have positive sizes, got {geom.get('size')!r}")
    return a, b


def follower_semi_axes(params: Sequence[VehicleParams]) -> np.ndarray:
    """(M, 2) semi-axes [a along body x, b along body y] of each follower's hull, m (the model's unless the
    vehicle table sets ``hull_length_m`` / ``hull_beam_m``, half of which they are)."""
    a0, b0 = model_semi_axes("auv")
    out = np.empty((len(params), 2))
    for i, p in enumerate(params):
        out[i, 0] = a0 if p.hull_length_m is None else 0.5 * p.hull_length_m
        out[i, 1] = b0 if p.hull_beam_m is None else 0.5 * p.hull_beam_m
    return out


def hull_half_length_m(params: VehicleParams) -> float:
    """The radius of a follower's bounding disc: its larger semi-axis, m."""
    return float(follower_semi_axes([params])[0].max())


def leader_semi_axes(n_leaders: int) -> np.ndarray:
    """(L, 2) semi-axes of each leader's hull, m: the leader model's marker disc."""
    return np.tile(np.asarray(model_semi_axes("leader"), dtype=float), (n_leaders, 1))


def resize_hulls(xml: str, follower_names: Sequence[str], params: Sequence[VehicleParams]) -> str:
    """The composed scene with each follower's ``<name>/hull`` geom resized to its vehicle table's
    ``hull_length_m`` / ``hull_beam_m`` (height = beam); unchanged when no follower sets them."""
    if all(p.hull_length_m is None and p.hull_beam_m is None for p in params):
        return xml
    semi = follower_semi_axes(params)
    sizes = {f"{name}/hull": f"{a!r} {b!r} {b!r}" for name, (a, b), p in zip(follower_names, semi.tolist(), params,
                                                                            strict=True)
             if p.hull_length_m is not None or p.hull_beam_m is not None}
    root = ET.fromstring(xml)
    for geom in root.iter("geom"):
        if geom.get("name") in sizes:
            geom.set("size", sizes[geom.get("name")])
    return ET.tostring(root, encoding="unicode")
