"""The forces on each vehicle in trajectory.npz and the Rerun recording."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from auv_mujoco.sinks.rrd_read import summarize_rrd


def test_thruster_runs_record_and_draw_their_forces(tmp_path: Path, cli) -> None:
    r = cli("run", "paper_thrusters", "--duration", "0.5", "--out", tmp_path / "t")
    assert r.returncode == 0, r.stderr
    a = np.load(tmp_path / "t" / "trajectory.npz")
    parts = ("thrust", "damping", "added_coriolis", "added_mass", "current", "disturbance")
    assert all(a[f"force_{p}"].shape == a["tau"].shape for p in parts)
    np.testing.assert_array_equal(a["force_thrust"], a["tau"])  # the achieved force is the thrust part
    summary = summarize_rrd(tmp_path / "t" / "recording.rrd")
    # one screen: siblings may share a line, "/world/forces/{added_coriolis, ..., thrusters}"
    forces = " ".join(x for x in summary.splitlines() if x.startswith("/world/forces/"))
    for p in (*parts, "thrusters"):
        assert f"/world/forces/{p} " in forces + " " or re.search(rf"/world/forces/\{{[^}}]*\b{p}\b", forces), p
    saturated = [x for x in summary.splitlines() if x.startswith("/thrusters/saturated/<name>/")]
    assert saturated and re.search(r"\bport\b", saturated[0]) and "F1" in saturated[0]  # .../F1/port


def test_without_thrusters_no_forces_unless_asked(tmp_path: Path, cli) -> None:
    r = cli("run", "paper", "--duration", "0.3", "--out", tmp_path / "p")
    assert r.returncode == 0, r.stderr
    assert not any(k.startswith("force_") for k in np.load(tmp_path / "p" / "trajectory.npz").files)
    assert "/world/forces" not in summarize_rrd(tmp_path / "p" / "recording.rrd")
    text = (Path(__file__).resolve().parents[1] / "scenarios" / "paper.toml").read_text().replace(
        "rerun_rate_hz = 50.0", 'rerun_rate_hz = 50.0\nforces = "on"')
    (tmp_path / "on.toml").write_text(text)
    r = cli("run", tmp_path / "on.toml", "--duration", "0.3", "--out", tmp_path / "on", "--no-rrd")
    assert r.returncode == 0, r.stderr
    a = np.load(tmp_path / "on" / "trajectory.npz")
    assert np.abs(a["force_damping"]).max() > 0 and not a["force_current"].any()  # no current in paper
