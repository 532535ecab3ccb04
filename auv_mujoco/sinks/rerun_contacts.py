"""The recording's contact events: one WARN at each first contact of a follower's hull with another vehicle's
(its clearance going below zero, auv_mujoco.analysis.clearance), naming the other vehicle."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from auv_mujoco.analysis.clearance import signed_distance
from auv_mujoco.plant.hulls import follower_semi_axes, leader_semi_axes

if TYPE_CHECKING:
    from auv_mujoco.loop.closed_loop import RunResult
    from auv_mujoco.scenario.model import Scenario

__all__ = ["MAX_CONTACT_EVENTS", "contact_events"]

MAX_CONTACT_EVENTS = 50
"""At most this many contact events are logged; one more line then says how many were left out."""


def contact_events(result: RunResult, scenario: Scenario) -> list[tuple[float, str, str]]:
    """(t_s, text, level) at each sample where a follower's clearance turns negative (or starts negative):
    "contact: F2 overlaps F3 by 0.12 m (first contact)". Empty without a clearance record."""
    a = result.arrays
    c = a.get("clearance_m")
    if c is None or not len(c):
        return []
    hull_semi_axes = (follower_semi_axes([f.vehicle for f in scenario.followers]),
                      leader_semi_axes(len(scenario.leaders)))
    over = np.asarray(c) < 0.0
    begun = over.copy()
    begun[1:] &= ~over[:-1]
    ks, iis = np.nonzero(begun)
    names = (*scenario.follower_names, *scenario.leader_names)
    semi = np.concatenate(hull_semi_axes)
    seen: set[int] = set()
    out = []
    for k, i in zip(ks[:MAX_CONTACT_EVENTS].tolist(), iis[:MAX_CONTACT_EVENTS].tolist(), strict=True):
        poses = np.concatenate((a["eta"][k], a["leaders_eta"][k]))
        others = np.array([j for j in range(len(poses)) if j != i])
        sd = signed_distance(np.broadcast_to(poses[i, :2], (len(others), 2)), np.full(len(others), poses[i, 2]),
                             np.broadcast_to(semi[i], (len(others), 2)), poses[others, :2], poses[others, 2],
                             semi[others])
        j = int(others[int(np.argmin(sd))])
        first = " (first contact)" if i not in seen else ""
        seen.add(i)
        text = f"contact: {names[i]} overlaps {names[j]} by {-float(c[k, i]):.3g} m{first}"
        out.append((float(a["t_s"][k]), text, "WARN"))
    if len(ks) > MAX_CONTACT_EVENTS:
        out.append((float(a["t_s"][ks[MAX_CONTACT_EVENTS]]),
                    f"contact: {len(ks) - MAX_CONTACT_EVENTS} more contacts not logged", "WARN"))
    return out
