"""What ``auv-mujoco replay`` opens: a recording, a run directory's, or a sweep run's by its run id.

* ``replay FILE.rrd``: that file.
* ``replay RUN_DIR``: ``RUN_DIR/recording.rrd`` (the run directory of ``run``, ``check``, ``compare``).
* ``replay SWEEP_DIR RUN_ID`` (or ``--run-id``): ``SWEEP_DIR/runs/RUN_ID/recording.rrd``, written by
  ``sweep --record-failures`` for a run that diverged or broke a ``[checks]`` bound.

Every mistake is a :class:`~auv_mujoco.errors.ConfigError` with one line saying what is there instead.
This module does not import ``rerun``.
"""

from __future__ import annotations

import json
from pathlib import Path

from auv_mujoco.errors import ConfigError

__all__ = ["RECORDING", "recording_path"]

RECORDING = "recording.rrd"
_ROWS = "rows.jsonl"
_SHOWN = 5


def _recorded_runs(sweep_dir: Path) -> list[str]:
    runs = sweep_dir / "runs"
    return sorted(p.parent.name for p in runs.glob(f"*/{RECORDING}")) if runs.is_dir() else []


def _row(sweep_dir: Path, run_id: str) -> dict | None:
    found = None
    try:
        with (sweep_dir / _ROWS).open(encoding="utf-8") as f:
            for line in f:
                try:
                    row = json.loads(line)
                except json.JSONDecodeError:
                    continue
                if isinstance(row, dict) and row.get("run_id") == run_id:
                    found = row  # the last row of a run id wins, as in the sweep's log
    except OSError:
        return None
    return found


def _listing(ids: list[str]) -> str:
    if not ids:
        return "no run of this sweep was recorded (sweep --record-failures records failing runs)"
    more = f", ... ({len(ids)} in all)" if len(ids) > _SHOWN else ""
    return "recorded runs: " + ", ".join(ids[:_SHOWN]) + more


def recording_path(path: Path, run_id: str | None = None) -> Path:
    """The .rrd file that ``replay PATH [RUN_ID]`` opens.

    Raises:
        ConfigError: no such file or folder; a sweep folder without a run id; a run id that is not in
            the sweep, or that was not recorded (with the reason and the recorded ones).
    """
    path = Path(path)
    if run_id is None:
        if path.is_file():
            return path
        if (path / RECORDING).is_file():
            return path / RECORDING
        if path.is_dir() and (path / _ROWS).is_file():
            raise ConfigError(f"{path}: a sweep folder: give the run id to open ({_listing(_recorded_runs(path))})")
        if path.is_dir():
            raise ConfigError(f"{path}: no {RECORDING} in this folder")
        raise ConfigError(f"{path}: no such recording")
    if not path.is_dir() or not (path / _ROWS).is_file():
        raise ConfigError(f"{path}: not a sweep folder (no {_ROWS}): a run id needs the folder of a sweep")
    rrd = path / "runs" / run_id / RECORDING
    if rrd.is_file():
        return rrd
    row = _row(path, run_id)
    if row is None:
        raise ConfigError(f"{run_id}: no such run in {path} ({_listing(_recorded_runs(path))})")
    status = row.get("status")
    why = ("it diverged or broke a bound, but the --record-failures cap was reached" if row.get("failure")
           else f"its status is {status!r} and it broke no [checks] bound, or the sweep ran without "
                "--record-failures")
    raise ConfigError(f"{run_id}: run of {path} not recorded ({why})")
