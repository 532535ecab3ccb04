"""The ideal network: every follower's own measurement and its inbox, filled from the fleet's state each step.

Each follower i gets a :class:`controllers.interface.Measurement` and one :class:`controllers.interface.Message`
per in-neighbour j (a_ij != 0; followers first, then leaders, in node order), each backed by a buffer of its own,
so nothing a law receives leads to another vehicle's data. The ideal channel delivers at every control step what
every node broadcast at that step (sent_s = t_s): pose eta, world-frame rate eta_dot and body velocity nu.

Everything per edge is O(edges): one gather of the node table per step, then one copy per buffer.
"""

from __future__ import annotations

import numpy as np

from auv_mujoco.frames import body_to_world, world_to_body
from auv_mujoco.world.graph import Graph
from controllers.interface import OWN_ETA, OWN_NU, OWN_SIZE, OWN_T, OWN_TAU, Measurement, Message
from controllers.messages import MSG_ETA, MSG_ETA_DOT, MSG_NU, MSG_SENT, MSG_SIZE
from controllers.planar import DOF

__all__ = ["Fanout", "broadcasts"]


class Fanout:
    """Measurements and inboxes of M followers over a fixed graph (the ideal channel).

    Attributes:
        own: the followers' Measurements (index = follower).
        inbox: per follower, the tuple of its Messages (inbox order = node order of its in-neighbours).
        sources: per follower, the node indices of its in-neighbours (same order).
    """

    def __init__(self, graph: Graph, edges: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None) -> None:
        """Args:
            graph: the fleet's graph (names; its edges unless ``edges`` is given).
            edges: (receiver, sender, weight) arrays of a channel's CSR edges (auv_mujoco.world.channel), whose
                held messages then fill the inboxes (:meth:`load_held`); None: the graph's edges, ideal channel.
        """
        names = graph.node_names
        m = graph.n_followers
        self.n_followers = m
        self._own_bufs = [np.full(OWN_SIZE, np.nan) for _ in range(m)]  # the laws see them read-only
        self.own: list[Measurement] = [Measurement(buf) for buf in self._own_bufs]
        self.inbox: list[tuple[Message, ...]] = []
        self.sources: list[np.ndarray] = []
        if edges is None:
            a = np.asarray(graph.adjacency, dtype=float)
            rows, cols = np.nonzero(a)
            w = a[rows, cols]
        else:
            rows, cols, w = (np.asarray(x) for x in edges)
        self._edge_src = cols.astype(np.intp)  # one entry per edge, receivers in order
        self._edge_dst = rows.astype(np.intp)
        self._weights = np.asarray(w, dtype=np.float64).copy()  # a_ij per edge, as the Messages show it
        self._edge_bufs = [np.full(MSG_SIZE, np.nan) for _ in range(len(rows))]
        for i in range(m):
            sel = np.flatnonzero(rows == i)
            msgs = tuple(Message(names[cols[e]], leader=bool(cols[e] >= m), weight=self._weights[e:e + 1],
                                 buffer=self._edge_bufs[e]) for e in sel)
            self.inbox.append(msgs)
            self.sources.append(cols[sel].astype(np.intp))
        self._node = np.empty((m + graph.n_leaders, MSG_SIZE))  # eta, eta_dot, nu, t per node
        self._own = np.zeros((m, OWN_SIZE))

    def load_held(self, held: np.ndarray, changed: np.ndarray) -> None:
        """Copy a channel's held messages (E, 10) of the changed edges into their inbox buffers."""
        for e in changed:
            self._edge_bufs[e][...] = held[e]

    def set_weights(self, weights: np.ndarray) -> None:
        """The current topology's a_ij of every edge (Message.weight; 0 on an edge not in force)."""
        self._weights[...] = weights

    def update_own(self, t_s: float, eta: np.ndarray, nu: np.ndarray, tau_applied: np.ndarray | None = None) -> None:
        """Only the followers' own measurements (with a channel, the inboxes change on deliveries only).

        tau_applied: (M, 3) the force each vehicle's thrusters achieved over the previous step (default 0).
        """
        own = self._own
        own[:, OWN_ETA:OWN_ETA + DOF] = eta
        own[:, OWN_NU:OWN_NU + DOF] = nu
        own[:, OWN_T] = t_s
        own[:, OWN_TAU:OWN_TAU + DOF] = 0.0 if tau_applied is None else tau_applied
        for buf, row in zip(self._own_bufs, own, strict=True):
            buf[...] = row

    def own_buffers(self) -> list[np.ndarray]:
        """The followers' [eta, nu, t, tau_applied] buffers (10,), for a native loop that fills them in place."""
        return list(self._own_bufs)

    def edge_buffers(self) -> list[np.ndarray]:
        """Every edge's [eta, eta_dot, nu, t_sent] buffer (10,), receivers in order (inbox order within)."""
        return list(self._edge_bufs)

    def edge_sources(self) -> np.ndarray:
        """(E,) the node index of each edge's sender, in edge_buffers() order."""
        return self._edge_src.copy()

    def update(self, t_s: float, eta: np.ndarray, nu: np.ndarray, phi: np.ndarray, phi_dot: np.ndarray,
               tau_applied: np.ndarray | None = None) -> None:
        """Fill every Measurement and Message for the broadcast of time t_s.

        Args:
            t_s: time [s].
            eta, nu: (M, 3) the followers' measured poses (psi wrapped) and body velocities.
            phi, phi_dot: (L, 3) the leaders' poses and world-frame rates.
        """
        node = broadcasts(t_s, eta, nu, phi, phi_dot, out=self._node)
        self.update_own(t_s, eta, nu, tau_applied)
        for buf, row in zip(self._edge_bufs, node[self._edge_src], strict=True):
            buf[...] = row


def broadcasts(t_s: float, eta: np.ndarray, nu: np.ndarray, phi: np.ndarray, phi_dot: np.ndarray,
               out: np.ndarray | None = None) -> np.ndarray:
    """What every node broadcasts at t_s: (N, 10) rows [eta, eta_dot (world), nu (body), t_s], followers first.

    Args:
        eta, nu: (M, 3) the followers' measured poses (psi wrapped) and body velocities.
        phi, phi_dot: (L, 3) the leaders' poses and world-frame rates.
    """
    m = len(eta)
    e, r, v = slice(MSG_ETA, MSG_ETA + DOF), slice(MSG_ETA_DOT, MSG_ETA_DOT + DOF), slice(MSG_NU, MSG_NU + DOF)
    node = np.empty((m + len(phi), MSG_SIZE)) if out is None else out
    node[:m, e] = eta
    node[:m, r] = body_to_world(eta[:, 2], nu)
    node[:m, v] = nu
    node[m:, e] = phi
    node[m:, r] = phi_dot
    node[m:, v] = world_to_body(np.asarray(phi)[:, 2], phi_dot)
    node[:, MSG_SENT] = t_s
    return node
