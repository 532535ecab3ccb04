"""The `auv-mujoco` command line through its real entry point: every subcommand and every exit code."""

import json
import re
import shutil
import signal
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from fixtures.scenario_files import PAPER, variant

from auv_mujoco.apps.cli import main
from auv_mujoco.resources import scenarios_dir


def no_traceback(proc):
    assert "Traceback" not in proc.stderr and "Traceback" not in proc.stdout


# ------------------------------------------------------------------------------------------------- help
@pytest.mark.parametrize("sub", [None, "run", "check", "compare", "example1", "replay", "scenarios", "bench",
                                 "sweep"])
def test_help_at_every_level(sub, cli):
    proc = cli(*([sub] if sub else []), "--help")
    assert proc.returncode == 0, proc.stderr
    assert "usage: auv-mujoco" in proc.stdout
    assert len(proc.stdout.splitlines()) >= 5


def test_no_command_prints_help_and_exits_2(cli):
    proc = cli()
    assert proc.returncode == 2 and "usage: auv-mujoco" in proc.stdout


# ------------------------------------------------------------------------------------------------- run
@pytest.fixture(scope="module")
def short_runs(tmp_path_factory, cli):
    d = tmp_path_factory.mktemp("runs")
    out = {}
    for label, seed in (("a", 3), ("b", 3), ("c", 4)):
        proc = cli("run", "paper", "--duration", "0.5", "--seed", seed, "--no-rrd", "--out", d / label)
        assert proc.returncode == 0, proc.stderr
        out[label] = (d / label, proc)
    return out


def test_run_writes_the_documented_run_directory(short_runs):
    run_dir, proc = short_runs["a"]
    assert {p.name for p in run_dir.iterdir()} >= {"trajectory.npz", "metrics.json", "scenario.toml"}
    z = np.load(run_dir / "trajectory.npz")
    k, m, n_l = 500, 5, 3  # 0.5 s at 1 ms, every control step
    shapes = {"t_s": (k,), "eta": (k, m, 3), "nu": (k, m, 3), "tau": (k, m, 3), "tau_w": (k, m, 3), "f": (k, m, 3),
              "f_hat": (k, m, 3), "z1": (k, m, 3), "z2": (k, m, 3), "w_hat_dot_norm": (k, m),
              "leaders_eta": (k, n_l, 3), "leaders_eta_dot": (k, n_l, 3), "target_eta": (k, m, 3),
              "hull_distance_m": (k, m), "follower_names": (m,), "leader_names": (n_l,), "adjacency": (m, m + n_l)}
    for key, shape in shapes.items():
        assert z[key].shape == shape, key
    for key in shapes:
        if key not in ("follower_names", "leader_names"):
            assert z[key].dtype == np.float64 and np.isfinite(z[key]).all(), key
    assert list(z["follower_names"]) == ["F1", "F2", "F3", "F4", "F5"]
    assert np.allclose(np.diff(z["t_s"]), 0.001)
    metrics = json.loads((run_dir / "metrics.json").read_text())
    for key in ("scenario", "controller", "seed", "versions", "settle_time_s", "max_hull_distance_m",
                "max_target_error_m", "max_z1_norm", "tau_peak_N", "tau_l2", "w_hat_dot_l2",
                "f_rms_error_transient", "f_rms_error_after_transient", "wall_time_s", "steps",
                "real_time_factor"):
        assert key in metrics, key
    assert metrics["steps"] == 500 and metrics["seed"] == 3 and metrics["versions"]["mujoco"].startswith("4.")
    assert "peak ||tau||" in proc.stdout  # the summary table


def test_resolved_scenario_reproduces_the_run(short_runs, tmp_path, cli):
    run_dir, _ = short_runs["a"]
    proc = cli("run", run_dir / "scenario.toml", "--no-rrd", "--out", tmp_path / "again", "--quiet")
    assert proc.returncode == 0, proc.stderr
    a, b = np.load(run_dir / "trajectory.npz"), np.load(tmp_path / "again" / "trajectory.npz")
    for key in a.files:
        assert np.array_equal(a[key], b[key]), key


def test_same_seed_gives_identical_arrays_and_another_seed_changes_only_the_disturbances(short_runs):
    a, b, c = (np.load(short_runs[x][0] / "trajectory.npz") for x in "abc")
    for key in a.files:
        assert np.array_equal(a[key], b[key]), key
    # what does not depend on the disturbance is the same ...
    for key in ("t_s", "leaders_eta", "leaders_eta_dot", "target_eta", "adjacency"):
        assert np.array_equal(a[key], c[key]), key
    assert np.array_equal(a["eta"][0], c["eta"][0]) and np.array_equal(a["tau"][0], c["tau"][0])
    # ... the disturbance is different from its first sample, and the motion responds to it
    assert (np.abs(a["tau_w"] - c["tau_w"]) > 1e-6).all(axis=(1, 2)).all()
    assert not np.array_equal(a["eta"][-1], c["eta"][-1])


def test_run_without_scenario_runs_paper(tmp_path, cli):
    proc = cli("run", "--duration", "0.05", "--no-rrd", "--out", tmp_path / "r", "--quiet")
    assert proc.returncode == 0, proc.stderr
    assert 'name = "paper"' in (tmp_path / "r" / "scenario.toml").read_text()
    assert proc.stdout == ""  # --quiet


# ------------------------------------------------------------------------------------------------- check
def test_check_fails_with_exit_1_on_a_bound_that_is_too_tight(tmp_path, cli):
    sc = variant(tmp_path, "tight", ("max_z1_norm = 0.02", "max_z1_norm = 1e-9"),
                 ("settle_time_s = 10.0", "settle_time_s = 100.0"))
    junit = tmp_path / "report.xml"
    proc = cli("check", sc, "--duration", "2", "--no-rrd", "--out", tmp_path / "c", "--junit", junit)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith(("PASS", "FAIL"))]
    assert len(lines) == 4
    assert any(ln.startswith("FAIL") and "max_z1_norm" in ln and "limit 1e-09" in ln for ln in lines)
    suite = ET.parse(junit).getroot()
    assert suite.tag == "testsuite" and suite.get("tests") == "4" and int(suite.get("failures")) >= 1
    failed = [c.get("name") for c in suite.iter("testcase") if c.find("failure") is not None]
    assert "max_z1_norm" in failed


def test_check_passes_with_exit_0_when_every_bound_holds(tmp_path, cli):
    sc = variant(tmp_path, "loose", ("settle_time_s = 10.0", "settle_time_s = 2.0"),
                 ("transient_s = 10.0", "transient_s = 2.0"), ("max_z1_norm = 0.02", "max_z1_norm = 0.05"))
    proc = cli("check", sc, "--duration", "3", "--no-rrd", "--out", tmp_path / "c")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "4 passed, 0 failed" in proc.stdout


def test_check_without_bounds_is_bad_input(tmp_path, cli):
    text = PAPER[: PAPER.index("[checks]")]
    path = tmp_path / "nochecks.toml"
    path.write_text(text)
    proc = cli("check", path, "--duration", "0.1")
    assert proc.returncode == 2 and "checks" in proc.stderr
    no_traceback(proc)


# ------------------------------------------------------------------------------------------------- bad input
MALFORMED = [
    ("unknown top-level key", ('name = "paper"', 'name = "paper"\ncolour = "red"'), "colour"),
    ("misspelt key", ("duration_s = 80.0", "duraton_s = 80.0"), "simulation.duraton_s"),
    ("negative gain", ("k1 = [5.0, 5.0, 5.0]", "k1 = [5.0, -5.0, 5.0]"), "controller.gains.k1"),
    ("nan gain", ("Gamma = 10000.0", "Gamma = nan"), "controller.gains.Gamma"),
    ("gamma zero", ("gamma_s = 0.02", "gamma_s = 0.0"), "controller.gains.gamma_s"),
    ("string for number", ("m11_kg = 200.0", 'm11_kg = "heavy"'), "vehicle.m11_kg"),
    ("negative mass", ("m22_kg = 250.0", "m22_kg = -250.0"), "vehicle.m22_kg"),
    ("short eta0", ("eta0 = [-2.86, -0.62, 0.49]", "eta0 = [-2.86, -0.62]"), "followers[0].eta0"),
    ("unknown trajectory", ('kind = "sine"', 'kind = "zigzag"'), "kind"),
    ("unknown path", ('path = "base"', 'path = "bsae"'), "leaders[0].path"),
    ("duplicate follower", ('name = "F2"', 'name = "F1"'), "followers[1].name"),
    ("unknown edge node", ('"F1 <- L1"', '"F1 <- L9"'), "network.edges"),
    ("edge into a leader", ('"F1 <- L1"', '"F1 <- L1", "L2 <- F1"'), "network.edges"),
    ("self-loop", ('"F1 <- F5"', '"F1 <- F1"'), "network.edges"),
    ("assumption 1", ('"F4 <- F1", "F4 <- F3",\n  "F5 <- F4", "F5 <- L2",', '"F4 <- F5",\n  "F5 <- F4",'), None),
    ("control period", ("control_period_s = 0.001", "control_period_s = 0.0015"), "simulation.control_period_s"),
    ("unknown controller", ('kind = "pndsc"', 'kind = "pid"'), "controller.kind"),
    ("unknown check", ("max_z1_norm = 0.02", "max_z1_nrom = 0.02"), "checks.max_z1_nrom"),
    ("negative bound", ("max_z1_norm = 0.02", "max_z1_norm = -1.0"), "checks.max_z1_norm"),
    ("bool for number", ("seed = 1", "seed = true"), "simulation.seed"),
    ("toml syntax", ("seed = 1", "seed = = 1"), "line"),
    ("unknown activation", ('activation = "sigmoid"', 'activation = "relu6"'), "controller.neural.activation"),
]


@pytest.mark.parametrize("label,edit,key", MALFORMED, ids=[m[0] for m in MALFORMED])
def test_malformed_scenario_is_one_line_exit_2_naming_the_key(label, edit, key, tmp_path, capsys):
    path = variant(tmp_path, "bad", edit)
    code = main(["run", str(path), "--duration", "0.01", "--no-rrd", "--out", str(tmp_path / "o"), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("auv-mujoco: error: ") and "bad.toml" in lines[0]
    if key is None:  # Assumption 1: the follower without a path from a leader is named
        assert re.search(r"F[1-5].*no directed path from any leader", lines[0]), lines[0]
    else:
        assert key in lines[0], lines[0]
    assert not (tmp_path / "o").exists()  # validated before any simulation


def test_bad_input_through_the_real_entry_point(tmp_path, cli):
    path = variant(tmp_path, "bad", ("k1 = [5.0, 5.0, 5.0]", "k1 = [5.0, 0.0, 5.0]"))
    proc = cli("run", path, "--duration", "0.1")
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "controller.gains.k1" in proc.stderr
    no_traceback(proc)
    proc = cli("run", "no-such-scenario")
    assert proc.returncode == 2 and "not found" in proc.stderr and "paper" in proc.stderr
    no_traceback(proc)
    proc = cli("run", "paper", "--duration", "-1")
    assert proc.returncode == 2 and "duration_s" in proc.stderr
    no_traceback(proc)


# ------------------------------------------------------------------------------------------------- divergence
def test_diverging_run_exits_3_and_keeps_what_it_recorded(tmp_path, cli):
    # NDSC's Euler weight update is unstable at a 10 ms control period with Gamma = 1e4 (see controllers/ndsc.py)
    path = variant(tmp_path, "unstable", ("timestep_s = 0.001", "timestep_s = 0.01"),
                   ("control_period_s = 0.001", "control_period_s = 0.01"), ('kind = "pndsc"', 'kind = "ndsc"'))
    proc = cli("run", path, "--duration", "20", "--no-rrd", "--out", tmp_path / "d", "--quiet")
    assert proc.returncode == 3, proc.stdout + proc.stderr
    assert re.search(r"diverged at t = [0-9.]+ s", proc.stderr) and re.search(r"F[1-5]", proc.stderr)
    no_traceback(proc)
    z = np.load(tmp_path / "d" / "trajectory.npz")
    metrics = json.loads((tmp_path / "d" / "metrics.json").read_text())
    assert metrics["status"] == "diverged" and 0 < metrics["steps"] < 2000
    # every completed step, plus the sample of the step whose command made the plant diverge
    assert len(z["t_s"]) == metrics["samples"] == metrics["steps"] + 1
    assert np.isfinite(z["eta"]).all()


# ------------------------------------------------------------------------------------------------- Ctrl-C
def test_sigint_leaves_a_readable_run_directory(tmp_path, cli):
    out = tmp_path / "i"
    # long enough (3600 s simulated, about a minute of wall time, kept at 10 Hz) that the run cannot end before
    # the signal, which is sent once the first progress line shows the loop is stepping (not after a fixed
    # sleep: on a loaded host start-up alone can take seconds)
    proc = cli.popen("run", "paper", "--duration", "3600", "--every", "100", "--no-rrd", "--out", out)
    head = []
    for line in proc.stderr:
        head.append(line)
        if " s sim " in line:
            break
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    err = "".join(head) + err
    assert proc.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err
    metrics = json.loads((out / "metrics.json").read_text())
    z = np.load(out / "trajectory.npz")
    assert metrics["status"] == "interrupted"
    assert 0 < metrics["steps"] < 3_600_000 and len(z["t_s"]) == -(-metrics["steps"] // 100)
    assert np.isfinite(z["eta"]).all()


# ------------------------------------------------------------------------------------------------- others
def test_example1_writes_its_outputs(tmp_path, cli):
    proc = cli("example1", "--duration", "1", "--out", tmp_path / "e")
    assert proc.returncode == 0, proc.stderr
    metrics = json.loads((tmp_path / "e" / "metrics.json").read_text())
    assert set(metrics) == {"pndsc", "ndsc"}
    assert (tmp_path / "e" / "example1.npz").is_file()
    assert "pndsc" in proc.stdout and "ndsc" in proc.stdout


def test_scenarios_lists_every_shipped_scenario(cli):
    proc = cli("scenarios")
    assert proc.returncode == 0
    for path in scenarios_dir().glob("*.toml"):
        assert path.stem in proc.stdout
    ref = cli("scenarios", "--reference")
    assert ref.returncode == 0 and "controller.gains" in ref.stdout


def test_replay_of_a_missing_file_is_bad_input(tmp_path, cli):
    proc = cli("replay", tmp_path / "nope.rrd")
    assert proc.returncode == 2 and "nope.rrd" in proc.stderr
    no_traceback(proc)


def test_out_directory_that_is_a_file_is_reported(tmp_path, cli):
    f = tmp_path / "file"
    f.write_text("x")
    proc = cli("run", "paper", "--duration", "0.01", "--no-rrd", "--out", f)
    # a user mistake: only "not 0, no traceback" is asserted here (tests/test_exit_codes.py asserts the exact code)
    assert proc.returncode != 0
    no_traceback(proc)
    shutil.rmtree(tmp_path, ignore_errors=True)
