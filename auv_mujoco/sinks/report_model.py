"""What a report holds, as plain data: tables of cells, figures as PNG bytes, sections, the verdict
(:mod:`auv_mujoco.sinks.report_data` fills them, :mod:`auv_mujoco.sinks.report_html` writes them out)."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from typing import Any

__all__ = ["Cell", "Figure", "Report", "Section", "Table", "fmt", "value_cell"]


# ---------------------------------------------------------------------------------------------- the data
@dataclass(frozen=True)
class Cell:
    """One table cell: the text shown and, for a value read from a file, that value as JSON (``raw``)."""

    text: str
    raw: str | None = None
    key: str | None = None
    """What the cell holds (a metrics.json key, a check's name), for a reader of the page."""


@dataclass(frozen=True)
class Table:
    title: str
    header: tuple[str, ...]
    rows: tuple[tuple[Cell, ...], ...]
    row_keys: tuple[str, ...] = ()
    """Per row, what it is (a law's name, a check's name), or empty."""
    row_marks: tuple[str, ...] = ()
    """Per row, "pass", "fail" or "", shown as the row's colour."""
    note: str = ""
    kind: str = ""
    """What the table is ("metrics", "checks", "laws", "ratios", "results", ...), for a reader of the page."""


@dataclass(frozen=True)
class Figure:
    title: str
    png: bytes
    source: str
    """Where it comes from: the file it was read from, or "drawn from <file>"."""


@dataclass(frozen=True)
class Section:
    title: str
    facts: tuple[tuple[str, str], ...] = ()
    notes: tuple[str, ...] = ()
    """Warnings shown at the top of the section (incomplete, not ok, a figure that could not be drawn)."""
    tables: tuple[Table, ...] = ()
    texts: tuple[tuple[str, str], ...] = ()
    """(title, text) shown as preformatted text (scenario.toml, summary.txt)."""
    figures: tuple[Figure, ...] = ()
    anchor: str = ""


@dataclass(frozen=True)
class Report:
    title: str
    kind: str
    """"run", "compare" or "sweep"."""
    folder: str
    verdict: str
    """One line: the status and the checks' result."""
    verdict_ok: bool
    notes: tuple[str, ...] = ()
    sections: tuple[Section, ...] = field(default_factory=tuple)


def fmt(v: Any) -> str:
    """A value as the report shows it: numbers to 6 significant digits, null as n/a."""
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "n/a"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, (dict, list)):
        return json.dumps(v)
    return str(v)


def value_cell(v: Any, key: str | None = None) -> Cell:
    return Cell(fmt(v), json.dumps(v, allow_nan=False) if _jsonable(v) else None, key)


def _jsonable(v: Any) -> bool:
    try:
        json.dumps(v, allow_nan=False)
    except (TypeError, ValueError):
        return False
    return True


