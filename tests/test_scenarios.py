"""Every shipped scenario runs (short), and passes its own [checks] at full length (slow-marked).

The full-length `auv-mujoco check scenarios/paper.toml` here is the project's CI gate on containment.
"""

import os
import re
import subprocess
import sys
import xml.etree.ElementTree as ET
from dataclasses import replace

import numpy as np
import pytest

from auv_mujoco.loop.closed_loop import simulate
from auv_mujoco.resources import scenarios_dir
from auv_mujoco.scenario.load import load_scenario, shipped_scenarios
from auv_mujoco.scenario.write import HEADER, dump_scenario

SHIPPED = shipped_scenarios()


def test_the_issue_scenarios_are_shipped():
    assert {"paper", "current", "turning", "large"} <= set(SHIPPED)
    large = load_scenario("large")
    assert len(large.followers) >= 20 and len(large.leaders) >= 4
    from auv_mujoco.world.graph import build_graph

    g = build_graph(large.follower_names, large.leader_names, large.edges)
    assert g.in_degree.max() <= 2  # sparse
    assert load_scenario("current").current.active
    turning = load_scenario("turning")
    assert all(ld.trajectory.offset_end_body is not None for ld in turning.leaders)  # changes shape


@pytest.mark.parametrize("name", SHIPPED)
def test_written_scenario_file_loads_back_equal_and_stays_readable(name, tmp_path):
    """What a run directory's scenario.toml holds (tomli-w output) reads back to an equal Scenario."""
    sc = load_scenario(name)
    text = dump_scenario(sc)
    path = tmp_path / "scenario.toml"
    path.write_text(text)
    back = load_scenario(path)
    assert back == sc
    assert dump_scenario(back) == text  # a fixed point: writing again changes nothing
    assert text.startswith(HEADER) and HEADER.startswith("# ")
    lines = text.splitlines()
    for key in ("eta0", "nu0", "d_lin", "k1"):  # numeric vectors on one line, as a person writes them
        assert any(re.fullmatch(rf"{key} = \[[^\]]+\]", line) for line in lines), key
    assert max(len(line) for line in lines) <= 200  # no run-on lines (long descriptions aside)


def test_importing_the_scenario_package_is_cheap():
    """`import auv_mujoco.scenario` loads no submodule (nor mujoco); a re-exported name loads its module."""
    code = (
        "import sys, auv_mujoco.scenario as s\n"
        "assert not any(m.startswith('auv_mujoco.scenario.') for m in sys.modules), sorted(sys.modules)\n"
        "assert 'mujoco' not in sys.modules and 'numpy' not in sys.modules\n"
        "from auv_mujoco.scenario import load_scenario, dump_scenario, reference_table\n"
        "from auv_mujoco.scenario.load import load_scenario as direct\n"
        "assert load_scenario is direct\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env={**os.environ, "MUJOCO_GL": "disable"})
    assert proc.returncode == 0, proc.stderr


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_scenario_runs_briefly(name):
    sc = load_scenario(name)
    short = replace(sc, simulation=replace(sc.simulation, duration_s=0.3))
    result = simulate(short)
    assert result.status == "ok", result.error
    a = result.arrays
    assert np.isfinite(a["eta"]).all() and np.isfinite(a["tau"]).all()
    assert len(a["t_s"]) == -(-300 // sc.logging.every)


@pytest.mark.slow
@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_scenario_passes_its_checks_at_full_length(name, tmp_path, cli):
    sc = load_scenario(name)
    assert sc.checks, f"{name} has no [checks]"
    target = str(scenarios_dir() / f"{name}.toml") if name == "paper" else name
    junit = tmp_path / "junit.xml"
    proc = cli("check", target, "--no-rrd", "--out", tmp_path / "run", "--junit", junit, timeout=1800)
    print(proc.stdout)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    suite = ET.parse(junit).getroot()
    assert suite.get("failures") == "0" and int(suite.get("tests")) == len(sc.checks)
