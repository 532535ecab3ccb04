"""Live pacing (``run --serve --realtime [FACTOR]``): an observer that holds the loop back to wall-clock time.

The loop runs far faster than real time (the paper scenario about 25 x on one core), so a live viewer would
see a finished run a second after it starts and then catch up on it. :class:`Pacer` is an observer of
:meth:`auv_mujoco.loop.closed_loop.ClosedLoop.run`: each time it is fed it sleeps until the wall clock reaches
``simulated time / factor`` since the loop started. It only sleeps: the loop computes the same steps, with the
same numbers, between its sleeps (the native loop's block length depends on wall time only through the time
of its own computation, which the sleeps are not part of). The view advances in the loop's own pieces, about
0.05 s of computation each (about a second of the paper scenario), so it moves about once a second.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

from auv_mujoco.errors import ConfigError

__all__ = ["Pacer", "check_factor"]


def check_factor(factor: Any, what: str = "--realtime") -> float:
    """``factor`` as a float > 0 (simulated seconds per wall second).

    Raises:
        ConfigError: not a finite number > 0 (one line naming ``what``).
    """
    try:
        f = float(factor)
    except (TypeError, ValueError):
        raise ConfigError(f"{what}: must be a number > 0 (simulated seconds per second), got {factor!r}") from None
    if isinstance(factor, bool) or not math.isfinite(f) or f <= 0:
        raise ConfigError(f"{what}: must be a finite number > 0 (simulated seconds per second), got {factor!r}")
    return f


class Pacer:
    """Observer that keeps simulated time at most ``factor`` x the wall time since it was made.

    Args:
        factor: simulated seconds per wall-clock second (1: real time; 2: twice as fast).
        clock, sleep: the wall clock (s) and the sleep; replaceable in tests.

    Attributes:
        slept_s: the total time slept so far, s.
    """

    interval_s = 0.02
    """Feed it at least this often (wall time, s); the loop feeds it after every native block anyway."""

    def __init__(self, factor: float = 1.0, *, clock: Callable[[], float] = time.monotonic,
                 sleep: Callable[[float], None] = time.sleep) -> None:
        self.factor = check_factor(factor)
        self._clock, self._sleep = clock, sleep
        self._start = clock()
        self.slept_s = 0.0

    def update(self, arrays: dict[str, Any], n_recorded: int) -> None:
        """Sleep until the wall clock catches up with the last recorded sample's simulated time."""
        if n_recorded <= 0:
            return
        ahead = float(arrays["t_s"][n_recorded - 1]) / self.factor - (self._clock() - self._start)
        if ahead > 0:
            self._sleep(ahead)
            self.slept_s += ahead

    def finish(self, result: Any) -> None:
        """Nothing to do at the end."""
