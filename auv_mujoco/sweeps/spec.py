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

Errors in the sweep file itself are one-line :class:`ConfigError` s, ``"<file>: <key.path>: <what>"``.
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import hashlib
import itertools
import json
import math
import numbers
import re
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from auv_mujoco.errors import ConfigError
from auv_mujoco.resources import find_shipped, scenarios_dir, shipped
from auv_mujoco.scenario import limits
from auv_mujoco.validation import Issue as _Issue
from auv_mujoco.validation import as_string as _str
from auv_mujoco.validation import as_table as _table
from auv_mujoco.validation import check_unknown_keys as _unknown
from auv_mujoco.validation import describe as _what
from auv_mujoco.validation import is_number as _is_num
from auv_mujoco.validation import one_line as _one_line

__all__ = [
    "BACKENDS",
    "DEFAULT_METRICS",
    "METRIC_KEYS",
    "Axis",
    "KeyPathError",
    "RunSpec",
    "Sweep",
    "find_sweep",
    "load_sweep",
    "loads_sweep",
    "run_id",
    "set_path",
    "shipped_sweeps",
]

BACKENDS = ("local", "ray")

METRIC_KEYS = (
    "settle_time_s",
    "max_hull_distance_m",
    "max_target_error_m",
    "max_z1_norm",
    "tau_peak_N",
    "tau_l2",
    "w_hat_dot_l2",
    "f_rms_transient",
    "f_rms_error_transient",
    "f_rms_after_transient",
    "f_rms_error_after_transient",
    "z1_norm_initial",
    "simulated_s",
    "steps",
    "samples",
    "duration_s",
    "real_time_factor",
    "settle_fraction",
    "transient_s",
    "n_followers",
    "n_leaders",
)
"""The numeric keys of :func:`auv_mujoco.analysis.summary.compute_summary` a sweep can tabulate (its ``wall_time_s``
is replaced by the whole run's wall time, always a column)."""

DEFAULT_METRICS = (
    "settle_time_s",
    "max_hull_distance_m",
    "max_target_error_m",
    "max_z1_norm",
    "tau_peak_N",
    "tau_l2",
    "w_hat_dot_l2",
    "f_rms_error_transient",
    "f_rms_error_after_transient",
    "simulated_s",
)

FIXED_COLUMNS = ("run_id", "index", "seed", "status", "error", "wall_time_s")
"""Columns every results table has besides the axes and the metrics."""

TOP_KEYS = ("sweep", "set", "axis")
SWEEP_KEYS = ("name", "description", "base", "metrics", "summary_metrics", "split_by", "backend", "workers")
AXIS_KEYS = ("key", "values", "range", "random", "scale", "labels", "name", "zip", "summary")
RANGE_KEYS = ("start", "stop", "step", "num")
RANDOM_KEYS = ("dist", "low", "high", "mean", "std", "n", "seed")
DISTRIBUTIONS = ("uniform", "loguniform", "normal", "integers")
MAX_SUMMARY_VALUES = 12
"""An axis with more distinct values is left out of the summary unless it says ``summary = true``."""


# ---------------------------------------------------------------------------------------------- data
@dataclasses.dataclass(frozen=True)
class Axis:
    """One swept key.

    Attributes:
        key: dotted scenario key path (``disturbance.sigma``, ``followers[0].eta0``).
        name: its column in the results table.
        values: the values in order (TOML values: numbers, strings, arrays...); with ``scale`` the factors.
        labels: display names of the values (None: formatted values).
        scale: each value multiplies the base value instead of replacing it.
        zip: its zip group (None: an axis of its own).
        summary: whether the summary groups the runs by this axis.
    """

    key: str
    name: str
    values: tuple[Any, ...]
    labels: tuple[str, ...] | None = None
    scale: bool = False
    zip: str | None = None
    summary: bool = True

    def label(self, i: int) -> str:
        """Display name of value i."""
        if self.labels is not None:
            return self.labels[i]
        text = format_value(self.values[i])
        return f"x{text}" if self.scale else text


@dataclasses.dataclass(frozen=True)
class RunSpec:
    """One combination of the axes.

    Attributes:
        index: its position in the sweep (the first axis varies slowest).
        run_id: hash of the scenario dict (stable across re-runs; resumes rely on it).
        params: axis name -> value (the factor for a scale axis).
        labels: axis name -> display label.
        data: the scenario as a TOML dict, overrides applied (validated by the worker).
    """

    index: int
    run_id: str
    params: dict[str, Any]
    labels: dict[str, str]
    data: dict[str, Any] = dataclasses.field(repr=False)


@dataclasses.dataclass(frozen=True)
class Sweep:
    """A validated sweep file.

    Attributes:
        name, description: from [sweep].
        source: path of the sweep file (or a label for text).
        base_label: how the base scenario is named in error messages (``paper.toml``).
        base_data: the base scenario's TOML dict with [set] applied.
        fixed: the [set] overrides, key path -> value.
        axes: in file order.
        metrics: compute_summary keys tabulated; summary_metrics: the ones summarised.
        split_by: an axis name, or None.
        backend, workers: defaults for the command line (None: not given).
    """

    name: str
    description: str
    source: str
    base_label: str
    base_data: dict[str, Any] = dataclasses.field(repr=False)
    resolved: dict[str, Any] = dataclasses.field(repr=False)
    fixed: dict[str, Any] = dataclasses.field(default_factory=dict)
    axes: tuple[Axis, ...] = ()
    metrics: tuple[str, ...] = DEFAULT_METRICS
    summary_metrics: tuple[str, ...] = DEFAULT_METRICS[:4]
    split_by: str | None = None
    backend: str | None = None
    workers: int | None = None

    @property
    def n_runs(self) -> int:
        n = 1
        for group in self.groups():
            n *= len(group[0].values)
        return n

    def groups(self) -> list[list[Axis]]:
        """The axes grouped by zip group (in order of first appearance); each group varies as one axis."""
        out: list[list[Axis]] = []
        where: dict[str, int] = {}
        for ax in self.axes:
            if ax.zip is None:
                out.append([ax])
            elif ax.zip in where:
                out[where[ax.zip]].append(ax)
            else:
                where[ax.zip] = len(out)
                out.append([ax])
        return out

    def axis(self, name: str) -> Axis:
        for ax in self.axes:
            if ax.name == name:
                return ax
        raise KeyError(name)

    def runs(self, *, duration_s: float | None = None) -> list[RunSpec]:
        """Every combination, in order, with its scenario dict and run id.

        Args:
            duration_s: overrides simulation.duration_s of every run (the command line's --duration), s.
        """
        if duration_s is not None:
            if any(ax.key == "simulation.duration_s" for ax in self.axes):
                raise ConfigError(
                    f"{self.source}: --duration: the sweep has an axis on simulation.duration_s"
                )
            if isinstance(duration_s, bool) or not (duration_s > 0 and math.isfinite(duration_s)):
                raise ConfigError(f"--duration: must be a finite number > 0, got {duration_s!r}")
        groups = self.groups()
        out = []
        for index, choice in enumerate(itertools.product(*(range(len(g[0].values)) for g in groups))):
            data = copy.deepcopy(self.base_data)
            params, labels = {}, {}
            for group, i in zip(groups, choice, strict=True):
                for ax in group:
                    value = ax.values[i]
                    params[ax.name] = value
                    labels[ax.name] = ax.label(i)
                    target = _scaled(self, ax, value) if ax.scale else value
                    set_path(data, ax.key, copy.deepcopy(target), self.resolved)
            if duration_s is not None:
                set_path(data, "simulation.duration_s", float(duration_s), self.resolved)
            out.append(RunSpec(index=index, run_id=run_id(data), params=params, labels=labels, data=data))
        return out


# ---------------------------------------------------------------------------------------------- helpers
def run_id(data: Mapping[str, Any]) -> str:
    """16 hex digits of the SHA-256 of the scenario dict as canonical JSON."""
    text = json.dumps(data, sort_keys=True, separators=(",", ":"), ensure_ascii=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def format_value(v: Any) -> str:
    """A compact display of an axis value: 0.5, 'pndsc', [10, 10, 2.5]."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, numbers.Integral):
        return str(int(v))
    if isinstance(v, numbers.Real):
        return f"{float(v):.6g}"
    if isinstance(v, str):
        return v
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(format_value(x) for x in v) + "]"
    if isinstance(v, Mapping):
        return "{" + ", ".join(f"{k} = {format_value(x)}" for k, x in v.items()) + "}"
    return str(v)


class KeyPathError(ValueError):
    """A key path that cannot be followed in a scenario dict."""


_SEGMENT = re.compile(r"([A-Za-z_][A-Za-z0-9_\-]*)((?:\[\d+\])*)")


def parse_path(path: str) -> list[str | int]:
    """``"followers[0].eta0[2]"`` -> ``["followers", 0, "eta0", 2]``.

    Raises:
        KeyPathError: not a dotted key path.
    """
    if not isinstance(path, str) or not path:
        raise KeyPathError("expected a dotted key path like 'disturbance.sigma'")
    out: list[str | int] = []
    for seg in path.split("."):
        m = _SEGMENT.fullmatch(seg)
        if not m:
            raise KeyPathError(
                f"{path!r} is not a key path: use names joined by '.', with [i] to pick an array entry "
                "(e.g. 'followers[0].eta0')"
            )
        out.append(m.group(1))
        out.extend(int(i) for i in re.findall(r"\[(\d+)\]", m.group(2)))
    return out


def _lookup(data: Any, tokens: list[str | int]) -> tuple[bool, Any]:
    node = data
    for t in tokens:
        if isinstance(t, int):
            if not isinstance(node, list) or t >= len(node):
                return False, None
        elif not isinstance(node, Mapping) or t not in node:
            return False, None
        node = node[t]
    return True, node


def get_path(
    data: Mapping[str, Any], path: str, resolved: Mapping[str, Any] | None = None
) -> tuple[bool, Any]:
    """(found, value) at a key path, looked up in data, then in the resolved (every default) dict."""
    tokens = parse_path(path)
    found, value = _lookup(data, tokens)
    if not found and resolved is not None:
        found, value = _lookup(resolved, tokens)
    return found, value


def set_path(data: dict[str, Any], path: str, value: Any, resolved: Mapping[str, Any] | None = None) -> None:
    """Write value at a key path of a TOML dict, in place.

    A missing table on the way is created; a missing array that an index needs is copied from ``resolved``
    (the base scenario with every default written out), so ``vehicle.d_lin[0]`` works when the file leaves
    ``d_lin`` at its default.

    Raises:
        KeyPathError: the path cannot be followed (an index past the end of an array, a key under a value).
    """
    tokens = parse_path(path)
    node: Any = data
    rnode: Any = resolved
    done: list[str | int] = []
    for j, t in enumerate(tokens):
        last = j == len(tokens) - 1
        nxt = None if last else tokens[j + 1]
        where = _fmt_tokens(done) or "the top level"
        rchild = None
        if isinstance(t, int):
            if not isinstance(node, list):
                raise KeyPathError(f"{where} is not an array, cannot take entry [{t}]")
            if t >= len(node):
                raise KeyPathError(f"{where} has {len(node)} entries, there is no [{t}]")
            if isinstance(rnode, list) and t < len(rnode):
                rchild = rnode[t]
            if last:
                node[t] = value
                return
        else:
            if not isinstance(node, dict):
                raise KeyPathError(f"{where} is a value, not a table: it has no key {t!r}")
            if isinstance(rnode, Mapping):
                rchild = rnode.get(t)
            if last:
                node[t] = value
                return
            if t not in node:
                if isinstance(nxt, int):
                    if not isinstance(rchild, list):
                        raise KeyPathError(
                            f"{_fmt_tokens([*done, t])} is not set in the base scenario: give the whole "
                            "array instead of one entry"
                        )
                    node[t] = copy.deepcopy(rchild)
                else:
                    node[t] = {}
        node = node[t]
        rnode = rchild
        done.append(t)


def _fmt_tokens(tokens: list[str | int]) -> str:
    out = ""
    for t in tokens:
        out += f"[{t}]" if isinstance(t, int) else (f".{t}" if out else t)
    return out


def _scaled(sweep: Sweep, ax: Axis, factor: Any) -> Any:
    found, base = get_path(sweep.base_data, ax.key, sweep.resolved)
    return _multiply(base, factor) if found else factor


def _multiply(base: Any, factor: Any) -> Any:
    if isinstance(base, (list, tuple)):
        if isinstance(factor, (list, tuple)):
            return [_multiply(b, f) for b, f in zip(base, factor, strict=True)]
        return [_multiply(b, factor) for b in base]
    return float(base) * float(factor)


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
    from auv_mujoco.scenario.io import shipped_scenarios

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
    return data, label


def _check_scenario(data: Mapping[str, Any], label: str) -> str | None:
    """The loader's error for this scenario dict (without the file label), or None when valid."""
    from auv_mujoco.scenario.io import parse_scenario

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
    from auv_mujoco.scenario.io import dump_scenario, parse_scenario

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
        values = _values(t["values"], f"{path}.values")
    elif how == "range":
        values = _range(_table(t["range"], f"{path}.range"), f"{path}.range")
    else:
        values = _random(_table(t["random"], f"{path}.random"), f"{path}.random")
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
        probe_value = _multiply(b, values[0])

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


def _values(v: Any, path: str) -> list[Any]:
    if not isinstance(v, list):
        raise _Issue(path, f"expected an array of values, got {_what(v)}")
    return list(v)


def _number(t: Mapping[str, Any], key: str, path: str) -> float | int:
    if key not in t:
        raise _Issue(f"{path}.{key}", "required key missing")
    v = t[key]
    if not _is_num(v) or not math.isfinite(float(v)):
        raise _Issue(f"{path}.{key}", f"expected a finite number, got {_what(v)}")
    return v


def _clean(x: float) -> float:
    """Round away the last-bit noise of start + i * step (0.30000000000000004 -> 0.3)."""
    return float(f"{x:.12g}")


def _range(t: Mapping[str, Any], path: str) -> list[Any]:
    _unknown(t, RANGE_KEYS, path)
    start, stop = _number(t, "start", path), _number(t, "stop", path)
    if "step" in t and "num" in t:
        raise _Issue(path, "give step or num, not both")
    if "num" in t:
        num = t["num"]
        if isinstance(num, bool) or not isinstance(num, int) or num < 0:
            raise _Issue(f"{path}.num", f"expected an integer >= 0, got {_what(num)}")
        _at_most(num, f"{path}.num")
        if num == 1:
            return [_clean(float(start))]
        return [_clean(start + (stop - start) * i / (num - 1)) for i in range(num)]
    step = _number(t, "step", path) if "step" in t else 1
    if step == 0:
        raise _Issue(f"{path}.step", "must not be 0")
    if all(isinstance(x, int) for x in (start, stop, step)):
        _at_most(len(range(start, stop, step)), path)
        return list(range(start, stop, step))
    n = max(0, math.ceil((stop - start) / step - 1e-9))
    _at_most(n, path)
    return [_clean(start + i * step) for i in range(n)]


def _at_most(n: int, path: str) -> None:
    """Refuse an axis of more values than one sweep may hold (limits.MAX_ITEMS), before building it."""
    if n > limits.MAX_ITEMS:
        raise _Issue(path, f"gives {n} values, more than the {limits.MAX_ITEMS} one axis may hold; split the sweep")


def _random(t: Mapping[str, Any], path: str) -> list[Any]:
    import numpy as np

    _unknown(t, RANDOM_KEYS, path)
    dist = t.get("dist", "uniform")
    if dist not in DISTRIBUTIONS:
        close = difflib.get_close_matches(str(dist), list(DISTRIBUTIONS), n=1, cutoff=0.6)
        hint = f"did you mean {close[0]!r}? " if close else ""
        raise _Issue(
            f"{path}.dist", f"unknown distribution {dist!r} ({hint}known: {', '.join(DISTRIBUTIONS)})"
        )
    if "n" not in t:
        raise _Issue(f"{path}.n", "required key missing (the number of samples)")
    n = t["n"]
    if isinstance(n, bool) or not isinstance(n, int) or n < 0:
        raise _Issue(f"{path}.n", f"expected an integer >= 0, got {_what(n)}")
    _at_most(n, f"{path}.n")
    seed = t.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise _Issue(f"{path}.seed", f"expected an integer >= 0, got {_what(seed)}")
    pair = ("mean", "std") if dist == "normal" else ("low", "high")
    for k in ("low", "high", "mean", "std"):
        if k in t and k not in pair:
            raise _Issue(f"{path}.{k}", f"not a parameter of {dist!r} (it takes {pair[0]} and {pair[1]})")
    a, b = (_param(t, k, path) for k in pair)
    shape = None
    if isinstance(a, list) or isinstance(b, list):
        la = len(a) if isinstance(a, list) else None
        lb = len(b) if isinstance(b, list) else None
        if la is not None and lb is not None and la != lb:
            raise _Issue(path, f"{pair[0]} and {pair[1]} have different lengths ({la} and {lb})")
        shape = la or lb
    a_arr, b_arr = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if dist == "normal":
        if np.any(b_arr < 0):
            raise _Issue(f"{path}.std", "must be >= 0")
    elif np.any(b_arr <= a_arr):
        raise _Issue(f"{path}.high", f"must be > low, got low {format_value(a)}, high {format_value(b)}")
    if dist == "loguniform" and np.any(a_arr <= 0):
        raise _Issue(f"{path}.low", "must be > 0 for a loguniform distribution")
    if dist == "integers":
        if not all(isinstance(x, int) and not isinstance(x, bool) for x in _flat([a, b])):
            raise _Issue(path, "low and high of 'integers' must be integers")
        if shape is None and n > b - a:
            raise _Issue(f"{path}.n", f"{n} distinct integers do not fit in [{a}, {b})")
    rng = np.random.default_rng(seed)
    size = (n,) if shape is None else (n, shape)
    if dist == "uniform":
        x = rng.uniform(a_arr, b_arr, size=size)
    elif dist == "loguniform":
        x = np.exp(rng.uniform(np.log(a_arr), np.log(b_arr), size=size))
    elif dist == "normal":
        x = rng.normal(a_arr, b_arr, size=size)
    else:
        if shape is None:  # distinct draws, so that e.g. random seeds never repeat a run
            return [int(v) for v in rng.choice(np.arange(a, b), size=n, replace=False)]
        x = rng.integers(a_arr.astype(np.int64), b_arr.astype(np.int64), size=size)
        return [v.tolist() for v in x]
    return [v.tolist() for v in x] if shape else [float(v) for v in x]


def _flat(v: Any) -> list[Any]:
    return [y for x in v for y in _flat(x)] if isinstance(v, list) else [v]


def _param(t: Mapping[str, Any], key: str, path: str) -> Any:
    if key not in t:
        raise _Issue(f"{path}.{key}", "required key missing")
    v = t[key]
    if _is_num(v) and math.isfinite(float(v)):
        return v
    if isinstance(v, list) and v and all(_is_num(x) and math.isfinite(float(x)) for x in v):
        return list(v)
    raise _Issue(f"{path}.{key}", f"expected a finite number or an array of them, got {_what(v)}")
