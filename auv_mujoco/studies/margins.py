"""The network margins figure of a campaign (``[sweep] figure = "margins"``): containment quality over
the channel's latency, broadcast period and loss rate, per law, with the boundary where containment is lost.

The campaign's axes are found by their keys: ``network.latency.value_s`` (rows of each map),
``network.broadcast_period_s`` (columns), ``network.loss.p`` (one panel each) and ``controller.kind`` (the
laws); a missing one counts as one value. Each cell (law, loss, latency, period) pools its runs over every
other axis (seeds) and gets a verdict:

* ``diverged`` / ``failed``: a run of the cell diverged (or failed to run);
* ``never settled``: a run's ||z1|| never stayed below ``metrics.settle_fraction`` ||z1(0)|| (with the
  campaign's settle_fraction = 0.99: its ||z1|| ended above where it started, the fleet is left behind);
* ``outside``: every run settled, but a follower was farther than :data:`HULL_BOUND_M` from the leaders' hull
  in the steady state (``max_hull_distance_after_transient_m``, over (transient_s, end]; ``max_hull_distance_m``,
  after settling, for a campaign that does not tabulate it);
* ``contained``: every run settled and every follower stayed within :data:`HULL_BOUND_M` of the hull.

``DIR/margins.png``: per law two rows of maps (steady-state max ||z1||, ``max_z1_norm``, worst over the cell's
runs; the steady-state max hull distance), one column per loss rate, the value written in each cell, a marker on
cells that failed (x diverged or failed, o never settled; "not run" where the sample has no run), and a thick black
line along the boundary between the contained cells and the cells that ran and did not contain. ``DIR/margins.txt`` (also appended to summary.txt) and ``DIR/margins.csv``: the
verdicts, and per law and loss rate the largest latency contained at each period (the boundary in words).
"""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

import numpy as np

from auv_mujoco.sweeps.design import Axis, Sweep
from auv_mujoco.sweeps.drawing import Drawings

__all__ = ["HULL_BOUND_M", "KEYS", "LABELS", "MEDIUM_KEYS", "MEDIUM_LABELS", "cell_verdicts", "margins_text", "write_margins"]

HULL_BOUND_M = 0.05
"""A cell contains when its worst steady-state hull distance is at most this, m (the paper scenario's [checks]
max_hull_distance_m)."""
HULL_METRICS = ("max_hull_distance_after_transient_m", "max_hull_distance_m")
"""The hull distance used, the first a record has."""
KEYS = {"law": "controller.kind", "latency": "network.latency.value_s", "period": "network.broadcast_period_s",
        "loss": "network.loss.p"}
LABELS = {"law": "{}", "loss": "loss p = {}", "row": "latency", "row_unit": "s", "csv": ("law", "loss_p", "latency_s")}
"""How the four dimensions are named in the text, the figure and the CSV: a law, a panel ("loss p = 0.2"), the rows
(their name and unit) and the CSV's first three columns. Another campaign (the medium's: MAC, bit rate) passes its
own keys and labels."""
MEDIUM_KEYS = {"law": "network.medium.mac", "latency": "network.medium.bit_rate_bps",
               "period": "network.broadcast_period_s", "loss": "network.loss.p"}
MEDIUM_LABELS = {"law": "{}", "loss": "", "row": "bit rate", "row_unit": "bit/s",
                 "csv": ("mac", "loss_p", "bit_rate_bps")}
"""The shared medium's campaign (sweeps/medium_margins.toml): one map per MAC, bit rate x broadcast period."""
VERDICTS = ("contained", "outside", "never settled", "diverged", "failed", "not run")
_MARK = {"never settled": "o", "diverged": "x", "failed": "x"}


def _axis(sweep: Sweep, key: str) -> Axis | None:
    return next((ax for ax in sweep.axes if ax.key == key), None)


def _levels(sweep: Sweep, key: str) -> tuple[str | None, list[Any], list[str]]:
    """(column name or None, values, labels) of the axis with this key; one level (the [set] value) if none."""
    ax = _axis(sweep, key)
    if ax is None:
        v = sweep.fixed.get(key)
        return None, [v], ["-" if v is None else str(v)]
    return ax.name, list(ax.values), [ax.label(i) for i in range(len(ax.values))]


def _num(v: Any) -> float:
    try:
        x = float(v)
    except (TypeError, ValueError):
        return math.nan
    return x


def cell_verdicts(sweep: Sweep, records: list[dict[str, Any]], *, hull_bound_m: float = HULL_BOUND_M,
                  keys: dict[str, str] = KEYS) -> dict[tuple[int, int, int, int], dict[str, Any]]:
    """(law, loss, latency, period) value indices -> {"verdict", "runs", "z1" (worst max_z1_norm or nan),
    "hull_m" (worst hull distance of HULL_METRICS or nan)}, for every cell of the grid (``not run`` where none
    ran)."""
    dims = [_levels(sweep, keys[k]) for k in ("law", "loss", "latency", "period")]
    pools: dict[tuple[int, ...], list[dict[str, Any]]] = {}
    for rec in records:
        idx = []
        for col, values, _ in dims:
            if col is None:
                idx.append(0)
                continue
            v = rec.get(col)
            match = [i for i, x in enumerate(values) if x == v or (_num(x) == _num(v))]
            if not match:
                break
            idx.append(match[0])
        else:
            pools.setdefault(tuple(idx), []).append(rec)
    out = {}
    for cell in np.ndindex(*(len(d[1]) for d in dims)):
        runs = pools.get(tuple(cell), [])
        st = [r.get("status") for r in runs]
        z1 = np.array([_num(r.get("max_z1_norm")) for r in runs])
        hull = np.array([_num(next((r[m] for m in HULL_METRICS if m in r), None)) for r in runs])
        settle = np.array([_num(r.get("settle_time_s")) for r in runs])
        if not runs:
            verdict = "not run"
        elif "diverged" in st:
            verdict = "diverged"
        elif any(s != "ok" for s in st):
            verdict = "failed"
        elif not np.all(np.isfinite(settle)):
            verdict = "never settled"
        elif not np.all(hull <= hull_bound_m):  # an undefined distance (NaN) does not count as contained
            verdict = "outside"
        else:
            verdict = "contained"
        ok = np.isfinite(settle)
        out[tuple(int(i) for i in cell)] = {
            "verdict": verdict, "runs": len(runs),
            "z1": float(np.max(z1[ok])) if ok.any() and np.isfinite(z1[ok]).any() else math.nan,
            "hull_m": float(np.max(hull[ok])) if ok.any() else math.nan}
    return out


def margins_text(sweep: Sweep, cells: dict[tuple[int, int, int, int], dict[str, Any]], *,
                 hull_bound_m: float = HULL_BOUND_M, keys: dict[str, str] = KEYS, labels: dict[str, Any] = LABELS
                 ) -> str:
    """Per law and loss rate: the verdict counts and, per broadcast period, the largest latency up to which
    every run contained (the boundary in words)."""
    law_l = _levels(sweep, keys["law"])[2]
    loss_l = _levels(sweep, keys["loss"])[2]
    _, lats, lat_l = _levels(sweep, keys["latency"])
    per_l = _levels(sweep, keys["period"])[2]
    row, unit = labels["row"], labels["row_unit"]
    lines = [(f"Network margins: contained = every run of the cell settled (||z1|| below settle_fraction "
              f"||z1(0)||) and every follower stayed within {hull_bound_m:g} m of the leaders' hull in the steady "
              f"state; the boundary per broadcast period is the largest {row} up to which every sampled cell "
              "contained (cells not run are skipped).")]
    order = np.argsort([_num(v) for v in lats])
    for a, law in enumerate(law_l):
        for b, loss in enumerate(loss_l):
            counts = {v: 0 for v in VERDICTS}
            for (ia, ib, _, _), c in cells.items():
                if (ia, ib) == (a, b):
                    counts[c["verdict"]] += 1
            shown = ", ".join(f"{n} {v}" for v, n in counts.items() if n)
            lines.append(f"\n{_panel(labels, law, loss)}: {shown}")
            for d, per in enumerate(per_l):
                best, broken = None, None
                for c in order:
                    v = cells[(a, b, int(c), d)]["verdict"]
                    if v == "not run":
                        continue
                    if v != "contained":
                        broken = (lat_l[c], v)
                        break
                    best = lat_l[c]
                ztxt = ", ".join(f"{cells[(a, b, int(c), d)]['z1']:.3g}" for c in order)
                where = (f"contained up to {row} {best} {unit}" if best is not None
                         else f"not contained at any {row}")
                lost = f"; lost at {broken[0]} {unit} ({broken[1]})" if broken else ""
                lines.append(f"  period {per} s: {where}{lost}  [max ||z1|| by {row}: {ztxt}]")
    return "\n".join(lines)


def _panel(labels: dict[str, Any], law: str, loss: str) -> str:
    """A panel's name: its law and its loss level ("pndsc, loss p = 0.2"); no loss part if its label is empty."""
    name = labels["law"].format(law)
    return f"{name}, {labels['loss'].format(loss)}" if labels["loss"] else name


def _boundary(ax: Any, good: np.ndarray, ran: np.ndarray) -> None:
    """Thick lines along the edges between a contained cell (good) and a cell that ran and did not contain, or
    the grid's border; none towards a cell that was not run (the sample says nothing there)."""
    ny, nx = good.shape
    g = np.zeros((ny + 2, nx + 2), dtype=bool)
    g[1:-1, 1:-1] = good
    bad = np.ones((ny + 2, nx + 2), dtype=bool)  # the border counts as not containing
    bad[1:-1, 1:-1] = ran & ~good

    def edge(a: tuple[int, int], b: tuple[int, int]) -> bool:
        return bool((g[a] and bad[b]) or (g[b] and bad[a]))

    for i in range(ny + 1):
        for j in range(nx):
            if edge((i, j + 1), (i + 1, j + 1)):
                ax.plot([j - 0.5, j + 0.5], [i - 0.5, i - 0.5], color="k", lw=3, solid_capstyle="butt")
    for i in range(ny):
        for j in range(nx + 1):
            if edge((i + 1, j), (i + 1, j + 1)):
                ax.plot([j - 0.5, j - 0.5], [i - 0.5, i + 0.5], color="k", lw=3, solid_capstyle="butt")


def _plot(path: Path, sweep: Sweep, cells: dict[tuple[int, int, int, int], dict[str, Any]],
          hull_bound_m: float, keys: dict[str, str] = KEYS, labels: dict[str, Any] = LABELS) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm

    from auv_mujoco.sweeps.drawing import save_figure

    _, laws, law_l = _levels(sweep, keys["law"])
    _, losses, loss_l = _levels(sweep, keys["loss"])
    _, lats, lat_l = _levels(sweep, keys["latency"])
    _, periods, per_l = _levels(sweep, keys["period"])
    ny, nx = len(lats), len(periods)
    nrow, ncol = 2 * len(laws), len(losses)
    fig, grid = plt.subplots(nrow, ncol, figsize=(3.2 * ncol + 1.6, 2.6 * nrow + 1.2), squeeze=False)
    z_all = np.array([c["z1"] for c in cells.values()])
    z_ok = z_all[np.isfinite(z_all) & (z_all > 0)]
    z_norm = LogNorm(vmin=float(z_ok.min()) if z_ok.size else 1e-3, vmax=float(z_ok.max()) if z_ok.size else 1.0)
    h_norm = LogNorm(vmin=1e-3, vmax=max(1.0, float(np.nanmax([c["hull_m"] for c in cells.values()] + [1.0]))))
    for a, law in enumerate(law_l):
        for b, loss in enumerate(loss_l):
            verdict = np.array([[cells[(a, b, i, j)]["verdict"] for j in range(nx)] for i in range(ny)])
            good = verdict == "contained"
            for r, (field, norm, cmap, title) in enumerate((
                    ("z1", z_norm, "viridis", "steady max ||z1||"),
                    ("hull_m", h_norm, "magma_r", "steady max hull distance (m)"))):
                ax = grid[2 * a + r][b]
                val = np.array([[cells[(a, b, i, j)][field] for j in range(nx)] for i in range(ny)])
                shown = np.maximum(val, norm.vmin) if field == "hull_m" else val  # 0 m (inside) at the floor
                im = ax.imshow(np.ma.masked_invalid(shown), origin="lower", cmap=cmap, norm=norm, aspect="auto")
                for i in range(ny):
                    for j in range(nx):
                        v = verdict[i, j]
                        if v in _MARK:
                            ax.plot(j, i, _MARK[v], color="crimson", ms=14, mew=2.5, mfc="none")
                        elif v == "not run":
                            ax.text(j, i, "not run", ha="center", va="center", fontsize=6, color="0.5")
                        elif math.isfinite(val[i, j]):
                            ax.text(j, i, f"{val[i, j]:.2g}", ha="center", va="center", fontsize=7,
                                    color="w" if (field == "z1") == (val[i, j] < math.sqrt(norm.vmin * norm.vmax))
                                    else "k")
                _boundary(ax, good, verdict != "not run")
                ax.set_xticks(range(nx), per_l, fontsize=8)
                ax.set_yticks(range(ny), lat_l, fontsize=8)
                ax.set_xlim(-0.5, nx - 0.5)
                ax.set_ylim(-0.5, ny - 0.5)
                ax.set_title(f"{_panel(labels, law, loss)}: {title}", fontsize=8)
                if b == 0:
                    ax.set_ylabel(f"{labels['row']} ({labels['row_unit']})")
                if 2 * a + r == nrow - 1:
                    ax.set_xlabel("broadcast period (s)")
                if b == ncol - 1:
                    fig.colorbar(im, ax=ax, fraction=0.08)
    fig.suptitle("Containment over the channel: thick line = boundary of the contained cells (settled, steady "
                 f"hull distance <= {hull_bound_m:g} m);\no never settled, x diverged or failed; "
                 "worst over each cell's seeds", fontsize=9)
    return save_figure(fig, path, dpi=110)


def write_margins(out_dir: Path, sweep: Sweep, records: list[dict[str, Any]], *, plot: bool = True,
                  hull_bound_m: float = HULL_BOUND_M, drawings: Drawings | None = None, keys: dict[str, str] = KEYS,
                  labels: dict[str, Any] = LABELS) -> tuple[str, list[Path]]:
    """margins.txt, margins.csv and (plot) margins.png in out_dir; returns the text and the files written. With
    ``drawings``, margins.png is added to them (drawn by their ``draw()``) instead of drawn here."""
    out_dir = Path(out_dir)
    cells = cell_verdicts(sweep, records, hull_bound_m=hull_bound_m, keys=keys)
    text = margins_text(sweep, cells, hull_bound_m=hull_bound_m, keys=keys, labels=labels)
    (out_dir / "margins.txt").write_text(text + "\n", encoding="utf-8")
    _, _, law_l = _levels(sweep, keys["law"])
    _, _, loss_l = _levels(sweep, keys["loss"])
    _, _, lat_l = _levels(sweep, keys["latency"])
    _, _, per_l = _levels(sweep, keys["period"])
    with (out_dir / "margins.csv").open("w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow([*labels["csv"], "period_s", "runs", "verdict", "max_z1_norm", "max_hull_distance_m"])
        for (a, b, i, j), c in cells.items():
            w.writerow([law_l[a], loss_l[b], lat_l[i], per_l[j], c["runs"], c["verdict"],
                        "" if math.isnan(c["z1"]) else c["z1"], "" if math.isnan(c["hull_m"]) else c["hull_m"]])
    files = [out_dir / "margins.txt", out_dir / "margins.csv"]
    if plot:
        path = out_dir / "margins.png"
        files.append(drawings.add(_plot, path, sweep, cells, hull_bound_m, keys, labels) if drawings is not None
                     else _plot(path, sweep, cells, hull_bound_m, keys, labels))
    return text, files
