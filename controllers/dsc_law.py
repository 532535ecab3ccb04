"""PNDSC and NDSC through the per-vehicle interface: one follower's law, fed by its own inbox only.

Each object runs the fleet implementation (:class:`controllers.dsc.NeuralDSC`) on a single row, whose
nodes are its in-neighbours as the inbox lists them (followers first, then leaders, the graph's node order),
so eqs. (58)-(65) are computed by the same code as the fleet's; the neighbour sums run over the same edges in
the same order (:func:`controllers.planar.edge_sum`; tests/test_laws.py compares the two bit for bit). The
hold policy is :func:`controllers.messages.held_pose`, as in the channel's view the batched law is given. When every follower runs the same DSC law with the same
gains, the testbed batches them instead (the vectorised numpy law, or its C implementation): same numbers,
faster.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from controllers.dsc import NeuralDSC
from controllers.gains import Gains, InitialState, NeuralConfig
from controllers.interface import Law, LawContext, Measurement, Message, NoParams, Signal
from controllers.messages import HELD_SIZE, MSG_ETA_DOT_SLICE, MSG_ETA_SLICE, Messages, held_pose
from controllers.ndsc import NDSC
from controllers.planar import DOF
from controllers.pndsc import PNDSC
from controllers.saturation_aware import SaturationAwareNDSC, SaturationAwarePNDSC

__all__ = ["DSC_SIGNALS", "DSCLaw", "DSCParams", "NDSCLaw", "PNDSCLaw", "SaturationAwareNDSCLaw", "SaturationAwarePNDSCLaw", "SaturationParams"]

DSC_SIGNALS = (
    Signal("f_hat", (DOF,), "N, N, N m", "network output What^T phi (the learned unknown dynamics)"),
    Signal("z2", (DOF,), "m/s, m/s, rad/s", "velocity error nu - nu_d, eq. (62)"),
    Signal("nu_d", (DOF,), "m/s, m/s, rad/s", "filtered virtual control, eq. (61)"),
    Signal("nu_hat", (DOF,), "m/s, m/s, rad/s", "predictor state, eq. (64) (NaN for NDSC)"),
    Signal("w_hat_dot_norm", (), "-", "Frobenius norm of What_dot"),
)
"""What the DSC laws record besides the testbed's own arrays (the names of trajectory.npz)."""


@dataclass(frozen=True)
class DSCParams:
    """The DSC laws' parameters: the scenario's [controller.gains], [controller.neural], [controller.initial]."""

    gains: Gains = field(default_factory=Gains)
    neural: NeuralConfig = field(default_factory=NeuralConfig)
    initial: InitialState = field(default_factory=InitialState)
    extra: Any = None
    """The variant's own parameters (its ``Extra`` dataclass: [controller.params]); None for PNDSC and NDSC."""
    hold: str = "zoh"
    """How the law uses a neighbour's last message: "zoh" (as received: the paper's law) or "dead_reckoning"
    (its pose moved on by its last rate times the message's age); the scenario's network.hold."""


class DSCLaw(Law):
    """A neural DSC containment law of one follower (eqs. 58-63 plus the subclass's adaptation)."""

    Params: ClassVar[type] = DSCParams
    signals: ClassVar[tuple[Signal, ...]] = DSC_SIGNALS
    fleet_class: ClassVar[type[NeuralDSC]]
    """The vectorised implementation of the same law (what the testbed batches followers into)."""
    batchable: ClassVar[bool] = True
    """Whether the testbed may batch a fleet of it into ``fleet_class`` (its step takes only the messages)."""
    native_kind: ClassVar[int | None] = None
    """The batched form's law in the native core (``auv_ctrl.kind`` of auv_native.h), or None: no native form."""
    Extra: ClassVar[type] = NoParams
    """The variant's own parameters, from [controller.params] (PNDSC and NDSC have none)."""

    def __init__(self, params: DSCParams, context: LawContext) -> None:
        super().__init__(params, context)
        extra = dataclasses.asdict(params.extra) if params.extra is not None else {}
        self._law = self.fleet_class(gains=params.gains, neural=params.neural, M_bar=np.asarray(context.M_bar),
                                     dt_s=context.dt_s, n_followers=1, initial=params.initial, **extra)
        self._leaders = np.asarray(context.leaders, dtype=bool)

    def _messages(self, t_s: float, inbox: Sequence[Message]) -> Messages:
        """This follower's row: its in-neighbours are the nodes, and it holds their last messages."""
        held = np.empty((1, len(inbox), HELD_SIZE))
        sent = np.empty((len(inbox), 1))
        for k, msg in enumerate(inbox):
            held[0, k, MSG_ETA_SLICE] = msg.eta
            held[0, k, MSG_ETA_DOT_SLICE] = msg.eta_dot
            sent[k, 0] = msg.sent_s
        pose, rate = held[0, :, MSG_ETA_SLICE], held[0, :, MSG_ETA_DOT_SLICE]
        used = held_pose(pose, rate, t_s - sent, self.params.hold)  # the network.hold policy
        if used is not pose:
            pose[...] = used
        lead = self._leaders
        n_f = int(np.count_nonzero(~lead))
        return Messages(np.array([[m.weight for m in inbox]]), pose[:n_f], rate[:n_f], pose[n_f:], rate[n_f:],
                        held=held, fleet=False)

    def reset(self, own: Measurement, inbox: Sequence[Message]) -> None:
        self._law.reset(own.eta[None, :], own.nu[None, :], self._messages(own.t_s, inbox))

    def step(self, own: Measurement, inbox: Sequence[Message]) -> np.ndarray:
        return self._law.step(own.eta[None, :], own.nu[None, :], self._messages(own.t_s, inbox))[0]

    def signals_now(self) -> Mapping[str, Any]:
        out = self._law.outputs
        return {"f_hat": out.f_hat[0], "z2": out.z2[0], "nu_d": out.nu_d[0], "nu_hat": out.nu_hat[0],
                "w_hat_dot_norm": out.w_hat_dot_norm[0]}


@dataclass(frozen=True)
class SaturationParams:
    """The auxiliary system of the saturation-aware PNDSC (controllers/saturation_aware.py)."""

    K_e: tuple[float, float, float] = (5.0, 5.0, 5.0)
    """The auxiliary state's own decay rate per axis [1/s], > 0."""
    chen_term: bool = False
    """Add Chen, Ge and Ren's normalisation term (reconstructed; off by default)."""
    mu: float = 1e-3
    """The |e| below which that term is off, > 0."""

    def __post_init__(self) -> None:
        k = tuple(float(x) for x in np.broadcast_to(np.asarray(self.K_e, dtype=float), (DOF,)))
        if not all(np.isfinite(k)) or not all(x > 0 for x in k):
            raise ValueError(f"K_e: must be finite and > 0 on every axis, got {list(k)}")
        object.__setattr__(self, "K_e", k)
        if not isinstance(self.chen_term, bool):
            raise ValueError(f"chen_term: must be true or false, got {self.chen_term!r}")
        if not (isinstance(self.mu, int | float) and np.isfinite(self.mu) and self.mu > 0):
            raise ValueError(f"mu: must be a finite number > 0, got {self.mu!r}")


class PNDSCLaw(DSCLaw):
    """Predictor-based neural DSC (Peng et al. 2015, eqs. 58-65)."""

    fleet_class = PNDSC
    native_kind = 0
    description = "predictor-based neural DSC, Peng et al. 2015 eqs. (58)-(65)"


class _SaturationAware(DSCLaw):
    """A DSC law with the anti-windup auxiliary system (controllers/saturation_aware.py)."""

    batchable = False  # its step needs each vehicle's applied force (Measurement.tau_applied)
    Extra = SaturationParams

    def step(self, own: Measurement, inbox: Sequence[Message]) -> np.ndarray:
        law = self._law
        return law.step(own.eta[None, :], own.nu[None, :], self._messages(own.t_s, inbox),
                        tau_applied_prev=own.tau_applied[None, :])[0]

    def signals_now(self) -> Mapping[str, Any]:
        return {**super().signals_now(), "sat_aux": self._law.aux[0], "sat_dtau": self._law.dtau[0]}

    signals: ClassVar[tuple[Signal, ...]] = (
        *DSC_SIGNALS,
        Signal("sat_aux", (DOF,), "m/s, m/s, rad/s", "auxiliary state e of the anti-windup system"),
        Signal("sat_dtau", (DOF,), "N, N, N m", "saturation error tau_applied - tau_cmd of the previous step"),
    )


class SaturationAwarePNDSCLaw(_SaturationAware):
    """PNDSC with an anti-windup auxiliary system and a predictor driven by the applied force."""

    fleet_class = SaturationAwarePNDSC
    description = "saturation-aware PNDSC: auxiliary system on the saturation error (Chen, Ge, Ren 2011)"


class SaturationAwareNDSCLaw(_SaturationAware):
    """NDSC with the anti-windup auxiliary system; its weights learn from the compensated error."""

    fleet_class = SaturationAwareNDSC
    description = "saturation-aware NDSC: the same auxiliary system, weights on the compensated error"


class NDSCLaw(DSCLaw):
    """Neural DSC trained on the tracking error (the paper's baseline)."""

    fleet_class = NDSC
    native_kind = 1
    description = "neural DSC with tracking-error adaptation (the paper's baseline)"
