"""The closed loop: leaders move, followers measure and exchange, controllers compute tau, the plant steps.

This module only wires the parts (DESIGN.md); it knows no file format, no plotting and no Rerun.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from controllers import make_controller
from controllers.gains import GainError
from controllers.messages import Messages

from auv_mujoco.currents import Current
from auv_mujoco.disturbances import GaussMarkov
from auv_mujoco.errors import ConfigError, DivergenceError
from auv_mujoco.hydrodynamics import unknown_dynamics
from auv_mujoco.network import Graph, build_graph
from auv_mujoco.plant import Plant
from auv_mujoco.recording import Recorder, derived_signals
from auv_mujoco.scenario import Scenario
from auv_mujoco.scene import build_scene
from auv_mujoco.trajectories import evaluate_all

Progress = Callable[[int, int, float], None]
"""progress(step, n_steps, wall_elapsed_s), called about every 0.2 s of wall time."""


class Observer(Protocol):
    """A sink fed while the run goes on (e.g. a live Rerun stream), without the loop knowing what it does.

    update() is called about every `interval_s` of wall time with the recorder's (growing) arrays and the
    number of samples written so far; finish() once at the end with the complete result (also after a
    divergence or Ctrl-C).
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
                M_bar=self.mass_nominal, dt_s=dt, n_followers=len(sc.followers),
            )
        except GainError as e:
            raise ConfigError(str(e)) from e
        self.trajectories = [ld.trajectory for ld in sc.leaders]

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
        self.t_ctrl = self.t_plant = 0.0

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
        k, plant, ctrl, sc = self.k, self.plant, self.controller, self.scenario
        t0 = time.perf_counter()
        if len(sc.leaders):
            plant.set_leaders(self.phi_all[k])
        eta, nu = plant.state()
        tau = ctrl.step(eta, nu, self.messages(k, eta, nu))
        if tau_fn is not None:
            tau = tau_fn(tau, eta, nu)
        t1 = time.perf_counter()
        if not np.isfinite(tau).all():
            bad = int(np.argmax(~np.isfinite(tau).all(axis=1)))
            raise DivergenceError(
                f"simulation diverged at t = {self.t_grid[k]:.3f} s: the command of {sc.follower_names[bad]} "
                "is not finite", t_s=float(self.t_grid[k]), vehicle=sc.follower_names[bad])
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
        plant.step(tau, tau_w, nstep=sc.simulation.substeps)
        self.tau_w = self.disturbance.advance()
        if self.current is not None:
            self.v_c = self.current.advance()
            plant.set_current(self.v_c)
        self.k = k + 1
        self.t_ctrl += t1 - t0
        self.t_plant += time.perf_counter() - t2

    def result(self, *, status: str = "ok", error: str | None = None, wall_time_s: float = 0.0) -> RunResult:
        """The run so far (trimmed arrays plus targets and hull distances)."""
        arrays = self.recorder.trimmed()
        arrays.update(derived_signals(arrays, self.graph))
        return RunResult(
            scenario=self.scenario, graph=self.graph, arrays=arrays, status=status, error=error,
            wall_time_s=wall_time_s, steps=self.k, timings_s={"controller": self.t_ctrl, "plant": self.t_plant},
        )

    def run(self, *, progress: Progress | None = None, observers: Sequence[Observer] = ()) -> RunResult:
        """Simulate the whole scenario; never raises for divergence or Ctrl-C (see RunResult.status)."""
        self.start()
        n = self.n_steps
        status, error = "ok", None
        wall0 = last = time.perf_counter()
        next_obs = [wall0 + o.interval_s for o in observers]
        try:
            while self.k < n:
                self.step()
                now = time.perf_counter()
                if progress is not None and now - last > 0.2:
                    last = now
                    progress(self.k, n, now - wall0)
                for i, o in enumerate(observers):
                    if now >= next_obs[i]:
                        o.update(self.recorder.arrays, self.recorder.count)
                        next_obs[i] = time.perf_counter() + o.interval_s
        except DivergenceError as e:
            status, error = "diverged", str(e)
        except KeyboardInterrupt:
            status, error = "interrupted", f"interrupted by the user at t = {self.k * self.dt_s:.3f} s"
        wall = time.perf_counter() - wall0
        if progress is not None:
            progress(self.k, n, wall)
        result = self.result(status=status, error=error, wall_time_s=wall)
        for o in observers:
            o.finish(result)
        return result


def simulate(
    scenario: Scenario, *, progress: Progress | None = None, observers: Sequence[Observer] = ()
) -> RunResult:
    """Build and run a scenario (the library's main entry point)."""
    return ClosedLoop(scenario).run(progress=progress, observers=observers)
