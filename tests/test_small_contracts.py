"""Small contracts that the larger runs do not reach: each stated here with an independent expectation.

* the per-vehicle yaw wrap maps -pi to pi like the fleet one, on the awkward cases;
* an inbox's own message carries tau_applied = 0 until thrusters report one;
* a channel that has delivered nothing reports three empty arrays;
* a thruster position must be exactly two numbers;
* a reverse-only thruster adds only its reverse direction to the attainable forces;
* the saturation-aware law's documented default decay rate;
* a signal of fewer than two finite samples has no turning point;
* the CRE baseline's robust term saturates at beta (eq. C4 recomputed from the recorded signals);
* a thruster off the centre line feels the yaw rate in its axis speed;
* a sweep's --duration override reaches every run when no axis varies the duration;
* leaders on one line away from the origin contain only their segment;
* a leader's message carries nu = R(psi)^T phi_dot on the native and the reference path;
* a latency just above whole control steps rounds by the stated tolerance.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from auv_mujoco import native
from auv_mujoco.analysis import metrics
from auv_mujoco.errors import ConfigError
from auv_mujoco.loop.closed_loop import ClosedLoop
from auv_mujoco.loop.fanout import Fanout
from auv_mujoco.plant import allocation
from auv_mujoco.plant.thrusters import ThrusterParams
from auv_mujoco.scenario.load import load_scenario
from auv_mujoco.sweeps.spec import load_sweep
from auv_mujoco.world.channel import STEP_TOL, Channel
from auv_mujoco.world.graph import build_graph
from auv_mujoco.world.network_params import ChannelParams, LatencyParams, NetworkSpec
from controllers import planar, surface
from controllers.baselines import CaoRenEgerstedt
from controllers.dsc_law import SaturationParams

ROOT = Path(__file__).resolve().parents[1]


def test_the_per_vehicle_wrap_is_the_fleet_wrap_on_the_awkward_angles():
    cases = [0.0, -0.0, math.pi, -math.pi, 3 * math.pi, -3 * math.pi, 2 * math.pi, 1e-300, -1e15,
             math.nextafter(math.pi, 4.0), math.nextafter(-math.pi, -4.0), 0.5, -2.5]
    fleet = planar.wrap_angle(np.array(cases))
    for a, want in zip(cases, fleet, strict=True):
        got = surface.wrap_angle(a)
        assert np.float64(got).view(np.uint64) == np.float64(want).view(np.uint64), (a, got, want)
    assert surface.wrap_angle(-math.pi) == math.pi  # (-pi, pi]: -pi itself is pi


def test_an_inbox_own_message_has_no_applied_force_until_one_is_reported():
    fan = Fanout(build_graph(["F"], ["L"], ["F <- L"]))
    fan.update_own(0.25, np.array([[1.0, 2.0, 0.3]]), np.array([[0.4, 0.5, 0.6]]))
    own = np.asarray(fan.own_buffers()[0])
    np.testing.assert_array_equal(own[:7], [1.0, 2.0, 0.3, 0.4, 0.5, 0.6, 0.25])
    np.testing.assert_array_equal(own[7:10], [0.0, 0.0, 0.0])
    fan.update_own(0.5, np.zeros((1, 3)), np.zeros((1, 3)), np.array([[7.0, -8.0, 9.0]]))
    np.testing.assert_array_equal(np.asarray(fan.own_buffers()[0])[7:10], [7.0, -8.0, 9.0])


def test_a_channel_that_delivered_nothing_reports_empty_arrays():
    ch = Channel(NetworkSpec(), ["F1"], ["L1"], [("F1", "L1", 1.0)], dt_s=0.001, n_steps=10, seed=1)
    got = ch.deliveries()
    assert set(got) == {"step", "edge", "sent_s"}
    assert all(len(v) == 0 for v in got.values()), {k: len(v) for k, v in got.items()}


@pytest.mark.parametrize("pos", [(1.0,), (1.0, 2.0, 3.0), "ab", 4.0])
def test_a_thruster_position_must_be_two_numbers(pos):
    with pytest.raises(ConfigError, match=re.escape(f"position_m: must be 2 numbers [x, y], got {pos!r}")):
        ThrusterParams(max_forward_N=100.0, max_reverse_N=50.0, time_constant_s=0.2, position_m=pos)


def test_a_reverse_only_thruster_cannot_push_forward():
    """Three orthogonal thrusters; the third can only pull (max forward 0): no force along +z is attainable."""
    B = np.eye(3)
    ok, reason = allocation.spans_every_direction(B, np.array([-1.0, -1.0, -1.0]), np.array([1.0, 1.0, 0.0]))
    assert not ok and reason
    assert allocation.spans_every_direction(B, np.array([-1.0, -1.0, -1.0]), np.array([1.0, 1.0, 1.0]))[0]


def test_the_saturation_aware_decay_rate_default_is_the_documented_one():
    """docs/thrusters.md states the figures were measured with K_e = 5 /s, the default."""
    assert SaturationParams().K_e == (5.0, 5.0, 5.0)
    assert "`K_e = 5 /s`" in (ROOT / "docs" / "thrusters.md").read_text()


@pytest.mark.parametrize("x", [[], [3.0], [np.nan, 2.0, np.nan], [np.nan, np.nan]])
def test_a_signal_of_fewer_than_two_samples_has_no_turning_point(x):
    """Fewer than two finite samples cannot reverse, whatever the band."""
    assert metrics.turning_points(np.array(x, dtype=float), band=1e-9) == 0


def test_the_cre_robust_term_saturates_at_beta():
    """(C4) recomputed from the recorded e and s of a CRE run (default gains): a_des = -k_p e - k_p alpha (s -
    gamma e) - beta sat(s / epsilon), with sat clipped to [-1, 1]; the run has samples on both sides of the
    boundary layer, so a wrong clip limit or slope shows."""
    p = CaoRenEgerstedt.Params()
    r = ClosedLoop(load_scenario("paper").with_overrides(controller="cre", duration_s=0.5)).run().arrays
    e, s, a_des = (np.asarray(r[k], dtype=float) for k in ("e", "s", "a_des"))
    kp, kv = np.array(p.k_p), np.array(p.k_p) * np.array(p.alpha_s)
    ratio = s / np.array(p.epsilon)
    assert (np.abs(ratio) > 1.5).any() and (np.abs(ratio) < 0.5).any()
    want = -kp * e - kv * (s - np.array(p.gamma) * e) - np.array(p.beta) * np.clip(ratio, -1.0, 1.0)
    np.testing.assert_allclose(a_des, want, rtol=1e-9, atol=1e-9 * float(np.abs(want).max()))


def test_a_bow_thruster_axis_speed_includes_the_yaw_rate_lever():
    """A point at (x, y) = (1.5, -0.4) m moves at (u - r y, v + r x); along a 90-degree axis that is v + r x."""
    nu = np.array([[[0.3, -0.2, 0.5]]])  # (K, M, 3)
    pos = np.array([[[1.5, -0.4], [1.5, -0.4]]])  # (M, n, 2)
    ang = np.array([[math.pi / 2, 0.0]])  # (M, n): sideways, then along the surge axis
    got = metrics.thruster_axis_speed(nu, pos, ang)
    np.testing.assert_allclose(got[0, 0], [-0.2 + 0.5 * 1.5, 0.3 + 0.5 * 0.4], atol=1e-15)


def test_a_duration_override_applies_to_a_sweep_whose_axes_are_elsewhere():
    """--duration sets every run's duration unless an axis varies it (smoke's axes are the seed and the law)."""
    runs = load_sweep("smoke").runs(duration_s=0.25)
    assert runs and all(r.data["simulation"]["duration_s"] == 0.25 for r in runs)


def test_a_collinear_hull_away_from_the_origin_is_a_segment():
    """Leaders on one line (1, 1)-(3, 3): a point on that line beyond the end is sqrt(8) away, not inside."""
    d = metrics.hull_distance(np.array([[5.0, 5.0], [2.5, 2.5], [0.0, 1.0]]),
                              np.array([[1.0, 1.0], [2.0, 2.0], [3.0, 3.0]]))
    np.testing.assert_allclose(d, [math.sqrt(8.0), 0.0, 1.0], atol=1e-15)


PROBE_LAW = '''
import numpy as np
from controllers.interface import Law, Signal


class Probe(Law):
    """Zero command; records how far each leader message's nu is from R(psi)^T eta_dot."""

    signals = (Signal("leader_nu_gap", (3,), "m/s, m/s, rad/s", "max |nu - R^T eta_dot| over leader messages"),
               Signal("leaders_heard", (3,), "1", "leader messages in the inbox"),)

    def step(self, own, inbox):
        self.gap, n = np.zeros(3), 0
        for msg in inbox:
            if msg.leader:
                c, s = np.cos(msg.eta[2]), np.sin(msg.eta[2])
                want = np.array([c * msg.eta_dot[0] + s * msg.eta_dot[1], -s * msg.eta_dot[0] + c * msg.eta_dot[1],
                                 msg.eta_dot[2]])
                self.gap = np.maximum(self.gap, np.abs(np.asarray(msg.nu) - want))
                n += 1
        self.n = np.full(3, float(n))
        return np.zeros(3)

    def signals_now(self):
        return {"leader_nu_gap": self.gap, "leaders_heard": self.n}
'''


@pytest.mark.parametrize("mode", ["all", "off"])
def test_a_leader_message_carries_its_body_velocity_on_every_path(mode, tmp_path):
    """Through the acoustic channel (C broadcasts on the native path, Python on the reference one), a leader's
    message has nu = R(psi)^T phi_dot for its own psi and phi_dot, while the leaders turn."""
    law = tmp_path / "probe.py"
    law.write_text(PROBE_LAW)
    sc = load_scenario("paper_acoustic").with_overrides(controller=f"{law}:Probe", duration_s=1.5)
    with native.override(mode):
        r = ClosedLoop(sc).run().arrays
    assert np.asarray(r["leaders_heard"]).max() >= 1
    assert float(np.nanmax(np.asarray(r["leader_nu_gap"]))) <= 1e-12


@pytest.mark.parametrize("above, steps", [(0.95e-9, 4), (1.05e-9, 5)])
def test_a_latency_just_above_whole_steps_rounds_by_the_stated_tolerance(above, steps):
    """STEP_TOL = 1e-9 steps: a fixed latency of (4 + 0.95e-9) control periods arrives after 4 steps (round-off),
    one of (4 + 1.05e-9) after 5 (a real excess); Channel.step_of rounds times the same way."""
    dt = 0.001
    assert STEP_TOL == 1e-9
    spec = NetworkSpec(channel=ChannelParams(broadcast_period_s=0.0,
                                             latency=LatencyParams(kind="fixed", value_s=dt * (4 + above))))
    ch = Channel(spec, ["F1"], ["L1"], [("F1", "L1", 1.0)], dt_s=dt, n_steps=40, seed=1)
    node = np.zeros((2, 10))
    ch.start(node)
    for k in range(1, 40):
        node[:, 9] = k * dt
        ch.process(k, node)
    got = ch.deliveries()
    assert len(got["step"]) > 20
    assert set((got["step"] - np.rint(got["sent_s"] / dt)).tolist()) == {steps}
    assert ch.step_of(dt * (4 + above)) == steps
