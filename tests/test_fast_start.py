"""A fast start: a command imports only what it needs (a property of sys.modules, not a timing).

Each probe runs in a fresh interpreter, so that nothing imported by the test session (pytest, scipy for the
lfilter comparison, ...) is counted.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

import auv_mujoco

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(auv_mujoco.__file__)))
ENV = {**os.environ, "MUJOCO_GL": "disable", "PYTHONPATH": os.pathsep.join(
    [ROOT, *filter(None, os.environ.get("PYTHONPATH", "").split(os.pathsep))])}
"""The probes import the same auv_mujoco as this session, from another working directory."""

HEAVY = ("scipy", "matplotlib", "rerun", "ray", "pyarrow", "pandas", "gymnasium", "auv_mujoco.sweeps",
         "auv_mujoco.apps.bench", "auv_mujoco.sinks.rerun_sink", "auv_mujoco.sinks.figures")
"""Packages a headless `run --no-rrd` does not use. scipy (signal, stats, interpolate, spatial) alone cost
0.6-0.9 s of import before; matplotlib, rerun, ray and pyarrow are for figures, recordings, sweeps and tables."""

_PROBE = r"""
import json, sys
from auv_mujoco.apps.cli import main
try:
    rc = main({argv!r})
except SystemExit as e:  # --help exits through argparse
    rc = e.code
print(json.dumps({{"rc": rc, "modules": sorted(sys.modules)}}))
"""


def _modules_after(argv: list[str], tmp_path) -> set[str]:
    proc = subprocess.run([sys.executable, "-c", _PROBE.format(argv=argv)], capture_output=True, text=True,
                          timeout=300, check=False, env=ENV, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["rc"] == 0, proc.stderr
    return set(out["modules"])


def _loaded(modules: set[str], names: tuple[str, ...]) -> list[str]:
    return sorted(m for m in modules if any(m == n or m.startswith(n + ".") for n in names))


@pytest.mark.parametrize("scenario", ["paper", "current"])
def test_a_run_without_recording_imports_nothing_heavy(tmp_path, scenario):
    modules = _modules_after(["run", scenario, "--duration", "0.05", "--no-rrd", "--quiet", "--out",
                              str(tmp_path / "run")], tmp_path)
    assert "auv_mujoco.loop.closed_loop" in modules and "mujoco" in modules  # the probe did run the loop
    assert (tmp_path / "run" / "trajectory.npz").is_file()
    assert _loaded(modules, HEAVY) == []


def test_help_imports_neither_numpy_nor_the_simulation(tmp_path):
    modules = _modules_after(["--help"], tmp_path)
    assert "auv_mujoco.apps.cli" in modules
    assert _loaded(modules, ("numpy", "mujoco", "dm_control", "controllers", "auv_mujoco.loop", "auv_mujoco.plant",
                             "auv_mujoco.sweeps", "auv_mujoco.apps.bench", *HEAVY)) == []


def test_the_top_level_help_is_the_same_without_the_registered_modules():
    """The help (and so the list of commands in an "invalid choice" error) built from the one-line stubs
    equals the one built by importing every module; so does each command's own parser."""
    from auv_mujoco.apps.cli import REGISTERED_COMMANDS, build_parser

    assert build_parser("").format_help() == build_parser(None).format_help()
    for name in REGISTERED_COMMANDS:
        full = build_parser(None)._subparsers._group_actions[0].choices[name]
        assert build_parser(name)._subparsers._group_actions[0].choices[name].format_help() == full.format_help()
    run = build_parser("run")._subparsers._group_actions[0].choices
    assert set(run) == {"run", "check", "compare", "example1", "replay", "scenarios", "controllers"}
    assert run["run"].format_help() == build_parser(None)._subparsers._group_actions[0].choices["run"].format_help()


def test_a_core_command_still_lists_every_command_when_mistyped(tmp_path, cli):
    proc = cli("rnu", cwd=tmp_path, env=ENV, timeout=120)
    assert proc.returncode == 2
    assert "'bench'" in proc.stderr and "'sweep'" in proc.stderr and "'run'" in proc.stderr


def test_evaluate_all_shares_a_base_and_equals_each_trajectory_alone():
    """evaluate_all evaluates each distinct base of Offset leaders once; every value must be the one each
    trajectory gives alone, bit for bit (the leaders' table is part of trajectory.npz)."""
    import numpy as np

    from auv_mujoco.world.leaders import Circle, Offset, Sine, evaluate_all

    base = Sine(start=(0.0, 0.0), velocity=(0.7, 0.0), amplitude_m=6.0, period_s=80.0)
    same = Sine(start=(0.0, 0.0), velocity=(0.7, 0.0), amplitude_m=6.0, period_s=80.0)  # equal, not identical
    other = Circle(center=(1.0, 2.0), radius_m=5.0, angular_rate_rad_s=0.15)
    slower = Sine(start=(0.0, 1.0), velocity=(0.5, 0.1), amplitude_m=3.0, period_s=60.0)  # same kind, other base
    trajs = [Offset(base=base, offset_body=(1.0, 2.0)), other, Offset(base=same, offset_body=(-3.0, 0.5)),
             Offset(base=slower, offset_body=(1.0, 2.0)),
             Offset(base=other, offset_body=(0.0, 1.0), heading=0.3), Offset(base=base, offset_body=(2.0, -2.0),
                                                                           offset_end_body=(4.0, 0.0),
                                                                           morph_start_s=5.0, morph_duration_s=10.0)]
    t = np.linspace(0.0, 80.0, 8001)
    for t_s in (t, 12.5):
        got = evaluate_all(trajs, t_s)
        for d in range(3):
            want = np.stack([tr.evaluate(t_s)[d] for tr in trajs], axis=-2)
            assert got[d].tobytes() == want.tobytes()


def test_hull_distance_in_pieces_equals_one_pass():
    """hull_distance works on a long run in pieces; the values must be those of one pass, bit for bit
    (hull_distance_m is in trajectory.npz): random hulls, collinear and repeated vertices, NaN, points on edges."""
    import numpy as np

    from auv_mujoco.analysis import metrics
    from auv_mujoco.analysis.metrics import _CHUNK_SAMPLES, _hull_distance

    rng = np.random.default_rng(5)
    k = 3 * _CHUNK_SAMPLES + 17
    v = rng.normal(size=(k, 3, 2)) * 5.0
    v[:100, 2] = v[:100, 1]  # repeated vertex
    v[100:200, 2] = 0.5 * (v[100:200, 0] + v[100:200, 1])  # collinear
    p = rng.normal(size=(k, 5, 2)) * 6.0
    p[200:300, 0] = 0.5 * (v[200:300, 0] + v[200:300, 1])  # on an edge
    p[300, 1, 0] = np.nan
    v[301, 0, 1] = np.nan
    got, want = metrics.hull_distance(p, v), _hull_distance(p, v)
    assert got.shape == (k, 5) and got.tobytes() == want.tobytes()


def test_targets_in_pieces_equal_one_pass():
    """Graph.targets works on a long run in pieces; target_eta (in trajectory.npz) must not change a bit."""
    import numpy as np

    from auv_mujoco.world.graph import _CHUNK_SAMPLES, build_graph

    g = build_graph(["F1", "F2", "F3", "F4"], ["L1", "L2", "L3"],
                    ["F1<-L1", "F2<-F1", "F2<-L2", "F3<-L3", "F3<-F2", "F4<-F3", "F4<-L1"])
    rng = np.random.default_rng(2)
    phi = rng.normal(size=(2 * _CHUNK_SAMPLES + 5, 3, 3)) * np.array([50.0, 50.0, 4.0])  # yaws beyond +-pi
    got = g.targets(phi)
    want = np.empty_like(got)
    g._targets_into(phi, want)
    assert got.tobytes() == want.tobytes()
    assert got[7].tobytes() == g.targets(phi[7]).tobytes()  # and a single sample


@pytest.mark.parametrize("scenario", ["paper", "turning", "large", "current"])
def test_leaders_table_in_pieces_equals_one_pass(scenario):
    """evaluate_all does a whole run's leaders' table in pieces; phi, phi_dot, phi_ddot must be those of
    each trajectory evaluated over the whole grid at once, bit for bit (sin, cos, atan2 run in SIMD lanes),
    also for a grid whose length is not a multiple of the piece."""
    import numpy as np

    from auv_mujoco.scenario.load import load_scenario
    from auv_mujoco.world.leaders import _CHUNK_SAMPLES, evaluate_all

    sc = load_scenario(scenario)
    trajs = [ld.trajectory for ld in sc.leaders]
    for n in (sc.simulation.n_control_steps, 3 * _CHUNK_SAMPLES + 13):
        t = np.arange(n) * sc.simulation.control_period_s
        got = evaluate_all(trajs, t)
        for d in range(3):
            want = np.stack([tr.evaluate(t)[d] for tr in trajs], axis=-2)
            assert got[d].shape == want.shape and got[d].tobytes() == want.tobytes()


def test_summary_windows_are_those_of_boolean_masks():
    """compute_summary takes a time window as a view when it is one run of samples; the RMS values must be
    the ones of x[mask], bit for bit, for windows at the start, in the middle, at the end, and scattered."""
    import numpy as np

    from auv_mujoco.analysis.summary import _window

    rng = np.random.default_rng(8)
    x = rng.normal(size=(5000, 5, 3)) * 100.0
    t = np.arange(5000) * 0.01
    for mask in (t <= 10.0, t > 10.0, (t > 3.0) & (t < 17.0), t >= 0.0, t == 20.0, rng.random(5000) < 0.5):
        want = np.sqrt(np.mean(x[mask] ** 2))
        got = np.sqrt(np.mean(_window(x, mask) ** 2))
        assert got.tobytes() == want.tobytes()
