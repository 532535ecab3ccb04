"""Wall time per part of the closed loop: one object the steppers lap, instead of timers written inline.

The parts are TIMING_KEYS (RunResult.timings_s). A stepper calls :meth:`Profiler.mark` where a step starts and
:meth:`Profiler.lap` with the part's key after each piece of work, so every interval is counted once, in the
part its work belongs to. The native loop keeps its own timers in C (``LoopBinding.timings``); ClosedLoop adds
them to these.
"""

from __future__ import annotations

from time import perf_counter

__all__ = ["TIMING_KEYS", "Profiler"]

TIMING_KEYS = ("controller", "law", "recording", "plant", "forces", "disturbances", "loop")
"""RunResult.timings_s: wall time (s) spent in the leaders + measurement + law ("controller"; with per-vehicle
laws, "law" is the part spent in their step() and signals_now() calls and "controller" the measurement and inboxes), the recorder
("recording"), the plant step including the force callback ("plant"), the force callback alone ("forces",
a part of "plant"; measured only when ClosedLoop.profile is on, else 0), drawing the disturbances and the
current ("disturbances"), and the rest of the loop ("loop": Python overhead, progress and observers)."""

MEASURED = ("controller", "law", "recording", "plant", "disturbances")
"""The parts the loop's timers cover; "loop" is the wall time left over, "forces" a part of "plant"."""


class Profiler:
    """Seconds per part (:attr:`totals`, keys TIMING_KEYS), accumulated from laps of perf_counter."""

    __slots__ = ("_t", "totals")

    def __init__(self) -> None:
        self.totals: dict[str, float] = dict.fromkeys(TIMING_KEYS, 0.0)
        self._t = 0.0

    def reset(self) -> None:
        """Every part back to 0 s."""
        for key in self.totals:
            self.totals[key] = 0.0

    def mark(self) -> None:
        """Start an interval now."""
        self._t = perf_counter()

    def lap(self, key: str) -> None:
        """Add the time since the last mark() or lap() to part ``key``; the next interval starts now."""
        now = perf_counter()
        self.totals[key] += now - self._t
        self._t = now

    def summary(self, native: dict[str, float] | None, forces_s: float, wall_time_s: float | None
                ) -> dict[str, float]:
        """The parts so far plus the native loop's own timers; "loop" is the rest of wall_time_s (if given)."""
        t = dict(self.totals)
        for key, v in (native or {}).items():
            t[key] += v
        t["forces"] = forces_s
        if wall_time_s is not None:
            t["loop"] = max(0.0, wall_time_s - sum(t[k] for k in MEASURED))
        return t
