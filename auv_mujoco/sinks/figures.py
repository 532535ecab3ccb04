"""Publication-style figures of runs (matplotlib, Agg backend); the only module of the project importing it.

Each figure is titled with the paper figure it corresponds to (Peng et al. 2015) and drawn from the recorded
arrays with the same metric functions as ``check`` and ``compare`` (:mod:`auv_mujoco.analysis.metrics`):

| function | file (``compare_figures`` / ``example1_figures``) | paper |
|---|---|---|
| :func:`figure_example1` | ``fig1_example1.png`` | Fig. 1: Example 1, x1, f vs f_hat and u, PNDSC vs NDSC |
| :func:`figure_formation` | ``fig3_formation.png`` (the PNDSC run) | Fig. 3: containment in the plane |
| :func:`figure_z1` | ``fig4_z1_norm.png`` | Fig. 4: ‖z1(t)‖, all followers stacked |
| :func:`figure_learning` | ``fig5_learning_ndsc.png``, ``fig6_learning_pndsc.png`` | Figs. 5-6: f vs f_hat |
| :func:`figure_tau` | ``fig7_tau_norm.png`` | Fig. 7: ‖tau(t)‖, all followers stacked |

Plan views use the map convention: **north up, east right** (the vertical axis is x north, the horizontal
axis is y east), equal scale. Figures are written at ``DPI`` = 150 with fixed sizes (``FIGSIZE``, inches), so
a PNG is ``FIGSIZE * DPI`` pixels.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import matplotlib

matplotlib.use("Agg")  # headless, before pyplot
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.lines import Line2D

from auv_mujoco.analysis import metrics
from auv_mujoco.errors import ConfigError

if TYPE_CHECKING:
    from auv_mujoco.loop.closed_loop import RunResult
    from controllers.example1 import Example1Result

__all__ = [
    "DPI",
    "FIGSIZE",
    "compare_figures",
    "example1_figures",
    "figure_example1",
    "figure_formation",
    "figure_learning",
    "figure_tau",
    "figure_z1",
    "transient_end",
]

DPI = 150
FIGSIZE: dict[str, tuple[float, float]] = {
    "example1": (11.0, 10.0),
    "formation": (8.0, 8.0),
    "z1": (9.0, 6.5),
    "learning": (11.0, 8.0),
    "tau": (9.0, 6.5),
}
"""Figure sizes, inches (width, height)."""

COMPARE_FILES = ("fig3_formation.png", "fig4_z1_norm.png", "fig5_learning_ndsc.png",
                 "fig6_learning_pndsc.png", "fig7_tau_norm.png")
EXAMPLE1_FILES = ("fig1_example1.png",)

KIND_STYLE: dict[str, dict[str, Any]] = {
    "pndsc": {"color": "tab:blue", "label": "PNDSC", "lw": 1.6, "ls": "-"},
    "ndsc": {"color": "tab:red", "label": "NDSC", "lw": 1.4, "ls": "--"},
}
_F_STYLE = {"color": "0.15", "lw": 1.6, "label": "f (true)"}
_FHAT_STYLE = {"color": "tab:orange", "lw": 1.3, "ls": "--", "label": r"$\hat f$ (network)"}
_AXES = (("u", "surge", "N"), ("v", "sway", "N"), ("r", "yaw", "N m"))
_RC = {
    "font.size": 10.5,
    "axes.titlesize": 11,
    "axes.labelsize": 10.5,
    "legend.fontsize": 9,
    "xtick.labelsize": 9.5,
    "ytick.labelsize": 9.5,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "figure.dpi": DPI,
    "savefig.dpi": DPI,
}


def _style(kind: str, fallback: int = 0) -> dict[str, Any]:
    st = KIND_STYLE.get(kind)
    if st is not None:
        return dict(st)
    return {"color": f"C{(fallback + 2) % 10}", "label": kind.upper(), "lw": 1.4, "ls": "-"}


def _new_figure(name: str, **kw: Any) -> plt.Figure:
    return plt.figure(figsize=FIGSIZE[name], dpi=DPI, layout="constrained", **kw)


def _save(fig: plt.Figure, path: Path | str) -> Path:
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(p, dpi=DPI)  # no bbox_inches="tight": the pixel size stays FIGSIZE * DPI
    plt.close(fig)
    return p


def _robust_ylim(values: Sequence[np.ndarray], t: Sequence[np.ndarray], t_from_s: float,
                 pad: float = 0.12) -> tuple[float, float] | None:
    """y-limits covering every curve from ``t_from_s`` on (the initial spike then goes to an inset)."""
    lo, hi = math.inf, -math.inf
    for v, tt in zip(values, t, strict=True):
        sel = np.asarray(v)[(np.asarray(tt) >= t_from_s) & np.isfinite(v)]
        if sel.size:
            lo, hi = min(lo, float(sel.min())), max(hi, float(sel.max()))
    if not math.isfinite(lo):
        return None
    span = hi - lo if hi > lo else max(abs(hi), 1.0)
    return lo - pad * span, hi + pad * span


def _full_range(values: Sequence[np.ndarray]) -> tuple[float, float]:
    finite = [np.asarray(v)[np.isfinite(v)] for v in values]
    finite = [f for f in finite if f.size]
    if not finite:
        return -1.0, 1.0
    return min(float(f.min()) for f in finite), max(float(f.max()) for f in finite)


def _nice_ceil(x: float) -> float:
    """The smallest of 1, 2, 2.5, 5 x 10^k that is >= x."""
    if not (x > 0 and math.isfinite(x)):
        return 1.0
    e = 10.0 ** math.floor(math.log10(x))
    return next(m * e for m in (1.0, 2.0, 2.5, 5.0, 10.0) if m * e >= x * (1 - 1e-12))


def transient_end(t_s: np.ndarray, signals: Sequence[np.ndarray], *, margin: float = 1.0) -> float:
    """End of the initial transient: after it every signal stays within the range it has over the second
    half of the run, widened by ``margin`` times that range on each side; rounded up to a nice number.

    Args:
        t_s: (K,) times, s.
        signals: arrays of shape (K, ...) (all columns are considered).
        margin: widening of the late range, in units of its span.

    Returns:
        A time in s, at least 1 % and at most 50 % of the run (1.0 for fewer than 4 samples).
    """
    t = np.asarray(t_s, dtype=float)
    if t.size < 4 or not math.isfinite(t[-1] - t[0]) or t[-1] <= t[0]:
        return 1.0
    T = float(t[-1] - t[0])
    late = t >= t[0] + 0.5 * T
    end = t[0]
    for sig in signals:
        v = np.asarray(sig, dtype=float).reshape(len(t), -1)
        for col in v.T:
            ref = col[late & np.isfinite(col)]
            if ref.size == 0:
                continue
            lo, hi = float(ref.min()), float(ref.max())
            span = max(hi - lo, 1e-12 * max(abs(lo), abs(hi), 1.0))
            out = np.flatnonzero(~late & ((col < lo - margin * span) | (col > hi + margin * span)))
            if out.size:
                end = max(end, float(t[out[-1]]))
    nice = _nice_ceil(end - t[0]) if end > t[0] else 0.0
    return float(min(max(nice, 0.01 * T), 0.5 * T))


def _pair_axes(fig: plt.Figure, gs: Any, row: int) -> tuple[Axes, Axes]:
    """A narrow axes for the initial transient (left) and a wide one for the whole run (right)."""
    return fig.add_subplot(gs[row, 0]), fig.add_subplot(gs[row, 1])


def _plot_pair(ax_tr: Axes, ax_all: Axes, curves: Sequence[tuple[np.ndarray, np.ndarray, dict[str, Any]]],
               t_tr_s: float) -> bool:
    """Plot curves twice: over [0, t_tr_s] at full range (left) and over the whole run (right).

    On the right the y-range is that of t >= t_tr_s when the initial spike is more than 4x larger, so the
    learned steady behaviour stays legible (the spike is on the left); the transient window is shaded.

    Returns:
        Whether the right axes' y-range was clipped.
    """
    for t, v, st in curves:
        t, v = np.asarray(t), np.asarray(v)
        m = t <= t_tr_s
        ax_tr.plot(t[m], v[m], **st)
        ax_all.plot(t, v, **st)
    ax_tr.set_xlim(0.0, t_tr_s)
    ts, vs = [c[0] for c in curves], [c[1] for c in curves]
    lim = _robust_ylim(vs, ts, t_tr_s)
    lo, hi = _full_range(vs)
    if lim is not None and (hi - lo) > 4.0 * (lim[1] - lim[0]):
        ax_all.set_ylim(*lim)
        clipped = True
    else:
        clipped = False
    ax_all.axvspan(0.0, t_tr_s, color="0.85", alpha=0.5, lw=0, zorder=0)
    for ax in (ax_tr, ax_all):
        ax.ticklabel_format(axis="y", style="sci", scilimits=(-3, 4), useMathText=True)
    return clipped


def _whole_run_title(what: str, clipped: bool, t_tr_s: float) -> str:
    return f"{what}, whole run" + (f" (y-range of t >= {t_tr_s:.3g} s)" if clipped else "")


def _check_results(results: Mapping[str, RunResult], what: str) -> list[tuple[str, RunResult]]:
    items = [(k, r) for k, r in results.items() if r is not None]
    if not items:
        raise ConfigError(f"{what}: no runs given")
    return items


def _kind(key: str, result: RunResult) -> str:
    kind = getattr(getattr(result.scenario, "controller", None), "kind", None)
    return str(kind or key).lower()


def _t(result: RunResult) -> np.ndarray:
    return np.asarray(result.arrays["t_s"], dtype=float)


def _status_note(result: RunResult) -> str:
    return "" if result.status == "ok" else f" [{result.status}]"


# ---------------------------------------------------------------------------------------------- Example 1
def figure_example1(pndsc: Example1Result, ndsc: Example1Result, path: Path | str) -> Path:
    """Fig. 1 analogue: Example 1 (eqs. 56-57), output x1, learning f vs f_hat and input u, PNDSC vs NDSC.

    Args:
        pndsc, ndsc: :func:`controllers.example1.run_example1` results.
        path: PNG to write.

    Returns:
        ``path``.
    """
    runs = [("pndsc", pndsc), ("ndsc", ndsc)]
    t_tr = max(transient_end(r.t_s, [r.u, r.f_hat], margin=3.0) for _, r in runs)  # the learning spike
    t_x1 = max(transient_end(r.t_s, [r.x1]) for _, r in runs)
    with plt.rc_context(_RC):
        fig = _new_figure("example1")
        gs = fig.add_gridspec(4, 2, width_ratios=[1, 3])
        rows = [
            ("(a) output $x_1$", "$x_1$ (-)", t_x1, [(r.t_s, r.x1, _style(k)) for k, r in runs]),
            ("(c) control input $u$", "u (-)", t_tr, [(r.t_s, r.u, _style(k)) for k, r in runs]),
        ]
        for k, r in runs:
            lab = _style(k)["label"]
            letter = "b" if k == "pndsc" else "b'"
            rows.append((f"({letter}) NN learning profile, {lab}", "f, $\\hat f$ (-)", t_tr,
                         [(r.t_s, r.f, _F_STYLE), (r.t_s, r.f_hat, _FHAT_STYLE)]))
        rows = [rows[0], rows[2], rows[3], rows[1]]  # x1, learning PNDSC, learning NDSC, u
        for row, (title, ylabel, window, curves) in enumerate(rows):
            ax_tr, ax_all = _pair_axes(fig, gs, row)
            clipped = _plot_pair(ax_tr, ax_all, curves, window)
            ax_tr.set(title=f"first {window:.3g} s", ylabel=ylabel)
            ax_all.set(title=_whole_run_title(title, clipped, window))
            if row == len(rows) - 1:
                ax_tr.set_xlabel("time t (s)")
                ax_all.set_xlabel("time t (s)")
        handles = [Line2D([], [], **_style("pndsc")), Line2D([], [], **_style("ndsc")),
                   Line2D([], [], **_F_STYLE), Line2D([], [], **_FHAT_STYLE)]
        fig.legend(handles=handles, loc="outside lower center", ncols=4)
        fig.suptitle("Fig. 1 analogue: Example 1 (eqs. 56-57), PNDSC vs NDSC", fontsize=13)
        return _save(fig, path)


# ---------------------------------------------------------------------------------------------- Fig. 3
def figure_formation(result: RunResult, path: Path | str, *, n_snapshots: int = 6) -> Path:
    """Fig. 3 analogue: the fleet in the north-east plane (north up, east right).

    Leaders' hulls (triangles for 3 leaders) and the followers' positions at ``n_snapshots`` instants evenly
    spread over the run, the followers' trails, start (o) and end (square) markers.

    Args:
        result: a run.
        path: PNG to write.
        n_snapshots: number of hull snapshots (>= 1), first and last sample included.

    Returns:
        ``path``.
    """
    if isinstance(n_snapshots, bool) or not isinstance(n_snapshots, int) or n_snapshots < 1:
        raise ConfigError(f"figure_formation: n_snapshots must be an integer >= 1, got {n_snapshots!r}")
    a, sc = result.arrays, result.scenario
    t = _t(result)
    eta, leaders = np.asarray(a["eta"]), np.asarray(a["leaders_eta"])
    names, lnames = list(sc.follower_names), list(sc.leader_names)
    k = len(t)
    with plt.rc_context(_RC):
        fig = _new_figure("formation")
        ax = fig.add_subplot(1, 1, 1)
        ax.set_aspect("equal", adjustable="datalim")
        if k:
            snaps = np.unique(np.linspace(0, k - 1, n_snapshots).round().astype(int))
            shade = np.linspace(0.35, 0.9, len(snaps))
            xy = np.concatenate([leaders[..., :2].reshape(-1, 2), eta[..., :2].reshape(-1, 2)])
            xy = xy[np.isfinite(xy).all(axis=1)]
            span = float(np.ptp(xy, axis=0).max()) if len(xy) else 1.0
            labelled: list[np.ndarray] = []
            order = [len(snaps) - 1, *range(len(snaps) - 1)]  # the last instant is always labelled
            for j in order:
                s = snaps[j]
                poly = metrics.hull_polygon(leaders[s, :, :2])
                col = plt.cm.Blues(shade[j])
                ax.fill(poly[:, 1], poly[:, 0], color=col, alpha=0.10, zorder=1)
                ax.plot(poly[:, 1], poly[:, 0], color=col, lw=1.3, zorder=2)
                ax.plot(leaders[s, :, 1], leaders[s, :, 0], "^", color="tab:blue", ms=7, zorder=4)
                ax.plot(eta[s, :, 1], eta[s, :, 0], ".", color="0.25", ms=5, zorder=5)
                if not np.isfinite(leaders[s, :, 0]).any():
                    continue
                top = int(np.nanargmax(leaders[s, :, 0]))
                anchor = leaders[s, top, :2]
                if any(np.hypot(*(anchor - q)) < 0.06 * span for q in labelled):
                    continue  # too close to a label already drawn
                labelled.append(anchor)
                ax.annotate(f"t = {t[s]:.3g} s", (anchor[1], anchor[0]), xytext=(0, 7), ha="center",
                            textcoords="offset points", fontsize=8.5, color="tab:blue", zorder=7,
                            bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.8})
            for li in range(leaders.shape[1]):
                ax.plot(leaders[:, li, 1], leaders[:, li, 0], color="tab:blue", lw=0.6, ls=":", alpha=0.7,
                        zorder=1)
            for i, n in enumerate(names):
                col = f"C{(i + 1) % 10}"
                ax.plot(eta[:, i, 1], eta[:, i, 0], color=col, lw=1.5, label=n, zorder=3)
                ax.plot(eta[0, i, 1], eta[0, i, 0], "o", mfc="white", mec=col, mew=1.8, ms=7, zorder=6)
                ax.plot(eta[-1, i, 1], eta[-1, i, 0], "s", color=col, ms=6, zorder=6)
        ax.margins(0.07)
        handles, labels = ax.get_legend_handles_labels()
        extra = [
            Line2D([], [], color="tab:blue", marker="^", ls="-", lw=1.3,
                   label=f"leaders {', '.join(lnames)}, hull (light: early, dark: late)"),
            Line2D([], [], color="tab:blue", ls=":", lw=0.8, label="leader paths"),
            Line2D([], [], color="0.3", marker="o", mfc="white", ls="", label="start"),
            Line2D([], [], color="0.3", marker="s", ls="", label="end"),
            Line2D([], [], color="0.25", marker=".", ls="", label="followers at the snapshots"),
        ]
        fig.legend(handles=handles + extra, labels=labels + [h.get_label() for h in extra],
                   loc="outside lower center", ncols=4, fontsize=8.5)
        ax.set(xlabel="east y (m)", ylabel="north x (m)")
        ax.set_title(f"{sc.name}, {_kind('', result).upper()}, {len(snaps) if k else 0} snapshots over "
                     f"{t[-1] if k else 0:.3g} s{_status_note(result)}")
        fig.suptitle("Fig. 3 analogue: containment of the followers in the leaders' hull "
                     "(north up, east right)", fontsize=12)
        return _save(fig, path)


def _norm_figure(results: Mapping[str, RunResult], path: Path | str, *, signal: str, name: str, symbol: str,
                 unit: str, title: str) -> Path:
    items = _check_results(results, f"figure_{name}")
    with plt.rc_context(_RC):
        fig = _new_figure(name)
        ax_lin, ax_log = fig.subplots(2, 1, sharex=True)
        for j, (key, r) in enumerate(items):
            t, y = _t(r), metrics.norm_per_sample(np.asarray(r.arrays[signal])) if len(_t(r)) else np.zeros(0)
            st = _style(_kind(key, r), j)
            st["label"] = f"{st['label']}{_status_note(r)}"
            ax_lin.plot(t, y, **st)
            pos = np.where(y > 0, y, np.nan)
            ax_log.semilogy(t, pos, **st)
        ax_lin.set(ylabel=f"{symbol} ({unit})", title="linear scale")
        ax_log.set(ylabel=f"{symbol} ({unit})", xlabel="time t (s)", title="log scale")
        ax_lin.legend(loc="upper right")
        ax_lin.ticklabel_format(axis="y", style="sci", scilimits=(-3, 4), useMathText=True)
        ax_log.grid(True, which="both", alpha=0.25)
        fig.suptitle(title, fontsize=12)
        return _save(fig, path)


def figure_z1(results: Mapping[str, RunResult], path: Path | str) -> Path:
    """Fig. 4 analogue: ‖z1(t)‖ with all followers stacked, one curve per run (NDSC, PNDSC), linear and log.

    ‖z1‖ mixes metres and radians as the paper's figure does.
    """
    return _norm_figure(results, path, signal="z1", name="z1", symbol=r"$\|z_1(t)\|$", unit="m, rad",
                        title="Fig. 4 analogue: tracking error $\\|z_1(t)\\|$, all followers stacked")


def figure_tau(results: Mapping[str, RunResult], path: Path | str) -> Path:
    """Fig. 7 analogue: ‖tau(t)‖ with all followers stacked (N and N m mixed), one curve per run."""
    return _norm_figure(results, path, signal="tau", name="tau", symbol=r"$\|\tau(t)\|$", unit="N, N m",
                        title="Fig. 7 analogue: control inputs $\\|\\tau(t)\\|$, all followers stacked")


# ---------------------------------------------------------------------------------------------- Figs. 5, 6
def figure_learning(result: RunResult, path: Path | str, *, follower: int | str = 0,
                    title_fig: str | None = None, transient_s: float | None = None) -> Path:
    """Figs. 5/6 analogue: the unknown dynamics f and the network's f_hat in u, v, r for one follower.

    Args:
        result: a run.
        path: PNG to write.
        follower: index or name of the follower.
        title_fig: the paper figure named in the title; default "Fig. 5" for NDSC, "Fig. 6" for PNDSC.
        transient_s: length of the initial transient shown at full range in the left column, s; default
            :func:`transient_end` of f and f_hat (``compare_figures`` uses one value for both runs).

    Returns:
        ``path``.
    """
    sc = result.scenario
    names = list(sc.follower_names)
    if isinstance(follower, str):
        if follower not in names:
            raise ConfigError(f"figure_learning: unknown follower {follower!r}; known: {', '.join(names)}")
        i = names.index(follower)
    else:
        i = int(follower)
        if not 0 <= i < len(names):
            raise ConfigError(f"figure_learning: follower index {follower} out of range 0..{len(names) - 1}")
    kind = _kind("", result)
    if title_fig is None:
        title_fig = {"ndsc": "Fig. 5", "pndsc": "Fig. 6"}.get(kind, "Figs. 5-6")
    a, t = result.arrays, _t(result)
    f, fh = np.asarray(a["f"])[:, i], np.asarray(a["f_hat"])[:, i]
    t_tr = transient_s if transient_s is not None else transient_end(t, [f, fh])
    with plt.rc_context(_RC):
        fig = _new_figure("learning")
        gs = fig.add_gridspec(3, 2, width_ratios=[1, 3])
        for j, (axis, what, unit) in enumerate(_AXES):
            ax_tr, ax_all = _pair_axes(fig, gs, j)
            clipped = _plot_pair(ax_tr, ax_all, [(t, f[:, j], _F_STYLE), (t, fh[:, j], _FHAT_STYLE)], t_tr)
            ax_tr.set(ylabel=f"$f_{axis}$, $\\hat f_{axis}$ ({unit})",
                      title=f"{what} ({axis}), first {t_tr:.3g} s")
            ax_all.set(title=_whole_run_title(f"{what} ({axis})", clipped, t_tr))
            if j == len(_AXES) - 1:
                ax_tr.set_xlabel("time t (s)")
                ax_all.set_xlabel("time t (s)")
        fig.legend(handles=[Line2D([], [], **_F_STYLE), Line2D([], [], **_FHAT_STYLE)],
                   loc="outside lower center", ncols=2)
        fig.suptitle(f"{title_fig} analogue: NN learning of the unknown dynamics, follower {names[i]}, "
                     f"{_style(kind)['label']}{_status_note(result)}", fontsize=12)
        return _save(fig, path)


# ---------------------------------------------------------------------------------------------- sets
def _pick(results: Mapping[str, RunResult], kind: str) -> RunResult | None:
    for key, r in results.items():
        if r is not None and _kind(key, r) == kind:
            return r
    return None


def compare_figures(results: Mapping[str, RunResult], out_dir: Path | str) -> list[Path]:
    """Write the comparison figures of NDSC and PNDSC runs of one scenario.

    Files: ``fig3_formation.png`` (the PNDSC run, else the first), ``fig4_z1_norm.png``,
    ``fig5_learning_ndsc.png`` (if an NDSC run is given), ``fig6_learning_pndsc.png`` (if a PNDSC run is
    given), ``fig7_tau_norm.png``; learning figures show the first follower.

    Args:
        results: runs keyed by label (usually the controller kind); the kind is read from each scenario.
        out_dir: directory (created).

    Returns:
        The paths written, in the order above.
    """
    items = _check_results(results, "compare_figures")
    out = Path(out_dir)
    pndsc, ndsc = _pick(results, "pndsc"), _pick(results, "ndsc")
    paths = [figure_formation(pndsc or items[0][1], out / COMPARE_FILES[0])]
    paths.append(figure_z1(results, out / COMPARE_FILES[1]))
    learn = [r for r in (ndsc, pndsc) if r is not None and len(r.arrays["t_s"])]
    # One transient window for Figs. 5 and 6, so that they compare.
    t_tr = max((transient_end(r.arrays["t_s"], [r.arrays["f"][:, 0], r.arrays["f_hat"][:, 0]])
                for r in learn), default=None)
    if ndsc is not None:
        paths.append(figure_learning(ndsc, out / COMPARE_FILES[2], title_fig="Fig. 5", transient_s=t_tr))
    if pndsc is not None:
        paths.append(figure_learning(pndsc, out / COMPARE_FILES[3], title_fig="Fig. 6", transient_s=t_tr))
    paths.append(figure_tau(results, out / COMPARE_FILES[4]))
    return paths


def example1_figures(pndsc: Example1Result, ndsc: Example1Result, out_dir: Path | str) -> list[Path]:
    """Write ``fig1_example1.png`` (:func:`figure_example1`) into ``out_dir``; returns ``[path]``."""
    return [figure_example1(pndsc, ndsc, Path(out_dir) / EXAMPLE1_FILES[0])]
