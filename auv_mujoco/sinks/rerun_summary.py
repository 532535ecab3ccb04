"""The ``/summary`` document of a recording: what ran, whether it passed, its key metrics and its checks.

Logged static as Markdown (a TextDocument), shown first in the default blueprint's lower-right tabs. The
run's own summary (metrics.json) is written before the recording is closed
(:mod:`auv_mujoco.apps.execute`), so the document holds the same numbers; a recording written without it
(:func:`auv_mujoco.sinks.rerun_sink.write_recording` with no ``summary``) says so and gives the status only.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

__all__ = ["KEY_METRICS", "provisional_document", "summary_document"]

KEY_METRICS = (
    ("settle_time_s", "settle time", "s"),
    ("max_hull_distance_m", "max hull distance", "m"),
    ("max_hull_distance_after_transient_m", "max hull distance after the transient", "m"),
    ("all_inside_fraction", "time with all followers inside", "fraction"),
    ("max_target_error_m", "max target error", "m"),
    ("max_z1_norm", "max ||z1|| after the transient", "m, rad"),
    ("tau_peak_N", "peak ||tau||", "N"),
    ("thrust_saturation_fraction", "thruster saturation", "fraction"),
    ("real_time_factor", "real-time factor", "x"),
)
"""(metrics.json key, what it is, unit) of the metrics the summary shows, in order; absent or null ones are
left out."""


def _fmt(v: Any) -> str:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return str(v)
    return f"{v:.4g}"


def summary_document(summary: Mapping[str, Any], checks: Sequence[Any] = ()) -> str:
    """The Markdown of ``/summary``.

    Args:
        summary: the run's summary (the content of metrics.json).
        checks: the scenario's ``[checks]`` results (:class:`auv_mujoco.analysis.summary.CheckResult`).
    """
    status = summary.get("status", "?")
    failed = [c for c in checks if not c.passed]
    verdict = ("FAIL" if failed or status != "ok" else "PASS") if checks else ("ok" if status == "ok" else status)
    lines = [f"# {verdict}: {summary.get('scenario', '?')} ({summary.get('controller', '?')})", "",
             f"- **status** {status}" + (f": {summary['error']}" if summary.get("error") else ""),
             (f"- **seed** {summary.get('seed', '?')}, **simulated** {_fmt(summary.get('simulated_s', '?'))} s of "
              f"{_fmt(summary.get('duration_s', '?'))} s, {summary.get('n_followers', '?')} followers, "
              f"{summary.get('n_leaders', '?')} leaders"), ""]
    if checks:
        lines += [f"## Checks: {len(checks) - len(failed)} PASS, {len(failed)} FAIL", "",
                  "| | check | measured | limit |", "|---|---|---|---|"]
        for c in checks:
            measured = "n/a" if c.measured is None else _fmt(c.measured)
            note = f" ({c.note})" if c.note else ""
            lines.append(f"| **{'PASS' if c.passed else 'FAIL'}** | {c.name} | {measured}{note} | {_fmt(c.limit)} |")
        lines.append("")
    else:
        lines += ["No `[checks]` bounds in this scenario.", ""]
    rows = [(what, summary[key], unit) for key, what, unit in KEY_METRICS if summary.get(key) is not None]
    if rows:
        lines += ["## Key metrics (metrics.json)", "", "| metric | value | unit |", "|---|---|---|"]
        lines += [f"| {what} | {_fmt(v)} | {unit} |" for what, v, unit in rows]
    return "\n".join(lines) + "\n"


def provisional_document(scenario_name: str, controller: str, seed: int, status: str, error: str | None) -> str:
    """``/summary`` of a recording written without the run's summary (no metrics, no checks)."""
    text = f"# {scenario_name} ({controller})\n\n- **status** {status}" + (f": {error}" if error else "")
    return text + f"\n- **seed** {seed}\n\nThe metrics and checks are in the run directory's metrics.json.\n"
