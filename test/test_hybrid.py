"""Tests of the offline hybrid chain (railvib_ros.chain.hybrid, cli, io.results), the paper's case.

References: the paper (Triepaischajonsak & Thompson 2015, §8 and Table 4; docs/model.md,
Validation), linearity (axle load), Parseval and the independent time-domain path (FFT
convolution of the impulse responses) against the spectral path.
"""

import csv
import json

import numpy as np
import pytest

from railvib_ros.chain import coupling as cp
from railvib_ros.chain import hybrid
from railvib_ros.chain.hybrid import Chain, load
from railvib_ros.chain.prediction import predict, sleeper_passing_difference
from railvib_ros.analysis.octave import V_REF, band_levels
from railvib_ros.io.cache import Memo


@pytest.fixture(scope="module")
def chain():
    """Build the reference scenario's physics (ground table from the disk cache if present)."""
    c = Chain(load(None))
    c._want_velocity = True
    return c


@pytest.fixture(scope="module")
def pred(chain):
    """Run predict() on the default scenario (soft ground, passenger, 25 m/s)."""
    return predict(None, table=chain.table)


def test_default_prediction_has_the_paper_reference_case(pred):
    scn = pred.scenario
    assert scn.speed == 25.0 and list(scn.receivers.y) == [0.0, 8.0, 16.0, 32.0]
    assert set(pred.bands) == {"smooth", "unevenness", "total"}
    for exc, bl in pred.bands.items():
        assert bl.levels.shape == (25, 4)                     # 1..250 Hz, 4 receivers
        assert bl.nominal[0] == 1.0 and bl.nominal[-1] == 250.0
        assert np.all(np.isfinite(bl.levels))
        # averaging time stated, and it is the passage time (not the record)
        assert bl.averaging_time == pytest.approx(pred.passage_time)
        assert bl.record_time > 5.0 * bl.averaging_time
        assert bl.windowed == "forces"
    rows = list(pred.rows())
    assert len(rows) == 3 * 4 * 25
    assert rows[0][:4] == ("smooth", scn.receivers.names[0], 0.0, 1.0)


def test_paper_windows_are_the_defaults(pred):
    # §7.2: Hann for the smooth track, Tukey 60 % flat for unevenness and total.
    assert (pred.bands["smooth"].window, pred.bands["smooth"].flat_fraction) == ("hann", 0.0)
    for exc in ("unevenness", "total"):
        assert (pred.bands[exc].window, pred.bands[exc].flat_fraction) == ("tukey", 0.6)


def test_unevenness_dominates_the_sleeper_passing_band(pred):
    # Paper §8.1 / Table 4: total − smooth in the band of v/spacing (41.7 Hz → 40 Hz band)
    # is ≥ 14 dB at 0, 8, 16 and 32 m (paper: 20.5, 20.0, 24.3, 21.8 dB).
    d = sleeper_passing_difference(pred)
    assert pred.bands["total"].bands.nominal[
        pred.bands["total"].bands.band_of(25.0 / 0.6)] == 40.0
    assert np.all(d >= 14.0), d


def test_doubled_axle_load_raises_the_smooth_response_by_6_db(chain):
    # The smooth-track model is linear in the axle load (linear contact, §8.2): 20·lg 2 =
    # 6.02 dB in every band; the issue allows 6.0 ± 0.2 dB.
    base = predict(None, table=chain.table, excitations=["smooth"], velocity=False)
    loads = [2 * x for x in base.scenario.vehicle["axle_loads"]]
    dbl = predict(None, {"vehicle.axle_loads": loads}, table=chain.table,
                  excitations=["smooth"], velocity=False)
    diff = dbl.bands["smooth"].levels - base.bands["smooth"].levels
    assert np.all(np.abs(diff - 6.0) <= 0.2)


def test_freight_spacing_moves_the_low_frequency_peak_to_4_hz(chain, pred):
    # §8.2: passenger peak in the 3.15 Hz band (bogie centres 7.0 m at 25 m/s), freight
    # (wheelbase 1.8 m, 4.2 m between axles 2 and 3) peak at 4 Hz and a dip at 6.3 Hz.
    fr = predict("soft_freight", table=chain.table, excitations=["smooth"], velocity=False)
    low = slice(0, 9)                                         # 1 .. 6.3 Hz
    bl = fr.bands["smooth"]
    assert bl.nominal[low][np.argmax(bl.levels[low, 0])] == 4.0
    k = list(bl.nominal).index(6.3)
    assert bl.levels[k, 0] < min(bl.levels[k - 1, 0], bl.levels[k + 1, 0])
    ps = pred.bands["smooth"]
    assert ps.nominal[low][np.argmax(ps.levels[low, 0])] == 3.15


def test_time_series_psd_equals_s_vv_per_band(chain):
    # The time-domain path (v = Σ h_i ∗ (w F_i), FFT convolution of the impulse responses
    # with the windowed forces, the whole response: the forces zero-padded by the lead
    # before and the response length after) against the spectral path S_vv for the same
    # window (DFT product of the same padded length): 0.2 dB per band (issue), in every
    # band 1-250 Hz at every receiver, smooth and total, down to the lowest levels (the
    # smooth field at 32 m, -67 dB re 1e-9 m/s; no numerical floor was found above it,
    # docs/validation.md). Both use one response: h is one period of the exact-distance
    # mobilities' inverse DFT and the spectral transfer is its transform, so the two paths
    # agree to rounding. (A time series cut to the record length instead differs where the
    # response outlasts the record: the smooth field off the track, the total below 8 Hz
    # there; an S_vv on the record's own bins differs from the whole response there too.)
    for exc in ("smooth", "total"):
        rec = chain.force_record(exc)
        bl = chain.band_levels(rec)
        h, _ = chain.impulse_responses(rec)
        lead = chain.impulse_lead(rec.fs)
        n_t, n_s = rec.forces.shape
        n_fft = chain.n_fft(rec)
        w = cp.window(bl.window, n_t, bl.flat_fraction)
        padded = np.vstack([np.zeros((lead, n_s)), rec.forces * w[:, None],
                            np.zeros((n_fft - n_t - lead, n_s))])
        v = cp.convolve(padded, h, lead)                      # from -lead/fs, n_fft samples
        f, s = cp.record_psd(v, rec.fs)
        lv = band_levels(f, s, bl.bands, bl.averaging_time, n_fft / rec.fs)
        diff = lv - bl.levels
        if exc == "smooth":
            assert bl.levels.min() < -40.0                    # the weakest field is in
        assert np.max(np.abs(diff)) < 0.2, (exc, diff)


def test_velocity_parseval_and_record_length(pred):
    # The velocity record has the length of the force record; its mean square equals
    # the sum of its band mean squares plus what lies outside the bands (Parseval, 0.1 dB;
    # energy above 282 Hz is tapered to zero; below 0.89 Hz the quasi-static field is
    # ~4 % of the total at 0 m with the default unevenness, so it is counted: one-sided PSD
    # summed over the bins below the lowest band edge, times the bin width).
    v = pred.velocity["total"]
    assert v.shape == (pred.time.size, 4)
    f, s = cp.record_psd(v, pred.fs)
    b = pred.bands["total"].bands
    t_rec = v.shape[0] / pred.fs
    lv = band_levels(f, s, b, t_rec, t_rec)
    below = np.sum(s[f < b.lower[0]], axis=0) * (f[1] - f[0])
    total = 10 * np.log10(np.sum(10 ** (lv / 10), axis=0) * V_REF ** 2 + below)
    assert np.all(np.abs(total - 10 * np.log10(np.mean(v ** 2, axis=0))) < 0.1)


def test_impulse_response_period_holds_the_response(pred):
    # h is one 4 s period (0.25 Hz grid) with 0.25 s before t = 0: the energy at its two
    # ends (before -0.125 s, the last 0.5 s), where the aliased precursor and tail of the
    # hysteretic response land, is < 1e-5 of the total (measured 1e-7 and 1e-8).
    assert pred.impulse_losses["acausal"] < 1e-5
    assert pred.impulse_losses["tail"] < 1e-5
    assert hybrid.IMPULSE_LEAD_SECONDS * pred.fs == 250
    assert hybrid.IMPULSE_SECONDS * pred.fs == 4000


def test_interpolated_table_matches_the_ground_model(chain):
    # Off-grid frequencies and distances: interpolated (distance: table spline; frequency:
    # log|Y| in lg f, unwrapped phase in f) against direct evaluation. Tolerances: 0.2 dB
    # and 0.05 rad up to 32 m and 100 Hz, except at the soft-layer cut-on (~16 Hz) beyond
    # 16 m where |Y| has a sharp dip in distance: 0.6 dB (measured 0.54 dB).
    f = np.array([1.13, 2.17, 7.33, 16.1, 41.7, 99.9])
    r = np.array([0.3, 0.95, 8.0, 16.3, 32.1])
    yd = chain.ground.mobility(f, r, chain.scenario.ground.load_diameter)
    yi = cp._interp_frequency(np.asarray(chain.table.freqs), chain.table.mobility(r), f)
    err_db = np.abs(20 * np.log10(np.abs(yi / yd)))
    err_ph = np.abs(np.angle(yi / yd))
    tol = np.full(err_db.shape, 0.2)
    tol[3, 3:] = 0.6
    assert np.all(err_db < tol), err_db
    assert np.all(err_ph < 0.07), err_ph


def test_cli_writes_bands_velocity_plots_and_config(tmp_path, chain, monkeypatch, capsys):
    from railvib_ros.cli import predict as cli
    from railvib_ros.io import results
    monkeypatch.setattr(hybrid, "Chain",
                        lambda scn, table=None, progress=None: Chain(scn, chain.table, progress))
    rc = cli.main(["--out", str(tmp_path), "--set", "simulation.speed=25.0"])
    assert rc == 0
    err = capsys.readouterr().err
    assert "%" in err and "averaged over" in err            # progress bar, averaging time
    with open(tmp_path / "bands.csv", newline="") as f:
        rows = list(csv.reader(f))
    assert rows[0][:5] == ["excitation", "receiver", "distance_m", "band_hz", "level_db"]
    assert "averaging_time_s" in rows[0]
    assert len(rows) == 1 + 3 * 4 * 25
    assert {r[0] for r in rows[1:]} == {"smooth", "unevenness", "total"}
    npz = np.load(tmp_path / "velocity.npz")
    assert npz["velocity_total"].shape == (npz["time"].size, 4)
    text = (tmp_path / "config.yaml").read_text()
    assert chain.scenario.digest in text and "ros__parameters" in text
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["bands"]["total"]["averaging_time_s"] == pytest.approx(
        summary["passage_time_s"])
    if results.have_matplotlib():
        assert (tmp_path / "bands_total.png").stat().st_size > 1000
    # without matplotlib: the rest is written and a note says so
    monkeypatch.setattr(results, "have_matplotlib", lambda: False)
    rc = cli.main([str(hybrid.load(None).name), "--out", str(tmp_path / "np"),
                   "--quiet", "--no-velocity"])
    assert rc == 0
    assert "matplotlib is not installed" in capsys.readouterr().err
    assert (tmp_path / "np" / "bands.csv").exists()


def test_cli_reports_configuration_errors(tmp_path, capsys):
    from railvib_ros.cli import predict as cli
    rc = cli.main(["--out", str(tmp_path), "--set", "simulation.speed=-1.0", "--quiet"])
    assert rc == 2
    assert "simulation.speed" in capsys.readouterr().err


# What a shell reports as status 130: exit(130), or death by SIGINT. CPython ends a process
# by SIGINT when a KeyboardInterrupt went through a string run by exec() (as scipy.stats does
# while it imports) even if the program caught it later: the one line and no traceback hold.
_STATUS_130 = (130, -2)


def _sigint_ignored():
    """preexec_fn: start the child with SIGINT ignored, as a background job of a script is.

    The CLIs reset it themselves (railvib_ros.util.signals), so the tests below pass however
    pytest itself was started (foreground, ``pytest &``, nohup).
    """
    import signal
    signal.signal(signal.SIGINT, signal.SIG_IGN)


@pytest.mark.signals
@pytest.mark.parametrize("inherited", ["default", "ignored"])
def test_cli_interrupted_exits_130_without_traceback_or_output(tmp_path, inherited):
    """Ctrl-C during a cold prediction: one line, status 130, nothing half-written.

    Also when the CLI inherits SIGINT ignored (a background job): it resets it.
    """
    import os
    import signal
    import subprocess
    import sys
    import time
    env = dict(os.environ, RAILVIB_CACHE_DIR=str(tmp_path / "cache"))   # cold: ~6 s of work
    preexec = _sigint_ignored if inherited == "ignored" else _sigint_default
    proc = subprocess.Popen([sys.executable, "-m", "railvib_ros.cli.predict", "--out",
                             str(tmp_path / "out"), "--quiet"], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=preexec)
    time.sleep(2.0)
    assert proc.poll() is None
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode in _STATUS_130, err
    assert "interrupted" in err and "Traceback" not in err
    assert not (tmp_path / "out" / "bands.csv").exists()


def _sigint_default():
    """preexec_fn: start the child with Python's SIGINT default, whatever pytest inherited."""
    import signal
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.mark.signals
def test_study_table4_quick_keeps_the_papers_finding(tmp_path):
    """railvib_study table4 --quick: both cases >= 14 dB at every distance (paper, Table 4).

    The paper's values sit beside ours in the markdown; a Ctrl-C leaves no file and no
    traceback (the pool's workers ignore SIGINT and are terminated).
    """
    import os
    import signal
    import subprocess
    import sys
    import time
    from railvib_ros.chain import study
    from railvib_ros.cli import study as study_cli
    out = tmp_path / "t4.md"
    assert study_cli.main(["table4", "--quick", "--out", str(out), "--quiet"]) == 0
    text = out.read_text()
    rows = [line for line in text.splitlines() if line.startswith("| Soft ground")]
    assert len(rows) == 4                                    # table and per-case rows
    cells = [float(c) for c in rows[0].strip("|").split("|")[2:]]
    ours, paper = cells[0::2], cells[1::2]
    assert min(ours) >= 14.0
    np.testing.assert_allclose(paper, study.PAPER_TABLE4[0])
    assert "2 cases" in text
    proc = subprocess.Popen([sys.executable, "-m", "railvib_ros.cli.study", "table4", "--out",
                             str(tmp_path / "t4b.md"), "--quiet"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=dict(os.environ),
                            preexec_fn=_sigint_ignored)     # it resets SIGINT itself
    time.sleep(1.5)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode in _STATUS_130 and "Traceback" not in err, err
    assert not (tmp_path / "t4b.md").exists()


def test_window_on_velocity_vs_forces_is_small_where_unevenness_dominates(chain):
    # geophones/levels windows the velocity record; the offline chain (like the paper)
    # windows the forces. For the total response they differ by < 0.35 dB at 0 m (measured 0.30 dB
    # in the 2 Hz band: the analyser's periodogram has the record's 0.17 Hz bins, 1.3-2
    # per band at 1.25-2 Hz, the spectral path the finer bins of the padded record) and
    # < 0.5 dB from 20 Hz up at every distance (validation.md quantifies all bands; below
    # 20 Hz off the track the smooth field is sensitive to the window, as in the paper's
    # Fig. 20: with the default unevenness 4 + 20 lg(lambda / 0.1 m) dB it still shows in
    # the 16 Hz band at 32 m, measured 1.5 dB; the former stand-in, 11 dB rougher, hid it).
    rec = chain.force_record("total")
    bl = chain.band_levels(rec)
    h, _ = chain.impulse_responses(rec)
    v = cp.convolve(rec.forces, h, chain.impulse_lead(rec.fs))
    from railvib_ros.analysis.octave import record_band_levels
    lv = record_band_levels(v, rec.fs, bl.bands, bl.averaging_time, bl.window,
                            bl.flat_fraction)
    diff = lv.levels - bl.levels
    assert np.max(np.abs(diff[:, 0])) < 0.35
    assert np.max(np.abs(diff[bl.nominal >= 20.0])) < 0.5


def test_window_the_forces_not_the_velocity_record_for_bands_off_the_track(chain):
    # hybrid.py: the band levels window the forces (offline the spectral path, live the
    # analysis stream geophones/analysis: the response to the windowed forces). Windowing
    # the velocity record (geophones/velocity, the response to the unwindowed forces) does
    # not remove the start transient band by band off the track for the smooth field:
    # issue 14 measured up to 60 dB at 8-32 m; asserted: > 20 dB in some band there.
    # The response to the windowed forces, whole (padded to the spectral length), has the
    # spectral path's levels: within 0.1 dB (the analyser's tolerance, test_nodes).
    from railvib_ros.analysis.octave import record_band_levels
    rec = chain.force_record("smooth")
    bl = chain.band_levels(rec)
    h, _ = chain.impulse_responses(rec)
    lead, n_fft = chain.impulse_lead(rec.fs), chain.n_fft(rec)
    v = cp.convolve(rec.forces, h, lead)
    lv = record_band_levels(v, rec.fs, bl.bands, bl.averaging_time, bl.window,
                            bl.flat_fraction)
    assert np.max(np.abs(lv.levels - bl.levels)[:, 1:]) > 20.0
    n_t, n_s = rec.forces.shape
    w = cp.window(bl.window, n_t, bl.flat_fraction)
    padded = np.vstack([np.zeros((lead, n_s)), rec.forces * w[:, None],
                        np.zeros((n_fft - n_t - lead, n_s))])
    a = cp.convolve(padded, h, lead)
    la = record_band_levels(a, rec.fs, bl.bands, bl.averaging_time, "rectangular")
    np.testing.assert_allclose(la.levels, bl.levels, atol=0.1)


def test_bench_predict_runs_at_toy_size(chain, bench):
    # Warm prediction and the naive per-frequency reference (equality 1e-9) at toy size;
    # the cold run and Table 4 are left to the full bench (they take ~40 s).
    assert bench("bench_predict").main(["--quick", "--no-cold", "--no-table4"]) == 0


def test_quasi_static_field_off_the_track_equals_direct_ground_evaluation(chain):
    # The smooth track is a moving constant load at 25 m/s, far below the ground's wave
    # speeds: off the track its field is evanescent, Σ_i Y(r_i) F̃_i cancels to ~1e-4 of
    # Σ|Y_i F̃_i|, so any error in Y that is not itself a wave field (not smooth in r and
    # f) shows. Reference: S_vv with the ground model evaluated at every DFT bin and every
    # exact load-point distance (independent of the impulse responses; its quadrature is
    # converged: 2x refined settings change the bands by <= 0.06 dB). Bands 1-63 Hz
    # (the cancelling regime), 0-32 m, smooth and total. Interpolating |Y| and phase (the
    # old table path) put these bands 25-50 dB too high; the exact-distance mobilities with
    # time-limited interpolation in frequency are within 0.07 dB (docs/validation.md).
    # Tolerance 0.3 dB in every band (the issue asks 0.5 dB where the level is > 0 dB).
    from railvib_ros.analysis.octave import third_octave_bands
    bd = third_octave_bands(1.0, 63.0)
    for exc in ("smooth", "total"):
        rec = chain.force_record(exc)
        bl = chain.band_levels(rec)
        n_fft = chain.n_fft(rec)
        f = cp.record_freqs(n_fft, rec.fs, bd.upper[-1] + 0.5)
        if exc == "smooth":
            y = np.zeros((f.size,) + chain.transfer(rec).shape[1:], dtype=complex)
            y[1:] = cp.direct_sleeper_mobility(
                lambda r: chain.ground.mobility(f[1:], r, chain.scenario.ground.load_diameter),
                rec.sleeper_x, rec.load_offsets, chain.scenario.receivers.xy, f.size - 1)
        _, s = cp.spectral_response(rec.forces, rec.fs, y, bl.window, bl.flat_fraction,
                                    n_fft=n_fft)
        ld = band_levels(f, s, bd, bl.averaging_time, n_fft / rec.fs)
        if exc == "smooth":
            assert ld[12:15, 1:].max() < 0.0                  # 16-25 Hz at 8-32 m: evanescent
        assert np.max(np.abs(bl.levels[:len(bd)] - ld)) < 0.3, (exc, bl.levels[:len(bd)] - ld)


def test_predict_rejects_unknown_excitations_and_keywords():
    with pytest.raises(ValueError, match="excitations"):
        predict(None, excitations=["rough"])
    with pytest.raises(TypeError):
        predict(None, windows="hann")                       # not a keyword of predict


def test_streaming_equals_offline_velocity_with_latency(chain):
    # The real responses (300 sleepers, 4 receivers), blocks of 100 samples as the nodes
    # stream them: the stream lags by the lead; shifted back it equals the offline,
    # time-aligned convolution within 1e-6 relative rms (issue; FFT rounding ~1e-13).
    rec = chain.force_record("total")
    h, _ = chain.impulse_responses(rec)
    lead = chain.impulse_lead(rec.fs)
    v_off = chain.velocity(rec)
    bc = cp.BlockConvolver(h)
    padded = np.vstack([rec.forces, np.zeros((lead, rec.forces.shape[1]))])  # flush
    out = np.concatenate([bc.process(padded[i:i + 100]) for i in range(0, len(padded), 100)])
    v_str = out[lead:lead + len(v_off)]
    rel = np.sqrt(np.mean((v_str - v_off) ** 2, axis=0) / np.mean(v_off ** 2, axis=0))
    assert np.all(rel < 1e-6), rel


def test_bands_record_time_is_the_analysed_record_as_in_octave_bands():
    """One definition of record_time (issue 14): bands.csv and OctaveBands state the same.

    The levels of the spectral path hold the band energy of the response to the windowed
    forces, the force record zero-padded by the ground's response length; the analyser receives
    exactly that record on geophones/analysis (hybrid.spectral_length samples) and states its
    length as OctaveBands.record_time (test_nodes checks n_fft / fs there).
    """
    pred = predict(None, excitations=("smooth",), velocity=False)
    bl = pred.bands["smooth"]
    n_t = pred.time.size
    assert bl.record_time == pytest.approx(hybrid.spectral_length(n_t, pred.fs) / pred.fs)
    assert bl.record_time > n_t / pred.fs  # not the force record


def test_linear_total_is_the_sum_of_smooth_and_unevenness(chain):
    """Superposition: the linear model's total run equals its smooth plus unevenness runs.

    The paper's model, run once with loads and unevenness together, against the sum of its
    runs with each alone (what predict uses instead of a third run).

    Independent of how predict sums: the direct total run of the track model against the
    sum of the two others, to rounding (1e-9 of the peak force; the step loop's own
    rounding is ~1e-14 relative).
    """
    assert chain.superposes()
    smooth, rough = chain.force_record("smooth"), chain.force_record("unevenness")
    direct = chain.force_record("total")
    summed = chain.superposed(smooth, rough)
    assert summed.excitation == "total" and summed.forces.shape == direct.forces.shape
    peak = np.max(np.abs(direct.forces))
    assert np.max(np.abs(summed.forces - direct.forces)) <= 1e-9 * peak


def test_a_nonlinear_model_is_not_superposed():
    """Hertz contact (loss of contact) or a defect: the total must be run, not summed."""
    hertz = Chain(load(None, {"vehicle.contact": "hertz"}))
    assert not hertz.superposes()
    with pytest.raises(ValueError, match="not linear"):
        hertz.superposed(None, None)


def test_impulse_responses_are_transformed_once_per_geometry(chain, monkeypatch):
    """A new Chain of the same geometry takes h from the in-process memo (campaign items).

    Reference: h computed afresh (memo emptied) from the mobilities, bit for bit. The memo
    hit reads nothing (the mobilities are not asked for), and its arrays are read-only; a
    scenario with other receivers has another key (what h depends on).
    """
    rec = chain.force_record("smooth")
    monkeypatch.setattr(hybrid, "_IMPULSE_MEMO", Memo(4, "test impulse responses"))
    fresh = Chain(load(None))
    h, losses = fresh.impulse_responses(rec)
    again = Chain(load(None))

    def no_read(*a, **k):
        raise AssertionError("the mobilities were read again")
    monkeypatch.setattr(again, "_grid_mobility", no_read)
    h2, losses2 = again.impulse_responses(rec)
    assert h2 is h and losses2 is losses and not h2.flags.writeable
    monkeypatch.setattr(hybrid, "_IMPULSE_MEMO", Memo(4, "test impulse responses"))
    np.testing.assert_array_equal(Chain(load(None)).impulse_responses(rec)[0], h)
    other = Chain(load(None, {"receivers.y": [0.0, 8.0, 16.0, 24.0]}))
    key = fresh._grid_key(rec.fs, rec.sleeper_x, rec.load_offsets)[0]
    assert other._grid_key(rec.fs, rec.sleeper_x, rec.load_offsets)[0] != key


def test_a_high_mode_cutoff_without_defects_predicts():
    """Modes to 6 kHz without any defect (no impact rate): every excitation runs.

    Issue 24 item 2: the track's default step ignored the cut-off (0.25 ms) and the chain
    stopped with "dt = 0.00025 s is too coarse for mode_cutoff = 6000.0 Hz". The levels
    must agree with the 3 kHz default to the convergence the track docs give for the cut-off
    (0.11 % rms in the forces: well inside 0.5 dB), in every band of the unevenness and total
    responses and up to 100 Hz for the smooth one (above, the smooth-track levels are the
    element-passing artefact, 50 dB below the total: README, Limitations).
    """
    few = {"receivers.names": ["g08"], "receivers.x": [0.0], "receivers.y": [8.0],
           "receivers.z": [0.0], "simulation.laps": 2}
    hi = predict(None, dict(few, **{"track.mode_cutoff": 6000.0}), velocity=False)
    lo = predict(None, few, velocity=False)
    for exc in ("smooth", "unevenness", "total"):
        a, b = hi.bands[exc].levels, lo.bands[exc].levels
        assert np.all(np.isfinite(a)) and a.shape == b.shape
        keep = np.asarray(hi.bands[exc].bands.nominal) <= (100.0 if exc == "smooth" else 1e9)
        np.testing.assert_allclose(a[keep], b[keep], atol=0.5, err_msg=exc)
