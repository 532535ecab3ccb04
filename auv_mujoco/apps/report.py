"""``auv-mujoco report`` and ``check --report``: the HTML report of a folder, checked, gathered, written whole.

The data comes from :func:`auv_mujoco.sinks.report_data.gather`, the page from
:func:`auv_mujoco.sinks.report_html.render`; this module defines the subcommand, checks the output path and
writes the file (:func:`auv_mujoco.sinks.run_dir.write_file_atomic`: a reader sees the earlier report or the new
one, never half of one). It imports nothing heavy until the command runs, so ``report --help`` answers at once.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from auv_mujoco.errors import ConfigError

__all__ = ["check_report_path", "cmd_report", "register", "write_report"]


def check_report_path(path: Path, option: str, folder: Path | None = None) -> None:
    """Refuse (ConfigError, naming ``option``) a report path that is a folder, cannot be written, or is one of
    the files of the folder the report describes (``--out DIR/metrics.json``)."""
    from auv_mujoco.sinks.report_files import default_path
    from auv_mujoco.sinks.run_dir import RUN_DIR_WRITES, check_writable_file

    path = Path(path)
    if folder is not None:
        real, root = path.resolve(), Path(folder).resolve()
        if real.parent == root and (real.name in RUN_DIR_WRITES or (real.exists() and real.suffix != ".html")):
            raise ConfigError(f"{option} {path}: is a file of {folder} itself; choose another file "
                              f"(default {default_path(folder)})")
    check_writable_file(path, option)


def write_report(folder: Path | str, out: Path | str | None = None, *, option: str = "--out",
                 figures: bool = True) -> tuple[Path, float]:
    """Write the report of ``folder`` to ``out`` (default ``folder/report.html``).

    Returns:
        (the path written, the seconds it took).

    Raises:
        ConfigError: one line naming the path and the problem (the folder or a file in it, or the output).
    """
    from datetime import UTC, datetime

    from auv_mujoco import __version__
    from auv_mujoco.sinks.report_data import gather
    from auv_mujoco.sinks.report_files import default_path, folder_kind
    from auv_mujoco.sinks.report_html import render
    from auv_mujoco.sinks.run_dir import guarded_output, write_file_atomic

    t0 = time.perf_counter()
    folder = Path(folder)
    folder_kind(folder)  # a folder that is not one is named before the output is
    path = default_path(folder) if out is None else Path(out)
    check_report_path(path, option, folder)
    report = gather(folder, figures=figures)
    stamp = datetime.now(UTC).strftime("%Y-%m-%d %H:%M:%S UTC")
    page = render(report, generated=f"written by auv-mujoco {__version__} report at {stamp}")
    with guarded_output(f"{option} {path}"):
        write_file_atomic(path, page)
    return path, time.perf_counter() - t0


def cmd_report(args: argparse.Namespace) -> int:
    if args.report_out is not None and not args.report_out.strip():
        raise ConfigError("--out: the path is empty; name a file")
    path, took_s = write_report(Path(args.folder), None if args.report_out is None else Path(args.report_out),
                                figures=not args.no_figures)
    if not args.quiet:
        print(f"wrote {path} ({path.stat().st_size / 1e6:.2f} MB, {took_s:.1f} s)", flush=True)
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `report` subcommand to the auv-mujoco parser."""
    rep = subparsers.add_parser(
        "report", help="write one self-contained HTML report of a run, compare or sweep folder",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Write one HTML file that opens anywhere without a network (CSS inline, figures embedded as\n"
                    "PNG data, no script): for a run directory, its scenario.toml and key facts, metrics.json as\n"
                    "tables with units, the [checks] bounds with PASS/FAIL and the paper's figures drawn from\n"
                    "trajectory.npz; for a compare folder, every law's metrics and ratios, its figures and each\n"
                    "law's run; for a sweep folder, the sweep file, the status counts, summary.txt, the results\n"
                    "table and its figures. A run that did not end ok, or a folder left incomplete, says so at\n"
                    "the top.",
        epilog="examples:\n"
               "  auv-mujoco report runs/paper-pndsc                 # -> runs/paper-pndsc/report.html\n"
               "  auv-mujoco report runs/paper-compare --out compare.html\n"
               "  auv-mujoco check paper --report artifacts/paper.html   # in CI, also when a check fails\n\n"
               "exit codes: 0 written; 2 not such a folder, a missing or unreadable file in it, another run\n"
               "writing it, an output that is a folder or cannot be written (one line naming the path).")
    rep.add_argument("folder", metavar="DIR", help="a run directory, a compare folder or a sweep folder")
    rep.add_argument("--out", dest="report_out", metavar="PATH",
                     help="the HTML file to write (default: DIR/report.html; an existing one is replaced)")
    rep.add_argument("--no-figures", action="store_true",
                     help="do not draw a run's figures from trajectory.npz (faster; a folder's PNG files are "
                          "still embedded)")
    rep.add_argument("--quiet", action="store_true", help="print nothing")
    rep.set_defaults(func=cmd_report)
