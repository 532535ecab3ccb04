"""The environment's dm_control Physics: a ClosedLoop's own MjData, stepped by whole control periods.

Why its ``step`` runs ``ClosedLoop.step`` instead of ``mj_step``: :mod:`auv_mujoco.envs.containment`.
"""

from __future__ import annotations

from collections.abc import Callable

import mujoco
import numpy as np
from dm_control.mujoco import Physics as MjPhysics
from dm_control.mujoco import wrapper

from auv_mujoco.errors import DivergenceError
from auv_mujoco.loop.closed_loop import ClosedLoop
from auv_mujoco.loop.stages import TauFn
from controllers.planar import DOF

__all__ = ["FleetPhysics"]

_STATE_SPEC = mujoco.mjtState.mjSTATE_INTEGRATION  # everything mj_step reads: enough to rewind a step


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
        self._action = np.zeros((len(self._rows), DOF))
        self._inv_scale = None if effort_scale is None else 1.0 / np.asarray(effort_scale, dtype=float)
        m = len(loop.scenario.followers)
        self._effort_sq = np.zeros((m, DOF))  # sum over the completed control periods of (tau / scale)^2
        self._pending = np.zeros((m, DOF))  # tau / scale of the control period under way
        self._has_pending = False
        self._n_ctrl = 0
        self.divergence: DivergenceError | None = None
        self.fed_step: Callable[[TauFn], None] | None = None
        """What runs a control period instead of ``loop.step`` when the episode has sinks
        (:class:`auv_mujoco.envs.episodes.FedStep`); None: ``loop.step`` itself."""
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
        control_step = loop.step if self.fed_step is None else self.fed_step
        with np.errstate(over="ignore"):  # (tau / scale)^2 may overflow only on the way to a divergence
            for _ in range(nstep // sub):
                if loop.done or self.divergence is not None:
                    break
                mujoco.mj_getState(m, d, self._saved, _STATE_SPEC)
                self._has_pending = False
                try:
                    control_step(self._apply)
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
            return loop.leaders_step(loop.k)
        phi, phi_dot = loop.leaders_at(np.array([loop.k * loop.dt_s]))
        return phi[0], phi_dot[0]
