"""The closed loop: leaders move, followers measure and exchange, controllers compute tau, the plant steps.

This module only wires the parts (DESIGN.md); it knows no file format, no plotting and no Rerun.

Two implementations of the same loop body, bit for bit (tests/test_native.py):

* the reference, in Python: `ClosedLoop._step_python` with the numpy controller and `Plant.step`;
* the native one (`auv_mujoco.native`): the same body in C. `step()` makes one C call per control step (two
  with a ``tau_fn`` hook, which acts between the law and the plant); `run()` makes one C call per block of
  control steps, with the disturbances of the block drawn beforehand from the same generators.

The native loop is used when the library is available and the controller is a PNDSC/NDSC it implements
(AUV_MUJOCO_NATIVE=0 selects the reference; AUV_MUJOCO_NATIVE=forces keeps only the native force callback).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from auv_mujoco import native
from auv_mujoco.errors import ConfigError, DivergenceError
from auv_mujoco.loop import budget
from auv_mujoco.loop.recorder import Recorder, derived_signals
from auv_mujoco.plant.fleet import Plant
from auv_mujoco.plant.hydrodynamics import unknown_dynamics
from auv_mujoco.plant.scene import build_scene
from auv_mujoco.scenario.model import Scenario
from auv_mujoco.world.currents import Current
from auv_mujoco.world.disturbances import GaussMarkov
from auv_mujoco.world.graph import Graph, build_graph
from auv_mujoco.world.leaders import evaluate_all
from controllers import make_controller
from controllers.gains import GainError
from controllers.messages import Messages

TIMING_KEYS = ("controller", "recording", "plant", "forces", "disturbances", "loop")
"""RunResult.timings_s: wall time (s) spent in the leaders + measurement + law ("controller"), the recorder
("recording"), the plant step including the force callback ("plant"), the force callback alone ("forces",
a part of "plant"; measured only when ClosedLoop.profile is on, else 0), drawing the disturbances and the
current ("disturbances"), and the rest of the loop ("loop": Python overhead, progress and observers)."""

_BLOCK_MIN, _BLOCK_MAX, _BLOCK_WALL_S = 16, 4096, 0.05
"""run(): control steps per native call, adapted so that one call takes about _BLOCK_WALL_S of wall time."""

OBSERVER_PIECES = 16
"""run(): observers are updated at least this many times over a run, however fast it goes."""

Progress = Callable[[int, int, float], None]
"""progress(step, n_steps, wall_elapsed_s), called about every 0.2 s of wall time."""


class Observer(Protocol):
    """A sink fed while the run goes on (e.g. a live Rerun stream), without the loop knowing what it does.

    update() is called about every `interval_s` of wall time, and at least every 1/OBSERVER_PIECES of the run
    (so that a sink sees a fast run in pieces too), with the recorder's (growing) arrays and the number of
    samples written so far; finish() once at the end with the complete result (also after a divergence or
    Ctrl-C).
    """

    interval_s: float

    def update(self, arrays: dict[str, np.ndarray], n_recorded: int) -> None: ...

    def finish(self, result: RunResult) -> None: ...


@dataclass
class RunResult:
    """What a run produced, complete or not.

    status: "ok", "diverged" (error holds the message) or "interrupted" (Ctrl-C).
    arrays: the recorded signals (trajectory.npz layout) up to where the run stopped.
    """

    scenario: Scenario
    graph: Graph
    arrays: dict[str, np.ndarray]
    status: str = "ok"
    error: str | None = None
    wall_time_s: float = 0.0
    steps: int = 0
    timings_s: dict[str, float] = field(default_factory=dict)

    @property
    def simulated_s(self) -> float:
        return self.steps * self.scenario.simulation.control_period_s

    @property
    def real_time_factor(self) -> float:
        return self.simulated_s / self.wall_time_s if self.wall_time_s > 0 else float("nan")


class ClosedLoop:
    """A scenario instantiated: scene, plant, graph, leaders, disturbances, current, controller."""

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = sc = scenario
        sim = sc.simulation
        budget.check_run(sc)  # refuse what cannot fit in memory before allocating it (exit 2)
        self.graph = build_graph(sc.follower_names, sc.leader_names, sc.edges)
        params = [f.vehicle for f in sc.followers]
        self.scene = build_scene(sc.follower_names, sc.leader_names, params, timestep_s=sim.timestep_s,
                                 integrator=sim.integrator)
        self.plant = Plant(self.scene, params)
        dt = sim.control_period_s
        self.dt_s = dt
        self.n_steps = sim.n_control_steps
        self.mass_nominal = self.plant.fleet.mass * np.asarray(sc.controller.nominal_mass_scale)
        try:
            self.controller = make_controller(
                sc.controller.kind, gains=sc.controller.gains, neural=sc.controller.neural,
                M_bar=self.mass_nominal, dt_s=dt, n_followers=len(sc.followers), initial=sc.controller.initial,
            )
        except GainError as e:
            raise ConfigError(str(e)) from e
        self.trajectories = [ld.trajectory for ld in sc.leaders]
        self.profile = False
        """Time the force callback too (RunResult.timings_s["forces"]); costs a little, used by bench."""
        self._fast: native.LoopBinding | None = None
        self._timings = dict.fromkeys(TIMING_KEYS, 0.0)

    def leaders_at(self, t_s: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        phi, phi_dot, _ = evaluate_all(self.trajectories, t_s)
        return phi, phi_dot

    # ------------------------------------------------------------------ stepping API
    def start(self) -> None:
        """Reset plant, controller, disturbances and recorder to t = 0 (a scenario can be run many times)."""
        sc, plant = self.scenario, self.plant
        n, m, nl = self.n_steps, len(sc.followers), len(sc.leaders)
        sim = sc.simulation
        self.disturbance = GaussMarkov(sc.follower_names, [f.disturbance for f in sc.followers],
                                       dt_s=self.dt_s, seed=sim.seed)
        self.current = Current(sc.current, dt_s=self.dt_s, seed=sim.seed) if sc.current.active else None
        self.recorder = Recorder(n, m, nl, every=sc.logging.every)
        self.t_grid = np.arange(n) * self.dt_s
        self.phi_all, self.phi_dot_all = self.leaders_at(self.t_grid)  # analytic, all at once: (n, L, 3)
        eta0 = np.array([f.eta0 for f in sc.followers], dtype=float)
        nu0 = np.array([f.nu0 for f in sc.followers], dtype=float)
        plant.reset(eta0, nu0, self.phi_all[0] if nl else None)
        self.v_c = self.current.velocity_world if self.current is not None else np.zeros(3)
        plant.set_current(self.v_c if self.current is not None else None)
        eta, nu = plant.state()
        self.controller.reset(eta, nu, self.messages(0, eta, nu))
        self.tau_w = self.disturbance.value
        self.k = 0
        self._timings = dict.fromkeys(TIMING_KEYS, 0.0)
        plant.profile = self.profile
        plant.reset_forces_timer()
        self._fast = self._native_loop()

    def _native_loop(self) -> native.LoopBinding | None:
        lib = native.library() if native.native_mode() == "all" else None
        if lib is None or self.plant.native_binding is None or native.controller_unsupported(self.controller):
            return None
        return native.LoopBinding(lib, self, max_block=_BLOCK_MAX)

    @property
    def t_ctrl(self) -> float:
        """Wall time in the controller so far, s (timings()["controller"])."""
        return self.timings()["controller"]

    @property
    def t_plant(self) -> float:
        """Wall time in the plant step so far, s (timings()["plant"])."""
        return self.timings()["plant"]

    @property
    def native(self) -> str:
        """What runs in C: "loop" (law, record and plant), "forces" (the force callback only) or "none"."""
        if self._fast is not None:
            return "loop"
        return "forces" if self.plant.native else "none"

    def messages(self, k: int, eta: np.ndarray, nu: np.ndarray) -> Messages:
        """What the followers receive at control step k (own poses/velocities broadcast, leaders' phi)."""
        return Messages(self.graph.adjacency, eta, nu, self.phi_all[k], self.phi_dot_all[k])

    @property
    def done(self) -> bool:
        return self.k >= self.n_steps

    def step(self, tau_fn: Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray] | None = None) -> None:
        """One control period: measure, exchange, control, record, step the plant.

        Args:
            tau_fn: optional hook ``tau_applied = tau_fn(tau_law, eta, nu)`` (e.g. an agent's action, or a
                residual on top of the law); the law's own command is used when None.

        Raises:
            DivergenceError: non-finite command or state (the recorder keeps what came before).
        """
        if self._fast is not None:
            self._step_native(tau_fn)
        else:
            self._step_python(tau_fn)

    def _step_python(self, tau_fn: Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray] | None) -> None:
        """The reference loop body (numpy law, Plant.step)."""
        k, plant, ctrl, sc = self.k, self.plant, self.controller, self.scenario
        t0 = time.perf_counter()
        if len(sc.leaders):
            plant.set_leaders(self.phi_all[k])
        eta, nu = plant.state()
        tau = ctrl.step(eta, nu, self.messages(k, eta, nu))
        if tau_fn is not None:
            tau = _applied(tau_fn(tau, eta, nu), tau.shape)
        t1 = time.perf_counter()
        if not np.isfinite(tau).all():
            self._timings["controller"] += t1 - t0
            self._raise_bad_command(k, int(np.argmax(~np.isfinite(tau).all(axis=1))))
        rec, tau_w = self.recorder, self.tau_w
        if rec.wants(k):
            f = unknown_dynamics(nu, tau, tau_w, plant.fleet, self.mass_nominal, plant.current_body())
            rec.write(
                k, t_s=self.t_grid[k], eta=eta, nu=nu, tau=tau, tau_w=tau_w, f=f, f_hat=ctrl.f_hat,
                z1=ctrl.z1, z2=ctrl.z2, nu_d=ctrl.nu_d, nu_hat=ctrl.nu_hat,
                w_hat_dot_norm=ctrl.w_hat_dot_norm, leaders_eta=self.phi_all[k],
                leaders_eta_dot=self.phi_dot_all[k], current_world=self.v_c,
            )
        t2 = time.perf_counter()
        try:
            plant.step(tau, tau_w, nstep=sc.simulation.substeps)
        finally:
            t3 = time.perf_counter()
            self._timings["controller"] += t1 - t0
            self._timings["recording"] += t2 - t1
            self._timings["plant"] += t3 - t2
        self._advance_inputs()
        self.k = k + 1
        self._timings["disturbances"] += time.perf_counter() - t3

    def _advance_inputs(self) -> None:
        self.tau_w = self.disturbance.advance()
        if self.current is not None:
            self.v_c = self.current.advance()
            self.plant.set_current(self.v_c)

    def _step_native(self, tau_fn: Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray] | None) -> None:
        """The loop body in C: one call, or two with tau_fn acting between the law and the plant."""
        fast, k = self._fast, self.k
        assert fast is not None
        if k >= self.n_steps:
            raise IndexError(f"ClosedLoop.step: the run is over (k = {k} = n_steps); call start() to run again")
        fast.tau_w_seq[0] = self.tau_w
        if fast.current_seq is not None:
            fast.current_seq[0] = self.v_c
        fast.struct.seq_k0 = k
        if tau_fn is None:
            status = fast.run(k, k + 1)
        else:
            fast.control(k)
            t0 = time.perf_counter()
            tau = _applied(tau_fn(fast.tau_law.copy(), fast.eta.copy(), fast.nu.copy()), fast.tau_law.shape)
            fast.tau_applied[...] = tau
            self._timings["controller"] += time.perf_counter() - t0
            status = fast.finish(k, fast.tau_applied)
        self.recorder.count = int(fast.struct.rec_count)
        if status:
            self._raise_native(status, k)
        t0 = time.perf_counter()
        self._advance_inputs()
        self.k = k + 1
        self._timings["disturbances"] += time.perf_counter() - t0

    def _sync_native(self) -> None:
        """Step counter and recorder count from the C loop (idempotent: also after a Ctrl-C mid-update)."""
        if self._fast is not None:
            self.k = int(self._fast.struct.k_done)
            self.recorder.count = int(self._fast.struct.rec_count)

    def _raise_native(self, status: int, k: int) -> None:
        fast = self._fast
        assert fast is not None
        if status == 1:
            self._raise_bad_command(k, int(fast.struct.bad))
        self.plant.raise_diverged(float(fast.struct.t_before), bool(fast.struct.warned))

    def _raise_bad_command(self, k: int, bad: int) -> None:
        names = self.scenario.follower_names
        raise DivergenceError(
            f"simulation diverged at t = {self.t_grid[k]:.3f} s: the command of {names[bad]} "
            "is not finite", t_s=float(self.t_grid[k]), vehicle=names[bad])

    def _run_block(self, n_block: int) -> None:
        """Control steps k .. k + n_block - 1 in one native call (no tau_fn)."""
        fast, k0 = self._fast, self.k
        assert fast is not None
        k1 = min(self.n_steps, k0 + n_block)
        b = k1 - k0
        t0 = time.perf_counter()
        fast.tau_w_seq[0] = self.tau_w
        self.disturbance.take(b - 1, out=fast.tau_w_seq[1:b])
        if fast.current_seq is not None:
            fast.current_seq[0] = self.v_c
            for i in range(1, b):
                fast.current_seq[i] = self.current.advance()
        fast.struct.seq_k0 = k0
        self._timings["disturbances"] += time.perf_counter() - t0
        try:
            status = fast.run(k0, k1)
        finally:
            self._sync_native()
        if status:
            j = self.k - k0
            self.tau_w = fast.tau_w_seq[j].copy()
            if fast.current_seq is not None:
                self.v_c = fast.current_seq[j].copy()
            self._raise_native(status, self.k)
        t0 = time.perf_counter()
        self._advance_inputs()
        self._timings["disturbances"] += time.perf_counter() - t0

    def result(self, *, status: str = "ok", error: str | None = None, wall_time_s: float = 0.0) -> RunResult:
        """The run so far (trimmed arrays plus targets and hull distances)."""
        arrays = self.recorder.trimmed()
        arrays.update(derived_signals(arrays, self.graph))
        return RunResult(
            scenario=self.scenario, graph=self.graph, arrays=arrays, status=status, error=error,
            wall_time_s=wall_time_s, steps=self.k, timings_s=self.timings(wall_time_s),
        )

    def timings(self, wall_time_s: float | None = None) -> dict[str, float]:
        """Wall time per part of the loop so far, s (TIMING_KEYS); "loop" is the rest of wall_time_s."""
        t = dict(self._timings)
        if self._fast is not None:
            for key, v in self._fast.timings().items():  # the C loop's own timers (since start())
                t[key] += v
        t["forces"] = self.plant.forces_s if self.profile else 0.0
        if wall_time_s is not None:
            t["loop"] = max(0.0, wall_time_s - sum(t[k] for k in ("controller", "recording", "plant",
                                                                  "disturbances")))
        return t

    def run(self, *, progress: Progress | None = None, observers: Sequence[Observer] = ()) -> RunResult:
        """Simulate the whole scenario; never raises for divergence or Ctrl-C (see RunResult.status)."""
        self.start()
        n = self.n_steps
        status, error = "ok", None
        wall0 = last = time.perf_counter()
        next_obs = [wall0 + o.interval_s for o in observers]
        piece = max(1, -(-n // OBSERVER_PIECES))
        next_piece = piece if observers else n + 1
        block = _BLOCK_MIN
        try:
            while self.k < n:
                if self._fast is not None:
                    k0, t_block = self.k, time.perf_counter()
                    self._run_block(min(block, max(1, next_piece - k0)))
                    per_step = (time.perf_counter() - t_block) / max(1, self.k - k0)
                    block = int(min(_BLOCK_MAX, 4 * block, max(_BLOCK_MIN, _BLOCK_WALL_S / max(per_step, 1e-9))))
                else:
                    self.step()
                now = time.perf_counter()
                if progress is not None and now - last > 0.2:
                    last = now
                    progress(self.k, n, now - wall0)
                due = self.k >= next_piece
                if due:
                    next_piece = (self.k // piece + 1) * piece
                for i, o in enumerate(observers):
                    if due or now >= next_obs[i]:
                        o.update(self.recorder.arrays, self.recorder.count)
                        next_obs[i] = time.perf_counter() + o.interval_s
        except DivergenceError as e:
            status, error = "diverged", str(e)
        except KeyboardInterrupt:
            self._sync_native()
            status, error = "interrupted", f"interrupted by the user at t = {self.k * self.dt_s:.3f} s"
        wall = time.perf_counter() - wall0
        if progress is not None:
            progress(self.k, n, wall)
        result = self.result(status=status, error=error, wall_time_s=wall)
        for o in observers:
            o.finish(result)
        return result


def _applied(tau: object, shape: tuple[int, ...]) -> np.ndarray:
    """The command a tau_fn hook returned, as a float array of the law's shape."""
    out = np.asarray(tau, dtype=float)
    if out.shape != shape:
        raise ValueError(f"tau_fn must return an array of shape {shape}, got {out.shape}")
    return out


def simulate(
    scenario: Scenario, *, progress: Progress | None = None, observers: Sequence[Observer] = ()
) -> RunResult:
    """Build and run a scenario (the library's main entry point)."""
    return ClosedLoop(scenario).run(progress=progress, observers=observers)
