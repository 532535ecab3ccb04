"""A saturation-aware PNDSC: PNDSC (eqs. 58-65) with an auxiliary system that feeds the
saturation error back into the dynamic surface, and a predictor driven by the force actually applied, so that
the network does not learn the clipped part of the command as unknown dynamics. Pure numpy, not yet wired
into the scenario keys or the per-vehicle law interface (the lead wires it).

Notation (per follower, body frame; Mbar the nominal inertia of eq. 5, g = Mbar^-1): tau_cmd the law's command,
tau_app the force the thrusters achieved (auv_mujoco.plant.thrusters), and the saturation error

    dtau = tau_app - tau_cmd.

The vehicle measures dtau one control step late (the thrusters act after the law): step k uses dtau_{k-1}.

**Auxiliary system** (the "auxiliary design system" of Chen, Ge and Ren 2011, "Adaptive tracking control of
uncertain MIMO nonlinear systems with input constraints", Automatica 47(3), 452-465, for the last step of a
backstepping/DSC design; its linear part is the compensating filter of command-filtered backstepping,
Farrell, Polycarpou, Sharma and Dong 2009, IEEE TAC 54(6)):

    e_dot = -K_e e + g dtau                                                   (always)
            - c(e) e,  c(e) = (|zbar2^T g dtau| + 0.5 |g dtau|^2) / |e|^2    (only with chen_term, |e| >= mu)

with zbar2 = z2 - e the compensated surface error. The second term is the normalisation of Chen, Ge and Ren's
system as it is usually restated (its exact form could not be checked against the paper for this module: treat
it as reconstructed); below |e| = mu the linear part alone acts (their system freezes e there, which would keep
e at 0 for ever from e(0) = 0, so this deviation is deliberate).

**Law** (63) on the compensated error:

    tau_cmd = -k2 (z2 - e) + Mbar nu_d_dot + What^T phi = tau_PNDSC + k2 e.

With Mbar nu_dot = -f + tau_cmd + dtau (eq. 5 with the applied force), zbar2 obeys
Mbar zbar2_dot = -(k2 + Mbar K_e) zbar2 + ... without dtau: the saturation error drives e, not the surface.

**Predictor** (64) with the applied force (estimated by the last measured saturation error):

    Mbar nuhat_dot = -What^T phi + (tau_cmd + dtau_{k-1}) - (kappa + k2) nutilde,

and the weight update (65) is PNDSC's, on nutilde. With tau_cmd alone in (64) (plain PNDSC), nutilde carries
the clipped part dtau and (65) trains the network on it: the windup measured on paper_thrusters
(docs/thrusters.md). When nothing saturates (dtau = 0, e = 0) every step equals PNDSC's bit for bit.
"""

from __future__ import annotations

import numpy as np

from controllers.gains import GainError
from controllers.messages import Messages
from controllers.ndsc import NDSC
from controllers.planar import DOF
from controllers.pndsc import PNDSC

__all__ = ["SaturationAwareNDSC", "SaturationAwarePNDSC"]


class _AntiWindup:
    """The auxiliary anti-windup system shared by the saturation-aware PNDSC and NDSC (module docstring).

    Args:
        K_e: (3,) or scalar > 0, the auxiliary system's own decay rate [1/s].
        chen_term: add Chen, Ge and Ren's normalisation term (reconstructed; see the module docstring).
        mu: the threshold |e| below which that term is off (> 0).
        **pndsc: the arguments of :class:`controllers.pndsc.PNDSC` (gains, neural, M_bar, dt_s, n_followers,
            initial).

    Use: ``tau_cmd = law.step(eta, nu, messages, tau_applied_prev=...)`` with the force the thrusters achieved
    for the previous command (None at the first step, or without thrusters: no saturation error).
    Attributes: ``aux`` (M, 3) the auxiliary state e used in the last step; ``dtau`` (M, 3) the saturation error
    it was driven by.
    """

    def __init__(self, *, K_e: float | np.ndarray = 5.0, chen_term: bool = False, mu: float = 1e-3,
                 **pndsc) -> None:
        super().__init__(**pndsc)
        k = np.broadcast_to(np.asarray(K_e, dtype=float), (DOF,)).copy()
        if not np.all(np.isfinite(k)) or not np.all(k > 0):
            raise GainError(f"K_e: must be finite and > 0 on every axis, got {k.tolist()}")
        if not (isinstance(mu, (int, float)) and np.isfinite(mu) and mu > 0):
            raise GainError(f"mu: must be a finite number > 0, got {mu!r}")
        self.K_e, self.chen_term, self.mu = k, bool(chen_term), float(mu)
        m = self.n_followers
        self._e = np.zeros((m, DOF))
        self.aux = np.zeros((m, DOF))
        self.dtau = np.zeros((m, DOF))

    def reset(self, eta: np.ndarray, nu: np.ndarray, messages: Messages) -> None:
        super().reset(eta, nu, messages)
        self._e[...] = 0.0
        self.aux[...] = 0.0
        self.dtau[...] = 0.0

    def step(self, eta: np.ndarray, nu: np.ndarray, messages: Messages,
             tau_applied_prev: np.ndarray | None = None) -> np.ndarray:
        """One control period (PNDSC's, on the compensated error); see the class docstring."""
        st = self.state
        if tau_applied_prev is None:
            self.dtau[...] = 0.0
        else:
            applied = np.asarray(tau_applied_prev, dtype=float)
            if applied.shape != (self.n_followers, DOF) or not np.isfinite(applied).all():
                raise ValueError(f"tau_applied_prev: expected finite ({self.n_followers}, {DOF}), "
                                 f"got {applied.shape}")
            self.dtau[...] = applied - st.tau_prev  # tau_prev: the previous command (PNDSC's state)
        self.aux[...] = self._e
        tau = super().step(eta, nu, messages)  # _adapt below uses tau + k2 e + dtau in the predictor
        shift = self._k2 * self._e
        tau = tau + shift
        self.outputs.tau[...] = tau
        st.tau_prev[...] = tau
        self._advance_aux()
        return tau


    def _advance_aux(self) -> None:
        """One step dt_s of the auxiliary system: forward Euler for the linear part (as the law's other states);
        the Chen term -c(e) e semi-implicitly, e_next = (e + dt (-K_e e + g dtau)) / (1 + dt c), because c grows
        like 1 / |e|^2 and its explicit step would be unstable for dt c > 2."""
        e = self._e
        g_dtau = self.dtau / self.M_bar
        e_next = e + self.dt_s * (-self.K_e * e + g_dtau)
        if self.chen_term:
            zbar2 = self.outputs.z2 - e
            norm2 = np.sum(e * e, axis=1)
            on = norm2 >= self.mu**2
            c = np.zeros(len(e))
            num = np.abs(np.sum(zbar2 * g_dtau, axis=1)) + 0.5 * np.sum(g_dtau * g_dtau, axis=1)
            c[on] = num[on] / norm2[on]
            e_next = e_next / (1.0 + self.dt_s * c)[:, None]
        e[...] = e_next


class SaturationAwarePNDSC(_AntiWindup, PNDSC):
    """PNDSC with the auxiliary anti-windup system and the applied-force predictor (module docstring)."""

    def _adapt(self, *, phi, f_hat, tau, nu, z2):
        return super()._adapt(phi=phi, f_hat=f_hat, tau=tau + self._k2 * self._e + self.dtau, nu=nu, z2=z2)


class SaturationAwareNDSC(_AntiWindup, NDSC):
    """NDSC with the same auxiliary system: tau_cmd = tau_NDSC + k2 e, and the weights trained on the compensated
    error zbar2 = z2 - e instead of z2, so the part of z2 that the saturation caused is not learned as unknown
    dynamics (NDSC has no predictor to feed the applied force to). Bit for bit NDSC when nothing saturates."""

    def _adapt(self, *, phi, f_hat, tau, nu, z2):
        return super()._adapt(phi=phi, f_hat=f_hat, tau=tau, nu=nu, z2=z2 - self._e)

