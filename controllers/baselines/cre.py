"""CaoRenEgerstedt ("cre"): the classical distributed containment law for double integrators with dynamic
leaders, adapted to the vehicle of eq. (3) by exact feedback linearisation of its rigid-body dynamics.

Source: Y. Cao, W. Ren, M. Egerstedt, "Distributed containment control with multiple stationary or dynamic
leaders in fixed and switching directed networks", Automatica 48(8):1586-1597 (2012), the algorithm for
double-integrator followers with dynamic leaders (Section 4), with its sign function replaced by a
boundary-layer saturation. docs/baselines.md states the law, the adaptation and its parameters.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from controllers.baselines.model_terms import coriolis_damping, transport
from controllers.gains import check_axes, check_scalar
from controllers.interface import Law, LawContext, LawError, Measurement, Message, Signal
from controllers.planar import DOF
from controllers.surface import in_degree, pose_error_sum, rate_sum, rotate_to_body

__all__ = ["MODELS", "CaoRenEgerstedt"]

MODELS: tuple[str, ...] = ("true", "nominal")
"""What the law cancels: the true M, C(nu) nu and D(nu) nu, or only the nominal inertia M_bar."""


def _nonneg_axes(name: str, value: Any) -> tuple[float, ...]:
    """Three finite entries >= 0 (check_axes wants > 0; a zero here switches a term off)."""
    try:
        items = tuple(value)
    except TypeError:
        raise ValueError(f"{name}: must be a sequence of {DOF} numbers (x, y, psi axes), got {value!r}") from None
    if len(items) != DOF:
        raise ValueError(f"{name}: must have {DOF} entries (x, y, psi axes), got {len(items)}")
    return tuple(check_scalar(name, x, strict=False) for x in items)


class CaoRenEgerstedt(Law):
    """Cao-Ren-Egerstedt containment for double integrators with dynamic leaders, on the vehicle of eq. (3).

    Per follower i, with in-neighbours j (followers and leaders; eta_j and eta_dot_j as broadcast), all in
    the world frame, yaw differences wrapped to (-pi, pi]:

        e_i     = sum_j a_ij (eta_i - eta_j)                                                    (C1)
        e_dot_i = sum_j a_ij (eta_dot_i - eta_dot_j),   eta_dot_i = R(psi_i) nu_i                (C2)
        s_i     = gamma e_i + e_dot_i                                                           (C3)
        a_i     = -k_p (e_i + alpha e_dot_i) - beta sat(s_i / epsilon)                          (C4)

    (C4) is Cao et al.'s double-integrator law u_i = -sum_j a_ij [(r_i - r_j) + alpha (v_i - v_j)]
    - beta sgn(sum_j a_ij [gamma (r_i - r_j) + (v_i - v_j)]) with every weight scaled by k_p (which the sgn
    term does not see) and sgn replaced by sat(x) = clip(x, -1, 1) per axis: at a 1 kHz control rate a
    discontinuous sgn chatters by +-beta every step; inside the boundary layer |s| < epsilon it acts as the
    linear gain beta / epsilon. The vehicle is then made a double integrator in eta by computed torque:

        nu_dot_des = R(psi_i)^T a_i - S(r) nu,    S(r) nu = [-r v, r u, 0]                      (C5)
        tau        = M nu_dot_des + C(nu) nu + D(nu) nu     (model = "true")                    (C6)
        tau        = M_bar nu_dot_des                        (model = "nominal")

    so that, by eq. (3), eta_ddot_i = a_i - R(psi_i) M^-1 tau_w. Model knowledge: "true" cancels the exact M,
    C and D of ``context.vehicle`` (as "dsc-model" does); "nominal" only the inertia M_bar, leaving C nu,
    D nu and tau_w to the robust term. Neither knows tau_w, nor the leaders' accelerations (beta must exceed
    them, plus what is not cancelled, for the published result; the law uses no leader acceleration).

    Args:
        params: :class:`CaoRenEgerstedt.Params`.
        context: this follower's :class:`~controllers.interface.LawContext`.
    """

    @dataclass(frozen=True)
    class Params:
        """Gains per world axis (x, y, psi).

        Attributes:
            k_p: (3,) position gain [1/s^2] (Cao et al.'s unit weight scaled; k_p alpha is the rate gain).
            alpha_s: (3,) Cao et al.'s alpha, rate over position weight [s].
            beta: (3,) robust gain [m/s^2, m/s^2, rad/s^2] (>= 0; 0 switches the term off).
            gamma: (3,) Cao et al.'s gamma, position weight in the sliding variable s [1/s].
            epsilon: (3,) boundary-layer half-width of sat(s / epsilon) [m/s, m/s, rad/s].
            model: "true" (cancel M, C(nu) nu, D(nu) nu of context.vehicle) or "nominal" (M_bar only).
        """

        k_p: tuple[float, float, float] = (9.0, 9.0, 9.0)
        alpha_s: tuple[float, float, float] = (0.7, 0.7, 0.7)
        beta: tuple[float, float, float] = (1.0, 1.0, 1.0)
        gamma: tuple[float, float, float] = (2.0, 2.0, 2.0)
        epsilon: tuple[float, float, float] = (0.02, 0.02, 0.02)
        model: str = "true"

        def __post_init__(self) -> None:
            object.__setattr__(self, "k_p", check_axes("k_p", self.k_p))
            object.__setattr__(self, "alpha_s", check_axes("alpha_s", self.alpha_s))
            object.__setattr__(self, "beta", _nonneg_axes("beta", self.beta))
            object.__setattr__(self, "gamma", check_axes("gamma", self.gamma))
            object.__setattr__(self, "epsilon", check_axes("epsilon", self.epsilon))
            if self.model not in MODELS:
                raise ValueError(f"model: must be one of {', '.join(map(repr, MODELS))}, got {self.model!r}")

    signals = (
        Signal("e", (DOF,), "m, m, rad", "(C1) containment error sum_j a_ij (eta_i - eta_j), world frame"),
        Signal("s", (DOF,), "m/s, m/s, rad/s", "(C3) sliding variable gamma e + e_dot, world frame"),
        Signal("a_des", (DOF,), "m/s^2, m/s^2, rad/s^2", "(C4) commanded world-frame acceleration"),
        Signal("f_hat", (DOF,), "N, N, N m", "the cancelled model term C(nu) nu + D(nu) nu (0 if nominal)"),
    )
    description = ("Cao, Ren & Egerstedt 2012 double-integrator containment (dynamic leaders, saturated sgn) "
                   "with computed-torque on eq. (3)")

    def __init__(self, params: CaoRenEgerstedt.Params, context: LawContext) -> None:
        super().__init__(params, context)
        if not context.neighbours:
            raise LawError(f"{context.name}: no in-neighbour (d_i = 0); Assumption 1 needs a directed path from a "
                           "leader to every follower")
        p = params
        self._kp = np.array(p.k_p)
        self._kv = np.array(p.k_p) * np.array(p.alpha_s)
        self._beta, self._gamma, self._eps = np.array(p.beta), np.array(p.gamma), np.array(p.epsilon)
        self._mass = np.array(context.vehicle.mass if p.model == "true" else context.M_bar, dtype=float)
        self._true = p.model == "true"
        self._now: dict[str, np.ndarray] = {}

    def step(self, own: Measurement, inbox: Sequence[Message]) -> np.ndarray:
        d = in_degree(inbox)
        psi = own.eta[2].item()
        nu = own.nu
        c, sn = math.cos(psi), math.sin(psi)
        u, v, r = nu.tolist()
        ex, ey, ep = pose_error_sum(own, inbox)  # (C1)
        fx, fy, fp = rate_sum(inbox)  # sum_j a_ij eta_dot_j
        e = np.array((ex, ey, ep))
        e_dot = np.array((d * (c * u - sn * v) - fx, d * (sn * u + c * v) - fy, d * r - fp))  # (C2)
        s = self._gamma * e + e_dot  # (C3)
        a_des = -self._kp * e - self._kv * e_dot - self._beta * np.minimum(1.0, np.maximum(-1.0, s / self._eps))  # (C4)
        nu_dot_des = rotate_to_body(psi, *a_des) - transport(nu)  # (C5)
        tau = self._mass * nu_dot_des  # (C6)
        if self._true:
            model = coriolis_damping(self.context.vehicle, nu)
            tau += model
        else:
            model = np.zeros(DOF)
        self._now = {"e": e, "s": s, "a_des": a_des, "f_hat": model}
        return tau

    def signals_now(self) -> Mapping[str, Any]:
        return self._now
