"""Plan-view geometry of a run's recording that is not a vehicle: the shaded hull, the metric grid, the
start markers. Pure functions of plan coordinates (:func:`auv_mujoco.sinks.rerun_layout.plan_xy`, i.e.
(east, -north) in m), and the calls that log them.

| entity | archetype | content |
|---|---|---|
| `/world/hull/fill` | LineStrips2D | the leaders' hull shaded: `HULL_FILL_LINES` abutting horizontal strokes clipped to the hull |
| `/world/grid` | LineStrips2D, static | grid lines every `grid_spacing_m` m (1, 2 or 5 x 10^k) over everything drawn; hover: "north 10 m" |
| `/world/start` | Points2D, static | where each vehicle started (followers and leaders); hover: "F1 start: north 0.00 m, east 0.00 m" |

Rerun 0.41's 2-D view has no filled polygon and its line colours are drawn opaque, so the hull is shaded
by strokes as wide as their spacing in a colour just darker than the plan views' white background, drawn
under everything else (``draw_order``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import rerun as rr

__all__ = [
    "FILL_DRAW_ORDER",
    "GRID_COLOR",
    "GRID_DRAW_ORDER",
    "HULL_FILL_COLOR",
    "HULL_FILL_LINES",
    "START_COLOR",
    "grid_spacing_m",
    "grid_strips",
    "hull_fill_strips",
    "log_grid",
    "log_start",
]

HULL_FILL_LINES = 32
"""Horizontal strokes that shade the hull (the paper's 12 m triangle: one per 0.375 m)."""
HULL_FILL_COLOR = (222, 228, 240, 255)
"""The hull's shade (RGBA): a pale blue-grey on the plan views' white background."""
GRID_COLOR = (225, 225, 225, 255)
START_COLOR = (255, 0, 255, 255)
"""The start markers' colour (magenta): used by nothing else in the recording (the browser test looks for it)."""
_GRID_LINES = 10
"""About this many grid lines across the larger side of what is drawn."""
GRID_DRAW_ORDER, FILL_DRAW_ORDER = -20.0, -10.0
"""Draw orders of the grid and the hull's shade: under everything else (Rerun's default for lines is 20)."""


def grid_spacing_m(extent_m: float) -> float:
    """The grid spacing for a drawing ``extent_m`` wide: the 1-2-5 step nearest above extent / _GRID_LINES, m."""
    raw = max(float(extent_m), 1e-3) / _GRID_LINES
    base = 10.0 ** math.floor(math.log10(raw))
    return next(s * base for s in (1.0, 2.0, 5.0, 10.0) if s * base >= raw * (1 - 1e-12))


def grid_strips(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, list[str], float]:
    """Grid lines covering the plan-coordinate box [lo, hi] (each (x, y), m), one spacing beyond it.

    Returns:
        (strips (n, 2, 2) in plan coordinates, one label per line ("east 10 m", "north -20 m"), spacing m).
    """
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    step = grid_spacing_m(float(np.max(hi - lo)))
    x = np.arange(math.floor(lo[0] / step) - 1, math.ceil(hi[0] / step) + 2) * step
    y = np.arange(math.floor(lo[1] / step) - 1, math.ceil(hi[1] / step) + 2) * step
    vertical = np.stack([np.stack([x, np.full_like(x, y[0])], -1), np.stack([x, np.full_like(x, y[-1])], -1)], 1)
    horizontal = np.stack([np.stack([np.full_like(y, x[0]), y], -1), np.stack([np.full_like(y, x[-1]), y], -1)], 1)
    labels = [f"east {v + 0.0:g} m" for v in x] + [f"north {0.0 - v:g} m" for v in y]  # plan y is -north
    return np.concatenate([vertical, horizontal]), labels, step


def hull_fill_strips(polygons: np.ndarray, n_lines: int = HULL_FILL_LINES) -> tuple[np.ndarray, np.ndarray]:
    """Horizontal strokes that shade convex polygons.

    Args:
        polygons: (k, P, 2) closed polygons in plan coordinates (first vertex repeated last), m.
        n_lines: strokes per polygon, evenly spaced across its height.

    Returns:
        (strips (k, n_lines, 2, 2), radius (k,) m: half the spacing, so that the strokes abut). A polygon
        with no height, or with a NaN vertex, gives zero-length strokes at its first vertex.
    """
    p = np.asarray(polygons, dtype=float)
    y_lo, y_hi = p[..., 1].min(axis=1), p[..., 1].max(axis=1)  # NaN propagates: handled below
    h = (y_hi - y_lo) / n_lines
    ys = y_lo[:, None] + (np.arange(n_lines) + 0.5)[None, :] * h[:, None]  # (k, n)
    a, b = p[:, :-1], p[:, 1:]  # (k, E, 2) edges
    ya, yb = a[:, None, :, 1], b[:, None, :, 1]  # (k, 1, E)
    y = ys[:, :, None]
    with np.errstate(invalid="ignore", divide="ignore"):
        crosses = (np.minimum(ya, yb) <= y) & (y <= np.maximum(ya, yb)) & (ya != yb)
        s = (y - ya) / (yb - ya)
        x = a[:, None, :, 0] + s * (b[:, None, :, 0] - a[:, None, :, 0])  # (k, n, E)
    left = np.where(crosses, x, np.inf).min(axis=2)
    right = np.where(crosses, x, -np.inf).max(axis=2)
    bad = ~(np.isfinite(left) & np.isfinite(right))
    first = np.nan_to_num(p[:, 0])
    left = np.where(bad, first[:, 0:1], left)
    right = np.where(bad, first[:, 0:1], right)
    ys = np.where(bad, first[:, 1:2], ys)
    strips = np.stack([np.stack([left, ys], -1), np.stack([right, ys], -1)], axis=2)  # (k, n, 2, 2)
    radius = np.where(np.isfinite(h) & (h > 0), 0.5 * h, 0.0)
    return strips, radius


def log_grid(rec: rr.RecordingStream, lo: np.ndarray, hi: np.ndarray) -> float:
    """Log the static grid over the plan-coordinate box [lo, hi]; returns its spacing, m."""
    strips, labels, step = grid_strips(lo, hi)
    rec.log("/world/grid", rr.LineStrips2D(strips, radii=[0.02 * step], colors=[GRID_COLOR], labels=labels,
                                           show_labels=False, draw_order=GRID_DRAW_ORDER), static=True)
    return step


def log_start(rec: rr.RecordingStream, positions: np.ndarray, labels: Sequence[str], radius_ui: float) -> None:
    """Log the static start markers: ``positions`` (n, 2) in plan coordinates, one hover label each,
    ``radius_ui`` screen points wide at any zoom (Rerun: a negative radius is in UI points)."""
    rec.log("/world/start", rr.Points2D(np.asarray(positions, dtype=float), radii=[-radius_ui], colors=[START_COLOR],
                                        labels=list(labels), show_labels=False), static=True)

