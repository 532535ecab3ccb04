"""The documented exit codes of `run`, `check` and `compare`, each asserted exactly (README "Exit codes"):
0 success, 1 a check failed (only `check` has checks: `run` and `compare` ignore [checks] and exit 0), 2 bad
input, 3 the simulation diverged, 4 an internal error (a bug), 130 interrupted.

Most cases call the entry point `auv_mujoco.apps.cli.main` in-process (what the console script returns as its
status); 4 and 130 are provoked by making the loop raise, which is what a bug or a Ctrl-C does. The real
console script is exercised for every code of `check` and `compare` once at the end.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from fixtures.scenario_files import PAPER, variant

from auv_mujoco.apps.cli import (
    EXIT_BAD_INPUT,
    EXIT_CHECK_FAILED,
    EXIT_DIVERGED,
    EXIT_INTERNAL,
    EXIT_INTERRUPTED,
    EXIT_OK,
    main,
)
from auv_mujoco.loop.closed_loop import ClosedLoop

COMMANDS = ["run", "check", "compare"]


def test_the_codes_are_the_documented_numbers():
    assert (EXIT_OK, EXIT_CHECK_FAILED, EXIT_BAD_INPUT, EXIT_DIVERGED, EXIT_INTERNAL, EXIT_INTERRUPTED) == \
        (0, 1, 2, 3, 4, 130)



def loose(tmp_path):
    """Bounds that a 1 s run meets (settle and steady-state windows shortened)."""
    return variant(tmp_path, "loose", ("settle_time_s = 10.0", "settle_time_s = 100.0"),
                   ("transient_s = 10.0", "transient_s = 0.5"),
                   ("settle_fraction = 0.01", "settle_fraction = 0.9"), ("max_z1_norm = 0.02", "max_z1_norm = 100.0"),
                   ("max_hull_distance_m = 0.05", "max_hull_distance_m = 100.0"),
                   ("max_target_error_m = 0.05", "max_target_error_m = 100.0"))


def tight(tmp_path):
    return variant(tmp_path, "tight", ("max_z1_norm = 0.02", "max_z1_norm = 1e-9"))


def unstable(tmp_path):
    # NDSC's Euler weight update diverges at a 10 ms control period with Gamma = 1e4 (controllers/ndsc.py)
    return variant(tmp_path, "unstable", ("timestep_s = 0.001", "timestep_s = 0.01"),
                   ("control_period_s = 0.001", "control_period_s = 0.01"), ('kind = "pndsc"', 'kind = "ndsc"'))


def call(cmd, scenario, tmp_path, *extra, duration="1"):
    args = [cmd, str(scenario), "--duration", duration, "--out", str(tmp_path / f"out-{cmd}"), "--quiet",
            "--no-rrd", *extra]
    if cmd == "compare":
        args.append("--no-figures")
    return main(args)


@pytest.mark.parametrize("cmd", COMMANDS)
def test_exit_0_when_all_is_well(cmd, tmp_path):
    assert call(cmd, loose(tmp_path), tmp_path, duration="1") == 0


@pytest.mark.parametrize("cmd", COMMANDS)
def test_exit_1_only_for_a_failed_check(cmd, tmp_path):
    code = call(cmd, tight(tmp_path), tmp_path, duration="0.5")
    assert code == (1 if cmd == "check" else 0)


@pytest.mark.parametrize("cmd", COMMANDS)
@pytest.mark.parametrize("edit", [("k1 = [5.0, 5.0, 5.0]", "k1 = [5.0, -5.0, 5.0]"), ("seed = 1", "seed = = 1"),
                                  ("duration_s = 80.0", "duraton_s = 80.0")], ids=["value", "syntax", "key"])
def test_exit_2_for_bad_input_with_one_line(cmd, edit, tmp_path, capsys):
    code = call(cmd, variant(tmp_path, "bad", edit), tmp_path)
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and err[0].startswith("auv-mujoco: error: ") and "bad.toml: " in err[0]


@pytest.mark.parametrize("cmd", COMMANDS)
def test_exit_2_for_bad_command_line_values(cmd, tmp_path, capsys):
    assert main([cmd, "no-such-scenario", "--quiet"]) == 2
    assert main([cmd, "paper", "--duration", "-1", "--quiet", "--out", str(tmp_path / "x")]) == 2
    assert "duration_s" in capsys.readouterr().err


def test_exit_2_for_check_without_bounds(tmp_path):
    path = tmp_path / "nochecks.toml"
    path.write_text(PAPER[: PAPER.index("[checks]")])
    assert call("check", path, tmp_path, duration="0.1") == 2


@pytest.mark.parametrize("cmd", COMMANDS)
def test_exit_3_when_the_simulation_diverges(cmd, tmp_path, capsys):
    code = call(cmd, unstable(tmp_path), tmp_path, duration="20")
    assert code == 3
    assert "diverged at t = " in capsys.readouterr().err
    run_dir = tmp_path / f"out-{cmd}" / ("ndsc" if cmd == "compare" else "")
    assert json.loads((run_dir / "metrics.json").read_text())["status"] == "diverged"


@pytest.mark.parametrize("cmd", COMMANDS)
def test_exit_4_for_an_internal_error(cmd, tmp_path, monkeypatch, capsys):
    def broken(self, **kwargs):
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(ClosedLoop, "run", broken)
    assert call(cmd, loose(tmp_path), tmp_path) == 4
    err = capsys.readouterr().err
    assert "internal error: ZeroDivisionError: a bug" in err and "Traceback" not in err


def _interrupt_after(monkeypatch, n_calls: int):
    """Make the loop see a Ctrl-C after n_calls native blocks or Python steps."""
    calls = {"n": 0}
    real_block, real_step = ClosedLoop._run_block, ClosedLoop.step

    def counted(real):
        def wrapper(self, *a, **k):
            calls["n"] += 1
            if calls["n"] > n_calls:
                raise KeyboardInterrupt
            return real(self, *a, **k)
        return wrapper

    monkeypatch.setattr(ClosedLoop, "_run_block", counted(real_block))
    monkeypatch.setattr(ClosedLoop, "step", counted(real_step))


@pytest.mark.parametrize("cmd", COMMANDS)
def test_exit_130_when_interrupted_and_the_record_is_kept(cmd, tmp_path, monkeypatch, capsys):
    _interrupt_after(monkeypatch, 3)
    assert call(cmd, loose(tmp_path), tmp_path, duration="5") == 130
    assert "interrupted" in capsys.readouterr().err
    run_dir = tmp_path / f"out-{cmd}" / ("ndsc" if cmd == "compare" else "")
    metrics = json.loads((run_dir / "metrics.json").read_text())
    assert metrics["status"] == "interrupted" and 0 < metrics["steps"] < 5000
    z = np.load(run_dir / "trajectory.npz")
    assert len(z["t_s"]) == metrics["steps"] and np.isfinite(z["eta"]).all()


@pytest.mark.parametrize("cmd", COMMANDS)
def test_exit_130_for_a_ctrl_c_outside_the_loop(cmd, tmp_path, monkeypatch):
    def interrupted(self, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(ClosedLoop, "run", interrupted)
    assert call(cmd, loose(tmp_path), tmp_path) == 130


@pytest.mark.parametrize("cmd", ["check", "compare"])
def test_console_script_returns_the_same_codes(cmd, tmp_path, cli):
    """The installed entry point: 0, 1 (check) or 0 (compare), 2 and 3 as process exit statuses."""
    cases = [(loose(tmp_path), "1", 0), (tight(tmp_path), "0.3", 1 if cmd == "check" else 0),
             (variant(tmp_path, "bad", ("Gamma = 10000.0", "Gamma = nan")), "0.3", 2),
             (unstable(tmp_path), "20", 3)]
    extra = ["--no-figures"] if cmd == "compare" else []
    for i, (path, duration, code) in enumerate(cases):
        proc = cli(cmd, path, "--duration", duration, "--no-rrd", "--quiet", "--out", tmp_path / f"o{i}", *extra,
                   timeout=300)
        assert proc.returncode == code, (path.name, proc.stdout, proc.stderr)
        assert "Traceback" not in proc.stderr
