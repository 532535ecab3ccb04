"""What ``auv-mujoco report`` shows of a folder, gathered from its files alone, as plain data
(:class:`auv_mujoco.sinks.report_model.Report`) that :mod:`auv_mujoco.sinks.report_html` writes out. The files
are read by :mod:`auv_mujoco.sinks.report_files`, the figures made by :mod:`auv_mujoco.sinks.report_figures`.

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

import math
import re
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

from auv_mujoco.errors import ConfigError
from auv_mujoco.sinks.report_figures import draw_figures, png_files, recorded
from auv_mujoco.sinks.report_files import (
    folder_kind,
    folder_lock,
    incomplete_note,
    not_being_written,
    read_csv,
    read_json,
    read_jsonl,
    read_text,
    read_toml,
)
from auv_mujoco.sinks.report_model import Cell, Figure, Report, Section, Table, fmt, value_cell

__all__ = ["COMPARE_COLUMNS", "METRICS", "checks_table", "gather", "metrics_tables", "unit_of"]

MAX_SWEEP_ROWS = 500
"""Rows of a sweep's results table shown in the report (the rest are counted; results.csv holds them all)."""

MAX_LIST_ROWS = 200
"""Rows shown of a list in metrics.json (network.edges: one per edge, 2000 for the swarm)."""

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
    with not_being_written(folder_lock(path, kind), path):
        if kind == "run":
            return _run_report(path, figures=figures)
        if kind == "compare":
            return _compare_report(path, figures=figures)
        return _sweep_report(path)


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
    from auv_mujoco.analysis.summary import CHECK_TO_METRIC, LOWER_CHECKS, evaluate_checks

    results = evaluate_checks(dict(metrics), dict(checks))
    rows, marks = [], []
    for c in results:
        metric = CHECK_TO_METRIC[c.name]
        unit = unit_of(metric)
        rows.append((Cell(c.name), Cell(metric), value_cell(c.measured, metric), value_cell(c.limit),
                     Cell(unit), Cell("PASS" if c.passed else "FAIL"), Cell(c.note)))
        marks.append("pass" if c.passed else "fail")
    failed = sum(not c.passed for c in results)
    lower = ", ".join(LOWER_CHECKS)
    table = Table(f"Checks ([checks] of scenario.toml: each bound is an upper limit, measured <= bound, except "
                  f"{lower}: a lower limit, measured >= bound)",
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
                    tuple((Cell(METRICS.get(k, (k, ""))[0]), Cell(k), value_cell(v, k), Cell(unit_of(k)))
                          for k, v in scalars), tuple(k for k, _ in scalars), kind="metrics")]
    for k, v in nested:
        flat = list(_flatten(v, k + "."))
        records = [(fk, fv) for fk, fv in flat if _records(fv)]
        flat = [(fk, fv) for fk, fv in flat if not _records(fv)]
        tables.append(Table(f"{prefix}{k} (metrics.json)", ("key", "value", "unit"),
                            tuple((Cell(fk), value_cell(fv, fk), Cell(unit_of(fk))) for fk, fv in flat),
                            tuple(fk for fk, _ in flat), kind="metrics"))
        for fk, rows in records:  # a list of records (network.edges): a table of its own
            cols = list(dict.fromkeys(c for r in rows for c in r))
            shown = rows[:MAX_LIST_ROWS]
            note = (f"the first {MAX_LIST_ROWS} of {len(rows)} (metrics.json holds them all)"
                    if len(rows) > MAX_LIST_ROWS else "")
            tables.append(Table(f"{prefix}{fk} (metrics.json)",
                                tuple(c + (f" ({unit_of(c)})" if unit_of(c) else "") for c in cols),
                                tuple(tuple(value_cell(r.get(c), c) for c in cols) for r in shown), note=note,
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
    metrics = read_json(run_dir / "metrics.json")
    scenario_path = run_dir / "scenario.toml"
    notes = [n for n in (incomplete_note(run_dir), _status_note(metrics, "the run")) if n]
    if scenario_path.exists():
        toml_text, toml = read_toml(scenario_path)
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
            with recorded(run_dir, metrics, toml) as rec:
                figs, more = draw_figures({rec.scenario.controller.kind or "run": rec}, "trajectory.npz")
            notes.extend(more)
        else:
            notes.append("no trajectory.npz in the folder: no figures")
    texts = (("scenario.toml", toml_text),) if toml_text else ()
    warnings = run_dir / "warnings.txt"
    if warnings.is_file():
        texts += (("warnings.txt", read_text(warnings)),)
    section = Section(title, _facts(metrics, toml), tuple(notes), tuple(tables), texts, tuple(figs), anchor)
    return section, passed, failed, str(metrics.get("status"))


def _verdict(status: str, passed: int, failed: int) -> tuple[str, bool]:
    parts = [f"status {status}"]
    if passed or failed:
        parts.append(f"checks: {passed} passed, {failed} failed")
    return ", ".join(parts), status == "ok" and not failed


def _example1_report(folder: Path) -> Report:
    """``auv-mujoco example1``'s folder: metrics.json per law (PNDSC, NDSC) and the Fig. 1 analogue it drew."""
    metrics = read_json(folder / "metrics.json")
    tables = [Table(f"{law} (metrics.json)", ("key", "value"),
                    tuple((Cell(k), value_cell(v, k)) for k, v in m.items()), tuple(m), kind="metrics")
              for law, m in metrics.items() if isinstance(m, Mapping)]
    notes = tuple(n for n in (incomplete_note(folder),) if n)
    section = Section("Example 1 (the paper's scalar example, Section 3)", (("laws", ", ".join(metrics)),),
                      (), tuple(tables), (), tuple(png_files(folder)), "example1")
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
    doc = read_json(folder / "comparison.json")
    laws = doc.get("laws")
    if not isinstance(laws, list) or not all(isinstance(x, Mapping) and isinstance(x.get("name"), str)
                                             for x in laws):
        raise ConfigError(f"{folder / 'comparison.json'}: laws: not a list of {{name, kind, status}}")
    summaries = doc.get("summaries") if isinstance(doc.get("summaries"), Mapping) else {}
    ratios = doc.get("ratios") if isinstance(doc.get("ratios"), Mapping) else {}
    reference = str(doc.get("reference") or "")
    names = [str(x["name"]) for x in laws]
    notes = [n for n in (incomplete_note(folder),) if n]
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
                     *(value_cell(s.get(c) if c != "status" else x.get("status"), c) for c in cols)))
    header = ("law", "kind", *(f"{METRICS.get(c, (c, ''))[0]}" + (f" ({unit_of(c)})" if unit_of(c) else "")
                               for c in cols))
    tables = [Table("Every law's metrics (comparison.json summaries)", header, tuple(rows), tuple(names),
                    kind="laws")]
    ratio_keys = [str(k) for k in (doc.get("ratio_metrics") or [])]
    others = [n for n in names if n != reference and isinstance(ratios.get(n), Mapping)]
    if ratio_keys and others:
        tables.append(Table(f"Ratios to the reference law {reference} (comparison.json ratios: law / reference)",
                            ("law", *ratio_keys),
                            tuple((Cell(n, key=n), *(value_cell(ratios[n].get(k), k) for k in ratio_keys))
                                  for n in others), tuple(others), kind="ratios"))
    figs = png_files(folder)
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
            metrics = read_json(sub / "metrics.json")
            toml = read_toml(sub / "scenario.toml")[1] if (sub / "scenario.toml").is_file() else {}
            runs[n] = stack.enter_context(recorded(sub, metrics, toml))
        return draw_figures(runs, "the laws' trajectory.npz")


# ---------------------------------------------------------------------------------------------- sweep
def _sweep_report(folder: Path) -> Report:
    notes = [n for n in (incomplete_note(folder),) if n]
    texts, spec = [], {}
    if (folder / "sweep.toml").is_file():
        text, doc = read_toml(folder / "sweep.toml")
        texts.append(("sweep.toml", text))
        spec = doc.get("sweep") if isinstance(doc.get("sweep"), Mapping) else {}
    n_logged = 0
    if (folder / "rows.jsonl").is_file():
        n_logged = len({r.get("run_id") for r in read_jsonl(folder / "rows.jsonl")})
    tables = []
    csv_path = folder / "results.csv"
    statuses: dict[str, int] = {}
    if csv_path.is_file():
        header, rows = read_csv(csv_path)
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
                               tuple((Cell(s), value_cell(n, s)) for s, n in sorted(statuses.items())),
                               tuple(sorted(statuses)), kind="status"))
    for name in ("summary.txt", "pairs.txt", "margins.txt"):
        if (folder / name).is_file():
            texts.append((name, read_text(folder / name)))
    figs = png_files(folder)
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


def _csv_cell(text: str) -> Cell:
    """A results.csv cell: a real number shown to 6 significant digits (its text kept as the cell's value),
    anything else as it is."""
    if re.fullmatch(r"-?\d+\.\d*(e[-+]?\d+)?|-?\d+e[-+]?\d+", text, flags=re.IGNORECASE):
        return Cell(fmt(float(text)), text)
    return Cell(text)


