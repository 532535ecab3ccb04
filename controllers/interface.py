"""The per-vehicle controller interface: what one follower's law receives, and what it gives back.

A law is one object per follower (:class:`Law`). At every control step the testbed calls
``law.step(own, inbox)`` with

* ``own``: a :class:`Measurement`, the follower's own pose eta (world), body velocity nu and the time;
* ``inbox``: a tuple of :class:`Message`, one per in-neighbour (followers first, then leaders, in scenario
  order), each holding what that neighbour broadcast (its pose, rates), its edge weight a_ij and the time it
  was sent;

and the law returns its body-frame command tau (3,) [N, N, N m]. Nothing else reaches it: the arrays it is
handed belong to it alone (read-only views of buffers of its own, overwritten in place at every step, never
views of a fleet-wide array), and :class:`LawContext` carries only its own name, vehicle and edge list.

A law declares the internal signals it wants recorded (:class:`Signal`: name, shape, unit); the testbed asks
for their values after every recorded step (:meth:`Law.signals_now`) and stores them in ``trajectory.npz``,
the Rerun recording and the figures like its own.

This module never imports mujoco or auv_mujoco (docs/controllers.md is the user guide).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from controllers.messages import MSG_ETA, MSG_ETA_DOT, MSG_NU, MSG_SENT, MSG_SIZE
from controllers.planar import DOF

__all__ = ["Law", "LawContext", "LawError", "Measurement", "Message", "NoParams", "Signal", "VehicleModel",
           "check_command", "OWN_ETA", "OWN_NU", "OWN_T", "OWN_TAU", "OWN_SIZE"]

OWN_ETA, OWN_NU, OWN_T, OWN_TAU = 0, DOF, 2 * DOF, 2 * DOF + 1
"""Offsets in a follower's own-measurement buffer (:class:`Measurement`): its pose eta (DOF), body velocity nu
(DOF), the time t (1) and the force its thrusters achieved over the previous step, tau_applied (DOF)
(AUV_OWN_* in auv_native.h)."""
OWN_SIZE = OWN_TAU + DOF
"""Doubles per own-measurement buffer."""


class LawError(ValueError):
    """A law that cannot be built or used (bad parameters, bad signal declaration); names the key."""


def _read_only(buffer: np.ndarray | None, size: int, what: str) -> np.ndarray:
    """A read-only array over ``buffer`` (float64, (size,)), which numpy will not let anyone make writable (its
    base is a read-only memoryview); a NaN-filled buffer of its own when None."""
    buf = np.full(size, np.nan) if buffer is None else buffer
    if not (isinstance(buf, np.ndarray) and buf.dtype == np.float64 and buf.shape == (size,)
            and buf.flags.c_contiguous):
        raise LawError(f"{what}: the buffer must be a C-contiguous float64 array of shape ({size},)")
    return np.frombuffer(memoryview(buf).toreadonly(), dtype=np.float64)


class Measurement:
    """One follower's own measurement at a control step (the testbed overwrites it in place every step).

    Attributes:
        t_s: time [s].
        eta: (3,) pose [x north, y east, psi] in the world frame [m, m, rad], psi wrapped to (-pi, pi].
        nu: (3,) body-frame velocity [u, v, r] [m/s, m/s, rad/s].
        tau_applied: (3,) the body-frame force the vehicle's thrusters achieved over the previous control period
            [N, N, N m] (the previous command when it has no thrusters; 0 at t = 0): what a saturation-aware law
            compares with its own command.

    Every attribute is read-only: the arrays are views that numpy will not make writable, and none can be
    rebound. They change at the next step: copy what you keep.

    Args:
        buffer: the (OWN_SIZE,) float64 array [eta, nu, t, tau_applied] (offsets OWN_*) the testbed writes and this
            measurement shows; default: a NaN-filled one of its own.
    """

    __slots__ = ("_all", "_eta", "_nu", "_tau")

    def __init__(self, buffer: np.ndarray | None = None) -> None:
        self._all = _read_only(buffer, OWN_SIZE, "Measurement")
        self._eta = self._all[OWN_ETA:OWN_ETA + DOF]
        self._nu = self._all[OWN_NU:OWN_NU + DOF]
        self._tau = self._all[OWN_TAU:OWN_TAU + DOF]

    @property
    def t_s(self) -> float:
        return float(self._all[OWN_T])

    @property
    def eta(self) -> np.ndarray:
        return self._eta

    @property
    def nu(self) -> np.ndarray:
        return self._nu

    @property
    def tau_applied(self) -> np.ndarray:
        return self._tau

    def __repr__(self) -> str:
        return f"Measurement(t_s={self.t_s}, eta={self.eta.tolist()}, nu={self.nu.tolist()})"


class Message:
    """The last message received from one in-neighbour (overwritten in place when a newer one arrives).

    Attributes:
        sender: the neighbour's name.
        leader: True if the sender is a leader.
        weight: a_ij > 0, the receiver's weight for this edge (0 while a switching topology has the edge out).
        sent_s: the time the content was sent [s] (its age is ``own.t_s - sent_s``).
        eta: (3,) the sender's pose [x, y, psi] (world) [m, m, rad].
        eta_dot: (3,) its world-frame pose rate [m/s, m/s, rad/s]: R(psi) nu for a follower, phi_dot for a
            leader.
        nu: (3,) its body-frame velocity [u, v, r]: the follower's own; R(psi)^T phi_dot for a leader.

    Every attribute is read-only, as in :class:`Measurement`.

    Args:
        sender, leader: who sent it.
        weight: the edge's weight: a number, or a (1,) float64 array the testbed updates (a switching topology).
        buffer: the (MSG_SIZE,) float64 array [eta, eta_dot, nu, sent_s] (offsets MSG_*) the testbed writes;
            default: a NaN-filled one of its own.
    """

    __slots__ = ("_all", "_eta", "_eta_dot", "_leader", "_nu", "_sender", "_weight")

    def __init__(self, sender: str, *, leader: bool, weight: float | np.ndarray,
                 buffer: np.ndarray | None = None) -> None:
        self._sender = str(sender)
        self._leader = bool(leader)
        w = np.array([weight], dtype=np.float64) if np.ndim(weight) == 0 else weight
        self._weight = _read_only(w, 1, "Message weight")
        self._all = _read_only(buffer, MSG_SIZE, "Message")
        self._eta = self._all[MSG_ETA:MSG_ETA + DOF]
        self._eta_dot = self._all[MSG_ETA_DOT:MSG_ETA_DOT + DOF]
        self._nu = self._all[MSG_NU:MSG_NU + DOF]

    @property
    def sender(self) -> str:
        return self._sender

    @property
    def leader(self) -> bool:
        return self._leader

    @property
    def weight(self) -> float:
        return float(self._weight[0])

    @property
    def sent_s(self) -> float:
        return float(self._all[MSG_SENT])

    @property
    def eta(self) -> np.ndarray:
        return self._eta

    @property
    def eta_dot(self) -> np.ndarray:
        return self._eta_dot

    @property
    def nu(self) -> np.ndarray:
        return self._nu

    def __repr__(self) -> str:
        kind = "leader" if self.leader else "follower"
        return (f"Message({self.sender!r}, {kind}, weight={self.weight}, sent_s={self.sent_s}, "
                f"eta={self.eta.tolist()})")


@dataclass(frozen=True)
class Signal:
    """An internal signal a law wants recorded: ``trajectory.npz`` gets an array (K, M, *shape) under ``name``
    (NaN for followers whose law does not declare it).

    Attributes:
        name: a Python identifier, not one of the testbed's own arrays (``eta``, ``tau``, ...).
        shape: per-follower shape, () for a scalar.
        unit: the unit, e.g. "m, m, rad" or "N".
        doc: one line on what it is.
    """

    name: str
    shape: tuple[int, ...] = (DOF,)
    unit: str = ""
    doc: str = ""

    def __post_init__(self) -> None:
        if not (isinstance(self.name, str) and self.name.isidentifier()):
            raise LawError(f"signals: {self.name!r} is not a valid signal name (a Python identifier)")
        shape = tuple(self.shape)
        if not all(isinstance(n, int) and not isinstance(n, bool) and n >= 1 for n in shape):
            raise LawError(f"signals.{self.name}: shape must be a tuple of integers >= 1, got {self.shape!r}")
        object.__setattr__(self, "shape", shape)


@dataclass(frozen=True)
class VehicleModel:
    """The follower's own true rigid-body and damping model (eq. 3): for model-based laws. A law that claims
    to learn the dynamics should use only :attr:`LawContext.M_bar`.

    Attributes:
        mass: (3,) diag(M) = [m11, m22, m33] [kg, kg, kg m^2] (rigid + added).
        d_lin: (3,) linear damping [N s/m, N s/m, N m s].
        d_quad: (3,) quadratic damping coefficients (d_ii = d_lin_i + d_quad_i |nu_i|).
    """

    mass: tuple[float, float, float]
    d_lin: tuple[float, float, float]
    d_quad: tuple[float, float, float]


@dataclass(frozen=True)
class LawContext:
    """What a law may know when it is built: its own identity, timing, model and edges (never another state).

    Attributes:
        name: the follower's name.
        dt_s: control period [s] (step() is called every dt_s).
        M_bar: (3,) the nominal inertia diagonal the law is given (nominal_mass_scale * diag(M)).
        vehicle: the follower's true model (see :class:`VehicleModel`).
        neighbours: the in-neighbours' names, in inbox order.
        weights: their edge weights a_ij, same order.
        leaders: True where the neighbour is a leader, same order.
        seed: the run's seed (for a law that draws random numbers: draw them from this, reproducibly).
    """

    name: str
    dt_s: float
    M_bar: tuple[float, float, float]
    vehicle: VehicleModel
    neighbours: tuple[str, ...]
    weights: tuple[float, ...]
    leaders: tuple[bool, ...]
    seed: int = 0

    @property
    def degree(self) -> float:
        """d_i = sum of the in-neighbour weights."""
        return math.fsum(self.weights)


@dataclass(frozen=True)
class NoParams:
    """The parameters of a law that has none."""


class Law(ABC):
    """One follower's containment law (subclass it; see docs/controllers.md).

    Class attributes:
        Params: a (frozen) dataclass of the law's parameters; the scenario's ``[controller.params]`` table is
            passed as its keyword arguments, so its ``__post_init__`` is where bad values are refused (raise
            ``ValueError("key: what is wrong")``).
        signals: the internal signals to record (:class:`Signal`).
        description: one line for ``auv-mujoco controllers``.

    Args:
        params: an instance of ``Params``.
        context: this follower's :class:`LawContext`.
    """

    Params: ClassVar[type] = NoParams
    signals: ClassVar[tuple[Signal, ...]] = ()
    description: ClassVar[str] = ""

    def __init__(self, params: Any, context: LawContext) -> None:
        self.params = params
        self.context = context

    def reset(self, own: Measurement, inbox: Sequence[Message]) -> None:  # noqa: B027 - optional hook
        """Called once at t = 0, before the first step (default: nothing)."""

    @abstractmethod
    def step(self, own: Measurement, inbox: Sequence[Message]) -> np.ndarray:
        """One control period: the body-frame command tau (3,) [N, N, N m] to hold over [t, t + dt)."""

    def signals_now(self) -> Mapping[str, Any]:
        """This step's values of the declared signals (called after step() on recorded steps only)."""
        return {}


_KINDS = {"b": "booleans", "c": "complex numbers", "U": "strings", "S": "bytes", "M": "dates", "m": "time deltas"}


def check_command(tau: Any) -> np.ndarray:
    """A law's return value as a float64 array of shape (DOF,), or a LawError naming what came back.

    Accepted: anything numpy reads as DOF real numbers (an array, a list or a tuple). Refused: None, a single
    number (it is not broadcast to every axis), another shape ((1,), (3, 1), (2,)), booleans, complex numbers and
    strings. Finiteness is checked by the testbed when the command reaches the plant."""
    if tau is None or isinstance(tau, (str, bytes)):
        got = "None" if tau is None else f"a {type(tau).__name__}"
    else:
        arr = np.asarray(tau)
        if arr.dtype.kind in "iuf" and arr.shape == (DOF,):
            return np.asarray(arr, dtype=np.float64)
        if arr.dtype.kind in "iuf":
            got = f"a single number ({float(arr)!r}), which is not spread over the axes" if arr.ndim == 0 else \
                f"shape {arr.shape}"
        elif arr.ndim == 0:
            got = f"a {type(tau).__name__}"
        else:
            got = f"{type(tau).__name__} of {_KINDS.get(arr.dtype.kind, 'Python objects')}"
    raise LawError(f"step() must return a body-frame command [X N, Y N, N N m] of shape ({DOF},), got {got}")
