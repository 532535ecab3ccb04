"""Acoustic propagation: transmission loss, ambient noise, SNR, bit and packet error rates (pure functions).

The chain of ``loss = { kind = "propagation" }`` (docs/network.md gives the formulas with their sources):

    TL(d) = k 10 log10(max(d, 1 m)) + a(f) d / 1000           spreading (k = 2 spherical, 1.5 practical) + Thorp
    a(f)  = 0.11 f^2 / (1 + f^2) + 44 f^2 / (4100 + f^2) + 2.75e-4 f^2 + 0.003   [dB/km], f in kHz (Thorp)
    NL    = 10 log10(N(f)) + 10 log10(B)                     noise in the band B [Hz] around the carrier, with
            N(f) the noise power spectral density: a flat level, or the sum of Coates's turbulence, shipping,
            wind and thermal terms [dB re 1 uPa^2/Hz]
    SNR   = SL - TL(d) - NL                                  [dB]
    Eb/N0 = SNR + 10 log10(B / R)                            (R: the bit rate)
    BER   = Q(sqrt(2 Eb/N0)) = erfc(sqrt(Eb/N0)) / 2         coherent BPSK in white Gaussian noise
          = exp(-Eb/N0 / 2) / 2                              non-coherent binary FSK
    P(lost) = 1 - (1 - BER)^bits                             bit errors independent, no coding
"""

from __future__ import annotations

import math

import numpy as np

from auv_mujoco.world.network_params import LossParams

__all__ = ["SPREADING_K", "bit_error_rate", "coates_noise_psd_db", "message_loss_probability", "packet_loss",
           "snr_db", "spreading_loss_db", "thorp_db_per_km", "transmission_loss_db"]

SPREADING_K = {"spherical": 2.0, "practical": 1.5}
"""k of the spreading loss k 10 log10(r): spherical (20 log10 r) or practical (15 log10 r)."""


def spreading_loss_db(dist_m: np.ndarray | float, spreading: str) -> np.ndarray:
    """k 10 log10(max(d, 1 m)) [dB] (re 1 m)."""
    return SPREADING_K[spreading] * 10.0 * np.log10(np.maximum(dist_m, 1.0))


def thorp_db_per_km(f_khz: float) -> float:
    """Thorp's absorption coefficient at f [kHz], dB/km."""
    f2 = f_khz * f_khz
    return 0.11 * f2 / (1.0 + f2) + 44.0 * f2 / (4100.0 + f2) + 2.75e-4 * f2 + 0.003


def transmission_loss_db(dist_m: np.ndarray | float, f_khz: float, spreading: str) -> np.ndarray:
    """Spreading plus Thorp absorption over d metres at f [kHz], dB."""
    return spreading_loss_db(dist_m, spreading) + thorp_db_per_km(f_khz) * np.asarray(dist_m) / 1000.0


def coates_noise_psd_db(f_khz: float, shipping: float, wind_mps: float) -> float:
    """Ambient noise power spectral density at f [kHz], dB re 1 uPa^2/Hz: Coates's empirical turbulence,
    shipping (activity in [0, 1]), wind (speed in m/s) and thermal terms, summed as powers."""
    lf = math.log10(f_khz)
    turbulence = 17.0 - 30.0 * lf
    ships = 40.0 + 20.0 * (shipping - 0.5) + 26.0 * lf - 60.0 * math.log10(f_khz + 0.03)
    wind = 50.0 + 7.5 * math.sqrt(wind_mps) + 20.0 * lf - 40.0 * math.log10(f_khz + 0.4)
    thermal = -15.0 + 20.0 * lf
    return 10.0 * math.log10(sum(10.0 ** (x / 10.0) for x in (turbulence, ships, wind, thermal)))


def snr_db(source_level_db: float, tl_db: np.ndarray, noise_psd_db: float, bandwidth_hz: float) -> np.ndarray:
    """SL - TL - (N + 10 log10 B) [dB]."""
    return source_level_db - np.asarray(tl_db) - (noise_psd_db + 10.0 * math.log10(bandwidth_hz))


def bit_error_rate(ebn0_db: np.ndarray, modulation: str) -> np.ndarray:
    """BER at Eb/N0 [dB]: coherent BPSK, erfc(sqrt(Eb/N0)) / 2, or non-coherent binary FSK, exp(-Eb/N0 / 2) / 2."""
    g = 10.0 ** (np.asarray(ebn0_db, dtype=float) / 10.0)
    if modulation == "bpsk":
        return 0.5 * np.vectorize(math.erfc, otypes=[float])(np.sqrt(g))
    return 0.5 * np.exp(-g / 2.0)


def packet_loss(ber: np.ndarray, bits: int) -> np.ndarray:
    """1 - (1 - BER)^bits, computed as -expm1(bits log1p(-BER)) (exact for tiny BER)."""
    return -np.expm1(bits * np.log1p(-np.asarray(ber)))


def message_loss_probability(loss: LossParams, dist_m: float, bits: int, bit_rate_bps: float | None) -> float:
    """The chain of the module docstring for one message of ``bits`` at d metres (bit rate None: the bandwidth)."""
    noise = (loss.noise_psd_db if loss.noise_psd_db is not None
             else coates_noise_psd_db(loss.carrier_khz, loss.shipping, loss.wind_mps))
    band_hz = loss.bandwidth_khz * 1000.0
    snr = snr_db(loss.source_level_db, transmission_loss_db(dist_m, loss.carrier_khz, loss.spreading), noise, band_hz)
    ebn0 = snr + 10.0 * math.log10(band_hz / (bit_rate_bps or band_hz))
    return float(packet_loss(bit_error_rate(ebn0, loss.modulation), bits))
