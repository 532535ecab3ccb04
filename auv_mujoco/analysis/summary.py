"""Summary metrics of a run (metrics.json) and the evaluation of a scenario's [checks] bounds.

All numbers are pure functions of the recorded arrays (auv_mujoco.analysis.metrics), so `run`, `check`, `compare`,
the figures and the tests compute them the same way.
"""

from __future__ import annotations

import functools
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from importlib import metadata
from typing import Any

import numpy as np

from auv_mujoco.analysis import metrics
from auv_mujoco.analysis.clearance import collisions
from auv_mujoco.loop.closed_loop import RunResult
from auv_mujoco.scenario.model import CHECK_KEYS
from controllers.registry import law_source

PACKAGES = ("auv-mujoco", "mujoco", "dm-control", "numpy", "scipy", "rerun-sdk")


def package_versions() -> dict[str, str]:
    """The installed versions of PACKAGES (a copy: read once per process, about 35 ms, which a sweep of short runs
    would pay for every run)."""
    return dict(_package_versions())


@functools.cache
def _package_versions() -> tuple[tuple[str, str], ...]:
    out = []
    for name in PACKAGES:
        try:
            out.append((name, metadata.version(name)))
        except metadata.PackageNotFoundError:
            out.append((name, "not installed"))
    return tuple(out)


def _finite_or_none(x: float | None) -> float | None:
    """x as a float, or None when it is undefined (None, NaN) or infinite: what metrics.json and sweep rows hold."""
    return float(x) if x is not None and math.isfinite(x) else None


def compute_summary(result: RunResult) -> dict[str, Any]:
    """The metrics.json dictionary (SI units; None where a value is undefined, e.g. never settled).

    Definitions (README "metrics.json"):
      settle_time_s: first time after which ||z1|| (all followers stacked) stays below
        settle_fraction * ||z1(0)||; max_hull_distance_m and max_target_error_m are maxima over
        [settle_time_s, end].
      max_z1_norm: the steady-state maximum of ||z1|| over [max(settle_time_s, transient_s), end] (after
        settling it is below the settle threshold by definition, so the steady window is what says more).
      max_hull_distance_after_transient_m: the maximum hull distance over (transient_s, end], settled or not
        (whether the followers stay contained, e.g. with a slow channel whose steady ||z1|| offset never settles).
      tau_peak_N, tau_l2: peak and truncated L2 norm of ||tau(t)|| (stacked) over the run.
      tau_tv_transient, tau_turns_transient: Fig. 7's oscillations of ||tau(t)|| (stacked) over [0,
        transient_s]: its total variation sum |d||tau|||, N, and the number of its reversals by at least
        oscillation_band_N (metrics.turning_points: sign changes of d||tau||/dt whose swing is >= the band).
      w_hat_dot_l2: truncated L2 norm of What_dot, sqrt(sum_i int ||What_dot_i||_F^2 dt).
      f_rms_error_transient / _after_transient: RMS over followers and axes of f_hat - f over
        [0, transient_s] and [transient_s, end]; f_rms_* the RMS of f over the same windows (relative errors).
      min_clearance_m, collision_count, overlap_time_s: the smallest hull-to-hull clearance over the run, the
        contacts begun and the time with some hulls overlapping (auv_mujoco.analysis.clearance.collisions).
    """
    sc, a = result.scenario, result.arrays
    t = a["t_s"]
    out: dict[str, Any] = {
        "scenario": sc.name,
        "controller": sc.controller.kind,
        "seed": sc.simulation.seed,
        "status": result.status,
        "error": result.error,
        "duration_s": sc.simulation.duration_s,
        "simulated_s": result.simulated_s,
        "steps": result.steps,
        "samples": len(t),
        "wall_time_s": result.wall_time_s,
        "real_time_factor": _finite_or_none(result.real_time_factor),
        "versions": package_versions(),
        "laws": [law_source(kind) for kind in dict.fromkeys(sc.controller_of(i).kind for i in range(len(sc.followers)))],
        "n_followers": len(sc.followers),
        "n_leaders": len(sc.leaders),
    }
    if result.network is not None:
        out["network"] = result.network
    if len(t) < 2:
        return out
    z1n = metrics.norm_per_sample(a["z1"])
    settle = metrics.settle_time(z1n, t, sc.metrics.settle_fraction * z1n[0])
    after = t >= settle if math.isfinite(settle) else np.zeros_like(t, dtype=bool)
    tau_n = metrics.norm_per_sample(a["tau"])
    target_err = metrics.target_error(a["eta"], a["target_eta"])
    # a law that records neither What_dot nor f_hat: their metrics are NaN (null in metrics.json)
    w_dot = (np.sqrt(np.sum(a["w_hat_dot_norm"] ** 2, axis=1)) if "w_hat_dot_norm" in a
             else np.full(len(t), np.nan))
    trans = t <= sc.metrics.transient_s
    err = a["f_hat"] - a["f"] if "f_hat" in a else np.full(np.shape(a["f"]), np.nan)

    steady = after & (t >= sc.metrics.transient_s)

    def window_max(x: np.ndarray, mask: np.ndarray = after) -> float | None:
        return float(np.max(x[mask])) if mask.any() else None

    def window_rms(x: np.ndarray, mask: np.ndarray) -> float | None:
        if not mask.any():
            return None
        return float(np.sqrt(np.mean(_window(x, mask) ** 2)))

    out.update(
        {
            "z1_norm_initial": float(z1n[0]),
            "settle_fraction": sc.metrics.settle_fraction,
            "settle_time_s": _finite_or_none(settle),
            "max_hull_distance_m": window_max(a["hull_distance_m"]),
            # for runs that never settle: how far out the fleet gets after the transient, and how often it is in
            "max_hull_distance_after_transient_m": window_max(a["hull_distance_m"], ~trans),
            "all_inside_fraction": float(np.mean(np.all(a["hull_distance_m"] <= INSIDE_TOL_M, axis=1))),
            "max_target_error_m": window_max(target_err),
            "max_z1_norm": window_max(z1n, steady),
            "tau_peak_N": float(np.max(tau_n)),
            "tau_l2": metrics.l2_norm(tau_n, t),
            "w_hat_dot_l2": _finite_or_none(metrics.l2_norm(w_dot, t)),  # null for a law without What
            "transient_s": sc.metrics.transient_s,
            "oscillation_band_N": sc.metrics.oscillation_band_N,
            "tau_tv_transient": metrics.total_variation(_window(tau_n, trans)),
            "tau_turns_transient": metrics.turning_points(
                _window(tau_n, trans), sc.metrics.oscillation_band_N
            ),
            "f_rms_transient": window_rms(a["f"], trans),
            "f_rms_error_transient": _finite_or_none(window_rms(err, trans)),
            "f_rms_after_transient": window_rms(a["f"], ~trans),
            "f_rms_error_after_transient": _finite_or_none(window_rms(err, ~trans)),
        }
    )
    if "clearance_m" in a:
        out.update(collisions(a["clearance_m"], t))
    if "thrust_N" in a:
        out.update(thruster_summary(result))
    return out


def thruster_summary(result: RunResult) -> dict[str, Any]:
    """Thruster metrics (docs/thrusters.md), only with thrusters; `tau` is then the achieved force.

      thrust_saturation_fraction: fraction of (sample, thruster) pairs in which the allocation had to clip the
        thruster's share (over every follower's real thrusters); thrust_saturation_per_thruster: the same per
        "<follower>/<thruster>".
      thrust_energy_J: sum over thrusters of int |T v_axis| dt (v_axis: the thruster point's speed along its
        axis); tau_cmd_peak_N, tau_cmd_l2: peak and L2 of the law's command ||tau_cmd|| (tau_peak_N, tau_l2 are
        the achieved force's).
    """
    sc, a = result.scenario, result.arrays
    t = a["t_s"]
    n = a["thrust_N"].shape[2]
    m = len(sc.followers)
    present = np.zeros((m, n), dtype=bool)
    pos, ang = np.zeros((m, n, 2)), np.zeros((m, n))
    for i, f in enumerate(sc.followers):
        for j, th in enumerate(f.vehicle.thrusters):
            present[i, j] = True
            pos[i, j], ang[i, j] = th.position_m, th.angle_rad
    overall, per = metrics.saturation_fraction(a["thrust_saturated"], present)
    speed = metrics.thruster_axis_speed(a["nu"], pos, ang)
    tau_cmd_n = metrics.norm_per_sample(a["tau_cmd"])
    per_named = {f"{f.name}/{th.label(j)}": float(per[i, j])
                 for i, f in enumerate(sc.followers) for j, th in enumerate(f.vehicle.thrusters)}
    return {
        "thrust_saturation_fraction": overall,
        "thrust_saturation_per_thruster": per_named,
        "thrust_energy_J": metrics.thrust_energy(np.where(present, a["thrust_N"], 0.0), speed, t),
        "thrust_peak_N": float(np.max(np.abs(a["thrust_N"]))),
        "tau_cmd_peak_N": float(np.max(tau_cmd_n)),
        "tau_cmd_l2": metrics.l2_norm(tau_cmd_n, t),
    }


def _window(x: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """x[mask] for a mask over samples; a view (no copy) when the mask is one run of samples, as a time window
    is (the same elements in the same layout, so every reduction over it gives the same value)."""
    idx = np.flatnonzero(mask)
    if idx[-1] - idx[0] + 1 == idx.size:
        return x[idx[0]:idx[-1] + 1]
    return x[mask]


# the summary key each check bound is compared with
CHECK_TO_METRIC = {
    "settle_time_s": "settle_time_s",
    "max_hull_distance_m": "max_hull_distance_m",
    "max_hull_distance_after_transient_m": "max_hull_distance_after_transient_m",
    "max_target_error_m": "max_target_error_m",
    "max_z1_norm": "max_z1_norm",
    "max_tau_norm_N": "tau_peak_N",
    "max_w_hat_dot_l2": "w_hat_dot_l2",
    "max_saturation_fraction": "thrust_saturation_fraction",
    "max_thrust_energy_J": "thrust_energy_J",
    "min_clearance_m": "min_clearance_m",
}
LOWER_CHECKS = ("min_clearance_m",)
"""Checks that are lower limits (measured >= limit); every other check is an upper limit."""
THRUSTER_CHECKS = ("max_saturation_fraction", "max_thrust_energy_J")
"""Checks measured only when the followers have thrusters (absent otherwise: the check fails, saying so)."""
assert set(CHECK_TO_METRIC) == set(CHECK_KEYS)


@dataclass(frozen=True)
class CheckResult:
    name: str
    measured: float | None
    limit: float
    passed: bool
    note: str = ""

    def line(self) -> str:
        m = "n/a" if self.measured is None else f"{self.measured:.6g}"
        mark = "PASS" if self.passed else "FAIL"
        return f"{mark}  {self.name:<22} measured {m:>12}  limit {self.limit:.6g}" + (
            f"  ({self.note})" if self.note else ""
        )


AFTER_TRANSIENT = ("max_z1_norm", "max_hull_distance_after_transient_m")
"""Metrics over windows that begin at metrics.transient_s: undefined in a run that ends before it."""


def _why_undefined(metric: str, summary: dict[str, Any]) -> str:
    """Why a metric of an ok run is undefined (null), for the check that reads it."""
    if metric in {CHECK_TO_METRIC[c] for c in THRUSTER_CHECKS}:
        return "no thrusters declared"
    transient_s, end_s = summary.get("transient_s"), summary.get("simulated_s")
    if (metric in AFTER_TRANSIENT and transient_s is not None and end_s is not None and end_s <= transient_s
            and (metric != "max_z1_norm" or summary.get("settle_time_s") is not None)):
        return f"the run ends at {end_s:g} s, before metrics.transient_s = {transient_s:g} s"
    if summary.get("settle_time_s") is None:
        return "never settled"
    return "undefined in this run"


def evaluate_checks(summary: dict[str, Any], checks: dict[str, float]) -> list[CheckResult]:
    """Each bound is an upper limit, measured <= limit, except LOWER_CHECKS' (measured >= limit). An undefined measurement (a run that never settled,
    or that stopped early) fails, with the reason."""
    out = []
    status = summary.get("status", "ok")
    for name, limit in checks.items():
        value = summary.get(CHECK_TO_METRIC[name])
        if status != "ok":
            out.append(CheckResult(name, value, limit, False, f"run {status}"))
        elif value is None:
            out.append(CheckResult(name, None, limit, False, _why_undefined(CHECK_TO_METRIC[name], summary)))
        elif name in LOWER_CHECKS:
            out.append(CheckResult(name, float(value), limit, bool(value >= limit), "lower limit"))
        else:
            out.append(CheckResult(name, float(value), limit, bool(value <= limit)))
    return out


# ----------------------------------------------------------------------------------------------- comparison
INSIDE_TOL_M = 1e-6
"""all_inside_fraction: a follower within this of the leaders' hull counts as inside, m (the recording's
inside_hull uses the same 1e-6 m)."""

RATIO_METRICS = (
    "tau_peak_N",
    "tau_l2",
    "tau_tv_transient",
    "w_hat_dot_l2",
    "f_rms_error_transient",
    "settle_time_s",
    "max_z1_norm",
    "max_hull_distance_m",
    "max_target_error_m",
    "max_hull_distance_after_transient_m",
    "all_inside_fraction",
    "thrust_saturation_fraction",
    "thrust_energy_J",
    "tau_cmd_peak_N",
)
"""The summary keys ``compare`` divides by the reference law's (comparison.json ``ratios``; the thruster keys are
null without thrusters)."""

PAIR_RATIO_METRICS = ("tau_peak_N", "tau_l2", "w_hat_dot_l2", "f_rms_error_transient", "settle_time_s")
"""The keys of comparison.json's ``ratio_pndsc_over_ndsc`` (written when both built-in laws ran)."""

BUILTIN_PAIR = ("ndsc", "pndsc")
_RESERVED_NAMES = frozenset({"comparison.json"})


def law_dir_names(kinds: Sequence[str]) -> list[str]:
    """A folder name per law, safe and unique, for ``compare``'s DIR/<name>/.

    The name is the class name lowercased for an import path or a file (``"my_pkg.laws:MyLaw"`` and
    ``"laws/my_law.py:MyLaw"`` give ``mylaw``), else the kind itself lowercased (``"pndsc"``, ``"dsc-model"``, an
    entry point's name; a bare file ``"laws/my_law.py"`` gives ``my_law``);
    only letters, digits, '.', '_' and '-' are kept. A name already taken (two classes of the same name from
    two files), or that of a built-in law for a law that is not that built-in, gets ``-2``, ``-3``...

    Args:
        kinds: the law names as given (``--controllers``), distinct.

    Returns:
        One name per kind, in order.
    """
    out: list[str] = []
    taken = set(_RESERVED_NAMES)
    for kind in kinds:
        text = kind.strip()
        if ":" in text:
            text = text.rsplit(":", 1)[1]
        else:
            text = re.split(r"[\\/]", text)[-1]
            text = text[:-3] if text.lower().endswith(".py") else text
        base = re.sub(r"[^a-z0-9._-]+", "_", text.lower()).strip("._-")[:60] or "law"
        name, n = base, 1
        while name in taken or (name in BUILTIN_PAIR and kind != name):
            n += 1
            name = f"{base}-{n}"
        taken.add(name)
        out.append(name)
    return out


def ratio(value: Any, reference: Any) -> float | None:
    """value / reference, or None where that is undefined (either missing or not finite, reference 0)."""
    if value is None or reference is None or isinstance(value, bool) or isinstance(reference, bool):
        return None
    try:
        v, r = float(value), float(reference)
    except (TypeError, ValueError):
        return None
    if not (math.isfinite(v) and math.isfinite(r)) or r == 0.0:
        return None
    return _finite_or_none(v / r)


def comparison_ratios(summaries: Mapping[str, Mapping[str, Any] | None], reference: str,
                      keys: Sequence[str] = RATIO_METRICS) -> dict[str, dict[str, float | None]]:
    """Each law's metrics divided by the reference law's: {law: {metric: law / reference or None}}.

    A law without a summary (not run: the comparison was interrupted before it) has None everywhere; so has
    every law if the reference has no summary.
    """
    ref = summaries.get(reference) or {}
    return {law: {k: ratio((s or {}).get(k), ref.get(k)) for k in keys} for law, s in summaries.items()}


def comparison_document(laws: Sequence[tuple[str, str]], summaries: Mapping[str, dict[str, Any]],
                        reference: str) -> dict[str, Any]:
    """comparison.json: every law's summary, the reference and the ratios to it.

    Keys: ``laws`` (in the order run: ``name`` = the folder, ``kind`` = the law as given, ``status``, "not
    run" for a law the comparison stopped before), ``reference`` (a name), ``ratio_metrics``, ``summaries``
    {name: metrics.json of that run}, ``ratios`` {name: {metric: name / reference}} (:func:`comparison_ratios`).
    When both built-in laws ran (``ndsc`` and ``pndsc``), also the earlier layout: ``pndsc`` and ``ndsc`` (their
    summaries) and ``ratio_pndsc_over_ndsc`` over :data:`PAIR_RATIO_METRICS`.

    Args:
        laws: (name, kind) per law, in order.
        summaries: the summary of each law that ran, by name.
        reference: the name of the reference law.
    """
    names = [n for n, _ in laws]
    if reference not in names:
        raise ValueError(f"reference {reference!r} is not one of the laws {names}")
    doc: dict[str, Any] = {
        "laws": [{"name": n, "kind": k, "status": summaries[n].get("status") if n in summaries else "not run"}
                 for n, k in laws],
        "reference": reference,
        "ratio_metrics": list(RATIO_METRICS),
        "summaries": {n: summaries[n] for n in names if n in summaries},
        "ratios": comparison_ratios({n: summaries.get(n) for n in names}, reference),
    }
    kinds = dict(laws)
    if all(kinds.get(b) == b and b in summaries for b in BUILTIN_PAIR):
        doc["pndsc"], doc["ndsc"] = summaries["pndsc"], summaries["ndsc"]
        doc["ratio_pndsc_over_ndsc"] = {k: ratio(summaries["pndsc"].get(k), summaries["ndsc"].get(k))
                                        for k in PAIR_RATIO_METRICS}
    return doc
