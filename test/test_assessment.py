"""Assessment metrics against printed weighting factors, closed forms and a second route.

Sources we did not write:

* ISO 2631-1:1997 Table 3 (the Wk and Wd weighting factors at the one-third octave centres,
  the values ISO 8041 reproduces), as transcribed in laghbani/Road-Condition-Analysis-Tool-V2
  (iso_weighting.py, ``WK_TABLE``); printed to three significant figures.
* DIN 4150-3:2016 Table 1 (guideline velocities) and DIN 4150-2:1999 Table 1 (guide values),
  cross-checked with Metra's summary (backup.mmf.de/vm-doc/anhaltswerte.htm).
* NOT available to us: DIN 45669-1's table of test indications (KB_F / KB_Fmax for sinusoids
  and bursts) and ISO 8041-1's tolerance tables and its Wb table. In their place the KB meter
  is tested against closed forms of its definition (steady sine, ripple, burst onset), and Wb,
  Wm, KB against the defining magnitude formulas coded here factor by factor, labelled
  "closed form of the definition".
"""

import numpy as np
import pytest
from scipy import signal

from railvib_ros import analysis as a  # the public names of all the standards
from railvib_ros.analysis import metrics

FS = 1000.0  # Hz

# ISO 2631-1:1997 Table 3 (×1e-3 in the standard): nominal band centre (Hz), Wk, Wd.
ISO2631_TABLE3 = [
    (0.10, 0.0312, 0.0624), (0.125, 0.0493, 0.0987), (0.16, 0.0776, 0.155),
    (0.20, 0.121, 0.242), (0.25, 0.183, 0.368), (0.315, 0.264, 0.533), (0.40, 0.350, 0.710),
    (0.50, 0.419, 0.854), (0.63, 0.459, 0.944), (0.80, 0.477, 0.991), (1.00, 0.482, 1.011),
    (1.25, 0.485, 1.007), (1.60, 0.493, 0.971), (2.00, 0.531, 0.891), (2.50, 0.633, 0.773),
    (3.15, 0.807, 0.640), (4.00, 0.965, 0.514), (5.00, 1.039, 0.408), (6.30, 1.054, 0.323),
    (8.00, 1.037, 0.255), (10.0, 0.988, 0.202), (12.5, 0.899, 0.160), (16.0, 0.774, 0.127),
    (20.0, 0.637, 0.100), (25.0, 0.510, 0.0796), (31.5, 0.403, 0.0630),
    (40.0, 0.316, 0.0496), (50.0, 0.245, 0.0387), (63.0, 0.186, 0.0295),
    (80.0, 0.134, 0.0213),
]
TABLE_ROWS = [(w, row[0], row[k]) for row in ISO2631_TABLE3
              for w, k in (("Wk", 1), ("Wd", 2))]


def exact_centre(nominal):
    """Exact base-10 one-third octave centre 10^(n/10) Hz of a nominal frequency."""
    return 10.0 ** (np.round(10.0 * np.log10(nominal)) / 10.0)


@pytest.mark.parametrize("name, f_nominal, printed", TABLE_ROWS)
def test_iso2631_table3_weighting_factors(name, f_nominal, printed):
    # the factors are printed to three significant figures, computed at the exact centres:
    # the tolerance is half a unit of the third figure (the standard's rounding)
    tol = 0.5 * 10.0 ** (np.floor(np.log10(printed)) - 2)
    h = abs(a.weighting_response(name, exact_centre(f_nominal)))
    assert h == pytest.approx(printed, abs=tol * 1.001)


def _quad(f, fc, q):
    """|1/(1 + i(f/fc)/q - (f/fc)²)| of a second-order factor."""
    r = f / fc
    return 1.0 / np.sqrt((1 - r * r) ** 2 + (r / q) ** 2)


def w_closed_form(name, f):
    """|H| of an ISO 8041-1 weighting from its defining real-frequency formulas."""
    p = a.ISO8041_PARAMETERS[name]
    q1 = 1 / np.sqrt(2)
    hh = (f / p["f1"]) ** 2 * _quad(f, p["f1"], q1)        # s²/(s² + ω1 s/Q1 + ω1²)
    hl = _quad(f, p["f2"], q1)
    ht = np.sqrt(1 + (f / p["f3"]) ** 2) * _quad(f, p["f4"], p["q4"])
    hs = 1.0
    if p["f5"] is not None:
        # |s² + ω5 s/Q5 + ω5²| / |s² + ω6 s/Q6 + ω6²|
        hs = ((p["f5"] / p["f6"]) ** 2 * _quad(f, p["f6"], p["q6"])
              / _quad(f, p["f5"], p["q5"]))
    return p["k"] * hh * hl * ht * hs


FREQS = np.array([0.5, 1.0, 2.0, 4.0, 8.0, 16.0, 31.5, 63.0, 125.0, 250.0])


@pytest.mark.parametrize("name", ["Wb", "Wk", "Wd", "Wm"])
def test_w_weightings_match_closed_form_of_definition(name):
    # closed form of the definition (no printed table for Wb, Wm available): the zpk route
    # and the magnitude formula share nothing but the parameters; rounding only
    np.testing.assert_allclose(abs(a.weighting_response(name, FREQS)),
                               w_closed_form(name, FREQS), rtol=1e-10)


def test_wb_mid_band_and_low_frequency_values():
    # BS 6841 writes the same Wb with K = 0.4 and the step normalised at DC: at 1 Hz the
    # weighting is ~0.4·(band limiting and transition ≈ 1) and the peak (~8 Hz) ~1.02
    assert abs(a.weighting_response("Wb", 8.0)) == pytest.approx(1.025, abs=0.01)
    assert abs(a.weighting_response("Wb", 0.8)) == pytest.approx(0.4, abs=0.03)


@pytest.mark.parametrize("name, edges", [("KB", (1.0, 80.0)), ("KB_rail", (4.0, 315.0))])
def test_kb_matches_closed_form_of_definition(name, edges):
    # DIN 45669-1: |H_KB| = 1/sqrt(1 + (5.6/f)²), times the second-order Butterworth band
    # limitation with corners at 0.8 fu and fo / 0.8 (5.2.3.2; test_assessment_din45669):
    # (f/fu')²/sqrt(1 + (f/fu')⁴) · 1/sqrt(1 + (f/fo')⁴)
    fu, fo = 0.8 * edges[0], edges[1] / 0.8
    f = FREQS
    expected = (1 / np.sqrt(1 + (5.6 / f) ** 2) * (f / fu) ** 2 / np.sqrt(1 + (f / fu) ** 4)
                / np.sqrt(1 + (f / fo) ** 4))
    np.testing.assert_allclose(abs(a.weighting_response(name, f)), expected, rtol=1e-10)


def _sine(f, amplitude=1e-3, duration=10.0, fs=FS):
    t = np.arange(int(round(duration * fs))) / fs
    return amplitude * np.sin(2 * np.pi * f * t)


@pytest.mark.parametrize("f", [4.0, 8.0, 16.0, 31.5, 63.0])
def test_kb_f_of_steady_sine_closed_form(f):
    # closed form: a 1 mm/s sine gives KB of amplitude Â = |H_KB(f)|; in steady state the
    # mean of KB_F² over whole periods of the 2f ripple is Â²/2 (KB = Â/√2), and the F
    # weighting leaves a 2f ripple: max KB_F = Â/√2·sqrt(1 + 1/sqrt(1 + (4π f τ)²)).
    # The IIR filter at 1 kHz (bilinear, pre-warped at each corner) departs from the analogue
    # response by up to 0.46 % between the corners (at 63 Hz; 1e-4 at 1-16 Hz): tolerance
    # 0.6 % for it; the exact (fft) route is held to 1e-3 (the ripple's sampling).
    v = _sine(f)
    h = abs(a.weighting_response("KB", f))
    ripple = np.sqrt(1 + 1 / np.sqrt(1 + (4 * np.pi * f * a.TAU_F) ** 2))
    n_half = int(round(FS / (2 * f) * np.floor(4 * f)))   # whole ripple periods, last ~4 s
    for method, tol in (("iir", 6e-3), ("fft", 1e-3)):
        steady = a.kb_f(v, FS, method=method)[-n_half:]
        assert np.sqrt(np.mean(steady ** 2)) == pytest.approx(h / np.sqrt(2), rel=tol)
        assert np.max(steady) == pytest.approx(h / np.sqrt(2) * ripple, rel=tol)
    assert a.kb_fmax(v, FS) == pytest.approx(h / np.sqrt(2) * ripple, rel=6e-3)


@pytest.mark.parametrize("duration", [0.05, 0.125, 0.5])
def test_kb_fmax_of_burst_closed_form(duration):
    # closed form of the F weighting from rest: a burst of KB amplitude Â and length T_b
    # gives KB_F² = Â²/2 (1 - e^{-T_b/τ}) at its end, plus a ripple term of relative size
    # 1/sqrt(1 + (4π f τ)²) = 0.4 % at 63 Hz; the KB filter's own onset (its 5.6 Hz
    # high-pass) adds < 1 % for bursts of >= 3 cycles. Tolerance 2 % (amplitude).
    f = 63.0
    n_b = int(round(duration * FS))
    v = np.zeros(int(2 * FS))
    v[200:200 + n_b] = _sine(f, duration=duration)
    h = abs(a.weighting_response("KB", f))
    expected = h / np.sqrt(2) * np.sqrt(1 - np.exp(-duration / a.TAU_F))
    assert a.kb_fmax(v, FS) == pytest.approx(expected, rel=0.02)


def test_takt_maxima_and_kb_ftm():
    # three 30 s Takte with KB amplitudes chosen so the maxima are known: Takt 1 a steady
    # 16 Hz sine that stops 2 s before its end (KB_F² then decays as e^{-t/τ}: e^{-8} of the
    # amplitude is left at the boundary), Takt 2 silence, Takt 3 twice the amplitude
    fs = 500.0
    t = np.arange(int(90 * fs)) / fs
    amp = np.where(t < 28, 1.0, np.where(t < 60, 0.0, 2.0)) * 1e-3
    v = amp * np.sin(2 * np.pi * 16 * t)
    fti = a.takt_maxima(v, fs)
    assert fti.shape == (3,)
    h = abs(a.weighting_response("KB", 16.0))
    ripple = np.sqrt(1 + 1 / np.sqrt(1 + (4 * np.pi * 16 * a.TAU_F) ** 2))
    peak = h / np.sqrt(2) * ripple
    # 3e-3: the IIR filter at 16 Hz (1.4e-4) and the 2f ripple's sampling at 500 Hz
    np.testing.assert_allclose(fti, [peak, 0.0, 2 * peak], rtol=3e-3, atol=1e-3 * peak)
    # DIN 4150-2 KB_FTm = sqrt(Σ KB_FTi² / N), KB_FTi < 0.1 as 0
    assert a.kb_ftm([0.3, 0.4, 0.05]) == pytest.approx(np.sqrt((0.09 + 0.16) / 3))
    assert a.kb_ftm([0.3, 0.4, 0.05], zero_below=0.0) == pytest.approx(
        np.sqrt((0.09 + 0.16 + 0.0025) / 3))


def test_kb_ftr_energy_over_the_assessment_period():
    # 100 trains at night, each covering 1 Takt at KB_FTm 0.2: T_e = 3000 s of 8 h
    night = [a.exposure([0.2], count=100)]
    assert night[0].exposure_time == 3000.0
    assert a.kb_ftr(night, "night") == pytest.approx(0.2 * np.sqrt(3000 / 28800))
    # by day the same exposure spreads over 16 h; in the rest periods it counts twice
    assert a.kb_ftr(night, "day") == pytest.approx(0.2 * np.sqrt(3000 / 57600))
    rest = [a.Exposure(0.2, 3000.0, True)]
    assert a.kb_ftr(rest, "day") == pytest.approx(0.2 * np.sqrt(6000 / 57600))


def test_din4150_2_guide_values_and_verdict():
    # DIN 4150-2 Table 1, row 4 (residential): day 0.15 / 3 / 0.07, night 0.1 / 0.2 / 0.05;
    # surface railways: A_o = 0.6 at night (6.5.3.4)
    assert a.guide_values(4, "day", "general") == (0.15, 3.0, 0.07)
    assert a.guide_values("residential", "night", "general") == (0.1, 0.2, 0.05)
    assert a.guide_values(4, "night", "rail").a_o == 0.6
    assert a.guide_values(4, "day", "light_rail").a_u == pytest.approx(0.225)
    assert a.din4150_2_verdict(0.1, None, 4, "day").rule == "KB_Fmax<=A_u"
    assert not a.din4150_2_verdict(3.5, None, 4, "day").met
    v = a.din4150_2_verdict(0.5, 0.08, 4, "day")
    assert (v.met, v.rule) == (False, "KB_FTr>A_r")
    assert a.din4150_2_verdict(0.5, 0.06, 4, "day").met
    assert {a.din4150_2_verdict(x, 0.06, 4, "day").status for x in (0.1, 0.5, 3.5)} == {a.RATED}
    # A_u < KB_Fmax <= A_o decides on KB_FTr: without it the verdict cannot be given, which
    # is a NotRatable (a ValueError), not some other error
    with pytest.raises(a.NotRatable):
        a.din4150_2_verdict(0.5, None, 4, "day")
    assert issubclass(a.NotRatable, ValueError)
    with pytest.raises(ValueError) as bad:
        a.din4150_2_verdict(0.5, None, 9, "day")
    assert not isinstance(bad.value, a.NotRatable)


def _sine_10hz(seconds=8.0):
    # 1.5 mm/s at 10 Hz: KB_Fmax = |H_KB(10)|·1.5/√2 times the F ripple = 0.95 (the closed
    # form is tested in test_evaluate_components_kb_is_the_max_of_the_single_channel_kb):
    # between A_u = 0.15 and A_o = 3 (residential, day), where KB_FTr decides
    t = np.arange(int(seconds * FS)) / FS
    return 1.5e-3 * np.sin(2 * np.pi * 10 * t)[:, None]


@pytest.mark.parametrize("trains, status, met, causes", [
    # every case also above the FTA criterion (category 2, frequent: 72 VdB): the 1 s rms of
    # the sine, 1.5/√2 mm/s, is 92.4 VdB re 1 µin/s
    (0, "not_rated", None, ("kb_fmax_over_alarm", "vdb_over_fta")),
    # one Takt of KB_FTi = KB_Fmax per train: KB_FTr = 0.95·sqrt(n·30 s / 16 h): 0.022 <=
    # A_r = 0.07 for one train, 0.69 > A_r for 1000
    (1, "rated", True, ("kb_fmax_over_alarm", "vdb_over_fta")),
    (1000, "rated", False, ("kb_fmax_over_alarm", "kb_ftr_over_a_r", "vdb_over_fta")),
])
def test_din4150_2_status_of_evaluate(trains, status, met, causes):
    import dataclasses
    from railvib_ros.config import load_scenario
    spec = dataclasses.replace(load_scenario(None).assessment, trains_per_period=trains)
    ev = a.evaluate(_sine_10hz(), FS, spec)
    assert 0.15 < ev.assessment.kb_fmax[0] <= 3.0
    assert ev.assessment.vdb[0] == pytest.approx(20 * np.log10(1.5e-3 / np.sqrt(2) / 2.54e-8),
                                                 abs=0.01)     # whole periods in 1 s
    assert ev.din4150_2_status == [status]
    assert ev.din4150_2_met == [met]
    assert (ev.din4150_2_reason[0] != "") == (status == a.NOT_RATED)
    if status == a.RATED:
        want = ev.assessment.kb_ftm[0] * np.sqrt(trains * 30.0 / 57600.0)
        assert ev.kb_ftr[0] == pytest.approx(want, rel=1e-12)
    else:
        assert np.isnan(ev.kb_ftr[0])
    assert ev.causes == [causes]
    assert ev.level[0] == max(a.ALARM_CAUSES[c] for c in causes) == a.WARN


def test_evaluate_not_ratable_records_and_bad_input():
    # too short, or sampled below a weighting's band: valid records that cannot be rated
    # (NotRatable, which a campaign turns into absent metrics); NaN is bad input
    from railvib_ros.config import load_scenario
    spec = load_scenario(None).assessment
    with pytest.raises(a.NotRatable, match="at least 3"):
        a.evaluate(np.zeros((2, 1)), FS, spec)
    with pytest.raises(a.NotRatable, match="too low for weighting 'KB'"):
        a.evaluate(np.zeros((100, 1)), 150.0, spec)      # KB low-pass corner 100 Hz
    with pytest.raises(ValueError) as bad:
        a.evaluate(np.full((100, 1), np.nan), FS, spec)
    assert not isinstance(bad.value, a.NotRatable)


def test_din4150_3_lines():
    # DIN 4150-3 Table 1 corners, and the linear interpolation between them (line 2 at 30 Hz:
    # 5 + (15 - 5)·20/40 = 10 mm/s)
    np.testing.assert_allclose(a.din4150_3_guideline([1, 10, 50, 100, 200], 1),
                               [20, 20, 40, 50, 50])
    np.testing.assert_allclose(a.din4150_3_guideline([1, 10, 50, 100], 3), [3, 3, 8, 10])
    assert a.din4150_3_guideline(30.0, 2) == pytest.approx(10.0)
    ok, ratio = a.din4150_3_verdict(12e-3, 30.0, 2)
    assert not ok and ratio == pytest.approx(1.2)


@pytest.mark.parametrize("f", [8.0, 20.0, 45.0, 120.0])
def test_dominant_frequency_of_damped_sine(f):
    # e^{-ζωt} sin(ω_d t): zero crossings exactly π/ω_d apart, so the zero-crossing method
    # gives f_d = f sqrt(1 - ζ²) (linear interpolation of the crossings at 1 kHz: < 0.5 %
    # at 120 Hz); the spectrum of a lightly damped sine peaks within ~ζ² of f_d
    zeta = 0.02
    fd = f * np.sqrt(1 - zeta ** 2)
    t = np.arange(int(3 * FS)) / FS
    v = np.zeros_like(t)
    m = t >= 0.5
    tt = t[m] - 0.5
    v[m] = np.exp(-zeta * 2 * np.pi * f * tt) * np.sin(2 * np.pi * fd * tt) * 1e-3
    assert a.dominant_frequency(v, FS, "zero_crossing") == pytest.approx(fd, rel=5e-3)
    assert a.dominant_frequency(v, FS, "fft") == pytest.approx(fd, rel=1e-2)


def test_ppv_components_max_over_components():
    # three components, the largest (component 1) at 20 Hz: its PPV and its frequency
    t = np.arange(int(2 * FS)) / FS
    v3 = np.column_stack([0.5e-3 * np.sin(2 * np.pi * 8 * t),
                          2e-3 * np.sin(2 * np.pi * 20 * t),
                          1e-3 * np.sin(2 * np.pi * 50 * t)])
    r = a.ppv_components(v3, FS)
    assert r.component == 1
    # the crest of a 20 Hz sine falls between samples at 1 kHz: cos(π·20/1000) = 1 - 2e-3
    assert r.ppv == pytest.approx(2e-3, rel=2.5e-3)
    assert r.frequency == pytest.approx(20.0, rel=5e-3)
    r2 = a.ppv_components(np.stack([v3, v3[:, ::-1]], axis=1), FS)   # (n_t, n_rec, 3)
    np.testing.assert_array_equal(r2.component, [1, 1])


def test_vdb_of_sine():
    # closed form: a sine of amplitude A has a 1 s rms A/√2 once a full window holds whole
    # periods: L_v = 20 lg(A/√2 / 2.54e-8 m/s)
    v = _sine(10.0, amplitude=1e-4, duration=4.0)
    assert a.vdb(v, FS) == pytest.approx(20 * np.log10(1e-4 / np.sqrt(2) / 2.54e-8),
                                         abs=1e-6)


@pytest.mark.parametrize("f", [1.0, 10.0, 63.0, 125.0, 200.0, 315.0, 400.0])
def test_vdv_of_sine_closed_form_up_to_0p4_fs(f):
    # closed form: v = A sin ωt over whole periods → ∫ a⁴ dt = (Aω)⁴·3/8·T. The discrete sum
    # of cos⁴ equals its integral unless 2f or 4f is a multiple of fs (f = fs/4 excluded).
    # Central differences read 0.90 at 125 Hz, 0.64 at 250 Hz; the spectral derivative is
    # exact: 1 % is the bound, the ends ring < 1e-3
    amp, dur = 1e-3, 4.0
    v = _sine(f, amplitude=amp, duration=dur)
    expected = ((amp * 2 * np.pi * f) ** 4 * 3 / 8 * dur) ** 0.25
    assert a.vdv(v, FS, weighting=None, input="velocity") == pytest.approx(expected,
                                                                           rel=0.01)
    assert metrics.vibration_dose_value(v, FS) == pytest.approx(expected, rel=0.01)


@pytest.mark.parametrize("f", [4.0, 16.0, 63.0])
def test_weighted_rms_of_sine_closed_form(f):
    # steady state of the exact (fft) route: the Wb-weighted acceleration of A sin ωt has
    # amplitude |Wb(f)| A ω; over whole periods after the 0.4 Hz high-pass has settled
    # (first 10 s dropped: its transient decays as e^{-2.5 t}) the rms is that / √2
    amp = 1e-3
    v = _sine(f, amplitude=amp, duration=20.0)
    aw = a.weighted(v, FS, "Wb", "velocity", "fft")[int(10 * FS):]
    expected = abs(a.weighting_response("Wb", f)) * amp * 2 * np.pi * f / np.sqrt(2)
    assert np.sqrt(np.mean(aw ** 2)) == pytest.approx(expected, rel=2e-3)


def test_exact_route_in_blocks_equals_one_transform_of_the_whole_record():
    # a record longer than one overlap-add block (150 s at 1 kHz, 2 channels, an offset and
    # a drift so that the end-to-end line matters): the exact route, by blocks, against the
    # same definition coded here with one numpy transform of the whole record zero-padded
    # far beyond the response's decay (only weighting_response is shared; it is tested
    # against ISO 2631-1 Table 3 above). Per sample 1e-5 of the peak (the blocks keep the
    # response's acausal part to 2048 samples: 6e-7 of the peak left, measured); VDV and
    # a_w, sums over the record, to 1e-7 (measured 2e-10)
    fs, n = FS, 150000
    rng = np.random.default_rng(4)
    sos = signal.butter(4, [4.0, 100.0], "bandpass", fs=fs, output="sos")
    v = signal.sosfilt(sos, rng.standard_normal((n, 2)) * 1e-4, axis=0)
    v += np.array([2e-3, -1e-3]) + np.outer(np.arange(n) / n, [1e-4, 3e-4])
    got = a.weighted(v, fs, "Wb", "velocity", "fft")
    big = 1 << 19                                  # > n + 60 s of decay at 1 kHz
    f = np.fft.rfftfreq(big, 1 / fs)
    h = a.weighting_response("Wb", f)              # acceleration weighting
    t = np.arange(n) / (n - 1)
    want = np.empty_like(v)
    for j in range(2):
        x = v[:, j]
        d = x[-1] - x[0]
        r = x - x[0] - d * t                       # zero at both ends
        spec = np.fft.rfft(r, big) * h * 2j * np.pi * f
        spec += d * fs / (n - 1) * np.fft.rfft(np.ones(n), big) * h
        want[:, j] = np.fft.irfft(spec, big)[:n]
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-5 * np.abs(want).max())
    np.testing.assert_allclose(a.vdv(v, fs, "Wb", "velocity", "fft"),
                               (np.sum(want ** 4, axis=0) / fs) ** 0.25, rtol=1e-7)
    np.testing.assert_allclose(a.weighted_rms(v, fs, "Wb", "velocity", "fft"),
                               np.sqrt(np.mean(want ** 2, axis=0)), rtol=1e-7)


def test_weighted_rms_of_a_long_sine_closed_form():
    # as test_weighted_rms_of_sine_closed_form on a record of 120 s, which the exact route
    # takes in overlap-add blocks
    amp, f = 1e-3, 16.0
    v = _sine(f, amplitude=amp, duration=120.0)
    aw = a.weighted(v, FS, "Wb", "velocity", "fft")[int(10 * FS):]
    expected = abs(a.weighting_response("Wb", f)) * amp * 2 * np.pi * f / np.sqrt(2)
    assert np.sqrt(np.mean(aw ** 2)) == pytest.approx(expected, rel=2e-3)


def _random_velocity(fs, seconds, kind, seed=11):
    rng = np.random.default_rng(seed)
    n = int(seconds * fs)
    v = rng.standard_normal(n) * 1e-4
    if kind == "rail":      # energy 4-100 Hz, like the ground response to a train
        v = signal.sosfilt(signal.butter(4, [4.0, 100.0], "bandpass", fs=fs, output="sos"), v)
    return v * signal.windows.tukey(n, 0.1)    # quiet ends: both routes start from rest


@pytest.mark.parametrize("weighting, kind, fs", [
    # rates at which the bilinear IIR route agrees with the exact analogue route within 1 %
    # (measured, Wb: the 4-100 Hz signal +1.2 % at 500 Hz, +0.26 % at 1 kHz; white noise
    # -1.9 % at 1 kHz, -0.69 % at 2 kHz, -0.20 % at 4 kHz)
    ("Wb", "rail", 1000.0), ("Wk", "rail", 1000.0), ("Wd", "rail", 1000.0),
    ("Wm", "rail", 1000.0), ("Wb", "white", 2000.0), ("Wk", "white", 2000.0),
])
def test_two_routes_agree_weighted_rms_and_vdv(weighting, kind, fs):
    # IIR/SOS in time (s folded into the filter) vs the exact analogue response applied in
    # the frequency domain to the spectral derivative: no code shared but the zpk
    v = _random_velocity(fs, 30.0, kind)
    for fun in (a.weighted_rms, a.vdv):
        iir = fun(v, fs, weighting, "velocity", method="iir")
        exact = fun(v, fs, weighting, "velocity", method="fft")
        assert iir == pytest.approx(exact, rel=0.01), fun.__name__


@pytest.mark.parametrize("rng_name, kind, fs", [
    # KB building range: 1 kHz suffices for the 4-100 Hz signal (0.04 %), white noise
    # needs 2 kHz (0.44 %); the railway range (to 315 Hz) on white noise needs 8 kHz
    ("building", "rail", 1000.0), ("building", "white", 2000.0), ("rail", "rail", 1000.0),
    ("rail", "white", 8000.0),
])
def test_two_routes_agree_kb(rng_name, kind, fs):
    v = _random_velocity(fs, 20.0, kind)
    iir = np.sqrt(np.mean(a.kb(v, fs, rng_name, "iir") ** 2))
    exact = np.sqrt(np.mean(a.kb(v, fs, rng_name, "fft") ** 2))
    assert iir == pytest.approx(exact, rel=0.01)


def test_columns_are_independent_records():
    v = np.column_stack([_sine(8.0), 2 * _sine(30.0), np.zeros(int(10 * FS))])
    both = a.assess(v, FS)
    one = a.assess(v[:, 1], FS)
    assert both.kb_fmax[1] == pytest.approx(one.kb_fmax, rel=1e-12)
    assert both.vdv_b[1] == pytest.approx(one.vdv_b, rel=1e-12)
    assert both.kb_fti.shape == (1, 3)
    assert both.ppv[2] == 0.0 and both.vdb[2] == -np.inf
    # the assessment's quantities are the single functions' (one core each)
    assert both.kb_fmax[0] == pytest.approx(a.kb_fmax(v[:, 0], FS), rel=1e-12)
    assert both.vdb[0] == pytest.approx(a.vdb(v[:, 0], FS), rel=1e-12)


def test_vdv_total_fourth_power_sum():
    # ISO 2631-1 eq. (11): 16 equal periods add up to 16^(1/4) = 2 times one
    assert a.vdv_total([0.1] * 16) == pytest.approx(0.2)


@pytest.mark.parametrize("call, match", [
    (lambda: a.kb(np.ones(100), 150.0), "fs = 150 Hz is too low .* > 2·100 Hz"),
    (lambda: a.kb(np.ones(100), 750.0, range="rail"), r"> 2·393.75 Hz"),
    (lambda: a.vdv(np.ones(100), 200.0), r"> 2·100 Hz"),
    (lambda: a.kb(np.array([]), FS), "at least"),
    (lambda: a.kb_fmax(np.array([0.0, np.nan, 1.0]), FS), "finite"),
    (lambda: a.guide_values(6), "area_category = 6 must be 1..5"),
    (lambda: a.guide_values("downtown"), "area_category = 'downtown'"),
    (lambda: a.din4150_3_guideline(10.0, 4), "building_class = 4 must be 1, 2 or 3"),
    (lambda: a.check_threshold("alarms.kb_fmax", "high"), "alarms.kb_fmax = 'high'"),
    (lambda: a.weighting_response("Wx", 1.0), "weighting = 'Wx'"),
    (lambda: a.kb(np.ones(100), FS, range="tunnel"), "range = 'tunnel'"),
    (lambda: a.dominant_frequency(np.ones(100), FS, "peak"), "method = 'peak'"),
    (lambda: a.kb_ftr([(0.1, 30.0)], "evening"), "period = 'evening'"),
])
def test_bad_input_names_what_and_range(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_bench_assessment_runs_at_toy_size(bench):
    # bench/ scripts nobody runs rot (style guide): --quick, its equality checks must pass
    assert bench("bench_assessment").main(["--quick"]) == 0


@pytest.mark.parametrize("override, message", [
    ({"assessment.area_category": 6}, r"assessment.area_category = 6 .*1..5|must be in"),
    ({"assessment.alarm_kb_fmax": "high"}, "assessment.alarm_kb_fmax"),
    ({"assessment.building_class": 0}, "assessment.building_class"),
    # DIN 45669-1: the railway range's low-pass corner at 315 / 0.8 = 393.75 Hz
    ({"assessment.kb_range": "rail", "simulation.sample_rate": 750.0,
      "analysis.band_max": 200.0, "ground.table_max_frequency": 300.0},
     r"simulation.sample_rate = 750.0 Hz must be > 787.5 Hz"),
])
def test_config_rejects_bad_assessment_parameters(override, message):
    from railvib_ros.config import ConfigError, scenario_from_parameters
    with pytest.raises(ConfigError, match=message):
        scenario_from_parameters(override)


def test_offline_assessment_files_of_a_known_record(tmp_path):
    # railvib_predict's assessment.csv and report, on a record whose answers are known: a
    # 1 mm/s, 16 Hz sine at receiver 0 (PPV 1 mm/s at 16 Hz, below the DIN 4150-3 line 2 of
    # 5 + 10·6/40 = 6.5 mm/s), silence at receiver 1
    import csv
    from types import SimpleNamespace
    from railvib_ros.config import load_scenario
    from railvib_ros.io import results
    scn = load_scenario(None)
    t = np.arange(int(8 * FS)) / FS
    v = np.column_stack([1e-3 * np.sin(2 * np.pi * 16 * t), np.zeros_like(t)])
    pred = SimpleNamespace(
        scenario=scn, fs=FS, time=t, digest=scn.digest, version="test",
        velocity={"total": v},
        receivers=SimpleNamespace(names=["near", "far"], y=np.array([8.0, 32.0])))
    ev = results.evaluate_prediction(pred)
    results.write_assessment_csv(pred, tmp_path / "assessment.csv", ev)
    md, png = results.write_assessment_report(pred, tmp_path, ev)
    rows = list(csv.DictReader(open(tmp_path / "assessment.csv")))
    assert tuple(rows[0]) == results.ASSESSMENT_COLUMNS
    near, far = rows
    assert float(near["ppv_mm_s"]) == pytest.approx(1.0, rel=2e-3)
    assert float(near["f_dom_zero_crossing_hz"]) == pytest.approx(16.0, rel=5e-3)
    assert float(near["din4150_3_line_mm_s"]) == pytest.approx(6.5, rel=5e-3)
    h = abs(a.weighting_response("KB", 16.0))
    ripple = np.sqrt(1 + 1 / np.sqrt(1 + (4 * np.pi * 16 * a.TAU_F) ** 2))
    assert float(near["kb_fmax"]) == pytest.approx(h / np.sqrt(2) * ripple, rel=3e-3)
    # KB_Fmax 0.66 > A_u = 0.15 (residential, day): WARN; silence: OK
    assert (near["level"], far["level"]) == ("WARN", "OK")
    assert far["vdb"] == "-inf" and far["din4150_2_rule"] == "KB_Fmax<=A_u"
    assert "| total | z | near |" in md.read_text()
    if results.have_matplotlib():
        assert png.exists() and png.name in md.read_text()


def test_record_starting_at_nonzero_velocity_has_no_start_impulse():
    # v = A cos ωt starts at A: its acceleration inside the record is -Aω sin ωt, bounded by
    # Aω; a step from rest would differentiate into an impulse of ~A·fs. Both routes give the
    # weighted VDV of that acceleration (16 Hz: the IIR route within 0.1 % of the analogue)
    t = np.arange(int(20 * FS)) / FS
    v = 1e-3 * np.cos(2 * np.pi * 16 * t)
    iir = a.vdv(v, FS, "Wb", "velocity", "iir")
    exact = a.vdv(v, FS, "Wb", "velocity", "fft")
    assert iir == pytest.approx(exact, rel=0.01)
    steady = (abs(a.weighting_response("Wb", 16.0)) * 1e-3 * 2 * np.pi * 16
              * (3 / 8 * 20.0) ** 0.25)           # closed form of the whole record
    assert exact == pytest.approx(steady, rel=0.02)   # 2 %: the 0.4 Hz high-pass's onset


def test_dominant_frequency_of_a_peak_that_never_crosses_zero_is_nan():
    # a half-wave cut by the record's end has no zero-crossing frequency (NaN, the analyser
    # publishes -1); assess() then takes the DIN 4150-3 line at the FFT frequency
    t = np.arange(int(4 * FS)) / FS
    v = 1e-3 + 0.2e-3 * np.sin(2 * np.pi * 20 * t)
    assert np.isnan(a.dominant_frequency(v, FS))
    r = a.assess(v, FS)
    assert r.dominant_frequency_fft == pytest.approx(20.0, rel=1e-2)
    assert r.din4150_3_line == pytest.approx(a.din4150_3_guideline(20.0, 2) * 1e-3, rel=1e-2)


def _two_receivers_xyz():
    # receiver 0: x a 2 mm/s sine at 120 Hz (the largest peak, but beyond the building
    # range's 80 Hz edge: small KB), z 1.5 mm/s at 10 Hz (the largest KB), y silent;
    # receiver 1: the same with x and z swapped
    t = np.arange(int(8 * FS)) / FS
    vx = 2e-3 * np.sin(2 * np.pi * 120 * t)
    vz = 1.5e-3 * np.sin(2 * np.pi * 10 * t)
    zero = np.zeros_like(t)
    return np.stack([np.column_stack([vx, zero, vz]), np.column_stack([vz, zero, vx])],
                    axis=1)                                        # (n_t, 2, 3)


def test_evaluate_components_ppv_and_frequency_from_the_largest_component():
    # DIN 4150-3: PPV the largest of the components, with that component's dominant
    # frequency (both methods) and the guideline there; closed forms of the sines
    from railvib_ros.config import load_scenario
    spec = load_scenario(None).assessment
    ce = a.evaluate_components(_two_receivers_xyz(), FS, spec, ("x", "y", "z"))
    assert ce.ppv_component == ["x", "z"]
    r = ce.max.assessment
    # the crest of a 120 Hz sine between samples at 1 kHz: cos(π·120/1000) = 1 - 0.071;
    # PPV within [0.92, 1] of the amplitude, and exactly the channel's own max
    assert np.all((r.ppv >= 0.92 * 2e-3) & (r.ppv <= 2e-3))
    np.testing.assert_array_equal(r.ppv, a.ppv(_two_receivers_xyz()[:, [0, 1], [0, 2]]))
    np.testing.assert_allclose(r.dominant_frequency, 120.0, rtol=5e-3)
    np.testing.assert_allclose(r.dominant_frequency_fft, 120.0, rtol=1e-2)
    # above 100 Hz the Table 1 line 2 value, 20 mm/s
    np.testing.assert_allclose(r.din4150_3_line, 20e-3, rtol=1e-12)
    np.testing.assert_array_equal(ce.ppv_components[:, 1], [0.0, 0.0])


def test_evaluate_components_flags_a_smaller_component_above_its_lower_line():
    # DIN 4150-3 Table 1 line 2 (dwellings): 5 mm/s below 10 Hz, 20 mm/s above 100 Hz. x:
    # 18 mm/s at 120 Hz (the largest PPV, 0.9 of its line); z: 6 mm/s at 5 Hz (1.2 of its
    # line). The largest PPV is within its line, the z component is not: the verdict fails.
    from railvib_ros.config import load_scenario
    spec = load_scenario(None).assessment
    t = np.arange(int(8 * FS)) / FS
    vx = 18e-3 * np.sin(2 * np.pi * 120 * t)
    vz = 6e-3 * np.sin(2 * np.pi * 5 * t)
    v3 = np.stack([vx, np.zeros_like(t), vz], axis=-1)[:, None, :]
    ce = a.evaluate_components(v3, FS, spec, ("x", "y", "z"))
    assert ce.ppv_component == ["x"]
    assert ce.per_component["x"].assessment.din4150_3_ok[0]
    assert not ce.per_component["z"].assessment.din4150_3_ok[0]
    assert not ce.max.assessment.din4150_3_ok[0]
    assert ce.max.level[0] == a.ERROR
    assert ce.over_line_components == [("z",)]
    assert ce.max.causes[0][0] == "ppv_over_din4150_3_line"
    assert "ppv_over_din4150_3_line" not in ce.per_component["x"].causes[0]
    assert "ppv_over_din4150_3_line" in ce.per_component["z"].causes[0]


def test_evaluate_components_kb_is_the_max_of_the_single_channel_kb():
    # DIN 4150-2: KB per component, the largest counts -- against kb_fmax of each channel
    # alone (the single-channel function, no component handling); here the KB maximum
    # comes from the 10 Hz component, the PPV from the 120 Hz one
    from railvib_ros.config import load_scenario
    spec = load_scenario(None).assessment
    v3 = _two_receivers_xyz()
    ce = a.evaluate_components(v3, FS, spec, ("x", "y", "z"))
    single = np.array([[a.kb_fmax(v3[:, j, c], FS, spec.kb_range) for c in range(3)]
                       for j in range(2)])
    np.testing.assert_allclose(ce.kb_fmax_components, single, rtol=1e-12)
    np.testing.assert_allclose(ce.max.assessment.kb_fmax, single.max(axis=1), rtol=1e-12)
    assert ce.kb_fmax_component == ["z", "x"]
    # closed form of the 10 Hz sine's KB_Fmax: |H_KB(10)|·1.5/√2 times the F ripple
    h = abs(a.weighting_response("KB", 10.0))
    ripple = np.sqrt(1 + 1 / np.sqrt(1 + (4 * np.pi * 10 * a.TAU_F) ** 2))
    np.testing.assert_allclose(ce.max.assessment.kb_fmax, 1.5 * h / np.sqrt(2) * ripple,
                               rtol=3e-3)
    # per Takt: the max over components of each channel's own Takt maxima
    fti = np.max([a.takt_maxima(v3[:, :, c], FS, range=spec.kb_range) for c in range(3)],
                 axis=0)
    np.testing.assert_allclose(ce.max.assessment.kb_fti, fti, rtol=1e-12)
    # verdicts on the max: KB_Fmax 0.95 > A_u 0.15 (residential, day): at least WARN, the
    # level of the worst component (no component's rule is lost in the maximum)
    levels = np.max([ce.per_component[c].level for c in "xyz"], axis=0)
    np.testing.assert_array_equal(ce.max.level, levels)
    assert all(lv >= a.WARN for lv in ce.max.level)
    assert all(c[0] == "kb_fmax_over_alarm" for c in ce.max.causes)


def test_evaluate_components_with_one_component_is_evaluate():
    from railvib_ros.config import load_scenario
    spec = load_scenario(None).assessment
    v = _two_receivers_xyz()[:, :, 2]
    ce = a.evaluate_components(v[:, :, None], FS, spec, ("z",))
    ev = a.evaluate(v, FS, spec)
    for got, want in zip(ce.max.assessment, ev.assessment):
        np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(ce.max.level, ev.level)
    assert ce.ppv_component == ce.kb_fmax_component == ["z", "z"]


@pytest.mark.parametrize("shape, comps, match", [
    ((100, 2, 3), ("x", "x", "z"), r"components = \('x', 'x', 'z'\) must be unique"),
    ((100, 2, 3), ("x", "z"), r"v3 must be \(n_t, n_rec, n_c = 2\).*got shape \(100, 2, 3\)"),
    ((100, 3), ("x", "y", "z"), r"v3 must be .*got shape \(100, 3\)"),
])
def test_evaluate_components_bad_input(shape, comps, match):
    from railvib_ros.config import load_scenario
    with pytest.raises(ValueError, match=match):
        a.evaluate_components(np.ones(shape), FS, load_scenario(None).assessment, comps)


def test_assessment_csv_rows_per_component_and_max(tmp_path):
    # railvib_predict's assessment.csv of a hand-built three-component record (answers of
    # _two_receivers_xyz): rows x, y, z per receiver, then a max row with the PPV and its
    # frequency from the 120 Hz component and KB_Fmax from the 10 Hz one
    import csv
    from types import SimpleNamespace
    from railvib_ros.config import load_scenario
    from railvib_ros.io import results
    scn = load_scenario(None)
    v3 = _two_receivers_xyz()
    t = np.arange(v3.shape[0]) / FS
    pred = SimpleNamespace(
        scenario=scn, fs=FS, time=t, digest=scn.digest, version="test",
        components=("x", "y", "z"), velocity={"total": v3[:, :, 2]},
        velocity3={"total": v3},
        receivers=SimpleNamespace(names=["r0", "r1"], y=np.array([8.0, 16.0])))
    evaluations = results.evaluate_prediction_components(pred)
    results.write_assessment_csv(pred, tmp_path / "assessment.csv", evaluations)
    rows = list(csv.DictReader(open(tmp_path / "assessment.csv")))
    assert tuple(rows[0]) == results.ASSESSMENT_COLUMNS
    assert [(r["component"], r["receiver"]) for r in rows] == [
        (c, n) for c in ("x", "y", "z", "max") for n in ("r0", "r1")]
    # the one-page report: a row per component (VDV Wd for x, y and Wb for z, BS 6472-1)
    # and the max row, with the csv's KB_Fmax; a KB_F panel per component in the PNG
    md, png = results.write_assessment_report(pred, tmp_path, evaluations)
    text = md.read_text()
    for r in rows:
        w = {"x": "Wd", "y": "Wd", "z": "Wb", "max": "max"}[r["component"]]
        line = next(t for t in text.splitlines()
                    if t.startswith(f"| total | {r['component']} | {r['receiver']} |"))
        assert f"({w}) |" in line
        assert float(line.split("|")[4]) == pytest.approx(float(r["kb_fmax"]), rel=2e-3)
    if results.have_matplotlib():
        assert png.exists() and png.name in text
    by = {(r["component"], r["receiver"]): r for r in rows}
    for j, name in enumerate(("r0", "r1")):
        mx = by["max", name]
        (ppv_c, kb_c) = ("x", "z") if j == 0 else ("z", "x")
        assert (mx["ppv_component"], mx["kb_fmax_component"]) == (ppv_c, kb_c)
        assert float(mx["f_dom_zero_crossing_hz"]) == pytest.approx(120.0, rel=5e-3)
        assert mx["ppv_mm_s"] == by[ppv_c, name]["ppv_mm_s"]
        assert mx["f_dom_fft_hz"] == by[ppv_c, name]["f_dom_fft_hz"]
        assert mx["kb_fmax"] == by[kb_c, name]["kb_fmax"]
        # each component row is the single-channel evaluation of that channel
        c = "xyz".index(kb_c)
        assert float(by[kb_c, name]["kb_fmax"]) == pytest.approx(
            a.kb_fmax(v3[:, j, c], FS, scn.assessment.kb_range), rel=1e-3)
    # the vertical-only layout: one z row per receiver, no max row
    pred_z = SimpleNamespace(**dict(vars(pred), components=("z",)))
    results.write_assessment_csv(pred_z, tmp_path / "z.csv",
                                 results.evaluate_prediction_components(pred_z))
    rows_z = list(csv.DictReader(open(tmp_path / "z.csv")))
    assert [r["component"] for r in rows_z] == ["z", "z"]
    assert rows_z == [by["z", "r0"], by["z", "r1"]]
