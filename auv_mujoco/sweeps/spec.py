"""Sweep files: a base scenario, fixed overrides and axes over any scenario key -> the list of runs.

A sweep file (``sweeps/*.toml``)::

    [sweep]
    name = "paper_robustness"          # default: the file's stem
    description = "..."
    base = "paper"                     # a path relative to this file, or a shipped scenario name
    metrics = ["tau_l2", ...]          # compute_summary keys to tabulate (default: DEFAULT_METRICS)
    summary_metrics = ["tau_l2", ...]  # the ones the summary shows (default: the first 4 of metrics)
    split_by = "controller.kind"       # optional: an axis whose values split each summary box
    backend = "local"                  # optional default of --backend ("local" or "ray")
    workers = 2                        # optional default of --workers
    pair = "controller.kind"           # optional: an axis (not zipped) whose runs are compared in pairs
    pair_reference = "ndsc"            # its reference value (or label); required with pair
    pair_metrics = ["tau_l2", ...]     # metrics whose per-pair ratios are tabulated (default: summary_metrics)
    pair_exclude = { metric = "tau_peak_N", above = 1e6 }  # optional: pairs where a run blew up get no ratio
    sample = { n = 64, seed = 1 }      # optional: a seeded random sample of n cells of the other axes
    figure = "margins"                 # optional: an extra figure of the campaign (auv_mujoco.studies.margins)

    [set]                              # fixed overrides of every run (dotted key paths, quoted)
    "simulation.duration_s" = 20.0

    [[axis]]                           # one table per axis; exactly one of values / range / random
    key = "disturbance.sigma"          # any scenario key: a.b.c, followers[0].eta0, controller.gains.k1[2]
    values = [[10.0, 10.0, 2.5], [20.0, 20.0, 5.0]]
    # range = { start = 1, stop = 21 }            (step, default 1, stop excluded, as Python's range)
    # range = { start = 0.5, stop = 2.0, num = 4 } (num points, stop included, as numpy's linspace)
    # random = { dist = "uniform", low = 0.5, high = 2.0, n = 8, seed = 0 }
    #          dist: uniform | loguniform (low, high) | normal (mean, std) | integers (low, high excluded);
    #          low/high (mean/std) may be arrays: each sample is then an array of that length
    scale = false                      # true: each value multiplies the base value (elementwise)
    labels = ["low", "paper"]          # optional names of the values (summary, *_label column)
    name = "sigma"                     # optional column name (default: key)
    zip = "level"                      # optional: axes sharing a zip group vary together (same length)
    summary = true                     # include in the summary (default: true, false for simulation.seed)

Runs are the cartesian product of the axes (zip groups count as one axis), the first axis varying slowest.
Each run's scenario is the base file's TOML dict with [set], the axis values and the command line's
--duration written in at their key paths, then validated by :func:`parse_scenario` exactly like a file, so
an impossible combination is a failed run with the loader's one-line error. A run's id is a hash of that
dict: re-running a sweep finds the runs already done whatever the order or the other axes.

Paired comparisons (``pair``): every combination of the other axes is run with every value of the paired
axis, the rest of the scenario (seed included) unchanged, so the runs of one pair differ only in that key.
Each row carries ``pair_id`` (the run id of its pair's reference run) and, per pair metric, ``<metric>_ratio``
= its value / the reference run's value (1 for the reference; null when either is undefined, the reference
is 0, or either run did not end "ok"). ``sample`` draws n of the other axes' combinations without replacement
(numpy's default_rng(seed)); each drawn combination keeps all its pair members.

Errors in the sweep file itself are one-line :class:`ConfigError` s, ``"<file>: <key.path>: <what>"``.
"""

from __future__ import annotations

import copy
import difflib
import json
import re
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from auv_mujoco.errors import ConfigError
from auv_mujoco.resources import find_shipped, scenarios_dir, shipped
from auv_mujoco.scenario import limits
from auv_mujoco.studies import FIGURES as STUDY_FIGURES
from auv_mujoco.sweeps.axis_values import listed_values, random_values, range_values
from auv_mujoco.sweeps.design import (
    BACKENDS,
    DEFAULT_METRICS,
    FIXED_COLUMNS,
    METRIC_KEYS,
    Axis,
    RunSpec,
    Sweep,
    format_value,
    multiply,
    run_id,
)
from auv_mujoco.sweeps.keypath import KeyPathError, get_path, parse_path, set_path
from auv_mujoco.validation import Issue as _Issue
from auv_mujoco.validation import as_string as _str
from auv_mujoco.validation import as_table as _table
from auv_mujoco.validation import check_unknown_keys as _unknown
from auv_mujoco.validation import describe as _what
from auv_mujoco.validation import is_number as _is_num
from auv_mujoco.validation import one_line as _one_line

__all__ = [  # the design and key-path names are re-exported for the callers of this module
    "BACKENDS",
    "DEFAULT_METRICS",
    "METRIC_KEYS",
    "Axis",
    "KeyPathError",
    "RunSpec",
    "Sweep",
    "check_backend",
    "find_sweep",
    "load_sweep",
    "loads_sweep",
    "parse_path",
    "run_id",
    "set_path",
    "shipped_sweeps",
]

TOP_KEYS = ("sweep", "set", "axis")
SWEEP_KEYS = ("name", "description", "base", "metrics", "summary_metrics", "split_by", "backend", "workers",
              "pair", "pair_reference", "pair_metrics", "pair_exclude", "sample", "figure")
FIGURES = tuple(STUDY_FIGURES)
"""Values of [sweep] figure: extra figures written into the campaign folder."""
AXIS_KEYS = ("key", "values", "range", "random", "scale", "labels", "name", "zip", "summary")
MAX_SUMMARY_VALUES = 12
"""An axis with more distinct values is left out of the summary unless it says ``summary = true``."""


def _num_array(v: Any) -> bool:
    return _is_num(v) or (isinstance(v, list) and bool(v) and all(_num_array(x) for x in v))


def _names(v: Any, path: str, known: tuple[str, ...], what: str) -> tuple[str, ...]:
    if not isinstance(v, list):
        raise _Issue(path, f"expected an array of {what} names, got {_what(v)}")
    if not v:
        raise _Issue(path, f"must name at least one {what}")
    out = []
    for i, x in enumerate(v):
        name = _str(x, f"{path}[{i}]")
        if name not in known:
            close = difflib.get_close_matches(name, list(known), n=1, cutoff=0.6)
            if name == "wall_time_s":
                hint = "the results table always has wall_time_s (the whole run)"
            elif close:
                hint = f"did you mean {close[0]!r}?"
            else:
                hint = f"known: {', '.join(known)}"
            raise _Issue(f"{path}[{i}]", f"unknown {what} {name!r} ({hint})")
        if name in out:
            raise _Issue(f"{path}[{i}]", f"{name!r} is listed twice")
        out.append(name)
    return tuple(out)


# ---------------------------------------------------------------------------------------------- loading
def shipped_sweeps() -> list[str]:
    """Names of the shipped sweeps (``sweeps/*.toml``), sorted."""
    return shipped("sweeps")


def find_sweep(source: str | Path) -> Path:
    """The file of a sweep given as a path or as the name of a shipped sweep."""
    return find_shipped(source, "sweeps", "sweep")[0]


def load_sweep(source: str | Path) -> Sweep:
    """Load and validate a sweep file (a path, or the name of a shipped sweep).

    Raises:
        ConfigError: one line naming the file, the key and the problem.
    """
    path = find_sweep(source)
    label = str(source) if Path(source).is_file() else path.name
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(_one_line(f"{label}: cannot read the file: {exc}")) from None
    return loads_sweep(text, source=label, folder=path.resolve().parent, default_name=path.stem)


def loads_sweep(
    text: str, *, source: str = "<string>", folder: Path | None = None, default_name: str = "sweep"
) -> Sweep:
    """Parse and validate sweep TOML text; ``folder`` is where a relative ``base`` path is looked up."""
    try:
        data = limits.parse_toml(text, source)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(_one_line(f"{source}: TOML syntax error: {exc}")) from None
    limits.check_document(data, source)  # depth, sizes, magnitudes, control characters (exit 2)
    try:
        return _parse(data, source, folder or Path.cwd(), default_name)
    except _Issue as issue:
        raise ConfigError(_one_line(f"{source}: {issue.path}: {issue.what}")) from None


def _base(value: Any, folder: Path) -> tuple[dict[str, Any], str]:
    """The base scenario's TOML dict and its label."""
    from auv_mujoco.scenario.load import shipped_scenarios

    ref = _str(value, "sweep.base")
    path = Path(ref) if Path(ref).is_absolute() else folder / ref
    if path.is_file():
        label = ref
    elif ref in shipped_scenarios():
        path, label = scenarios_dir() / f"{ref}.toml", f"{ref}.toml"
    else:
        shipped = shipped_scenarios()
        raise _Issue(
            "sweep.base",
            f"scenario {ref!r} not found: not a file beside the sweep file, and not a shipped scenario "
            f"(shipped: {', '.join(shipped) if shipped else 'none'})",
        )
    try:
        data = limits.parse_toml(path.read_text(encoding="utf-8"), label)
    except tomllib.TOMLDecodeError as exc:
        raise _Issue("sweep.base", _one_line(f"{label}: TOML syntax error: {exc}")) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise _Issue("sweep.base", _one_line(f"{label}: cannot read the file: {exc}")) from None
    return _laws_beside(data, path.parent), label


def _laws_beside(data: Any, folder: Path) -> Any:
    """The base document with its "file.py:Class" law kinds made absolute (they are relative to the base file)."""
    from controllers.registry import is_file_kind, normalise_kind

    def fix(table: Any) -> None:
        if isinstance(table, dict) and isinstance(table.get("kind"), str) and is_file_kind(table["kind"]):
            table["kind"] = normalise_kind(table["kind"], base_dir=folder)

    if isinstance(data, dict):
        fix(data.get("controller"))
        for f in data.get("followers", ()) if isinstance(data.get("followers"), list) else ():
            if isinstance(f, dict):
                fix(f.get("controller"))
    return data


def _check_scenario(data: Mapping[str, Any], label: str) -> str | None:
    """The loader's error for this scenario dict (without the file label), or None when valid."""
    from auv_mujoco.scenario.load import parse_scenario

    try:
        parse_scenario(data, source=label)
    except ConfigError as exc:
        msg = str(exc)
        return msg[len(label) + 2 :] if msg.startswith(f"{label}: ") else msg
    return None


def _unknown_key_error(err: str | None, key: str) -> str | None:
    """The loader's message when err says that (a prefix of) key is not a scenario key."""
    if err is None:
        return None
    where, _, what = err.partition(": ")
    if what.startswith("unknown key") and (key == where or key.startswith((where + ".", where + "["))):
        return err
    return None


def _resolved(data: Mapping[str, Any], label: str) -> dict[str, Any]:
    from auv_mujoco.scenario.load import parse_scenario
    from auv_mujoco.scenario.write import dump_scenario

    return tomllib.loads(dump_scenario(parse_scenario(data, source=label)))


def _parse(data: Mapping[str, Any], source: str, folder: Path, default_name: str) -> Sweep:
    _unknown(data, TOP_KEYS, "")
    if "sweep" not in data:
        raise _Issue("sweep", 'required table missing ([sweep] with base = "<scenario>")')
    sw = _table(data["sweep"], "sweep")
    _unknown(sw, SWEEP_KEYS, "sweep")
    name = _str(sw.get("name", default_name), "sweep.name")
    if not name.strip():
        raise _Issue("sweep.name", "must not be empty")
    description = _str(sw.get("description", ""), "sweep.description")
    if "base" not in sw:
        raise _Issue("sweep.base", 'required key missing (a scenario path or shipped name, e.g. "paper")')
    base_data, base_label = _base(sw["base"], folder)
    err = _check_scenario(base_data, base_label)
    if err is not None:
        raise _Issue("sweep.base", f"{base_label}: {err}")
    resolved = _resolved(base_data, base_label)

    fixed: dict[str, Any] = {}
    for key, value in _table(data.get("set"), "set").items():
        p = f"set.{json.dumps(key)}" if not re.fullmatch(r"[A-Za-z0-9_\-]+", key) else f"set.{key}"
        try:
            set_path(base_data, key, copy.deepcopy(value), resolved)
        except ValueError as exc:
            raise _Issue(p, str(exc)) from None
        fixed[key] = value
    if fixed:
        err = _check_scenario(base_data, base_label)
        if err is not None:
            raise _Issue("set", f"the overrides give an invalid scenario: {base_label}: {err}")
        resolved = _resolved(base_data, base_label)

    raw_axes = data.get("axis", [])
    if isinstance(raw_axes, Mapping) or not isinstance(raw_axes, list):
        raise _Issue("axis", f"expected an array of tables ([[axis]]), got {_what(raw_axes)}")
    axes: list[Axis] = []
    for i, t in enumerate(raw_axes):
        axes.append(_axis(_table(t, f"axis[{i}]"), f"axis[{i}]", base_data, resolved, base_label, fixed))
    seen: dict[str, str] = {}
    for i, ax in enumerate(axes):
        if ax.key in seen:
            raise _Issue(f"axis[{i}].key", f"{ax.key!r} is already swept by {seen[ax.key]}")
        seen[ax.key] = f"axis[{i}]"
    names: dict[str, str] = {}
    for i, ax in enumerate(axes):
        where = f"axis[{i}].name" if ax.name != ax.key else f"axis[{i}].key"
        if ax.name in names:
            raise _Issue(where, f"column name {ax.name!r} is already used by {names[ax.name]}")
        if ax.name in FIXED_COLUMNS or ax.name in METRIC_KEYS or ax.name.endswith("_label"):
            raise _Issue(where, f'column name {ax.name!r} is reserved: give the axis another name = "..."')
        names[ax.name] = f"axis[{i}]"

    metrics = (
        _names(sw["metrics"], "sweep.metrics", METRIC_KEYS, "metric") if "metrics" in sw else DEFAULT_METRICS
    )
    if "summary_metrics" in sw:
        summary_metrics = _names(
            sw["summary_metrics"], "sweep.summary_metrics", metrics, "metric (of sweep.metrics)"
        )
    else:
        summary_metrics = metrics[:4]
    split_by = None
    if "split_by" in sw:
        split_by = _str(sw["split_by"], "sweep.split_by")
        known = [ax.name for ax in axes]
        if split_by not in known:
            close = difflib.get_close_matches(split_by, known, n=1, cutoff=0.6)
            hint = f"did you mean {close[0]!r}?" if close else f"axes: {', '.join(known) or 'none'}"
            raise _Issue("sweep.split_by", f"not an axis name {split_by!r} ({hint})")
    backend = None
    if "backend" in sw:
        backend = check_backend(sw["backend"], "sweep.backend")
    workers = None
    if "workers" in sw:
        w = sw["workers"]
        if isinstance(w, bool) or not isinstance(w, int) or w < 1:
            raise _Issue("sweep.workers", f"expected an integer >= 1, got {_what(w)}")
        workers = w

    pair, pair_reference, pair_metrics, sample = _pairing(sw, axes, metrics, summary_metrics)
    pair_exclude = None
    if "pair_exclude" in sw:
        if pair is None:
            raise _Issue("sweep.pair_exclude", 'only with pair = "<axis name>"')
        t = _table(sw["pair_exclude"], "sweep.pair_exclude")
        _unknown(t, ("metric", "above"), "sweep.pair_exclude")
        if "metric" not in t or "above" not in t:
            raise _Issue("sweep.pair_exclude",
                         'expected { metric = "<metric of sweep.metrics>", above = <number> }')
        em = _names([t["metric"]], "sweep.pair_exclude.metric", metrics, "metric (of sweep.metrics)")[0]
        if not _is_num(t["above"]):
            raise _Issue("sweep.pair_exclude.above", f"expected a number, got {_what(t['above'])}")
        pair_exclude = (em, float(t["above"]))
    figure = None
    if "figure" in sw:
        figure = _str(sw["figure"], "sweep.figure")
        if figure not in FIGURES:
            raise _Issue("sweep.figure", f"unknown figure {figure!r} (known: {', '.join(FIGURES)})")
    sweep = Sweep(
        name=name,
        description=description,
        source=source,
        base_label=base_label,
        base_data=base_data,
        resolved=resolved,
        fixed=fixed,
        axes=tuple(axes),
        metrics=metrics,
        summary_metrics=summary_metrics,
        split_by=split_by,
        backend=backend,
        workers=workers,
        pair=pair,
        pair_reference=pair_reference,
        pair_metrics=pair_metrics,
        sample=sample,
        pair_exclude=pair_exclude,
        figure=figure,
    )
    for group in sweep.groups():
        n = {len(ax.values) for ax in group}
        if len(n) > 1:
            i = next(j for j, ax in enumerate(axes) if ax is group[-1])
            raise _Issue(
                f"axis[{i}].zip",
                f"zip group {group[0].zip!r} has axes of different lengths "
                f"({', '.join(f'{ax.name}: {len(ax.values)}' for ax in group)})",
            )
    return sweep


def _pairing(
    sw: Mapping[str, Any], axes: list[Axis], metrics: tuple[str, ...], summary_metrics: tuple[str, ...]
) -> tuple[str | None, int, tuple[str, ...], tuple[int, int] | None]:
    """[sweep] pair, pair_reference, pair_metrics and sample, checked."""
    pair, ref, pair_metrics = None, 0, ()
    if "pair" in sw:
        pair = _str(sw["pair"], "sweep.pair")
        known = [ax.name for ax in axes]
        if pair not in known:
            close = difflib.get_close_matches(pair, known, n=1, cutoff=0.6)
            hint = f"did you mean {close[0]!r}?" if close else f"axes: {', '.join(known) or 'none'}"
            raise _Issue("sweep.pair", f"not an axis name {pair!r} ({hint})")
        ax = next(a for a in axes if a.name == pair)
        if ax.zip is not None:
            raise _Issue("sweep.pair", f"axis {pair!r} is in zip group {ax.zip!r}: its pairs would differ in "
                         "more than one key")
        if len(ax.values) < 2:
            raise _Issue("sweep.pair", f"axis {pair!r} has one value: nothing to pair")
        if "pair_reference" not in sw:
            raise _Issue("sweep.pair_reference", f"required with pair (one of: "
                         f"{', '.join(ax.label(i) for i in range(len(ax.values)))})")
        r = sw["pair_reference"]
        hits = [i for i in range(len(ax.values)) if r == ax.values[i] or r == ax.label(i)]
        if not hits:
            shown = repr(r) if isinstance(r, str) else _what(r)
            raise _Issue("sweep.pair_reference", f"{shown} is not a value of axis {pair!r} (values: "
                         f"{', '.join(ax.label(i) for i in range(len(ax.values)))})")
        ref = hits[0]
        pair_metrics = (_names(sw["pair_metrics"], "sweep.pair_metrics", metrics, "metric (of sweep.metrics)")
                        if "pair_metrics" in sw else summary_metrics)
    else:
        for k in ("pair_reference", "pair_metrics"):
            if k in sw:
                raise _Issue(f"sweep.{k}", 'only with pair = "<axis name>"')
    sample = None
    if "sample" in sw:
        t = _table(sw["sample"], "sweep.sample")
        _unknown(t, ("n", "seed"), "sweep.sample")
        for k in ("n", "seed"):
            v = t.get(k)
            if isinstance(v, bool) or not isinstance(v, int) or v < (1 if k == "n" else 0):
                low = 1 if k == "n" else 0
                raise _Issue(f"sweep.sample.{k}", f"expected an integer >= {low}, got {_what(v)}")
        sample = (t["n"], t["seed"])
    return pair, ref, pair_metrics, sample


def check_backend(value: Any, path: str = "--backend") -> str:
    """A known backend name, or an _Issue / ConfigError naming the known ones."""
    if not isinstance(value, str) or value not in BACKENDS:
        close = difflib.get_close_matches(str(value), list(BACKENDS), n=1, cutoff=0.5)
        hint = f"did you mean {close[0]!r}? " if close else ""
        what = f"unknown backend {value!r} ({hint}known: {', '.join(BACKENDS)})"
        if path.startswith("--"):
            raise ConfigError(f"{path}: {what}")
        raise _Issue(path, what)
    return value


def _axis(
    t: Mapping[str, Any],
    path: str,
    base: dict[str, Any],
    resolved: dict[str, Any],
    label: str,
    fixed: dict[str, Any],
) -> Axis:
    _unknown(t, AXIS_KEYS, path)
    if "key" not in t:
        raise _Issue(
            f"{path}.key", 'required key missing (the scenario key to sweep, e.g. "disturbance.sigma")'
        )
    key = _str(t["key"], f"{path}.key")
    try:
        parse_path(key)
    except ValueError as exc:
        raise _Issue(f"{path}.key", str(exc)) from None
    if key in fixed:
        raise _Issue(f"{path}.key", f"{key!r} is also fixed in [set]")
    given = [k for k in ("values", "range", "random") if k in t]
    if len(given) != 1:
        raise _Issue(
            path,
            "give exactly one of values = [...], range = {start, stop, step | num} or random = {...}"
            + (f" (got {', '.join(given)})" if given else ""),
        )
    how = given[0]
    if how == "values":
        values = listed_values(t["values"], f"{path}.values")
    elif how == "range":
        values = range_values(_table(t["range"], f"{path}.range"), f"{path}.range")
    else:
        values = random_values(_table(t["random"], f"{path}.random"), f"{path}.random")
    if not values:
        raise _Issue(f"{path}.{how}", "empty axis: it gives no values")
    seen: dict[str, int] = {}
    for i, v in enumerate(values):
        c = json.dumps(v, sort_keys=True)
        if c in seen:
            raise _Issue(
                f"{path}.{how}", f"value {format_value(v)} appears twice (entries {seen[c]} and {i})"
            )
        seen[c] = i

    scale = t.get("scale", False)
    if not isinstance(scale, bool):
        raise _Issue(f"{path}.scale", f"expected true or false, got {_what(scale)}")
    probe_value = values[0]
    if scale:
        found, b = get_path(base, key, resolved)
        if not found or not _num_array(b):
            raise _Issue(f"{path}.scale", f"the base value of {key!r} is not a number or an array of numbers")
        for i, f in enumerate(values):
            if not (
                _is_num(f)
                or (
                    isinstance(b, list)
                    and isinstance(f, list)
                    and len(f) == len(b)
                    and all(_is_num(x) for x in f)
                )
            ):
                raise _Issue(f"{path}.{how}[{i}]", f"a scale factor must be a number, got {_what(f)}")
        probe_value = multiply(b, values[0])

    probe = copy.deepcopy(base)
    try:
        set_path(probe, key, copy.deepcopy(probe_value), resolved)
    except ValueError as exc:
        raise _Issue(f"{path}.key", str(exc)) from None
    unknown = _unknown_key_error(_check_scenario(probe, label), key)
    if unknown is not None:
        raise _Issue(f"{path}.key", f"{key!r} is not a scenario key: {label}: {unknown}")

    labels = None
    if "labels" in t:
        raw = t["labels"]
        if not isinstance(raw, list) or not all(isinstance(x, str) for x in raw):
            raise _Issue(f"{path}.labels", f"expected an array of strings, got {_what(raw)}")
        if len(raw) != len(values):
            raise _Issue(f"{path}.labels", f"expected {len(values)} labels (one per value), got {len(raw)}")
        if len(set(raw)) != len(raw):
            raise _Issue(f"{path}.labels", "labels must be distinct")
        labels = tuple(raw)
    name = _str(t.get("name", key), f"{path}.name")
    if not name.strip():
        raise _Issue(f"{path}.name", "must not be empty")
    zip_group = t.get("zip")
    if zip_group is not None:
        zip_group = _str(zip_group, f"{path}.zip")
    summary = t.get("summary", key != "simulation.seed" and len(values) <= MAX_SUMMARY_VALUES)
    if not isinstance(summary, bool):
        raise _Issue(f"{path}.summary", f"expected true or false, got {_what(summary)}")
    return Axis(
        key=key, name=name, values=tuple(values), labels=labels, scale=scale, zip=zip_group, summary=summary
    )
