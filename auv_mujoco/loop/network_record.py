"""What a run's channel did, from its logs after the run (nothing per step): the arrays trajectory.npz gains and the
network section of metrics.json.

Arrays (K samples, E edges in the channel's CSR order, named by ``edge_names``):
    msg_age_s (K, E): age of the message each receiver holds on each edge, t - sent_s [s];
    link_up (K, E): 1 while the edge can carry messages (its link and both modems up, by the scheduled events;
        range outages show in the ages), else 0;
    topology (K,): index of the topology in force (0: network.edges, then network.topologies in order);
    edge_sent, edge_delivered (E,): transmissions on each edge and messages that arrived (an older message
        overtaken by a newer one arrives but is not kept: the ages show what was kept);
    edge_lost (E, 6), with the shared medium only: the messages lost on each edge by cause, in the order of
        :data:`auv_mujoco.world.medium.LOSS_CAUSES` (random, collision, half_duplex, range, modem_down, link_down).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from auv_mujoco.loop.recorder import containment_error_record
from auv_mujoco.world.channel import Channel
from auv_mujoco.world.connectivity import isolation_intervals
from auv_mujoco.world.medium import LOSS_CAUSES

__all__ = ["network_arrays", "network_summary", "true_z1"]


def network_arrays(ch: Channel, t_s: np.ndarray) -> dict[str, np.ndarray]:
    """The recorded channel arrays at the samples t_s (see the module docstring)."""
    steps = np.rint(np.asarray(t_s) / ch.dt_s).astype(np.int64)
    states = ch.states
    starts = np.array([s for s, *_ in states])
    idx = np.searchsorted(starts, steps, side="right") - 1
    link = np.array([(lk & up[ch.receiver] & up[ch.sender]) for _, lk, up, _ in states], dtype=float)
    tops = np.searchsorted(np.array(ch.top_steps), steps, side="right") - 1
    out = {"msg_age_s": ch.ages(t_s), "link_up": link[idx].reshape(len(steps), ch.n_edges),
           "topology": tops.astype(float), "edge_sent": ch.sent.astype(float),
           "edge_delivered": ch.delivered.astype(float)}
    if ch.medium is not None:
        out["edge_lost"] = ch.lost.astype(float)
    return out


def true_z1(ch: Channel, arrays: dict[str, np.ndarray]) -> np.ndarray:
    """eq. (58) from the true states with the topology in force at each sample (what the laws try to zero)."""
    steps = np.rint(np.asarray(arrays["t_s"]) / ch.dt_s).astype(np.int64)
    tops = np.searchsorted(np.array(ch.top_steps), steps, side="right") - 1
    out = np.empty_like(arrays["eta"])
    m, n = ch.m, len(ch.names)
    for k, w in enumerate(ch.top_weights):
        sel = np.flatnonzero(tops == k)
        if sel.size == 0:
            continue
        a = np.zeros((m, n))
        a[ch.receiver, ch.sender] = w
        s0, s1 = sel[0], sel[-1] + 1  # a topology holds one contiguous run of samples
        out[s0:s1] = containment_error_record(arrays["eta"][s0:s1], arrays["leaders_eta"][s0:s1], a)
    return out


def network_summary(ch: Channel, arrays: dict[str, np.ndarray], end_s: float) -> dict[str, Any]:
    """metrics.json's "network": per-edge delivery and age, the followers cut off from every leader (and when),
    the scheduled changes, and the warnings."""
    age = arrays.get("msg_age_s")
    edges = []
    for e, name in enumerate(ch.edge_names):
        a = age[:, e] if age is not None and len(age) else np.zeros(0)
        edges.append({"edge": name, "sent": int(ch.sent[e]), "delivered": int(ch.delivered[e]),
                      "delivered_fraction": float(ch.delivered[e] / ch.sent[e]) if ch.sent[e] else None,
                      "mean_age_s": float(a.mean()) if a.size else None,
                      "max_age_s": float(a.max()) if a.size else None})
        if ch.medium is not None:
            edges[-1]["lost"] = {cause: int(ch.lost[e, c]) for c, cause in enumerate(LOSS_CAUSES)}
    states = ch.states
    changes = [(s * ch.dt_s, (lk & (w > 0)), up) for s, lk, up, w in states]
    iso = isolation_intervals(ch.names, ch.m, ch.receiver, ch.sender, changes, end_s)
    warnings = [f"{x.follower} has no directed path from any leader from t = {x.start_s:.3f} s to "
                f"{x.end_s:.3f} s" for x in iso]
    return {"edges": edges, "isolated": [{"follower": x.follower, "start_s": x.start_s, "end_s": x.end_s} for x in iso],
            "events": [{"t_s": t, "what": what} for t, what in ch.log], "warnings": warnings,
            "hold": ch.spec.hold}
