"""The monitor's pure parts: STA/LTA trigger, event segmenter, response removal, intake.

Oracles: hand-derived values, ObsPy's own ``classic_sta_lta``/``trigger_onset`` and
``Trace.remove_response`` (with an Inventory built from the same stages by
:mod:`railvib_ros.io.seismo`), and the ground truth of a site computed by
:func:`railvib_ros.site.world.run_site` (the velocity before the transducer).
"""

from pathlib import Path

import numpy as np
import pytest

from railvib_ros import instruments as ins
from railvib_ros.analysis import octave
from railvib_ros.stream import monitor as mon
from railvib_ros.stream import trigger as trg

CONFIG = Path(__file__).resolve().parents[1] / "config"


def _bursts(seed=1, n=30000):
    """Integer noise of std 100 with a long burst (x20) and a short one (x8)."""
    rng = np.random.default_rng(seed)
    x = rng.normal(0, 100, n)
    x[8000:9500] *= 20
    x[15000:15200] *= 8
    x[22000:22050] *= 30
    return np.rint(x)


# ------------------------------------------------------------------ STA/LTA, onsets
def test_classic_sta_lta_by_hand():
    """By hand: a = 1 1 1 1 2 2 0 0, nsta 2, nlta 4, the window means of the squares."""
    a = [1, 1, 1, 1, 2, 2, 0, 0]
    # i = 3: (1+1)/2 / (4/4); i = 4: (1+4)/2 / (7/4); i = 5: 4 / (10/4); i = 6: 2 / (9/4);
    # i = 7: 0 / (8/4); the first nlta - 1 = 3 samples are 0
    want = [0, 0, 0, 1.0, 2.5 / 1.75, 4 / 2.5, 2 / 2.25, 0.0]
    np.testing.assert_allclose(trg.classic_sta_lta(a, 2, 4), want, rtol=1e-15, atol=0)


def test_trigger_onset_by_hand():
    """On above 4 (a run's first sample), off at that run's last sample above 1."""
    cft = np.array([0, 5, 5, 2, 0.5, 0, 6, 1, 3, 5, 4.5, 5, 0])
    # (1, 3): above 1 through 3; (6, 6): 1 is not above 1; (9, 11): 8 is above 1 only
    assert trg.trigger_onset(cft, 4.0, 1.0).tolist() == [[1, 3], [6, 6], [9, 11]]
    # max_len 1: (9, 10) cut; 11 continues the run above 4 that started at 9: no onset
    assert trg.trigger_onset(cft, 4.0, 1.0, max_len=1).tolist() == [[1, 2], [6, 6], [9, 10]]


def test_sta_lta_and_onsets_equal_obspy():
    """Equal to ObsPy's classic_sta_lta (C and Python) and trigger_onset, max_len or not."""
    pytest.importorskip("obspy")
    from obspy.signal.trigger import classic_sta_lta, classic_sta_lta_py, trigger_onset
    x = _bursts()
    ours = trg.classic_sta_lta(x, 50, 1000)
    # rounding of the running sums: the C code updates them sample by sample
    np.testing.assert_allclose(ours, classic_sta_lta(x, 50, 1000), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(ours, classic_sta_lta_py(x, 50, 1000), rtol=1e-9, atol=1e-12)
    cft = classic_sta_lta(x, 50, 1000)
    for thr in ((3.0, 1.2), (2.0, 0.8), (6.0, 3.0)):
        for max_len in (None, 300, 40):
            want = trigger_onset(cft, *thr, max_len=9e99 if max_len is None else max_len)
            got = trg.trigger_onset(cft, *thr, max_len=max_len)
            assert got.tolist() == np.asarray(want).reshape(-1, 2).tolist(), (thr, max_len)
    assert len(trg.trigger_onset(cft, 3.0, 1.2)) >= 3


def test_segmenter_events_independent_of_the_block_cut():
    """Blocks of 1, 7, 100, random and all at once: the same events, bit for bit."""
    x = _bursts()

    def events(cuts):
        seg = trg.EventSegmenter(50, 1000, 3.0, 1.2, 200, 300, 4000)
        out, a = [], 0
        for b in list(cuts) + [x.size]:
            out += seg.feed(x[a:b])
            a = b
        return out + seg.flush()

    rng = np.random.default_rng(5)
    ref = events([])
    assert len(ref) >= 3
    for cuts in (range(1, x.size, 1), range(7, x.size, 7), range(100, x.size, 100),
                 np.sort(rng.choice(x.size, 300, replace=False))):
        assert events(cuts) == ref


def test_segmenter_records_are_the_onsets_with_pre_and_post():
    """Each record is [on - pre, off + 1 + post) of trigger_onset's pairs when apart."""
    x = _bursts()
    pairs = trg.trigger_onset(trg.classic_sta_lta(x, 50, 1000), 3.0, 1.2)
    seg = trg.EventSegmenter(50, 1000, 3.0, 1.2, 200, 300, 100000)
    evs = seg.feed(x) + seg.flush()
    # the pairs are > pre + post apart here: no merge
    assert [(e.on, e.off) for e in evs] == [tuple(p) for p in pairs.tolist()]
    assert [(e.start, e.end) for e in evs] == [(on - 200, off + 301) for on, off in pairs]


def test_segmenter_merges_overlapping_records_up_to_the_maximum_length():
    """Two bursts 300 samples apart with pre + post 500: one record; max_length cuts it."""
    rng = np.random.default_rng(2)
    x = rng.normal(0, 100, 6000)
    x[3000:3100] *= 20
    x[3400:3500] *= 20
    x = np.rint(x)
    pairs = trg.trigger_onset(trg.classic_sta_lta(x, 20, 1000), 3.0, 1.5)
    assert len(pairs) == 2
    seg = trg.EventSegmenter(20, 1000, 3.0, 1.5, 200, 300, 100000)
    (ev,) = seg.feed(x) + seg.flush()
    assert (ev.start, ev.end, ev.n_triggers) == (pairs[0][0] - 200, pairs[1][1] + 301, 2)
    short = trg.EventSegmenter(20, 1000, 3.0, 1.5, 200, 300, 700)
    evs = short.feed(x) + short.flush()
    assert all(e.end - e.start <= 700 for e in evs) and len(evs) == 2
    assert evs[1].start >= evs[0].end          # records never overlap


@pytest.mark.parametrize("args, match", [
    ((100, 100, 3.0, 1.0, 0, 0, 10), "nsta = 100, nlta = 100: must be 1 <= nsta < nlta"),
    ((10, 100, 1.0, 1.0, 0, 0, 10), "thr_off = 1.0, thr_on = 1.0: must be"),
    ((10, 100, 3.0, 1.0, 5, 5, 10), "max_length = 10: must be >= 0 and max_length >"),
])
def test_segmenter_rejects_bad_arguments(args, match):
    """Bad sta >= lta, off >= on, a record too short for pre + post: one error naming them."""
    with pytest.raises(ValueError, match=match):
        trg.EventSegmenter(*args)


# ------------------------------------------------------------------ response removal
def _geophone_response(fs=1000.0, counts_per_volt=4.0e5):
    pz = ins.sensor_preset("geophone_4.5hz").poles_zeros()
    return ins.Response((pz, ins.GainStage(counts_per_volt)), pz.normalization_frequency)


def test_remove_response_of_a_flat_response_is_the_tapered_record_over_the_gain():
    """Flat k counts/(m/s), no pre-filter: output = taper · (x − mean) / k, by hand.

    With ObsPy's one quirk: the Nyquist bin of the 2004-point FFT (2·(n + 1), n odd) is
    replaced by its magnitude, i.e. (|Q| − Q)/nfft·(−1)^m is added, Q = Σ y_m (−1)^m.
    """
    k = 3.0e4
    resp = ins.Response((ins.GainStage(k),), 1.0)
    x = np.random.default_rng(4).normal(5.0, 2.0, 1001)
    # ObsPy's cosine taper, 5 %: 25 samples each side (int(1001·0.05/2 + 0.5)), a quarter
    # cosine from 0 (the first) to 1 (the 26th), the inner part 1
    w = ins.cosine_taper(x.size, 0.05)
    assert abs(w[0]) < 1e-15 and abs(w[-1]) < 1e-15 and np.all(w[26:-26] == 1.0)
    np.testing.assert_allclose(w[:26], np.cos(np.pi / 2 * (25 - np.arange(26)) / 25),
                               atol=1e-15)
    y = w * (x - x.mean())
    sign = (-1.0) ** np.arange(x.size)
    q = np.sum(y * sign)
    want = (y + (abs(q) - q) / 2004 * sign) / k
    out = ins.remove_response(x, 1000.0, resp, pre_filt=None, water_level=60.0)
    np.testing.assert_allclose(out, want, rtol=0, atol=1e-13 * np.abs(x).max() / k)


@pytest.mark.parametrize("fs, decimated", [(1000.0, False), (250.0, True)])
def test_remove_response_equals_obspy(fs, decimated):
    """Trace.remove_response with the Inventory of the same stages (+ FIR when decimated)."""
    pytest.importorskip("obspy")
    from obspy import Trace, UTCDateTime
    from railvib_ros.io import seismo
    sensor = ins.sensor_preset("geophone_4.5hz")
    resp = ins.Digitiser(sample_rate=fs).response(sensor, 1000.0) if decimated \
        else _geophone_response(fs)
    inv = seismo._inventory([("RV.S00..HHZ", "g", "test", fs, resp, 1000.0)],
                            "2026-01-01T00:00:00Z", "test")
    rng = np.random.default_rng(7)
    for n in (3001, 12345):       # odd, and one whose 2n has a prime factor > 500
        x = np.rint(rng.normal(0, 1000, n)).astype(np.int32)
        for pre_filt, wl in ((mon.pre_filter(fs), 60.0), (None, 60.0),
                             (mon.pre_filter(fs), None)):
            tr = Trace(x.copy())
            tr.stats.network, tr.stats.station, tr.stats.channel = "RV", "S00", "HHZ"
            tr.stats.sampling_rate = fs
            tr.stats.starttime = UTCDateTime("2026-01-01T00:00:01Z")
            tr.remove_response(inv, output="VEL", pre_filt=pre_filt, water_level=wl)
            ours = ins.remove_response(x, fs, resp, pre_filt=pre_filt, water_level=wl)
            # both are one FFT deconvolution of the same numbers: rounding only (evalresp
            # sums the FIR's response in its own order: measured 4e-12 relative)
            assert np.max(np.abs(ours - tr.data)) < 1e-10 * np.max(np.abs(tr.data))


# ------------------------------------------------------------------ station intake
def _station(spec=None, fs=1000.0):
    ch = mon.StationChannel("RV.S00..HHZ", "g00", "z", _geophone_response(fs))
    return mon.StationMonitor("S00", [ch], fs, 10 ** 18,
                              spec or mon.TriggerSpec(0.05, 1.0, 3.0, 1.2, 0.2, 0.3, 10.0))


def _feed(m, x, block=100, skip=(), order=None):
    evs, status = [], []
    seqs = range(0, (x.size + block - 1) // block) if order is None else order
    for k in seqs:
        if k in skip:
            continue
        a = k * block
        s, e = m.add(k, a, x[a:a + block, None], np.ones((x[a:a + block].size, 1), bool))
        status.append(s)
        evs += e
    return status, evs + m.finish()


def test_station_gap_inside_an_event_makes_it_incomplete():
    """Block 90 (in the burst at 8000-9500) not delivered: reported, event incomplete."""
    x = _bursts()
    st, ref = _feed(_station(), x)
    assert st[0] == "first" and set(st[1:]) == {"ok"}
    # the records of the pairs of trigger_onset (0.05 s/1 s at 1 kHz; apart by > pre + post)
    pairs = trg.trigger_onset(trg.classic_sta_lta(x, 50, 1000), 3.0, 1.2)
    assert [(e.start, e.end) for e in ref] == [(a - 200, b + 301) for a, b in pairs]
    assert all(e.complete for e in ref)
    m = _station()
    st, evs = _feed(m, x, skip={90})
    assert st.count("gap") == 1 and (m.gaps, m.blocks_lost, m.samples_lost) == (1, 1, 100)
    burst = [e for e in evs if e.start <= 9000 < e.end]
    assert len(burst) == 1 and burst[0].missing == 100 and not burst[0].complete
    assert burst[0].incomplete_reason == "gap"
    assert sum(e.complete for e in evs) == len(evs) - 1


def test_station_gap_outside_events_and_old_blocks():
    """A gap in the quiet keeps the events complete; a repeated block is "old", dropped."""
    x = _bursts()
    m = _station()
    st, evs = _feed(m, x, skip={50}, order=[*range(0, 120), 119, 60, *range(120, 300)])
    assert st.count("old") == 2 and m.blocks_lost == 1
    pairs = trg.trigger_onset(trg.classic_sta_lta(x, 50, 1000), 3.0, 1.2)
    assert len(evs) == len(pairs) and all(e.complete for e in evs)


def test_station_event_times_on_the_site_clock():
    """A late join at block 30 is no gap; times = epoch + sample / fs, in integer ns."""
    x = _bursts()
    m = _station()
    st, evs = _feed(m, x, order=range(30, 300))
    assert st[0] == "first" and m.gaps == 0
    for e in evs:
        assert e.start_ns == 10 ** 18 + e.start * 10 ** 6        # 1 ms per sample
        assert e.end_ns == 10 ** 18 + e.end * 10 ** 6
        assert e.velocity.shape == (e.end - e.start, 1)


def test_overlapping_truth():
    """[start, end) overlaps a train if they share a nanosecond."""
    truths = {0: (0, 100), 1: (200, 300), 2: (300, 400)}
    assert mon.overlapping(100, 200, truths) == []
    assert mon.overlapping(99, 201, truths) == [0, 1]
    assert mon.overlapping(250, 350, truths) == [1, 2]


# ------------------------------------------------------------------ a site, offline
@pytest.fixture(scope="module")
def small_site():
    """site_demo with two trains (a passenger at 15 s, a freight at 50 s) in 80 s."""
    from railvib_ros.site import world as site
    from railvib_ros.config import load_scenario
    scn = load_scenario(CONFIG / "site_demo.yaml", {
        "traffic.times": [15.0, 50.0], "traffic.vehicles": ["passenger", "freight"],
        "traffic.speeds": [30.0, 22.0], "traffic.wheel_flats": [0.0, 0.0],
        "ground.table_max_distance": 100.0})     # single cars: the default reach
    return site.run_site(scn, 80.0)


def test_site_every_train_at_every_station_and_bands_of_the_truth(small_site):
    """Counts in blocks of 100 → trigger + correction: each train once at each station.

    No false event; the corrected record's one-third octave bands 8-100 Hz within 0.5 dB
    of the same bands of the ground truth (the velocity before the transducer) over the
    same samples.
    """
    rec = small_site
    d = rec.digitised
    spec = mon.TriggerSpec()
    bands = octave.third_octave_bands(8.0, 100.0)
    truths = {k: (int(round(tr.time * 1e9)), int(round(end * 1e9)))
              for k, (tr, end) in enumerate(zip(rec.trains, rec.train_ends))}
    worst = 0.0
    for c, ch in enumerate(rec.channels):
        m = mon.StationMonitor(ch.station, [mon.StationChannel(
            ch.seed_id, ch.receiver, ch.component, ch.response)], d.fs, 0, spec)
        evs = []
        for k, a in enumerate(range(0, d.counts.shape[0], 100)):
            evs += m.add(k, a, d.counts[a:a + 100, c:c + 1], rec.valid[a:a + 100, c:c + 1])[1]
        evs += m.finish()
        assert [mon.overlapping(e.start_ns, e.end_ns, truths) for e in evs] == [[0], [1]], \
            ch.station
        for e in evs:
            assert e.complete
            t = (e.end - e.start) / d.fs
            got = octave.record_band_levels(e.velocity[:, 0], d.fs, bands, t,
                                            window="rectangular").levels[:, 0]
            want = octave.record_band_levels(rec.truth[e.start:e.end, c], rec.fs, bands, t,
                                             window="rectangular").levels[:, 0]
            worst = max(worst, float(np.max(np.abs(got - want))))
    assert worst < 0.5


@pytest.mark.slow
def test_bench_analyser_sensors_runs(bench):
    """bench/bench_analyser_sensors.py --quick (80 s, 2 trains; must not rot): targets met."""
    assert bench("bench_analyser_sensors").main(["--quick"]) == 0


# ------------------------------------------------------------------ configuration
@pytest.mark.parametrize("over, line", [
    ({"analyser.trigger.sta": 10.0},
     "analyser.trigger.sta = 10.0 s: must be < analyser.trigger.lta = 10.0 s"),
    ({"analyser.trigger.lta": 0.2},
     "analyser.trigger.sta = 0.5 s: must be < analyser.trigger.lta = 0.2 s"),
    ({"analyser.trigger.off": 4.0},
     "analyser.trigger.off = 4.0: must be < analyser.trigger.on = 4.0"),
    ({"analyser.trigger.max_length": 5.0},
     "analyser.trigger.max_length = 5.0 s: must be > analyser.trigger.pre + post = 5.0 s"),
    ({"analyser.trigger.on": 1.0}, "analyser.trigger.on = 1.0: must be in (1, 1000]"),
    ({"analyser.input": "camera"},
     "analyser.input = 'camera': must be one of 'auto', 'ideal', 'sensors'"),
])
def test_trigger_parameters_rejected_with_one_line(over, line):
    """Bad sta >= lta, off >= on, a record shorter than pre + post: parameter, value, range."""
    from railvib_ros.config import ConfigError, load_scenario
    with pytest.raises(ConfigError) as exc:
        load_scenario(CONFIG / "site_demo.yaml", over)
    assert str(exc.value) == line


def test_analyser_input_auto_is_sensors_for_a_site():
    """auto: sensors with a timetable or a generator, ideal for the paper's pass-bys."""
    from railvib_ros.config import load_scenario
    assert load_scenario(CONFIG / "site_demo.yaml").analyser_input == "sensors"
    assert load_scenario("soft_passenger").analyser_input == "ideal"
    assert load_scenario("soft_passenger", {"traffic.mean_headway": 60.0}
                         ).analyser_input == "sensors"
    assert load_scenario(CONFIG / "site_demo.yaml", {"analyser.input": "ideal"}
                         ).analyser_input == "ideal"
    spec = mon.TriggerSpec.from_values(load_scenario("soft_passenger").values)
    assert spec == mon.TriggerSpec()          # the schema's defaults are the module's
