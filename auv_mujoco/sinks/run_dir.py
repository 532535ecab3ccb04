"""The run directory (README "The run directory"; stable: other tools read it).

    trajectory.npz   recorded arrays (SI, float64) + follower_names, leader_names, adjacency
    metrics.json     compute_summary(result)
    scenario.toml    the fully resolved scenario that reproduces the run
    recording.rrd    the Rerun recording (written by auv_mujoco.sinks.rerun_sink)
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from auv_mujoco.loop.closed_loop import RunResult

TRAJECTORY_KEYS = (
    "t_s", "eta", "nu", "tau", "tau_w", "f", "f_hat", "z1", "z2", "w_hat_dot_norm", "leaders_eta",
    "leaders_eta_dot", "target_eta", "hull_distance_m", "nu_d", "nu_hat", "current_world",
)


def _json_safe(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json_safe(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, np.generic):
        return _json_safe(x.item())
    return x


def write_json(path: Path, data: dict[str, Any]) -> Path:
    path.write_text(json.dumps(_json_safe(data), indent=2) + "\n")
    return path


def write_trajectory(result: RunResult, path: Path) -> Path:
    a = result.arrays
    # uncompressed: float64 state with noise does not compress (105 MB zipped vs 108 MB raw for the 80 s paper
    # run) and zlib took more than half of the run's wall time
    np.savez(
        path,
        **{k: np.asarray(a[k], dtype=float) for k in TRAJECTORY_KEYS},
        follower_names=np.array(result.scenario.follower_names),
        leader_names=np.array(result.scenario.leader_names),
        adjacency=np.asarray(result.graph.adjacency, dtype=float),
    )
    return path


def write_run_dir(result: RunResult, out_dir: Path, *, summary: dict[str, Any], scenario_toml: str) -> Path:
    """Write trajectory.npz, metrics.json and scenario.toml into out_dir (created if needed)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "scenario.toml").write_text(scenario_toml)
    write_trajectory(result, out_dir / "trajectory.npz")
    write_json(out_dir / "metrics.json", summary)
    return out_dir
