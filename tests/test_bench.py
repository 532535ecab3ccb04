"""`auv-mujoco bench`: complete and self-consistent output (no timing thresholds: machines are noisy)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from auv_mujoco.apps import bench
from auv_mujoco.loop.closed_loop import ClosedLoop
from auv_mujoco.scenario.load import load_scenario
from auv_mujoco.world.graph import build_graph


def _check_row(r: dict, *, steps: int) -> None:
    p = r["per_step_us"]
    assert r["steps"] == steps
    assert set(p) == {*bench.PARTS, "unaccounted", "total"}
    assert all(np.isfinite(v) for v in p.values()) and p["total"] > 0
    parts = sum(p[k] for k in bench.PARTS)
    assert all(p[k] >= 0 for k in bench.PARTS)
    # Every timer runs inside the loop's wall clock (all CLOCK_MONOTONIC), so the parts can never exceed the
    # total; how much is left "unaccounted" depends on the machine's load (2-5 % idle, 11 % seen on a busy CI
    # host), so it is reported by the benchmark, not asserted here.
    assert parts <= p["total"] * (1 + 1e-9) + 1e-3, p
    assert p["unaccounted"] == pytest.approx(p["total"] - parts)
    assert r["split_sum_us"] == pytest.approx(parts)
    assert r["ratio_to_bare"] == pytest.approx(p["total"] / (r["bare_mj_step_us"] * r["substeps"]))
    assert r["real_time_factor"] == pytest.approx(r["simulated_s"] / r["wall_s"])
    assert r["simulated_s"] == pytest.approx(steps * r["control_period_s"])
    assert r["peak_rss_mb"] > 10 and r["recorded_mb"] > 0 and r["bare_mj_step_us"] > 0


def test_bench_output_is_complete_and_adds_up(tmp_path, cli):
    out = tmp_path / "b.json"
    proc = cli("bench", "--duration", "0.5", "--json", str(out))
    assert proc.returncode == 0, proc.stderr
    text = proc.stdout
    parts = [k for k in bench.PARTS if k not in ("observers", "law")]  # with a sink (--rerun), per-vehicle laws
    for label in (*(bench.LABELS[k] for k in (*parts, "unaccounted", "total")), "real-time factor",
                  "bare mj_step", "closed loop / bare mj_step", "peak memory (ru_maxrss", "start-up"):
        assert label in text, label
    data = json.loads(out.read_text())
    _check_row(data["main"], steps=500)
    assert data["main"]["scenario"] == "paper" and data["main"]["followers"] == 5
    assert data["main"]["native"] in ("loop", "forces", "none")
    assert data["startup"]["import_to_first_step_s"] > 0
    st = data["startup"]
    # the whole process of `run` contains its loop (both wall clocks of the same machine), and --help ran
    assert st["help_s"] > 0 and st["run_process_s"] > st["run_loop_s"] > 0
    assert st["run_ratio"] == pytest.approx(st["run_process_s"] / st["run_loop_s"])
    assert "auv-mujoco run paper --no-rrd" in text and "auv-mujoco --help" in text
    # the printed total is the JSON one
    total = float(re.search(r"total\s+([\d.]+) us", text).group(1))
    assert total == pytest.approx(data["main"]["per_step_us"]["total"], abs=0.01)


def test_bench_paths_fleet_and_rerun_sink():
    args = bench.build_args(["--duration", "0.2", "--paths", "--followers", "3", "6", "--no-startup", "--rerun"])
    data = bench.run_bench(args)
    _check_row(data["main"], steps=200)
    assert [r["mode"] for r in data["paths"]] == ["off", "forces", "all"]
    for r in data["paths"]:
        _check_row(r, steps=200)
    assert [r["followers"] for r in data["fleet"]] == [3, 6]
    for r in data["fleet"]:
        _check_row(r, steps=200)
        assert r["leaders"] == 4
    _check_row(data["rerun"], steps=200)
    assert data["rerun"]["rerun"] is True
    text = bench.format_report(data)
    assert "fleet scaling" in text and "implementations of the loop" in text and "Rerun sink" in text


def test_bench_works_with_native_code_off(cli):
    proc = cli("bench", "--duration", "0.1", "--no-startup", env={"AUV_MUJOCO_NATIVE": "0"})
    assert proc.returncode == 0, proc.stderr
    assert "native code: off" in proc.stdout and "[native: none]" in proc.stdout


@pytest.mark.parametrize("args,message", [
    (("--duration", "-1"), "--duration"),
    (("--followers", "0", "--duration", "0.1"), "--followers"),
    (("no-such-scenario",), "no-such-scenario"),
])
def test_bad_bench_input_is_one_line_and_exit_2(args, message, cli):
    proc = cli("bench", *args, "--no-startup")
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert message in proc.stderr and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


def test_bench_help(cli):
    proc = cli("bench", "--help")
    assert proc.returncode == 0 and "--followers" in proc.stdout and "AUV_MUJOCO_NATIVE" in proc.stdout


@pytest.mark.parametrize("n", [1, 5, 24])
def test_fleet_scenarios_are_valid_and_run(n):
    base = load_scenario("paper").with_overrides(duration_s=0.05)
    sc = bench.fleet_scenario(base, n)
    assert len(sc.followers) == n and len(sc.leaders) == 4
    g = build_graph(sc.follower_names, sc.leader_names, sc.edges)
    assert ((g.adjacency != 0).sum(axis=1) <= 3).all()  # layered: 1 to 3 in-neighbours
    assert bench.fleet_scenario(base, n) == sc  # deterministic
    result = ClosedLoop(sc).run()
    assert result.status == "ok" and np.isfinite(result.arrays["eta"]).all()


def test_module_is_registered_by_the_cli():
    from auv_mujoco.apps.cli import build_parser

    args = build_parser().parse_args(["bench", "--duration", "1"])
    assert args.func is bench.cmd_bench and args.duration == 1.0
    assert Path(bench.__file__).name == "bench.py"


def test_fleet_process_measures_a_fresh_run_and_its_memory():
    base = load_scenario("paper").with_overrides(duration_s=0.3, logging_every=10)
    r = bench.fleet_process(bench.fleet_scenario(base, 3))
    assert r["followers"] == 3 and r["logging_every"] == 10 and r["simulated_s"] == 0.3
    # the process contains its loop; its peak memory is at least the interpreter with numpy and MuJoCo loaded
    assert r["process_s"] > r["loop_s"] > 0 and r["ratio"] == pytest.approx(r["process_s"] / r["loop_s"])
    assert 50 < r["peak_rss_mb"] < 2000
    assert "whole process, fresh" in bench.format_fleet_process(r)


@pytest.mark.slow  # three channel benches: the full-length pass
def test_bench_channels_times_the_ideal_own_and_preset_channels():
    args = bench.build_args(["paper_acoustic", "--duration", "0.2", "--channels", "--no-startup"])
    data = bench.run_bench(args)
    rows = data["channels"]
    labels = [r["channel"] for r in rows]
    assert labels[:2] == ["ideal channel", "the scenario's own channel"] and labels[2:] == list(bench.channel_presets())
    for r in rows:
        assert r["native"] == "loop" and r["simulated_s"] == pytest.approx(0.2)
        assert r["ratio_to_ideal"] == pytest.approx(r["per_step_us"] / rows[0]["per_step_us"])
    text = bench.format_report(data)
    assert "channel cost" in text and "worst non-ideal channel" in text
