"""The learning environment as a PettingZoo ``ParallelEnv``: one agent per follower, each seeing only its inbox.

Optional extra: ``pip install 'auv-mujoco[pettingzoo]'``; build it with
:func:`auv_mujoco.envs.make_parallel_env` (``make_parallel_env("paper", duration_s=5.0, mode="residual")``).

:class:`ContainmentParallelEnv` wraps :class:`auv_mujoco.envs.gymnasium_adapter.GymContainmentEnv` (itself the dm_env
:class:`auv_mujoco.envs.containment.ContainmentEnv`), so the three step the same ClosedLoop with the same
``[agent]`` table semantics: ``followers`` (default: all) become the agents (agent id = follower name),
``mode`` ("direct": the action is the thrust; "residual": it is added to the law's command), ``action_limit``,
``out_of_bounds``, ``action_period_s``, ``terminate_distance_m`` and ``[agent.reward]``; seeds as in the
Gymnasium adapter (``reset(seed=s)`` runs scenario seed s; a later unseeded reset draws the next one). With
``mode = "residual"`` and zero actions an episode is ``run`` of the scenario bit for bit (tests/test_pettingzoo.py).

What differs from the single-agent environments: the split per agent.

Action of agent i (``action_space(i)``: Box (3,), float64): its follower's body-frame thrust [tau_u N, tau_v N,
tau_r N m] within +-``action_limit``, held for ``action_period_s``. Every live agent acts at every step; an
agent that has ended is given zero (direct: it coasts without thrust; residual: its law alone drives it).

Observation of agent i (``observation_space(i)``: Dict of Box, float64; n_i = in-degree of follower i):
built by :func:`agent_observation` from follower i's own :class:`controllers.interface.Measurement` and its
inbox of :class:`controllers.interface.Message` (one per in-neighbour, followers first then leaders, in
scenario order), which a :class:`auv_mujoco.loop.fanout.Fanout` over the scenario's graph fills from the
loop's measured state at every step. Nothing else reaches it (the isolation test perturbs a non-neighbour
and finds the observation unchanged bit for bit):

    | key               | shape    | what                                                    | frame | unit       |
    |-------------------|----------|---------------------------------------------------------|-------|------------|
    | eta               | (3,)     | own pose [x, y, psi], psi in (-pi, pi]                  | world | m, m, rad  |
    | nu                | (3,)     | own velocity [u, v, r]                                  | body  | m/s, rad/s |
    | t_s               | (1,)     | time since the start of the episode                     | -     | s          |
    | z1                | (3,)     | own containment error, eq. (58), from the inbox alone:  | body  | m, m, rad  |
    |                   |          | R(psi)^T sum_j a_ij (eta - eta_j), yaw differences      |       |            |
    |                   |          | wrapped (the law's z1)                                  |       |            |
    | neighbour_eta     | (n_i, 3) | each in-neighbour's broadcast pose (a leader: phi_l)    | world | m, m, rad  |
    | neighbour_eta_dot | (n_i, 3) | its world-frame pose rate (R(psi_j) nu_j; phi_dot_l)    | world | m/s, rad/s |
    | neighbour_weight  | (n_i,)   | a_ij > 0, the edge weight                               | -     | 1          |
    | neighbour_leader  | (n_i,)   | 1 for a leader, 0 for a follower                        | -     | 1          |
    | neighbour_age_s   | (n_i,)   | t - sent_s, the message's age (0 on the ideal channel)  | -     | s          |

The reward's other terms (hull distance, target error) need every leader's pose, which an inbox does not hold,
so they are not observed. ``observe_target = true`` is refused for the same reason.

Reward of agent i, per step, ``[agent.reward]`` weights and the terms of :mod:`auv_mujoco.envs.rewards`: with
``average_over = "agent"`` from its own follower alone (its hull distance, target error and effort), with
``average_over = "all"`` the fleet means shared by every agent (a team reward); in both cases minus
``termination`` for the agent that is terminated at that step. ``infos[i]["reward_terms"]`` holds the four
terms by name (their float sum is the reward).

Episodes: every live agent is *truncated* at the scenario's duration; *terminated* on a divergence (all of
them: the physics is rewound to before the failed control period, so the last observations are finite) or
when its own follower is farther than ``terminate_distance_m`` from the leaders' hull (that agent alone; the
others go on). An ended agent leaves ``agents``; ``infos[i]`` says ``status`` ("ok", "terminated", "time
limit") and ``reason``. ``step`` after every agent has ended raises until ``reset``.

Sinks (``sinks=``, :mod:`auv_mujoco.envs.episodes`): an episode is one run session, started by ``reset`` and
finished when it is truncated or a divergence ends it, when its last agent is terminated (status
"terminated", the agents' reasons as the error) or, cut short, by the next ``reset`` or ``close()`` (status
"interrupted"). A factory ``sinks(episode, scenario)`` is given the scenario with this environment's
``[agent]`` table.

:meth:`ContainmentParallelEnv.state` is the global state (every pose and velocity, the leaders, the time) for
centralised critics (PettingZoo's ``state()``); it is no agent's observation.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from auv_mujoco.analysis import metrics
from auv_mujoco.envs.actions import ActionError
from auv_mujoco.envs.containment import agent_spec
from auv_mujoco.envs.episodes import EpisodeSinks
from auv_mujoco.envs.gymnasium_adapter import GymContainmentEnv
from auv_mujoco.envs.rewards import REWARD_TERMS, hull_distance, reward_terms, termination_reason
from auv_mujoco.errors import ConfigError
from auv_mujoco.loop.closed_loop import RunResult
from auv_mujoco.loop.fanout import Fanout
from auv_mujoco.loop.run_once import Sink
from auv_mujoco.scenario.model import AgentSpec, Scenario
from controllers.interface import Measurement, Message
from controllers.planar import DOF
from controllers.surface import containment_error

__all__ = ["OBSERVATION_KEYS", "ContainmentParallelEnv", "agent_observation"]

OBSERVATION_KEYS = ("eta", "nu", "t_s", "z1", "neighbour_eta", "neighbour_eta_dot", "neighbour_weight",
                    "neighbour_leader", "neighbour_age_s")
"""The keys of an agent's observation (table: module docstring)."""


def agent_observation(own: Measurement, inbox: Sequence[Message]) -> dict[str, np.ndarray]:
    """An agent's observation (keys :data:`OBSERVATION_KEYS`) from its own measurement and inbox alone (copies)."""
    n = len(inbox)
    eta = np.array(own.eta)
    t_s = own.t_s
    n_eta, n_rate = np.empty((n, DOF)), np.empty((n, DOF))
    weight, leader, age = np.empty(n), np.empty(n), np.empty(n)
    for j, msg in enumerate(inbox):
        n_eta[j], n_rate[j] = msg.eta, msg.eta_dot
        weight[j], leader[j], age[j] = msg.weight, float(msg.leader), t_s - msg.sent_s
    return {
        "eta": eta,
        "nu": np.array(own.nu),
        "t_s": np.array([t_s]),
        "z1": containment_error(own, inbox),
        "neighbour_eta": n_eta,
        "neighbour_eta_dot": n_rate,
        "neighbour_weight": weight,
        "neighbour_leader": leader,
        "neighbour_age_s": age,
    }


def _observation_space(n: int, duration_s: float) -> spaces.Dict:
    inf, pi = np.inf, np.pi

    def box(shape: tuple[int, ...], lo: Any = -inf, hi: Any = inf) -> spaces.Box:
        return spaces.Box(np.broadcast_to(np.asarray(lo, dtype=np.float64), shape).copy(),
                          np.broadcast_to(np.asarray(hi, dtype=np.float64), shape).copy(), shape, np.float64)

    return spaces.Dict({
        "eta": box((DOF,), [-inf, -inf, -pi], [inf, inf, pi]),
        "nu": box((DOF,)),
        "t_s": box((1,), 0.0, duration_s * (1 + 1e-9)),
        "z1": box((DOF,)),
        "neighbour_eta": box((n, DOF)),  # a leader's psi is not wrapped
        "neighbour_eta_dot": box((n, DOF)),
        "neighbour_weight": box((n,), 0.0, inf),
        "neighbour_leader": box((n,), 0.0, 1.0),
        "neighbour_age_s": box((n,), 0.0, inf),
    })


def _with_agent_table(sinks: EpisodeSinks, spec: AgentSpec) -> EpisodeSinks:
    """``sinks`` given each episode's scenario with this environment's own ``[agent]`` table ``spec`` (the wrapped
    environment runs a copy of it without the per-agent reward terms and termination)."""

    def with_table(episode: int, scenario: Scenario) -> Sequence[Sink]:
        return sinks(episode, dataclasses.replace(scenario, agent=spec))

    return with_table


class ContainmentParallelEnv(ParallelEnv):
    """PettingZoo view of a scenario: one agent per follower (module docstring: actions, observations, rewards).

    Args:
        scenario: a Scenario, a scenario file or a shipped scenario's name.
        render_mode: only None (no rendering).
        seed: scenario seed of the first unseeded reset (default: the scenario's ``simulation.seed``).
        duration_s: episode length (default: the scenario's duration).
        sinks: what each episode is handed to (module docstring; default none).
        **agent: keys of the ``[agent]`` table to override (``followers``, ``mode``, ``action_limit``,
            ``out_of_bounds``, ``action_period_s``, ``terminate_distance_m``, ``reward``).

    Raises:
        ConfigError: an unknown agent option or follower, ``observe_target = true``, a bad action period.
    """

    metadata = {"name": "auv_mujoco_containment_v0", "render_modes": [], "is_parallelizable": True}  # noqa: RUF012

    def __init__(
        self,
        scenario: Scenario | str | Path = "paper",
        *,
        render_mode: str | None = None,
        seed: int | None = None,
        duration_s: float | None = None,
        sinks: Sequence[Sink] | EpisodeSinks | None = None,
        **agent: Any,
    ) -> None:
        if render_mode is not None:
            raise ValueError(f"render_mode {render_mode!r}: this environment does not render (use None)")
        self.render_mode = None
        if not isinstance(scenario, Scenario):
            from auv_mujoco.scenario.load import load_scenario

            scenario = load_scenario(scenario)
        spec = agent_spec(scenario.agent, what="make_parallel_env", **agent)
        if spec.observe_target:
            raise ConfigError(
                "agent.observe_target: not available to the multi-agent environment, whose agents observe only "
                "their own measurement and inbox (the target phi_d of eq. 8 depends on every leader)"
            )
        self._spec = spec
        # The wrapped environment ends episodes only at the duration or on a divergence and computes no
        # reward of its own but the effort (which makes its physics accumulate the applied thrust): the
        # terms and the distance termination are per agent, here.
        inner = dataclasses.replace(spec, terminate_distance_m=None, reward=dataclasses.replace(
            spec.reward, hull_distance=0.0, target_error=0.0))
        if callable(sinks):
            sinks = _with_agent_table(sinks, spec)
        self._env = GymContainmentEnv(scenario, seed=seed, duration_s=duration_s, sinks=sinks,
                                      **{f.name: getattr(inner, f.name) for f in dataclasses.fields(AgentSpec)})
        self._reasons: list[str] = []
        self._physics = self._env.dm_env.physics
        loop = self._physics.loop
        names = loop.scenario.follower_names
        self.possible_agents: list[str] = list(self._env.agent_followers)
        self.agents: list[str] = []
        self._row = {a: names.index(a) for a in self.possible_agents}
        ch = loop.channel  # a non-ideal network: the inboxes are the channel's held messages (per CSR edge)
        self._fanout = Fanout(loop.graph) if ch is None else Fanout(loop.graph, edges=(ch.receiver, ch.sender,
                                                                                       ch.weight))
        duration = loop.n_steps * loop.dt_s
        self.observation_spaces = {
            a: _observation_space(len(self._fanout.inbox[self._row[a]]), duration) for a in self.possible_agents
        }
        limit = np.array(spec.action_limit, dtype=np.float64)
        self._limit = limit
        self.action_spaces = {a: spaces.Box(-limit, limit, (DOF,), np.float64) for a in self.possible_agents}
        m, n_l = len(names), len(loop.scenario.leaders)
        self.state_space = spaces.Box(-np.inf, np.inf, (2 * DOF * (m + n_l) + 1,), np.float64)
        self._action = np.zeros((len(self.possible_agents), DOF))

    # PettingZoo's API -------------------------------------------------------------------------------------
    def observation_space(self, agent: str) -> spaces.Dict:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Box:
        return self.action_spaces[agent]

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, dict[str, np.ndarray]], dict[str, dict[str, Any]]]:
        """Start an episode at t = 0; ``seed`` becomes the scenario seed (module docstring). ``options`` is unused."""
        _, info = self._env.reset(seed=seed)
        self.agents = list(self.possible_agents)
        self._reasons = []
        self._refresh()
        obs = {a: self._observation(a) for a in self.agents}
        infos = {a: {"seed": info["seed"], "t_s": 0.0, "status": "ok"} for a in self.agents}
        return obs, infos

    def step(self, actions: Mapping[str, Any]) -> tuple[
        dict[str, dict[str, np.ndarray]], dict[str, float], dict[str, bool], dict[str, bool], dict[str, dict[str, Any]]
    ]:
        """One step of every live agent: (observations, rewards, terminations, truncations, infos) by agent.

        Raises:
            ActionError: an unknown agent, a live agent without an action, or an action of the wrong shape,
                not finite or beyond the limits (``out_of_bounds = "error"``); nothing is stepped then.
            RuntimeError: every agent has ended (or reset() was never called).
        """
        if not self.agents:
            raise RuntimeError("every agent has ended (or the episode was never started): call reset() before step()")
        self._env.step(self._stack(actions))
        loop, phys, spec = self._physics.loop, self._physics, self._spec
        t_s = loop.k * loop.dt_s
        eta, _, phi, _ = self._refresh()
        w = spec.reward
        need_hull = w.hull_distance != 0.0 or spec.terminate_distance_m is not None
        hull = hull_distance(eta, phi) if need_hull else None  # (M,) per follower
        target = metrics.target_error(eta, loop.graph.targets(phi)) if w.target_error != 0.0 else None
        effort = phys.mean_effort() if w.effort != 0.0 else None
        team = w.average_over == "all"
        over = loop.done and phys.divergence is None
        obs, rewards, terminated, truncated, infos = {}, {}, {}, {}, {}
        for a in self.agents:
            i = self._row[a]
            own = slice(i, i + 1)
            reason = termination_reason(phys.divergence, None if hull is None else hull[own],
                                        spec.terminate_distance_m, (a,), t_s)
            ended = reason is not None

            def part(x: np.ndarray | None, own: slice = own) -> np.ndarray | None:
                return x if x is None or team else x[own]

            terms = reward_terms(w, part(hull), part(target), part(effort), ended)
            obs[a] = self._observation(a)
            rewards[a] = float(terms.sum())
            terminated[a], truncated[a] = ended, over and not ended
            info: dict[str, Any] = {
                "t_s": t_s,
                "reward_terms": {name: float(x) for name, x in zip(REWARD_TERMS, terms, strict=True)},
                "status": "terminated" if ended else ("time limit" if over else "ok"),
            }
            if reason is not None:
                info["reason"] = reason
                self._reasons.append(reason)
            infos[a] = info
        self.agents = [a for a in self.agents if not (terminated[a] or truncated[a])]
        if not self.agents:  # the sinks' episode ends with the last agent (a no-op once the dm_env's ended it)
            self._env.dm_env.finish_episode("terminated", "; ".join(self._reasons))
        return obs, rewards, terminated, truncated, infos

    def observe(self, agent: str) -> dict[str, np.ndarray]:
        """Agent ``agent``'s observation of the present state, measured again through the Fanout."""
        self._refresh()
        return self._observation(agent)

    def state(self) -> np.ndarray:
        """The global state, for centralised critics only (no agent observes it): every follower's eta (M, 3)
        and nu (M, 3), the leaders' phi (L, 3) and phi_dot (L, 3), raveled, then t [s]."""
        loop = self._physics.loop
        eta, nu = loop.plant.state()
        phi, phi_dot = self._physics.leaders_now()
        return np.concatenate([eta.ravel(), nu.ravel(), np.ravel(phi), np.ravel(phi_dot), [loop.k * loop.dt_s]])

    def render(self) -> None:
        return None

    def close(self) -> None:
        self._env.close()

    # -----------------------------------------------------------------------------------------------------
    @property
    def scenario(self) -> Scenario:
        """The scenario of the present episode (with its seed)."""
        return self._env.dm_env.scenario

    def episode_result(self) -> RunResult:
        """The present episode's recording (valid until the next reset), as ``run`` returns it."""
        return self._env.dm_env.episode_result()

    def _refresh(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Fill the Fanout from the loop's measured state and the leaders at the present step; returns them."""
        loop = self._physics.loop
        eta, nu = loop.plant.state()
        phi, phi_dot = self._physics.leaders_now()
        ch = loop.channel
        if ch is None:
            self._fanout.update(loop.k * loop.dt_s, eta, nu, phi, phi_dot)
        else:  # what has arrived by the last control step (the channel's state, as the laws see it)
            self._fanout.update_own(loop.k * loop.dt_s, eta, nu)
            self._fanout.load_held(ch.held, np.arange(ch.n_edges))
            self._fanout.set_weights(ch.weight)
        return eta, nu, phi, phi_dot

    def _observation(self, agent: str) -> dict[str, np.ndarray]:
        i = self._row[agent]
        return agent_observation(self._fanout.own[i], self._fanout.inbox[i])

    def _stack(self, actions: Mapping[str, Any]) -> np.ndarray:
        """The (C, 3) action of the wrapped environment (rows: possible_agents; ended agents: zero)."""
        if not isinstance(actions, Mapping):
            raise ActionError(f"actions: expected a dict agent -> action, got {type(actions).__name__}")
        unknown = [k for k in actions if k not in self._row]
        if unknown:
            raise ActionError(f"actions: unknown agent {unknown[0]!r} (agents: {', '.join(self.possible_agents)})")
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ActionError(f"actions: no action for {missing[0]} (every live agent acts at every step)")
        out = self._action
        out[:] = 0.0
        for c, a in enumerate(self.possible_agents):
            if a not in self.agents:
                continue
            act = np.asarray(actions[a])
            if act.shape != (DOF,) or act.dtype.kind not in "biuf":
                raise ActionError(f"action for {a}: expected 3 real numbers [tau_u N, tau_v N, tau_r N m], got "
                                  f"shape {act.shape} of {act.dtype}")
            out[c] = act
        # finite, within the limits (or clipped): the wrapped environment's check, which names the follower
        return out.copy()
