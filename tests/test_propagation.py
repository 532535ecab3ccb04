"""Loss from propagation: the SNR chain against a worked example computed by hand, and the channel's losses at the
rate the chain gives (docs/network.md, "Loss from propagation")."""

from __future__ import annotations

import math

import numpy as np
import pytest

from auv_mujoco.world import propagation as pr
from auv_mujoco.world.channel import Channel
from auv_mujoco.world.network_params import ChannelParams, LossParams, NetworkSpec
from controllers.messages import MSG_SENT, MSG_SIZE

# The worked example: a 180 dB re 1 uPa @ 1 m modem 5 km away at 25 kHz, practical spreading, a flat noise of
# 50 dB re 1 uPa^2/Hz over a 5 kHz band, coherent BPSK at a bit rate equal to the band, 352-bit messages.
EXAMPLE = LossParams(kind="propagation", source_level_db=180.0, spreading="practical", carrier_khz=25.0,
                     bandwidth_khz=5.0, noise_psd_db=50.0, modulation="bpsk")
# By hand (4-6 digits kept at each step):
#   Thorp, f^2 = 625: 0.11 * 625 / 626 = 0.109824; 44 * 625 / 4725 = 5.820106; 2.75e-4 * 625 = 0.171875;
#                     + 0.003 -> a = 6.104805 dB/km
#   TL = 15 log10(5000) + 5 a = 15 * 3.698970 + 30.524025 = 55.484550 + 30.524025 = 86.008575 dB
#   NL = 50 + 10 log10(5000) = 86.989700 dB
#   SNR = 180 - 86.008575 - 86.989700 = 7.001725 dB = Eb/N0 (bit rate = band); linear 10^0.7001725 = 5.01390
#   BPSK: BER = Q(sqrt(2 * 5.01390)) = Q(3.16667); tables: Q(3.16) = 7.888e-4, Q(3.17) = 7.622e-4, linearly
#         7.888e-4 - 0.6667 * 0.266e-4 = 7.711e-4
#   P(lost) = 1 - (1 - 7.711e-4)^352 = 1 - exp(352 ln(1 - 7.711e-4)) = 1 - exp(-0.271537) = 0.23776
# Tolerances: the values are hand-rounded to the digits shown (1e-5 dB, 1e-5 relative); the BER from a table
# interpolated linearly in a convex tail is within 0.2 % of the true value (the next table step changes Q by 3 %).
BITS = 352


def test_thorp_absorption_and_the_transmission_loss_by_hand() -> None:
    assert pr.thorp_db_per_km(25.0) == pytest.approx(6.104805, abs=1e-6)
    assert float(pr.transmission_loss_db(5000.0, 25.0, "practical")) == pytest.approx(86.008575, abs=1e-5)
    assert float(pr.transmission_loss_db(5000.0, 25.0, "spherical")) == pytest.approx(
        20 * 3.698970 + 30.524025, abs=1e-5)


def test_the_snr_the_ber_and_the_packet_loss_by_hand() -> None:
    snr = float(pr.snr_db(180.0, 86.008575, 50.0, 5000.0))
    assert snr == pytest.approx(7.001725, abs=1e-5)
    ber = float(pr.bit_error_rate(snr, "bpsk"))
    assert ber == pytest.approx(7.711e-4, rel=2e-3)
    assert float(pr.packet_loss(ber, BITS)) == pytest.approx(0.23776, rel=2e-3)
    assert pr.message_loss_probability(EXAMPLE, 5000.0, BITS, None) == pytest.approx(0.23776, rel=2e-3)
    # non-coherent FSK at the same Eb/N0: exp(-5.01390 / 2) / 2 = exp(-2.5) exp(-0.00695) / 2
    #   = 0.082085 * 0.993074 / 2 = 0.040758
    assert float(pr.bit_error_rate(snr, "fsk")) == pytest.approx(0.040758, rel=1e-4)
    # a bit rate of half the band doubles Eb/N0 (+3.0103 dB): Q(sqrt(4 * 5.01390)) = Q(4.47835) = 3.76e-6 (tables:
    # Q(4.47) = 3.91e-6, Q(4.48) = 3.73e-6), so P(lost) = 352 * 3.76e-6 = 1.32e-3
    assert pr.message_loss_probability(EXAMPLE, 5000.0, BITS, 2500.0) == pytest.approx(1.32e-3, rel=2e-2)


def test_coates_noise_by_hand() -> None:
    # at 25 kHz, shipping 0.5, wind 5 m/s (log10 25 = 1.397940):
    #   turbulence 17 - 30 * 1.397940 = -24.938; shipping 40 + 0 + 26 * 1.397940 - 60 log10(25.03) = -7.562;
    #   wind 50 + 7.5 sqrt(5) + 20 * 1.397940 - 40 log10(25.4) = 38.536; thermal -15 + 20 * 1.397940 = 12.959
    #   sum of powers: 10^3.8536 + 10^1.2959 + 10^-0.7562 + 10^-2.4938 = 7138.0 + 19.76 + 0.175 + 0.003 = 7157.9
    #   -> 10 log10(7157.9) = 38.548 dB re 1 uPa^2/Hz
    assert pr.coates_noise_psd_db(25.0, 0.5, 5.0) == pytest.approx(38.548, abs=2e-3)


def test_the_channel_loses_messages_at_the_rate_of_the_chain() -> None:
    # F1 5 km from L1, L1 sending at every step: the fraction lost is a binomial mean around 0.23776; 4 standard
    # errors of n = 1000 draws (0.054) bound it (the chance of a correct channel failing: 6e-5)
    n = 1000
    spec = NetworkSpec(channel=ChannelParams(loss=EXAMPLE))
    ch = Channel(spec, ["F1"], ["L1"], [("F1", "L1", 1.0)], dt_s=0.01, n_steps=n + 1, seed=5)
    assert ch.python_only
    node = np.zeros((2, MSG_SIZE))
    node[1, 0] = 5000.0
    ch.start(node)
    for k in range(1, n + 1):
        node[:, MSG_SENT] = k * 0.01
        ch.process(k, node)
    p = 0.23776
    lost = 1 - ch.delivered[0] / ch.sent[0]
    assert ch.sent[0] == n and abs(lost - p) < 4 * math.sqrt(p * (1 - p) / n), lost
