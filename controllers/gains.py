"""Gains of the containment laws and the configuration of their neural network.

Both are frozen dataclasses that refuse bad values in ``__post_init__`` with a :class:`GainError` whose
message names the field (``gains.k2: ...``). They are pure data: no numpy state, no randomness (the
random hidden layer is drawn by :class:`controllers.neural.FeatureMap` from ``NeuralConfig.seed``).

References are to Peng, Wang, Wang, Liu, "Containment control of networked autonomous underwater
vehicles: A predictor-based neural DSC design", ISA Transactions (2015), and to the project's
``docs/equations.md``, which states eqs. (58)-(65) with their signs.
"""

from __future__ import annotations

import math
import operator
from dataclasses import dataclass, field
from typing import Any

from controllers.planar import DOF

__all__ = ["GainError", "Gains", "InitialState", "NeuralConfig", "ACTIVATIONS", "NU_D_INITIAL",
           "NU_HAT_INITIAL", "WEIGHTS_INITIAL"]

ACTIVATIONS: tuple[str, ...] = ("sigmoid", "tanh", "rbf")
"""Hidden-layer kinds understood by :class:`controllers.neural.FeatureMap`."""

NU_D_INITIAL: tuple[str, ...] = ("alpha", "zero")
"""Initial filter states nu_d(0) of eq. (61): alpha(0) (no initial kick) or 0."""
NU_HAT_INITIAL: tuple[str, ...] = ("nu", "zero")
"""Initial predictor states nuhat(0) of eq. (64): nu(0) (Remark 2) or 0."""
WEIGHTS_INITIAL: tuple[str, ...] = ("zero", "random")
"""Initial network weights What(0): 0 or seeded normal entries."""


class GainError(ValueError):
    """A gain, a network setting or a controller choice that cannot be used.

    The message always starts with the dotted name of the offending field, e.g.
    ``gains.k2: must be > 0 on every axis, got (1000, -1, 160)``.
    """


def _fmt(value: Any) -> str:
    """Short repr of a user value for an error message."""
    if isinstance(value, tuple | list):
        return "(" + ", ".join(_fmt(v) for v in value) + ")"
    if isinstance(value, float) and value.is_integer() and math.isfinite(value):
        return str(int(value))
    return repr(value)


def check_scalar(name: str, value: Any, *, strict: bool = True) -> float:
    """Validate one finite scalar that must be > 0 (``strict``) or >= 0.

    Args:
        name: dotted field name used in the message (``gains.Gamma``).
        value: the user value.
        strict: require > 0 when True, >= 0 when False.

    Returns:
        ``float(value)``.

    Raises:
        GainError: not a real number, not finite, or out of range.
    """
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise GainError(f"{name}: must be a real number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise GainError(f"{name}: must be finite, got {_fmt(value)}")
    if strict and not v > 0.0:
        raise GainError(f"{name}: must be > 0, got {_fmt(value)}")
    if not strict and not v >= 0.0:
        raise GainError(f"{name}: must be >= 0, got {_fmt(value)}")
    return v


def check_axes(name: str, value: Any, *, n: int = DOF) -> tuple[float, ...]:
    """Validate an ``n``-tuple of finite gains, each > 0 (one per axis u, v, r).

    Args:
        name: dotted field name used in the message.
        value: the user value (tuple or list; a numpy array is accepted and converted).
        n: required length.

    Returns:
        The value as a tuple of floats.

    Raises:
        GainError: wrong type or length, a non-finite entry, or an entry <= 0.
    """
    try:
        items = tuple(value)
    except TypeError:
        raise GainError(f"{name}: must be a sequence of {n} numbers (u, v, r axes), got {value!r}") from None
    if len(items) != n:
        raise GainError(f"{name}: must have {n} entries (u, v, r axes), got {len(items)}: {_fmt(items)}")
    out = []
    for x in items:
        if isinstance(x, bool) or not isinstance(x, int | float) and not hasattr(x, "__float__"):
            raise GainError(f"{name}: entries must be real numbers, got {_fmt(items)}")
        out.append(float(x))
    if not all(math.isfinite(x) for x in out):
        raise GainError(f"{name}: must be finite on every axis, got {_fmt(items)}")
    if not all(x > 0.0 for x in out):
        raise GainError(f"{name}: must be > 0 on every axis, got {_fmt(items)}")
    return tuple(out)


def _check_int(name: str, value: Any, *, minimum: int) -> int:
    """Validate an integer (Python or numpy, not bool) >= ``minimum``."""
    try:
        if isinstance(value, bool):
            raise TypeError
        v = operator.index(value)
    except TypeError:
        raise GainError(f"{name}: must be an integer >= {minimum}, got {value!r}") from None
    if v < minimum:
        raise GainError(f"{name}: must be an integer >= {minimum}, got {v}")
    return v


@dataclass(frozen=True)
class Gains:
    """Gains of the PNDSC/NDSC containment laws, eqs. (58)-(65); the same for every follower.

    Defaults are the paper's Section 5 values. Per-axis gains are the diagonals of the paper's diagonal
    matrices, ordered (surge u, sway v, yaw r).

    Attributes:
        k1: kinematic gain of eq. (60') [1/s], diag(k1), shape (3,).
        k2: velocity-error gain of eq. (63) [N s/m, N s/m, N m s/rad], shape (3,).
        kappa: extra predictor damping of eq. (64), same units as k2, shape (3,). Remark 6 suggests
            ``kappa = 2 sqrt(Gamma) - k2`` in the normalised (unit-inertia) case.
        Gamma: adaptation gain of eqs. (65) / NDSC [dimensionless x units of f per unit of phi], scalar.
        k_W: leakage (sigma-modification) of the weight update [-]; ``Gamma * k_W`` is the weight decay
            rate in 1/s (1 /s with the defaults). May be 0 (no leakage).
        gamma_s: time constant of the first-order command filter of eq. (61) [s].
    """

    k1: tuple[float, float, float] = field(
        default=(5.0, 5.0, 5.0),
        metadata={"doc": "Kinematic gain of eq. (60') [u, v, r], > 0.", "unit": "1/s"},
    )
    k2: tuple[float, float, float] = field(
        default=(1000.0, 1250.0, 160.0),
        metadata={
            "doc": "Velocity-error gain of eq. (63) [u, v, r], > 0.",
            "unit": "N s/m, N s/m, N m s/rad",
        },
    )
    kappa: tuple[float, float, float] = field(
        default=(2000.0, 2500.0, 800.0),
        metadata={
            "doc": "Extra predictor damping of eq. (64) [u, v, r], > 0 (Remark 6: about 2 sqrt(Gamma) - k2 "
            "in the normalised case).",
            "unit": "N s/m, N s/m, N m s/rad",
        },
    )
    Gamma: float = field(
        default=10000.0, metadata={"doc": "Adaptation gain of the weight update (eq. 65), > 0."}
    )
    k_W: float = field(
        default=1e-4,
        metadata={
            "doc": "Leakage (sigma-modification) of the weight update, >= 0 (0: no leakage); Gamma * k_W is "
            "the weight decay rate in 1/s.",
        },
    )
    gamma_s: float = field(
        default=0.02,
        metadata={"doc": "Time constant of the first-order command filter of eq. (61), > 0.", "unit": "s"},
    )

    def __post_init__(self) -> None:
        for name in ("k1", "k2", "kappa"):
            object.__setattr__(self, name, check_axes(f"gains.{name}", getattr(self, name)))
        object.__setattr__(self, "Gamma", check_scalar("gains.Gamma", self.Gamma))
        object.__setattr__(self, "k_W", check_scalar("gains.k_W", self.k_W, strict=False))
        object.__setattr__(self, "gamma_s", check_scalar("gains.gamma_s", self.gamma_s))


@dataclass(frozen=True)
class NeuralConfig:
    """The single-hidden-layer network ``f_hat = What^T phi(xi)`` of eqs. (63)-(65).

    ``phi(xi) = [b, phi_1(xi), ..., phi_s(xi)]`` in R^(s+1) with the input
    ``xi = [1, nu(t), nu(t - t_d), tau(t - dt)]`` in R^10 (Section 4; the tau entry is the previous
    control step's command because tau(t) itself is what the law is computing). The paper gives neither
    the size nor the kind of the hidden layer for the AUV example: the defaults below are
    **reconstructed** and are scenario parameters.

    Input scaling (before the hidden layer): the nu entries are divided by ``nu_scale`` and the tau
    entries by ``tau_scale``, so that every entry is of order 1 (velocities ~1 m/s and forces ~1000 N
    otherwise differ by three orders of magnitude). The leading constant 1 is not scaled.

    Attributes:
        n_hidden: number s of hidden neurons (reconstructed: 24).
        activation: ``"sigmoid"`` (1/(1+exp(-a x)), Example 1's choice), ``"tanh"`` or ``"rbf"``
            (Gaussian exp(-|xi' - c|^2 / (2 w^2)) on the 9 scaled nu/tau entries xi').
        sigmoid_a: slope a of the sigmoid [-] (Example 1: a = 2). Unused by tanh/rbf.
        bias: the constant b, first entry of phi [-].
        t_d_s: delay of the nu(t - t_d) input [s], >= 0. The controller rounds it to a whole number
            ``round(t_d_s / dt_s)`` of control periods (0 means nu(t - t_d) = nu(t)).
        nu_scale: divisors of (u, v, r) in xi [m/s, m/s, rad/s].
        tau_scale: divisors of (tau_u, tau_v, tau_r) in xi [N, N, N m].
        weight_scale: standard deviation of the fixed random hidden-layer input weights [-].
        rbf_width: width w of the Gaussian units in scaled input units [-] (reconstructed: 1, about
            the distance from the origin to a centre drawn uniformly in [-1, 1]^9 is sqrt(3)).
        seed: seed of ``np.random.default_rng`` drawing the fixed hidden layer (weights or centres).
    """

    n_hidden: int = field(default=24, metadata={"doc": "Number s of hidden neurons, >= 1."})
    activation: str = field(
        default="sigmoid",
        metadata={
            "doc": "Hidden-layer kind: sigmoid 1/(1 + exp(-a x)), tanh, or rbf (Gaussian exp(-|xi' - c|^2 / "
            "(2 w^2)) on the 9 scaled nu/tau inputs xi').",
        },
    )
    sigmoid_a: float = field(
        default=2.0, metadata={"doc": "Slope a of the sigmoid 1/(1 + exp(-a x)) (unused by tanh and rbf)."}
    )
    bias: float = field(default=1.0, metadata={"doc": "Constant b, first entry of phi."})
    t_d_s: float = field(
        default=0.05,
        metadata={
            "doc": "Delay of the nu(t - t_d) input, >= 0 (rounded to whole control periods).",
            "unit": "s",
        },
    )
    nu_scale: tuple[float, float, float] = field(
        default=(1.0, 1.0, 1.0),
        metadata={"doc": "Divisors of (u, v, r) in the network input.", "unit": "m/s, m/s, rad/s"},
    )
    tau_scale: tuple[float, float, float] = field(
        default=(1000.0, 1000.0, 200.0),
        metadata={"doc": "Divisors of (tau_u, tau_v, tau_r) in the network input.", "unit": "N, N, N m"},
    )
    weight_scale: float = field(
        default=1.0, metadata={"doc": "Standard deviation of the fixed random hidden-layer input weights."}
    )
    rbf_width: float = field(
        default=1.0, metadata={"doc": "Width w of the Gaussian units (rbf), in scaled input units."}
    )
    seed: int = field(
        default=0, metadata={"doc": "Seed of the fixed random hidden layer (weights or centres)."}
    )

    def __post_init__(self) -> None:
        object.__setattr__(self, "n_hidden", _check_int("neural.n_hidden", self.n_hidden, minimum=1))
        if self.activation not in ACTIVATIONS:
            raise GainError(f"neural.activation: must be one of {ACTIVATIONS}, got {self.activation!r}")
        object.__setattr__(self, "sigmoid_a", check_scalar("neural.sigmoid_a", self.sigmoid_a))
        b = self.bias
        if isinstance(b, bool) or not isinstance(b, int | float) or not math.isfinite(float(b)):
            raise GainError(f"neural.bias: must be a finite real number, got {b!r}")
        object.__setattr__(self, "bias", float(b))
        object.__setattr__(self, "t_d_s", check_scalar("neural.t_d_s", self.t_d_s, strict=False))
        object.__setattr__(self, "nu_scale", check_axes("neural.nu_scale", self.nu_scale))
        object.__setattr__(self, "tau_scale", check_axes("neural.tau_scale", self.tau_scale))
        object.__setattr__(self, "weight_scale", check_scalar("neural.weight_scale", self.weight_scale))
        object.__setattr__(self, "rbf_width", check_scalar("neural.rbf_width", self.rbf_width))
        object.__setattr__(self, "seed", _check_int("neural.seed", self.seed, minimum=0))


@dataclass(frozen=True)
class InitialState:
    """The initial internal states of the laws at t = 0, which the paper leaves open (**reconstructed**).

    The defaults are the shipped choices (docs/equations.md, Remark 2); every alternative is what another
    reading of the paper would do.

    Attributes:
        nu_d: filter state nu_d(0) of eq. (61): ``"alpha"`` (nu_d(0) = alpha(0): no initial kick of
            Mbar nu_d_dot) or ``"zero"`` (nu_d(0) = 0: the first command carries Mbar alpha(0) / gamma).
        nu_hat: predictor state nuhat(0) of eq. (64), PNDSC only: ``"nu"`` (nuhat(0) = nu(0), Remark 2) or
            ``"zero"`` (nuhat(0) = 0; the same as "nu" when the vehicles start at rest).
        weights: What(0): ``"zero"`` or ``"random"`` (entries drawn once, i.i.d. normal with standard
            deviation ``weights_std`` from ``np.random.default_rng(weights_seed)``, the same for both laws).
        weights_std: standard deviation of the random What(0) entries [N, N, N m per unit of phi].
        weights_seed: seed of the random What(0).
    """

    nu_d: str = field(
        default="alpha",
        metadata={
            "doc": "Filter state nu_d(0) of eq. (61): alpha (nu_d(0) = alpha(0), no initial kick) or zero "
            "(nu_d(0) = 0: the first command carries Mbar alpha(0) / gamma).",
        },
    )
    nu_hat: str = field(
        default="nu",
        metadata={
            "doc": "Predictor state nuhat(0) of eq. (64) (pndsc only): nu (nuhat(0) = nu(0), Remark 2) or "
            "zero (the same when the followers start at rest).",
        },
    )
    weights: str = field(
        default="zero",
        metadata={
            "doc": "Network weights What(0): zero, or random (i.i.d. normal entries, `weights_std`, "
            "`weights_seed`; the same draw for both laws).",
        },
    )
    weights_std: float = field(
        default=1.0,
        metadata={
            "doc": "Standard deviation of the random What(0) entries (weights = random), > 0.",
            "unit": "N or N m",
        },
    )
    weights_seed: int = field(default=0, metadata={"doc": "Seed of the random What(0), integer >= 0."})

    def __post_init__(self) -> None:
        for name, known in (("nu_d", NU_D_INITIAL), ("nu_hat", NU_HAT_INITIAL), ("weights", WEIGHTS_INITIAL)):
            if getattr(self, name) not in known:
                raise GainError(f"initial.{name}: must be one of {known}, got {getattr(self, name)!r}")
        object.__setattr__(self, "weights_std", check_scalar("initial.weights_std", self.weights_std))
        seed = _check_int("initial.weights_seed", self.weights_seed, minimum=0)
        object.__setattr__(self, "weights_seed", seed)
