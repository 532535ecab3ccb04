"""Monte Carlo campaigns: ``auv-mujoco sweep SWEEP --out DIR``.

The sweep file format is in :mod:`auv_mujoco.sweeps.spec`, the output folder in
:mod:`auv_mujoco.sweeps.results`, the backends (and their measured throughput) in :mod:`auv_mujoco.sweeps.workers`.

Library use::

    from auv_mujoco.sweeps.campaign import run_sweep
    from auv_mujoco.sweeps.spec import load_sweep

    outcome = run_sweep(load_sweep("paper_robustness"), "runs/robustness", backend="local")
    outcome.records  # one dict per run, the results table's rows
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import math
import sys
import textwrap
import time
from collections import Counter
from pathlib import Path
from typing import Any, TextIO

from auv_mujoco.apps.signals import signals_as_interrupt
from auv_mujoco.errors import ConfigError
from auv_mujoco.sinks.run_dir import guarded_output, is_run_dir, naming, try_lock
from auv_mujoco.sweeps.drawing import Drawings
from auv_mujoco.sweeps.results import (
    FailureKeeper,
    RowLog,
    failures_text,
    kept_failures,
    results_table,
    write_summary,
    write_table,
)
from auv_mujoco.sweeps.spec import BACKENDS, RunSpec, Sweep, check_backend, load_sweep
from auv_mujoco.sweeps.workers import FINAL_STATUSES, default_workers, run_local, run_ray

__all__ = ["SweepOutcome", "SweepProgress", "register", "run_sweep"]

EXIT_OK, EXIT_ALL_FAILED, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130

SWEEP_FILE_EXAMPLE = """\
a sweep file (every key: auv_mujoco/sweeps/spec.py):
  [sweep]
  base = "paper"                     # a scenario file beside the sweep file, or a shipped name
  metrics = ["tau_l2", "max_target_error_m"]     # compute_summary keys (default: a standard set)
  split_by = "controller.kind"       # optional: summary boxes split by this axis
  pair = "controller.kind"           # optional: runs differing only in this axis, compared as ratios
  pair_reference = "ndsc"            #   (<metric>_ratio columns, DIR/pairs.txt and pairs.png)
  sample = { n = 64, seed = 1 }      # optional: a seeded random sample of the other axes' combinations
  [set]                              # fixed overrides of every run
  "simulation.duration_s" = 20.0
  [[axis]]
  key = "controller.kind"            # any scenario key: a.b, followers[0].eta0, controller.gains.k1[2]
  values = ["pndsc", "ndsc"]
  [[axis]]
  key = "disturbance.sigma"
  values = [0.5, 1.0, 2.0]
  scale = true                       # factors of the base value
  [[axis]]
  key = "simulation.seed"
  range = { start = 1, stop = 21 }   # or { start, stop, num }, or random = { dist, low, high, n, seed }
runs: the cartesian product of the axes (axes with the same zip = "group" vary together), or a sample of it."""


@dataclasses.dataclass
class SweepOutcome:
    """What a sweep produced.

    Attributes:
        runs: every run of the sweep; done: how many have a final row (before + now); ran: how many ran now.
        records: the results table's rows (sweep order); counts: status -> number of rows.
        interrupted: stopped by Ctrl-C (or SIGTERM) before the end.
        files: what was written.
        wall_s: wall time of this invocation, s.
        runs_wall_s: wall time from the first task submitted to the last row received, s (0: nothing ran).
        loops_s: the summed wall time of the runs' loops (``ClosedLoop.run``) among the rows received now, s.
        workers: how many runs went side by side (None: one per Ray cluster CPU).
    """

    runs: list[RunSpec]
    records: list[dict[str, Any]]
    counts: dict[str, int]
    done: int
    ran: int
    interrupted: bool
    files: list[Path]
    wall_s: float
    summary: str = ""
    runs_wall_s: float = 0.0
    loops_s: float = 0.0
    workers: int | None = None

    def efficiency(self, wall_s: float) -> float | None:
        """The loops' share of ``workers`` cores over ``wall_s``: 1 when nothing but the loops ran on them
        (None when it cannot be told: nothing ran, or the worker count is the cluster's)."""
        if not self.workers or wall_s <= 0 or self.loops_s <= 0:
            return None
        return self.loops_s / (self.workers * wall_s)


class SweepProgress:
    """A progress bar over runs on stderr: done/total, statuses, runs per minute, ETA.

    On a terminal it redraws one line; elsewhere it prints a line at every 10 % (and at the end).
    """

    def __init__(self, total: int, done: int, label: str, stream: TextIO | None = None) -> None:
        self.total, self.start_done, self.label = total, done, label
        self.stream = stream or sys.stderr
        self.tty = self.stream.isatty()
        self.counts: Counter[str] = Counter()
        self.t0 = time.perf_counter()
        self._decile = -1
        self._printed = -1

    def update(self, status: str) -> None:
        self.counts[status] += 1
        self.draw()

    def draw(self, final: bool = False) -> None:
        ran = sum(self.counts.values())
        done = self.start_done + ran
        frac = done / self.total if self.total else 1.0
        width = 24
        bar = "#" * int(width * frac) + "-" * (width - int(width * frac))
        wall = time.perf_counter() - self.t0
        rate = ran / wall * 60 if wall > 0 and ran else 0.0
        eta = (self.total - done) / rate * 60 if rate > 0 else float("nan")
        bad = ", ".join(f"{n} {s}" for s, n in sorted(self.counts.items()) if s != "ok")
        text = (
            f"{self.label} [{bar}] {done}/{self.total} runs"
            + (f" ({bad})" if bad else "")
            + f"  {rate:.3g} runs/min  ETA {_duration(eta)}"
        )
        if self.tty:
            self.stream.write("\r" + text + "\033[K" + ("\n" if final else ""))
            self.stream.flush()
        else:
            decile = int(frac * 10)
            if decile != self._decile or (final and done != self._printed):
                self._decile, self._printed = decile, done
                self.stream.write(text + "\n")
                self.stream.flush()


def _duration(s: float) -> str:
    if not math.isfinite(s):
        return "?"
    s = round(s)
    return f"{s // 3600}h{s % 3600 // 60:02d}m" if s >= 3600 else f"{s // 60}m{s % 60:02d}s"


@contextlib.contextmanager
def _output_folder(out: Path):
    """The sweep's output folder while the block writes it: created, locked (one sweep at a time per folder),
    and an OSError of writing an output there (a full disk, a read-only file system, a folder that is a file:
    :func:`auv_mujoco.sinks.run_dir.output_error`) raised as an OutputError naming ``--out`` and the file (exit
    2); the rows already in rows.jsonl stay, and the same command resumes from them.

    Raises:
        ConfigError: ``out`` or a folder above it is a file, or another sweep holds the folder.
    """
    where = f"--out {out}"
    for parent in [out, *out.parents]:
        if parent.exists() and not parent.is_dir():
            raise ConfigError(f"{where}: {parent} is a file, not a folder")
        if parent.exists():
            break
    with guarded_output(where, within=[out], folder=out):
        out.mkdir(parents=True, exist_ok=True)
        f = try_lock(out / ".lock")
        if f is None:
            raise ConfigError(f"{out}: another sweep is writing this folder")
        try:
            yield
        finally:
            if f is not True:  # True: no locks on this system
                f.close()


def _check_not_another(out: Path, sweep_text: str | None) -> None:
    """A sweep folder holds one sweep: refuse a run directory, and the folder of a different sweep (its
    sweep.toml is not this one's text), whose rows would mix with this one's; the same sweep resumes."""
    if is_run_dir(out):
        raise ConfigError(f"--out {out}: holds a run directory, not a sweep; choose another folder")
    held = out / "sweep.toml"
    if sweep_text is not None and held.is_file() and held.read_text(encoding="utf-8") != sweep_text:
        raise ConfigError(f"--out {out}: holds another sweep (its sweep.toml differs from this one); choose another "
                          "folder, or delete it to start again")


def run_sweep(
    sweep: Sweep,
    out_dir: str | Path,
    *,
    backend: str = "local",
    workers: int | None = None,
    address: str | None = None,
    keep_runs: bool = False,
    duration_s: float | None = None,
    progress: bool = True,
    plot: bool = True,
    sweep_text: str | None = None,
    record_failures: int | None = None,
) -> SweepOutcome:
    """Run every run of a sweep not yet in ``out_dir`` and write the table and summary.

    Args:
        sweep: the validated sweep file.
        out_dir: the output folder (created; a folder holding rows of an earlier call is resumed).
        backend: "local" (processes on this machine) or "ray".
        workers: parallel runs (local default: every core; ray: the cluster's CPUs).
        address: the Ray cluster (ray only; None: a local Ray instance).
        keep_runs: also write each run's directory to ``out_dir/runs/<run_id>/``.
        duration_s: overrides simulation.duration_s of every run, s (part of the run ids).
        progress: draw the progress bar on stderr.
        plot: draw summary.png.
        sweep_text: the sweep file's text, copied to ``out_dir/sweep.toml``.
        record_failures: keep the run directory and recording.rrd of at most this many runs that diverged or
            broke a ``[checks]`` bound (``out_dir/runs/<run_id>/``; the summary names them); None: none.

    Returns:
        The outcome; on Ctrl-C (or SIGTERM) ``interrupted`` is set and the table holds the finished runs.

    Raises:
        ConfigError: a bad backend, worker count or duration, ray missing, the folder in use, or a folder that
            cannot be written (an OutputError: a file in its place, a full disk, a read-only file system).
    """
    t_start = time.perf_counter()
    if not str(out_dir).strip():
        raise ConfigError("--out: the path is empty; name a folder")
    backend = check_backend(backend)
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ConfigError(f"--workers: must be an integer >= 1, got {workers!r}")
    if address and backend != "ray":
        raise ConfigError("--address: only with --backend ray")
    if record_failures is not None and (isinstance(record_failures, bool) or not isinstance(record_failures, int)
                                        or record_failures < 1):
        raise ConfigError(f"--record-failures: must be an integer >= 1, got {record_failures!r}")
    from auv_mujoco.loop.budget import check_sweep

    check_sweep(sweep, workers=1 if backend == "ray" else min(workers or default_workers(), max(1, sweep.n_runs)),
                duration_s=duration_s)  # before any run is built: exit 2 within a second
    runs = sweep.runs(duration_s=duration_s)
    if backend == "ray":
        from auv_mujoco.sweeps.workers import _import_ray

        _import_ray()  # fail before anything is written
    out = Path(out_dir)
    _check_not_another(out, sweep_text)
    with _output_folder(out):
        if sweep_text is not None:
            with naming(out / "sweep.toml"):
                (out / "sweep.toml").write_text(sweep_text, encoding="utf-8")
        log = RowLog(out)
        rows = log.read()
        todo = list(
            {  # one task per run id (two combinations can give the same scenario, e.g. a scale of 0)
                r.run_id: r for r in runs if rows.get(r.run_id, {}).get("status") not in FINAL_STATUSES
            }.values()
        )
        done_before = sum(rows.get(r.run_id, {}).get("status") in FINAL_STATUSES for r in runs)
        keeper = FailureKeeper(out, record_failures, keep_runs, rows) if record_failures else None
        tasks = [
            {
                "run_id": r.run_id,
                "index": r.index,
                "data": r.data,
                "source": sweep.base_label,
                "keep_dir": str(out / "runs" / r.run_id) if keep_runs else None,
                "failure_dir": keeper.failure_dir(r.run_id) if keeper else None,
            }
            for r in todo
        ]
        n_workers = workers or (None if backend == "ray" else default_workers())
        bar = SweepProgress(len(runs), done_before, sweep.name) if progress else None
        interrupted = False
        ran = 0
        loops_s = 0.0
        t_runs = t_runs_end = time.perf_counter()
        side_by_side = min(n_workers or 1, len(tasks)) if backend == "local" else n_workers
        with signals_as_interrupt():
            try:
                if tasks:
                    if bar is not None:
                        bar.draw()
                    stream = (
                        run_local(tasks, workers=min(n_workers or 1, len(tasks)))
                        if backend == "local"
                        else run_ray(tasks, workers=n_workers, address=address)
                    )
                    try:
                        for row in stream:
                            if row.get("status") == "interrupted":  # a worker stopped early: not done
                                continue
                            if keeper is not None and not keeper.admit(row):
                                for t in tasks:  # the cap is reached: tasks not yet submitted record nothing
                                    t["failure_dir"] = None
                            log.append(row)  # the log first: rows never holds a row the log lacks
                            rows[row["run_id"]] = row
                            ran += 1
                            loops_s += row.get("loop_wall_s") or 0.0
                            t_runs_end = time.perf_counter()
                            if bar is not None:
                                bar.update(row["status"])
                    finally:
                        stream.close()
            except KeyboardInterrupt:
                interrupted = True
            finally:
                log.close()
                if interrupted:  # a signal between the two lines above: the log is what a resume sees
                    rows.update(RowLog(out).read())
                if bar is not None and tasks:
                    bar.draw(final=True)
            # the drawing processes start now, while the table and the texts are written
            with Drawings(processes=2 if plot and not interrupted else 0) as drawings:
                columns, kinds, records = results_table(sweep, runs, rows)
                files = write_table(out, columns, kinds, records)
                text = ""
                if not interrupted:
                    text, more = write_summary(out, sweep, records, plot=plot, drawings=drawings)
                    failures = failures_text(out, kept_failures(rows, runs), record_failures)
                    if failures:
                        text += "\n\n" + failures
                        (out / "summary.txt").write_text(text + "\n", encoding="utf-8")
                    files += more
    counts = Counter(r["status"] for r in records)
    done = sum(c for s, c in counts.items() if s in FINAL_STATUSES)
    return SweepOutcome(
        runs=runs,
        records=records,
        counts=dict(counts),
        done=done,
        ran=ran,
        interrupted=interrupted,
        files=files,
        wall_s=time.perf_counter() - t_start,
        summary=text,
        runs_wall_s=t_runs_end - t_runs if ran else 0.0,
        loops_s=loops_s,
        workers=side_by_side,
    )


# ---------------------------------------------------------------------------------------------- CLI
def cmd_sweep(args: argparse.Namespace) -> int:
    """The ``sweep`` subcommand; exit 0 when every run has a row and one at least is ok, 1 when no run is ok,
    2 bad input, 130 interrupted (SIGTERM and SIGHUP too, from the start to the last line printed: a signal
    after the last row is an interrupt, not the death of the process)."""
    with signals_as_interrupt():
        return _sweep_command(args)


def _sweep_command(args: argparse.Namespace) -> int:
    from auv_mujoco.sweeps.spec import find_sweep

    sweep = load_sweep(args.sweep)
    backend = args.backend or sweep.backend or "local"
    check_backend(backend)
    workers = args.workers if args.workers is not None else sweep.workers
    text = find_sweep(args.sweep).read_text(encoding="utf-8")
    quiet = args.quiet
    n = sweep.n_runs
    if not quiet:
        where = f"ray ({args.address or 'local instance'})" if backend == "ray" else "local"
        nw = workers or (default_workers() if backend == "local" or not args.address else None)
        how = "one worker per cluster CPU" if nw is None else f"{nw} worker{'' if nw == 1 else 's'}"
        print(
            f"sweep {sweep.name}: {n} runs of {sweep.base_label}"
            + (f" at {args.duration:g} s" if args.duration is not None else "")
            + f" on {where}, {how} -> {args.out}",
            flush=True,
        )
    outcome = run_sweep(
        sweep,
        args.out,
        backend=backend,
        workers=workers,
        address=args.address,
        keep_runs=args.keep_runs,
        duration_s=args.duration,
        progress=not quiet,
        plot=not args.no_plot,
        sweep_text=text,
        record_failures=args.record_failures,
    )
    counts = ", ".join(f"{c} {s}" for s, c in sorted(outcome.counts.items(), key=lambda x: x[0] != "ok"))
    if outcome.interrupted:
        print(
            f"auv-mujoco: interrupted: {outcome.done} of {len(outcome.runs)} runs done ({counts or 'none'}); "
            "re-run the same command to resume",
            file=sys.stderr,
        )
        return EXIT_INTERRUPTED
    if not quiet:
        print(outcome.summary)
        rate = outcome.ran / outcome.wall_s * 60 if outcome.wall_s > 0 else 0.0
        print(
            f"{len(outcome.runs)} runs: {counts}; ran {outcome.ran} now ({rate:.3g} runs/min), "
            f"{len(outcome.runs) - outcome.ran} were done before"
        )
        runs_e, whole_e = outcome.efficiency(outcome.runs_wall_s), outcome.efficiency(outcome.wall_s)
        if runs_e is not None and whole_e is not None:
            print(
                f"efficiency {whole_e:.2f}: the loops' {outcome.loops_s:.1f} s over {outcome.workers} worker"
                f"{'' if outcome.workers == 1 else 's'} x {outcome.wall_s:.1f} s of this command "
                f"({runs_e:.2f} over the {outcome.runs_wall_s:.1f} s of the runs; the rest is expanding the sweep, "
                "the table and the figures)"
            )
        print(f"wrote {', '.join(str(p) for p in outcome.files)}")
    if outcome.records and not outcome.counts.get("ok"):
        first = next((r.get("error") for r in outcome.records if r.get("error")), None)
        print(f"auv-mujoco: no run of the sweep succeeded ({counts})" + (f"; first error: {first}" if first else ""),
              file=sys.stderr)
        return EXIT_ALL_FAILED
    return EXIT_OK


def register(subparsers: Any) -> None:
    """Add the ``sweep`` subcommand to the CLI's subparsers."""
    from auv_mujoco.sweeps.spec import shipped_sweeps

    shipped = ", ".join(shipped_sweeps()) or "none"
    description = textwrap.fill(
        "Run every combination of a sweep file's axes (seeds, gains, disturbance levels, any scenario key) "
        "and write DIR/results.parquet and DIR/results.csv (one row per run: parameters, seed, status, error, "
        "metrics, wall time) and a summary per axis value (DIR/summary.txt, summary.csv, summary.png). "
        "Finished runs are appended to DIR/rows.jsonl as they end: re-running the same command skips them "
        "(resume after Ctrl-C or a crash). A run that diverges or whose parameters are invalid is a row with "
        "its status and error, not the end of the sweep.",
        width=100,
    )
    epilog = (
        textwrap.fill(
            f"SWEEP is a sweep file or the name of a shipped sweep ({shipped}). Exit codes: 0 done, 2 bad "
            "input, 1 no run ended ok, 130 interrupted (Ctrl-C, SIGTERM, SIGHUP; finished rows kept). Ray is optional: pip install 'auv-mujoco[ray]'.",
            width=100,
        )
        + "\n\n"
        + SWEEP_FILE_EXAMPLE
    )
    s = subparsers.add_parser(
        "sweep",
        help="run a Monte Carlo campaign (a sweep file) on all local cores or a Ray cluster",
        description=description,
        epilog=epilog,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    s.add_argument("sweep", metavar="SWEEP", help="sweep file (.toml) or shipped sweep name")
    s.add_argument("--out", required=True, metavar="DIR", help="output folder (created; reused to resume)")
    s.add_argument(
        "--backend",
        metavar="NAME",
        default=None,
        help=f"where the runs go: {' or '.join(BACKENDS)} (default: the sweep's [sweep] backend, else local)",
    )
    s.add_argument(
        "--workers",
        type=int,
        metavar="N",
        default=None,
        help="parallel runs (default: every core for local; the cluster's CPUs for ray)",
    )
    s.add_argument(
        "--address",
        metavar="ADDR",
        default=None,
        help="Ray cluster address (ray.init(address=...), e.g. ray://head:10001 or auto); "
        "default: start a local Ray instance",
    )
    s.add_argument(
        "--keep-runs",
        action="store_true",
        help="also write each run's directory (trajectory.npz, metrics.json, scenario.toml) "
        "to DIR/runs/<run_id>/",
    )
    s.add_argument(
        "--record-failures",
        type=int,
        nargs="?",
        const=10,
        default=None,
        metavar="N",
        help="keep the run directory and Rerun recording of every run that diverged or broke a [checks] bound, "
        "at most N (default 10), in DIR/runs/<run_id>/; open one with: auv-mujoco replay DIR RUN_ID",
    )
    s.add_argument(
        "--duration",
        type=float,
        metavar="S",
        default=None,
        help="override simulation.duration_s of every run (seconds; changes the run ids)",
    )
    s.add_argument("--no-plot", action="store_true", help="do not draw summary.png")
    s.add_argument("--quiet", action="store_true", help="no progress bar and no summary table")
    s.set_defaults(func=cmd_sweep)
