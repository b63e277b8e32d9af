"""The analyser reading the sensors (``analyser.input: sensors``): live, against the truth.

Real ``instruments`` and ``analyser`` processes in this test run's ROS domain, a listening
probe here. The reference is the ground truth of :func:`railvib_ros.site.world.run_site` of the
same scenario (the velocity before the transducer), which the analyser never sees.
"""

import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from railvib_ros.nodes._probe import Listener

pytestmark = [pytest.mark.requires_ros, pytest.mark.slow]

CONFIG = Path(__file__).resolve().parents[1] / "config"
# two trains of site_demo in 80 s (as test_monitor's offline site); two single cars need
# only the default reach of the ground (site_demo's 390 m is for its whole trains)
TWO_TRAINS = {"traffic.times": [15.0, 50.0], "traffic.vehicles": ["passenger", "freight"],
              "traffic.speeds": [30.0, 22.0], "traffic.wheel_flats": [0.0, 0.0],
              "site.duration": 80.0, "ground.table_max_distance": 100.0}


def _exe(name):
    path = Path(sys.executable).parent / name
    return str(path) if path.exists() else shutil.which(name)


def _start(name, params, env, *extra):
    return subprocess.Popen([_exe(name), "--ros-args", "--params-file", str(params), *extra],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)


def _stop(proc, timeout=30.0):
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    try:
        out, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, _ = proc.communicate()
    return out


def _wait_line(proc, text, timeout):
    """Read ``proc``'s output until a line holds ``text``; return the lines read."""
    lines, t_end = [], time.monotonic() + timeout
    while time.monotonic() < t_end:
        line = proc.stdout.readline()
        if not line:
            break
        lines.append(line)
        if text in line:
            return lines
    raise AssertionError(f"no line with {text!r} in {timeout} s:\n{''.join(lines)}")


def _health(arrays):
    return [s for a in arrays for s in a.status if s.name == "analyser: health"]


def test_analyser_finds_every_train_at_every_station(ros_env, tmp_path):
    """site_demo, two trains, factor 0: each train once at each of the 4 stations.

    The world (vehicle_track, ground_propagation) and the four stations' instruments run as
    their own processes, as railvib_launch starts them; the analyser reads sensors/raw only.

    No false event; the bands 8-100 Hz of each event within 0.5 dB of the ground truth's
    over the event's samples (site time 0 = the SensorInfo stamp); the Assessment and the metrics
    per receiver, complete, with the running values of the station; a station that stops
    (the instruments node finished) is WARN on /diagnostics, named.
    """
    from diagnostic_msgs.msg import DiagnosticArray
    from railvib_ros.site import world as site
    from railvib_ros.analysis import octave
    from railvib_ros.config import load_scenario
    from railvib_ros.msg import Assessment, OctaveBands, SensorInfo, VibrationMetrics
    scn = load_scenario(CONFIG / "site_demo.yaml", TWO_TRAINS)
    assert scn.analyser_input == "sensors"          # auto: a site scenario
    params = tmp_path / "site.yaml"
    params.write_text(scn.to_yaml())
    lis = Listener({"octave_bands": OctaveBands, "assessment": Assessment,
                    "metrics": VibrationMetrics, "/diagnostics": DiagnosticArray,
                    "sensors/info": SensorInfo})
    ana = _start("analyser", params, ros_env)
    try:
        _wait_line(ana, "waiting for sensors/info", 60.0)
        # the rest of the installation, node by node: the world and one recorder per station
        fast = ("-p", "stream.real_time_factor:=0.0")
        procs = [_start(n, params, ros_env, *fast)
                 for n in ("vehicle_track", "ground_propagation")]
        procs += [_start("instruments", params, ros_env, *fast, "-p", f"station:={st}")
                  for st in ("S00", "S01", "S02", "S03")]
        try:
            outs = [p.communicate(timeout=400.0)[0] for p in procs]
        finally:
            for p in procs:
                if p.poll() is None:
                    p.kill()
        assert [p.returncode for p in procs] == [0] * 6, "\n".join(outs)[-5000:]
        # 8 events x 1 receiver; then a stale station is WARN after 2 s without a block
        lis.wait_for(lambda: len(lis.msgs["assessment"]) >= 8, 60.0, "8 assessments")
        time.sleep(3.5)
    finally:
        out = _stop(ana)
        lis.close()
    assert ana.returncode == 0, out
    assert "Traceback" not in out
    ref = site.run_site(scn, 80.0)
    bands = octave.third_octave_bands(8.0, 100.0)
    # site time 0: the recorder's SensorInfo stamp (the events' clock)
    info = lis.msgs["sensors/info"][-1]
    t0 = info.header.stamp.sec * 10 ** 9 + info.header.stamp.nanosec
    by_station = {}
    for m in lis.msgs["octave_bands"]:
        by_station.setdefault(m.station, []).append(m)
    assert sorted(by_station) == ["S00", "S01", "S02", "S03"]
    worst = 0.0
    for st, msgs in by_station.items():
        msgs.sort(key=lambda m: m.pass_by_id)
        # every train once, nothing else (the truth only labels the events)
        assert [list(m.truth_pass_by_ids) for m in msgs] == [[0], [1]], st
        assert [m.pass_by_id for m in msgs] == [0, 1]
        c = [ch.station for ch in ref.channels].index(st)
        for m in msgs:
            assert m.complete and m.incomplete_reason == "" and not m.running
            a = m.event_start.sec * 10 ** 9 + m.event_start.nanosec
            b = m.event_end.sec * 10 ** 9 + m.event_end.nanosec
            i, j = round((a - t0) * 1e-9 * ref.fs), round((b - t0) * 1e-9 * ref.fs)
            assert abs(m.record_time - (j - i) / ref.fs) < 1e-9
            want = octave.record_band_levels(ref.truth[i:j, c], ref.fs, bands,
                                             m.averaging_time, window="rectangular").levels
            got = np.array(m.levels)[[list(m.frequencies).index(f) for f in bands.nominal]]
            worst = max(worst, float(np.max(np.abs(got - want[:, 0]))))
    assert worst < 0.5
    ass = lis.msgs["assessment"]
    assert len(ass) == 8 and all(m.complete for m in ass)
    for st in by_station:
        mine = sorted((m for m in ass if m.station == st), key=lambda m: m.pass_by_id)
        # the running values grow with the station's events (fourth-power sum of VDV)
        assert mine[1].vdv_b_total == pytest.approx(
            (mine[0].vdv_b ** 4 + mine[1].vdv_b ** 4) ** 0.25, rel=1e-9)
        # Takte on the site clock: the union of both events' (30 s each, from takt_start),
        # a shared one with the larger maximum; KB_FTm = sqrt(mean KB_FTi^2), <= 0.1 as 0
        takte = {}
        for m in mine:
            k0 = m.takt_start.sec // 30
            for k, fti in enumerate(m.kb_fti):
                takte[k0 + k] = max(takte.get(k0 + k, 0.0), fti)
        fti = np.array([x if x > 0.1 else 0.0 for x in takte.values()])
        assert mine[1].takte_total == len(takte)
        assert mine[1].kb_ftm_total == pytest.approx(np.sqrt(np.mean(fti ** 2)), abs=1e-12)
    assert len(lis.msgs["metrics"]) == 8
    last = _health(lis.msgs["/diagnostics"])[-1]
    assert last.level == bytes([1])
    for st in ("S00", "S01", "S02", "S03"):
        assert f"station {st}: no block for" in last.message


def test_analyser_without_stations_says_what_it_waits_for(ros_env, tmp_path):
    """No station running: one /diagnostics status, WARN, waiting; no result; clean stop."""
    from diagnostic_msgs.msg import DiagnosticArray
    from railvib_ros.config import load_scenario
    from railvib_ros.msg import Assessment, OctaveBands
    scn = load_scenario(CONFIG / "site_demo.yaml")
    params = tmp_path / "site.yaml"
    params.write_text(scn.to_yaml())
    lis = Listener({"octave_bands": OctaveBands, "assessment": Assessment,
                    "/diagnostics": DiagnosticArray})
    ana = _start("analyser", params, ros_env)
    try:
        lis.wait_for(lambda: len(lis.msgs["/diagnostics"]) >= 3, 60.0, "/diagnostics")
    finally:
        out = _stop(ana)
        lis.close()
    assert ana.returncode == 0, out
    assert "Traceback" not in out
    for arr in lis.msgs["/diagnostics"]:
        (st,) = arr.status
        assert st.level == bytes([1]) and st.name == "analyser: health"
        assert st.message.startswith("waiting for the stations: no sensors/info yet")
    assert not lis.msgs["octave_bands"] and not lis.msgs["assessment"]


@pytest.mark.parametrize("override, line", [
    ("analyser.trigger.sta:=20.0",
     "analyser.trigger.sta = 20.0 s: must be < analyser.trigger.lta = 10.0 s"),
    ("analyser.trigger.off:=5.0",
     "analyser.trigger.off = 5.0: must be < analyser.trigger.on = 4.0"),
    ("analyser.input:=camera", "analyser.input = 'camera': must be one of 'auto', 'ideal',"),
])
def test_analyser_rejects_a_bad_trigger_before_any_work(ros_env, tmp_path, override, line):
    """A trigger with sta >= lta or off >= on, an unknown input: one line naming it, status 2."""
    params = tmp_path / "site.yaml"
    from railvib_ros.config import load_scenario
    params.write_text(load_scenario(CONFIG / "site_demo.yaml").to_yaml())
    r = subprocess.run([_exe("analyser"), "--ros-args", "--params-file", str(params), "-p",
                        override], env=ros_env, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, r.stdout + r.stderr
    err = [ln for ln in (r.stdout + r.stderr).splitlines() if "configuration error" in ln]
    assert len(err) == 1 and line in err[0]
    assert "Traceback" not in r.stdout + r.stderr


def _info(station, epoch_ns, response, fs):
    """Return the SensorInfo of a one-channel station RV.<station>..HHZ."""
    from railvib_ros.msg import ChannelResponse, SensorInfo
    from railvib_ros.nodes._ros import fill, stamp_from_ns
    pz, gain = response.stages
    r = ChannelResponse()
    r.channel_id, r.receiver_name, r.sensor = f"RV.{station}..HHZ", "geophone_00m", "test"
    r.poles_real, r.poles_imag = fill([p.real for p in pz.poles]), fill([p.imag for p in
                                                                        pz.poles])
    r.zeros_real, r.zeros_imag = fill([z.real for z in pz.zeros]), fill([z.imag for z in
                                                                        pz.zeros])
    r.normalization_factor = float(pz.normalization_factor)
    r.normalization_frequency = float(pz.normalization_frequency)
    r.sensor_gain, r.digitiser_gain = float(pz.stage_gain), float(gain.stage_gain)
    r.decimation_factor, r.sample_rate = 1, fs
    r.sensitivity = response.sensitivity
    r.sensitivity_frequency = response.sensitivity_frequency
    m = SensorInfo()
    m.header.stamp = stamp_from_ns(epoch_ns)
    m.channels = [r]
    return m


def _raw(station, seq, first, counts):
    import array
    from railvib_ros.msg import SensorRaw
    m = SensorRaw()
    m.sequence, m.first_sample, m.sample_rate, m.n_samples = seq, first, 1000.0, counts.size
    m.channel_ids, m.receiver_names = [f"RV.{station}..HHZ"], ["geophone_00m"]
    m.counts = array.array("i", counts.astype(np.int32).tobytes())
    m.valid = array.array("B", bytes([1]) * counts.size)
    m.clipped = array.array("B", bytes(counts.size))
    return m


def test_stations_numbered_apart_a_gap_and_a_malformed_block(ros_env, tmp_path):
    """Two recorders, each its own SensorInfo and sequence from 0 (as issue 19's stations).

    30 s of counts (noise, a burst at 15-17 s) from S00 and S01; S00 loses block 160 (in
    the burst): its event is complete = false ("gap"), the gap logged and counted; S01's
    is complete. A block of S01 with too few counts is dropped and counted, and the node
    goes on. Site clock: the event starts at epoch + its first sample (1 ms each).
    """
    import json
    from diagnostic_msgs.msg import DiagnosticArray
    from std_msgs.msg import String
    from railvib_ros import instruments as ins
    from railvib_ros.config import load_scenario
    from railvib_ros.msg import OctaveBands, SensorInfo, SensorRaw
    from railvib_ros.nodes._ros import QOS
    params = tmp_path / "site.yaml"
    params.write_text(load_scenario(CONFIG / "site_demo.yaml").to_yaml())
    lis = Listener({"octave_bands": OctaveBands, "/diagnostics": DiagnosticArray,
                    "/analyser/counters": String})
    # one writer per recorder, as the stations' processes (depth 1 each: transient local)
    pub_info = [lis.node.create_publisher(SensorInfo, "sensors/info", QOS["sensors/info"])
                for _ in range(2)]
    pub_raw = lis.node.create_publisher(SensorRaw, "sensors/raw", QOS["sensors/raw"])
    ana = _start("analyser", params, ros_env)
    pz = ins.sensor_preset("geophone_4.5hz").poles_zeros()
    resp = ins.Response((pz, ins.GainStage(4.0e5)), pz.normalization_frequency)
    epoch = 1_767_225_600 * 10 ** 9                 # 2026-01-01T00:00:00Z
    rng = np.random.default_rng(3)
    x = rng.normal(0, 50, (30000, 2))
    x[15000:17000] *= 40
    x = np.rint(x)
    try:
        _wait_line(ana, "waiting for sensors/info", 60.0)
        time.sleep(2.0)                              # discovery of the probe's publishers
        pub_info[0].publish(_info("S00", epoch, resp, 1000.0))
        pub_info[1].publish(_info("S01", epoch, resp, 1000.0))
        time.sleep(1.0)
        for k in range(300):
            for s, st in enumerate(("S00", "S01")):
                if st == "S00" and k == 160:
                    continue                             # not delivered
                pub_raw.publish(_raw(st, k, 100 * k, x[100 * k:100 * k + 100, s]))
                if st == "S01" and k == 50:              # a malformed extra block
                    bad = _raw(st, 51, 5100, x[:100, s])
                    bad.n_samples = 101
                    pub_raw.publish(bad)
            if k % 20 == 19:
                time.sleep(0.05)
        t_end = time.monotonic() + 60.0
        while len(lis.msgs["octave_bands"]) < 2 and time.monotonic() < t_end:
            time.sleep(0.1)
        time.sleep(1.5)
    finally:
        out = _stop(ana)
        lis.close()
    assert len(lis.msgs["octave_bands"]) >= 2, out
    assert ana.returncode == 0, out
    assert "Traceback" not in out
    by = {m.station: m for m in lis.msgs["octave_bands"]}
    assert sorted(by) == ["S00", "S01"] and len(lis.msgs["octave_bands"]) == 2
    assert not by["S00"].complete and by["S00"].incomplete_reason == "gap"
    assert by["S01"].complete and by["S01"].incomplete_reason == ""
    for m in by.values():
        a = m.event_start.sec * 10 ** 9 + m.event_start.nanosec - epoch
        b = m.event_end.sec * 10 ** 9 + m.event_end.nanosec - epoch
        assert a % 10 ** 6 == 0 and b % 10 ** 6 == 0          # on the 1 ms sample grid
        assert 12.5e9 < a < 15.0e9 and 17.0e9 < b < 25.0e9     # the burst, pre, post
        assert list(m.truth_pass_by_ids) == []                 # no ground truth here
    assert "station S00: 1 block(s), 100 sample(s) lost before block 161" in out
    c = json.loads(lis.msgs["/analyser/counters"][-1].data)
    assert (c["dropped_malformed"], c["gaps"], c["blocks_lost"], c["events"],
            c["events_incomplete"]) == (1, 1, 1, 2, 1)
