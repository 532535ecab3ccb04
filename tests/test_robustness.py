"""Through the real entry point: run directories written whole, locks, signals, memory and output
checks, limits of the scenario file, divergence output, sweeps and the environment's actions.

Every test runs `auv-mujoco ...` as a subprocess (real signals, real concurrent processes, real file
permissions). The permission tests drop every capability with ``setpriv`` (CI runs as root, and root without
CAP_DAC_OVERRIDE obeys file modes like any user); see _unprivileged(). Runs are 1-5 s of simulated time.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from fixtures.scenario_files import variant

ENV = {**os.environ, "MUJOCO_GL": "disable"}



def one_error_line(proc, *needles: str) -> str:
    """The single stderr line of a refused command; it names every needle."""
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, proc.stderr
    assert "Traceback" not in proc.stderr + proc.stdout
    for n in needles:
        assert n in lines[0], lines[0]
    return lines[0]


def wait_for(pred, timeout_s: float = 60.0, what: str = "") -> None:
    t0 = time.monotonic()
    while not pred():
        if time.monotonic() - t0 > timeout_s:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.002)


def staging(out: Path) -> list[Path]:
    return sorted(out.parent.glob(f"{out.name}.incomplete-*"))


def complete_run(out: Path) -> dict:
    """The run directory is complete: no marker, every file loads; returns metrics.json."""
    assert out.is_dir() and not (out / "INCOMPLETE").exists()
    metrics = json.loads((out / "metrics.json").read_text())
    z = np.load(out / "trajectory.npz")
    assert len(z["t_s"]) >= 1 and np.isfinite(z["eta"]).all()
    assert "[simulation]" in (out / "scenario.toml").read_text()
    return metrics


# ------------------------------------------------------------------------------------------------ lock
def test_a_second_run_into_the_same_out_is_refused_while_the_first_goes_on(tmp_path, cli):
    out = tmp_path / "same"
    # 150 s kept at 10 Hz: a few seconds of stepping, long enough for the second process to start
    first = cli.popen("run", "paper", "--duration", "150", "--every", "100", "--out", out)
    head = []
    for line in first.stderr:
        head.append(line)
        if " s sim " in line:  # the first run is stepping, its lock held
            break
    second = cli("run", "paper", "--duration", "1", "--out", out, "--quiet")
    running = first.poll() is None
    _, err = first.communicate(timeout=120)
    assert first.returncode == 0, "".join(head) + err
    assert running, "the first run ended before the second started: the lock was not tested"
    assert second.returncode == 2
    one_error_line(second, str(out), "another run is writing")
    metrics = complete_run(out)
    assert metrics["status"] == "ok" and metrics["simulated_s"] == pytest.approx(150.0)
    assert (out / "recording.rrd").stat().st_size > 0
    assert not staging(out)


# ---------------------------------------------------------------------------------- existing run policy
def test_an_earlier_run_is_refused_without_overwrite_and_replaced_whole_with_it(tmp_path, cli):
    out = tmp_path / "o"
    assert cli("run", "paper", "--duration", "0.5", "--out", out, "--quiet").returncode == 0
    assert (out / "recording.rrd").exists()
    again = cli("run", "paper", "--duration", "0.5", "--no-rrd", "--seed", "7", "--out", out, "--quiet")
    assert again.returncode == 2
    one_error_line(again, str(out), "earlier run", "--overwrite")
    assert complete_run(out)["seed"] == 1
    over = cli("run", "paper", "--duration", "0.5", "--no-rrd", "--seed", "7", "--out", out, "--quiet",
               "--overwrite")
    assert over.returncode == 0, over.stderr
    assert complete_run(out)["seed"] == 7
    assert not (out / "recording.rrd").exists()  # nothing of the first run is left beside the new one
    assert sorted(p.name for p in tmp_path.iterdir()) == [".o.lock", "o"]


def test_a_folder_of_other_files_is_never_replaced(tmp_path, cli):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("keep me")
    proc = cli("run", "paper", "--duration", "0.1", "--no-rrd", "--out", out, "--overwrite", "--quiet")
    assert proc.returncode == 2
    one_error_line(proc, "not a run")
    assert (out / "notes.txt").read_text() == "keep me"


# --------------------------------------------------------------------------------------------- kill -9
def test_kill_9_during_the_final_write_leaves_the_earlier_run_whole(tmp_path, cli):
    out = tmp_path / "k"
    assert cli("run", "paper", "--duration", "0.5", "--no-rrd", "--out", out, "--quiet").returncode == 0
    proc = cli.popen("run", "paper", "--duration", "3", "--seed", "2", "--out", out, "--overwrite", "--quiet")
    # the recording file appears in the staging folder once the loop is over: the final write has begun
    wait_for(lambda: any((s / "trajectory.npz").exists() for s in staging(out)) or proc.poll() is not None,
             what="the final write")
    proc.kill()
    proc.wait(timeout=60)
    assert proc.returncode == -signal.SIGKILL
    metrics = complete_run(out)
    assert metrics["seed"] == 1 and not (out / "recording.rrd").exists()  # the earlier run, untouched
    (left,) = staging(out)
    assert "incomplete" in (left / "INCOMPLETE").read_text()


def test_kill_9_mid_run_of_a_new_folder_leaves_only_a_marked_folder(tmp_path, cli):
    out = tmp_path / "new"
    proc = cli.popen("run", "paper", "--duration", "600", "--every", "100", "--no-rrd", "--out", out)
    for line in proc.stderr:
        if " s sim " in line:  # the loop is stepping
            break
    proc.kill()
    proc.communicate(timeout=60)
    assert not out.exists()
    (left,) = staging(out)
    assert "did not finish" in (left / "INCOMPLETE").read_text() or "died" in (left / "INCOMPLETE").read_text()


# -------------------------------------------------------------------------------------------- signals
@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143), (signal.SIGHUP, 129)])
def test_a_signal_mid_run_leaves_an_interrupted_run_directory(tmp_path, sig, code, cli):
    out = tmp_path / "s"
    proc = cli.popen("run", "paper", "--duration", "600", "--every", "100", "--out", out)
    head = []
    for line in proc.stderr:
        head.append(line)
        if " s sim " in line:
            break
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    err = "".join(head) + err
    assert proc.returncode == code, err
    assert "interrupted by" in err and "Traceback" not in err
    metrics = complete_run(out)
    assert metrics["status"] == "interrupted" and 0 < metrics["steps"] < 600_000
    assert len(np.load(out / "trajectory.npz")["t_s"]) == -(-metrics["steps"] // 100)
    assert (out / "recording.rrd").stat().st_size > 0


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_signal_during_the_final_write_keeps_the_finished_run(tmp_path, sig, code, cli):
    out = tmp_path / "w"
    proc = cli.popen("run", "paper", "--duration", "3", "--out", out, "--quiet")
    wait_for(lambda: any((s / "trajectory.npz").exists() for s in staging(out)) or proc.poll() is not None,
             what="the final write")
    assert proc.poll() is None, "the run ended before the signal could be sent"
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == code, err
    metrics = complete_run(out)
    assert metrics["status"] == "interrupted" and "while the files were written" in metrics["error"]
    assert metrics["steps"] == 3000  # everything simulated is there
    assert len(np.load(out / "trajectory.npz")["t_s"]) == 3000
    assert (out / "recording.rrd").stat().st_size > 0 and not staging(out)


# --------------------------------------------------------------------------------------------- memory
_MEASURED = (
    "import atexit, sys\n"
    "def hwm():\n"
    "    with open('/proc/self/status') as f:\n"
    "        kb = [ln.split()[1] for ln in f if ln.startswith('VmHWM:')][0]\n"
    "    sys.stderr.write(f'\\nVmHWM_kB {kb}\\n')\n"
    "atexit.register(hwm)\n"
    "from auv_mujoco.apps.cli import main\n"
    "raise SystemExit(main(sys.argv[1:]))\n"
)


def measured(*args, cwd=None):
    """The CLI's main() in a fresh interpreter; returns (proc, peak RSS in MB, stderr without the figure).

    The peak is the process's own VmHWM (ru_maxrss of a child would include the pytest process it was forked
    from: Linux keeps it across exec).
    """
    proc = subprocess.run([sys.executable, "-c", _MEASURED, *map(str, args)], capture_output=True, text=True,
                          cwd=cwd, env=ENV, timeout=300, check=False)
    head, _, kb = proc.stderr.rpartition("VmHWM_kB ")
    return proc, int(kb) / 1024, head


@pytest.mark.parametrize("args, key", [
    (("--duration", "1e5"), "simulation.duration_s"),
    (("--duration", "1e9"), "simulation.duration_s"),
])
def test_a_run_that_cannot_fit_in_memory_is_refused_at_once(tmp_path, args, key):
    t0 = time.monotonic()
    proc, rss, err = measured("run", "paper", *args, "--no-rrd", "--out", tmp_path / "m", cwd=tmp_path)
    # the process starts in ~1 s on a quiet host; 10 s leaves room for a loaded CI machine, far below the
    # minutes it took to fill the record
    assert time.monotonic() - t0 < 10
    assert proc.returncode == 2, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and key in lines[0] and "memory" in lines[0] and "GB" in lines[0]
    assert "--every" in lines[0] or "duration" in lines[0]
    assert rss < 800  # no record allocated (a 1 s paper run peaks at ~250 MB)
    assert not (tmp_path / "m").exists() and not staging(tmp_path / "m")


def test_a_microsecond_timestep_is_refused_with_the_key(tmp_path, cli):
    sc = variant(tmp_path, "us", ("timestep_s = 0.001", "timestep_s = 1e-6"),
                 ("control_period_s = 0.001", "control_period_s = 1e-6"))
    proc = cli("run", sc, "--no-rrd", "--out", tmp_path / "m")
    assert proc.returncode == 2
    one_error_line(proc, "simulation.duration_s", "memory")


def test_the_estimate_scales_with_logging_every_and_long_thin_runs_fit(monkeypatch):
    from auv_mujoco.loop import budget
    from auv_mujoco.scenario.load import load_scenario

    sc = load_scenario("paper").with_overrides(duration_s=2000.0)
    full = budget.estimate_run(sc).parts["record"]
    thin = budget.estimate_run(sc.with_overrides(logging_every=1000)).parts["record"]
    assert thin == pytest.approx(full / 1000, rel=1e-3)
    monkeypatch.setenv("AUV_MUJOCO_MEMORY_LIMIT", "2G")
    budget.check_run(sc.with_overrides(logging_every=1000))  # fits: 2e6 steps kept 1 in 1000
    with pytest.raises(Exception, match=r"logging\] every"):
        budget.check_run(sc)  # the full record (about 3.3 GB) does not


def test_the_estimate_bounds_the_measured_memory(tmp_path):
    """The record's estimate is not below what a run really takes (peak RSS growth between 1 s and 20 s)."""
    from auv_mujoco.loop import budget
    from auv_mujoco.scenario.load import load_scenario

    rss = {}
    for d in (1, 20):
        proc, rss[d], err = measured("run", "paper", "--duration", d, "--no-rrd", "--out", tmp_path / f"r{d}",
                                     "--quiet")
        assert proc.returncode == 0, err
    sc = load_scenario("paper")
    est = {d: budget.estimate_run(sc.with_overrides(duration_s=float(d))).total / 2**20 for d in (1, 20)}
    grown, predicted = rss[20] - rss[1], est[20] - est[1]
    # the estimate must not undercount (the run would be accepted and then fail); 3x over is still useful
    assert grown <= 1.2 * predicted and predicted <= 3 * max(grown, 1.0), (grown, predicted)


def test_a_sweep_of_a_million_seeds_is_refused_before_any_run_is_built(tmp_path, cli):
    sw = tmp_path / "big.toml"
    sw.write_text('[sweep]\nbase = "paper"\n[set]\n"simulation.duration_s" = 0.1\n'
                  '[[axis]]\nkey = "simulation.seed"\nrange = { start = 1, stop = 1000001 }\n')
    t0 = time.monotonic()
    proc = cli("sweep", sw, "--out", tmp_path / "s", "--quiet")
    assert time.monotonic() - t0 < 10
    assert proc.returncode == 2
    one_error_line(proc, "axis[0].range", "1000000")


def test_an_environment_episode_that_cannot_fit_is_refused():
    from auv_mujoco.envs.containment import make_env
    from auv_mujoco.errors import ConfigError

    t0 = time.monotonic()
    with pytest.raises(ConfigError, match=r"simulation\.duration_s: an episode would need about .* memory"):
        make_env("paper", duration_s=1e5)
    assert time.monotonic() - t0 < 5


# ------------------------------------------------------------------------------------- absurd numbers
# the rows of the issue go through a subprocess; the other keys through main() in this process (the same code
# after the process start, which costs ~1 s each)
@pytest.mark.parametrize("name, repl, append, key, sub", [
    ("d1e9", ("duration_s = 80.0", "duration_s = 1e9"), "", "simulation.duration_s", True),
    ("d1e308", ("duration_s = 80.0", "duration_s = 1e308"), "", "simulation.duration_s", False),
    ("td", ("t_d_s = 0.05", "t_d_s = 1e9"), "", "controller.neural.t_d_s", False),
    ("nh", ("n_hidden = 24", "n_hidden = 1000000000"), "", "controller.neural.n_hidden", True),
    ("amp", ("amplitude_m = 6.0", "amplitude_m = 1e308"), "", "paths.base.amplitude_m", True),
    ("eta", ("eta0 = [-2.86, -0.62, 0.49]", "eta0 = [1e308, -0.62, 0.49]"), "", "followers[0].eta0[0]", False),
    ("gam", ("Gamma = 10000.0", "Gamma = 1e308"), "", "controller.gains.Gamma", False),
    ("edge", ('"F1 <- L1", "F1 <- F5",', '["F1", "L1", 1e308], "F1 <- F5",'), "", "network.edges[0][2]", False),
    ("int", ("seed = 1", "seed = 99999999999999999999"), "", "simulation.seed", False),
    ("deep", ("", ""), "\n[extra]\nx = " + "[" * 3000 + "]" * 3000 + "\n", "nested too deep", True),
    ("deeptab", ("", ""), "\n[" + ".".join(["a"] * 100) + "]\n", "nested deeper than", False),
])
def test_absurd_numbers_and_nesting_are_bad_input_naming_the_key(tmp_path, capsys, name, repl, append, key, sub, cli):
    sc = variant(tmp_path, name, repl, append=append)
    args = ("run", sc, "--no-rrd", "--out", tmp_path / "o")
    if sub:
        proc = cli(*args, cwd=tmp_path)
    else:
        from auv_mujoco.apps.cli import main

        code = main([str(a) for a in args])
        io = capsys.readouterr()
        proc = subprocess.CompletedProcess(args, code, io.out, io.err)
    assert proc.returncode == 2, proc.stderr
    one_error_line(proc, key)
    assert not (tmp_path / "o").exists()


def test_a_divergence_prints_one_line_and_keeps_the_details(tmp_path, cli):
    sc = variant(tmp_path, "div", ("Gamma = 10000.0", "Gamma = 1e150"))
    env = {"AUV_MUJOCO_NATIVE": "0"}  # the numpy reference: the path that warned most
    proc = cli("run", sc, "--duration", "0.5", "--no-rrd", "--out", tmp_path / "o", "--quiet", env=env)
    assert proc.returncode == 3
    one_error_line(proc, "diverged")
    assert complete_run(tmp_path / "o")["status"] == "diverged"
    details = (tmp_path / "o" / "warnings.txt").read_text()
    assert "MuJoCo" in details and "RuntimeWarning" in details


# ---------------------------------------------------------------------------------------- output paths
def _unprivileged() -> tuple[str, ...]:
    """A prefix that runs a command without the capabilities that let root ignore file modes."""
    if os.geteuid() != 0:
        return ()
    setpriv = shutil.which("setpriv")
    if setpriv is None:
        pytest.fail("running as root without setpriv (util-linux): cannot test file permissions honestly")
    return (setpriv, "--bounding-set=-all", "--inh-caps=-all")


@pytest.fixture
def read_only(tmp_path):
    d = tmp_path / "ro"
    d.mkdir()
    d.chmod(0o555)
    yield d
    d.chmod(0o755)


def _refused_at_once(proc, t0, *needles):
    assert proc.returncode == 2, proc.stderr
    one_error_line(proc, *needles)
    assert time.monotonic() - t0 < 10  # the 30 s run is not simulated first (it takes ~20 s)


def test_out_that_is_a_file_or_under_a_file_is_refused_at_once(tmp_path, cli):
    f = tmp_path / "file"
    f.write_text("x")
    for out in (f, f / "sub"):
        t0 = time.monotonic()
        proc = cli("run", "paper", "--duration", "30", "--no-rrd", "--out", out)
        _refused_at_once(proc, t0, "--out", "is a file")
    assert f.read_text() == "x"


def test_read_only_out_rrd_and_junit_are_refused_at_once(tmp_path, read_only, cli):
    pre = _unprivileged()
    probe = subprocess.run([*pre, sys.executable, "-c", f"open({str(read_only / 'x')!r}, 'w')"],
                           capture_output=True, check=False)
    assert probe.returncode != 0, "the permission test would not test anything: the folder is writable"
    t0 = time.monotonic()
    proc = cli("run", "paper", "--duration", "30", "--no-rrd", "--out", read_only / "o", prefix=pre)
    _refused_at_once(proc, t0, "--out", "ro")
    t0 = time.monotonic()
    proc = cli("run", "paper", "--duration", "30", "--rrd", read_only / "r.rrd", "--out", tmp_path / "o",
               prefix=pre)
    _refused_at_once(proc, t0, "--rrd")
    assert not (tmp_path / "o").exists() and not staging(tmp_path / "o")
    t0 = time.monotonic()
    proc = cli("check", "paper", "--duration", "30", "--no-rrd", "--out", tmp_path / "c", "--junit",
               read_only / "j.xml", prefix=pre)
    _refused_at_once(proc, t0, "--junit")


def test_rrd_elsewhere_is_written_whole_and_never_replaced_silently(tmp_path, cli):
    rrd = tmp_path / "rec" / "x.rrd"
    proc = cli("run", "paper", "--duration", "0.3", "--rrd", rrd, "--out", tmp_path / "o", "--quiet")
    assert proc.returncode == 0, proc.stderr
    size = rrd.stat().st_size
    assert size > 0 and not list(rrd.parent.glob(".*incomplete*"))
    again = cli("run", "paper", "--duration", "0.3", "--rrd", rrd, "--out", tmp_path / "o2", "--quiet")
    assert again.returncode == 2
    one_error_line(again, "--rrd", "--overwrite")
    assert rrd.stat().st_size == size


@pytest.mark.parametrize("name, inside", [("../../x", "x"), ("/tmp/abs", "tmp_abs")])
def test_a_scenario_name_cannot_place_output_outside_runs(tmp_path, name, inside, cli):
    work = tmp_path / "a" / "b"
    work.mkdir(parents=True)
    sc = variant(tmp_path, "n", ('name = "paper"', f"name = {json.dumps(name)}"))
    proc = cli("run", sc, "--duration", "0.1", "--no-rrd", "--quiet", cwd=work)
    assert proc.returncode == 0, proc.stderr
    made = [p.relative_to(work).as_posix() for p in work.rglob("*") if p.is_dir()]
    assert made == ["runs", f"runs/{inside}-pndsc"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a", "n.toml"]


def test_control_characters_in_a_name_are_refused_and_not_printed_raw(tmp_path, cli):
    sc = variant(tmp_path, "esc", ('name = "paper"', 'name = "pa\\u001b[2Jper\\u0007"'))
    proc = cli("run", sc, "--duration", "0.1", "--no-rrd", cwd=tmp_path)
    assert proc.returncode == 2
    one_error_line(proc, "name", "control character")
    assert "\x1b" not in proc.stderr + proc.stdout and "\x07" not in proc.stderr + proc.stdout
    assert not (tmp_path / "runs").exists()


def test_control_characters_in_the_file_name_are_escaped_on_the_terminal(tmp_path, cli):
    bad = tmp_path / "x\x1b[31m.toml"
    proc = cli("run", bad, "--no-rrd")
    assert proc.returncode == 2
    assert "\x1b" not in proc.stderr and "\\x1b" in proc.stderr


# ------------------------------------------------------------------------------------ sweeps and env
def test_a_sweep_in_which_every_run_fails_exits_1_with_a_summary(tmp_path, cli):
    sw = tmp_path / "bad.toml"
    sw.write_text('[sweep]\nbase = "paper"\n[set]\n"simulation.duration_s" = 0.05\n'
                  '[[axis]]\nkey = "simulation.timestep_s"\nvalues = [0.0007, 0.0003]\n')
    proc = cli("sweep", sw, "--out", tmp_path / "s", "--workers", "1", "--no-plot")
    assert proc.returncode == 1, proc.stderr
    last = proc.stderr.strip().splitlines()[-1]
    assert "no run of the sweep succeeded" in last and "2 failed" in last and "timestep" in last
    assert (tmp_path / "s" / "results.csv").exists()


@pytest.mark.parametrize("action", [np.zeros((1, 3), complex), np.array([[1.0, 2.0, 3.0]], dtype=object),
                                    [["1", "2", "3"]]])
def test_the_environment_refuses_complex_and_object_actions(action):
    from auv_mujoco.envs.containment import ActionError, make_env

    env = make_env("paper", duration_s=0.05, followers=("F1",))
    env.reset()
    with pytest.raises(ActionError, match="not real numbers"):
        env.step(action)


def test_example1_folders_are_written_whole_and_never_replaced_silently(tmp_path, cli):
    """example1 writes its folder like a run directory: into a staging folder swapped into place, refused over
    an earlier one without --overwrite (exit 2, one line), replaced whole with it."""
    out = tmp_path / "ex1"
    first = cli("example1", "--duration", "0.5", "--no-figures", "--quiet", "--out", out)
    assert first.returncode == 0, first.stderr
    assert sorted(p.name for p in out.iterdir()) == ["example1.npz", "metrics.json"] and not staging(out)
    before = (out / "metrics.json").read_text()
    again = cli("example1", "--duration", "0.5", "--no-figures", "--quiet", "--out", out)
    assert again.returncode == 2
    one_error_line(again, "--overwrite")
    assert (out / "metrics.json").read_text() == before
    longer = cli("example1", "--duration", "1.0", "--no-figures", "--quiet", "--out", out, "--overwrite")
    assert longer.returncode == 0, longer.stderr
    assert (out / "metrics.json").read_text() != before and not staging(out)
