"""The closed loop: leaders move, followers measure and exchange, controllers compute tau, the plant steps.

This module only wires the parts; it knows no file format, no plotting and no Rerun. A control step is the list
of stages of :mod:`auv_mujoco.loop.stages` (leaders, state, channel, measurement, law, actuation, record, plant,
inputs); how it runs is one stepper of :mod:`auv_mujoco.loop.steppers`, chosen once in :meth:`ClosedLoop.start`:

* :class:`~auv_mujoco.loop.steppers.ReferenceStepper`: the stages in Python (numpy law, ``Plant.step``);
* :class:`~auv_mujoco.loop.steppers.NativeFleetStepper`: the batched PNDSC/NDSC law and the loop body in C
  (``auv_mujoco.native``), one C call per block of control steps;
* :class:`~auv_mujoco.loop.steppers.NativeVehicleStepper`: per-vehicle laws in Python around C's measurement,
  record and plant step.

The native steppers give the reference's numbers bit for bit (tests/test_native.py). They are used when the
library is available (AUV_MUJOCO_NATIVE=0 selects the reference; AUV_MUJOCO_NATIVE=forces keeps only the native
force callback) and, for the batched law, when the native core implements it. Wall time per part of the loop is
kept by one :class:`~auv_mujoco.loop.profiler.Profiler`.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from auv_mujoco import native
from auv_mujoco.errors import DivergenceError, LawRuntimeError
from auv_mujoco.loop import budget
from auv_mujoco.loop.fanout import Fanout
from auv_mujoco.loop.laws import build_laws, dsc_signals, fleet_law, law_signals
from auv_mujoco.loop.leaders_table import TABLE_CHUNK, LeadersTable
from auv_mujoco.loop.network_record import network_arrays, network_summary, true_z1
from auv_mujoco.loop.profiler import TIMING_KEYS, Profiler
from auv_mujoco.loop.recorder import Recorder, containment_error_record, derived_signals, force_arrays
from auv_mujoco.loop.sonar import Sonar
from auv_mujoco.loop.stages import (
    ChannelNetwork,
    FleetLawCall,
    IdealNetwork,
    Inputs,
    StepState,
    TauFn,
    VehicleLawCall,
    reference_stages,
    runs_in_c,
)
from auv_mujoco.loop.steppers import Clock, NativeFleetStepper, NativeVehicleStepper, ReferenceStepper
from auv_mujoco.plant.fleet import Plant
from auv_mujoco.plant.hulls import follower_semi_axes, leader_semi_axes
from auv_mujoco.plant.scene import build_scene
from auv_mujoco.scenario.model import Scenario
from auv_mujoco.world.channel import Channel
from auv_mujoco.world.currents import make_current
from auv_mujoco.world.disturbance_kinds import make_disturbance
from auv_mujoco.world.graph import Graph, build_graph
from auv_mujoco.world.leaders import evaluate_all
from controllers.interface import Law, Signal
from controllers.messages import Messages

__all__ = ["OBSERVER_PIECES", "TABLE_CHUNK", "TIMING_KEYS", "ClosedLoop", "LeadersTable", "Observer", "ObserverFeed",
           "Progress", "RunResult", "simulate"]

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


class ObserverFeed:
    """When a run's observers are fed (:class:`Observer`): each every ``interval_s`` of wall time, and all of them
    at least every 1/OBSERVER_PIECES of the run's control steps.

    :meth:`ClosedLoop.run` feeds its observers through one after each step or native block; the learning
    environments' episodes feed theirs through one after each control step (``auv_mujoco.envs.episodes``).

    Args:
        observers: what to feed, in order.
        n_steps: the run's control steps.
        now_s: the wall time the run starts at (``time.perf_counter()``).
    """

    def __init__(self, observers: Sequence[Observer], n_steps: int, now_s: float) -> None:
        self.observers = tuple(observers)
        self._next_s = [now_s + o.interval_s for o in self.observers]
        self._piece = max(1, -(-n_steps // OBSERVER_PIECES))
        self.next_piece = self._piece if self.observers else n_steps + 1
        """The control step after which every observer is fed, whatever the wall time (run() ends its native
        blocks there)."""

    def after(self, k: int, now_s: float, recorder: Recorder) -> None:
        """With k control steps done at wall time ``now_s``: feed the observers that are due the record so far."""
        due = k >= self.next_piece
        if due:
            self.next_piece = (k // self._piece + 1) * self._piece
        for i, o in enumerate(self.observers):
            if due or now_s >= self._next_s[i]:
                o.update(recorder.arrays, recorder.count)
                self._next_s[i] = time.perf_counter() + o.interval_s

    def finish(self, result: RunResult) -> None:
        """Hand every observer the run's result."""
        for o in self.observers:
            o.finish(result)


@dataclass
class RunResult:
    """What a run produced, complete or not.

    status: "ok", "diverged" (error holds the message), "law-error" (a per-vehicle law raised; error holds its
        traceback), "interrupted" (Ctrl-C; a learning environment's episode cut short by its reset() or close())
        or "terminated" (a learning environment's task ended the episode early; error holds why).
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
    network: dict | None = None
    """What the channel did (metrics.json "network"; auv_mujoco.loop.network_record), None for the ideal one."""
    edge_names: tuple[str, ...] = ()
    """The channel's edges, in the order of the per-edge arrays ("receiver <- sender")."""
    signals: tuple[str, ...] = ()
    """The names of the signals the laws declared (arrays of trajectory.npz beyond the testbed's own)."""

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
                                 integrator=sim.integrator, physics=sc.physics)
        self.plant = Plant(self.scene, params, control_period_s=sim.control_period_s)
        self.hull_semi_axes = (follower_semi_axes(params), leader_semi_axes(len(sc.leaders)))
        """The vehicles' planar hulls, (M, 2) and (L, 2) semi-axes, m (auv_mujoco.plant.hulls): the clearance's."""
        dt = sim.control_period_s
        self.dt_s = dt
        self.n_steps = sim.n_control_steps
        scale = np.array([sc.controller_of(i).nominal_mass_scale for i in range(len(sc.followers))], dtype=float)
        self.mass_nominal = self.plant.fleet.mass * scale
        self.channel: Channel | None = None
        """The acoustic channel (None: the ideal network); a fresh one every start()."""
        self._new_channel()
        edges = None if self.channel is None else (self.channel.receiver, self.channel.sender, self.channel.weight)
        self.controller = fleet_law(sc, self.mass_nominal, dt)
        """The batched law of the whole fleet (PNDSC/NDSC, the native core's), or None: see :attr:`laws`."""
        self.laws: list[Law] | None = None
        """One per-vehicle law per follower when the fleet cannot be batched (user laws, mixed fleets)."""
        self.fanout: Fanout | None = None
        if self.controller is None:
            self.laws = build_laws(sc, self.graph, self.mass_nominal, dt, edges=edges)
            self.fanout = Fanout(self.graph, edges=edges)
        self.signals: dict[str, Signal] = dsc_signals() if self.laws is None else law_signals(self.laws)
        """The laws' recorded signals (trajectory.npz arrays beyond the testbed's own)."""
        if self.laws is not None:  # a law may declare its signals in __init__: the record is sized from these
            built = budget.built_signals(sc, self.laws)
            if built[0] != budget.record_signals(sc)[0]:
                budget.check_run(sc, signals=built)
        self.trajectories = [ld.trajectory for ld in sc.leaders]
        self.profile = False
        """Time the force callback too (RunResult.timings_s["forces"]); costs a little, used by bench."""
        self.profiler = Profiler()
        """Wall time per part of the loop (TIMING_KEYS), lapped by the stepper."""
        self._clock = Clock()
        self._fast: native.LoopBinding | None = None
        self._stepper: ReferenceStepper | NativeFleetStepper | NativeVehicleStepper | None = None

    @property
    def k(self) -> int:
        """The index of the next control step (0 after start(), n_steps at the end)."""
        return self._clock.k

    @k.setter
    def k(self, value: int) -> None:
        self._clock.k = int(value)

    @property
    def tau_w(self) -> np.ndarray:
        """(M, 3) the disturbance held over the present control step (after start())."""
        return self.inputs.tau_w

    @property
    def v_c(self) -> np.ndarray:
        """(3,) the world-frame current of the present control step (zeros in still water), or (M, 3) each
        vehicle's with a spatial field (after start())."""
        return self.inputs.v_c

    def leaders_at(self, t_s: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        phi, phi_dot, _ = evaluate_all(self.trajectories, t_s)
        return phi, phi_dot

    def leaders_step(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Copies of the leaders' phi and phi_dot (L, 3) at control step k (0 <= k < n_steps), as the loop uses
        them (after start())."""
        phi, phi_dot, _ = self.leaders.at(k)
        return phi.copy(), phi_dot.copy()

    def full_leaders_table(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """t (n,), phi and phi_dot (n, L, 3) for every control step, computed now (n (6 L + 1) floats: for short
        runs, tests and analysis; the loop itself holds only a window, ClosedLoop.leaders)."""
        t = np.arange(self.n_steps) * self.dt_s
        phi, phi_dot = self.leaders_at(t)
        return t, phi, phi_dot

    # ------------------------------------------------------------------ stepping API
    def start(self) -> None:
        """Reset plant, controller, disturbances and recorder to t = 0 (a scenario can be run many times), and
        choose how the steps run: the network, the law call and the stepper."""
        sc, plant = self.scenario, self.plant
        n, m, nl = self.n_steps, len(sc.followers), len(sc.leaders)
        sim = sc.simulation
        self.disturbance = make_disturbance(sc.follower_names, [f.disturbance for f in sc.followers],
                                            dt_s=self.dt_s, seed=sim.seed)
        if hasattr(getattr(self, "current_field", None), "close"):  # a grid's file, opened by the last start()
            self.current_field.close()
        model = make_current(sc.current, dt_s=self.dt_s, seed=sim.seed)
        spatial = model is not None and sc.current.spatial
        self.current = None if spatial else model
        """The time model of the current (uniform or tidal), or None (still water, or a spatial field)."""
        self.current_field = model if spatial else None
        """The spatial current field (V_c at each vehicle's position), or None."""
        self.recorder = Recorder(n, m, nl, every=sc.logging.every, n_thrusters=plant.n_thrusters,
                                 signals=None if self.laws is None else {k: v.shape for k, v in self.signals.items()},
                                 current_per_vehicle=spatial)
        self.leaders = LeadersTable(self.trajectories, n, self.dt_s)  # a window of the table, moved per block
        eta0 = np.array([f.eta0 for f in sc.followers], dtype=float)
        nu0 = np.array([f.nu0 for f in sc.followers], dtype=float)
        plant.reset(eta0, nu0, self.leaders.at(0)[0] if nl else None)
        self.inputs = Inputs(self.disturbance, self.current, plant, self.current_field)
        eta, nu = plant.state()
        if self.channel is not None:  # fresh streams for every run (same edges, in the same order)
            self._network: IdealNetwork | ChannelNetwork = ChannelNetwork(self._new_channel(), self.leaders,
                                                                          self.fanout)
        else:
            self._network = IdealNetwork(self.graph, self.leaders)
        self._network.start(eta, nu, self.fanout)
        if self.laws is None:
            self._law: FleetLawCall | VehicleLawCall = FleetLawCall(self.controller, self._network, self.signals)
        else:
            self._law = VehicleLawCall(self.laws, self.fanout, self._network, plant, lambda: self.recorder,
                                       self.signals, sc.follower_names)
            sonar = Sonar(self.laws, sc.follower_names, sc.simulation.seed)
            self._law.sonar = sonar if sonar.active else None
        s = StepState(k=0, eta=eta, nu=nu)
        s.phi, s.phi_dot, s.t_s = self.leaders.at(0)
        self._law.reset(s)
        self.k = 0
        self.profiler.reset()
        plant.profile = self.profile
        plant.reset_forces_timer()
        stages = reference_stages(leaders=self.leaders, plant=self.plant, network=self._network, law=self._law,
                                  recorder=self.recorder, inputs=self.inputs, mass_nominal=self.mass_nominal,
                                  substeps=sim.substeps, names=sc.follower_names, dt_s=self.dt_s)
        self._fast = self._native_loop() if runs_in_c(stages) else None
        self._stepper = self._choose_stepper(self._fast, stages)

    def _choose_stepper(self, fast: native.LoopBinding | None, stages: list
                        ) -> ReferenceStepper | NativeFleetStepper | NativeVehicleStepper:
        sc = self.scenario
        if fast is None:
            return ReferenceStepper(stages, self._clock, self.profiler)
        kind = NativeFleetStepper if self.laws is None else NativeVehicleStepper
        return kind(fast, self._law, clock=self._clock, n_steps=self.n_steps, leaders=self.leaders,
                    inputs=self.inputs, network=self._network, plant=self.plant, recorder=self.recorder,
                    names=sc.follower_names, profiler=self.profiler)

    def _new_channel(self) -> Channel | None:
        """self.channel made anew from the scenario's [network] (None for the ideal network)."""
        sc = self.scenario
        if not sc.network.ideal:
            self.channel = Channel(sc.network, sc.follower_names, sc.leader_names, sc.edges, dt_s=self.dt_s,
                                   n_steps=self.n_steps, seed=sc.simulation.seed)
        return self.channel

    def _native_loop(self) -> native.LoopBinding | None:
        lib = native.library() if native.native_mode() == "all" else None
        if lib is None or self.plant.native_binding is None:
            return None
        if self.laws is None and native.controller_unsupported(self.controller):
            return None
        return native.LoopBinding(lib, self, max_block=_BLOCK_MAX)

    @property
    def native(self) -> str:
        """What runs in C: "loop" (law, record and plant), "forces" (the force callback only) or "none"."""
        if self._fast is not None:
            return "loop"
        return "forces" if self.plant.native else "none"

    def messages(self, k: int, eta: np.ndarray, nu: np.ndarray) -> Messages:
        """What the followers receive at control step k (own poses/velocities broadcast, leaders' phi; with a
        channel, what each receiver holds), as the batched law is given it (after start())."""
        phi, phi_dot, t_s = self.leaders.at(k)
        return self._network.messages(t_s, eta, nu, phi, phi_dot)

    @property
    def done(self) -> bool:
        return self.k >= self.n_steps

    def step(self, tau_fn: TauFn | None = None) -> None:
        """One control period: measure, exchange, control, record, step the plant.

        Args:
            tau_fn: optional hook ``tau_applied = tau_fn(tau_law, eta, nu)`` (e.g. an agent's action, or a
                residual on top of the law); the law's own command is used when None.

        Raises:
            DivergenceError: non-finite command or state (the recorder keeps what came before).
        """
        self._stepper.step(tau_fn)

    def _run_block(self, n_block: int) -> None:
        """Control steps k .. k + n_block - 1 in one native call (no tau_fn)."""
        self._stepper.block(n_block)

    def _advance_inputs(self) -> None:
        """The next step's disturbance and current (what the inputs stage does)."""
        self.inputs.advance()

    def _sync_native(self) -> None:
        """Step counter and recorder count from the C loop (idempotent: also after a Ctrl-C mid-update)."""
        if self._stepper is not None:
            self._stepper.sync()

    def result(self, *, status: str = "ok", error: str | None = None, wall_time_s: float = 0.0) -> RunResult:
        """The run so far (trimmed arrays plus targets and hull distances)."""
        arrays = self.recorder.trimmed()
        network = None
        if self.channel is not None:  # z1 from the true states (a law's own z1 uses what it holds), the channel's log
            arrays["z1"] = true_z1(self.channel, arrays)
            arrays.update(network_arrays(self.channel, arrays["t_s"]))
        elif self.laws is not None:  # eq. (58) from the true states (the DSC fleet law records its own, the same)
            arrays["z1"] = containment_error_record(arrays["eta"], arrays["leaders_eta"], self.graph.adjacency)
        arrays.update(derived_signals(arrays, self.graph, self.hull_semi_axes))
        if self.scenario.records_forces:
            arrays.update(force_arrays(arrays, self.plant.fleet))
        if self.channel is not None:
            network = network_summary(self.channel, arrays, self.scenario.simulation.duration_s)
        return RunResult(
            scenario=self.scenario, graph=self.graph, arrays=arrays, status=status, error=error,
            wall_time_s=wall_time_s, steps=self.k, timings_s=self.timings(wall_time_s), network=network,
            edge_names=self.channel.edge_names if self.channel is not None else (), signals=tuple(self.signals),
        )

    def timings(self, wall_time_s: float | None = None) -> dict[str, float]:
        """Wall time per part of the loop so far, s (TIMING_KEYS); "loop" is the rest of wall_time_s."""
        native_t = self._stepper.native_timings() if self._stepper is not None else None
        return self.profiler.summary(native_t, self.plant.forces_s if self.profile else 0.0, wall_time_s)

    def run(self, *, progress: Progress | None = None, observers: Sequence[Observer] = ()) -> RunResult:
        """Simulate the whole scenario; never raises for divergence or Ctrl-C (see RunResult.status)."""
        self.start()
        n = self.n_steps
        blocks = self._stepper.blocks
        status, error = "ok", None
        wall0 = last = time.perf_counter()
        feed = ObserverFeed(observers, n, wall0)
        block = _BLOCK_MIN
        try:
            while self.k < n:
                if blocks:
                    k0, t_block = self.k, time.perf_counter()
                    self._run_block(min(block, max(1, feed.next_piece - k0)))
                    per_step = (time.perf_counter() - t_block) / max(1, self.k - k0)
                    block = int(min(_BLOCK_MAX, 4 * block, max(_BLOCK_MIN, _BLOCK_WALL_S / max(per_step, 1e-9))))
                else:
                    self.step()
                now = time.perf_counter()
                if progress is not None and now - last > 0.2:
                    last = now
                    progress(self.k, n, now - wall0)
                feed.after(self.k, now, self.recorder)
        except DivergenceError as e:
            status, error = "diverged", str(e)
        except LawRuntimeError as e:
            self._sync_native()
            status, error = "law-error", str(e)
        except KeyboardInterrupt:
            self._sync_native()
            status, error = "interrupted", f"interrupted by the user at t = {self.k * self.dt_s:.3f} s"
        wall = time.perf_counter() - wall0
        if progress is not None:
            progress(self.k, n, wall)
        result = self.result(status=status, error=error, wall_time_s=wall)
        feed.finish(result)
        return result


def simulate(
    scenario: Scenario, *, progress: Progress | None = None, observers: Sequence[Observer] = ()
) -> RunResult:
    """Build and run a scenario (the library's main entry point)."""
    return ClosedLoop(scenario).run(progress=progress, observers=observers)
