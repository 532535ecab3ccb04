"""A sweep's design: its axes, the runs they expand to (scenario dict and run id each), the metric columns.

The sweep file that gives them is parsed and checked by :mod:`auv_mujoco.sweeps.spec`.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import itertools
import json
import math
import numbers
from collections.abc import Mapping
from typing import Any

from auv_mujoco.errors import ConfigError
from auv_mujoco.sweeps.keypath import get_path, set_path

__all__ = [
    "BACKENDS",
    "DEFAULT_METRICS",
    "FIXED_COLUMNS",
    "METRIC_KEYS",
    "Axis",
    "RunSpec",
    "Sweep",
    "format_value",
    "multiply",
    "run_id",
]

BACKENDS = ("local", "ray")

METRIC_KEYS = (
    "settle_time_s",
    "max_hull_distance_m",
    "max_hull_distance_after_transient_m",
    "all_inside_fraction",
    "max_target_error_m",
    "max_z1_norm",
    "tau_peak_N",
    "tau_l2",
    "tau_tv_transient",
    "tau_turns_transient",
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
    "oscillation_band_N",
    "min_clearance_m",
    "collision_count",
    "overlap_time_s",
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
        pair_id: with ``[sweep] pair``: the run id of the pair's reference run (the run that differs from this
            one only in the pair axis' key, which has the reference value there); None without pairing.
    """

    index: int
    run_id: str
    params: dict[str, Any]
    labels: dict[str, str]
    data: dict[str, Any] = dataclasses.field(repr=False)
    pair_id: str | None = None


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
        pair: the name of the paired axis (None: no pairing); pair_reference: the index of its reference
            value;
            pair_metrics: the metrics whose per-pair ratios are tabulated (``<metric>_ratio`` columns).
        pair_exclude: (metric, bound): a pair where either run's metric exceeds the bound (a run that blew up
            without being caught as diverged) gets no ratios; None: none excluded.
        sample: (n, seed): run a seeded random sample of n cells of the product of the other axes (every cell
            once at most, each crossed with every value of the paired axis); None: every cell.
        figure: an extra figure of the campaign ("margins": :mod:`auv_mujoco.studies.margins`); None: none.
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
    pair: str | None = None
    pair_reference: int = 0
    pair_metrics: tuple[str, ...] = ()
    sample: tuple[int, int] | None = None
    pair_exclude: tuple[str, float] | None = None
    figure: str | None = None

    @property
    def n_runs(self) -> int:
        sizes = [len(g[0].values) for g in self.groups()]
        n_pair = 1
        if self.pair is not None:
            n_pair = len(self.axis(self.pair).values)
            sizes = [s for g, s in zip(self.groups(), sizes, strict=True) if g[0].name != self.pair]
        cells = math.prod(sizes)
        if self.sample is not None:
            cells = min(cells, self.sample[0])
        return cells * n_pair

    def _cells(self) -> list[tuple[int, ...]]:
        """The chosen combinations (one value index per group), in sweep order (the first group slowest)."""
        groups = self.groups()
        sizes = [len(g[0].values) for g in groups]
        if self.sample is None:
            return list(itertools.product(*(range(s) for s in sizes)))
        import numpy as np

        free = [k for k, g in enumerate(groups) if g[0].name != self.pair]
        n_free = math.prod(sizes[k] for k in free)
        n, seed = self.sample
        keep = np.random.default_rng(seed).choice(n_free, size=min(n, n_free), replace=False)
        shape = [sizes[k] for k in free]
        # the kept combinations of the free groups, each with every value of the paired group (at most one), in
        # the order of the full product: the lexicographic order of the index tuples
        kept = list(zip(*(x.tolist() for x in np.unravel_index(keep, shape)), strict=True)) if free else [()]
        paired = [k for k in range(len(groups)) if k not in free]
        if not paired:
            return sorted(kept)
        p = paired[0]
        return sorted(c[:p] + (j,) + c[p:] for c in kept for j in range(sizes[p]))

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

    def scaled(self, ax: Axis, factor: Any) -> Any:
        """The value of a scale axis' key for one factor: the base value times the factor (the factor when
        the key has no base value)."""
        found, base = get_path(self.base_data, ax.key, self.resolved)
        return multiply(base, factor) if found else factor

    def cell_data(self, choice: Mapping[int, int], *, duration_s: float | None = None) -> dict[str, Any]:
        """The scenario dict of one cell, as :meth:`runs` builds it: ``choice`` maps a group's index
        (:meth:`groups`) to the index of its value; a group left out keeps the base scenario's value."""
        return self._data(self.groups(), choice, duration_s)

    def _data(self, groups: list[list[Axis]], choice: Mapping[int, int], duration_s: float | None) -> dict[str, Any]:
        data = copy.deepcopy(self.base_data)
        for k, i in choice.items():
            for ax in groups[k]:
                value = ax.values[i]
                target = self.scaled(ax, value) if ax.scale else value
                set_path(data, ax.key, copy.deepcopy(target), self.resolved)
        if duration_s is not None:
            set_path(data, "simulation.duration_s", float(duration_s), self.resolved)
        return data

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
        pair_group = next((k for k, g in enumerate(groups) if g[0].name == self.pair), None)
        cells = self._cells()
        ids: dict[tuple[int, ...], str] = {}
        out = []
        for index, choice in enumerate(cells):
            data = self._data(groups, dict(enumerate(choice)), duration_s)
            params, labels = {}, {}
            for group, i in zip(groups, choice, strict=True):
                for ax in group:
                    params[ax.name] = ax.values[i]
                    labels[ax.name] = ax.label(i)
            out.append(RunSpec(index=index, run_id=run_id(data), params=params, labels=labels, data=data))
            ids[choice] = out[-1].run_id
        if pair_group is not None:  # pair id: the run id of the cell with the pair axis' reference value
            for k, (run, choice) in enumerate(zip(out, cells, strict=True)):
                ref = choice[:pair_group] + (self.pair_reference,) + choice[pair_group + 1:]
                out[k] = dataclasses.replace(run, pair_id=ids[ref])
        return out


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


def multiply(base: Any, factor: Any) -> Any:
    """A base value (a number or nested arrays of numbers) times a factor (a number or an array of the same
    length), elementwise, as floats."""
    if isinstance(base, (list, tuple)):
        if isinstance(factor, (list, tuple)):
            return [multiply(b, f) for b, f in zip(base, factor, strict=True)]
        return [multiply(b, factor) for b in base]
    return float(base) * float(factor)
