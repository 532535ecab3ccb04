"""The shared acoustic medium: which packets reach a receiver intact when they take time and share the water.

Every broadcast of a vehicle whose modem is up puts one packet in the water, from its step's time t for
``packet_s`` = size / bit rate. At a vehicle r at distance d (the positions at t), its bits arrive over
[t + d / c, t + d / c + packet_s] (c: the medium's speed of sound); every vehicle within the interference range
(the largest max_range_m of [network] and [[network.links]]) receives it, an edge of the graph or not. A message
on an edge is delivered when its last bit has arrived (and its latency model's delay, if longer than the
propagation, has passed), and is lost:

* half-duplex: when its receiver transmits during any part of that interval (its own packets
  [t_r, t_r + packet_s]);
* collision: when another packet overlaps that interval at its receiver (the receiver's own packets excluded:
  they are the half-duplex case), unless capture is on and the packet's received level exceeds the power sum of
  every packet overlapping it by ``capture_sir_db``. The received level is the common source level less the
  spreading loss, k 10 log10(max(d, 1 m)) with k = 2 (spherical) or 1.5 (practical), so only the difference of
  the levels matters.

Intervals are open: packets that only touch (one ends when the other starts) do not overlap. The fate of a
message is decided when it is delivered: by then every packet that can overlap it has been sent (it was sent
before the message's last bit arrived), so the decision sees the whole of the medium it needs.

TDMA (``mac = "tdma"``): a frame is one slot per vehicle, in ``tdma_order``; a vehicle whose broadcast is due
sends at the start of its next slot (the first control step at or after it), once per slot at most.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from auv_mujoco.world.network_params import MediumParams
from auv_mujoco.world.propagation import spreading_loss_db

__all__ = ["CAUSE_COLLISION", "CAUSE_HALF_DUPLEX", "CAUSE_LINK_DOWN", "CAUSE_MODEM_DOWN", "CAUSE_RANDOM",
           "CAUSE_RANGE", "LOSS_CAUSES", "Medium", "overlaps", "received_level_db", "tdma_positions",
           "tdma_slot_start_s"]

LOSS_CAUSES = ("random", "collision", "half_duplex", "range", "modem_down", "link_down")
"""Why a message was lost, the columns of the recorded ``edge_lost``: its loss model's draw (random), another
packet at its receiver (collision), its receiver transmitting (half_duplex), its vehicles farther apart than the
range (range), its receiver's modem down when it was sent or due (modem_down), its link down (link_down)."""
CAUSE_RANDOM, CAUSE_COLLISION, CAUSE_HALF_DUPLEX, CAUSE_RANGE, CAUSE_MODEM_DOWN, CAUSE_LINK_DOWN = range(6)


def received_level_db(dist_m: np.ndarray, spreading: str) -> np.ndarray:
    """A packet's received level relative to the common source level: -k 10 log10(max(d, 1 m)) [dB]."""
    return -spreading_loss_db(dist_m, spreading)


def overlaps(a0: np.ndarray, a1: np.ndarray, b0: np.ndarray, b1: np.ndarray) -> np.ndarray:
    """Whether the open intervals (a0, a1) and (b0, b1) overlap (elementwise, broadcast)."""
    return (a0 < b1) & (b0 < a1)


def tdma_slot_start_s(position: int, n_slots: int, slot_s: float, after_s: float) -> float:
    """The start of the first slot of the vehicle at ``position`` (of n_slots, each slot_s long) at or after
    after_s: m F + position slot_s, F = n_slots slot_s, the smallest m making it >= after_s."""
    frame = n_slots * slot_s
    m = max(0, math.ceil((after_s - position * slot_s) / frame - 1e-12))
    return m * frame + position * slot_s


class Medium:
    """Every packet in the water and where it is heard, for one run (the numpy reference).

    Attributes:
        params: the [network.medium] keys.
        packet_s: how long a packet occupies the water [s].
        tx_node, tx_t_s: the sender and the time of the packets sent from id tx_base on (older ones, which can
            no longer overlap an undecided message, are dropped).
        rec_node, rec_tx, rec_start_s, rec_level_db: every packet's arrival at every vehicle in range: the
            vehicle, the packet, when its first bit arrives, its received level (records of packets that can no
            longer overlap an undecided message are dropped).
    """

    def __init__(self, params: MediumParams, n_nodes: int, interference_range_m: float) -> None:
        self.params = params
        self.n = int(n_nodes)
        self.packet_s = params.packet_s
        self.c_mps = params.sound_speed_mps
        self.range_m = float(interference_range_m)
        self.tx_base = 0
        self.tx_node = np.zeros(0, dtype=np.int64)
        self.tx_t_s = np.zeros(0)
        self.rec_node = np.zeros(0, dtype=np.int64)
        self.rec_tx = np.zeros(0, dtype=np.int64)
        self.rec_start_s = np.zeros(0)
        self.rec_level_db = np.zeros(0)

    def transmit(self, t_s: float, senders: np.ndarray, xy: np.ndarray) -> np.ndarray:
        """The senders' packets of time t_s into the water, heard by every other vehicle within range (xy: (N, 2)
        every vehicle's position at t_s). Returns the packets' ids, one per sender."""
        senders = np.asarray(senders, dtype=np.int64)
        ids = self.tx_base + len(self.tx_node) + np.arange(len(senders), dtype=np.int64)
        self.tx_node = np.concatenate([self.tx_node, senders])
        self.tx_t_s = np.concatenate([self.tx_t_s, np.full(len(senders), float(t_s))])
        d = np.hypot(xy[senders, 0][:, None] - xy[None, :, 0], xy[senders, 1][:, None] - xy[None, :, 1])  # (S, N)
        heard = d <= self.range_m
        heard[np.arange(len(senders)), senders] = False
        si, r = np.nonzero(heard)
        self.rec_node = np.concatenate([self.rec_node, r])
        self.rec_tx = np.concatenate([self.rec_tx, ids[si]])
        self.rec_start_s = np.concatenate([self.rec_start_s, t_s + d[si, r] / self.c_mps])
        self.rec_level_db = np.concatenate([self.rec_level_db, received_level_db(d[si, r], self.params.spreading)])
        return ids

    def fate(self, tx: np.ndarray, receivers: np.ndarray) -> np.ndarray:
        """Why each packet tx[i] is lost at receivers[i] (CAUSE_HALF_DUPLEX, CAUSE_COLLISION), or -1 when it is
        received intact. Every pair must have been heard (sent within range)."""
        out = np.full(len(tx), -1, dtype=np.int64)
        if len(tx) == 0:
            return out
        p, T = self.params, self.packet_s
        key = self.rec_tx * self.n + self.rec_node
        order = np.argsort(key, kind="stable")
        want = np.asarray(tx) * self.n + np.asarray(receivers)
        at = order[np.minimum(np.searchsorted(key[order], want), len(order) - 1)]
        if not np.array_equal(key[at], want):
            raise RuntimeError("Medium.fate: a packet that was never heard at its receiver (sent out of range)")
        start, level = self.rec_start_s[at], self.rec_level_db[at]
        end = start + T
        if p.half_duplex:  # the receiver's own packets, [t, t + T] at its own modem
            own = self.tx_node[None, :] == np.asarray(receivers)[:, None]
            deaf = (own & overlaps(start[:, None], end[:, None], self.tx_t_s[None, :],
                                   self.tx_t_s[None, :] + T)).any(axis=1)
            out[deaf] = CAUSE_HALF_DUPLEX
        if p.collisions:  # per message, the packets heard at its receiver starting within 2 T of it, then exactly
            by_start = np.lexsort((self.rec_start_s, self.rec_node))
            node_s, start_s = self.rec_node[by_start], self.rec_start_s[by_start]
            ptr = np.searchsorted(node_s, np.arange(self.n + 1))
            lost = np.zeros(len(tx), dtype=bool)
            for i, (t_i, r_i) in enumerate(zip(np.asarray(tx).tolist(), np.asarray(receivers).tolist(), strict=True)):
                lo, hi = ptr[r_i], ptr[r_i + 1]
                a = lo + np.searchsorted(start_s[lo:hi], start[i] - 2 * T, side="left")
                b = lo + np.searchsorted(start_s[lo:hi], start[i] + 2 * T, side="right")
                cand = by_start[a:b]
                cand = cand[self.rec_tx[cand] != t_i]
                hit = cand[overlaps(start[i], end[i], self.rec_start_s[cand], self.rec_start_s[cand] + T)]
                if hit.size == 0:
                    continue
                if p.capture_sir_db is None:
                    lost[i] = True
                else:  # the interferers' powers summed in the order heard (by start time)
                    power = float(np.sum(10.0 ** (self.rec_level_db[hit] / 10.0)))
                    lost[i] = not (level[i] - 10.0 * math.log10(power) >= p.capture_sir_db)
            out[lost & (out < 0)] = CAUSE_COLLISION
        return out

    def forget(self, before_s: float) -> None:
        """Drop what can no longer overlap a message sent at or after before_s (ended before it)."""
        gone = int(np.searchsorted(self.tx_t_s + self.packet_s, before_s, side="right"))  # times in order
        if gone:
            self.tx_base += gone
            self.tx_node, self.tx_t_s = self.tx_node[gone:], self.tx_t_s[gone:]
        keep = self.rec_start_s + self.packet_s > before_s
        if not keep.all():
            self.rec_node, self.rec_tx = self.rec_node[keep], self.rec_tx[keep]
            self.rec_start_s, self.rec_level_db = self.rec_start_s[keep], self.rec_level_db[keep]


def tdma_positions(params: MediumParams, names: Sequence[str]) -> np.ndarray:
    """Each vehicle's slot in the frame (names: followers then leaders, the channel's node order)."""
    order = params.tdma_order or tuple(names)
    pos = {nm: i for i, nm in enumerate(order)}
    return np.array([pos[nm] for nm in names], dtype=np.int64)
