"""Rerun recordings: entity layout, decimation rate, hull membership, streaming vs one-shot, failed runs.

Every test reads the .rrd back with ``rerun.chunk.RrdReader`` (no viewer, no network).
"""

from __future__ import annotations

import dataclasses
import re
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest

from auv_mujoco.analysis import metrics
from auv_mujoco.errors import ConfigError
from auv_mujoco.loop.closed_loop import simulate
from auv_mujoco.scenario.model import (
    ControllerSpec,
    FollowerSpec,
    LeaderSpec,
    LoggingSpec,
    Scenario,
    SimulationSpec,
)
from auv_mujoco.world.leaders import Offset, make_trajectory

rerun_log = pytest.importorskip("auv_mujoco.sinks.rerun_sink")
import rerun as rr
from rerun.chunk import RrdReader

from auv_mujoco.sinks import rerun_viewer

DURATION_S = 5.0
RATE_HZ = 50.0
RERUN_CLI = Path(sys.executable).parent / "rerun"


def paper_like(kind: str = "pndsc", duration_s: float = DURATION_S, rate_hz: float = RATE_HZ) -> Scenario:
    """The paper's Section 5 layout (3 leaders on a sine, 5 followers), short; F5 starts outside the hull."""
    base = {"start": [0.0, 0.0], "velocity": [0.7, 0.0], "amplitude_m": 8.0, "period_s": 80.0}
    offsets = {"L1": (6.0, 0.0), "L2": (-4.0, 6.0), "L3": (-4.0, -6.0)}
    leaders = tuple(LeaderSpec(n, Offset(base=make_trajectory("sine", base), offset_body=o))
                    for n, o in offsets.items())
    eta0 = [(-3.0, 2.0, 0.3), (2.0, -3.0, -0.2), (-1.0, -1.0, 0.5), (1.5, 2.5, 0.0),
            (-7.0, -2.0, -0.4)]  # F5 starts outside
    followers = tuple(FollowerSpec(f"F{i + 1}", e) for i, e in enumerate(eta0))
    edges = (("F1", "L1", 1.0), ("F1", "F2", 1.0), ("F2", "L2", 1.0), ("F2", "F3", 1.0), ("F3", "L3", 1.0),
             ("F3", "F1", 1.0), ("F4", "F1", 1.0), ("F4", "F2", 1.0), ("F5", "F3", 1.0), ("F5", "F4", 1.0),
             ("F5", "L1", 1.0))
    return Scenario("paper_short", followers, leaders, edges, controller=ControllerSpec(kind=kind),
                    simulation=SimulationSpec(duration_s=duration_s, seed=1),
                    logging=LoggingSpec(rerun_rate_hz=rate_hz))


class CountingSink(rerun_log.RerunSink):
    """A RerunSink that counts the loop's update() calls."""

    n_updates = 0

    def update(self, arrays, n_recorded):
        self.n_updates += 1
        super().update(arrays, n_recorded)


def read_rrd(path: Path) -> dict[str, dict]:
    """entity -> {"t": sim_time (s) of the rows, "columns": {name: [values]}, "static": {name: value},
    "labels": {"t": ..., "columns": {"Points2D:labels": [...]}}}: rows that carry labels only (the hover labels,
    sent on the trail grid) are under "labels", with their own times."""
    def group():
        return {"t": [], "columns": defaultdict(list)}

    out: dict[str, dict] = defaultdict(lambda: {**group(), "static": {}, "labels": group()})
    for chunk in RrdReader(path).stream():
        rb = chunk.to_record_batch()
        e = out[chunk.entity_path]
        names = [n for n in rb.schema.names if ":" in n]
        if chunk.is_static:
            for n in names:
                e["static"][n] = rb.column(n).to_pylist()[-1]
            continue
        g = e["labels"] if names and all(n.endswith(":labels") for n in names) else e
        g["t"] += list(np.asarray(rb.column("sim_time").cast(pa.int64())) * 1e-9)
        for n in names:
            rows = rb.column(n).to_pylist()
            g["columns"][n] += [r[0] for r in rows] if n.startswith("TextLog:") else rows  # one line per row
    for e in out.values():  # chunks of one entity may come in any order: sort rows by time
        for g in (e, e["labels"]):
            order = np.argsort(g["t"], kind="stable")
            g["t"] = np.asarray(g["t"])[order]
            for n, v in g["columns"].items():
                g["columns"][n] = [v[i] for i in order]
    return dict(out)


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """One 5 s paper-like run recorded while it runs (streaming) and once more after the fact (one-shot)."""
    d = tmp_path_factory.mktemp("rrd")
    sc = paper_like()
    sink = CountingSink(sc, None, rrd_path=d / "stream.rrd", interval_s=0.05, stream=True,
                        scenario_text="# toml\nname = 'x'\n", recording_id="stream-run")
    result = simulate(sc, observers=[sink])
    sink.event(result.simulated_s, "check settle_time_s: PASS", "INFO")  # late event, as the CLI logs checks
    sink.close()
    oneshot = rerun_log.write_recording(result, d / "oneshot.rrd", recording_id="oneshot-run",
                                        events=[(result.simulated_s, "check max_tau_norm_N: FAIL", "ERROR")])
    slow = rerun_log.write_recording(result, d / "rate20.rrd", rate_hz=20.0)
    return {"result": result, "sink": sink, "stream": d / "stream.rrd", "oneshot": oneshot, "rate20": slow,
            "stream_data": read_rrd(d / "stream.rrd"), "oneshot_data": read_rrd(oneshot), "dir": d}


def series_entities(names):
    ents = ["/metrics/z1_norm", "/metrics/tau_norm", "/world/leaders", "/world/hull", "/world/targets"]
    for n in names:
        ents += [f"/world/followers/{n}", f"/metrics/hull_distance/{n}", f"/metrics/inside_hull/{n}"]
        ents += [f"/learning/{n}/{ax}" for ax in "uvr"]
    return ents


def test_entity_layout_and_ids(run):
    data, sc = run["oneshot_data"], run["result"].scenario
    expected = set(series_entities(sc.follower_names)) | {"/events", "/scenario"}
    expected |= {f"/world/followers/{n}/trail" for n in sc.follower_names}
    assert expected <= set(data), sorted(expected - set(data))
    reader = RrdReader(run["oneshot"])
    ids = [(r.application_id, r.recording_id) for r in reader.recordings()]
    assert ids == [("auv_mujoco", "oneshot-run")]
    assert len(reader.blueprints()) == 1
    assert "TextDocument:text" in data["/scenario"]["static"]
    assert data["/learning/F1/u"]["static"]["SeriesLines:names"] == ["f_u", "f_hat_u"]
    assert data["/world/headings/leaders"]["static"]["Arrows2D:labels"] == list(sc.leader_names)  # drawn
    assert "name = 'x'" in run["stream_data"]["/scenario"]["static"]["TextDocument:text"][0]


@pytest.mark.parametrize("which", ["stream_data", "oneshot_data"])
def test_samples_follow_the_rate(run, which):
    data = run[which]
    n_expected = DURATION_S * RATE_HZ  # 250
    for ent in series_entities(run["result"].scenario.follower_names):
        t = data[ent]["t"]
        assert abs(len(t) - n_expected) <= 1, (ent, len(t))
        np.testing.assert_allclose(np.diff(t), 1.0 / RATE_HZ, atol=1e-9)  # on the 50 Hz grid
    assert len(data["/learning/F2/v"]["columns"]["Scalars:scalars"][0]) == 2  # f and f_hat in one row


def test_other_rate_changes_the_count(run):
    data = read_rrd(run["rate20"])
    for ent in ("/metrics/z1_norm", "/metrics/hull_distance/F3", "/learning/F5/r"):
        assert abs(len(data[ent]["t"]) - DURATION_S * 20.0) <= 1


def test_streaming_and_one_shot_agree(run):
    assert run["sink"].n_updates >= 3  # the loop really streamed in several pieces
    s, o = run["stream_data"], run["oneshot_data"]
    for ent in series_entities(run["result"].scenario.follower_names):
        np.testing.assert_array_equal(s[ent]["t"], o[ent]["t"])
    np.testing.assert_array_equal(np.array(s["/metrics/z1_norm"]["columns"]["Scalars:scalars"]),
                                  np.array(o["/metrics/z1_norm"]["columns"]["Scalars:scalars"]))
    assert len(s["/world/followers/F1/trail"]["t"]) == len(o["/world/followers/F1/trail"]["t"])


def test_values_match_the_run(run):
    """Logged scalars, positions (east, -north) and hull membership agree with the run's arrays."""
    a, data = run["result"].arrays, run["stream_data"]
    t_log = data["/metrics/z1_norm"]["t"]
    k = np.searchsorted(a["t_s"], t_log - 1e-9)
    np.testing.assert_allclose(a["t_s"][k], t_log, atol=1e-9)
    z1 = np.array(data["/metrics/z1_norm"]["columns"]["Scalars:scalars"])[:, 0]
    np.testing.assert_allclose(z1, metrics.norm_per_sample(a["z1"])[k], rtol=1e-12)
    n_inside = 0
    for i, name in enumerate(run["result"].scenario.follower_names):
        inside = np.array(data[f"/metrics/inside_hull/{name}"]["columns"]["Scalars:scalars"])[:, 0]
        expect = a["hull_distance_m"][k, i] <= rerun_log.HULL_TOL_M
        np.testing.assert_array_equal(inside == 1.0, expect)
        n_inside += int(expect.sum())
        dist = np.array(data[f"/metrics/hull_distance/{name}"]["columns"]["Scalars:scalars"])[:, 0]
        np.testing.assert_allclose(dist, a["hull_distance_m"][k, i], rtol=1e-12, atol=1e-12)
        pos = np.array([p[0] for p in data[f"/world/followers/{name}"]["columns"]["Points2D:positions"]])
        np.testing.assert_allclose(pos[:, 0], a["eta"][k, i, 1], atol=1e-5)  # east right (float32)
        np.testing.assert_allclose(pos[:, 1], -a["eta"][k, i, 0], atol=1e-5)  # north up (y-down view)
        colors = np.array([c[0] for c in data[f"/world/followers/{name}"]["columns"]["Points2D:colors"]])
        green = (colors >> 8 & 0xFF) > (colors >> 24 & 0xFF)  # packed 0xRRGGBBAA: G > R means inside
        np.testing.assert_array_equal(green, expect)
        fu = np.array(data[f"/learning/{name}/u"]["columns"]["Scalars:scalars"])
        np.testing.assert_allclose(fu[:, 0], a["f"][k, i, 0], rtol=1e-12)
        np.testing.assert_allclose(fu[:, 1], a["f_hat"][k, i, 0], rtol=1e-12)
    assert 0 < n_inside < len(k) * len(run["result"].scenario.follower_names)  # both colours occur


def test_events(run):
    texts = run["stream_data"]["/events"]["columns"]["TextLog:text"]
    assert texts[0].startswith("run start")
    assert any(x.startswith("run end: status ok") for x in texts)
    assert any(x.startswith(("settled", "not settled")) for x in texts)
    assert "check settle_time_s: PASS" in texts
    o = run["oneshot_data"]["/events"]
    assert "check max_tau_norm_N: FAIL" in o["columns"]["TextLog:text"]
    assert "ERROR" in o["columns"]["TextLog:level"]
    # The settle event sits where the arrays say ||z1|| falls below the fraction for good.
    a, sc = run["result"].arrays, run["result"].scenario
    z = metrics.norm_per_sample(a["z1"])
    ts = metrics.settle_time(z, a["t_s"], sc.metrics.settle_fraction * z[0])
    ev = [(t, x) for t, x in zip(o["t"], o["columns"]["TextLog:text"], strict=True)
          if x.startswith("settled")]
    if np.isfinite(ts):
        assert len(ev) == 1 and abs(ev[0][0] - ts) < 1e-9


def test_event_after_close_raises_and_file_stays_valid(run):
    with pytest.raises(RuntimeError, match="closed"):
        run["sink"].event(0.0, "too late")
    with pytest.raises(ConfigError, match="level"):
        rerun_log.RerunSink(run["result"].scenario, None, rrd_path=None).event(0.0, "x", "LOUD")


@pytest.mark.skipif(not RERUN_CLI.exists(), reason="the rerun CLI is not installed next to python")
def test_rrd_verify(run):
    files = [run["stream"], run["oneshot"], run["rate20"]]
    p = subprocess.run([str(RERUN_CLI), "rrd", "verify", *map(str, files)], check=False,
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, p.stderr


def test_diverged_and_interrupted_runs_still_give_valid_files(run, tmp_path):
    res = run["result"]
    k = len(res.arrays["t_s"]) // 2
    arrays = {n: v[:k].copy() for n, v in res.arrays.items()}
    arrays["eta"][-1, 2] = np.nan  # the last sample of a diverging run
    arrays["tau"][-1] = np.inf
    arrays["hull_distance_m"][-1, 2] = np.nan
    diverged = dataclasses.replace(res, arrays=arrays, status="diverged", steps=k,
                                   error="simulation diverged at t = 2.500 s: F3")
    empty = dataclasses.replace(res, arrays={n: v[:0] for n, v in res.arrays.items()}, status="interrupted",
                                steps=0, error="interrupted by the user at t = 0.000 s")
    for name, r in (("diverged", diverged), ("empty", empty)):
        p = rerun_log.write_recording(r, tmp_path / f"{name}.rrd")
        data = read_rrd(p)
        texts = data["/events"]["columns"]["TextLog:text"]
        assert any(x.startswith(("diverged", "interrupted")) for x in texts), texts
        if RERUN_CLI.exists():
            assert subprocess.run([str(RERUN_CLI), "rrd", "verify", str(p)], check=False, capture_output=True,
                                  timeout=60).returncode == 0
    d = read_rrd(tmp_path / "diverged.rrd")
    assert abs(len(d["/metrics/z1_norm"]["t"]) - k / 1000 * RATE_HZ) <= 1  # + the last sample (stop)
    assert d["/metrics/z1_norm"]["t"][-1] == pytest.approx(arrays["t_s"][-1], abs=1e-9)
    assert d["/metrics/inside_hull/F3"]["columns"]["Scalars:scalars"][-1] == [0.0]  # NaN distance: outside


class Interrupt:
    """An observer that presses Ctrl-C after its second update."""

    interval_s = 0.05
    n = 0

    def update(self, arrays, n_recorded):
        self.n += 1
        if self.n == 2:
            raise KeyboardInterrupt

    def finish(self, result):
        pass


def test_really_interrupted_streaming_run(tmp_path):
    sc = paper_like(duration_s=3.0)
    sink = rerun_log.RerunSink(sc, None, rrd_path=tmp_path / "int.rrd", interval_s=0.05, close_on_finish=True,
                               stream=True)
    result = simulate(sc, observers=[sink, Interrupt()])
    assert result.status == "interrupted"
    data = read_rrd(tmp_path / "int.rrd")
    assert any(x.startswith("interrupted") for x in data["/events"]["columns"]["TextLog:text"])
    n = len(data["/metrics/z1_norm"]["t"])
    t = result.arrays["t_s"]
    ticks = np.floor(t * RATE_HZ + 1e-6)
    on_grid = len(np.unique(ticks))  # the first sample of each 20 ms tick ...
    assert n == on_grid + (ticks[-1] == ticks[-2])  # ... plus the last one, where the run stopped
    if RERUN_CLI.exists():
        assert subprocess.run([str(RERUN_CLI), "rrd", "verify", str(tmp_path / "int.rrd")],
                              check=False, capture_output=True, timeout=60).returncode == 0


def test_summary_and_headless_replay(run, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    s = rerun_log.summarize_rrd(run["oneshot"])
    assert "'auv_mujoco'" in s and "'oneshot-run'" in s
    # the learning axes are one line, or three when the screen has room (siblings merge to fit 24 lines)
    assert ("/learning/<name>/{r, u, v}" in s or "/learning/<name>/u" in s) and "F1, F2, F3, F4, F5" in s
    assert "250" in s
    assert "0.000 s .. 5.000 s" in s
    assert rerun_log.replay(run["oneshot"]) == s  # no display: the summary, at once
    forced = rerun_log.replay(run["oneshot"], spawn_viewer=True)
    assert "no display" in forced and s in forced
    with pytest.raises(ConfigError, match="no such file"):
        rerun_log.summarize_rrd(run["dir"] / "missing.rrd")


def test_spawn_without_display_is_graceful(monkeypatch, tmp_path):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    sc = paper_like(duration_s=0.5)
    sink = rerun_log.RerunSink(sc, None, rrd_path=tmp_path / "s.rrd", spawn=True, close_on_finish=True)
    assert "no display" in sink.viewer_message
    simulate(sc, observers=[sink])
    assert abs(len(read_rrd(tmp_path / "s.rrd")["/metrics/tau_norm"]["t"]) - 25) <= 1
    nothing = rerun_log.RerunSink(sc, None, rrd_path=None, spawn=True)  # no file, no viewer: a no-op sink
    simulate(sc, observers=[nothing])
    nothing.close()


def test_plan_convention_and_blueprint():
    np.testing.assert_allclose(rerun_log.plan_xy(np.array([[3.0, 4.0]])), [[4.0, -3.0]])  # (east, -north)
    assert rerun_log.default_blueprint(("F1", "F2")) is not None
    assert rerun_log.default_blueprint() is not None
    with pytest.raises(ConfigError, match="rate_hz"):
        rerun_log.RerunSink(paper_like(), None, rrd_path=None, rate_hz=0.0)


def test_sinks_and_the_run_path_do_not_import_rerun():
    code = ("import sys, auv_mujoco.sinks, auv_mujoco.sinks.run_dir, auv_mujoco.apps.cli, "
            "auv_mujoco.loop.closed_loop; print(sorted(m for m in sys.modules if m.split('.')[0] == 'rerun'))")
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True, timeout=60)
    assert out.stdout.strip() == "[]"


def test_send_rrd_copies_the_recording(run, tmp_path):
    """What replay streams to a viewer: every chunk of the file, read back equal (to a file sink here)."""
    rec = rr.RecordingStream("auv_mujoco", recording_id="copy")
    rec.set_sinks(rr.FileSink(str(tmp_path / "copy.rrd")))
    rerun_viewer.send_rrd(run["oneshot"], rec)
    rec.disconnect()
    copy, original = read_rrd(tmp_path / "copy.rrd"), run["oneshot_data"]
    assert set(copy) == set(original)
    for e, d in original.items():
        np.testing.assert_array_equal(copy[e]["t"], d["t"])
        assert copy[e]["columns"] == d["columns"] and copy[e]["static"] == d["static"], e


def test_viewer_that_cannot_start_is_one_line(monkeypatch):
    """With a display, rr.spawn failing (no executable) or a viewer that never listens: a message, no URL."""
    monkeypatch.setenv("DISPLAY", ":99")
    rec = rr.RecordingStream("auv_mujoco", recording_id="nothing")

    def missing(**kw):
        raise RuntimeError("Failed to find Rerun Viewer executable in PATH.\n\n    You can install ...")

    monkeypatch.setattr(rerun_viewer.rr, "spawn", missing)
    url, msg = rerun_viewer.start_viewer(rec, port=1)
    assert url is None and msg == ("the Rerun viewer could not be started: "
                                   "Failed to find Rerun Viewer executable in PATH.")
    calls = []
    monkeypatch.setattr(rerun_viewer.rr, "spawn", lambda **kw: calls.append(kw))  # "started", never listens
    url, msg = rerun_viewer.start_viewer(rec, port=1)  # port 1: nothing listens there
    assert url is None and "did not open port 1" in msg
    assert calls[0]["connect"] is False and calls[0]["port"] == 1 and calls[0]["recording"] is rec


# ------------------------------------------------------------------------------------------ plan-view geometry
def test_grid_spacing_is_the_next_1_2_5_step():
    from auv_mujoco.sinks.rerun_plan import grid_spacing_m, grid_strips

    # extent / 10 rounded up to 1, 2 or 5 x 10^k, by hand
    for extent, step in ((12.0, 2.0), (60.0, 10.0), (9.9, 1.0), (30.0, 5.0), (0.3, 0.05), (100.0, 10.0)):
        assert grid_spacing_m(extent) == pytest.approx(step), extent
    strips, labels, step = grid_strips(np.array([-3.0, -7.0]), np.array([9.0, 2.0]))
    assert step == 2.0 and len(strips) == len(labels)
    xs = sorted({float(s[0, 0]) for s in strips if s[0, 0] == s[1, 0]})  # vertical lines: east = x
    assert xs[0] <= -3.0 - 2.0 + 1e-9 and xs[-1] >= 9.0 + 2.0 - 1e-9 and np.allclose(np.diff(xs), 2.0)
    assert "east 0 m" in labels and "north 0 m" in labels and "north 6 m" in labels  # plan y = -north


def test_hull_fill_covers_a_triangle_by_hand():
    """Strokes of a right triangle (0,0), (4,0), (0,2) in plan coordinates: at height y the triangle spans
    x in [0, 4 - 2 y], so the strokes' lengths sum to the area / spacing, and none leaves the triangle."""
    from auv_mujoco.sinks.rerun_plan import hull_fill_strips

    tri = np.array([[[0.0, 0.0], [4.0, 0.0], [0.0, 2.0], [0.0, 0.0]]])
    n = 20
    strips, radius = hull_fill_strips(tri, n)
    h = 2.0 / n
    assert radius[0] == pytest.approx(h / 2)
    y = strips[0, :, 0, 1]
    np.testing.assert_allclose(y, (np.arange(n) + 0.5) * h)
    np.testing.assert_allclose(strips[0, :, 0, 0], 0.0, atol=1e-12)
    np.testing.assert_allclose(strips[0, :, 1, 0], 4.0 - 2.0 * y, atol=1e-12)  # the hypotenuse x = 4 - 2 y
    area = np.sum(strips[0, :, 1, 0] - strips[0, :, 0, 0]) * h  # midpoint rule: exact for a linear width
    assert area == pytest.approx(0.5 * 4.0 * 2.0, rel=1e-12)
    nan_poly = tri.copy()
    nan_poly[0, 1] = np.nan  # a diverged leader: zero-length strokes, no NaN sent
    s2, _ = hull_fill_strips(nan_poly, n)
    assert np.isfinite(s2).all() and np.ptp(s2[0, :, :, 0]) == 0.0


def test_fleet_reductions_against_numpy():
    from auv_mujoco.sinks.rerun_fleet import inside_fraction, worst_and_median

    rng = np.random.default_rng(3)
    x = rng.uniform(0.0, 2.0, (7, 31))
    got = worst_and_median(x)
    np.testing.assert_array_equal(got[:, 0], x.max(axis=1))
    np.testing.assert_array_equal(got[:, 1], np.median(x, axis=1))
    np.testing.assert_array_equal(worst_and_median(x, worst="min")[:, 0], x.min(axis=1))
    x[2, 5] = np.nan  # a diverged follower is the worst, and counts as outside
    assert np.isnan(worst_and_median(x)[2, 0]) and np.isfinite(worst_and_median(x)[2, 1])
    hull = np.array([[0.0, 0.0, 0.5, np.nan], [0.0, 1e-7, 1e-6, 2e-6]])
    np.testing.assert_array_equal(inside_fraction(hull), [0.5, 0.75])  # <= 1e-6 m is inside, by hand


def test_saturation_is_the_fraction_of_each_interval():
    from auv_mujoco.sinks.rerun_forces import interval_means

    sat = np.array([1, 0, 0, 1, 1, 1, 0, 0, 0, 0], dtype=float)[:, None, None]
    idx = np.array([0, 4, 9])  # intervals: [0], (0, 4] = 0,0,1,1, (4, 9] = 1,0,0,0,0
    np.testing.assert_allclose(interval_means(sat, idx)[:, 0, 0], [1.0, 0.5, 0.2])


def test_summary_document_lists_each_check():
    from auv_mujoco.analysis.summary import CheckResult
    from auv_mujoco.sinks.rerun_summary import summary_document

    s = {"scenario": "paper", "controller": "pndsc", "seed": 7, "status": "ok", "settle_time_s": 1.35,
         "max_hull_distance_m": 0.0, "max_z1_norm": None, "n_followers": 5, "n_leaders": 3}
    checks = [CheckResult("settle_time_s", 1.35, 10.0, True), CheckResult("max_target_error_m", 0.3, 0.2, False)]
    text = summary_document(s, checks)
    assert text.startswith("# FAIL: paper (pndsc)")
    assert "| **PASS** | settle_time_s | 1.35 | 10 |" in text and "| **FAIL** | max_target_error_m | 0.3 | 0.2 |" in text
    assert "**seed** 7" in text and "| settle time | 1.35 | s |" in text and "max ||z1||" not in text  # null: left out
    assert summary_document(s, checks[:1]).startswith("# PASS")
    assert summary_document({**s, "status": "diverged"}, checks[:1]).startswith("# FAIL")
    assert "No `[checks]`" in summary_document(s)


def test_cli_recording_has_the_summary_of_metrics_json(tmp_path):
    import json

    from auv_mujoco.apps.cli import main

    assert main(["check", "paper", "--duration", "3", "--out", str(tmp_path / "r"), "--quiet"]) in (0, 1)
    data = read_rrd(tmp_path / "r" / "recording.rrd")
    text = data["/summary"]["static"]["TextDocument:text"][0]
    m = json.loads((tmp_path / "r" / "metrics.json").read_text())
    assert f"**seed** {m['seed']}" in text and f"**status** {m['status']}" in text
    assert "| **FAIL** | settle_time_s |" in text or "| **PASS** | settle_time_s |" in text
    assert f"| max target error | {m['max_target_error_m']:.4g} | m |" in text


def test_a_fleet_is_one_batch_with_fleet_series(tmp_path):
    """Above PER_FOLLOWER_MAX followers: no per-follower entity, /world/followers holds every follower each
    sample, and the fleet series equal the reductions of the run's own arrays."""
    from auv_mujoco.apps.bench import fleet_scenario
    from auv_mujoco.sinks.rerun_layout import PER_FOLLOWER_MAX

    m = PER_FOLLOWER_MAX + 5
    sc = fleet_scenario(paper_like(), m)
    sc = dataclasses.replace(sc, simulation=dataclasses.replace(sc.simulation, duration_s=1.0),
                             logging=dataclasses.replace(sc.logging, rerun_rate_hz=10.0))
    result = simulate(sc)
    p = rerun_log.write_recording(result, tmp_path / "fleet.rrd")
    data = read_rrd(p)
    assert not any(e.startswith(("/world/followers/", "/metrics/hull_distance/", "/learning/")) for e in data)
    pos = data["/world/followers"]["columns"]["Points2D:positions"]
    t = data["/world/followers"]["t"]
    assert len(t) == 10 and all(len(row) == m for row in pos)
    a = result.arrays
    k = np.searchsorted(a["t_s"], t - 1e-9)
    np.testing.assert_allclose(np.array(pos)[:, :, 0], a["eta"][k, :, 1], atol=1e-5)  # east
    frac = np.array(data["/fleet/inside_fraction"]["columns"]["Scalars:scalars"])[:, 0]
    np.testing.assert_allclose(frac, np.mean(a["hull_distance_m"][k] <= 1e-6, axis=1))
    hd = np.array(data["/fleet/hull_distance"]["columns"]["Scalars:scalars"])
    np.testing.assert_allclose(hd[:, 0], a["hull_distance_m"][k].max(axis=1), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(hd[:, 1], np.median(a["hull_distance_m"][k], axis=1), rtol=1e-12, atol=1e-12)
    s = rerun_log.summarize_rrd(p)
    assert len(s.splitlines()) <= 23 and max(map(len, s.splitlines())) <= 120
    clear = a["clearance_m"]  # every run measures each follower's hull clearance
    got = np.array(data["/fleet/clearance"]["columns"]["Scalars:scalars"])
    np.testing.assert_allclose(got[:, 0], clear[k].min(axis=1), rtol=1e-12)  # worst = the smallest
    np.testing.assert_allclose(got[:, 1], np.median(clear[k], axis=1), rtol=1e-12)


def test_replay_summary_fits_one_screen_with_many_names(tmp_path):
    """20 followers (per-follower entities, the most there can be): one screen, names abbreviated."""
    from auv_mujoco.apps.bench import fleet_scenario
    from auv_mujoco.sinks.rerun_layout import PER_FOLLOWER_MAX

    sc = fleet_scenario(paper_like(), PER_FOLLOWER_MAX)
    sc = dataclasses.replace(sc, simulation=dataclasses.replace(sc.simulation, duration_s=0.2))
    p = rerun_log.write_recording(simulate(sc), tmp_path / "many.rrd")
    lines = rerun_log.summarize_rrd(p).splitlines()
    assert len(lines) <= 23 and max(map(len, lines)) <= 120, "\n".join(lines)
    assert any(f"({PER_FOLLOWER_MAX} in all)" in x for x in lines)


def test_trail_segments_make_the_whole_path(tmp_path):
    """The trail's last row (the open segment) after the completed segments of .../trail/done is the path on
    the 5-Hz trail grid, point for point, and no row holds more than TRAIL_SEGMENT points."""
    sc = paper_like(duration_s=25.0, rate_hz=10.0)  # 126 trail points: two complete segments of 50 and the rest
    result = simulate(sc)
    data = read_rrd(rerun_log.write_recording(result, tmp_path / "trail.rrd"))
    a = result.arrays
    for name, col, path in (("F2", 1, "/world/followers/F2/trail"), ("L1", 0, "/world/leaders/trail")):
        open_rows = data[path]["columns"]["LineStrips2D:strips"]
        done = data[f"{path}/done"]["columns"]["LineStrips2D:strips"][-1]
        assert max(len(s) for row in open_rows for s in row) <= rerun_log.TRAIL_SEGMENT, name
        nl = len(sc.leader_names) if name.startswith("L") else 1
        j = col if nl > 1 else 0  # a follower's entity holds its own strip only; the leaders' one strip each
        pieces = [np.array(s) for s in done[j::nl]] + [np.array(open_rows[-1][j])]
        pts = np.concatenate([pieces[0]] + [p[1:] for p in pieces[1:]])  # segments share their end points
        ticks = np.floor(a["t_s"] * 5.0 + 1e-6)
        first = np.flatnonzero(np.diff(np.concatenate([[-1], ticks])) > 0)  # first sample of each 0.2 s
        first = first[np.isin(first, np.searchsorted(a["t_s"], data["/metrics/z1_norm"]["t"] - 1e-9))]
        eta = a["eta"][:, col] if nl == 1 else a["leaders_eta"][:, col]
        ref = rerun_log.plan_xy(eta[first, :2])
        last = np.searchsorted(a["t_s"], data["/metrics/z1_norm"]["t"][-1:] - 1e-9)  # the trail ends at the last drawn
        ref = np.concatenate([ref, rerun_log.plan_xy(eta[last, :2])]) if len(pts) == len(ref) + 1 else ref
        np.testing.assert_allclose(pts, ref, atol=1e-5)  # float32


LABEL = re.compile(r"^(\S+) \(t = (-?\d+\.\d\d) s\): north (-?\d+\.\d\d) m, east (-?\d+\.\d\d) m$")
START = re.compile(r"^(\S+) start: north (-?\d+\.\d\d) m, east (-?\d+\.\d\d) m$")


@pytest.mark.parametrize("scenario, duration_s", [("paper", 1.0), ("large", 1.0)])
def test_hover_labels_say_north_and_east_of_the_trajectory(tmp_path, scenario, duration_s):
    """Hovering a follower, a leader or a start marker shows its north and east (the plan view's own hover
    values are (east, -north)): every label, in the per-follower layout (paper, 5 followers) and the fleet layout
    (large, 24), names a vehicle and a time and gives that vehicle's position in the run's trajectory.npz at
    that time; the labels come 5 times a simulated second from t = 0 (so every time has one)."""
    from auv_mujoco.apps.cli import main
    from auv_mujoco.sinks.rerun_layout import fleet_mode

    out = tmp_path / scenario
    assert main(["run", scenario, "--duration", str(duration_s), "--out", str(out), "--quiet"]) == 0
    z = np.load(out / "trajectory.npz")
    followers, leaders = [str(n) for n in z["follower_names"]], [str(n) for n in z["leader_names"]]
    data = read_rrd(out / "recording.rrd")
    fleet = fleet_mode(len(followers))
    assert fleet == (scenario == "large")
    # (entity, names of its instances in order, their positions (K, n, 2) north/east)
    vehicles = [("/world/leaders", leaders, z["leaders_eta"][..., :2])]
    if fleet:
        vehicles.append(("/world/followers", followers, z["eta"][..., :2]))
    else:
        vehicles += [(f"/world/followers/{n}", [n], z["eta"][:, i: i + 1, :2]) for i, n in enumerate(followers)]
    half_cent = 0.005 + 1e-9  # the labels give metres and seconds to 2 decimals
    for entity, names, ne in vehicles:
        lab = data[entity]["labels"]
        rows = lab["columns"]["Points2D:labels"]
        assert len(rows) == round(duration_s * 5.0), (entity, len(rows))  # the 5 Hz grid, 0 .. duration - 0.2
        np.testing.assert_allclose(lab["t"], np.arange(len(rows)) * 0.2, atol=0.011)  # within a recorded step
        for t_row, row in zip(lab["t"], rows, strict=True):
            k = int(np.argmin(np.abs(z["t_s"] - t_row)))
            assert abs(z["t_s"][k] - t_row) < 1e-6, (entity, t_row)  # a label row sits on a recorded sample
            assert len(row) == len(names)
            for i, (text, name) in enumerate(zip(row, names, strict=True)):
                m = LABEL.match(text)
                assert m, text
                assert m[1] == name and abs(float(m[2]) - t_row) <= half_cent, (text, t_row)
                assert abs(float(m[3]) - ne[k, i, 0]) <= half_cent, (text, ne[k, i])  # north = x
                assert abs(float(m[4]) - ne[k, i, 1]) <= half_cent, (text, ne[k, i])  # east = y
    starts = data["/world/start"]["static"]["Points2D:labels"]
    start_ne = np.concatenate([z["eta"][0, :, :2], z["leaders_eta"][0, :, :2]])
    assert len(starts) == len(followers) + len(leaders)
    for text, name, (north, east) in zip(starts, followers + leaders, start_ne, strict=True):
        m = START.match(text)
        assert m and m[1] == name, text
        assert abs(float(m[2]) - north) <= half_cent and abs(float(m[3]) - east) <= half_cent, (text, north, east)
    assert data["/world/leaders"]["static"]["Points2D:show_labels"] == [False]  # hover only; the names are drawn
    # Rerun 0.41's hover tooltip lists an instance's labels only for an entity of one archetype (measured in the
    # browser: the Points2D + Arrows2D entity showed "2 archetypes" and no values): the arrows are elsewhere
    for entity, _, _ in vehicles[: 2 if fleet else 1]:
        names = set(data[entity]["columns"]) | set(data[entity]["static"]) | set(data[entity]["labels"]["columns"])
        assert {n.split(":")[0] for n in names} == {"Points2D"}, (entity, sorted(names))
