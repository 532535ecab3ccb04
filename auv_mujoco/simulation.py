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
        self.disturbance = GaussMarkov(sc.follower_names, [f.disturbance for f in sc.followers], dt_s=dt,
                                       seed=sim.seed)
        self.current = Current(sc.current, dt_s=dt, seed=sim.seed) if sc.current.active else None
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

    def run(self, *, progress: Progress | None = None, observers: Sequence[Observer] = ()) -> RunResult:
        """Simulate the whole scenario; never raises for divergence or Ctrl-C (see RunResult.status)."""
        sc, plant, ctrl = self.scenario, self.plant, self.controller
        n, m, nl = self.n_steps, len(sc.followers), len(sc.leaders)
        sub = sc.simulation.substeps
        rec = Recorder(n, m, nl, every=sc.logging.every)
        t_grid = np.arange(n) * self.dt_s
        phi_all, phi_dot_all = self.leaders_at(t_grid)  # analytic, all at once: (n, L, 3)
        adjacency = self.graph.adjacency
        eta0 = np.array([f.eta0 for f in sc.followers], dtype=float)
        nu0 = np.array([f.nu0 for f in sc.followers], dtype=float)
        plant.reset(eta0, nu0, phi_all[0] if nl else None)
        current = self.current
        v_c = current.velocity_world if current is not None else np.zeros(3)
        plant.set_current(v_c if current is not None else None)
        eta, nu = plant.state()
        ctrl.reset(eta, nu, Messages(adjacency, eta, nu, phi_all[0], phi_dot_all[0]))
        tau_w = self.disturbance.value
        status, error, k = "ok", None, 0
        t_ctrl = t_plant = 0.0
        wall0 = last = time.perf_counter()
        next_obs = [wall0 + o.interval_s for o in observers]
        try:
            for k in range(n):
                t0 = time.perf_counter()
                if nl:
                    plant.set_leaders(phi_all[k])
                eta, nu = plant.state()
                msgs = Messages(adjacency, eta, nu, phi_all[k], phi_dot_all[k])
                tau = ctrl.step(eta, nu, msgs)
                t1 = time.perf_counter()
                if not np.isfinite(tau).all():
                    bad = int(np.argmax(~np.isfinite(tau).all(axis=1)))
                    raise DivergenceError(
                        f"simulation diverged at t = {t_grid[k]:.3f} s: controller of {sc.follower_names[bad]} "
                        "produced a non-finite command", t_s=float(t_grid[k]), vehicle=sc.follower_names[bad])
                if rec.wants(k):
                    nu_c = plant.current_body()
                    f = unknown_dynamics(nu, tau, tau_w, plant.fleet, self.mass_nominal, nu_c)
                    rec.write(
                        k, t_s=t_grid[k], eta=eta, nu=nu, tau=tau, tau_w=tau_w, f=f, f_hat=ctrl.f_hat,
                        z1=ctrl.z1, z2=ctrl.z2, nu_d=ctrl.nu_d, nu_hat=ctrl.nu_hat,
                        w_hat_dot_norm=ctrl.w_hat_dot_norm, leaders_eta=phi_all[k],
                        leaders_eta_dot=phi_dot_all[k], current_world=v_c,
                    )
                t2 = time.perf_counter()
                plant.step(tau, tau_w, nstep=sub)
                tau_w = self.disturbance.advance()
                if current is not None:
                    v_c = current.advance()
                    plant.set_current(v_c)
                t3 = time.perf_counter()
                t_ctrl += t1 - t0
                t_plant += t3 - t2
                if progress is not None and t3 - last > 0.2:
                    last = t3
                    progress(k + 1, n, t3 - wall0)
                for i, o in enumerate(observers):
                    if t3 >= next_obs[i]:
                        o.update(rec.arrays, rec.count)
                        next_obs[i] = time.perf_counter() + o.interval_s
            k = n
        except DivergenceError as e:
            status, error = "diverged", str(e)
        except KeyboardInterrupt:
            status, error = "interrupted", f"interrupted by the user at t = {k * self.dt_s:.3f} s"
        wall = time.perf_counter() - wall0
        if progress is not None:
            progress(k, n, wall)
        arrays = rec.trimmed()
        arrays.update(derived_signals(arrays, self.graph))
        result = RunResult(
            scenario=sc, graph=self.graph, arrays=arrays, status=status, error=error, wall_time_s=wall,
            steps=k, timings_s={"controller": t_ctrl, "plant": t_plant},
        )
        for o in observers:
            o.finish(result)
        return result


def simulate(
    scenario: Scenario, *, progress: Progress | None = None, observers: Sequence[Observer] = ()
) -> RunResult:
    """Build and run a scenario (the library's main entry point)."""
    return ClosedLoop(scenario).run(progress=progress, observers=observers)
