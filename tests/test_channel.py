"""The acoustic channel: ages, cuts, losses, seeds, every loop path, the ideal default.

Expected values are computed here from the channel's definition (auv_mujoco/world/channel.py docstring), not from
the channel's own output: e.g. a fixed latency L with broadcasts every T gives, at step k, the newest broadcast
time n T with n T + L <= t_k.
"""

from __future__ import annotations

import dataclasses
import math
import os
from pathlib import Path

import numpy as np
import pytest

import auv_mujoco.loop.closed_loop as cl
import auv_mujoco.loop.laws as laws_mod
from auv_mujoco.errors import ConfigError
from auv_mujoco.scenario.load import loads_scenario
from auv_mujoco.world.channel import Channel
from auv_mujoco.world.network_params import ChannelParams, LossParams, NetworkSpec

ROOT = Path(__file__).resolve().parents[1]
PAPER = (ROOT / "scenarios" / "paper.toml").read_text()


def scenario(extra: str, duration_s: float = 2.0, seed: int | None = None, edges: str | None = None):
    """paper.toml with `extra` added to its [network] table."""
    text = PAPER.replace("\n[controller]\n", "\n" + extra + "\n[controller]\n", 1)
    if edges is not None:
        start = text.index("edges = [")
        text = text[:start] + edges + text[text.index("]\n", start) + 2:]
    sc = loads_scenario(text, source="net.toml")
    sim = dataclasses.replace(sc.simulation, duration_s=duration_s, seed=sc.simulation.seed if seed is None else seed)
    return dataclasses.replace(sc, simulation=sim)


def run(sc, native: str = "all", per_vehicle: bool = False, monkeypatch: pytest.MonkeyPatch | None = None):
    os.environ["AUV_MUJOCO_NATIVE"] = native
    try:
        if per_vehicle:
            assert monkeypatch is not None
            monkeypatch.setattr(cl, "fleet_law", lambda *a: None)
        loop = cl.ClosedLoop(sc)
        return loop, loop.run()
    finally:
        os.environ.pop("AUV_MUJOCO_NATIVE", None)
        if per_vehicle:
            monkeypatch.setattr(cl, "fleet_law", laws_mod.fleet_law)


def test_the_default_keys_are_the_ideal_network_bit_for_bit() -> None:
    explicit = scenario('broadcast_period_s = 0.0\nlatency = { kind = "none" }\nloss = { kind = "bernoulli", p = 0.0 }'
                        .replace('kind = "bernoulli", p = 0.0', 'kind = "none"'))
    plain = scenario("")
    assert explicit.network.ideal and plain.network.ideal
    loop_a, a = run(plain)
    loop_b, b = run(explicit)
    assert loop_a.channel is None and loop_b.channel is None
    assert all(a.arrays[k].tobytes() == b.arrays[k].tobytes() for k in a.arrays)
    assert a.network is None and "msg_age_s" not in a.arrays


def test_a_fixed_latency_shows_exactly_in_the_message_ages() -> None:
    period, latency = 0.25, 0.1
    _, r = run(scenario(f'broadcast_period_s = {period}\nlatency = {{ kind = "fixed", value_s = {latency} }}'))
    t = r.arrays["t_s"]
    age = r.arrays["msg_age_s"]
    # newest broadcast n * period (n >= 1) that has arrived by t (arrival n * period + latency), else the t = 0 state
    n = np.floor((t - latency) / period + 1e-9)
    sent = np.where(n >= 1, n * period, 0.0)
    np.testing.assert_allclose(age, np.broadcast_to((t - sent)[:, None], age.shape), rtol=0, atol=1e-12)
    # every message sent before t_end - latency arrived: delivered == number of broadcasts that had time to arrive
    expected = sum(1 for k in range(1, 9) if k * period + latency < 2.0 - 1e-9)
    assert np.all(r.arrays["edge_delivered"] == expected)


def test_a_cut_link_stops_deliveries_and_flags_the_cut_off_follower() -> None:
    # F1 hears L1 and F5; cutting both at 0.5 s leaves F1 with no path from any leader until L1 is back at 1.5 s
    extra = ('broadcast_period_s = 0.1\n'
             '[[network.events]]\nt_s = 0.5\nkind = "link_down"\nedge = "F1 <- L1"\n'
             '[[network.events]]\nt_s = 0.5\nkind = "link_down"\nedge = "F1 <- F5"\n'
             '[[network.events]]\nt_s = 1.5\nkind = "link_up"\nedge = "F1 <- L1"\n')
    loop, r = run(scenario(extra))
    names = list(r.edge_names)
    e_l1, e_f5 = names.index("F1 <- L1"), names.index("F1 <- F5")
    t, age, up = r.arrays["t_s"], r.arrays["msg_age_s"], r.arrays["link_up"]
    during = (t >= 0.5) & (t < 1.5)
    assert np.all(up[during][:, [e_l1, e_f5]] == 0) and np.all(up[t >= 1.5][:, e_l1] == 1)
    # no delivery while cut: the held message is the 0.4 s broadcast, its age grows with t
    np.testing.assert_allclose(age[during][:, e_f5], t[during] - 0.4, atol=1e-12)
    np.testing.assert_allclose(age[(t >= 1.5) & (t < 1.6)][:, e_l1], t[(t >= 1.5) & (t < 1.6)] - 1.5, atol=1e-12)
    assert r.arrays["edge_delivered"][e_f5] == 4  # 0.1 .. 0.4 s, never again
    assert r.network["isolated"] == [{"follower": "F1", "start_s": 0.5, "end_s": 1.5}]
    assert "F1 has no directed path" in r.network["warnings"][0]


def test_lossy_channel_same_seed_same_run_other_seed_other_losses() -> None:
    extra = 'broadcast_period_s = 0.05\nloss = { kind = "bernoulli", p = 0.3 }\nlatency = { kind = "uniform", min_s = 0.0, max_s = 0.2 }'
    _, a = run(scenario(extra, seed=3))
    _, b = run(scenario(extra, seed=3))
    _, c = run(scenario(extra, seed=4))
    assert all(a.arrays[k].tobytes() == b.arrays[k].tobytes() for k in a.arrays)
    assert not np.array_equal(a.arrays["edge_delivered"], c.arrays["edge_delivered"])
    # 10 edges x 40 broadcasts, p = 0.3: delivered fraction 0.7 +- 3 standard errors (0.023 each: sqrt(.21/400))
    frac = a.arrays["edge_delivered"].sum() / a.arrays["edge_sent"].sum()
    assert abs(frac - 0.7) < 3 * math.sqrt(0.21 / a.arrays["edge_sent"].sum())


def test_adding_an_edge_leaves_the_other_edges_streams_unchanged() -> None:
    extra = 'broadcast_period_s = 0.05\nloss = { kind = "bernoulli", p = 0.4 }\nlatency = { kind = "fixed", value_s = 0.02 }'
    base_edges = PAPER[PAPER.index("edges = ["):PAPER.index("]\n", PAPER.index("edges = [")) + 2]
    more = base_edges.replace('"F5 <- L2",', '"F5 <- L2", "F3 <- L1",')
    la, _ = run(scenario(extra))
    lb, _ = run(scenario(extra, edges=more))
    def by_edge(ch: Channel) -> dict[str, list[int]]:
        d = ch.deliveries()
        out: dict[str, list[int]] = {}
        for e, step in zip(d["edge"].tolist(), d["step"].tolist(), strict=True):
            out.setdefault(ch.edge_names[e], []).append(step)
        return out

    da, db = by_edge(la.channel), by_edge(lb.channel)
    assert "F3 <- L1" in db and set(da) < set(db)
    assert all(da[name] == db[name] for name in da)


# dead reckoning on every path runs in the full-length pass (marked slow); zoh covers the paths by default
@pytest.mark.parametrize("hold", ["zoh", pytest.param("dead_reckoning", marks=pytest.mark.slow)])
def test_every_loop_path_gives_the_same_run_with_a_channel(monkeypatch: pytest.MonkeyPatch, hold: str) -> None:
    extra = (f'hold = "{hold}"\nbroadcast_period_s = 0.2\nbroadcast_jitter_s = 0.05\n'
             'latency = { kind = "range", processing_s = 0.05 }\nloss = { kind = "gilbert_elliott", '
             'p_good_to_bad = 0.2, p_bad_to_good = 0.5 }\n'
             '[[network.topologies]]\nstart_s = 0.5\nedges = ["F1 <- L1", "F2 <- L2", "F3 <- L3", "F4 <- F1", '
             '"F4 <- F3", "F5 <- F4", "F5 <- L2"]\n')
    sc = scenario(extra, duration_s=0.8)  # 4 broadcasts before the switch, 1-2 after
    ref_loop, ref = run(sc, native="0")
    assert ref_loop.native == "none" and ref.status == "ok"
    for native, pv in (("all", False), ("0", True), ("all", True)):
        loop, r = run(sc, native=native, per_vehicle=pv, monkeypatch=monkeypatch)
        assert loop.native == ("loop" if native == "all" else "none")
        common = set(ref.arrays) & set(r.arrays)
        assert {"eta", "tau", "z1", "msg_age_s"} <= common
        bad = [k for k in common if ref.arrays[k].tobytes() != r.arrays[k].tobytes()]
        assert bad == [], (native, pv, bad)
    _, other = run(scenario(extra.replace(hold, "zoh" if hold != "zoh" else "dead_reckoning"), duration_s=0.8))
    assert not np.array_equal(other.arrays["tau"], ref.arrays["tau"])  # the hold reaches the law


@pytest.mark.slow  # a long statistical run: the full-length pass
def test_gilbert_elliott_losses_come_in_bursts_with_the_stationary_rate() -> None:
    p_gb, p_bg = 0.1, 0.3
    spec = NetworkSpec(channel=ChannelParams(loss=LossParams(kind="gilbert_elliott", p_good_to_bad=p_gb,
                                                             p_bad_to_good=p_bg, loss_good=0.0, loss_bad=1.0)))
    n = 20000
    ch = Channel(spec, ["F1"], ["L1"], [("F1", "L1", 1.0)], dt_s=0.001, n_steps=n, seed=7)
    node = np.zeros((2, 10))
    ch.start(node)
    got = np.zeros(n, dtype=bool)
    for k in range(1, n):
        changed, _ = ch.process(k, node + k)  # content changes every step, so every kept message is "newer"
        got[k] = changed.size > 0
    lost = ~got[1:]
    # stationary loss p_gb / (p_gb + p_bg) = 0.25; the chain's lag-1 correlation rho = 1 - p_gb - p_bg = 0.6
    # inflates the variance of the mean by (1 + rho) / (1 - rho) = 4: SE = sqrt(0.25 * 0.75 * 4 / n) = 0.0061
    se = math.sqrt(0.25 * 0.75 * 4 / n)
    assert abs(lost.mean() - 0.25) < 4 * se
    # mean burst length of the bad state is 1 / p_bg = 3.33 (geometric): bursts, not independent losses (1.33)
    starts = np.flatnonzero(lost[1:] & ~lost[:-1])
    ends = np.flatnonzero(~lost[1:] & lost[:-1])
    bursts = ends[ends > starts[0]][: len(starts)] - starts[: len(ends[ends > starts[0]])]
    assert abs(bursts.mean() - 1 / p_bg) < 0.5


def test_range_latency_and_range_limit() -> None:
    spec = NetworkSpec(channel=ChannelParams(max_range_m=100.0, latency=dataclasses.replace(
        ChannelParams().latency, kind="range", processing_s=0.01)))
    ch = Channel(spec, ["F1"], ["L1", "L2"], [("F1", "L1", 1.0), ("F1", "L2", 1.0)], dt_s=0.001, n_steps=10000,
                 seed=1)
    node = np.zeros((3, 10))
    node[1, 0] = 30.0   # L1 30 m away: 30 / 1500 + 0.01 = 0.03 s = 30 steps
    node[2, 0] = 150.0  # L2 beyond range: nothing arrives
    ch.start(node)
    arrivals = {}
    for k in range(1, 200):
        changed, _ = ch.process(k, node)
        for e in changed:
            arrivals.setdefault(int(e), k)
    assert arrivals == {0: 31}  # broadcast at step 1, 30 steps on the way; none from L2
    assert ch.sent.tolist()[1] == 0


@pytest.mark.parametrize(("extra", "key"), [
    ('latency = { kind = "fixed", value_s = -0.1 }', "network.latency.value_s"),
    ('loss = { kind = "bernoulli", p = 1.2 }', "network.loss.p"),
    ('broadcast_period_s = -1.0', "network.broadcast_period_s"),
    ('[[network.events]]\nt_s = 5.0\nkind = "vehicle_down"\nvehicle = "F7"', "network.events[0].vehicle"),
    ('[[network.events]]\nt_s = 500.0\nkind = "link_down"\nedge = "F1 <- L1"', "network.events[0].t_s"),
    ('[[network.topologies]]\nstart_s = 20.0\nedges = ["F1 <- L1", "F2 <- L1", "F3 <- L1", "F4 <- L1", "F5 <- L1"]\n'
     '[[network.topologies]]\nstart_s = 10.0\nedges = ["F1 <- L1", "F2 <- L1", "F3 <- L1", "F4 <- L1", "F5 <- L1"]',
     "network.topologies[1].start_s"),
    ('[[network.links]]\nedge = "F3 <- L1"\nloss = { kind = "bernoulli", p = 0.5 }', "network.links[0].edge"),
])
def test_bad_network_input_names_the_key(extra: str, key: str) -> None:
    text = PAPER.replace("\n[controller]\n", "\n" + extra + "\n[controller]\n", 1)
    with pytest.raises(ConfigError) as info:
        loads_scenario(text, source="net.toml")
    msg = str(info.value)
    assert msg.startswith(f"net.toml: {key}: ") and "\n" not in msg, msg


def test_a_loop_run_twice_gives_the_same_run_after_a_topology_switch() -> None:
    """start() makes a fresh channel and puts every inbox weight back to the topology in force at t = 0."""
    extra = ('broadcast_period_s = 0.2\nlatency = { kind = "fixed", value_s = 0.05 }\n[[network.topologies]]\n'
             'start_s = 0.5\nedges = ["F1 <- L1", "F2 <- L2", "F3 <- L3", "F4 <- F1", "F4 <- F3", "F5 <- F4", '
             '"F5 <- L2"]\n')
    law = str(ROOT / "examples" / "custom_law" / "pd_containment.py") + ":PDContainment"
    loop = cl.ClosedLoop(scenario(extra, duration_s=1.0).with_overrides(controller=law))
    a, b = loop.run(), loop.run()
    assert all(a.arrays[k].tobytes() == b.arrays[k].tobytes() for k in a.arrays)


COSTLY = {  # the channels whose every step does something: broadcasts at every control step, reordering, losses
    "fixed": 'latency = { kind = "fixed", value_s = 0.05 }',
    "reordering": 'latency = { kind = "uniform", min_s = 0.0, max_s = 0.2 }\nloss = { kind = "bernoulli", p = 0.3 }',
    "events": ('latency = { kind = "range", processing_s = 0.003 }\nmax_range_m = 60.0\n'
               'loss = { kind = "gilbert_elliott", p_good_to_bad = 0.2, p_bad_to_good = 0.5 }\n'
               'quantization = { position_m = 0.05, angle_rad = 0.01, speed_mps = 0.02, rate_radps = 0.01 }\n'
               '[network.senders.L2]\nbroadcast_period_s = 0.01\nbroadcast_jitter_s = 0.004\n'
               '[[network.events]]\nt_s = 0.2\nkind = "link_down"\nedge = "F1 <- L1"\n'
               '[[network.events]]\nt_s = 0.3\nkind = "vehicle_down"\nvehicle = "F3"\n'
               '[[network.events]]\nt_s = 0.45\nkind = "link_up"\nedge = "F1 <- L1"\n'
               '[[network.events]]\nt_s = 0.5\nkind = "vehicle_up"\nvehicle = "F3"\n'
               '[[network.topologies]]\nstart_s = 0.35\nedges = ["F1 <- L1", "F2 <- L2", "F3 <- L3", "F4 <- F1", '
               '"F4 <- F3", "F5 <- F4", "F5 <- L2"]\n'),
}


def _deliveries(loop) -> list[tuple[int, int, float]]:
    d = loop.channel.deliveries()
    return list(zip(d["step"].tolist(), d["edge"].tolist(), d["sent_s"].tolist(), strict=True))


# the first case by default, the others in the full-length pass (marked slow)
@pytest.mark.parametrize("name", [n if i == 0 else pytest.param(n, marks=pytest.mark.slow)
                                  for i, n in enumerate(COSTLY)])
def test_the_native_channel_is_the_python_one_bit_for_bit(monkeypatch: pytest.MonkeyPatch, name: str) -> None:
    """The C channel (auv_channel_step, inside the native blocks) against Channel.process (the numpy path), with
    buffers so short that the C loop stops for Channel.service() every few steps (refills of 5-draw stream buffers,
    on-the-way slots grown from 4 to 64, log drains), on every loop path, and against the default buffers."""
    sc = scenario('broadcast_period_s = 0.0\n' + COSTLY[name], duration_s=0.6)
    ref_loop, ref = run(sc, native="0")  # the loop is kept to read its deliveries
    import auv_mujoco.world.channel as channel_mod

    monkeypatch.setattr(channel_mod, "stream_width", lambda n: 5)
    for native, pv in (("all", False), ("all", True), ("0", False), ("0", True)):
        loop, r = run(sc, native=native, per_vehicle=pv, monkeypatch=monkeypatch)
        assert loop.channel.u_width == 5 and loop.native == ("loop" if native == "all" else "none")
        bad = [k for k in set(ref.arrays) | set(r.arrays) if ref.arrays[k].tobytes() != r.arrays[k].tobytes()]
        assert bad == [], (native, pv, bad)
        assert _deliveries(loop) == _deliveries(ref_loop), (native, pv)
        if native == "all":
            assert loop.channel.pend_cap >= (64 if name == "fixed" else 8)  # grown while the C loop ran
    assert r.arrays["edge_delivered"].sum() > 1000  # every step carried messages


def test_the_native_loop_leaves_python_only_the_steps_with_events(monkeypatch: pytest.MonkeyPatch) -> None:
    """The cost of a non-ideal channel (<= 1.3 x the ideal step) rests on this: with a broadcast at every
    control step, Python's Channel.process runs only at the steps where an event or a topology switch falls."""
    calls: list[int] = []
    real = Channel.process

    def counted(self, k, node):
        calls.append(k)
        return real(self, k, node)

    monkeypatch.setattr(Channel, "process", counted)
    sc = scenario('broadcast_period_s = 0.0\n' + COSTLY["events"], duration_s=0.6)
    loop, r = run(sc)
    assert loop.native == "loop" and r.status == "ok"
    assert sorted(set(calls)) == [200, 300, 350, 450, 500] and len(calls) == 5
    calls.clear()
    run(sc, per_vehicle=True, monkeypatch=monkeypatch)
    assert sorted(set(calls)) == [200, 300, 350, 450, 500] and len(calls) == 5


def test_stream_buffers_do_not_change_the_streams() -> None:
    """Each stream's uniforms are the same sequence whatever the width they are drawn ahead in."""
    spec = NetworkSpec(channel=ChannelParams(broadcast_jitter_s=0.0005, broadcast_period_s=0.002,
                                             latency=dataclasses.replace(ChannelParams().latency, kind="uniform",
                                                                         max_s=0.01),
                                             loss=LossParams(kind="gilbert_elliott", p_good_to_bad=0.3,
                                                             p_bad_to_good=0.4)))
    out = []
    for width in (3, 7, 4096):
        ch = Channel(spec, ["F1", "F2"], ["L1"], [("F1", "L1", 1.0), ("F2", "F1", 1.0), ("F2", "L1", 1.0)],
                     dt_s=0.001, n_steps=3000, seed=11, width=width)
        node = np.zeros((3, 10))
        ch.start(node)
        for k in range(3000):
            ch.process(k, node + k)
        d = ch.deliveries()
        out.append((d["step"].tolist(), d["edge"].tolist(), ch.sent.tolist(), ch.delivered.tolist()))
    assert out[0] == out[1] == out[2] and len(out[0][0]) > 1000


def test_one_native_channel_step_is_process_bit_for_bit() -> None:
    """auv_channel_step against Channel.process on the same inputs, step by step, where the two could part: ties
    of the quantiser (numpy rounds half to even), a latency whose ratio to dt lands just above an integer (4.009 s
    / 1 ms = 4009.000000000001: step_of's 1e-9 keeps it at 4009 steps), a range limit, reordering, bursts."""
    from auv_mujoco import native
    from auv_mujoco.native.bindings import ChannelBinding
    from auv_mujoco.world.network_params import LatencyParams, LinkParams, QuantizationParams

    lib = native.library()
    assert lib is not None, native.info()
    spec = NetworkSpec(
        channel=ChannelParams(broadcast_period_s=0.0, max_range_m=3.0,
                              latency=LatencyParams(kind="uniform", max_s=0.02),
                              loss=LossParams(kind="gilbert_elliott", p_good_to_bad=0.2, p_bad_to_good=0.5)),
        links=(LinkParams("F1", "L1", latency=LatencyParams(kind="fixed", value_s=4.009)),
               LinkParams("F2", "F1", latency=LatencyParams(kind="range", sound_speed_mps=100.0, processing_s=0.001))),
        quantization=QuantizationParams(position_m=0.5, angle_rad=0.5, speed_mps=0.5, rate_radps=0.5))
    assert 4.009 / 0.001 > 4009
    edges = [("F1", "L1", 1.0), ("F2", "F1", 1.0), ("F2", "L1", 1.0), ("F1", "F2", 1.0)]
    a, b = (Channel(spec, ["F1", "F2"], ["L1"], edges, dt_s=0.001, n_steps=4200, seed=5, width=4) for _ in "ab")
    binding = ChannelBinding(lib, b)
    gen = np.random.default_rng(0)
    for k in range(4200):
        node = np.round(gen.uniform(-2.0, 2.0, size=(3, 10)) * 4) / 4  # quarters: x / 0.5 ties at odd quarters
        node[:, 9] = k * 0.001
        if k == 0:
            a.start(node)
            b.start(node)
        a.process(k, node)
        binding.step(k, node)
        binding.refresh()
    for name in ("held", "sent", "delivered", "pend_n", "pend_min", "u_pos", "ut_pos", "bad", "next_tx", "tx_n"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    da, db = a.deliveries(), b.deliveries()
    assert all(np.array_equal(da[key], db[key]) for key in da) and len(da["step"]) > 1000
    slow = da["edge"] == a.edge_names.index("F1 <- L1")
    assert set((da["step"][slow] - np.rint(da["sent_s"][slow] / 0.001)).tolist()) == {4009}
    assert np.any(a.sent < a.sent.max())  # the range limit cut some transmissions


@pytest.mark.parametrize("native", ["all", "0"])
def test_a_lossless_channel_at_the_control_rate_is_the_ideal_network_bit_for_bit(native: str) -> None:
    """Broadcasting every control period (1 ms) with no latency or loss, every receiver holds its neighbours' state
    of the same step: the channel's machinery (held messages, C channel in the blocks, CSR weights) must give the
    ideal network's run exactly."""
    _, ideal = run(scenario("", duration_s=1.0), native=native)
    loop, r = run(scenario("broadcast_period_s = 0.001", duration_s=1.0), native=native)
    assert loop.channel is not None and r.arrays["edge_delivered"].min() == 999  # steps 1 .. 999 (0: held at start)
    common = set(ideal.arrays) & set(r.arrays)
    assert {"eta", "tau", "z1", "f_hat"} <= common
    assert [k for k in common if ideal.arrays[k].tobytes() != r.arrays[k].tobytes()] == []
