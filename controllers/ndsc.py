"""Neural DSC (NDSC) containment baseline: the paper's comparison law ([32]; docs/equations.md).

The same control law (58)-(63) as PNDSC without a predictor; the weights are driven by the velocity
tracking error z2 = nu - nu_d:

    What_dot = -Gamma [ phi(xi) z2^T + k_W What ]

(sign chosen so that with ``Mbar nu_dot = -f + tau`` the error dynamics
``Mbar z2_dot = -k2 z2 + Wtilde^T phi - eps`` and the Lyapunov function of Corollary 1 close). Here the
learning loop is damped only by k2, so a large Gamma makes it oscillate (Remark 5).
"""

from __future__ import annotations

import numpy as np

from controllers.dsc import NeuralDSC
from controllers.messages import Messages

__all__ = ["NDSC"]


class NDSC(NeuralDSC):
    """NDSC containment controller for M followers, vectorised.

    Same constructor and attributes as :class:`controllers.pndsc.PNDSC`, except that ``nu_hat`` is
    all NaN (there is no predictor; ``gains.kappa`` is unused).

    Control period: the learning loop is damped only by k2, so forward Euler needs roughly
    ``dt_s < k2 / (Gamma |phi|^2)``, about 1-2 ms in yaw with the Section 5 gains (k2 = 160) and 24
    sigmoids. On a toy fleet 10 ms diverges, 5 ms does not converge, 2 ms converges (yaw network error
    still ~34 % of f), 1 ms converges well (~7 %).
    """

    def _adapt(
        self, *, phi: np.ndarray, f_hat: np.ndarray, tau: np.ndarray, nu: np.ndarray, z2: np.ndarray
    ) -> tuple[np.ndarray, None]:
        g = self.gains
        w_hat_dot = -g.Gamma * (phi[:, :, None] * z2[:, None, :] + g.k_W * self.W_hat)
        return w_hat_dot, None

    def reset(self, eta: np.ndarray, nu: np.ndarray, messages: Messages) -> None:
        """As :meth:`NeuralDSC.reset`; the (absent) predictor state stays NaN."""
        super().reset(eta, nu, messages)
        self.state.nu_hat[...] = np.nan
