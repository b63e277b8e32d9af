"""The W weightings against ISO 8041-1:2017 Annex B and its Table 5 tolerances.

ISO 8041-1:2017 Annex B, Tables B.1 (Wb), B.3 (Wd), B.8 (Wk) and B.9 (Wm), prints the
design-goal weighting factor of each one-third octave band n, at the true centre 10^(n/10)
Hz, to four significant figures, n = -10 (0.1 Hz) to 26 (398 Hz). The values below were
typed from the transcription of those tables in jmrplens/phonometry
(tests/reference_data/vibration.py, which cross-checks each factor against the printed dB
column); the same source gives the Table 4 transition frequencies and the Table 5 magnitude
tolerances used for the digital route.

* The analogue response (:func:`railvib_ros.analysis.weighting.weighting_response`) must equal the
  printed factor to the printed rounding: half a unit of the fourth significant figure.
* The digital filter a meter runs (:func:`railvib_ros.analysis.weighting.weighting_sos`, the IIR
  route of the analyser) must stay inside Table 5's tolerances around the design goal:
  +12 % / -11 % between ft2 and ft3, +26 % / -21 % between ft1 and ft2 and between ft3 and
  ft4, +26 % / -100 % outside, at the rates the analyser runs (1 and 2 kHz).
"""

import numpy as np
import pytest
from scipy import signal

from railvib_ros import analysis as a  # the public names of all the standards

N_BANDS = np.arange(-10, 27)                      # band numbers of Tables B.1-B.9
#: ISO 8041-1:2017 Annex B design-goal factors, bands n = -10 .. 26 in order.
ANNEX_B = {
    "Wb": (  # Table B.1
        0.02494, 0.03941, 0.06198, 0.09645, 0.1464, 0.2113, 0.28, 0.3347, 0.3666, 0.3808,
        0.3853, 0.3864, 0.3916, 0.4168, 0.496, 0.6653, 0.885, 1.026, 1.054, 1.026,
        0.9745, 0.9042, 0.8144, 0.7088, 0.5973, 0.4906, 0.395, 0.3118, 0.2389, 0.1734,
        0.1154, 0.06929, 0.03818, 0.01999, 0.0102, 0.005154, 0.002591),
    "Wd": (  # Table B.3
        0.06242, 0.09867, 0.1553, 0.242, 0.3682, 0.533, 0.7097, 0.854, 0.9443, 0.9914,
        1.011, 1.007, 0.9707, 0.8913, 0.7733, 0.6398, 0.5143, 0.4081, 0.3226, 0.255,
        0.2017, 0.1597, 0.1266, 0.1004, 0.07958, 0.06299, 0.04965, 0.03872, 0.02946,
        0.0213, 0.01414, 0.008478, 0.004668, 0.002442, 0.001246, 0.0006293, 0.0003164),
    "Wk": (  # Table B.8
        0.03121, 0.04931, 0.07756, 0.1207, 0.1832, 0.2644, 0.3504, 0.4188, 0.4588, 0.4767,
        0.4825, 0.4846, 0.4935, 0.5308, 0.6335, 0.8071, 0.9648, 1.039, 1.054, 1.037,
        0.9884, 0.8989, 0.7743, 0.6373, 0.5103, 0.4031, 0.316, 0.2451, 0.1857, 0.1339,
        0.08873, 0.05311, 0.02922, 0.01528, 0.007795, 0.003935, 0.001978),
    "Wm": (  # Table B.9
        0.01584, 0.0251, 0.03976, 0.06293, 0.09941, 0.1563, 0.243, 0.3684, 0.5304, 0.7003,
        0.8329, 0.9071, 0.9342, 0.9319, 0.9101, 0.8721, 0.8184, 0.7498, 0.6692, 0.5819,
        0.4941, 0.4114, 0.3375, 0.2738, 0.2203, 0.176, 0.1396, 0.1093, 0.08336, 0.06036,
        0.04013, 0.02407, 0.01326, 0.006937, 0.003541, 0.001788, 0.000899),
}
#: ISO 8041-1:2017 Table 4 tolerance transition frequencies ft1..ft4, Hz.
TRANSITIONS = {"Wb": (10 ** -0.6, 10 ** -0.2, 10 ** 1.8, 10 ** 2.2),
               "Wd": (10 ** -0.6, 10 ** -0.2, 10 ** 1.8, 10 ** 2.2),
               "Wk": (10 ** -0.6, 10 ** -0.2, 10 ** 1.8, 10 ** 2.2),
               "Wm": (10 ** -0.3, 10 ** 0.1, 10 ** 1.8, 10 ** 2.2)}


def _rows():
    return [(name, int(n), v) for name, vals in ANNEX_B.items()
            for n, v in zip(N_BANDS, vals)]


@pytest.mark.parametrize("name, n, printed", _rows())
def test_weighting_equals_iso8041_annex_b_design_goal(name, n, printed):
    # four significant figures: half a unit of the fourth (x 1.001 for the float compare)
    tol = 0.5 * 10.0 ** (np.floor(np.log10(printed)) - 3)
    h = abs(a.weighting_response(name, 10.0 ** (n / 10.0)))
    assert h == pytest.approx(printed, abs=tol * 1.001)


def _table5_limits(name, f):
    """(upper, lower) relative tolerance of ISO 8041-1 Table 5 at frequencies f."""
    ft1, ft2, ft3, ft4 = TRANSITIONS[name]
    up = np.full(f.shape, 0.26)
    lo = np.where((f <= ft1) | (f >= ft4), 1.0, 0.21)
    mid = (f >= ft2) & (f <= ft3)
    up[mid], lo[mid] = 0.12, 0.11
    return up, lo


@pytest.mark.parametrize("fs", [1000.0, 2000.0])
@pytest.mark.parametrize("name", sorted(ANNEX_B))
def test_digital_weighting_within_iso8041_table5_tolerances(name, fs):
    f = 10.0 ** (N_BANDS / 10.0)
    f = f[f < 0.45 * fs]
    goal = np.asarray(ANNEX_B[name])[:f.size]
    _, h = signal.sosfreqz(a.weighting_sos(name, fs), worN=f, fs=fs)
    ratio = np.abs(h) / goal
    up, lo = _table5_limits(name, f)
    assert np.all(ratio <= 1.0 + up), (f[ratio > 1 + up], ratio[ratio > 1 + up])
    assert np.all(ratio >= 1.0 - lo), (f[ratio < 1 - lo], ratio[ratio < 1 - lo])
    # in the pass band (ft2..ft3) the pre-warped filter is much closer than Table 5 asks
    mid = (f >= TRANSITIONS[name][1]) & (f <= TRANSITIONS[name][2])
    assert np.max(np.abs(ratio[mid] - 1.0)) < 0.02
