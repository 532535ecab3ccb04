"""Predictor-based neural DSC (PNDSC) containment law, eqs. (58)-(65) (docs/equations.md).

On top of the shared law (:class:`controllers.dsc.NeuralDSC`, eqs. 58-63) every follower runs a
state predictor of its own velocity and trains the network on the prediction error instead of the
tracking error:

    Mbar nuhat_dot = -What^T phi(xi) + tau - (kappa + k2) nutilde,   nutilde = nuhat - nu     (64)
    What_dot       = Gamma [ phi(xi) nutilde^T - k_W What ]                                  (65)

With the controller model ``Mbar nu_dot = -f + tau`` (eq. 5) this gives
``Mbar nutilde_dot = -(kappa + k2) nutilde - Wtilde^T phi + eps`` (Wtilde = What - W): the learning loop
is damped by kappa + k2 independently of the tracking loop, which is the point of the design
(Theorem 4, Remarks 5-6).
"""

from __future__ import annotations

import numpy as np

from controllers.dsc import NeuralDSC

__all__ = ["PNDSC"]


class PNDSC(NeuralDSC):
    """PNDSC containment controller for M followers, vectorised (eqs. 58-65).

    Args:
        gains: :class:`controllers.gains.Gains` (k1, k2, kappa, Gamma, k_W, gamma_s).
        neural: :class:`controllers.gains.NeuralConfig`.
        M_bar: (M, 3) (or (3,), shared) nominal inertia diagonal [kg, kg, kg m^2].
        dt_s: control period [s].
        n_followers: M.

    After :meth:`step` the attributes z1, z2, alpha, nu_d, nu_d_dot, f_hat, w_hat_dot_norm (M,),
    nu_hat (the predictor state used in this step) and tau hold this step's values.

    Control period: the learning loop (64)-(65) is an oscillator with damping (kappa + k2) / Mbar and
    stiffness Gamma |phi|^2 / Mbar, and its forward-Euler step is stable only for roughly
    ``dt_s < (kappa + k2) / (Gamma |phi|^2)``. With the Section 5 gains and 24 sigmoids
    (|phi|^2 ~ 8-17) that is 6-12 ms in yaw: on a toy fleet 10 ms works and 15 ms diverges.
    """

    def _adapt(
        self, *, phi: np.ndarray, f_hat: np.ndarray, tau: np.ndarray, nu: np.ndarray, z2: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        g = self.gains
        nu_tilde = self.state.nu_hat - nu
        nu_hat_dot = (-f_hat + tau - (self._kappa + self._k2) * nu_tilde) / self.M_bar  # (64)
        w_hat_dot = g.Gamma * (phi[:, :, None] * nu_tilde[:, None, :] - g.k_W * self.W_hat)  # (65)
        return w_hat_dot, nu_hat_dot
