"""The events of a run's recording (``/events``) derived from its result: settling, containment, its end, and
with a non-ideal channel its scheduled changes and the intervals a follower had no path from any leader."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from auv_mujoco.analysis import metrics
from auv_mujoco.sinks.rerun_contacts import contact_events
from auv_mujoco.sinks.rerun_layout import HULL_TOL_M

if TYPE_CHECKING:
    from auv_mujoco.loop.closed_loop import RunResult
    from auv_mujoco.scenario.model import Scenario

__all__ = ["derived_events", "network_events"]


def network_events(network: dict | None, *, end_s: float = math.inf) -> list[tuple[float, str, str]]:
    """The channel's events (metrics.json "network", :func:`auv_mujoco.loop.network_record.network_summary`) as
    (t_s, text, level): each change it logged ("link F1 <- L1 down" WARN, "... up" and topology switches INFO)
    and each isolation interval, a WARN at its start and an INFO at its end (when it ends before ``end_s``, s)."""
    if not network:
        return []
    out: list[tuple[float, str, str]] = []
    for ev in network.get("events", ()):
        what = str(ev["what"])
        out.append((float(ev["t_s"]), f"network: {what}", "WARN" if what.endswith(" down") else "INFO"))
    for iso in network.get("isolated", ()):
        f, t0, t1 = iso["follower"], float(iso["start_s"]), float(iso["end_s"])
        out.append((t0, f"network: {f} has no directed path from any leader from t = {t0:.3f} s to {t1:.3f} s",
                    "WARN"))
        if t1 < end_s:
            out.append((t1, f"network: {f} has a directed path from a leader again at t = {t1:.3f} s",
                        "INFO"))
    return out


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
    out += network_events(getattr(result, "network", None), end_s=t_end)
    out += contact_events(result, sc)
    if result.status == "diverged":
        out.append((t_end, f"diverged: {result.error}", "ERROR"))
    elif result.status == "interrupted":
        out.append((t_end, f"interrupted: {result.error}", "WARN"))
    text = (f"run end: status {result.status}, {result.steps} control steps, "
            f"wall time {result.wall_time_s:.2f} s")
    out.append((t_end, text, "INFO"))
    return sorted(out, key=lambda e: e[0])
