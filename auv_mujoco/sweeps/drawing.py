"""A sweep's figures, drawn side by side: each is a module-level function and its arguments, and matplotlib
holds the GIL while it draws, so they run in spawned processes (at most one per CPU and one per figure) instead
of one after the other. One figure, or one CPU, is drawn in this process.

The figures of ``claims_robustness`` (summary.png, pairs.png: 52 and 60 panels) take 6-11 s each here; drawn
side by side on 2 cores, the command waits for the longer one only.
"""

from __future__ import annotations

import importlib
import multiprocessing
import os
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import Any, Self

__all__ = ["Drawings", "save_figure"]


def save_figure(fig: Any, path: Path, *, dpi: int) -> Path:
    """``tight_layout``, the PNG, then close: every sweep figure is saved the same way."""
    import matplotlib.pyplot as plt

    from auv_mujoco.sinks.run_dir import naming

    try:
        fig.tight_layout()
        with naming(Path(path)):  # a full disk's write() names no file
            fig.savefig(path, dpi=dpi)
    finally:
        plt.close(fig)
    return Path(path)


_FIGURE_MODULES = ("auv_mujoco.sweeps.results", "auv_mujoco.studies.pairs", "auv_mujoco.studies.margins")
"""Where the figure functions live (imported by a drawing process as it starts)."""


def _draw(fn: Callable[..., Path], args: tuple[Any, ...]) -> Path:
    return fn(*args)


def _warm() -> None:
    """A drawing process's start: matplotlib (Agg) and the figure modules imported before the first figure."""
    os.environ.setdefault("MPLBACKEND", "Agg")
    for module in ("matplotlib.pyplot", *_FIGURE_MODULES):
        importlib.import_module(module)


def _nothing() -> None:
    """A task that makes the pool start one more process (it does nothing itself)."""


class Drawings:
    """Figures to draw: :meth:`add` each, then :meth:`draw` them all; :meth:`close` (or a ``with`` block) stops
    the drawing processes.

    Args:
        cpus: the CPUs to draw on (default: all).
        processes: start this many drawing processes now (at most ``cpus``), so that their start (a Python, then
            matplotlib: 1.5-2 s here) overlaps the caller's work until :meth:`draw`; 0 starts them in draw().
    """

    def __init__(self, *, cpus: int | None = None, processes: int = 0) -> None:
        self.jobs: list[tuple[Callable[..., Path], tuple[Any, ...]]] = []
        self.cpus = cpus if cpus is not None else (os.cpu_count() or 1)
        self._pool: ProcessPoolExecutor | None = None
        n = min(processes, self.cpus)
        if n > 1:
            self._pool = self._new_pool(n)
            for _ in range(n):
                self._pool.submit(_nothing)

    @staticmethod
    def _new_pool(n: int) -> ProcessPoolExecutor:
        return ProcessPoolExecutor(max_workers=n, mp_context=multiprocessing.get_context("spawn"), initializer=_warm)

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
        pool, own = (self._pool, False) if self._pool is not None else (self._new_pool(workers), True)
        try:
            futures = [pool.submit(_draw, fn, args) for fn, args in jobs]
            return [f.result() for f in futures]
        except BrokenProcessPool:  # no process could be started or kept (a sandbox, a main without a file)
            return [fn(*args) for fn, args in jobs]
        finally:
            if own:
                pool.shutdown(wait=True, cancel_futures=True)

    def close(self) -> None:
        """Stop the drawing processes (they are idle once draw() has returned)."""
        pool, self._pool = self._pool, None
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
