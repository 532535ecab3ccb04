"""Which followers have a directed path from a leader, as links, modems and topologies change (Assumption 1).

Everything is O(nodes + edges) per change: a breadth-first search from every leader whose modem is up, along the
edges in force (sender -> receiver). It is the one reachability search of the testbed: the graph's Assumption-1
check (auv_mujoco.world.graph) and the loader's topology check use it too.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["Isolation", "isolation_intervals", "unreachable"]


@dataclass(frozen=True)
class Isolation:
    """A follower with no directed path from any leader during [start_s, end_s)."""

    follower: str
    start_s: float
    end_s: float


def unreachable(n_followers: int, n_nodes: int, receiver: np.ndarray, sender: np.ndarray,
                active: np.ndarray | None = None, node_up: np.ndarray | None = None) -> np.ndarray:
    """(M,) True for the followers no leader (with its modem up) reaches over the active edges.

    A breadth-first search with a deque, not ``scipy.sparse.csgraph``: importing scipy.sparse costs 130-370 ms,
    a quarter of an 80 s paper run's loop, for a search of a few microseconds per node.

    Args:
        n_followers, n_nodes: M and N = M + L (followers first).
        receiver, sender: (E,) node indices of the edges.
        active: (E,) which edges carry messages now (default: all).
        node_up: (N,) which modems are up (default: all).
    """
    receiver, sender = np.asarray(receiver, dtype=np.intp), np.asarray(sender, dtype=np.intp)
    up = np.ones(n_nodes, dtype=bool) if node_up is None else np.asarray(node_up, dtype=bool)
    ok = (np.ones(len(receiver), dtype=bool) if active is None else np.asarray(active, dtype=bool))
    ok = ok & up[receiver] & up[sender]
    snd, rcv = sender[ok], receiver[ok]
    order = np.argsort(snd, kind="stable")  # the edges grouped by sender: listeners of node j are rcv[start[j]:start[j+1]]
    start = np.searchsorted(snd[order], np.arange(n_nodes + 1)).tolist()
    listeners = rcv[order].tolist()
    reached = [False] * n_nodes
    queue: deque[int] = deque()
    for j in range(n_followers, n_nodes):
        if up[j]:
            reached[j] = True
            queue.append(j)
    while queue:
        j = queue.popleft()
        for i in listeners[start[j]:start[j + 1]]:
            if not reached[i]:
                reached[i] = True
                queue.append(i)
    return ~np.array(reached[:n_followers], dtype=bool)


def isolation_intervals(names: Sequence[str], n_followers: int, receiver: np.ndarray, sender: np.ndarray,
                        changes: Sequence[tuple[float, np.ndarray, np.ndarray]], end_s: float) -> list[Isolation]:
    """The intervals during which each follower is cut off from every leader.

    Args:
        names: node names (followers first).
        changes: (t_s, active edges (E,), modems up (N,)) from t = 0 on, in time order: the state in force
            from t_s until the next change.
        end_s: the end of the run.
    """
    out: list[Isolation] = []
    start: dict[int, float] = {}
    for k, (t, active, up) in enumerate(changes):
        lost = unreachable(n_followers, len(names), receiver, sender, active, up)
        for i in range(n_followers):
            if lost[i] and i not in start:
                start[i] = t
            elif not lost[i] and i in start:
                out.append(Isolation(names[i], start.pop(i), t))
        if k == len(changes) - 1:
            for i, t0 in sorted(start.items()):
                out.append(Isolation(names[i], t0, end_s))
    return sorted(out, key=lambda x: (x.start_s, x.follower))
