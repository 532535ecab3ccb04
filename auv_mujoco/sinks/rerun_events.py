"""The events of a run's recording (``/events``) derived from its result: settling, containment, its end."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from auv_mujoco.analysis import metrics
from auv_mujoco.sinks.rerun_layout import HULL_TOL_M

if TYPE_CHECKING:
    from auv_mujoco.loop.closed_loop import RunResult
    from auv_mujoco.scenario.model import Scenario

__all__ = ["derived_events"]


def derived_events(result: RunResult, scenario: Scenario) -> list[tuple[float, str, str]]:
    """The events a run implies, (t_s, text, level) sorted by time: settled or not, all followers inside the
    leaders' hull or not, a divergence or interruption, and the run's end."""
    a, sc = result.arrays, scenario
    t = np.asarray(a["t_s"], dtype=float)
    out: list[tuple[float, str, str]] = []
    t_end = float(t[-1]) if len(t) else 0.0
    if len(t):
        z1n = metrics.norm_per_sample(a["z1"])
        frac = sc.metrics.settle_fraction
        ts = metrics.settle_time(z1n, t, frac * z1n[0])
        if math.isfinite(ts):
            text = (f"settled: ||z1|| < {frac:g} ||z1(0)|| = {frac * z1n[0]:.4g} from t = {ts:.3f} s "
                    "to the end")
            out.append((ts, text, "INFO"))
        else:
            text = (f"not settled: ||z1|| did not stay below {frac:g} ||z1(0)|| = {frac * z1n[0]:.4g} "
                    f"(final ||z1|| = {z1n[-1]:.4g})")
            out.append((t_end, text, "WARN"))
        hull = a.get("hull_distance_m")
        if hull is not None and hull.size:
            worst = np.max(np.where(np.isfinite(hull), hull, np.inf), axis=1)
            th = metrics.settle_time(worst, t, float(np.nextafter(HULL_TOL_M, np.inf)))  # <= HULL_TOL_M
            if math.isfinite(th):
                text = (f"all followers inside the leaders' hull from t = {th:.3f} s to the end "
                        f"(distance <= {HULL_TOL_M:g} m)")
                out.append((th, text, "INFO"))
            else:
                text = (f"not all followers inside the leaders' hull at the end (max distance "
                        f"{worst[-1]:.4g} m)")
                out.append((t_end, text, "WARN"))
    if result.status == "diverged":
        out.append((t_end, f"diverged: {result.error}", "ERROR"))
    elif result.status == "interrupted":
        out.append((t_end, f"interrupted: {result.error}", "WARN"))
    text = (f"run end: status {result.status}, {result.steps} control steps, "
            f"wall time {result.wall_time_s:.2f} s")
    out.append((t_end, text, "INFO"))
    return sorted(out, key=lambda e: e[0])
