"""One run of a scenario and what is made of it: the loop, its summary, and the sinks that turn it into outputs.

A run's lifecycle is a :class:`RunSession`, and every driver of a loop goes through one; they differ in their
sinks and in who paces the steps:

* ``run``, ``check`` and ``compare`` (through :func:`auv_mujoco.apps.execute.simulate_into`) and every sweep run
  (:func:`auv_mujoco.sweeps.workers.run_task`) call :func:`run_once`, which runs the whole scenario in
  ``ClosedLoop.run``;
* the learning environments (:mod:`auv_mujoco.envs.episodes`) open one session per episode, and the agent's
  steps advance the loop (``ClosedLoop.step``, one or more per agent step).

A sink sees a run at three points, in the order the sinks are given:

1. ``start(loop)`` before the loop runs; it returns the observers to feed while it runs (a live stream, a signal
   guard): :class:`auv_mujoco.loop.closed_loop.Observer`;
2. ``ran(result)`` once the loop has stopped (finished, diverged or interrupted), before the summary;
3. ``finish(result, summary)`` with the summary (:func:`auv_mujoco.analysis.summary.compute_summary`).

``close()`` is then called on every sink that was started, also when a later step raised, so a sink that
holds a process or a file lets go of it.
"""

from __future__ import annotations

import contextlib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Self

from auv_mujoco.analysis.summary import compute_summary
from auv_mujoco.loop.closed_loop import ClosedLoop, Observer, Progress, RunResult
from auv_mujoco.scenario.model import Scenario
from auv_mujoco.sinks.run_dir import TrajectoryWriter, write_json, write_trajectory


class Sink:
    """A run's consumer; every step does nothing unless overridden (see the module docstring)."""

    def start(self, loop: ClosedLoop) -> Sequence[Observer]:
        """Before the loop: the observers to feed while it runs."""
        return ()

    def ran(self, result: RunResult) -> None:
        """After the loop, before the summary (the result may still be amended here)."""

    def finish(self, result: RunResult, summary: dict[str, Any]) -> None:
        """With the summary, once every sink has seen ``ran``."""

    def close(self) -> None:
        """Always, last, for every sink that was started."""


@dataclass(frozen=True)
class Outcome:
    """What :func:`run_once` returns: the loop that ran, its result and its summary."""

    loop: ClosedLoop
    result: RunResult
    summary: dict[str, Any]


class RunSession:
    """One run's lifecycle around a loop its driver steps: the sinks' start, then ran, the summary and finish,
    and close on every sink that was started, also when a step raised (module docstring).

    Args:
        scenario: the resolved scenario.
        sinks: in the order they see each step.
        loop: a ClosedLoop of ``scenario`` already built; default: built here.

    The driver starts and steps the loop between :meth:`start` and :meth:`finish` (``ClosedLoop.run`` starts
    it itself, an environment's reset starts it), feeding :attr:`observers` as it goes, and hands
    :meth:`finish` the loop's :class:`~auv_mujoco.loop.closed_loop.RunResult` of what ran. Used as a context
    manager, the session is closed on the way out whatever happened.
    """

    def __init__(self, scenario: Scenario, sinks: Sequence[Sink] = (), *, loop: ClosedLoop | None = None) -> None:
        self.scenario = scenario
        self.sinks = tuple(sinks)
        self.loop = ClosedLoop(scenario) if loop is None else loop
        self.observers: list[Observer] = []
        """What the sinks' start returned, in order: the driver feeds them while the loop runs."""
        self._started: list[Sink] = []

    def start(self) -> list[Observer]:
        """Start every sink on the loop, in order (closing those started if one raises).

        Returns:
            :attr:`observers`.
        """
        try:
            for sink in self.sinks:
                self._started.append(sink)
                self.observers.extend(sink.start(self.loop))
        except BaseException:
            self.close()
            raise
        return self.observers

    def finish(self, result: RunResult) -> Outcome:
        """The loop has stopped with ``result``: every sink's ran, the summary, every sink's finish, then
        :meth:`close` (also when one of them raised)."""
        try:
            for sink in self.sinks:
                sink.ran(result)
            summary = compute_summary(result)
            for sink in self.sinks:
                sink.finish(result, summary)
        finally:
            self.close()
        return Outcome(self.loop, result, summary)

    def close(self) -> None:
        """Close every sink that was started and not yet closed, in order."""
        started, self._started = self._started, []
        for sink in started:
            sink.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def run_once(scenario: Scenario, sinks: Sequence[Sink] = (), *, progress: Progress | None = None,
             loop: ClosedLoop | None = None) -> Outcome:
    """Run ``scenario`` once and hand the run to ``sinks`` (module docstring).

    Args:
        scenario: the resolved scenario.
        sinks: in the order they see each step.
        progress: the loop's progress callback.
        loop: a ClosedLoop of ``scenario`` already built (a caller that must tell a bad scenario, which the
            constructor refuses, from a failing run); default: built here.
    """
    with RunSession(scenario, sinks, loop=loop) as session:
        observers = session.start()
        return session.finish(session.loop.run(progress=progress, observers=observers))


class RunDirSink(Sink):
    """Writes trajectory.npz, metrics.json and scenario.toml into ``dest`` (docs/run-directory.md).

    Args:
        dest: the folder (created).
        scenario_toml: the resolved scenario's text (``auv_mujoco.scenario.write.dump_scenario``).

    The arrays go to disk from ``ran`` on, in a thread (:class:`~auv_mujoco.sinks.run_dir.TrajectoryWriter`),
    while the summary is computed; ``finish`` waits for them and writes the other two files.
    """

    def __init__(self, dest: Path, scenario_toml: str) -> None:
        self.dest, self.scenario_toml = Path(dest), scenario_toml
        self._writer: TrajectoryWriter | None = None

    def ran(self, result: RunResult) -> None:
        self.dest.mkdir(parents=True, exist_ok=True)
        self._writer = TrajectoryWriter(result, self.dest / "trajectory.npz")

    def finish(self, result: RunResult, summary: dict[str, Any]) -> None:
        (self.dest / "scenario.toml").write_text(self.scenario_toml)
        writer, self._writer = self._writer, None
        if writer is None:
            self.dest.mkdir(parents=True, exist_ok=True)
            write_trajectory(result, self.dest / "trajectory.npz")
        else:
            writer.wait()
        write_json(self.dest / "metrics.json", summary)

    def close(self) -> None:
        writer, self._writer = self._writer, None
        if writer is not None:  # a later sink raised before finish: the file is finished, the error is theirs
            with contextlib.suppress(Exception):
                writer.wait()
