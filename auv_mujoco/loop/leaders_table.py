"""The leaders' poses, rates and times over a moving window of control steps (the loop's table of the leaders).

The table of a whole run would not fit in memory for long runs; :class:`LeadersTable` holds two chunks and
moves forward on demand, with values equal bit for bit to a one-pass evaluation of the whole run.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from auv_mujoco.world.leaders import evaluate_all
from controllers.planar import DOF

__all__ = ["TABLE_CHUNK", "LeadersTable"]

TABLE_CHUNK = 4096
"""LeadersTable: the leaders' table is evaluated in chunks of this many control steps, starting at multiples of it
(a multiple of world.leaders' own evaluation piece, so every time is computed by the same instructions as in a
one-pass table of the whole run: the values are the same bit for bit); at least the longest native block
(closed_loop._BLOCK_MAX)."""


class LeadersTable:
    """The leaders' poses phi, rates phi_dot and time t of a window of control steps, moved forward on demand.

    The table of the whole run would take ``n (6 L + 1)`` floats (23 GB for 1e5 s at 1 ms with 4 leaders), so
    only two chunks of TABLE_CHUNK steps are held: rows ``0 .. 2 TABLE_CHUNK - 1`` of :attr:`phi`,
    :attr:`phi_dot` and :attr:`t` are the control steps ``k_base ..``; :meth:`ensure` makes any span of at most
    :attr:`capacity` steps available (the native loop reads the same arrays, with ``auv_loop.k_base``).
    Each chunk is ``evaluate_all(trajectories, np.arange(k0, k1) * dt)`` with k0 a multiple of TABLE_CHUNK, so
    the values equal those of ``evaluate_all(trajectories, np.arange(n) * dt)`` bit for bit
    (tests/test_long_runs.py). The arrays are overwritten in place when the window moves: copy what you keep.
    """

    capacity = TABLE_CHUNK
    """The most steps one ensure() call can make available (a native block must not be longer)."""

    def __init__(self, trajectories: Sequence[object], n_steps: int, dt_s: float) -> None:
        self.trajectories = list(trajectories)
        self.n_steps, self.dt_s = int(n_steps), float(dt_s)
        rows = min(2 * TABLE_CHUNK, self.n_steps)
        nl = len(self.trajectories)
        self.phi = np.zeros((rows, nl, DOF))
        self.phi_dot = np.zeros((rows, nl, DOF))
        self.t = np.zeros(rows)
        self.k_base = 0
        self._end = 0  # rows 0 .. _end - k_base - 1 hold valid steps
        self.chunks_evaluated = 0
        if self.n_steps:
            self._load(0)

    def _chunk(self, c: int, row: int) -> int:
        """Evaluate chunk c (steps c C .. (c + 1) C - 1, clipped to the run) into the rows from ``row``."""
        k0, k1 = c * TABLE_CHUNK, min((c + 1) * TABLE_CHUNK, self.n_steps)
        if k1 <= k0:
            return row
        t = np.arange(k0, k1) * self.dt_s  # the same floats as (np.arange(n) * dt)[k0:k1]
        self.t[row:row + k1 - k0] = t
        if self.trajectories:
            phi, phi_dot, _ = evaluate_all(self.trajectories, t)
            self.phi[row:row + k1 - k0] = phi
            self.phi_dot[row:row + k1 - k0] = phi_dot
        self.chunks_evaluated += 1
        return row + k1 - k0

    def _load(self, c: int) -> None:
        """Window = chunks c and c + 1."""
        self.k_base = c * TABLE_CHUNK
        self._end = self.k_base + self._chunk(c + 1, self._chunk(c, 0))

    def ensure(self, k0: int, k1: int) -> None:
        """Make the steps k0 .. k1 - 1 (0 <= k0 < k1 <= n, k1 - k0 <= capacity) rows of the window."""
        if not (0 <= k0 < k1 <= self.n_steps and k1 - k0 <= self.capacity):
            raise IndexError(f"LeadersTable.ensure({k0}, {k1}): outside 0 .. {self.n_steps} or longer than "
                             f"{self.capacity} steps")
        if self.k_base <= k0 and k1 <= self._end:
            return
        c = k0 // TABLE_CHUNK
        if c == self.k_base // TABLE_CHUNK + 1 and self._end == self.k_base + 2 * TABLE_CHUNK:
            # forward by one chunk: the second chunk becomes the first, only the new one is evaluated
            half = TABLE_CHUNK
            self.phi[:half] = self.phi[half:]
            self.phi_dot[:half] = self.phi_dot[half:]
            self.t[:half] = self.t[half:]
            self.k_base = c * TABLE_CHUNK
            self._end = self.k_base + self._chunk(c + 1, half)
        else:
            self._load(c)

    def row(self, k: int) -> int:
        """The row of control step k in the window (moving it if needed)."""
        self.ensure(k, k + 1)
        return k - self.k_base

    def at(self, k: int) -> tuple[np.ndarray, np.ndarray, float]:
        """phi (L, 3), phi_dot (L, 3) (views into the window) and t (s) at control step k."""
        j = self.row(k)
        return self.phi[j], self.phi_dot[j], float(self.t[j])
