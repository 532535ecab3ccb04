"""Paired comparisons of a sweep (``[sweep] pair``): per-pair ratios, their summary and their figure.

The runs of one pair differ only in the paired axis' key (the sweep crosses every combination of the other
axes with every value of it, seed included). For each pair metric m, a row's ``m_ratio`` is its m over the
reference run's m (:func:`add_ratios`). The summary (:func:`pair_summary`, ``DIR/pairs.txt`` and
``DIR/pairs.csv``) gives, per non-reference value of the paired axis and per pair metric, over the pairs where
both runs ended ok with the metric defined:

* ``wins``: the fraction of pairs with ratio < 1 (every tabulated claim of the paper is "smaller with
  PNDSC": L2 of What_dot, peak and L2 of tau, the transient error of f_hat, the oscillations of ||tau||);
* the median ratio, its quartiles and its extremes (the spread);
* per summarised axis, the median ratio at each of its values, and the axis' ``effect``: a least-squares fit
  of log(ratio) on every summarised axis at once (one term per value, additive) gives each value a factor on
  the ratio; the effect is the largest over the smallest factor of the axis (1: the choice does not move the
  ratio), and the axes are ranked by it. The joint fit matters with a random sample of the factorial, whose
  levels are not exactly balanced; seed axes, which should not matter, show the fit's noise floor.

``DIR/pairs.png`` shows the distribution of each ratio per value of each summarised axis (log scale, 1
marked).
"""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

import numpy as np

from auv_mujoco.sweeps.design import RunSpec, Sweep
from auv_mujoco.sweeps.drawing import Drawings

__all__ = ["RATIO_SUFFIX", "add_ratios", "pair_summary", "pair_text", "write_pairs"]

RATIO_SUFFIX = "_ratio"


def add_ratios(
    sweep: Sweep,
    runs: list[RunSpec],
    records: list[dict[str, Any]],
    columns: list[str],
    kinds: dict[str, str],
) -> None:
    """Add the pair_id and ``<metric>_ratio`` columns to a results table, in place (no-op without pairing)."""
    if sweep.pair is None:
        return
    columns.insert(columns.index("seed"), "pair_id")
    kinds["pair_id"] = "str"
    for m in sweep.pair_metrics:
        columns.append(m + RATIO_SUFFIX)
        kinds[m + RATIO_SUFFIX] = "float"
    by_run = {r.run_id: r for r in runs}
    by_id = {rec["run_id"]: rec for rec in records}
    members: dict[str, list[dict[str, Any]]] = {}
    for rec in records:
        members.setdefault(by_run[rec["run_id"]].pair_id, []).append(rec)
    for rec in records:
        pid = by_run[rec["run_id"]].pair_id
        rec["pair_id"] = pid
        ref = by_id.get(pid)
        if ref is not None and sweep.pair_exclude is not None and (_blown(rec, sweep) or _blown(ref, sweep)):
            ref = None  # one of the two blew up: no ratio (counted in the summary)
        for m in sweep.pair_metrics:
            rec[m + RATIO_SUFFIX] = _ratio(rec, ref, m)


def _blown(rec: dict[str, Any], sweep: Sweep) -> bool:
    """Whether a run's pair_exclude metric is above the bound."""
    if sweep.pair_exclude is None:
        return False
    m, bound = sweep.pair_exclude
    v = rec.get(m)
    return v is not None and v > bound


def _ratio(rec: dict[str, Any], ref: dict[str, Any] | None, m: str) -> float | None:
    if ref is None or rec["status"] != "ok" or ref["status"] != "ok":
        return None
    a, b = rec.get(m), ref.get(m)
    if a is None or b is None or b == 0:
        return None
    r = a / b
    return float(r) if math.isfinite(r) else None


def _stats(xs: list[float]) -> dict[str, float]:
    from auv_mujoco.sweeps.results import five_numbers

    a = np.asarray(xs, dtype=float)
    return {"n": int(a.size), "wins": float(np.mean(a < 1.0)), **five_numbers(a)}


def _summary_axes(sweep: Sweep) -> list[Any]:
    return [ax for ax in sweep.axes if ax.summary and ax.name != sweep.pair]


def _cell(ax: Any, i: int) -> Any:
    from auv_mujoco.sweeps.results import axis_cell

    return axis_cell(ax, i)


def _main_effects(rows: list[dict[str, Any]], key: str, axes: list[Any]) -> dict[str, dict[str, float]]:
    """Per axis and value, the least-squares main effect on log(ratio), first value 0 (exp of it returned).

    log ratio = c + sum over axes of b[axis, value] (b[axis, first value] = 0), fitted over the pairs; with a
    random sample of the factorial the choices are not exactly balanced, and the joint fit keeps one choice's
    effect from being credited to another that happens to co-vary with it in the sample. log ratios are
    clipped to [log 1e-2, log 1e2] first (a blow-up of one run must not decide every factor).
    """
    used = [r for r in rows if r.get(key) is not None and r[key] > 0]
    cols: list[tuple[str, int]] = [(ax.name, i) for ax in axes for i in range(1, len(ax.values))]
    if not used or len(used) <= len(cols) + 1:
        return {}
    X = np.zeros((len(used), 1 + len(cols)))
    X[:, 0] = 1.0
    for c, (name, i) in enumerate(cols, start=1):
        ax = next(a for a in axes if a.name == name)
        X[:, c] = [r[name] == _cell(ax, i) for r in used]
    # winsorised to [1e-2, 1e2]: a run that blew up (a ratio of 1e-5 where the other law's effort reached 1e9)
    # would otherwise dominate the squared loss; inside the band the fit is the plain least-squares one
    y = np.clip(np.log([r[key] for r in used]), math.log(1e-2), math.log(1e2))
    coef = np.linalg.lstsq(X, y, rcond=None)[0]
    out: dict[str, dict[str, float]] = {}
    for ax in axes:
        out[ax.name] = {ax.label(0): 1.0}
        for i in range(1, len(ax.values)):
            out[ax.name][ax.label(i)] = float(np.exp(coef[1 + cols.index((ax.name, i))]))
    return out


def pair_summary(sweep: Sweep, records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per non-reference value of the paired axis and pair metric: the ratio statistics, overall and per axis.

    Returns:
        One dict per (value, metric): value (label), metric, overall (stats or None; also ``lost``: pairs
        without a ratio), by_axis: axis name -> {"medians": {label: median ratio or None}, "factors": {label:
        the fitted factor on the ratio relative to the axis' first value (:func:`_main_effects`)}, "effect":
        the largest over the smallest factor (1: the choice does not move the ratio; None if not fitted)},
        and ranking: the axis names by decreasing effect.
    """
    if sweep.pair is None:
        return []
    pax = sweep.axis(sweep.pair)
    axes = _summary_axes(sweep)
    out = []
    for v in range(len(pax.values)):
        if v == sweep.pair_reference:
            continue
        mine = [r for r in records if r[pax.name] == _cell(pax, v)]
        for m in sweep.pair_metrics:
            key = m + RATIO_SUFFIX
            xs = [r[key] for r in mine if r.get(key) is not None]
            overall = {**_stats(xs), "lost": len(mine) - len(xs)} if xs else None
            if overall is not None and sweep.pair_exclude is not None:
                by_id = {r["run_id"]: r for r in records}
                refs = [by_id.get(r["pair_id"]) for r in mine]
                overall["blown_self"] = sum(
                    _blown(r, sweep) and not (f is not None and _blown(f, sweep))
                    for r, f in zip(mine, refs, strict=True)
                )
                overall["blown_ref"] = sum(
                    f is not None and _blown(f, sweep) and not _blown(r, sweep)
                    for r, f in zip(mine, refs, strict=True)
                )
                overall["blown_both"] = sum(
                    f is not None and _blown(f, sweep) and _blown(r, sweep)
                    for r, f in zip(mine, refs, strict=True)
                )
            entry: dict[str, Any] = {"value": pax.label(v), "metric": m, "overall": overall, "by_axis": {}}
            fits = _main_effects(mine, key, axes)
            for ax in axes:
                medians: dict[str, float | None] = {}
                for i in range(len(ax.values)):
                    ys = [r[key] for r in mine if r.get(key) is not None and r[ax.name] == _cell(ax, i)]
                    medians[ax.label(i)] = float(np.median(ys)) if ys else None
                factors = fits.get(ax.name)
                effect = max(factors.values()) / min(factors.values()) if factors else None
                entry["by_axis"][ax.name] = {"medians": medians, "factors": factors, "effect": effect}
            entry["ranking"] = sorted(
                (a for a in entry["by_axis"] if entry["by_axis"][a]["effect"] is not None),
                key=lambda a: -entry["by_axis"][a]["effect"],
            )
            out.append(entry)
    return out


def _g(x: float | None) -> str:
    return "n/a" if x is None else f"{x:.3g}"


def pair_text(sweep: Sweep, summary: list[dict[str, Any]]) -> str:
    """The paired summary as plain text (what ``DIR/pairs.txt`` holds)."""
    if not summary:
        return ""
    pax = sweep.axis(sweep.pair)
    ref = pax.label(sweep.pair_reference)
    lines = [
        f"paired by {pax.name}: ratio = value / {ref} of the same setting (wins: fraction of pairs with "
        "ratio < 1; effect: the fitted factor range of a choice, see auv_mujoco/studies/pairs.py)"
    ]
    head = [
        "value",
        "metric",
        "pairs",
        "wins",
        "median",
        "[q25, q75]",
        "[min, max]",
        "moved most by (effect)",
    ]
    rows = []
    for e in summary:
        s = e["overall"]
        top = ", ".join(f"{a} ({e['by_axis'][a]['effect']:.3g}x)" for a in e["ranking"][:3]) or "n/a"
        if s is None:
            rows.append([e["value"], e["metric"], "0", "n/a", "n/a", "n/a", "n/a", top])
        else:
            rows.append(
                [
                    e["value"],
                    e["metric"],
                    str(s["n"]),
                    f"{s['wins']:.2f}",
                    _g(s["median"]),
                    f"[{_g(s['q25'])}, {_g(s['q75'])}]",
                    f"[{_g(s['min'])}, {_g(s['max'])}]",
                    top,
                ]
            )
    widths = [max(len(head[c]), *(len(r[c]) for r in rows)) for c in range(len(head))]
    lines.append("  ".join(h.ljust(w) for h, w in zip(head, widths, strict=True)).rstrip())
    lines += ["  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip() for r in rows]
    s0 = summary[0]["overall"] or {}
    if sweep.pair_exclude is not None and "blown_self" in s0:
        m, bound = sweep.pair_exclude
        v = summary[0]["value"]
        lines.append(
            f"excluded pairs ({m} > {bound:g}): {v} only {s0['blown_self']}, {ref} only "
            f"{s0['blown_ref']}, both {s0['blown_both']}; other pairs without a ratio (a run not ok): "
            f"{s0['lost'] - s0['blown_self'] - s0['blown_ref'] - s0['blown_both']}"
        )
    lines.append("")
    lines.append("median ratio per value of each choice (fitted factor in parentheses), choices by effect:")
    for e in summary:
        lines.append(f"  {e['value']} {e['metric']}:")
        for a in e["ranking"] or list(e["by_axis"]):
            d = e["by_axis"][a]
            fac = d["factors"] or {}
            cells = ", ".join(
                f"{k} {_g(x)}" + (f" ({fac[k]:.2g})" if k in fac else "") for k, x in d["medians"].items()
            )
            lines.append(f"    {a} [{_g(d['effect'])}x]: {cells}")
    return "\n".join(lines)


def write_pairs(
    out_dir: Path, sweep: Sweep, records: list[dict[str, Any]], *, plot: bool = True, drawings: Drawings | None = None
) -> tuple[str, list[Path]]:
    """pairs.txt, pairs.csv and (plot) pairs.png; returns the text and the files ([] without pairing). With
    ``drawings``, pairs.png is added to them (drawn by their ``draw()``) instead of drawn here."""
    summary = pair_summary(sweep, records)
    if not summary:
        return "", []
    out_dir = Path(out_dir)
    text = pair_text(sweep, summary)
    (out_dir / "pairs.txt").write_text(text + "\n", encoding="utf-8")
    with (out_dir / "pairs.csv").open("w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(
            [
                "value",
                "metric",
                "axis",
                "axis_value",
                "n",
                "wins",
                "min",
                "q25",
                "median",
                "q75",
                "max",
                "factor",
                "effect",
                "lost",
            ]
        )
        for e in summary:
            s = e["overall"] or {}
            w.writerow(
                [
                    e["value"],
                    e["metric"],
                    "",
                    "",
                    *(s.get(k, "") for k in ("n", "wins", "min", "q25", "median", "q75", "max")),
                    "",
                    "",
                    s.get("lost", ""),
                ]
            )
            for a, d in e["by_axis"].items():
                for label, med in d["medians"].items():
                    fac = (d["factors"] or {}).get(label)
                    w.writerow(
                        [
                            e["value"],
                            e["metric"],
                            a,
                            label,
                            "",
                            "",
                            "",
                            "",
                            "" if med is None else med,
                            "",
                            "",
                            "" if fac is None else fac,
                            "" if d["effect"] is None else d["effect"],
                            "",
                        ]
                    )
    files = [out_dir / "pairs.txt", out_dir / "pairs.csv"]
    if plot:
        files.append(drawings.add(_plot, out_dir / "pairs.png", sweep, records) if drawings is not None
                     else _plot(out_dir / "pairs.png", sweep, records))
    return text, files


YLIM = (1e-2, 4.0)
"""The ratio range drawn; ratios outside are drawn on the edge as triangles (their number is in pairs.txt)."""


def _plot(path: Path, sweep: Sweep, records: list[dict[str, Any]]) -> Path:
    """One row per pair metric: the ratio's distribution per value of every summarised axis, side by side."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from auv_mujoco.sweeps.drawing import save_figure

    pax = sweep.axis(sweep.pair)
    axes = _summary_axes(sweep)
    metrics = list(sweep.pair_metrics)
    others = [v for v in range(len(pax.values)) if v != sweep.pair_reference]
    mine = [r for r in records if any(r[pax.name] == _cell(pax, v) for v in others)]
    slots: list[tuple[Any, int, float]] = []  # (axis, value index, x position); a gap between axes
    x = 0.0
    for ax in axes:
        for k in range(len(ax.values)):
            slots.append((ax, k, x))
            x += 1.0
        x += 0.8
    width = max(8.0, 0.3 * x + 1.5)
    fig, grid = plt.subplots(len(metrics), 1, figsize=(width, 1.9 * len(metrics) + 1.2), squeeze=False)
    lo, hi = YLIM
    for i, m in enumerate(metrics):
        key = m + RATIO_SUFFIX
        p = grid[i][0]
        for ax, k, pos in slots:
            xs = np.array([r[key] for r in mine if r.get(key) is not None and r[ax.name] == _cell(ax, k)])
            if xs.size == 0:
                continue
            inside = xs[(xs >= lo) & (xs <= hi)]
            p.boxplot(
                [xs],
                positions=[pos],
                widths=0.6,
                manage_ticks=False,
                showfliers=False,
                medianprops={"color": "tab:orange", "lw": 1.5},
            )
            jit = np.linspace(-0.18, 0.18, inside.size) if inside.size > 1 else np.zeros(inside.size)
            p.plot(pos + jit, inside, ".", ms=2.5, alpha=0.45, color="tab:blue")
            for edge, mark in ((lo, "v"), (hi, "^")):
                n_out = int(np.sum(xs < lo)) if edge == lo else int(np.sum(xs > hi))
                if n_out:
                    p.plot([pos], [edge * (1.15 if edge == lo else 0.87)], mark, ms=4, color="tab:red")
                    p.annotate(
                        str(n_out),
                        (pos + 0.2, edge * (1.15 if edge == lo else 0.87)),
                        fontsize=6,
                        color="tab:red",
                        va="center",
                    )
        p.axhline(1.0, color="tab:red", lw=0.8, ls="--")
        p.set_yscale("log")
        p.set_ylim(lo, hi)
        p.set_xlim(-0.8, x - 0.6)
        p.grid(True, axis="y", alpha=0.3, which="major")
        p.set_ylabel(m.replace("_", " ") + "\nratio", fontsize=8)
        p.tick_params(axis="y", labelsize=7)
        p.set_xticks(
            [pos for _, _, pos in slots], [ax.label(k) for ax, k, _ in slots], fontsize=6, rotation=60
        )
        start = 0
        for ax in axes:
            n = len(ax.values)
            centre = (slots[start][2] + slots[start + n - 1][2]) / 2
            if i == 0:
                p.annotate(
                    ax.name,
                    (centre, hi),
                    xytext=(0, 4),
                    textcoords="offset points",
                    ha="center",
                    va="bottom",
                    fontsize=7,
                    fontweight="bold",
                )
            if start + n < len(slots):
                p.axvline(slots[start + n - 1][2] + 0.9, color="0.6", lw=0.6)
            start += n
    others_label = ", ".join(pax.label(v) for v in others)
    fig.suptitle(
        f"sweep {sweep.name}: {others_label} / {pax.label(sweep.pair_reference)} per pair, by choice "
        f"(below the dashed line the claim holds; triangles: ratios beyond {lo:g} or {hi:g}, with counts)",
        fontsize=9,
    )
    return save_figure(fig, path, dpi=110)
