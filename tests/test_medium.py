"""The shared acoustic medium: packets that take time, half-duplex modems, collisions, capture, pure ALOHA.

The expected outcomes are worked out by hand from the geometry and the schedule (docs/network.md, "The shared
medium"): a packet sent at t by a vehicle d metres from the receiver occupies (t + d / c, t + d / c + bits / rate)
there; two such intervals that overlap destroy both packets; a receiver transmitting during one loses it.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from auv_mujoco.world.channel import Channel
from auv_mujoco.world.medium import LOSS_CAUSES
from auv_mujoco.world.network_params import ChannelParams, MediumParams, NetworkSpec, SenderParams
from controllers.messages import MSG_SENT, MSG_SIZE

DT = 0.001
COLLISION, HALF_DUPLEX = LOSS_CAUSES.index("collision"), LOSS_CAUSES.index("half_duplex")


def _channel(medium: MediumParams, periods: dict[str, float], xy: dict[str, tuple[float, float]], *,
             n_steps: int, seed: int = 1, period_s: float = 1.0, jitter_s: float = 0.0,
             leaders: list[str] | None = None) -> Channel:
    """F1 hears every leader; each vehicle broadcasts at its own period (no jitter unless asked), placed at xy;
    the channel stepped over every step, the node rows carrying the positions and the time sent."""
    leaders = leaders or ["L1", "L2"]
    spec = NetworkSpec(channel=ChannelParams(broadcast_period_s=period_s, broadcast_jitter_s=jitter_s),
                       senders=tuple((n, SenderParams(broadcast_period_s=p)) for n, p in periods.items()),
                       medium=medium)
    ch = Channel(spec, ["F1"], leaders, [("F1", ld, 1.0) for ld in leaders], dt_s=DT, n_steps=n_steps, seed=seed)
    node = np.zeros((1 + len(leaders), MSG_SIZE))
    for i, name in enumerate(ch.names):
        node[i, :2] = xy.get(name, (0.0, 0.0))
    ch.start(node)
    k = ch.next_step(1)
    while k < n_steps:
        node[:, MSG_SENT] = k * DT
        ch.process(k, node)
        k = ch.next_step(k + 1)
    return ch


def _delivered(ch: Channel, edge: str) -> list[int]:
    d = ch.deliveries()
    return d["step"][d["edge"] == ch.edge_names.index(edge)].tolist()


# 1000 bit/s, 100-bit packets: 0.1 s on the water. L1 150 m from F1 (0.1 s away), L2 300 m (0.2 s away).
# L1 sends at 1, 2, 3, 4 s: its packets are at F1 over (n + 0.1, n + 0.2), delivered at n + 0.2 s.
# L2 sends at 1.3, 2.6, 3.9 s: at F1 over (1.5, 1.6), (2.8, 2.9), (4.1, 4.2), delivered at 1.6, 2.9, 4.2 s.
# L1's 4th packet (4.1, 4.2) and L2's 3rd (4.1, 4.2) overlap: both are lost. Nothing else overlaps.
# F1 itself sends at 2.15 s when asked: (2.15, 2.25) at its own modem overlaps L1's 2nd (2.1, 2.2).
MEDIUM = MediumParams(bit_rate_bps=1000.0, message_bits=100)
XY = {"F1": (0.0, 0.0), "L1": (150.0, 0.0), "L2": (0.0, -300.0)}
QUIET = {"F1": 100.0, "L1": 1.0, "L2": 1.3}  # F1 never sends within the run
N = 4500


def test_two_packets_that_overlap_at_the_receiver_are_both_lost() -> None:
    ch = _channel(MEDIUM, QUIET, XY, n_steps=N)
    assert _delivered(ch, "F1 <- L1") == [1200, 2200, 3200]  # 4.2 s: collided
    assert _delivered(ch, "F1 <- L2") == [1600, 2900]  # 4.2 s: collided
    assert ch.lost[:, COLLISION].tolist() == [1, 1]
    assert ch.lost.sum() == 2 and ch.sent.tolist() == [4, 3]


def test_the_propagation_delay_places_the_packets() -> None:
    # L2 moved to 150 m: its packets at F1 over (1.4, 1.5), (2.7, 2.8), (4.0, 4.1); L1's 4th (4.1, 4.2) only
    # touches L2's 3rd (open intervals), so nothing collides. Every delivery is 0.1 + 0.1 s after sending.
    ch = _channel(MEDIUM, QUIET, {**XY, "L2": (0.0, -150.0)}, n_steps=N)
    assert _delivered(ch, "F1 <- L1") == [1200, 2200, 3200, 4200]
    assert _delivered(ch, "F1 <- L2") == [1500, 2800, 4100]
    assert ch.lost.sum() == 0


def test_without_the_medium_the_same_schedule_loses_nothing_and_takes_no_time() -> None:
    ch = _channel(MediumParams(), QUIET, XY, n_steps=N)
    assert _delivered(ch, "F1 <- L1") == [1000, 2000, 3000, 4000]
    assert _delivered(ch, "F1 <- L2") == [1300, 2600, 3900]
    assert ch.medium is None


@pytest.mark.parametrize("half_duplex", [True, False])
def test_a_receiver_that_transmits_during_a_packet_loses_it(half_duplex: bool) -> None:
    # F1 sends at 2.15 s and 4.3 s: (2.15, 2.25) overlaps L1's 2nd packet at F1 (2.1, 2.2); (4.3, 4.4) overlaps
    # nothing. F1's own packets never count as a collision at F1.
    md = MediumParams(bit_rate_bps=1000.0, message_bits=100, half_duplex=half_duplex)
    ch = _channel(md, {**QUIET, "F1": 2.15}, XY, n_steps=N)
    expect = [1200, 3200] if half_duplex else [1200, 2200, 3200]
    assert _delivered(ch, "F1 <- L1") == expect
    assert _delivered(ch, "F1 <- L2") == [1600, 2900]
    assert ch.lost[:, HALF_DUPLEX].tolist() == ([1, 0] if half_duplex else [0, 0])
    assert ch.lost[:, COLLISION].tolist() == [1, 1]


@pytest.mark.parametrize(("sir_db", "l1_kept"), [(3.0, True), (4.6, False), (None, False)])
def test_capture_keeps_the_stronger_packet_above_the_threshold(sir_db: float | None, l1_kept: bool) -> None:
    # practical spreading, 15 log10 r: L1 at 150 m is 15 log10(300 / 150) = 4.515 dB stronger than L2 at 300 m.
    # A threshold of 3 dB keeps L1's 4th packet (SIR +4.5 dB), never L2's (-4.5 dB); 4.6 dB keeps neither.
    assert 15 * math.log10(2.0) == pytest.approx(4.515, abs=1e-3)
    md = MediumParams(bit_rate_bps=1000.0, message_bits=100, capture_sir_db=sir_db)
    ch = _channel(md, QUIET, XY, n_steps=N)
    assert _delivered(ch, "F1 <- L1") == [1200, 2200, 3200] + ([4200] if l1_kept else [])
    assert _delivered(ch, "F1 <- L2") == [1600, 2900]
    assert ch.lost[:, COLLISION].tolist() == [0 if l1_kept else 1, 1]


def test_a_message_size_from_its_fields_and_the_bit_rate() -> None:
    md = MediumParams(bit_rate_bps=2000.0)  # 32-bit header + 10 fields of 32 bits = 352 bits
    assert md.bits == 32 + MSG_SIZE * 32 == 352 and md.packet_s == pytest.approx(0.176)
    assert MediumParams(bit_rate_bps=500.0, message_bits=250).packet_s == 0.5


def _aloha_success(g_load: float, seeds: range, n_senders: int, packet_s: float = 0.01) -> tuple[int, int]:
    """(packets received intact, packets decided) at one receiver that never sends, from n_senders vehicles at
    its position (no propagation delay), each sending once per period T = n tau / G at a uniform time within it,
    over 5 periods (at least 10 s)."""
    period = n_senders * packet_s / g_load
    duration_s = max(10.0, 6 * period)
    leaders = [f"L{i}" for i in range(1, n_senders + 1)]
    md = MediumParams(bit_rate_bps=1000.0, message_bits=round(packet_s * 1000), half_duplex=False)
    ok = decided = 0
    for seed in seeds:
        ch = _channel(md, {"F1": 1e6}, {}, n_steps=round(duration_s / DT), seed=seed, period_s=period,
                      jitter_s=period, leaders=leaders)
        ok += int(ch.delivered.sum())
        decided += int(ch.delivered.sum() + ch.lost[:, COLLISION].sum())
    return ok, decided


def _aloha_check(g_load: float, seeds: range, n_senders: int) -> None:
    # Pure ALOHA (Poisson offered load G packets per packet time, every packet tau long): a packet survives when no
    # other starts within tau either side of it, probability e^(-2G); S = G e^(-2G). The fraction received intact
    # is a mean of D Bernoulli outcomes, binomial standard error sqrt(p (1 - p) / D); collisions destroy packets
    # in pairs, which at most doubles the variance, so the tolerance is 4 sqrt(2) standard errors plus the model's
    # own departures from pure ALOHA, each computed here: n senders of load G / n each are not an infinite
    # population ((1 - 2 G / n)^(n - 1) instead of e^(-2G)), and start times on the 1 ms control grid make the
    # vulnerable window 2 tau - dt (19 of 20 steps at tau = 10 ms).
    ok, decided = _aloha_success(g_load, seeds, n_senders)
    p = math.exp(-2 * g_load)
    se = math.sqrt(p * (1 - p) / decided)
    finite = (1 - 2 * g_load / n_senders) ** (n_senders - 1)
    grid = math.exp(-2 * g_load * (2 * 0.01 - DT) / (2 * 0.01))
    bias = abs(finite - p) + abs(grid - p)
    got = ok / decided
    assert abs(got - p) < 4 * math.sqrt(2) * se + bias, (got, p, se, bias)
    s_got, s_law = g_load * got, g_load * p
    assert abs(s_got - s_law) < g_load * (4 * math.sqrt(2) * se + bias)


def test_aloha_throughput_is_pure_aloha() -> None:
    # one seed of 500 packets: the fraction received within 0.12 of e^-1 = 0.37 (no collisions would be 1, both
    # packets' vulnerable window counted twice e^-2 = 0.14); the slow test below is the tight one
    _aloha_check(0.5, range(1, 2), 50)


@pytest.mark.slow
@pytest.mark.parametrize("g", [0.1, 0.25, 1.0, 2.0])
def test_aloha_throughput_is_pure_aloha_over_loads(g: float) -> None:
    _aloha_check(g, range(1, 9), 100)


def _tdma_fleet(md: MediumParams, n_frames: int, span_m: float, seed: int = 3) -> Channel:
    """6 followers and 2 leaders wandering inside a disc of diameter span_m (a new random place every step),
    every follower hearing every other vehicle; each sends in every one of its TDMA slots."""
    fol, lead = [f"F{i}" for i in range(1, 7)], ["L1", "L2"]
    names = fol + lead
    edges = [(r, s, 1.0) for r in fol for s in names if s != r]
    spec = NetworkSpec(channel=ChannelParams(broadcast_period_s=0.0), medium=md)
    frame = len(names) * md.slot_s
    n_steps = round(n_frames * frame / DT)
    ch = Channel(spec, fol, lead, edges, dt_s=DT, n_steps=n_steps, seed=seed)
    rng = np.random.default_rng(seed)
    node = np.zeros((len(names), MSG_SIZE))
    ch.start(node)
    k = ch.next_step(1)
    while k < n_steps:
        r = span_m / 2 * np.sqrt(rng.random(len(names)))
        a = 2 * np.pi * rng.random(len(names))
        node[:, 0], node[:, 1] = r * np.cos(a), r * np.sin(a)
        node[:, MSG_SENT] = k * DT
        ch.process(k, node)
        k = ch.next_step(k + 1)
    return ch


def test_each_vehicle_sends_at_the_start_of_its_slots_in_the_given_order() -> None:
    # slots of 0.25 s, order L1, F1, L2: L1 at 0, 0.75, 1.5, ...; F1 at 0.25, 1.0, ...; L2 at 0.5, 1.25, ...
    # a broadcast due every 0.6 s waits for the sender's next slot after the one it last used
    md = MediumParams(bit_rate_bps=1000.0, message_bits=100, mac="tdma", tdma_slot_s=0.25, tdma_guard_s=0.15,
                      fleet_diameter_m=100.0, tdma_order=("L1", "F1", "L2"))
    ch = _channel(md, {"F1": 0.6, "L1": 0.6, "L2": 0.6}, {}, n_steps=3000)
    # L1: due 0.6 -> slot 0.75; due 1.2 -> 1.5; due 1.8 -> 2.25. L2: due 0.6 -> 1.25; 1.2 -> 2.0 (after 1.25 + 0.75);
    # 1.8 -> 2.75. Delivered a packet (0.1 s) later, all at the same place.
    assert _delivered(ch, "F1 <- L1") == [850, 1600, 2350]
    assert _delivered(ch, "F1 <- L2") == [1350, 2100, 2850]
    assert ch.lost.sum() == 0


def test_a_tdma_schedule_whose_guard_covers_the_fleet_never_collides() -> None:
    # 300 m across: at most 0.2 s of propagation; 0.1 s packets, a guard of 0.2 s + one control step, the slot
    # exactly a packet and the guard (tdma_slot_s = 0)
    md = MediumParams(bit_rate_bps=1000.0, message_bits=100, mac="tdma", tdma_guard_s=0.201, fleet_diameter_m=300.0)
    assert md.slot_s == pytest.approx(0.301)
    ch = _tdma_fleet(md, n_frames=8, span_m=300.0)
    assert ch.sent.min() >= 7  # every edge carried a message in nearly every frame
    assert ch.lost.sum() == 0 and np.array_equal(ch.delivered + ch.pend_n, ch.sent)


def test_a_fleet_wider_than_its_tdma_guard_collides() -> None:
    # the same schedule over a fleet 5 times wider: up to 1 s of propagation, far beyond the slot
    md = MediumParams(bit_rate_bps=1000.0, message_bits=100, mac="tdma", tdma_slot_s=0.301,
                      tdma_guard_s=0.201, fleet_diameter_m=300.0)
    ch = _tdma_fleet(md, n_frames=8, span_m=1500.0)
    assert ch.lost[:, COLLISION].sum() > 0 and ch.lost[:, HALF_DUPLEX].sum() > 0


def test_an_edge_with_a_longer_range_than_the_default_is_heard_and_interfered_with() -> None:
    # [network] max_range_m = 100 m, F1 <- L1's own 400 m: L1 at 150 m and L2 at 300 m still reach F1, and L2,
    # beyond the default range but within the largest, still interferes (the same collision as above)
    from auv_mujoco.world.network_params import LinkParams

    spec = NetworkSpec(channel=ChannelParams(broadcast_period_s=1.0, max_range_m=100.0),
                       senders=tuple((n, SenderParams(broadcast_period_s=p)) for n, p in QUIET.items()),
                       links=(LinkParams("F1", "L1", max_range_m=400.0), LinkParams("F1", "L2", max_range_m=400.0)),
                       medium=MEDIUM)
    ch = Channel(spec, ["F1"], ["L1", "L2"], [("F1", "L1", 1.0), ("F1", "L2", 1.0)], dt_s=DT, n_steps=N, seed=1)
    node = np.zeros((3, MSG_SIZE))
    for i, name in enumerate(ch.names):
        node[i, :2] = XY[name]
    ch.start(node)
    for k in range(1, N):
        node[:, MSG_SENT] = k * DT
        ch.process(k, node)
    assert _delivered(ch, "F1 <- L1") == [1200, 2200, 3200] and _delivered(ch, "F1 <- L2") == [1600, 2900]
    assert ch.lost[:, COLLISION].tolist() == [1, 1]
