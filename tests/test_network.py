"""Graph module: Lemma 2, Assumption 1 and every refusal (docs/equations.md)."""

from __future__ import annotations

import numpy as np
import pytest
from fixtures.graphs import random_graph, ring_graph, sparse_graph

from auv_mujoco.analysis.metrics import hull_distance
from auv_mujoco.errors import ConfigError
from auv_mujoco.world.graph import Graph, build_graph, layered_graph

FOLLOWERS = ("F1", "F2", "F3", "F4", "F5")
LEADERS = ("L1", "L2", "L3")
EDGES = (
    "F1 <- L1",
    "F1 <- F5",
    "F2 <- F1",
    "F2 <- L2",
    "F3 <- F2",
    "F4 <- F3",
    "F4 <- L3",
    "F5 <- F4",
)


def example() -> Graph:
    return build_graph(FOLLOWERS, LEADERS, EDGES)


def test_example_structure() -> None:
    g = example()
    assert g.adjacency.shape == (5, 8)
    np.testing.assert_array_equal(g.in_degree, [2, 2, 1, 2, 1])
    lap = g.laplacian
    assert lap.shape == (8, 8)
    np.testing.assert_array_equal(lap[5:], 0.0)
    np.testing.assert_allclose(lap.sum(axis=1), 0.0)
    np.testing.assert_array_equal(np.hstack([g.L1, g.L2]), lap[:5])
    assert g.in_neighbours("F2") == ("F1", "L2")
    assert g.in_neighbours("F3") == ("F2",)
    assert ("F1", "F5", 1.0) in g.edges()
    assert not g.adjacency.flags.writeable


def test_tuple_edges_and_weights() -> None:
    g = build_graph(("A", "B"), ("X",), [("A", "X", 2.5), ["B", "A"], ("B", "X", 0.5)])
    assert g.adjacency[0, 2] == 2.5
    assert g.adjacency[1, 0] == 1.0
    np.testing.assert_allclose(g.containment_weights(), [[1.0], [1.0]], atol=1e-15)


def _check_lemma2(g: Graph) -> None:
    eig = np.linalg.eigvals(g.L1)
    assert np.all(eig.real > 0.0), eig
    w = g.containment_weights()
    assert np.all(w >= -1e-12)
    np.testing.assert_allclose(w.sum(axis=1), 1.0, rtol=0, atol=1e-12)
    # Independent route: the weights equal -L1^-1 L2 from a dense solve.
    np.testing.assert_allclose(w, -np.linalg.solve(g.L1, g.L2), rtol=0, atol=1e-9)


def test_lemma2_on_random_graphs() -> None:
    rng = np.random.default_rng(20150918)
    for _ in range(200):
        m, n_l = int(rng.integers(1, 16)), int(rng.integers(1, 5))
        g = random_graph(m, n_l, rng, p_edge=float(rng.uniform(0.0, 0.6)), weight_range=(0.1, 10.0))
        _check_lemma2(g)


@pytest.mark.parametrize("m", [20, 60, 100])
def test_lemma2_on_sparse_and_ring_graphs(m: int) -> None:
    rng = np.random.default_rng(m)
    for g in (sparse_graph(m, 3, rng), ring_graph(m, 3)):
        assert np.all((g.in_degree >= 1) & (g.in_degree <= 2))
        _check_lemma2(g)
    g = sparse_graph(m, 3, rng)
    assert np.all(g.leader_adjacency.sum(axis=0) >= 1)  # every leader is heard


def test_targets_in_leaders_convex_hull() -> None:
    rng = np.random.default_rng(7)
    for _ in range(50):
        g = random_graph(int(rng.integers(1, 10)), 3, rng, p_edge=0.3)
        leaders = np.column_stack([rng.normal(size=(3, 2)) * 20.0, rng.uniform(-0.5, 0.5, 3)])
        phi_d = g.targets(leaders)
        assert phi_d.shape == (g.n_followers, 3)
        assert np.all(hull_distance(phi_d[:, :2], leaders[:, :2]) <= 1e-9)
        psi_d = phi_d[:, 2]
        assert np.all((psi_d >= leaders[:, 2].min() - 1e-12) & (psi_d <= leaders[:, 2].max() + 1e-12))


def test_targets_batched_over_samples() -> None:
    g = example()
    phi = np.random.default_rng(1).normal(size=(4, 3, 3))
    out = g.targets(phi)
    assert out.shape == (4, 5, 3)
    np.testing.assert_allclose(out[2], g.targets(phi[2]))


def test_target_yaw_wraps_the_short_way() -> None:
    g = build_graph(("F1",), ("L1", "L2"), ["F1 <- L1", "F1 <- L2"])
    leaders = np.array([[0.0, 0.0, np.pi - 0.01], [2.0, 0.0, -np.pi + 0.01]])
    phi_d = g.targets(leaders)
    np.testing.assert_allclose(phi_d[0, :2], [1.0, 0.0])
    assert abs(abs(phi_d[0, 2]) - np.pi) < 1e-12
    # Same result whichever 2 pi representative each leader's yaw uses.
    shifted = leaders.copy()
    shifted[:, 2] += [2 * np.pi, -4 * np.pi]
    assert abs(abs(g.targets(shifted)[0, 2]) - np.pi) < 1e-12
    # Away from the cut it is the plain convex combination.
    leaders[:, 2] = [0.2, 0.6]
    np.testing.assert_allclose(g.targets(leaders)[0, 2], 0.4)


@pytest.mark.parametrize(
    ("followers", "leaders", "edges", "match"),
    [
        (FOLLOWERS, LEADERS, EDGES + ("F9 <- F1",), "unknown node 'F9'"),
        (FOLLOWERS, LEADERS, EDGES + ("F2 <- F1",), "duplicate edge 'F2 <- F1'"),
        (FOLLOWERS, LEADERS, EDGES + (("F2", "F1", 3.0),), "duplicate edge 'F2 <- F1'"),
        (FOLLOWERS, LEADERS, EDGES + ("F3 <- F3",), "self-loop"),
        (FOLLOWERS, LEADERS, EDGES + ("L1 <- F1",), "into leader 'L1'"),
        (FOLLOWERS, LEADERS, EDGES + (("F3", "L1", 0.0),), "positive weight"),
        (FOLLOWERS, LEADERS, EDGES + (("F3", "L1", -1.0),), "positive weight"),
        (FOLLOWERS, LEADERS, EDGES + (("F3", "L1", float("nan")),), "finite positive weight"),
        (FOLLOWERS, LEADERS, EDGES + (("F3", "L1", float("inf")),), "finite positive weight"),
        (FOLLOWERS, LEADERS, EDGES + (("F3", "L1", "1"),), "not a number"),
        (("F1", "F2", "F1"), LEADERS, ["F1 <- L1"], "duplicate follower name 'F1'"),
        (FOLLOWERS, ("L1", "L1"), EDGES, "duplicate leader name 'L1'"),
        (("F1", "L1"), LEADERS, ["F1 <- L1"], "'L1' is used both as a follower and as a leader"),
        (FOLLOWERS, LEADERS, EDGES + ("F3 -> F1",), "malformed edge 'F3 -> F1'"),
        (FOLLOWERS, LEADERS, EDGES + ("F3 <- F1 <- F2",), "malformed edge"),
        (FOLLOWERS, LEADERS, EDGES + (" <- F1",), "malformed edge"),
        (FOLLOWERS, LEADERS, EDGES + (("F3",),), "malformed edge"),
        (FOLLOWERS, LEADERS, EDGES + (42,), "malformed edge"),
        ((), LEADERS, [], "at least one follower"),
        (FOLLOWERS, (), [], "at least one leader"),
    ],
)
def test_refusals(followers, leaders, edges, match) -> None:
    with pytest.raises(ConfigError, match=match):
        build_graph(followers, leaders, edges)


def test_assumption1_names_the_follower() -> None:
    edges = [e for e in EDGES if e != "F4 <- F3"]
    build_graph(FOLLOWERS, LEADERS, edges)  # F4 still hears L3
    cut = ["F1 <- L1", "F2 <- F1", "F3 <- F4", "F4 <- F3", "F5 <- F2"]
    msg = r"followers 'F3', 'F4' have no directed path from any leader \(Assumption 1\)"
    with pytest.raises(ConfigError, match=msg):
        build_graph(FOLLOWERS, LEADERS, cut)
    with pytest.raises(ConfigError, match=r"follower 'F5' has no directed path"):
        build_graph(FOLLOWERS, LEADERS, ["F1 <- L1", "F2 <- F1", "F3 <- F2", "F4 <- L2"])


def test_graph_constructor_validates_too() -> None:
    with pytest.raises(ConfigError, match="shape"):
        Graph(("F1",), ("L1",), np.ones((1, 3)))
    with pytest.raises(ConfigError, match="self-loop"):
        Graph(("F1",), ("L1",), np.array([[1.0, 1.0]]))
    with pytest.raises(ConfigError, match="non-negative"):
        Graph(("F1", "F2"), ("L1",), np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 1.0]]))
    with pytest.raises(ConfigError, match="'F2' has no directed path"):
        Graph(("F1", "F2"), ("L1",), np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 0.0]]))
    with pytest.raises(ConfigError, match="unknown follower"):
        example().in_neighbours("L1")


def test_large_scenario_graph_is_the_seeded_sparse_graph() -> None:
    """scenarios/large.toml says its edges were generated by sparse_graph(24, 4, default_rng(2024))."""
    from auv_mujoco.scenario.load import load_scenario

    sc = load_scenario("large")
    assert build_graph(sc.follower_names, sc.leader_names, sc.edges) == sparse_graph(24, 4, np.random.default_rng(2024))


def test_random_graph_is_deterministic_given_seed() -> None:
    a = random_graph(8, 3, np.random.default_rng(3))
    b = random_graph(8, 3, np.random.default_rng(3))
    assert a == b


# ---------------------------------------------------------------------------- scale
def dense_reference(adjacency: np.ndarray, m: int) -> np.ndarray:
    """The dense elimination the graph module used before its sparse one (a copy: the reference to match)."""
    w = np.array(adjacency, dtype=float)
    for k in range(m):
        w[k, k] = 0.0
        w[k] /= w[k].sum()
        into_k = w[k + 1 :, k].copy()
        w[k + 1 :] += np.outer(into_k, w[k])
        w[k + 1 :, k] = 0.0
    out = np.zeros((m, adjacency.shape[1] - m))
    for k in range(m - 1, -1, -1):
        out[k] = w[k, m:] + w[k, k + 1 : m] @ out[k + 1 :]
    return out


def reachable_reference(adjacency: np.ndarray, m: int) -> np.ndarray:
    """The dense breadth-first search used before (followers reached from the leaders)."""
    linked = adjacency > 0.0
    reached = linked[:, m:].any(axis=1)
    while True:
        grown = reached | linked[:, :m][:, reached].any(axis=1)
        if np.array_equal(grown, reached):
            return reached
        reached = grown


def test_sparse_elimination_is_the_dense_one_bit_for_bit() -> None:
    """Weights equal to the last bit on 300 graphs: sparse, dense (fall-back), weighted, cyclic, layered."""
    from auv_mujoco.world import graph as gm

    fell_back = 0
    for seed in range(300):
        rng = np.random.default_rng(seed)
        m, n_l = int(rng.integers(1, 60)), int(rng.integers(1, 6))
        g = (random_graph(m, n_l, rng, p_edge=float(rng.uniform(0.0, 0.5)), weight_range=(0.1, 3.0)),
             sparse_graph(m, n_l, rng), random_graph(m, n_l, rng, p_edge=0.05),
             layered_graph(m, n_l, rng))[seed % 4]
        fell_back += gm._absorption_weights(gm._in_lists(g.adjacency), m, m + n_l) is None
        assert g.containment_weights().tobytes() == dense_reference(g.adjacency, m).tobytes(), seed
    assert 0 < fell_back < 150  # both paths were exercised


def test_shipped_graphs_weights_unchanged() -> None:
    from auv_mujoco.scenario.load import load_scenario

    for name in ("paper", "current", "turning", "large"):
        sc = load_scenario(name)
        g = build_graph(sc.follower_names, sc.leader_names, sc.edges)
        assert g.containment_weights().tobytes() == dense_reference(g.adjacency, g.n_followers).tobytes()


def test_unreachable_followers_match_the_dense_search() -> None:
    from auv_mujoco.world.connectivity import unreachable

    rng = np.random.default_rng(11)
    for _ in range(200):
        m, n_l = int(rng.integers(1, 30)), int(rng.integers(1, 4))
        a = (rng.random((m, m + n_l)) < rng.uniform(0.02, 0.3)).astype(float)
        a[np.arange(m), np.arange(m)] = 0.0
        rows, cols = np.nonzero(a)
        lost = unreachable(m, m + n_l, rows, cols)
        np.testing.assert_array_equal(~lost, reachable_reference(a, m))
        # some edges off and a modem down: the dense search of the graph without them
        active = rng.random(len(rows)) < 0.7
        up = rng.random(m + n_l) < 0.8
        cut = np.zeros_like(a)
        keep = active & up[rows] & up[cols]
        cut[rows[keep], cols[keep]] = a[rows[keep], cols[keep]]
        cut[:, m:] *= up[m:]  # a leader whose modem is down reaches nobody
        want = reachable_reference(cut, m)
        np.testing.assert_array_equal(~unreachable(m, m + n_l, rows, cols, active, up), want)


def test_layered_graph() -> None:
    g = layered_graph(500, 4, np.random.default_rng(5), max_in_degree=3)
    assert g.in_degree.min() == 1 and g.in_degree.max() == 3
    i, j = np.nonzero(g.follower_adjacency)
    assert np.all(j < i)  # each hears earlier followers only (no cycle)
    _check_lemma2(g)
    assert layered_graph(50, 3, np.random.default_rng(1)) == layered_graph(50, 3, np.random.default_rng(1))
    with pytest.raises(ConfigError, match="max_in_degree"):
        layered_graph(5, 1, np.random.default_rng(0), max_in_degree=0)


@pytest.mark.parametrize("make", ["layered", "sparse", "ring"])
def test_thousand_followers_build_in_milliseconds(make: str) -> None:
    """In-degree <= 3, 1000 followers: measured 20-60 ms each (0.9 s with the dense elimination)."""
    import time

    rng = np.random.default_rng(0)
    a = {"layered": lambda: layered_graph(1000, 4, rng), "sparse": lambda: sparse_graph(1000, 4, rng),
         "ring": lambda: ring_graph(1000, 4)}[make]().adjacency
    t0 = time.perf_counter()
    g = Graph(tuple(f"F{i + 1}" for i in range(1000)), ("L1", "L2", "L3", "L4"), a)
    assert time.perf_counter() - t0 < 0.4  # 6x the slowest measured: a loaded shared 2-core machine
    w = g.containment_weights()
    assert np.all(w >= 0.0) and np.allclose(w.sum(axis=1), 1.0, rtol=0, atol=1e-12)
