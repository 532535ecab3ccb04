"""A vehicle whose modem is down neither sends nor receives: a message on its way to it when it goes down is lost
on arrival, counted in no delivery, and its receiver keeps the message it held (docs/network.md)."""

from __future__ import annotations

import numpy as np
import pytest

from auv_mujoco.world.channel import Channel
from auv_mujoco.world.network_params import ChannelParams, LatencyParams, NetworkEvent, NetworkSpec

DT = 0.01


def _run(events: tuple[NetworkEvent, ...], n_steps: int = 12) -> Channel:
    """F1 hears L1 over a fixed 0.05 s (5 steps) latency, L1 broadcasting every step; node rows carry sent_s."""
    spec = NetworkSpec(channel=ChannelParams(broadcast_period_s=0.0,
                                             latency=LatencyParams(kind="fixed", value_s=5 * DT)),
                       events=events)
    ch = Channel(spec, ["F1"], ["L1"], [("F1", "L1", 1.0)], dt_s=DT, n_steps=n_steps, seed=1)
    node = np.zeros((2, 10))
    ch.start(node)
    for k in range(1, n_steps):
        node[:, 9] = k * DT
        ch.process(k, node)
    return ch


def test_a_message_in_flight_to_a_receiver_whose_modem_goes_down_is_lost() -> None:
    up = _run(())
    # without the event: sent at steps 1..11, each arriving 5 steps later (steps 6..11)
    assert up.deliveries()["step"].tolist() == [6, 7, 8, 9, 10, 11]
    # F1's modem down from step 3 (t = 0.03 s) to step 8: nothing sent to it then, nothing in flight kept
    down = _run((NetworkEvent(t_s=3 * DT, kind="vehicle_down", vehicle="F1"),
                 NetworkEvent(t_s=8 * DT, kind="vehicle_up", vehicle="F1")))
    d = down.deliveries()
    # sent at steps 1 and 2 (before the modem went down) would arrive at 6 and 7, while it is down: lost;
    # sent from step 8 on (modem up again) arrive from step 13: after the run
    assert d["step"].tolist() == []
    assert down.held[0, 9] == pytest.approx(0.0)  # F1 still holds the message exchanged before the start
    assert int(down.delivered[0]) == 0 and int(down.sent[0]) == 2 + 4  # steps 1, 2 and 8..11
