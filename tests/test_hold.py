"""The hold policy of network.hold against a hand computation.

A message sent at t = 0 by a follower at pose eta = (x, y, psi) with body velocity nu = (u, v, r) and held for k
control periods of T seconds is used, under dead reckoning, at the pose

    x + k T (cos psi u - sin psi v),  y + k T (sin psi u + cos psi v),  psi + k T r

(eq. (3): the world-frame rate is R(psi) nu), and under zero-order hold at eta itself. Both the batched law's
input (the channel's held view, which ClosedLoop.messages hands the fleet law) and the per-vehicle DSC law's own
row are checked. The tolerance, 1e-12 m, is a few ulps of the ~3 m poses: the hand formula rounds in another
order than the code; a wrong sign or a missing factor is off by k T |nu| ~ 0.3 m.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from auv_mujoco.loop.fanout import broadcasts
from auv_mujoco.world.channel import Channel
from auv_mujoco.world.network_params import NetworkSpec
from controllers.dsc_law import DSCParams, PNDSCLaw
from controllers.interface import OWN_SIZE, OWN_T, LawContext, Measurement, Message, VehicleModel

T_S = 0.001
K = 250
ETA_F1 = (3.0, -2.0, 0.7)
NU_F1 = (1.2, -0.4, 0.05)


def hand_pose(k: int) -> list[float]:
    """The pose of F1's message of t = 0 dead-reckoned over k control periods, written out."""
    x, y, psi = ETA_F1
    u, v, r = NU_F1
    c, s = math.cos(psi), math.sin(psi)
    return [x + k * T_S * (c * u - s * v), y + k * T_S * (s * u + c * v), psi + k * T_S * r]


def broadcast_at_zero() -> np.ndarray:
    """(3, 10) what F1, F2 and L1 broadcast at t = 0 (F2 at rest, L1 at rest)."""
    eta = np.array([ETA_F1, (0.0, 1.0, -0.3)])
    nu = np.array([NU_F1, (0.0, 0.0, 0.0)])
    return broadcasts(0.0, eta, nu, np.array([[5.0, 5.0, 0.0]]), np.zeros((1, 3)))


def channel(hold: str) -> Channel:
    edges = [("F1", "L1", 1.0), ("F2", "F1", 1.0)]
    return Channel(NetworkSpec(hold=hold), ["F1", "F2"], ["L1"], edges, dt_s=T_S, n_steps=1000, seed=3)


def f2_from_f1(ch: Channel) -> int:
    """The edge F2 <- F1."""
    return int(np.flatnonzero((ch.receiver == 1) & (ch.sender == 0))[0])


@pytest.mark.parametrize("k", [0, 1, K])
def test_the_channel_view_dead_reckons_a_held_message_along_its_rate(k: int) -> None:
    ch = channel("dead_reckoning")
    ch.start(broadcast_at_zero())  # every receiver holds the t = 0 state; nothing arrives after it here
    pose, rate = ch.held_view(k * T_S)
    e = f2_from_f1(ch)
    np.testing.assert_allclose(pose[e], hand_pose(k), rtol=0, atol=1e-12)
    (u, v, r), c, s = NU_F1, math.cos(ETA_F1[2]), math.sin(ETA_F1[2])
    np.testing.assert_allclose(rate[e], [c * u - s * v, s * u + c * v, r], rtol=0, atol=1e-15)  # R(psi) nu


def test_zero_order_hold_uses_the_pose_as_sent() -> None:
    ch = channel("zoh")
    ch.start(broadcast_at_zero())
    pose, _ = ch.held_view(K * T_S)
    assert pose[f2_from_f1(ch)].tolist() == list(ETA_F1)


@pytest.mark.parametrize("hold", ["zoh", "dead_reckoning"])
def test_the_per_vehicle_dsc_law_holds_as_the_channel_does(hold: str) -> None:
    node = broadcast_at_zero()
    msg = Message("F1", leader=False, weight=1.0, buffer=node[0].copy())  # [eta, eta_dot, nu, sent_s = 0]
    lead = Message("L1", leader=True, weight=1.0, buffer=node[2].copy())
    ctx = LawContext(name="F2", dt_s=T_S, M_bar=(200.0, 250.0, 80.0),
                     vehicle=VehicleModel(mass=(200.0, 250.0, 80.0), d_lin=(70.0, 100.0, 50.0),
                                          d_quad=(100.0, 200.0, 100.0)),
                     neighbours=("F1", "L1"), weights=(1.0, 1.0), leaders=(False, True))
    law = PNDSCLaw(DSCParams(hold=hold), ctx)
    own_buf = np.full(OWN_SIZE, np.nan)
    own_buf[OWN_T] = K * T_S  # t_s of the step that uses the messages
    own = Measurement(own_buf)
    held = law._messages(own.t_s, (msg, lead)).held
    want = hand_pose(K) if hold == "dead_reckoning" else list(ETA_F1)
    np.testing.assert_allclose(held[0, 0, 0:3], want, rtol=0, atol=1e-12)
    np.testing.assert_allclose(held[0, 1, 0:3], [5.0, 5.0, 0.0], rtol=0, atol=0)  # a leader at rest stays put
