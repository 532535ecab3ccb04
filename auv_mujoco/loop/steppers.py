"""The steppers: one object per way of running the control step, chosen once in ``ClosedLoop.start``.

* :class:`ReferenceStepper`: the stages of :mod:`auv_mujoco.loop.stages`, in Python (numpy law, ``Plant.step``),
  whatever the law call and the network.
* :class:`NativeFleetStepper`: the batched law in C (``auv_loop_*``): one C call per control step (two with a
  ``tau_fn`` hook, which acts between the law and the plant), or one per block of control steps with the
  disturbances of the block drawn beforehand from the same generators.
* :class:`NativeVehicleStepper`: per-vehicle laws around C: C poses the leaders, measures and fills the inboxes
  (and runs the channel), Python calls the laws, C records and steps the plant.

Both native steppers produce the reference's numbers bit for bit (tests/test_native.py). The network (ideal or
a channel) and the law call are objects with the same methods whatever they are, so no step branches on them.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from auv_mujoco.loop.leaders_table import LeadersTable
from auv_mujoco.loop.profiler import Profiler
from auv_mujoco.loop.recorder import Recorder
from auv_mujoco.loop.stages import (
    FleetLawCall,
    Inputs,
    Network,
    Stage,
    StepState,
    TauFn,
    VehicleLawCall,
    applied,
    bad_command,
)
from auv_mujoco.plant.fleet import Plant

__all__ = ["NativeFleetStepper", "NativeVehicleStepper", "ReferenceStepper"]


class Clock:
    """The index k of the next control step (ClosedLoop.k), shared by the loop and its stepper."""

    __slots__ = ("k",)

    def __init__(self) -> None:
        self.k = 0


class ReferenceStepper:
    """The stages of the control step in Python, one after the other, each timed in its own part."""

    blocks = False
    """run() calls step() once per control step (no native blocks)."""

    def __init__(self, stages: Sequence[Stage], clock: Clock, profiler: Profiler) -> None:
        self.stages = [(stage, stage.key) for stage in stages]
        self.clock, self.profiler = clock, profiler
        self.state = StepState()

    def step(self, tau_fn: TauFn | None) -> None:
        s = self.state
        s.k, s.tau_fn = self.clock.k, tau_fn
        prof = self.profiler
        prof.mark()
        for stage, key in self.stages:
            stage(s)
            prof.lap(key)
        self.clock.k = s.k + 1

    def sync(self) -> None:
        """Nothing: the Python stages keep the counters themselves."""

    def native_timings(self) -> dict[str, float] | None:
        return None


class _NativeStepper:
    """What both native steppers share: the block's inputs, the leaders' window, the counters, the failures."""

    blocks = True
    """run() calls block(): many control steps per native call."""

    def __init__(self, fast: Any, *, clock: Clock, n_steps: int, leaders: LeadersTable, inputs: Inputs,
                 network: Network, plant: Plant, recorder: Recorder, names: Sequence[str], profiler: Profiler
                 ) -> None:
        self.fast, self.clock, self.n_steps = fast, clock, n_steps
        self.leaders, self.inputs, self.network, self.plant = leaders, inputs, network, plant
        self.recorder, self.names, self.profiler = recorder, names, profiler

    # ------------------------------------------------------------------ one step
    def step(self, tau_fn: TauFn | None) -> None:
        fast, k = self.fast, self.clock.k
        if k >= self.n_steps:
            raise IndexError(f"ClosedLoop.step: the run is over (k = {k} = n_steps); call start() to run again")
        fast.tau_w_seq[0] = self.inputs.tau_w
        if fast.current_seq is not None:
            fast.current_seq[0] = self.inputs.v_c
        fast.struct.seq_k0 = k
        self.leaders.ensure(k, k + 1)
        fast.struct.k_base = self.leaders.k_base
        status = self._one(k, tau_fn)
        self.recorder.count = int(fast.struct.rec_count)
        if status:
            self._raise(status, k)
        prof = self.profiler
        prof.mark()
        self.inputs.advance()
        self.clock.k = k + 1
        prof.lap("disturbances")

    def _one(self, k: int, tau_fn: TauFn | None) -> int:
        raise NotImplementedError

    # ------------------------------------------------------------------ a block of steps
    def block(self, n_block: int) -> None:
        """Control steps k .. k + n_block - 1 (fewer when the channel needs Python at a step), no hook."""
        fast, k0, prof = self.fast, self.clock.k, self.profiler
        k1 = self._block_end(k0, min(self.n_steps, k0 + n_block))
        prof.mark()
        self.inputs.fill_block(fast.tau_w_seq, fast.current_seq, k1 - k0)
        fast.struct.seq_k0 = k0
        prof.lap("disturbances")
        self.leaders.ensure(k0, k1)
        fast.struct.k_base = self.leaders.k_base
        prof.lap("controller")  # the leaders are part of "controller"
        try:
            status = self._many(k0, k1)
        finally:
            self.sync()
        if status:
            self.inputs.resume(fast.tau_w_seq, fast.current_seq, self.clock.k - k0)
            self._raise(status, self.clock.k)
        prof.mark()
        self.inputs.advance()
        prof.lap("disturbances")

    def _block_end(self, k0: int, k1: int) -> int:
        return k1

    def _many(self, k0: int, k1: int) -> int:
        raise NotImplementedError

    # ------------------------------------------------------------------ counters and failures
    def sync(self) -> None:
        """Step counter and recorder count from the C loop (idempotent: also after a Ctrl-C mid-update)."""
        self.clock.k = int(self.fast.struct.k_done)
        self.recorder.count = int(self.fast.struct.rec_count)

    def native_timings(self) -> dict[str, float]:
        return self.fast.timings()

    def _raise(self, status: int, k: int) -> None:
        fast = self.fast
        if status == 1:
            raise bad_command(self.names, self.leaders.at(k)[2], int(fast.struct.bad))
        self.plant.raise_diverged(float(fast.struct.t_before), bool(fast.struct.warned))


class NativeFleetStepper(_NativeStepper):
    """The batched law, measurement, record and plant in C; the channel's event and switch steps in Python."""

    def __init__(self, fast: Any, law: FleetLawCall, **kw: Any) -> None:
        super().__init__(fast, **kw)
        self.law = law

    def _one(self, k: int, tau_fn: TauFn | None) -> int:
        fast = self.fast
        self.network.before_native_step(fast, k, tau_fn is not None, self.plant.state)
        if tau_fn is None:
            return fast.run(k, k + 1)
        fast.control(k)
        prof = self.profiler
        prof.mark()
        fast.tau_applied[...] = applied(tau_fn(fast.tau_law.copy(), fast.eta.copy(), fast.nu.copy()),
                                        fast.tau_law.shape)
        prof.lap("controller")
        return fast.finish(k, fast.tau_applied)

    def _block_end(self, k0: int, k1: int) -> int:
        return self.network.native_block_end(self.fast, k0, k1, self.plant.state)

    def _many(self, k0: int, k1: int) -> int:
        return self.fast.run(k0, k1)


class NativeVehicleStepper(_NativeStepper):
    """Per-vehicle laws in Python between C's measurement (and channel) and C's record and plant step."""

    def __init__(self, fast: Any, law: VehicleLawCall, **kw: Any) -> None:
        super().__init__(fast, **kw)
        self.law = law
        self.every = self.recorder.every

    def _one(self, k: int, tau_fn: TauFn | None) -> int:
        """Control step k: C measures and fills the inboxes, Python runs the laws, C records and steps the plant
        (the block's disturbances are already in fast.tau_w_seq)."""
        fast, network = self.fast, self.network
        in_python = network.python_step(k)  # an event or a switch: Python runs the step's channel
        if in_python:
            fast.skip_channel(k)
        fast.measure(k)  # with a channel, C runs its step k (it writes the inboxes of what it keeps)
        if in_python:
            network.process(k, fast.eta, fast.nu)
        prof = self.profiler
        prof.mark()
        leaders = self.leaders
        t_s = float(leaders.t[k - leaders.k_base])
        law = self.law
        if law.sonar is not None:
            law.sonar.sense(fast.eta, leaders.phi[k - leaders.k_base])
        tau = law.call("step", t_s)
        values = law.signal_values(t_s) if k % self.every == 0 else None  # the laws' code: their time
        if tau_fn is not None:
            tau = applied(tau_fn(tau.copy(), fast.eta.copy(), fast.nu.copy()), tau.shape)
        prof.lap("law")
        status = fast.finish(k, tau)
        if not status and values is not None:
            prof.mark()
            law.record_signals(k, t_s, values)
            prof.lap("recording")
        return status

    def _many(self, k0: int, k1: int) -> int:
        status = 0
        for k in range(k0, k1):
            status = self._one(k, None)
            if status:
                break
        return status

