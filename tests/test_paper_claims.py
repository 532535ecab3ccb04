"""The paper's claims, measured on the full Section 5 example (80 s, both laws, same seed).

One `auv-mujoco compare paper` run (the real entry point) feeds every test here. The settling time is stated
in scenarios/paper.toml ([checks] settle_time_s = 10 s) and the settle criterion is a 100x fall of ||z1||
([metrics] settle_fraction = 0.01).
"""

import json

import numpy as np
import pytest

from auv_mujoco.analysis import metrics

pytestmark = pytest.mark.slow

STATED_SETTLE_TIME_S = 10.0

# Bounds: the paper states no numbers, so each bound is the value measured here (seed 1, this commit; the run is
# deterministic) times MARGIN = 1.5, so that a result 2x worse than measured fails, while platform round-off
# (the native loop vs the numpy reference differ by < 1e-9, tests/test_native.py) is absorbed many times over.
MARGIN = 1.5
MEASURED = {
    # max ||z1|| for t >= 10 s, max distance to phi_d for t >= 10 s (m)
    "z1_after": {"pndsc": 0.00455, "ndsc": 0.00189},
    "target_after_m": {"pndsc": 0.00317, "ndsc": 0.00133},
    # RMS(f_hat - f) / RMS(f) for t >= 10 s: all axes, then per axis u, v, r
    "learning": {"pndsc": 0.0506, "ndsc": 0.0617},
    "learning_axis": {"pndsc": (0.0397, 0.190, 0.152), "ndsc": (0.0421, 0.259, 0.341)},
    # PNDSC / NDSC ratios over the 80 s
    "w_hat_dot_l2": 0.078, "tau_peak_N": 0.204, "tau_l2": 0.315, "f_rms_error_transient": 0.056,
    "tau_variation": 0.083,
}


@pytest.fixture(scope="module")
def compare_dir(tmp_path_factory, cli):
    out = tmp_path_factory.mktemp("compare") / "paper"
    proc = cli("compare", "paper", "--no-rrd", "--out", out, timeout=1800)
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
    bound = MARGIN * MEASURED["z1_after"][kind]
    assert z1n[after].max() <= bound, f"{kind}: max ||z1|| after 10 s = {z1n[after].max():.5f} > {bound:.5f}"


@pytest.mark.parametrize("kind", ["pndsc", "ndsc"])
def test_followers_are_inside_the_hull_and_at_their_targets_after_settling(runs, kind):
    a = runs[kind]
    after = a["t_s"] >= STATED_SETTLE_TIME_S
    # measured: every follower strictly inside the leaders' triangle at every sample after 10 s (distance 0)
    assert a["hull_distance_m"][after].max() == 0.0
    err = metrics.target_error(a["eta"], a["target_eta"])[after].max()
    assert err <= MARGIN * MEASURED["target_after_m"][kind], f"{kind}: max target error {err:.5f} m"
    # and they really started outside the leaders' triangle (containment is not trivial here)
    assert (a["hull_distance_m"][0] > 0.5).all()


def test_pndsc_weight_rate_is_smaller(summary):
    """Theorems 2/4 vs Corollary 1: the truncated L2 norm of What_dot is smaller with PNDSC."""
    p, n = summary["pndsc"], summary["ndsc"]
    assert p["w_hat_dot_l2"] < MARGIN * MEASURED["w_hat_dot_l2"] * n["w_hat_dot_l2"]


def test_pndsc_needs_less_control_effort(summary):
    """Fig. 7: smaller peaks and L2 norm of ||tau(t)|| (all followers stacked)."""
    p, n = summary["pndsc"], summary["ndsc"]
    assert p["tau_peak_N"] < MARGIN * MEASURED["tau_peak_N"] * n["tau_peak_N"]
    assert p["tau_l2"] < MARGIN * MEASURED["tau_l2"] * n["tau_l2"]


def test_pndsc_control_input_oscillates_less(runs):
    """Fig. 7's "fewer oscillations": the total variation of ||tau(t)|| over the run (sum of |change| per
    step, all followers stacked) is smaller with PNDSC (measured ratio 0.083)."""
    def variation(kind):
        return float(np.abs(np.diff(metrics.norm_per_sample(runs[kind]["tau"]))).sum())

    assert variation("pndsc") < MARGIN * MEASURED["tau_variation"] * variation("ndsc")


def test_pndsc_network_tracks_f_better_in_the_transient(summary):
    """Fig. 5-6: with PNDSC the network output follows f already during the first 10 s."""
    p, n = summary["pndsc"], summary["ndsc"]
    assert p["transient_s"] == 10.0
    assert p["f_rms_error_transient"] < MARGIN * MEASURED["f_rms_error_transient"] * n["f_rms_error_transient"]


@pytest.mark.parametrize("kind", ["pndsc", "ndsc"])
def test_learning_converges_after_the_transient(runs, kind):
    """After 10 s the RMS of f_hat - f (all followers and axes) relative to the RMS of f, and per axis, stay
    within MARGIN of what is measured (seed 1): PNDSC 5.1 % (4.0 / 19 / 15 % in u / v / r), NDSC 6.2 % (4.2 / 26 /
    34 %). Sway and yaw are worse because there f is small and mostly the Gauss-Markov disturbance.
    """
    a = runs[kind]
    late = a["t_s"] >= 10.0
    err = a["f_hat"][late] - a["f"][late]
    f = a["f"][late]
    rel = np.sqrt(np.mean(err**2)) / np.sqrt(np.mean(f**2))
    assert rel < MARGIN * MEASURED["learning"][kind], f"{kind}: relative RMS error {rel:.4f}"
    per_axis = np.sqrt(np.mean(err**2, axis=(0, 1))) / np.sqrt(np.mean(f**2, axis=(0, 1)))
    bound = MARGIN * np.array(MEASURED["learning_axis"][kind])
    assert (per_axis < bound).all(), f"{kind}: per-axis relative RMS error {per_axis} vs bound {bound}"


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
    # content is checked in tests/test_figures.py (the plotted curves are the run's signals); here: real PNGs
    for f in expected:
        data = (compare_dir / f).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000, f
