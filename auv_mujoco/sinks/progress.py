"""A small terminal progress line: simulated time, real-time factor, ETA (stderr; quiet when asked)."""

from __future__ import annotations

import sys
from typing import TextIO


class ProgressLine:
    """Callable as the loop's `progress(step, n_steps, wall_s)`.

    On a terminal it redraws one line; elsewhere (CI logs) it prints a line every 10 % of the run.
    """

    def __init__(self, label: str, dt_s: float, stream: TextIO | None = None) -> None:
        self.label, self.dt_s = label, dt_s
        self.stream = stream or sys.stderr
        self.tty = self.stream.isatty()
        self._last_decile = -1

    def __call__(self, step: int, n_steps: int, wall_s: float) -> None:
        sim_s, total_s = step * self.dt_s, n_steps * self.dt_s
        rtf = sim_s / wall_s if wall_s > 0 else 0.0
        eta_s = (total_s - sim_s) / rtf if rtf > 0 else float("nan")
        frac = step / n_steps if n_steps else 1.0
        width = 24
        bar = "#" * int(width * frac) + "-" * (width - int(width * frac))
        text = (f"{self.label} [{bar}] {sim_s:7.2f}/{total_s:.2f} s sim  {rtf:6.2f}x real time  "
                f"ETA {eta_s:5.0f} s")
        if self.tty:
            end = "\n" if step >= n_steps else ""
            self.stream.write("\r" + text + end)
            self.stream.flush()
        else:
            decile = int(frac * 10)
            if decile != self._last_decile:
                self._last_decile = decile
                self.stream.write(text + "\n")
                self.stream.flush()
