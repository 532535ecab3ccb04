"""The kinds of ocean disturbance tau_w, and the one place a scenario's [disturbance] becomes a model.

A kind is a name (``disturbance.kind`` in a scenario), a sentence for the scenario reference, and a factory that
builds the model of the followers that use it. A model has three calls, which are all the loop uses:

* ``value``: the (M, 3) body-frame tau_w [N, N, N m] held over the present control step;
* ``advance()``: move to the next step and return its tau_w;
* ``take(n, out=None)``: the next n steps' values at once, (n, M, 3), leaving the model where n ``advance()``
  calls would (the native steppers draw a block of steps this way).

Built in: ``gauss_markov`` (the paper's Section 5 disturbance, :class:`~auv_mujoco.world.disturbances.GaussMarkov`),
``sinusoid`` (a periodic, wave-like force, :class:`~auv_mujoco.world.wave_disturbance.Sinusoid`) and ``none``.
:func:`register` adds a kind (docs/design.md, "A disturbance"). Followers of different kinds in one scenario get
one model per kind, stacked by :class:`Stacked`; a scenario of one kind gets that kind's model itself.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from auv_mujoco.errors import ConfigError
from auv_mujoco.frames import DOF
from auv_mujoco.world.disturbances import AXES, GaussMarkov, NoDisturbance, take_out
from auv_mujoco.world.wave_disturbance import Sinusoid


class Disturbance(Protocol):
    """What the loop needs of a disturbance model (see the module docstring)."""

    @property
    def value(self) -> np.ndarray: ...

    def advance(self) -> np.ndarray: ...

    def take(self, n_steps: int, out: np.ndarray | None = None) -> np.ndarray: ...


Factory = Callable[[Sequence[str], Sequence["DisturbanceParams"], float, int], Disturbance]
"""``make(names, params, dt_s, seed)``: the model of the named followers (one params each), stepped every dt_s."""


@dataclass(frozen=True)
class DisturbanceKind:
    """One kind of disturbance: its scenario name, a sentence for the reference, its factory and its keys."""

    name: str
    doc: str
    make: Factory
    keys: tuple[str, ...] = ()
    """The [disturbance] keys (besides ``kind``) this kind reads; the scenario reference lists them."""


KINDS: dict[str, DisturbanceKind] = {}
"""Every known kind by name, in the order registered: the built-in ``gauss_markov``, ``sinusoid`` and ``none``
(registered below, as this module loads), then any kind a user registers with :func:`register`."""


def register(kind: DisturbanceKind) -> DisturbanceKind:
    """Add a kind (a name already taken is refused: a kind cannot be replaced by accident)."""
    if kind.name in KINDS:
        raise ValueError(f"disturbance kind {kind.name!r} is already registered")
    KINDS[kind.name] = kind
    return kind


register(DisturbanceKind(
    "gauss_markov", "first-order Gauss-Markov per vehicle and axis, the paper's (`mean`, `sigma`, `gamma_w`)",
    lambda names, params, dt_s, seed: GaussMarkov(names, params, dt_s=dt_s, seed=seed),
    ("mean", "sigma", "gamma_w", "enabled")))
register(DisturbanceKind(
    "sinusoid", "mean + amplitude sin(2 pi t / period_s + phase_rad) per axis, a wave-like periodic force",
    lambda names, params, dt_s, seed: Sinusoid(names, params, dt_s=dt_s),
    ("mean", "amplitude", "period_s", "phase_rad", "enabled")))
register(DisturbanceKind("none", "tau_w = 0", lambda names, params, dt_s, seed: NoDisturbance(len(names))))


def _triple(name: str, value: Sequence[float], *, positive: bool = False, nonnegative: bool = False):
    if not isinstance(value, (tuple, list)) or len(value) != DOF:
        raise ConfigError(f"{name}: must be {DOF} numbers [u, v, r], got {value!r}")
    out = []
    for axis, v in zip(AXES, value, strict=True):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ConfigError(f"{name}[{axis}]: must be a finite number, got {v!r}")
        if positive and v <= 0:
            raise ConfigError(f"{name}[{axis}]: must be > 0, got {v!r}")
        if nonnegative and v < 0:
            raise ConfigError(f"{name}[{axis}]: must be >= 0, got {v!r}")
        out.append(float(v))
    return tuple(out)


@dataclass(frozen=True)
class DisturbanceParams:
    """The disturbance of one vehicle, per body axis [u, v, r] (reconstructed defaults: the paper gives none; tens
    of newtons, as the unknown dynamics of its Fig. 5-6 suggest). Each kind reads its own keys.

    Attributes:
        kind: which model (a name in :data:`KINDS`).
        mean: mean [N, N, N m] (gauss_markov: stationary; sinusoid: the level it oscillates about).
        sigma: gauss_markov: stationary standard deviation [N, N, N m] (0 switches an axis off).
        gamma_w: gauss_markov: inverse correlation time [1/s] (> 0).
        amplitude: sinusoid: amplitude [N, N, N m] (>= 0).
        period_s: sinusoid: period [s] (> 0).
        phase_rad: sinusoid: phase at t = 0 [rad].
        enabled: false: tau_w = 0 whatever the kind.
    """

    kind: str = field(default="gauss_markov", metadata={
        "doc": "Which model: " + "; ".join(f"{k.name}: {k.doc}" for k in KINDS.values()) + "."})
    mean: tuple[float, float, float] = field(
        default=(20.0, 10.0, 5.0),
        metadata={
            "doc": "Mean of tau_w [u, v, r] (gauss_markov: stationary mean; sinusoid: the level it oscillates "
                   "about).",
            "unit": "N, N, N m",
        },
    )
    sigma: tuple[float, float, float] = field(
        default=(20.0, 20.0, 5.0),
        metadata={
            "doc": "gauss_markov: stationary standard deviation [u, v, r], >= 0 (0 switches an axis off).",
            "unit": "N, N, N m",
        },
    )
    gamma_w: tuple[float, float, float] = field(
        default=(0.5, 0.5, 0.5),
        metadata={"doc": "gauss_markov: inverse correlation time [u, v, r], > 0.", "unit": "1/s"},
    )
    amplitude: tuple[float, float, float] = field(
        default=(20.0, 20.0, 5.0),
        metadata={"doc": "sinusoid: amplitude [u, v, r], >= 0.", "unit": "N, N, N m"},
    )
    period_s: tuple[float, float, float] = field(
        default=(8.0, 8.0, 8.0), metadata={"doc": "sinusoid: period [u, v, r], > 0.", "unit": "s"}
    )
    phase_rad: tuple[float, float, float] = field(
        default=(0.0, 0.0, 0.0), metadata={"doc": "sinusoid: phase at t = 0 [u, v, r].", "unit": "rad"}
    )
    enabled: bool = field(default=True, metadata={"doc": "false: no disturbance (tau_w = 0), whatever the kind."})

    def __post_init__(self) -> None:
        if not isinstance(self.kind, str) or self.kind not in KINDS:
            raise ConfigError(f"disturbance.kind: unknown kind {self.kind!r} (known: {', '.join(KINDS)})")
        object.__setattr__(self, "mean", _triple("disturbance.mean", self.mean))
        object.__setattr__(self, "sigma", _triple("disturbance.sigma", self.sigma, nonnegative=True))
        object.__setattr__(self, "gamma_w", _triple("disturbance.gamma_w", self.gamma_w, positive=True))
        object.__setattr__(self, "amplitude", _triple("disturbance.amplitude", self.amplitude, nonnegative=True))
        object.__setattr__(self, "period_s", _triple("disturbance.period_s", self.period_s, positive=True))
        object.__setattr__(self, "phase_rad", _triple("disturbance.phase_rad", self.phase_rad))


class Stacked:
    """Several models, each for some of the followers, seen as one (M, 3) model."""

    def __init__(self, n: int, parts: Sequence[tuple[np.ndarray, Disturbance]]) -> None:
        self._parts = [(np.asarray(rows, dtype=np.intp), model) for rows, model in parts]
        self._x = np.zeros((n, DOF))
        for rows, model in self._parts:
            self._x[rows] = model.value

    @property
    def value(self) -> np.ndarray:
        return self._x

    def advance(self) -> np.ndarray:
        x = np.empty_like(self._x)
        for rows, model in self._parts:
            x[rows] = model.advance()
        self._x = x
        return x

    def take(self, n_steps: int, out: np.ndarray | None = None) -> np.ndarray:
        """The next n_steps values (n_steps, M, 3), as each part's ``take``."""
        n, out = take_out("Stacked", n_steps, self._x, out)
        for rows, model in self._parts:
            out[:, rows] = model.take(n)
        if n:
            self._x = out[-1].copy()
        return out


def make_disturbance(names: Sequence[str], params: Sequence[DisturbanceParams], *, dt_s: float,
                     seed: int) -> Disturbance:
    """The disturbance model of a fleet: one model per kind in use (a vehicle with ``enabled = false`` is
    of its kind still, with tau_w = 0), stacked when the followers use more than one kind.

    Args:
        names: the followers' names (each kind's model derives its random streams from them).
        params: one :class:`DisturbanceParams` per follower.
        dt_s: the step the values are held over (the control period), s.
        seed: the scenario seed.
    """
    names, params = tuple(names), tuple(params)
    groups: dict[str, list[int]] = {}
    for i, p in enumerate(params):
        groups.setdefault(p.kind, []).append(i)
    models = [(rows, KINDS[kind].make([names[i] for i in rows], [params[i] for i in rows], dt_s, seed))
              for kind, rows in groups.items()]
    if not models:
        return NoDisturbance(0)
    if len(models) == 1:
        return models[0][1]
    return Stacked(len(names), models)
