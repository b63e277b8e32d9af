"""Anti-alias decimation of force records (railvib_ros.chain.decimation), against scipy.signal."""

import numpy as np
import pytest
from scipy import signal

from railvib_ros.chain.decimation import (PASS_FRACTION, STOP_ATTENUATION_DB,
                                          anti_alias_filter, decimate)


@pytest.mark.parametrize("q", [2, 5, 20])
def test_filter_meets_its_pass_and_stop_band(q):
    h = anti_alias_filter(q)
    assert h.size % 2 == 1 and np.allclose(h, h[::-1], atol=0)  # linear phase, odd length
    w, H = signal.freqz(h, worN=2 ** 18, fs=float(q))         # frequency in output rates
    lv = 20 * np.log10(np.abs(H) + 1e-300)
    # Kaiser design with 80 dB: ripple delta = 1e-4, i.e. |20 lg(1 +- delta)| < 0.001 dB
    assert np.max(np.abs(lv[w <= PASS_FRACTION])) < 1e-3
    assert np.max(lv[w >= 0.5]) < -STOP_ATTENUATION_DB


def test_decimated_sines_pass_or_vanish_and_keep_their_phase():
    fs_in, q = 20000.0, 20
    t = np.arange(2 * 20000 + 1) / fs_in
    x = np.column_stack([np.sin(2 * np.pi * 300.0 * t + 0.3),   # in the pass-band
                         np.sin(2 * np.pi * 700.0 * t),          # would alias to 300 Hz
                         5.0 + 2.0 * t])                          # static load + drift
    y = decimate(x, q)
    assert y.shape == (2001, 3)
    tk = np.arange(2001) / (fs_in / q)
    mid = slice(100, -100)  # away from the ends (filter half length 0.026 s = 26 samples)
    # zero phase: the 300 Hz sine at the output instants, amplitude within 1e-4
    assert np.max(np.abs(y[mid, 0] - np.sin(2 * np.pi * 300.0 * tk[mid] + 0.3))) < 2e-4
    # 700 Hz: point sampling would give a full-amplitude 300 Hz alias; here <= -80 dB
    assert np.max(np.abs(y[mid, 1])) < 10 ** (-STOP_ATTENUATION_DB / 20)
    # a linear trend passes unchanged to the very ends (padtype "line": no edge transient)
    assert np.allclose(y[:, 2], 5.0 + 2.0 * tk, atol=1e-9)
    assert decimate(x, 1) is not None and np.array_equal(decimate(x, 1), x)


def test_bad_factor():
    with pytest.raises(ValueError, match="q = 1 must be an integer >= 2"):
        anti_alias_filter(1)
