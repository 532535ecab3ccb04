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
from auv_mujoco.errors import DivergenceError, LawRuntimeError
from auv_mujoco.loop import budget
from auv_mujoco.loop.fanout import Fanout, broadcasts
from auv_mujoco.loop.laws import build_laws, dsc_signals, fleet_law, law_failure, law_signals
from auv_mujoco.loop.network_record import network_arrays, network_summary, true_z1
from auv_mujoco.loop.recorder import Recorder, containment_error_record, derived_signals, force_arrays
from auv_mujoco.plant.fleet import Plant
from auv_mujoco.plant.hydrodynamics import unknown_dynamics
from auv_mujoco.plant.scene import build_scene
from auv_mujoco.scenario.model import Scenario
from auv_mujoco.world.channel import Channel
from auv_mujoco.world.currents import Current
from auv_mujoco.world.disturbances import GaussMarkov
from auv_mujoco.world.graph import Graph, build_graph
from auv_mujoco.world.leaders import evaluate_all
from controllers.interface import Law, Signal
from controllers.messages import Messages

TIMING_KEYS = ("controller", "law", "recording", "plant", "forces", "disturbances", "loop")
"""RunResult.timings_s: wall time (s) spent in the leaders + measurement + law ("controller"; with per-vehicle
laws, "law" is the part spent in their step() calls and "controller" the measurement and inboxes), the recorder
("recording"), the plant step including the force callback ("plant"), the force callback alone ("forces",
a part of "plant"; measured only when ClosedLoop.profile is on, else 0), drawing the disturbances and the
current ("disturbances"), and the rest of the loop ("loop": Python overhead, progress and observers)."""

_BLOCK_MIN, _BLOCK_MAX, _BLOCK_WALL_S = 16, 4096, 0.05
"""run(): control steps per native call, adapted so that one call takes about _BLOCK_WALL_S of wall time."""

TABLE_CHUNK = 4096
"""LeadersTable: the leaders' table is evaluated in chunks of this many control steps, starting at multiples of it
(a multiple of world.leaders' own evaluation piece, so every time is computed by the same instructions as in a
one-pass table of the whole run: the values are the same bit for bit); at least _BLOCK_MAX."""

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

    status: "ok", "diverged" (error holds the message), "law-error" (a per-vehicle law raised; error holds its
        traceback) or "interrupted" (Ctrl-C).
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


class LeadersTable:
    """The leaders' poses phi, rates phi_dot and time t of a window of control steps, moved forward on demand.

    The table of the whole run would take ``n (6 L + 1)`` floats (23 GB for 1e5 s at 1 ms with 4 leaders), so
    only two chunks of TABLE_CHUNK steps are held: rows ``0 .. 2 TABLE_CHUNK - 1`` of :attr:`phi`,
    :attr:`phi_dot` and :attr:`t` are the control steps ``k_base ..``; :meth:`ensure` makes any span of at most
    :attr:`capacity` steps available (the native loop reads the same arrays, with ``auv_loop.k_base``).
    Each chunk is ``evaluate_all(trajectories, np.arange(k0, k1) * dt)`` with k0 a multiple of TABLE_CHUNK, so
    the values equal those of ``evaluate_all(trajectories, np.arange(n) * dt)`` bit for bit
    (tests/test_long_runs.py). The arrays are overwritten in place when the window moves: copy what you keep.
    """

    capacity = TABLE_CHUNK
    """The most steps one ensure() call can make available (a native block must not be longer)."""

    def __init__(self, trajectories: Sequence[object], n_steps: int, dt_s: float) -> None:
        self.trajectories = list(trajectories)
        self.n_steps, self.dt_s = int(n_steps), float(dt_s)
        rows = min(2 * TABLE_CHUNK, self.n_steps)
        nl = len(self.trajectories)
        self.phi = np.zeros((rows, nl, 3))
        self.phi_dot = np.zeros((rows, nl, 3))
        self.t = np.zeros(rows)
        self.k_base = 0
        self._end = 0  # rows 0 .. _end - k_base - 1 hold valid steps
        self.chunks_evaluated = 0
        if self.n_steps:
            self._load(0)

    def _chunk(self, c: int, row: int) -> int:
        """Evaluate chunk c (steps c C .. (c + 1) C - 1, clipped to the run) into the rows from ``row``."""
        k0, k1 = c * TABLE_CHUNK, min((c + 1) * TABLE_CHUNK, self.n_steps)
        if k1 <= k0:
            return row
        t = np.arange(k0, k1) * self.dt_s  # the same floats as (np.arange(n) * dt)[k0:k1]
        self.t[row:row + k1 - k0] = t
        if self.trajectories:
            phi, phi_dot, _ = evaluate_all(self.trajectories, t)
            self.phi[row:row + k1 - k0] = phi
            self.phi_dot[row:row + k1 - k0] = phi_dot
        self.chunks_evaluated += 1
        return row + k1 - k0

    def _load(self, c: int) -> None:
        """Window = chunks c and c + 1."""
        self.k_base = c * TABLE_CHUNK
        self._end = self.k_base + self._chunk(c + 1, self._chunk(c, 0))

    def ensure(self, k0: int, k1: int) -> None:
        """Make the steps k0 .. k1 - 1 (0 <= k0 < k1 <= n, k1 - k0 <= capacity) rows of the window."""
        if not (0 <= k0 < k1 <= self.n_steps and k1 - k0 <= self.capacity):
            raise IndexError(f"LeadersTable.ensure({k0}, {k1}): outside 0 .. {self.n_steps} or longer than "
                             f"{self.capacity} steps")
        if self.k_base <= k0 and k1 <= self._end:
            return
        c = k0 // TABLE_CHUNK
        if c == self.k_base // TABLE_CHUNK + 1 and self._end == self.k_base + 2 * TABLE_CHUNK:
            # forward by one chunk: the second chunk becomes the first, only the new one is evaluated
            half = TABLE_CHUNK
            self.phi[:half] = self.phi[half:]
            self.phi_dot[:half] = self.phi_dot[half:]
            self.t[:half] = self.t[half:]
            self.k_base = c * TABLE_CHUNK
            self._end = self.k_base + self._chunk(c + 1, half)
        else:
            self._load(c)

    def row(self, k: int) -> int:
        """The row of control step k in the window (moving it if needed)."""
        self.ensure(k, k + 1)
        return k - self.k_base

    def at(self, k: int) -> tuple[np.ndarray, np.ndarray, float]:
        """phi (L, 3), phi_dot (L, 3) (views into the window) and t (s) at control step k."""
        j = self.row(k)
        return self.phi[j], self.phi_dot[j], float(self.t[j])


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
        self.plant = Plant(self.scene, params, control_period_s=sim.control_period_s)
        dt = sim.control_period_s
        self.dt_s = dt
        self.n_steps = sim.n_control_steps
        scale = np.array([sc.controller_of(i).nominal_mass_scale for i in range(len(sc.followers))], dtype=float)
        self.mass_nominal = self.plant.fleet.mass * scale
        self.channel: Channel | None = None
        """The acoustic channel (None: the ideal network, today's runs bit for bit); a fresh one every start()."""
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
        self._tau = np.zeros((len(sc.followers), 3))
        self.trajectories = [ld.trajectory for ld in sc.leaders]
        self.profile = False
        """Time the force callback too (RunResult.timings_s["forces"]); costs a little, used by bench."""
        self._fast: native.LoopBinding | None = None
        self._timings = dict.fromkeys(TIMING_KEYS, 0.0)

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
        """Reset plant, controller, disturbances and recorder to t = 0 (a scenario can be run many times)."""
        sc, plant = self.scenario, self.plant
        n, m, nl = self.n_steps, len(sc.followers), len(sc.leaders)
        sim = sc.simulation
        self.disturbance = GaussMarkov(sc.follower_names, [f.disturbance for f in sc.followers],
                                       dt_s=self.dt_s, seed=sim.seed)
        self.current = Current(sc.current, dt_s=self.dt_s, seed=sim.seed) if sc.current.active else None
        self.recorder = Recorder(n, m, nl, every=sc.logging.every, n_thrusters=plant.n_thrusters,
                                 signals=None if self.laws is None else {k: v.shape for k, v in self.signals.items()})
        self.leaders = LeadersTable(self.trajectories, n, self.dt_s)  # a window of the table, moved per block
        eta0 = np.array([f.eta0 for f in sc.followers], dtype=float)
        nu0 = np.array([f.nu0 for f in sc.followers], dtype=float)
        plant.reset(eta0, nu0, self.leaders.at(0)[0] if nl else None)
        self.v_c = self.current.velocity_world if self.current is not None else np.zeros(3)
        plant.set_current(self.v_c if self.current is not None else None)
        eta, nu = plant.state()
        if self.channel is not None:
            ch = self._new_channel()  # fresh streams for every run (same edges, in the same order)
            phi0, phid0, _ = self.leaders.at(0)
            ch.start(broadcasts(0.0, eta, nu, phi0, phid0))
            self._chan_next = 0
            if self.fanout is not None:
                self.fanout.set_weights(ch.weight)  # the topology in force at t = 0 (a run may have switched)
                self.fanout.load_held(ch.held, np.arange(ch.n_edges))
        if self.laws is None:
            self.controller.reset(eta, nu, self.messages(0, eta, nu))
        else:
            phi, phi_dot, t_s = self.leaders.at(0)
            if self.channel is None:
                self.fanout.update(t_s, eta, nu, phi, phi_dot)
            else:
                self.fanout.update_own(t_s, eta, nu)
            self._call_laws("reset", 0.0)
        self.tau_w = self.disturbance.value
        self.k = 0
        self._timings = dict.fromkeys(TIMING_KEYS, 0.0)
        plant.profile = self.profile
        plant.reset_forces_timer()
        self._fast = self._native_loop()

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
        """What the followers receive at control step k (own poses/velocities broadcast, leaders' phi)."""
        phi, phi_dot, t_s = self.leaders.at(k)
        ch = self.channel
        if ch is None:
            return Messages(self.graph.adjacency, eta, nu, phi, phi_dot)
        m, n = len(eta), len(eta) + len(phi)
        a = np.zeros((m, n))
        a[ch.receiver, ch.sender] = ch.weight
        held = np.zeros((m, n, 6))
        h = ch.held
        pose = h[:, 0:3] + h[:, 3:6] * (t_s - h[:, 9:10]) if ch.spec.hold == "dead_reckoning" else h[:, 0:3]
        held[ch.receiver, ch.sender, 0:3] = pose
        held[ch.receiver, ch.sender, 3:6] = h[:, 3:6]
        return Messages(a, eta, nu, phi, phi_dot, held=held)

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
        phi, phi_dot, t_s = self.leaders.at(k)
        if len(sc.leaders):
            plant.set_leaders(phi)
        eta, nu = plant.state()
        if self.channel is not None and k >= self._chan_next:
            self._channel_step(k, eta, nu)
        if self.laws is None:
            tau = ctrl.step(eta, nu, self.messages(k, eta, nu))
        else:
            if self.channel is None:
                self.fanout.update(t_s, eta, nu, phi, phi_dot, plant.tau)
            else:
                self.fanout.update_own(t_s, eta, nu, plant.tau)
            tau = self._call_laws("step", t_s).copy()
        if tau_fn is not None:
            tau = _applied(tau_fn(tau, eta, nu), tau.shape)
        t1 = time.perf_counter()
        if not np.isfinite(tau).all():
            self._timings["controller"] += t1 - t0
            self._raise_bad_command(k, int(np.argmax(~np.isfinite(tau).all(axis=1))))
        tau_cmd, tau = tau, plant.actuate(tau)  # the thrusters' achieved force (tau itself without thrusters)
        rec, tau_w = self.recorder, self.tau_w
        if rec.wants(k):
            f = unknown_dynamics(nu, tau, tau_w, plant.fleet, self.mass_nominal, plant.current_body())
            row = dict(t_s=t_s, eta=eta, nu=nu, tau=tau, tau_w=tau_w, f=f, leaders_eta=phi, leaders_eta_dot=phi_dot,
                       current_world=self.v_c)
            if self.laws is None:
                row.update(f_hat=ctrl.f_hat, z1=ctrl.z1, z2=ctrl.z2, nu_d=ctrl.nu_d, nu_hat=ctrl.nu_hat,
                           w_hat_dot_norm=ctrl.w_hat_dot_norm)
            if plant.thrusters is not None:
                bank = plant.thrusters
                row.update(tau_cmd=tau_cmd, thrust_N=bank.thrust, thrust_saturated=bank.saturated)
            rec.write(k, **row)  # one call: the signals not given are NaN in that row
            if self.laws is not None:
                self._record_signals(k, t_s)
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

    def _channel_step(self, k: int, eta: np.ndarray, nu: np.ndarray) -> None:
        """The channel's step k in Python (events, switches, broadcasts, losses, deliveries) from the fleet's state
        at step k, before the laws. The native loop runs the other steps in C (auv_channel_step)."""
        ch = self.channel
        phi, phi_dot, t_s = self.leaders.at(k)
        changed, reweighted = ch.process(k, broadcasts(t_s, eta, nu, phi, phi_dot))
        if self.fanout is not None:
            self.fanout.load_held(ch.held, changed)
            if reweighted:
                self.fanout.set_weights(ch.weight)
        self._chan_next = ch.next_step(k + 1)

    def _call_laws(self, what: str, t_s: float) -> np.ndarray:
        """Every per-vehicle law's reset() or step() on its own measurement and inbox; tau (M, 3) after a step.

        Raises:
            LawRuntimeError: a law raised (the message carries its traceback).
        """
        tau, own, inbox, laws = self._tau, self.fanout.own, self.fanout.inbox, self.laws
        i = 0
        try:
            if what == "reset":
                for i, law in enumerate(laws):
                    law.reset(own[i], inbox[i])
            else:
                for i, law in enumerate(laws):
                    tau[i] = law.step(own[i], inbox[i])
        except Exception as e:  # the user's code: report it with its traceback, keep the record
            name = self.scenario.follower_names[i]
            raise LawRuntimeError(law_failure(name, f"{'resetting' if what == 'reset' else 'stepping'} at "
                                              f"t = {t_s:.3f} s", e), follower=name, t_s=t_s) from e
        return tau

    def _record_signals(self, k: int, t_s: float) -> None:
        """The laws' declared signals of step k into the record (after Recorder.write)."""
        j, arrays = k // self.recorder.every, self.recorder.arrays
        for name in self.signals:  # followers whose law does not declare a signal: NaN
            arrays[name][j] = np.nan
        i = 0
        try:
            for i, law in enumerate(self.laws):
                for name, value in law.signals_now().items():
                    if name not in self.signals:
                        raise KeyError(f"signals_now() returned {name!r}, which {type(law).__name__}.signals "
                                       "does not declare")
                    arrays[name][j, i] = value
        except Exception as e:
            name = self.scenario.follower_names[i]
            raise LawRuntimeError(law_failure(name, f"recording its signals at t = {t_s:.3f} s", e),
                                  follower=name, t_s=t_s) from e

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
        self.leaders.ensure(k, k + 1)
        fast.struct.k_base = self.leaders.k_base
        ch = self.channel
        if ch is not None and self.laws is None and (tau_fn is not None or ch.python_step(k) == k):
            fast.skip_channel(k)  # auv_loop_control runs no channel: Python runs this step's
            if ch.next_step(k) == k:
                eta, nu = self.plant.state()
                self._channel_step(k, eta, nu)
        if self.laws is not None:
            status = self._native_law_step(k, tau_fn)
        elif tau_fn is None:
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

    def _native_law_step(self, k: int, tau_fn: Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray] | None
                         ) -> int:
        """Control step k with per-vehicle laws: C measures and fills the inboxes, Python runs the laws, C records
        and steps the plant (the block's disturbances are already in fast.tau_w_seq)."""
        fast = self._fast
        ch = self.channel
        in_python = ch is not None and ch.python_step(k) == k  # an event or a switch: Python runs the step's channel
        if in_python:
            fast.skip_channel(k)
        fast.measure(k)  # with a channel, C runs its step k (it writes the inboxes of what it keeps)
        if in_python:
            self._channel_step(k, fast.eta, fast.nu)
        t0 = time.perf_counter()
        t_s = self.leaders.t[k - self.leaders.k_base]
        tau = self._call_laws("step", t_s)
        if tau_fn is not None:
            tau = _applied(tau_fn(tau.copy(), fast.eta.copy(), fast.nu.copy()), tau.shape)
        self._timings["law"] += time.perf_counter() - t0
        status = fast.finish(k, tau)
        if not status and k % self.recorder.every == 0:
            t0 = time.perf_counter()
            self._record_signals(k, float(t_s))
            self._timings["recording"] += time.perf_counter() - t0
        return status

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
        t_s = self.leaders.at(k)[2]
        raise DivergenceError(
            f"simulation diverged at t = {t_s:.3f} s: the command of {names[bad]} "
            "is not finite", t_s=t_s, vehicle=names[bad])

    def _run_block(self, n_block: int) -> None:
        """Control steps k .. k + n_block - 1 in one native call (no tau_fn)."""
        fast, k0 = self._fast, self.k
        assert fast is not None
        k1 = min(self.n_steps, k0 + n_block)
        ch = self.channel
        if ch is not None and self.laws is None:  # C runs the channel; Python the steps with events or switches
            if ch.python_step(k0) == k0:
                eta, nu = self.plant.state()
                self._channel_step(k0, eta, nu)
                fast.skip_channel(k0)
            k1 = min(k1, max(k0 + 1, ch.python_step(k0 + 1)))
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
        t0 = time.perf_counter()
        self.leaders.ensure(k0, k1)
        fast.struct.k_base = self.leaders.k_base
        self._timings["controller"] += time.perf_counter() - t0  # the leaders are part of "controller"
        try:
            if self.laws is None:
                status = fast.run(k0, k1)
            else:
                status = 0
                for k in range(k0, k1):
                    status = self._native_law_step(k, None)
                    if status:
                        break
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
        network = None
        if self.channel is not None:  # z1 from the true states (a law's own z1 uses what it holds), the channel's log
            arrays["z1"] = true_z1(self.channel, arrays)
            arrays.update(network_arrays(self.channel, arrays["t_s"]))
        elif self.laws is not None:  # eq. (58) from the true states (the DSC fleet law records its own, the same)
            arrays["z1"] = containment_error_record(arrays["eta"], arrays["leaders_eta"], self.graph.adjacency)
        arrays.update(derived_signals(arrays, self.graph))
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
        t = dict(self._timings)
        if self._fast is not None:
            for key, v in self._fast.timings().items():  # the C loop's own timers (since start())
                t[key] += v
        t["forces"] = self.plant.forces_s if self.profile else 0.0
        if wall_time_s is not None:
            t["loop"] = max(0.0, wall_time_s - sum(t[k] for k in ("controller", "law", "recording", "plant",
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
