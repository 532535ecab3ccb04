"""Exit codes that tell the truth (docs/cli.md "Exit codes"): a closed stdout changes nothing, a number beyond its
type's range is bad input (exit 2) naming the key, an empty path is refused, and an output that cannot be written
(a full disk, a file too large, a read-only folder, a file where a folder must be) is exit 2 with one line naming
the path, keeping what was written.

The commands run as subprocesses through the ``cli`` fixture, except where an error is injected into the library
(a full disk cannot be had on demand): those call ``auv_mujoco.apps.cli.main`` in-process, which is what the
console script returns.
"""

from __future__ import annotations

import errno
import json
import os
import re
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fixtures.scenario_files import PAPER, variant

from auv_mujoco.apps import cli as cli_module
from auv_mujoco.errors import ConfigError
from auv_mujoco.scenario.load import load_scenario


def loose(tmp_path: Path) -> Path:
    """Bounds a 1 s run meets."""
    return variant(tmp_path, "loose", ("settle_time_s = 10.0", "settle_time_s = 100.0"),
                   ("transient_s = 10.0", "transient_s = 0.5"), ("settle_fraction = 0.01", "settle_fraction = 0.9"),
                   ("max_z1_norm = 0.02", "max_z1_norm = 100.0"),
                   ("max_hull_distance_m = 0.05", "max_hull_distance_m = 100.0"),
                   ("max_target_error_m = 0.05", "max_target_error_m = 100.0"))


def tight(tmp_path: Path) -> Path:
    """A bound no run meets."""
    return variant(tmp_path, "tight", ("max_z1_norm = 0.02", "max_z1_norm = 1e-9"))


def one_error_line(text: str, *needles: str) -> str:
    """The single line of a refused command's stderr; it names every needle, and there is no traceback."""
    lines = [ln for ln in text.splitlines() if ln.strip()]
    assert len(lines) == 1, text
    assert "Traceback" not in text and "internal error" not in text, text
    for n in needles:
        assert n in lines[0], lines[0]
    return lines[0]


def staging(out: Path) -> list[Path]:
    return sorted(out.parent.glob(f"{out.name}.incomplete-*"))


def file_size_limit(n_bytes: int) -> tuple[str, ...]:
    """A ``cli(..., prefix=...)`` that runs the command with RLIMIT_FSIZE = n_bytes: a write beyond it fails
    with EFBIG ("File too large"), a real error of the kernel (root included; Python ignores SIGXFSZ), at a size
    the test chooses: the way to reach the code of a full disk without filling one."""
    code = ("import os, resource, sys; resource.setrlimit(resource.RLIMIT_FSIZE, (int(sys.argv[1]),) * 2); "
            "os.execvp(sys.argv[2], sys.argv[2:])")
    return (sys.executable, "-c", code, str(n_bytes))


# ---------------------------------------------------------------------------------------------- a closed pipe
@pytest.mark.parametrize("closed", ["stdout", "stdout+stderr"])
@pytest.mark.parametrize("bounds, code", [(loose, 0), (tight, 1)], ids=["pass", "fail"])
def test_a_closed_stdout_changes_neither_the_run_nor_its_exit_code(bounds, code, closed, tmp_path, cli):
    """``auv-mujoco check ... | head``: the reader is gone before the first line. The run goes on, its run
    directory is written, and the exit code is the check's (a failing check is still 1)."""
    read, write = os.pipe()
    os.close(read)  # a pipe nobody reads: every write to it is EPIPE
    out = tmp_path / "out"
    try:
        proc = cli.popen("check", bounds(tmp_path), "--duration", "1", "--no-rrd", "--out", out, stdout=write,
                         stderr=write if closed == "stdout+stderr" else subprocess.PIPE)
    finally:
        os.close(write)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == code, err
    assert not err or ("Traceback" not in err and "internal error" not in err), err
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "ok" and (out / "trajectory.npz").is_file() and not staging(out)


def test_a_sweep_with_a_closed_stdout_runs_to_the_end(tmp_path, cli):
    read, write = os.pipe()
    os.close(read)
    out = tmp_path / "out"
    try:
        proc = cli.popen("sweep", tiny_sweep(tmp_path), "--out", out, "--workers", "1", "--no-plot", stdout=write)
    finally:
        os.close(write)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    assert "Traceback" not in err and (out / "results.csv").is_file() and (out / "summary.txt").is_file()


def test_output_is_whole_when_the_reader_stays(tmp_path, cli):
    proc = cli("check", tight(tmp_path), "--duration", "0.3", "--no-rrd", "--quiet", "--out", tmp_path / "o")
    assert proc.returncode == 1 and proc.stdout.rstrip().endswith("failed"), proc.stdout


# ---------------------------------------------------------------------------------------------- numbers in range
@pytest.mark.parametrize("flag, value, key", [
    ("--every", 10**12, "logging.every"),
    ("--seed", 2**70, "simulation.seed"),
    ("--duration", 1e200, "simulation.duration_s"),
])
def test_a_command_line_number_beyond_its_range_is_bad_input(flag, value, key, tmp_path, cli):
    out = tmp_path / "out"
    duration = () if flag == "--duration" else ("--duration", "0.05")
    proc = cli("run", "paper", flag, value, *duration, "--no-rrd", "--quiet", "--out", out)
    assert proc.returncode == 2, proc.stderr
    one_error_line(proc.stderr, f"{key}: must be at most ")
    assert not out.exists() and not staging(out)


def test_the_largest_seed_is_written_as_a_scenario_that_reloads(tmp_path, cli):
    out = tmp_path / "out"
    proc = cli("run", "paper", "--seed", 2**63 - 1, "--duration", "0.02", "--no-rrd", "--quiet", "--out", out)
    assert proc.returncode == 0, proc.stderr
    assert load_scenario(out / "scenario.toml").simulation.seed == 2**63 - 1


@pytest.mark.parametrize("edit, key", [
    (("[network]", "[network]\nbroadcast_period_s = 1e150"), "network.broadcast_period_s"),
    (("timestep_s = 0.001", "timestep_s = 1e-200"), "simulation.timestep_s"),
    (("every = 1", "every = 1099511627776"), "logging.every"),
    (("control_period_s = 0.001", "control_period_s = 1e7"), "simulation.control_period_s"),
], ids=["period", "timestep", "every", "substeps"])
def test_a_file_number_beyond_its_range_is_bad_input(edit, key, tmp_path, cli):
    """Each of these was an internal error (an OverflowError converting to a C or a 64-bit count). substeps:
    1e10 physics steps per control period, two periods long, under a law without the DSC filter (whose own
    check, dt < 2 gamma_s, would refuse the period first)."""
    out = tmp_path / "out"
    if key.endswith("control_period_s"):
        edits = [edit, ("duration_s = 80.0", "duration_s = 2e7"), ('kind = "pndsc"', 'kind = "cre"')]
        duration = ()
    else:
        edits, duration = [edit], ("--duration", "0.05")
    proc = cli("run", variant(tmp_path, "big", *edits), *duration, "--no-rrd", "--quiet", "--out", out, timeout=120)
    assert proc.returncode == 2, proc.stderr
    one_error_line(proc.stderr, f"big.toml: {key}: ")
    assert not out.exists()


@pytest.mark.parametrize("key", ["network.dwell_s", "network.broadcast_jitter_s", "network.latency.value_s",
                                 "metrics.transient_s", "controller.gains.gamma_s", "paths.base.period_s",
                                 "leaders[0].morph_start_s"])
def test_every_time_is_bounded_so_that_its_step_count_fits(key):
    """A time in seconds beyond limits.MAX_SECONDS (over the shortest control period it would not fit a 64-bit
    step count) is refused where it is read, naming the key."""
    import tomllib

    from auv_mujoco.scenario import limits
    from auv_mujoco.scenario.load import parse_scenario

    doc = tomllib.loads(PAPER)
    *parts, last = key.replace("[0]", ".0").split(".")
    table = doc
    for p in parts:
        table = table[int(p)] if p.isdigit() else table.setdefault(p, {})
    if key == "network.latency.value_s":
        table["kind"] = "fixed"
    table[last] = 10 * limits.MAX_SECONDS
    with pytest.raises(ConfigError, match="^" + re.escape(f"t.toml: {key}: must be at most 1e+12 s")):
        parse_scenario(doc, source="t.toml")


def test_every_number_field_has_a_range():
    from auv_mujoco.scenario.fields import NUMBER_KINDS, field_specs, number_problem
    from auv_mujoco.scenario.model import Scenario
    from auv_mujoco.world.leaders import TRAJECTORY_KINDS, Offset

    seen, todo, numbers = set(), [Scenario, Offset, *TRAJECTORY_KINDS.values()], 0
    while todo:
        cls = todo.pop()
        if cls in seen:
            continue
        seen.add(cls)
        for f in field_specs(cls).values():
            if f.table is not None:
                todo.append(f.table)
            if f.kind in NUMBER_KINDS:
                numbers += 1
                assert f.low is not None and f.high is not None and f.low < 0 < f.high and f.limit, (cls, f.name)
                assert number_problem(f.high, f) is None and number_problem(f.low, f) is None
                big = f.high * 2
                assert f"at most {f.high if f.kind == 'int' else format(f.high, 'g')}" in number_problem(big, f)
    assert numbers > 80


# ---------------------------------------------------------------------------------------------- empty paths
@pytest.mark.parametrize("command", ["run", "check", "compare", "example1", "sweep"])
def test_an_empty_out_is_refused(command, tmp_path, cli):
    """``--out ""`` was the default folder (runs/..., or the current folder for a sweep)."""
    what = {"example1": (), "sweep": ("paper_robustness",)}.get(command, ("paper",))
    proc = cli(command, *what, "--out", "", "--duration", "0.02", "--quiet", cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    one_error_line(proc.stderr, "--out", "empty")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("option", ["--rrd", "--junit"])
def test_an_empty_file_option_is_refused(option, tmp_path, cli):
    proc = cli("check", "paper", option, "", "--duration", "0.02", "--quiet", "--out", tmp_path / "o", cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    one_error_line(proc.stderr, option, "empty")
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------------------------------------- sweep --out
def tiny_sweep(tmp_path: Path) -> Path:
    path = tmp_path / "tiny.toml"
    path.write_text('[sweep]\nbase = "paper"\n[set]\n"simulation.duration_s" = 0.01\n'
                    '[[axis]]\nkey = "simulation.seed"\nvalues = [1]\n')
    return path


def sweep_into(cli, tmp_path: Path, out: Path, *extra: str, prefix: tuple[str, ...] = ()):
    return cli("sweep", tiny_sweep(tmp_path), "--out", out, "--workers", "1", "--quiet", "--no-plot", *extra,
               prefix=prefix, timeout=300)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP])
def test_a_signal_after_the_last_row_is_an_interrupt_not_a_death(sig, tmp_path):
    """The signal arrives once every run has its row (run_sweep has returned): the command still ends as an
    interrupted sweep, exit 130 with its message, not killed by the signal (exit -15 / -1 before)."""
    out = tmp_path / "out"
    code = ("import os, signal, sys\n"
            "from auv_mujoco.sweeps import campaign\n"
            "real = campaign.run_sweep\n"
            "def late(*a, **k):\n"
            "    outcome = real(*a, **k)\n"
            f"    os.kill(os.getpid(), {int(sig)})\n"
            "    return outcome\n"
            "campaign.run_sweep = late\n"
            "from auv_mujoco.apps.cli import main\n"
            f"sys.exit(main(['sweep', {str(tiny_sweep(tmp_path))!r}, '--out', {str(out)!r}, '--workers', '1', "
            "'--quiet', '--no-plot']))\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                          env={**os.environ, "MUJOCO_GL": "disable"})
    assert proc.returncode == 130, (proc.returncode, proc.stderr)
    assert "interrupted" in proc.stderr and "Traceback" not in proc.stderr, proc.stderr
    assert (out / "results.csv").is_file()  # the sweep itself was complete


@pytest.mark.parametrize("where", ["on", "under"])
def test_a_sweep_into_a_file_is_bad_input(where, tmp_path, cli):
    (tmp_path / "a-file").write_text("x")
    out = tmp_path / "a-file" if where == "on" else tmp_path / "a-file" / "sub"
    proc = sweep_into(cli, tmp_path, out)
    assert proc.returncode == 2, proc.stderr
    one_error_line(proc.stderr, f"--out {out}", f"{tmp_path / 'a-file'} is a file")
    assert (tmp_path / "a-file").read_text() == "x"


def _read_only(folder: Path) -> str:
    """Make ``folder`` refuse new entries; returns how. Root ignores the mode bits, so as root the folder is made
    immutable (chattr +i: EPERM for root too); the test is skipped when neither can be had."""
    if os.geteuid() != 0:
        folder.chmod(0o555)
        return "mode 0o555"
    chattr = shutil.which("chattr")
    if chattr is None or subprocess.run([chattr, "+i", folder], capture_output=True, check=False).returncode != 0:
        pytest.skip("running as root, where mode bits do not apply, and chattr +i is not available on this file "
                    "system: a read-only folder cannot be made (EROFS itself is covered by the injected test below)")
    return "chattr +i"


def _writable_again(folder: Path, how: str) -> None:
    if how == "chattr +i":
        subprocess.run([shutil.which("chattr"), "-i", folder], check=True)
    else:
        folder.chmod(0o755)


def test_a_sweep_into_a_read_only_folder_is_bad_input(tmp_path, cli):
    locked = tmp_path / "locked"
    locked.mkdir()
    how = _read_only(locked)
    try:
        proc = sweep_into(cli, tmp_path, locked / "sweep")
    finally:
        _writable_again(locked, how)
    assert proc.returncode == 2, (how, proc.stderr)
    one_error_line(proc.stderr, f"--out {locked / 'sweep'}: cannot write {locked / 'sweep'}")
    assert list(locked.iterdir()) == []


def _refuse_writes_below(monkeypatch, root: Path, err: int) -> None:
    """Every folder made below ``root`` fails with ``err``, as a read-only file system's mkdir does."""
    real = Path.mkdir

    def mkdir(self, *a, **k):
        if str(self).startswith(str(root)):
            raise OSError(err, os.strerror(err), str(self))
        return real(self, *a, **k)

    monkeypatch.setattr(Path, "mkdir", mkdir)


def test_a_sweep_on_a_read_only_file_system_is_bad_input(tmp_path, monkeypatch, capsys):
    """EROFS injected into mkdir (a read-only mount cannot be made in a test)."""
    out = tmp_path / "ro" / "sweep"
    _refuse_writes_below(monkeypatch, tmp_path / "ro", errno.EROFS)
    code = cli_module.main(["sweep", str(tiny_sweep(tmp_path)), "--out", str(out), "--workers", "1", "--quiet",
                            "--no-plot"])
    assert code == 2
    one_error_line(capsys.readouterr().err, f"--out {out}: cannot write {out}: Read-only file system")


# ---------------------------------------------------------------------------------------------- a full disk
def test_a_disk_that_fills_during_the_write_is_bad_input_and_keeps_the_run(tmp_path, cli):
    """trajectory.npz beyond the size limit: the writer thread's error, re-raised by ``wait()``, is one line
    naming the file; the staging folder keeps what was written, marked INCOMPLETE."""
    out = tmp_path / "out"
    proc = cli("run", "paper", "--duration", "1", "--no-rrd", "--quiet", "--out", out,
               prefix=file_size_limit(200_000))
    assert proc.returncode == 2, proc.stderr
    line = one_error_line(proc.stderr, f"--out {out}: cannot write ", "trajectory.npz: File too large",
                          "kept in ")
    [stage] = staging(out)
    assert str(stage) in line and not out.exists()
    assert (stage / "INCOMPLETE").is_file() and (stage / "scenario.toml").is_file()
    assert (stage / "trajectory.npz").stat().st_size == 200_000


@pytest.mark.parametrize("limit", [24_576, 300_000], ids=["at-the-header", "mid-file"])
def test_a_recording_that_cannot_be_written_is_bad_input_and_keeps_the_run(limit, tmp_path, cli):
    """--rrd beyond the size limit. Rerun's own file sink waited for ever at the first limit (its writer thread
    had stopped; SIGINT did nothing) and at the second logged an error and exited 0 with a truncated recording in
    place. The recording is written by the sink itself now: exit 2, one line, the run kept. (A 2 s run: its
    trajectory.npz is about 160 kB, its recording about 580 kB.)"""
    out, rrd = tmp_path / "out", tmp_path / "rec" / "x.rrd"
    rrd.parent.mkdir()
    proc = cli("run", "paper", "--duration", "2", "--every", "20", "--quiet", "--out", out, "--rrd", rrd,
               prefix=file_size_limit(limit), timeout=60)
    assert proc.returncode == 2, proc.stderr
    assert not out.exists() and not rrd.exists()
    [stage] = staging(out)
    if limit > 200_000:  # the run directory's files fit: only the recording is refused, after them
        one_error_line(proc.stderr, f"--rrd {rrd}: cannot write {rrd.parent / '.x.rrd.incomplete-'}",
                       "File too large", f"kept in {stage}")
        assert json.loads((stage / "metrics.json").read_text())["status"] == "ok"
        [partial] = rrd.parent.glob(".x.rrd.incomplete-*")
        assert partial.stat().st_size == limit
    else:
        one_error_line(proc.stderr, "trajectory.npz: File too large")


def test_a_sweep_log_that_cannot_grow_names_rows_jsonl_and_keeps_its_rows(tmp_path, cli):
    """rows.jsonl beyond 2000 bytes (a row is about 930): the third row's write fails. One line names the file
    (the folder only, before), and the rows already logged stay whole for a resume."""
    sweep = tmp_path / "four.toml"
    sweep.write_text(tiny_sweep(tmp_path).read_text().replace("values = [1]", "values = [1, 2, 3, 4]"))
    out = tmp_path / "out"
    proc = cli("sweep", sweep, "--out", out, "--workers", "1", "--quiet", "--no-plot",
               prefix=file_size_limit(2000), timeout=300)
    assert proc.returncode == 2, proc.stderr
    one_error_line(proc.stderr, f"--out {out}: cannot write {out / 'rows.jsonl'}: File too large")
    whole = [line for line in (out / "rows.jsonl").read_text().splitlines(keepends=True) if line.endswith("\n")]
    assert len(whole) >= 1 and all(json.loads(line)["status"] == "ok" for line in whole)


def test_bench_json_that_cannot_be_written_names_it(tmp_path, cli):
    """bench.json (about 1.9 kB) beyond a 1000-byte limit: exit 2 naming --json and the file, after the report."""
    path = tmp_path / "bench.json"
    proc = cli("bench", "--duration", "0.1", "--no-startup", "--json", path, prefix=file_size_limit(1000))
    assert proc.returncode == 2, proc.stderr
    one_error_line(proc.stderr, f"--json {path}: cannot write ", "File too large")
    assert not path.exists()


def test_a_full_disk_during_overwrite_keeps_the_earlier_run(tmp_path, cli):
    out = tmp_path / "out"
    first = cli("run", "paper", "--duration", "0.05", "--no-rrd", "--quiet", "--out", out)
    assert first.returncode == 0, first.stderr
    before = (out / "metrics.json").read_text()
    proc = cli("run", "paper", "--duration", "1", "--no-rrd", "--quiet", "--out", out, "--overwrite",
               prefix=file_size_limit(200_000))
    assert proc.returncode == 2, proc.stderr
    one_error_line(proc.stderr, "trajectory.npz: File too large")
    assert (out / "metrics.json").read_text() == before and len(staging(out)) == 1


@pytest.mark.parametrize("command", ["run", "compare", "sweep"])
def test_a_disk_full_before_the_start_is_bad_input(command, tmp_path, cli):
    """No byte can be written: the lock file's (run, compare) or sweep.toml's (sweep) write is refused."""
    out = tmp_path / "out"
    if command == "sweep":
        proc = sweep_into(cli, tmp_path, out, prefix=file_size_limit(0))
        needle = f"cannot write {out / 'sweep.toml'}: File too large"
    else:
        proc = cli(command, "paper", "--duration", "0.05", "--no-rrd", "--quiet", "--out", out,
                   *(("--no-figures",) if command == "compare" else ()), prefix=file_size_limit(0))
        needle = f"cannot write {tmp_path / '.out.lock'}: File too large"
    assert proc.returncode == 2, proc.stderr
    one_error_line(proc.stderr, f"--out {out}: ", needle)
    assert not staging(out)


def test_a_full_disk_in_a_compare_is_bad_input(tmp_path, cli):
    out = tmp_path / "out"
    proc = cli("compare", "paper", "--duration", "1", "--no-rrd", "--quiet", "--no-figures", "--out", out,
               prefix=file_size_limit(300_000))
    assert proc.returncode == 2, proc.stderr
    one_error_line(proc.stderr, f"--out {out}: cannot write ", "ndsc/trajectory.npz: File too large")
    [stage] = staging(out)
    assert (stage / "INCOMPLETE").is_file()


def _enospc() -> OSError:
    return OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


def test_no_space_in_the_writer_thread_is_bad_input(tmp_path, monkeypatch, capsys):
    """ENOSPC itself: save_npz (run by the TrajectoryWriter thread) writes part of the file, then the disk is
    full, as write() reports it (no file name). The main thread's wait() re-raises it; one line names the file."""
    from auv_mujoco.sinks import run_dir

    def full(path, arrays):
        with open(path, "wb") as f:
            f.write(b"PK" * 1000)
        raise _enospc()

    monkeypatch.setattr(run_dir, "save_npz", full)
    out = tmp_path / "out"
    code = cli_module.main(["run", "paper", "--duration", "0.05", "--no-rrd", "--quiet", "--out", str(out)])
    assert code == 2
    [stage] = staging(out)
    one_error_line(capsys.readouterr().err,
                   f"--out {out}: cannot write {stage / 'trajectory.npz'}: No space left on device; what was "
                   f"written is kept in {stage}")
    assert (stage / "trajectory.npz").stat().st_size == 2000 and (stage / "INCOMPLETE").is_file()


def test_no_space_for_the_lock_file_is_bad_input(tmp_path, monkeypatch, capsys):
    """ENOSPC from the lock file's write (its flush), which was not guarded."""
    from auv_mujoco.sinks import run_dir

    class Full:
        def __init__(self, f):
            self.f = f

        def flush(self):
            raise _enospc()

        def __getattr__(self, name):
            return getattr(self.f, name)

    def fake_open(path, *a, **k):
        f = open(path, *a, **k)  # noqa: SIM115 -- handed to the code under test, which closes it
        return Full(f) if str(path).endswith(".lock") else f

    monkeypatch.setattr(run_dir, "open", fake_open, raising=False)
    out = tmp_path / "out"
    code = cli_module.main(["run", "paper", "--duration", "0.05", "--no-rrd", "--quiet", "--out", str(out)])
    assert code == 2
    one_error_line(capsys.readouterr().err,
                   f"--out {out}: cannot write {tmp_path / '.out.lock'}: No space left on device")
    assert not out.exists() and not staging(out)


def test_a_full_disk_outside_a_run_directory_is_bad_input(monkeypatch, capsys):
    """The last guard, in main(): an output written outside a run directory or a sweep folder (bench --json, say)
    on a full disk is one line and exit 2, not an internal error."""
    def scenarios(args):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), "bench.json")

    monkeypatch.setattr(cli_module, "cmd_scenarios", scenarios)
    assert cli_module.main(["scenarios"]) == 2
    one_error_line(capsys.readouterr().err, "auv-mujoco: error: cannot write bench.json: No space left on device")


def test_an_os_error_that_is_not_an_output_is_still_an_internal_error(tmp_path, monkeypatch, capsys):
    """A bug's OSError (here one the loop raises, naming no output) is not passed off as bad input."""
    from auv_mujoco.loop.closed_loop import ClosedLoop

    def broken(self, **kwargs):
        raise OSError(errno.EBADF, os.strerror(errno.EBADF))

    monkeypatch.setattr(ClosedLoop, "run", broken)
    code = cli_module.main(["run", "paper", "--duration", "0.05", "--no-rrd", "--quiet",
                            "--out", str(tmp_path / "out")])
    assert code == 4
    assert "internal error: OSError" in capsys.readouterr().err


@pytest.mark.parametrize("duration, words", [("-1", "--duration -1: example1.duration_s: must be > 0"),
                                             ("1e12", "--duration: example1 would need about ")])
def test_example1_refuses_a_duration_it_cannot_run(duration, words, tmp_path, cli):
    """A negative duration was GainError, exit 4; 1e12 s (1e15 RK4 steps) a MemoryError, exit 4."""
    proc = cli("example1", "--duration", duration, "--out", tmp_path / "e", timeout=60)
    assert proc.returncode == 2, proc.stderr
    one_error_line(proc.stderr, words)
    assert not (tmp_path / "e").exists()


def test_the_example1_estimate_counts_every_array_it_returns():
    import dataclasses

    from controllers.example1 import Example1Params, Example1Result, run_example1

    r = run_example1("pndsc", Example1Params(duration_s=0.01))
    arrays = [f.name for f in dataclasses.fields(Example1Result) if isinstance(getattr(r, f.name), np.ndarray)]
    assert len(arrays) == cli_module.EXAMPLE1_ARRAYS, arrays


def test_a_figure_that_cannot_be_written_names_it(tmp_path, cli):
    """compare's figures beyond a 100 kB limit (each is 120-260 kB; the thinned runs' files are a few kB): one
    line naming the PNG (matplotlib's write() names no file: the folder was named before)."""
    out = tmp_path / "out"
    proc = cli("compare", "paper", "--duration", "0.5", "--every", "10", "--no-rrd", "--quiet", "--out", out,
               prefix=file_size_limit(100_000))
    assert proc.returncode == 2, proc.stderr
    line = one_error_line(proc.stderr, f"--out {out}: cannot write ", "File too large")
    assert re.search(r"/fig\d_\w+\.png: File too large", line), line
