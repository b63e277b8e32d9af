"""Virtual instruments against things we did not write.

* responses: ``scipy.signal.freqs`` of the poles and zeros, the textbook closed form, the
  datasheets' own shunted damping and sensitivity;
* impulse responses: their DC and high-frequency limits, by hand;
* the digitiser: quantisation error rms = LSB/√12 (Widrow), clipping flagged, the FIR's
  pass-band ripple and stop-band rejection by ``scipy.signal.freqz``, a tone's alias;
* noise: band levels of synthesised site noise against the table that defined them;
* faults: each kind, on a signal whose faulted value is known by hand;
* bad input: ValueError naming the parameter, its value and the valid range.
"""

import math

import numpy as np
import pytest
from scipy import signal

from railvib_ros import instruments as ins


def _db(x):
    return 20 * np.log10(np.abs(x))


F = np.logspace(-1, 2.6, 400)  # 0.1 ... 400 Hz


@pytest.mark.parametrize("name", ["geophone_4.5hz", "geophone_10hz", "accelerometer_mems",
                                  "ideal"])
def test_response_equals_scipy_freqs_of_poles_zeros(name):
    """H(f) from our stage equals scipy.signal.freqs_zpk of the same poles, zeros and gain."""
    sensor = ins.sensor_preset(name)
    pz = sensor.poles_zeros()
    k = pz.stage_gain * pz.normalization_factor
    _, ref = signal.freqs_zpk(np.array(pz.zeros), np.array(pz.poles), k, worN=2 * np.pi * F)
    h = sensor.response(F)
    # 0.01 dB, 0.1° (the issue); both are rounding-level here
    np.testing.assert_allclose(_db(h), _db(ref), atol=0.01)
    np.testing.assert_allclose(np.angle(h, deg=True), np.angle(ref, deg=True), atol=0.1)


@pytest.mark.parametrize("name", ["geophone_4.5hz", "geophone_10hz"])
def test_geophone_response_equals_closed_form(name):
    """The PZ form of a geophone equals G_eff·s²/(s² + 2ζω₀s + ω₀²) (0.01 dB, 0.1°)."""
    g = ins.sensor_preset(name)
    s = 2j * np.pi * F
    w0 = 2 * np.pi * g.natural_frequency
    ref = g.effective_sensitivity * s ** 2 / (s ** 2 + 2 * g.effective_damping * w0 * s
                                              + w0 ** 2)
    np.testing.assert_allclose(_db(g.response(F)), _db(ref), atol=0.01)
    np.testing.assert_allclose(np.angle(g.response(F), deg=True), np.angle(ref, deg=True),
                               atol=0.1)
    # at f0 the phase is +90° (velocity in phase with the damping force) and |H| = G/(2ζ)
    h0 = g.response([g.natural_frequency])[0]
    assert abs(np.angle(h0, deg=True) - 90.0) < 0.1
    assert abs(abs(h0) - g.effective_sensitivity / (2 * g.effective_damping)) < 1e-9 * abs(h0)


def test_sm24_shunted_values_match_the_datasheet():
    """SM-24 class: with the 1000 Ω shunt the datasheet prints ζ = 0.686, 20.9 V/(m/s)."""
    g = ins.sensor_preset("geophone_10hz")
    assert abs(g.effective_damping - 0.686) < 0.005   # datasheet rounds to 3 digits
    assert abs(g.effective_sensitivity - 20.9) < 0.05
    # the 4.5 Hz set: shunt 19 517 Ω was measured to give ζ = 0.707 and 0.282 V/(cm/s)
    g45 = ins.sensor_preset("geophone_4.5hz")
    assert abs(g45.effective_damping - 0.707) < 0.005  # measured at f0 = 4.627 Hz, not 4.5
    assert abs(g45.effective_sensitivity - 28.2) < 0.05


@pytest.mark.parametrize("name", ["geophone_4.5hz", "geophone_10hz"])
def test_geophone_impulse_response_limits(name):
    """The impulse response h(t) = G_eff[δ(t) + h_r(t)]: limits derived by hand.

    High-frequency limit: H(∞) = G_eff, so h has a delta of weight G_eff at t = 0 and the
    regular part starts at h_r(0+) = −2ζω₀·G_eff (initial-value theorem on H − G_eff).
    DC limit: H(0) = 0, so ∫h dt = 0, i.e. ∫h_r dt = −G_eff.
    """
    g = ins.sensor_preset(name)
    pz = g.poles_zeros()
    k = pz.stage_gain * pz.normalization_factor
    num, den = signal.zpk2tf(np.array(pz.zeros), np.array(pz.poles), k)
    # strictly proper part of H: H − G_eff
    num_r = num - g.effective_sensitivity * den
    t = np.linspace(0, 40.0 / g.natural_frequency, 200001)
    _, hr = signal.impulse((num_r[1:], den), T=t)
    w0 = 2 * np.pi * g.natural_frequency
    assert abs(hr[0] / (-2 * g.effective_damping * w0 * g.effective_sensitivity) - 1) < 1e-6
    integral = np.trapezoid(hr, t)
    # trapezoid on 200 000 steps of a smooth decaying function: ~1e-6 relative
    assert abs(integral / -g.effective_sensitivity - 1) < 1e-4


def test_accelerometer_is_flat_in_acceleration():
    """Below the bandwidth |H|/(2πf) = sensitivity (V per m/s²): within 0.01 dB at bw/30."""
    a = ins.sensor_preset("accelerometer_mems")
    f = np.array([a.bandwidth / 30.0])
    ratio = abs(a.response(f)[0]) / (2 * np.pi * f[0] * a.sensitivity)
    # two-pole Butterworth: |L| = 1/sqrt(1 + (f/fc)^4) -> -0.00005 dB at fc/30
    assert abs(20 * math.log10(ratio)) < 0.01


@pytest.mark.parametrize("name", ["geophone_4.5hz", "geophone_10hz"])
def test_discrete_sensor_matches_analogue(name):
    """The bilinear realisation at 1 kHz: within 0.01 dB of the analogue H at 2 f0 ... 100 Hz."""
    g = ins.sensor_preset(name)
    fs = 1000.0
    f = np.linspace(2 * g.natural_frequency, 100.0, 50)
    _, hd = signal.sosfreqz(g.sos(fs), worN=f, fs=fs)
    err = _db(hd) - _db(g.response(f))
    assert np.max(np.abs(err)) < 0.01


def test_response_chain_reproduces_overall_sensitivity():
    """Stage gains multiply to the overall sensitivity (ObsPy warns above 5 %; here 1e-6)."""
    dig = ins.Digitiser(sample_rate=500.0)
    r = dig.response(ins.sensor_preset("geophone_4.5hz"), 1000.0)
    assert [type(s).__name__ for s in r.stages] == ["PolesZerosStage", "GainStage",
                                                    "FIRStage"]
    # FIR gain at the 45 Hz sensitivity frequency is 1 within its ripple (1e-5)
    assert abs(r.sensitivity / r.stage_gain_product - 1) < 1e-5
    g = ins.sensor_preset("geophone_4.5hz")
    expected = abs(g.closed_form([45.0])[0]) * dig.gain * 2 ** 23 / dig.full_scale
    assert abs(r.sensitivity / expected - 1) < 1e-5


@pytest.mark.parametrize("fs_in,fs_out", [(1000.0, 250.0), (1000.0, 500.0), (2000.0, 1000.0)])
def test_decimation_fir_ripple_and_rejection(fs_in, fs_out):
    """Pass band 0 … 0.4 fs_out: ripple ≤ 1e-3 dB; stop band ≥ 0.5 fs_out: ≥ 95 dB down."""
    q = int(fs_in / fs_out)
    h = ins.decimation_fir(fs_in, q)
    assert h.size % 2 == 1 and ((h.size - 1) // 2) % q == 0
    f_pass = np.linspace(0, ins.FIR_PASS * fs_out, 400)
    f_stop = np.linspace(ins.FIR_STOP * fs_out, fs_in / 2, 2000)
    _, hp = signal.freqz(h, worN=f_pass, fs=fs_in)
    _, hs = signal.freqz(h, worN=f_stop, fs=fs_in)
    # Kaiser design for 100 dB: δ = 1e-5 in both bands (±9e-5 dB in the pass band)
    assert np.max(np.abs(_db(hp))) < 1e-3
    assert np.max(_db(hs)) < -95.0


def test_decimation_rejects_a_tone_above_nyquist():
    """A 400 Hz tone decimated 1000 → 250 Hz (would alias to 100 Hz) is ≥ 95 dB down."""
    fs_in, n = 1000.0, 20000
    t = np.arange(n) / fs_in
    dig = ins.Digitiser(sample_rate=250.0, bits=32, full_scale=10.0)
    x = np.sin(2 * np.pi * 400.0 * t)
    y = dig.digitise(x[:, None], fs_in).counts[:, 0] / (2 ** 31 / 10.0)
    inner = y[200:-200]  # away from the ends (the FIR's start-up)
    assert 20 * np.log10(np.sqrt(np.mean(inner ** 2)) / np.sqrt(0.5)) < -95.0
    # and a 60 Hz tone (pass band) comes through with its amplitude (ripple 1e-4 dB)
    y2 = dig.digitise(np.sin(2 * np.pi * 60.0 * t)[:, None], fs_in).counts[:, 0]
    y2 = y2 / (2 ** 31 / 10.0)
    amp = np.sqrt(2 * np.mean(y2[200:-200] ** 2))
    assert abs(amp - 1.0) < 1e-4


def test_quantisation_error_rms_is_lsb_over_sqrt12():
    """For a busy signal spanning many LSBs the rounding error is uniform: rms = LSB/√12."""
    rng = np.random.default_rng(3)
    dig = ins.Digitiser(sample_rate=1000.0, bits=12, full_scale=1.0)
    x = 0.3 * rng.standard_normal(200000)
    d = dig.digitise(x[:, None], 1000.0)
    lsb = dig.full_scale / 2 ** (dig.bits - 1)
    ok = ~d.clipped[:, 0]
    err = d.counts[ok, 0] * lsb - x[ok]
    # 2e5 samples: the rms estimate's relative standard error is ~ 0.2 %
    assert abs(np.sqrt(np.mean(err ** 2)) / (lsb / math.sqrt(12)) - 1) < 0.01
    assert abs(np.mean(err)) < 0.01 * lsb


def test_clipping_is_flagged():
    """Samples beyond full scale are held at the extreme counts and flagged; others are not."""
    dig = ins.Digitiser(sample_rate=1000.0, bits=16, full_scale=1.0)
    x = np.array([0.0, 0.5, 0.999, 1.5, -2.0, -0.5])
    d = dig.digitise(x[:, None], 1000.0)
    assert d.counts[:, 0].tolist()[3:5] == [2 ** 15 - 1, -2 ** 15]
    assert d.clipped[:, 0].tolist() == [False, False, False, True, True, False]
    assert d.counts[1, 0] == round(0.5 * 2 ** 15)


def test_clock_offset_and_drift():
    """A drifting clock samples a ramp at the true times its readings imply (exact for a ramp)."""
    fs = 1000.0
    dig = ins.Digitiser(sample_rate=1000.0, bits=32, full_scale=100.0, clock_offset=0.002,
                        drift_ppm=100.0)
    t = np.arange(10000) / fs
    d = dig.digitise(t[:, None], fs)
    # clock reading c = t (1 + 1e-4) + 0.002, samples at c = 0.002 + n/fs
    n = np.arange(d.counts.shape[0])
    true_t = (n / fs) / (1 + 1e-4)
    np.testing.assert_allclose(d.true_times, true_t, atol=1e-12)
    np.testing.assert_allclose(d.clock_times, 0.002 + n / fs, atol=1e-12)
    lsb = 100.0 / 2 ** 31
    # cubic spline of a ramp is exact; rounding to the LSB
    np.testing.assert_allclose(d.counts[:, 0] * lsb, true_t, atol=lsb)


def test_packet_stamps_jitter():
    """Packet stamps scatter about the clock readings with the stated rms."""
    dig = ins.Digitiser(jitter=1e-4)
    c = np.arange(200000) / 1000.0
    st = dig.packet_stamps(c, 100, np.random.default_rng(0))
    err = st - c[::100]
    assert abs(np.std(err) / 1e-4 - 1) < 0.1  # 2000 stamps: ~1.6 % standard error


@pytest.mark.parametrize("site", ["quiet_rural", "busy_urban"])
def test_site_noise_band_levels_match_their_table(site):
    """Band levels of synthesised noise (scipy.signal.welch) equal the table within 0.5 dB."""
    fs, n = 1000.0, 600000
    x = ins.noise_from_psd(lambda f: ins.site_noise_psd(f, site), n, fs,
                           np.random.default_rng(5))
    f, p = signal.welch(x, fs=fs, nperseg=8192)
    df = f[1] - f[0]
    fc, lv = ins.SITE_NOISE[site]
    for c, level in zip(fc[2:-1], lv[2:-1]):  # 5 ... 200 Hz: bands of ≥ 140 bins x 73 avg
        lo, hi = c * 10 ** -0.05, c * 10 ** 0.05
        sel = (f >= lo) & (f < hi)
        ms = p[sel].sum() * df
        assert abs(10 * np.log10(ms / 1e-18) - level) < 0.5


def test_geophone_self_noise_is_johnson_noise_in_flat_band():
    """At 100 Hz, far above f0, the self-noise is 4kT·R_out/G_eff² (suspension part ≪)."""
    g = ins.sensor_preset("geophone_10hz")
    r_out = 375.0 * 1000.0 / 1375.0
    ref = 4 * ins.BOLTZMANN * ins.ROOM_TEMPERATURE * r_out / g.effective_sensitivity ** 2
    brown = 8 * ins.BOLTZMANN * ins.ROOM_TEMPERATURE * 0.25 * 2 * np.pi * 10 / 0.011 / (
        2 * np.pi * 100) ** 2
    val = g.self_noise_psd(np.array([100.0]))[0]
    # |H(100 Hz)| = G_eff within 0.3 %: the tolerance
    assert abs(val / (ref / abs(g.response([100.0])[0] / g.effective_sensitivity) ** 2
                      + brown) - 1) < 1e-9
    assert abs((val - brown) / ref - 1) < 0.01


def _counts_stage(kind, **kw):
    ft = ins.Fault(kind, channel=1, start=1.0, duration=0.5, **kw)
    t = np.arange(3000) / 1000.0
    counts = np.tile((np.arange(3000) % 7 + 10)[:, None], (1, 2)).astype(np.int32)
    out, valid = ins.apply_count_faults([ft], counts, t, 2 ** 23 - 1, seed=1, fs=1000.0)
    return counts, out, valid, (t >= 1.0) & (t < 1.5)


def test_count_faults():
    """Dropout, dead, stuck and spikes act on channel 1 inside [1, 1.5) s only."""
    c, out, valid, m = _counts_stage("dropout")
    assert valid[:, 0].all() and not valid[m, 1].any() and valid[~m, 1].all()
    np.testing.assert_array_equal(out, c)
    c, out, valid, m = _counts_stage("dead")
    assert (out[~m, 1] == c[~m, 1]).all() and valid.all()
    assert np.abs(out[m, 1]).max() <= 8          # the recorder's noise, ~1.9 counts rms
    c, out, valid, m = _counts_stage("stuck")
    # the last count delivered before the window, held: c at t = 0.999 s
    assert (out[m, 1] == c[np.flatnonzero(m)[0] - 1, 1]).all() and (out[~m] == c[~m]).all()
    c, out, valid, m = _counts_stage("spike", amplitude=0.5)
    diff = out[:, 1].astype(np.int64) - c[:, 1]
    hits = np.flatnonzero(diff)
    assert hits.size >= 1 and m[hits].all()
    assert set(np.abs(diff[hits]).tolist()) == {round(0.5 * (2 ** 23 - 1))}
    np.testing.assert_array_equal(out[:, 0], c[:, 0])


def test_stuck_holds_the_last_good_count_before_the_window_in_any_blocks():
    """A stuck ADC repeats the count it delivered last before freezing, not 0 or a later one.

    The window starts exactly at a block's first sample (the value is in the block before)
    and the counts are a ramp, so the held count says which sample it was: 1249 for a
    window from 1.25 s at 1 kHz, whatever the blocks.
    """
    ft = [ins.Fault("stuck", 0, 1.25, 1.0)]
    t = np.arange(5000) / 1000.0
    counts = (np.arange(5000)[:, None] + 7).astype(np.int32)
    for cut in (1250, 1251, 700, 1):
        cf = ins.CountFaults(ft, 2 ** 23 - 1, 0, 1000.0)
        parts = [cf.apply(counts[a:a + cut], t[a:a + cut])[0] for a in range(0, 5000, cut)]
        out = np.concatenate(parts)[:, 0]
        m = (t >= 1.25) & (t < 2.25)
        assert (out[m] == 1249 + 7).all() and (out[~m] == counts[~m, 0]).all()
    # a record that starts inside the window: nothing before it, its first count is held
    cf = ins.CountFaults([ins.Fault("stuck", 0, 0.0, 1.0)], 2 ** 23 - 1, 0, 1000.0)
    out = cf.apply(counts, t)[0][:, 0]
    assert (out[:1000] == 7).all()


@pytest.mark.parametrize("bits", [24, 16])
def test_dead_channel_is_the_recorders_own_white_noise(bits):
    """dead: zero-mean white Gaussian counts of rms 2^(bits-1)/(√2·10^(130/20)), seeded.

    24 bits: 1.876 counts rms; 16 bits: 0.0073 counts, i.e. exact zeros (the ADC's noise
    is below its step). Lag-one autocorrelation 0 (white) within 4/√n; rms within 2 %;
    the same counts in any blocks and from the same seed, others from another seed.
    """
    max_count = 2 ** (bits - 1) - 1
    want = 2 ** (bits - 1) / (math.sqrt(2) * 10 ** 6.5)
    assert ins.adc_noise_counts(max_count) == pytest.approx(want, rel=1e-12)
    n = 60000
    t = np.arange(n) / 1000.0
    counts = np.full((n, 1), 12345, dtype=np.int32)
    ft = [ins.Fault("dead", 0, 0.0, 100.0)]
    out = ins.CountFaults(ft, max_count, 3, 1000.0).apply(counts, t)[0][:, 0].astype(float)
    if bits == 16:
        assert (out == 0).all()
        return
    assert abs(out.mean()) < 4 * want / math.sqrt(n)
    # rounding a Gaussian of σ to integers adds 1/12 count² of variance
    assert abs(out.std() / math.sqrt(want ** 2 + 1 / 12) - 1) < 0.02
    r1 = np.corrcoef(out[:-1], out[1:])[0, 1]
    assert abs(r1) < 4 / math.sqrt(n)
    cf = ins.CountFaults(ft, max_count, 3, 1000.0)
    parts = [cf.apply(counts[a:a + 997], t[a:a + 997])[0] for a in range(0, n, 997)]
    np.testing.assert_array_equal(np.concatenate(parts)[:, 0], out)
    other = ins.CountFaults(ft, max_count, 4, 1000.0).apply(counts, t)[0][:, 0]
    assert (other != out).mean() > 0.5


def test_gain_drift_and_clock_jump_closed_forms():
    """gain_drift: volts × (1 + a (t − t0)/T) in [t0, t0 + T); clock_jump: stamps + a there."""
    t = np.arange(4000) / 1000.0
    out = ins.apply_volt_faults([ins.Fault("gain_drift", 1, 1.0, 2.0, amplitude=-0.3)],
                                np.full((4000, 2), 2.0), t)
    m = (t >= 1.0) & (t < 3.0)
    np.testing.assert_allclose(out[m, 1], 2.0 * (1 - 0.3 * (t[m] - 1.0) / 2.0), rtol=1e-14)
    assert (out[~m, 1] == 2.0).all() and (out[:, 0] == 2.0).all()
    assert out[np.flatnonzero(m)[-1], 1] == pytest.approx(2.0 * (1 - 0.3 * 1999 / 2000))
    jumps = [ins.Fault("clock_jump", 0, 1.0, 0.5, amplitude=0.25),
             ins.Fault("clock_jump", 1, 2.0, 0.5, amplitude=-1.0)]
    steps = ins.clock_steps(jumps, t, 0)
    m = (t >= 1.0) & (t < 1.5)
    assert (steps[m] == 0.25).all() and (steps[~m] == 0).all()
    assert ins.Fault("clock_jump", 0, 1.0, 0.5, amplitude=0.25).unit == "s"
    assert ins.Fault("gain_drift", 0, 1.0, 0.5, amplitude=0.25).unit == "relative"
    with pytest.raises(ValueError, match=r"gain_drift amplitude = -1.0 \(relative\)"):
        ins.Fault("gain_drift", 0, 0.0, 1.0, amplitude=-1.0)


def test_volt_and_ground_faults():
    """Reversed polarity negates; hum adds A sin(2π·50 t); a tilt θ scales v_z by cos θ."""
    t = np.arange(2000) / 1000.0
    v = np.ones((2000, 2))
    out = ins.apply_volt_faults([ins.Fault("polarity", 0, 0.5, 1.0)], v.copy(), t)
    m = (t >= 0.5) & (t < 1.5)
    assert (out[m, 0] == -1).all() and (out[~m, 0] == 1).all() and (out[:, 1] == 1).all()
    out = ins.apply_volt_faults([ins.Fault("hum", 1, 0.0, 10.0, amplitude=0.01)],
                                np.zeros((2000, 2)), t)
    np.testing.assert_allclose(out[:, 1], 0.01 * np.sin(2 * np.pi * 50 * t), atol=1e-15)
    out = ins.apply_ground_faults([ins.Fault("misorientation", 0, 0.0, 10.0, amplitude=60.0)],
                                  v.copy(), t, horizontal=np.full((2000, 2), 2.0))
    np.testing.assert_allclose(out[:, 0], 0.5 + 2 * math.sin(math.radians(60)), atol=1e-12)


@pytest.mark.parametrize("make,match", [
    (lambda: ins.Geophone(0.0, 0.7, 28.0), r"natural_frequency = 0.0 Hz must be in \(0.0"),
    (lambda: ins.Geophone(-4.5, 0.7, 28.0), r"natural_frequency = -4.5 Hz"),
    (lambda: ins.Geophone(4.5, 0.0, 28.0), r"damping = 0.0  must be in \(0.0"),
    (lambda: ins.Geophone(4.5, 0.6, 28.0, shunt=1000.0), r"shunt = 1000.0 ohm needs"),
    (lambda: ins.Digitiser(bits=7), r"bits = 7 must be an integer in \[8, 32\]"),
    (lambda: ins.Digitiser(bits=33), r"bits = 33 must be an integer in \[8, 32\]"),
    (lambda: ins.Digitiser(full_scale=0.0), r"full_scale = 0.0 V must be in \(0.0"),
    (lambda: ins.Digitiser(sample_rate=300.0), r"sample_rate = 300.0 Hz must be one of 250"),
    (lambda: ins.Digitiser(sample_rate=2000.0).check_input_rate(1000.0),
     r"sample_rate = 2000.0 Hz: the model rate 1000.0 Hz .*valid: 250, 500, 1000 Hz"),
    (lambda: ins.Digitiser(sample_rate=250.0).check_input_rate(1000.0, band_top=280.0),
     r"pass band ends at 100 Hz, below the band to record"),
    (lambda: ins.sensor_preset("geophone_2hz"), r"'geophone_2hz' is not a known preset"),
    (lambda: ins.site_noise_psd([1.0], "downtown"), r"'downtown' is unknown"),
    (lambda: ins.Fault("gremlin", 0, 0.0, 1.0), r"fault kind = 'gremlin' is unknown"),
])
def test_bad_input_names_parameter_value_and_range(make, match):
    """Each error names the parameter, its value and the valid range."""
    with pytest.raises(ValueError, match=match):
        make()


@pytest.mark.parametrize("rate,offset,drift", [(1000.0, 0.0, 0.0), (500.0, 0.0, 0.0),
                                               (250.0, 0.0031, 37.0), (1000.0, -0.002, -50.0)])
def test_digitiser_stream_gives_the_same_samples_as_one_call(rate, offset, drift):
    """Fed in uneven blocks, the digitiser delivers the whole-record samples bit for bit."""
    rng = np.random.default_rng(11)
    x = rng.standard_normal((7919, 3)) * 0.3
    dig = ins.Digitiser(sample_rate=rate, bits=24, full_scale=1.0, clock_offset=offset,
                        drift_ppm=drift)
    whole = dig.digitise(x, 1000.0, t0=0.5)
    st = ins.DigitiserStream(dig, 1000.0, 3, t0=0.5)
    cuts = np.cumsum(rng.integers(1, 400, size=60))
    cuts = cuts[cuts < x.shape[0]]
    parts = [st.process(b) for b in np.split(x, cuts)] + [st.finish()]
    for key in ("counts", "clipped", "true_times", "clock_times"):
        np.testing.assert_array_equal(np.concatenate([getattr(p, key) for p in parts]),
                                      getattr(whole, key))
    # every sample of the record's time span is delivered (drift: ± a sample at the end)
    span = (x.shape[0] - 1) / 1000.0 * rate
    assert abs(whole.counts.shape[0] - (span + 1)) <= 1 + abs(drift) * 1e-6 * span + 1e-9


def test_noise_source_segments_are_one_noise():
    """Any cut of a NoiseSource gives the samples of one long call, bit for bit."""
    src = ins.NoiseSource(lambda f: ins.site_noise_psd(f, "busy_urban"), 1000.0, [3, 1, 0],
                          frame=4096)
    whole = src.segment(0, 50000)
    again = ins.NoiseSource(lambda f: ins.site_noise_psd(f, "busy_urban"), 1000.0,
                            [3, 1, 0], frame=4096)
    cuts = [0, 1, 100, 2047, 2048, 9999, 20000, 50000]
    parts = [again.segment(a, b - a) for a, b in zip(cuts, cuts[1:])]
    np.testing.assert_array_equal(np.concatenate(parts), whole)


def test_noise_source_band_levels_match_the_table():
    """The overlapped frames keep the spectrum: Welch band levels within 0.5 dB, 5-200 Hz."""
    fs = 1000.0
    x = ins.NoiseSource(lambda f: ins.site_noise_psd(f, "quiet_rural"), fs, [5]).segment(
        0, 600000)
    f, p = signal.welch(x, fs=fs, nperseg=8192)
    fc, lv = ins.SITE_NOISE["quiet_rural"]
    for c, level in zip(fc[2:-1], lv[2:-1]):
        sel = (f >= c * 10 ** -0.05) & (f < c * 10 ** 0.05)
        assert abs(10 * np.log10(p[sel].sum() * (f[1] - f[0]) / 1e-18) - level) < 0.5


def test_spikes_do_not_depend_on_the_blocks():
    """Count faults applied to a record cut into blocks = applied to the whole record."""
    faults = [ins.Fault("spike", 0, 0.5, 3.0, amplitude=0.3),
              ins.Fault("stuck", 1, 1.25, 1.0), ins.Fault("dead", 0, 3.5, 1.0)]
    t = np.arange(5000) / 1000.0
    counts = np.tile(np.arange(5000)[:, None], (1, 2)).astype(np.int32)
    whole = ins.CountFaults(faults, 2 ** 23 - 1, 9, 1000.0).apply(counts, t)
    cf = ins.CountFaults(faults, 2 ** 23 - 1, 9, 1000.0)
    parts = [cf.apply(counts[a:a + 700], t[a:a + 700]) for a in range(0, 5000, 700)]
    np.testing.assert_array_equal(np.concatenate([p[0] for p in parts]), whole[0])
    assert (np.concatenate([p[0] for p in parts])[1250:2250, 1] == 1249).all()


@pytest.mark.parametrize("name", ["geophone_4.5hz", "geophone_10hz", "ideal"])
def test_instrument_correction_is_a_butterworth_high_pass(name):
    """Correction × sensor = the 2nd-order Butterworth high-pass at 1 Hz: 1/√(1 + (fc/f)⁴).

    Within 0.02 dB from 2 to 100 Hz at 1 kHz (the bilinear warping of the correction's
    poles and zeros, < 0.01 dB there); flat (0 dB) for the ideal sensor.
    """
    s = ins.sensor_preset(name)
    f = np.linspace(2.0, 100.0, 60)
    _, c = signal.sosfreqz(ins.correction_sos(s, 1000.0), worN=f, fs=1000.0)
    got = _db(c * s.response(f))
    want = 0.0 if name == "ideal" else -10 * np.log10(1 + (1.0 / f) ** 4)
    np.testing.assert_allclose(got, want, atol=0.02)


def test_channel_health_counts_clipping_and_faults_by_hand():
    """Channel health on a record whose clipped samples and fault windows are known by hand.

    A 16-bit ADC of 1 V full scale (``Digitiser.quantise``), 100 Hz, two channels, 20 s:
    channel 0 is driven past full scale in [2, 2.05) s (5 samples), channel 1 never; a hum
    on channel 1 in [12, 14) s and a dropout of channel 0 in [15, 16) s. Counted in blocks
    of 0.37 s (block edges fall anywhere): the verdicts at each time follow from those.
    """
    fs, n = 100.0, 2000
    t = np.arange(n) / fs
    x = np.zeros((n, 2))
    x[(t >= 2.0) & (t < 2.05), 0] = 1.5                  # 5 samples beyond full scale
    d = ins.Digitiser(sample_rate=1000.0, bits=16, full_scale=1.0)
    counts, clipped = d.quantise(x)
    faults = [ins.Fault("hum", 1, 12.0, 2.0, 0.001), ins.Fault("dropout", 0, 15.0, 1.0)]
    valid = np.ones((n, 2), dtype=bool)
    valid[(t >= 15.0) & (t < 16.0), 0] = False
    h = ins.ChannelHealth(2, faults)
    seen = {}
    step = 37
    for a in range(0, n, step):
        b = min(n, a + step)
        h.update(clipped[a:b], valid[a:b], t[a:b])
        seen[round(h.now, 2)] = h.status()
    times = np.array(sorted(seen))
    ok, warn = ins.health.OK, ins.health.WARN

    def at(s):
        return seen[times[np.searchsorted(times, s)]]
    # clipping: WARN from the block holding 2.00 s until CLIP_HOLD s after 2.04 s
    assert at(1.5)[0].level == ok and at(2.2)[0].level == warn
    assert "5 samples at full scale" in at(2.2)[0].message
    assert at(2.04 + ins.CLIP_HOLD - 0.5)[0].level == warn
    assert at(2.04 + ins.CLIP_HOLD + 0.5)[0].level == ok
    assert at(2.04 + ins.CLIP_HOLD + 0.5)[0].values["clipped_samples"] == "5"
    assert at(2.04 + ins.CLIP_HOLD + 0.5)[0].values["clipped_recent"] == "0"
    assert at(2.2)[0].values["last_clipped"] == "2.040000"
    # the hum: channel 1 WARN inside its window only, naming it
    assert at(12.5)[1].level == warn and at(12.5)[1].values["active_faults"] == "hum"
    assert at(11.5)[1].level == ok and at(14.5)[1].level == ok
    # the dropout: WARN while it lasts, 100 samples missing after it
    assert at(15.5)[0].level == warn and "dropout" in at(15.5)[0].message
    last = h.status()
    assert last[0].values["missing_samples"] == "100"
    assert last[0].values["samples"] == str(n - 100) and last[1].values["samples"] == str(n)
    assert last[1].values["clipped_samples"] == "0" and last[1].values["faults"] == \
        "hum 12-14 s"
    assert [s.level for s in last] == [ok, ok]
    with pytest.raises(ValueError, match=r"hold = 0\.0 s must be finite and > 0"):
        ins.ChannelHealth(2, hold=0.0)
