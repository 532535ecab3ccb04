"""`auv-mujoco compare` over any number of laws: the layout, comparison.json, the ratios to
the reference, the figures with one curve per law, and the one-line errors of --controllers / --reference.

Only two laws are built in today, so the N-way path is exercised with `--controllers pndsc ndsc` in both
orders and, for the figures, with a third (synthetic) run handed to `compare_figures`. Runs are 2 s (2000
control steps of 1 ms) so each test takes a few seconds.
"""

from __future__ import annotations

import dataclasses
import json
import os
import signal
from pathlib import Path

import matplotlib.figure
import numpy as np
import pytest

from auv_mujoco.analysis.summary import (
    PAIR_RATIO_METRICS,
    RATIO_METRICS,
    comparison_document,
    comparison_ratios,
    law_dir_names,
    ratio,
)
from auv_mujoco.apps.cli import main
from auv_mujoco.loop.closed_loop import ClosedLoop, simulate
from auv_mujoco.scenario.load import load_scenario
from auv_mujoco.sinks import figures

DURATION = "2"
FIGURE_FILES = sorted(figures.COMPARE_FILES)  # what the two built-in laws give (README "Figures")


def compare(tmp_path: Path, name: str, *extra: str, figs: bool = False) -> tuple[int, Path]:
    out = tmp_path / name
    args = ["compare", "paper", "--duration", DURATION, "--no-rrd", "--quiet", "--out", str(out), *extra]
    return main(args if figs else [*args, "--no-figures"]), out


def read(out: Path) -> dict:
    return json.loads((out / "comparison.json").read_text())


def one_error_line(capsys) -> str:
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1, lines
    assert lines[0].startswith("auv-mujoco: error: ") and "Traceback" not in lines[0]
    return lines[0]


class SavedFigures(list):
    """(file, Figure) of every matplotlib Figure saved, in order (captured at Figure.savefig, a public API)."""

    def by_file(self, name: str) -> matplotlib.figure.Figure:
        return next(fig for path, fig in self if Path(path).name == name)


def spy_savefig(mp: pytest.MonkeyPatch) -> SavedFigures:
    saved = SavedFigures()
    real = matplotlib.figure.Figure.savefig

    def spy(self, fname, *a, **k):
        saved.append((fname, self))
        return real(self, fname, *a, **k)

    mp.setattr(matplotlib.figure.Figure, "savefig", spy)
    return saved


@pytest.fixture
def saved(monkeypatch) -> SavedFigures:
    return spy_savefig(monkeypatch)


@pytest.fixture(scope="module")
def default_compare(tmp_path_factory):
    """`compare paper` with the defaults (ndsc then pndsc), figures on, the saved Figures captured."""
    tmp = tmp_path_factory.mktemp("cmp")
    with pytest.MonkeyPatch.context() as mp:
        figs = spy_savefig(mp)
        code, out = compare(tmp, "default", figs=True)
    assert code == 0
    return out, figs


@pytest.fixture(scope="module")
def swapped(tmp_path_factory):
    code, out = compare(tmp_path_factory.mktemp("cmp"), "swapped", "--controllers", "pndsc", "ndsc")
    assert code == 0
    return out


# ------------------------------------------------------------------------------------------------- layout
def test_default_layout_and_the_earlier_keys_are_kept(default_compare):
    out, _ = default_compare
    assert sorted(p.name for p in out.iterdir()) == sorted(["comparison.json", "ndsc", "pndsc", *FIGURE_FILES])
    doc = read(out)
    runs = {k: json.loads((out / k / "metrics.json").read_text()) for k in ("ndsc", "pndsc")}
    # the layout documented before this change: each law's summary and ratio_pndsc_over_ndsc (5 metrics)
    assert doc["pndsc"] == runs["pndsc"] and doc["ndsc"] == runs["ndsc"]
    assert list(doc["ratio_pndsc_over_ndsc"]) == list(PAIR_RATIO_METRICS)
    for k, v in doc["ratio_pndsc_over_ndsc"].items():
        assert v == runs["pndsc"][k] / runs["ndsc"][k], k  # the same division, so exactly equal
    # the N-way layout
    assert doc["reference"] == "ndsc"  # the first law
    assert doc["laws"] == [{"name": "ndsc", "kind": "ndsc", "status": "ok"},
                           {"name": "pndsc", "kind": "pndsc", "status": "ok"}]
    assert doc["summaries"] == runs and list(doc["summaries"]) == ["ndsc", "pndsc"]
    assert doc["ratio_metrics"] == list(RATIO_METRICS) and set(doc["ratios"]) == {"ndsc", "pndsc"}


def test_ratios_are_each_law_over_the_reference_and_null_where_undefined(default_compare):
    doc = read(default_compare[0])
    s, r = doc["summaries"], doc["ratios"]
    for k in RATIO_METRICS:
        a, b = s["pndsc"].get(k), s["ndsc"].get(k)
        if a is None or not b:
            assert r["pndsc"][k] is None, k  # e.g. max_hull_distance_m: 0 m for both (inside the hull)
        else:
            assert r["pndsc"][k] == a / b, k
        assert r["ndsc"][k] == (1.0 if b else None), k
    # the paper's claims on this short run too: PNDSC needs less effort and moves its weights less
    assert r["pndsc"]["tau_peak_N"] < 0.5 and r["pndsc"]["w_hat_dot_l2"] < 0.2
    assert r["pndsc"]["max_hull_distance_m"] is None and s["ndsc"]["max_hull_distance_m"] == 0.0


def test_order_sets_the_default_reference_and_does_not_change_the_runs(default_compare, swapped):
    a, b = read(default_compare[0]), read(swapped)
    assert b["reference"] == "pndsc" and [law["name"] for law in b["laws"]] == ["pndsc", "ndsc"]
    assert list(b["summaries"]) == ["pndsc", "ndsc"]
    # the earlier keys do not depend on the order
    assert b["ratio_pndsc_over_ndsc"] == a["ratio_pndsc_over_ndsc"]
    for k in RATIO_METRICS:
        x, y = a["ratios"]["pndsc"][k], b["ratios"]["ndsc"][k]
        if x is None:
            assert y is None, k
        else:  # ndsc / pndsc is the reciprocal of pndsc / ndsc (two roundings: 1e-15 relative)
            assert x * y == pytest.approx(1.0, rel=1e-14), k
    # the same scenario and seed: each law's trajectory bit for bit the same whichever runs first
    for law in ("ndsc", "pndsc"):
        za, zb = np.load(default_compare[0] / law / "trajectory.npz"), np.load(swapped / law / "trajectory.npz")
        for key in za.files:
            assert np.array_equal(za[key], zb[key], equal_nan=za[key].dtype.kind == "f"), (law, key)


def test_reference_option(tmp_path, default_compare):
    code, out = compare(tmp_path, "ref", "--reference", "pndsc")
    assert code == 0
    doc, before = read(out), read(default_compare[0])
    assert doc["reference"] == "pndsc" and [law["name"] for law in doc["laws"]] == ["ndsc", "pndsc"]
    assert all(v in (1.0, None) for v in doc["ratios"]["pndsc"].values())
    for k in RATIO_METRICS:
        x, y = before["ratios"]["pndsc"][k], doc["ratios"]["ndsc"][k]
        assert (y is None) if x is None else (x * y == pytest.approx(1.0, rel=1e-14)), k
    assert doc["ratio_pndsc_over_ndsc"] == before["ratio_pndsc_over_ndsc"]


def test_printed_table_and_ratios(tmp_path, capsys):
    out = tmp_path / "p"
    assert main(["compare", "paper", "--duration", "0.5", "--no-rrd", "--no-figures", "--out", str(out),
                 "--controllers", "pndsc", "ndsc"]) == 0
    text = capsys.readouterr().out
    header = next(ln for ln in text.splitlines() if ln.strip().startswith("pndsc"))
    assert header.split() == ["pndsc", "ndsc"]  # one column per law, in the order given
    ratio_head = next(ln for ln in text.splitlines() if ln.startswith("ratio (law / PNDSC)"))
    assert ratio_head.split()[-1] == "NDSC"
    doc = read(out)
    row = next(ln for ln in text.splitlines() if ln.startswith("tau_peak_N "))
    assert float(row.split()[1]) == pytest.approx(doc["ratios"]["ndsc"]["tau_peak_N"], rel=1e-3)  # 4 digits


# ------------------------------------------------------------------------------------------------- figures
def _labelled_lines(fig) -> list[list[str]]:
    """Per axes, the labels of its data lines (matplotlib's own '_child' labels excluded)."""
    return [[ln.get_label() for ln in ax.get_lines() if not ln.get_label().startswith("_")] for ax in fig.axes]


def test_cli_figures_have_one_curve_per_law(default_compare):
    out, saved = default_compare
    assert sorted(Path(p).name for p, _ in saved) == FIGURE_FILES
    for name, signal_name in (("fig4_z1_norm.png", "z1"), ("fig7_tau_norm.png", "tau")):
        fig = saved.by_file(name)
        assert _labelled_lines(fig) == [["NDSC", "PNDSC"]] * 2, name  # linear and log axes
        for law, ax_line in (("ndsc", 0), ("pndsc", 1)):
            z = np.load(out / law / "trajectory.npz")
            norm = np.sqrt(np.sum(z[signal_name].reshape(len(z["t_s"]), -1) ** 2, axis=1))
            line = fig.axes[0].get_lines()[ax_line]
            assert np.array_equal(line.get_xdata(), z["t_s"]) and np.allclose(line.get_ydata(), norm, rtol=1e-12)
    assert "NDSC" in saved.by_file("fig5_learning_ndsc.png").get_suptitle()
    assert "PNDSC" in saved.by_file("fig6_learning_pndsc.png").get_suptitle()


@pytest.fixture(scope="module")
def three_runs():
    """ndsc, pndsc and a third 'law' (the pndsc run relabelled, its tau halved, no f_hat recorded)."""
    base = load_scenario("paper").with_overrides(duration_s=0.5)
    runs = {k: simulate(base.with_overrides(controller=k)) for k in ("ndsc", "pndsc")}
    arrays = dict(runs["pndsc"].arrays)
    arrays["tau"] = 0.5 * arrays["tau"]
    arrays["f_hat"] = np.full_like(arrays["f_hat"], np.nan)  # a law that declares no f_hat
    arrays.pop("w_hat_dot_norm")
    runs["mylaw"] = dataclasses.replace(runs["pndsc"], arrays=arrays)
    return runs


def test_compare_figures_overlays_any_number_of_laws(three_runs, tmp_path, saved):
    paths = figures.compare_figures(three_runs, tmp_path)
    # mylaw records no f_hat: no learning figure of its own, and the others are those of the two built-ins
    assert [p.name for p in paths] == list(figures.COMPARE_FILES)
    for name in ("fig4_z1_norm.png", "fig7_tau_norm.png"):
        fig = saved.by_file(name)
        assert _labelled_lines(fig) == [["NDSC", "PNDSC", "mylaw"]] * 2, name
        lines = fig.axes[0].get_lines()
        styles = {(ln.get_color(), ln.get_linestyle()) for ln in lines}
        assert len(styles) == 3, styles  # a distinct colour / line style per law
    tau = saved.by_file("fig7_tau_norm.png").axes[0].get_lines()
    assert np.allclose(tau[2].get_ydata(), 0.5 * tau[1].get_ydata(), rtol=1e-12)  # the data of each law


def test_a_law_without_a_signal_is_absent_from_that_figure_only(three_runs, tmp_path, saved):
    runs = dict(three_runs)
    arrays = dict(runs["ndsc"].arrays)
    arrays.pop("z1")
    runs["ndsc"] = dataclasses.replace(runs["ndsc"], arrays=arrays)
    ordered = {k: runs[k] for k in ("mylaw", "ndsc", "pndsc")}
    figures.compare_figures(ordered, tmp_path)
    assert _labelled_lines(saved.by_file("fig4_z1_norm.png")) == [["mylaw", "PNDSC"]] * 2
    assert _labelled_lines(saved.by_file("fig7_tau_norm.png")) == [["mylaw", "NDSC", "PNDSC"]] * 2
    # learning figures: NDSC (Fig. 5) then PNDSC (Fig. 6) whatever the order given, and nothing for mylaw
    assert [Path(p).name for p, _ in saved if "learning" in str(p)] == ["fig5_learning_ndsc.png",
                                                                        "fig6_learning_pndsc.png"]


def test_a_third_law_with_f_hat_gets_its_own_learning_figure(three_runs, tmp_path):
    runs = {**three_runs, "other": three_runs["pndsc"]}
    paths = [p.name for p in figures.compare_figures(runs, tmp_path)]
    assert paths == ["fig3_formation.png", "fig4_z1_norm.png", "fig5_learning_ndsc.png",
                     "fig6_learning_pndsc.png", "fig5-6_learning_other.png", "fig7_tau_norm.png"]


def test_styles_are_distinct_for_many_laws():
    names = ["ndsc", "pndsc", *(f"law{i}" for i in range(30))]
    st = figures.law_styles(names)
    assert st["pndsc"]["color"] == "tab:blue" and st["ndsc"]["color"] == "tab:red"
    keys = {(s["color"], str(s["ls"])) for s in st.values()}
    assert len(keys) == len(names)
    assert [st[n]["label"] for n in names[2:]] == names[2:]


# ------------------------------------------------------------------------------------------------- bad input
@pytest.mark.parametrize("extra,option,words", [
    (["--controllers", "pndsc", "pndsc"], "--controllers", "twice"),
    (["--controllers", "ndsc", "pid"], "--controllers pid", "unknown controller 'pid'"),
    (["--controllers", "ndsc", "pndsc", "--reference", "pid"], "--reference pid", "ndsc pndsc"),
    (["--controllers", "ndsc", "--reference", "pndsc"], "--reference pndsc", "ndsc"),
    (["--controllers", " "], "--controllers", "empty"),
], ids=["duplicate", "unknown", "unknown-reference", "reference-not-listed", "empty"])
def test_bad_laws_are_one_line_exit_2_naming_the_option(tmp_path, capsys, extra, option, words):
    code, out = compare(tmp_path, "bad", *extra)
    assert code == 2
    line = one_error_line(capsys)
    assert line.startswith(f"auv-mujoco: error: {option}") and words in line, line
    assert not out.exists()  # validated before anything is simulated or written


def test_budget_is_checked_for_every_law_before_the_first_run(tmp_path, capsys, monkeypatch):
    from auv_mujoco.errors import ConfigError
    from auv_mujoco.loop import budget

    seen = []
    real = budget.check_run

    def check_run(scenario, **kw):
        seen.append(scenario.controller.kind)
        if scenario.controller.kind == "pndsc":
            raise ConfigError("memory: the run would need 1 TB (a test)")
        return real(scenario, **kw)

    monkeypatch.setattr(budget, "check_run", check_run)
    monkeypatch.setattr(ClosedLoop, "run", lambda self, **k: pytest.fail("ran before every budget was checked"))
    code, out = compare(tmp_path, "budget")
    assert code == 2 and seen == ["ndsc", "pndsc"] and "memory" in one_error_line(capsys)
    assert not out.exists()


# ------------------------------------------------------------------------------------------------- stops
def test_ctrl_c_keeps_the_runs_so_far_and_marks_the_others_not_run(tmp_path, monkeypatch, capsys):
    calls = {"n": 0}
    real_block, real_step = ClosedLoop._run_block, ClosedLoop.step

    def with_sigint(real):
        def wrapper(self, *a, **k):
            calls["n"] += 1
            if calls["n"] == 3:  # a real SIGINT, noted by the command's SignalGuard, during the first law
                os.kill(os.getpid(), signal.SIGINT)
            return real(self, *a, **k)
        return wrapper

    monkeypatch.setattr(ClosedLoop, "_run_block", with_sigint(real_block))
    monkeypatch.setattr(ClosedLoop, "step", with_sigint(real_step))
    code, out = compare(tmp_path, "int", figs=True)
    assert code == 130 and "interrupted" in capsys.readouterr().err
    doc = read(out)
    assert [(law["name"], law["status"]) for law in doc["laws"]] == [("ndsc", "interrupted"), ("pndsc", "not run")]
    assert json.loads((out / "ndsc" / "metrics.json").read_text())["status"] == "interrupted"
    assert not (out / "pndsc").exists() and "pndsc" not in doc["summaries"]
    assert all(v is None for v in doc["ratios"]["pndsc"].values())
    assert "ratio_pndsc_over_ndsc" not in doc  # both built-ins did not run
    assert not list(out.glob("*.png"))  # no figures after a stop, as before


def test_a_diverging_law_exits_3_and_the_other_still_runs(tmp_path, capsys):
    from auv_mujoco.resources import scenarios_dir

    text = (scenarios_dir() / "paper.toml").read_text()
    for old, new in (("timestep_s = 0.001", "timestep_s = 0.01"), ("control_period_s = 0.001",
                                                                     "control_period_s = 0.01")):
        assert old in text
        text = text.replace(old, new, 1)
    path = tmp_path / "unstable.toml"  # NDSC's Euler weight update diverges at 10 ms (controllers/ndsc.py)
    path.write_text(text)
    out = tmp_path / "div"
    code = main(["compare", str(path), "--duration", "20", "--no-rrd", "--quiet", "--no-figures", "--out", str(out)])
    assert code == 3 and "diverged at t = " in capsys.readouterr().err
    doc = read(out)
    assert [(law["name"], law["status"]) for law in doc["laws"]] == [("ndsc", "diverged"), ("pndsc", "ok")]
    assert doc["summaries"]["pndsc"]["simulated_s"] == pytest.approx(20.0)


# ------------------------------------------------------------------------------------------------- helpers
def test_law_dir_names():
    assert law_dir_names(["ndsc", "pndsc"]) == ["ndsc", "pndsc"]
    assert law_dir_names(["my_pkg.laws:MyLaw", "laws/my_law.py:MyLaw", "other.py:MyLaw"]) == \
        ["mylaw", "mylaw-2", "mylaw-3"]
    assert law_dir_names(["dsc-model", "laws/my_law.py", "ep.name"]) == ["dsc-model", "my_law", "ep.name"]
    # a user class named like a built-in does not take the built-in's folder (nor its colours, nor its keys)
    assert law_dir_names(["x.py:PNDSC", "pndsc"]) == ["pndsc-2", "pndsc"]
    # nothing can leave DIR or clash with comparison.json
    for name in law_dir_names(["../../etc:Passwd", "a:b/../../c", "comparison.json", "x:..", "x:Ünï cødé"]):
        assert name and "/" not in name and "\\" not in name and not name.startswith(".")
        assert name != "comparison.json"


def test_ratio_and_documents():
    assert ratio(2.0, 4.0) == 0.5
    for v, r in ((1.0, 0.0), (None, 1.0), (1.0, None), (float("nan"), 1.0), (1.0, float("inf")), (True, 1.0)):
        assert ratio(v, r) is None
    rs = comparison_ratios({"a": {"tau_l2": 3.0}, "b": {"tau_l2": 6.0}, "c": None}, "a", ["tau_l2"])
    assert rs == {"a": {"tau_l2": 1.0}, "b": {"tau_l2": 2.0}, "c": {"tau_l2": None}}
    doc = comparison_document([("a", "x.py:A"), ("b", "b")], {"a": {"status": "ok", "tau_l2": 1.0}}, "a")
    assert doc["laws"][1]["status"] == "not run" and "pndsc" not in doc
    with pytest.raises(ValueError, match="reference"):
        comparison_document([("a", "a")], {}, "z")


def test_help_explains_the_options_with_an_example(cli):
    proc = cli("compare", "--help", timeout=60)
    assert proc.returncode == 0
    for words in ("--controllers LAW", "--reference LAW", "my_pkg.laws:MyLaw", "comparison.json",
                  "auv-mujoco compare paper --controllers"):
        assert words in proc.stdout, words


def test_summary_of_a_law_that_records_no_learning_signals(three_runs):
    """compute_summary of a run without f_hat / What_dot arrays: those metrics are None (null), the others
    unchanged."""
    from auv_mujoco.analysis.summary import compute_summary

    r = three_runs["pndsc"]
    arrays = {k: v for k, v in r.arrays.items() if k not in ("f_hat", "w_hat_dot_norm")}
    full, bare = compute_summary(r), compute_summary(dataclasses.replace(r, arrays=arrays))
    for k in ("w_hat_dot_l2", "f_rms_error_transient"):  # (0.5 s: nothing after the 10 s transient)
        assert np.isfinite(full[k]) and bare[k] is None, k
    for k in ("settle_time_s", "tau_peak_N", "tau_l2", "max_target_error_m", "f_rms_transient"):
        assert bare[k] == full[k], k
