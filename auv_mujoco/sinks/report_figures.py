"""A report's figures: the paper's figures drawn from a run directory's trajectory.npz
(:mod:`auv_mujoco.sinks.figures`, as ``compare`` draws them), and the PNG files a folder already holds."""

from __future__ import annotations

import tempfile
import zipfile
import zlib
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from auv_mujoco.errors import ConfigError
from auv_mujoco.sinks.report_files import read_bytes
from auv_mujoco.sinks.report_model import Figure
from auv_mujoco.sinks.run_dir import TRAJECTORY_KEYS

__all__ = ["MAX_PLAN_FOLLOWERS", "RecordedRun", "draw_figures", "figure_title", "png_files", "recorded"]


@dataclass(frozen=True)
class _Law:
    kind: str


@dataclass(frozen=True)
class _Scenario:
    """What the figures read of a scenario (name, controller.kind, the vehicles' names)."""

    name: str
    controller: _Law
    follower_names: tuple[str, ...]
    leader_names: tuple[str, ...]


_NPZ_ERRORS = (OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error)
"""What reading a damaged trajectory.npz raises."""


class _Arrays(Mapping):
    """trajectory.npz's arrays, each read once when first asked for."""

    def __init__(self, npz: Any, path: Path) -> None:
        self._npz, self._path, self._cache = npz, path, {}

    def __getitem__(self, key: str) -> Any:
        if key not in self._cache:
            if key not in self._npz.files:
                raise KeyError(key)
            try:
                self._cache[key] = self._npz[key]
            except _NPZ_ERRORS as e:
                raise ConfigError(f"{self._path}: cannot read its array {key!r}: {e}") from None
        return self._cache[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._npz.files)

    def __len__(self) -> int:
        return len(self._npz.files)


@dataclass(frozen=True)
class RecordedRun:
    """A run as :mod:`auv_mujoco.sinks.figures` reads it (RunResult's scenario, arrays, status, signals)."""

    scenario: _Scenario
    arrays: Mapping[str, Any]
    status: str
    signals: tuple[str, ...]


_TESTBED_ARRAYS = frozenset({*TRAJECTORY_KEYS, "follower_names", "leader_names", "adjacency", "msg_age_s",
                             "link_up", "topology", "edge_sent", "edge_delivered", "edge_names", "tau_cmd",
                             "thrust_N", "thrust_saturated"})


@contextmanager
def recorded(run_dir: Path, metrics: Mapping[str, Any], toml: Mapping[str, Any]) -> Iterator[RecordedRun]:
    import numpy as np

    path = run_dir / "trajectory.npz"
    try:
        npz = np.load(path, allow_pickle=False)
    except _NPZ_ERRORS as e:
        raise ConfigError(f"{path}: cannot read: {getattr(e, 'strerror', None) or e}") from None
    try:
        if not isinstance(npz, Mapping) or "t_s" not in npz.files:
            raise ConfigError(f"{path}: not a trajectory (no t_s array)")
        arrays = _Arrays(npz, path)
        names = tuple(str(n) for n in arrays["follower_names"]) if "follower_names" in npz.files else ()
        lnames = tuple(str(n) for n in arrays["leader_names"]) if "leader_names" in npz.files else ()
        sc = _Scenario(str(metrics.get("scenario") or toml.get("name") or run_dir.name),
                       _Law(str(metrics.get("controller") or "")), names, lnames)
        signals = tuple(k for k in npz.files if k not in _TESTBED_ARRAYS and not k.startswith("force_"))
        yield RecordedRun(sc, arrays, str(metrics.get("status") or "ok"), signals)
    finally:
        npz.close()


MAX_PLAN_FOLLOWERS = 24
"""Followers drawn in the plan view (Fig. 3) of a report: a larger fleet is shown by this many, evenly spread
over its list (its legend names each one; 1000 names took 50 s and overflowed the figure); the other figures
stack or pick followers as compare's do."""


def draw_figures(runs: Mapping[str, RecordedRun], source: str) -> tuple[list[Figure], list[str]]:
    """The paper's figures of ``runs`` (keyed by law) as ``compare`` draws them
    (:func:`auv_mujoco.sinks.figures.compare_figures`: Fig. 3 of the pndsc run, else the first; Figs. 4 and 7
    with every law; Figs. 5-6 of each law that records f_hat, one transient window; the laws' own signals),
    except that Fig. 3 of a fleet above :data:`MAX_PLAN_FOLLOWERS` shows that many of its followers.

    Returns:
        (figures, notes): a run too short to draw gives a note and no figure.
    """
    drawable = {k: r for k, r in runs.items() if len(r.arrays["t_s"]) > 1}
    if not drawable:
        return [], [f"no figures: {source} holds fewer than 2 samples"]
    from auv_mujoco.sinks import figures as F

    notes: list[str] = []
    done: list[tuple[Path, str]] = []

    def draw(name: str, make: Any, extra: str = "") -> None:
        """One figure; one that cannot be drawn is a note in the report, not the end of it (a failing run's
        report is the one most read)."""
        try:
            done.append((make(out / name), extra))
        except ConfigError:
            raise
        except Exception as e:  # noqa: BLE001  (matplotlib on a run's odd arrays: said in the report)
            notes.append(f"{figure_title(name)} could not be drawn: {type(e).__name__}: {str(e)[:300]}")

    with tempfile.TemporaryDirectory(prefix="auv-mujoco-report-") as tmp:
        out = Path(tmp)
        first = "pndsc" if "pndsc" in drawable else next(iter(drawable))
        plan, shown_note = _plan_view(drawable[first])
        draw("fig3_formation.png", lambda p: F.figure_formation(plan, p, name=first), shown_note)
        if any(F.has_signal(r, "z1") for r in drawable.values()):
            draw("fig4_z1_norm.png", lambda p: F.figure_z1(drawable, p))
        learn = {n: (r, i) for n, r in drawable.items() if (i := _learning_follower(r)) is not None}
        t_tr = max((F.transient_end(r.arrays["t_s"], [r.arrays["f"][:, i], r.arrays["f_hat"][:, i]])
                    for r, i in learn.values()), default=None)
        for n in sorted(learn, key=lambda n: F.BUILTIN_ORDER.index(n) if n in F.BUILTIN_ORDER else 2):
            r, i = learn[n]
            draw(F.learning_file(n), lambda p, r=r, i=i, n=n: F.figure_learning(r, p, follower=i, transient_s=t_tr,
                                                                                 name=n))
        if any(F.has_signal(r, "tau") for r in drawable.values()):
            draw("fig7_tau_norm.png", lambda p: F.figure_tau(drawable, p))
        for sig in F.law_signal_names(drawable.values()):
            draw(f"fig_signal_{sig}.png", lambda p, sig=sig: F.figure_law_signal(drawable, sig, p))
        figs = [Figure(figure_title(p.name), p.read_bytes(), f"drawn from {source}" + (f"; {extra}" if extra else ""))
                for p, extra in done]
    return figs, notes


def _learning_follower(run: RecordedRun) -> int | None:
    """The first follower whose f_hat was recorded (a mixed fleet may leave some NaN), or None."""
    import numpy as np

    if "f_hat" not in run.arrays or "f" not in run.arrays:
        return None
    fh = np.asarray(run.arrays["f_hat"])
    rows = np.flatnonzero(np.isfinite(fh).reshape(fh.shape[0], fh.shape[1], -1).any(axis=(0, 2)))
    return int(rows[0]) if rows.size else None


class _Followers(Mapping):
    """A run's arrays with the per-follower ones (axis 1) of the plan view cut to some followers."""

    PER_FOLLOWER = frozenset({"eta"})

    def __init__(self, arrays: Mapping[str, Any], keep: Any) -> None:
        self._arrays, self._keep = arrays, keep

    def __getitem__(self, key: str) -> Any:
        a = self._arrays[key]
        return a[:, self._keep] if key in self.PER_FOLLOWER else a

    def __iter__(self) -> Iterator[str]:
        return iter(self._arrays)

    def __len__(self) -> int:
        return len(self._arrays)


def _plan_view(run: RecordedRun) -> tuple[RecordedRun, str]:
    """The run as Fig. 3 draws it: whole, or :data:`MAX_PLAN_FOLLOWERS` of its followers and a note saying so."""
    import numpy as np

    names = run.scenario.follower_names
    if len(names) <= MAX_PLAN_FOLLOWERS:
        return run, ""
    keep = np.unique(np.linspace(0, len(names) - 1, MAX_PLAN_FOLLOWERS).round().astype(int))
    sc = _Scenario(run.scenario.name, run.scenario.controller, tuple(names[i] for i in keep),
                   run.scenario.leader_names)
    view = RecordedRun(sc, _Followers(run.arrays, keep), run.status, run.signals)
    return view, (f"the plan view shows {len(keep)} of the {len(names)} followers, evenly spread over their list "
                  f"({names[keep[0]]}, {names[keep[1]]}, ..., {names[keep[-1]]}); the other figures show all")


_FIGURE_TITLES = {
    "fig1_example1.png": "Fig. 1 analogue: Example 1",
    "fig3_formation.png": "Fig. 3 analogue: containment in the plane",
    "fig4_z1_norm.png": "Fig. 4 analogue: ||z1(t)||",
    "fig5_learning_ndsc.png": "Fig. 5 analogue: NN learning, NDSC",
    "fig6_learning_pndsc.png": "Fig. 6 analogue: NN learning, PNDSC",
    "fig7_tau_norm.png": "Fig. 7 analogue: ||tau(t)||",
    "summary.png": "the key metrics per axis value",
    "pairs.png": "paired-run ratios per axis value",
    "margins.png": "stability margins",
}


def figure_title(name: str) -> str:
    if name in _FIGURE_TITLES:
        return _FIGURE_TITLES[name]
    if name.startswith("fig5-6_learning_"):
        return f"Figs. 5-6 analogue: NN learning, {name[len('fig5-6_learning_'):-4]}"
    if name.startswith("fig_signal_"):
        return f"the law's signal {name[len('fig_signal_'):-4]}"
    return name


def png_files(folder: Path) -> list[Figure]:
    out = []
    for p in sorted(folder.glob("*.png"), key=lambda p: (p.name[:3] != "fig", p.name)):
        data = read_bytes(p)
        if not data.startswith(b"\x89PNG\r\n\x1a\n"):
            raise ConfigError(f"{p}: not a PNG file")
        out.append(Figure(figure_title(p.name), data, p.name))
    return out


