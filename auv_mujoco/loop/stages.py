"""The stages of one control step, each an object with one job, and the parts every stepper shares.

A control step k of the reference loop runs these stages in this order (:func:`reference_stages` builds the list
once, in ``ClosedLoop.start``; a stage that does not apply, the channel of an ideal network, is left out):

    leaders      pose the leaders at t_k (LeadersTable)                          LeadersStage
    state        read the fleet's state eta, nu at t_k (Plant.state)             StateStage
    channel      the network's step k: broadcasts of that state, losses, arrivals ChannelNetwork (not ideal)
    measurement  what each law is given: its own measurement and its messages    MeasurementStage
    law          the command tau of every follower                               LawStage
    actuation    the hook tau_fn, the finite check, the thrusters' achieved force ActuationStage
    record       the sample of t_k into the Recorder                             RecordStage
    plant        integrate [t_k, t_k+1) with the force and the disturbance held  PlantStage
    inputs       draw the next disturbance and current                           InputsStage
    field        a spatial current field at each vehicle's new position (Python)  CurrentFieldStage

The record comes before the plant step because it samples the state at t_k, which the step overwrites, and
because a step that diverges must leave the record up to and including its own row. Every stage reads and writes
one :class:`StepState` and names the part of the profile it is timed in (``key``: TIMING_KEYS). A new stage (a
sensor model, an estimator, a safety filter) is a new object in that list.

The two ways the followers' laws run and the two kinds of network are objects chosen once, with the same methods
whatever they are, so that no stage branches on them:

* :class:`FleetLawCall` (the batched law of the whole fleet, on a :class:`controllers.messages.Messages`) or
  :class:`VehicleLawCall` (one :class:`controllers.interface.Law` per follower, on its own inbox);
* :class:`IdealNetwork` (every follower hears its in-neighbours' broadcasts of the same step) or
  :class:`ChannelNetwork` (an acoustic :class:`auv_mujoco.world.channel.Channel`: each receiver uses the message
  it holds, through the channel's held-message view).

The native steppers (:mod:`auv_mujoco.loop.steppers`) run the leaders, state, measurement, law (batched),
actuation, record and plant stages in C, and use the same law call, network and inputs objects around it. Each
built-in stage says so with ``in_c = True``; a stage without it (:func:`runs_in_c`) sends its run to the
reference stepper.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from auv_mujoco.errors import CommandError, ConfigError, DivergenceError, LawRuntimeError
from auv_mujoco.loop.fanout import Fanout, broadcasts
from auv_mujoco.loop.laws import law_failure
from auv_mujoco.loop.leaders_table import LeadersTable
from auv_mujoco.loop.recorder import Recorder
from auv_mujoco.plant.fleet import Plant
from auv_mujoco.plant.hydrodynamics import unknown_dynamics
from auv_mujoco.world.channel import Channel
from auv_mujoco.world.current_grid import OutsideGrid
from auv_mujoco.world.current_models import CurrentField
from auv_mujoco.world.currents import Current
from auv_mujoco.world.disturbance_kinds import Disturbance
from auv_mujoco.world.graph import Graph
from controllers.dsc import NeuralDSC
from controllers.interface import Law, LawError, Signal, check_command
from controllers.messages import HELD_SIZE, MSG_ETA_DOT_SLICE, MSG_ETA_SLICE, Messages
from controllers.planar import DOF

TauFn = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]
"""A hook ``tau_applied = tau_fn(tau_law, eta, nu)`` acting between the law and the plant."""

_NONE = np.zeros((0, DOF))
_COMMAND_SHAPE = (DOF,)
"""A law's command: a body-frame [X, Y, N]."""


@dataclass(slots=True, eq=False)
class StepState:
    """What the stages of control step k have computed so far (each writes its own fields, in stage order)."""

    k: int = 0
    t_s: float = 0.0
    phi: np.ndarray = field(default_factory=lambda: _NONE)
    """(L, 3) the leaders' poses at t_k."""
    phi_dot: np.ndarray = field(default_factory=lambda: _NONE)
    """(L, 3) the leaders' world-frame rates at t_k."""
    eta: np.ndarray = field(default_factory=lambda: _NONE)
    """(M, 3) the followers' poses at t_k (psi wrapped)."""
    nu: np.ndarray = field(default_factory=lambda: _NONE)
    """(M, 3) the followers' body velocities at t_k."""
    messages: Messages | None = None
    """The batched law's input of this step (None with per-vehicle laws, whose inboxes are the Fanout's)."""
    tau_law: np.ndarray = field(default_factory=lambda: _NONE)
    """(M, 3) the laws' command."""
    tau_cmd: np.ndarray = field(default_factory=lambda: _NONE)
    """(M, 3) the command after the hook (what the thrusters are asked for)."""
    tau: np.ndarray = field(default_factory=lambda: _NONE)
    """(M, 3) the force applied over [t_k, t_k+1) (the thrusters' achieved force, or tau_cmd without them)."""
    tau_fn: TauFn | None = None
    """This step's hook (ClosedLoop.step's argument), or None."""


def applied(tau: object, shape: tuple[int, ...]) -> np.ndarray:
    """The command a tau_fn hook returned, as a float array of the law's shape."""
    out = np.asarray(tau, dtype=float)
    if out.shape != shape:
        raise ValueError(f"tau_fn must return an array of shape {shape}, got {out.shape}")
    return out


def bad_command(names: Sequence[str], t_s: float, bad: int) -> DivergenceError:
    """The error of a non-finite command of follower ``bad`` at t_s."""
    return DivergenceError(f"simulation diverged at t = {t_s:.3f} s: the command of {names[bad]} is not finite",
                           t_s=t_s, vehicle=names[bad])


# ---------------------------------------------------------------------------------------------- inputs
class Inputs:
    """The disturbance tau_w and the ocean current V_c held over the present control step, and their draws.

    The current is a time model (``current``: uniform or tidal, the same V_c (3,) at every vehicle, drawn here)
    or a spatial field (``field``: V_c (M, 3) at each vehicle's position, which :meth:`evaluate_field` updates,
    called by the :class:`CurrentFieldStage`), or neither (still water)."""

    def __init__(self, disturbance: Disturbance, current: Current | None, plant: Plant,
                 field: CurrentField | None = None) -> None:
        self.disturbance, self.current, self.plant, self.field = disturbance, current, plant, field
        self.v_c = current.velocity_world if current is not None else np.zeros(DOF)
        """(3,) the world-frame current of the present step (zeros in still water), or (M, 3) each vehicle's
        with a spatial field."""
        plant.set_current(self.v_c if current is not None else None)
        if field is not None:
            self.evaluate_field(0.0)
        self.tau_w = disturbance.value
        """(M, 3) the disturbance of the present step."""

    def evaluate_field(self, t_s: float) -> None:
        """V_c of the spatial field at each vehicle's present position and t_s, given to the plant."""
        x_m, y_m = self.plant.position_xy()
        try:
            self.v_c = self.field.velocity_world(x_m, y_m, t_s)
        except OutsideGrid as e:
            who = f"{self.plant.names[e.vehicle]} " if e.vehicle >= 0 else ""
            raise ConfigError(f"current.out_of_grid: at t = {t_s:.3f} s {who}{e} (out_of_grid = \"error\")") from None
        self.plant.set_current(self.v_c)

    def advance(self) -> None:
        """The next step's disturbance and current (the plant is given the current). A spatial field's V_c is
        read back from the plant, where the C core puts it on the native paths (the field stage follows this
        one on the reference path)."""
        self.tau_w = self.disturbance.advance()
        if self.current is not None:
            self.v_c = self.current.advance()
            self.plant.set_current(self.v_c)
        elif self.field is not None:
            self.v_c = self.plant.current_world.copy()

    def fill_block(self, tau_w_seq: np.ndarray, current_seq: np.ndarray | None, n: int) -> None:
        """Rows 0 .. n - 1 of a native block's sequences: the present step's values, then the next n - 1 draws."""
        tau_w_seq[0] = self.tau_w
        self.disturbance.take(n - 1, out=tau_w_seq[1:n])
        if current_seq is not None:
            current_seq[0] = self.v_c
            for i in range(1, n):
                current_seq[i] = self.current.advance()

    def resume(self, tau_w_seq: np.ndarray, current_seq: np.ndarray | None, j: int) -> None:
        """The present step is row j of the block just run (a block that stopped early)."""
        self.tau_w = tau_w_seq[j].copy()
        if current_seq is not None:
            self.v_c = current_seq[j].copy()
        elif self.field is not None:
            self.v_c = self.plant.current_world.copy()


# ---------------------------------------------------------------------------------------------- networks
class IdealNetwork:
    """Every follower hears its in-neighbours' broadcasts of the same control step (the graph's edges)."""

    channel = None

    def __init__(self, graph: Graph, leaders: LeadersTable) -> None:
        self.adjacency = graph.adjacency
        self.leaders = leaders

    def start(self, eta: np.ndarray, nu: np.ndarray, fanout: Fanout | None) -> None:
        """Nothing to exchange before t = 0."""

    def messages(self, t_s: float, eta: np.ndarray, nu: np.ndarray, phi: np.ndarray, phi_dot: np.ndarray
                 ) -> Messages:
        """The batched law's input: the nodes' present broadcasts."""
        return Messages(self.adjacency, eta, nu, phi, phi_dot)

    def fill(self, fanout: Fanout, s: StepState, tau_applied: np.ndarray | None) -> None:
        """The per-vehicle measurements and inboxes of the present broadcasts."""
        fanout.update(s.t_s, s.eta, s.nu, s.phi, s.phi_dot, tau_applied)

    # the native loop's channel hooks: nothing to do without a channel
    def python_step(self, k: int) -> bool:
        return False

    def before_native_step(self, fast: object, k: int, hook: bool, state: Callable[[], tuple]) -> None:
        pass

    def native_block_end(self, fast: object, k0: int, k1: int, state: Callable[[], tuple]) -> int:
        return k1


class ChannelNetwork:
    """An acoustic channel: each receiver uses the message it holds on each in-edge (the channel's held view)."""

    key = "controller"
    in_c = True

    def __init__(self, channel: Channel, leaders: LeadersTable, fanout: Fanout | None) -> None:
        self.channel = channel
        self.leaders = leaders
        self.fanout = fanout
        self._next = 0

    def start(self, eta: np.ndarray, nu: np.ndarray, fanout: Fanout | None) -> None:
        """Every receiver holds its in-neighbours' state at t = 0; the inboxes start from it."""
        ch = self.channel
        phi0, phid0, _ = self.leaders.at(0)
        ch.start(broadcasts(0.0, eta, nu, phi0, phid0))
        self._next = 0
        if fanout is not None:
            fanout.set_weights(ch.weight)  # the topology in force at t = 0 (a run may have switched)
            fanout.load_held(ch.held, np.arange(ch.n_edges))

    def __call__(self, s: StepState) -> None:
        """The channel stage of the reference loop: the channel's step k, when one is due."""
        if s.k >= self._next:
            self.process(s.k, s.eta, s.nu)

    def process(self, k: int, eta: np.ndarray, nu: np.ndarray) -> None:
        """The channel's step k in Python (events, switches, broadcasts, losses, deliveries) from the fleet's state
        at step k, before the laws. The native loop runs the other steps in C (auv_channel_step)."""
        ch = self.channel
        phi, phi_dot, t_s = self.leaders.at(k)
        changed, reweighted = ch.process(k, broadcasts(t_s, eta, nu, phi, phi_dot))
        if self.fanout is not None:
            self.fanout.load_held(ch.held, changed)
            if reweighted:
                self.fanout.set_weights(ch.weight)
        self._next = ch.next_step(k + 1)

    def messages(self, t_s: float, eta: np.ndarray, nu: np.ndarray, phi: np.ndarray, phi_dot: np.ndarray
                 ) -> Messages:
        """The batched law's input: each receiver's held messages (the channel's view at t_s), current weights."""
        ch = self.channel
        m, n = len(eta), len(eta) + len(phi)
        a = np.zeros((m, n))
        a[ch.receiver, ch.sender] = ch.weight
        held = np.zeros((m, n, HELD_SIZE))
        pose, rate = ch.held_view(t_s)
        held[ch.receiver, ch.sender, MSG_ETA_SLICE] = pose
        held[ch.receiver, ch.sender, MSG_ETA_DOT_SLICE] = rate
        return Messages(a, eta, nu, phi, phi_dot, held=held)

    def fill(self, fanout: Fanout, s: StepState, tau_applied: np.ndarray | None) -> None:
        """The per-vehicle measurements (the inboxes change on deliveries only, in :meth:`process`)."""
        fanout.update_own(s.t_s, s.eta, s.nu, tau_applied)

    # the native loop's channel hooks: C runs the channel's steps except those with events or switches
    def python_step(self, k: int) -> bool:
        """Whether Python runs the channel's step k (an event or a topology switch falls on it)."""
        return self.channel.python_step(k) == k

    def before_native_step(self, fast: object, k: int, hook: bool, state: Callable[[], tuple]) -> None:
        """Before one native step of the batched law: Python runs the channel's step k when it must (an event, a
        switch, or a hook between the law and the plant, which auv_loop_control cannot run around)."""
        ch = self.channel
        if hook or ch.python_step(k) == k:
            fast.skip_channel(k)
            if ch.next_step(k) == k:
                self.process(k, *state())

    def native_block_end(self, fast: object, k0: int, k1: int, state: Callable[[], tuple]) -> int:
        """The end of a native block from k0: Python runs step k0 when it must; the block stops before the next
        step that Python must run."""
        ch = self.channel
        if ch.python_step(k0) == k0:
            self.process(k0, *state())
            fast.skip_channel(k0)
        return min(k1, max(k0 + 1, ch.python_step(k0 + 1)))


Network = IdealNetwork | ChannelNetwork


# ---------------------------------------------------------------------------------------------- law calls
class FleetLawCall:
    """The batched law of the whole fleet (PNDSC/NDSC): one call for every follower, on a Messages."""

    key = "controller"
    signals: dict[str, Signal]

    def __init__(self, controller: NeuralDSC, network: Network, signals: dict[str, Signal]) -> None:
        self.controller, self.network, self.signals = controller, network, signals

    def measure(self, s: StepState) -> None:
        s.messages = self.network.messages(s.t_s, s.eta, s.nu, s.phi, s.phi_dot)

    def reset(self, s: StepState) -> None:
        self.measure(s)
        self.controller.reset(s.eta, s.nu, s.messages)

    def step(self, s: StepState) -> np.ndarray:
        return self.controller.step(s.eta, s.nu, s.messages)

    def record_row(self, row: dict, s: StepState) -> None:
        """The law's own signals of this step into the recorder's row."""
        c = self.controller
        row.update(f_hat=c.f_hat, z1=c.z1, z2=c.z2, nu_d=c.nu_d, nu_hat=c.nu_hat, w_hat_dot_norm=c.w_hat_dot_norm)

    def record_signals(self, k: int, t_s: float) -> None:
        """Nothing beyond the row (record_row)."""


class VehicleLawCall:
    """One per-vehicle Law per follower, each on its own measurement and inbox (a Fanout's buffers)."""

    key = "law"

    def __init__(self, laws: list[Law], fanout: Fanout, network: Network, plant: Plant, recorder_of: Callable,
                 signals: dict[str, Signal], names: Sequence[str]) -> None:
        self.laws, self.fanout, self.network, self.plant = laws, fanout, network, plant
        self.signals, self.names = signals, names
        self._recorder_of = recorder_of
        self._tau = np.zeros((len(laws), DOF))
        self._rows_of: dict[str, np.ndarray] | None = None  # the recorder arrays self._rows views
        self._rows: dict[str, tuple[memoryview, int, bool]] = {}
        self._declared = [frozenset(sig.name for sig in law.signals) for law in laws]
        """Per follower, the signals its law declares (it must return exactly these)."""
        self._undeclared = [tuple(n for n in signals if n not in own) for own in self._declared]
        """Per follower, the fleet's other signals: NaN in its column."""
        self.sonar: Any = None
        """The safety filters' sonars (auv_mujoco.loop.sonar.Sonar), read before the laws' step; None: none."""

    def measure(self, s: StepState) -> None:
        self.network.fill(self.fanout, s, self.plant.tau)

    def reset(self, s: StepState) -> None:
        self.network.fill(self.fanout, s, None)
        if self.sonar is not None:
            self.sonar.reset()
            self.sonar.sense(s.eta, s.phi)
        self.call("reset", 0.0)

    def step(self, s: StepState) -> np.ndarray:
        if self.sonar is not None:
            self.sonar.sense(s.eta, s.phi)
        return self.call("step", s.t_s).copy()

    def call(self, what: str, t_s: float) -> np.ndarray:
        """Every law's reset() or step() on its own measurement and inbox; tau (M, 3) after a step (a buffer
        overwritten by the next call).

        Raises:
            LawRuntimeError: a law raised (the message carries its traceback).
        """
        tau, own, inbox, laws = self._tau, self.fanout.own, self.fanout.inbox, self.laws
        i, out = 0, None
        try:
            if what == "reset":
                for i, law in enumerate(laws):
                    law.reset(own[i], inbox[i])
            else:
                for i, law in enumerate(laws):
                    out = law.step(own[i], inbox[i])
                    if type(out) is np.ndarray and out.shape == _COMMAND_SHAPE and out.dtype == np.float64:
                        tau[i] = out
                    else:
                        tau[i] = check_command(out)
        except LawError as e:  # the command is not a (3,) array of real numbers
            name = self.names[i]
            raise CommandError(f"the law of {name} at t = {t_s:.3f} s: {e}", t_s=t_s, vehicle=name) from None
        except KeyboardInterrupt:  # the user's Ctrl-C, wherever it lands
            raise
        except BaseException as e:  # the user's code (SystemExit too): report it with its traceback, keep the record
            raise self._raised(i, "resetting" if what == "reset" else "stepping", t_s, e) from e
        return tau

    def record_row(self, row: dict, s: StepState) -> None:
        """Nothing in the row: the laws' signals are written after it (record_signals)."""

    def signal_values(self, t_s: float) -> list[Mapping[str, Any]]:
        """Every law's ``signals_now()`` of this step, in follower order: the laws' own code, which a stepper
        times as the laws' (:meth:`record_signals` then copies the values).

        Raises:
            LawRuntimeError: a law raised (the message carries its traceback).
        """
        out: list[Mapping[str, Any]] = []
        try:
            for law in self.laws:
                out.append(law.signals_now())
        except KeyboardInterrupt:
            raise
        except BaseException as e:  # the user's code
            raise self._raised(len(out), "computing its signals", t_s, e) from e
        return out

    def record_signals(self, k: int, t_s: float, values: Sequence[Mapping[str, Any]] | None = None) -> None:
        """The laws' declared signals of step k into the record (after Recorder.write): each value a law returns
        at its follower's place in row k // every; NaN for a signal the follower's law does not declare.
        ``values``: :meth:`signal_values` of this step, taken now if None.

        A law's ``signals_now()`` returns every signal it declares and no other (else LawRuntimeError, naming
        them). A value is copied through a flat memoryview of its array (about 0.3 us, against 0.7 us for
        numpy's ``arrays[name][j, i] = value``); a value the view refuses (a list, another dtype, a shape to
        broadcast) goes through numpy's assignment, with numpy's conversions and errors."""
        rec = self._recorder_of()
        if self._rows_of is not rec.arrays:
            self._rows_of = rec.arrays
            self._rows = {name: (memoryview(rec.arrays[name].reshape(-1)), math.prod(sig.shape), not sig.shape)
                          for name, sig in self.signals.items()}
        if values is None:
            values = self.signal_values(t_s)
        rows, arrays, declared, undeclared = self._rows, rec.arrays, self._declared, self._undeclared
        j, m, i = k // rec.every, len(self.laws), 0
        try:
            for i, law in enumerate(self.laws):
                given, own = values[i], declared[i]
                for name, value in given.items():
                    if name not in own:
                        raise KeyError(f"signals_now() returned {name!r}, which {type(law).__name__}.signals "
                                       "does not declare")
                    flat, size, scalar = rows[name]
                    at = (j * m + i) * size
                    try:
                        if scalar:
                            flat[at] = value
                        else:
                            flat[at:at + size] = value
                    except (TypeError, ValueError):
                        try:
                            arrays[name][j, i] = value
                        except (TypeError, ValueError) as e:
                            raise ValueError(f"signals_now()[{name!r}]: {type(law).__name__}.signals declares shape "
                                             f"{tuple(self.signals[name].shape)} of numbers, got "
                                             f"{type(value).__name__} {value!r:.60} ({e})") from None
                if len(given) != len(own):
                    missing = ", ".join(repr(n) for n in own if n not in given)
                    raise KeyError(f"signals_now() did not return {missing}, which {type(law).__name__}.signals "
                                   "declares (return NaN for a value it does not have)")
                for name in undeclared[i]:
                    arrays[name][j, i] = np.nan
        except KeyboardInterrupt:
            raise
        except BaseException as e:
            raise self._raised(i, "recording its signals", t_s, e) from e

    def _raised(self, i: int, doing: str, t_s: float, e: BaseException) -> LawRuntimeError:
        """The error of follower i's law raising ``e`` while ``doing`` at t_s (its traceback in the message)."""
        name = self.names[i]
        return LawRuntimeError(law_failure(name, f"{doing} at t = {t_s:.3f} s", e), follower=name, t_s=t_s)


LawCall = FleetLawCall | VehicleLawCall


# ---------------------------------------------------------------------------------------------- stages
class LeadersStage:
    """Pose the leaders at t_k."""

    key = "controller"
    in_c = True

    def __init__(self, leaders: LeadersTable, plant: Plant) -> None:
        self.leaders, self.plant = leaders, plant

    def __call__(self, s: StepState) -> None:
        s.phi, s.phi_dot, s.t_s = self.leaders.at(s.k)
        self.plant.set_leaders(s.phi)


class StateStage:
    """Read the fleet's state at t_k."""

    key = "controller"
    in_c = True

    def __init__(self, plant: Plant) -> None:
        self.plant = plant

    def __call__(self, s: StepState) -> None:
        s.eta, s.nu = self.plant.state()


class MeasurementStage:
    """What each law is given this step (the law call's measure: a Messages, or the inboxes)."""

    key = "controller"
    in_c = True

    def __init__(self, law: LawCall) -> None:
        self.measure = law.measure

    def __call__(self, s: StepState) -> None:
        self.measure(s)


class LawStage:
    """The laws' command."""

    in_c = True

    def __init__(self, law: LawCall) -> None:
        self.key = law.key
        self.step = law.step

    def __call__(self, s: StepState) -> None:
        s.tau_law = self.step(s)


class ActuationStage:
    """The hook, the finite check and the thrusters: what is applied over the step."""

    key = "controller"
    in_c = True

    def __init__(self, plant: Plant, names: Sequence[str]) -> None:
        self.plant, self.names = plant, names

    def __call__(self, s: StepState) -> None:
        tau = s.tau_law
        if s.tau_fn is not None:
            tau = applied(s.tau_fn(tau, s.eta, s.nu), tau.shape)
        if not np.isfinite(tau).all():
            raise bad_command(self.names, s.t_s, int(np.argmax(~np.isfinite(tau).all(axis=1))))
        s.tau_cmd = tau
        s.tau = self.plant.actuate(tau)  # the thrusters' achieved force (tau itself without thrusters)


class RecordStage:
    """The sample of t_k (one row in `every`): the state, the inputs, the unknown dynamics, the law's signals."""

    key = "recording"
    in_c = True

    def __init__(self, recorder: Recorder, plant: Plant, inputs: Inputs, mass_nominal: np.ndarray, law: LawCall
                 ) -> None:
        self.recorder, self.plant, self.inputs, self.mass_nominal = recorder, plant, inputs, mass_nominal
        self.law = law
        self._parts = [law.record_row]
        if plant.thrusters is not None:
            self._parts.append(self._thrusters)
        self._after = law.record_signals

    def _thrusters(self, row: dict, s: StepState) -> None:
        bank = self.plant.thrusters
        row.update(tau_cmd=s.tau_cmd, thrust_N=bank.thrust, thrust_saturated=bank.saturated)

    def __call__(self, s: StepState) -> None:
        rec = self.recorder
        if not rec.wants(s.k):
            return
        plant, inp = self.plant, self.inputs
        tau_w = inp.tau_w
        f = unknown_dynamics(s.nu, s.tau, tau_w, plant.fleet, self.mass_nominal, plant.current_body())
        row = {"t_s": s.t_s, "eta": s.eta, "nu": s.nu, "tau": s.tau, "tau_w": tau_w, "f": f, "leaders_eta": s.phi,
               "leaders_eta_dot": s.phi_dot, "current_world": inp.v_c}
        for part in self._parts:
            part(row, s)
        rec.write(s.k, **row)  # one call: the signals not given are NaN in that row
        self._after(s.k, s.t_s)


class PlantStage:
    """Integrate the control period with the applied force and the disturbance held."""

    key = "plant"
    in_c = True

    def __init__(self, plant: Plant, inputs: Inputs, substeps: int) -> None:
        self.plant, self.inputs, self.substeps = plant, inputs, substeps

    def __call__(self, s: StepState) -> None:
        self.plant.step(s.tau, self.inputs.tau_w, nstep=self.substeps)


class InputsStage:
    """Draw the next step's disturbance and current."""

    key = "disturbances"
    in_c = True

    def __init__(self, inputs: Inputs) -> None:
        self.advance = inputs.advance

    def __call__(self, s: StepState) -> None:
        self.advance()


class CurrentFieldStage:
    """A spatial current field: V_c at each vehicle's position after the plant step, at t_k+1, held over the next
    step."""

    key = "disturbances"

    def __init__(self, inputs: Inputs, dt_s: float) -> None:
        self.inputs, self.dt_s = inputs, dt_s
        self.in_c = getattr(inputs.field, "c_kind", 0) > 0
        """The C core evaluates the vortex, the shear layer and the grid itself, bit for bit (a grid's step that
        needs another window comes back to :meth:`Inputs.evaluate_field`); a user's field is Python only, and its
        scenarios run the reference stepper."""

    def __call__(self, s: StepState) -> None:
        self.inputs.evaluate_field((s.k + 1) * self.dt_s)


Stage = Callable[[StepState], None]
"""A stage: called with the step's state; its ``key`` attribute names its part of the profile, and ``in_c = True``
says that the native steppers run its counterpart in C (a stage without it runs only in the reference loop)."""


def runs_in_c(stages: Sequence[Stage]) -> bool:
    """Whether the native steppers can run this control step: every stage has its C counterpart (``in_c``). A
    scenario with a Python-only stage (a new sensor model, say, before its C code exists) runs the reference
    stepper, whatever AUV_MUJOCO_NATIVE asks."""
    return all(getattr(stage, "in_c", False) for stage in stages)


def reference_stages(*, leaders: LeadersTable, plant: Plant, network: Network, law: LawCall, recorder: Recorder,
                     inputs: Inputs, mass_nominal: np.ndarray, substeps: int, names: Sequence[str],
                     dt_s: float = 0.0) -> list[Stage]:
    """The reference loop's control step, stage by stage (the module docstring's list; the field stage only with
    a spatial current field, whose times are multiples of dt_s)."""
    stages: list[Stage] = [LeadersStage(leaders, plant), StateStage(plant)]
    if isinstance(network, ChannelNetwork):
        stages.append(network)
    stages += [MeasurementStage(law), LawStage(law), ActuationStage(plant, names),
               RecordStage(recorder, plant, inputs, mass_nominal, law), PlantStage(plant, inputs, substeps),
               InputsStage(inputs)]
    if inputs.field is not None:
        stages.append(CurrentFieldStage(inputs, dt_s))
    return stages
