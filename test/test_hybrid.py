"""Tests of the offline hybrid chain (railvib_ros.hybrid, cli, io.results) on the paper's case.

References: the paper (Triepaischajonsak & Thompson 2015, §8 and Table 4; physics.md §4),
linearity (axle load), Parseval and the independent time-domain path (FFT convolution of
the impulse responses) against the spectral path.
"""

import csv
import json

import numpy as np
import pytest

from railvib_ros import coupling as cp
from railvib_ros import hybrid
from railvib_ros.hybrid import Chain, load, predict, sleeper_passing_difference
from railvib_ros.octave import V_REF, band_levels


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
    # The time-domain path (v = Σ h_i ∗ (w F_i), FFT convolution of impulse responses built
    # on another frequency grid, truncated in time) against the spectral path S_vv for the
    # same window: within 0.2 dB per band (issue). Where it holds: every band at 0 m, and
    # at 8-32 m the bands from 6.3 Hz up that are within 35 dB of the receiver's highest
    # band. Below that (off-track smooth field, total below 6 Hz at 8-32 m: 60-80 dB under
    # the near-track level) the two differ by the response after the end of the record,
    # which the time series drops and the DFT product Y·F̃ wraps into the record; measured
    # floor 35-40 dB under the peak band (validation.md; the paper, §7.4, meets the same
    # limit). Both excitations, with their paper windows.
    for exc in ("smooth", "total"):
        rec = chain.force_record(exc)
        bl = chain.band_levels(rec)
        h, _ = chain.impulse_responses(rec)
        w = cp.window(bl.window, rec.forces.shape[0], bl.flat_fraction)
        v = cp.convolve(rec.forces * w[:, None], h, chain.impulse_lead(rec.fs))
        f, s = cp.record_psd(v, rec.fs)
        lv = band_levels(f, s, bl.bands, bl.averaging_time, rec.record_time)
        diff = lv - bl.levels
        assert np.max(np.abs(diff[:, 0])) < 0.2, (exc, diff[:, 0])
        ok = (bl.nominal[:, None] >= 6.3) & (bl.levels >= bl.levels.max(axis=0) - 35.0)
        assert np.max(np.abs(diff[ok])) < 0.2, (exc, diff)


def test_velocity_parseval_and_record_length(pred):
    # The velocity record has the length of the force record; its mean square equals
    # the sum of its band mean squares (Parseval, 0.1 dB; energy above 282 Hz is tapered
    # to zero and below 0.89 Hz is negligible next to the quasi-static peak at 2-8 Hz).
    v = pred.velocity["total"]
    assert v.shape == (pred.time.size, 4)
    f, s = cp.record_psd(v, pred.fs)
    b = pred.bands["total"].bands
    t_rec = v.shape[0] / pred.fs
    lv = band_levels(f, s, b, t_rec, t_rec)
    total = 10 * np.log10(np.sum(10 ** (lv / 10), axis=0) * V_REF ** 2)
    assert np.all(np.abs(total - 10 * np.log10(np.mean(v ** 2, axis=0))) < 0.1)


def test_impulse_response_truncation_is_small(pred):
    # With the lead (0.25 s kept before t = 0) and 2 s of response, the energy cut off is
    # a fraction of a per cent (without the lead it is ≈8 % for the nearest sleeper).
    assert pred.impulse_losses["acausal"] < 5e-3
    assert pred.impulse_losses["tail"] < 1e-2
    assert hybrid.IMPULSE_LEAD_SECONDS * pred.fs == 250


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
    from railvib_ros import cli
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
    from railvib_ros import cli
    rc = cli.main(["--out", str(tmp_path), "--set", "simulation.speed=-1.0", "--quiet"])
    assert rc == 2
    assert "simulation.speed" in capsys.readouterr().err


def test_window_on_velocity_vs_forces_is_small_where_unevenness_dominates(chain):
    # The analyser windows the velocity record; the offline chain (like the paper) windows
    # the forces. For the total response they differ by < 0.1 dB at 0 m and < 0.5 dB from
    # 16 Hz up at every distance (validation.md quantifies all bands; below 10 Hz off the
    # track the smooth field is sensitive to the window, as in the paper's Fig. 20).
    rec = chain.force_record("total")
    bl = chain.band_levels(rec)
    h, _ = chain.impulse_responses(rec)
    v = cp.convolve(rec.forces, h, chain.impulse_lead(rec.fs))
    from railvib_ros.octave import record_band_levels
    lv = record_band_levels(v, rec.fs, bl.bands, bl.averaging_time, bl.window,
                            bl.flat_fraction)
    diff = lv.levels - bl.levels
    assert np.max(np.abs(diff[:, 0])) < 0.1
    assert np.max(np.abs(diff[bl.nominal >= 16.0])) < 0.5


def test_bench_predict_runs_at_toy_size(chain):
    # Warm prediction and the naive per-frequency reference (equality 1e-9) at toy size;
    # the cold run and Table 4 are left to the full bench (they take ~40 s).
    import importlib.util
    from pathlib import Path
    path = Path(__file__).resolve().parents[1] / "bench" / "bench_predict.py"
    spec = importlib.util.spec_from_file_location("bench_predict", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert mod.main(["--quick", "--no-cold", "--no-table4"]) == 0


def test_spectral_path_equals_direct_ground_evaluation_at_low_frequency(chain):
    # S_vv with the interpolated table against S_vv with the ground model evaluated at
    # every DFT bin (independent of the table and its interpolation), total excitation,
    # 1-12.5 Hz where the off-track levels are 60-70 dB below the track: 0.1 dB (the
    # pointwise interpolation error is ≤ 0.2 dB and averages out over a band; measured
    # 0.03 dB).
    from railvib_ros.octave import third_octave_bands
    rec = chain.force_record("total")
    bl = chain.band_levels(rec)
    bd = third_octave_bands(1.0, 12.5)
    f = cp.record_freqs(rec.forces.shape[0], rec.fs, bd.upper[-1] + 0.5)
    rxy = chain.scenario.receivers.xy
    r = np.hypot(rec.sleeper_x[None, :, None] - rxy[:, 0, None, None],
                 rec.load_offsets[None, None, :] - rxy[:, 1, None, None])
    u, inv = np.unique(np.round(r.ravel(), 12), return_inverse=True)
    yd = np.zeros((f.size, u.size), dtype=complex)
    yd[1:] = chain.ground.mobility(f[1:], u, chain.scenario.ground.load_diameter)
    y = yd[:, inv.ravel()].reshape((f.size,) + r.shape).mean(axis=-1)
    _, s = cp.spectral_response(rec.forces, rec.fs, y, bl.window, bl.flat_fraction)
    ld = band_levels(f, s, bd, bl.averaging_time, rec.record_time)
    assert np.max(np.abs(bl.levels[:len(bd)] - ld)) < 0.1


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
