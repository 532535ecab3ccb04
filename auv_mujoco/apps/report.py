"""``auv-mujoco report`` and ``check --report``: the HTML report of a folder, checked, gathered, written whole.

The data comes from :func:`auv_mujoco.sinks.report_data.gather`, the page from
:func:`auv_mujoco.sinks.report_html.render`; this module checks the output path and writes the file
(:func:`auv_mujoco.sinks.run_dir.write_file_atomic`: a reader sees the earlier report or the new one, never half).
"""

from __future__ import annotations

import time
from datetime import UTC, datetime
from pathlib import Path

from auv_mujoco import __version__
from auv_mujoco.errors import ConfigError
from auv_mujoco.sinks.report_data import default_path, folder_kind, gather
from auv_mujoco.sinks.report_html import render
from auv_mujoco.sinks.run_dir import RUN_DIR_WRITES, check_writable_file, guarded_output, write_file_atomic

__all__ = ["check_report_path", "write_report"]


def check_report_path(path: Path, option: str, folder: Path | None = None) -> None:
    """Refuse (ConfigError, naming ``option``) a report path that is a folder, cannot be written, or is one of
    the files of the folder the report describes (``--out DIR/metrics.json``)."""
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
