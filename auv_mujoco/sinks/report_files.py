"""Reading the folder a report describes: its files (one-line ConfigError naming the file for every problem), what
kind of folder it is, whether it was left incomplete, and the lock its writer holds."""

from __future__ import annotations

import csv
import json
import re
import tomllib
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from auv_mujoco.errors import ConfigError
from auv_mujoco.sinks.run_dir import INCOMPLETE, try_lock

__all__ = ["REPORT_FILE", "default_path", "folder_kind", "folder_lock", "incomplete_note", "not_being_written",
           "read_bytes", "read_csv", "read_json", "read_jsonl", "read_text", "read_toml"]

REPORT_FILE = "report.html"
"""The report's default file, inside the folder it describes (no run directory, compare or sweep writes it)."""

SNIFF_LIMIT = 64 << 20
"""Largest text file read into the report (scenario.toml, metrics.json, summary.txt...), bytes."""


def read_bytes(path: Path) -> bytes:
    try:
        size = path.stat().st_size
        if size > SNIFF_LIMIT:
            raise ConfigError(f"{path}: {size} bytes, more than the {SNIFF_LIMIT >> 20} MiB a report reads")
        return path.read_bytes()
    except IsADirectoryError:
        raise ConfigError(f"{path}: is a folder, not a file") from None
    except OSError as e:
        raise ConfigError(f"{path}: cannot read: {e.strerror or e}") from None


def read_text(path: Path) -> str:
    try:
        return read_bytes(path).decode("utf-8")
    except UnicodeDecodeError as e:
        raise ConfigError(f"{path}: not UTF-8 text (byte {e.start})") from None


def read_json(path: Path) -> dict[str, Any]:
    try:
        data = json.loads(read_text(path))
    except json.JSONDecodeError as e:
        raise ConfigError(f"{path}: not valid JSON: {e.msg} (line {e.lineno}, column {e.colno})") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: not a JSON object")
    return data


def read_toml(path: Path) -> tuple[str, dict[str, Any]]:
    text = read_text(path)
    try:
        return text, tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{path}: not valid TOML: {e}") from None


# ---------------------------------------------------------------------------------------------- locks
@contextmanager
def not_being_written(lock: Path, folder: Path) -> Iterator[None]:
    """Hold ``lock`` (the lock a run or a sweep holds while it writes ``folder``) while the report is made, so a
    run that replaces the folder meanwhile cannot mix with it; a lock held by another process is refused. A
    folder without a lock file (or whose lock cannot be opened: a read-only folder) is read as it is."""
    if not lock.is_file():
        yield
        return
    try:
        f = try_lock(lock)
    except OSError:
        yield
        return
    if f is None:
        raise ConfigError(f"{folder}: another run is writing this folder; wait for it to finish")
    try:
        yield
    finally:
        if f is not True:
            f.close()


def folder_lock(path: Path, kind: str) -> Path:
    """The lock file of a folder of ``kind``: ``.lock`` inside a sweep folder, ``.<name>.lock`` beside a run
    or compare folder (docs/run-directory.md), the final folder's for a staging folder ``<name>.incomplete-<pid>``."""
    if kind == "sweep":
        return path / ".lock"
    staged = re.fullmatch(r"(.+)\.incomplete-\d+", path.name)  # a staging folder: its writer locks the final name
    return path.parent / f".{staged.group(1) if staged else path.name}.lock"


# ---------------------------------------------------------------------------------------------- kinds
def folder_kind(path: Path) -> str:
    """"run", "compare" or "sweep".

    Raises:
        ConfigError: no such folder, a file, or a folder that is none of the three (naming what is missing).
    """
    if not path.exists():
        raise ConfigError(f"{path}: no such folder")
    if not path.is_dir():
        raise ConfigError(f"{path}: is a file, not a run directory, a compare folder or a sweep folder")
    if (path / "comparison.json").exists():
        return "compare"
    if (path / "sweep.toml").exists() or (path / "rows.jsonl").exists():
        return "sweep"
    if (path / "metrics.json").exists():
        return "run"
    if any((path / f).exists() for f in ("trajectory.npz", "scenario.toml", INCOMPLETE)):
        why = incomplete_note(path)
        raise ConfigError(f"{path / 'metrics.json'}: missing: the run directory holds no summary"
                          + (f" ({why})" if why else ""))
    raise ConfigError(f"{path}: not a run directory, a compare folder or a sweep folder (no metrics.json, "
                      "comparison.json or sweep.toml)")


def default_path(path: Path) -> Path:
    """Where the report of ``path`` goes without ``--out``: ``path / REPORT_FILE``."""
    return Path(path) / REPORT_FILE


def incomplete_note(path: Path) -> str:
    """What says the folder is incomplete (its INCOMPLETE note, its staging-folder name), or ""."""
    notes = []
    marker = path / INCOMPLETE
    if marker.is_file():
        try:
            text = " ".join(read_text(marker).split())
        except ConfigError:
            text = ""
        notes.append(f"the folder is marked {INCOMPLETE}" + (f": {text[:400]}" if text else ""))
    if re.search(r"\.incomplete-\d+$", path.name):
        notes.append("it is a staging folder that was never swapped into place")
    return "; ".join(notes)


def read_jsonl(path: Path) -> list[dict[str, Any]]:
    out = []
    for line in read_text(path).splitlines():
        try:
            row = json.loads(line)
        except json.JSONDecodeError:
            continue  # a line cut short by a kill, as the sweep's own log reader skips it
        if isinstance(row, dict):
            out.append(row)
    return out


def read_csv(path: Path) -> tuple[list[str], list[list[str]]]:
    try:
        rows = list(csv.reader(read_text(path).splitlines()))
    except csv.Error as e:
        raise ConfigError(f"{path}: not valid CSV: {e}") from None
    if not rows:
        raise ConfigError(f"{path}: empty (no header)")
    return rows[0], rows[1:]
