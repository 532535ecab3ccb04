"""What the followers receive from the network in one control step (Section 2, eqs. 58 and 60').

Nodes are numbered followers first (0..M-1) then leaders (M..M+L-1), as in the paper (followers
1..M, leaders M+1..N). Follower i may only use row i of the adjacency matrix and the broadcast data of
the nodes j with ``a_ij != 0``; the laws in :mod:`controllers.dsc` enforce this by masking, so even a
non-finite value broadcast by a non-neighbour cannot reach follower i's command.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controllers.planar import DOF

__all__ = ["HELD_SIZE", "HOLD_POLICIES", "MSG_ETA", "MSG_ETA_DOT", "MSG_ETA_DOT_SLICE", "MSG_ETA_SLICE",
           "MSG_NU", "MSG_NU_SLICE", "MSG_SENT", "MSG_SENT_SLICE", "MSG_SIZE", "MessageError", "Messages",
           "held_pose"]

MSG_ETA = 0
MSG_ETA_DOT = MSG_ETA + DOF
MSG_NU = MSG_ETA_DOT + DOF
MSG_SENT = MSG_NU + DOF
"""Offsets in a broadcast message: its pose eta (DOF), world-frame rate eta_dot (DOF), body velocity nu (DOF)
and the time it was sent, sent_s (1) (AUV_MSG_* in auv_native.h)."""
MSG_SIZE = MSG_SENT + 1
"""Doubles per broadcast message (a row of Channel.held, of the node table, of an inbox buffer)."""
MSG_ETA_SLICE = slice(MSG_ETA, MSG_ETA + DOF)
MSG_ETA_DOT_SLICE = slice(MSG_ETA_DOT, MSG_ETA_DOT + DOF)
MSG_NU_SLICE = slice(MSG_NU, MSG_NU + DOF)
MSG_SENT_SLICE = slice(MSG_SENT, MSG_SENT + 1)
"""The message's fields as slices (they tile it: one after the other, MSG_SIZE doubles in all). MSG_SENT_SLICE
keeps a column axis: ``h[:, MSG_SENT_SLICE]`` is (E, 1)."""
HELD_SIZE = MSG_ETA_DOT + DOF
"""Doubles per entry of :attr:`Messages.held`: a message's leading [eta, eta_dot], at MSG_ETA_SLICE and
MSG_ETA_DOT_SLICE as in the message."""

HOLD_POLICIES = ("zoh", "dead_reckoning")
"""How a receiver uses a neighbour's last message (the scenario's network.hold): :func:`held_pose`."""


def held_pose(eta: np.ndarray, eta_dot: np.ndarray, age_s: np.ndarray | float, hold: str) -> np.ndarray:
    """The pose a receiver uses for a held message: the one place the hold policy is written.

    Args:
        eta: (..., 3) the pose the message carries [m, m, rad] (world).
        eta_dot: (..., 3) the world-frame rate it carries [m/s, m/s, rad/s].
        age_s: the message's age t - sent_s [s], broadcastable against eta (e.g. (E, 1)).
        hold: "zoh" (the pose as sent: the paper's law) or "dead_reckoning" (moved on by the rate over the age,
            eta + eta_dot * age_s).

    Returns:
        eta itself for "zoh", a fresh array for "dead_reckoning".
    """
    if hold == "dead_reckoning":
        return eta + eta_dot * age_s
    if hold == "zoh":
        return eta
    raise MessageError(f"hold: expected one of {HOLD_POLICIES}, got {hold!r}")


class MessageError(ValueError):
    """A message array with the wrong shape or an unusable adjacency matrix; names the field."""


def _frozen_array(name: str, value: object, shape: tuple[int, ...]) -> np.ndarray:
    arr = np.array(value, dtype=float)  # copy: the caller may reuse its buffers
    if arr.shape != shape:
        raise MessageError(f"{name}: expected shape {shape}, got {arr.shape}")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class Messages:
    """What the followers receive in one control step. N = M + L nodes, followers first then leaders.

    Attributes:
        adjacency: (M, M+L) a_ij >= 0 (1 when follower i receives from node j, or a weight); a_ii = 0.
            Leaders have no in-neighbours, so their rows are not part of the matrix.
        follower_eta: (M, 3) poses [x, y, psi] broadcast by the followers (world frame north-east-yaw;
            m, m, rad).
        follower_nu: (M, 3) body-frame velocities [u, v, r] broadcast by the followers (m/s, m/s, rad/s).
        leader_phi: (L, 3) leader poses phi_l = [x, y, psi] (world frame; m, m, rad).
        leader_phi_dot: (L, 3) leader pose rates phi_dot_l (world frame; m/s, m/s, rad/s).

    The arrays are copied and made read-only. Only the adjacency matrix is required to be finite here;
    non-finite state values are left to the simulation loop's divergence check (and cannot leak to
    followers that are not their out-neighbours).

    Raises:
        MessageError: inconsistent shapes, a negative or non-finite weight, a non-zero diagonal.
    """

    adjacency: np.ndarray
    follower_eta: np.ndarray
    follower_nu: np.ndarray
    leader_phi: np.ndarray
    leader_phi_dot: np.ndarray
    held: np.ndarray | None = None
    """Optional (M, N, HELD_SIZE): what each receiver holds of each node, [eta, eta_dot] (a non-ideal network:
    every row its own, possibly old, copy); None: every receiver sees the nodes' current broadcasts above.
    Entries where a_ij = 0 are never used."""
    fleet: bool = True
    """True: the receivers are the followers themselves (row i = follower node i, a_ii = 0). False: the rows
    are receivers outside the node list (one follower's own inbox: its neighbours are the nodes)."""

    def __post_init__(self) -> None:
        eta = np.asarray(self.follower_eta)
        phi = np.asarray(self.leader_phi)
        if eta.ndim != 2 or eta.shape[1] != DOF:
            raise MessageError(f"messages.follower_eta: expected shape (M, {DOF}), got {eta.shape}")
        if phi.ndim != 2 or phi.shape[1] != DOF:
            raise MessageError(f"messages.leader_phi: expected shape (L, {DOF}), got {phi.shape}")
        m, n_leaders = eta.shape[0], phi.shape[0]
        if m < 1 and self.fleet:
            raise MessageError("messages.follower_eta: at least one follower is required")
        object.__setattr__(self, "follower_eta", _frozen_array("messages.follower_eta", eta, (m, DOF)))
        object.__setattr__(
            self, "follower_nu", _frozen_array("messages.follower_nu", self.follower_nu, (m, DOF))
        )
        object.__setattr__(self, "leader_phi", _frozen_array("messages.leader_phi", phi, (n_leaders, DOF)))
        object.__setattr__(
            self,
            "leader_phi_dot",
            _frozen_array("messages.leader_phi_dot", self.leader_phi_dot, (n_leaders, DOF)),
        )
        rows = m if self.fleet else int(np.shape(self.adjacency)[0]) if np.ndim(self.adjacency) == 2 else -1
        a = _frozen_array("messages.adjacency", self.adjacency, (rows, m + n_leaders))
        if not np.all(np.isfinite(a)):
            raise MessageError("messages.adjacency: weights must be finite")
        if np.any(a < 0.0):
            i, j = np.argwhere(a < 0.0)[0]
            raise MessageError(f"messages.adjacency: weights must be >= 0, got a[{i}, {j}] = {a[i, j]}")
        diag = np.diagonal(a[:, :m]) if self.fleet else np.zeros(0)
        if np.any(diag != 0.0):
            i = int(np.flatnonzero(diag)[0])
            raise MessageError(
                f"messages.adjacency: a_ii must be 0 (no self-loop), got a[{i}, {i}] = {diag[i]}"
            )
        object.__setattr__(self, "adjacency", a)
        if self.held is not None:
            object.__setattr__(self, "held", _frozen_array("messages.held", self.held,
                                                           (a.shape[0], a.shape[1], HELD_SIZE)))

    @property
    def n_followers(self) -> int:
        """The number of follower nodes (M in the fleet case)."""
        return int(self.follower_eta.shape[0])

    @property
    def n_receivers(self) -> int:
        """The number of receiving rows of the adjacency matrix (M in the fleet case)."""
        return int(self.adjacency.shape[0])

    @property
    def n_leaders(self) -> int:
        """L, the number of leaders."""
        return int(self.leader_phi.shape[0])
