"""A sweep's figures, drawn side by side: each is a module-level function and its arguments, and matplotlib
holds the GIL while it draws, so they run in spawned processes (at most one per CPU and one per figure) instead
of one after the other. One figure, or one CPU, is drawn in this process.

The figures of ``claims_robustness`` (summary.png, pairs.png: 52 and 60 panels) take 6-11 s each here; drawn
side by side on 2 cores, the command waits for the longer one only.
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import Any

__all__ = ["Drawings", "save_figure"]


def save_figure(fig: Any, path: Path, *, dpi: int) -> Path:
    """``tight_layout`` once, then the PNG (the layout is not computed again while saving), then close."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.set_layout_engine("none")  # savefig would otherwise draw the whole figure once more, to lay it out again
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return Path(path)


def _draw(fn: Callable[..., Path], args: tuple[Any, ...]) -> Path:
    os.environ.setdefault("MPLBACKEND", "Agg")
    return fn(*args)


class Drawings:
    """Figures to draw: :meth:`add` each, then :meth:`draw` them all."""

    def __init__(self, *, cpus: int | None = None) -> None:
        self.jobs: list[tuple[Callable[..., Path], tuple[Any, ...]]] = []
        self.cpus = cpus if cpus is not None else (os.cpu_count() or 1)

    def add(self, fn: Callable[..., Path], path: Path, *args: Any) -> Path:
        """``fn(path, *args)`` is to draw ``path``; returns the path."""
        self.jobs.append((fn, (Path(path), *args)))
        return Path(path)

    def draw(self) -> list[Path]:
        """Draw every figure added (raising what a figure raised); the paths written, in the order added."""
        jobs, self.jobs = self.jobs, []
        workers = min(len(jobs), self.cpus)
        if workers <= 1:
            return [fn(*args) for fn, args in jobs]
        try:
            with ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn")) as pool:
                futures = [pool.submit(_draw, fn, args) for fn, args in jobs]
                return [f.result() for f in futures]
        except BrokenProcessPool:  # no process could be started or kept (a sandbox, a main without a file)
            return [fn(*args) for fn, args in jobs]
