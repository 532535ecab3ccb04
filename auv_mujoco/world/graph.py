"""Communication graph of the fleet: adjacency, Laplacian and containment targets (docs/equations.md, The graph).

Nodes are the M followers (indices 0..M-1) followed by the L leaders (indices M..M+L-1), so every
node-indexed array in this module has its columns in the order ``follower_names + leader_names``.
``a_ij > 0`` (default weight 1.0) means that follower i *receives* the state of node j. Leaders
receive from nobody (their Laplacian rows are zero), so

    L = D - A = [[L1, L2], [0, 0]],   L1 (M, M),  L2 (M, L).

Assumption 1 (every follower has a directed path from at least one leader) is checked when a
:class:`Graph` is built; under it Lemma 2 holds: the eigenvalues of L1 have positive real parts and
every row of ``-L1^-1 L2`` is non-negative and sums to 1, so the containment target of eq. (8)

    phi_d = -(L1^-1 L2 (x) I3) phi

puts each follower in the convex hull of the leaders.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from numbers import Real

import numpy as np

from auv_mujoco.errors import ConfigError
from auv_mujoco.frames import DOF, wrap_angle
from auv_mujoco.world.connectivity import unreachable

__all__ = ["Graph", "build_graph", "layered_graph"]

_ARROW = "<-"

_CHUNK_SAMPLES = 4096
"""Graph.targets works on this many samples at a time (its temporaries stay in the cache: a fifth of the time
of one pass over an 80 000-sample run)."""


def _check_names(follower_names: Sequence[str], leader_names: Sequence[str]) -> None:
    if len(follower_names) < 1:
        raise ConfigError("graph: at least one follower is required")
    if len(leader_names) < 1:
        raise ConfigError("graph: at least one leader is required")
    seen: set[str] = set()
    for kind, names in (("follower", follower_names), ("leader", leader_names)):
        for name in names:
            if not isinstance(name, str) or not name or name != name.strip() or _ARROW in name:
                raise ConfigError(
                    f"graph: {kind} name {name!r} is not a non-empty string without surrounding "
                    f"whitespace and without {_ARROW!r}"
                )
            if name in seen:
                if name in follower_names and name in leader_names:
                    raise ConfigError(f"graph: name {name!r} is used both as a follower and as a leader")
                raise ConfigError(f"graph: duplicate {kind} name {name!r}")
            seen.add(name)


def _in_lists(adjacency: np.ndarray) -> list[dict[int, float]]:
    """Row i of the adjacency as {column j: a_ij} over its non-zero entries (O(M (M + L)) once, then O(edges))."""
    rows, cols = np.nonzero(adjacency)
    vals = adjacency[rows, cols].tolist()
    out: list[dict[int, float]] = [{} for _ in range(adjacency.shape[0])]
    for i, j, v in zip(rows.tolist(), cols.tolist(), vals, strict=True):
        out[i][j] = v
    return out


_DENSE_SPEED = 100.0
"""How many times faster the dense elimination does one entry update (numpy rows) than the sparse one (Python
dicts), roughly: the sparse elimination gives up for the dense one once its updates exceed the dense one's
M^2 (M + L) / 2 over this."""


_DENSE_FILL = 10.0
"""... or once one entry in this many of the (M, M + L) array is stored (the fill-in then turns dense fast)."""


def _absorption_weights_dense(adjacency: np.ndarray, n_followers: int) -> np.ndarray:
    """:func:`_absorption_weights` on the dense (M, M + L) array: O(M^2 (M + L)), for graphs whose fill-in is
    dense (the same operations, so the same result bit for bit)."""
    m = n_followers
    w = np.array(adjacency, dtype=float)  # (M, M+L), reduced in place
    for k in range(m):
        w[k, k] = 0.0
        w[k] /= w[k].sum()  # > 0 under Assumption 1: elimination keeps k's path to a leader
        into_k = w[k + 1 :, k].copy()
        w[k + 1 :] += np.outer(into_k, w[k])
        w[k + 1 :, k] = 0.0
    # Row k now references only followers after k and the leaders: back-substitute.
    out = np.zeros((m, adjacency.shape[1] - m))
    for k in range(m - 1, -1, -1):
        out[k] = w[k, m:] + w[k, k + 1 : m] @ out[k + 1 :]
    return out


def _absorption_weights(heard: list[dict[int, float]], n_followers: int, n_nodes: int) -> np.ndarray | None:
    """-L1^-1 L2, (M, L), by subtraction-free elimination (Grassmann-Taksar-Heyman) over the non-zero entries,
    or None when the fill-in gets so dense that :func:`_absorption_weights_dense` is faster.

    Row i of -L1^-1 L2 is the probability that a random walk which, from follower k, steps to node j
    with probability a_kj / d_k ends in each leader (leaders absorb). Eliminating followers one by
    one, redirecting the walk through the eliminated node and dropping self-loops (which do not
    change where the walk ends), uses only additions, products and divisions of non-negative
    numbers, so every entry is computed to full relative accuracy, is non-negative by construction
    and every row sums to 1 to rounding, even for badly conditioned L1.

    The elimination visits only the non-zero entries (its cost is that of the fill-in: O(edges) when the
    followers are numbered so that each hears earlier ones, as in a tree or the generated swarm graphs; O(M^3)
    at worst). Every float operation is the one the dense elimination does on the (M, M + L) array, in the
    same order, the operations it skips adding exact zeros: the result is the dense one bit for bit
    (tests/test_network.py compares them). Two sums have an order of their own: a row's sum is numpy's over the
    dense row, and a back-substitution over two or more followers is the same matrix product, on a dense copy.
    """
    m = n_followers
    w = [dict(row) for row in heard]  # reduced in place
    refs: list[set[int]] = [set() for _ in range(m)]  # refs[j]: the rows i > j (at elimination) with w_ij != 0
    for i, row in enumerate(w):
        for j in row:
            if j < m:
                refs[j].add(i)
    scratch = np.zeros(n_nodes)
    budget, work = m * m * n_nodes / 2.0 / _DENSE_SPEED + 1e4, 0
    stored, crowded = sum(len(row) for row in w), m * n_nodes / _DENSE_FILL + 1e3
    for k in range(m):
        row = w[k]
        row.pop(k, None)
        cols = np.fromiter(row, dtype=np.intp, count=len(row))
        scratch[cols] = np.fromiter(row.values(), dtype=float, count=len(row))
        total = float(scratch.sum())  # > 0 under Assumption 1: elimination keeps k's path to a leader
        scratch[cols] = 0.0
        for j in row:
            row[j] /= total
        items = [(j, v) for j, v in row.items()]
        receivers = sorted(r for r in refs[k] if r > k)
        work += len(receivers) * len(items)
        if work > budget or stored > crowded:
            return None
        for i in receivers:
            target = w[i]
            into_k = target.pop(k)
            for j, v in items:
                if j != i:  # a self-loop of i is dropped when i is eliminated: never written
                    if j in target:
                        target[j] = target[j] + into_k * v
                    else:
                        target[j] = into_k * v
                        stored += 1
                        if j < m:
                            refs[j].add(i)
    # Row k now references only followers after k and the leaders: back-substitute.
    n_leaders = n_nodes - m
    out = np.zeros((m, n_leaders))
    dense = np.zeros(m)
    for k in range(m - 1, -1, -1):
        own = np.zeros(n_leaders)
        later = []
        for j, v in w[k].items():
            if j >= m:
                own[j - m] = v
            else:
                later.append((j, v))
        if not later:
            out[k] = own
        elif len(later) == 1:
            j, v = later[0]
            out[k] = own + v * out[j]
        else:
            for j, v in later:
                dense[j] = v
            out[k] = own + dense[k + 1 : m] @ out[k + 1 :]
            for j, _ in later:
                dense[j] = 0.0
    return out


@dataclass(frozen=True, eq=False)
class Graph:
    """A directed, weighted communication graph satisfying Assumption 1.

    Attributes:
        follower_names: the M follower names; row i / column i of the adjacency is follower i.
        leader_names: the L leader names; column M + l of the adjacency is leader l.
        adjacency: (M, M + L) non-negative weights (dimensionless), ``adjacency[i, j] > 0`` iff
            follower i receives from node j; columns are the followers then the leaders; zero
            diagonal. Stored as a read-only copy.

    Raises:
        ConfigError: bad names, a badly shaped, negative, non-finite or self-looped adjacency, or a
            follower with no directed path from any leader (named in the message).
    """

    follower_names: tuple[str, ...]
    leader_names: tuple[str, ...]
    adjacency: np.ndarray
    _weights: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        """Validate the fields; raise ConfigError naming the one at fault."""
        followers = tuple(self.follower_names)
        leaders = tuple(self.leader_names)
        _check_names(followers, leaders)
        m, n = len(followers), len(followers) + len(leaders)
        a = np.array(self.adjacency, dtype=float)
        if a.shape != (m, n):
            raise ConfigError(f"graph: adjacency must have shape (M, M+L) = ({m}, {n}), got {a.shape}")
        if not np.all(np.isfinite(a)) or np.any(a < 0.0):
            raise ConfigError("graph: adjacency weights must be finite and non-negative")
        loops = [followers[i] for i in range(m) if a[i, i] != 0.0]
        if loops:
            raise ConfigError(f"graph: self-loop at {', '.join(repr(x) for x in loops)}")
        heard = _in_lists(a)
        rows, cols = np.nonzero(a)
        lost = unreachable(m, n, rows, cols)
        if lost.any():
            names = [followers[i] for i in np.flatnonzero(lost)]
            what = "follower" if len(names) == 1 else "followers"
            raise ConfigError(
                f"graph: {what} {', '.join(repr(x) for x in names)} "
                f"{'has' if len(names) == 1 else 'have'} no directed path from any leader (Assumption 1)"
            )
        a.flags.writeable = False
        weights = _absorption_weights(heard, m, n)
        if weights is None:
            weights = _absorption_weights_dense(a, m)
        weights.flags.writeable = False
        object.__setattr__(self, "follower_names", followers)
        object.__setattr__(self, "leader_names", leaders)
        object.__setattr__(self, "adjacency", a)
        object.__setattr__(self, "_weights", weights)

    def __eq__(self, other: object) -> bool:
        """Equal names and adjacency (arrays compared by value)."""
        if not isinstance(other, Graph):
            return NotImplemented
        return (
            self.follower_names == other.follower_names
            and self.leader_names == other.leader_names
            and np.array_equal(self.adjacency, other.adjacency)
        )

    @property
    def n_followers(self) -> int:
        """M, the number of followers."""
        return len(self.follower_names)

    @property
    def n_leaders(self) -> int:
        """L, the number of leaders."""
        return len(self.leader_names)

    @property
    def node_names(self) -> tuple[str, ...]:
        """All M + L node names in column order: followers, then leaders."""
        return self.follower_names + self.leader_names

    @property
    def follower_adjacency(self) -> np.ndarray:
        """(M, M) read-only block a_ij, j a follower (the first sum of eq. 58)."""
        return self.adjacency[:, : self.n_followers]

    @property
    def leader_adjacency(self) -> np.ndarray:
        """(M, L) read-only block a_il, l a leader (the second sum of eq. 58)."""
        return self.adjacency[:, self.n_followers :]

    @property
    def in_degree(self) -> np.ndarray:
        """(M,) weighted in-degrees d_i = sum_j a_ij; all positive under Assumption 1."""
        return self.adjacency.sum(axis=1)

    @property
    def laplacian(self) -> np.ndarray:
        """(M + L, M + L) Laplacian L = D - A; the leader rows are zero."""
        m, n = self.n_followers, self.n_followers + self.n_leaders
        lap = np.zeros((n, n))
        lap[:m] = -self.adjacency
        lap[np.arange(m), np.arange(m)] += self.in_degree
        return lap

    @property
    def L1(self) -> np.ndarray:
        """(M, M) follower block of the Laplacian, D - A_ff."""
        return self.laplacian[: self.n_followers, : self.n_followers]

    @property
    def L2(self) -> np.ndarray:
        """(M, L) follower-to-leader block of the Laplacian, -A_fl."""
        return self.laplacian[: self.n_followers, self.n_followers :]

    def containment_weights(self) -> np.ndarray:
        """Convex weights W = -L1^-1 L2 of eq. (8).

        Computed once at construction by subtraction-free elimination (see
        ``_absorption_weights``), so the Lemma 2 properties hold numerically: entries >= 0 exactly
        and rows summing to 1 to rounding.

        Returns:
            (M, L) read-only array; row i holds follower i's weights over the leaders.
        """
        return self._weights

    def targets(self, leader_eta: np.ndarray) -> np.ndarray:
        """Containment targets phi_d = -(L1^-1 L2 (x) I3) phi of eq. (8).

        Positions are the plain convex combination ``W @ [x, y]``. Yaw angles live on a circle, so
        they are combined in a chart centred on the first leader's yaw psi_1:
        ``psi_d = wrap(psi_1 + W @ wrap(psi - psi_1))``. This equals the paper's linear formula
        whenever the leaders' yaws lie in an arc shorter than pi (the relative angles are then the
        unwrapped ones), is independent of how each leader's angle is wrapped, and keeps the
        target on the short arc: leaders at pi - 0.01 and -pi + 0.01 give about pi, not 0. It is
        also consistent with eq. (58), which sums wrapped yaw differences.

        Args:
            leader_eta: (L, 3) or (K, L, 3) leader poses [x north m, y east m, psi rad], leaders in
                ``leader_names`` order.

        Returns:
            (M, 3) or (K, M, 3) targets [x m, y m, psi rad in (-pi, pi]].

        Raises:
            ConfigError: if ``leader_eta`` does not have shape (..., L, 3).
        """
        phi = np.asarray(leader_eta, dtype=float)
        if phi.ndim < 2 or phi.shape[-2:] != (self.n_leaders, DOF):
            raise ConfigError(
                f"graph.targets: leader_eta must have shape (..., {self.n_leaders}, {DOF}), got {phi.shape}"
            )
        out = np.empty(phi.shape[:-2] + (self.n_followers, DOF))
        if phi.ndim == 3 and phi.shape[0] > _CHUNK_SAMPLES:
            # a long run in pieces that fit in the cache (each sample is computed alone: the same values)
            for k in range(0, phi.shape[0], _CHUNK_SAMPLES):
                self._targets_into(phi[k:k + _CHUNK_SAMPLES], out[k:k + _CHUNK_SAMPLES])
        else:
            self._targets_into(phi, out)
        return out

    def _targets_into(self, phi: np.ndarray, out: np.ndarray) -> None:
        w = self._weights
        out[..., :2] = w @ phi[..., :2]
        psi_ref = phi[..., :1, 2]  # (..., 1)
        rel = wrap_angle(phi[..., 2] - psi_ref)  # (..., L)
        out[..., 2] = wrap_angle(psi_ref + rel @ w.T)

    def in_neighbours(self, follower: str) -> tuple[str, ...]:
        """Names of the nodes follower ``follower`` receives from, in column order.

        Raises:
            ConfigError: if ``follower`` is not a follower name.
        """
        try:
            i = self.follower_names.index(follower)
        except ValueError:
            raise ConfigError(
                f"graph: unknown follower {follower!r}; followers are {', '.join(self.follower_names)}"
            ) from None
        return tuple(self.node_names[j] for j in np.flatnonzero(self.adjacency[i] > 0.0))

    def edges(self) -> tuple[tuple[str, str, float], ...]:
        """Every edge as (receiver, sender, weight), receivers in follower order."""
        rows, cols = np.nonzero(self.adjacency)
        names = self.node_names
        return tuple(
            (self.follower_names[i], names[j], float(self.adjacency[i, j]))
            for i, j in zip(rows, cols, strict=True)
        )


def _parse_edge(edge: object) -> tuple[str, str, float]:
    if isinstance(edge, str):
        parts = edge.split(_ARROW)
        if len(parts) != 2 or not parts[0].strip() or not parts[1].strip():
            raise ConfigError(
                f"graph: malformed edge {edge!r}; expected 'receiver <- sender', e.g. 'F2 <- F1'"
            )
        return parts[0].strip(), parts[1].strip(), 1.0
    if isinstance(edge, Sequence) and len(edge) in (2, 3) and all(isinstance(x, str) for x in edge[:2]):
        weight = edge[2] if len(edge) == 3 else 1.0
        if isinstance(weight, bool) or not isinstance(weight, Real):
            raise ConfigError(f"graph: edge {tuple(edge)!r} has a weight that is not a number")
        w = float(weight)
        if not math.isfinite(w) or w <= 0.0:
            raise ConfigError(f"graph: edge {tuple(edge)!r} needs a finite positive weight, got {w}")
        return edge[0], edge[1], w
    raise ConfigError(
        f"graph: malformed edge {edge!r}; expected 'receiver <- sender' or (receiver, sender[, weight])"
    )


def build_graph(
    follower_names: Sequence[str],
    leader_names: Sequence[str],
    edges: Iterable[str | tuple[str, str] | tuple[str, str, float]],
) -> Graph:
    """Build a :class:`Graph` from named edges.

    Args:
        follower_names: the M follower names, e.g. ``("F1", ..., "F5")``.
        leader_names: the L leader names, e.g. ``("L1", "L2", "L3")``.
        edges: each either a string ``"F2 <- F1"`` (F2 receives from F1, weight 1.0) or a tuple or
            list ``(receiver, sender)`` / ``(receiver, sender, weight)`` with a finite weight > 0.

    Returns:
        The graph, checked against Assumption 1.

    Raises:
        ConfigError: naming the problem: duplicate node names, a name used as both follower and
            leader, a malformed edge, an unknown name, a self-loop, an edge into a leader, a
            duplicate edge, a non-positive or non-finite weight, or followers with no directed path
            from any leader (Assumption 1; all of them are named).
    """
    followers, leaders = tuple(follower_names), tuple(leader_names)
    _check_names(followers, leaders)
    index = {name: k for k, name in enumerate(followers + leaders)}
    m = len(followers)
    adjacency = np.zeros((m, m + len(leaders)))
    for edge in edges:
        receiver, sender, weight = _parse_edge(edge)
        label = f"{receiver} {_ARROW} {sender}"
        for name in (receiver, sender):
            if name not in index:
                raise ConfigError(f"graph: edge '{label}' names unknown node {name!r}")
        if receiver == sender:
            raise ConfigError(f"graph: edge '{label}' is a self-loop")
        if receiver in leaders:
            raise ConfigError(
                f"graph: edge '{label}' goes into leader {receiver!r}; leaders have no neighbours"
            )
        i, j = index[receiver], index[sender]
        if adjacency[i, j] != 0.0:
            raise ConfigError(f"graph: duplicate edge '{label}'")
        adjacency[i, j] = weight
    return Graph(followers, leaders, adjacency)


def _default_names(n_followers: int, n_leaders: int) -> tuple[tuple[str, ...], tuple[str, ...]]:
    for label, n in (("n_followers", n_followers), ("n_leaders", n_leaders)):
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise ConfigError(f"graph: {label} must be an integer >= 1, got {n!r}")
    return (
        tuple(f"F{i + 1}" for i in range(n_followers)),
        tuple(f"L{i + 1}" for i in range(n_leaders)),
    )


def layered_graph(n_followers: int, n_leaders: int, rng: np.random.Generator, *, max_in_degree: int = 3,
                  window: int = 24) -> Graph:
    """A random sparse graph for large fleets: follower i hears 1 to ``max_in_degree`` earlier nodes.

    Follower i (0-based) draws its in-degree uniformly from 1 .. ``max_in_degree`` (at most the nodes available)
    and its senders without repetition from the leaders and the ``window`` followers just before it (a local
    neighbourhood when the followers are numbered along a grid). Every follower hears an earlier node, so by
    induction each has a directed path from a leader (Assumption 1); the graph has no cycle, and the containment
    weights are computed in O(edges) (the elimination has no fill-in beyond the leaders' columns). Weights are 1.

    Args:
        n_followers: M >= 1.
        n_leaders: L >= 1.
        rng: the random source.
        max_in_degree: the largest in-degree, >= 1.
        window: how many of the preceding followers a follower may hear, >= 1.

    Returns:
        The graph (names F1.., L1..).

    Raises:
        ConfigError: for counts, ``max_in_degree`` or ``window`` < 1.
    """
    followers, leaders = _default_names(n_followers, n_leaders)
    for label, v in (("max_in_degree", max_in_degree), ("window", window)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
            raise ConfigError(f"graph: {label} must be an integer >= 1, got {v!r}")
    m = n_followers
    adjacency = np.zeros((m, m + n_leaders))
    lead = np.arange(m, m + n_leaders)
    for i in range(m):
        pool = np.concatenate([lead, np.arange(max(0, i - window), i)])
        k = int(rng.integers(1, min(max_in_degree, pool.size) + 1))
        adjacency[i, rng.choice(pool, size=k, replace=False)] = 1.0
    return Graph(followers, leaders, adjacency)
