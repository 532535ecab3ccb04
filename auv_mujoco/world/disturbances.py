"""The paper's ocean disturbance tau_w (kind ``gauss_markov``): first-order Gauss-Markov per vehicle and axis
(Section 5), exact discretisation.

    tau_w_dot + gamma_w tau_w = w   (w white noise)

is sampled exactly on a grid of step h (docs/equations.md, Disturbances):

    x_{k+1} = mu + a (x_k - mu) + sigma sqrt(1 - a^2) n_k,   a = exp(-gamma_w h),   n_k ~ N(0, 1),

with sigma the *stationary* standard deviation, so the statistics do not depend on h; x_0 is drawn from the
stationary law. Each (vehicle, axis) has its own `np.random.Generator`, derived from the scenario seed and a
stable key of the vehicle's *name*: adding or reordering vehicles does not change the others' disturbances.

The recurrence is evaluated by :func:`ar1_filter`, vectorised over the streams, with exactly the floating-point
operations of ``scipy.signal.lfilter([b], [1, -a], n, zi=[a y_prev])`` (which computed it before, and which
tests/test_disturbances.py compares it with bit for bit), so that the package does not import scipy.signal;
the loop over samples runs in the native core when it is available (``auv_ar1``: the same two roundings per
sample, so the same bits), in numpy otherwise.
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Sequence

import numpy as np

from auv_mujoco.errors import ConfigError
from auv_mujoco.frames import DOF

AXES = ("u", "v", "r")


def stream(seed: int, *key: str | int) -> np.random.Generator:
    """A generator for one named random stream: SeedSequence(seed, spawn_key=crc32 of each key part)."""
    spawn_key = tuple(zlib.crc32(k.encode()) if isinstance(k, str) else int(k) for k in key)
    return np.random.default_rng(np.random.SeedSequence(entropy=int(seed), spawn_key=spawn_key))


def _native_core():  # noqa: ANN202 - the loader's NativeLibrary, or None (AUV_MUJOCO_NATIVE=0, no extension)
    from auv_mujoco import native

    return native.library() if native.native_mode() != "off" else None


def ar1_filter(a: np.ndarray, b: np.ndarray, noise: np.ndarray, y_prev: np.ndarray) -> np.ndarray:
    """The AR(1) recurrence y_k = a y_{k-1} + b n_k of many streams at once, k = 0 .. T-1.

    Bit for bit what ``scipy.signal.lfilter([b], [1.0, -a], noise[:, s], zi=[a * y_prev])`` returns for each
    stream s. lfilter runs the direct form II transposed (scipy/signal/_lfilter.cc ``filt``): the coefficients
    are padded to b = [b, 0], a = [1, -a] and divided by a[0] = 1, then per sample

        y_k = z_{k-1} + b n_k,    z_k = n_k * 0 - y_k * (-a),    z_{-1} = zi = a y_prev.

    Since IEEE multiplication is symmetric in sign, y_k * (-a) = -(y_k a), and (+-0) - (-w) = w for w != 0, so
    z_k = y_k a whenever that product is not a zero and the inputs are finite: then the two-operation loop
    below (the same roundings, in the same order) is exact. Otherwise (a zero product, where lfilter's signed
    zero could differ, or a non-finite value) the block is recomputed with lfilter's three operations.

    Args:
        a: (S...) pole of each stream (a = exp(-gamma h)).
        b: (S...) input gain of each stream.
        noise: (T, S...) the input n_k.
        y_prev: (S...) the output before the first sample, y_{-1}.

    Returns:
        (T, S...) the outputs y_0 .. y_{T-1}.
    """
    a, b, noise = np.asarray(a, dtype=float), np.asarray(b, dtype=float), np.asarray(noise, dtype=float)
    z0 = a * np.asarray(y_prev, dtype=float)  # zi
    out = b * noise  # b n_k, then y_k in place
    z = z0.copy()
    lib = _native_core()
    if lib is not None and out.ndim >= 1 and out.size and out.flags.c_contiguous:
        # the same two roundings per sample in C (auv_native.c auv_ar1, -ffp-contract=off): bit for bit the loop below
        a_c = np.ascontiguousarray(np.broadcast_to(a, out.shape[1:]), dtype=np.float64)
        z = np.ascontiguousarray(np.broadcast_to(z, out.shape[1:]), dtype=np.float64).copy()
        ffi = lib.ffi
        lib.lib.auv_ar1(ffi.from_buffer("double[]", a_c), ffi.from_buffer("double[]", z),
                        ffi.from_buffer("double[]", out), out.shape[0], int(np.prod(out.shape[1:], dtype=np.int64)))
    else:
        add, mul = np.add, np.multiply
        for y in out:  # one step of all streams per iteration (the recurrence is sequential in time only)
            add(y, z, y)  # y_k = z_{k-1} + b n_k
            mul(y, a, z)  # z_k = y_k a
    if np.isfinite(out).all() and np.isfinite(noise).all() and (out[:-1] * a).all():
        return out
    return _ar1_filter_lfilter_order(a, b, noise, z0)


def _ar1_filter_lfilter_order(a: np.ndarray, b: np.ndarray, noise: np.ndarray, z0: np.ndarray) -> np.ndarray:
    """ar1_filter with literally lfilter's operations: y = z + b0 x; z = x b1 - y a1 (b1 = 0, a1 = -a)."""
    out = np.empty_like(noise)
    bx = b * noise  # b0 x, per sample
    xb1 = noise * 0.0  # x b1: a signed zero (NaN for an infinite x), which lfilter carries into z
    a1 = -a
    z = z0.copy()
    ya1 = np.empty_like(z)
    for y, bxk, xb1k in zip(out, bx, xb1, strict=True):
        np.add(z, bxk, out=y)  # y = z + b0 x
        np.multiply(y, a1, out=ya1)
        np.subtract(xb1k, ya1, out=z)  # z = x b1 - y a1
    return out


def take_out(who: str, n_steps: int, value: np.ndarray, out: np.ndarray | None) -> tuple[int, np.ndarray]:
    """The step count and the array of a model's ``take(n_steps, out)``: ``out`` checked to be (n_steps, *value
    shape), or a new one of that shape; every disturbance model's ``take`` starts with it.

    Raises:
        ValueError: n_steps < 0, or ``out`` of another shape (``who`` names the model).
    """
    n = int(n_steps)
    if n < 0:
        raise ValueError(f"{who}.take: n_steps must be >= 0, got {n_steps!r}")
    shape = (n, *value.shape)
    if out is None:
        return n, np.empty(shape)
    if out.shape != shape:
        raise ValueError(f"{who}.take: out must have shape {shape}, got {out.shape}")
    return n, out


class GaussMarkov:
    """Vectorised exact Gauss-Markov sampler for M vehicles x 3 axes, held over steps of `dt_s`, from each
    vehicle's ``mean``, ``sigma``, ``gamma_w`` and ``enabled`` (:class:`~auv_mujoco.world.disturbance_kinds.DisturbanceParams`).

    Noise is drawn per stream in blocks of `block` steps (a pure performance choice: the sequence of each
    stream does not depend on the block size).
    """

    def __init__(
        self,
        names: Sequence[str],
        params: Sequence,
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
        self.mean = np.array([p.mean for p in params], dtype=float).reshape(n, DOF)
        self.sigma = np.array([p.sigma for p in params], dtype=float).reshape(n, DOF)
        enabled = np.array([p.enabled for p in params], dtype=bool).reshape(n, 1)
        self.mean = np.where(enabled, self.mean, 0.0)
        self.sigma = np.where(enabled, self.sigma, 0.0)
        gamma = np.array([p.gamma_w for p in params], dtype=float).reshape(n, DOF)
        self.a = np.exp(-gamma * dt_s)
        self.b = self.sigma * np.sqrt(1.0 - self.a**2)
        self._rngs = [[stream(seed, stream_prefix, name, ax) for ax in AXES] for name in self.names]
        self._block = int(block)
        self._buf = np.zeros((self._block, n, DOF))
        self._k = self._block  # forces a refill on first use
        # x_0 from the stationary law: the first normal of every stream
        n0 = np.array([[rng.standard_normal() for rng in row] for row in self._rngs]).reshape(n, DOF)
        self._dev = self.sigma * n0
        self._x = self.mean + self._dev

    def _refill(self) -> None:
        n = len(self.names)
        noise = np.empty((self._block, n, DOF))
        for i, row in enumerate(self._rngs):
            for j, rng in enumerate(row):
                noise[:, i, j] = rng.standard_normal(self._block)
        # the deviation is the state, so blocks chain exactly (x - mean would round)
        out = ar1_filter(self.a, self.b, noise, self._dev)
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

    def take(self, n_steps: int, out: np.ndarray | None = None) -> np.ndarray:
        """The next n_steps values of tau_w at once, (n_steps, M, 3), copied out of the pre-drawn blocks.

        Same values, and the generator left in the same state (``value`` is the last of them), as n_steps
        calls of :meth:`advance`; ``take(0)`` changes nothing.

        Args:
            n_steps: number of steps to move on (>= 0).
            out: optional (n_steps, M, 3) float array to write into (returned).
        """
        n, out = take_out("GaussMarkov", n_steps, self._x, out)
        i = 0
        while i < n:
            if self._k >= self._block:
                self._refill()
            m = min(n - i, self._block - self._k)
            out[i:i + m] = self._buf[self._k:self._k + m]
            self._k += m
            i += m
            self._dev = self._dev_buf[self._k - 1]  # the state the next refill starts from
        if n:
            self._x = self._buf[self._k - 1].copy()
        return out


class NoDisturbance:
    """tau_w = 0 (a disturbance that is switched off)."""

    def __init__(self, n: int) -> None:
        self._x = np.zeros((n, DOF))

    @property
    def value(self) -> np.ndarray:
        return self._x

    def advance(self) -> np.ndarray:
        return self._x

    def take(self, n_steps: int, out: np.ndarray | None = None) -> np.ndarray:
        """n_steps zeros (n_steps, M, 3), as GaussMarkov.take."""
        _, out = take_out("NoDisturbance", n_steps, self._x, out)
        out[...] = 0.0
        return out
