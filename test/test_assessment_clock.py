"""DIN 4150-2 Takte on the site clock and the day/night periods, by hand.

Takt k is [30 k, 30 k + 30) s of the site clock (the ROS stamps: seconds since the epoch,
UTC); the day runs 06:00-22:00 and the night 22:00-06:00 local time (DIN 4150-2 6.4), local
= UTC + ``utc_offset`` h. Every expected value below is built into the input by hand: a
KB_F series that is flat except for marked samples, so the Takt maxima and the period sums
are known without running the code under test. Also: Wd (not Wb) for horizontal components
(BS 6472-1:2008), against the closed form of a sine.
"""

import datetime
import types

import numpy as np
import pytest

from railvib_ros import analysis as a  # the public names of all the standards
from railvib_ros.config import ConfigError, load_scenario

UTC = datetime.timezone.utc
# 2026-12-17 22:00:00 UTC and 06:00:00 UTC, s since the epoch (datetime, not the code)
T22 = datetime.datetime(2026, 12, 17, 22, 0, 0, tzinfo=UTC).timestamp()
T06 = datetime.datetime(2026, 12, 17, 6, 0, 0, tzinfo=UTC).timestamp()
FS = 10.0


def _series():
    """KB_F (900, 2) at 10 Hz from 21:59:15 UTC: Takte A..D, each maximum set by hand.

    Takt A [21:59:00, 21:59:30) holds samples 0-149, B [21:59:30, 22:00:00) 150-449,
    C [22:00:00, 22:00:30) 450-749, D [22:00:30, 22:01:00) 750-899 (a partial Takt at each
    end). The samples on either side of each boundary carry the maxima, so a Takt boundary
    off by one sample changes the result. Channel 1 is twice channel 0.
    """
    kbf = np.full(900, 0.05)
    kbf[149] = 0.8           # last sample of A (21:59:29.9)
    kbf[150] = 0.3           # first of B, exactly on 21:59:30
    kbf[449] = 0.5           # last of B (21:59:59.9)
    kbf[450] = 0.7           # first of C, exactly on 22:00:00
    kbf[899] = 0.2           # last sample, in D
    return T22 - 45.0, np.column_stack([kbf, 2 * kbf])


def test_takte_on_the_site_clock_across_a_takt_boundary_and_22h():
    t0, kbf = _series()
    numbers, maxima = a.clock_takt_maxima(kbf, FS, t0)
    k_a = int((T22 - 60.0) // 30.0)                  # Takt A's number: 21:59:00 / 30 s
    assert numbers.tolist() == [k_a, k_a + 1, k_a + 2, k_a + 3]
    np.testing.assert_array_equal(maxima[:, 0], [0.8, 0.5, 0.7, 0.2])
    np.testing.assert_array_equal(maxima[:, 1], [1.6, 1.0, 1.4, 0.4])
    assert a.takt_numbers(900, FS, t0).tolist() == numbers.tolist()
    # without a clock the Takte start at the first sample: [0, 300), [300, 600), [600, 900)
    _, from_start = a.clock_takt_maxima(kbf, FS, 0.0)
    np.testing.assert_array_equal(from_start[:, 0], [0.8, 0.7, 0.2])


def test_day_and_night_periods_by_the_stamps_time_of_day():
    assert a.assessment_period(T22 - 1e-3) == "day"
    assert a.assessment_period(T22) == "night"
    assert a.assessment_period(T06 - 1e-3) == "night"
    assert a.assessment_period(T06) == "day"
    # UTC+1 (CET): 22:00 local is 21:00 UTC
    assert a.assessment_period(T22 - 3600.0, utc_offset=1.0) == "night"
    assert a.assessment_period(T22 - 3600.0 - 1e-3, utc_offset=1.0) == "day"
    assert a.period_start(T22 + 44.9) == T22
    assert a.period_start(T22 - 1.0) == T06
    assert a.period_start(T06 - 1.0) == T06 - 8 * 3600.0      # 22:00 the evening before
    # UTC-5:30: 22:00 UTC is 16:30 local, a day that began at 06:00 local = 11:30 UTC
    assert a.period_start(T22, utc_offset=-5.5) == T22 - 10.5 * 3600.0
    assert a.assessment_period(T22, utc_offset=-5.5) == "day"
    with pytest.raises(ValueError, match="quarter hours"):
        a.assessment_period(T22, utc_offset=0.3)
    with pytest.raises(ValueError, match="utc_offset"):
        a.assessment_period(T22, utc_offset=15.0)


def test_site_takte_roll_over_at_22h_and_merge_shared_takte():
    t0, kbf = _series()
    numbers, maxima = a.clock_takt_maxima(kbf, FS, t0)
    site = a.SiteTakte(2)
    # the two day Takte first: day period from 06:00, T_r = 16 h
    assert site.add(numbers[:2], maxima[:2], vdv=[0.5, 1.0]) == 0
    assert (site.period, site.period_start, site.n_takte) == ("day", T06, 2)
    # KB_FTm = sqrt((0.8² + 0.5²)/2); KB_FTr = sqrt(30 s · (0.8² + 0.5²) / 16 h)
    np.testing.assert_allclose(site.kb_ftm, np.sqrt([0.89 / 2, 4 * 0.89 / 2]), rtol=1e-12)
    np.testing.assert_allclose(site.kb_ftr, np.sqrt([30 * 0.89 / 57600, 30 * 3.56 / 57600]),
                               rtol=1e-12)
    np.testing.assert_allclose(site.vdv, [0.5, 1.0], rtol=1e-12)
    # a Takte of 22:00 onwards: a new period, the night (T_r = 8 h); the day's sums are gone
    assert site.add(numbers[2:], maxima[2:], vdv=[1.0, 2.0]) == 0
    assert (site.period, site.period_start, site.n_takte) == ("night", T22, 2)
    # channel 0: 0.7 and 0.2 (> 0.1, both count): sqrt((0.49 + 0.04)/2)
    np.testing.assert_allclose(site.kb_ftm, np.sqrt([0.53 / 2, 4 * 0.53 / 2]), rtol=1e-12)
    np.testing.assert_allclose(site.kb_ftr, np.sqrt([30 * 0.53 / 28800, 30 * 2.12 / 28800]),
                               rtol=1e-12)
    np.testing.assert_allclose(site.vdv, [1.0, 2.0], rtol=1e-12)
    # a second pass-by in Takt D: one Takt, the larger maximum (0.9 > 0.2 on channel 0,
    # 0.3 < 0.4 on channel 1); its VDV adds by the fourth-power sum (ISO 2631-1 eq. 11)
    assert site.add(numbers[3:], [[0.9, 0.3]], vdv=[1.0, 0.0]) == 0
    assert site.n_takte == 2
    np.testing.assert_array_equal(site.kb_fti, [[0.7, 1.4], [0.9, 0.4]])
    np.testing.assert_allclose(site.vdv, [2.0 ** 0.25, 2.0], rtol=1e-12)
    # a late Takt of the day that has ended is not counted
    assert site.add(numbers[:1], maxima[:1]) == 1
    assert site.n_takte == 2
    # KB_FTi < 0.1 count as zero in KB_FTm and KB_FTr, but the Takt counts in N (exactly
    # 0.1 counts: test_assessment_din4150_2)
    quiet = a.SiteTakte(1)
    quiet.add([int(T22 // 30)], [[0.09]])
    quiet.add([int(T22 // 30) + 1], [[0.4]])
    np.testing.assert_allclose(quiet.kb_ftm, [np.sqrt(0.16 / 2)], rtol=1e-12)


def test_takt_maxima_of_a_velocity_on_the_site_clock_equal_masks_of_kb_f():
    """takt_maxima(t0=...) against KB_F sliced by its samples' times (a second route)."""
    fs = 1000.0
    t = np.arange(int(75 * fs)) / fs
    v = 1e-3 * np.sin(2 * np.pi * 8.0 * t) * np.exp(-((t - 40.0) / 15.0) ** 2)
    t0 = T22 - 40.0123                     # boundaries between samples: no ties
    got = a.takt_maxima(v, fs, t0=t0)
    kbf = a.kb_f(v, fs)
    k = np.floor((t0 + t) / 30.0)          # the Takt of each sample's clock time
    want = [kbf[k == kk].max() for kk in np.unique(k)]
    np.testing.assert_allclose(got, want, rtol=0, atol=0)
    assert len(got) == 4                   # 21:59:19.99 to 22:00:34.99: four Takte


def _spec(**kw):
    return load_scenario(None, {f"assessment.{k}": v for k, v in kw.items()}).assessment


def test_period_clock_takes_the_guide_values_of_the_stamps_period():
    """assessment.period = clock: residential, rail: day A_o 3, night A_o 0.6 (Table 1)."""
    fs = 1000.0
    t = np.arange(int(4 * fs)) / fs
    v = 1e-4 * np.sin(2 * np.pi * 10.0 * t)
    spec = _spec(period="clock")
    night = a.evaluate(v[:, None], fs, spec, t0=T22 + 600.0)
    day = a.evaluate(v[:, None], fs, spec, t0=T22 - 600.0)
    offline = a.evaluate(v[:, None], fs, spec)                 # no stamps: by day
    assert (night.a_u, night.a_o) == (0.1, 0.6)
    assert (day.a_u, day.a_o) == (0.15, 3.0)
    assert (offline.a_u, offline.a_o) == (0.15, 3.0)
    # CET: 22:00 local is 21:00 UTC, so 21:30 UTC is night there
    cet = a.evaluate(v[:, None], fs, _spec(period="clock", utc_offset=1.0),
                     t0=T22 - 1800.0)
    assert cet.a_o == 0.6
    assert a.judged_period(types.SimpleNamespace(period="night")) == "night"
    with pytest.raises(ConfigError, match="utc_offset"):
        _spec(utc_offset=0.3)
    with pytest.raises(ConfigError, match="period"):
        _spec(period="evening")
    with pytest.raises(ValueError, match="t0"):
        a.clock_takt_maxima(np.ones(10), fs, float("nan"))


def test_horizontal_components_are_wd_weighted_vertical_wb():
    """BS 6472-1: VDV of x, y with Wd, of z with Wb; closed form of a sine.

    A sine of velocity amplitude V at f has acceleration amplitude A = 2π f V; weighted by
    |H(f)| (the analogue response, whose digital realisation is tested against ISO 2631-1
    Table 3 in test_assessment) its VDV over T whole periods is |H| A (3T/8)^(1/4). 1 %:
    the filter's start transient at 8 Hz over 20 s.
    """
    fs, f, amp, dur = 1000.0, 8.0, 1e-3, 20.0
    t = np.arange(int(dur * fs)) / fs
    s = amp * np.sin(2 * np.pi * f * t)
    v3 = np.stack([s, s, s], axis=-1)[:, None, :]            # one receiver, x y z alike
    ce = a.evaluate_components(v3, fs, _spec(), ("x", "y", "z"))
    acc = 2 * np.pi * f * amp
    for c, w in (("x", "Wd"), ("y", "Wd"), ("z", "Wb")):
        want = abs(a.weighting_response(w, f)) * acc * (3 * dur / 8) ** 0.25
        assert ce.per_component[c].assessment.vdv_b[0] == pytest.approx(want, rel=1e-2), c
    # KB is direction-independent: the same on every component
    kb = [ce.per_component[c].assessment.kb_fmax[0] for c in "xyz"]
    assert kb[0] == kb[1] == kb[2]
    # the receiver's VDV is the largest over the axes (Wb at 8 Hz > Wd at 8 Hz)
    assert abs(a.weighting_response("Wb", f)) > abs(a.weighting_response("Wd", f))
    assert ce.max.assessment.vdv_b[0] == ce.per_component["z"].assessment.vdv_b[0]
    assert a.component_weighting("z") == "Wb" and a.component_weighting("x") == "Wd"
