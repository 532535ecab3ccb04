"""Example 1 of the paper (Section 3, eqs. 56-57): a scalar check of the PNDSC idea, without MuJoCo.

Plant (eq. 56), with the unknown f entering with a plus sign:

    x1_dot = x2,    x2_dot = f(x1, x2, t) + u,    f = x2^2 + x1 x2 + sin(t) cos^2(0.5 t)

Both laws share the DSC part (docs/equations.md, Example 1):

    alpha = -k1 x1,   gamma x2d_dot = alpha - x2d,   z2 = x2 - x2d,
    u = -k2 z2 + x2d_dot - What^T phi(xi)

and differ in the weight update:

* PNDSC: predictor ``xhat2_dot = What^T phi + u - (k2 + kappa) xtilde2`` (xtilde2 = xhat2 - x2) and
  ``What_dot = -Gamma [ phi xtilde2 + kW What ]``, so ``xtilde2_dot = -(k2 + kappa) xtilde2 + Wtilde^T
  phi - eps``;
* NDSC (eq. 57): ``What_dot = Gamma [ phi z2 - kW What ]``, so ``z2_dot = -k2 z2 - Wtilde^T phi + eps``.

(The signs are the mirror image of the AUV law, whose plant has ``-f``; each was checked by
simulation: the learning converges.)

**Reconstructed** parameters (the extracted text reads k2 = 10 000 and Gamma = 0.1, which contradicts
Remark 6's kappa = 2 sqrt(Gamma) - k2 = 198; the consistent reading is k2 = 2, Gamma = 10000): k1 = 2,
k2 = 2, Gamma = 10000, kW = 1e-4, kappa = 198, gamma = 0.1 s, x1(0) = -1, x2(0) = 2, xhat2(0) = 0.1,
sigmoid slope a = 2. Not given at all, hence also reconstructed: the network input
``xi = [1, x1, x2]`` (the states f depends on; the explicit time term of f is left to the adaptation),
the hidden layer (``Example1Params.neural``: 10 sigmoids with fixed random input weights as in
:class:`controllers.neural.FeatureMap`), and the initial states the paper does not list, which start
at 0: What(0) = 0 and x2d(0) = 0.

x2d(0) decides the PNDSC/NDSC comparison. With x2d(0) = 0 both laws start with an error of the same
size (z2(0) = 2 for NDSC, xtilde2(0) = -1.9 for PNDSC) and PNDSC's input is about half as large and
half as rough, as the paper's Fig. 1 shows. With x2d(0) = alpha(0) = 2 (``x2d_0=None``) NDSC starts
with z2(0) = 0, so it has no learning transient at all, while PNDSC keeps the one caused by
xhat2(0) = 0.1 != x2(0): NDSC's input is then several times smaller and smoother.

The closed loop is an ODE (u is not a network input, so there is no algebraic loop) integrated by
fixed-step RK4.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from controllers.gains import GainError, NeuralConfig, check_scalar
from controllers.neural import FeatureMap

__all__ = ["EXAMPLE1_KINDS", "Example1Params", "Example1Result", "run_example1", "true_f"]

EXAMPLE1_KINDS: tuple[str, ...] = ("pndsc", "ndsc")


def true_f(t_s: np.ndarray | float, x1: np.ndarray | float, x2: np.ndarray | float) -> np.ndarray:
    """The unknown dynamics of eq. (56): f = x2^2 + x1 x2 + sin(t) cos^2(0.5 t)."""
    t = np.asarray(t_s, dtype=float)
    return np.asarray(x2) ** 2 + np.asarray(x1) * np.asarray(x2) + np.sin(t) * np.cos(0.5 * t) ** 2


def _default_neural() -> NeuralConfig:
    # 10 sigmoids of slope a = 2 on [1, x1, x2] (the size is reconstructed); t_d/scales are unused here.
    return NeuralConfig(n_hidden=10, activation="sigmoid", sigmoid_a=2.0, bias=1.0, weight_scale=1.0, seed=0)


@dataclass(frozen=True)
class Example1Params:
    """Parameters of Example 1 (all reconstructed, see the module docstring).

    Attributes:
        k1: outer-loop gain [1/s].
        k2: inner-loop gain [1/s].
        kappa: extra predictor damping of PNDSC [1/s] (Remark 6: 2 sqrt(Gamma) - k2 = 198).
        Gamma: adaptation gain [-].
        k_W: leakage [-] (weight decay rate Gamma k_W = 1 /s).
        gamma_s: command-filter time constant [s].
        x1_0, x2_0: initial plant state.
        xhat2_0: initial predictor state (PNDSC only). The paper's 0.1 differs from x2(0) = 2, so the
            PNDSC run starts with a prediction error (Remark 2 would set it to x2(0)).
        x2d_0: initial filter state (reconstructed: 0, like every state the paper does not list).
            None means alpha(0) = -k1 x1(0), which gives NDSC z2(0) = 0 (see the module docstring).
        duration_s: simulated time [s].
        dt_s: RK4 step [s].
        x_scale: divisors (x1, x2) of the network inputs before the hidden layer.
        neural: hidden layer (n_hidden, activation, sigmoid_a, bias b, weight_scale, seed); its AUV
            fields (t_d_s, nu_scale, tau_scale) are unused.
    """

    k1: float = 2.0
    k2: float = 2.0
    kappa: float = 198.0
    Gamma: float = 10000.0
    k_W: float = 1e-4
    gamma_s: float = 0.1
    x1_0: float = -1.0
    x2_0: float = 2.0
    xhat2_0: float = 0.1
    x2d_0: float | None = 0.0
    duration_s: float = 20.0
    dt_s: float = 1e-3
    x_scale: tuple[float, float] = (1.0, 1.0)
    neural: NeuralConfig = field(default_factory=_default_neural)

    def __post_init__(self) -> None:
        for name in ("k1", "k2", "kappa", "Gamma", "gamma_s", "duration_s", "dt_s"):
            object.__setattr__(self, name, check_scalar(f"example1.{name}", getattr(self, name)))
        object.__setattr__(self, "k_W", check_scalar("example1.k_W", self.k_W, strict=False))
        for name in ("x1_0", "x2_0", "xhat2_0") + (("x2d_0",) if self.x2d_0 is not None else ()):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(float(v)):
                raise GainError(f"example1.{name}: must be a finite real number, got {v!r}")
            object.__setattr__(self, name, float(v))
        xs = tuple(self.x_scale)
        if len(xs) != 2 or not all(isinstance(v, int | float) and math.isfinite(v) and v > 0 for v in xs):
            raise GainError(f"example1.x_scale: must be 2 finite numbers > 0, got {self.x_scale!r}")
        object.__setattr__(self, "x_scale", tuple(float(v) for v in xs))
        if not isinstance(self.neural, NeuralConfig):
            raise GainError(f"example1.neural: expected a NeuralConfig, got {type(self.neural).__name__}")
        if self.dt_s > self.duration_s:
            raise GainError(f"example1.dt_s: must be <= duration_s = {self.duration_s}, got {self.dt_s}")

    @property
    def n_steps(self) -> int:
        """Number of RK4 steps, round(duration_s / dt_s)."""
        return int(round(self.duration_s / self.dt_s))


@dataclass(frozen=True)
class Example1Result:
    """Trajectories of one Example 1 run, sampled on the RK4 grid, each of shape (n_steps + 1,).

    Attributes:
        kind: "pndsc" or "ndsc".
        t_s: time [s].
        x1, x2: plant state.
        x2d: filtered virtual control.
        xhat2: predictor state (NaN for NDSC).
        u: control input.
        f: true unknown dynamics of eq. (56).
        f_hat: network output What^T phi.
        w_hat_dot_norm: Euclidean norm of What_dot.
    """

    kind: str
    t_s: np.ndarray
    x1: np.ndarray
    x2: np.ndarray
    x2d: np.ndarray
    xhat2: np.ndarray
    u: np.ndarray
    f: np.ndarray
    f_hat: np.ndarray
    w_hat_dot_norm: np.ndarray

    @property
    def dt_s(self) -> float:
        """Sample period [s]."""
        return float(self.t_s[1] - self.t_s[0])

    def l2(self, signal: np.ndarray, *, t_from_s: float = 0.0) -> float:
        """Truncated L2 norm sqrt(int |s|^2 dt) of a sampled signal from ``t_from_s`` to the end."""
        sel = self.t_s[: len(signal)] >= t_from_s
        return float(np.sqrt(np.sum(np.asarray(signal)[sel] ** 2) * self.dt_s))

    def u_rate(self) -> np.ndarray:
        """du/dt by forward differences, shape (n_steps,)."""
        return np.diff(self.u) / self.dt_s


def run_example1(kind: str, params: Example1Params | None = None) -> Example1Result:
    """Simulate Example 1 under PNDSC or NDSC with fixed-step RK4.

    Args:
        kind: "pndsc" or "ndsc".
        params: the parameters (defaults: the reconstructed values).

    Returns:
        The sampled trajectories.

    Raises:
        GainError: unknown kind.
    """
    if kind not in EXAMPLE1_KINDS:
        raise GainError(f"example1.kind: unknown controller {kind!r}; expected one of {EXAMPLE1_KINDS}")
    p = params if params is not None else Example1Params()
    fm = FeatureMap(p.neural, input_scale=np.array([1.0, *p.x_scale]))
    n_w = fm.n_features
    predictor = kind == "pndsc"
    xi = np.ones((1, 3))

    def rhs(t: float, y: np.ndarray) -> tuple[np.ndarray, float, float, float, float]:
        x1, x2, x2d, xhat2 = y[0], y[1], y[2], y[3]
        w = y[4:]
        xi[0, 1], xi[0, 2] = x1, x2
        phi = fm(xi)[0]
        f_hat = float(w @ phi)
        alpha = -p.k1 * x1
        x2d_dot = (alpha - x2d) / p.gamma_s
        z2 = x2 - x2d
        u = -p.k2 * z2 + x2d_dot - f_hat
        f = x2 * x2 + x1 * x2 + math.sin(t) * math.cos(0.5 * t) ** 2
        dy = np.empty_like(y)
        dy[0] = x2
        dy[1] = f + u
        dy[2] = x2d_dot
        if predictor:
            x_tilde2 = xhat2 - x2
            dy[3] = f_hat + u - (p.k2 + p.kappa) * x_tilde2
            dy[4:] = -p.Gamma * (phi * x_tilde2 + p.k_W * w)
        else:
            dy[3] = 0.0
            dy[4:] = p.Gamma * (phi * z2 - p.k_W * w)
        return dy, u, f, f_hat, float(np.linalg.norm(dy[4:]))

    n = p.n_steps
    h = p.dt_s
    t_s = np.arange(n + 1) * h
    out = {k: np.empty(n + 1) for k in ("x1", "x2", "x2d", "xhat2", "u", "f", "f_hat", "w_hat_dot_norm")}
    y = np.zeros(4 + n_w)
    y[0], y[1] = p.x1_0, p.x2_0
    y[2] = -p.k1 * p.x1_0 if p.x2d_0 is None else p.x2d_0
    y[3] = p.xhat2_0 if predictor else np.nan
    for k in range(n + 1):
        t = float(t_s[k])
        k1, u, f, f_hat, wdn = rhs(t, y)
        out["x1"][k], out["x2"][k], out["x2d"][k], out["xhat2"][k] = y[0], y[1], y[2], y[3]
        out["u"][k], out["f"][k], out["f_hat"][k], out["w_hat_dot_norm"][k] = u, f, f_hat, wdn
        if k == n:
            break
        k2 = rhs(t + 0.5 * h, y + 0.5 * h * k1)[0]
        k3 = rhs(t + 0.5 * h, y + 0.5 * h * k2)[0]
        k4 = rhs(t + h, y + h * k3)[0]
        y = y + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return Example1Result(kind=kind, t_s=t_s, **out)
