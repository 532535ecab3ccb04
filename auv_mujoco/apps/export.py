"""`auv-mujoco export RUN_DIR --mcap PATH`: a run directory as an MCAP file of ROS 2 messages (docs/mcap.md).

This module is imported to build the parser; the export itself (numpy, the ``mcap`` library) is imported when
the command runs. Without the optional ``mcap`` libraries the command says how to install them (exit 2).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

HELP = "write a run directory as an MCAP file of ROS 2 messages (Foxglove, ros2 bag)"

INSTALL_HINT = "pip install 'auv-mujoco[ros]'"


def _missing_library() -> str | None:
    """The name of the optional library the export writes with (``mcap``) if it cannot be imported, else None.
    (``mcap-ros2-support``, the extra's other half, reads the files back in Python; the export encodes the
    messages itself: :mod:`auv_mujoco.sinks.cdr`.)"""
    try:
        import mcap.writer  # noqa: F401
    except ImportError:
        return "mcap"
    return None


def cmd_export(args: argparse.Namespace) -> int:
    from auv_mujoco.errors import ConfigError

    if args.mcap is None:
        raise ConfigError("export: name the output with --mcap PATH")
    if not args.mcap.strip():
        raise ConfigError("--mcap: the path is empty; name a file")
    missing = _missing_library()
    if missing is not None:
        raise ConfigError(f"export --mcap needs the '{missing}' library: {INSTALL_HINT}")
    from auv_mujoco.apps.signals import signals_as_interrupt
    from auv_mujoco.sinks.mcap_export import export_mcap

    progress = None if args.quiet else _SampleProgress()
    with signals_as_interrupt():  # SIGTERM and SIGHUP as Ctrl-C: the temporary file is removed, exit 130
        summary = export_mcap(Path(args.run_dir), Path(args.mcap), every=args.every, overwrite=args.overwrite,
                              progress=progress)
    if not args.quiet:
        print(f"wrote {summary.path}: {summary.n_messages} messages on {summary.n_channels} topics, "
              f"{summary.n_samples} samples, {summary.size_bytes / 1e6:.1f} MB in {summary.wall_s:.1f} s")
    return 0


class _SampleProgress:
    """The export's progress on stderr: samples written, rate and time left (one line per 10 % off a terminal)."""

    def __init__(self) -> None:
        self._decile = -1

    def __call__(self, done: int, total: int, wall_s: float) -> None:
        frac = done / total if total else 1.0
        rate = done / wall_s if wall_s > 0 else 0.0
        left = (total - done) / rate if rate > 0 else float("nan")
        text = f"export [{'#' * int(24 * frac):-<24}] {done}/{total} samples  {rate:8.0f} samples/s  ETA {left:5.0f} s"
        if sys.stderr.isatty():
            sys.stderr.write("\r" + text + ("\n" if done >= total else ""))
        elif int(frac * 10) != self._decile:
            self._decile = int(frac * 10)
            sys.stderr.write(text + "\n")
        sys.stderr.flush()


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `export` subcommand to the auv-mujoco parser."""
    e = subparsers.add_parser(
        "export", help=HELP,
        description="Write a run directory as one MCAP file of ROS 2 messages (ROS 2 Jazzy definitions, "
                    "stored in the file): per vehicle geometry_msgs/PoseStamped and nav_msgs/Odometry, per "
                    "follower the applied wrench (geometry_msgs/WrenchStamped), the leaders, the hull and the "
                    "followers as visualization_msgs/MarkerArray, the body frames on /tf, and the run's events as "
                    "rcl_interfaces/Log on "
                    "/rosout. Stamps are the simulation time (t = 0 at the Unix epoch); poses are in the ENU "
                    "frame 'map', twists and wrenches in each vehicle's FLU frame '<name>/base_link'. Open it "
                    "in Foxglove, or with 'ros2 bag play' (MCAP storage plugin). Needs the optional "
                    f"libraries: {INSTALL_HINT}.",
        epilog="Exit codes: 0 written, 2 bad input (not a run directory, unreadable files, an output that is a "
               "folder, unwritable or already there without --overwrite, the libraries missing), 130 Ctrl-C, SIGTERM "
               "or SIGHUP (nothing is left under PATH, an earlier file there is kept).")
    e.add_argument("run_dir", metavar="RUN_DIR", help="a run directory (trajectory.npz, metrics.json)")
    e.add_argument("--mcap", metavar="PATH", help="the MCAP file to write (required)")
    e.add_argument("--every", type=int, default=1, metavar="N",
                   help="keep one recorded sample in N (default 1: every sample of trajectory.npz)")
    e.add_argument("--overwrite", action="store_true", help="replace an existing PATH (once the new file is whole)")
    e.add_argument("--quiet", action="store_true", help="no progress line and no summary")
    e.set_defaults(func=cmd_export)
