"""Metrics against closed forms of a sine, a step and an impulse."""

import numpy as np
import pytest

from railvib_ros.analysis import metrics


FS = 1000.0  # Hz


def sine(amplitude=2e-3, f=10.0, duration=4.0, phase=0.3):
    t = np.arange(int(duration * FS)) / FS
    return t, amplitude * np.sin(2 * np.pi * f * t + phase)


def test_ppv_of_sine_is_amplitude():
    # a 10 Hz sine at 1 kHz is sampled within (2π·10/1000)²/8 = 5e-4 of its crest
    _, v = sine()
    assert metrics.peak_particle_velocity(v) == pytest.approx(2e-3, rel=5e-4)
    assert metrics.peak_particle_velocity(-v) == pytest.approx(2e-3, rel=5e-4)


def test_rms_of_sine_over_whole_periods_is_amplitude_over_root_two():
    # 4 s = 40 whole periods: the discrete mean of sin² is exactly 1/2
    _, v = sine()
    assert metrics.rms_velocity(v, FS) == pytest.approx(2e-3 / np.sqrt(2), rel=1e-12)


def test_rms_over_passage_time_spreads_energy():
    # the same energy averaged over twice the record: rms drops by √2
    _, v = sine()
    assert metrics.rms_velocity(v, FS, averaging_time=8.0) == pytest.approx(
        2e-3 / 2.0, rel=1e-12)


def test_running_rms_of_sine_reaches_amplitude_over_root_two_after_one_window():
    # a 1 s window holds 10 whole periods: the running mean square is exactly A²/2 from
    # the first full window on
    _, v = sine()
    r = metrics.running_rms(v, FS, window=1.0)
    np.testing.assert_allclose(r[1000:], 2e-3 / np.sqrt(2), rtol=1e-9)
    assert metrics.max_running_rms(v, FS) == pytest.approx(2e-3 / np.sqrt(2), rel=1e-9)
    # before a full window, zeros before the start lower it (causal meter)
    assert r[499] < r[999]


def test_running_rms_of_short_burst_is_energy_over_window():
    # a 0.1 s burst of constant 1 mm/s: max 1 s running mean square = 1e-6 · 0.1 / 1
    v = np.zeros(3000)
    v[1000:1100] = 1e-3
    assert metrics.max_running_rms(v, FS) == pytest.approx(np.sqrt(1e-7), rel=1e-12)


def test_vdv_of_sine_matches_closed_form():
    # v = A sin ωt → a = Aω cos ωt, ∫ a⁴ dt over whole periods = (Aω)⁴·3/8·T.
    # The spectral derivative is exact inside; the ends of the record (phase 0.3: the
    # derivative of the periodic extension jumps) ring over a few samples, < 1e-3 of 4 s.
    a_v, f, dur = 2e-3, 10.0, 4.0
    _, v = sine(a_v, f, dur)
    w = 2 * np.pi * f
    expected = ((a_v * w) ** 4 * 3.0 / 8.0 * dur) ** 0.25
    assert metrics.vibration_dose_value(v, FS) == pytest.approx(expected, rel=2e-3)


def test_vdv_scales_with_fourth_root_of_duration():
    _, v1 = sine(duration=2.0)
    _, v2 = sine(duration=32.0)
    ratio = metrics.vibration_dose_value(v2, FS) / metrics.vibration_dose_value(v1, FS)
    assert ratio == pytest.approx(16.0 ** 0.25, rel=1e-3)


def test_vectorised_over_receivers():
    _, v = sine()
    rec = np.column_stack([v, 2 * v, np.zeros_like(v)])
    m = metrics.vibration_metrics(rec, FS, averaging_time=4.0)
    for field in m:
        assert field.shape == (3,)
    assert m.rms_velocity[1] == pytest.approx(2 * m.rms_velocity[0], rel=1e-12)
    assert m.peak_particle_velocity[2] == 0.0
    assert m.max_level[2] == -np.inf
    # 20 lg(√2e-3 / 1e-9) dB
    assert m.max_level[0] == pytest.approx(20 * np.log10(2e-3 / np.sqrt(2) / 1e-9), abs=1e-6)


def test_level_of_reference_is_zero_db():
    assert metrics.velocity_level(1e-9) == pytest.approx(0.0, abs=1e-12)
    assert metrics.velocity_level(1e-6) == pytest.approx(60.0, abs=1e-9)


@pytest.mark.parametrize("bad", [np.array([0.0, np.nan, 1.0]), np.array([]),
                                 np.zeros((2, 2, 2))])
def test_bad_records_are_rejected(bad):
    with pytest.raises(ValueError, match="v must"):
        metrics.peak_particle_velocity(bad)


def test_bad_rates_are_rejected():
    with pytest.raises(ValueError, match="fs"):
        metrics.rms_velocity(np.ones(10), 0.0)
    with pytest.raises(ValueError, match="window"):
        metrics.running_rms(np.ones(10), FS, window=-1.0)
