"""Activation vector phi(xi) of the linear-in-weights network ``f_hat = What^T phi(xi)`` (Section 2, 4).

The network has one fixed, random hidden layer and adaptive output weights What in R^((s+1) x 3):

    phi(xi) = [b, phi_1(xi), ..., phi_s(xi)]                                   (paper, after eq. 9)
    xi      = [1, nu(t), nu(t - t_d), tau(t - dt)]  in R^10                     (Section 4, Lemma 3)

Only What adapts (eqs. 65 / NDSC); the hidden layer is drawn once from ``NeuralConfig.seed``.

Input scaling: before the hidden layer every entry of xi is divided by a fixed scale, ``nu_scale`` for
the two nu blocks and ``tau_scale`` for the tau block (the leading 1 is not scaled), so the hidden
units see order-1 numbers instead of ~1 m/s next to ~1000 N.

Hidden units, with xi' the scaled input:

* ``sigmoid``: phi_k = 1 / (1 + exp(-a v_k^T xi')), v_k ~ N(0, weight_scale^2 I) in R^10; the constant
  1 in xi' makes the first row of V act as each unit's bias.
* ``tanh``: phi_k = tanh(v_k^T xi'), same V.
* ``rbf``: phi_k = exp(-|xi'_{1:} - c_k|^2 / (2 w^2)), centres c_k uniform in [-1, 1]^(n-1) on the
  scaled nu/tau entries (the constant 1 is dropped), w = ``rbf_width``.
"""

from __future__ import annotations

import numpy as np

from controllers.gains import GainError, NeuralConfig
from controllers.planar import DOF
from controllers.sums import sum_from_first, sum_from_zero

__all__ = ["FeatureMap", "build_xi", "XI_DIM"]

XI_NU, XI_NU_DELAYED, XI_TAU = 1, 1 + DOF, 1 + 2 * DOF
"""Offsets in xi of nu(t), nu(t - t_d) and tau(t - dt) (DOF each; xi[0] is the constant 1)."""
XI_DIM = XI_TAU + DOF
"""Length of the AUV network input xi = [1, nu(t), nu(t - t_d), tau(t - dt)]."""


def build_xi(nu_body: np.ndarray, nu_delayed_body: np.ndarray, tau_prev_N: np.ndarray) -> np.ndarray:
    """Stack the raw (unscaled) network input of every follower.

    Args:
        nu_body: (M, 3) nu(t) [m/s, m/s, rad/s].
        nu_delayed_body: (M, 3) nu(t - t_d), same units.
        tau_prev_N: (M, 3) the previous control step's command tau(t - dt) [N, N, N m].

    Returns:
        (M, 10) xi = [1, nu(t), nu(t - t_d), tau(t - dt)].
    """
    nu_body = np.asarray(nu_body, dtype=float)
    m = nu_body.shape[0]
    xi = np.empty((m, XI_DIM))
    xi[:, 0] = 1.0
    xi[:, XI_NU:XI_NU + DOF] = nu_body
    xi[:, XI_NU_DELAYED:XI_NU_DELAYED + DOF] = nu_delayed_body
    xi[:, XI_TAU:XI_TAU + DOF] = tau_prev_N
    return xi


class FeatureMap:
    """phi: R^n -> R^(s+1), vectorised over followers; fixed after construction.

    Args:
        config: the network configuration (size, kind, slope, bias b, seed, scales).
        input_scale: optional divisors of the n raw inputs, shape (n,), first entry 1 (the constant).
            Default: the AUV input of length 10, ``[1, nu_scale, nu_scale, tau_scale]``. Example 1 passes
            its own (length 3) scale.

    Attributes:
        n_inputs: n, length of xi.
        n_features: s + 1, length of phi.
        input_scale: (n,) the divisors applied to xi.
        V: (n, s) hidden-layer input weights (sigmoid/tanh), or None.
        centres: (s, n - 1) Gaussian centres in scaled units (rbf), or None.
    """

    def __init__(self, config: NeuralConfig, *, input_scale: np.ndarray | None = None) -> None:
        self.config = config
        if input_scale is None:
            scale = np.concatenate(([1.0], config.nu_scale, config.nu_scale, config.tau_scale))
        else:
            scale = np.array(input_scale, dtype=float).reshape(-1)
            if scale.size < 2 or not np.all(np.isfinite(scale)) or not np.all(scale > 0.0):
                raise GainError(f"neural.input_scale: must be >= 2 finite entries > 0, got {scale.tolist()}")
        self.input_scale: np.ndarray = scale
        self.input_scale.setflags(write=False)
        self.n_inputs = int(scale.size)
        self.n_features = config.n_hidden + 1
        rng = np.random.default_rng(config.seed)
        self.V: np.ndarray | None = None
        self.centres: np.ndarray | None = None
        if config.activation == "rbf":
            self.centres = rng.uniform(-1.0, 1.0, size=(config.n_hidden, self.n_inputs - 1))
        else:
            self.V = rng.normal(0.0, config.weight_scale, size=(self.n_inputs, config.n_hidden))

    def __call__(self, xi: np.ndarray) -> np.ndarray:
        """Evaluate phi for every follower.

        Args:
            xi: (M, n) raw network inputs (e.g. from :func:`build_xi`), first column 1.

        Returns:
            (M, s + 1) phi = [b, phi_1, ..., phi_s], all entries in [0, 1] (sigmoid, rbf) or [-1, 1]
            (tanh) apart from b.
        """
        xi = np.asarray(xi, dtype=float)
        if xi.ndim != 2 or xi.shape[1] != self.n_inputs:
            raise ValueError(f"xi: expected shape (M, {self.n_inputs}), got {xi.shape}")
        xs = xi / self.input_scale
        cfg = self.config
        out = np.empty((xi.shape[0], self.n_features))
        out[:, 0] = cfg.bias
        if cfg.activation == "rbf":
            assert self.centres is not None
            d2 = sum_from_zero((xs[:, None, 1:] - self.centres[None, :, :]) ** 2, axis=-1)
            out[:, 1:] = np.exp(-d2 / (2.0 * cfg.rbf_width**2))
        else:
            assert self.V is not None
            # products summed in a stated order (controllers.sums) instead of ``xs @ V``: BLAS picks different
            # kernels (and rounding) for different numbers of rows, and follower i's features should not
            # depend, bit for bit, on how many followers are stacked with it.
            pre = sum_from_first(xs[:, :, None] * self.V[None, :, :], axis=1)
            if cfg.activation == "sigmoid":
                # 0.5 (1 + tanh(a x / 2)) == 1 / (1 + exp(-a x)) without overflow for large |x|
                out[:, 1:] = 0.5 * (1.0 + np.tanh(0.5 * cfg.sigmoid_a * pre))
            else:
                out[:, 1:] = np.tanh(pre)
        return out
