"""docs/performance.md is generated from `auv-mujoco bench --json` output (tools/perf_page.py), not typed by hand.

The tables are checked for their structure against a bench document made here (its numbers chosen by the test,
so each expected cell is computed from them, not taken from the generator), and the committed page for being
exactly what the generator makes of the committed JSON. No timing is compared with a fresh measurement.
"""

from __future__ import annotations

import copy
from pathlib import Path

import pytest
from conftest import tool_module

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def perf_page():
    return tool_module("perf_page")


def _result(total_us: float, *, followers: int = 5, scenario: str = "paper", controller: str = "pndsc",
            mode: str = "all") -> dict:
    parts = {"forces": 1.0, "controller": 2.0, "law": 0.0, "mujoco": 8.0, "recording": 0.5, "disturbances": 0.25}
    return {"scenario": scenario, "mode": mode, "native": "loop", "followers": followers, "controller": controller,
            "simulated_s": 2.0, "per_step_us": {**parts, "observers": 0.0, "unaccounted": 0.0, "total": total_us},
            "bare_mj_step_us": 8.0, "ratio_to_bare": total_us / 8.0, "real_time_factor": 1000.0 / total_us,
            "peak_rss_mb": 80.0}


def _doc(bench_extra: dict, command: list[str]) -> dict:
    bench = {"python": "3.11.7", "mujoco": "4.2.0", "numpy": "2.4.6", "main": _result(16.0), **bench_extra}
    return {"command": command, "host": {"cpus": 2, "loadavg_1min": 0.5, "utc": "2026-01-01 00:00"}, "bench": bench}


def _tables(page: str) -> dict[str, list[list[str]]]:
    """{section title: rows of its table, header first}, from the '## ' sections of a Markdown page."""
    out: dict[str, list[list[str]]] = {}
    title = None
    for line in page.splitlines():
        if line.startswith("## "):
            title = line[3:].strip()
        elif line.startswith("|") and title is not None:
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            if set(cells) != {"---"}:
                out.setdefault(title, []).append(cells)
    return out


def test_tables_have_the_structure_of_the_bench_json(perf_page):
    channels = [{"channel": "ideal channel", "per_step_us": 16.0, "ratio_to_ideal": 1.0},
                {"channel": "lossy", "per_step_us": 20.0, "ratio_to_ideal": 1.25}]
    fleet = [_result(200.0, followers=100), _result(2400.0, followers=1000)]
    paths = [_result(320.0, mode="off"), _result(160.0, mode="forces"), _result(16.0, mode="all")]
    docs = {
        "a": _doc({"channels": channels, "rerun": _result(18.0)}, ["paper", "--channels"]),
        "b": _doc({"fleet": fleet, "paths": paths}, ["swarm", "--followers", "100", "1000"]),
    }
    docs["b"]["bench"]["main"] = _result(2400.0, followers=1000, controller="/x/y/law.py:MyLaw")
    t = _tables(perf_page.render(docs))

    assert [r[0] for r in t["Measurements"][1:]] == ["a", "b"]
    assert t["Measurements"][1][1] == "`auv-mujoco bench paper --channels`"
    docs["a"]["env"] = {"AUV_MUJOCO_NATIVE": "0"}
    assert _tables(perf_page.render(docs))["Measurements"][1][1] == "`AUV_MUJOCO_NATIVE=0 auv-mujoco bench paper --channels`"
    del docs["a"]["env"]

    main = t["Cost per control step"]
    assert main[0] == ["measurement", "scenario", "law", "followers", "native", "simulated s", "us / control step",
                       "forces", "controller", "laws", "MuJoCo", "recording", "disturbances", "bare mj_step us",
                       "x bare", "real-time factor", "peak MB"]
    assert [r[0] for r in main[1:]] == ["a", "a, Rerun sink on", "b"]  # one row per run, the sink run after its own
    assert all(len(r) == len(main[0]) for r in main)
    assert main[1][6] == "16.00" and main[2][6] == "18.00" and main[3][6] == "2400.00"
    assert main[1][14] == f"{16.0 / 8.0:.2f}"
    assert main[3][2] == "law.py:MyLaw" and main[3][3] == "1000"

    chan = t["Channel cost"]
    assert chan[0] == ["measurement", "channel", "us / control step", "x ideal"]
    assert [r[1:] for r in chan[1:]] == [["ideal channel", "16.00", "1.00"], ["lossy", "20.00", "1.25"]]

    fl = t["Fleet scaling"]
    assert [r[1] for r in fl[1:]] == ["100", "1000"]
    assert fl[2][2] == "2400.0" and fl[2][3] == f"{2400.0 / 1000:.2f}" and fl[2][4] == f"{2400.0 / 200.0:.2f}"

    lp = t["Loop implementations"]
    assert len(lp) == 1 + 3
    assert [r[4] for r in lp[1:]] == [f"{320 / 320:.1f}", f"{320 / 160:.1f}", f"{320 / 16:.1f}"]  # speed-up

    assert "Per-vehicle laws" not in t  # no document ran per-vehicle laws (law time 0)
    assert "Fresh processes" not in t  # neither document measured start-up

    per_vehicle = {"c": _doc({}, ["examples/custom_law/paper_pd.toml"])}
    per_vehicle["c"]["bench"]["main"]["per_step_us"].update(law=40.0, total=60.0)
    laws = _tables(perf_page.render(per_vehicle))["Per-vehicle laws"]
    # the loop around the laws: total 60 - laws 40 - forces 1 - MuJoCo 8 (the parts _result sets)
    assert laws[1][3:] == ["40.00", f"{60.0 - 40.0 - 1.0 - 8.0:.2f}"]


def test_sections_follow_what_was_measured(perf_page):
    only_main = {"m": _doc({}, ["paper", "--no-startup"])}
    t = _tables(perf_page.render(only_main))
    assert set(t) == {"Measurements", "Cost per control step"}
    with_startup = copy.deepcopy(only_main)
    with_startup["m"]["bench"]["startup"] = {"import_to_first_step_s": 0.9, "native": "loop", "process_wall_s": 1.2,
                                             "help_s": 0.03, "run_process_s": 1.9, "run_loop_s": 1.3,
                                             "run_ratio": 1.9 / 1.3}
    fresh = _tables(perf_page.render(with_startup))["Fresh processes"]
    assert fresh[-1][2:] == ["1.90 / 1.30", f"{1.9 / 1.3:.2f}"]


def test_the_committed_page_is_the_generator_output_of_the_committed_json(perf_page):
    docs = perf_page.load()
    assert docs, "docs/perf/ holds no measurement: run `python tools/perf_page.py --measure`"
    page = (ROOT / "docs" / "performance.md").read_text()
    assert page == perf_page.render(docs), "docs/performance.md is stale: run `python tools/perf_page.py`"


def test_each_committed_measurement_is_one_of_the_generator_commands(perf_page):
    commands = {name: (args, env) for name, args, env in perf_page.MEASUREMENTS}
    for name, doc in perf_page.load().items():
        assert name in commands, f"docs/perf/{name}.json is not a measurement of tools/perf_page.py"
        assert (tuple(doc["command"]), doc.get("env", {})) == commands[name], name
        assert {"main", "python", "mujoco", "numpy"} <= set(doc["bench"]), name
