"""[network.medium] in a scenario: bad input names its key, the native loop hands every step at which the medium
(or the propagation loss) acts to Python, so the native and reference paths agree bit for bit, and losses are
recorded by cause."""

from __future__ import annotations

import os
from pathlib import Path

import fleet_fixtures as ff
import numpy as np
import pytest

import auv_mujoco.loop.closed_loop as cl
from auv_mujoco import native
from auv_mujoco.apps.cli import EXIT_BAD_INPUT, main
from auv_mujoco.errors import ConfigError
from auv_mujoco.scenario.load import loads_scenario, parse_scenario
from auv_mujoco.world.medium import LOSS_CAUSES

ROOT = Path(__file__).resolve().parents[1]
PAPER = (ROOT / "scenarios" / "paper.toml").read_text()


def _text(extra: str) -> str:
    return PAPER.replace("\n[controller]\n", "\n" + extra + "\n[controller]\n", 1)


@pytest.mark.parametrize(("extra", "key"), [
    # 352 bits at 1000 bit/s: 0.352 s, longer than a 0.3 s period
    ("broadcast_period_s = 0.3\n[network.medium]\nbit_rate_bps = 1000.0", "network.broadcast_period_s"),
    # a period of 0.5 s less 0.2 s of jitter holds no 0.352 s packet
    ("broadcast_period_s = 0.5\nbroadcast_jitter_s = 0.2\n[network.medium]\nbit_rate_bps = 1000.0",
     "network.broadcast_period_s"),
    (("broadcast_period_s = 1.0\n[network.senders.F2]\nbroadcast_period_s = 0.2\n[network.medium]\n"
     "bit_rate_bps = 1000.0"), "network.senders.F2.broadcast_period_s"),
    ("[network.medium]\nhalf_duplex = false", "network.medium.bit_rate_bps"),
    ("[network.medium]\nbit_rate_bps = 1000.0\nmac = \"csma\"", "network.medium.mac"),
    # TDMA: a slot shorter than a packet plus the guard
    (("[network.medium]\nbit_rate_bps = 1000.0\nmac = \"tdma\"\ntdma_slot_s = 0.3\ntdma_guard_s = 0.05\n"
     "fleet_diameter_m = 20.0"), "network.medium.tdma_slot_s"),
    # a guard shorter than the diameter / sound speed (30 m / 1500 m/s = 0.02 s)
    (("[network.medium]\nbit_rate_bps = 1000.0\nmac = \"tdma\"\ntdma_slot_s = 0.5\ntdma_guard_s = 0.01\n"
     "fleet_diameter_m = 30.0"), "network.medium.tdma_guard_s"),
    # ... or than that plus one control period (0.001 s): a slot starts at a control step
    (("[network.medium]\nbit_rate_bps = 1000.0\nmac = \"tdma\"\ntdma_slot_s = 0.5\ntdma_guard_s = 0.0205\n"
     "fleet_diameter_m = 30.0"), "network.medium.tdma_guard_s"),
    # the followers start up to 4.3 m apart
    (("[network.medium]\nbit_rate_bps = 1000.0\nmac = \"tdma\"\ntdma_slot_s = 0.5\ntdma_guard_s = 0.05\n"
     "fleet_diameter_m = 1.0"), "network.medium.fleet_diameter_m"),
    (("[network.medium]\nbit_rate_bps = 1000.0\nmac = \"tdma\"\ntdma_slot_s = 0.5\ntdma_guard_s = 0.05\n"
     "fleet_diameter_m = 30.0\ntdma_order = [\"F1\", \"F2\"]"), "network.medium.tdma_order"),
])
def test_bad_medium_input_names_the_key(extra: str, key: str) -> None:
    with pytest.raises(ConfigError) as info:
        loads_scenario(_text(extra), source="m.toml")
    msg = str(info.value)
    assert msg.startswith(f"m.toml: {key}: ") and "\n" not in msg, msg


def test_a_bad_schedule_is_exit_2_naming_the_key(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "m.toml"
    f.write_text(_text("[network.medium]\nbit_rate_bps = 1000.0\nmac = \"tdma\"\ntdma_slot_s = 0.3\n"
                       "tdma_guard_s = 0.05\nfleet_diameter_m = 20.0"))
    assert main(["run", str(f), "--no-rrd", "--quiet", "--out", str(tmp_path / "out")]) == EXIT_BAD_INPUT == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "network.medium.tdma_slot_s" in err[0] and "Traceback" not in err[0], err


MEDIUM = {"broadcast_period_s": 0.08, "broadcast_jitter_s": 0.02, "medium": {"bit_rate_bps": 8000.0}}


def _run(network: dict, native: str):
    """The small fleet of the fixtures over 0.25 s with these [network] keys."""
    d = ff.data(**{"simulation.duration_s": 0.25})
    d["network"].update(network)
    sc = parse_scenario(d, source="m.toml")
    os.environ["AUV_MUJOCO_NATIVE"] = native
    try:
        loop = cl.ClosedLoop(sc)
        return loop, loop.run()
    finally:
        os.environ.pop("AUV_MUJOCO_NATIVE", None)


def test_a_run_with_the_medium_runs_it_on_every_path_and_records_losses_by_cause() -> None:
    loop, r = _run(MEDIUM, "all")
    # the native loop stops at every step the medium acts in, and Python runs it there: never skipped
    assert r.status == "ok" and loop.native == ("loop" if native.library() is not None else "none")
    _, ref = _run(MEDIUM, "0")
    for key in ref.arrays:
        assert np.array_equal(r.arrays[key], ref.arrays[key]), key
    lost = r.arrays["edge_lost"]
    assert lost.shape == (loop.channel.n_edges, len(LOSS_CAUSES))
    # each edge's broadcasts are sent, then delivered, lost, or still on the way at the end
    sent, delivered = r.arrays["edge_sent"], r.arrays["edge_delivered"]
    on_way = loop.channel.pend_n
    assert np.array_equal(sent, delivered + lost[:, :3].sum(axis=1) + lost[:, 4] + on_way)
    # everyone broadcasts within 0.02 s of the same times with 0.044 s packets: the fleet talks over itself
    assert lost[:, LOSS_CAUSES.index("half_duplex")].sum() + lost[:, LOSS_CAUSES.index("collision")].sum() > 0


def test_without_the_medium_a_lossy_run_records_no_new_array() -> None:
    _, r = _run({"broadcast_period_s": 0.08, "loss": {"kind": "bernoulli", "p": 0.2}}, "all")
    assert "edge_lost" not in r.arrays


def test_a_run_with_the_propagation_loss_is_the_same_on_every_path() -> None:
    net = {"broadcast_period_s": 0.05, "loss": {"kind": "propagation", "source_level_db": 95.0, "noise_psd_db": 50.0}}
    loop, r = _run(net, "all")
    assert r.status == "ok" and loop.channel.python_only
    _, ref = _run(net, "0")
    for key in ref.arrays:
        assert np.array_equal(r.arrays[key], ref.arrays[key]), key
    # a few metres apart at 95 dB: SNR = 95 - 15 log10(d) - 87 dB, a few dB, so some messages are lost, not all
    assert 0 < r.arrays["edge_delivered"].sum() < r.arrays["edge_sent"].sum()


def test_per_vehicle_laws_hear_the_same_medium(monkeypatch: pytest.MonkeyPatch) -> None:
    """The native per-vehicle stepper (C measures and fills the inboxes, Python runs the medium's steps) gives the
    batched reference's record bit for bit."""
    _, ref = _run(MEDIUM, "0")
    monkeypatch.setattr(cl, "fleet_law", lambda *a: None)
    loop, r = _run(MEDIUM, "all")
    assert loop.laws is not None
    for key in ("eta", "nu", "tau", "msg_age_s", "edge_lost", "edge_delivered"):
        assert np.array_equal(r.arrays[key], ref.arrays[key]), key


def test_the_medium_margins_map_each_mac_over_bit_rate_and_period(tmp_path: Path) -> None:
    """The study of sweeps/medium_margins.toml: cells pooled by MAC, bit rate and period (synthetic records: each
    verdict is set by hand), the boundary in words per MAC, and the CSV's columns."""
    from auv_mujoco.studies.margins import MEDIUM_KEYS, MEDIUM_LABELS, write_margins
    from auv_mujoco.sweeps.spec import load_sweep

    sweep = load_sweep(ROOT / "sweeps" / "medium_margins.toml")

    def rec(mac, rate, per, hull):
        return {"mac": mac, "bit_rate_bps": rate, "period_s": per, "status": "ok", "settle_time_s": 1.0,
                "max_z1_norm": 0.5, "max_hull_distance_after_transient_m": hull}

    recs = [rec(m, r, p, 0.0 if (m == "tdma" and p <= 0.5) else 1.0) for m in ("aloha", "tdma")
            for r in (4800.0, 9600.0, 19200.0) for p in (0.1, 0.2, 0.5, 1.0)]
    text, _ = write_margins(tmp_path, sweep, recs, plot=False, keys=MEDIUM_KEYS, labels=MEDIUM_LABELS)
    assert "\naloha: 12 outside" in text and "\ntdma: 9 contained, 3 outside" in text
    assert "period 0.5 s: contained up to bit rate 19200 bit/s" in text
    assert "period 1 s: not contained at any bit rate" in text
    header = (tmp_path / "margins.csv").read_text().splitlines()[0]
    assert header.startswith("mac,loss_p,bit_rate_bps,period_s,runs,verdict")
