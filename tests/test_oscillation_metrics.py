"""Fig. 7's oscillation metrics of ||tau||: total variation and turning points (analysis.metrics)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import find_peaks

from auv_mujoco.analysis.metrics import total_variation, turning_points
from auv_mujoco.errors import ConfigError


def test_total_variation_of_known_signals():
    t = np.linspace(0.0, 3.0, 30001)
    # 3 periods of A sin: TV = 4 A per period, to the sampling error (the samples hit the extrema within
    # 1e-4 of a period: relative error ~ (2 pi 1e-4)^2 / 2 < 1e-6)
    assert total_variation(2.0 * np.sin(2 * np.pi * t)) == pytest.approx(24.0, rel=1e-6)
    assert total_variation(5.0 * t) == pytest.approx(15.0, rel=1e-12)  # monotone: |end - start|
    assert total_variation(np.array([3.0])) == 0.0


@pytest.mark.parametrize("amp, band, want", [(1.0, 0.5, 6), (1.0, 1.9, 4), (1.0, 2.1, 0), (0.2, 0.5, 0)])
def test_turning_points_count_reversals_larger_than_the_band(amp, band, want):
    t = np.linspace(0.0, 3.0, 3001)
    # 3 peaks and 3 troughs, each swing 2 amp except the first rise from the start and the last one to the end
    # (amp each): with a band in (amp, 2 amp) the direction is only known after the first fall, so the first
    # peak is not a turn, and the last trough is not confirmed by a rise of a band: 6 - 2 = 4
    x = amp * np.sin(2 * np.pi * t)
    assert turning_points(x, band) == want


def test_turning_points_ignore_ripple_and_agree_with_scipy_prominence():
    rng = np.random.default_rng(3)
    t = np.linspace(0.0, 10.0, 10001)
    x = 100.0 * np.exp(-t) * np.cos(2 * np.pi * t) + 200.0 + rng.normal(0.0, 0.5, t.size)  # decaying + ripple
    n = turning_points(x, 10.0)
    # independent count: peaks and troughs of prominence >= the band (scipy); the hysteresis count and the
    # prominence count agree on a decaying oscillation, up to the last extremum (its swing is cut by the end)
    peaks = len(find_peaks(x, prominence=10.0)[0]) + len(find_peaks(-x, prominence=10.0)[0])
    assert abs(n - peaks) <= 1 and n >= 6
    assert turning_points(x, 1e6) == 0
    assert turning_points(np.linspace(0.0, 1.0, 50), 1e-3) == 0  # monotone


def test_bad_inputs_are_refused():
    with pytest.raises(ConfigError, match="band"):
        turning_points(np.zeros(3), 0.0)
    with pytest.raises(ConfigError, match="shape"):
        total_variation(np.zeros((3, 2)))
