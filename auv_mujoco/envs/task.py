"""The environment's dm_control Task: checks the action, then observation, reward and termination.

The task holds no physics state: it reads the :class:`~auv_mujoco.envs.fleet_physics.FleetPhysics` after
each step (tables and reward formula: :mod:`auv_mujoco.envs.containment`).
"""

from __future__ import annotations

import collections
from typing import Any

import numpy as np
from dm_control.rl import control
from dm_env import specs

from auv_mujoco.analysis import metrics
from auv_mujoco.envs.actions import action_spec, check_action
from auv_mujoco.envs.fleet_physics import FleetPhysics
from auv_mujoco.envs.observations import Observations
from auv_mujoco.envs.rewards import REWARD_TERMS, hull_distance, reward_terms, termination_reason
from auv_mujoco.scenario.model import AgentSpec, Scenario

__all__ = ["ContainmentTask"]


class ContainmentTask(control.Task):
    """Checks actions, builds observations, reward and termination from the physics.

    Args:
        scenario: the scenario, with its ``agent`` table.
        agent_rows: (C,) indices of the agent's followers.
        adjacency: (M, M+L) the network's weights a_ij (followers first, then leaders).
        targets: ``Graph.targets`` (leaders' poses (L, 3) -> targets (M, 3)).
    """

    def __init__(
        self, scenario: Scenario, agent_rows: np.ndarray, adjacency: np.ndarray, targets: Any
    ) -> None:
        self._agent: AgentSpec = scenario.agent
        self._rows = np.asarray(agent_rows, dtype=int)
        self._names = tuple(scenario.follower_names[i] for i in self._rows)
        m = len(scenario.followers)
        self._reward_rows = self._rows if self._agent.reward.average_over == "agent" else np.arange(m)
        self._reward_names = tuple(scenario.follower_names[i] for i in self._reward_rows)
        self._targets = targets
        self._limit = np.array(self._agent.action_limit)
        duration_s = scenario.simulation.n_control_steps * scenario.simulation.control_period_s
        self._observations = Observations(self._rows, adjacency, targets,
                                          observe_target=self._agent.observe_target, duration_s=duration_s)
        self._terms = np.zeros(len(REWARD_TERMS))
        self._reason: str | None = None
        self._state: tuple[int, np.ndarray, np.ndarray] | None = None

    @property
    def agent_followers(self) -> tuple[str, ...]:
        return self._names

    @property
    def end_reason(self) -> str | None:
        """Why the episode was terminated early (None while it runs or when it reached its duration)."""
        return self._reason

    # dm_control's Task API --------------------------------------------------------------------------------
    def initialize_episode(self, physics: FleetPhysics) -> None:
        # the physics was reset (ClosedLoop.start) by control.Environment's reset_context
        self._terms = np.zeros(len(REWARD_TERMS))
        self._reason = None
        self._state = None

    def action_spec(self, physics: FleetPhysics) -> specs.BoundedArray:
        return action_spec(len(self._rows), self._limit)

    def before_step(self, action: Any, physics: FleetPhysics) -> None:
        physics.set_control(self.check_action(action))

    def check_action(self, action: Any) -> np.ndarray:
        """The action as a (C, 3) float64 array, clipped if the scenario says so
        (:func:`auv_mujoco.envs.actions.check_action`).

        Raises:
            ActionError: wrong shape, a non-finite entry, or beyond the limits with ``out_of_bounds =
                "error"``; the message names the follower, the axis and the limit.
        """
        return check_action(action, self._names, self._limit, self._agent.out_of_bounds)

    def after_step(self, physics: FleetPhysics) -> None:
        loop, agent = physics.loop, self._agent
        w = agent.reward
        eta, nu = loop.plant.state()
        self._state = (loop.k, eta, nu)  # get_observation, called next, reads the same state
        phi, _ = physics.leaders_now()
        rr = self._reward_rows
        # unused terms are not computed (they are exactly 0)
        need_hull = w.hull_distance != 0.0 or agent.terminate_distance_m is not None
        hull = hull_distance(eta[rr], phi) if need_hull else None
        self._reason = termination_reason(physics.divergence, hull, agent.terminate_distance_m,
                                          self._reward_names, loop.k * loop.dt_s)
        target = metrics.target_error(eta[rr], self._targets(phi)[rr]) if w.target_error != 0.0 else None
        effort = physics.mean_effort()[rr] if w.effort != 0.0 else None
        self._terms = reward_terms(w, hull, target, effort, self._reason is not None)

    def get_reward(self, physics: FleetPhysics) -> float:
        return float(self._terms.sum())

    def get_termination(self, physics: FleetPhysics) -> float | None:
        if self._reason is not None:
            return 0.0
        if physics.loop.done:
            return 1.0
        return None

    def get_observation(self, physics: FleetPhysics) -> collections.OrderedDict[str, np.ndarray]:
        loop = physics.loop
        cached, self._state = self._state, None
        eta, nu = cached[1:] if cached is not None and cached[0] == loop.k else loop.plant.state()
        phi, phi_dot = physics.leaders_now()
        return self._observations.make(eta, nu, phi, phi_dot, loop.k * loop.dt_s, self._terms)

    def observation_spec(self, physics: FleetPhysics) -> collections.OrderedDict[str, specs.Array]:
        return self._observations.spec()
