"""A `dm_env` learning environment over any scenario: an agent drives some followers, the rest keep their law.

The environment is dm_control's own :class:`dm_control.rl.control.Environment`, with

* :class:`FleetPhysics`, a :class:`dm_control.mujoco.Physics` over the very ``MjData`` (and ``MjModel``) that
  the scenario's :class:`~auv_mujoco.loop.closed_loop.ClosedLoop` drives, and
* :class:`ContainmentTask`, a :class:`dm_control.rl.control.Task` that checks the action, hands it to the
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
after 20 s instead of 1e-12 m, MUJOCO-RERUN-BRIEF.md section 3.4) and would skip the laws and disturbances.
So the task sets the action with ``physics.set_control`` and :meth:`FleetPhysics.step` runs
``n_sub_steps / substeps`` whole control periods of ``ClosedLoop.step`` (``n_sub_steps`` is dm_control's
count of physics timesteps per agent step, as for every dm_control task).

Cost, measured on the paper scenario (5 followers; 2-core VM, best of 12 blocks of 100 steps), per control
period and per agent step:

    | ClosedLoop body   | ``loop.step`` | ``FleetPhysics.step`` | ``env.step``, one   | ``env.step``, ten    |
    |                   | (one period)  | (one period)          | period per action   | periods per action   |
    |-------------------|---------------|-----------------------|---------------------|----------------------|
    | native (default)  | 23 us         | 33 us                 | 92 us               | 377 us (10 x 23.6)   |
    | Python reference  | 283 us        | 304 us                | 367 us              | 3.30 ms (10 x 291)   |

Per control period the environment adds about 8 us (ClosedLoop's ``tau_fn`` hook, the action and the effort
bookkeeping, a state snapshot to rewind a divergence), per agent step about 60 us (action check,
observation, reward, dm_control's TimeStep).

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
"""

from __future__ import annotations

import collections
import dataclasses
import itertools
import math
from pathlib import Path
from typing import Any

import dm_env
import mujoco
import numpy as np
from dm_control.mujoco import Physics as MjPhysics
from dm_control.mujoco import wrapper
from dm_control.rl import control
from dm_env import specs

from auv_mujoco.analysis import metrics
from auv_mujoco.errors import AuvMujocoError, ConfigError, DivergenceError
from auv_mujoco.scenario.model import AgentSpec, Scenario
from auv_mujoco.loop import budget
from auv_mujoco.loop.closed_loop import ClosedLoop, RunResult

__all__ = [
    "REWARD_TERMS",
    "ActionError",
    "ContainmentEnv",
    "ContainmentTask",
    "FleetPhysics",
    "make_env",
]

REWARD_TERMS = ("hull_distance", "target_error", "effort", "termination")
"""Order of ``observation["reward_terms"]``."""

_STATE_SPEC = mujoco.mjtState.mjSTATE_INTEGRATION  # everything mj_step reads: enough to rewind a step


class ActionError(AuvMujocoError, ValueError):
    """An action the environment refuses: wrong shape, not finite, or beyond the limits (``"error"``)."""


def _hull_distance_now(points: np.ndarray, vertices: np.ndarray) -> np.ndarray:
    """``metrics.hull_distance`` of one sample, (R, 2) points and (L, 2) vertices -> (R,) m, in scalar floats.

    The same arithmetic as :func:`auv_mujoco.analysis.metrics.hull_distance` (the fan-triangle inside test, then the
    nearest of the vertex-pair segments), so the same bits for finite input (tests/test_env.py compares them
    and the reward with the recorded ``hull_distance_m``), without its numpy overhead on a handful of points
    (80 us -> about 10 us for the paper's 5 followers and 3 leaders).
    """
    n_v, n_p = len(vertices), len(points)
    if n_p * n_v * n_v > 400:  # large fleets: the vectorised version is faster
        return metrics.hull_distance(points, vertices)
    vx, vy = vertices[:, 0].tolist(), vertices[:, 1].tolist()
    pairs = [(0, 0)] if n_v == 1 else list(itertools.combinations(range(n_v), 2))
    fan = list(itertools.combinations(range(1, n_v), 2)) if n_v > 1 else []
    out = np.zeros(n_p)
    ax, ay = vx[0], vy[0]
    for p, (px, py) in enumerate(points.tolist()):
        inside = False
        for j, k in fan:
            bx, by, kx, ky = vx[j], vy[j], vx[k], vy[k]
            c0 = (bx - ax) * (py - ay) - (by - ay) * (px - ax)
            c1 = (kx - bx) * (py - by) - (ky - by) * (px - bx)
            c2 = (ax - kx) * (py - ky) - (ay - ky) * (px - kx)
            same_side = (c0 >= 0.0 and c1 >= 0.0 and c2 >= 0.0) or (c0 <= 0.0 and c1 <= 0.0 and c2 <= 0.0)
            if same_side and (bx - ax) * (ky - ay) - (by - ay) * (kx - ax) != 0.0:  # non-zero area
                inside = True
                break
        if inside:
            continue  # 0
        d2 = math.inf
        for i, j in pairs:
            ex, ey = vx[j] - vx[i], vy[j] - vy[i]
            qx, qy = px - vx[i], py - vy[i]
            len2 = ex * ex + ey * ey
            s = (qx * ex + qy * ey) / len2 if len2 > 0.0 else 0.0
            if s < 0.0:
                s = 0.0
            elif s > 1.0:
                s = 1.0
            rx, ry = qx - s * ex, qy - s * ey
            d2 = min(d2, rx * rx + ry * ry)
        out[p] = math.sqrt(d2)
    return out


def _steps_per(period_s: float, base_s: float, what: str) -> int:
    ratio = period_s / base_s
    q = round(ratio)
    if q < 1 or abs(ratio - q) > 1e-9 * max(1.0, ratio):
        raise ConfigError(f"{what}: must be a whole multiple of {base_s} s, got {period_s}")
    return q


class FleetPhysics(MjPhysics):
    """A dm_control Physics over a ClosedLoop's own MjData whose ``step`` runs whole control periods.

    Args:
        loop: the instantiated scenario (its plant's MjData becomes this Physics' data).
        agent_rows: (C,) indices of the followers the agent drives.
        mode: "direct" (the action replaces the law's command) or "residual" (it is added).
        effort_scale: (3,) thrust per axis [N, N, N m]; the effort is ||tau / effort_scale||^2 (None: the
            effort is not needed and not accumulated).

    ``set_control(tau)`` takes the agent's (C, 3) body-frame thrust, already checked by the task.
    ``step(nstep)`` advances nstep physics timesteps, which must be whole control periods.
    """

    def __init__(
        self, loop: ClosedLoop, agent_rows: np.ndarray, mode: str, effort_scale: np.ndarray | None
    ) -> None:
        self._loop = loop
        self._rows = np.asarray(agent_rows, dtype=int)
        r = self._rows
        contiguous = len(r) > 0 and np.array_equal(r, np.arange(r[0], r[0] + len(r)))
        self._sel = slice(int(r[0]), int(r[0]) + len(r)) if contiguous else r  # a view is cheaper
        self._residual = mode == "residual"
        self._action = np.zeros((len(self._rows), 3))
        self._inv_scale = None if effort_scale is None else 1.0 / np.asarray(effort_scale, dtype=float)
        m = len(loop.scenario.followers)
        self._effort_sq = np.zeros((m, 3))  # sum over the completed control periods of (tau / scale)^2
        self._pending = np.zeros((m, 3))  # tau / scale of the control period under way
        self._has_pending = False
        self._n_ctrl = 0
        self.divergence: DivergenceError | None = None
        super().__init__(wrapper.MjData(loop.plant.data))
        self._saved = np.empty(mujoco.mj_stateSize(self.model.ptr, _STATE_SPEC))

    @property
    def loop(self) -> ClosedLoop:
        return self._loop

    # dm_control's Physics API ------------------------------------------------------------------------
    def set_control(self, control: np.ndarray) -> None:
        self._action[:] = control

    def reset(self, keyframe_id: int | None = None) -> None:
        """Start the scenario again at t = 0 (``ClosedLoop.start``); keyframes do not apply."""
        if keyframe_id is not None:
            raise ValueError(
                "FleetPhysics.reset: keyframes are not used; the scenario sets the initial state"
            )
        self._loop.start()
        self._action[:] = 0.0
        self._effort_sq[:] = 0.0
        self._n_ctrl = 0
        self.divergence = None

    def after_reset(self) -> None:
        """Nothing: ``ClosedLoop.start`` already ran ``mj_forward`` on the initial state."""

    def step(self, nstep: int = 1) -> None:
        """Advance nstep physics timesteps = nstep / substeps control periods of ``ClosedLoop.step``.

        A DivergenceError does not propagate: the data is rewound to the state before the failed control
        period and kept in ``self.divergence`` (the task then terminates the episode).
        """
        loop = self._loop
        sub = loop.scenario.simulation.substeps
        if nstep % sub:
            raise ValueError(f"FleetPhysics.step: {nstep} timesteps are not whole control periods of {sub}")
        self._effort_sq[:] = 0.0
        self._n_ctrl = 0
        m, d = self.model.ptr, self.data.ptr
        sq, pending = self._effort_sq, self._pending
        with np.errstate(over="ignore"):  # (tau / scale)^2 may overflow only on the way to a divergence
            for _ in range(nstep // sub):
                if loop.done or self.divergence is not None:
                    break
                mujoco.mj_getState(m, d, self._saved, _STATE_SPEC)
                self._has_pending = False
                try:
                    loop.step(self._apply)
                except DivergenceError as e:
                    mujoco.mj_setState(m, d, self._saved, _STATE_SPEC)
                    mujoco.mj_forward(m, d)
                    self.divergence = e
                    break
                # the effort of the control periods that completed (a diverging one pays the termination)
                if self._has_pending:
                    np.multiply(pending, pending, out=pending)
                    np.add(sq, pending, out=sq)
                    self._n_ctrl += 1

    def _apply(self, tau_law: np.ndarray, eta: np.ndarray, nu: np.ndarray) -> np.ndarray:
        tau = np.array(tau_law, dtype=float)
        if self._residual:
            tau[self._sel] += self._action
        else:
            tau[self._sel] = self._action
        if self._inv_scale is not None:
            np.multiply(tau, self._inv_scale, out=self._pending)
            self._has_pending = True
        return tau

    def copy(self, share_model: bool = False) -> MjPhysics:
        raise NotImplementedError(
            "FleetPhysics shares its MjData with a ClosedLoop and cannot be copied; build another environment"
        )

    # what the task reads --------------------------------------------------------------------------------
    def mean_effort(self) -> np.ndarray:
        """(M,) mean of ||tau_i / effort_scale||^2 (tau applied) over the last step's completed periods."""
        return self._effort_sq.sum(axis=1) / max(self._n_ctrl, 1)

    def leaders_now(self) -> tuple[np.ndarray, np.ndarray]:
        """Leaders' poses and pose rates (L, 3) at the present control step (also after the last one)."""
        loop = self._loop
        if loop.k < loop.n_steps:
            return loop.phi_all[loop.k], loop.phi_dot_all[loop.k]
        phi, phi_dot = loop.leaders_at(np.array([loop.k * loop.dt_s]))
        return phi[0], phi_dot[0]


class ContainmentTask(control.Task):
    """Checks actions, builds observations, reward and termination (module docstring) from the physics.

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
        a = np.asarray(adjacency, dtype=float)[self._rows]
        self._fw, self._lw = a[:, :m].copy(), a[:, m:].copy()
        self._fmask, self._lmask = (self._fw != 0.0)[..., None], (self._lw != 0.0)[..., None]
        self._targets = targets
        self._limit = np.array(self._agent.action_limit)
        self._n_leaders = a.shape[1] - m
        self._duration_s = scenario.simulation.n_control_steps * scenario.simulation.control_period_s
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
        lim = np.broadcast_to(self._limit, (len(self._rows), 3))
        return specs.BoundedArray((len(self._rows), 3), np.float64, -lim, lim, name="tau")

    def before_step(self, action: Any, physics: FleetPhysics) -> None:
        physics.set_control(self.check_action(action))

    def check_action(self, action: Any) -> np.ndarray:
        """The action as a (C, 3) float64 array, clipped if the scenario says so.

        Raises:
            ActionError: wrong shape, a non-finite entry, or beyond the limits with ``out_of_bounds =
                "error"``; the message names the follower, the axis and the limit.
        """
        shape = (len(self._rows), 3)
        try:
            kind = np.asarray(action).dtype.kind
            if kind not in "biuf":  # complex would lose its imaginary part, objects may hold anything
                raise TypeError(f"its entries are {np.asarray(action).dtype}, not real numbers")
            a = np.array(action, dtype=np.float64)
        except (TypeError, ValueError) as e:
            raise ActionError(
                f"action: expected a numeric array of shape {shape}, got {type(action).__name__} ({e})"
            ) from None
        if a.shape != shape:
            raise ActionError(
                f"action: expected shape {shape} (one row [tau_u N, tau_v N, tau_r N m] per agent follower "
                f"{', '.join(self._names)}), got {a.shape}"
            )
        axes = ("surge tau_u", "sway tau_v", "yaw tau_r")
        units = ("N", "N", "N m")
        bad = ~np.isfinite(a)
        if bad.any():
            c, j = np.argwhere(bad)[0]
            raise ActionError(
                f"action for {self._names[c]}: {axes[j]} is {float(a[c, j])!r}, not a finite number"
            )
        over = np.abs(a) > self._limit
        if over.any():
            if self._agent.out_of_bounds == "clip":
                return np.clip(a, -self._limit, self._limit)
            c, j = np.argwhere(over)[0]
            raise ActionError(
                f"action for {self._names[c]}: {axes[j]} = {a[c, j]:.6g} {units[j]} is beyond the limit "
                f'+-{self._limit[j]:.6g} {units[j]} (agent.action_limit; agent.out_of_bounds = "clip" clips)'
            )
        return a

    def after_step(self, physics: FleetPhysics) -> None:
        loop, agent = physics.loop, self._agent
        w = agent.reward
        eta, nu = loop.plant.state()
        self._state = (loop.k, eta, nu)  # get_observation, called next, reads the same state
        phi, _ = physics.leaders_now()
        rr = self._reward_rows
        # unused terms are not computed (they are exactly 0)
        need_hull = w.hull_distance != 0.0 or agent.terminate_distance_m is not None
        hull = _hull_distance_now(eta[rr, :2], phi[:, :2]) if need_hull else None
        reason = None
        t = loop.k * loop.dt_s
        if physics.divergence is not None:
            reason = str(physics.divergence)
        elif agent.terminate_distance_m is not None and np.any(hull > agent.terminate_distance_m):
            i = int(np.argmax(hull))
            who = loop.scenario.follower_names[rr[i]]
            reason = (
                f"episode terminated at t = {t:.3f} s: {who} is {hull[i]:.3f} m from the leaders' hull "
                f"(agent.terminate_distance_m = {agent.terminate_distance_m})"
            )
        self._reason = reason
        terms = np.zeros(len(REWARD_TERMS))
        n = len(rr)  # x.sum() / n is np.mean(x)
        if w.hull_distance != 0.0:
            terms[0] = -w.hull_distance * float(hull.sum() / n)
        if w.target_error != 0.0:
            target = metrics.target_error(eta[rr], self._targets(phi)[rr])
            terms[1] = -w.target_error * float(target.sum() / n)
        if w.effort != 0.0:
            terms[2] = -w.effort * float(physics.mean_effort()[rr].sum() / n)
        if reason is not None:
            terms[3] = -w.termination
        self._terms = terms

    def get_reward(self, physics: FleetPhysics) -> float:
        return float(self._terms.sum())

    def get_termination(self, physics: FleetPhysics) -> float | None:
        if self._reason is not None:
            return 0.0
        if physics.loop.done:
            return 1.0
        return None

    def get_observation(self, physics: FleetPhysics) -> collections.OrderedDict[str, np.ndarray]:
        loop, rows = physics.loop, self._rows
        cached, self._state = self._state, None
        eta, nu = cached[1:] if cached is not None and cached[0] == loop.k else loop.plant.state()
        phi, phi_dot = physics.leaders_now()
        obs: collections.OrderedDict[str, np.ndarray] = collections.OrderedDict()
        obs["eta"] = eta[rows]
        obs["nu"] = nu[rows]
        obs["follower_weight"] = self._fw.copy()
        obs["follower_eta"] = np.where(self._fmask, eta[None], 0.0)
        obs["follower_nu"] = np.where(self._fmask, nu[None], 0.0)
        obs["leader_weight"] = self._lw.copy()
        obs["leader_phi"] = np.where(self._lmask, phi[None], 0.0)
        obs["leader_phi_dot"] = np.where(self._lmask, phi_dot[None], 0.0)
        obs["t_s"] = np.array([loop.k * loop.dt_s])
        if self._agent.observe_target:
            obs["target_eta"] = self._targets(phi)[rows]
        obs["reward_terms"] = self._terms.copy()
        return obs

    def observation_spec(self, physics: FleetPhysics) -> collections.OrderedDict[str, specs.Array]:
        c, m, n_l = len(self._rows), self._fw.shape[1], self._n_leaders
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
        out["t_s"] = bounded("t_s", (1,), 0.0, self._duration_s * (1 + 1e-9))
        if self._agent.observe_target:
            out["target_eta"] = bounded("target_eta", (c, 3), [-inf, -inf, -pi], [inf, inf, pi])
        out["reward_terms"] = bounded("reward_terms", (len(REWARD_TERMS),), -inf, 0.0)
        return out


class ContainmentEnv(control.Environment):
    """The learning environment of a scenario (module docstring: action, observation, reward, episodes).

    Args:
        scenario: a Scenario, a scenario file or the name of a shipped scenario.
        agent: replaces the scenario's ``[agent]`` table.
        seed: the episodes' seed (default: the scenario's ``simulation.seed``).
        duration_s: the episode length (default: the scenario's ``simulation.duration_s``).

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
    ) -> None:
        if not isinstance(scenario, Scenario):
            from auv_mujoco.scenario.io import load_scenario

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
        """Start an episode at t = 0 with ``self.seed``."""
        return super().reset()

    def episode_result(self) -> RunResult:
        """The present episode's recording (valid until the next reset), as ``run`` returns it."""
        reason = self.task.end_reason
        phys = self.physics
        if phys.divergence is not None:
            status = "diverged"
        elif reason is not None:
            status = "terminated"
        else:
            status = "ok"
        return phys.loop.result(status=status, error=reason)


def make_env(
    scenario: Scenario | str | Path = "paper",
    *,
    seed: int | None = None,
    duration_s: float | None = None,
    **agent: Any,
) -> ContainmentEnv:
    """A :class:`ContainmentEnv` with keys of the scenario's ``[agent]`` table overridden.

    Example: ``make_env("paper", duration_s=1.0, followers=("F2", "F4"), mode="residual")``.
    ``reward`` takes a RewardSpec or a dict of its fields.
    """
    if not isinstance(scenario, Scenario):
        from auv_mujoco.scenario.io import load_scenario

        scenario = load_scenario(scenario)
    spec = scenario.agent
    if agent:
        fields = {f.name for f in dataclasses.fields(AgentSpec)}
        unknown = sorted(set(agent) - fields)
        if unknown:
            raise ConfigError(
                f"make_env: unknown agent option {unknown[0]!r} (known: {', '.join(sorted(fields))})"
            )
        if isinstance(agent.get("reward"), dict):
            agent["reward"] = dataclasses.replace(spec.reward, **agent["reward"])
        if agent.get("followers") is not None:
            agent["followers"] = tuple(agent["followers"])
        spec = dataclasses.replace(spec, **agent)
    return ContainmentEnv(scenario, agent=spec, seed=seed, duration_s=duration_s)
