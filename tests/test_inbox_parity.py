"""What a per-vehicle law is handed, step by step, is the same on the native loop and on the Python reference:
every field of its own measurement and of every message in its inbox (the recorded arrays alone would not show a
field that goes stale on one path, such as a message's nu or sent_s)."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from auv_mujoco import native
from auv_mujoco.loop.closed_loop import ClosedLoop
from auv_mujoco.scenario.load import load_scenario

PROBE = '''
import numpy as np
from controllers.interface import Law

SEEN = {}


class Probe(Law):
    """A small command that depends on the inbox (so the fleet moves), and a copy of everything it was handed."""

    def step(self, own, inbox):
        SEEN.setdefault(self.context.name, []).append(
            [own.t_s, *own.eta, *own.nu, *own.tau_applied]
            + [x for m in inbox for x in (*m.eta, *m.eta_dot, *m.nu, m.sent_s, m.weight, float(m.leader))])
        pull = sum(m.weight * (m.eta - own.eta) for m in inbox)
        return 50.0 * np.array([pull[0], pull[1], 0.1 * pull[2]])
'''


@pytest.mark.parametrize("scenario", ["paper", "paper_acoustic", "paper_thrusters"])
def test_every_field_of_the_inbox_is_the_same_on_both_paths(tmp_path, scenario):
    law = tmp_path / "probe.py"
    law.write_text(PROBE)
    sc = load_scenario(scenario).with_overrides(controller=f"{law}:Probe", duration_s=0.6)
    seen = {}
    for mode in ("all", "off"):
        with native.override(mode):
            loop = ClosedLoop(sc)
            probe = sys.modules[type(loop.laws[0]).__module__]
            probe.SEEN.clear()
            r = loop.run()
        assert r.status == "ok", r.error
        seen[mode] = {name: np.array(rows) for name, rows in probe.SEEN.items()}
    assert seen["all"].keys() == seen["off"].keys() == set(sc.follower_names)
    for name in sc.follower_names:
        a, b = seen["all"][name], seen["off"][name]
        assert a.shape == b.shape and a.shape[0] == 600
        bad = np.argwhere(a != b)
        assert bad.size == 0, f"{name}: first difference at step {bad[0][0]}, field {bad[0][1]}"
    if scenario == "paper_acoustic":  # the messages age: sent_s lags t_s on some steps
        f1 = seen["all"]["F1"]
        assert (f1[:, 10 + 9] < f1[:, 0]).any()
