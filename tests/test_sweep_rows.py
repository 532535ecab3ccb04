"""Every sweep row equals a direct run of the scenario with that row's overrides, for every axis kind.

One sweep over the paper scenario (0.2 s each) has a plain `values` axis (controller.kind) crossed with one zip
group that holds every other kind: `range` with a step, `range` with num, `random` uniform / loguniform /
normal (arrays) / integers, a `scale` axis and an indexed key (controller.gains.k1[2]). For each row the test
writes the row's values into the paper TOML dict itself (its own key-path code, not the sweep's), runs it with
`simulate`, and requires the row's metrics to be the direct run's bit for bit (same code, same seed: the
simulation is deterministic). A sweep that ignored an axis, or applied it to the wrong key, fails.
"""

from __future__ import annotations

import copy
import json
import re
import tomllib

import pyarrow.parquet as pq
import pytest

from auv_mujoco.analysis.summary import compute_summary
from auv_mujoco.loop.closed_loop import simulate
from auv_mujoco.resources import scenarios_dir
from auv_mujoco.scenario.load import parse_scenario
from auv_mujoco.sweeps.campaign import run_sweep
from auv_mujoco.sweeps.spec import loads_sweep

SWEEP = """
[sweep]
name = "kinds"
base = "paper"
metrics = ["tau_peak_N", "tau_l2", "w_hat_dot_l2", "f_rms_error_transient", "f_rms_transient", "z1_norm_initial",
           "steps"]

[set]
"simulation.duration_s" = 0.2
"metrics.transient_s" = 0.1

[[axis]]
key = "controller.kind"
values = ["pndsc", "ndsc"]

[[axis]]
key = "simulation.seed"
range = { start = 3, stop = 9, step = 3 }
zip = "g"

[[axis]]
key = "controller.gains.Gamma"
range = { start = 5000.0, stop = 15000.0, num = 2 }
zip = "g"

[[axis]]
key = "vehicle.m11_kg"
random = { dist = "uniform", low = 180.0, high = 230.0, n = 2, seed = 1 }
zip = "g"

[[axis]]
key = "controller.gains.k_W"
random = { dist = "loguniform", low = 1e-4, high = 1e-2, n = 2, seed = 2 }
zip = "g"

[[axis]]
key = "disturbance.mean"
random = { dist = "normal", mean = [20.0, 10.0, 5.0], std = [5.0, 5.0, 1.0], n = 2, seed = 3 }
zip = "g"

[[axis]]
key = "controller.neural.n_hidden"
random = { dist = "integers", low = 10, high = 30, n = 2, seed = 4 }
zip = "g"

[[axis]]
key = "controller.gains.k2"
values = [0.8, 1.25]
scale = true
zip = "g"

[[axis]]
key = "controller.gains.k1[2]"
values = [3.0, 7.0]
name = "k1_yaw"
zip = "g"
"""

METRICS = ("tau_peak_N", "tau_l2", "w_hat_dot_l2", "f_rms_error_transient", "f_rms_transient", "z1_norm_initial",
           "steps")


def _set(data: dict, key: str, value, *, scale: bool = False) -> None:
    """Write value at a dotted key with optional [i] indices (the test's own code)."""
    parts = key.split(".")
    node = data
    for p in parts[:-1]:
        node = node.setdefault(p, {})
    m = re.fullmatch(r"(\w+)\[(\d+)\]", parts[-1])
    if m:
        name, i = m.group(1), int(m.group(2))
        node[name] = list(node[name])
        node[name][i] = node[name][i] * value if scale else value
    elif scale:
        old = node[parts[-1]]
        node[parts[-1]] = [x * value for x in old] if isinstance(old, list) else old * value
    else:
        node[parts[-1]] = value


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    sweep = loads_sweep(SWEEP, source="kinds.toml")
    out = tmp_path_factory.mktemp("kinds")
    outcome = run_sweep(sweep, out, workers=2, progress=False, plot=False)
    assert outcome.counts == {"ok": 4}, outcome.counts
    return sweep, pq.read_table(out / "results.parquet").to_pylist()


def test_the_zip_group_covers_every_axis_kind(swept):
    sweep, rows = swept
    assert len(rows) == 4 and len(sweep.axes) == 9
    assert [r["simulation.seed"] for r in rows] == [3, 6, 3, 6]
    assert [r["controller.kind"] for r in rows] == ["pndsc", "pndsc", "ndsc", "ndsc"]
    assert [r["controller.gains.Gamma"] for r in rows][:2] == [5000.0, 15000.0]
    assert all(isinstance(r["controller.neural.n_hidden"], int) for r in rows)
    assert all(180.0 <= r["vehicle.m11_kg"] < 230.0 and 1e-4 <= r["controller.gains.k_W"] <= 1e-2 for r in rows)


@pytest.mark.parametrize("index", range(4))
def test_each_row_is_the_direct_run_of_its_overrides(swept, index):
    sweep, rows = swept
    row = rows[index]
    data = tomllib.loads((scenarios_dir() / "paper.toml").read_text())
    _set(data, "simulation.duration_s", 0.2)
    _set(data, "metrics.transient_s", 0.1)
    for axis in sweep.axes:
        value = row[axis.name]
        if isinstance(value, str) and value.startswith("["):  # arrays are stored as JSON text in the table
            value = json.loads(value)
        _set(data, axis.key, copy.deepcopy(value), scale=axis.scale)
    result = simulate(parse_scenario(data, source="direct"))
    direct = compute_summary(result)
    for key in METRICS:
        assert row[key] == direct[key], f"row {index}: {key} = {row[key]} but the direct run gives {direct[key]}"
    # and the rows really differ from one another (each axis reached the simulation)
    others = [r for j, r in enumerate(rows) if j != index]
    assert all(r["tau_l2"] != row["tau_l2"] for r in others)
