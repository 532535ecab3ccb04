"""How a per-vehicle law's declared signals land in the record, on the native loop and the reference one.

The probe law's values are functions of the time and the follower alone, so the expected record is written
here from the time array, not read back from the code under test.
"""

from __future__ import annotations

import numpy as np
import pytest

from auv_mujoco import native
from auv_mujoco.loop.closed_loop import ClosedLoop
from auv_mujoco.scenario.load import load_scenario

PROBE = '''
import numpy as np
from controllers.interface import Law, Signal


class Probe(Law):
    """Zero command; signals of every type a law may return, one of them only at even steps."""

    signals = (Signal("vec", (3,), "-", "[t, i, -t]"), Signal("scalar", (), "-", "t + i, NaN at odd steps"),
               Signal("listed", (3,), "-", "a list [1, 2, i]"), Signal("narrow", (3,), "-", "float32 [i, i, i]"),
               Signal("whole", (), "-", "the int i"))

    def step(self, own, inbox):
        self.t, self.k = float(own.t_s), getattr(self, "k", -1) + 1
        return np.zeros(3)

    def signals_now(self):
        i = int(self.context.name.lstrip("F"))  # F1 -> 1
        out = {"vec": np.array([self.t, i, -self.t]), "listed": [1.0, 2.0, i],
               "narrow": np.full(3, i, dtype=np.float32), "whole": i}
        out["scalar"] = np.float64(self.t + i) if self.k % 2 == 0 else float("nan")
        return out


class Stray(Probe):
    def signals_now(self):
        return {**super().signals_now(), "undeclared": 1.0}


class Forgetful(Probe):
    def signals_now(self):
        out = super().signals_now()
        del out["listed"]
        return out
'''


@pytest.fixture
def probe(tmp_path):
    path = tmp_path / "probe.py"
    path.write_text(PROBE)
    return path


@pytest.mark.parametrize("mode", ["all", "off"])
def test_each_value_lands_at_its_follower_and_a_missing_one_is_nan(mode, probe):
    sc = load_scenario("paper").with_overrides(controller=f"{probe}:Probe", duration_s=0.05)
    with native.override(mode):
        r = ClosedLoop(sc).run().arrays
    t = np.asarray(r["t_s"])
    m = len(sc.follower_names)
    i = np.array([int(name.lstrip("F")) for name in sc.follower_names], dtype=float)
    k, _ = np.broadcast_arrays(np.arange(len(t))[:, None], i)
    assert len(t) == 50
    np.testing.assert_array_equal(r["vec"], np.stack(np.broadcast_arrays(t[:, None], i, -t[:, None]), axis=-1))
    want_scalar = np.where(k % 2 == 0, t[:, None] + i, np.nan)
    np.testing.assert_array_equal(r["scalar"], want_scalar)
    np.testing.assert_array_equal(r["listed"], np.broadcast_to(np.stack([np.ones(m), 2 * np.ones(m), i], -1),
                                                               (len(t), m, 3)))
    np.testing.assert_array_equal(r["narrow"], np.broadcast_to(i[:, None], (len(t), m, 3)))
    np.testing.assert_array_equal(r["whole"], np.broadcast_to(i, (len(t), m)))


@pytest.mark.parametrize("mode", ["all", "off"])
@pytest.mark.parametrize("law, says", [("Stray", "returned 'undeclared', which Stray.signals does not declare"),
                                       ("Forgetful", "did not return 'listed', which Forgetful.signals declares")])
def test_signals_now_returns_exactly_what_the_law_declares(mode, probe, law, says):
    sc = load_scenario("paper").with_overrides(controller=f"{probe}:{law}", duration_s=0.01)
    with native.override(mode):
        r = ClosedLoop(sc).run()
    assert r.status == "law-error" and r.steps <= 1  # the first recorded step
    assert says in str(r.error) and "the law of F1" in str(r.error)
