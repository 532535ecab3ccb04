"""The planar maths every part shares: the rotation R(psi) of eq. (3), the yaw wrap, and the neighbour sums of
eqs. (58) and (60') over an edge list.

Pure numpy, no state: the plant (through :mod:`auv_mujoco.frames`), the laws and the recorder all take these
functions from here, so each is written once (the native core, auv_native.c, is the only other copy).

Edge lists are in CSR order: the edges of receiver 0 first, then those of receiver 1, ..., each receiver's in
node order (followers first, then leaders). The sums run over each receiver's edges one after the other, in
that order, from +0.0: the same additions, in the same order, as numpy's masked dense sum over the nodes (whose
extra terms are exact zeros) and as the C loop over its neighbour lists, so the three agree bit for bit.
"""

from __future__ import annotations

import numpy as np

__all__ = ["DOF", "body_to_world", "edge_rank", "edge_sum", "pose_error_terms", "world_to_body", "wrap_angle"]

DOF = 3
"""Degrees of freedom of a vehicle's planar state: eta = [x, y, psi], nu = [u, v, r], tau = [X, Y, N]
(AUV_DOF in auv_native.h)."""


def wrap_angle(angle_rad: np.ndarray | float) -> np.ndarray:
    """Wrap angles to (-pi, pi] [rad], elementwise, any shape."""
    a = np.asarray(angle_rad, dtype=float)
    w = np.mod(a + np.pi, 2.0 * np.pi) - np.pi  # [-pi, pi)
    return np.where(w == -np.pi, np.pi, w)


def body_to_world(psi_rad: np.ndarray, v_body: np.ndarray) -> np.ndarray:
    """R(psi) v, R = [[c, -s, 0], [s, c, 0], [0, 0, 1]] of eq. (3); psi (...,), v_body (..., 3) -> (..., 3)."""
    c, s = np.cos(psi_rad), np.sin(psi_rad)
    out = np.empty(np.shape(v_body))
    out[..., 0] = c * v_body[..., 0] - s * v_body[..., 1]
    out[..., 1] = s * v_body[..., 0] + c * v_body[..., 1]
    out[..., 2] = v_body[..., 2]
    return out


def world_to_body(psi_rad: np.ndarray, v_world: np.ndarray) -> np.ndarray:
    """R(psi)^T v; psi (...,), v_world (..., 3) -> (..., 3)."""
    c, s = np.cos(psi_rad), np.sin(psi_rad)
    out = np.empty(np.shape(v_world))
    out[..., 0] = c * v_world[..., 0] + s * v_world[..., 1]
    out[..., 1] = -s * v_world[..., 0] + c * v_world[..., 1]
    out[..., 2] = v_world[..., 2]
    return out


def edge_rank(receiver: np.ndarray) -> np.ndarray:
    """(E,) each edge's place among its receiver's edges (0 for the first), for CSR-ordered ``receiver``."""
    receiver = np.asarray(receiver)
    return np.arange(len(receiver)) - np.searchsorted(receiver, receiver)


def edge_sum(receiver: np.ndarray, terms: np.ndarray, n_receivers: int, rank: np.ndarray | None = None
             ) -> np.ndarray:
    """sum over the edges e of each receiver i of terms[..., e, :], in edge order, from +0.0.

    Args:
        receiver: (E,) the receiver of each edge, in CSR order (non-decreasing).
        terms: (..., E, 3) one term per edge (leading axes: e.g. recorded samples).
        n_receivers: the number of receivers (rows of the result; one without edges sums to 0).
        rank: :func:`edge_rank` of ``receiver``, if the caller keeps it.

    Returns:
        (..., n_receivers, 3).
    """
    receiver = np.asarray(receiver)
    rank = edge_rank(receiver) if rank is None else rank
    out = np.zeros((*terms.shape[:-2], n_receivers, terms.shape[-1]))
    for r in range(int(rank.max()) + 1 if len(rank) else 0):  # the r-th edge of every receiver at once
        sel = rank == r
        out[..., receiver[sel], :] += terms[..., sel, :]
    return out


def pose_error_terms(eta_receiver: np.ndarray, eta_sender: np.ndarray, weight: np.ndarray) -> np.ndarray:
    """The terms a_ij (eta_i - eta_j) of eq. (58), yaw difference wrapped to (-pi, pi] first: (..., E, 3).

    Args:
        eta_receiver: (..., E, 3) the receiver's own pose on each edge.
        eta_sender: (..., E, 3) the pose it uses for the sender (its broadcast, or what it holds).
        weight: (E,) a_ij of each edge.
    """
    diff = eta_receiver - eta_sender
    diff[..., 2] = wrap_angle(diff[..., 2])
    return np.asarray(weight)[:, None] * diff
