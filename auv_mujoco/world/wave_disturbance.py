"""A periodic, wave-like disturbance: per vehicle and body axis, sampled at the start of each control step,

    tau_w(t_k) = mean + amplitude sin(2 pi t_k / period_s + phase_rad),   t_k = k dt_s,

and held over the step (docs/equations.md, Disturbances). It has no randomness: the scenario seed does not
change it. Values are computed a block of steps at a time, and ``advance`` and ``take`` both read the block, so
the two give the same bits.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from auv_mujoco.errors import ConfigError
from auv_mujoco.frames import DOF
from auv_mujoco.world.disturbances import take_out


class Sinusoid:
    """tau_w of M vehicles x 3 axes from their ``mean``, ``amplitude``, ``period_s`` and ``phase_rad``."""

    def __init__(self, names: Sequence[str], params: Sequence, *, dt_s: float, block: int = 1024) -> None:
        if not (dt_s > 0 and math.isfinite(dt_s)):
            raise ConfigError(f"disturbance: step must be > 0, got {dt_s!r}")
        n = len(tuple(names))
        on = np.array([p.enabled for p in params], dtype=bool).reshape(n, 1)
        self.mean = np.where(on, np.array([p.mean for p in params], dtype=float).reshape(n, DOF), 0.0)
        amplitude = np.array([p.amplitude for p in params], dtype=float).reshape(n, DOF)
        self.amplitude = np.where(on, amplitude, 0.0)
        self.omega_radps = 2.0 * math.pi / np.array([p.period_s for p in params], dtype=float).reshape(n, DOF)
        self.phase_rad = np.array([p.phase_rad for p in params], dtype=float).reshape(n, DOF)
        self.dt_s = float(dt_s)
        self._block = int(block)
        self._k = 0  # the step of `value`
        self._fill(0)
        self._x = self._buf[0].copy()

    def _fill(self, k0: int) -> None:
        """Values of steps k0 .. k0 + block - 1."""
        t_s = (k0 + np.arange(self._block, dtype=float))[:, None, None] * self.dt_s
        self._buf = self.mean + self.amplitude * np.sin(self.omega_radps * t_s + self.phase_rad)
        self._k0 = k0

    def _row(self, k: int) -> np.ndarray:
        if not self._k0 <= k < self._k0 + self._block:
            self._fill(k)
        return self._buf[k - self._k0]

    @property
    def value(self) -> np.ndarray:
        """Current tau_w (M, 3), held over the present step."""
        return self._x

    def advance(self) -> np.ndarray:
        """Move to the next step and return its tau_w (M, 3)."""
        self._k += 1
        self._x = self._row(self._k).copy()
        return self._x

    def take(self, n_steps: int, out: np.ndarray | None = None) -> np.ndarray:
        """The next n_steps values (n_steps, M, 3), the same as n_steps calls of :meth:`advance`."""
        n, out = take_out("Sinusoid", n_steps, self._x, out)
        i = 0
        while i < n:  # whole slices of the present block
            k = self._k + 1 + i
            self._row(k)
            m = min(n - i, self._k0 + self._block - k)
            out[i:i + m] = self._buf[k - self._k0:k - self._k0 + m]
            i += m
        self._k += n
        if n:
            self._x = out[-1].copy()
        return out
