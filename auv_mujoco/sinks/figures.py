"""Publication-style figures of runs (matplotlib, Agg backend); the only module of the project importing it.

Each figure is titled with the paper figure it corresponds to (Peng et al. 2015) and drawn from the recorded
arrays with the same metric functions as ``check`` and ``compare`` (:mod:`auv_mujoco.analysis.metrics`):

| function | file (``compare_figures`` / ``example1_figures``) | paper |
|---|---|---|
| :func:`figure_example1` | ``fig1_example1.png`` | Fig. 1: Example 1, x1, f vs f_hat and u, PNDSC vs NDSC |
| :func:`figure_formation` | ``fig3_formation.png`` (the PNDSC run) | Fig. 3: containment in the plane |
| :func:`figure_z1` | ``fig4_z1_norm.png`` | Fig. 4: ‖z1(t)‖, all followers stacked, one curve per law |
| :func:`figure_learning` | ``fig5_learning_ndsc.png``, ``fig6_learning_pndsc.png``, ``fig5-6_learning_<law>.png`` | Figs. 5-6: f vs f_hat, one per law |
| :func:`figure_tau` | ``fig7_tau_norm.png`` | Fig. 7: ‖tau(t)‖, all followers stacked, one curve per law |

The comparison figures take runs keyed by the law's name (``compare``'s folder name): PNDSC and NDSC keep their
colours (blue solid, red dashed), every other law gets its own colour and line style (:func:`law_styles`).

Plan views use the map convention: **north up, east right** (the vertical axis is x north, the horizontal
axis is y east), equal scale. Figures are written at ``DPI`` = 150 with fixed sizes (``FIGSIZE``, inches), so
a PNG is ``FIGSIZE * DPI`` pixels.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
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
from auv_mujoco.sinks.run_dir import naming
from controllers.dsc_law import DSC_SIGNALS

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
    "has_signal",
    "law_styles",
    "learning_file",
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
_EXTRA_COLORS = ("tab:green", "tab:purple", "tab:brown", "tab:pink", "tab:olive", "tab:cyan", "tab:gray",
                 "black")
_EXTRA_LINESTYLES = ("-.", ":", (0, (5, 1.5)), (0, (3, 1, 1, 1, 1, 1)))
"""Laws other than PNDSC and NDSC: colour i % 8 and line style (i // 8) % 4, distinct for 32 laws."""
LEARNING_FILES = {"ndsc": "fig5_learning_ndsc.png", "pndsc": "fig6_learning_pndsc.png"}
BUILTIN_ORDER = ("ndsc", "pndsc")
"""The order of the learning figures of the built-in laws (Fig. 5 NDSC, Fig. 6 PNDSC), before the others'."""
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
    """The line style of a law: PNDSC's and NDSC's own, else the ``fallback``-th extra style, labelled ``kind``.

    Args:
        kind: the law's name.
        fallback: the law's index among the laws that are neither PNDSC nor NDSC.
    """
    st = KIND_STYLE.get(kind)
    if st is not None:
        return dict(st)
    i = max(int(fallback), 0)
    return {"color": _EXTRA_COLORS[i % len(_EXTRA_COLORS)], "label": kind, "lw": 1.4,
            "ls": _EXTRA_LINESTYLES[(i // len(_EXTRA_COLORS)) % len(_EXTRA_LINESTYLES)]}


def law_styles(names: Sequence[str]) -> dict[str, dict[str, Any]]:
    """A distinct line style per law name (matplotlib ``plot`` keywords, ``label`` included), in order.

    ``pndsc`` and ``ndsc`` keep their styles; the other laws take the extra styles in their order.
    """
    out, extra = {}, 0
    for n in names:
        if n in KIND_STYLE:
            out[n] = _style(n)
        else:
            out[n] = _style(n, extra)
            extra += 1
    return out


def learning_file(name: str) -> str:
    """The file of a law's Figs. 5-6 analogue: ``fig5_learning_ndsc.png``, ``fig6_learning_pndsc.png``,
    else ``fig5-6_learning_<name>.png``."""
    return LEARNING_FILES.get(name, f"fig5-6_learning_{name}.png")


def has_signal(result: RunResult, name: str) -> bool:
    """Whether a run recorded ``name`` (a law that does not declare a signal leaves it absent or all NaN)."""
    v = result.arrays.get(name)
    return v is not None and np.size(v) > 0 and bool(np.isfinite(v).any())


def _new_figure(name: str, **kw: Any) -> plt.Figure:
    return plt.figure(figsize=FIGSIZE[name], dpi=DPI, layout="constrained", **kw)


def _save(fig: plt.Figure, path: Path | str) -> Path:
    p = Path(path)
    try:
        with naming(p):  # a full disk's write() names no file
            p.parent.mkdir(parents=True, exist_ok=True)
            fig.savefig(p, dpi=DPI)  # no bbox_inches="tight": the pixel size stays FIGSIZE * DPI
    finally:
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
    """The law's name: the key it is given under, else its scenario's controller.kind lowercased."""
    if key:
        return str(key)
    kind = getattr(getattr(result.scenario, "controller", None), "kind", None)
    return str(kind or "").lower()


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
def figure_formation(result: RunResult, path: Path | str, *, n_snapshots: int = 6,
                     name: str | None = None) -> Path:
    """Fig. 3 analogue: the fleet in the north-east plane (north up, east right).

    Leaders' hulls (triangles for 3 leaders) and the followers' positions at ``n_snapshots`` instants evenly
    spread over the run, the followers' trails, start (o) and end (square) markers.

    Args:
        result: a run.
        path: PNG to write.
        n_snapshots: number of hull snapshots (>= 1), first and last sample included.
        name: the law's name in the title; default its scenario's controller.kind.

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
        law = _style(name or _kind("", result))["label"]
        ax.set_title(f"{sc.name}, {law}, {len(snaps) if k else 0} snapshots over "
                     f"{t[-1] if k else 0:.3g} s{_status_note(result)}")
        fig.suptitle("Fig. 3 analogue: containment of the followers in the leaders' hull "
                     "(north up, east right)", fontsize=12)
        return _save(fig, path)


def _norm_figure(results: Mapping[str, RunResult], path: Path | str, *, signal: str, name: str, symbol: str,
                 unit: str, title: str) -> Path:
    items = _check_results(results, f"figure_{name}")
    styles = law_styles([_kind(key, r) for key, r in items])
    with plt.rc_context(_RC):
        fig = _new_figure(name)
        ax_lin, ax_log = fig.subplots(2, 1, sharex=True)
        for key, r in items:
            if len(_t(r)) and not has_signal(r, signal):
                continue  # a law that does not record this signal is absent from the figure
            t, y = _t(r), metrics.norm_per_sample(np.asarray(r.arrays[signal])) if len(_t(r)) else np.zeros(0)
            st = dict(styles[_kind(key, r)])
            st["label"] = f"{st['label']}{_status_note(r)}"
            ax_lin.plot(t, y, **st)
            pos = np.where(y > 0, y, np.nan)
            ax_log.semilogy(t, pos, **st)
        ax_lin.set(ylabel=f"{symbol} ({unit})", title="linear scale")
        ax_log.set(ylabel=f"{symbol} ({unit})", xlabel="time t (s)", title="log scale")
        ax_lin.legend(loc="upper right", ncols=1 if len(items) <= 4 else 2)
        ax_lin.ticklabel_format(axis="y", style="sci", scilimits=(-3, 4), useMathText=True)
        ax_log.grid(True, which="both", alpha=0.25)
        fig.suptitle(title, fontsize=12)
        return _save(fig, path)


def figure_z1(results: Mapping[str, RunResult], path: Path | str) -> Path:
    """Fig. 4 analogue: ‖z1(t)‖ with all followers stacked, one curve per law, linear and log.

    Args:
        results: runs keyed by the law's name (styles: :func:`law_styles`); a run that does not record z1 is
            left out.
        path: PNG to write.

    ‖z1‖ mixes metres and radians as the paper's figure does.
    """
    return _norm_figure(results, path, signal="z1", name="z1", symbol=r"$\|z_1(t)\|$", unit="m, rad",
                        title="Fig. 4 analogue: tracking error $\\|z_1(t)\\|$, all followers stacked")


def figure_tau(results: Mapping[str, RunResult], path: Path | str) -> Path:
    """Fig. 7 analogue: ‖tau(t)‖ with all followers stacked (N and N m mixed), one curve per law (keyed and
    styled as in :func:`figure_z1`)."""
    return _norm_figure(results, path, signal="tau", name="tau", symbol=r"$\|\tau(t)\|$", unit="N, N m",
                        title="Fig. 7 analogue: control inputs $\\|\\tau(t)\\|$, all followers stacked")


# ---------------------------------------------------------------------------------------------- Figs. 5, 6
def figure_learning(result: RunResult, path: Path | str, *, follower: int | str = 0,
                    title_fig: str | None = None, transient_s: float | None = None,
                    name: str | None = None) -> Path:
    """Figs. 5/6 analogue: the unknown dynamics f and the network's f_hat in u, v, r for one follower.

    Args:
        result: a run.
        path: PNG to write.
        follower: index or name of the follower.
        title_fig: the paper figure named in the title; default "Fig. 5" for NDSC, "Fig. 6" for PNDSC.
        transient_s: length of the initial transient shown at full range in the left column, s; default
            :func:`transient_end` of f and f_hat (``compare_figures`` uses one value for every run).
        name: the law's name in the title; default its scenario's controller.kind.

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
    kind = name or _kind("", result)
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
def _learning_follower(result: RunResult) -> int | None:
    """The first follower whose f_hat was recorded (a mixed fleet may leave some NaN), or None."""
    if not (has_signal(result, "f_hat") and has_signal(result, "f")):
        return None
    fh = np.asarray(result.arrays["f_hat"])
    rows = np.flatnonzero(np.isfinite(fh).reshape(fh.shape[0], fh.shape[1], -1).any(axis=(0, 2)))
    return int(rows[0]) if rows.size else None


def compare_figures(results: Mapping[str, RunResult], out_dir: Path | str) -> list[Path]:
    """Write the comparison figures of runs of one scenario under several laws, every law overlaid.

    Files, in this order: ``fig3_formation.png`` (the ``pndsc`` run, else the first), ``fig4_z1_norm.png``
    (one curve per law), the Figs. 5-6 analogue of every law that records f_hat (:func:`learning_file`:
    ``fig5_learning_ndsc.png``, ``fig6_learning_pndsc.png``, then the others' ``fig5-6_learning_<name>.png``
    in the order given; the first follower whose f_hat is recorded, all with one transient window so that
    they compare), ``fig7_tau_norm.png`` (one curve per law). A law without a signal is absent from that
    figure; a figure no law has the signal of is not written.

    Args:
        results: runs keyed by the law's name (``compare``'s folder name: ``ndsc``, ``pndsc``, ``mylaw``...).
        out_dir: directory (created).

    Returns:
        The paths written, in the order above.
    """
    items = _check_results(results, "compare_figures")
    out = Path(out_dir)
    named = {_kind(key, r): r for key, r in items}
    drawable = {n: r for n, r in named.items() if len(_t(r))}
    first = "pndsc" if "pndsc" in named else next(iter(named))
    paths = [figure_formation(named[first], out / COMPARE_FILES[0], name=first)]
    if not drawable or any(has_signal(r, "z1") for r in drawable.values()):
        paths.append(figure_z1(named, out / COMPARE_FILES[1]))
    learn = {n: (r, i) for n, r in drawable.items() if (i := _learning_follower(r)) is not None}
    # One transient window for every Figs. 5-6 analogue, so that they compare.
    t_tr = max((transient_end(r.arrays["t_s"], [r.arrays["f"][:, i], r.arrays["f_hat"][:, i]])
                for r, i in learn.values()), default=None)
    order = sorted(learn, key=lambda n: (BUILTIN_ORDER.index(n) if n in BUILTIN_ORDER else len(BUILTIN_ORDER)))
    for n in order:
        r, i = learn[n]
        paths.append(figure_learning(r, out / learning_file(n), follower=i, transient_s=t_tr, name=n,
                                     title_fig={"ndsc": "Fig. 5", "pndsc": "Fig. 6"}.get(n, "Figs. 5-6")))
    if not drawable or any(has_signal(r, "tau") for r in drawable.values()):
        paths.append(figure_tau(named, out / COMPARE_FILES[4]))
    for sig in law_signal_names(drawable.values()):  # the laws' own declared signals, like the built-in ones
        paths.append(figure_law_signal(named, sig, out / f"fig_signal_{sig}.png"))
    return paths


_DSC_NAMES = frozenset(s.name for s in DSC_SIGNALS)
"""The neural DSC laws' signals, which the paper's figures draw (Figs. 5-6)."""


def law_signal_names(results: Iterable[RunResult]) -> list[str]:
    """The signals the laws declared (RunResult.signals) that the paper's figures do not draw already (the neural
    DSC laws' f_hat, z2, ...), recorded with some finite value, in the order first seen."""
    out: list[str] = []
    for r in results:
        for k in r.signals:
            if (k not in _DSC_NAMES and k not in out and k in r.arrays
                    and np.isfinite(np.asarray(r.arrays[k], dtype=float)).any()):
                out.append(k)
    return out


def figure_law_signal(results: Mapping[str, RunResult], signal: str, path: Path | str) -> Path:
    """||signal(t)|| with every follower that records it stacked, one curve per law that declares it."""
    items = _check_results(results, "figure_law_signal")
    styles = law_styles([_kind(key, r) for key, r in items])
    with plt.rc_context(_RC):
        fig = plt.figure(figsize=FIGSIZE["tau"], dpi=DPI, layout="constrained")
        ax = fig.subplots(1, 1)
        for key, r in items:
            a = r.arrays.get(signal)
            if a is None or not len(_t(r)):
                continue
            x = np.asarray(a, dtype=float).reshape(len(_t(r)), -1)
            if not np.isfinite(x).any():
                continue
            st = dict(styles[_kind(key, r)])
            st["label"] = f"{st['label']}{_status_note(r)}"
            ax.plot(_t(r), np.sqrt(np.nansum(x * x, axis=1)), **st)
        ax.set(xlabel="time t (s)", ylabel=f"||{signal}||", title=f"the laws' own signal {signal!r}, every follower "
               "that records it stacked")
        ax.legend(loc="upper right")
        return _save(fig, path)


def example1_figures(pndsc: Example1Result, ndsc: Example1Result, out_dir: Path | str) -> list[Path]:
    """Write ``fig1_example1.png`` (:func:`figure_example1`) into ``out_dir``; returns ``[path]``."""
    return [figure_example1(pndsc, ndsc, Path(out_dir) / EXAMPLE1_FILES[0])]
