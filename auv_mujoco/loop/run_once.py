"""One run of a scenario and what is made of it: the loop, its summary, and the sinks that turn it into outputs.

``run``, ``check`` and ``compare`` (through :func:`auv_mujoco.apps.execute.simulate_into`) and every sweep run
(:func:`auv_mujoco.sweeps.workers.run_task`) go through :func:`run_once`; they differ only in their sinks. A sink
sees a run at three points, in the order the sinks are given:

1. ``start(loop)`` before the loop runs; it returns the observers to feed while it runs (a live stream, a signal
   guard): :class:`auv_mujoco.loop.closed_loop.Observer`;
2. ``ran(result)`` once the loop has stopped (finished, diverged or interrupted), before the summary;
3. ``finish(result, summary)`` with the summary (:func:`auv_mujoco.analysis.summary.compute_summary`).

``close()`` is then called on every sink that was started, also when a later step raised, so a sink that
holds a process or a file lets go of it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from auv_mujoco.analysis.summary import compute_summary
from auv_mujoco.loop.closed_loop import ClosedLoop, Observer, Progress, RunResult
from auv_mujoco.scenario.model import Scenario
from auv_mujoco.sinks.run_dir import write_run_dir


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
    loop = ClosedLoop(scenario) if loop is None else loop
    started: list[Sink] = []
    try:
        observers: list[Observer] = []
        for sink in sinks:
            started.append(sink)
            observers.extend(sink.start(loop))
        result = loop.run(progress=progress, observers=observers)
        for sink in sinks:
            sink.ran(result)
        summary = compute_summary(result)
        for sink in sinks:
            sink.finish(result, summary)
    finally:
        for sink in started:
            sink.close()
    return Outcome(loop, result, summary)


class RunDirSink(Sink):
    """Writes trajectory.npz, metrics.json and scenario.toml into ``dest`` (docs/run-directory.md).

    Args:
        dest: the folder (created).
        scenario_toml: the resolved scenario's text (``auv_mujoco.scenario.write.dump_scenario``).
    """

    def __init__(self, dest: Path, scenario_toml: str) -> None:
        self.dest, self.scenario_toml = Path(dest), scenario_toml

    def finish(self, result: RunResult, summary: dict[str, Any]) -> None:
        write_run_dir(result, self.dest, summary=summary, scenario_toml=self.scenario_toml)
