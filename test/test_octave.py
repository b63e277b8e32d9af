"""Tests of the IEC 61260-1 one-third octave bands and band levels (analysis.octave)."""

import numpy as np
import pytest

from railvib_ros.analysis.octave import (V_REF, band_levels, band_mean_squares,
                                         record_band_levels, third_octave_bands)
from railvib_ros.chain.coupling import record_psd

# IEC 61260-1:2014 Table E.1, nominal mid-band frequencies from 1 Hz to 250 Hz.
IEC_NOMINAL_1_250 = [1, 1.25, 1.6, 2, 2.5, 3.15, 4, 5, 6.3, 8, 10, 12.5, 16, 20, 25, 31.5,
                     40, 50, 63, 80, 100, 125, 160, 200, 250]


def test_iec_base10_mid_bands_edges_and_nominal_labels():
    b = third_octave_bands(1.0, 250.0)
    assert list(b.nominal) == pytest.approx(IEC_NOMINAL_1_250, rel=1e-12)
    x = np.arange(-30, -5)                     # 1 Hz is x = -30, 250 Hz is x = -6
    np.testing.assert_allclose(b.exact, 1000.0 * 10.0 ** (x / 10.0), rtol=1e-14)
    np.testing.assert_allclose(b.upper / b.exact, 10 ** 0.05, rtol=1e-14)
    np.testing.assert_allclose(b.exact / b.lower, 10 ** 0.05, rtol=1e-14)
    np.testing.assert_allclose(b.upper[:-1], b.lower[1:], rtol=1e-14)   # contiguous
    # nominal labels are the R10 roundings: within 1 % of the exact values
    assert np.all(np.abs(b.nominal / b.exact - 1) < 0.01)
    assert b.nominal[b.band_of(41.7)] == 40.0  # sleeper passing at 25 m/s / 0.6 m


def test_band_arguments_are_validated():
    with pytest.raises(ValueError, match="f_min"):
        third_octave_bands(0.0, 100.0)
    b = third_octave_bands(1.0, 10.0)
    with pytest.raises(ValueError, match="averaging_time"):
        band_levels(np.arange(10.0), np.ones(10), b, 0.0, 1.0)
    with pytest.raises(ValueError, match="outside"):
        b.band_of(100.0)


def test_pure_tone_gives_its_mean_square_in_its_band():
    fs, t_rec, a, f0 = 1000.0, 10.0, 1e-3, 40.0          # f0 on a DFT bin
    t = np.arange(int(fs * t_rec)) / fs
    v = a * np.sin(2 * np.pi * f0 * t)
    b = third_octave_bands(1.0, 250.0)
    freqs, s = record_psd(v, fs, "rectangular")
    lv = band_levels(freqs, s, b, t_rec, t_rec)
    expected = 10 * np.log10(a ** 2 / 2 / V_REF ** 2)   # mean square of a sine: a²/2
    k = b.band_of(f0)
    assert lv[k] == pytest.approx(expected, abs=1e-9)   # on-bin tone: no leakage
    assert np.all(np.delete(lv, k) < expected - 100.0)  # other bands: rounding only


def test_tone_burst_averaged_over_its_duration():
    # A 2 s burst in a 10 s record, averaged over 2 s, has the level of the steady tone.
    # Leakage of the rectangular burst outside the 40 Hz band (edges 35.5 / 44.7 Hz):
    # sinc² side lobes hold ≈ 2/(π² τ Δf) ≈ 2 % of the energy (τ = 2 s, Δf ≈ 4.5 Hz),
    # i.e. 0.1 dB; tolerance 0.2 dB.
    fs, t_rec, tau, a, f0 = 1000.0, 10.0, 2.0, 1e-3, 40.0
    t = np.arange(int(fs * t_rec)) / fs
    v = np.where((t >= 4.0) & (t < 4.0 + tau), a * np.sin(2 * np.pi * f0 * t), 0.0)
    b = third_octave_bands(1.0, 250.0)
    res = record_band_levels(v, fs, b, averaging_time=tau, window="rectangular")
    assert res.averaging_time == tau and res.record_time == pytest.approx(t_rec)
    assert res.level_at(f0)[0] == pytest.approx(10 * np.log10(a ** 2 / 2 / V_REF ** 2),
                                                abs=0.2)


def test_white_noise_band_levels_follow_bandwidth():
    # One-sided PSD of white noise of variance σ² is 2σ²/fs, so the band mean square is
    # 2σ²·B/fs with B = upper − lower. A band of B Hz from a T = 100 s record averages
    # ≈ B·T periodogram bins, relative std 1/sqrt(B·T): ≤ 0.13 dB for bands ≥ 50 Hz
    # (B ≥ 11.6 Hz); tolerance 0.5 dB ≈ 4σ per band, and 0.1 dB on the mean error.
    rng = np.random.default_rng(3)
    fs, t_rec, sigma = 1000.0, 100.0, 1e-4
    v = rng.normal(0.0, sigma, int(fs * t_rec))
    b = third_octave_bands(50.0, 250.0)
    res = record_band_levels(v, fs, b, averaging_time=t_rec, window="rectangular")
    expected = 10 * np.log10(2 * sigma ** 2 * (b.upper - b.lower) / fs / V_REF ** 2)
    err = res.levels[:, 0] - expected
    assert np.all(np.abs(err) < 0.5)
    assert abs(err.mean()) < 0.1


def test_parseval_band_mean_squares_add_up_to_the_time_mean_square():
    # Random signal band-limited to 1–250 Hz (inside the 1–250 Hz bands, edges
    # 0.89–282 Hz): band energies must add up to the time-domain energy. Bins are shared
    # between bands by overlap, so the sum is exact to rounding; the issue asks 0.1 dB.
    rng = np.random.default_rng(7)
    fs, n = 1000.0, 6000
    spec = rng.normal(size=n // 2 + 1) + 1j * rng.normal(size=n // 2 + 1)
    f = np.fft.rfftfreq(n, 1 / fs)
    spec[(f < 1.0) | (f > 250.0)] = 0.0
    v = np.fft.irfft(spec, n) * 1e-3
    b = third_octave_bands(1.0, 250.0)
    t_rec = n / fs
    for t_avg in (t_rec, 0.37 * t_rec):                 # any averaging time
        freqs, s = record_psd(v, fs, "rectangular")
        ms = band_mean_squares(freqs, s, b, t_avg, t_rec)
        total = ms.sum() * t_avg / t_rec
        assert 10 * np.log10(total / np.mean(v ** 2)) == pytest.approx(0.0, abs=1e-9)
        lv = band_levels(freqs, s, b, t_avg, t_rec)
        total_db = 10 * np.log10(np.sum(10 ** (lv / 10)) * V_REF ** 2 * t_avg / t_rec)
        assert total_db == pytest.approx(10 * np.log10(np.mean(v ** 2)), abs=0.1)


def test_record_band_levels_window_power_is_not_compensated():
    # Hann: mean of w² = 3/8, so a steady tone reads 10·lg(3/8) = −4.26 dB; Tukey 60 %
    # flat: 0.6 + 0.4·3/8 = 0.75 → −1.25 dB (both by hand). Tolerance 0.05 dB covers the
    # symmetric-window end effect (O(1/n)) and the tone's leakage out of its band.
    fs, n, a, f0 = 1000.0, 8000, 1e-3, 40.0
    v = a * np.sin(2 * np.pi * f0 * np.arange(n) / fs)
    b = third_octave_bands(1.0, 250.0)
    ref = 10 * np.log10(a ** 2 / 2 / V_REF ** 2)
    hann = record_band_levels(v, fs, b, n / fs, window="hann")
    tukey = record_band_levels(v, fs, b, n / fs, window="tukey", flat_fraction=0.6)
    assert hann.level_at(f0)[0] - ref == pytest.approx(10 * np.log10(3 / 8), abs=0.05)
    assert tukey.level_at(f0)[0] - ref == pytest.approx(10 * np.log10(0.75), abs=0.05)
    assert hann.flat_fraction == 0.0 and tukey.flat_fraction == 0.6
    assert tukey.windowed == "velocity"
