"""The layout of the planar state and of a broadcast message: named once in Python (controllers.planar.DOF,
controllers.messages.MSG_*) and once in C (AUV_DOF, AUV_MSG_* in auv_native.h); the two must be the same
numbers, and the arrays the testbed makes must have that layout. A follower's own-measurement buffer
(controllers.interface.OWN_*, AUV_OWN_*) likewise. The channel's step tolerance is named the
same way (channel.STEP_TOL, AUV_STEP_TOL)."""

from __future__ import annotations

from itertools import pairwise

import numpy as np
import pytest

from auv_mujoco.loop.fanout import broadcasts
from auv_mujoco.world.channel import STEP_TOL, Channel
from auv_mujoco.world.network_params import NetworkSpec
from controllers.interface import OWN_ETA, OWN_NU, OWN_SIZE, OWN_T, OWN_TAU, Measurement, Message
from controllers.messages import (
    HELD_SIZE,
    MSG_ETA,
    MSG_ETA_DOT,
    MSG_ETA_DOT_SLICE,
    MSG_ETA_SLICE,
    MSG_NU,
    MSG_NU_SLICE,
    MSG_SENT,
    MSG_SENT_SLICE,
    MSG_SIZE,
    MessageError,
    Messages,
)
from controllers.planar import DOF


def test_the_c_header_defines_the_python_layout(native_lib) -> None:
    c = native_lib.lib
    assert (c.AUV_DOF, c.AUV_MSG_ETA, c.AUV_MSG_ETA_DOT, c.AUV_MSG_NU, c.AUV_MSG_SENT, c.AUV_MSG_SIZE) == (
        DOF, MSG_ETA, MSG_ETA_DOT, MSG_NU, MSG_SENT, MSG_SIZE)
    assert c.auv_step_tol == STEP_TOL  # the channel's step rounding (AUV_STEP_TOL)
    assert (c.AUV_OWN_ETA, c.AUV_OWN_NU, c.AUV_OWN_T, c.AUV_OWN_TAU, c.AUV_OWN_SIZE) == (
        OWN_ETA, OWN_NU, OWN_T, OWN_TAU, OWN_SIZE)


def test_the_own_measurement_fields_tile_its_buffer() -> None:
    fields = sorted([(OWN_ETA, DOF), (OWN_NU, DOF), (OWN_T, 1), (OWN_TAU, DOF)])
    assert fields[0][0] == 0 and all(a + n == b for (a, n), (b, _) in pairwise(fields))
    assert fields[-1][0] + fields[-1][1] == OWN_SIZE
    buf = np.arange(OWN_SIZE, dtype=float)
    m = Measurement(buf)
    assert m.eta.tolist() == list(range(OWN_ETA, OWN_ETA + DOF)) and m.t_s == OWN_T
    assert m.nu.tolist() == list(range(OWN_NU, OWN_NU + DOF))
    assert m.tau_applied.tolist() == list(range(OWN_TAU, OWN_TAU + DOF))


def test_the_message_fields_tile_the_message() -> None:
    fields = sorted([(MSG_ETA, DOF), (MSG_ETA_DOT, DOF), (MSG_NU, DOF), (MSG_SENT, 1)])
    assert fields[0][0] == 0 and all(a + n == b for (a, n), (b, _) in pairwise(fields))
    assert fields[-1][0] + fields[-1][1] == MSG_SIZE


def test_the_message_slices_cover_the_message_once() -> None:
    """Every double of a message is in exactly one field slice, each slice starts at its field's offset and is
    as wide as the field, and Messages.held is the message's leading [eta, eta_dot]."""
    slices = {MSG_ETA: (MSG_ETA_SLICE, DOF), MSG_ETA_DOT: (MSG_ETA_DOT_SLICE, DOF), MSG_NU: (MSG_NU_SLICE, DOF),
              MSG_SENT: (MSG_SENT_SLICE, 1)}
    cover = np.zeros(MSG_SIZE, dtype=int)
    for offset, (sl, width) in slices.items():
        assert (sl.start, sl.stop, sl.step) == (offset, offset + width, None)
        cover[sl] += 1
    assert cover.tolist() == [1] * MSG_SIZE  # no gap, no overlap, nothing past MSG_SIZE
    assert sum(sl.stop - sl.start for sl, _ in slices.values()) == MSG_SIZE
    # Messages.held: eta then eta_dot from the message's start, HELD_SIZE doubles
    assert (MSG_ETA_SLICE.start, MSG_ETA_SLICE.stop) == (0, MSG_ETA_DOT_SLICE.start)
    assert MSG_ETA_DOT_SLICE.stop == HELD_SIZE == 2 * DOF
    # the slices read a message the way Message's views do
    buf = np.arange(MSG_SIZE, dtype=float)
    msg = Message("F1", leader=False, weight=1.0, buffer=buf)
    for view, sl in ((msg.eta, MSG_ETA_SLICE), (msg.eta_dot, MSG_ETA_DOT_SLICE), (msg.nu, MSG_NU_SLICE)):
        assert view.tolist() == list(range(MSG_SIZE))[sl]
    assert [msg.sent_s] == list(range(MSG_SIZE))[MSG_SENT_SLICE]
    # Messages accepts a held array of HELD_SIZE per entry and refuses the whole message
    eta, phi = np.zeros((1, DOF)), np.zeros((1, DOF))
    a = np.array([[0.0, 1.0]])
    assert Messages(a, eta, eta, phi, phi, held=np.zeros((1, 2, HELD_SIZE))).held.shape == (1, 2, HELD_SIZE)
    with pytest.raises(MessageError, match="messages.held"):
        Messages(a, eta, eta, phi, phi, held=np.zeros((1, 2, MSG_SIZE)))


def test_broadcasts_the_channel_and_the_inboxes_use_the_layout() -> None:
    eta, nu = np.array([[1.0, 2.0, 0.5]]), np.array([[0.3, -0.1, 0.02]])
    phi, phi_dot = np.array([[4.0, 5.0, -0.2]]), np.array([[0.5, 0.0, 0.0]])
    node = broadcasts(7.5, eta, nu, phi, phi_dot)
    assert node.shape == (2, MSG_SIZE)
    assert node[0, MSG_ETA:MSG_ETA + DOF].tolist() == eta[0].tolist()
    assert node[0, MSG_NU:MSG_NU + DOF].tolist() == nu[0].tolist()
    assert node[1, MSG_ETA_DOT:MSG_ETA_DOT + DOF].tolist() == phi_dot[0].tolist()
    assert node[:, MSG_SENT].tolist() == [7.5, 7.5]
    ch = Channel(NetworkSpec(hold="dead_reckoning"), ["F1"], ["L1"], [("F1", "L1", 1.0)], dt_s=0.01, n_steps=10,
                 seed=1)
    assert ch.held.shape == (1, MSG_SIZE)
    msg = Message("L1", leader=True, weight=1.0, buffer=node[1].copy())
    assert msg.eta.tolist() == phi[0].tolist() and msg.sent_s == 7.5
