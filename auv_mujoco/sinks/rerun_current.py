"""The ocean current in the Rerun recording: a grid of arrows around the fleet, at the time cursor.

| path | archetype | content |
|---|---|---|
| `/world/current` | Arrows2D, GRID_N x GRID_N per sample | the water's velocity on a square grid over the fleet and the leaders (their bounding box plus MARGIN_M), ARROW_S m per m/s, every SAMPLE_S of the run |

A spatial field (vortex, shear, grid, a user's) is evaluated at the grid's points (a new model of the scenario's
``[current]``: the same function the run used); a uniform or tidal current is the run's recorded
``current_world`` at that sample, the same at every point. Logged once the run has finished (the recording's
samples are all there then), only when the scenario has a current.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
import rerun as rr

from auv_mujoco.sinks.rerun_layout import plan_xy, time_index
from auv_mujoco.world.currents import make_current

if TYPE_CHECKING:
    from auv_mujoco.scenario.model import Scenario

__all__ = ["ARROW_S", "GRID_N", "MARGIN_M", "SAMPLE_S", "current_grid_arrows", "log_current"]

GRID_N = 11
"""Arrows per side of the grid."""
MARGIN_M = 6.0
"""How far the grid reaches beyond the fleet's and leaders' bounding box, m."""
ARROW_S = 4.0
"""Arrow length per speed, m per m/s (0.3 m/s: 1.2 m; the hull is 2 m long)."""
SAMPLE_S = 0.5
"""Time between two grids of arrows, s."""
COLOR = (20, 170, 170)
"""The current's teal (the force view's `current` arrows share it)."""


def _samples(t_s: np.ndarray) -> np.ndarray:
    """Indices of the record one SAMPLE_S apart (the first sample at or after each multiple), and the last."""
    if t_s.size == 0:
        return np.zeros(0, dtype=np.intp)
    grid = np.arange(t_s[0], t_s[-1] + 1e-12, SAMPLE_S)
    idx = np.unique(np.minimum(np.searchsorted(t_s, grid - 1e-9), t_s.size - 1))
    return np.unique(np.append(idx, t_s.size - 1))


def current_grid_arrows(scenario: Scenario, arrays: dict[str, Any], idx: np.ndarray, model: Any = None
                        ) -> tuple[np.ndarray, np.ndarray]:
    """The grid points (k, N^2, 2) and the water velocity there (k, N^2, 2), world x north, y east, at the
    record's samples idx."""
    eta, leaders = np.asarray(arrays["eta"])[idx], np.asarray(arrays["leaders_eta"])[idx]
    cur = np.asarray(arrays["current_world"])
    pts = np.concatenate([eta[..., :2], leaders[..., :2]], axis=1)  # (k, M + L, 2)
    lo, hi = np.nanmin(pts, axis=1) - MARGIN_M, np.nanmax(pts, axis=1) + MARGIN_M
    side = np.max(hi - lo, axis=1)  # a square grid
    centre = 0.5 * (lo + hi)
    u = np.linspace(-0.5, 0.5, GRID_N)
    gx, gy = np.meshgrid(u, u, indexing="ij")
    offsets = np.stack([gx.ravel(), gy.ravel()], axis=1)  # (N^2, 2)
    where = centre[:, None, :] + side[:, None, None] * offsets[None]
    vel = np.zeros_like(where)
    spatial = cur.ndim == 3
    for j, k in enumerate(idx):
        if spatial:
            vel[j] = model.velocity_world(where[j, :, 0].copy(), where[j, :, 1].copy(), float(arrays["t_s"][k]))[:, :2]
        else:
            vel[j] = cur[k, :2]
    return where, vel


def log_current(rec: rr.RecordingStream, scenario: Scenario, arrays: dict[str, Any]) -> None:
    """Send the current's arrows (see the module docstring); nothing without a current or a sample."""
    if not scenario.current.active or "current_world" not in arrays:
        return
    t = np.asarray(arrays["t_s"])
    idx = _samples(t[np.isfinite(t)])
    if idx.size == 0:
        return
    model = None
    if np.asarray(arrays["current_world"]).ndim == 3:
        model = make_current(scenario.current, dt_s=scenario.simulation.control_period_s,
                             seed=scenario.simulation.seed)
    try:
        where, vel = current_grid_arrows(scenario, arrays, idx, model)
    finally:
        if hasattr(model, "close"):
            model.close()
    k, n = where.shape[:2]
    ok = np.isfinite(where).all(axis=-1) & np.isfinite(vel).all(axis=-1)
    vel = np.where(ok[..., None], vel, 0.0)
    rec.send_columns("/world/current", indexes=time_index(t[idx]), columns=rr.Arrows2D.columns(
        origins=plan_xy(np.nan_to_num(where)).reshape(-1, 2), vectors=plan_xy(vel * ARROW_S).reshape(-1, 2),
        colors=np.tile(np.array(COLOR, np.uint8), (k * n, 1)),
    ).partition([n] * k))
