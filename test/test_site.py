"""The continuous site, judged by ObsPy rather than by our own code.

``railvib_site config/site_demo.yaml --duration 600`` is run once; then ObsPy reads its
miniSEED and StationXML, removes the response (evalresp) and must recover the ground truth
within 0.5 dB in every one-third octave band of the 4.5 Hz geophone's flat range; ObsPy's
classic STA/LTA must find every train and nothing between them. The StationXML response is
checked against evalresp stage by stage; the faults of ``site_faults.yaml`` against what each
does by hand.
"""

import csv
import math
from pathlib import Path

import numpy as np
import pytest
from scipy import signal

obspy = pytest.importorskip("obspy")

from obspy.signal.trigger import classic_sta_lta, trigger_onset  # noqa: E402

from railvib_ros import instruments as ins  # noqa: E402
from railvib_ros.cli import score as score_cli, site as site_cli  # noqa: E402
from railvib_ros.site import world as site  # noqa: E402
from railvib_ros.config import (ConfigError, DIGITISER_RATES, FAULT_KINDS,  # noqa: E402
                                INSTRUMENT_PRESETS, VEHICLE_PRESETS, load_scenario)

CONFIG = Path(__file__).resolve().parents[1] / "config"
DURATION = 600.0


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    """Write the 10-minute demo site with the console script's main(); return its directory."""
    out = tmp_path_factory.mktemp("site_demo")
    assert site_cli.main([str(CONFIG / "site_demo.yaml"), "--duration", str(DURATION),
                          "--out", str(out), "--quiet"]) == 0
    return out


def test_the_scorer_finds_the_baseline_trigger_perfect_on_the_demo_site(demo, tmp_path):
    """railvib_score --baseline: every train at every station, no false event, no miss.

    What test_classic_sta_lta_finds_every_train_and_nothing_between checks by hand with the
    same trigger; here through the scorer's matching, counted from events.csv.
    """
    out = tmp_path / "score"
    assert score_cli.main([str(demo), "--baseline", "--out", str(out)]) == 0
    rows = {r["kind"]: r for r in csv.DictReader(open(out / "score.csv"))}
    trains = {(r["station"], r["start"]) for r in csv.DictReader(open(demo / "events.csv"))
              if r["kind"] == "train"}
    assert len(trains) == 8 * 4          # eight trains (two whole ones), four stations
    r = rows["train"]
    assert (int(r["n_truth"]), int(r["tp"]), int(r["fp"]), int(r["fn"])) == (32, 32, 0, 0)
    # the trigger fires within 2 s before a train's first force sample (test above) or after
    assert -2.0 <= float(r["onset_median_s"]) and float(r["onset_p95_s"]) < 10.0
    assert (out / "baseline_detections.csv").is_file()


def _bands_db(x, fs, centres):
    """Band mean squares (dB) by Welch: an estimator sharing no code with railvib_ros.

    Hann window (SciPy's default, named), 8192-sample segments: a rectangular window leaks
    what the corrected record lacks below the pre-filter's corner into the 8-16 Hz bands
    (up to 1.2 dB; README).
    """
    f, p = signal.welch(x, fs=fs, window="hann", nperseg=8192)
    out = []
    for fc in centres:
        exact = 1000.0 * 10 ** (round(10 * math.log10(fc / 1000.0)) / 10.0)
        sel = (f >= exact * 10 ** -0.05) & (f < exact * 10 ** 0.05)
        out.append(10 * np.log10(p[sel].sum() * (f[1] - f[0])))
    return np.array(out)


def test_schema_names_match_the_objects():
    """The config's name lists are the presets and kinds the modules implement."""
    from railvib_ros.track.vehicle import VehicleParams
    assert sorted(INSTRUMENT_PRESETS) == sorted(ins.SENSOR_PRESETS)
    assert tuple(FAULT_KINDS) == ins.FAULT_KINDS
    assert tuple(DIGITISER_RATES) == ins.SUPPORTED_RATES
    for name in VEHICLE_PRESETS:
        VehicleParams.from_name(name)


def test_demo_files_and_codes(demo):
    """Four channels RV.S0x..HHZ at 1000 Hz, truth at GT, ≥ 5 mixed trains in events.csv."""
    st = obspy.read(str(demo / "data.mseed"))
    assert sorted(tr.id for tr in st) == ["RV.S0%d..HHZ" % i for i in range(4)]
    assert all(tr.stats.sampling_rate == 1000.0 and tr.stats.npts == 600000 for tr in st)
    assert all(tr.data.dtype == np.int32 for tr in st)
    gt = obspy.read(str(demo / "truth.mseed"))
    assert sorted(tr.id for tr in gt) == ["RV.S0%d.GT.HHZ" % i for i in range(4)]
    rows = list(csv.DictReader(open(demo / "events.csv")))
    assert {"kind", "start", "end", "station"} <= set(rows[0])
    trains = [r for r in rows if r["station"] == "S00" and r["kind"] == "train"]
    assert len(trains) >= 5 and {r["kind"] for r in rows} == {"train", "impact"}
    assert len({r["vehicle"] for r in trains}) >= 2 and len({r["speed_m_s"] for r in trains}) >= 4
    for r in trains:  # ISO 8601 UTC on the miniSEED time base
        assert st[0].stats.starttime <= obspy.UTCDateTime(r["start"]) < obspy.UTCDateTime(
            r["end"]) <= st[0].stats.endtime


def test_impact_rows_are_the_flat_trains_predicted_events_shifted(demo):
    """events.csv's impacts = ``predict``'s events of the wheel-flat train + its start time.

    The demo's one train with a flat is run alone through :func:`prediction.predict` (its own
    scenario: the train's overrides); its ``Prediction.events`` shifted by the train's
    timetable time must be the ``impact`` rows at every station (1 µs: the CSV's
    resolution). Independently, consecutive impacts of one flat are one wheel revolution
    apart, 2πR/v (R the coach's 0.46 m wheel radius: the passenger preset's), and the impacts
    lie inside their train's row.
    """
    from railvib_ros.site import traffic
    from railvib_ros.chain import prediction
    scn = load_scenario(CONFIG / "site_demo.yaml")
    flat = [t for t in traffic.trains(scn, DURATION) if t.flat_length > 0]
    assert len(flat) == 1
    tr = flat[0]
    pred = prediction.predict(scn, tr.overrides(), excitations=["total"], velocity=False)
    want = sorted(tr.time + e.time for e in pred.events["total"])
    assert len(want) >= 3
    rows = list(csv.DictReader(open(demo / "events.csv")))
    t0 = obspy.UTCDateTime(scn.values["site.start_time"])
    train_row = [r for r in rows if r["kind"] == "train" and r["station"] == "S00"
                 and abs(obspy.UTCDateTime(r["start"]) - t0 - tr.time) < 1e-6]
    assert len(train_row) == 1
    for sta in scn.values["site.stations"]:
        got = sorted(obspy.UTCDateTime(r["start"]) - t0 for r in rows
                     if r["kind"] == "impact" and r["station"] == sta)
        np.testing.assert_allclose(got, want, rtol=0, atol=1.5e-6)
    radius = 0.46
    np.testing.assert_allclose(np.diff(want), 2 * np.pi * radius / tr.speed, rtol=1e-6)
    a, b = (obspy.UTCDateTime(train_row[0][k]) - t0 for k in ("start", "end"))
    assert a < want[0] and want[-1] < b


def test_remove_response_recovers_truth_in_flat_band(demo):
    """ObsPy-corrected velocity = ground truth within 0.01 dB, bands 8 … 100 Hz, each channel.

    Hann-windowed Welch bands (:func:`_bands_db`). Differences come from the geophone's
    self-noise and the quantisation (both ≥ 18 dB below the quiet-rural background in these
    bands) and the bilinear realisation; measured 0.0023 dB at most (8 Hz), ≤ 0.001 dB from
    10 Hz up (README).
    """
    st = obspy.read(str(demo / "data.mseed"))
    inv = obspy.read_inventory(str(demo / "stations.xml"))
    gt = obspy.read(str(demo / "truth.mseed"))
    vel = st.copy().remove_response(inventory=inv, output="VEL",
                                    pre_filt=(1.0, 2.0, 300.0, 400.0), water_level=None,
                                    taper=False)
    centres = [8, 10, 12.5, 16, 20, 25, 31.5, 40, 50, 63, 80, 100]
    for tr in vel:
        g = gt.select(station=tr.stats.station)[0]
        cut = slice(20000, 580000)  # away from the deconvolution's wrap-around at the ends
        diff = (_bands_db(tr.data[cut], 1000.0, centres)
                - _bands_db(g.data[cut], 1000.0, centres))
        assert np.max(np.abs(diff)) < 0.01, (tr.id, diff)


def test_classic_sta_lta_finds_every_train_and_nothing_between(demo):
    """Trigger with ObsPy's classic STA/LTA (1 s / 20 s, on 4, off 1.5), corrected velocity.

    Trigger input: the velocity band-passed to the geophone's flat range (5 … 100 Hz), the
    trigger's own filter. Every train raises one trigger at every station; every trigger
    starts within [start − 2 s, end] of a train: the frequency-domain correction is acausal,
    and at 0 m the 6 mm/s pass-by leaks above the 0.1 µm/s background up to ~1 s early.
    """
    st = obspy.read(str(demo / "data.mseed"))
    inv = obspy.read_inventory(str(demo / "stations.xml"))
    vel = st.copy().remove_response(inventory=inv, output="VEL",
                                    pre_filt=(2.0, 4.0, 300.0, 400.0), water_level=None)
    vel.filter("bandpass", freqmin=5.0, freqmax=100.0, corners=4)
    rows = list(csv.DictReader(open(demo / "events.csv")))
    t0 = st[0].stats.starttime
    for tr in vel:
        trains = [(obspy.UTCDateTime(r["start"]) - t0, obspy.UTCDateTime(r["end"]) - t0)
                  for r in rows if r["station"] == tr.stats.station and r["kind"] == "train"]
        df = tr.stats.sampling_rate
        cft = classic_sta_lta(tr.data, int(1.0 * df), int(20.0 * df))
        on = [a / df for a, _ in trigger_onset(cft, 4.0, 1.5)]
        hits = [[t for t in on if s - 2.0 <= t <= e] for s, e in trains]
        assert all(len(h) == 1 for h in hits), (tr.id, trains, on)
        assert len(on) == len(trains), (tr.id, trains, on)


def test_stationxml_response_equals_our_chain_by_evalresp(demo):
    """The StationXML by evalresp (ObsPy) = our Response, 0.01 dB and 0.1°, 1 … 400 Hz."""
    inv = obspy.read_inventory(str(demo / "stations.xml"))
    scn = load_scenario(CONFIG / "site_demo.yaml")
    ours = site.site_channels(scn)[0].response
    resp = inv.select(station="S00")[0][0][0].response
    f = np.logspace(0, math.log10(400.0), 60)
    ev = resp.get_evalresp_response_for_frequencies(f, output="VEL")
    h = ours.response(f)
    np.testing.assert_allclose(20 * np.log10(np.abs(ev)), 20 * np.log10(np.abs(h)), atol=0.01)
    dphi = np.angle(ev / h, deg=True)
    assert np.max(np.abs(dphi)) < 0.1
    assert abs(resp.instrument_sensitivity.value / ours.sensitivity - 1) < 1e-9
    before = resp.instrument_sensitivity.value
    resp.recalculate_overall_sensitivity(ours.sensitivity_frequency)
    assert abs(resp.instrument_sensitivity.value / before - 1) < 1e-6


def test_decimating_channel_stationxml_magnitude_by_evalresp():
    """With a decimation FIR (1000 → 500 Hz) evalresp's |H| equals ours in the pass band."""
    from railvib_ros.io.seismo import _obspy_response
    dig = ins.Digitiser(sample_rate=500.0)
    ours = dig.response(ins.sensor_preset("geophone_10hz"), 1000.0)
    resp = _obspy_response(ours, 1000.0)
    f = np.linspace(2.0, 0.4 * 500.0, 80)
    ev = resp.get_evalresp_response_for_frequencies(f, output="VEL")
    np.testing.assert_allclose(20 * np.log10(np.abs(ev)), 20 * np.log10(np.abs(
        ours.response(f))), atol=0.01)


def test_site_noise_between_trains_is_the_documented_spectrum(demo):
    """Between trains (60 … 120 s) the truth is quiet-rural noise: its bands within 1.5 dB.

    60 s of noise, Welch with 8192-point segments: from the 10 Hz band up ≥ 19 bins × ~7
    independent segments, a standard deviation of ≤ 0.4 dB (the seeds are fixed; 1.5 dB is
    nearly 4 of them).
    """
    gt = obspy.read(str(demo / "truth.mseed"))
    fc, lv = ins.SITE_NOISE["quiet_rural"]
    centres = [10.0, 20.0, 50.0, 100.0, 200.0]
    want = np.interp(np.log10(centres), np.log10(fc), lv)
    for tr in gt:
        got = _bands_db(tr.data[60000:120000], 1000.0, centres) + 180.0  # re (1e-9 m/s)²
        assert np.max(np.abs(got - want)) < 1.5, (tr.id, got - want)
    st = obspy.read(str(demo / "data.mseed"))
    for tr in st:  # never silence: hundreds of counts of background
        assert np.std(tr.data[60000:120000]) > 3.0


def test_same_scenario_and_seeds_give_the_same_samples():
    """Two runs of a short site are identical to the sample; a new site seed changes them."""
    scn = load_scenario(CONFIG / "site_demo.yaml", {"traffic.times": [5.0],
                                                    "traffic.wheel_flats": [],
                                                    "traffic.vehicles": ["freight"],
                                                    "traffic.speeds": [30.0]})
    a, b = site.run_site(scn, 20.0), site.run_site(scn, 20.0)
    np.testing.assert_array_equal(a.digitised.counts, b.digitised.counts)
    np.testing.assert_array_equal(a.truth, b.truth)
    c = site.run_site(scn.with_overrides({"site.seed": 2}), 20.0)
    assert not np.array_equal(a.digitised.counts, c.digitised.counts)


@pytest.mark.parametrize("rate", [1000.0, 500.0])
def test_site_stream_in_blocks_gives_the_offline_samples(rate):
    """Fed in uneven blocks, SiteStream gives run_site's samples bit for bit.

    With every fault kind inside the window, a drifting clock and (500 Hz) the FIR; two
    trains, which run_site computes on two threads and the stream in line.
    """
    scn = load_scenario(CONFIG / "site_faults.yaml", {
        "traffic.times": [3.0, 12.0], "traffic.wheel_flats": [],
        "traffic.vehicles": ["freight", "passenger"], "traffic.speeds": [30.0, 30.0],
        "digitiser.sample_rate": rate, "analysis.band_max": 160.0,
        "faults.starts": [4.0, 2.0, 9.0, 6.0, 0.0, 5.0, 1.0, 3.0, 2.0],
        "faults.durations": [0.5, 5.0, 2.0, 3.0, 20.0, 2.0, 10.0, 4.0, 10.0]})
    whole = site.run_site(scn, 20.0)
    st = site.SiteStream(scn, 20.0)
    rng = np.random.default_rng(4)
    sizes = list(rng.integers(1, 1500, size=40))
    blocks, left = [], 20000
    for n in sizes:
        n = min(int(n), left)
        if n == 0:
            break
        blocks.append(st.advance(n))
        left -= n
    if left:
        blocks.append(st.advance(left))
    blocks.append(st.finish())
    np.testing.assert_array_equal(np.concatenate([b.truth for b in blocks]), whole.truth)
    for key in ("counts", "clipped", "true_times", "clock_times"):
        np.testing.assert_array_equal(
            np.concatenate([getattr(b.digitised, key) for b in blocks]),
            getattr(whole.digitised, key))
    np.testing.assert_array_equal(np.concatenate([b.valid for b in blocks]), whole.valid)


@pytest.mark.parametrize("components", [["z"], ["x", "y", "z"]])
def test_station_recorders_together_give_the_one_recorder_samples(components):
    """One StationRecorder per station, fed the world's truth, gives run_site's samples.

    Every fault kind acts inside the window (their spikes are drawn per fault of the whole
    list), two receivers share a station, and (triaxial) a misorientation turns a
    receiver's horizontal pair: each recorder sees only its own channels, so the stations
    together must equal one recorder of every channel bit for bit.
    """
    scn = load_scenario(CONFIG / "site_faults.yaml", {
        "traffic.times": [3.0], "traffic.wheel_flats": [], "traffic.vehicles": ["freight"],
        "traffic.speeds": [30.0], "receivers.components": components,
        "site.stations": ["S00", "S01", "S01", "S03"],
        "faults.starts": [4.0, 2.0, 9.0, 6.0, 0.0, 5.0, 1.0, 3.0, 2.0],
        "faults.durations": [0.5, 5.0, 2.0, 3.0, 20.0, 2.0, 10.0, 4.0, 10.0],
        # one single car needs only the default reach; vertical only, the demo's ground
        # responses (cached by the demo fixture) serve as they are
        **({} if components == ["z"] else {"ground.table_max_distance": 100.0})})
    whole = site.run_site(scn, 20.0)
    world = site.SiteWorld(scn, 20.0)
    recorders = {}
    for sta in ("S00", "S01", "S03"):
        idx = site.station_channels(world.channels, sta)
        recorders[sta] = (idx, site.StationRecorder(scn, world.channels, idx, world.fs))
    assert sorted(c for idx, _ in recorders.values() for c in idx) == \
        list(range(len(world.channels)))
    parts = {sta: [] for sta in recorders}
    for n in (7000, 1, 12999):
        start = world.pos
        truth = world.advance(n)
        for sta, (idx, rec) in recorders.items():
            parts[sta].append(rec.record(start, truth[:, idx]))
    for sta, (idx, rec) in recorders.items():
        parts[sta].append(rec.finish(world.pos))
        counts = np.concatenate([b.digitised.counts for b in parts[sta]])
        valid = np.concatenate([b.valid for b in parts[sta]])
        np.testing.assert_array_equal(counts, whole.digitised.counts[:, idx])
        np.testing.assert_array_equal(valid, whole.valid[:, idx])
    with pytest.raises(ValueError, match="station = 'S02' has no receivers"):
        site.station_channels(world.channels, "S02")


@pytest.fixture(scope="module")
def faulty():
    """Compute the faults site in memory (the same chain as railvib_site)."""
    return site.run_site(load_scenario(CONFIG / "site_faults.yaml"), DURATION)


def test_every_fault_kind_is_scheduled(faulty):
    """site_faults.yaml schedules each kind of instruments.FAULT_KINDS."""
    assert sorted({f.kind for f in faulty.faults}) == sorted(ins.FAULT_KINDS)


def test_faults_site_is_the_demo_site_with_its_wheel_flat(faulty):
    """site_faults.yaml = site_demo.yaml's site and traffic (the defect too) plus faults.

    The trains (times, vehicles, speeds, seeds, flats) are the demo's, so the wheel-flat
    train's impacts are in events.csv while faults act; they are the impacts its record
    gives (one flat revolution 2πR/v apart: 2π·0.46 m / 35 m/s, to the µs of the ISO text).
    """
    from railvib_ros.site import traffic
    demo = load_scenario(CONFIG / "site_demo.yaml")
    assert traffic.trains(demo, DURATION) == faulty.trains
    flat = [k for k, tr in enumerate(faulty.trains) if tr.flat_length > 0]
    assert len(flat) == 1 and faulty.trains[flat[0]].flat_length == 0.05
    rows = [r for r in faulty.events() if r["kind"] == "impact" and r["station"] == "S00"]
    assert len(rows) == len(faulty.train_events[flat[0]]) >= 2
    starts = [obspy.UTCDateTime(r["start"]) for r in rows]
    period = 2 * math.pi * 0.46 / faulty.trains[flat[0]].speed
    assert all(abs((b - a) - period) < 2e-6 for a, b in zip(starts, starts[1:]))


def test_faults_as_recorded(faulty, tmp_path):
    """Each fault does what it says, judged on the written miniSEED where it shows there."""
    from railvib_ros.io import seismo
    seismo.write_site(faulty, tmp_path)
    st = obspy.read(str(tmp_path / "data.mseed"))
    fs = 1000.0
    # clock: 4 ms fast at t = 0; the stamps of sample n are 0.004 + n/fs
    assert abs((st.select(station="S01")[0].stats.starttime
                - obspy.UTCDateTime("2026-01-01T00:00:00Z")) - 0.004) < 1e-6
    # dropout on S00 at 60 s for 2.5 s: one gap of 2.5 s in ObsPy's view
    gaps = st.select(station="S00").get_gaps()
    assert len(gaps) == 1 and abs(gaps[0][6] - 2.5) < 2.0 / fs
    d = faulty.digitised
    t = d.true_times
    counts = d.counts.astype(float)
    # dead S02 in [300, 360): zeros;  stuck S03 in [400, 445): one value
    # dead S02 in [300, 360): the recorder's own white noise, 2^23/(√2·10^6.5) counts rms
    # (plus 1/12 count² of rounding), not the sensor's;  stuck S03 in [400, 445): the count
    # delivered last before the window, held
    m = (t >= 300) & (t < 360)
    rms = 2 ** 23 / (math.sqrt(2) * 10 ** 6.5)
    assert abs(np.std(counts[m, 2]) / math.sqrt(rms ** 2 + 1 / 12) - 1) < 0.03
    assert abs(np.mean(counts[m, 2])) < 0.1
    m = (t >= 400) & (t < 445)
    first = np.flatnonzero(m)[0]
    assert (counts[m, 3] == counts[first - 1, 3]).all()
    # spikes on S01 in [125, 155): single samples 0.2 full scale off their neighbours
    m = (t >= 125) & (t < 155)
    big = np.abs(np.diff(counts[:, 1])) > 0.1 * ins.Digitiser().max_count
    assert big[m[1:]].any() and not big[~m[1:] & ~m[:-1]].any()
    # hum on S01: a 50 Hz line >= 30 dB above the neighbouring bins between trains
    f, p = signal.welch(counts[60000:120000, 1], fs=fs, nperseg=10000)
    k = np.argmin(np.abs(f - 50.0))
    assert 10 * np.log10(p[k] / np.median(p[k - 20:k - 5])) > 30.0

    def expected(c):
        """Return the counts of unfaulted channel c: truth through the sensor, at t."""
        ch = faulty.channels[c]
        volts = ch.sensor.apply(faulty.truth[:, c], fs)[0]
        return np.interp(t, np.arange(volts.size) / fs, volts) * ch.digitiser.counts_per_volt
    # polarity S03 in [500, 600): the data anti-correlate with the truth (train at 520 s)
    e3 = expected(3)
    m = (t >= 515) & (t < 530)
    assert np.corrcoef(counts[m, 3], e3[m])[0, 1] < -0.99
    m = (t >= 305) & (t < 320)   # before it: the same sign
    assert np.corrcoef(counts[m, 3], e3[m])[0, 1] > 0.99
    # misorientation S02 in [200, 300), tilt 30°: the train at 215 s is recorded x cos 30°
    # (no horizontal motion is modelled yet). Tolerance 1 %: the expected counts are
    # interpolated linearly at the drifting sample times (fractions of a sample off the
    # model grid), which attenuates the record's 50-150 Hz content by up to ~1 %.
    e2 = expected(2)
    m = (t >= 214) & (t < 222)
    slope = np.dot(counts[m, 2], e2[m]) / np.dot(e2[m], e2[m])
    assert abs(slope / math.cos(math.radians(30.0)) - 1) < 0.01
    # gain drift S00 in [100, 600), -30 % at its end: the train at 420 s is recorded x
    # (1 - 0.3 (t - 100)/500), fitted as gain · expected with the gain's closed form. The
    # expected counts by a cubic spline at the drifting sample times (linear interpolation
    # attenuates the 0 m record's high frequencies by ~3 %; the spline by < 0.5 %)
    from scipy.interpolate import CubicSpline
    ch0 = faulty.channels[0]
    volts = ch0.sensor.apply(faulty.truth[:, 0], fs)[0]
    i0, i1 = 419000, 431000
    m = (t >= 420) & (t < 430) & faulty.valid[:, 0]
    e0 = CubicSpline(np.arange(i0, i1) / fs, volts[i0:i1])(t[m])
    e0 *= ch0.digitiser.counts_per_volt
    g = 1 - 0.3 * (t[m] - 100.0) / 500.0
    slope = np.dot(counts[m, 0], g * e0) / np.dot(g * e0, g * e0)
    assert abs(slope - 1) < 0.01
    # clock jump S01 in [300, 360), +0.25 s: the trace of those samples starts 0.25 s after
    # the recorder's stamp of the sample at 300 s (4 ms + 20 ppm)
    trs = [tr for tr in st.select(station="S01")
           if abs(tr.stats.starttime - obspy.UTCDateTime("2026-01-01T00:05:00Z")) < 1.0]
    assert len(trs) == 1
    want = 300.0 * (1 + 20e-6) + 0.004 + 0.25
    assert abs((trs[0].stats.starttime - obspy.UTCDateTime("2026-01-01T00:00:00Z")) - want) \
        < 1.5 / fs
    assert abs(trs[0].stats.npts - 60000 * (1 + 20e-6)) <= 1   # the clock runs 20 ppm fast


def _fault_rows_by_hand():
    """(kind, station, start s, end s, amplitude) per fault of site_faults.yaml, by reading it.

    Receivers geophone_00m ... geophone_32m are stations S00 ... S03 (one each).
    """
    import yaml
    f = yaml.safe_load(open(CONFIG / "site_faults.yaml"))["/**"]["ros__parameters"]["faults"]
    sta = {"geophone_00m": "S00", "geophone_08m": "S01", "geophone_16m": "S02",
           "geophone_32m": "S03"}
    return sorted((k, sta[r], s, s + d, a) for k, r, s, d, a in zip(
        f["kinds"], f["receivers"], f["starts"], f["durations"], f["amplitudes"]))


@pytest.fixture(scope="module")
def faulty_dir(faulty, tmp_path_factory):
    """Write the faults site as railvib_site writes it; return its directory."""
    from railvib_ros.io import seismo
    out = tmp_path_factory.mktemp("site_faults")
    seismo.write_site(faulty, out)
    return out


def test_fault_rows_in_events_csv_by_pandas(faulty_dir):
    """Every injected fault is a row of events.csv, read by pandas (an outside reader).

    The first six columns are the old ones (old readers work); each fault's kind, station,
    channel, window and amplitude are those of site_faults.yaml read by hand.
    """
    pd = pytest.importorskip("pandas")
    ev = pd.read_csv(faulty_dir / "events.csv", keep_default_na=False)
    assert list(ev.columns[:6]) == ["kind", "start", "end", "station", "vehicle", "speed_m_s"]
    assert {"channel", "amplitude", "unit", "detail"} <= set(ev.columns)
    faults = ev[ev["kind"].isin(FAULT_KINDS)]
    t0 = pd.Timestamp("2026-01-01T00:00:00Z")
    got = sorted((r.kind, r.station, (pd.Timestamp(r.start) - t0).total_seconds(),
                  (pd.Timestamp(r.end) - t0).total_seconds(),
                  float(r.amplitude) if r.amplitude != "" else 0.0)
                 for r in faults.itertuples())
    assert got == _fault_rows_by_hand()
    assert set(faults["kind"]) == set(FAULT_KINDS)
    assert all(faults["channel"] == "RV." + faults["station"] + "..HHZ")
    units = dict(zip(faults["kind"], faults["unit"]))
    assert units["clock_jump"] == "s" and units["gain_drift"] == "relative"
    assert units["hum"] == "V" and units["dead"] == ""


def _flags_per_channel(path, tmp_path):
    """get_flags of each channel's records of a miniSEED file (split by the fixed header)."""
    from obspy.io.mseed.util import get_flags
    data = Path(path).read_bytes()
    parts = {}
    for off in range(0, len(data), 4096):
        rec = data[off:off + 4096]
        parts.setdefault(rec[8:13].decode().strip(), []).append(rec)
    out = {}
    for sta, recs in parts.items():
        p = tmp_path / f"{sta}.mseed"
        p.write_bytes(b"".join(recs))
        out[sta] = get_flags(str(p))
    return out


def test_quality_flags_read_back_by_obspy(faulty_dir, tmp_path):
    """The recorder's flags in data.mseed, read by obspy.io.mseed.util.get_flags.

    S00's dropout: missing/padded data on the records either side of it (two); S01's clock
    jump (0.25 s): "clock locked" cleared on its records, the others locked, and the timing
    quality 100 − 20·lg(0.25 s/1 µs) → 0 there, 100 elsewhere; no clipping on this site.
    """
    flags = _flags_per_channel(faulty_dir / "data.mseed", tmp_path)
    assert sorted(flags) == ["S00", "S01", "S02", "S03"]
    for sta, f in flags.items():
        q, io = f["data_quality_flags_counts"], f["io_and_clock_flags_counts"]
        n = f["record_count"]
        assert q["amplifier_saturation"] == q["digitizer_clipping"] == 0
        assert q["missing_padded_data"] == (2 if sta == "S00" else 0)
        tq = f["timing_quality"]
        if sta == "S01":
            assert 0 < io["clock_locked"] < n and tq["min"] == 0 and tq["max"] == 100
        else:
            assert io["clock_locked"] == n and tq["min"] == 100


def test_live_recording_flags_clipping_and_dropouts(tmp_path):
    """write_live (railvib_record --mseed): the flags SensorRaw tells, read by get_flags.

    Three blocks of 5000 samples of two channels; channel HHZ delivers nothing in the second
    (a dropout), channel HHN clips in the third: HHZ's records either side of its gap carry
    missing/padded data, HHN's last records saturation; no clock flag (the blocks leave
    ``clock_state`` CLOCK_UNKNOWN, the default: nothing known, nothing written).
    """
    pytest.importorskip("rclpy")
    from obspy.io.mseed.util import get_flags
    from railvib_ros.io import seismo
    from railvib_ros.msg import ChannelResponse, SensorInfo, SensorRaw
    ids = ["RV.S00..HHZ", "RV.S00..HHN"]
    rng = np.random.default_rng(1)
    raw = []
    for k in range(3):
        m = SensorRaw()
        m.header.stamp.sec, m.header.stamp.nanosec = 1767225600 + 5 * k, 0
        m.sequence, m.first_sample, m.n_samples, m.sample_rate = k, 5000 * k, 5000, 1000.0
        m.channel_ids = ids
        m.receiver_names = ["a", "b"]
        counts = rng.integers(-1000, 1000, size=(5000, 2)).astype(np.int32)
        valid = np.ones((5000, 2), dtype=np.uint8)
        clipped = np.zeros((5000, 2), dtype=np.uint8)
        if k == 1:
            valid[:, 0] = 0
        if k == 2:
            clipped[2000:2100, 1] = 1
            counts[2000:2100, 1] = 2 ** 23 - 1
        m.counts = counts.ravel().tolist()
        m.valid = valid.ravel().tobytes()
        m.clipped = clipped.ravel().tobytes()
        raw.append(m)
    info = SensorInfo()
    info.header.stamp.sec = 1767225600
    for sid in ids:
        r = ChannelResponse()
        r.channel_id, r.receiver_name, r.sensor = sid, "a", "ideal"
        r.normalization_factor, r.normalization_frequency = 1.0, 1.0
        r.sensor_gain, r.digitiser_gain, r.decimation_factor = 1.0, 1.0, 1
        r.sample_rate, r.sensitivity, r.sensitivity_frequency = 1000.0, 1.0, 1.0
        info.channels.append(r)
    seismo.write_live(tmp_path / "live", info, raw)
    data = (tmp_path / "live" / "data.mseed").read_bytes()
    parts = {}
    for off in range(0, len(data), 4096):
        rec = data[off:off + 4096]
        parts.setdefault(rec[15:18].decode(), []).append(rec)
    flags = {}
    for cha, recs in parts.items():
        p = tmp_path / f"{cha}.mseed"
        p.write_bytes(b"".join(recs))
        flags[cha] = get_flags(str(p))
    z, n = flags["HHZ"], flags["HHN"]
    assert z["data_quality_flags_counts"]["missing_padded_data"] == 2
    assert z["data_quality_flags_counts"]["amplifier_saturation"] == 0
    assert n["data_quality_flags_counts"]["missing_padded_data"] == 0
    assert 0 < n["data_quality_flags_counts"]["amplifier_saturation"] < n["record_count"]
    assert z["io_and_clock_flags_counts"]["clock_locked"] == 0


def test_live_recording_flags_the_clock_as_sensorraw_tells(tmp_path):
    """write_live: "clock locked" and the timing quality of each block's clock state.

    Four blocks of 2 s of one channel, the recorder's clock locked, then unlocked for two
    blocks 0.25 s ahead (a clock jump: timing quality 0, given by the publisher), then
    locked again: three traces (a trace has one clock state), the second starting at its
    block's stamp; each record read back alone by get_flags is "clock locked" exactly
    when it lies outside the unlocked blocks, and its blockette 1001 carries its block's
    quality.
    """
    pytest.importorskip("rclpy")
    from obspy.io.mseed.util import get_flags
    from railvib_ros.io import seismo
    from railvib_ros.msg import ChannelResponse, SensorInfo, SensorRaw
    t0, n, fs = 1767225600, 2000, 1000.0
    state = [SensorRaw.CLOCK_LOCKED, SensorRaw.CLOCK_UNLOCKED, SensorRaw.CLOCK_UNLOCKED,
             SensorRaw.CLOCK_LOCKED]
    step = [0.0, 0.25, 0.25, 0.0]
    rng = np.random.default_rng(2)
    raw = []
    for k in range(4):
        m = SensorRaw()
        stamp = t0 + 2 * k + step[k]
        m.header.stamp.sec = int(stamp)
        m.header.stamp.nanosec = int(round((stamp - int(stamp)) * 1e9))
        m.sequence, m.first_sample, m.n_samples, m.sample_rate = k, n * k, n, fs
        m.channel_ids, m.receiver_names = ["RV.S01..HHZ"], ["a"]
        m.counts = rng.integers(-1000, 1000, size=n).astype(np.int32).tolist()
        m.valid = bytes([1]) * n
        m.clipped = bytes(n)
        m.clock_state, m.timing_quality = state[k], (0 if step[k] else 100)
        raw.append(m)
    info = SensorInfo()
    info.header.stamp.sec = t0
    r = ChannelResponse()
    r.channel_id, r.receiver_name, r.sensor = "RV.S01..HHZ", "a", "ideal"
    r.normalization_factor, r.normalization_frequency = 1.0, 1.0
    r.sensor_gain, r.digitiser_gain, r.decimation_factor = 1.0, 1.0, 1
    r.sample_rate, r.sensitivity, r.sensitivity_frequency = fs, 1.0, 1.0
    info.channels.append(r)
    seismo.write_live(tmp_path / "live", info, raw)
    path = tmp_path / "live" / "data.mseed"
    st = obspy.read(str(path))
    assert [tr.stats.npts for tr in st] == [n, 2 * n, n]
    # the stamps to the µs miniSEED keeps
    np.testing.assert_allclose([tr.stats.starttime.timestamp - t0 for tr in st],
                               [0.0, 2.25, 6.0], atol=2e-6)
    data = path.read_bytes()
    seen, done = set(), 0            # records in the order of the traces: samples so far
    for off in range(0, len(data), 4096):
        one = tmp_path / "one.mseed"
        one.write_bytes(data[off:off + 4096])
        unlocked = n <= done < 3 * n
        f = get_flags(str(one))
        assert f["io_and_clock_flags_counts"]["clock_locked"] == (0 if unlocked else 1), done
        assert f["timing_quality"]["min"] == (0 if unlocked else 100), done
        done += obspy.read(str(one))[0].stats.npts
        seen.add(unlocked)
    assert seen == {True, False}


def test_clipping_sets_the_saturation_flags(tmp_path):
    """A 1 mV full scale clips the pass-by at 0 m: its records carry the saturation flags."""
    from railvib_ros.io import seismo
    scn = load_scenario(CONFIG / "site_demo.yaml", {
        "traffic.times": [2.0],
        "traffic.wheel_flats": [], "traffic.vehicles": ["passenger"], "traffic.speeds": [25.0],
        "digitiser.full_scale": 0.001})
    rec = site.run_site(scn, 15.0)
    seismo.write_site(rec, tmp_path / "site")
    flags = _flags_per_channel(tmp_path / "site" / "data.mseed", tmp_path)
    q = flags["S00"]["data_quality_flags_counts"]
    assert q["amplifier_saturation"] == q["digitizer_clipping"] > 0
    assert flags["S00"]["io_and_clock_flags_counts"]["clock_locked"] == \
        flags["S00"]["record_count"]


def test_truth_csv_is_the_assessment_of_truth_mseed(faulty_dir):
    """truth.csv: per train and receiver; its PPV is max |v| of truth.mseed in its window.

    Read back with ObsPy (an outside reader of the ground truth) and pandas; the levels are
    the analyser's (0 OK, 1 WARN, 2 ERROR) with their names; a train whose KB_Fmax is above
    A_o (3, residential by day) is an ERROR.
    """
    pd = pytest.importorskip("pandas")
    tc = pd.read_csv(faulty_dir / "truth.csv", keep_default_na=False)
    n_trains = len(load_scenario(CONFIG / "site_faults.yaml").values["traffic.times"])
    assert len(tc) == n_trains * 4
    st = obspy.read(str(faulty_dir / "truth.mseed"))
    for r in tc.itertuples():
        tr = st.select(station=r.station)[0]
        seg = tr.slice(obspy.UTCDateTime(r.start), obspy.UTCDateTime(r.end))
        assert abs(np.abs(seg.data).max() / r.ppv_m_s - 1) < 1e-5
        assert r.level_name == ("OK", "WARN", "ERROR")[r.level]
        if r.kb_fmax > 3.0:
            assert r.level == 2
    assert (tc.groupby("train")["ppv_m_s"].idxmax().map(tc["station"]) == "S00").all()


def test_the_truth_itself_scores_one_on_the_faults_site(faulty_dir, tmp_path):
    """events.csv and truth.csv rows written back as detections: F1 = 1 on every kind."""
    from railvib_ros.monitoring import score
    truth, _ = score.read_truth(faulty_dir)
    kinds = {x.kind for x in truth}
    assert set(FAULT_KINDS) | {"train", "impact", "kb_fmax", "ppv", "vdb"} <= kinds
    dets = score.write_detections(tmp_path / "d.csv", truth)
    out = tmp_path / "score"
    assert score_cli.main([str(faulty_dir), str(dets), "--out", str(out)]) == 0
    rows = {r["kind"]: r for r in csv.DictReader(open(out / "score.csv"))}
    assert set(rows) == kinds
    for r in rows.values():
        assert float(r["f1"]) == 1.0 and int(r["fp"]) == int(r["fn"]) == 0
        if r["kind"] in ("kb_fmax", "ppv", "vdb", "exceedance"):
            assert float(r["value_p95"]) == 0.0


def test_baselines_find_each_fault_they_are_built_for(faulty_dir, tmp_path):
    """railvib_score --baseline on site_faults: each fault a health check targets is found.

    Flat line (stuck, dead), spikes, 50 Hz hum and polarity: recall 1 (the one injected
    fault of the kind is matched); the train trigger misses at most one train per station
    (the one under the dead channel's window). Precision is what it is (reported, not
    asserted: the baseline to beat).
    """
    out = tmp_path / "score"
    assert score_cli.main([str(faulty_dir), "--baseline", "--out", str(out)]) == 0
    rows = {r["kind"]: r for r in csv.DictReader(open(out / "score.csv"))}
    for kind in ("stuck", "dead", "spike", "hum", "polarity"):
        assert int(rows[kind]["n_truth"]) == 1 and int(rows[kind]["tp"]) == 1, kind
    n = len(load_scenario(CONFIG / "site_faults.yaml").values["traffic.times"]) * 4
    assert int(rows["train"]["n_truth"]) == n and int(rows["train"]["tp"]) >= n - 4
    dets = list(csv.DictReader(open(out / "baseline_detections.csv")))
    assert {d["kind"] for d in dets} >= {"train", "stuck", "dead", "spike", "hum", "polarity"}


def test_wheel_flat_baseline_finds_the_flat_near_the_track_and_none_without_it(
        faulty_dir, tmp_path):
    """baseline_wheel_flats on site_faults, and on the flat's train alone without the flat.

    Physics: the flat's impacts (≈ 490 kN, the wheel leaving the rail) are broadband; above
    the rumble (180-320 Hz) they make the envelope at the station on the track (S00, y = 0)
    impulsive, and that band carries the train there (> 10 × its noise) for about half of
    the 4.1 s the flat wheel is on the modelled track: recall ≥ 0.3 of its 50 impacts at
    S00, every detection an impact (the comb's period 2πR/v is the flat's), late by the
    recorder's clock error there (site_faults.yaml: 4 ms + 20 ppm × 216 s = 8.3 ms ahead)
    and by less than 10 ms more (the comb is phased at the loudest arrival: the impact
    within v·T/2 = 1.4 m of the station, the wave's path and rise to its envelope's peak).
    The stations 8 m and more away do not decide (none there), and the same train (its
    unevenness seed, speed and vehicle: the timetable's fourth, seed 1 + 3) without the
    flat, alone on a 45 s site, gives no impact at all: what is found is the flat, not the
    train.
    """
    from railvib_ros.monitoring import score
    from railvib_ros.io import seismo
    truth, _ = score.read_truth(faulty_dir)
    dets = score.baseline_wheel_flats(faulty_dir)
    assert {d.station for d in dets} == {"S00"}
    (s,) = score.score([x for x in truth if x.kind == "impact" and x.station == "S00"], dets)
    assert s.n_truth == 50 and s.recall >= 0.3 and s.precision >= 0.9, s
    clock = 0.004 + 20e-6 * 216.0
    assert 0.0 <= s.onset_median - clock < 0.01, s
    base = load_scenario(CONFIG / "site_faults.yaml")
    assert base.values["traffic.speeds"][3] == 35.0 and base.values["traffic.wheel_flats"][3]
    scn = load_scenario(CONFIG / "site_faults.yaml", {
        "traffic.times": [20.0], "traffic.vehicles": [base.values["traffic.vehicles"][3]],
        "traffic.speeds": [35.0], "traffic.wheel_flats": [0.0],
        "unevenness.seed": base.values["unevenness.seed"] + 3})
    seismo.write_site(site.run_site(scn, 45.0), tmp_path)
    assert not [r for r in csv.DictReader(open(tmp_path / "events.csv"))
                if r["kind"] == "impact"]
    trains = score.baseline_trains(tmp_path)
    assert "S00" in {x.station for x in trains}
    assert score.baseline_wheel_flats(tmp_path, trains=trains) == []


def test_clipping_is_reported_in_events(tmp_path):
    """A digitiser of 1 mV full scale clips the pass-by at 0 m: clipped rows in events.csv."""
    scn = load_scenario(CONFIG / "site_demo.yaml", {
        "traffic.times": [2.0],
        "traffic.wheel_flats": [], "traffic.vehicles": ["passenger"], "traffic.speeds": [25.0],
        "digitiser.full_scale": 0.001})
    rec = site.run_site(scn, 15.0)
    rows = [r for r in rec.events() if r["kind"] == "clipped"]
    assert rows and {r["station"] for r in rows} >= {"S00"}
    # and every flagged sample is at an extreme count
    d = rec.digitised
    assert np.all(np.abs(d.counts[d.clipped]) >= ins.Digitiser().max_count)


def test_bench_site_runs(bench):
    """bench/bench_site.py at toy size (the benches must not rot)."""
    assert bench("bench_site").main(["--quick"]) == 0


@pytest.mark.parametrize("override,match", [
    ({"traffic.mean_headway": -10.0}, r"traffic\.mean_headway = -10\.0 s: must be finite "
                                      r"and >= 0"),
    ({"digitiser.sample_rate": 2000.0}, r"digitiser\.sample_rate = 2000\.0 Hz: "
                                        r"simulation\.sample_rate = 1000\.0 Hz must be"),
    ({"digitiser.sample_rate": 300.0}, r"digitiser\.sample_rate = 300\.0 Hz: must be one of"),
    ({"digitiser.bits": 40}, r"digitiser\.bits = 40: must be in \[8, 32\]"),
    ({"digitiser.full_scale": 0.0}, r"digitiser\.full_scale = 0\.0 V: must be in \(0, 1000\]"),
    ({"receivers.instrument": ["geophone_2hz"]}, r"receivers\.instrument\[0\] = "
                                                 r"'geophone_2hz': must be one of"),
    ({"traffic.speeds": [25.0]}, r"traffic\.speeds has 1 values: must have one per "
                                 r"traffic\.times \(8\)"),
    ({"site.track_bearing": 360.0}, r"site\.track_bearing = 360\.0 deg: must be in \[0, 360\)"),
    ({"traffic.wheel_flats": [0.05]}, r"traffic\.wheel_flats has 1 values: must be \[\] or "
                                      r"one per traffic\.times \(8\)"),
    ({"traffic.wheel_flats": [2.0] * 8}, r"traffic\.wheel_flats\[0\] = 2\.0 m: must be"),
    ({"traffic.vehicles": ["tram"] * 8}, r"traffic\.vehicles\[0\] = 'tram': must be "
                                         r"passenger \| freight, emu8 or car presets"),
    ({"faults.kinds": ["gremlin"], "faults.receivers": ["geophone_00m"],
      "faults.starts": [0.0], "faults.durations": [1.0], "faults.amplitudes": [0.0]},
     r"faults\.kinds\[0\] = 'gremlin': must be one of"),
    ({"faults.kinds": ["dead"], "faults.receivers": ["S09"],
      "faults.starts": [0.0], "faults.durations": [1.0], "faults.amplitudes": [0.0]},
     r"faults\.receivers\[0\] = 'S09': must be one of receivers\.names \(geophone_00m, "
     r".*\) or a station of site\.stations \(S00, S01, S02, S03\)"),
    ({"site.stations": ["S00", "S01"]}, r"site\.stations has 2 values: must be \[\], one "
                                        r"per receiver \(4, receivers\.names\)"),
    ({"faults.kinds": ["gain_drift"], "faults.receivers": ["geophone_00m"],
      "faults.starts": [0.0], "faults.durations": [1.0], "faults.amplitudes": [-1.0]},
     r"faults\.amplitudes\[0\] = -1\.0 for a gain_drift: must be a relative sensitivity "
     r"change, > -1"),
    ({"faults.kinds": ["clock_jump"], "faults.receivers": ["S01"],
      "faults.starts": [0.0], "faults.durations": [1.0], "faults.amplitudes": [2e6]},
     r"faults\.amplitudes\[0\] = 2000000\.0 for a clock_jump: must be s, \|step\| <= 1e6"),
])
def test_bad_site_parameters_are_refused_before_any_work(override, match):
    """Each names the parameter, its value and the valid range (the config loader)."""
    with pytest.raises(ConfigError, match=match):
        load_scenario(CONFIG / "site_demo.yaml", override)


def test_a_fault_naming_a_station_acts_on_every_channel_of_its_receivers():
    """faults.receivers = a station: the faults of each of its receivers named one by one."""
    fault = {"faults.kinds": ["dropout"], "faults.starts": [5.0], "faults.durations": [2.0],
             "faults.amplitudes": [0.0]}
    shared = {"site.stations": ["S00", "S01", "S01", "S02"],
              "receivers.components": ["x", "y", "z"]}
    by_station = site.site_faults(load_scenario(
        CONFIG / "site_demo.yaml", {**shared, **fault, "faults.receivers": ["S01"]}))
    one_by_one = site.site_faults(load_scenario(CONFIG / "site_demo.yaml", {
        **shared, **{k: v * 2 for k, v in fault.items()},
        "faults.receivers": ["geophone_08m", "geophone_16m"]}))
    assert by_station == one_by_one
    assert sorted(f.channel for f in by_station) == [3, 4, 5, 6, 7, 8]   # receivers 1, 2 x 3


def test_overlapping_timetable_is_refused():
    """Two pass-bys overlapping in time are a ValueError naming both times."""
    from railvib_ros.site import traffic
    scn = load_scenario(CONFIG / "site_demo.yaml", {"traffic.times": [10.0, 12.0],
                                                    "traffic.wheel_flats": [],
                                                    "traffic.vehicles": ["passenger"] * 2,
                                                    "traffic.speeds": [25.0, 25.0]})
    with pytest.raises(ValueError, match=r"the train at 12\.0 s starts before the pass-by "
                                         r"at 10\.0 s has ended"):
        traffic.trains(scn, 60.0)


def test_a_consist_train_is_the_cars_coupled_and_sizes_its_record():
    """A train ``a+b`` is ``vehicle.consist: [a, b]``, and its record is sized for it.

    Its axles are the cars' (VehicleParams.consist, a second route), Hertzian contact with a
    flat, and its record is sized for it: the circle holding the 36.9 m axle span (83 bays
    of 0.6 m: span + 2 × 6.2 m decay length) for the laps that run at least the configured
    4 × 36 m (3 laps of 49.8 m; laps_for: 2), so laps·C/v = 7.47 s, not 7.2 s.
    """
    from railvib_ros.site import traffic
    from railvib_ros.track.vehicle import VehicleParams
    scn = load_scenario(CONFIG / "site_demo.yaml")
    tr = traffic.Train(0.0, "locomotive+freight_wagon", 20.0, 1, 0.04)
    over = tr.overrides()
    assert over["vehicle.consist"] == ["locomotive", "freight_wagon"]
    assert over["vehicle.contact"] == "hertz" and over["defects.wheel_flat.length"] == [0.04]
    got = scn.with_overrides(over).vehicle_params()
    want = VehicleParams.consist(["locomotive", "freight_wagon"], contact="hertz")
    np.testing.assert_array_equal(got.axle_positions, want.axle_positions)
    np.testing.assert_array_equal(got.axle_loads, want.axle_loads)
    short = traffic.record_seconds(scn, 20.0)
    assert short == pytest.approx(4 * 60 * 0.6 / 20.0 + 4.0, rel=1e-12)
    assert traffic.record_seconds(scn, 20.0, tr) == pytest.approx(3 * 83 * 0.6 / 20.0 + 4.0,
                                                                  rel=1e-12)
    # a preset in the configured circle: the same record either way
    same = traffic.Train(0.0, "passenger", 20.0, 1)
    assert traffic.record_seconds(scn, 20.0, same) == pytest.approx(short, rel=1e-12)


def test_whole_trains_run_the_laps_of_the_configured_distance():
    """A train on an enlarged circle runs the fewest laps covering 4 configured laps.

    By hand, from the circles (TrackParams.sized_for) and the spans: ``emu8`` (184.85 m
    span, 329 bays = 197.4 m) and a locomotive with 10 freight wagons (243.9 m, 428 bays
    = 256.8 m) need 2 laps (laps_for; 4 × 36 m < one circle), so their nearest axle starts
    (laps C − span) / 2 = 105.0 m and 134.9 m from the middle of the straight track,
    farther than a passenger car's 67.2 m (4 laps of 36 m, unchanged); the farthest
    sleeper is (laps + 1) C / 2 away: 296.1 m and 385.2 m (4 laps would give 493.5 m).
    """
    from railvib_ros.site import traffic
    scn = load_scenario(CONFIG / "site_demo.yaml")
    keq, ceq = scn.equivalent_support()
    shared = {"ballast.equivalent_stiffness": keq, "ballast.equivalent_damping": ceq}
    cases = [("passenger", 60, 4, 67.2, 90.0), ("emu8", 329, 2, 105.0, 296.1),
             ("locomotive" + "+freight_wagon" * 10, 428, 2, 134.9, 385.2)]
    for veh, bays, laps, approach, far in cases:
        tscn = traffic.train_scenario(scn, traffic.Train(0.0, veh, 30.0, 1), shared)
        track = tscn.track_params()
        span = tscn.vehicle_params().span
        assert (track.n_bays, tscn.simulation_laps(track)) == (bays, laps), veh
        c = bays * 0.6
        assert (laps * c - span) / 2 == pytest.approx(approach, abs=0.05), veh
        assert (laps + 1) * c / 2 == pytest.approx(far, abs=0.05), veh
    # the configured scenario itself (predict's) keeps the configured laps
    emu = scn.with_overrides(traffic.Train(0.0, "emu8", 30.0, 1).overrides())
    assert emu.simulation_laps(emu.track_params(keq, ceq)) == 4


def test_a_train_beyond_the_grounds_reach_is_refused_before_any_train():
    """site_demo with the default 100 m reach: the whole trains' tracks do not fit."""
    scn = load_scenario(CONFIG / "site_demo.yaml", {"ground.table_max_distance": 100.0})
    with pytest.raises(ConfigError, match=r"ground\.table_max_distance = 100\.0 m: .*"
                                          r"raise it to >= 297 m"):
        site.SiteWorld(scn, 600.0)


def test_prepare_caches_the_geometries_the_trains_use():
    """SiteWorld.prepare asks for the mobilities of exactly the trains' straight tracks.

    (So the live world's worker finds them cached.) One geometry per distinct straight
    track: two single cars share the configured circle's, a consist has its own; each is
    bit for bit the ``sleeper_x`` of that train's force record (the track model's).
    """
    scn = load_scenario(CONFIG / "site_demo.yaml", {
        "traffic.times": [2.0, 20.0, 40.0], "traffic.wheel_flats": [],
        "traffic.vehicles": ["passenger", "freight", "locomotive+freight_wagon"],
        "traffic.speeds": [25.0, 30.0, 20.0]})
    world = site.SiteWorld(scn, 60.0)
    asked = []
    world.base._grid_mobility = lambda fs, xs, offsets: asked.append((fs, xs, offsets))
    world.prepare()
    assert len(asked) == 2
    for tr in world.trains:
        _, rec, _ = site.train_forces(scn, tr, world.shared)
        assert sum(fs == rec.fs and np.array_equal(xs, rec.sleeper_x)
                   and np.array_equal(o, rec.load_offsets) for fs, xs, o in asked) == 1


def test_generated_traffic_is_seeded_and_does_not_overlap():
    """The generator: same seed, same trains; mean headway close to the requested one."""
    from railvib_ros.site import traffic
    scn = load_scenario(CONFIG / "site_demo.yaml", {
        "traffic.times": [],
        "traffic.wheel_flats": [], "traffic.vehicles": [], "traffic.speeds": [],
        "traffic.mean_headway": 60.0, "traffic.speed_std": 5.0})
    a, b = traffic.trains(scn, 36000.0), traffic.trains(scn, 36000.0)
    assert a == b and len(a) > 100
    gaps = np.diff([t.time for t in a])
    # (the times are cumulative sums: rounding of ~1e-12 s)
    assert np.all(gaps >= np.array([traffic.record_seconds(scn, t.speed) for t in a[:-1]])
                  - 1e-9)
    # exponential(60 s) floored at ~10 s: mean = 60 + 60 e^{-10/60}·... ≈ 60.0-61 s; 600 gaps
    assert 54.0 < gaps.mean() < 68.0
    assert {t.vehicle for t in a} == {"passenger", "freight"}


def test_railvib_site_bad_input_is_one_line_and_status_2(tmp_path, capsys):
    """A bad duration, an unknown parameter: status 2, the message names it, no files."""
    assert site_cli.main([str(CONFIG / "site_demo.yaml"), "--duration", "-5", "--out",
                          str(tmp_path / "a"), "--quiet"]) == 2
    assert "--duration = -5.0 s must be finite and > 0" in capsys.readouterr().err
    assert site_cli.main(["site_demo", "--duration", "10", "--out", str(tmp_path / "b"),
                          "--set", "site.noize=quiet_rural", "--quiet"]) == 2
    assert "unknown parameter 'site.noize'" in capsys.readouterr().err
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


def _triaxial(over=None, duration=40.0):
    """Two triaxial receivers (8, 16 m), one passenger train at 2 s; ``over`` on top."""
    base = {"receivers.names": ["tri_08m", "tri_16m"], "receivers.x": [0.0, 0.0],
            "receivers.y": [8.0, 16.0], "receivers.z": [0.0, 0.0],
            "receivers.components": ["x", "y", "z"], "site.stations": ["T08", "T16"],
            "traffic.times": [2.0], "traffic.vehicles": ["passenger"],
            "traffic.speeds": [25.0], "traffic.wheel_flats": [],
            "ground.table_max_distance": 100.0}   # one single car: the default reach
    return site.run_site(load_scenario(CONFIG / "site_demo.yaml", {**base, **(over or {})}),
                         duration)


@pytest.fixture(scope="module")
def triaxial(tmp_path_factory):
    """Write a triaxial site, track bearing 30° (off the compass axes: HH1/HH2)."""
    from railvib_ros.io import seismo
    rec = _triaxial({"site.track_bearing": 30.0})
    out = tmp_path_factory.mktemp("triaxial")
    seismo.write_site(rec, out)
    return rec, out


def test_triaxial_codes_azimuth_and_dip_by_obspy(triaxial):
    """Three channels per station, HH1 (x), HH2 (y), HHZ; ObsPy's orientation is SEED's.

    Bearing β = 30°: x at azimuth 30°, y (left of x) at 300°, both dip 0; Z dip −90 (up).
    ObsPy's ``rotate2zne`` with the StationXML's azimuth and dip turns the truth channels
    into Z, N, E, which must equal the hand rotation of the track frame: N = x cos β +
    y sin β, E = x sin β − y cos β, Z = z (1e-12 relative: floating point).
    """
    from obspy.signal.rotate import rotate2zne
    rec, out = triaxial
    inv = obspy.read_inventory(str(out / "stations.xml"))
    gt = obspy.read(str(out / "truth.mseed"))
    st = obspy.read(str(out / "data.mseed"))
    assert sorted({tr.id for tr in st}) == sorted(
        "RV.%s..HH%s" % (s, c) for s in ("T08", "T16") for c in "12Z")
    assert [len(s.channels) for s in inv[0]] == [3, 3]
    beta = math.radians(30.0)
    for sta in ("T08", "T16"):
        o = {c: inv.get_orientation("RV.%s..HH%s" % (sta, c)) for c in "12Z"}
        assert (o["1"]["azimuth"], o["1"]["dip"]) == (30.0, 0.0)
        assert (o["2"]["azimuth"], o["2"]["dip"]) == (300.0, 0.0)
        assert o["Z"]["dip"] == -90.0
        x, y, z = (gt.select(station=sta, channel="HH" + c)[0].data for c in "12Z")
        zz, nn, ee = rotate2zne(x, o["1"]["azimuth"], o["1"]["dip"],
                                y, o["2"]["azimuth"], o["2"]["dip"],
                                z, o["Z"]["azimuth"], o["Z"]["dip"])
        scale = np.max(np.abs(np.stack([x, y, z])))
        np.testing.assert_allclose(nn, x * math.cos(beta) + y * math.sin(beta),
                                   atol=1e-12 * scale)
        np.testing.assert_allclose(ee, x * math.sin(beta) - y * math.cos(beta),
                                   atol=1e-12 * scale)
        np.testing.assert_allclose(zz, z, atol=1e-12 * scale)


def test_triaxial_remove_response_recovers_each_truth_component(triaxial):
    """ObsPy-corrected x, y, z = the truth component within 0.5 dB, bands 8 … 100 Hz.

    As for the vertical demo channels (self-noise and quantisation ≥ 18 dB below the
    quiet-rural background); the horizontal ground truth carries that background too.
    """
    rec, out = triaxial
    st = obspy.read(str(out / "data.mseed"))
    inv = obspy.read_inventory(str(out / "stations.xml"))
    gt = obspy.read(str(out / "truth.mseed"))
    vel = st.copy().remove_response(inventory=inv, output="VEL",
                                    pre_filt=(1.0, 2.0, 300.0, 400.0), water_level=None,
                                    taper=False)
    centres = [8, 10, 12.5, 16, 20, 25, 31.5, 40, 50, 63, 80, 100]
    assert len(vel) == 6
    for tr in vel:
        g = gt.select(station=tr.stats.station, channel=tr.stats.channel)[0]
        cut = slice(4000, 36000)  # away from the deconvolution's wrap-around at the ends
        diff = (_bands_db(tr.data[cut], 1000.0, centres)
                - _bands_db(g.data[cut], 1000.0, centres))
        assert np.max(np.abs(diff)) < 0.5, (tr.id, diff)


def test_misoriented_triaxial_sensor_records_the_rotated_ground():
    """A sensor turned by θ = 30° about the vertical records R(θ)·(x, y, z) of the ground.

    Same scenario and seeds with and without the fault (self-noise off: it is not ground
    motion): the truth is identical, the other receiver's counts too, and the faulted
    receiver's counts equal the hand-built rotation [[c, s, 0], [−s, c, 0], [0, 0, 1]] of
    the unfaulted counts (the sensor and digitiser are linear and the same on each axis),
    to 1.25 counts: 0.5 of rounding on the faulted count, ≤ 0.5(|c| + |s|) on the rotated.
    """
    off = {"site.self_noise": False}
    clean = _triaxial(off, 12.0)
    bad = _triaxial({**off, "faults.kinds": ["misorientation"],
                     "faults.receivers": ["tri_16m"], "faults.starts": [0.0],
                     "faults.durations": [100.0], "faults.amplitudes": [30.0]}, 12.0)
    np.testing.assert_array_equal(clean.truth, bad.truth)
    a, b = clean.digitised.counts.astype(float), bad.digitised.counts.astype(float)
    np.testing.assert_array_equal(a[:, :3], b[:, :3])
    c, s = math.cos(math.radians(30.0)), math.sin(math.radians(30.0))
    rot = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
    want = a[:, 3:] @ rot.T
    assert np.max(np.abs(b[:, 3:] - want)) <= 1.25
    assert np.max(np.abs(a[:, 3:5])) > 1000  # the horizontals carry the train


def test_digitiser_rate_rules_bind_only_a_site_scenario():
    """A pass-by scenario at a model rate the default digitiser cannot divide still loads.

    railvib_predict and campaigns never build a digitiser; a scenario that runs a site
    (traffic, instruments or faults) is refused before any work, naming the parameter.
    """
    from railvib_ros.config import load_scenario
    rate = {"simulation.sample_rate": 500.0, "analysis.band_max": 160.0}
    scn = load_scenario(None, overrides=rate)
    assert scn.values["digitiser.sample_rate"] == 1000.0
    with pytest.raises(ConfigError, match=r"digitiser\.sample_rate = 1000\.0 Hz: "
                                          r"simulation\.sample_rate = 500\.0 Hz must be"):
        load_scenario(None, overrides={**rate, "receivers.instrument": ["geophone_4.5hz"]})


def _line_site(n, components):
    """``n`` receivers 2 m apart on the line y = 10 m (x centred on 0), one passenger train."""
    return load_scenario(CONFIG / "site_demo.yaml", {
        "receivers.names": [f"g{j:02d}" for j in range(n)],
        "receivers.x": [2.0 * j - (n - 1.0) for j in range(n)], "receivers.y": [10.0] * n,
        "receivers.z": [0.0] * n, "receivers.components": components,
        "site.stations": ["A"] * (n // 2) + ["B"] * (n - n // 2),
        "traffic.times": [2.0], "traffic.vehicles": ["passenger"], "traffic.speeds": [25.0],
        "traffic.wheel_flats": [], "ground.table_max_distance": 110.0,
        # a lower band keeps the cold cache of both paths' ground responses short
        "ground.table_max_frequency": 50.0, "analysis.band_max": 40.0})


@pytest.mark.parametrize("components", [["z"], ["x", "y", "z"]])
def test_a_line_of_receivers_takes_the_line_path_and_equals_the_direct_sum(components):
    """A train's velocity at 16 receivers on a line parallel to the track (the line path).

    The reference is the direct sum over the sleepers (impulse responses of every
    sleeper-receiver pair, coupling.convolve_blocks: the path every other layout keeps),
    of the same forces: equal to 1e-6 of the peak, every component.
    """
    from railvib_ros.chain import hybrid
    scn = _line_site(16, components)
    world = site.SiteWorld(scn, 20.0)
    tr = world.trains[0]
    v, n_t, _, _, _ = site.train_velocity(world.base, scn, tr, world.shared)
    tapered, rec, _ = site.train_forces(scn, tr, world.shared)
    assert world.base.line_convolver(rec.fs, rec.sleeper_x, rec.load_offsets) is not None
    pad = int(round(hybrid.IMPULSE_SECONDS * rec.fs))
    forces = np.concatenate([tapered, np.zeros((pad, rec.forces.shape[1]))])
    ref = world.base.receiver_velocity(rec, forces, path="direct")
    assert v.shape == ref.shape == (n_t + pad, 16 * len(components))
    for c in range(len(components)):
        peak = np.max(np.abs(ref[:, c::len(components)]))
        assert peak > 0
        assert np.max(np.abs(v[:, c::len(components)] - ref[:, c::len(components)])) \
            <= 1e-6 * peak


def test_layouts_off_the_line_path_keep_the_direct_sum():
    """site_demo's receivers (x = 0, along y: across the track), one off the line, two."""
    from railvib_ros.chain import line_array
    demo = site.SiteWorld(load_scenario(CONFIG / "site_demo.yaml"), 600.0)
    assert line_array.find_line(demo.scenario.receivers.xy) is None
    offsets = demo.scenario.ballast.load_offsets
    for xs in demo._geometries.values():
        assert demo.base.line_convolver(demo.fs, xs, offsets) is None
    off = site.SiteWorld(_line_site(16, ["z"]).with_overrides(
        {"receivers.y": [10.0] * 15 + [11.0]}), 20.0)
    two = site.SiteWorld(_line_site(2, ["z"]), 20.0)
    for w in (off, two):
        xs = next(iter(w._geometries.values()))
        assert w.base.line_convolver(w.fs, xs, offsets) is None
    with pytest.raises(ValueError, match="path = 'line': the receivers are not on a line"):
        rec = site.train_forces(off.scenario, off.trains[0], off.shared)[1]
        off.base.receiver_velocity(rec, rec.forces, path="line")


def test_a_recorder_of_mixed_sensors_equals_one_recorder_per_channel():
    """Channels of one sensor are filtered together: the same counts as each channel alone.

    Four receivers of three sensor kinds (two share one, an ideal one), self-noise on, fed
    the same ground motion in uneven blocks: one recorder of all channels against four
    recorders of one channel each (each its own filter), bit for bit.
    """
    scn = load_scenario(CONFIG / "site_demo.yaml", {
        "receivers.instrument": ["geophone_4.5hz", "ideal", "geophone_4.5hz",
                                 "accelerometer_mems"]})
    chans = site.site_channels(scn)
    whole = site.StationRecorder(scn, chans, None, scn.sample_rate)
    alone = [site.StationRecorder(scn, chans, [c], scn.sample_rate) for c in range(len(chans))]
    assert sorted(len(g[1]) for g in whole._sensors) == [1, 1, 2]
    truth = 1e-4 * np.random.default_rng(7).standard_normal((3000, len(chans)))
    got, ref, start = [], [[] for _ in alone], 0
    for n in (1000, 1, 1999):
        got.append(whole.record(start, truth[start:start + n]).digitised.counts)
        for c, r in enumerate(alone):
            ref[c].append(r.record(start, truth[start:start + n, [c]]).digitised.counts)
        start += n
    np.testing.assert_array_equal(np.concatenate(got),
                                  np.concatenate([np.concatenate(r) for r in ref], axis=1))


def test_noise_frames_made_ahead_leave_the_samples_unchanged():
    """The live nodes make noise frames ahead (warm_noise): the same truth and counts."""
    scn = load_scenario(CONFIG / "site_demo.yaml", {
        "traffic.times": [50.0], "traffic.vehicles": ["passenger"], "traffic.speeds": [25.0],
        "traffic.wheel_flats": []})             # no train in the window: noise only
    out = []
    for warm in (False, True):
        world = site.SiteWorld(scn, 60.0)
        rec = site.StationRecorder(scn, world.channels, None, world.fs)
        if warm:
            assert world.warm_noise(0) == 2 * len(world.channels)
        truth, counts = [], []
        for _ in range(40):                      # 40 s: two noise frame boundaries
            start = world.pos
            truth.append(world.advance(1000))
            counts.append(rec.record(start, truth[-1]).digitised.counts)
            if warm:
                world.warm_noise(5000, budget=1)
                rec.warm_noise(world.pos + 5000, budget=1)
        out.append((np.concatenate(truth), np.concatenate(counts)))
    np.testing.assert_array_equal(out[0][0], out[1][0])
    np.testing.assert_array_equal(out[0][1], out[1][1])
