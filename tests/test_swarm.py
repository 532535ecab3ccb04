"""The shipped swarm scenario: 1000 followers, in-degree 1-3, 10 s logged every 10 steps."""

from __future__ import annotations

import time

import numpy as np

from auv_mujoco.loop import budget
from auv_mujoco.scenario.load import load_scenario
from auv_mujoco.world.graph import build_graph


def test_swarm_is_a_thousand_followers_with_in_degree_at_most_three() -> None:
    t0 = time.perf_counter()
    sc = load_scenario("swarm")
    g = build_graph(sc.follower_names, sc.leader_names, sc.edges)  # Assumption 1 checked here
    elapsed = time.perf_counter() - t0
    assert len(sc.followers) == 1000 and len(sc.leaders) == 4
    degree = (g.adjacency != 0).sum(axis=1)
    assert degree.min() == 1 and degree.max() == 3
    i, j = np.nonzero(g.follower_adjacency)
    assert np.all(j < i)  # each hears earlier followers (or leaders) only
    assert sc.simulation.duration_s == 10.0 and sc.logging.every == 10
    assert elapsed < 3.0  # measured 0.15-0.3 s (parse, validation, graph): 10x margin for a loaded machine


def test_swarm_memory_estimate_is_under_two_gigabytes() -> None:
    est = budget.estimate_run(load_scenario("swarm"))
    # record, derived arrays and their temporaries: 1000 samples x (1 + 31 M + 6 L + 3 + 7 M + 2 E) floats x 1.5
    # (E = 1981 edges), plus the channel's state: 0.84 GB; measured peak RSS 0.70 GB for the whole run (--no-rrd)
    assert 0.5e9 < est.total < 2e9


def test_the_generator_makes_the_shipped_file() -> None:
    """tools/make_swarm.py is how scenarios/swarm.toml was made (the file stays the source of truth)."""
    from pathlib import Path

    from conftest import tool_module

    root = Path(__file__).resolve().parent.parent
    mod = tool_module("make_swarm")
    assert mod.swarm_toml(1000) == (root / "scenarios" / "swarm.toml").read_text()
