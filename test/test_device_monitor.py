"""The device records (railvib_ros/monitoring/device.py): intervals, transients, alarms, SOH.

Oracles: closed forms (a sine's peak and half period, a step's trigger times, a hysteresis
sequence worked by hand), :func:`railvib_ros.analysis.din4150_2.kb_f` of the whole record, and the
transducer's datasheet parameters for the self-test (the fit only sees the digitised step
response).
"""

import math

import numpy as np
import pytest

from railvib_ros.analysis.din4150_2 import kb_f
from railvib_ros import instruments as ins
from railvib_ros.monitoring import device as m

FS = 1000.0


def test_sine_ppv_and_zero_crossing_frequency():
    """A sine A·sin(2πft): PPV = A (a sample on the crest), frequency f from its half period."""
    t = np.arange(2000) / FS
    for f, amp in ((10.0, 2e-3), (12.5, 0.7e-3), (50.0, 5e-3)):
        x = amp * np.sin(2 * np.pi * f * t)
        ppv, peak, freq = m.interval_values(x[:, None], np.ones((x.size, 1), bool), FS)
        assert ppv[0] == pytest.approx(amp, rel=1e-12)
        assert abs(x[peak[0]]) == ppv[0]
        assert freq[0] == pytest.approx(f, rel=1e-9)   # crossings on samples: exact
    # crossings between samples: linear interpolation, error O((f/fs)²)
    f = 7.3
    x = 1e-3 * np.sin(2 * np.pi * f * t + 0.3)
    ppv, peak, freq = m.interval_values(x[:, None], np.ones((x.size, 1), bool), FS)
    assert ppv[0] == pytest.approx(1e-3 * 1, rel=(np.pi * f / FS) ** 2)
    assert freq[0] == pytest.approx(f, rel=1e-4)
    # no crossing on one side: unknown (0), never NaN
    assert m.zero_crossing_frequency(np.array([0.0, 1.0, 2.0, 1.0]), FS, 2) == 0.0


def test_kbf_stream_is_kb_f_of_the_whole_record_cut_anywhere():
    rng = np.random.default_rng(3)
    v = rng.normal(0, 1e-3, (7000, 2))
    whole = kb_f(v, FS)
    k = m.KbfStream(FS, 2)
    cuts = [0, 1, 77, 1000, 1001, 4567, 7000]
    parts = np.concatenate([k.feed(v[a:b]) for a, b in zip(cuts[:-1], cuts[1:])])
    np.testing.assert_allclose(parts, whole, rtol=1e-12, atol=1e-15)


def _monitor(**kw):
    spec = m.MonitorSpec(**{"interval": 1.0, "soh_interval": 2.0, "pre": 0.5, "post": 0.25,
                            "max_length": 3.0, "trigger_level": 1.0, **kw})
    return m.DeviceMonitor("S01", ["RV.S01..HHX", "RV.S01..HHY", "RV.S01..HHZ"],
                           ["g", "g", "g"], ["x", "y", "z"], FS, spec)


def _run(mon, v, cuts):
    out = []
    n = v.shape[0]
    cuts = [0, *cuts, n]
    ok = np.ones(v.shape, bool)
    for a, b in zip(cuts[:-1], cuts[1:]):
        out += mon.add(a, np.rint(v[a:b] * 1e7), v[a:b], ok[a:b])
    return out + mon.finish()


def test_step_triggers_with_pre_and_post_time_and_intervals():
    """2 mm/s on z over samples [2300, 2600): one transient [2300-500, 2599+1+250)."""
    v = np.zeros((6000, 3))
    v[2300:2600, 2] = 2e-3
    v[2450, 0] = -1.5e-3
    recs = _run(_monitor(), v, [100, 2350, 2351, 4000])
    tr = [r for r in recs if isinstance(r, m.TransientRecord)]
    assert len(tr) == 1
    t = tr[0]
    assert (t.on, t.off, t.start, t.end) == (2300, 2599, 1800, 2850)
    assert t.velocity.shape == (1050, 3) and t.ppv[2] == 2e-3 and t.missing == 0
    assert np.array_equal(t.counts[:, 2], np.rint(v[1800:2850, 2] * 1e7))
    iv = [r for r in recs if isinstance(r, m.IntervalRecord)]
    assert [(r.start, r.end, r.complete) for r in iv] == [(k * 1000, k * 1000 + 1000, True)
                                                          for k in range(6)]
    assert iv[2].ppv[2] == 2e-3 and iv[2].peak[2] == 2300 and iv[2].ppv[0] == 1.5e-3
    # the resultant: |(−1.5, 0, 2)| mm/s = 2.5 mm/s at sample 2450
    assert iv[2].resultant[0] == pytest.approx(2.5e-3, rel=1e-12)
    assert iv[1].ppv.max() == 0.0
    soh = [r for r in recs if isinstance(r, m.SohRecord)]
    assert [(r.start, r.end, r.delivered) for r in soh] == [(0, 2000, 6000), (2000, 4000, 6000),
                                                            (4000, 6000, 6000)]


def test_a_long_trigger_is_cut_at_max_length():
    v = np.zeros((9000, 3))
    v[1000:8000, 2] = 2e-3
    tr = [r for r in _run(_monitor(), v, [4000]) if isinstance(r, m.TransientRecord)]
    assert tr[0].start == 500 and tr[0].end - tr[0].start == 3000 and tr[0].cut


def test_alarm_hysteresis_by_hand():
    """Levels 1 and 3 mm/s, hysteresis 0.2 (clear below 0.8 and 2.4 mm/s)."""
    al = m.AlarmState([1.0, 3.0], 0.2)
    x = [0.0, 1.5, 0.9, 0.7, 3.5, 2.5, 2.3, 1.2, 0.5]
    levels, changes = al.feed(x[:5])
    levels2, changes2 = al.feed(x[5:])
    assert list(levels) + list(levels2) == [0, 1, 1, 0, 2, 2, 1, 1, 0]
    assert changes == [(1, 0, 1), (3, 1, 0), (4, 0, 2)]
    assert changes2 == [(1, 2, 1), (3, 1, 0)]      # samples 6 and 8


def test_alarm_records_through_the_monitor():
    v = np.zeros((3000, 3))
    v[1000:1010, 1] = 3.5e-3
    v[1010:1500, 1] = 2.5e-3        # between 2.4 and 3: level 2 held (≥ 1 too)
    v[1500:1600, 1] = 0.9e-3        # level 1 held
    al = [r for r in _run(_monitor(alarm_levels=(1.0, 3.0)), v, [1005])
          if isinstance(r, m.AlarmRecord)]
    assert [(r.sample, r.previous, r.level) for r in al] == [(1000, 0, 2), (1500, 2, 1),
                                                             (1600, 1, 0)]
    assert al[0].threshold_mm_s == 3.0 and al[1].threshold_mm_s == pytest.approx(2.4)


def test_records_do_not_depend_on_the_block_cuts():
    rng = np.random.default_rng(5)
    v = rng.normal(0, 2e-4, (8000, 3))
    v[3000:3400] += 3e-3 * np.sin(2 * np.pi * 8 * np.arange(400) / FS)[:, None]
    for kind in ("level", "sta_lta"):
        a = _run(_monitor(trigger_kind=kind, sta=0.1, lta=1.0), v, [])
        b = _run(_monitor(trigger_kind=kind, sta=0.1, lta=1.0), v,
                 sorted(rng.choice(np.arange(1, 8000), 40, replace=False).tolist()))
        assert len(a) == len(b) and any(isinstance(r, m.TransientRecord) for r in a)
        for ra, rb in zip(sorted(a, key=_key), sorted(b, key=_key)):
            assert type(ra) is type(rb)
            for k, x in vars(ra).items():
                y = getattr(rb, k)
                if isinstance(x, np.ndarray):
                    np.testing.assert_allclose(x, y, rtol=1e-12, atol=1e-18)
                else:
                    assert x == y, k


def _key(r):
    return type(r).__name__, getattr(r, "start", getattr(r, "sample", -1))


@pytest.mark.parametrize("preset", ["geophone_4.5hz", "geophone_10hz"])
def test_self_test_recovers_the_transducer_within_2_percent(preset):
    """The fit of the digitised calibration step gives f0, ζ and G_eff of the datasheet."""
    ch = _channel(ins.sensor_preset(preset))
    st = m.self_test(ch, 2000.0, 1e-4)
    s = ch.sensor
    assert st.natural_frequency == pytest.approx(s.natural_frequency, rel=0.02)
    assert st.damping == pytest.approx(s.effective_damping, rel=0.02)
    assert st.sensitivity == pytest.approx(s.effective_sensitivity, rel=0.02)
    assert st.status == "pass"


def test_self_test_of_an_open_circuit_geophone_and_a_faulty_one():
    s = ins.Geophone(8.0, 0.3, 20.0, mass=0.01)
    st = m.self_test(_channel(s), 1000.0, 2e-4)
    assert (st.natural_frequency, st.damping, st.sensitivity) == pytest.approx(
        (8.0, 0.3, 20.0), rel=0.02)
    # a geophone whose suspension has drifted to 5.4 Hz while its datasheet says 4.5
    real = ins.Geophone(5.4, 0.644, 28.7, coil_resistance=381.0, shunt=19517.0, mass=0.0113)
    st = m.self_test(_channel(real), 1000.0, 1e-4)
    assert st.natural_frequency == pytest.approx(5.4, rel=0.02)
    assert m.self_test(_channel(ins.sensor_preset("accelerometer_mems")), 1000.0,
                       1e-4).status == "n/a"


def test_fit_of_a_noisy_damped_sine():
    """The least-squares fit on a closed-form damped sine with noise (SNR 40 dB)."""
    fs, f0, zeta = 500.0, 4.5, 0.5
    w0 = 2 * math.pi * f0
    wd = w0 * math.sqrt(1 - zeta ** 2)
    t = np.arange(1000) / fs
    y = 0.3 * np.exp(-zeta * w0 * t) * np.sin(wd * t)
    y += np.random.default_rng(1).normal(0, 0.003 * np.abs(y).max(), y.size)
    f, z, a, w, _ = m.fit_step_response(y, fs)
    assert (f, z, a) == pytest.approx((f0, zeta, 0.3), rel=0.02)


def _channel(sensor):
    from railvib_ros.site.world import SiteChannel
    dig = ins.Digitiser(1000.0, 24, 2.5)
    return SiteChannel("g", "RV", "S01", "", "HHZ", 0.0, 0.0, sensor, dig,
                       dig.response(sensor, 1000.0))


@pytest.mark.slow
def test_railvib_site_writes_the_device_records(tmp_path):
    """railvib_site: intervals.csv, soh.csv, alarms.csv, transients/*.mseed (ObsPy checks).

    The transients' counts are data.mseed's at the same times (ObsPy reads both); the
    intervals cover the run without overlap; the self-test passes on every geophone.
    """
    import csv
    obspy = pytest.importorskip("obspy")
    from railvib_ros.cli.site import main
    assert main(["site_demo", "--duration", "50", "--out", str(tmp_path), "--quiet",
                 "--set", "monitor.interval=10.0", "--set", "monitor.soh_interval=25.0"]) == 0
    rows = list(csv.DictReader(open(tmp_path / "intervals.csv")))
    stations = sorted({r["station"] for r in rows})
    assert stations == ["S00", "S01", "S02", "S03"]
    for s in stations:
        mine = [r for r in rows if r["station"] == s]
        assert [int(r["index"]) for r in mine] == list(range(5))
        assert mine[0]["start_utc"] == "2026-01-01T00:00:00.000000Z"
        assert all(a["end_utc"] == b["start_utc"] for a, b in zip(mine, mine[1:]))
    # the train passes at 40-46 s: interval 4 holds the largest PPV, nearest receiver first
    ppv4 = [float(r["ppv_mm_s"]) for r in rows if r["index"] == "4"]
    assert ppv4 == sorted(ppv4, reverse=True) and ppv4[0] > 10 * max(
        float(r["ppv_mm_s"]) for r in rows if r["index"] == "0")
    soh = list(csv.DictReader(open(tmp_path / "soh.csv")))
    assert {r["self_test_status"] for r in soh if r["index"] == "0"} == {"pass"}
    assert [int(r["delivered_samples"]) for r in soh if r["station"] == "S00"] == [25000, 25000]
    # alarms.csv: per station a chain of level changes, each from the level before it, a
    # raise at or above its threshold and a clearing below it; the train raises them
    alarms = list(csv.DictReader(open(tmp_path / "alarms.csv")))
    assert {r["station"] for r in alarms} <= set(stations) and alarms
    for s in stations:
        mine = [r for r in alarms if r["station"] == s]
        level = 0
        for r in mine:
            assert int(r["previous_level"]) == level != int(r["level"]), mine
            level = int(r["level"])
            v, thr = float(r["value_mm_s"]), float(r["threshold_mm_s"])
            assert (v >= thr) if r["state"] == "raised" else (v < thr), r
    raised = [r["time_utc"] for r in alarms if r["state"] == "raised"]
    assert all("2026-01-01T00:00:38" <= t <= "2026-01-01T00:00:50" for t in raised), raised
    data = obspy.read(str(tmp_path / "data.mseed"))
    files = sorted((tmp_path / "transients").glob("*.mseed"))
    assert files and files[0].name == "RV.S00.000000.mseed"
    for f in files:
        for tr in obspy.read(str(f)):
            ref = data.select(id=tr.id).slice(tr.stats.starttime, tr.stats.endtime)
            assert len(ref) == 1 and ref[0].stats.starttime == tr.stats.starttime
            np.testing.assert_array_equal(tr.data, ref[0].data)


def test_self_test_on_demand_reports_in_a_cut_soh_record():
    """StationDevice.self_test_now: an SOH record of the period so far with the self-test.

    The fit recovers the datasheet's f0, damping and sensitivity (the 2 % of the start-up
    test) at any time; the next SOH period starts where the request cut it and ends on the
    periods' grid (multiples of monitor.soh_interval), not a period after the cut.
    """
    from railvib_ros.config import load_scenario
    from railvib_ros.site.world import site_channels
    scn = load_scenario("site_demo", {"monitor.soh_interval": 10.0})
    channels = site_channels(scn)
    dev = m.StationDevice(scn, channels, "S00")
    fs = dev.channels[0].digitiser.sample_rate
    n = int(3.5 * fs)
    counts = np.zeros((n, len(dev.channels)))
    assert not [r for r in dev.add(0, counts, np.ones_like(counts, bool))
                if isinstance(r, m.SohRecord)]
    (rec,) = dev.self_test_now()
    assert isinstance(rec, m.SohRecord) and (rec.index, rec.start, rec.end) == (0, 0, n)
    for ch, t in zip(dev.channels, rec.self_tests):
        s = ch.sensor
        assert t.status == "pass" and t.channel_id == ch.seed_id
        assert abs(t.natural_frequency / s.natural_frequency - 1) < 0.02
        assert abs(t.damping / s.effective_damping - 1) < 0.02
        assert abs(t.sensitivity / s.effective_sensitivity - 1) < 0.02
    out = dev.add(n, np.zeros((int(10 * fs), len(dev.channels))),
                  np.ones((int(10 * fs), len(dev.channels)), bool))
    soh = [r for r in out if isinstance(r, m.SohRecord)]
    assert [(r.index, r.start, r.end, r.self_tests) for r in soh] == [
        (1, n, int(10 * fs), ())]
