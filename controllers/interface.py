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


def _ro_view(buf: np.ndarray, start: int, stop: int) -> np.ndarray:
    v = buf[start:stop]
    v.flags.writeable = False
    return v


class Measurement:
    """One follower's own measurement at a control step (the testbed overwrites it in place every step).

    Attributes:
        t_s: time [s].
        eta: (3,) pose [x north, y east, psi] in the world frame [m, m, rad], psi wrapped to (-pi, pi].
        nu: (3,) body-frame velocity [u, v, r] [m/s, m/s, rad/s].
        tau_applied: (3,) the body-frame force the vehicle's thrusters achieved over the previous control period
            [N, N, N m] (the previous command when it has no thrusters; 0 at t = 0): what a saturation-aware law
            compares with its own command.

    The arrays are read-only views that change at the next step: copy what you keep.
    """

    __slots__ = ("_buf", "eta", "nu", "tau_applied")

    def __init__(self) -> None:
        self._buf = np.full(OWN_SIZE, np.nan)  # eta, nu, t, tau_applied: this follower's alone
        self.eta = _ro_view(self._buf, OWN_ETA, OWN_ETA + DOF)
        self.nu = _ro_view(self._buf, OWN_NU, OWN_NU + DOF)
        self.tau_applied = _ro_view(self._buf, OWN_TAU, OWN_TAU + DOF)

    @property
    def t_s(self) -> float:
        return float(self._buf[OWN_T])

    def buffer(self) -> np.ndarray:
        """The writable buffer behind the views, [eta, nu, t, tau_applied] (OWN_SIZE,): for the testbed."""
        return self._buf

    def __repr__(self) -> str:
        return f"Measurement(t_s={self.t_s}, eta={self.eta.tolist()}, nu={self.nu.tolist()})"


class Message:
    """The last message received from one in-neighbour (overwritten in place when a newer one arrives).

    Attributes:
        sender: the neighbour's name.
        leader: True if the sender is a leader.
        weight: a_ij > 0, the receiver's weight for this edge.
        sent_s: the time the content was sent [s] (its age is ``own.t_s - sent_s``).
        eta: (3,) the sender's pose [x, y, psi] (world) [m, m, rad].
        eta_dot: (3,) its world-frame pose rate [m/s, m/s, rad/s]: R(psi) nu for a follower, phi_dot for a
            leader.
        nu: (3,) its body-frame velocity [u, v, r]: the follower's own; R(psi)^T phi_dot for a leader.
    """

    __slots__ = ("_buf", "sender", "leader", "weight", "eta", "eta_dot", "nu")

    def __init__(self, sender: str, *, leader: bool, weight: float) -> None:
        self.sender = sender
        self.leader = bool(leader)
        self.weight = float(weight)
        self._buf = np.full(MSG_SIZE, np.nan)  # eta, eta_dot, nu, sent_s
        self.eta = _ro_view(self._buf, MSG_ETA, MSG_ETA + DOF)
        self.eta_dot = _ro_view(self._buf, MSG_ETA_DOT, MSG_ETA_DOT + DOF)
        self.nu = _ro_view(self._buf, MSG_NU, MSG_NU + DOF)

    @property
    def sent_s(self) -> float:
        return float(self._buf[MSG_SENT])

    def buffer(self) -> np.ndarray:
        """The writable buffer behind the views, [eta, eta_dot, nu, sent_s] (MSG_SIZE,): for the testbed."""
        return self._buf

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


def check_command(tau: Any) -> np.ndarray:
    """A law's return value as a float array (3,), or a LawError naming what came back."""
    out = np.asarray(tau, dtype=float)
    if out.shape != (DOF,):
        raise LawError(f"step() must return a body-frame command of shape ({DOF},), got shape {out.shape}")
    return out
