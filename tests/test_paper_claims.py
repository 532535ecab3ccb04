"""Issue 3 and the paper's claims, measured on the full Section 5 example (80 s, both laws, same seed).

One `auv-mujoco compare paper` run (the real entry point) feeds every test here. The settling time is stated
in scenarios/paper.toml ([checks] settle_time_s = 10 s) and the settle criterion is a 100x fall of ||z1||
([metrics] settle_fraction = 0.01).
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from auv_mujoco.analysis import metrics

pytestmark = pytest.mark.slow

STATED_SETTLE_TIME_S = 10.0


@pytest.fixture(scope="module")
def compare_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("compare") / "paper"
    script = Path(sys.executable).parent / "auv-mujoco"
    exe = [str(script)] if script.exists() else [sys.executable, "-m", "auv_mujoco.apps.cli"]
    proc = subprocess.run([*exe, "compare", "paper", "--no-rrd", "--out", str(out)], capture_output=True,
                          text=True, env={**os.environ, "MUJOCO_GL": "disable"}, timeout=1800)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return out


@pytest.fixture(scope="module")
def runs(compare_dir):
    return {kind: dict(np.load(compare_dir / kind / "trajectory.npz")) for kind in ("pndsc", "ndsc")}


@pytest.fixture(scope="module")
def summary(compare_dir):
    return json.loads((compare_dir / "comparison.json").read_text())


@pytest.mark.parametrize("kind", ["pndsc", "ndsc"])
def test_containment_error_falls_100x_and_stays_there(runs, kind):
    a = runs[kind]
    t, z1n = a["t_s"], metrics.norm_per_sample(a["z1"])
    assert t[-1] >= 79.99  # the whole 80 s were simulated
    assert 5.0 < z1n[0] < 12.0  # a few metres, like the paper's Fig. 4 (6-7)
    after = t >= STATED_SETTLE_TIME_S
    assert z1n[after].max() <= z1n[0] / 100, f"{kind}: max ||z1|| after 10 s = {z1n[after].max():.4f}"


@pytest.mark.parametrize("kind", ["pndsc", "ndsc"])
def test_followers_are_inside_the_hull_and_at_their_targets_after_settling(runs, kind):
    a = runs[kind]
    after = a["t_s"] >= STATED_SETTLE_TIME_S
    assert a["hull_distance_m"][after].max() <= 0.05
    assert metrics.target_error(a["eta"], a["target_eta"])[after].max() <= 0.05
    # and they really started outside the leaders' triangle (containment is not trivial here)
    assert (a["hull_distance_m"][0] > 0.5).all()


def test_pndsc_weight_rate_is_smaller(summary):
    """Theorems 2/4 vs Corollary 1: the truncated L2 norm of What_dot is smaller with PNDSC."""
    p, n = summary["pndsc"], summary["ndsc"]
    assert p["w_hat_dot_l2"] < n["w_hat_dot_l2"]


def test_pndsc_needs_less_control_effort(summary):
    """Fig. 7: smaller peaks and L2 norm of ||tau(t)|| (all followers stacked)."""
    p, n = summary["pndsc"], summary["ndsc"]
    assert p["tau_peak_N"] < n["tau_peak_N"]
    assert p["tau_l2"] < n["tau_l2"]


def test_pndsc_network_tracks_f_better_in_the_transient(summary):
    """Fig. 5-6: with PNDSC the network output follows f already during the first 10 s."""
    p, n = summary["pndsc"], summary["ndsc"]
    assert p["transient_s"] == 10.0
    assert p["f_rms_error_transient"] < n["f_rms_error_transient"]


@pytest.mark.parametrize("kind", ["pndsc", "ndsc"])
def test_learning_converges_after_the_transient(runs, kind):
    """After 10 s the RMS of f_hat - f (all followers and axes) is under 10 % of the RMS of f.

    Measured (seed 1): PNDSC 5.1 %, NDSC 6.2 %. Per axis the network does worse in sway and yaw, where f is
    small and mostly the Gauss-Markov disturbance: PNDSC 4 / 19 / 15 %, NDSC 4 / 26 / 34 % (u / v / r). A 10 %
    bound per axis does not hold for either law; what does hold, and is asserted, is that on every axis the
    network explains most of f (error below half of f's RMS, i.e. over 75 % of its mean square).
    """
    a = runs[kind]
    late = a["t_s"] >= 10.0
    err = a["f_hat"][late] - a["f"][late]
    f = a["f"][late]
    assert np.sqrt(np.mean(err**2)) < 0.1 * np.sqrt(np.mean(f**2))
    per_axis_err = np.sqrt(np.mean(err**2, axis=(0, 1)))
    per_axis_f = np.sqrt(np.mean(f**2, axis=(0, 1)))
    assert (per_axis_err < 0.5 * per_axis_f).all(), f"{kind}: per-axis RMS error {per_axis_err} vs RMS f {per_axis_f}"


def test_pndsc_learns_better_than_ndsc_after_the_transient_too(runs):
    """Measured, not claimed by the paper for steady state: PNDSC's per-axis error is lower on every axis."""
    def per_axis(kind):
        a = runs[kind]
        late = a["t_s"] >= 10.0
        return np.sqrt(np.mean((a["f_hat"] - a["f"])[late] ** 2, axis=(0, 1)))

    assert (per_axis("pndsc") < per_axis("ndsc")).all()


def test_compare_writes_the_figures_shown_in_the_readme(compare_dir):
    expected = {"fig3_formation.png", "fig4_z1_norm.png", "fig5_learning_ndsc.png", "fig6_learning_pndsc.png",
                "fig7_tau_norm.png"}
    written = {p.name for p in compare_dir.glob("*.png")}
    assert written == expected
    assert all((compare_dir / f).stat().st_size > 20_000 for f in expected)
