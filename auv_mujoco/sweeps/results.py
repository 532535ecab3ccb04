"""A sweep's output folder: the row log, the results table (Parquet and CSV) and the summary.

    DIR/rows.jsonl       one JSON object per finished run, appended and flushed as each run ends (the
                         resume log: a re-run skips the run ids found here)
    DIR/results.parquet  the results table, one row per run of the sweep, in sweep order
    DIR/results.csv      the same table (arrays as JSON text, an undefined metric as an empty cell)
    DIR/summary.txt      per axis value, the distribution of the key metrics (what the command prints)
    DIR/summary.csv      the same in long form: axis, value, split, metric, n, mean, std, min, q25, ...
    DIR/summary.png      box plots of the key metrics per axis value
    DIR/pairs.txt        with [sweep] pair: per claim (pair metric) the fraction of pairs won, the ratio's
                         median and spread, which axes move it most (auv_mujoco.studies.pairs); also in summary.txt
    DIR/pairs.csv        the same in long form; DIR/pairs.png: the ratios' distributions per axis value
    DIR/sweep.toml       a copy of the sweep file
    DIR/runs/<run_id>/   with --keep-runs: each run's directory (trajectory.npz, metrics.json, scenario.toml)
                         (with --record-failures N: also recording.rrd, for the first N runs that diverged
                         or broke a [checks] bound; their rows name it in "recorded" and "failure")

Columns of the results table: run_id, index, one per axis (its name; arrays and tables as JSON text), a
``<name>_label`` column for an axis with labels, seed, status ("ok", "diverged", "failed", "error"),
error (one line), the sweep's metrics (SI units as in metrics.json; null where undefined) and wall_time_s
(the whole run: build, simulate, summarise, s). With ``[sweep] pair``: also pair_id (before seed: the run id of
the pair's reference run) and ``<metric>_ratio`` per pair metric (the run's value over its reference's).
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import os
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from auv_mujoco.sinks.run_dir import naming
from auv_mujoco.sweeps.drawing import Drawings
from auv_mujoco.sweeps.spec import RunSpec, Sweep

__all__ = [
    "FailureKeeper",
    "RowLog",
    "failures_text",
    "kept_failures",
    "results_table",
    "summarise",
    "write_summary",
    "write_table",
]

ROWS_FILE = "rows.jsonl"


# ---------------------------------------------------------------------------------------------- row log
class RowLog:
    """The append-only log of finished runs (``rows.jsonl``); the last row of a run id wins."""

    def __init__(self, out_dir: Path) -> None:
        self.path = Path(out_dir) / ROWS_FILE
        self._file: io.TextIOBase | None = None

    def read(self) -> dict[str, dict[str, Any]]:
        """run_id -> row; a line cut short by a kill is ignored."""
        rows: dict[str, dict[str, Any]] = {}
        if not self.path.is_file():
            return rows
        with self.path.open(encoding="utf-8") as f:
            for line in f:
                try:
                    row = json.loads(line)
                except json.JSONDecodeError:
                    continue
                if isinstance(row, dict) and isinstance(row.get("run_id"), str):
                    rows[row["run_id"]] = row
        return rows

    def append(self, row: dict[str, Any]) -> None:
        """Append ``row`` and sync it; an OSError names rows.jsonl (a full disk's write() names no file)."""
        with naming(self.path):
            self._append(row)

    def _append(self, row: dict[str, Any]) -> None:
        if self._file is None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            cut = self.path.is_file() and self.path.stat().st_size > 0 and not self._ends_with_newline()
            self._file = self.path.open("a", encoding="utf-8")
            if cut:  # the previous sweep was killed mid-line
                self._file.write("\n")
        self._file.write(json.dumps(row, sort_keys=True, allow_nan=False, default=_json_default) + "\n")
        self._file.flush()
        with contextlib.suppress(OSError):
            os.fsync(self._file.fileno())

    def _ends_with_newline(self) -> bool:
        with self.path.open("rb") as f:
            f.seek(-1, os.SEEK_END)
            return f.read(1) == b"\n"

    def close(self) -> None:
        if self._file is not None:
            f, self._file = self._file, None
            with naming(self.path):
                f.close()


def _json_default(x: Any) -> Any:
    if hasattr(x, "item"):
        return x.item()
    return str(x)


# ---------------------------------------------------------------------------------------------- table
def _param_kind(values: Iterable[Any]) -> str:
    vals = list(values)
    if all(isinstance(v, bool) for v in vals):
        return "bool"
    if all(isinstance(v, int) and not isinstance(v, bool) for v in vals):
        return "int"
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals):
        return "float"
    if all(isinstance(v, str) for v in vals):
        return "str"
    return "json"


def _param_cell(v: Any, kind: str) -> Any:
    if kind == "float":
        return float(v)
    if kind == "json":
        return json.dumps(v)
    return v


def results_table(
    sweep: Sweep, runs: Sequence[RunSpec], rows: dict[str, dict[str, Any]]
) -> tuple[list[str], dict[str, str], list[dict[str, Any]]]:
    """The table of the runs that have a row, in sweep order.

    Returns:
        (columns, kinds, records): kinds maps a column to "int", "float", "bool", "str" or "json".
    """
    kinds: dict[str, str] = {"run_id": "str", "index": "int"}
    columns = ["run_id", "index"]
    for ax in sweep.axes:
        kinds[ax.name] = _param_kind(ax.values)
        columns.append(ax.name)
        if ax.labels is not None:
            kinds[f"{ax.name}_label"] = "str"
            columns.append(f"{ax.name}_label")
    for c, k in (("seed", "int"), ("status", "str"), ("error", "str")):
        kinds[c] = k
        columns.append(c)
    for m in sweep.metrics:
        kinds[m] = "float"
        columns.append(m)
    kinds["wall_time_s"] = "float"
    columns.append("wall_time_s")
    records = []
    for run in runs:
        row = rows.get(run.run_id)
        if row is None:
            continue
        rec: dict[str, Any] = {"run_id": run.run_id, "index": run.index}
        for ax in sweep.axes:
            rec[ax.name] = _param_cell(run.params[ax.name], kinds[ax.name])
            if ax.labels is not None:
                rec[f"{ax.name}_label"] = run.labels[ax.name]
        rec["seed"], rec["status"], rec["error"] = row.get("seed"), row.get("status"), row.get("error")
        metrics = row.get("metrics") or {}
        for m in sweep.metrics:
            v = metrics.get(m)
            rec[m] = float(v) if isinstance(v, (int, float)) and math.isfinite(v) else None
        wall = row.get("wall_time_s")
        rec["wall_time_s"] = float(wall) if isinstance(wall, (int, float)) else None
        records.append(rec)
    from auv_mujoco.studies.pairs import add_ratios

    add_ratios(sweep, list(runs), records, columns, kinds)
    return columns, kinds, records


def write_table(
    out_dir: Path, columns: list[str], kinds: dict[str, str], records: list[dict[str, Any]]
) -> list[Path]:
    """results.parquet and results.csv (each written to a temporary file, then renamed into place)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    types = {
        "int": pa.int64(),
        "float": pa.float64(),
        "bool": pa.bool_(),
        "str": pa.string(),
        "json": pa.string(),
    }
    schema = pa.schema([(c, types[kinds[c]]) for c in columns])
    table = pa.Table.from_pydict({c: [r[c] for r in records] for c in columns}, schema=schema)
    out_dir = Path(out_dir)
    parquet = out_dir / "results.parquet"
    tmp = parquet.with_suffix(".parquet.tmp")
    pq.write_table(table, tmp)
    os.replace(tmp, parquet)
    csv_path = out_dir / "results.csv"
    tmp = csv_path.with_suffix(".csv.tmp")
    with tmp.open("w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(columns)
        for r in records:
            w.writerow([_csv_cell(r[c]) for c in columns])
    os.replace(tmp, csv_path)
    return [parquet, csv_path]


def _csv_cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    return str(v)


# ---------------------------------------------------------------------------------------------- summary
def five_numbers(xs: Any) -> dict[str, float]:
    """min, q25, median, q75, max of the values (numpy's default linear quantiles)."""
    import numpy as np

    q = np.quantile(np.asarray(xs, dtype=float), [0.0, 0.25, 0.5, 0.75, 1.0])
    return dict(zip(("min", "q25", "median", "q75", "max"), map(float, q), strict=True))


def _quantiles(xs: list[float]) -> dict[str, float]:
    import numpy as np

    a = np.asarray(xs, dtype=float)
    return {"mean": float(a.mean()), "std": float(a.std(ddof=1)) if a.size > 1 else 0.0, **five_numbers(a)}


def _summary_axes(sweep: Sweep) -> tuple[list[Any], Any]:
    """The axes the summary groups by, and the split axis (or None).

    The split axis is not grouped by itself unless it is the only axis to summarise.
    """
    split = sweep.axis(sweep.split_by) if sweep.split_by else None
    axes = [ax for ax in sweep.axes if ax.summary and (split is None or ax.name != split.name)]
    if not axes and split is not None:
        return [split], None
    return axes, split


def summarise(sweep: Sweep, records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per summarised axis and value (and split value), the run counts and each key metric's distribution.

    Only "ok" runs enter the distributions; a metric that is undefined in a run (never settled) is left out
    of that metric's n.

    Returns:
        One dict per group: axis, value (its label), split (label or None), runs, ok, diverged, failed,
        and metrics -> {n, mean, std, min, q25, median, q75, max} (absent when n = 0).
    """
    axes, split = _summary_axes(sweep)
    out = []
    for ax in axes:
        split_values: list[int | None] = list(range(len(split.values))) if split is not None else [None]
        for i in range(len(ax.values)):
            for j in split_values:
                group = [r for r in records if _match(r, ax, i) and (split is None or _match(r, split, j))]
                entry: dict[str, Any] = {
                    "axis": ax.name,
                    "value": ax.label(i),
                    "split": None if split is None or j is None else split.label(j),
                    "runs": len(group),
                    **{
                        s: sum(r["status"] == s for r in group) for s in ("ok", "diverged", "failed", "error")
                    },
                    "metrics": {},
                }
                for m in sweep.summary_metrics:
                    xs = [r[m] for r in group if r["status"] == "ok" and r[m] is not None]
                    if xs:
                        entry["metrics"][m] = {"n": len(xs), **_quantiles(xs)}
                out.append(entry)
    return out


def axis_cell(ax: Any, i: int) -> Any:
    """Value i of the axis as the results table stores it."""
    return _param_cell(ax.values[i], _param_kind(ax.values))


def _match(rec: dict[str, Any], ax: Any, i: int) -> bool:
    """Whether a table record has value i of the axis (compared as the table stores it)."""
    return rec[ax.name] == axis_cell(ax, i)


def _g(x: float) -> str:
    return f"{x:.4g}"


def summary_text(sweep: Sweep, groups: list[dict[str, Any]]) -> str:
    """The summary as a plain-text table: median [q25, q75] of each key metric over the ok runs."""
    if not groups:
        return "no axis to summarise (every axis has summary = false)"
    metrics = list(sweep.summary_metrics)
    has_split = any(g["split"] is not None for g in groups)
    # run statuses: "invalid" is status "failed" (a combination the scenario refuses), not a failed [checks] bound
    head = ["axis", "value"] + (["split"] if has_split else []) + ["runs", "ok", "div", "invalid", "error"]
    rows = []
    for g in groups:
        cells = [g["axis"], g["value"]] + ([g["split"]] if has_split else [])
        cells += [str(g["runs"]), str(g["ok"]), str(g["diverged"]), str(g["failed"]), str(g["error"])]
        for m in metrics:
            s = g["metrics"].get(m)
            cells.append("n/a" if s is None else f"{_g(s['median'])} [{_g(s['q25'])}, {_g(s['q75'])}]")
        rows.append(cells)
    head += [f"{m} median [q25, q75]" for m in metrics]
    widths = [max(len(head[c]), *(len(r[c]) for r in rows)) for c in range(len(head))]
    lines = ["  ".join(h.ljust(w) for h, w in zip(head, widths, strict=True))]
    last_axis = None
    for g, r in zip(groups, rows, strict=True):
        if last_axis is not None and g["axis"] != last_axis:
            lines.append("")
        last_axis = g["axis"]
        lines.append("  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)))
    return "\n".join(line.rstrip() for line in lines)


def write_summary(
    out_dir: Path, sweep: Sweep, records: list[dict[str, Any]], *, plot: bool = True, drawings: Drawings | None = None
) -> tuple[str, list[Path]]:
    """summary.txt, summary.csv and (plot) summary.png, and the studies' files; returns the text and the files
    written. The figures are drawn at the end, side by side, by ``drawings`` (default: made here)."""
    out_dir = Path(out_dir)
    groups = summarise(sweep, records)
    text = summary_text(sweep, groups)
    (out_dir / "summary.txt").write_text(text + "\n", encoding="utf-8")
    files = [out_dir / "summary.txt", out_dir / "summary.csv"]
    with (out_dir / "summary.csv").open("w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        stats = ("n", "mean", "std", "min", "q25", "median", "q75", "max")
        w.writerow(["axis", "value", "split", "runs", "ok", "diverged", "failed", "error", "metric", *stats])
        for g in groups:
            for m in sweep.summary_metrics:
                s = g["metrics"].get(m, {})
                w.writerow(
                    [
                        g["axis"],
                        g["value"],
                        g["split"] or "",
                        g["runs"],
                        g["ok"],
                        g["diverged"],
                        g["failed"],
                        g["error"],
                        m,
                        *(_csv_cell(s.get(k, 0 if k == "n" else None)) for k in stats),
                    ]
                )
    from auv_mujoco.studies.pairs import write_pairs

    drawings = drawings if drawings is not None else Drawings()
    if plot and groups:
        files.append(drawings.add(_box_plots, out_dir / "summary.png", sweep, records))
    ptext, pfiles = write_pairs(out_dir, sweep, records, plot=plot, drawings=drawings)
    if ptext:
        text += "\n\n" + ptext
        (out_dir / "summary.txt").write_text(text + "\n", encoding="utf-8")
    files += pfiles
    if sweep.figure is not None:
        from auv_mujoco.studies import FIGURES

        mtext, mfiles = FIGURES[sweep.figure](out_dir, sweep, records, plot=plot, drawings=drawings)
        text += "\n\n" + mtext
        (out_dir / "summary.txt").write_text(text + "\n", encoding="utf-8")
        files += mfiles
    drawings.draw()
    return text, files


def _box_plots(path: Path, sweep: Sweep, records: list[dict[str, Any]]) -> Path:
    """One panel per (key metric, summarised axis): a box per axis value (per split value side by side)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from auv_mujoco.sweeps.drawing import save_figure

    axes, split = _summary_axes(sweep)
    metrics = list(sweep.summary_metrics)
    nrow, ncol = len(metrics), len(axes)
    fig, grid = plt.subplots(nrow, ncol, figsize=(max(4.0, 3.6 * ncol), 2.8 * nrow + 0.6), squeeze=False)
    nsplit = len(split.values) if split is not None else 1
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    ok = [r for r in records if r["status"] == "ok"]

    def index_of(ax: Any) -> list[set[int]]:  # the value indices of the axis each ok record has (as _match)
        cells = [axis_cell(ax, v) for v in range(len(ax.values))]
        return [{v for v, c in enumerate(cells) if r[ax.name] == c} for r in ok]

    split_at = index_of(split) if split is not None else [{0}] * len(ok)
    for j, ax in enumerate(axes):
        at = index_of(ax)
        for i, m in enumerate(metrics):
            p = grid[i][j]
            width = 0.8 / nsplit
            for k in range(nsplit):
                data, pos = [], []
                for v in range(len(ax.values)):
                    xs = [r[m] for r, a, b in zip(ok, at, split_at, strict=True)
                          if v in a and k in b and r[m] is not None]
                    data.append(xs if xs else [math.nan])
                    pos.append(v + (k - (nsplit - 1) / 2) * width)
                bp = p.boxplot(
                    data, positions=pos, widths=width * 0.85, patch_artist=True, manage_ticks=False
                )
                for box in bp["boxes"]:
                    box.set_facecolor(colours[k % len(colours)])
                    box.set_alpha(0.6)
                if split is not None and i == 0 and j == 0:
                    p.plot([], [], color=colours[k % len(colours)], lw=6, alpha=0.6, label=split.label(k))
            p.set_xticks(range(len(ax.values)), [ax.label(v) for v in range(len(ax.values))])
            p.set_xlim(-0.6, len(ax.values) - 0.4)
            if i == nrow - 1:
                p.set_xlabel(ax.name)
            if j == 0:
                p.set_ylabel(m)
            p.grid(True, axis="y", alpha=0.3)
    if split is not None:
        grid[0][0].legend(title=split.name, fontsize="small")
    fig.suptitle(f"sweep {sweep.name}: {len(ok)} ok runs of {len(records)}")
    return save_figure(fig, path, dpi=110)


# ---------------------------------------------------------------------------------------------- failures
FAILURES_DIR = "runs"
"""Where recorded failures go: ``DIR/runs/<run_id>/`` (with recording.rrd), beside --keep-runs' folders."""


class FailureKeeper:
    """The cap of ``sweep --record-failures N``: at most N failing runs keep their directory and recording.

    Failures kept by an earlier (resumed) invocation count. Workers record every failure they meet while the
    cap is not reached; a failure that finishes after the cap was reached (it was already in flight) has its
    recording removed (and its directory, unless --keep-runs keeps every directory).

    Args:
        out_dir: the sweep's output folder. cap: N (>= 1). keep_runs: --keep-runs is on.
        rows: the rows already in the folder's log.
    """

    def __init__(self, out_dir: Path, cap: int, keep_runs: bool, rows: dict[str, dict[str, Any]]) -> None:
        self.out_dir, self.cap, self.keep_runs = Path(out_dir), int(cap), keep_runs
        self.kept = sum(1 for r in rows.values() if r.get("recorded"))

    def failure_dir(self, run_id: str) -> str | None:
        """The task's ``failure_dir``: where a failure of this run would be recorded (None once full)."""
        return str(self.out_dir / FAILURES_DIR / run_id) if self.kept < self.cap else None

    def admit(self, row: dict[str, Any]) -> bool:
        """Count a finished row; drop its recording if it came past the cap. True while there is room left."""
        if row.get("recorded"):
            if self.kept < self.cap:
                self.kept += 1
            else:
                import shutil

                where = Path(row["recorded"])
                if self.keep_runs:
                    (where / "recording.rrd").unlink(missing_ok=True)
                else:
                    shutil.rmtree(where, ignore_errors=True)
                row["recorded"] = None
        return self.kept < self.cap


def kept_failures(rows: dict[str, dict[str, Any]], runs: Sequence[RunSpec]) -> list[tuple[str, str]]:
    """(run_id, why) of every run whose recording was kept, in sweep order."""
    return [(r.run_id, rows[r.run_id].get("failure") or "failed") for r in runs
            if rows.get(r.run_id, {}).get("recorded")]


def failures_text(out_dir: Path, kept: list[tuple[str, str]], cap: int | None) -> str:
    """The summary's section naming the recorded failures and how to open one."""
    if cap is None:
        return ""
    if not kept:
        return "recorded failures: none (no run diverged or broke a [checks] bound)"
    lines = [(f"recorded failures: runs that diverged or broke a [checks] bound ({len(kept)}, at most {cap}; open "
              f"one with: auv-mujoco replay {out_dir} RUN_ID [--web]):")]
    lines += [f"  {run_id}  {why}" for run_id, why in kept]
    return "\n".join(lines)
