"""KB, KB_F and KB_Fmax against the test indications DIN 45669-1:2010 prints.

DIN 45669-1:2010-09 (with Corrigendum 1:2012-12), as transcribed with its clause and table
numbers by jmrplens/phonometry (src/phonometry/vibration/immission/vibration_meter.py and
tests/vibration/immission/test_vibration_meter.py):

* 5.2.3.2, Formula (5): the band limitation |H| = 1/sqrt((1 + (0.8 f_u/f)⁴)(1 + (0.8
  f/f_o)⁴)), the working range 1-80 Hz made by corners at 0.8 Hz and 100 Hz (-3 dB there).
* 6.2.3.12, reference conditions: a 1 mm/s sine at 16 Hz must show KB_F(t) = 0.667 (with a
  fluctuation of +-2 %) and KB_Fmax = 0.680, within 4 %.
* Table 9 (building working range): for a 1 mm/s sine the KB_F (its settled mean), KB_Fmax
  and KB_FTm a meter must display at 1, 5.6, 31.5, 80 and 315 Hz, to three decimals.
* Table 8 (as the corrigendum rewrites it): bursts of an 80 Hz sine once a second; the
  KB_Fmax of each as a percentage of the display for the continuous signal.

The sine comes up over 1 s (a calibration exciter's onset; a step would leave the band
limitation's switch-on transient in the max-hold), the indications are read after 3 s more.
The meter's route is :func:`railvib_ros.analysis.din4150_2.kb_f` (the IIR filter, pre-warped
bilinear) at 8192 Hz, where 315 Hz is far below Nyquist.
"""

import numpy as np
import pytest

from railvib_ros import analysis as a  # the public names of all the standards

FS = 8192.0
RAMP = 1.0           # s, raised-cosine onset
SETTLE = 3.0         # s after the onset (24 τ of the F weighting)

#: DIN 45669-1:2010 Table 9: f (Hz) -> (KB_F, KB_Fmax, KB_FTm) for a 1 mm/s sine.
TABLE_9 = {1.0: (0.103, 0.130, 0.130), 5.6: (0.500, 0.528, 0.528),
           31.5: (0.693, 0.700, 0.700), 80.0: (0.594, 0.597, 0.597),
           315.0: (0.071, 0.071, 0.071)}
#: DIN 45669-1:2010 Table 8 (Corrigendum 1): (burst ms, 80 Hz cycles, % of the continuous).
TABLE_8 = ((800.0, 64, 100.3), (400.0, 32, 98.3), (200.0, 16, 89.7), (100.0, 8, 74.5),
           (50.0, 4, 57.6), (25.0, 2, 42.7), (12.5, 1, 30.9))


def _sine(f, duration=12.0):
    """1 mm/s (in m/s) at f, raised over RAMP s, then steady."""
    t = np.arange(int(duration * FS)) / FS
    onset = 0.5 * (1.0 - np.cos(np.pi * np.clip(t / RAMP, 0.0, 1.0)))
    return 1e-3 * onset * np.sin(2 * np.pi * f * t)


def _settled(x):
    return x[int((RAMP + SETTLE) * FS):]


def test_band_limitation_corners_of_formula_5():
    # the KB weighting is the band limitation with the 5.6 Hz first-order high-pass
    # (Formula (6)): divide it out and read Formula (5)
    f = np.array([0.5, 0.8, 1.0, 5.6, 16.0, 31.5, 80.0, 100.0, 200.0, 315.0])
    for name, (f_u, f_o) in (("KB", (1.0, 80.0)), ("KB_rail", (4.0, 315.0))):
        kb = np.abs(a.weighting_response(name, f)) * np.sqrt(1 + (a.KB_F0 / f) ** 2)
        printed = 1.0 / np.sqrt((1 + (0.8 * f_u / f) ** 4) * (1 + (0.8 * f / f_o) ** 4))
        np.testing.assert_allclose(kb, printed, rtol=1e-12)
    corners = np.abs(a.weighting_response("KB", [0.8, 100.0])) * np.sqrt(
        1 + (a.KB_F0 / np.array([0.8, 100.0])) ** 2)
    # -3 dB at each corner, but for the other factor's (0.64/80)⁴ ~ 4e-9 there
    np.testing.assert_allclose(corners, 1 / np.sqrt(2), rtol=1e-8)


def test_reference_indications_of_6_2_3_12():
    kbf = _settled(a.kb_f(_sine(16.0), FS))
    # 3 decimals printed: half a unit of the third (0.0005) plus the filter's warping
    # at 16 Hz (< 1e-4 at 8 kHz)
    assert kbf.mean() == pytest.approx(0.667, abs=1e-3)
    assert kbf.max() == pytest.approx(0.680, abs=1e-3)
    swing = (kbf.max() - kbf.min()) / kbf.mean()
    assert 0.0 < swing <= 0.04                  # the printed +-2 % fluctuation of KB_F(t)


@pytest.mark.parametrize("f, printed", sorted(TABLE_9.items()))
def test_table_9_indications_of_a_1_mm_s_sine(f, printed):
    kbf_mean, kbf_max, kbf_tm = printed
    kbf = _settled(a.kb_f(_sine(f), FS))
    # printed to three decimals: 1e-3 (half a unit and the IIR route's own deviation,
    # largest at 315 Hz where the low-pass is pre-warped at 393.75 Hz)
    assert kbf.mean() == pytest.approx(kbf_mean, abs=1e-3)
    assert kbf.max() == pytest.approx(kbf_max, abs=1e-3)


@pytest.mark.parametrize("f", [f for f, row in sorted(TABLE_9.items()) if row[2] > 0.1])
def test_table_9_kb_ftm_of_a_steady_sine(f):
    # two whole Takte of the sine: each Takt's maximum is KB_Fmax, so KB_FTm is (Formula
    # (2)). The 315 Hz row (0.071) is left out: at or below 0.1 a Takt maximum counts as
    # zero in KB_FTm (DIN 4150-2), which the printed meter indication does not show
    fti = a.takt_maxima(_sine(f, duration=60.0), FS, takt=30.0)
    assert fti.shape == (2,)
    assert a.kb_ftm(fti) == pytest.approx(TABLE_9[f][2], abs=1e-3)


@pytest.mark.parametrize("ms, cycles, percent", TABLE_8)
def test_table_8_bursts_of_80_hz(ms, cycles, percent):
    t = np.arange(int(20.0 * FS)) / FS
    carrier = 1e-3 * np.sin(2 * np.pi * 80.0 * t)
    continuous = _settled(a.kb_f(carrier, FS))
    gate = (np.mod(t, 1.0) < ms / 1000.0).astype(float)
    assert round(gate.sum() / 20.0 * 80.0 / FS) == cycles
    shown = _settled(a.kb_f(carrier * gate, FS)).max()
    # the standard prints no tolerance for this table; 0.7 percentage points covers a
    # digital chain against the printed value for one and two cycles (the burst's start
    # sample and the filter's phase), the longer bursts agree within 0.2
    assert shown / continuous.mean() * 100.0 == pytest.approx(percent, abs=0.7)
