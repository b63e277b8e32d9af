"""The instruments node: the live site streams the samples railvib_site writes.

The installation (railvib_launch: the world, one instruments process per station) in this
test run's ROS domain, a listening probe here; the
reference is :func:`railvib_ros.site.world.run_site` of the same scenario (the offline files).
"""

import datetime
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from railvib_ros.nodes._probe import Listener

pytestmark = [pytest.mark.requires_ros, pytest.mark.slow]

CONFIG = Path(__file__).resolve().parents[1] / "config"


def _exe(name):
    path = Path(sys.executable).parent / name
    return str(path) if path.exists() else shutil.which(name)


def _launch_site(params, ros_env, timeout=300.0, extra=()):
    """Run ``railvib_launch`` on a site parameters file at factor 0; return its output."""
    proc = subprocess.run([_exe("railvib_launch"), "--params-file", str(params),
                           "--real-time-factor", "0", *extra], env=ros_env,
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                          timeout=timeout)
    assert proc.returncode == 0, proc.stdout
    return proc.stdout


def _assemble(ref, raw):
    """Place every station's SensorRaw blocks into site-wide (counts, valid) arrays."""
    ids = [ch.seed_id for ch in ref.channels]
    counts = np.zeros(ref.digitised.counts.shape, dtype=np.int64)
    valid = np.zeros(ref.valid.shape, dtype=bool)
    by_station = {}
    for m in raw:
        by_station.setdefault(tuple(m.channel_ids), []).append(m)
    for chans, msgs in by_station.items():
        cols = [ids.index(c) for c in chans]
        msgs.sort(key=lambda m: m.sequence)
        # each station numbers its own blocks from 0; a block lost whole to a dropout is
        # a skipped number, every other block follows on from the one before
        assert len({m.sequence for m in msgs}) == len(msgs) and msgs[0].sequence == 0
        for a, b in zip(msgs, msgs[1:]):
            if b.sequence == a.sequence + 1:
                assert b.first_sample == a.first_sample + a.n_samples
        for m in msgs:
            sl = slice(m.first_sample, m.first_sample + m.n_samples)
            counts[sl, cols] = np.asarray(m.counts, dtype=np.int64).reshape(
                m.n_samples, len(cols))
            valid[sl, cols] = np.frombuffer(bytes(m.valid), dtype=np.uint8).reshape(
                m.n_samples, len(cols)).astype(bool)
    return counts, valid, by_station


def test_live_site_streams_the_offline_samples(ros_env, tmp_path):
    """30 s of site_faults (every fault, clock error) at factor 0: the counts of railvib_site.

    The installation as railvib_launch starts it: the world (vehicle_track,
    ground_propagation), one instruments process per station (two receivers share S01
    here), the analyser. Also: each station's sensors/info carries its channels' responses
    (sensitivity = the chain's); each station's blocks are continuous; the corrected
    velocity never NaN; the ground truth of the trains on pass_by and events is
    events.csv's (:func:`_check_announcements`); /diagnostics judges each channel as the
    offline record does (:func:`_check_health`: a 0.6 V full scale clips the flat train at
    0 m, 0.71 V peak, not the freight, 0.52 V).
    """
    from railvib_ros.site import world as site
    from railvib_ros.config import load_scenario
    from diagnostic_msgs.msg import DiagnosticArray
    from railvib_ros.msg import (GeophoneArray, PassBy, SensorFaults, SensorInfo, SensorRaw,
                                 TrackEvent)
    # two trains: the first is computed before the stream starts, the second (with a
    # 50 mm wheel flat: impacts) by the world's worker process
    over = {"site.duration": 30.0, "traffic.times": [5.0, 18.0],
            "traffic.wheel_flats": [0.0, 0.05], "digitiser.full_scale": 0.6,
            "site.stations": ["S00", "S01", "S01", "S03"],
            "traffic.vehicles": ["freight", "passenger"], "traffic.speeds": [30.0, 35.0],
            # the gain drift (S00, -30 % at its end) over before the trains: the flat train
            # must clip at 0 m (see _check_health)
            "faults.starts": [4.0, 2.0, 12.0, 20.0, 0.0, 25.0, 1.0, 8.0, 1.0],
            "faults.durations": [0.5, 5.0, 2.0, 3.0, 30.0, 2.0, 10.0, 6.0, 3.0],
            "ground.table_max_distance": 100.0}     # single cars: the default reach
    scn = load_scenario(CONFIG / "site_faults.yaml", over)
    params = tmp_path / "site.yaml"
    params.write_text(scn.to_yaml())
    lis = Listener({"sensors/raw": SensorRaw, "sensors/info": SensorInfo,
                    "sensors/velocity": GeophoneArray, "pass_by": PassBy,
                    "events": TrackEvent, "/diagnostics": DiagnosticArray,
                    "sensors/faults": SensorFaults})
    try:
        out = _launch_site(params, ros_env)
        lis.wait_for(lambda: len(lis.msgs["sensors/info"]) >= 3, 10.0, "sensors/info")
        lis.wait_for(lambda: len(lis.msgs["sensors/faults"]) >= 3, 10.0, "sensors/faults")
    finally:
        lis.close()
    assert "3 station(s) (S00, S01, S03)" in out
    ref = site.run_site(scn, 30.0)
    counts, valid, by_station = _assemble(ref, lis.msgs["sensors/raw"])
    assert len(by_station) == 3
    # every sample the recorder delivered offline arrived live, with the same count
    np.testing.assert_array_equal(valid, ref.valid)
    np.testing.assert_array_equal(counts[ref.valid], ref.digitised.counts[ref.valid])
    infos = {m.channels[0].channel_id.split(".")[1]: m for m in lis.msgs["sensors/info"]}
    assert sorted(infos) == ["S00", "S01", "S03"]
    described = {c.channel_id: c for m in infos.values() for c in m.channels}
    assert sorted(described) == sorted(c.seed_id for c in ref.channels)
    assert len({(m.header.stamp.sec, m.header.stamp.nanosec) for m in infos.values()}) == 1
    for ch in ref.channels:
        c = described[ch.seed_id]
        assert abs(c.sensitivity / ch.response.sensitivity - 1) < 1e-12
        assert len(c.poles_real) == len(ch.response.stages[0].poles)
    vel = lis.msgs["sensors/velocity"]
    assert len(vel) == len(lis.msgs["sensors/raw"])
    assert all(np.all(np.isfinite(m.velocities)) for m in vel)
    _check_announcements(ref, next(iter(infos.values())), lis.msgs["pass_by"],
                         lis.msgs["events"])
    _check_health(ref, lis.msgs["/diagnostics"])
    _check_faults(ref, next(iter(infos.values())), lis.msgs["sensors/faults"])
    _check_clock_state(ref, lis.msgs["sensors/raw"])


def _check_clock_state(ref, raw):
    """Each block's clock state: unlocked, quality 0, iff S01's jump acts at its first sample.

    The scenario's clock jump (read by hand: faults index 7, geophone_08m = S01, 8-14 s,
    +0.25 s: timing quality 100 - 20 lg(0.25 s / 1 µs) < 0 → 0), on the site's true time of
    the block's first sample.
    """
    from railvib_ros.msg import SensorRaw
    n_unlocked = 0
    for m in raw:
        t = ref.digitised.true_times[m.first_sample]
        unlocked = m.channel_ids[0].split(".")[1] == "S01" and 8.0 <= t < 14.0
        n_unlocked += unlocked
        assert (m.clock_state, m.timing_quality) == (
            (SensorRaw.CLOCK_UNLOCKED, 0) if unlocked else (SensorRaw.CLOCK_LOCKED, 100)), t
    assert n_unlocked > 0


def _check_faults(ref, info, msgs):
    """Each station's sensors/faults carries events.csv's fault rows of its channels.

    Against the rows railvib_site writes (``SiteRecord.events``, ISO text to the µs): kind,
    SEED id, start and end (site time 0 = the sensors/info stamp), amplitude and unit.
    """
    from railvib_ros.instruments import FAULT_KINDS
    t0 = info.header.stamp.sec + 1e-9 * info.header.stamp.nanosec

    def iso(t):
        return datetime.datetime.fromtimestamp(t, datetime.timezone.utc).strftime(
            "%Y-%m-%dT%H:%M:%S.%fZ")
    rows = sorted((r["kind"], r["channel"], r["start"], r["end"], r["amplitude"], r["unit"])
                  for r in ref.events() if r["kind"] in FAULT_KINDS)
    got = []
    by_station = {m.station: m for m in msgs}
    assert sorted(by_station) == ["S00", "S01", "S03"]
    for sta, m in by_station.items():
        for f in m.faults:
            assert f.channel_id.split(".")[1] == sta
            a = f.start.sec + 1e-9 * f.start.nanosec - t0
            b = f.end.sec + 1e-9 * f.end.nanosec - t0
            got.append((f.kind, f.channel_id, iso(round(ref_epoch(ref) + a, 6)),
                        iso(round(ref_epoch(ref) + b, 6)),
                        "%.9g" % f.amplitude if f.unit else "", f.unit))
    assert sorted(got) == rows and len(rows) >= len(FAULT_KINDS)


def ref_epoch(ref):
    """Site time 0 of the offline record, s since the epoch."""
    return datetime.datetime.fromisoformat(ref.start_time[:-1]).replace(
        tzinfo=datetime.timezone.utc).timestamp()


def _check_health(ref, arrays):
    """Check each /diagnostics channel status against the offline record, by another route.

    For every status received, at its ``time`` (the last sample counted): the clipped
    samples within CLIP_HOLD s before it and the faults acting then, taken from the whole
    offline record (``clipped & valid``, the fault windows) rather than block by block;
    WARN iff either. The last array's totals are the record's.
    """
    from railvib_ros import instruments as ins
    d = ref.digitised
    t = d.true_times
    hit = d.clipped & ref.valid
    ids = [ch.seed_id for ch in ref.channels]
    arrays = [a for a in arrays if any(s.name.startswith("instruments_") for s in a.status)]
    assert arrays
    seen_clip = set()
    last = {}
    for a in arrays:
        by = {s.hardware_id: s for s in a.status}
        # the station's stream status, and only its own channels
        assert any(h.startswith("instruments_") for h in by)
        for c, sid in enumerate(ids):
            if sid not in by:
                continue
            st = by[sid]
            last[sid] = {v.key: v.value for v in st.values}
            kv = {v.key: v.value for v in st.values}
            i = int(np.argmin(np.abs(t - float(kv["time"]))))
            assert abs(t[i] - float(kv["time"])) < 1e-6
            recent = int(hit[(t > t[i] - ins.CLIP_HOLD) & (t <= t[i]), c].sum())
            active = [f.kind for f in ref.faults if f.channel == c and f.mask(t[i])]
            assert kv["clipped_recent"] == str(recent), (sid, kv)
            assert kv["active_faults"] == ",".join(active), (sid, kv)
            assert kv["clipped_samples"] == str(int(hit[:i + 1, c].sum()))
            assert st.level == bytes([1 if recent or active else 0]), (sid, kv, st.level)
            if recent:
                seen_clip.add(c)
                assert "clipping" in st.message
    assert seen_clip == {0}                       # the flat train at 0 m only
    assert sorted(last) == sorted(ids)
    for c, sid in enumerate(ids):
        assert last[sid]["clipped_samples"] == str(int(hit[:, c].sum()))
        assert last[sid]["samples"] == str(int(ref.valid[:, c].sum()))
        assert last[sid]["missing_samples"] == str(int((~ref.valid[:, c]).sum()))
    assert int(last[ids[0]]["clipped_samples"]) > 0


def _ns(t):
    return t.sec * 1_000_000_000 + t.nanosec


def _check_announcements(ref, info, passes, events):
    """Check that the live trains' PassBy/TrackEvent carry the offline events.csv times.

    Site time 0 is the sensors/info stamp. Against the rows railvib_site writes to
    events.csv (``SiteRecord.events``, ISO 8601 to the µs; tolerance 1 µs: the rounding of
    the ISO text plus the ns rounding of the stamps), and against the offline record's
    floats (train start, last force sample, impact times) to 1 ns (one stamp rounding).
    """
    import datetime as dt
    t0 = _ns(info.header.stamp)
    start = dt.datetime.fromisoformat(ref.start_time[:-1])

    def site_s(iso):
        return (dt.datetime.fromisoformat(iso[:-1]) - start).total_seconds()
    rows = list(ref.events())
    station = ref.channels[0].station
    trains = [r for r in rows if r["kind"] == "train" and r["station"] == station]
    impacts = [r for r in rows if r["kind"] == "impact" and r["station"] == station]
    passes = sorted(passes, key=lambda m: m.id)
    assert [m.id for m in passes] == list(range(len(ref.trains))) == list(range(len(trains)))
    fs = ref.fs
    for m, row, tr, end in zip(passes, trains, ref.trains, ref.train_ends):
        assert m.vehicle == row["vehicle"] and "%.3f" % m.speed == row["speed_m_s"]
        assert _ns(m.header.stamp) == _ns(m.start_time)
        assert abs((_ns(m.start_time) - t0) * 1e-9 - site_s(row["start"])) <= 1e-6
        assert abs((_ns(m.end_time) - t0) * 1e-9 - 1 / fs - site_s(row["end"])) <= 1e-6
        assert abs(_ns(m.start_time) - t0 - tr.time * 1e9) <= 1
        assert abs(_ns(m.end_time) - t0 - (end + 1 / fs) * 1e9) <= 1
        assert (len(m.defects) > 0) == (tr.flat_length > 0)
        assert m.n_blocks == 0 and m.seed == tr.seed
    # impacts: the flat train's, in time order, each an events.csv impact row
    assert impacts and len(events) == len(impacts)
    events = sorted(events, key=lambda e: (e.pass_by_id, e.index))
    flat = [k for k, tr in enumerate(ref.trains) if tr.flat_length > 0]
    assert {e.pass_by_id for e in events} == set(flat)
    assert [e.index for e in events] == list(range(len(events)))
    assert all(e.n_events == len(events) and e.kind == "wheel_flat" for e in events)
    for e, row, ev in zip(events, impacts, ref.train_events[flat[0]]):
        assert abs((_ns(e.header.stamp) - t0) * 1e-9 - site_s(row["start"])) <= 1e-6
        assert abs((_ns(e.peak_time) - t0) * 1e-9 - site_s(row["end"])) <= 1e-6
        assert abs(_ns(e.header.stamp) - t0 - (ref.trains[flat[0]].time + ev.time) * 1e9) <= 1
        # the same computation in another process: equal to rounding (the kernel's
        # re-associated sums may take other SIMD paths there: a few ulp, seen in CI)
        assert e.peak_force == pytest.approx(ev.peak_force, rel=1e-12)
        assert e.wheelset == ev.wheelset


def test_launch_duration_sets_the_site():
    """railvib_launch --duration D: site.duration = D; refused for a scenario not a site."""
    from railvib_ros.nodes import launch
    opts, _ = launch.parse_args(["--duration", "30"])
    assert launch._overrides(opts) == {"site.duration": 30.0, "stream.passes": 0}
    opts, _ = launch.parse_args(["--duration", "30", "--passes", "2"])
    assert launch._overrides(opts)["stream.passes"] == 2
    with pytest.raises(SystemExit):
        launch.parse_args(["--duration", "-1"])
    r = subprocess.run([_exe("railvib_launch"), "--duration", "30"], capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 2 and "is not a site" in r.stderr, r.stderr
    assert r.stderr.count("\n") == 1


def test_instruments_refuses_a_station_the_site_has_not(ros_env, tmp_path):
    """A station the site has not: one line naming the parameter and its values, status 2.

    -p station:=S09 (no receiver there), a site of several stations without -p station, a
    scenario without traffic.
    """
    cases = [(["--params-file", str(CONFIG / "site_demo.yaml"), "-p", "station:=S09"],
              "station = 'S09' has no receivers: must be one of site.stations "
              "(S00, S01, S02, S03)"),
             (["--params-file", str(CONFIG / "site_demo.yaml")],
              "station = '': must be one of site.stations (S00, S01, S02, S03)"),
             (["--params-file", str(CONFIG / "soft_passenger.yaml"), "-p", "station:=S00"],
              "it is not a site")]
    for args, text in cases:
        r = subprocess.run([_exe("instruments"), "--ros-args", *args], env=ros_env,
                           capture_output=True, text=True, timeout=60)
        assert r.returncode == 2, (args, r.stdout, r.stderr)
        assert text in r.stdout + r.stderr, (args, r.stdout, r.stderr)
        assert "Traceback" not in r.stdout + r.stderr


def test_bench_installation_runs(bench):
    """bench/bench_installation.py at toy size (site_demo, 1 train, 30 s live; must not rot).

    Its checks: every sample of every station delivered, equal to railvib_site offline;
    the live analyser finds the train at every station, bands within 0.5 dB of the truth
    (in the correction's pass band).
    """
    import os
    assert bench("bench_installation").main(["--quick", "--domain-id",
                                             os.environ["ROS_DOMAIN_ID"]]) == 0


def test_record_mseed_writes_what_obspy_reads_as_the_offline_site(ros_env, tmp_path):
    """railvib_record --mseed: the live counts as miniSEED + StationXML, read by ObsPy.

    The traces hold the samples of railvib_site (dropout = a gap), the StationXML the same
    overall sensitivity, and the start time is the recorder's stamp. The clock jump (S01,
    +0.25 s over [3, 4) s) is in the recorder's flags (get_flags): the run cut where the
    instruments node's blocks turn unlocked and locked again, the records of the unlocked
    trace (stamped 0.25 s ahead) without "clock locked" and of timing quality 0, every other
    record of the site locked, quality 100.
    """
    obspy = pytest.importorskip("obspy")
    import time
    from railvib_ros.site import world as site
    from railvib_ros.config import load_scenario
    scn = load_scenario(CONFIG / "site_faults.yaml", {
        "site.duration": 12.0, "traffic.times": [2.0],
        "traffic.wheel_flats": [], "traffic.vehicles": ["passenger"],
        "traffic.speeds": [30.0],
        "faults.starts": [4.0, 2.0, 6.0, 8.0, 0.0, 9.0, 1.0, 3.0, 5.0],
        "faults.durations": [0.5, 1.0, 1.0, 1.0, 12.0, 1.0, 1.0, 1.0, 5.0],
        "ground.table_max_distance": 100.0})     # one single car: the default reach
    params = tmp_path / "site.yaml"
    params.write_text(scn.to_yaml())
    out = tmp_path / "mseed"
    rec = subprocess.Popen([_exe("railvib_record"), "-o", str(tmp_path / "bag"), "--mseed",
                            str(out), "--topics", "sensors/raw", "sensors/info",
                            "--duration", "60"], env=ros_env, stdout=subprocess.PIPE,
                           stderr=subprocess.STDOUT, text=True)
    try:
        first = [rec.stdout.readline() for _ in range(2)]      # integrity, then recording
        assert "graph integrity on" in first[0] and "recording" in first[1], first
        time.sleep(2.0)   # discovery
        _launch_site(params, ros_env)
        # the node exits once its blocks are acknowledged by the reader; the recorder takes
        # them from its reader cache one callback at a time: give it time before stopping
        time.sleep(8.0)
        rec.send_signal(2)
        text, _ = rec.communicate(timeout=30)
    finally:
        if rec.poll() is None:
            rec.kill()
    assert rec.returncode == 0, text
    ref = site.run_site(scn, 12.0)
    st = obspy.read(str(out / "data.mseed"))
    inv = obspy.read_inventory(str(out / "stations.xml"))
    for c, ch in enumerate(ref.channels):
        trs = st.select(id=ch.seed_id)
        n_runs = len(trs)
        got = np.concatenate([tr.data for tr in trs.sort(["starttime"])])
        np.testing.assert_array_equal(got, ref.digitised.counts[ref.valid[:, c], c])
        # the dropout on geophone_00m; the clock jump's own trace on geophone_08m
        assert n_runs == {0: 2, 1: 3}.get(c, 1)
        _check_clock_flags(out / "data.mseed", ch.seed_id, trs if c == 1 else None,
                           tmp_path)
        resp = inv.select(station=ch.station)[0][0][0].response
        assert abs(resp.instrument_sensitivity.value / ch.response.sensitivity - 1) < 1e-9
        # and evalresp of the live StationXML = the offline chain (0.01 dB, 1-400 Hz)
        f = np.logspace(0, np.log10(400.0), 30)
        ev = resp.get_evalresp_response_for_frequencies(f, output="VEL")
        np.testing.assert_allclose(20 * np.log10(np.abs(ev)),
                                   20 * np.log10(np.abs(ch.response.response(f))), atol=0.01)


def _check_clock_flags(path, seed_id, trs, tmp_path):
    """Each record of ``seed_id`` in ``path``: unlocked, quality 0, iff in the jump's trace.

    ``trs``: the channel's traces sorted by start time (the middle one the clock jump's),
    or None for a channel without a clock fault. The records of a channel are in the order
    of its traces (write_live writes run after run): the count of samples before a record
    tells its trace.
    """
    import obspy
    from obspy.io.mseed.util import get_flags
    _, sta, _, cha = seed_id.split(".")
    data = Path(path).read_bytes()
    window = (0, 0)
    if trs is not None:
        assert abs(trs[1].stats.starttime - trs[0].stats.endtime - 0.25) < 0.01, trs
        window = (trs[0].stats.npts, trs[0].stats.npts + trs[1].stats.npts)
    done = n_unlocked = 0
    for off in range(0, len(data), 4096):
        rec = data[off:off + 4096]
        if rec[8:13].decode().strip() != sta or rec[15:18].decode() != cha:
            continue
        one = tmp_path / "record.mseed"
        one.write_bytes(rec)
        unlocked = window[0] <= done < window[1]
        n_unlocked += unlocked
        f = get_flags(str(one))
        assert f["io_and_clock_flags_counts"]["clock_locked"] == (0 if unlocked else 1), done
        assert f["timing_quality"]["min"] == (0 if unlocked else 100), done
        done += obspy.read(str(one))[0].stats.npts
    assert (n_unlocked > 0) == (trs is not None)


def test_self_test_on_demand(ros_env):
    """monitor/self_test 'S01' (std_msgs/String): that recorder reports a self-test at once.

    One instruments process alone (no world): given a site clock, a request naming another
    station changes nothing, one naming S01 makes it publish an SOH record whose self-test
    passes on every channel (the fit within 10 % of the datasheet; test_device_monitor
    holds the 2 %).
    """
    import time
    from sensor_msgs.msg import TimeReference
    from std_msgs.msg import String
    from railvib_ros.msg import MonitorSoh
    from railvib_ros.nodes._ros import QOS
    proc = subprocess.Popen([_exe("instruments"), "--ros-args", "--params-file",
                             str(CONFIG / "site_demo.yaml"), "-p", "station:=S01"],
                            env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)
    lis = Listener({"monitor/soh": MonitorSoh}, tagged=False)
    try:
        clock = lis.node.create_publisher(TimeReference, "site/clock", QOS["site/clock"])
        req = lis.node.create_publisher(String, "monitor/self_test", QOS["monitor/self_test"])
        msg = TimeReference()
        msg.header.stamp.sec = 1767225600          # site time 0 = 2026-01-01T00:00:00Z
        msg.time_ref.sec = int(time.time())
        clock.publish(msg)
        lis.wait_for(lambda: req.get_subscription_count() > 0, 60, "the recorder")
        time.sleep(1.0)                              # its site clock in
        req.publish(String(data="S02"))
        time.sleep(1.0)
        assert lis.msgs["monitor/soh"] == []
        t_end = time.monotonic() + 30
        while not lis.msgs["monitor/soh"] and time.monotonic() < t_end:
            req.publish(String(data="S01"))          # again until the node has the clock
            time.sleep(1.0)
        soh = lis.msgs["monitor/soh"]
        assert soh and soh[0].station == "S01" and soh[0].index == 0, soh
        assert soh[0].self_test_status and set(soh[0].self_test_status) == {"pass"}
    finally:
        lis.close()
        proc.send_signal(2)
        try:
            out, _ = proc.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            out, _ = proc.communicate()
    assert "Traceback" not in out, out
