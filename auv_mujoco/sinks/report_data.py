"""What ``auv-mujoco report`` shows of a folder, gathered from its files alone, as plain data
(:class:`Report`) that :mod:`auv_mujoco.sinks.report_html` writes out.

Three kinds of folder (docs/run-directory.md, docs/cli.md, docs/sweeps.md):

* a **run directory** (``run``, ``check``, one law of ``compare``, a sweep's kept run): its scenario.toml, the
  key facts, metrics.json as tables with units, the ``[checks]`` bounds of scenario.toml with PASS/FAIL
  (:func:`auv_mujoco.analysis.summary.evaluate_checks`, what ``check`` prints), and the paper's figures drawn
  from trajectory.npz (:func:`auv_mujoco.sinks.figures.compare_figures` with that one law);
* a **compare folder** (holds comparison.json): one row per law of the metrics and of the ratios to the
  reference, the figures ``compare`` drew (drawn from the laws' trajectory.npz when it drew none), and each
  law's run directory as above without its figures;
* a **sweep folder** (holds sweep.toml or rows.jsonl): the sweep file, the status counts, summary.txt (and
  pairs.txt, margins.txt), the results table (results.csv) and the figures the sweep drew (its PNG files).

No scenario is loaded and no law imported: the report reads TOML, JSON, CSV, NPZ and PNG files, so it also
describes a run of a law whose code is not at hand. A folder that is still written, or was left incomplete
(its INCOMPLETE note, a ``.incomplete-<pid>`` name, a status other than ok, a sweep without its table), says so
at the top of the report. Every problem reading the folder is a ConfigError naming the file.
"""

from __future__ import annotations

import csv
import json
import math
import re
import tempfile
import tomllib
import zipfile
import zlib
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from auv_mujoco.errors import ConfigError
from auv_mujoco.sinks.run_dir import INCOMPLETE, TRAJECTORY_KEYS, try_lock

__all__ = ["REPORT_FILE", "Figure", "Report", "Section", "Table", "default_path", "gather"]

REPORT_FILE = "report.html"
"""The report's default file, inside the folder it describes (no run directory, compare or sweep writes it)."""

MAX_SWEEP_ROWS = 500
"""Rows of a sweep's results table shown in the report (the rest are counted; results.csv holds them all)."""

MAX_LIST_ROWS = 200
"""Rows shown of a list in metrics.json (network.edges: one per edge, 2000 for the swarm)."""

SNIFF_LIMIT = 64 << 20
"""Largest text file read into the report (scenario.toml, metrics.json, summary.txt...), bytes."""

METRICS: dict[str, tuple[str, str]] = {
    "scenario": ("scenario", ""),
    "controller": ("law (controller.kind)", ""),
    "seed": ("seed", ""),
    "status": ("status", ""),
    "error": ("error", ""),
    "duration_s": ("duration asked", "s"),
    "simulated_s": ("simulated time", "s"),
    "steps": ("control steps", "count"),
    "samples": ("recorded samples", "count"),
    "wall_time_s": ("wall time", "s"),
    "real_time_factor": ("real-time factor", "x"),
    "n_followers": ("followers", "count"),
    "n_leaders": ("leaders", "count"),
    "z1_norm_initial": ("||z1(0)||", "m, rad"),
    "settle_fraction": ("settle fraction of ||z1(0)||", "1"),
    "settle_time_s": ("settle time", "s"),
    "max_hull_distance_m": ("max hull distance after settling", "m"),
    "max_hull_distance_after_transient_m": ("max hull distance after transient", "m"),
    "all_inside_fraction": ("time with every follower inside", "1"),
    "max_target_error_m": ("max target error after settling", "m"),
    "max_z1_norm": ("max ||z1||, steady state", "m, rad"),
    "tau_peak_N": ("peak ||tau||", "N, N m"),
    "tau_l2": ("L2 norm of ||tau||", "N s^0.5"),
    "w_hat_dot_l2": ("L2 norm of What_dot", "N s^-0.5"),
    "transient_s": ("transient window", "s"),
    "oscillation_band_N": ("oscillation band", "N"),
    "tau_tv_transient": ("total variation of ||tau||, transient", "N"),
    "tau_turns_transient": ("reversals of ||tau||, transient", "count"),
    "f_rms_transient": ("RMS f, transient", "N, N m"),
    "f_rms_error_transient": ("RMS f_hat - f, transient", "N, N m"),
    "f_rms_after_transient": ("RMS f, after transient", "N, N m"),
    "f_rms_error_after_transient": ("RMS f_hat - f, after transient", "N, N m"),
    "thrust_saturation_fraction": ("thruster saturation fraction", "1"),
    "thrust_energy_J": ("thrust energy", "J"),
    "thrust_peak_N": ("peak thrust", "N"),
    "tau_cmd_peak_N": ("peak ||tau_cmd|| (the law's command)", "N, N m"),
    "tau_cmd_l2": ("L2 norm of ||tau_cmd||", "N s^0.5"),
}
"""metrics.json's keys: label and unit (docs/run-directory.md "Metrics"); another key is shown under its own
name with the unit its suffix names (:func:`unit_of`)."""

COMPARE_COLUMNS = ("status", "settle_time_s", "max_hull_distance_m", "max_target_error_m", "max_z1_norm",
                   "all_inside_fraction", "tau_peak_N", "tau_l2", "w_hat_dot_l2", "f_rms_error_transient",
                   "thrust_saturation_fraction", "thrust_energy_J", "wall_time_s")
"""The metrics of a compare folder's table, one row per law (a thruster column only when some law has it)."""

_SUFFIX_UNITS = (("_mps", "m/s"), ("_rad", "rad"), ("_s", "s"), ("_m", "m"), ("_N", "N"), ("_J", "J"),
                 ("_fraction", "1"))


def unit_of(key: str) -> str:
    """The unit of a metrics.json key: :data:`METRICS`' when listed, else the one its suffix names, else ""."""
    if key in METRICS:
        return METRICS[key][1]
    leaf = key.rsplit(".", 1)[-1]
    return next((u for s, u in _SUFFIX_UNITS if leaf.endswith(s)), "")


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


# ---------------------------------------------------------------------------------------------- reading
def _read_bytes(path: Path) -> bytes:
    try:
        size = path.stat().st_size
        if size > SNIFF_LIMIT:
            raise ConfigError(f"{path}: {size} bytes, more than the {SNIFF_LIMIT >> 20} MiB a report reads")
        return path.read_bytes()
    except IsADirectoryError:
        raise ConfigError(f"{path}: is a folder, not a file") from None
    except OSError as e:
        raise ConfigError(f"{path}: cannot read: {e.strerror or e}") from None


def _read_text(path: Path) -> str:
    try:
        return _read_bytes(path).decode("utf-8")
    except UnicodeDecodeError as e:
        raise ConfigError(f"{path}: not UTF-8 text (byte {e.start})") from None


def _read_json(path: Path) -> dict[str, Any]:
    try:
        data = json.loads(_read_text(path))
    except json.JSONDecodeError as e:
        raise ConfigError(f"{path}: not valid JSON: {e.msg} (line {e.lineno}, column {e.colno})") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: not a JSON object")
    return data


def _read_toml(path: Path) -> tuple[str, dict[str, Any]]:
    text = _read_text(path)
    try:
        return text, tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{path}: not valid TOML: {e}") from None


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


def _cell(v: Any, key: str | None = None) -> Cell:
    return Cell(fmt(v), json.dumps(v, allow_nan=False) if _jsonable(v) else None, key)


def _jsonable(v: Any) -> bool:
    try:
        json.dumps(v, allow_nan=False)
    except (TypeError, ValueError):
        return False
    return True


def _records(v: Any) -> bool:
    """Whether ``v`` is a non-empty list of JSON objects (a table's rows)."""
    return isinstance(v, list) and bool(v) and all(isinstance(x, Mapping) for x in v)


def _flatten(d: Mapping[str, Any], prefix: str = "") -> Iterator[tuple[str, Any]]:
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            yield from _flatten(v, key + ".")
        else:
            yield key, v


# ---------------------------------------------------------------------------------------------- locks
@contextmanager
def _not_being_written(lock: Path, folder: Path) -> Iterator[None]:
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
        why = _incomplete_note(path)
        raise ConfigError(f"{path / 'metrics.json'}: missing: the run directory holds no summary"
                          + (f" ({why})" if why else ""))
    raise ConfigError(f"{path}: not a run directory, a compare folder or a sweep folder (no metrics.json, "
                      "comparison.json or sweep.toml)")


def default_path(path: Path) -> Path:
    """Where the report of ``path`` goes without ``--out``: ``path / REPORT_FILE``."""
    return Path(path) / REPORT_FILE


def _incomplete_note(path: Path) -> str:
    """What says the folder is incomplete (its INCOMPLETE note, its staging-folder name), or ""."""
    notes = []
    marker = path / INCOMPLETE
    if marker.is_file():
        try:
            text = " ".join(_read_text(marker).split())
        except ConfigError:
            text = ""
        notes.append(f"the folder is marked {INCOMPLETE}" + (f": {text[:400]}" if text else ""))
    if re.search(r"\.incomplete-\d+$", path.name):
        notes.append("it is a staging folder that was never swapped into place")
    return "; ".join(notes)


def gather(path: Path | str, *, figures: bool = True) -> Report:
    """The report of a run directory, a compare folder or a sweep folder.

    Args:
        path: the folder.
        figures: draw the figures of a run directory (a compare or sweep folder's own PNG files are always read).

    Raises:
        ConfigError: one line naming the file and the problem (not such a folder, missing metrics.json, an
            unreadable or invalid file, another run writing the folder).
    """
    path = Path(path)
    kind = folder_kind(path)
    with _not_being_written(folder_lock(path, kind), path):
        if kind == "run":
            return _run_report(path, figures=figures)
        if kind == "compare":
            return _compare_report(path, figures=figures)
        return _sweep_report(path)


# ---------------------------------------------------------------------------------------------- a run
@dataclass(frozen=True)
class _Law:
    kind: str


@dataclass(frozen=True)
class _Scenario:
    """What the figures read of a scenario (name, controller.kind, the vehicles' names)."""

    name: str
    controller: _Law
    follower_names: tuple[str, ...]
    leader_names: tuple[str, ...]


_NPZ_ERRORS = (OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error)
"""What reading a damaged trajectory.npz raises."""


class _Arrays(Mapping):
    """trajectory.npz's arrays, each read once when first asked for."""

    def __init__(self, npz: Any, path: Path) -> None:
        self._npz, self._path, self._cache = npz, path, {}

    def __getitem__(self, key: str) -> Any:
        if key not in self._cache:
            if key not in self._npz.files:
                raise KeyError(key)
            try:
                self._cache[key] = self._npz[key]
            except _NPZ_ERRORS as e:
                raise ConfigError(f"{self._path}: cannot read its array {key!r}: {e}") from None
        return self._cache[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._npz.files)

    def __len__(self) -> int:
        return len(self._npz.files)


@dataclass(frozen=True)
class _RecordedRun:
    """A run as :mod:`auv_mujoco.sinks.figures` reads it (RunResult's scenario, arrays, status, signals)."""

    scenario: _Scenario
    arrays: Mapping[str, Any]
    status: str
    signals: tuple[str, ...]


_TESTBED_ARRAYS = frozenset({*TRAJECTORY_KEYS, "follower_names", "leader_names", "adjacency", "msg_age_s",
                             "link_up", "topology", "edge_sent", "edge_delivered", "edge_names", "tau_cmd",
                             "thrust_N", "thrust_saturated"})


@contextmanager
def _recorded(run_dir: Path, metrics: Mapping[str, Any], toml: Mapping[str, Any]) -> Iterator[_RecordedRun]:
    import numpy as np

    path = run_dir / "trajectory.npz"
    try:
        npz = np.load(path, allow_pickle=False)
    except _NPZ_ERRORS as e:
        raise ConfigError(f"{path}: cannot read: {getattr(e, 'strerror', None) or e}") from None
    try:
        if not isinstance(npz, Mapping) or "t_s" not in npz.files:
            raise ConfigError(f"{path}: not a trajectory (no t_s array)")
        arrays = _Arrays(npz, path)
        names = tuple(str(n) for n in arrays["follower_names"]) if "follower_names" in npz.files else ()
        lnames = tuple(str(n) for n in arrays["leader_names"]) if "leader_names" in npz.files else ()
        sc = _Scenario(str(metrics.get("scenario") or toml.get("name") or run_dir.name),
                       _Law(str(metrics.get("controller") or "")), names, lnames)
        signals = tuple(k for k in npz.files if k not in _TESTBED_ARRAYS and not k.startswith("force_"))
        yield _RecordedRun(sc, arrays, str(metrics.get("status") or "ok"), signals)
    finally:
        npz.close()


MAX_PLAN_FOLLOWERS = 24
"""Followers drawn in the plan view (Fig. 3) of a report: a larger fleet is shown by this many, evenly spread
over its list (its legend names each one; 1000 names took 50 s and overflowed the figure); the other figures
stack or pick followers as compare's do."""


def draw_figures(runs: Mapping[str, _RecordedRun], source: str) -> tuple[list[Figure], list[str]]:
    """The paper's figures of ``runs`` (keyed by law) as ``compare`` draws them
    (:func:`auv_mujoco.sinks.figures.compare_figures`: Fig. 3 of the pndsc run, else the first; Figs. 4 and 7
    with every law; Figs. 5-6 of each law that records f_hat, one transient window; the laws' own signals),
    except that Fig. 3 of a fleet above :data:`MAX_PLAN_FOLLOWERS` shows that many of its followers.

    Returns:
        (figures, notes): a run too short to draw gives a note and no figure.
    """
    drawable = {k: r for k, r in runs.items() if len(r.arrays["t_s"]) > 1}
    if not drawable:
        return [], [f"no figures: {source} holds fewer than 2 samples"]
    from auv_mujoco.sinks import figures as F

    notes: list[str] = []
    done: list[tuple[Path, str]] = []

    def draw(name: str, make: Any, extra: str = "") -> None:
        """One figure; one that cannot be drawn is a note in the report, not the end of it (a failing run's
        report is the one most read)."""
        try:
            done.append((make(out / name), extra))
        except ConfigError:
            raise
        except Exception as e:  # noqa: BLE001  (matplotlib on a run's odd arrays: said in the report)
            notes.append(f"{_figure_title(name)} could not be drawn: {type(e).__name__}: {str(e)[:300]}")

    with tempfile.TemporaryDirectory(prefix="auv-mujoco-report-") as tmp:
        out = Path(tmp)
        first = "pndsc" if "pndsc" in drawable else next(iter(drawable))
        plan, shown_note = _plan_view(drawable[first])
        draw("fig3_formation.png", lambda p: F.figure_formation(plan, p, name=first), shown_note)
        if any(F.has_signal(r, "z1") for r in drawable.values()):
            draw("fig4_z1_norm.png", lambda p: F.figure_z1(drawable, p))
        learn = {n: (r, i) for n, r in drawable.items() if (i := _learning_follower(r)) is not None}
        t_tr = max((F.transient_end(r.arrays["t_s"], [r.arrays["f"][:, i], r.arrays["f_hat"][:, i]])
                    for r, i in learn.values()), default=None)
        for n in sorted(learn, key=lambda n: F.BUILTIN_ORDER.index(n) if n in F.BUILTIN_ORDER else 2):
            r, i = learn[n]
            draw(F.learning_file(n), lambda p, r=r, i=i, n=n: F.figure_learning(r, p, follower=i, transient_s=t_tr,
                                                                                 name=n))
        if any(F.has_signal(r, "tau") for r in drawable.values()):
            draw("fig7_tau_norm.png", lambda p: F.figure_tau(drawable, p))
        for sig in F.law_signal_names(drawable.values()):
            draw(f"fig_signal_{sig}.png", lambda p, sig=sig: F.figure_law_signal(drawable, sig, p))
        figs = [Figure(_figure_title(p.name), p.read_bytes(), f"drawn from {source}" + (f"; {extra}" if extra else ""))
                for p, extra in done]
    return figs, notes


def _learning_follower(run: _RecordedRun) -> int | None:
    """The first follower whose f_hat was recorded (a mixed fleet may leave some NaN), or None."""
    import numpy as np

    if "f_hat" not in run.arrays or "f" not in run.arrays:
        return None
    fh = np.asarray(run.arrays["f_hat"])
    rows = np.flatnonzero(np.isfinite(fh).reshape(fh.shape[0], fh.shape[1], -1).any(axis=(0, 2)))
    return int(rows[0]) if rows.size else None


class _Followers(Mapping):
    """A run's arrays with the per-follower ones (axis 1) of the plan view cut to some followers."""

    PER_FOLLOWER = frozenset({"eta"})

    def __init__(self, arrays: Mapping[str, Any], keep: Any) -> None:
        self._arrays, self._keep = arrays, keep

    def __getitem__(self, key: str) -> Any:
        a = self._arrays[key]
        return a[:, self._keep] if key in self.PER_FOLLOWER else a

    def __iter__(self) -> Iterator[str]:
        return iter(self._arrays)

    def __len__(self) -> int:
        return len(self._arrays)


def _plan_view(run: _RecordedRun) -> tuple[_RecordedRun, str]:
    """The run as Fig. 3 draws it: whole, or :data:`MAX_PLAN_FOLLOWERS` of its followers and a note saying so."""
    import numpy as np

    names = run.scenario.follower_names
    if len(names) <= MAX_PLAN_FOLLOWERS:
        return run, ""
    keep = np.unique(np.linspace(0, len(names) - 1, MAX_PLAN_FOLLOWERS).round().astype(int))
    sc = _Scenario(run.scenario.name, run.scenario.controller, tuple(names[i] for i in keep),
                   run.scenario.leader_names)
    view = _RecordedRun(sc, _Followers(run.arrays, keep), run.status, run.signals)
    return view, (f"the plan view shows {len(keep)} of the {len(names)} followers, evenly spread over their list "
                  f"({names[keep[0]]}, {names[keep[1]]}, ..., {names[keep[-1]]}); the other figures show all")


_FIGURE_TITLES = {
    "fig1_example1.png": "Fig. 1 analogue: Example 1",
    "fig3_formation.png": "Fig. 3 analogue: containment in the plane",
    "fig4_z1_norm.png": "Fig. 4 analogue: ||z1(t)||",
    "fig5_learning_ndsc.png": "Fig. 5 analogue: NN learning, NDSC",
    "fig6_learning_pndsc.png": "Fig. 6 analogue: NN learning, PNDSC",
    "fig7_tau_norm.png": "Fig. 7 analogue: ||tau(t)||",
    "summary.png": "the key metrics per axis value",
    "pairs.png": "paired-run ratios per axis value",
    "margins.png": "stability margins",
}


def _figure_title(name: str) -> str:
    if name in _FIGURE_TITLES:
        return _FIGURE_TITLES[name]
    if name.startswith("fig5-6_learning_"):
        return f"Figs. 5-6 analogue: NN learning, {name[len('fig5-6_learning_'):-4]}"
    if name.startswith("fig_signal_"):
        return f"the law's signal {name[len('fig_signal_'):-4]}"
    return name


def _png_files(folder: Path) -> list[Figure]:
    out = []
    for p in sorted(folder.glob("*.png"), key=lambda p: (p.name[:3] != "fig", p.name)):
        data = _read_bytes(p)
        if not data.startswith(b"\x89PNG\r\n\x1a\n"):
            raise ConfigError(f"{p}: not a PNG file")
        out.append(Figure(_figure_title(p.name), data, p.name))
    return out


def _checks_of(toml: Mapping[str, Any], where: Path) -> dict[str, float]:
    from auv_mujoco.analysis.summary import CHECK_TO_METRIC

    checks = toml.get("checks", {})
    if not isinstance(checks, dict):
        raise ConfigError(f"{where}: checks: not a table")
    out = {}
    for k, v in checks.items():
        if k not in CHECK_TO_METRIC:
            raise ConfigError(f"{where}: checks.{k}: unknown check (known: {', '.join(CHECK_TO_METRIC)})")
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ConfigError(f"{where}: checks.{k}: a bound must be a finite number, got {v!r}")
        out[k] = float(v)
    return out


def _check_metrics_are_numbers(metrics: Mapping[str, Any], checks: Mapping[str, float], where: Path) -> None:
    """Refuse a metrics.json whose checked metric is neither a number nor null (an edited or foreign file)."""
    from auv_mujoco.analysis.summary import CHECK_TO_METRIC

    for name in checks:
        v = metrics.get(CHECK_TO_METRIC[name])
        if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float))):
            raise ConfigError(f"{where}: {CHECK_TO_METRIC[name]}: not a number, got {v!r} (checked by {name})")


def checks_table(metrics: Mapping[str, Any], checks: Mapping[str, float]) -> tuple[Table | None, int, int]:
    """The [checks] table (what ``check`` prints, one row per bound) and the numbers passed and failed."""
    if not checks:
        return None, 0, 0
    from auv_mujoco.analysis.summary import CHECK_TO_METRIC, evaluate_checks

    results = evaluate_checks(dict(metrics), dict(checks))
    rows, marks = [], []
    for c in results:
        metric = CHECK_TO_METRIC[c.name]
        unit = unit_of(metric)
        rows.append((Cell(c.name), Cell(metric), _cell(c.measured, metric), _cell(c.limit),
                     Cell(unit), Cell("PASS" if c.passed else "FAIL"), Cell(c.note)))
        marks.append("pass" if c.passed else "fail")
    failed = sum(not c.passed for c in results)
    table = Table("Checks ([checks] of scenario.toml: each bound is an upper limit, measured <= bound)",
                  ("check", "metric", "measured", "bound", "unit", "result", "note"), tuple(rows),
                  tuple(c.name for c in results), tuple(marks), kind="checks")
    return table, len(results) - failed, failed


def metrics_tables(metrics: Mapping[str, Any], *, prefix: str = "") -> list[Table]:
    """metrics.json as tables: the run's facts and metrics (every scalar key), then one table per nested
    section (network, thrust_saturation_per_thruster: dotted keys), the laws and the versions."""
    scalars, nested = [], []
    for k, v in metrics.items():
        if k in ("versions", "laws"):
            continue
        (nested if isinstance(v, Mapping) else scalars).append((k, v))
    tables = [Table(f"{prefix}Metrics (metrics.json)", ("metric", "key", "value", "unit"),
                    tuple((Cell(METRICS.get(k, (k, ""))[0]), Cell(k), _cell(v, k), Cell(unit_of(k)))
                          for k, v in scalars), tuple(k for k, _ in scalars), kind="metrics")]
    for k, v in nested:
        flat = list(_flatten(v, k + "."))
        records = [(fk, fv) for fk, fv in flat if _records(fv)]
        flat = [(fk, fv) for fk, fv in flat if not _records(fv)]
        tables.append(Table(f"{prefix}{k} (metrics.json)", ("key", "value", "unit"),
                            tuple((Cell(fk), _cell(fv, fk), Cell(unit_of(fk))) for fk, fv in flat),
                            tuple(fk for fk, _ in flat), kind="metrics"))
        for fk, rows in records:  # a list of records (network.edges): a table of its own
            cols = list(dict.fromkeys(c for r in rows for c in r))
            shown = rows[:MAX_LIST_ROWS]
            note = (f"the first {MAX_LIST_ROWS} of {len(rows)} (metrics.json holds them all)"
                    if len(rows) > MAX_LIST_ROWS else "")
            tables.append(Table(f"{prefix}{fk} (metrics.json)",
                                tuple(c + (f" ({unit_of(c)})" if unit_of(c) else "") for c in cols),
                                tuple(tuple(_cell(r.get(c), c) for c in cols) for r in shown), note=note,
                                kind="records"))
    laws = metrics.get("laws")
    if isinstance(laws, list) and laws and all(isinstance(x, Mapping) for x in laws):
        cols = list(dict.fromkeys(c for x in laws for c in x))
        tables.append(Table(f"{prefix}Where each law's code came from (metrics.json laws)", tuple(cols),
                            tuple(tuple(Cell(fmt(x.get(c))) for c in cols) for x in laws), kind="laws-source"))
    versions = metrics.get("versions")
    if isinstance(versions, Mapping) and versions:
        tables.append(Table(f"{prefix}Versions (metrics.json versions)", ("package", "version"),
                            tuple((Cell(str(p)), Cell(fmt(v))) for p, v in versions.items()), kind="versions"))
    return tables


def _status_note(metrics: Mapping[str, Any], what: str) -> str:
    status = metrics.get("status")
    if status == "ok":
        return ""
    err = metrics.get("error")
    head = str(err).splitlines()[0] if err else ""
    return f"{what} is {status!r}, not ok" + (f": {head}" if head else "") + (
        f"; {fmt(metrics.get('simulated_s'))} s of {fmt(metrics.get('duration_s'))} s were simulated"
        if metrics.get("simulated_s") is not None else "")


def _facts(metrics: Mapping[str, Any], toml: Mapping[str, Any]) -> tuple[tuple[str, str], ...]:
    laws = metrics.get("laws")
    kinds = [str(x.get("kind")) for x in laws if isinstance(x, Mapping)] if isinstance(laws, list) else []
    law = str(metrics.get("controller") or "")
    if len(kinds) > 1:
        law += f" (the fleet runs {', '.join(kinds)})"
    sim = toml.get("simulation") if isinstance(toml.get("simulation"), Mapping) else {}
    return (
        ("scenario", str(metrics.get("scenario") or toml.get("name") or "")),
        ("description", str(toml.get("description") or "").strip()),
        ("law", law),
        ("seed", fmt(metrics.get("seed", sim.get("seed")))),
        ("duration", (f"{fmt(metrics.get('duration_s', sim.get('duration_s')))} s asked, "
                     f"{fmt(metrics.get('simulated_s'))} s simulated")),
        ("fleet", f"{fmt(metrics.get('n_followers'))} followers, {fmt(metrics.get('n_leaders'))} leaders"),
        ("status", str(metrics.get("status"))),
        ("wall time", f"{fmt(metrics.get('wall_time_s'))} s"),
    )


def _run_section(run_dir: Path, title: str, *, figures: bool, anchor: str = "") -> tuple[Section, int, int, str]:
    """A run directory's section and its checks passed, failed, and its status."""
    metrics = _read_json(run_dir / "metrics.json")
    scenario_path = run_dir / "scenario.toml"
    notes = [n for n in (_incomplete_note(run_dir), _status_note(metrics, "the run")) if n]
    if scenario_path.exists():
        toml_text, toml = _read_toml(scenario_path)
    else:
        toml_text, toml = "", {}
        notes.append("no scenario.toml in the folder: the scenario and its checks are unknown")
    checks = _checks_of(toml, scenario_path)
    _check_metrics_are_numbers(metrics, checks, run_dir / "metrics.json")
    ctable, passed, failed = checks_table(metrics, checks)
    tables = ([ctable] if ctable is not None else []) + metrics_tables(metrics)
    figs: list[Figure] = []
    if figures:
        if (run_dir / "trajectory.npz").exists():
            with _recorded(run_dir, metrics, toml) as rec:
                figs, more = draw_figures({rec.scenario.controller.kind or "run": rec}, "trajectory.npz")
            notes.extend(more)
        else:
            notes.append("no trajectory.npz in the folder: no figures")
    texts = (("scenario.toml", toml_text),) if toml_text else ()
    warnings = run_dir / "warnings.txt"
    if warnings.is_file():
        texts += (("warnings.txt", _read_text(warnings)),)
    section = Section(title, _facts(metrics, toml), tuple(notes), tuple(tables), texts, tuple(figs), anchor)
    return section, passed, failed, str(metrics.get("status"))


def _verdict(status: str, passed: int, failed: int) -> tuple[str, bool]:
    parts = [f"status {status}"]
    if passed or failed:
        parts.append(f"checks: {passed} passed, {failed} failed")
    return ", ".join(parts), status == "ok" and not failed


def _example1_report(folder: Path) -> Report:
    """``auv-mujoco example1``'s folder: metrics.json per law (PNDSC, NDSC) and the Fig. 1 analogue it drew."""
    metrics = _read_json(folder / "metrics.json")
    tables = [Table(f"{law} (metrics.json)", ("key", "value"),
                    tuple((Cell(k), _cell(v, k)) for k, v in m.items()), tuple(m), kind="metrics")
              for law, m in metrics.items() if isinstance(m, Mapping)]
    notes = tuple(n for n in (_incomplete_note(folder),) if n)
    section = Section("Example 1 (the paper's scalar example, Section 3)", (("laws", ", ".join(metrics)),),
                      (), tuple(tables), (), tuple(_png_files(folder)), "example1")
    return Report("auv-mujoco report: Example 1, PNDSC vs NDSC", "example1", str(folder), "both laws ran (Example 1 has no [checks])", not notes,
                  notes, (section,))


def _run_report(run_dir: Path, *, figures: bool) -> Report:
    if (run_dir / "example1.npz").exists() and not (run_dir / "scenario.toml").exists():
        return _example1_report(run_dir)
    section, passed, failed, status = _run_section(run_dir, "Run", figures=figures, anchor="run")
    verdict, ok = _verdict(status, passed, failed)
    facts = dict(section.facts)
    title = f"auv-mujoco report: {facts['scenario']} ({facts['law']}): " + ("PASS" if ok else "FAIL")
    return Report(title, "run", str(run_dir), verdict, ok, section.notes, (section,))


# ---------------------------------------------------------------------------------------------- compare
def _compare_report(folder: Path, *, figures: bool) -> Report:
    doc = _read_json(folder / "comparison.json")
    laws = doc.get("laws")
    if not isinstance(laws, list) or not all(isinstance(x, Mapping) and isinstance(x.get("name"), str)
                                             for x in laws):
        raise ConfigError(f"{folder / 'comparison.json'}: laws: not a list of {{name, kind, status}}")
    summaries = doc.get("summaries") if isinstance(doc.get("summaries"), Mapping) else {}
    ratios = doc.get("ratios") if isinstance(doc.get("ratios"), Mapping) else {}
    reference = str(doc.get("reference") or "")
    names = [str(x["name"]) for x in laws]
    notes = [n for n in (_incomplete_note(folder),) if n]
    not_run = [x["name"] for x in laws if x.get("status") == "not run"]
    if not_run:
        notes.append(f"the comparison stopped before {', '.join(not_run)} ran")
    bad = [f"{x['name']} {x.get('status')}" for x in laws if x.get("status") not in ("ok", "not run")]
    if bad:
        notes.append("not every law ended ok: " + ", ".join(bad))
    cols = [c for c in COMPARE_COLUMNS
            if not c.startswith("thrust") or any(isinstance(summaries.get(n), Mapping)
                                                 and summaries[n].get(c) is not None for n in names)]
    rows = []
    for x in laws:
        s = summaries.get(x["name"]) if isinstance(summaries.get(x["name"]), Mapping) else {}
        rows.append((Cell(x["name"], key=x["name"]), Cell(fmt(x.get("kind"))),
                     *(_cell(s.get(c) if c != "status" else x.get("status"), c) for c in cols)))
    header = ("law", "kind", *(f"{METRICS.get(c, (c, ''))[0]}" + (f" ({unit_of(c)})" if unit_of(c) else "")
                               for c in cols))
    tables = [Table("Every law's metrics (comparison.json summaries)", header, tuple(rows), tuple(names),
                    kind="laws")]
    ratio_keys = [str(k) for k in (doc.get("ratio_metrics") or [])]
    others = [n for n in names if n != reference and isinstance(ratios.get(n), Mapping)]
    if ratio_keys and others:
        tables.append(Table(f"Ratios to the reference law {reference} (comparison.json ratios: law / reference)",
                            ("law", *ratio_keys),
                            tuple((Cell(n, key=n), *(_cell(ratios[n].get(k), k) for k in ratio_keys))
                                  for n in others), tuple(others), kind="ratios"))
    figs = _png_files(folder)
    law_sections = []
    recorded: dict[str, Any] = {}
    for n in names:
        sub = folder / n
        if not (sub / "metrics.json").is_file():
            continue
        sec, _, _, _ = _run_section(sub, f"Law {n}", figures=False, anchor=f"law-{n}")
        law_sections.append(sec)
        if (sub / "trajectory.npz").is_file():
            recorded[n] = sub
    if not figs and figures and recorded:  # compare --no-figures: draw them from the laws' arrays
        figs, more = _draw_compare(recorded, summaries)
        notes.extend(more)
    base = summaries.get(names[0]) if names and isinstance(summaries.get(names[0]), Mapping) else {}
    facts = (("scenario", fmt(base.get("scenario"))), ("laws", ", ".join(names)), ("reference", reference),
             ("seed", fmt(base.get("seed"))), ("duration", f"{fmt(base.get('duration_s'))} s"),
             ("fleet", f"{fmt(base.get('n_followers'))} followers, {fmt(base.get('n_leaders'))} leaders"))
    ok = all(x.get("status") == "ok" for x in laws)
    verdict = "every law ended ok" if ok else "not every law ended ok"
    top = Section("Comparison", facts, (), tuple(tables), (), tuple(figs), "comparison")
    title = f"auv-mujoco report: {fmt(base.get('scenario'))}, compare {' vs '.join(names)}"
    return Report(title, "compare", str(folder), verdict, ok, tuple(notes), (top, *law_sections))


def _draw_compare(recorded: Mapping[str, Path], summaries: Mapping[str, Any]) -> tuple[list[Figure], list[str]]:
    from contextlib import ExitStack

    with ExitStack() as stack:
        runs = {}
        for n, sub in recorded.items():
            metrics = _read_json(sub / "metrics.json")
            toml = _read_toml(sub / "scenario.toml")[1] if (sub / "scenario.toml").is_file() else {}
            runs[n] = stack.enter_context(_recorded(sub, metrics, toml))
        return draw_figures(runs, "the laws' trajectory.npz")


# ---------------------------------------------------------------------------------------------- sweep
def _sweep_report(folder: Path) -> Report:
    notes = [n for n in (_incomplete_note(folder),) if n]
    texts, spec = [], {}
    if (folder / "sweep.toml").is_file():
        text, doc = _read_toml(folder / "sweep.toml")
        texts.append(("sweep.toml", text))
        spec = doc.get("sweep") if isinstance(doc.get("sweep"), Mapping) else {}
    n_logged = 0
    if (folder / "rows.jsonl").is_file():
        n_logged = len({r.get("run_id") for r in _jsonl(folder / "rows.jsonl")})
    tables = []
    csv_path = folder / "results.csv"
    statuses: dict[str, int] = {}
    if csv_path.is_file():
        header, rows = _read_csv(csv_path)
        status_col = header.index("status") if "status" in header else None
        for r in rows:
            if status_col is not None and status_col < len(r):
                statuses[r[status_col]] = statuses.get(r[status_col], 0) + 1
        shown = rows[:MAX_SWEEP_ROWS]
        note = (f"the first {MAX_SWEEP_ROWS} of {len(rows)} runs (results.csv holds them all)"
                if len(rows) > MAX_SWEEP_ROWS else "")
        marks = tuple(("pass" if r[status_col] == "ok" else "fail") if status_col is not None
                      and status_col < len(r) else "" for r in shown)
        id_col = header.index("run_id") if "run_id" in header else None
        tables.append(Table("Results (results.csv: one row per run)", tuple(header),
                            tuple(tuple(_csv_cell(c) for c in r) for r in shown),
                            tuple(r[id_col] if id_col is not None and id_col < len(r) else "" for r in shown),
                            marks, note, kind="results"))
        if n_logged > len(rows):
            notes.append(f"rows.jsonl holds {n_logged} runs, results.csv {len(rows)}: the sweep is still "
                         "running or was stopped; re-run the same command to finish it")
    else:
        notes.append(f"no results.csv: the sweep has not finished ({n_logged} runs in rows.jsonl); re-run the "
                     "same command to finish it")
    if statuses:
        tables.insert(0, Table("Runs by status", ("status", "runs"),
                               tuple((Cell(s), _cell(n, s)) for s, n in sorted(statuses.items())),
                               tuple(sorted(statuses)), kind="status"))
    for name in ("summary.txt", "pairs.txt", "margins.txt"):
        if (folder / name).is_file():
            texts.append((name, _read_text(folder / name)))
    figs = _png_files(folder)
    n_runs = sum(statuses.values())
    ok = bool(statuses) and statuses.get("ok", 0) > 0
    verdict = (", ".join(f"{n} {s}" for s, n in sorted(statuses.items())) + f" of {n_runs} runs") if statuses \
        else "no results table"
    facts = (("sweep", str(spec.get("name") or folder.name)), ("description", str(spec.get("description") or "")),
             ("base scenario", str(spec.get("base") or "")), ("runs", str(n_runs or n_logged)))
    section = Section("Sweep", facts, (), tuple(tables),
                      tuple(texts), tuple(figs), "sweep")
    return Report(f"auv-mujoco report: sweep {spec.get('name') or folder.name}", "sweep", str(folder), verdict, ok, tuple(notes),
                  (section,))


def _csv_cell(text: str) -> Cell:
    """A results.csv cell: a real number shown to 6 significant digits (its text kept as the cell's value),
    anything else as it is."""
    if re.fullmatch(r"-?\d+\.\d*(e[-+]?\d+)?|-?\d+e[-+]?\d+", text, flags=re.IGNORECASE):
        return Cell(fmt(float(text)), text)
    return Cell(text)


def _jsonl(path: Path) -> list[dict[str, Any]]:
    out = []
    for line in _read_text(path).splitlines():
        try:
            row = json.loads(line)
        except json.JSONDecodeError:
            continue  # a line cut short by a kill, as the sweep's own log reader skips it
        if isinstance(row, dict):
            out.append(row)
    return out


def _read_csv(path: Path) -> tuple[list[str], list[list[str]]]:
    try:
        rows = list(csv.reader(_read_text(path).splitlines()))
    except csv.Error as e:
        raise ConfigError(f"{path}: not valid CSV: {e}") from None
    if not rows:
        raise ConfigError(f"{path}: empty (no header)")
    return rows[0], rows[1:]
