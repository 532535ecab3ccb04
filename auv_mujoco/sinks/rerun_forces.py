"""The forces on each vehicle in the Rerun recording: the parts of the xfrc wrench as arrows in the plan
view, each thruster's thrust at its mount, and the fraction of time each thruster is saturated.

Entities (only when the run records its forces, ``[logging] forces``; with thrusters by default):

| path | archetype | content |
|---|---|---|
| `/world/forces/<part>` | Arrows2D, one per follower | `force_<part>` of trajectory.npz (thrust, damping, added_coriolis, added_mass, current, disturbance) in the world frame, from the vehicle, FORCE_M_PER_N m per N |
| `/world/forces/thrusters` | Arrows2D, one per thruster | each thruster's thrust along its axis, from its mount |
| `/thrusters/saturated/<follower>/<thruster>` | Scalars | fraction of the samples of trajectory.npz since the previous drawn one with that thruster's share clipped (as it happens: each sample is 0 or 1, averaged over each recording interval) |
| `/fleet/saturated` | Scalars | for a fleet (``fleet``), the fraction of all its thrusters saturated, averaged the same way |

Each part is its own entity, so the viewer's blueprint panel switches them on and off one by one.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
import rerun as rr

from auv_mujoco.plant.hydrodynamics import WRENCH_COMPONENTS
from auv_mujoco.sinks.rerun_layout import follower_color, plan_xy, time_index

if TYPE_CHECKING:
    from auv_mujoco.scenario.model import Scenario

__all__ = ["FORCE_COLORS", "FORCE_M_PER_N", "has_forces", "interval_means", "log_forces"]

FORCE_M_PER_N = 1.0 / 200.0
"""Arrow length per newton in the plan view (a 150 N thruster: 0.75 m; the hull is about 2 m long)."""

FORCE_COLORS = {
    "thrust": (30, 120, 255), "damping": (230, 120, 20), "added_coriolis": (160, 90, 200),
    "added_mass": (200, 40, 120), "current": (20, 170, 170), "disturbance": (120, 120, 120),
}
"""RGB of each part's arrows (the legend names them)."""


def has_forces(arrays: dict[str, Any]) -> bool:
    return "force_thrust" in arrays


def _body_to_world_xy(psi: np.ndarray, v: np.ndarray) -> np.ndarray:
    c, s = np.cos(psi), np.sin(psi)
    return np.stack([c * v[..., 0] - s * v[..., 1], s * v[..., 0] + c * v[..., 1]], axis=-1)


def interval_means(x: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """Mean of ``x`` (K, ...) over the samples after the previous index of ``idx`` up to and including each one
    (the first: over samples 0..idx[0]); ``idx`` increasing."""
    c = np.concatenate([np.zeros((1, *x.shape[1:])), np.cumsum(x, axis=0)])
    hi = np.asarray(idx) + 1
    lo = np.concatenate([[0], hi[:-1]])
    n = (hi - lo).reshape(-1, *([1] * (x.ndim - 1)))
    return (c[hi] - c[lo]) / np.maximum(n, 1)


def log_forces(rec: rr.RecordingStream, scenario: Scenario, arrays: dict[str, Any], idx: np.ndarray, *,
               fleet: bool = False) -> None:
    """Send the force arrows and the saturation fractions at the recorder samples idx (the sink's rate grid)."""
    idx = np.asarray(idx, dtype=np.intp)
    if idx.size == 0 or not has_forces(arrays):
        return
    k, m = idx.size, len(scenario.followers)
    times = time_index(arrays["t_s"][idx])
    eta = np.asarray(arrays["eta"])[idx]
    origin = plan_xy(eta[..., :2]).reshape(-1, 2)
    for part in WRENCH_COMPONENTS:
        key = f"force_{part}"
        if key not in arrays:
            continue
        vec = plan_xy(_body_to_world_xy(eta[..., 2], np.asarray(arrays[key])[idx]) * FORCE_M_PER_N).reshape(-1, 2)
        rec.send_columns(f"/world/forces/{part}", indexes=times, columns=rr.Arrows2D.columns(
            origins=origin, vectors=vec, colors=np.tile(np.array(FORCE_COLORS[part], np.uint8), (k * m, 1)),
        ).partition([m] * k))
    if "thrust_N" not in arrays:
        return
    thrust = np.asarray(arrays["thrust_N"])[idx]  # (k, M, n)
    n = thrust.shape[2]
    pos = np.zeros((m, n, 2))
    axis = np.zeros((m, n, 2))
    real = np.zeros((m, n), dtype=bool)
    for i, f in enumerate(scenario.followers):
        for q, t in enumerate(f.vehicle.thrusters):
            pos[i, q] = t.position_m
            axis[i, q] = (np.cos(t.angle_rad), np.sin(t.angle_rad))
            real[i, q] = True
    psi = eta[..., 2][:, :, None]  # (k, M, 1)
    mount = eta[..., None, :2] + _body_to_world_xy(psi, np.broadcast_to(pos, (k, m, n, 2)))
    push = _body_to_world_xy(psi, axis[None] * np.nan_to_num(thrust)[..., None]) * FORCE_M_PER_N
    sel = np.broadcast_to(real, (k, m, n))
    rec.send_columns("/world/forces/thrusters", indexes=times, columns=rr.Arrows2D.columns(
        origins=plan_xy(mount[sel]), vectors=plan_xy(push[sel]),
        colors=np.tile(np.array(FORCE_COLORS["thrust"], np.uint8), (int(sel.sum()), 1)),
    ).partition([int(real.sum())] * k))
    sat = np.nan_to_num(np.asarray(arrays["thrust_saturated"], dtype=float))  # every sample, not only idx
    frac = interval_means(sat, idx)  # (k, M, n)
    if fleet:
        share = (frac * real[None]).sum(axis=(1, 2)) / max(int(real.sum()), 1)
        rec.send_columns("/fleet/saturated", indexes=times, columns=rr.Scalars.columns(scalars=share))
        return
    for i, f in enumerate(scenario.followers):
        for q, t in enumerate(f.vehicle.thrusters):
            name = t.name or f"T{q + 1}"
            path = f"/thrusters/saturated/{f.name}/{name}"
            rec.log(path, rr.SeriesLines(names=f"{f.name} {name}", colors=follower_color(i)), static=True)
            rec.send_columns(path, indexes=times, columns=rr.Scalars.columns(scalars=frac[:, i, q]))
