"""run_once: one run handed to its sinks, in order, with close() always called (the CLI and sweeps use it)."""

from __future__ import annotations

import json

import fleet_fixtures as ff
import numpy as np
import pytest

from auv_mujoco.loop.closed_loop import ClosedLoop
from auv_mujoco.loop.run_once import RunDirSink, RunSession, Sink, run_once


class Log(Sink):
    def __init__(self, name: str, calls: list, fail_in: str | None = None) -> None:
        self.name, self.calls, self.fail_in = name, calls, fail_in
        self.updates = 0
        self.interval_s = 0.0  # an observer too: fed as often as the loop feeds anyone

    def _note(self, what: str) -> None:
        self.calls.append((self.name, what))
        if what == self.fail_in:
            raise RuntimeError(f"{self.name} fails in {what}")

    def start(self, loop):
        self._note("start")
        return [self]

    def update(self, arrays, n_recorded):
        self.updates += 1

    def ran(self, result):
        self._note("ran")
        if self.name == "a":
            result.error = "amended after the loop"

    def finish(self, result, summary=None):
        if summary is None:  # the observer's finish, from the loop
            self.calls.append((self.name, "observed-finish"))
            return
        self.summary = summary
        self._note("finish")

    def close(self):
        self.calls.append((self.name, "close"))


def test_sinks_see_start_run_ran_finish_close_in_order():
    calls: list = []
    a, b = Log("a", calls), Log("b", calls)
    out = run_once(ff.scenario(), [a, b])
    assert out.result.status == "ok"
    assert calls == [("a", "start"), ("b", "start"), ("a", "observed-finish"), ("b", "observed-finish"),
                     ("a", "ran"), ("b", "ran"), ("a", "finish"), ("b", "finish"), ("a", "close"), ("b", "close")]
    assert a.updates > 0 and b.updates > 0
    assert a.summary is out.summary is b.summary
    assert out.summary["error"] == "amended after the loop"  # what ran() changes reaches the summary


@pytest.mark.parametrize("fail_in", ["start", "ran", "finish"])
def test_every_started_sink_is_closed_when_a_step_raises(fail_in):
    calls: list = []
    with pytest.raises(RuntimeError, match=f"b fails in {fail_in}"):
        run_once(ff.scenario(), [Log("a", calls), Log("b", calls, fail_in=fail_in), Log("c", calls)])
    closed = [n for n, what in calls if what == "close"]
    assert closed == (["a", "b"] if fail_in == "start" else ["a", "b", "c"])


def test_the_run_directory_sink_writes_the_files(tmp_path):
    sc = ff.scenario()
    kept = RunDirSink(tmp_path / "yes", "name = 'x'\n")
    loop = ClosedLoop(sc)
    out = run_once(sc, [kept], loop=loop)
    assert out.loop is loop
    assert sorted(p.name for p in (tmp_path / "yes").iterdir()) == ["metrics.json", "scenario.toml",
                                                                     "trajectory.npz"]
    assert (tmp_path / "yes" / "scenario.toml").read_text() == "name = 'x'\n"
    assert json.loads((tmp_path / "yes" / "metrics.json").read_text())["status"] == "ok"
    with np.load(tmp_path / "yes" / "trajectory.npz") as z:
        assert np.array_equal(z["eta"], out.result.arrays["eta"])


def test_a_session_stepped_by_its_caller_hands_the_sinks_what_run_once_does(tmp_path):
    """RunSession is run_once's lifecycle with the stepping left to the caller (the environments' episodes)."""
    sc = ff.scenario()
    whole = run_once(sc, [RunDirSink(tmp_path / "run_once", "")])
    calls: list = []
    session = RunSession(sc, [Log("a", calls), RunDirSink(tmp_path / "session", "")])
    with session:
        assert session.start() == [session.sinks[0]]  # Log is its own observer; RunDirSink has none
        session.loop.start()
        while not session.loop.done:
            session.loop.step()
        out = session.finish(session.loop.result())
    assert calls == [("a", "start"), ("a", "ran"), ("a", "finish"), ("a", "close")]
    assert out.summary["steps"] == whole.summary["steps"] == sc.simulation.n_control_steps
    with np.load(tmp_path / "run_once" / "trajectory.npz") as a, np.load(tmp_path / "session" / "trajectory.npz") as b:
        assert a.files == b.files
        for k in a.files:
            assert a[k].tobytes() == b[k].tobytes(), k
    session.close()  # closed once: nothing more happens
    assert calls[-1] == ("a", "close") and len(calls) == 4
