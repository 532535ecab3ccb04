"""The acoustic channel: who hears whom, when, and what is lost. Per edge, O(edges) state.

The channel runs over the union of the scenario's topologies. Edges are numbered in CSR order (receivers in
order, then their senders in node order: followers first, then leaders), the order of every per-edge array here,
of the native law's neighbour lists and of the per-vehicle inboxes.

Per control step k (t = k dt), in this order:

1. scheduled events at step ceil(t_event / dt) (a link or a vehicle's modem down or up) and the switch of
   topology at ceil(start_s / dt) take effect;
2. every sender whose broadcast is due and whose modem is up broadcasts its state at step k (pose, world-frame
   rate, body velocity; quantised if asked): on each of its out-edges whose link is up, whose receiver's modem is
   up and which is within range, the message is lost (Bernoulli or Gilbert-Elliott, drawn from the edge's own
   stream) or scheduled to arrive after its latency, rounded up to whole control periods;
3. every message due at step k arrives, unless its receiver's modem is down then (it is lost): the receiver keeps
   it if it is newer than the one it holds.

A receiver always holds the last message it received on each edge, with the time it was sent; at t = 0 every
receiver holds its in-neighbours' initial state (sent_s = 0), as if exchanged before the start. Sender j
broadcasts at t = n T_j + U(0, jitter_j), n = 1, 2, ... (T_j = 0: every control step, no jitter).

Randomness is per stream: each edge's losses and latencies come from a generator seeded by the run's seed and the
edge's name, each sender's jitter from one seeded by the seed and its name, so adding an edge or a vehicle leaves
every other stream unchanged.

Two implementations of steps 2 and 3 share this object's state, bit for bit (tests/test_channel.py): `process`
here, and the native core's `auv_channel_step` (auv_native.c), which the native loop calls inside its blocks of
control steps. Every piece of state is therefore a flat numpy array the C code reads and writes in place: each
stream's uniforms are drawn ahead into a buffer (the same stream, in order, whatever the buffer's width), each
edge holds its messages on the way in slots kept in the order they were sent, and the kept messages go to a
delivery log. When a buffer runs short the C step stops before the step and `service` refills, grows or drains
it. Steps 1 (events, topology switches) stay here: the native loop stops at them (`python_step`), and at every
step a channel with the shared medium (auv_mujoco/world/medium.py) or the propagation loss
(auv_mujoco/world/propagation.py) acts in: neither has a C counterpart, so `process` runs those steps whole.
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Sequence

import numpy as np

from auv_mujoco.world.medium import (
    CAUSE_LINK_DOWN,
    CAUSE_MODEM_DOWN,
    CAUSE_RANDOM,
    CAUSE_RANGE,
    LOSS_CAUSES,
    Medium,
    tdma_positions,
    tdma_slot_start_s,
)
from auv_mujoco.world.network_params import NetworkSpec
from auv_mujoco.world.propagation import message_loss_probability
from controllers.messages import (
    MSG_ETA,
    MSG_ETA_DOT,
    MSG_ETA_DOT_SLICE,
    MSG_ETA_SLICE,
    MSG_NU,
    MSG_SENT,
    MSG_SENT_SLICE,
    MSG_SIZE,
    held_pose,
)

__all__ = ["Channel", "edge_seed"]

_LAT = {"none": 0, "fixed": 1, "uniform": 2, "range": 3}
_LOSS = {"none": 0, "bernoulli": 1, "gilbert_elliott": 2, "propagation": 3}
_MAX_DRAWS = 3
"""The most uniforms one transmission takes (Gilbert-Elliott: transition, loss; uniform latency)."""
STEP_TOL = 1e-9
"""A time or latency within STEP_TOL control steps above a whole number of steps counts as that many steps. The
ratio t / dt carries round-off of about 1e-12 for runs below 1e6 steps (4.009 s / 1 ms = 4009.000000000001), far
below it; a real latency is never that close above a step boundary. C's ``step_of`` uses the same 1e-9."""

_NEVER = np.iinfo(np.int64).max
"""pend_min of an edge with nothing on the way."""


def stream_width(n_streams: int) -> int:
    """Uniforms drawn ahead per stream: about 8 MB over all the streams, between 256 and 4096 each."""
    return int(min(4096, max(256, (1 << 20) // max(1, n_streams))))


def edge_seed(seed: int, name: str) -> np.random.SeedSequence:
    """The seed sequence of one stream ("F1 <- L1" for an edge, "tx:F1" for a sender's jitter)."""
    return np.random.SeedSequence([int(seed), 0x15AC, zlib.crc32(name.encode())])


class Channel:
    """Every edge's held message and the messages on the way, for one run.

    Attributes:
        names: node names (followers, then leaders).
        receiver, sender: (E,) node indices of each edge (CSR order).
        held: (E, MSG_SIZE) the message each receiver holds per edge: [eta, eta_dot, nu, sent_s].
        weight: (E,) the current topology's a_ij (0 on edges of another topology).
        degree: (M,) the current d_i.
        sent, delivered: (E,) transmissions on each edge (its link up, in range) and messages that arrived.
        log: (t_s, text) of every event, topology switch and link change, in order.

    The messages kept (newer than the one held), in order, are :meth:`deliveries`. ``width`` sets how many
    uniforms each stream draws ahead (default: stream_width; the streams are the same whatever it is).
    """

    def __init__(self, spec: NetworkSpec, follower_names: Sequence[str], leader_names: Sequence[str],
                 edges: Sequence[tuple[str, str, float]], *, dt_s: float, n_steps: int, seed: int,
                 width: int | None = None) -> None:
        self.spec = spec
        self.names = tuple(follower_names) + tuple(leader_names)
        self.m = len(follower_names)
        index = {n: i for i, n in enumerate(self.names)}
        n = len(self.names)
        self.dt_s, self.n_steps = float(dt_s), int(n_steps)
        tops = [(0.0, tuple(edges))] + [(tp.start_s, tp.edges) for tp in spec.topologies]
        pairs = sorted({(index[r], index[s]) for _, es in tops for r, s, _ in es})
        self.receiver = np.array([p[0] for p in pairs], dtype=np.intp)
        self.sender = np.array([p[1] for p in pairs], dtype=np.intp)
        self.edge_names = tuple(f"{self.names[r]} <- {self.names[s]}" for r, s in pairs)
        eidx = {p: e for e, p in enumerate(pairs)}
        ne = len(pairs)
        self.n_edges = ne
        self.top_steps = [self.step_of(t) for t, _ in tops]
        self.top_weights = []
        for _, es in tops:
            w = np.zeros(ne)
            for r, s, a in es:
                w[eidx[(index[r], index[s])]] = a
            self.top_weights.append(w)
        self.weight = self.top_weights[0].copy()
        self.degree = np.zeros(self.m)
        self._update_degree()
        # per-edge channel parameters (defaults, then each link's overrides)
        c = spec.channel
        lat = [c.latency] * ne
        loss = [c.loss] * ne
        rng_m = np.full(ne, c.max_range_m)
        for lk in spec.links:
            e = eidx[(index[lk.receiver], index[lk.sender])]
            lat[e] = lk.latency or lat[e]
            loss[e] = lk.loss or loss[e]
            if lk.max_range_m is not None:
                rng_m[e] = lk.max_range_m
        self.max_range_m = rng_m
        self._rng = [np.random.default_rng(edge_seed(seed, name)) for name in self.edge_names]
        self.bad = np.zeros(ne, dtype=bool)  # Gilbert-Elliott state
        # the same parameters as arrays over the edges (a step's transmissions are handled together)
        self.lat_kind = np.array([_LAT[x.kind] for x in lat], dtype=np.int32)
        self.lat_value = np.array([x.value_s for x in lat])
        self.lat_min = np.array([x.min_s for x in lat])
        self.lat_max = np.array([x.max_s for x in lat])
        self.lat_c = np.array([x.sound_speed_mps for x in lat])
        self.lat_proc = np.array([x.processing_s for x in lat])
        self.loss_kind = np.array([_LOSS[x.kind] for x in loss], dtype=np.int32)
        self.p = np.array([x.p for x in loss])
        self.p_gb = np.array([x.p_good_to_bad for x in loss])
        self.p_bg = np.array([x.p_bad_to_good for x in loss])
        self.loss_good = np.array([x.loss_good for x in loss])
        self.loss_bad = np.array([x.loss_bad for x in loss])
        self.draws = ((self.loss_kind == 2) * 2 + (self.loss_kind == 1) + (self.loss_kind == 3)
                      + (self.lat_kind == 2)).astype(np.int32)
        """uniform draws per transmission on each edge, from its own stream, in this order: the Gilbert-Elliott
        transition and loss (or the Bernoulli or propagation loss), then the uniform latency (drawn whether lost
        or not)."""
        self._loss_models = loss  # each edge's LossParams (the propagation loss reads them per transmission)
        if width is not None and width < _MAX_DRAWS:
            raise ValueError(f"Channel: width must hold one transmission's {_MAX_DRAWS} draws, got {width}")
        self.u_width = int(width or stream_width(ne))
        self.u = np.zeros((ne, self.u_width))
        self.u_pos = np.full(ne, self.u_width, dtype=np.int64)  # next unused draw of each edge's buffer
        # edges by sender (out-edges contiguous, CSR order within a sender)
        self.out_edges = np.argsort(self.sender, kind="stable").astype(np.int32)
        self.out_ptr = np.searchsorted(self.sender[self.out_edges], np.arange(n + 1)).astype(np.int32)
        # the shared medium (Python only: a channel with it runs on the reference stepper)
        md = spec.medium
        # every vehicle interferes within the largest range an edge can carry a message over (so every message's
        # own packet is in the medium's records)
        self.medium = Medium(md, n, float(np.max(rng_m, initial=c.max_range_m))) if md.active else None
        self.packet_s = md.packet_s
        self.lost = np.zeros((ne, len(LOSS_CAUSES)), dtype=np.int64)
        """(E, causes) messages lost on each edge, by cause (LOSS_CAUSES); counted with the medium on only."""
        tdma = md.active and md.mac == "tdma"
        self.tdma_pos = tdma_positions(md, self.names) if tdma else None
        self.tdma_next_s = np.full(n, -math.inf)  # each vehicle's TDMA slot of its next broadcast
        self.message_bits = md.bits
        self.bit_rate_bps = md.bit_rate_bps if md.active else None
        self.python_only = self.medium is not None or bool(np.any(self.loss_kind == 3))
        """Whether a step of this channel needs what only `process` does (the medium, the propagation loss): its
        runs go to the reference stepper."""
        # broadcasts
        own = dict(spec.senders)
        self.period_s = np.array([own[nm].broadcast_period_s if nm in own and own[nm].broadcast_period_s is not None
                                  else c.broadcast_period_s for nm in self.names])
        self.jitter_s = np.array([own[nm].broadcast_jitter_s if nm in own and own[nm].broadcast_jitter_s is not None
                                  else c.broadcast_jitter_s for nm in self.names])
        self._tx_rng = [np.random.default_rng(edge_seed(seed, "tx:" + nm)) for nm in self.names]
        self.ut_width = int(width or stream_width(n))
        self.ut = np.zeros((n, self.ut_width))
        self.ut_pos = np.full(n, self.ut_width, dtype=np.int64)
        self.tx_n = np.ones(n, dtype=np.int64)
        self.next_tx = np.zeros(n, dtype=np.int64)
        for j in range(n):
            self.next_tx[j] = self._next_broadcast(j)
        # events
        self._events = [(self.step_of(ev.t_s), ev) for ev in spec.events]
        self._ev_pos = 0
        self._top_pos = 1
        self.link_up = np.ones(ne, dtype=bool)
        self.vehicle_up = np.ones(n, dtype=bool)
        self._q = spec.quantization
        self.quant = np.array([self._q.position_m, self._q.angle_rad, self._q.speed_mps, self._q.rate_radps])
        self.held = np.zeros((ne, MSG_SIZE))
        self.sent = np.zeros(ne, dtype=np.int64)
        self.delivered = np.zeros(ne, dtype=np.int64)
        # the messages on the way: per edge, pend_n slots in the order sent (arrival step, message)
        self.reallocated = 0
        """How many times an array was replaced (a native view must then be made anew)."""
        self.pend_cap = 0
        self.pend_n = np.zeros(ne, dtype=np.int64)
        self.pend_min = np.full(ne, _NEVER, dtype=np.int64)
        self.pend_step = np.zeros((ne, 0), dtype=np.int64)
        self.pend_msg = np.zeros((ne, 0, MSG_SIZE))
        self.pend_tx = np.zeros((ne, 0), dtype=np.int64)
        self._grow_pending(4)
        # the delivery log: rows log_n[0] .. are free; full logs move to _log_chunks
        self.log_cap = 0
        self.log_n = np.zeros(1, dtype=np.int64)
        self._log_chunks: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        self._size_log()
        self.log: list[tuple[float, str]] = []
        self.states: list[tuple[int, np.ndarray, np.ndarray, np.ndarray]] = [
            (0, self.link_up.copy(), self.vehicle_up.copy(), self.weight.copy())]
        """(step, link_up (E,), modem up (N,), weight (E,)) from step 0 on: one entry per step at which an event or
        a topology switch took effect (what the recorded link_up, topology and the isolation intervals are from)."""

    # ------------------------------------------------------------------ buffers
    def _grow_pending(self, cap: int) -> None:
        old = self.pend_cap
        step = np.zeros((self.n_edges, cap), dtype=np.int64)
        msg = np.zeros((self.n_edges, cap, MSG_SIZE))
        tx = np.zeros((self.n_edges, cap), dtype=np.int64)  # the medium's packet of each message on the way
        step[:, :old] = self.pend_step
        msg[:, :old] = self.pend_msg
        tx[:, :old] = self.pend_tx
        self.pend_step, self.pend_msg, self.pend_tx, self.pend_cap = step, msg, tx, cap
        self.reallocated += old > 0  # a native view of the old arrays must be made anew

    def _log_room(self) -> int:
        """Free log rows one step needs at most: every message on the way and one new one per edge."""
        return self.n_edges * (self.pend_cap + 1)

    def _size_log(self) -> None:
        """A log of at least 4 steps' worth of room (the one in use is drained first)."""
        self._drain_log()
        cap = max(1024, 4 * self._log_room())
        if cap > self.log_cap:
            self.reallocated += self.log_cap > 0
            self.log_cap = cap
            self.log_step = np.zeros(cap, dtype=np.int64)
            self.log_edge = np.zeros(cap, dtype=np.int64)
            self.log_sent = np.zeros(cap)

    def _drain_log(self) -> None:
        n = int(self.log_n[0])
        if n:
            self._log_chunks.append((self.log_step[:n].copy(), self.log_edge[:n].copy(), self.log_sent[:n].copy()))
            self.log_n[0] = 0

    def _refill(self, buf: np.ndarray, pos: np.ndarray, rngs: list[np.random.Generator], i: int) -> None:
        """Stream i's buffer: its unused draws first, then the stream's next ones (the stream stays in order)."""
        rest = buf[i, pos[i]:].copy()
        buf[i, :len(rest)] = rest
        buf[i, len(rest):] = rngs[i].random(buf.shape[1] - len(rest))
        pos[i] = 0

    def service(self) -> bool:
        """Room for the next step whatever it does: every stream's buffer holds a transmission's draws, every edge
        a free slot, the log a step's deliveries. Returns whether an array was replaced (see reallocated)."""
        for e in np.flatnonzero(self.u_pos + self.draws > self.u_width):
            self._refill(self.u, self.u_pos, self._rng, int(e))
        for j in np.flatnonzero((self.jitter_s > 0) & (self.ut_pos + 1 > self.ut_width)):
            self._refill(self.ut, self.ut_pos, self._tx_rng, int(j))
        replaced = False
        if self.n_edges and int(self.pend_n.max()) >= self.pend_cap:
            self._grow_pending(2 * self.pend_cap)
            replaced = True
        cap = self.log_cap
        if self.log_cap - int(self.log_n[0]) < self._log_room():
            self._size_log()
        replaced |= self.log_cap != cap
        self.reallocated += replaced
        return replaced

    def deliveries(self) -> dict[str, np.ndarray]:
        """Every message kept so far, in order: its arrival step, CSR edge and sent time [s] ((D,) arrays)."""
        self._drain_log()
        if len(self._log_chunks) > 1:
            self._log_chunks = [tuple(np.concatenate(x) for x in zip(*self._log_chunks, strict=True))]
        if not self._log_chunks:
            return {"step": np.zeros(0, dtype=np.int64), "edge": np.zeros(0, dtype=np.int64), "sent_s": np.zeros(0)}
        step, edge, sent = self._log_chunks[0]
        return {"step": step, "edge": edge, "sent_s": sent}

    # ------------------------------------------------------------------ schedule
    def step_of(self, t_s: float) -> int:
        return int(math.ceil(t_s / self.dt_s - STEP_TOL))

    def _next_broadcast(self, j: int) -> int:
        """Step of sender j's next broadcast (n T + jitter), n = self.tx_n[j]; -1 when it sends at every step.
        With TDMA: the start of its first slot at or after that time and after the slot it last sent in."""
        period = self.period_s[j]
        if self.tdma_pos is not None:
            return self._next_slot(j, self._due_s(j) if period > 0.0 else 0.0)
        if period <= 0.0:
            return -1  # every step
        return self.step_of(self._due_s(j))

    def _due_s(self, j: int) -> float:
        """When sender j's broadcast n = self.tx_n[j] is due: n T + U(0, jitter) (one draw of its stream)."""
        period = self.period_s[j]
        jit = 0.0
        if self.jitter_s[j] > 0:  # U(0, jitter): numpy's uniform(0, jitter) is 0 + jitter * random()
            if self.ut_pos[j] >= self.ut_width:
                self._refill(self.ut, self.ut_pos, self._tx_rng, j)
            jit = 0.0 + self.jitter_s[j] * self.ut[j, self.ut_pos[j]]
            self.ut_pos[j] += 1
        return self.tx_n[j] * period + jit

    def _next_slot(self, j: int, due_s: float) -> int:
        md = self.spec.medium
        n_slots = len(self.names)
        after = max(due_s, self.tdma_next_s[j] + n_slots * md.slot_s)
        self.tdma_next_s[j] = tdma_slot_start_s(int(self.tdma_pos[j]), n_slots, md.slot_s, after)
        return self.step_of(self.tdma_next_s[j])

    def python_step(self, k: int) -> int:
        """The first step >= k that only `process` can run (n_steps when none is left): a scheduled event or a
        topology switch (step 1 of the module docstring), or, for a python_only channel (the medium, the
        propagation loss), every step at which the channel does anything."""
        return self.next_step(k) if self.python_only else self._event_step(k)

    def _event_step(self, k: int) -> int:
        """The first step >= k with a scheduled event or topology switch (n_steps when none is left)."""
        cand = [self.n_steps]
        if self._ev_pos < len(self._events):
            cand.append(self._events[self._ev_pos][0])
        if self._top_pos < len(self.top_steps):
            cand.append(self.top_steps[self._top_pos])
        return max(k, min(cand))

    def next_step(self, k: int) -> int:
        """The first step >= k at which the channel does anything (n_steps when nothing is left)."""
        if np.any(self.next_tx < 0):
            return k
        cand = [self._event_step(k), int(self.next_tx.min())]
        if self.n_edges:
            cand.append(int(min(self.pend_min.min(), self.n_steps)))
        return max(k, min(cand))

    # ------------------------------------------------------------------ state
    def _update_degree(self) -> None:
        self.degree[...] = 0.0
        np.add.at(self.degree, self.receiver, self.weight)

    def start(self, node: np.ndarray) -> None:
        """At t = 0 each receiver holds its in-neighbours' state (node: (N, MSG_SIZE) broadcasts, sent_s = 0)."""
        self.held[...] = self._quantised(node[self.sender])

    def _quantised(self, payload: np.ndarray) -> np.ndarray:
        q = self._q
        if not q.active:
            return payload
        out = payload.copy()
        for cols, step in (((MSG_ETA + 0, MSG_ETA + 1), q.position_m), ((MSG_ETA + 2,), q.angle_rad),
                           ((MSG_ETA_DOT + 0, MSG_ETA_DOT + 1, MSG_NU + 0, MSG_NU + 1), q.speed_mps),
                           ((MSG_ETA_DOT + 2, MSG_NU + 2), q.rate_radps)):
            if step > 0:
                out[..., list(cols)] = np.round(out[..., list(cols)] / step) * step
        return out

    def _uniforms(self, edges: np.ndarray, count: np.ndarray) -> np.ndarray:
        """(len(edges), max(count)) the next count[i] draws of each edge's own stream (edges distinct)."""
        width = int(count.max()) if len(count) else 0
        out = np.zeros((len(edges), width))
        if width == 0:
            return out
        for i in np.flatnonzero(self.u_pos[edges] + count > self.u_width):
            self._refill(self.u, self.u_pos, self._rng, int(edges[i]))
        cols = self.u_pos[edges][:, None] + np.arange(width)[None, :]
        out[...] = self.u[edges[:, None], np.minimum(cols, self.u_width - 1)]
        self.u_pos[edges] += count
        return out

    def _transmit(self, edges: np.ndarray, dist_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Losses and latencies of one transmission on each of the (distinct) edges: (kept mask, latency steps)."""
        u = self._uniforms(edges, self.draws[edges])
        kind = self.loss_kind[edges]
        col = np.zeros(len(edges), dtype=np.int64)
        lost = np.zeros(len(edges), dtype=bool)
        ber = kind == 1
        if ber.any():
            lost[ber] = u[ber, 0] < self.p[edges[ber]]
            col[ber] = 1
        prop = kind == 3
        if prop.any():
            lost[prop] = u[prop, 0] < self._propagation_loss(edges[prop], dist_m[prop])
            col[prop] = 1
        ge = kind == 2
        if ge.any():  # move the chain, then lose with the state's probability
            e = edges[ge]
            bad = np.where(self.bad[e], ~(u[ge, 0] < self.p_bg[e]), u[ge, 0] < self.p_gb[e])
            self.bad[e] = bad
            lost[ge] = u[ge, 1] < np.where(bad, self.loss_bad[e], self.loss_good[e])
            col[ge] = 2
        lk = self.lat_kind[edges]
        lat = np.zeros(len(edges))
        lat = np.where(lk == 1, self.lat_value[edges], lat)
        uni = lk == 2
        if uni.any():
            lo, hi = self.lat_min[edges[uni]], self.lat_max[edges[uni]]
            lat[uni] = lo + (hi - lo) * u[np.flatnonzero(uni), col[uni]]
        rng = lk == 3
        lat[rng] = dist_m[rng] / self.lat_c[edges[rng]] + self.lat_proc[edges[rng]]
        if self.medium is not None:  # delivered once its last bit has arrived (and the latency has passed)
            lat = np.maximum(lat, dist_m / self.medium.c_mps) + self.packet_s
        steps = np.ceil(lat / self.dt_s - STEP_TOL).astype(np.int64)
        return ~lost, steps

    def _propagation_loss(self, edges: np.ndarray, dist_m: np.ndarray) -> np.ndarray:
        """P(lost) of one message on each edge (its loss kind "propagation") at these distances (propagation.py)."""
        out = np.zeros(len(edges))
        for i, e in enumerate(edges.tolist()):
            out[i] = message_loss_probability(self._loss_models[e], float(dist_m[i]), self.message_bits,
                                              self.bit_rate_bps)
        return out

    def process(self, k: int, node: np.ndarray) -> tuple[np.ndarray, bool]:
        """Step k of the channel (see the module docstring) with every node's broadcast node (N, MSG_SIZE).

        Returns:
            (the edges whose held message changed, whether the weights changed).
        """
        t = k * self.dt_s
        weights_changed = changed_state = False
        while self._ev_pos < len(self._events) and self._events[self._ev_pos][0] <= k:
            ev = self._events[self._ev_pos][1]
            self._ev_pos += 1
            changed_state = True
            up = ev.kind.endswith("_up")
            if ev.receiver is not None:
                e = int(np.flatnonzero((self.receiver == self.names.index(ev.receiver))
                                       & (self.sender == self.names.index(ev.sender)))[0])
                self.link_up[e] = up
                self.log.append((t, f"link {self.edge_names[e]} {'up' if up else 'down'}"))
            else:
                self.vehicle_up[self.names.index(ev.vehicle)] = up
                self.log.append((t, f"modem of {ev.vehicle} {'up' if up else 'down'}"))
        while self._top_pos < len(self.top_steps) and self.top_steps[self._top_pos] <= k:
            self.weight[...] = self.top_weights[self._top_pos]
            self._update_degree()
            self.log.append((t, f"topology {self._top_pos} in force"))
            self._top_pos += 1
            weights_changed = changed_state = True
        if changed_state:
            snap = (k, self.link_up.copy(), self.vehicle_up.copy(), self.weight.copy())
            if self.states[-1][0] == k:
                self.states[-1] = snap
            else:
                self.states.append(snap)
        every = self.next_tx < 0
        due = np.flatnonzero(every | ((self.next_tx >= 0) & (self.next_tx <= k)))
        if due.size:
            timed = due[~every[due]]
            if timed.size:
                self.tx_n[timed] += 1
                for j in timed:
                    self.next_tx[j] = self._next_broadcast(int(j))
            senders = due[self.vehicle_up[due]]
            if senders.size:
                self._broadcast(k, t, node, senders)
        arrived = self._arrive(k)
        if self.medium is not None:  # what no message still on the way can overlap
            valid = np.arange(self.pend_cap)[None, :] < self.pend_n[:, None]
            sent = self.pend_msg[:, :, MSG_SENT][valid]
            self.medium.forget(float(sent.min()) if sent.size else t)
        return arrived, weights_changed

    def _broadcast(self, k: int, t: float, node: np.ndarray, senders: np.ndarray) -> None:
        """Every out-edge of the senders: the checks, the losses, the latencies; what survives is on its way."""
        ptr = self.out_ptr
        if self.medium is not None:  # every broadcast is in the water, whoever hears it
            tx_of = np.full(len(self.names), -1, dtype=np.int64)
            tx_of[senders] = self.medium.transmit(t, senders, node[:, :2])
        if len(senders) == len(self.names):
            edges = self.out_edges.astype(np.intp)
        else:
            edges = self.out_edges[np.concatenate([np.arange(ptr[j], ptr[j + 1]) for j in senders])].astype(np.intp)
        if edges.size == 0:
            return
        snd, rcv = self.sender[edges], self.receiver[edges]
        ok = self.link_up[edges] & self.vehicle_up[rcv]
        dist = np.hypot(node[snd, 0] - node[rcv, 0], node[snd, 1] - node[rcv, 1])
        in_range = dist <= self.max_range_m[edges]
        if self.medium is not None:
            for cause, lost in ((CAUSE_LINK_DOWN, ~self.link_up[edges]),
                                (CAUSE_MODEM_DOWN, self.link_up[edges] & ~self.vehicle_up[rcv]),
                                (CAUSE_RANGE, ok & ~in_range)):
                np.add.at(self.lost[:, cause], edges[lost], 1)
        ok &= in_range
        edges, dist, snd = edges[ok], dist[ok], snd[ok]
        if edges.size == 0:
            return
        np.add.at(self.sent, edges, 1)
        kept, steps = self._transmit(edges, dist)
        if self.medium is not None:
            np.add.at(self.lost[:, CAUSE_RANDOM], edges[~kept], 1)
        edges, steps, snd = edges[kept], steps[kept], snd[kept]
        if edges.size == 0:
            return
        if int(self.pend_n[edges].max()) >= self.pend_cap:
            self._grow_pending(2 * self.pend_cap)
        payload = self._quantised(node[snd].copy())
        payload[:, MSG_SENT] = t
        slot = self.pend_n[edges]  # one message per edge per step: distinct edges
        self.pend_step[edges, slot] = k + steps
        self.pend_msg[edges, slot] = payload
        if self.medium is not None:
            self.pend_tx[edges, slot] = tx_of[snd]
        self.pend_n[edges] += 1
        self.pend_min[edges] = np.minimum(self.pend_min[edges], k + steps)

    def _arrive(self, k: int) -> np.ndarray:
        """The messages due at step k arrive, on each edge in the order sent; each is kept if newer than the one
        held (an older message overtaken on the way is not). The edges whose held message changed."""
        edges = np.flatnonzero(self.pend_min <= k)
        if edges.size == 0:
            return np.zeros(0, dtype=np.intp)
        width = int(self.pend_n[edges].max())
        slots = np.arange(width)[None, :]
        valid = slots < self.pend_n[edges][:, None]
        due = valid & (self.pend_step[edges, :width] <= k)
        kept_e, kept_slot, kept_sent = [], [], []
        for c in np.flatnonzero(due.any(axis=0)).tolist():  # slot by slot: each edge's messages in the order sent
            e = edges[due[:, c]]
            up = self.vehicle_up[self.receiver[e]]
            if self.medium is not None:
                np.add.at(self.lost[:, CAUSE_MODEM_DOWN], e[~up], 1)
            e = e[up]  # a receiver whose modem is down hears nothing: lost
            if self.medium is not None:  # half-duplex and collisions, decided once the last bit is in
                cause = self.medium.fate(self.pend_tx[e, c], self.receiver[e])
                np.add.at(self.lost, (e[cause >= 0], cause[cause >= 0]), 1)
                e = e[cause < 0]
            msg = self.pend_msg[e, c]
            self.delivered[e] += 1
            newer = msg[:, MSG_SENT] > self.held[e, MSG_SENT]
            self.held[e[newer]] = msg[newer]
            kept_e.append(e[newer])
            kept_slot.append(np.full(int(newer.sum()), c))
            kept_sent.append(msg[newer, MSG_SENT])
        ke, ks, kt = np.concatenate(kept_e), np.concatenate(kept_slot), np.concatenate(kept_sent)
        order = np.lexsort((ks, ke))  # the log in the native step's order: by edge, then as sent
        n = int(self.log_n[0])
        if self.log_cap - n < len(order):
            self._size_log()
            n = 0
        self.log_step[n:n + len(order)] = k
        self.log_edge[n:n + len(order)] = ke[order]
        self.log_sent[n:n + len(order)] = kt[order]
        self.log_n[0] = n + len(order)
        # what stays on the way keeps its order (a stable sort puts the arrived slots last)
        keep = valid & ~due
        rows, cols = np.nonzero(keep)  # row-major: each edge's slots in order
        dest = (np.cumsum(keep, axis=1) - 1)[rows, cols]
        self.pend_step[edges[rows], dest] = self.pend_step[edges[rows], cols]
        self.pend_msg[edges[rows], dest] = self.pend_msg[edges[rows], cols]
        self.pend_tx[edges[rows], dest] = self.pend_tx[edges[rows], cols]
        left = keep.sum(axis=1)
        self.pend_n[edges] = left
        steps_left = np.where(slots < left[:, None], self.pend_step[edges, :width], _NEVER)
        self.pend_min[edges] = steps_left.min(axis=1)
        return np.unique(ke).astype(np.intp)

    def held_view(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """What the receivers use of their held messages at time t_s: (E, 3) the poses under the hold policy
        (spec.hold, :func:`controllers.messages.held_pose` over each message's age) and (E, 3) the world-frame
        rates (a view of :attr:`held`)."""
        h = self.held
        pose, rate = h[:, MSG_ETA_SLICE], h[:, MSG_ETA_DOT_SLICE]
        return held_pose(pose, rate, t_s - h[:, MSG_SENT_SLICE], self.spec.hold), rate

    # ------------------------------------------------------------------ after the run
    def ages(self, t_s: np.ndarray) -> np.ndarray:
        """(K, E) the age of the message each receiver held at the recorded times t_s [s] (after the step's
        arrivals): t - sent_s of the newest message received up to then (0 at t = 0)."""
        t_s = np.asarray(t_s)
        steps = np.rint(t_s / self.dt_s).astype(np.int64)
        out = np.empty((len(steps), self.n_edges))
        d = self.deliveries()
        order = np.argsort(d["edge"], kind="stable")  # per edge, in the order kept
        bounds = np.searchsorted(d["edge"][order], np.arange(self.n_edges + 1))
        for e in range(self.n_edges):
            sel = order[bounds[e]:bounds[e + 1]]
            arr = np.concatenate([[0], d["step"][sel]])
            sent = np.maximum.accumulate(np.concatenate([[0.0], d["sent_s"][sel]]))
            i = np.searchsorted(arr, steps, side="right") - 1
            out[:, e] = t_s - sent[i]
        return out
