"""Integration tests of the node graph: real processes started by railvib_launch.

Each test starts ``railvib_launch`` (three node processes and the launcher) in this test
run's own ROS domain (``ros_env`` from conftest), listens with rclpy in this process and
checks what a consumer of a real installation would see.
"""

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from railvib_ros.nodes._probe import Listener

pytestmark = [pytest.mark.requires_ros, pytest.mark.slow]

BIN = Path(sys.executable).parent
LAUNCH_TIMEOUT = 180.0   # s: a cold start computes the ground table (~10 s), CI is shared


def _exe(name):
    path = BIN / name
    return str(path) if path.exists() else shutil.which(name)


class Graph:
    """A running ``railvib_launch`` with its output collected line by line."""

    started = []

    def __init__(self, env, *args):
        Graph.started.append(self)
        self.args = [_exe("railvib_launch"), *args]
        self.t_start = time.monotonic()
        self.proc = subprocess.Popen(self.args, env=env, stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, text=True)
        self.lines = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        for line in self.proc.stdout:
            self.lines.append(line.rstrip("\n"))

    @property
    def output(self):
        return "\n".join(self.lines)

    def pids(self):
        """Node name → list of pids the launcher reported starting."""
        out = {}
        for line in list(self.lines):
            m = re.search(r"started (\w+) \(pid (\d+)\)", line)
            if m:
                out.setdefault(m.group(1), []).append(int(m.group(2)))
        return out

    def wait(self, timeout=LAUNCH_TIMEOUT):
        try:
            rc = self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.stop()
            raise AssertionError(f"railvib_launch did not finish in {timeout} s:\n"
                                 f"{self.output[-5000:]}")
        self._reader.join(5.0)
        return rc

    def stop(self):
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(10.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


@pytest.fixture(autouse=True)
def _no_graph_left_running():
    """Whatever a test did, no graph of it outlives it (the next test shares the domain)."""
    yield
    while Graph.started:
        Graph.started.pop().stop()


def _msg_types():
    from railvib_ros.msg import (GeophoneArray, OctaveBands, PassBy, SleeperForces,
                                 VibrationMetrics)
    from sensor_msgs.msg import PointCloud2
    from std_msgs.msg import String
    return dict(pass_by=PassBy, sleeper_forces=SleeperForces, velocity=GeophoneArray,
                analysis=GeophoneArray,
                bands=OctaveBands, metrics=VibrationMetrics, levels=PointCloud2,
                string=String)


def _topics(*names, counters=()):
    t = _msg_types()
    table = {"pass_by": t["pass_by"], "sleeper_forces": t["sleeper_forces"],
             "geophones/velocity": t["velocity"], "geophones/analysis": t["analysis"],
             "octave_bands": t["bands"],
             "metrics": t["metrics"], "geophones/levels": t["levels"]}
    out = {n: table[n] for n in names}
    for node in counters:
        out[f"/{node}/counters"] = t["string"]
    return out


def _final_bands(listener, pass_id=None):
    return [m for m in listener.msgs["octave_bands"]
            if not m.running and (pass_id is None or m.pass_by_id == pass_id)]


def _counters(listener, node):
    msgs = listener.msgs[f"/{node}/counters"]
    return json.loads(msgs[-1].data) if msgs else {}


def _assert_clean(graph, rc):
    assert rc == 0, graph.output[-5000:]
    assert "Traceback" not in graph.output, graph.output[-5000:]


# --------------------------------------------------------------------------- tests

def test_streamed_bands_equal_offline_bands(ros_env):
    """Two pass-bys at real-time factor 0: forces, velocities and bands equal offline.

    The bands of every receiver of both pass-bys equal the offline spectral path
    (hybrid.Chain.band_levels: forces → S_vv = |Σ Y_i F̃_i|²/T → bands) of the same
    pass-by's forces (same seed) within 0.1 dB.
    """
    from railvib_ros import stream
    from railvib_ros.analysis import octave
    from railvib_ros.chain import coupling, hybrid
    from railvib_ros.config import load_scenario

    lis = Listener(_topics("pass_by", "sleeper_forces", "geophones/velocity",
                           "geophones/analysis", "octave_bands", "metrics", "geophones/levels"))
    try:
        g = Graph(ros_env, "--passes", "2", "--real-time-factor", "0")
        rc = g.wait()
        _assert_clean(g, rc)
        lis.wait_for(lambda: len(_final_bands(lis)) >= 8 and
                     len(lis.msgs["geophones/levels"]) >= 2, 10.0, "all results")
    finally:
        lis.close()
    scn = load_scenario(None)
    names = list(scn.receivers.names)
    # the human summary of each pass-by
    for name in names:
        assert g.output.count(f"{name} (") == 2
    passes = {m.id: m for m in lis.msgs["pass_by"]}
    assert sorted(passes) == [0, 1]
    # seed = base + pass index, and each PassBy carries the configuration that made it
    for i in (0, 1):
        pb = passes[i]
        assert pb.seed == scn.unevenness_seed + i
        again = load_scenario_from_text(pb.config_yaml)
        assert again.digest == pb.config_digest
        assert again.unevenness_seed == pb.seed
    forces = {i: [m for m in lis.msgs["sleeper_forces"] if m.pass_by_id == i] for i in (0, 1)}
    vel = {i: [m for m in lis.msgs["geophones/velocity"] if m.pass_by_id == i]
           for i in (0, 1)}
    for i in (0, 1):
        n_blocks = passes[i].n_blocks
        assert [m.sequence for m in forces[i]] == list(range(n_blocks))
        assert [m.sequence for m in vel[i]] == list(range(n_blocks))
        assert forces[i][-1].last and vel[i][-1].last
        # stamps follow simulated time: exactly one block length (in ns) apart
        stamps = [m.header.stamp.sec * 10 ** 9 + m.header.stamp.nanosec for m in forces[i]]
        block_ns = round(scn.stream.block_length / scn.sample_rate * 1e9)
        assert set(np.diff(stamps)) == {block_ns}
        assert [m.header.stamp for m in vel[i]] == [m.header.stamp for m in forces[i]]
        assert all(m.complete for m in vel[i])
    # streamed forces = the offline force record of the same pass-by (same seed)
    n_s = len(forces[0][0].sleeper_x)
    f0 = np.vstack([np.frombuffer(m.forces).reshape(-1, n_s) for m in forces[0]])
    scn0 = load_scenario_from_text(passes[0].config_yaml)
    rec = hybrid.force_record(scn0, "total")
    np.testing.assert_allclose(f0, rec.forces, rtol=0, atol=1e-9 * np.abs(rec.forces).max())
    f1 = np.vstack([np.frombuffer(m.forces).reshape(-1, n_s) for m in forces[1]])
    assert np.sqrt(np.mean((f1 - f0) ** 2)) > 1e-3 * np.sqrt(np.mean(f0 ** 2))  # seeds differ
    # streamed velocity = offline convolution of the same forces (z-up in the message)
    chain = hybrid.Chain(scn0)
    v_off = chain.velocity(rec)                    # the offline chain, downward positive
    h, _ = chain.impulse_responses(rec)
    np.testing.assert_allclose(coupling.convolve(f0, h, lead=chain.impulse_lead(rec.fs)),
                               v_off, rtol=0, atol=1e-12 * np.abs(v_off).max())
    v_str = -np.vstack([np.frombuffer(m.velocities).reshape(-1, len(names)) for m in vel[0]])
    rel = np.sqrt(np.mean((v_str - v_off) ** 2, axis=0) / np.mean(v_off ** 2, axis=0))
    assert np.all(rel < 1e-6), rel
    assert all(m.window == "" for m in vel[0])           # the sensor stream
    # the analysis stream: the whole response to the windowed forces, from -lead, n_fft long
    window, flat = scn.analysis.window_for("total")
    lead, n_fft = chain.impulse_lead(rec.fs), chain.n_fft(rec)
    ana = [m for m in lis.msgs["geophones/analysis"] if m.pass_by_id == 0]
    bl_len = scn.stream.block_length
    assert [m.sequence for m in ana] == list(range(-(-n_fft // bl_len)))
    assert ana[-1].last and all(m.complete for m in ana)
    assert all(m.window == window for m in ana)
    t0 = stamp_s(passes[0].start_time) - lead / rec.fs
    # float seconds near 1.8e9 resolve only 2.4e-7 s: compare to 1 µs (a block is 0.1 s)
    assert stamp_s(ana[0].header.stamp) == pytest.approx(t0, abs=1e-6)
    a_str = -np.vstack([np.frombuffer(m.velocities).reshape(-1, len(names)) for m in ana])
    w = coupling.window(window, rec.forces.shape[0], flat)
    n_t = rec.forces.shape[0]
    padded = np.vstack([np.zeros((lead, n_s)), rec.forces * w[:, None],
                        np.zeros((n_fft - n_t - lead, n_s))])
    a_off = coupling.convolve(padded, h, lead)
    rel = np.sqrt(np.mean((a_str - a_off) ** 2, axis=0) / np.mean(a_off ** 2, axis=0))
    assert np.all(rel < 1e-6), rel
    # bands = the offline spectral path (S_vv) of the same forces, within 0.1 dB, every
    # receiver of both pass-bys (pass-by 1: its own seed)
    bands = octave.third_octave_bands(scn.analysis.band_min, scn.analysis.band_max)
    diffs = []
    for i in (0, 1):
        scn_i = load_scenario_from_text(passes[i].config_yaml)
        chain_i = chain if i == 0 else hybrid.Chain(scn_i)
        rec_i = rec if i == 0 else chain_i.force_record("total")
        ref = chain_i.band_levels(rec_i)
        got = {m.receiver: m for m in _final_bands(lis, i)}
        assert sorted(got) == sorted(names)
        for j, name in enumerate(names):
            m = got[name]
            assert m.complete and not m.running and m.excitation == "total"
            assert m.config_digest == passes[i].config_digest
            assert m.window == ref.window
            assert m.window_flat_fraction == pytest.approx(ref.flat_fraction)
            np.testing.assert_allclose(m.frequencies, bands.nominal)
            diffs.append(np.max(np.abs(np.array(m.levels) - ref.levels[:, j])))
            assert diffs[-1] < 0.1, (i, name, np.array(m.levels) - ref.levels[:, j])
            assert m.averaging_time == pytest.approx(ref.averaging_time)
            assert m.record_time == pytest.approx(chain_i.n_fft(rec_i) / rec_i.fs)
    print(f"analyser vs S_vv path: max |difference| {max(diffs):.2e} dB")
    got = {m.receiver: m for m in _final_bands(lis, 0)}
    # metrics of the same record
    from railvib_ros.analysis import metrics
    mt = metrics.vibration_metrics(v_off, rec.fs, averaging_time=rec.passage_time)
    met = {m.receiver: m for m in lis.msgs["metrics"] if m.pass_by_id == 0}
    for j, name in enumerate(names):
        assert met[name].peak_particle_velocity == pytest.approx(
            mt.peak_particle_velocity[j], rel=1e-6)
        assert met[name].vibration_dose_value == pytest.approx(
            mt.vibration_dose_value[j], rel=1e-6)
        assert met[name].complete
    # PointCloud2 of the receivers with their overall level
    pc = [m for m in lis.msgs["geophones/levels"]][0]
    assert [f.name for f in pc.fields] == ["x", "y", "z", "level"]
    pts = np.frombuffer(bytes(pc.data), np.float32).reshape(-1, 4)
    np.testing.assert_allclose(pts[:, 1], scn.receivers.y)
    # its level: the energy sum of the bands of the sensor stream (windowed velocity)
    ref_v = octave.record_band_levels(v_off, rec.fs, bands, rec.passage_time, window, flat)
    lv0 = [stream.overall_level(ref_v.levels[:, j]) for j in range(len(names))]
    np.testing.assert_allclose(pts[:, 3], lv0, atol=1e-3)


def stamp_s(t):
    """Float seconds of a builtin_interfaces/Time."""
    return t.sec + t.nanosec * 1e-9


def load_scenario_from_text(text):
    """Scenario of a ROS parameters YAML text (as carried by PassBy.config_yaml)."""
    import yaml
    from railvib_ros.config import load_scenario
    return load_scenario(yaml.safe_load(text))


def test_dropped_block_is_a_gap_and_marks_pass_by_incomplete(ros_env):
    """stream.drop_block (fault injection) under a namespace: gap counted, results incomplete."""
    lis = Listener(_topics("octave_bands", "metrics",
                           counters=("site_a/ground_propagation", "site_a/analyser")),
                   namespace="/site_a")
    try:
        g = Graph(ros_env, "--passes", "1", "--real-time-factor", "0",
                  "--ros-args", "-r", "__ns:=/site_a", "-p", "stream.drop_block:=3",
                  "-p", "analysis.running_interval:=2.0")
        rc = g.wait()
        _assert_clean(g, rc)
        lis.wait_for(lambda: len(_final_bands(lis)) >= 4, 10.0, "bands")
        lis.wait_for(lambda: _counters(lis, "site_a/analyser").get("pass_bys_incomplete"),
                     10.0, "analyser counters")
    finally:
        lis.close()
    bands = _final_bands(lis)
    assert len(bands) == 4 and all(not m.complete for m in bands)
    assert all(not m.complete for m in lis.msgs["metrics"])
    gc = _counters(lis, "site_a/ground_propagation")
    assert gc["gaps"] == 1 and gc["blocks_lost"] == 1
    ac = _counters(lis, "site_a/analyser")
    assert ac["pass_bys_incomplete"] == 1 and ac["pass_bys_complete"] == 0
    assert "INCOMPLETE" in g.output
    assert "sequence gap" in g.output
    # running (interim) levels every 2 s of simulated time, before the pass-by result
    running = [m for m in lis.msgs["octave_bands"] if m.running]
    final_t = bands[0].record_time
    n_running = int(np.ceil(final_t / 2.0)) - 1     # at 2, 4 s of a 5.76 s record
    assert len(running) == 4 * n_running
    assert sorted({round(m.record_time, 6) for m in running}) == [
        2.0 * (k + 1) for k in range(n_running)]
    assert all(not m.complete and m.averaging_time == m.record_time for m in running)


def test_malformed_messages_are_logged_counted_dropped(ros_env):
    """Wrong sizes, NaN and unknown pass-bys are dropped; the graph keeps producing."""
    from railvib_ros.nodes._ros import QOS, fill
    t = _msg_types()
    lis = Listener(_topics("pass_by", "octave_bands",
                           counters=("ground_propagation", "analyser")))
    pub_f = lis.node.create_publisher(t["sleeper_forces"], "sleeper_forces",
                                      QOS["sleeper_forces"])
    pub_v = lis.node.create_publisher(t["velocity"], "geophones/velocity",
                                      QOS["geophones/velocity"])
    g = Graph(ros_env, "--passes", "0", "--real-time-factor", "4",
              "--excitation", "unevenness")
    try:
        lis.wait_for(lambda: lis.msgs["pass_by"], LAUNCH_TIMEOUT, "the first pass-by")
        pid = lis.msgs["pass_by"][-1].id
        # volatile topics: publish only once matched with ground_propagation and the
        # analyser (vehicle_track subscribes to the velocity too)
        lis.wait_for(lambda: pub_f.get_subscription_count() >= 1
                     and pub_v.get_subscription_count() >= 2, 30.0, "matching")

        def forces(pass_id, n, n_s, values):
            m = t["sleeper_forces"]()
            m.pass_by_id, m.sequence, m.sample_rate, m.n_samples = pass_id, 1, 1000.0, n
            m.sleeper_x = fill(np.arange(n_s, dtype=float))
            m.load_offsets = fill([0.0])
            m.forces = fill(values)
            return m

        pub_f.publish(forces(999, 100, 300, np.zeros(30000)))          # unknown pass-by
        pub_f.publish(forces(pid, 100, 300, np.zeros(29999)))          # wrong length
        bad = np.zeros(30000)
        bad[7] = np.nan
        pub_f.publish(forces(pid, 100, 300, bad))                      # NaN
        v = t["velocity"]()
        v.pass_by_id, v.sequence, v.n_samples, v.sample_rate = pid, 2, 100, 1000.0
        v.receiver_names = ["geophone_00m", "geophone_08m", "geophone_16m", "geophone_32m"]
        v.velocities = fill(np.full(400, np.nan))
        pub_v.publish(v)                                               # NaN to the analyser
        lis.wait_for(lambda: (_counters(lis, "ground_propagation").get("dropped_nan")
                              and _counters(lis, "ground_propagation").get("dropped_size")
                              and _counters(lis, "ground_propagation").get(
                                  "dropped_unknown_pass_by")
                              and _counters(lis, "analyser").get("dropped_nan")),
                     30.0, "drop counters")
        # the forger leaves (while it publishes, results are marked incomplete: publishers)
        lis.node.destroy_publisher(pub_f)
        lis.node.destroy_publisher(pub_v)
        # the graph keeps running and delivers complete results of a later pass-by
        lis.wait_for(lambda: any(m.pass_by_id > pid + 1 and m.complete
                                 for m in _final_bands(lis)), 120.0, "a later pass-by")
    finally:
        g.stop()
        rc = g.wait()
        lis.close()
    # status 4: another publisher was in the graph (test_nodes_hostile has the details)
    assert rc == 4, g.output[-5000:]
    assert "Traceback" not in g.output, g.output[-5000:]
    gc = _counters(lis, "ground_propagation")
    assert gc["dropped_unknown_pass_by"] == 1
    assert gc["dropped_size"] == 1 and gc["dropped_nan"] == 1
    assert _counters(lis, "analyser")["dropped_nan"] == 1
    assert "unannounced pass-by 999" in g.output
    for m in _final_bands(lis):
        assert np.all(np.isfinite(m.levels))
        assert m.excitation == "unevenness"          # streamed on request
    assert all(m.excitation == "unevenness" for m in lis.msgs["pass_by"])


def _set_parameter(node, executor, target, name, value):
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter
    cli = node.create_client(SetParameters, f"/{target}/set_parameters")
    assert cli.wait_for_service(timeout_sec=10.0)
    req = SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()])
    fut = cli.call_async(req)
    executor.spin_until_future_complete(fut, timeout_sec=10.0)
    return fut.result().results[0]


def _check_parameter_validation():
    """Runtime parameter changes on the live vehicle_track: validated by the schema."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    ctx = Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("test_param_client", context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    try:
        r = _set_parameter(node, ex, "vehicle_track", "stream.real_time_factor", -1.0)
        assert not r.successful and "stream.real_time_factor = -1.0" in r.reason
        r = _set_parameter(node, ex, "vehicle_track", "stream.block_length", 50)
        assert not r.successful and "read-only" in r.reason.lower()
        r = _set_parameter(node, ex, "vehicle_track", "stream.real_time_factor", 1.0)
        assert r.successful
    finally:
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def _alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:   # a zombie is gone for our purpose
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split()[2] != "Z"
    except FileNotFoundError:
        return False


@pytest.mark.signals
def test_sigint_stops_the_whole_graph(ros_env):
    """Ctrl-C on a live (real-time factor 1) graph: all gone, status 0, no orphan."""
    from rosgraph_msgs.msg import Clock
    lis = Listener(_topics("geophones/velocity"))
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    lis.subscribe("/clock", Clock, QoSProfile(depth=100,
                                              reliability=ReliabilityPolicy.BEST_EFFORT))
    g = Graph(ros_env, "--passes", "0", "--real-time-factor", "1",
              "--domain-id", ros_env["ROS_DOMAIN_ID"],
              "--ros-args", "-p", "stream.publish_clock:=true")
    try:
        lis.wait_for(lambda: len(lis.msgs["geophones/velocity"]) >= 5
                     and len(lis.msgs["/clock"]) >= 10, LAUNCH_TIMEOUT,
                     "live velocity blocks and /clock")
        _check_parameter_validation()
    except BaseException:
        g.stop()
        raise
    finally:
        lis.close()
    # at real-time factor 1 the simulated clock is the wall clock (live installation)
    clocks = lis.msgs["/clock"]
    lag = [t - (c.clock.sec + 1e-9 * c.clock.nanosec)
           for c, t in zip(clocks, lis.t_recv["/clock"])]
    assert abs(float(np.median(lag))) < 0.5
    pids = [p for ps in g.pids().values() for p in ps]
    assert len(pids) == 3
    # status 0: every node left on the launcher's SIGINT, none needed its SIGKILL (how long
    # that takes is a figure of bench/bench_graph.py, not an assertion)
    g.proc.send_signal(signal.SIGINT)
    rc = g.wait(60.0)
    _assert_clean(g, rc)
    assert not [p for p in pids if _alive(p)], "orphaned node processes"


def test_ground_node_killed_and_restarted_rejoins_at_next_pass_by(ros_env):
    """SIGKILL ground_propagation mid-stream; respawned, it delivers the next pass-bys."""
    lis = Listener(_topics("pass_by", "geophones/velocity", "octave_bands",
                           counters=("ground_propagation",)))
    g = Graph(ros_env, "--passes", "0", "--real-time-factor", "2", "--respawn")
    try:
        lis.wait_for(lambda: len(lis.msgs["geophones/velocity"]) >= 10, LAUNCH_TIMEOUT,
                     "streaming")
        victim = lis.msgs["geophones/velocity"][-1].pass_by_id
        ground = g.pids()["ground_propagation"][0]
        os.kill(ground, signal.SIGKILL)
        lis.wait_for(lambda: any(m.pass_by_id > victim and m.complete
                                 for m in _final_bands(lis)), 120.0,
                     "complete bands of a pass-by after the restart")
    finally:
        g.stop()
        rc = g.wait()
        lis.close()
    _assert_clean(g, rc)
    assert len(g.pids()["ground_propagation"]) == 2
    assert "respawning" in g.output
    victim_bands = _final_bands(lis, victim)
    assert all(not m.complete for m in victim_bands)      # lost its tail: incomplete or none
    after = [m for m in _final_bands(lis) if m.pass_by_id > victim and m.complete]
    assert {m.receiver for m in after} >= {"geophone_00m", "geophone_32m"}
    for m in after:
        assert np.all(np.isfinite(m.levels))


def test_launch_reports_configuration_error_and_failed_node(ros_env, tmp_path):
    """A bad parameters file: status 2 before any node starts; a node failing: status 1."""
    bad = tmp_path / "bad.yaml"
    bad.write_text("/**:\n  ros__parameters:\n    stream:\n      block_length: 0\n")
    r = subprocess.run([_exe("railvib_launch"), "--params-file", str(bad)], env=ros_env,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert "stream.block_length = 0" in r.stderr
    # a parameters file the launcher does not read (given to the nodes only) makes them fail
    bad_speed = tmp_path / "bad_speed.yaml"
    bad_speed.write_text("/**:\n  ros__parameters:\n    simulation:\n      speed: -1.0\n")
    r = subprocess.run([_exe("railvib_launch"), "--passes", "1", "--ros-args",
                        "--params-file", str(bad_speed)], env=ros_env, capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 1, r.stdout[-3000:]
    assert "configuration error" in r.stdout + r.stderr
    assert "Traceback" not in r.stdout + r.stderr


def test_bench_graph_runs_at_toy_size(bench):
    """bench/bench_graph.py --quick (so the benchmark cannot rot): correctness checks pass."""
    assert bench("bench_graph").main(["--quick", "--domain-id", os.environ["ROS_DOMAIN_ID"]]) == 0


@pytest.mark.signals
@pytest.mark.parametrize("node, delay, finished", [
    ("ground_propagation", 2.0, "ground model ready"),        # in the exact-distance mobilities
    ("vehicle_track", 1.0, "waiting for ground_propagation"),  # in the model (numba compiling)
])
def test_node_stops_cleanly_while_building_its_tables(ros_env, tmp_path, node, delay, finished):
    """SIGINT during a node's cold start (ground model, numba cache empty): out at once.

    Cold, ground_propagation computes for ~8 s and vehicle_track for ~4 s (compilation
    included), on worker threads: a stop must not wait for them.
    """
    env = dict(ros_env, RAILVIB_CACHE_DIR=str(tmp_path / "cache"),
               NUMBA_CACHE_DIR=str(tmp_path / "numba"))
    lis = Listener({})
    proc = subprocess.Popen([_exe(node)], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    try:
        lis.wait_for(lambda: node in lis.node.get_node_names(), 60.0, "the node in the graph")
        time.sleep(delay)
        assert proc.poll() is None
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=60.0)
    finally:
        if proc.poll() is None:
            proc.kill()
        lis.close()
    assert proc.returncode == 0, out
    assert "Traceback" not in out
    # it was interrupted, not finished: the stop did not wait for the computation
    assert finished not in out


def test_receivers_given_to_the_nodes_only_are_followed_by_the_launcher(ros_env):
    """Receivers set with -p (not in the file): the launcher learns them from PassBy."""
    r = subprocess.run([_exe("railvib_launch"), "--passes", "1", "--real-time-factor", "0",
                        "--ros-args", "-p", "receivers.names:=[near, far]",
                        "-p", "receivers.x:=[0.0, 0.0]", "-p", "receivers.y:=[4.0, 24.0]",
                        "-p", "receivers.z:=[0.0, 0.0]"],
                       env=ros_env, capture_output=True, text=True, timeout=LAUNCH_TIMEOUT)
    assert r.returncode == 0, r.stdout[-3000:]
    assert "near (4 m): overall" in r.stdout and "far (24 m): overall" in r.stdout
    assert "geophone_08m (" not in r.stdout


def test_two_installations_side_by_side_in_namespaces(ros_env):
    """Two sites (soft and stiff ground) in one domain, each under its own namespace."""
    a = Graph(ros_env, "--passes", "1", "--real-time-factor", "0",
              "--ros-args", "-r", "__ns:=/site_a")
    b = Graph(ros_env, "--passes", "1", "--real-time-factor", "0", "--params-file",
              "stiff_passenger", "--ros-args", "-r", "__ns:=/site_b")
    ra, rb = a.wait(), b.wait()
    _assert_clean(a, ra)
    _assert_clean(b, rb)

    def overall(g):
        return [float(m) for m in re.findall(r"overall\s+([\d.]+) dB", g.output)]

    la, lb = overall(a), overall(b)
    assert len(la) == len(lb) == 4
    assert max(abs(x - y) for x, y in zip(la, lb)) > 1.0     # different grounds
    assert "INCOMPLETE" not in a.output + b.output


def test_three_component_geophones_equal_offline(ros_env, tmp_path):
    """receivers.components = [x, y, z]: one GeophoneArray per block with a component axis.

    Streamed velocities (samples, receivers, components), z up in the message, equal the
    offline chain's channels; bands and metrics come per receiver and component, the bands
    equal the offline spectral path within 0.1 dB; the centre-line receiver has no y motion
    (mirror symmetry of the track) to rounding.
    """
    import yaml
    from railvib_ros.chain import hybrid
    from railvib_ros.config import builtin_path, load_scenario
    doc = yaml.safe_load(Path(builtin_path("soft_passenger")).read_text())
    # two receivers (centre line and 8 m) keep a cold start's ground evaluation short
    next(iter(doc.values()))["ros__parameters"]["receivers"] = {
        "names": ["geophone_00m", "geophone_08m"], "x": [0.0, 0.0], "y": [0.0, 8.0],
        "z": [0.0, 0.0], "components": ["x", "y", "z"]}
    params = tmp_path / "xyz.yaml"
    params.write_text(yaml.safe_dump(doc, sort_keys=False))
    lis = Listener(_topics("pass_by", "geophones/velocity", "geophones/analysis",
                           "octave_bands", "metrics"))
    try:
        g = Graph(ros_env, "--params-file", str(params), "--passes", "1",
                  "--real-time-factor", "0")
        rc = g.wait()
        _assert_clean(g, rc)
        lis.wait_for(lambda: len(_final_bands(lis)) >= 6 and len(lis.msgs["metrics"]) >= 6,
                     10.0, "all results")
    finally:
        lis.close()
    scn = load_scenario(str(params))
    names = list(scn.receivers.names)
    vel = lis.msgs["geophones/velocity"]
    assert all(list(m.components) == ["x", "y", "z"] for m in vel)
    assert all(list(m.components) == ["x", "y", "z"] for m in lis.msgs["geophones/analysis"])
    v_msg = np.vstack([np.frombuffer(m.velocities).reshape(-1, len(names), 3) for m in vel])
    pb = lis.msgs["pass_by"][0]
    scn0 = load_scenario_from_text(pb.config_yaml)
    chain = hybrid.Chain(scn0)
    rec = chain.force_record("total")
    v_off = chain.split_channels(chain.velocity(rec), axis=1)   # core signs, z down
    ref = np.stack([v_off["x"], v_off["y"], -v_off["z"]], axis=-1)  # message: z up
    scale = np.sqrt(np.mean(ref ** 2, axis=0))
    for j in range(len(names)):
        for c in (0, 2):
            rel = np.sqrt(np.mean((v_msg[:, j, c] - ref[:, j, c]) ** 2)) / scale[j, c]
            assert rel < 1e-6, (names[j], c, rel)
    # centre line (receiver 0, y = 0): v_y vanishes to rounding of the FFT convolution
    assert scn.receivers.y[0] == 0.0
    assert np.abs(v_msg[:, 0, 1]).max() < 1e-9 * np.abs(v_msg[:, 0, 0]).max()
    # bands: per receiver and component, the offline spectral path within 0.1 dB (the
    # centre line's y, which is rounding noise, excepted)
    spec = chain.split_channels(chain.band_levels(rec).levels, axis=1)
    got = {(m.receiver, m.component): np.array(m.levels) for m in _final_bands(lis)}
    assert sorted(got) == sorted((n, c) for n in names for c in "xyz")
    for (name, comp), lv in got.items():
        j = names.index(name)
        if comp == "y" and j == 0:
            assert np.all(lv < 0.0)                  # below 1e-9 m/s in every band
            continue
        assert np.max(np.abs(lv - spec[comp][:, j])) < 0.1, (name, comp)
    assert sorted((m.receiver, m.component) for m in lis.msgs["metrics"]) == sorted(got)


def test_no_block_arrives_before_its_last_sample_at_factor_1(ros_env):
    """24.1: at real-time factor 1, an outside subscriber never gets a block from the future.

    Every block of sleeper_forces, geophones/velocity and geophones/analysis of a whole
    pass-by (the flushed response after the last force block and the 4 s analysis tail
    included) arrives at or after the wall-clock time of its last sample, stamp +
    (n_samples − 1)/sample_rate (stamps are wall-clock times at factor 1). Tolerance:
    the receive times are taken in the listener's callback, after the arrival: none.
    """
    lis = Listener(_topics("sleeper_forces", "geophones/velocity", "geophones/analysis"))
    try:
        g = Graph(ros_env, "--passes", "1", "--real-time-factor", "1.0")
        rc = g.wait()
        time.sleep(0.5)
    finally:
        lis.close()
    _assert_clean(g, rc)
    for topic in ("sleeper_forces", "geophones/velocity", "geophones/analysis"):
        msgs, t_recv = lis.msgs[topic], lis.t_recv[topic]
        assert msgs, topic
        assert any(m.last for m in msgs), f"{topic}: not the whole pass-by"
        early = []
        for m, t in zip(msgs, t_recv):
            last = (m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec
                    + (m.n_samples - 1) / m.sample_rate)
            if t < last:
                early.append((m.sequence, last - t))
        assert not early, f"{topic}: {len(early)} of {len(msgs)} blocks early: {early[:5]}"
