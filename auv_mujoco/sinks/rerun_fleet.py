"""Fleet-level series of a large fleet's recording (more than ``PER_FOLLOWER_MAX`` followers).

A swarm's recording cannot hold a tab, a trail and three plots per follower (1000 followers: thousands of
entities, a blueprint the browser does not finish laying out). Above the threshold the plan view draws the
followers as one batch (``/world/followers``) and the time series are reductions over the fleet:

| entity | archetype | content |
|---|---|---|
| `/fleet/inside_fraction` | Scalars | fraction of the followers inside the leaders' hull (distance <= `HULL_TOL_M`) |
| `/fleet/hull_distance` | Scalars, 2 series | worst (max) and median distance to the hull over the followers, m |
| `/fleet/f_error/{u,v,r}` | Scalars, 2 series | worst and median abs(f - f_hat) over the followers, N or N m (DSC laws) |
| `/fleet/age` | Scalars, 2 series | worst and median age of the held messages over the edges, s (a non-ideal channel) |
| `/fleet/saturated` | Scalars | fraction of the thrusters saturated over each recording interval (thrusters) |
| `/fleet/clearance` | Scalars, 2 series | worst (min) and median clearance over the followers, m, where the arrays hold `CLEARANCE_KEY` |

The reductions are pure functions (:func:`worst_and_median`, :func:`inside_fraction`); NaN samples (a
diverged vehicle) count as outside and as the worst distance.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import rerun as rr

from auv_mujoco.sinks.rerun_layout import AXES, HULL_TOL_M, time_index

__all__ = ["CLEARANCE_KEY", "FLEET_SERIES", "inside_fraction", "log_fleet", "log_fleet_static", "worst_and_median"]

CLEARANCE_KEY = "clearance_m"
"""The arrays' key of each follower's hull clearance (K, M), m (auv_mujoco.analysis.clearance): every run
records it, and ``/fleet/clearance`` draws its worst (smallest) and median values."""

FLEET_SERIES = {
    "/fleet/hull_distance": (["worst (max)", "median"], [(213, 94, 0), (86, 180, 233)]),
    "/fleet/age": (["worst (max)", "median"], [(213, 94, 0), (86, 180, 233)]),
    "/fleet/clearance": (["worst (min)", "median"], [(213, 94, 0), (86, 180, 233)]),
    **{f"/fleet/f_error/{ax}": (["worst (max)", "median"], [(213, 94, 0), (86, 180, 233)]) for ax in AXES},
    "/fleet/inside_fraction": (["fraction inside"], [(0, 158, 115)]),
    "/fleet/saturated": (["fraction of thrusters saturated"], [(204, 121, 167)]),
}
"""Series names and colours (worst: vermillion, median: sky blue; Okabe-Ito)."""


def worst_and_median(x: np.ndarray, *, worst: str = "max") -> np.ndarray:
    """(k, 2) worst and median over axis 1 of ``x`` (k, n); NaN is the worst value (``worst``: "max" or "min")."""
    x = np.asarray(x, dtype=float)
    if x.shape[1] == 0:
        return np.full((x.shape[0], 2), np.nan)
    bad = np.inf if worst == "max" else -np.inf
    y = np.where(np.isnan(x), bad, x)
    w = y.max(axis=1) if worst == "max" else y.min(axis=1)
    return np.stack([np.where(np.isinf(w), np.nan, w), np.median(y, axis=1)], axis=1)


def inside_fraction(hull_m: np.ndarray) -> np.ndarray:
    """(k,) fraction of followers with hull distance <= HULL_TOL_M (NaN: outside) of ``hull_m`` (k, M)."""
    return np.mean(np.asarray(hull_m) <= HULL_TOL_M, axis=1)


def log_fleet_static(rec: rr.RecordingStream, *, network: bool = False, forces: bool = False,
                     learning: bool = True) -> None:
    """The names and colours of the fleet series this run has (``/fleet/clearance``'s come with its data)."""
    skip = {"/fleet/clearance", *(() if network else ("/fleet/age",)), *(() if forces else ("/fleet/saturated",)),
            *(() if learning else (f"/fleet/f_error/{ax}" for ax in AXES))}
    for path, (names, colors) in FLEET_SERIES.items():
        if path not in skip:
            rec.log(path, rr.SeriesLines(names=names, colors=colors), static=True)


def log_fleet(rec: rr.RecordingStream, a: dict[str, Any], idx: np.ndarray, hull_m: np.ndarray) -> None:
    """Send the fleet series of the samples ``idx`` (hull_m: their hull distances (k, M), m)."""
    times = time_index(a["t_s"][idx])
    rec.send_columns("/fleet/inside_fraction", indexes=times,
                     columns=rr.Scalars.columns(scalars=inside_fraction(hull_m)))
    rec.send_columns("/fleet/hull_distance", indexes=times,
                     columns=rr.Scalars.columns(scalars=worst_and_median(hull_m)))
    if "f_hat" in a:
        err = np.abs(np.asarray(a["f"][idx]) - np.asarray(a["f_hat"][idx]))  # (k, M, 3)
        for j, ax in enumerate(AXES):
            rec.send_columns(f"/fleet/f_error/{ax}", indexes=times,
                             columns=rr.Scalars.columns(scalars=worst_and_median(err[..., j])))
    if CLEARANCE_KEY in a:
        names, colors = FLEET_SERIES["/fleet/clearance"]
        rec.log("/fleet/clearance", rr.SeriesLines(names=names, colors=colors), static=True)
        rec.send_columns("/fleet/clearance", indexes=times, columns=rr.Scalars.columns(
            scalars=worst_and_median(np.asarray(a[CLEARANCE_KEY])[idx], worst="min")))
