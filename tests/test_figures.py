"""Figures: each function writes a PNG of the documented pixel size; sets are exactly the documented files."""

from __future__ import annotations

import dataclasses
import struct
from pathlib import Path

import numpy as np
import pytest

from auv_mujoco.errors import ConfigError
from auv_mujoco.loop.closed_loop import simulate
from auv_mujoco.scenario.model import ControllerSpec, FollowerSpec, LeaderSpec, Scenario, SimulationSpec
from auv_mujoco.sinks import figures
from auv_mujoco.world.leaders import Offset, make_trajectory

DURATION_S = 2.5


def paper_like(kind: str) -> Scenario:
    """The paper's Section 5 layout (3 leaders on a sine, 5 followers), a few seconds long."""
    base = {"start": [0.0, 0.0], "velocity": [0.7, 0.0], "amplitude_m": 8.0, "period_s": 80.0}
    offsets = {"L1": (6.0, 0.0), "L2": (-4.0, 6.0), "L3": (-4.0, -6.0)}
    leaders = tuple(LeaderSpec(n, Offset(base=make_trajectory("sine", base), offset_body=o))
                    for n, o in offsets.items())
    eta0 = [(-3.0, 2.0, 0.3), (2.0, -3.0, -0.2), (-1.0, -1.0, 0.5), (1.5, 2.5, 0.0), (-2.5, -2.0, -0.4)]
    followers = tuple(FollowerSpec(f"F{i + 1}", e) for i, e in enumerate(eta0))
    edges = (("F1", "L1", 1.0), ("F1", "F2", 1.0), ("F2", "L2", 1.0), ("F2", "F3", 1.0), ("F3", "L3", 1.0),
             ("F3", "F1", 1.0), ("F4", "F1", 1.0), ("F4", "F2", 1.0), ("F5", "F3", 1.0), ("F5", "F4", 1.0),
             ("F5", "L1", 1.0))
    return Scenario("paper_short", followers, leaders, edges, controller=ControllerSpec(kind=kind),
                    simulation=SimulationSpec(duration_s=DURATION_S, seed=1))


@pytest.fixture(scope="module")
def runs():
    return {kind: simulate(paper_like(kind)) for kind in ("ndsc", "pndsc")}


@pytest.fixture(scope="module")
def example1():
    ex = pytest.importorskip("controllers.example1")
    params = ex.Example1Params(duration_s=3.0)
    return ex.run_example1("pndsc", params), ex.run_example1("ndsc", params)


def png_size(path: Path) -> tuple[int, int]:
    """(width, height) in pixels from the PNG header."""
    data = Path(path).read_bytes()[:24]
    assert data[:8] == b"\x89PNG\r\n\x1a\n", f"{path} is not a PNG"
    return struct.unpack(">II", data[16:24])


def expected_size(name: str) -> tuple[int, int]:
    w, h = figures.FIGSIZE[name]
    return round(w * figures.DPI), round(h * figures.DPI)


def check_png(path: Path, name: str) -> None:
    assert path.is_file() and path.stat().st_size > 10_000, path
    assert png_size(path) == expected_size(name)


def test_formation(runs, tmp_path):
    p = figures.figure_formation(runs["pndsc"], tmp_path / "f3.png", n_snapshots=4)
    check_png(p, "formation")
    with pytest.raises(ConfigError, match="n_snapshots"):
        figures.figure_formation(runs["pndsc"], tmp_path / "bad.png", n_snapshots=0)


def test_z1_and_tau(runs, tmp_path):
    check_png(figures.figure_z1(runs, tmp_path / "z1.png"), "z1")
    check_png(figures.figure_tau(runs, tmp_path / "tau.png"), "tau")
    with pytest.raises(ConfigError, match="no runs"):
        figures.figure_z1({}, tmp_path / "none.png")


@pytest.mark.parametrize("follower", [0, "F3"])
def test_learning(runs, tmp_path, follower):
    check_png(figures.figure_learning(runs["ndsc"], tmp_path / "f5.png", follower=follower), "learning")
    with pytest.raises(ConfigError, match="follower"):
        figures.figure_learning(runs["ndsc"], tmp_path / "bad.png", follower="F9")


def test_compare_figures_writes_exactly_the_documented_set(runs, tmp_path):
    out = tmp_path / "cmp"
    paths = figures.compare_figures(runs, out)
    assert [p.name for p in paths] == list(figures.COMPARE_FILES)
    assert sorted(p.name for p in out.iterdir()) == sorted(figures.COMPARE_FILES)
    for p, name in zip(paths, ("formation", "z1", "learning", "learning", "tau"), strict=True):
        check_png(p, name)


def test_example1_figures(example1, tmp_path):
    paths = figures.example1_figures(*example1, tmp_path)
    assert [p.name for p in paths] == list(figures.EXAMPLE1_FILES)
    assert sorted(p.name for p in tmp_path.iterdir()) == list(figures.EXAMPLE1_FILES)
    check_png(paths[0], "example1")


def test_a_diverged_run_still_draws(runs, tmp_path):
    r = runs["pndsc"]
    k = len(r.arrays["t_s"]) // 3
    arrays = {n: v[:k].copy() for n, v in r.arrays.items()}
    arrays["eta"][-1, 1] = np.nan
    arrays["tau"][-1] = np.inf
    bad = dataclasses.replace(r, arrays=arrays, status="diverged", error="diverged at t = 0.8 s")
    paths = figures.compare_figures({"pndsc": bad, "ndsc": runs["ndsc"]}, tmp_path)
    assert len(paths) == len(figures.COMPARE_FILES)


def test_transient_end():
    t = np.linspace(0.0, 20.0, 2001)
    y = np.sin(t) + 100.0 * np.exp(-t / 0.2)  # a spike that dies out within ~1.5 s
    assert figures.transient_end(t, [y]) in (1.0, 2.0, 2.5)
    assert figures.transient_end(t, [np.sin(t)]) == pytest.approx(0.2)  # no transient: the 1 % floor


# ------------------------------------------------------------------------------------------- content
@pytest.fixture
def drawn(monkeypatch):
    """The matplotlib Figures the figure functions save (captured at Figure.savefig, a public API)."""
    import matplotlib.figure

    captured = []
    real = matplotlib.figure.Figure.savefig

    def spy(self, *args, **kwargs):
        captured.append(self)
        return real(self, *args, **kwargs)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", spy)
    return captured


def _lines(fig):
    return [ln for ax in fig.axes for ln in ax.get_lines()]


def _has_curve(fig, x, y, *, label=None):
    """Some line of the figure plots exactly (x, y) (NaN where y <= 0 on a log axis), optionally labelled."""
    for ln in _lines(fig):
        lx, ly = np.asarray(ln.get_xdata(), float), np.asarray(ln.get_ydata(), float)
        if lx.shape != np.shape(x) or (label is not None and label.lower() not in ln.get_label().lower()):
            continue
        ok = np.isfinite(ly)
        if np.array_equal(lx, x) and ok.any() and np.allclose(ly[ok], np.asarray(y)[ok], rtol=1e-12, atol=0):
            return True
    return False


@pytest.mark.parametrize("name,signal", [("z1", "z1"), ("tau", "tau")])
def test_norm_figures_plot_the_stacked_norm_of_each_run(runs, tmp_path, drawn, name, signal):
    """Fig. 4 / 7: one curve per law, equal to ||signal(t)|| with all followers stacked (hand-computed)."""
    fn = figures.figure_z1 if name == "z1" else figures.figure_tau
    fn(runs, tmp_path / f"{name}.png")
    (fig,) = drawn
    for kind, r in runs.items():
        a = r.arrays
        norm = np.sqrt(np.sum(a[signal].reshape(len(a["t_s"]), -1) ** 2, axis=1))
        assert _has_curve(fig, a["t_s"], norm, label=kind), f"{name}: no curve of ||{signal}|| for {kind}"
    assert not _has_curve(fig, runs["pndsc"].arrays["t_s"], np.zeros(len(runs["pndsc"].arrays["t_s"])))
    labels = " ".join(ln.get_label() for ln in _lines(fig)).lower()
    assert "pndsc" in labels and "ndsc" in labels.replace("pndsc", "")


@pytest.mark.parametrize("follower", [0, "F3"])
def test_learning_figure_plots_f_and_f_hat_of_that_follower_on_each_axis(runs, tmp_path, drawn, follower):
    r = runs["pndsc"]
    figures.figure_learning(r, tmp_path / "l.png", follower=follower)
    (fig,) = drawn
    i = 0 if follower == 0 else 2
    a = r.arrays
    for j in range(3):
        assert _has_curve(fig, a["t_s"], a["f"][:, i, j]), f"f axis {j}"
        assert _has_curve(fig, a["t_s"], a["f_hat"][:, i, j]), f"f_hat axis {j}"
        other = (i + 1) % 5
        assert not _has_curve(fig, a["t_s"], a["f"][:, other, j])
    assert "F3" in fig.get_suptitle() if follower == "F3" else "F1" in fig.get_suptitle()


def test_formation_figure_draws_each_followers_path_in_east_north_axes(runs, tmp_path, drawn):
    r = runs["pndsc"]
    figures.figure_formation(r, tmp_path / "f.png", n_snapshots=3)
    (fig,) = drawn
    eta = r.arrays["eta"]
    for i in range(eta.shape[1]):
        # x axis east (y), y axis north (x): a figure with the axes swapped fails
        assert _has_curve(fig, eta[:, i, 1], eta[:, i, 0]), f"path of follower {i}"
    ax = fig.axes[0]
    assert "east" in ax.get_xlabel() and "north" in ax.get_ylabel()


def test_pngs_differ_with_the_data(runs, tmp_path):
    """Two different runs give different pixels (a figure that ignores its data would not)."""
    a = figures.figure_learning(runs["pndsc"], tmp_path / "a.png", follower=0)
    b = figures.figure_learning(runs["ndsc"], tmp_path / "b.png", follower=0)
    assert a.read_bytes() != b.read_bytes()
