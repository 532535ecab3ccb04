"""One writer per output, found by what the path points to: a run directory through a symlink is locked and
replaced at its target (the link stays), two runs cannot write one --rrd file, and a sweep folder holds one sweep."""

from __future__ import annotations

import signal
import time

import pytest


def test_out_through_a_symlink_writes_the_target_and_keeps_the_link(tmp_path, cli):
    target, link = tmp_path / "real", tmp_path / "link"
    link.symlink_to(target, target_is_directory=True)
    for extra in ((), ("--overwrite",)):  # a new run, then one replacing it
        r = cli("run", "paper", "--duration", "0.05", "--no-rrd", "--out", link, *extra)
        assert r.returncode == 0, r.stderr
        assert link.is_symlink() and link.resolve() == target
        assert (target / "metrics.json").is_file()
    assert not list(tmp_path.glob("*.incomplete-*")) and not list(tmp_path.glob(".link*"))


def test_two_runs_cannot_write_one_rrd_file(tmp_path, cli):
    rrd = tmp_path / "shared.rrd"
    first = cli.popen("run", "paper", "--duration", "3600", "--every", "1000", "--out", tmp_path / "a", "--rrd", rrd)
    lock = tmp_path / ".shared.rrd.lock"  # taken before the loop starts, held until the recording is in place
    deadline = time.monotonic() + 60
    while not lock.exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert lock.exists() and first.poll() is None, "the first run did not start"
    second = cli("run", "paper", "--duration", "0.05", "--out", tmp_path / "b", "--rrd", rrd)
    assert second.returncode == 2, second.stderr
    assert f"--rrd {rrd}: another run is writing this file" in second.stderr
    first.send_signal(signal.SIGINT)
    first.wait(timeout=60)


SWEEP = """
[sweep]
name = "{name}"
base = "paper"
metrics = ["tau_l2"]
[set]
"simulation.duration_s" = 0.05
[[axis]]
key = "simulation.seed"
values = [1, 2]
"""


@pytest.mark.parametrize("into", ["run directory", "another sweep"])
def test_a_sweep_folder_holds_one_sweep(tmp_path, cli, into):
    out = tmp_path / "out"
    if into == "run directory":
        assert cli("run", "paper", "--duration", "0.05", "--no-rrd", "--out", out).returncode == 0
        expected = f"--out {out}: holds a run directory, not a sweep"
    else:
        first = tmp_path / "first.toml"
        first.write_text(SWEEP.format(name="first"))
        assert cli("sweep", first, "--out", out, "--no-plot", "--quiet").returncode == 0
        expected = f"--out {out}: holds another sweep"
    second = tmp_path / "second.toml"
    second.write_text(SWEEP.format(name="second"))
    before = sorted(p.name for p in out.iterdir())
    r = cli("sweep", second, "--out", out, "--no-plot", "--quiet")
    assert r.returncode == 2, r.stderr
    assert expected in r.stderr and "\n" not in r.stderr.strip()
    assert sorted(p.name for p in out.iterdir()) == before  # nothing of the second sweep was written
    if into == "another sweep":  # the same sweep resumes (nothing left to run)
        assert cli("sweep", first, "--out", out, "--no-plot", "--quiet").returncode == 0


@pytest.mark.parametrize("files, option, says", [
    (("--rrd", "same.out", "--junit", "same.out"), "--junit", "is also the file of --rrd"),
    (("--rrd", "run/metrics.json"), "--rrd", "writes its own metrics.json"),
    (("--rrd", "run/trajectory.npz"), "--rrd", "writes its own trajectory.npz"),
    (("--junit", "run/scenario.toml"), "--junit", "writes its own scenario.toml"),
    (("--junit", "link.xml", "--rrd", "real.xml"), "--junit", "is also the file of --rrd"),
], ids=["rrd-is-junit", "rrd-is-metrics", "rrd-is-trajectory", "junit-is-scenario", "through-a-symlink"])
def test_two_outputs_cannot_be_one_file(files, option, says, tmp_path, cli):
    """The second replaced the first: a JUnit report where the recording should be, a recording in place of
    metrics.json. Refused before the run (exit 2, nothing written), comparing resolved paths."""
    (tmp_path / "link.xml").symlink_to(tmp_path / "real.xml")
    args = [str(tmp_path / a) if not a.startswith("--") else a for a in files]
    r = cli("check", "paper", "--duration", "0.05", "--quiet", "--out", tmp_path / "run", *args)
    assert r.returncode == 2, r.stderr
    line = r.stderr.strip()
    assert "\n" not in line and line.startswith(f"auv-mujoco: error: {option} ") and says in line, line
    assert not (tmp_path / "run").exists() and not (tmp_path / "same.out").exists()


def test_the_recording_may_be_named_in_the_run_directory(tmp_path, cli):
    r = cli("run", "paper", "--duration", "0.05", "--quiet", "--out", tmp_path / "run",
            "--rrd", tmp_path / "run" / "recording.rrd")
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "run" / "recording.rrd").stat().st_size > 0
