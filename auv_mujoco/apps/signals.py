"""Ctrl-C, SIGTERM and SIGHUP stop a run cleanly: what was simulated is written, marked ``interrupted``.

While a :class:`SignalGuard` is installed, the three signals do not kill the process: the handler only notes
the first one. The closed loop learns of it through :meth:`SignalGuard.observer` (an observer updated at every
block of control steps, which raises KeyboardInterrupt inside the loop, where it becomes status
``interrupted``); whatever comes after the loop (the recording, the files, the rename) runs to its end, and the
command then exits with ``128 + signal number`` (130 Ctrl-C, 143 SIGTERM, 129 SIGHUP). A second signal while
the loop still runs raises KeyboardInterrupt where the main thread is: the way out of a law that never returns
from ``step()`` (a loop, a sleep), which the observer cannot reach; the run is then ``interrupted`` at the step
it was in, and written as after one signal. A third signal ends the process at once (exit 128 + signum), leaving
the staging folder marked INCOMPLETE: the way out of a write that hangs (a full network disk).
"""

from __future__ import annotations

import contextlib
import os
import signal
from collections.abc import Iterator
from typing import Any, Self

SIGNALS = tuple(s for s in (getattr(signal, n, None) for n in ("SIGINT", "SIGTERM", "SIGHUP")) if s is not None)
HARD_STOP_AFTER = 3
"""The signal that ends the process at once (counting from the first)."""


def exit_code(signum: int) -> int:
    """The exit code of a command stopped by signal ``signum``: 128 + signum (the shell's convention)."""
    return 128 + int(signum)


@contextlib.contextmanager
def signals_as_interrupt() -> Iterator[None]:
    """SIGINT, SIGTERM and SIGHUP raise KeyboardInterrupt, as Ctrl-C does, while the block runs: for commands
    that stop cleanly on KeyboardInterrupt (a sweep keeps its finished rows, an export removes its temporary
    file) and exit 130. Also where the shell that started the command in the background set SIGINT to be
    ignored; in the main thread only (elsewhere nothing changes)."""
    old = {}
    try:
        for sig in SIGNALS:
            old[sig] = signal.signal(sig, signal.default_int_handler)
    except ValueError:  # not the main thread
        pass
    try:
        yield
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)


def signal_name(signum: int) -> str:
    try:
        return "Ctrl-C" if signum == signal.SIGINT else signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


class _StopObserver:
    """An Observer (auv_mujoco.loop.closed_loop) that stops the loop once a signal has been noted."""

    interval_s = 0.0

    def __init__(self, guard: SignalGuard) -> None:
        self.guard = guard

    def update(self, arrays: Any, n_recorded: int) -> None:
        if self.guard.signum is not None:
            self.guard.looping = False  # the loop is stopping: a second signal no longer interrupts
            raise KeyboardInterrupt

    def finish(self, result: Any) -> None:
        self.guard.looping = False


class SignalGuard:
    """Note SIGINT/SIGTERM/SIGHUP instead of dying (main thread; a no-op elsewhere). A context manager."""

    def __init__(self) -> None:
        self.signum: int | None = None
        self.count = 0
        self._old: dict[int, Any] = {}
        self.looping = False
        """A loop fed by observer() is stepping (a second signal then interrupts it where it is)."""

    def _handler(self, signum: int, frame: Any) -> None:
        self.count += 1
        if self.signum is None:
            self.signum = signum
        if self.count >= HARD_STOP_AFTER:
            os._exit(exit_code(signum))
        if self.count >= 2 and self.looping:  # the first did not stop the loop: a law that does not return
            self.looping = False
            raise KeyboardInterrupt

    def __enter__(self) -> Self:
        try:
            for sig in SIGNALS:
                self._old[sig] = signal.signal(sig, self._handler)
        except ValueError:  # not the main thread: signals stay as they are
            pass
        return self

    def __exit__(self, *exc: object) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)
        self._old.clear()

    @property
    def stopped(self) -> bool:
        return self.signum is not None

    def observer(self) -> _StopObserver:
        """The observer to pass to ``ClosedLoop.run(observers=...)``."""
        self.looping = True
        return _StopObserver(self)

    def describe(self) -> str:
        return signal_name(self.signum) if self.signum is not None else "nothing"
