"""The control step as a list of stages: a new stage is one object in the list, and a stage with no C counterpart
(``in_c``) sends the run to the reference stepper instead of being skipped by the native one."""

from __future__ import annotations

import fleet_fixtures as ff
import numpy as np
import pytest

from auv_mujoco import native
from auv_mujoco.loop import closed_loop as cl
from auv_mujoco.loop import stages as st


class Count:
    """A stage that counts its calls and reads the state it is given (a stand-in for a sensor model)."""

    key = "controller"

    def __init__(self) -> None:
        self.calls = 0
        self.eta: list[np.ndarray] = []

    def __call__(self, s: st.StepState) -> None:
        self.calls += 1
        self.eta.append(np.array(s.eta))


def _with(stage, monkeypatch):
    def stages(**kw):
        out = st.reference_stages(**kw)
        out.insert(2, stage)  # after the state, before the measurement: where a sensor goes
        return out

    monkeypatch.setattr(cl, "reference_stages", stages)


@pytest.mark.parametrize("extra", ["", "broadcast_period_s = 0.01"], ids=["ideal", "channel"])
def test_the_built_in_stages_all_run_in_c(monkeypatch, extra):
    seen = []

    def stages(**kw):
        seen.append(st.reference_stages(**kw))
        return seen[-1]

    monkeypatch.setattr(cl, "reference_stages", stages)
    d = ff.data()
    if extra:
        d["network"]["broadcast_period_s"] = 0.01
    from auv_mujoco.scenario.load import parse_scenario

    loop = cl.ClosedLoop(parse_scenario(d, source="x"))
    loop.start()
    names = [type(s).__name__ for s in seen[0]]
    assert ("ChannelNetwork" in names) == bool(extra)
    assert all(s.in_c for s in seen[0]) and st.runs_in_c(seen[0])
    assert not st.runs_in_c([*seen[0], Count()])


@pytest.mark.parametrize("mode", ["all", "off"])
def test_a_python_only_stage_runs_every_step_on_the_reference_stepper(monkeypatch, mode):
    sc = ff.scenario()
    ref = cl.ClosedLoop(sc).run().arrays
    count = Count()
    _with(count, monkeypatch)
    with native.override(mode):
        loop = cl.ClosedLoop(sc)
        r = loop.run()
    assert r.status == "ok" and loop.native in ("forces", "none")  # never the native loop, which would skip it
    assert count.calls == loop.n_steps
    np.testing.assert_array_equal(np.array(count.eta), ref["eta"])  # it saw the true state of every step
    assert np.array_equal(r.arrays["eta"], ref["eta"])  # a stage that changes nothing changes nothing


def test_a_stage_with_a_c_counterpart_keeps_the_native_loop(monkeypatch):
    if native.library() is None:
        pytest.skip("NATIVE CORE NOT TESTED: the native core is not built")
    count = Count()
    count.in_c = True  # declares that C runs it: the native loop is kept (and this Python object is not called)
    _with(count, monkeypatch)
    with native.override("all"):
        loop = cl.ClosedLoop(ff.scenario())
        loop.run()
    assert loop.native == "loop" and count.calls == 0
