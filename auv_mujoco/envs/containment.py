"""A `dm_env` learning environment over any scenario: an agent drives some followers, the rest keep their law.

The environment is dm_control's own :class:`dm_control.rl.control.Environment`, with

* :class:`~auv_mujoco.envs.fleet_physics.FleetPhysics`, a :class:`dm_control.mujoco.Physics` over the very ``MjData`` (and ``MjModel``) that
  the scenario's :class:`~auv_mujoco.loop.closed_loop.ClosedLoop` drives, and
* :class:`~auv_mujoco.envs.task.ContainmentTask`, a :class:`dm_control.rl.control.Task` that checks the action, hands it to the
  physics (``physics.set_control``), and computes observations, reward and termination from the physics.

So ``reset()`` is ``ClosedLoop.start()`` and one agent step is one or more ``ClosedLoop.step()`` calls: the
plant (eq. 3 by per-RK4-stage force injection), the leaders, the disturbances, the current, the other
followers' laws and the recorder are the code ``run`` uses, not a copy of it. With ``mode = "residual"`` and
a zero action an episode reproduces ``run`` of the same scenario and seed bit for bit (tests/test_env.py).

Why the Physics' ``step`` runs a ClosedLoop control step instead of ``mj_step``: the plant needs a Python
force callback at every RK4 stage (``mjcb_control``, installed around ``mj_step`` by ``Plant.step``), the
leaders' mocap poses, and the other followers' laws, disturbances and current between control periods.
``control.Environment`` calls ``task.before_step`` -> ``physics.step(n_sub_steps)`` -> ``task.after_step``;
a ``before_step`` that wrote a force into ``qfrc_applied`` followed by dm_control's stock ``Physics.step``
would hold that force over the step (zero-order hold of the *force*, first order in time, about 1e-3 m
after 20 s instead of 1e-12 m; docs/equations.md, MuJoCo as the integrator) and would skip the laws and disturbances.
So the task sets the action with ``physics.set_control`` and :meth:`FleetPhysics.step` runs
``n_sub_steps / substeps`` whole control periods of ``ClosedLoop.step`` (``n_sub_steps`` is dm_control's
count of physics timesteps per agent step, as for every dm_control task).

Cost, measured on the paper scenario (5 followers; 2-core VM, best of 12 blocks of 100 steps), per control
period and per agent step:

    | ClosedLoop body   | ``loop.step`` | ``FleetPhysics.step`` | ``env.step``, one   | ``env.step``, ten    |
    |                   | (one period)  | (one period)          | period per action   | periods per action   |
    |-------------------|---------------|-----------------------|---------------------|----------------------|
    | native (default)  | 23 us         | 33 us                 | 152 us              | 391 us               |
    | Python reference  | 283 us        | 304 us                | 436 us              | 4.44 ms              |

(The ``env.step`` columns were measured again after the environment's own scalar copy of the hull distance
was replaced by :func:`auv_mujoco.analysis.metrics.hull_distance`, which costs about 62 us instead of 10 us
on 5 points and 3 vertices; the same commit measured 85 us / 312 us before that change, on the same load.)
Per control period the environment adds about 8 us (ClosedLoop's ``tau_fn`` hook, the action and the effort
bookkeeping, a state snapshot to rewind a divergence), per agent step about 120 us (action check,
observation, reward with its hull distance, dm_control's TimeStep).

The Physics wraps ClosedLoop's own ``MjData`` (``wrapper.MjData(loop.plant.data)``) rather than compiling
``scene.xml`` a second time: both give the same model (``mj_saveModel`` bytes compared equal), but
wrapping needs no change to ``ClosedLoop`` and cannot drift from the plant it drives.

Who acts (scenario table ``[agent]``, :class:`~auv_mujoco.scenario.model.AgentSpec`): ``followers`` names the
C followers the agent drives (default: all M); ``mode = "direct"`` makes the action their body-frame thrust,
``mode = "residual"`` adds it to the configured law's command (PNDSC or NDSC). Every follower's law runs
every control period; for an agent follower its command is replaced (direct) or shifted (residual). The
law's internal adaptation keeps using its own command (``controllers`` have no input for the applied one),
so in residual mode PNDSC's predictor sees the residual as part of the unknown dynamics it learns.

Action (``action_spec()``: ``BoundedArray``, float64, shape (C, 3), row c = ``agent_followers[c]``):

    | index   | action                  | min                  | max                 | unit |
    |---------|-------------------------|----------------------|---------------------|------|
    | [c, 0]  | surge thrust tau_u      | -action_limit[0]     | action_limit[0]     | N    |
    | [c, 1]  | sway thrust tau_v       | -action_limit[1]     | action_limit[1]     | N    |
    | [c, 2]  | yaw moment tau_r        | -action_limit[2]     | action_limit[2]     | N m  |

Body frame (x forward, y starboard, yaw about down, eq. 3), held for ``action_period_s`` (default one
control period). Non-finite actions and actions of the wrong shape raise :class:`ActionError`; an action
beyond the limits raises it too unless ``out_of_bounds = "clip"``, which clips it. Nothing is stepped then.

Observation (``observation_spec()``: an ordered dict of float64 arrays; C agent followers, M followers,
L leaders; what follower ``agent_followers[c]`` measures and receives from the network, row c, with the
network entries of nodes it does not hear set to 0; world frame = north-east-yaw, yaw in rad):

    | key             | shape     | what                                               | frame  | unit       |
    |-----------------|-----------|----------------------------------------------------|--------|------------|
    | eta             | (C, 3)    | own pose [x, y, psi], psi in [-pi, pi]             | world  | m, m, rad  |
    | nu              | (C, 3)    | own velocity [u, v, r]                             | body   | m/s, rad/s |
    | follower_weight | (C, M)    | a_ij: weight of follower j's message (0: unheard)  | -      | 1          |
    | follower_eta    | (C, M, 3) | follower j's broadcast pose [x, y, psi]            | world  | m, m, rad  |
    | follower_nu     | (C, M, 3) | follower j's broadcast velocity [u, v, r]          | body j | m/s, rad/s |
    | leader_weight   | (C, L)    | a_il, weight of leader l (0: unheard)              | -      | 1          |
    | leader_phi      | (C, L, 3) | leader l's pose phi_l [x, y, psi]                  | world  | m, m, rad  |
    | leader_phi_dot  | (C, L, 3) | leader l's pose rate phi_dot_l                     | world  | m/s, rad/s |
    | t_s             | (1,)      | time since the start of the episode                | -      | s          |
    | target_eta      | (C, 3)    | containment target phi_d of eq. (8); only with     | world  | m, m, rad  |
    |                 |           | ``observe_target = true``                          |        |            |
    | reward_terms    | (4,)      | the last reward's terms in :data:`REWARD_TERMS`    | -      | reward     |
    |                 |           | order (zeros at the first step); not a measurement |        |            |

This is exactly :class:`controllers.messages.Messages` row by row (what a law receives). The observation
after a step is the state at its end, t_{k+q}, which the next action acts on.

Reward (``[agent.reward]``, :class:`~auv_mujoco.scenario.model.RewardSpec`), per agent step, from the state at its
end and the thrust applied during it; R = the agent's followers (``average_over = "agent"``) or all:

    reward = hull_distance * (-mean_{i in R} d_hull_i)                  [d_hull: planar distance to the
           + target_error  * (-mean_{i in R} ||p_i - p_d,i||)             leaders' convex hull, m, 0 inside]
           + effort        * (-mean_{i in R} mean_steps ||tau_i / action_limit||^2)   [applied thrust]
           + termination   * (-1 if the episode was terminated, else 0)

The four signed, weighted terms are ``observation["reward_terms"]`` (their float sum is the reward).
The effort is the thrust actually applied (the law's plus the residual in residual mode), averaged over the
control periods of the step that completed (a diverging one pays the termination penalty instead).
Targets phi_d are used by the reward but not observed unless allowed.

Episodes end (``StepType.LAST``) at the scenario's duration with discount 1 (a time limit), or terminate
with discount 0: on divergence (a ``DivergenceError`` of the loop: the physics is rewound to the state
before the failed control period, so the last observation is finite) or once a follower of R is farther
than ``terminate_distance_m`` from the leaders' hull. A terminated episode pays ``-termination`` once:
every other term is <= 0, so without it ending early would pay; make it larger than what the rest of an
episode can cost. ``episode_result()`` is the episode's recording as a
:class:`~auv_mujoco.loop.closed_loop.RunResult` (``compute_summary`` gives ``run``'s metrics for it).

Seeds: each ``reset()`` starts the scenario with ``env.seed`` (default: the scenario's
``simulation.seed``); set ``env.seed`` to change the disturbance and current streams of later episodes.

Sinks (``sinks=``, default none): each episode is then one run session, and the sinks ``run`` uses see it as a
run (:mod:`auv_mujoco.envs.episodes`): ``reset()`` starts them, their observers are fed after every control
period, and the episode's ``LAST`` step hands them ``episode_result()`` and its summary and closes them; an
episode cut short by ``reset()`` or ``close()`` is handed over then, with status "interrupted".
``finish_episode()`` hands it over at once (the PettingZoo adapter's last terminated agent). Without sinks
none of this is built and a step runs the same code.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import dm_env
import numpy as np
from dm_control.rl import control

from auv_mujoco.envs.actions import ActionError
from auv_mujoco.envs.episodes import EpisodeSinks, episodes_of
from auv_mujoco.envs.fleet_physics import FleetPhysics
from auv_mujoco.envs.rewards import REWARD_TERMS
from auv_mujoco.envs.task import ContainmentTask
from auv_mujoco.errors import ConfigError
from auv_mujoco.loop import budget
from auv_mujoco.loop.closed_loop import ClosedLoop, RunResult
from auv_mujoco.loop.run_once import Outcome, Sink
from auv_mujoco.scenario.model import AgentSpec, Scenario

__all__ = [  # ActionError, ContainmentTask, FleetPhysics and REWARD_TERMS are re-exported from their modules
    "REWARD_TERMS",
    "ActionError",
    "ContainmentEnv",
    "ContainmentTask",
    "FleetPhysics",
    "agent_spec",
    "make_env",
]


def _steps_per(period_s: float, base_s: float, what: str) -> int:
    ratio = period_s / base_s
    q = round(ratio)
    if q < 1 or abs(ratio - q) > 1e-9 * max(1.0, ratio):
        raise ConfigError(f"{what}: must be a whole multiple of {base_s} s, got {period_s}")
    return q



class ContainmentEnv(control.Environment):
    """The learning environment of a scenario (module docstring: action, observation, reward, episodes).

    Args:
        scenario: a Scenario, a scenario file or the name of a shipped scenario.
        agent: replaces the scenario's ``[agent]`` table.
        seed: the episodes' seed (default: the scenario's ``simulation.seed``).
        duration_s: the episode length (default: the scenario's ``simulation.duration_s``).
        sinks: what each episode is handed to, as ``run`` hands a run to its sinks: a sequence of sinks that
            see every episode, or a factory ``sinks(episode, scenario)`` of each episode's sinks
            (:mod:`auv_mujoco.envs.episodes`); default none.

    Raises:
        ConfigError: an agent follower that is not in the scenario, or an ``action_period_s`` that is not a
            whole multiple of the control period or does not divide the duration.
    """

    def __init__(
        self,
        scenario: Scenario | str | Path,
        *,
        agent: AgentSpec | None = None,
        seed: int | None = None,
        duration_s: float | None = None,
        sinks: Sequence[Sink] | EpisodeSinks | None = None,
    ) -> None:
        if not isinstance(scenario, Scenario):
            from auv_mujoco.scenario.load import load_scenario

            scenario = load_scenario(scenario)
        sc = scenario.with_overrides(duration_s=duration_s, seed=seed)
        if agent is not None:
            if not isinstance(agent, AgentSpec):
                raise ConfigError(f"agent: expected an AgentSpec, got {type(agent).__name__}")
            sc = dataclasses.replace(sc, agent=agent)
        names = sc.follower_names
        chosen = sc.agent.followers if sc.agent.followers is not None else names
        unknown = [n for n in chosen if n not in names]
        if unknown:
            raise ConfigError(
                f"agent.followers: unknown follower {unknown[0]!r} (followers: {', '.join(names)})"
            )
        rows = np.array([names.index(n) for n in chosen], dtype=int)
        sim = sc.simulation
        period = sc.agent.action_period_s if sc.agent.action_period_s is not None else sim.control_period_s
        per_action = _steps_per(period, sim.control_period_s, "agent.action_period_s")
        if sim.n_control_steps % per_action:
            raise ConfigError(
                f"agent.action_period_s: {period} s does not divide the duration {sim.duration_s} s "
                f"({sim.n_control_steps} control periods of {sim.control_period_s} s)"
            )
        budget.check_run(sc, what="an episode")  # before anything is allocated (exit 2 in the CLI)
        loop = ClosedLoop(sc)
        scale = np.array(sc.agent.action_limit) if sc.agent.reward.effort != 0.0 else None
        physics = FleetPhysics(loop, rows, sc.agent.mode, scale)
        task = ContainmentTask(sc, rows, loop.graph.adjacency, loop.graph.targets)
        # The task ends the episode at the duration (loop.done): no float step limit of dm_control's.
        super().__init__(physics, task, time_limit=float("inf"), n_sub_steps=per_action * sim.substeps)
        self._episodes = episodes_of(sinks)

    # ------------------------------------------------------------------------------------------------
    @property
    def scenario(self) -> Scenario:
        """The scenario of the present episode (with its seed)."""
        return self.physics.loop.scenario

    @property
    def agent_followers(self) -> tuple[str, ...]:
        """Names of the followers the agent drives, in the order of the action's rows."""
        return self.task.agent_followers

    @property
    def seed(self) -> int:
        """The scenario seed of the next ``reset()`` (disturbances and current)."""
        return self.physics.loop.scenario.simulation.seed

    @seed.setter
    def seed(self, value: int) -> None:
        loop = self.physics.loop
        # ClosedLoop.start() reads its scenario's seed; only that field changes.
        loop.scenario = loop.scenario.with_overrides(seed=value)
        self._reset_next_step = True

    def reset(self) -> dm_env.TimeStep:
        """Start an episode at t = 0 with ``self.seed`` (with sinks: finish the previous episode if it was cut
        short, and start this one's session)."""
        episodes = self._episodes
        if episodes is None:
            return super().reset()
        self._cut_episode("reset")
        self.physics.fed_step = None
        episodes.begin(self.physics.loop)
        ts = super().reset()  # ClosedLoop.start()
        self.physics.fed_step = episodes.fed_step()
        return ts

    def step(self, action: Any) -> dm_env.TimeStep:
        """One agent step (dm_env); with sinks, the episode's last step also hands the episode to them."""
        ts = super().step(action)
        if self._episodes is not None and ts.last():
            self.finish_episode()
        return ts

    def close(self) -> None:
        """Finish an episode that is still under way (with sinks: status "interrupted"), then close."""
        self._cut_episode("close")
        super().close()

    def finish_episode(self, status: str | None = None, error: str | None = None) -> Outcome | None:
        """Hand the present episode to its sinks now (what its end, ``reset`` and ``close`` do).

        Args:
            status: the result's status instead of ``episode_result()``'s (with ``error``), for a wrapper
                that ends the episode itself.

        Returns:
            What the sinks were given; None without sinks or once the episode was handed to them.
        """
        if self._episodes is None or not self._episodes.open:
            return None
        result = self.episode_result()
        if status is not None:
            result.status, result.error = status, error
        return self._episodes.end(result)

    def _cut_episode(self, by: str) -> None:
        if self._episodes is None or not self._episodes.open:
            return
        loop = self.physics.loop
        if loop.done or self.physics.divergence is not None or self.task.end_reason is not None:
            self.finish_episode()  # it had ended; its session is still open only if the last step raised
        else:
            self.finish_episode("interrupted", f"the episode was cut short by {by}() at t = {loop.k * loop.dt_s:.3f} s")

    def episode_result(self) -> RunResult:
        """The present episode's recording (valid until the next reset), as ``run`` returns it; its
        ``wall_time_s`` is that of the episode's control periods with sinks, 0 without (nothing is timed)."""
        reason = self.task.end_reason
        phys = self.physics
        if phys.divergence is not None:
            status = "diverged"
        elif reason is not None:
            status = "terminated"
        else:
            status = "ok"
        wall_s = 0.0 if self._episodes is None else self._episodes.wall_s
        return phys.loop.result(status=status, error=reason, wall_time_s=wall_s)


def make_env(
    scenario: Scenario | str | Path = "paper",
    *,
    seed: int | None = None,
    duration_s: float | None = None,
    sinks: Sequence[Sink] | EpisodeSinks | None = None,
    **agent: Any,
) -> ContainmentEnv:
    """A :class:`ContainmentEnv` with keys of the scenario's ``[agent]`` table overridden.

    Example: ``make_env("paper", duration_s=1.0, followers=("F2", "F4"), mode="residual")``.
    ``reward`` takes a RewardSpec or a dict of its fields; ``sinks`` as :class:`ContainmentEnv`'s.
    """
    if not isinstance(scenario, Scenario):
        from auv_mujoco.scenario.load import load_scenario

        scenario = load_scenario(scenario)
    return ContainmentEnv(scenario, agent=agent_spec(scenario.agent, **agent), seed=seed, duration_s=duration_s,
                          sinks=sinks)


def agent_spec(spec: AgentSpec, *, what: str = "make_env", **agent: Any) -> AgentSpec:
    """``spec`` with the given keys of the ``[agent]`` table replaced (``reward``: a RewardSpec or a dict of
    its fields; ``followers``: any sequence of names).

    Raises:
        ConfigError: a key that is not a field of AgentSpec (named, with ``what`` the caller's name).
    """
    if not agent:
        return spec
    fields = {f.name for f in dataclasses.fields(AgentSpec)}
    unknown = sorted(set(agent) - fields)
    if unknown:
        raise ConfigError(f"{what}: unknown agent option {unknown[0]!r} (known: {', '.join(sorted(fields))})")
    if isinstance(agent.get("reward"), dict):
        agent["reward"] = dataclasses.replace(spec.reward, **agent["reward"])
    if agent.get("followers") is not None:
        agent["followers"] = tuple(agent["followers"])
    return dataclasses.replace(spec, **agent)
