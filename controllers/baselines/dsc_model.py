"""DSCModel ("dsc-model"): the paper's dynamic-surface containment law with the TRUE model in place of the
neural network, the no-learning, model-based reference for PNDSC and NDSC.

Source: Peng, Wang, Wang, Liu, "Containment control of networked autonomous underwater vehicles: A
predictor-based neural DSC design", ISA Transactions (2015), Section 4, eqs. (58)-(63), signs as in the
project's docs/equations.md; docs/baselines.md states the law and its parameters.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from controllers.baselines.model_terms import coriolis_damping
from controllers.gains import check_axes, check_scalar
from controllers.interface import Law, LawContext, LawError, Measurement, Message, Signal
from controllers.planar import DOF
from controllers.surface import containment_error, virtual_velocity

__all__ = ["DSCModel"]


class DSCModel(Law):
    """Model-based dynamic surface containment (eqs. 58-63 with What^T phi replaced by C(nu) nu + D(nu) nu).

    Per follower i, every control period dt (forward Euler for the filter, as the neural laws):

        z1      = R(psi_i)^T sum_j a_ij (eta_i - eta_j)                                   (58)
        alpha   = (1/d_i) ( -k1 z1 + R(psi_i)^T sum_j a_ij eta_dot_j )                      (60')
        nu_d_dot = (alpha - nu_d) / gamma                                                  (61)
        z2      = nu - nu_d                                                                (62)
        tau     = -k2 z2 + M nu_d_dot + C(nu) nu + D(nu) nu                                (63, model-based)
        nu_d   <- nu_d + dt nu_d_dot;   nu_d(0) = alpha(0)

    With the true M (``context.vehicle.mass``, not M_bar), eq. (3) gives M z2_dot = -k2 z2 - tau_w: the error
    dynamics are linear, and only the disturbance tau_w (which this law does not know) and the filter lag
    are left. It knows what PNDSC does not: M, C(nu) and D(nu) exactly.

    Args:
        params: :class:`DSCModel.Params`.
        context: this follower's :class:`~controllers.interface.LawContext`.

    Raises:
        LawError: dt_s >= 2 gamma_s (the Euler step of the filter (61) would be unstable), or no in-neighbour.
    """

    @dataclass(frozen=True)
    class Params:
        """Gains (defaults: the paper's Section 5 values).

        Attributes:
            k1: (3,) eq. (60') gain [1/s].
            k2: (3,) eq. (63) gain [N s/m, N s/m, N m s].
            gamma_s: time constant of the filter (61) [s].
        """

        k1: tuple[float, float, float] = (5.0, 5.0, 5.0)
        k2: tuple[float, float, float] = (1000.0, 1250.0, 160.0)
        gamma_s: float = 0.02

        def __post_init__(self) -> None:
            object.__setattr__(self, "k1", check_axes("k1", self.k1))
            object.__setattr__(self, "k2", check_axes("k2", self.k2))
            object.__setattr__(self, "gamma_s", check_scalar("gamma_s", self.gamma_s))

    signals = (
        Signal("alpha", (DOF,), "m/s, m/s, rad/s", "eq. (60') virtual velocity"),
        Signal("nu_d", (DOF,), "m/s, m/s, rad/s", "eq. (61) filtered virtual velocity used this step"),
        Signal("z2", (DOF,), "m/s, m/s, rad/s", "eq. (62) velocity error nu - nu_d"),
        Signal("f_hat", (DOF,), "N, N, N m", "the model term C(nu) nu + D(nu) nu (what the network learns)"),
    )
    description = "model-based dynamic surface containment: eqs. (58)-(63) with the true M, C, D (no learning)"

    def __init__(self, params: DSCModel.Params, context: LawContext) -> None:
        super().__init__(params, context)
        if not context.neighbours:
            raise LawError(f"{context.name}: no in-neighbour (d_i = 0); Assumption 1 needs a directed path from a "
                           "leader to every follower")
        if not context.dt_s < 2.0 * params.gamma_s:
            raise LawError(f"gamma_s: must be > dt_s / 2 = {context.dt_s / 2.0} s for a stable Euler step of the "
                           f"filter (61), got {params.gamma_s}")
        self._k1 = np.array(params.k1)
        self._k2 = np.array(params.k2)
        self._mass = np.array(context.vehicle.mass, dtype=float)
        self._nu_d: np.ndarray | None = None  # set by reset(), or by the first step if reset() was not called
        self._now: dict[str, np.ndarray] = {}

    def reset(self, own: Measurement, inbox: Sequence[Message]) -> None:
        """nu_d(0) = alpha(0): no initial kick M nu_d_dot from the filter (the neural laws' shipped choice)."""
        z1 = containment_error(own, inbox)
        self._nu_d = virtual_velocity(own, inbox, z1, self._k1)

    def step(self, own: Measurement, inbox: Sequence[Message]) -> np.ndarray:
        p = self.params
        z1 = containment_error(own, inbox)  # (58)
        alpha = virtual_velocity(own, inbox, z1, self._k1)  # (60')
        nu_d = alpha if self._nu_d is None else self._nu_d
        nu_d_dot = (alpha - nu_d) / p.gamma_s  # (61)
        z2 = own.nu - nu_d  # (62)
        model = coriolis_damping(self.context.vehicle, own.nu)
        tau = -self._k2 * z2 + self._mass * nu_d_dot + model  # (63), model-based
        self._nu_d = nu_d + self.context.dt_s * nu_d_dot
        self._now = {"alpha": alpha, "nu_d": nu_d, "z2": z2, "f_hat": model}
        return tau

    def signals_now(self) -> Mapping[str, Any]:
        return self._now
