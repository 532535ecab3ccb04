"""The network margins figure (``[sweep] figure = "margins"``, auv_mujoco.studies.margins): verdicts per cell, the
boundary in words, and the files a tiny campaign writes."""

from __future__ import annotations

import csv

import pytest

from auv_mujoco.errors import ConfigError
from auv_mujoco.studies.margins import cell_verdicts, margins_text
from auv_mujoco.sweeps.campaign import run_sweep
from auv_mujoco.sweeps.spec import loads_sweep

TINY = """
[sweep]
name = "tiny_margins"
base = "paper"
metrics = ["settle_time_s", "max_z1_norm", "max_hull_distance_after_transient_m"]
figure = "margins"

[set]
"simulation.duration_s" = 3.0
"metrics.settle_fraction" = 0.99   # as sweeps/network_margins.toml: never settled = ||z1|| ends above ||z1(0)||
"metrics.transient_s" = 2.0        # the steady state: [2 s, 3 s]
"network.latency.kind" = "fixed"

[[axis]]
key = "controller.kind"
values = ["pndsc", "ndsc"]

[[axis]]
key = "network.latency.value_s"
values = [0.0, 2.0]

[[axis]]
key = "network.broadcast_period_s"
values = [0.05, 2.0]
"""


def test_tiny_campaign_writes_the_margins_figure(tmp_path):
    sweep = loads_sweep(TINY)
    out = run_sweep(sweep, tmp_path, workers=2, progress=False)
    assert out.done == 8
    for name in ("margins.png", "margins.txt", "margins.csv"):
        assert (tmp_path / name).is_file() and (tmp_path / name).stat().st_size > 0, name
    assert (tmp_path / "margins.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with open(tmp_path / "margins.csv", newline="") as f:
        rows = {(r["law"], r["latency_s"], r["period_s"]): r for r in csv.DictReader(f)}
    for law in ("pndsc", "ndsc"):
        # a 50 ms broadcast without latency: messages at most 50 ms old (~0.1 m of z1 per follower); the fleet
        # is inside the hull from about 1.5 s on (the ideal channel's 1 % settle time is 1.35 s)
        assert rows[(law, "0", "0.05")]["verdict"] == "contained", rows[(law, "0", "0.05")]
        # 2 s without news, then 2 s old news: the leaders pull away, ||z1|| grows past ||z1(0)|| (10 at 3 s)
        assert rows[(law, "2", "2")]["verdict"] == "never settled", rows[(law, "2", "2")]
    assert "Network margins" in (tmp_path / "summary.txt").read_text()


def _sweep():
    return loads_sweep(TINY.replace('values = [0.0, 2.0]', 'values = [0.0, 0.5, 2.0]'))


def _rec(law, lat, per, status="ok", settle=1.0, z1=0.1, hull=0.0, seed=1):
    return {"controller.kind": law, "network.latency.value_s": lat, "network.broadcast_period_s": per,
            "status": status, "settle_time_s": settle, "max_z1_norm": z1, "max_hull_distance_m": hull, "seed": seed}


def test_verdicts_pool_seeds_and_the_boundary_is_the_first_failing_latency():
    s = _sweep()
    recs = [_rec("pndsc", 0.0, 0.05), _rec("pndsc", 0.0, 0.05, seed=2, z1=0.3),
            _rec("pndsc", 0.5, 0.05, hull=0.2),  # settled but left the hull: not contained
            _rec("pndsc", 2.0, 0.05, status="diverged", settle=None, z1=None, hull=None),
            _rec("pndsc", 0.0, 2.0, settle=None, z1=None, hull=None),
            _rec("ndsc", 0.0, 0.05), _rec("ndsc", 0.5, 0.05), _rec("ndsc", 0.5, 0.05, seed=2, settle=None),
            _rec("ndsc", 2.0, 2.0, hull=None)]  # no steady window: undefined, not contained
    cells = cell_verdicts(s, recs)
    # (law, loss, latency, period) indices; no loss axis: one level
    assert cells[(0, 0, 0, 0)] == {"verdict": "contained", "runs": 2, "z1": 0.3, "hull_m": 0.0}  # worst seed
    assert cells[(0, 0, 1, 0)]["verdict"] == "outside"
    assert cells[(0, 0, 2, 0)]["verdict"] == "diverged"
    assert cells[(0, 0, 0, 1)]["verdict"] == "never settled"
    assert cells[(0, 0, 1, 1)]["verdict"] == "not run"
    assert cells[(1, 0, 1, 0)]["verdict"] == "never settled"  # one seed of two never settled
    assert cells[(1, 0, 2, 1)]["verdict"] == "outside"
    text = margins_text(s, cells)
    assert "period 0.05 s: contained up to latency 0 s; lost at 0.5 s (outside)" in text
    assert "period 2 s: not contained at any latency; lost at 0 s (never settled)" in text


def test_unknown_figure_is_one_line_error():
    with pytest.raises(ConfigError, match=r"sweep\.figure.*unknown figure 'margin'"):
        loads_sweep(TINY.replace('figure = "margins"', 'figure = "margin"'))
