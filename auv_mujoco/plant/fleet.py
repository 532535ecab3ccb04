"""The simulated plant: MuJoCo integrates eq. (3) with Table 1 exactly, by analytic force injection.

MuJoCo's body has an isotropic mass m_mj and yaw inertia I_mj, while eq. (3) has the anisotropic
M = diag(m11, m22, m33). At every evaluation of the dynamics (each of RK4's four stages) the force callback

1. reads the stage state (eta, eta_dot) and forms nu = R(psi)^T eta_dot,
2. computes the acceleration of eq. (3): nu_dot = M^-1 (tau - tau_w - C(nu) nu - D(nu) nu),
3. applies the wrench that gives MuJoCo's rigid body exactly that motion, as a world-frame force at the centre
   of mass and a yaw torque in ``xfrc_applied`` of the hull body:
   F_world = m_mj R(psi) (nu_dot + S(r) nu) and N = I_mj r_dot,
   with S(r) nu = [-r v, r u, 0] (the world-frame acceleration of a body moving with nu).

The scene gives MuJoCo's body the rigid-body mass and inertia (``rigid_mass_kg``, ``rigid_inertia_kgm2``), so
MuJoCo itself integrates M_RB nu_dot + C_RB(nu) nu, and that wrench is exactly "the rest" of eq. (3) in
Fossen's split: thrust - disturbance - (M_A nu_dot_r + C_A(nu_r) nu_r + D(nu_r) nu_r) with nu_dot_r =
nu_dot + S(r) nu_c (added-mass reaction, added-mass Coriolis, damping, current; docs/equations.md).
It is computed as m_mj (nu_dot + S(r) nu) with nu_dot from eq. (3), the same arithmetic as before the wrench
moved from ``qfrc_applied`` to ``xfrc_applied``: MuJoCo maps it onto the x, y, yaw dofs with Jacobian entries
of exactly 1 and 0 (the CoM is on the yaw axis), so the trajectories are bit for bit what they were.

So MuJoCo's trajectory *is* the solution of eq. (3), independent of m_mj (docs/equations.md; not the
previous-step-acceleration scheme, which is unstable when the added mass exceeds m_mj). tau and tau_w are
held over each call of `step` (zero-order hold, as a digital controller and a sampled disturbance are).

The callback is compiled C (`auv_mujoco.native`, the same operations in the same order, no Python per RK4
stage) unless AUV_MUJOCO_NATIVE=0 or the native core was not built; `Plant.reference_forces` below is the
reference it reproduces and the fallback.

The C callback reads the plant's input buffers (tau, tau_w, the current) through raw pointers, so the plant
exposes them as read-only views and writes them in place only (`set_inputs`, `set_current`).
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Iterator, Sequence

import mujoco
import numpy as np

from auv_mujoco import native
from auv_mujoco.errors import DivergenceError
from auv_mujoco.frames import DOF, body_to_world, world_to_body, wrap_angle
from auv_mujoco.plant.hydrodynamics import nu_dot
from auv_mujoco.plant.params import FleetParams, VehicleParams
from auv_mujoco.plant.scene import Scene
from auv_mujoco.plant.thrusters import ThrusterBank

_BAD_WARNINGS = (
    mujoco.mjtWarning.mjWARN_BADQACC,
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_BADQPOS,
)


class Plant:
    """M followers (eq. 3) and L kinematic leaders in MuJoCo.

    Args:
        scene: composed scene.
        params: true parameters per follower (M).
        data: an MjData of scene.model to drive (e.g. a dm_control Physics' data); a new one by default.
        control_period_s: the period over which `actuate` holds a thruster command (default: the physics
            timestep); matters only for vehicles with thrusters.
    """

    def __init__(self, scene: Scene, params: Sequence[VehicleParams], data: mujoco.MjData | None = None, *,
                 control_period_s: float | None = None) -> None:
        self.scene = scene
        self.model = scene.model
        self.data = mujoco.MjData(self.model) if data is None else data
        self.names = scene.follower_names
        self.n = len(self.names)
        self.fleet = FleetParams.stack(list(params))
        m = self.model
        hb = scene.hull_body
        if np.any(np.abs(m.body_ipos[hb]) > 0):
            raise ValueError("the AUV model must have its centre of mass on the yaw axis (body ipos = 0)")
        # MuJoCo's own rigid-body mass, read from the compiled model (so the injection is exact for any value)
        self._mj_mass = np.stack([m.body_mass[hb], m.body_mass[hb], m.body_inertia[hb, 2]], axis=1)
        # written in place only (set_inputs, set_current): the native callback reads these buffers
        self._tau = np.zeros((self.n, DOF))
        self._tau_w = np.zeros((self.n, DOF))
        self._current_buf = np.zeros(DOF)
        self._current_each = np.zeros((self.n, DOF))  # a field's V_c at each vehicle
        self._tau_view, self._tau_w_view = _read_only(self._tau), _read_only(self._tau_w)
        self._current_world: np.ndarray | None = None
        self._profile = False
        self._forces_s = 0.0
        d = self.data
        if scene.contiguous:
            q3, v3 = d.qpos.reshape(self.n, DOF), d.qvel.reshape(self.n, DOF)
            self._qpos3 = lambda: q3
            self._qvel3 = lambda: v3
        else:
            qa, da = scene.qpos_adr, scene.dof_adr
            self._qpos3 = lambda: d.qpos[qa]
            self._qvel3 = lambda: d.qvel[da]
        xf = d.xfrc_applied

        dofs = scene.dof_adr

        def write(f: np.ndarray) -> None:
            """World-frame force (x, y) at the CoM and yaw torque (z) of each hull: xfrc_applied[hull, [0, 1, 5]].
            A non-finite wrench goes to that vehicle's own dofs instead (qfrc_applied): MuJoCo maps xfrc_applied
            through J^T over every dof, and 0 * NaN would carry one vehicle's divergence to all of them."""
            xf[hb, 0] = f[:, 0]
            xf[hb, 1] = f[:, 1]
            xf[hb, 5] = f[:, 2]
            bad = ~np.isfinite(f).all(axis=1)
            if bad.any():
                for i in np.flatnonzero(bad):
                    xf[hb[i], [0, 1, 5]] = 0.0
                    d.qfrc_applied[dofs[i]] = f[i]

        self._write_qfrc = write
        thrusters = [p.thrusters for p in params]
        dt_ctrl = float(m.opt.timestep) if control_period_s is None else float(control_period_s)
        self._thrusters = ThrusterBank(thrusters, dt_ctrl) if any(thrusters) else None
        lib = native.library()
        self._native: native.PlantBinding | None = None
        if lib is not None:
            self._native = native.PlantBinding(
                lib, data=self.data, qpos_adr=scene.qpos_adr, dof_adr=scene.dof_adr, fleet=self.fleet,
                body=scene.hull_body, mj_mass=self._mj_mass, tau=self._tau, tau_w=self._tau_w, current=self._current_buf,
                current_each=self._current_each, thrusters=self._thrusters)
        self._callback = self._native.callback if self._native is not None else self.reference_forces

    @property
    def native(self) -> bool:
        """True when the forces are injected by the compiled callback."""
        return self._native is not None

    @property
    def native_binding(self) -> native.PlantBinding | None:
        """The C view of this plant (for the native loop), or None on the reference path."""
        return self._native

    @property
    def tau(self) -> np.ndarray:
        """(M, 3) body-frame thrust held over the present step (read-only; see set_inputs)."""
        return self._tau_view

    @property
    def tau_w(self) -> np.ndarray:
        """(M, 3) disturbance held over the present step (read-only; see set_inputs)."""
        return self._tau_w_view

    @property
    def current_world(self) -> np.ndarray | None:
        """The world-frame current V_c held until changed (read-only): (3,) the same for every vehicle, or (M, 3)
        each vehicle's (a spatial field); None for still water."""
        if self._current_world is None:
            return None
        return _read_only(self._current_buf if self._current_world.ndim == 1 else self._current_each)

    @property
    def mj_mass(self) -> np.ndarray:
        """(M, 3) MuJoCo's own rigid-body m, m, Izz of each follower, from the compiled model (read-only)."""
        return _read_only(self._mj_mass)

    @property
    def thrusters(self) -> ThrusterBank | None:
        """The followers' thrusters (None when no follower declares any: every command is applied as it is)."""
        return self._thrusters

    @property
    def n_thrusters(self) -> int:
        """Thrusters per follower as recorded (the largest count; 0 without thrusters)."""
        return 0 if self._thrusters is None else self._thrusters.n_max

    def actuate(self, tau_cmd: np.ndarray) -> np.ndarray:
        """The body-frame force (M, 3) the thrusters achieve over the next control period for the command
        tau_cmd (M, 3), advancing their state (docs/thrusters.md); tau_cmd itself without thrusters.

        The result is the bank's own buffer, overwritten by the next call: copy what you keep.
        """
        if self._thrusters is None:
            return tau_cmd
        return self._thrusters.step(tau_cmd)

    def set_inputs(self, tau: np.ndarray, tau_w: np.ndarray) -> None:
        """Hold tau (M, 3) body-frame thrust and tau_w (M, 3) disturbance from now on (copied in place)."""
        self._tau[:] = tau
        self._tau_w[:] = tau_w

    @property
    def profile(self) -> bool:
        """Time the force callback (see `forces_s`); off by default."""
        return self._profile

    @profile.setter
    def profile(self, on: bool) -> None:
        self._profile = bool(on)
        if self._native is not None:
            self._native.set_profile(self._profile)

    @property
    def forces_s(self) -> float:
        """Wall time spent computing the injected forces while `profile` was on, s."""
        return self._native.forces_s if self._native is not None else self._forces_s

    def reset_forces_timer(self) -> None:
        self._forces_s = 0.0
        if self._native is not None:
            self._native.reset_forces_timer()

    # ------------------------------------------------------------------ state
    @property
    def t_s(self) -> float:
        return float(self.data.time)

    @property
    def timestep_s(self) -> float:
        return float(self.model.opt.timestep)

    def reset(self, eta: np.ndarray, nu: np.ndarray, leader_eta: np.ndarray | None = None) -> None:
        """Set the initial state: eta (M, 3), nu (M, 3) body frame; leaders' poses (L, 3)."""
        mujoco.mj_resetData(self.model, self.data)
        eta = np.asarray(eta, dtype=float).reshape(self.n, DOF)
        nu = np.asarray(nu, dtype=float).reshape(self.n, DOF)
        self.data.qpos[self.scene.qpos_adr] = eta
        self.data.qvel[self.scene.dof_adr] = body_to_world(eta[:, 2], nu)
        if leader_eta is not None:
            self.set_leaders(leader_eta)
        if self._thrusters is not None:
            self._thrusters.reset()
        mujoco.mj_forward(self.model, self.data)

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """eta (M, 3) [x, y, psi] with psi wrapped to (-pi, pi], and nu (M, 3) body frame [u, v, r]."""
        q = np.array(self._qpos3(), dtype=float)
        nu = world_to_body(q[:, 2], np.asarray(self._qvel3()))
        q[:, 2] = wrap_angle(q[:, 2])
        return q, nu

    def position_xy(self) -> tuple[np.ndarray, np.ndarray]:
        """Copies of every follower's world position x (north) and y (east), m, (M,) each."""
        q = np.asarray(self._qpos3())
        return q[:, 0].copy(), q[:, 1].copy()

    def set_leaders(self, leader_eta: np.ndarray) -> None:
        """Pose the mocap leaders: leader_eta (L, 3) [x, y, psi]."""
        if len(self.scene.leader_mocap) == 0:
            return
        le = np.asarray(leader_eta, dtype=float).reshape(-1, DOF)
        idx = self.scene.leader_mocap
        self.data.mocap_pos[idx, 0] = le[:, 0]
        self.data.mocap_pos[idx, 1] = le[:, 1]
        self.data.mocap_pos[idx, 2] = 0.0
        half = 0.5 * le[:, 2]
        self.data.mocap_quat[idx] = np.stack([np.cos(half), 0 * half, 0 * half, np.sin(half)], axis=1)

    def leaders_pose(self) -> np.ndarray:
        """Leaders' poses as MuJoCo holds them (L, 3), from the bodies' world positions and orientations."""
        ids = [self.model.body(f"{n}/body").id for n in self.scene.leader_names]
        xpos = self.data.xpos[ids]
        xquat = self.data.xquat[ids]
        psi = 2.0 * np.arctan2(xquat[:, 3], xquat[:, 0])
        return np.stack([xpos[:, 0], xpos[:, 1], wrap_angle(psi)], axis=1)

    # ------------------------------------------------------------------ dynamics
    def acceleration(self, nu: np.ndarray, tau: np.ndarray, tau_w: np.ndarray) -> np.ndarray:
        """nu_dot of eq. (3) at the present heading and current, for the given nu (M, 3)."""
        psi = wrap_angle(np.asarray(self._qpos3())[:, 2])
        nu_c = None
        if self._current_world is not None:
            nu_c = world_to_body(psi, np.broadcast_to(self._current_world, nu.shape))
        return nu_dot(nu, tau, tau_w, self.fleet, nu_c)

    def current_body(self) -> np.ndarray | None:
        """The current in each follower's body frame, nu_c = R^T V_c (M, 3), or None without current."""
        if self._current_world is None:
            return None
        psi = np.asarray(self._qpos3())[:, 2]
        return world_to_body(psi, np.broadcast_to(self._current_world, (self.n, DOF)))

    def set_current(self, velocity_world: np.ndarray | None) -> None:
        """World-frame current V_c = [vx, vy, 0] (m/s): (3,) the same at every vehicle, or (M, 3) one row per
        vehicle; None for still water. Held until changed."""
        self._current_world = None if velocity_world is None else np.array(velocity_world, dtype=float)
        cw = self._current_world
        if cw is not None:
            if cw.shape not in ((DOF,), (self.n, DOF)):
                raise ValueError(f"set_current: expected shape ({DOF},) or ({self.n}, {DOF}), got {cw.shape}")
            (self._current_buf if cw.ndim == 1 else self._current_each)[:] = cw
            if cw.ndim == 2:  # the buffer itself: the C loop writes a field's next values there
                self._current_world = self._current_each
        if self._native is not None:
            self._native.set_current(0 if cw is None else cw.ndim)

    def step(self, tau: np.ndarray, tau_w: np.ndarray, nstep: int = 1) -> None:
        """Advance nstep physics steps with tau (M, 3) body-frame thrust and tau_w (M, 3) held constant.

        Raises:
            DivergenceError: a non-finite state or a MuJoCo warning (bad qacc/qvel/qpos).
        """
        self.set_inputs(tau, tau_w)
        t0 = self.t_s
        before = [self.data.warning[w].number for w in _BAD_WARNINGS]
        with self.callback_installed():
            mujoco.mj_step(self.model, self.data, nstep)
        warned = any(self.data.warning[w].number != b for w, b in zip(_BAD_WARNINGS, before, strict=True))
        q, v = self._qpos3(), self._qvel3()
        if warned or not (np.isfinite(q).all() and np.isfinite(v).all()):
            self.raise_diverged(t0, warned)

    @contextlib.contextmanager
    def callback_installed(self) -> Iterator[None]:
        """Install the force callback for this plant around a block of mj_step calls.

        On exit the ``mjcb_control`` that was installed before (``mujoco.get_mjcb_control()``, None if none) is
        put back, so a callback of the caller's own survives a plant step.
        """
        nat = self._native
        previous = nat.activate() if nat is not None else None
        previous_callback = mujoco.get_mjcb_control()
        mujoco.set_mjcb_control(self._callback)
        try:
            yield
        finally:
            mujoco.set_mjcb_control(previous_callback)
            if nat is not None:
                nat.restore(previous)

    def reference_forces(self, m: mujoco.MjModel, d: mujoco.MjData) -> None:  # noqa: ARG002
        """The reference mjcb_control callback: writes the exact eq. (3) wrench into xfrc_applied of every hull
        at the stage state (the native callback transcribes it)."""
        if self._profile:
            t0 = time.perf_counter()
            self._inject_forces()
            self._forces_s += time.perf_counter() - t0
        else:
            self._inject_forces()

    def _inject_forces(self) -> None:
        q, qd = self._qpos3(), self._qvel3()
        psi = q[:, 2]
        nu = world_to_body(psi, qd)
        cw = self._current_world
        nu_c = None if cw is None else world_to_body(psi, np.broadcast_to(cw, nu.shape))
        acc = nu_dot(nu, self._tau, self._tau_w, self.fleet, nu_c)
        acc[:, 0] -= nu[:, 2] * nu[:, 1]  # + S(r) nu
        acc[:, 1] += nu[:, 2] * nu[:, 0]
        f_world = body_to_world(psi, acc) * self._mj_mass
        self._write_qfrc(f_world)

    def raise_diverged(self, t0_s: float, warned: bool) -> None:
        """Raise the DivergenceError of a step that started at t0_s (s), naming the vehicle.

        Args:
            t0_s: simulated time at the start of the failed step.
            warned: MuJoCo raised a bad-qacc/qvel/qpos warning during it.
        """
        t0 = t0_s
        q, v = self._qpos3(), self._qvel3()
        bad = ~(np.isfinite(q).all(axis=1) & np.isfinite(v).all(axis=1))
        if not bad.any():
            bad = np.abs(v).max(axis=1) == np.abs(v).max()
        who = self.names[int(np.argmax(bad))]
        raise DivergenceError(
            f"simulation diverged at t = {t0:.3f} s: vehicle {who} has a non-finite or exploding state"
            + (" (MuJoCo warning)" if warned else ""),
            t_s=t0,
            vehicle=who,
        )


def _read_only(a: np.ndarray) -> np.ndarray:
    """A view of `a` that cannot be written through (the owner writes `a` in place)."""
    v = a.view()
    v.flags.writeable = False
    return v
