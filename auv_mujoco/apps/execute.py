"""One scenario simulated into a staging folder: the loop (stoppable by a signal), the recording, the files.

Used by ``run``, ``check`` and ``compare`` (auv_mujoco.apps.cli): :func:`auv_mujoco.loop.run_once.run_once`
with three sinks, the signal guard, the recording and the run directory. The staging folder and its commit are
:class:`auv_mujoco.sinks.run_dir.StagedRun`, the signals :class:`auv_mujoco.apps.signals.SignalGuard`.
"""

from __future__ import annotations

import contextlib
import sys
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

WARNINGS_FILE = "warnings.txt"
"""Numerical warnings caught during the run (overflow in a diverging run), kept out of the terminal."""


@contextlib.contextmanager
def _mujoco_warnings(into: list[str]) -> Iterator[None]:
    """MuJoCo's warnings (printed to stderr by default) collected into ``into`` while the block runs.

    The plant still detects them (it reads ``MjData.warning``): only the printing changes.
    """
    import mujoco

    old = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(into.append)
    try:
        yield
    finally:
        mujoco.set_mju_user_warning(old)


def _staged_rrd(rrd: Path, stage: Any) -> Path:
    """Where the recording is written while the run goes on: inside the staging folder, or beside --rrd."""
    rrd = Path(rrd).resolve()
    for root, into in ((Path(stage.path).resolve(), Path(stage.path)), (Path(stage.out).resolve(), Path(stage.path))):
        try:
            return into / rrd.relative_to(root)
        except ValueError:
            continue
    return stage.file(rrd)  # --rrd outside the run directory: a temporary file renamed at commit


class _Signals:
    """The signal guard as a sink: it stops the loop, then names the signal in the result and the summary."""

    def __init__(self, guard: Any, stage: Any) -> None:
        self.guard, self.stage = guard, stage

    def start(self, loop: Any) -> list[Any]:
        return [self.guard.observer()]

    def ran(self, result: Any) -> None:
        self.stage.keep = True
        if result.status == "interrupted" and self.guard.stopped:
            result.error = f"interrupted by {self.guard.describe()} at t = {result.simulated_s:.3f} s"

    def finish(self, result: Any, summary: dict[str, Any]) -> None:
        if self.guard.stopped and result.status == "ok":  # the signal came after the loop: the data is complete
            result.status = summary["status"] = "interrupted"
            result.error = summary["error"] = (
                f"interrupted by {self.guard.describe()} while the files were written (all "
                f"{result.simulated_s:g} s were simulated)"
            )

    def close(self) -> None:
        pass


class _Pacing:
    """``run --realtime``: the loop held back to wall-clock time (auv_mujoco.sinks.pacing.Pacer), before the
    recording's observer, so that a live viewer gets each piece when its simulated time comes."""

    def __init__(self, factor: float) -> None:
        self.factor = factor

    def start(self, loop: Any) -> list[Any]:
        from auv_mujoco.sinks.pacing import Pacer

        return [Pacer(self.factor)]

    def ran(self, result: Any) -> None:
        pass

    def finish(self, result: Any, summary: dict[str, Any]) -> None:
        pass

    def close(self) -> None:
        pass


class _Recording:
    """recording.rrd: streamed while the run goes on (a live viewer), else written in one batch after the run
    (cheaper than streaming it), also after a divergence or a signal."""

    def __init__(self, scenario: Any, rrd_tmp: Path | None, *, spawn: bool, live_url: str | None, toml_text: str,
                 quiet: bool, on_summary: Callable[[Any, dict[str, Any], Any], None] | None) -> None:
        self.scenario, self.rrd_tmp, self.spawn, self.live_url = scenario, rrd_tmp, spawn, live_url
        self.toml_text, self.quiet, self.on_summary = toml_text, quiet, on_summary
        self.sink: Any = None
        self._loop: Any = None

    def start(self, loop: Any) -> list[Any]:
        self._loop = loop
        if not (self.spawn or self.live_url):
            return []
        from auv_mujoco.sinks.rerun_sink import RerunSink

        self.sink = RerunSink(self.scenario, loop.graph, rrd_path=self.rrd_tmp, spawn=self.spawn,
                              scenario_text=self.toml_text, signals=loop.signals, connect_url=self.live_url)
        if self.sink.viewer_message and not self.quiet:
            print(f"auv-mujoco: {self.sink.viewer_message}", file=sys.stderr)
        return [self.sink]

    def ran(self, result: Any) -> None:
        if self.rrd_tmp is not None and self.sink is None:
            from auv_mujoco.sinks.rerun_sink import RerunSink

            self.sink = RerunSink(self.scenario, self._loop.graph, rrd_path=self.rrd_tmp,
                                  scenario_text=self.toml_text, signals=self._loop.signals)
            self.sink.finish(result)

    def finish(self, result: Any, summary: dict[str, Any]) -> None:
        if self.on_summary is not None:
            self.on_summary(result, summary, self.sink)
        if self.sink is not None:  # the recording's /summary: metrics.json's numbers and the [checks] results
            from auv_mujoco.analysis.summary import evaluate_checks

            checks = evaluate_checks(summary, self.scenario.checks) if self.scenario.checks else []
            self.sink.log_summary(summary, checks)
            self.sink.close()
            self.sink = None

    def close(self) -> None:
        if self.sink is not None:  # a step after start raised: write what was logged, and let that error stand
            sink, self.sink = self.sink, None
            with contextlib.suppress(OSError):
                sink.close()


def simulate_into(scenario: Any, dest: Path, *, stage: Any, guard: Any, rrd: Path | None, spawn: bool,
                  progress: Any = None, quiet: bool = False,
                  on_summary: Callable[[Any, dict[str, Any], Any], None] | None = None,
                  live_url: str | None = None, realtime: float | None = None) -> tuple[Any, dict]:
    """Simulate ``scenario`` and write trajectory.npz, metrics.json, scenario.toml (and the recording).

    Args:
        scenario: the resolved Scenario.
        dest: the folder the files go to (``stage.path`` or a sub-folder of it); created.
        stage: the StagedRun being written (its ``keep`` is set once the loop has run).
        guard: the SignalGuard; a noted signal stops the loop (status "interrupted") and, if it came after
            the loop, marks the run "interrupted" too (the files are still written whole).
        rrd: the final path of the recording, or None.
        spawn: also stream to a live viewer.
        progress: the progress callback.
        on_summary: ``f(result, summary, sink)`` called before the recording is closed.
        live_url: the gRPC address of a served web viewer (``run --serve``) to stream the run to.
        realtime: pace the loop to this many simulated seconds per wall second (``run --realtime``); None:
            as fast as it goes. Pacing only sleeps: the numbers are the same.

    Returns:
        (result, summary).
    """
    from auv_mujoco.loop.run_once import RunDirSink, run_once
    from auv_mujoco.scenario.write import dump_scenario
    from auv_mujoco.sinks.run_dir import write_json

    dest = Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    toml_text = dump_scenario(scenario)
    rrd_tmp = _staged_rrd(rrd, stage) if rrd is not None else None
    signals = _Signals(guard, stage)
    sinks = [  # the run directory's files before the recording's: a recording that cannot be written keeps them
        signals,
        RunDirSink(dest, toml_text),
        *([_Pacing(realtime)] if realtime is not None else []),
        _Recording(scenario, rrd_tmp, spawn=spawn, live_url=live_url, toml_text=toml_text, quiet=quiet,
                   on_summary=on_summary),
    ]
    mj_warnings: list[str] = []
    with warnings.catch_warnings(record=True) as caught, _mujoco_warnings(mj_warnings):
        warnings.simplefilter("default")  # each warning once per place; into the run directory, not the terminal
        out = run_once(scenario, sinks, progress=progress)
    if guard.stopped and out.result.status == "ok":  # the signal came after the summary was written: say it there
        signals.finish(out.result, out.summary)
        write_json(dest / "metrics.json", out.summary)
    if caught or mj_warnings:
        lines = [f"MuJoCo: {m}" for m in mj_warnings[:100]]
        lines += [f"{w.filename}:{w.lineno}: {w.category.__name__}: {w.message}" for w in caught]
        (dest / WARNINGS_FILE).write_text("\n".join(lines) + "\n", encoding="utf-8")
    return out.result, out.summary
