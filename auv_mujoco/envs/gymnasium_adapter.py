"""The learning environment as a ``gymnasium.Env`` (optional extra: ``pip install auv-mujoco[gym]``).

:class:`GymContainmentEnv` wraps :class:`auv_mujoco.envs.containment.ContainmentEnv`, the dm_env environment, so both
step the same ClosedLoop; the action, observation and reward tables of :mod:`auv_mujoco.envs.containment` apply, with
these differences of form:

    | Gymnasium             | dm_env (auv_mujoco.envs.containment)                   | notes                            |
    |-----------------------|-------------------------------------------|----------------------------------|
    | action_space: Box     | action_spec(): BoundedArray (C, 3)        | physical units [N, N, N m];      |
    |                       |                                           | ``RescaleAction`` gives [-1, 1]  |
    | observation_space:    | observation_spec() without "reward_terms" | a Box per key, bounds from the   |
    | Dict of Box           |                                           | specs (unbounded: -inf..inf)     |
    | info["reward_terms"]  | observation["reward_terms"]               | name -> float; they sum to the   |
    |                       |                                           | reward                           |
    | terminated = True     | LAST with discount 0                      | divergence, terminate_distance_m |
    | truncated = True      | LAST with discount 1                      | the scenario's duration          |
    | info["t_s"], "status" | -                                         | time, s; "ok" or why it ended    |

Seeds: ``reset(seed=s)`` runs the episode with scenario seed ``s`` (``simulation.seed``: disturbances and
current) and seeds ``np_random``; a later ``reset()`` draws the next episode's scenario seed from
``np_random``, so a seeded sequence of episodes is reproducible. The very first ``reset()`` of an env never
seeded uses the scenario file's own seed (the episode ``run`` simulates). After an episode has ended,
``step`` raises until ``reset`` is called (no auto-reset).

Sinks: ``sinks=`` is the dm_env environment's (:mod:`auv_mujoco.envs.episodes`): an episode is one run session,
started by ``reset``, finished when it is terminated or truncated, or by the next ``reset`` or ``close()`` if
it was cut short (then with status "interrupted").

Registered as ``auv_mujoco/Containment-v0`` (``gymnasium.make(ENV_ID, scenario="paper", duration_s=5.0,
followers=("F2", "F4"), mode="residual")``: keyword arguments as :func:`auv_mujoco.envs.containment.make_env`).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
from dm_env import specs
from gymnasium import spaces

from auv_mujoco.envs.containment import REWARD_TERMS, ContainmentEnv, make_env
from auv_mujoco.envs.episodes import EpisodeSinks
from auv_mujoco.loop.run_once import Sink
from auv_mujoco.scenario.model import Scenario

__all__ = ["ENV_ID", "GymContainmentEnv", "register"]

ENV_ID = "auv_mujoco/Containment-v0"

_SEED_HIGH = 2**31 - 1


def _box(spec: specs.Array) -> spaces.Box:
    if isinstance(spec, specs.BoundedArray):
        low = np.broadcast_to(spec.minimum, spec.shape).astype(np.float64)
        high = np.broadcast_to(spec.maximum, spec.shape).astype(np.float64)
    else:
        low, high = np.full(spec.shape, -np.inf), np.full(spec.shape, np.inf)
    return spaces.Box(low=low, high=high, shape=spec.shape, dtype=np.float64)


class GymContainmentEnv(gymnasium.Env):
    """Gymnasium view of :class:`auv_mujoco.envs.containment.ContainmentEnv` (module docstring).

    Args:
        scenario: a Scenario, a scenario file or a shipped scenario's name.
        render_mode: only None (no rendering).
        seed: default scenario seed of the first unseeded reset (default: the scenario's).
        duration_s: episode length (default: the scenario's duration).
        sinks: what each episode is handed to (:mod:`auv_mujoco.envs.episodes`; default none).
        **agent: keys of the ``[agent]`` table to override (``followers``, ``mode``, ``action_limit``,
            ``out_of_bounds``, ``observe_target``, ``action_period_s``, ``terminate_distance_m``, ``reward``).
    """

    metadata = {"render_modes": []}  # noqa: RUF012 (Gymnasium's class attribute)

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
        self.dm_env: ContainmentEnv = make_env(scenario, seed=seed, duration_s=duration_s, sinks=sinks, **agent)
        self._file_seed = self.dm_env.seed
        self._seeded = False
        obs_spec = self.dm_env.observation_spec()
        self.observation_space = spaces.Dict({k: _box(s) for k, s in obs_spec.items() if k != "reward_terms"})
        self.action_space = _box(self.dm_env.action_spec())
        self._over = True

    @property
    def agent_followers(self) -> tuple[str, ...]:
        return self.dm_env.agent_followers

    def _split(self, observation: dict[str, np.ndarray]) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        obs = {k: np.array(v, dtype=np.float64) for k, v in observation.items() if k != "reward_terms"}
        terms = observation["reward_terms"]
        info: dict[str, Any] = {
            "reward_terms": {name: float(x) for name, x in zip(REWARD_TERMS, terms, strict=True)},
            "t_s": float(observation["t_s"][0]),
        }
        return obs, info

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Start an episode; ``seed`` becomes the scenario seed (module docstring). ``options`` is unused."""
        super().reset(seed=seed)
        if seed is not None:
            episode_seed = int(seed)
            self._seeded = True
        elif self._seeded:
            episode_seed = int(self.np_random.integers(0, _SEED_HIGH))
        else:
            episode_seed = self._file_seed
            self._seeded = True
        self.dm_env.seed = episode_seed
        ts = self.dm_env.reset()
        self._over = False
        obs, info = self._split(ts.observation)
        info["seed"] = episode_seed
        info["status"] = "ok"
        return obs, info

    def step(self, action: np.ndarray) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        """One agent step: (observation, reward, terminated, truncated, info)."""
        if self._over:
            raise RuntimeError("the episode is over (or was never started): call reset() before step()")
        ts = self.dm_env.step(action)
        obs, info = self._split(ts.observation)
        terminated = bool(ts.last() and ts.discount == 0.0)
        truncated = bool(ts.last() and not terminated)
        self._over = ts.last()
        reason = self.dm_env.task.end_reason
        info["status"] = ("terminated" if terminated else "time limit") if ts.last() else "ok"
        if reason is not None:
            info["reason"] = reason
        return obs, float(ts.reward), terminated, truncated, info

    def render(self) -> None:
        return None

    def close(self) -> None:
        self.dm_env.close()


def register() -> None:
    """Register :data:`ENV_ID` with Gymnasium (done on import; repeated calls are no-ops)."""
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(id=ENV_ID, entry_point="auv_mujoco.envs.gymnasium_adapter:GymContainmentEnv")


register()
