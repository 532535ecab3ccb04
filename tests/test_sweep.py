"""Monte Carlo sweeps.

The sweep file, the run list, local vs Ray rows, resume after a kill, failed rows, bad files, determinism.

The sweeps here are the paper scenario at 0.5 s of simulated time (4 simulated runs and 4 invalid ones), so
the whole file takes well under a minute on 2 cores; a local Ray instance adds about 10 s.
"""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from auv_mujoco.apps import cli
from auv_mujoco.sweeps.campaign import run_sweep
from auv_mujoco.sweeps.results import RowLog
from auv_mujoco.sweeps.spec import (
    METRIC_KEYS,
    load_sweep,
    loads_sweep,
    parse_path,
    run_id,
    set_path,
    shipped_sweeps,
)
from auv_mujoco.sweeps.workers import RAY_MISSING

GAMMA_ERROR = "paper.toml: controller.gains.Gamma: must be > 0, got -1"

SWEEP = """
[sweep]
name = "test"
base = "paper"
metrics = ["tau_peak_N", "tau_l2", "w_hat_dot_l2", "f_rms_error_transient", "z1_norm_initial", "simulated_s",
           "steps"]
summary_metrics = ["tau_l2", "w_hat_dot_l2"]
split_by = "controller.kind"

[set]
"simulation.duration_s" = 0.5

[[axis]]
key = "simulation.seed"
values = [1, 2]

[[axis]]
key = "controller.kind"
values = ["pndsc", "ndsc"]

[[axis]]            # -1 is impossible: those 4 runs are failed rows, not the end of the sweep
key = "controller.gains.Gamma"
values = [10000.0, -1.0]
labels = ["paper", "impossible"]
"""
N_RUNS, N_VALID = 8, 4


def _comparable(path: Path):
    """The results table without the wall times (which naturally differ between runs)."""
    return pq.read_table(path / "results.parquet").drop(["wall_time_s"])


@pytest.fixture(scope="module")
def sweep_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("sweepfile") / "test.toml"
    path.write_text(SWEEP)
    return path


@pytest.fixture(scope="module")
def reference(sweep_file, tmp_path_factory):
    """The sweep run once, uninterrupted, on 2 local worker processes."""
    out = tmp_path_factory.mktemp("reference")
    outcome = run_sweep(load_sweep(sweep_file), out, workers=2, progress=False)
    return out, outcome


# ---------------------------------------------------------------------------------------------- the file
def test_shipped_sweeps_load():
    assert {"paper_robustness", "smoke"} <= set(shipped_sweeps())
    s = load_sweep("paper_robustness")
    assert s.n_runs >= 120
    keys = {ax.key: ax for ax in s.axes}
    assert set(keys["controller.kind"].values) == {"pndsc", "ndsc"}
    assert len(keys["disturbance.sigma"].values) == 3
    assert len(keys["simulation.seed"].values) >= 20
    assert s.fixed == {}  # the full 80 s paper runs
    runs = s.runs()
    assert len({r.run_id for r in runs}) == len(runs) == s.n_runs
    sigmas = {tuple(r.data["disturbance"]["sigma"]) for r in runs}
    assert sigmas == {(20.0, 20.0, 5.0), (100.0, 100.0, 25.0), (500.0, 500.0, 125.0)}
    assert load_sweep("smoke").n_runs == 4


def test_axes_expand_to_the_cartesian_product_in_order():
    s = loads_sweep("""
[sweep]
base = "paper"
[[axis]]
key = "simulation.seed"
range = { start = 1, stop = 4 }
[[axis]]
key = "controller.gains.kappa[1]"
range = { start = 0.5, stop = 1.1, step = 0.3 }
[[axis]]
key = "vehicle.d_lin[0]"
range = { start = 50.0, stop = 90.0, num = 3 }
""")
    assert [ax.values for ax in s.axes] == [(1, 2, 3), (0.5, 0.8), (50.0, 70.0, 90.0)]
    runs = s.runs()
    assert len(runs) == s.n_runs == 18
    assert [r.params["simulation.seed"] for r in runs[:7]] == [1] * 6 + [2]  # the first axis varies slowest
    r = runs[5]
    assert r.data["simulation"]["seed"] == 1
    assert r.data["controller"]["gains"]["kappa"] == [2000.0, 0.8, 800.0]
    assert r.data["vehicle"]["d_lin"] == [90.0, 100.0, 50.0]
    assert len({r.run_id for r in runs}) == 18
    assert [r.run_id for r in s.runs()] == [r.run_id for r in runs]  # stable


def test_zip_scale_labels_and_seeded_random():
    text = """
[sweep]
base = "paper"
[[axis]]
key = "disturbance.sigma"
values = [0.5, 2.0]
scale = true
labels = ["low", "high"]
zip = "level"
[[axis]]
key = "disturbance.mean"
values = [[0.0, 0.0, 0.0], [40.0, 20.0, 10.0]]
zip = "level"
name = "mean"
[[axis]]
key = "controller.gains.Gamma"
random = { dist = "loguniform", low = 1000.0, high = 100000.0, n = 3, seed = 7 }
[[axis]]
key = "followers[1].eta0"
random = { low = [-6.0, -2.0, 0.0], high = [-4.0, 0.0, 0.5], n = 2, seed = 1 }
"""
    s = loads_sweep(text)
    runs = s.runs()
    assert len(runs) == 2 * 3 * 2
    sig = {
        r.labels["disturbance.sigma"]: (r.data["disturbance"]["sigma"], r.data["disturbance"]["mean"])
        for r in runs
    }
    assert sig == {
        "low": ([10.0, 10.0, 2.5], [0.0, 0.0, 0.0]),
        "high": ([40.0, 40.0, 10.0], [40.0, 20.0, 10.0]),
    }
    gammas = s.axes[2].values
    assert all(1000.0 <= g < 100000.0 for g in gammas) and len(set(gammas)) == 3
    assert loads_sweep(text).axes[2].values == gammas  # seeded: the same samples every time
    eta = s.axes[3].values
    assert all(len(e) == 3 and -6 <= e[0] < -4 and -2 <= e[1] < 0 for e in eta)
    assert runs[0].data["followers"][1]["eta0"] == eta[0]
    assert runs[0].data["followers"][0]["eta0"] == [-2.86, -0.62, 0.49]  # the others untouched


def test_key_paths():
    assert parse_path("followers[0].vehicle.d_lin[2]") == ["followers", 0, "vehicle", "d_lin", 2]
    data = {"a": {"b": [1, 2]}, "f": [{"x": 1}]}
    set_path(data, "a.b[1]", 5)
    set_path(data, "f[0].t.u", 3.0)
    set_path(data, "c.d", "new")
    set_path(data, "g[1]", 9.0, resolved={"g": [0.0, 0.0, 0.0]})
    assert data == {
        "a": {"b": [1, 5]},
        "f": [{"x": 1, "t": {"u": 3.0}}],
        "c": {"d": "new"},
        "g": [0.0, 9.0, 0.0],
    }
    with pytest.raises(ValueError, match="there is no"):
        set_path(data, "f[3].x", 1)
    assert run_id({"a": 1, "b": [1.0]}) == run_id({"b": [1.0], "a": 1}) != run_id({"a": 1, "b": [1.5]})


# ---------------------------------------------------------------------------------------------- running
def test_every_run_is_a_row_and_the_impossible_combination_is_a_failed_row(reference):
    out, outcome = reference
    assert not outcome.interrupted
    assert outcome.counts == {"ok": N_VALID, "failed": N_RUNS - N_VALID}
    table = pq.read_table(out / "results.parquet").to_pylist()
    assert [r["index"] for r in table] == list(range(N_RUNS))
    for r in table:
        if r["controller.gains.Gamma"] < 0:
            assert r["status"] == "failed"
            assert r["error"] == GAMMA_ERROR
            assert r["controller.gains.Gamma_label"] == "impossible"
            assert r["tau_l2"] is None
        else:
            assert r["status"] == "ok" and r["error"] is None
            assert r["steps"] == 500 and r["simulated_s"] == pytest.approx(0.5)
            assert all(math.isfinite(r[m]) for m in ("tau_peak_N", "tau_l2", "w_hat_dot_l2"))
        assert r["seed"] == r["simulation.seed"]
        assert r["wall_time_s"] >= 0
    csv_lines = (out / "results.csv").read_text().splitlines()
    assert csv_lines[0].split(",")[:6] == [
        "run_id",
        "index",
        "simulation.seed",
        "controller.kind",
        "controller.gains.Gamma",
        "controller.gains.Gamma_label",
    ]
    assert len(csv_lines) == N_RUNS + 1
    # every numeric compute_summary key that a sweep may ask for is really in the summary
    logged = RowLog(out).read()
    ok_row = next(r for r in logged.values() if r["status"] == "ok")
    assert set(METRIC_KEYS) <= set(ok_row["metrics"])


def test_metric_keys_are_exactly_the_numeric_summary_keys():
    """METRIC_KEYS is kept beside the sweep parser (it must not import the simulation); this keeps it in step
    with compute_summary, so a new metric cannot be missing from sweeps."""
    from dataclasses import replace

    from auv_mujoco.analysis.summary import compute_summary
    from auv_mujoco.loop.closed_loop import simulate
    from auv_mujoco.scenario.load import load_scenario

    sc = load_scenario("paper")
    summary = compute_summary(simulate(replace(sc, simulation=replace(sc.simulation, duration_s=0.2))))
    numeric = {k for k, v in summary.items() if isinstance(v, (int, float)) and not isinstance(v, bool)}
    numeric |= {k for k, v in summary.items() if v is None}  # undefined on so short a run (never settled)
    assert numeric - {"seed", "wall_time_s", "error"} == set(METRIC_KEYS)  # error: text, None when ok


def test_summary_table_and_box_plots(reference):
    out, outcome = reference
    assert "median [q25, q75]" in outcome.summary
    lines = (out / "summary.csv").read_text().splitlines()
    assert lines[0].startswith("axis,value,split,runs,ok,diverged,failed,error,metric,n,")
    # the Gamma axis, split by controller: 2 values x 2 controllers x 2 metrics
    rows = [ln.split(",") for ln in lines[1:]]
    assert len(rows) == 8 and {r[0] for r in rows} == {"controller.gains.Gamma"}
    impossible = [r for r in rows if r[1] == "impossible"]
    assert all(r[4] == "0" and r[6] == "2" and r[9] == "0" for r in impossible)
    png = (out / "summary.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 5000


def test_same_sweep_same_metrics_whatever_the_worker_count(sweep_file, reference, tmp_path):
    ref_out, _ = reference
    outcome = run_sweep(
        load_sweep(sweep_file), tmp_path, workers=1, progress=False, plot=False, keep_runs=True
    )
    assert outcome.ran == N_RUNS
    assert _comparable(tmp_path).equals(_comparable(ref_out))
    for r in outcome.records:  # --keep-runs: a run directory per simulated run
        run_dir = tmp_path / "runs" / r["run_id"]
        assert (run_dir / "metrics.json").is_file() == (r["status"] == "ok")
        if r["status"] == "ok":
            assert json.loads((run_dir / "metrics.json").read_text())["tau_l2"] == r["tau_l2"]


@pytest.mark.slow
def test_ray_gives_the_same_rows_as_local(sweep_file, reference, tmp_path):
    pytest.importorskip("ray", reason="ray is not installed (pip install 'auv-mujoco[ray]')")
    ref_out, _ = reference
    outcome = run_sweep(
        load_sweep(sweep_file), tmp_path, backend="ray", workers=2, progress=False, plot=False
    )
    assert outcome.ran == N_RUNS
    assert _comparable(tmp_path).equals(_comparable(ref_out))


def _cli_sweep(cli, sweep_file: Path, out: Path, *extra: str) -> subprocess.Popen:
    return cli.popen("sweep", sweep_file, "--out", out, "--workers", "1", "--quiet", *extra,
                     env={"PYTHONUNBUFFERED": "1"})


def _lines(path: Path) -> int:
    return path.read_bytes().count(b"\n") if path.is_file() else 0


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGKILL], ids=["sigint", "sigkill"])
def test_killed_sweep_resumes_to_the_uninterrupted_table(sig, sweep_file, reference, tmp_path, cli):
    ref_out, _ = reference
    proc = _cli_sweep(cli, sweep_file, tmp_path)
    rows = tmp_path / "rows.jsonl"
    deadline = time.monotonic() + 60
    while _lines(rows) < 1 and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.002)
    # freeze the sweep where it is (a run takes milliseconds with the native loop), then interrupt or kill it
    proc.send_signal(signal.SIGSTOP)
    proc.send_signal(sig)
    proc.send_signal(signal.SIGCONT)
    _, err = proc.communicate(timeout=30)
    done_before = len(RowLog(tmp_path).read())
    assert 1 <= done_before < N_RUNS, "the sweep finished before it could be interrupted"
    if sig == signal.SIGINT:
        assert proc.returncode == 130, err
        assert "interrupted" in err and "re-run the same command to resume" in err
        assert len(pq.read_table(tmp_path / "results.parquet")) == done_before  # the finished rows, kept
    else:
        assert proc.returncode == -signal.SIGKILL
    outcome = run_sweep(load_sweep(sweep_file), tmp_path, workers=2, progress=False, plot=False)
    assert outcome.ran == N_RUNS - done_before  # the finished runs are skipped
    assert _comparable(tmp_path).equals(_comparable(ref_out))
    again = run_sweep(load_sweep(sweep_file), tmp_path, workers=2, progress=False, plot=False)
    assert again.ran == 0


# ---------------------------------------------------------------------------------------------- bad input
BAD = {
    "unknown key path": (
        'key = "disturbanc.sigma"\nvalues = [1.0]',
        (
            "axis[0].key: 'disturbanc.sigma' is not a scenario key: paper.toml: disturbanc: unknown key "
            "(did you mean 'disturbance'?)"
        ),
    ),
    "key under a shared-path leader": (
        'key = "leaders[0].amplitude_m"\nvalues = [1.0]',
        "is not a scenario key",
    ),
    "index past the end": (
        'key = "followers[9].eta0"\nvalues = [[0.0, 0.0, 0.0]]',
        "axis[0].key: followers has 5 entries, there is no [9]",
    ),
    "empty values": ('key = "disturbance.sigma"\nvalues = []', "axis[0].values: empty axis"),
    "empty range": ('key = "simulation.seed"\nrange = { start = 3, stop = 3 }', "axis[0].range: empty axis"),
    "two generators": (
        'key = "simulation.seed"\nvalues = [1]\nrange = { start = 1, stop = 3 }',
        "give exactly one of values",
    ),
    "duplicate value": ('key = "simulation.seed"\nvalues = [1, 1]', "appears twice"),
    "unknown axis key": (
        'key = "simulation.seed"\nvalus = [1]',
        "axis[0].valus: unknown key (did you mean 'values'?)",
    ),
    "bad distribution": (
        'key = "simulation.seed"\nrandom = { dist = "gauss", n = 2 }',
        "unknown distribution",
    ),
    "zip lengths": (
        (
            'key = "simulation.seed"\nvalues = [1, 2]\nzip = "z"\n[[axis]]\nkey = "controller.kind"\n'
            'values = ["ndsc"]\nzip = "z"'
        ),
        "zip group 'z' has axes of different lengths",
    ),
    "unknown sweep key": ('key = "simulation.seed"\nvalues = [1]\n[sweep.extra]', "sweep.extra: unknown key"),
    "negative num": ('key = "simulation.seed"\nrange = { start = 1, stop = 3, num = -1 }',
                     "axis[0].range.num: expected an integer >= 0, got the integer -1"),
    "integers that do not fit": ('key = "simulation.seed"\nrandom = { dist = "integers", low = 10, high = 12, n = 5 }',
                                 "axis[0].random.n: 5 distinct integers do not fit in [10, 12)"),
    "boolean num": ('key = "simulation.seed"\nrange = { start = 1, stop = 3, num = true }',
                    "axis[0].range.num: expected an integer >= 0, got"),
    "boolean seed": ('key = "simulation.seed"\nrandom = { dist = "integers", low = 1, high = 9, n = 2, seed = true }',
                     "axis[0].random.seed: expected an integer >= 0, got"),
    "negative seed": ('key = "simulation.seed"\nrandom = { dist = "integers", low = 1, high = 9, n = 2, seed = -1 }',
                      "axis[0].random.seed: expected an integer >= 0, got the integer -1"),
}


@pytest.mark.parametrize("name", list(BAD))
def test_bad_sweep_file_exits_2_with_one_line(name, tmp_path, capsys):
    body, expected = BAD[name]
    path = tmp_path / "bad.toml"
    path.write_text(f'[sweep]\nbase = "paper"\n[[axis]]\n{body}\n')
    assert cli.main(["sweep", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"auv-mujoco: error: {path}: "), err
    assert expected in err
    assert not (tmp_path / "out").exists()  # nothing run, nothing written


@pytest.mark.parametrize(
    ("text", "args", "expected"),
    [
        (
            '[sweep]\nbase = "paper"\nbackend = "rey"\n',
            [],
            "sweep.backend: unknown backend 'rey' (did you mean 'ray'?",
        ),
        (
            '[sweep]\nbase = "paper"\n',
            ["--backend", "lcoal"],
            "--backend: unknown backend 'lcoal' (did you mean",
        ),
        ('[sweep]\nbase = "nope"\n', [], "sweep.base: scenario 'nope' not found"),
        (
            '[sweep]\nbase = "paper"\nmetrics = ["tau_l3"]\n',
            [],
            "unknown metric 'tau_l3' (did you mean 'tau_l2'?)",
        ),
        (
            '[sweep]\nbase = "paper"\n[set]\n"simulation.duration_s" = -1.0\n',
            [],
            "set: the overrides give an invalid scenario: paper.toml: simulation.duration_s: must be",
        ),
        ('[sweep]\nbase = "paper"\n', ["--duration", "0"], "--duration: must be a finite number > 0"),
        ('[sweep]\nbase = "paper"\n', ["--workers", "0"], "--workers: must be an integer >= 1"),
        ('[sweep]\nbase = "paper"\n', ["--address", "auto"], "--address: only with --backend ray"),
        ('[sweep]\nbase = "paper"\n[axis]\nkey = "x"\n', [], "bad.toml: axis: expected an array of tables"),
    ],
    ids=[
        "file backend",
        "cli backend",
        "base",
        "metric",
        "set",
        "duration",
        "workers",
        "address",
        "axis table",
    ],
)
def test_bad_sweep_input_exits_2(text, args, expected, tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    assert cli.main(["sweep", str(path), "--out", str(tmp_path / "out"), *args]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and expected in err, err


def test_missing_ray_is_one_clear_line(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    path = tmp_path / "s.toml"
    path.write_text('[sweep]\nbase = "paper"\n')
    assert cli.main(["sweep", str(path), "--out", str(tmp_path / "out"), "--backend", "ray"]) == 2
    assert capsys.readouterr().err == f"auv-mujoco: error: {RAY_MISSING}\n"


def test_unknown_sweep_name_and_help(capsys):
    assert cli.main(["sweep", "no_such_sweep", "--out", "x"]) == 2
    assert "not a shipped sweep (shipped: " in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        cli.main(["sweep", "--help"])
    assert exc.value.code == 0
    text = capsys.readouterr().out
    for option in ("--backend", "--workers", "--address", "--keep-runs", "--duration", "paper_robustness"):
        assert option in text


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.slow) if n == "claims_robustness" else n
                                  for n in shipped_sweeps()])  # the full campaign: 192 runs to expand
def test_every_shipped_sweep_loads_and_expands(name, expanded_sweep):
    s, runs = expanded_sweep(name)
    assert s.n_runs >= 1 and len({r.run_id for r in runs}) == len(runs) == s.n_runs
