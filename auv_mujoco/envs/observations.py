"""What an agent follower observes: its own state and its network inbox (table: :mod:`auv_mujoco.envs.containment`).

Row c is what follower ``agent_followers[c]`` measures and receives, exactly
:class:`controllers.messages.Messages` row by row; the network entries of nodes it does not hear are 0.
"""

from __future__ import annotations

import collections
from collections.abc import Callable
from typing import Any

import numpy as np
from dm_env import specs

from auv_mujoco.envs.rewards import REWARD_TERMS

__all__ = ["Observations"]


class Observations:
    """Builds the observation dict and its spec for the agent's followers.

    Args:
        agent_rows: (C,) indices of the agent's followers.
        adjacency: (M, M+L) the network's weights a_ij (followers first, then leaders).
        targets: ``Graph.targets`` (leaders' poses (L, 3) -> targets (M, 3)), for ``target_eta``.
        observe_target: whether ``target_eta`` is observed.
        duration_s: the episode's length (bound of ``t_s``), s.
    """

    def __init__(
        self,
        agent_rows: np.ndarray,
        adjacency: np.ndarray,
        targets: Callable[[np.ndarray], np.ndarray],
        *,
        observe_target: bool,
        duration_s: float,
    ) -> None:
        self.rows = np.asarray(agent_rows, dtype=int)
        a = np.asarray(adjacency, dtype=float)[self.rows]
        m = np.asarray(adjacency).shape[0]  # (M, M+L)
        self.n_followers, self.n_leaders = m, a.shape[1] - m
        self._fw, self._lw = a[:, :m].copy(), a[:, m:].copy()
        self._fmask, self._lmask = (self._fw != 0.0)[..., None], (self._lw != 0.0)[..., None]
        self._targets = targets
        self.observe_target = observe_target
        self.duration_s = duration_s

    def make(
        self,
        eta: np.ndarray,
        nu: np.ndarray,
        phi: np.ndarray,
        phi_dot: np.ndarray,
        t_s: float,
        reward_terms: np.ndarray,
    ) -> collections.OrderedDict[str, np.ndarray]:
        """The observation from the fleet's (M, 3) poses and velocities, the leaders' (L, 3) poses and pose
        rates, the time (s) and the last reward's terms."""
        rows = self.rows
        obs: collections.OrderedDict[str, np.ndarray] = collections.OrderedDict()
        obs["eta"] = eta[rows]
        obs["nu"] = nu[rows]
        obs["follower_weight"] = self._fw.copy()
        obs["follower_eta"] = np.where(self._fmask, eta[None], 0.0)
        obs["follower_nu"] = np.where(self._fmask, nu[None], 0.0)
        obs["leader_weight"] = self._lw.copy()
        obs["leader_phi"] = np.where(self._lmask, phi[None], 0.0)
        obs["leader_phi_dot"] = np.where(self._lmask, phi_dot[None], 0.0)
        obs["t_s"] = np.array([t_s])
        if self.observe_target:
            obs["target_eta"] = self._targets(phi)[rows]
        obs["reward_terms"] = reward_terms.copy()
        return obs

    def spec(self) -> collections.OrderedDict[str, specs.Array]:
        """The dm_env spec of :meth:`make`'s dict."""
        c, m, n_l = len(self.rows), self._fw.shape[1], self.n_leaders
        inf, pi = np.inf, np.pi

        def bounded(name: str, shape: tuple[int, ...], lo: Any, hi: Any) -> specs.BoundedArray:
            return specs.BoundedArray(
                shape, np.float64, np.broadcast_to(lo, shape), np.broadcast_to(hi, shape), name=name
            )

        out: collections.OrderedDict[str, specs.Array] = collections.OrderedDict()
        out["eta"] = bounded("eta", (c, 3), [-inf, -inf, -pi], [inf, inf, pi])
        out["nu"] = specs.Array((c, 3), np.float64, name="nu")
        out["follower_weight"] = bounded("follower_weight", (c, m), 0.0, inf)
        out["follower_eta"] = specs.Array((c, m, 3), np.float64, name="follower_eta")
        out["follower_nu"] = specs.Array((c, m, 3), np.float64, name="follower_nu")
        out["leader_weight"] = bounded("leader_weight", (c, n_l), 0.0, inf)
        out["leader_phi"] = specs.Array((c, n_l, 3), np.float64, name="leader_phi")
        out["leader_phi_dot"] = specs.Array((c, n_l, 3), np.float64, name="leader_phi_dot")
        out["t_s"] = bounded("t_s", (1,), 0.0, self.duration_s * (1 + 1e-9))
        if self.observe_target:
            out["target_eta"] = bounded("target_eta", (c, 3), [-inf, -inf, -pi], [inf, inf, pi])
        out["reward_terms"] = bounded("reward_terms", (len(REWARD_TERMS),), -inf, 0.0)
        return out
