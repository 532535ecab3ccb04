"""Ocean disturbances tau_w: first-order Gauss-Markov per vehicle and axis (Section 5), exact discretisation.

    tau_w_dot + gamma_w tau_w = w   (w white noise)

is sampled exactly on a grid of step h (HYDRO-NOTES.md):

    x_{k+1} = mu + a (x_k - mu) + sigma sqrt(1 - a^2) n_k,   a = exp(-gamma_w h),   n_k ~ N(0, 1),

with sigma the *stationary* standard deviation, so the statistics do not depend on h; x_0 is drawn from the
stationary law. Each (vehicle, axis) has its own `np.random.Generator`, derived from the scenario seed and a
stable key of the vehicle's *name*: adding or reordering vehicles does not change the others' disturbances.
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.signal import lfilter

from auv_mujoco.errors import ConfigError

AXES = ("u", "v", "r")


def stream(seed: int, *key: str | int) -> np.random.Generator:
    """A generator for one named random stream: SeedSequence(seed, spawn_key=crc32 of each key part)."""
    spawn_key = tuple(zlib.crc32(k.encode()) if isinstance(k, str) else int(k) for k in key)
    return np.random.default_rng(np.random.SeedSequence(entropy=int(seed), spawn_key=spawn_key))


def _triple(name: str, value: Sequence[float], *, positive: bool = False, nonnegative: bool = False):
    if not isinstance(value, (tuple, list)) or len(value) != 3:
        raise ConfigError(f"{name}: must be 3 numbers [u, v, r], got {value!r}")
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
class GaussMarkovParams:
    """Gauss-Markov disturbance of one vehicle, per body axis [u, v, r] (reconstructed defaults: the paper gives
    none; tens of newtons, as the unknown dynamics of its Fig. 5-6 suggest).

    Attributes:
        mean: stationary mean [N, N, N m].
        sigma: stationary standard deviation [N, N, N m] (0 switches an axis off).
        gamma_w: inverse correlation time [1/s] (> 0).
    """

    mean: tuple[float, float, float] = field(
        default=(20.0, 10.0, 5.0),
        metadata={
            "doc": "Stationary mean of the Gauss-Markov disturbance tau_w [u, v, r].",
            "unit": "N, N, N m",
        },
    )
    sigma: tuple[float, float, float] = field(
        default=(20.0, 20.0, 5.0),
        metadata={
            "doc": "Stationary standard deviation [u, v, r], >= 0 (0 switches an axis off).",
            "unit": "N, N, N m",
        },
    )
    gamma_w: tuple[float, float, float] = field(
        default=(0.5, 0.5, 0.5), metadata={"doc": "Inverse correlation time [u, v, r], > 0.", "unit": "1/s"}
    )
    enabled: bool = field(default=True, metadata={"doc": "false: no disturbance (tau_w = 0)."})

    def __post_init__(self) -> None:
        object.__setattr__(self, "mean", _triple("disturbance.mean", self.mean))
        object.__setattr__(self, "sigma", _triple("disturbance.sigma", self.sigma, nonnegative=True))
        object.__setattr__(self, "gamma_w", _triple("disturbance.gamma_w", self.gamma_w, positive=True))


class GaussMarkov:
    """Vectorised exact Gauss-Markov sampler for M vehicles x 3 axes, held over steps of `dt_s`.

    Noise is drawn per stream in blocks of `block` steps (a pure performance choice: the sequence of each
    stream does not depend on the block size).
    """

    def __init__(
        self,
        names: Sequence[str],
        params: Sequence[GaussMarkovParams],
        *,
        dt_s: float,
        seed: int,
        block: int = 1024,
        stream_prefix: str = "tau_w",
    ) -> None:
        if not (dt_s > 0 and math.isfinite(dt_s)):
            raise ConfigError(f"disturbance: step must be > 0, got {dt_s!r}")
        self.names = tuple(names)
        n = len(self.names)
        self.mean = np.array([p.mean for p in params], dtype=float).reshape(n, 3)
        self.sigma = np.array([p.sigma for p in params], dtype=float).reshape(n, 3)
        enabled = np.array([p.enabled for p in params], dtype=bool).reshape(n, 1)
        self.mean = np.where(enabled, self.mean, 0.0)
        self.sigma = np.where(enabled, self.sigma, 0.0)
        gamma = np.array([p.gamma_w for p in params], dtype=float).reshape(n, 3)
        self.a = np.exp(-gamma * dt_s)
        self.b = self.sigma * np.sqrt(1.0 - self.a**2)
        self._rngs = [[stream(seed, stream_prefix, name, ax) for ax in AXES] for name in self.names]
        self._block = int(block)
        self._buf = np.zeros((self._block, n, 3))
        self._k = self._block  # forces a refill on first use
        # x_0 from the stationary law: the first normal of every stream
        n0 = np.array([[rng.standard_normal() for rng in row] for row in self._rngs]).reshape(n, 3)
        self._dev = self.sigma * n0
        self._x = self.mean + self._dev

    def _refill(self) -> None:
        n = len(self.names)
        noise = np.empty((self._block, n, 3))
        for i, row in enumerate(self._rngs):
            for j, rng in enumerate(row):
                noise[:, i, j] = rng.standard_normal(self._block)
        dev = self._dev  # the deviation is the state, so blocks chain exactly (x - mean would round)
        out = np.empty_like(noise)
        for i in range(n):
            for j in range(3):
                a, b = self.a[i, j], self.b[i, j]
                # y_k = a y_{k-1} + b n_k, with y_{-1} = current deviation (zi = a * y_{-1})
                out[:, i, j], _ = lfilter([b], [1.0, -a], noise[:, i, j], zi=[a * dev[i, j]])
        self._dev_buf = out
        self._buf = out + self.mean
        self._k = 0

    @property
    def value(self) -> np.ndarray:
        """Current tau_w (M, 3), held over the present step."""
        return self._x

    def advance(self) -> np.ndarray:
        """Move to the next step and return its tau_w (M, 3)."""
        if self._k >= self._block:
            self._refill()
        self._x = self._buf[self._k].copy()
        self._dev = self._dev_buf[self._k]
        self._k += 1
        return self._x


class NoDisturbance:
    """tau_w = 0 (a disturbance that is switched off)."""

    def __init__(self, n: int) -> None:
        self._x = np.zeros((n, 3))

    @property
    def value(self) -> np.ndarray:
        return self._x

    def advance(self) -> np.ndarray:
        return self._x
