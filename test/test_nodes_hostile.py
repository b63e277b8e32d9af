"""Hostile and faulty input to a running graph, and stops at any moment (issue 13).

Each test starts ``railvib_launch`` in this run's ROS domain and, where it injects forged
messages, does so from an outside rclpy publisher in the same domain while the graph
runs. The assertion is the one a monitoring system needs: every result is either marked
incomplete or equal to the offline prediction within 0.1 dB, and the graph keeps running.
"""

import importlib.util
import os
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

pytestmark = [pytest.mark.requires_ros, pytest.mark.slow]

HERE = Path(__file__).resolve().parent


def _load_graph_helpers():
    # test_nodes.py holds the Graph/Listener helpers; load it by path (importlib mode)
    spec = importlib.util.spec_from_file_location("_railvib_test_nodes_h", HERE / "test_nodes.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


T = _load_graph_helpers()


@pytest.fixture(autouse=True)
def _no_graph_left_running():
    """Whatever a test did, no graph of it outlives it (the next test shares the domain)."""
    yield
    while T.Graph.started:
        T.Graph.started.pop().stop()


# --------------------------------------------------------------------------- 10: stops

@pytest.mark.signals
@pytest.mark.parametrize("sig, target", [("SIGINT", "launcher"), ("SIGTERM", "launcher"),
                                         ("SIGINT", "group")])
def test_stop_at_any_moment_of_the_start_up_is_clean(ros_env, sig, target):
    """SIGINT/SIGTERM 0-2 s after the launcher's first line (children's start-up, imports).

    ``group``: the signal goes to the whole process group, as Ctrl-C on a terminal does,
    so the children get it directly, also in their imports. Every stop: status 0, no
    traceback. (Observed before: KeyboardInterrupt tracebacks from the children's imports
    and status 1.) The moments are spread over the children's start-up, not timed: any of
    them must be clean. They count from the launcher's first line, printed once its own
    handlers are in place: before that the interpreter is still starting (Python's own
    default behaviour, documented in railvib_ros.nodes.launch).
    """
    signum = getattr(signal, sig)
    for delay in (0.0, 0.1, 0.25, 0.5, 1.0, 2.0):
        proc = subprocess.Popen([T._exe("railvib_launch"), "--passes", "1",
                                 "--real-time-factor", "0"], env=ros_env,
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                start_new_session=True)
        try:
            first = proc.stdout.readline()
            time.sleep(delay)
            if target == "group":
                os.killpg(proc.pid, signum)
            else:
                proc.send_signal(signum)
            out, _ = proc.communicate(timeout=60)
            out = first + out
        finally:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
        what = f"{sig} to the {target} {delay} s after its first line:\n{out[-3000:]}"
        assert proc.returncode == 0, what
        assert "Traceback" not in out, what


# --------------------------------------------------------------------------- forged input

def _offline_levels(pass_by):
    """Offline band levels (n_bands, n_rec) of a pass-by: its PassBy.config_yaml, same seed."""
    from railvib_ros.chain import hybrid
    scn = T.load_scenario_from_text(pass_by.config_yaml)
    chain = hybrid.Chain(scn)
    return chain.band_levels(chain.force_record(pass_by.excitation)).levels


def _check_results(lis, names):
    """Every final result is marked incomplete or equals the offline prediction (0.1 dB)."""
    passes = {m.id: m for m in lis.msgs["pass_by"]}
    n_checked = 0
    for pid, pb in passes.items():
        got = {m.receiver: m for m in T._final_bands(lis, pid)}
        if not got or all(not m.complete for m in got.values()):
            continue
        ref = _offline_levels(pb)
        for j, name in enumerate(names):
            m = got[name]
            assert np.all(np.isfinite(m.levels)) and min(m.levels) > -999.0
            if m.complete:
                assert m.incomplete_reason == ""
                # the streamed bands equal the offline S_vv path within 0.1 dB
                # (test_nodes.test_streamed_bands_equal_offline_bands)
                np.testing.assert_allclose(m.levels, ref[:, j], atol=0.1)
                n_checked += 1
    return n_checked


def test_forged_blocks_and_announcements_are_dropped_or_mark_results_incomplete(ros_env):
    """Observations 1, 2, 3, 4, 6, 7 of issue 13, injected into one running graph.

    From an outside publisher while pass-by 0 streams: forces of 1e300 N and velocities of
    1e200 m/s on both geophone streams (1: were accepted, -999 dB / inf, complete); a force
    block with sleeper_x reordered, columns to match (2: convolved in the original order,
    36-42 dB off); a different payload under a (pass-by, sequence) still to come, on the
    forces and on the velocity (3: the first one won, 56-59 dB off); a PassBy of 2^32 - 1
    samples (4: 32 GiB, MemoryError, the graph stopped); velocity blocks at -1 and 1e-300
    Hz and with another window (6: accepted by the analyser); OctaveBands of the pass-by in
    progress, malformed or not announced (7: the launcher stopped early, then IndexError).
    The forger's publishers are destroyed after the injection: later pass-bys must then
    be complete and equal to the offline prediction.
    """
    from railvib_ros.nodes._ros import QOS, fill
    t = T._msg_types()
    lis = T.Listener(T._topics("pass_by", "sleeper_forces", "geophones/velocity",
                               "octave_bands",
                               counters=("ground_propagation", "analyser")))
    node = lis.node
    pub = {name: node.create_publisher(t[k], name, QOS[name]) for name, k in (
        ("sleeper_forces", "sleeper_forces"), ("geophones/velocity", "velocity"),
        ("geophones/analysis", "analysis"), ("pass_by", "pass_by"),
        ("octave_bands", "bands"))}
    g = T.Graph(ros_env, "--passes", "3", "--real-time-factor", "2")
    try:
        lis.wait_for(lambda: len([m for m in lis.msgs["geophones/velocity"]
                                  if m.pass_by_id == 0]) >= 3, T.LAUNCH_TIMEOUT,
                     "pass-by 0 streaming")
        lis.wait_for(lambda: pub["sleeper_forces"].get_subscription_count() >= 1
                     and pub["geophones/velocity"].get_subscription_count() >= 2
                     and pub["geophones/analysis"].get_subscription_count() >= 1,
                     30.0, "matching")
        f0 = [m for m in lis.msgs["sleeper_forces"] if m.pass_by_id == 0][-1]
        v0 = [m for m in lis.msgs["geophones/velocity"] if m.pass_by_id == 0][-1]
        n_s, n = len(f0.sleeper_x), f0.n_samples
        forces = np.frombuffer(f0.forces).reshape(n, n_s)

        def forged_forces(seq, values, sleeper_x=None):
            m = t["sleeper_forces"]()
            m.header, m.pass_by_id, m.sequence = f0.header, 0, seq
            m.sample_rate, m.n_samples = f0.sample_rate, n
            m.sleeper_x = fill(f0.sleeper_x if sleeper_x is None else sleeper_x)
            m.load_offsets = f0.load_offsets
            m.forces = fill(values)
            return m

        def forged_velocity(seq, values, sample_rate=None, window=""):
            m = t["velocity"]()
            m.header, m.pass_by_id, m.sequence = v0.header, 0, seq
            m.n_samples, m.complete = v0.n_samples, True
            m.sample_rate = v0.sample_rate if sample_rate is None else sample_rate
            m.window = window
            m.receiver_names = v0.receiver_names
            m.receiver_x, m.receiver_y = v0.receiver_x, v0.receiver_y
            m.receiver_z = v0.receiver_z
            m.units, m.components = v0.units, v0.components
            m.velocities = fill(values)
            return m

        ahead = f0.sequence + 20                 # still to come from vehicle_track
        # 1: finite but huge
        pub["sleeper_forces"].publish(forged_forces(ahead + 1, np.full(n * n_s, 1e300)))
        n_v = len(v0.velocities)
        pub["geophones/velocity"].publish(forged_velocity(ahead + 1, np.full(n_v, 1e200)))
        a = forged_velocity(ahead + 1, np.full(n_v, 1e200), window=lis.msgs["pass_by"][0]
                            .window)
        pub["geophones/analysis"].publish(a)
        # 2: sleeper_x reordered, the columns to match
        order = np.random.default_rng(13).permutation(n_s)
        pub["sleeper_forces"].publish(forged_forces(
            ahead + 2, forces[:, order].ravel(), np.asarray(f0.sleeper_x)[order]))
        # 3: another payload under a (pass-by, sequence) still to come
        pub["sleeper_forces"].publish(forged_forces(ahead, 0.5 * forces.ravel()))
        pub["geophones/velocity"].publish(forged_velocity(
            ahead, 0.5 * np.frombuffer(v0.velocities)))
        # 4: a PassBy of 2^32 - 1 samples
        big = t["pass_by"]()
        big.id, big.n_samples, big.block_length = 50, 2 ** 32 - 1, 100
        big.sample_rate, big.window = f0.sample_rate, "tukey"
        pub["pass_by"].publish(big)
        # 6: sample rates -1 and 1e-300 Hz, a window on the sensor stream
        for k, fs in ((ahead + 3, -1.0), (ahead + 4, 1e-300)):
            pub["geophones/velocity"].publish(forged_velocity(k, np.zeros(n_v), fs))
        pub["geophones/velocity"].publish(forged_velocity(ahead + 5, np.zeros(n_v),
                                                          window="hann"))
        # 7: OctaveBands of the pass-by in progress: unannounced digest, NaN, short
        ob = t["bands"]()
        ob.pass_by_id, ob.frequencies = 0, [1.0, 1.25]
        for rec in v0.receiver_names:
            ob.receiver, ob.levels, ob.config_digest = rec, [50.0, 50.0], "forged"
            pub["octave_bands"].publish(ob)
        ob.config_digest = lis.msgs["pass_by"][0].config_digest
        ob.receiver, ob.levels = v0.receiver_names[0], [float("nan"), 1.0]
        pub["octave_bands"].publish(ob)
        ob.levels = [1.0]
        pub["octave_bands"].publish(ob)
        ob.pass_by_id = 77
        pub["octave_bands"].publish(ob)
        time.sleep(1.0)
        for p in pub.values():                   # the forger leaves
            node.destroy_publisher(p)
        rc = g.wait()
        lis.wait_for(lambda: len([m for m in T._final_bands(lis) if len(m.levels) > 2])
                     >= 12, 10.0, "all results")
        lis.wait_for(lambda: T._counters(lis, "analyser").get("pass_bys_complete"), 10.0,
                     "analyser counters")
    finally:
        g.stop()
        lis.close()
    out = g.output
    assert "Traceback" not in out, out[-5000:]
    assert rc == 4, out[-5000:]                  # another publisher was in the graph
    assert "more than one publisher" in out
    assert "ignored an OctaveBands" in out        # 7: not counted
    assert "3 pass-by(s) analysed" in out
    gc, ac = T._counters(lis, "ground_propagation"), T._counters(lis, "analyser")
    assert gc["dropped_magnitude"] == 1 and ac["dropped_magnitude"] == 2      # 1
    assert gc["dropped_layout"] == 1                                          # 2
    assert gc["conflicts"] == 1 and ac["conflicts"] == 1                      # 3
    assert gc["dropped_pass_by"] == 1 and ac["dropped_pass_by"] == 1          # 4
    assert ac["dropped_sample_rate"] == 2 and ac["dropped_window"] == 1       # 6
    assert gc["multiple_publishers"] >= 1 and ac["multiple_publishers"] >= 1  # 5
    names = list(v0.receiver_names)
    first = {m.receiver: m for m in T._final_bands(lis, 0)}
    assert sorted(first) == sorted(names)
    for m in first.values():
        assert not m.complete
        assert {"conflict", "publishers"} <= set(m.incomplete_reason.split(","))
    # every result is incomplete or equal to the offline prediction; the last is complete
    assert _check_results(lis, names) >= len(names)
    # issue 14: the results carry the physics digest of their pass-by's scenario (its own
    # seed); pass-by 0's is railvib_predict's for the file (whose real-time factor is 1,
    # this run's 2), which the start-up line shows too
    from railvib_ros.config import load_scenario
    passes = {m.id: m for m in lis.msgs["pass_by"]}
    for m in T._final_bands(lis):
        if len(m.levels) > 2:
            pb = passes[m.pass_by_id]
            assert m.physics_digest == pb.physics_digest == T.load_scenario_from_text(
                pb.config_yaml).physics_digest
    physics = load_scenario(None).physics_digest
    assert passes[0].physics_digest == physics
    start = [ln for ln in out.splitlines() if "scenario" in ln and "physics " in ln]
    assert start and f"physics {physics})" in start[0], out[:2000]


def test_second_vehicle_track_in_the_domain_is_detected(ros_env):
    """Observation 5: another vehicle_track in the same domain interleaves pass-bys.

    Observed before: gaps and re-announcements, incomplete results counted as analysed,
    status 0, no log line about two publishers. Now: the publishers are named in the log,
    on ~/counters and on /diagnostics (the analyser's health status: ERROR naming the topic
    and both publishers' nodes), every result is incomplete or equal to the offline
    prediction, and the launcher exits with status 4.
    """
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    topics = T._topics("pass_by", "octave_bands", counters=("ground_propagation", "analyser"))
    topics["/diagnostics"] = DiagnosticArray
    lis = T.Listener(topics)
    g = T.Graph(ros_env, "--passes", "4", "--real-time-factor", "1")
    rogue = subprocess.Popen([T._exe("vehicle_track")], env=ros_env,
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        rc = g.wait()
    finally:
        rogue.send_signal(signal.SIGINT)
        try:
            rogue.wait(10)
        except subprocess.TimeoutExpired:
            rogue.kill()
            rogue.wait()
        g.stop()
        lis.close()
    out = g.output
    assert "Traceback" not in out, out[-5000:]
    assert rc == 4, out[-5000:]
    assert "more than one publisher" in out and "/vehicle_track, /vehicle_track" in out
    gc = T._counters(lis, "ground_propagation")
    assert gc.get("multiple_publishers", 0) >= 1
    # /diagnostics: while both run, the analyser's health is ERROR and names pass_by (the
    # topic both vehicle_tracks publish) and the two nodes; its counters are in the values
    health = [s for a in lis.msgs["/diagnostics"] for s in a.status
              if s.hardware_id == "analyser"]
    flagged = [s for s in health if s.level == DiagnosticStatus.ERROR
               and "more than one publisher on pass_by: /vehicle_track, /vehicle_track"
               in s.message]
    assert flagged, [s.message for s in health][-5:]
    values = {kv.key: kv.value for kv in flagged[-1].values}
    assert int(values["publishers_pass_by"]) == 2
    assert int(values["multiple_publishers"]) >= 1
    names = list(load_names())
    _check_results(lis, names)


def load_names():
    """Receiver names of the default scenario."""
    from railvib_ros.config import load_scenario
    return load_scenario(None).receivers.names


# --------------------------------------------------------------------------- issue 14 §2

def test_no_message_before_its_stamp_at_factor_1_and_analysis_stamps_on_the_grid(ros_env):
    """At real-time factor 1 stamps are wall-clock times: nothing arrives before its stamp.

    Observed before: octave_bands and geophones/analysis up to 4.15 s early (the analysis
    record runs on past the forces: the whole response). The analysis-stream stamps are
    integer nanoseconds on the sample grid: start - lead + k · block, exactly.
    """
    from railvib_ros.chain import hybrid
    lis = T.Listener(T._topics("pass_by", "geophones/analysis", "octave_bands", "metrics"))
    try:
        g = T.Graph(ros_env, "--passes", "1", "--real-time-factor", "1")
        rc = g.wait()
        lis.wait_for(lambda: len(T._final_bands(lis)) >= 4, 10.0, "results")
    finally:
        lis.close()
    assert rc == 0 and "Traceback" not in g.output, g.output[-3000:]

    def ns(t):
        return t.sec * 1_000_000_000 + t.nanosec

    for topic in ("geophones/analysis", "octave_bands", "metrics"):
        assert lis.msgs[topic], topic
        for m, t in zip(lis.msgs[topic], lis.t_recv[topic]):
            # received (wall clock, float s) not before the stamp; 1 ms for the float
            assert t >= ns(m.header.stamp) * 1e-9 - 1e-3, (topic, t - ns(m.header.stamp) * 1e-9)
    pb = lis.msgs["pass_by"][0]
    fs, block = pb.sample_rate, pb.block_length
    lead_ns = hybrid.impulse_lead(fs) * 10 ** 9 // int(fs)
    block_ns = block * 10 ** 9 // int(fs)                       # 1000 Hz: exact
    ana = [m for m in lis.msgs["geophones/analysis"] if m.pass_by_id == pb.id]
    assert [ns(m.header.stamp) for m in ana] == [
        ns(pb.start_time) - lead_ns + m.sequence * block_ns for m in ana]
