"""The acoustic channel in a run's Rerun recording: links in the plan view, age of information.

Only a run with a non-ideal channel (``scenario.network.ideal`` False; its ``result.arrays`` hold ``msg_age_s``,
``link_up``, ``topology``; see :mod:`auv_mujoco.loop.network_record`) logs these; a run without one records
exactly what it did before.

| entity | archetype | content (SI units) |
|---|---|---|
| `/world/links` | LineStrips2D | one segment per edge of the topology in force whose link is up, from the sender to the receiver (shifted `LINK_SHIFT_M` to the sender's right, so that i <- j and j <- i both show), coloured by the age of the message the receiver holds on it: green 0 s -> yellow `AGE_STALE_S` / 2 -> red >= `AGE_STALE_S`; hover: "F1 <- L1: 0.35 s" |
| `/world/links/down` | LineStrips2D | the edges of the topology in force whose link is down (scheduled link or modem events), dashed grey |
| `/network/age/<follower>` | Scalars, one series per in-edge | age of the message the follower holds from each in-neighbour, s |

The links are drawn at the end of a run (the channel's ages are computed from its delivery log after the run,
:meth:`auv_mujoco.world.channel.Channel.ages`): a live viewer sees them when the run finishes.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
import rerun as rr

from auv_mujoco.sinks.rerun_layout import AGE_STALE_S, follower_color, plan_xy, time_index

if TYPE_CHECKING:
    from auv_mujoco.scenario.model import Scenario

__all__ = [
    "AGE_STALE_S",
    "LABEL_MAX_EDGES",
    "LINK_DOWN",
    "LINK_SHIFT_M",
    "age_colors",
    "has_channel",
    "in_edges",
    "log_network",
    "log_network_static",
    "parse_edges",
]

LINK_DOWN = (110, 110, 110, 255)
"""Colour of a link that is down (RGBA)."""
LINK_SHIFT_M = 0.08
"""Sideways shift of a link's segment (to the right of sender -> receiver), m: i <- j and j <- i do not overlap."""
_DASHES = 5
LABEL_MAX_EDGES = 200
"""Links carry hover labels ("F1 <- L1: 0.35 s") up to this many edges (a swarm's thousands would cost seconds)."""
_GREEN, _YELLOW, _RED = np.array([30, 170, 60.0]), np.array([235, 190, 20.0]), np.array([220, 40, 40.0])


def has_channel(scenario: Scenario) -> bool:
    """True when the run has a non-ideal channel (so the network entities and views exist)."""
    net = getattr(scenario, "network", None)
    return net is not None and not net.ideal


def parse_edges(edge_names: Sequence[str], node_names: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
    """(receiver, sender) node indices of edges named "R <- S" (nodes: followers, then leaders)."""
    index = {n: i for i, n in enumerate(node_names)}
    pairs = [tuple(part.strip() for part in str(e).split("<-")) for e in edge_names]
    return (np.array([index[r] for r, _ in pairs], dtype=np.intp),
            np.array([index[s] for _, s in pairs], dtype=np.intp))


def in_edges(edge_names: Sequence[str], follower_names: Sequence[str]) -> dict[str, list[int]]:
    """follower -> the indices of its in-edges (in the channel's order)."""
    out: dict[str, list[int]] = {n: [] for n in follower_names}
    for e, name in enumerate(edge_names):
        r = str(name).split("<-")[0].strip()
        if r in out:
            out[r].append(e)
    return out


def age_colors(age_s: np.ndarray) -> np.ndarray:
    """(..., 4) uint8 RGBA of ages [s]: green at 0, yellow at AGE_STALE_S / 2, red at AGE_STALE_S and beyond."""
    x = np.clip(np.nan_to_num(np.asarray(age_s, dtype=float), nan=AGE_STALE_S) / AGE_STALE_S, 0.0, 1.0)[..., None]
    lo = _GREEN + (_YELLOW - _GREEN) * np.clip(2 * x, 0, 1)
    rgb = np.where(x <= 0.5, lo, _YELLOW + (_RED - _YELLOW) * np.clip(2 * x - 1, 0, 1))
    out = np.empty((*rgb.shape[:-1], 4), dtype=np.uint8)
    out[..., :3] = np.rint(rgb)
    out[..., 3] = 255
    return out


def _topology_masks(scenario: Scenario, edge_names: Sequence[str]) -> np.ndarray:
    """(T, E) bool: the edges of each topology (0: network.edges, then network.topologies in order)."""
    tops = [scenario.edges] + [tp.edges for tp in scenario.network.topologies]
    pos = {str(n): e for e, n in enumerate(edge_names)}
    mask = np.zeros((len(tops), len(edge_names)), dtype=bool)
    for k, es in enumerate(tops):
        for r, s, w in es:
            e = pos.get(f"{r} <- {s}")
            if e is not None and w > 0:
                mask[k, e] = True
    return mask


def _segments(p_from: np.ndarray, p_to: np.ndarray) -> np.ndarray:
    """(..., 2, 2) plan-view segments from p_from to p_to (plan coordinates), shifted LINK_SHIFT_M to the right."""
    d = p_to - p_from
    n = np.linalg.norm(d, axis=-1, keepdims=True)
    unit = np.divide(d, n, out=np.zeros_like(d), where=n > 0)
    right = np.stack([-unit[..., 1], unit[..., 0]], axis=-1)  # plan coordinates have y down: this is the right
    off = LINK_SHIFT_M * right
    return np.stack([p_from + off, p_to + off], axis=-2)


def log_network_static(rec: rr.RecordingStream, scenario: Scenario, edge_names: Sequence[str], *,
                       fleet: bool = False) -> None:
    """The series names of /network/age/<follower> (one per in-edge: "from <sender>", in the follower's colour;
    none for a ``fleet``, whose /fleet/age is styled by auv_mujoco.sinks.rerun_fleet) and the link styles."""
    for i, (n, es) in enumerate(() if fleet else in_edges(edge_names, scenario.follower_names).items()):
        if es:
            rec.log(f"/network/age/{n}", rr.SeriesLines(
                names=[f"{n} from {str(edge_names[e]).split('<-')[1].strip()}" for e in es],
                colors=[follower_color(i)] * len(es)), static=True)
    rec.log("/world/links", rr.LineStrips2D.from_fields(radii=[0.04], show_labels=False), static=True)
    rec.log("/world/links/down", rr.LineStrips2D.from_fields(radii=[0.035], colors=[LINK_DOWN], show_labels=False),
            static=True)


def log_network(rec: rr.RecordingStream, scenario: Scenario, arrays: dict[str, Any], idx: np.ndarray,
                edge_names: Sequence[str], *, fleet: bool = False) -> None:
    """Send /world/links, /world/links/down and /network/age/<follower> (``fleet``: /fleet/age, the worst and
    median age over the edges in force) at the recorder samples idx.

    Args:
        rec: the recording.
        scenario: the run's scenario (node names, topologies).
        arrays: the run's arrays, with ``msg_age_s`` (K, E), ``link_up`` (K, E) and ``topology`` (K,).
        idx: the sample indices to log (the sink's rate grid).
        edge_names: the channel's edge names ("F1 <- L1"), in the arrays' order.
    """
    idx = np.asarray(idx, dtype=np.intp)
    if idx.size == 0 or len(edge_names) == 0:
        return
    names = tuple(scenario.follower_names) + tuple(scenario.leader_names)
    rcv, snd = parse_edges(edge_names, names)
    times = time_index(arrays["t_s"][idx])
    age = np.asarray(arrays["msg_age_s"])[idx]  # (k, E)
    up = np.asarray(arrays["link_up"])[idx] > 0.5
    tops = np.asarray(arrays.get("topology", np.zeros(len(arrays["t_s"]))))[idx].astype(np.intp)
    in_force = _topology_masks(scenario, edge_names)[np.clip(tops, 0, None)]  # (k, E)
    pos = plan_xy(np.concatenate([arrays["eta"][idx, :, :2], arrays["leaders_eta"][idx, :, :2]], axis=1))
    seg = _segments(pos[:, snd], pos[:, rcv])  # (k, E, 2, 2)
    colors = age_colors(age)  # (k, E, 4)
    names_arr = np.array([str(e) for e in edge_names], dtype=object)
    labelled = len(edge_names) <= LABEL_MAX_EDGES
    show = in_force & up  # (k, E); row-major order = sample by sample, edges in order (the partition's)
    if show.any():
        si, se = np.nonzero(show)
        labels = ({"labels": [f"{names_arr[e]}: {age[i, e]:.2f} s" for i, e in zip(si, se, strict=True)]}
                  if labelled else {})
        rec.send_columns("/world/links", indexes=times, columns=rr.LineStrips2D.columns(
            strips=seg[show], colors=colors[show], **labels).partition(show.sum(axis=1).tolist()))
    down = in_force & ~up  # dashed: each down link as _DASHES short segments along it
    if down.any():
        frac = np.linspace(0.0, 1.0, 2 * _DASHES)
        a, b = seg[down][:, 0], seg[down][:, 1]  # (n, 2)
        pts = a[:, None] + (b - a)[:, None] * frac[None, :, None]  # (n, 2 _DASHES, 2)
        dashes = pts.reshape(-1, _DASHES, 2, 2).reshape(-1, 2, 2)  # (n _DASHES, 2, 2)
        labels = ({"labels": [f"{names_arr[e]}: down" for e in np.nonzero(down)[1] for _ in range(_DASHES)]}
                  if labelled else {})
        rec.send_columns("/world/links/down", indexes=times, columns=rr.LineStrips2D.columns(
            strips=dashes, **labels).partition((down.sum(axis=1) * _DASHES).tolist()))
    if fleet:
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # a sample with no message yet: all-NaN rows
            held = np.where(in_force, age, np.nan)
            worst_median = np.stack([np.nanmax(held, axis=1), np.nanmedian(held, axis=1)], axis=1)
        rec.send_columns("/fleet/age", indexes=times, columns=rr.Scalars.columns(scalars=worst_median))
        return
    for n, es in in_edges(edge_names, scenario.follower_names).items():
        if es:
            rec.send_columns(f"/network/age/{n}", indexes=times, columns=rr.Scalars.columns(scalars=age[:, es]))
