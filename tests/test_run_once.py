"""run_once: one run handed to its sinks, in order, with close() always called (the CLI and sweeps use it)."""

from __future__ import annotations

import json

import fleet_fixtures as ff
import numpy as np
import pytest

from auv_mujoco.loop.closed_loop import ClosedLoop
from auv_mujoco.loop.run_once import RunDirSink, Sink, run_once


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
