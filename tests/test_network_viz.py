"""The acoustic channel in the Rerun recording: links coloured by age, age of information per follower,
the channel's events and isolation warnings in /events, and nothing new for a run without a channel.

Every test reads the .rrd back with ``rerun.chunk.RrdReader`` (via tests/test_rerun_log.read_rrd).
"""

from __future__ import annotations

import tomllib

import numpy as np
import pytest

from auv_mujoco.loop.closed_loop import simulate
from auv_mujoco.resources import scenarios_dir
from auv_mujoco.scenario.load import parse_scenario

rerun_sink = pytest.importorskip("auv_mujoco.sinks.rerun_sink")
from rerun.chunk import RrdReader

from auv_mujoco.sinks.rerun_layout import AGE_STALE_S, plan_xy
from auv_mujoco.sinks.rerun_network import LINK_SHIFT_M, age_colors, parse_edges
from test_rerun_log import read_rrd

DURATION_S = 3.0
LATENCY_S = 0.2
PERIOD_S = 0.5
CUT_S = 1.0    # F1 <- L1 down from here to the end
MODEM_S = 1.5  # F5's modem down from here to the end: F1 (via F5) and F5 lose every path from a leader


def paper_data(network: dict | None) -> dict:
    with open(scenarios_dir() / "paper.toml", "rb") as f:
        data = tomllib.load(f)
    data["simulation"]["duration_s"] = DURATION_S
    if network:
        data["network"].update(network)
    return data


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    d = tmp_path_factory.mktemp("netviz")
    net = {"broadcast_period_s": PERIOD_S, "latency": {"kind": "fixed", "value_s": LATENCY_S},
           "events": [{"t_s": CUT_S, "kind": "link_down", "edge": "F1 <- L1"},
                      {"t_s": MODEM_S, "kind": "vehicle_down", "vehicle": "F5"}]}
    out = {}
    for name, spec in (("net", net), ("ideal", None)):
        result = simulate(parse_scenario(paper_data(spec)))
        path = rerun_sink.write_recording(result, d / f"{name}.rrd", recording_id=name)
        out[name] = {"result": result, "data": read_rrd(path), "path": path}
    return out


def _at(entity: dict, t_s: float) -> int:
    return int(np.argmin(np.abs(entity["t"] - t_s)))


def test_links_drawn_from_sender_to_receiver_coloured_by_age(runs):
    res, data = runs["net"]["result"], runs["net"]["data"]
    a, names = res.arrays, tuple(res.edge_names)
    links = data["/world/links"]
    assert len(links["t"]) == pytest.approx(DURATION_S * 50, abs=1)  # on the 50 Hz grid like every series
    nodes = tuple(res.scenario.follower_names) + tuple(res.scenario.leader_names)
    rcv, snd = parse_edges(names, nodes)
    for t_s in (0.8, 2.4):  # before the cut: all 10 edges; after: F1 <- L1 and F5's 3 edges are down
        r = _at(links, t_s)
        k = int(np.argmin(np.abs(a["t_s"] - links["t"][r])))
        labels = links["columns"]["LineStrips2D:labels"][r]
        shown = [lb.split(":")[0] for lb in labels]
        up = [e for e in range(len(names)) if a["link_up"][k, e] > 0.5]
        assert shown == [names[e] for e in up]
        pos = plan_xy(np.concatenate([a["eta"][k, :, :2], a["leaders_eta"][k, :, :2]]))
        for strip, e in zip(links["columns"]["LineStrips2D:strips"][r], up, strict=True):
            p0, p1 = np.array(strip)
            # endpoints at the sender and the receiver, shifted sideways by LINK_SHIFT_M (float32 in the file)
            np.testing.assert_allclose(np.linalg.norm(p0 - pos[snd[e]]), LINK_SHIFT_M, atol=1e-4)
            np.testing.assert_allclose(np.linalg.norm(p1 - pos[rcv[e]]), LINK_SHIFT_M, atol=1e-4)
        rgba = np.array(links["columns"]["LineStrips2D:colors"][r], dtype=np.uint32)
        want = age_colors(a["msg_age_s"][k, up]).astype(np.uint32)
        np.testing.assert_array_equal(rgba, (want[:, 0] << 24) | (want[:, 1] << 16) | (want[:, 2] << 8) | want[:, 3])
    r = _at(links, 2.4)
    assert len(links["columns"]["LineStrips2D:strips"][r]) == 6
    down = data["/world/links/down"]
    rd = _at(down, 2.4)
    assert sorted({lb.split(":")[0] for lb in down["columns"]["LineStrips2D:labels"][rd]}) == \
        ["F1 <- F5", "F1 <- L1", "F5 <- F4", "F5 <- L2"]


def test_age_colour_scale():
    c = age_colors(np.array([0.0, AGE_STALE_S / 2, AGE_STALE_S, 10 * AGE_STALE_S]))
    assert c[0, 1] > c[0, 0] and c[0, 1] > c[0, 2]  # green
    assert c[1, 0] > 200 and c[1, 1] > 150           # yellow
    assert c[2, 0] > 200 and c[2, 1] < 60            # red
    np.testing.assert_array_equal(c[2], c[3])        # saturates


def test_age_of_information_per_follower(runs):
    res, data = runs["net"]["result"], runs["net"]["data"]
    a, names = res.arrays, list(res.edge_names)
    ent = data["/network/age/F2"]
    ins = [e for e, n in enumerate(names) if n.startswith("F2 <-")]
    assert data["/network/age/F2"]["static"]["SeriesLines:names"] == ["F2 from F1", "F2 from L2"]
    k = np.searchsorted(a["t_s"], ent["t"] - 1e-9)
    np.testing.assert_allclose(np.array(ent["columns"]["Scalars:scalars"]), a["msg_age_s"][k][:, ins], atol=1e-9)
    vals = np.array(ent["columns"]["Scalars:scalars"])
    late = ent["t"] > 1.0
    # a fixed latency and period: every held message is LATENCY_S .. LATENCY_S + PERIOD_S old once the first
    # broadcast has arrived (to the control step: the recorder's time of a sample is that of the step)
    assert vals[late].min() >= LATENCY_S - 1e-6 and vals[late].max() <= LATENCY_S + PERIOD_S + 1e-3
    f1 = np.array(data["/network/age/F1"]["columns"]["Scalars:scalars"])[:, 1]  # F1 <- L1, cut at CUT_S
    t1 = data["/network/age/F1"]["t"]
    grow = t1 > CUT_S + 0.5
    np.testing.assert_allclose(np.diff(f1[grow]), np.diff(t1[grow]), atol=1e-6)  # nothing arrives: age = t - c


def test_channel_events_and_isolation_logged(runs):
    log = runs["net"]["data"]["/events"]
    rows = list(zip(log["t"], log["columns"]["TextLog:text"], log["columns"]["TextLog:level"], strict=True))
    def find(text):
        hits = [(t, lv) for t, s, lv in rows if text in s]
        assert hits, (text, [s for _, s, _ in rows])
        return hits[0]
    assert find("network: link F1 <- L1 down") == (pytest.approx(CUT_S), "WARN")
    assert find("network: modem of F5 down") == (pytest.approx(MODEM_S), "WARN")
    t, lv = find("network: F5 has no directed path from any leader")
    assert t == pytest.approx(MODEM_S) and lv == "WARN"
    t, _ = find("network: F1 has no directed path from any leader")
    assert t == pytest.approx(MODEM_S)
    assert not any("again" in s for _, s, _ in rows)  # neither reconnects before the end


def test_no_channel_no_change(runs):
    data, path = runs["ideal"]["data"], runs["ideal"]["path"]
    assert runs["ideal"]["result"].network is None
    assert not [e for e in data if e.startswith(("/network", "/world/links"))]
    assert not any(s.startswith("network:") for s in data["/events"]["columns"]["TextLog:text"])
    assert "Links" not in data["/legend"]["static"]["TextDocument:text"][0]
    assert "Links" in runs["net"]["data"]["/legend"]["static"]["TextDocument:text"][0]

    def blueprint_text(p):
        reader = RrdReader(p)  # the view names, from the blueprint store's string columns
        out = []
        for ch in reader.stream(store=reader.blueprints()[0]):
            rb = ch.to_record_batch()
            out += [str(rb.column(n).to_pylist()) for n in rb.schema.names if "Name" in n or "name" in n]
        return "".join(out)

    assert "Age of information" not in blueprint_text(path)
    assert "Age of information" in blueprint_text(runs["net"]["path"])
