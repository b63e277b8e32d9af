"""Graph integrity: the launch's key and a MAC on every message (issue 26, section 1).

The key file and the MAC without ROS; the tagging of real messages (no graph); then the
rows of the issue against a running graph, each from an outsider: a plain rclpy node
without the key (the session's graphs, listeners and recorders share a key: conftest).
"""

import copy
import hashlib
import hmac
import os
import signal
import subprocess
import time

import numpy as np
import pytest

from railvib_ros.stream import integrity


# --------------------------------------------------------------------------- the key

def test_key_file_is_private_random_and_checked(tmp_path):
    """Made 0600 with 64 hex digits; refused when readable by others, short or foreign."""
    p = integrity.create_key_file(tmp_path)
    assert p.stat().st_mode & 0o777 == 0o600
    key = integrity.load_key(p)
    assert len(key) == 32
    (tmp_path / "b").mkdir()
    assert integrity.load_key(integrity.create_key_file(tmp_path / "b")) != key
    with pytest.raises(FileExistsError):
        integrity.create_key_file(tmp_path)            # never overwritten
    os.chmod(p, 0o644)
    with pytest.raises(integrity.IntegrityError, match="chmod 600"):
        integrity.load_key(p)
    os.chmod(p, 0o600)
    p.write_text("abcd\n")
    with pytest.raises(integrity.IntegrityError, match="64 hexadecimal digits"):
        integrity.load_key(p)
    with pytest.raises(integrity.IntegrityError, match="cannot read"):
        integrity.load_key(tmp_path / "missing")
    assert integrity.key_from_env({}) is None
    assert integrity.key_from_env({integrity.KEY_ENV: ""}) is None


def test_mac_is_rfc2104_hmac_sha256_and_binds_topic_type_and_every_byte():
    """The tag is HMAC-SHA256 (hmac module, RFC 2104) of the documented message string.

    docs/security.md: domain string, topic NUL type NUL payload. Any change of a byte,
    the topic, the type or the key fails verification.
    """
    key = bytes(range(32))
    payload = bytes(np.random.default_rng(26).integers(0, 256, 1000, dtype=np.uint8))
    tag = integrity.mac(key, "/pass_by", "railvib_ros/msg/PassBy", payload)
    ref = hmac.new(key, b"railvib_ros graph mac v1\x00/pass_by\x00railvib_ros/msg/PassBy\x00"
                   + payload, hashlib.sha256).hexdigest()
    assert tag == ref
    assert integrity.verify(key, "/pass_by", "railvib_ros/msg/PassBy", payload, tag)
    for i in (0, 500, 999):
        bad = bytearray(payload)
        bad[i] ^= 1
        assert not integrity.verify(key, "/pass_by", "railvib_ros/msg/PassBy", bytes(bad), tag)
    assert not integrity.verify(key, "/sensors/pass_by", "railvib_ros/msg/PassBy", payload, tag)
    assert not integrity.verify(key, "/pass_by", "railvib_ros/msg/TrackEvent", payload, tag)
    assert not integrity.verify(bytes(32), "/pass_by", "railvib_ros/msg/PassBy", payload, tag)
    assert not integrity.verify(key, "/pass_by", "railvib_ros/msg/PassBy", payload, "")


# --------------------------------------------------------------------------- real messages

@pytest.mark.requires_ros
def test_graph_messages_are_tagged_and_checked_field_by_field():
    """A tagged PassBy verifies; any field changed, another topic or key, untagged: not."""
    from railvib_ros.msg import Assessment, PassBy
    from railvib_ros.nodes._ros import GraphIntegrity, stamp
    gi = GraphIntegrity(bytes(range(32)))
    m = PassBy(id=3, vehicle="passenger", speed=25.0, config_yaml="a: 1")
    m.start_time = stamp(1.5)
    gi.sign(m, "/pass_by")
    assert len(m.mac) == 64 and gi.check(m, "/pass_by") is True
    for field, value in (("id", 4), ("speed", 25.000001), ("config_yaml", "a: 2")):
        f = copy.deepcopy(m)
        setattr(f, field, value)
        assert gi.check(f, "/pass_by") is False, field
    f = copy.deepcopy(m)
    f.start_time = stamp(2147480000.0)                       # 2038
    assert gi.check(f, "/pass_by") is False
    assert gi.check(m, "/sensors/pass_by") is False
    assert GraphIntegrity(bytes(32)).check(m, "/pass_by") is False
    assert gi.check(PassBy(id=3), "/pass_by") is False       # untagged
    a = gi.sign(Assessment(level=2, complete=True, message="ERROR"), "/assessment")
    a.level, a.message = 0, ""                                # ERROR turned into OK
    assert gi.check(a, "/assessment") is False
    # without a key: nothing tagged, nothing checked
    off = GraphIntegrity(None)
    assert off.sign(PassBy(id=1), "/pass_by").mac == ""
    assert off.check(PassBy(id=1), "/pass_by") is None


@pytest.mark.requires_ros
def test_diagnostics_statuses_carry_their_tag_in_a_key_value():
    """Each graph status verifies; altered or untagged graph statuses fail; others ignored."""
    from diagnostic_msgs.msg import DiagnosticArray
    from railvib_ros.nodes._ros import DIAGNOSTICS_MAC_KEY, GraphIntegrity, diagnostic_status
    gi = GraphIntegrity(bytes(range(32)))
    arr = DiagnosticArray()
    arr.header.stamp.sec = 100
    arr.status = [diagnostic_status(2, "analyser: health", "ERROR: publishers", "analyser",
                                    {"a": "1"})]
    gi.sign(arr, "/diagnostics")
    assert arr.status[0].values[-1].key == DIAGNOSTICS_MAC_KEY
    assert gi.check(arr, "/diagnostics") is True
    gi.sign(arr, "/diagnostics")                            # re-signed: still one tag
    assert [kv.key for kv in arr.status[0].values].count(DIAGNOSTICS_MAC_KEY) == 1
    forged = copy.deepcopy(arr)
    forged.status[0].level = bytes([0])                     # ERROR turned into OK
    assert gi.check(forged, "/diagnostics") is False
    late = copy.deepcopy(arr)
    late.header.stamp.sec = 101                              # replayed under a new stamp
    assert gi.check(late, "/diagnostics") is False
    untagged = DiagnosticArray(status=[diagnostic_status(0, "analyser: health", "OK",
                                                         "analyser", {})])
    assert gi.check(untagged, "/diagnostics") is False
    other = DiagnosticArray(status=[diagnostic_status(0, "battery: level", "OK", "b", {})])
    assert gi.check(other, "/diagnostics") is True          # not a status of the graph
    theirs = GraphIntegrity(bytes(32)).sign(copy.deepcopy(untagged), "/diagnostics")
    assert gi.check(theirs, "/diagnostics") is True         # another installation's key


# --------------------------------------------------------------------------- the graph

def _graph_helpers():
    import importlib.util
    from pathlib import Path
    here = Path(__file__).resolve().parent
    spec = importlib.util.spec_from_file_location("_railvib_test_nodes_i", here / "test_nodes.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture
def T():
    mod = _graph_helpers()
    yield mod
    while mod.Graph.started:
        mod.Graph.started.pop().stop()


def _forger(T, topics):
    """Make an outsider: a plain rclpy node (no key) publishing ``topics`` (name → type)."""
    import rclpy
    from rclpy.context import Context
    from railvib_ros.nodes._ros import QOS
    ctx = Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("forger", context=ctx)
    pubs = {name: node.create_publisher(cls, name, QOS[name]) for name, cls in topics.items()}
    return (rclpy, ctx, node), pubs


def _leave(forger, pubs):
    rclpy, ctx, node = forger
    if not ctx.ok():                # left already (the test's finally calls it again)
        return
    for p in pubs.values():
        node.destroy_publisher(p)
    node.destroy_node()
    rclpy.try_shutdown(context=ctx)


@pytest.mark.requires_ros
@pytest.mark.slow
def test_short_lived_forger_and_jamming_announcements_change_nothing(ros_env, T):
    """Rows 1 and 3: a forger of 0.3 s, a pass-by marked complete, ids >= 4e9, 2038.

    It publishes a whole pass-by marked complete, 20 PassBys with ids >= 4e9 and a PassBy
    starting in 2038, then leaves.

    Observed before: the forged pass-by published complete (125 dB) in 3 of 4 tries and
    the launcher exiting 0; every later genuine pass-by "unannounced" (ids >= 4e9); the
    analyser's stamp gate jammed (2038), nothing delivered. Now: every forged message is
    dropped unverified, the genuine pass-bys 0 and 1 are analysed, complete and delivered,
    no result names a forged id, and the launcher exits 4 naming the topic.
    """
    from railvib_ros.msg import GeophoneArray, PassBy
    from railvib_ros.nodes._ros import fill, stamp
    lis = T.Listener(T._topics("pass_by", "octave_bands",
                               counters=("ground_propagation", "analyser")))
    g = T.Graph(ros_env, "--passes", "2", "--real-time-factor", "1")
    f = pub = None
    try:
        lis.wait_for(lambda: lis.msgs["pass_by"], T.LAUNCH_TIMEOUT, "pass-by 0")
        pb0 = lis.msgs["pass_by"][0]
        f, pub = _forger(T, {"pass_by": PassBy, "geophones/velocity": GeophoneArray,
                             "geophones/analysis": GeophoneArray})
        lis.wait_for(lambda: pub["geophones/velocity"].get_subscription_count() >= 2
                     and pub["geophones/analysis"].get_subscription_count() >= 1
                     and pub["pass_by"].get_subscription_count() >= 3, 30.0, "matching")
        t0 = time.monotonic()
        fake = copy.deepcopy(pb0)
        fake.id, fake.n_samples, fake.n_blocks = 777, pb0.block_length, 1
        pub["pass_by"].publish(fake)
        for topic, window in (("geophones/velocity", ""), ("geophones/analysis", pb0.window)):
            v = GeophoneArray(pass_by_id=777, sequence=0, last=True, complete=True,
                              window=window, sample_rate=pb0.sample_rate,
                              n_samples=pb0.block_length, units="m/s")
            v.velocities = fill(np.full(pb0.block_length * 4, 1e-2))
            pub[topic].publish(v)
        for k in range(20):
            m = copy.deepcopy(pb0)
            m.id = 4_000_000_000 + k
            pub["pass_by"].publish(m)
        late = copy.deepcopy(pb0)
        late.id = 5
        late.header.stamp = late.start_time = stamp(2147480000.0)      # 2038-01-19
        pub["pass_by"].publish(late)
        time.sleep(max(0.0, 0.3 - (time.monotonic() - t0)))
        # reliable QoS does not outlive the writer: wait until every matched reader has
        # acknowledged what was sent, else a loaded machine loses some (or all) of it
        from rclpy.duration import Duration
        for p in pub.values():
            p.wait_for_all_acked(Duration(seconds=10.0))
        _leave(f, pub)
        rc = g.wait()
        lis.wait_for(lambda: len(T._final_bands(lis)) >= 8, 10.0, "both pass-bys' results")
        for node in ("ground_propagation", "analyser"):
            lis.wait_for(lambda: T._counters(lis, node).get("dropped_unverified", 0) >= 1,
                         10.0, f"the {node}'s counters")
    finally:
        if f is not None:           # a failed wait must not leave the forger in the domain
            _leave(f, pub)
        g.stop()
        lis.close()
    out = g.output
    assert "Traceback" not in out, out[-5000:]
    assert rc == 4, out[-5000:]
    # named by topic where the launcher got a forged message itself, else by the nodes that
    # dropped them (their counters)
    line = [ln for ln in out.splitlines() if "do not verify with the graph's key" in ln]
    assert line and ("pass_by (" in line[0] or "dropped by the nodes: " in line[0]), line
    assert "2 pass-by(s) analysed" in out
    final = T._final_bands(lis)
    assert {m.pass_by_id for m in final} == {0, 1}
    # complete, or marked incomplete for the second publisher only (here or upstream), where
    # the publisher watch (polled every 1 s) caught the forger's 0.3 s on a loaded machine
    assert all(m.complete or set(m.incomplete_reason.split(",")) <= {"publishers", "upstream"}
               for m in final), [
        (m.pass_by_id, m.receiver, m.incomplete_reason) for m in final]
    # what reached them (all of it: acknowledged) was dropped, and nothing else counted
    for node in ("ground_propagation", "analyser"):
        c = T._counters(lis, node)
        assert 1 <= c.get("dropped_unverified", 0) <= 24, (node, c)


def _channels(mcap_path):
    """{(topic, railvib_integrity): [message data]} of an MCAP file."""
    from mcap.reader import make_reader
    out = {}
    with open(mcap_path, "rb") as fh:
        r = make_reader(fh)
        for _, ch, msg in r.iter_messages():
            out.setdefault((ch.topic, ch.metadata.get("railvib_integrity")), []).append(
                msg.data)
    return out


@pytest.mark.requires_ros
@pytest.mark.slow
def test_forged_ground_truth_and_assessment_are_flagged_and_stored_apart(ros_env, T,
                                                                         tmp_path):
    """Row 2: forged ground truth and a forged Assessment, from a short-lived outsider.

    A TrackEvent on events, a PassBy on pass_by (a genuine one's copy with another id) and
    an Assessment (ERROR turned into OK, complete).

    Observed before: all stored in the MCAP as truth, the Assessment not flagged, the
    launcher exiting 0. Now: the recorder stores them only in the topics' channels marked
    ``railvib_integrity: unverified`` (the genuine messages in ``verified`` ones), and the
    launcher exits 4 naming each topic.
    """
    from rclpy.serialization import deserialize_message
    from railvib_ros.msg import Assessment, PassBy, TrackEvent
    bag = tmp_path / "bag"
    topics = ["pass_by", "events", "assessment"]
    rec = subprocess.Popen([T._exe("railvib_record"), "-o", str(bag), "--topics", *topics],
                           env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                           text=True)
    lis = T.Listener(T._topics("pass_by"))
    f = pub = g = None
    try:
        assert "graph integrity on" in rec.stdout.readline()
        assert "recording" in rec.stdout.readline()
        # two pass-bys at factor 1: the graph outlives the forger's matching on a loaded
        # machine (at factor 0 it could end first)
        g = T.Graph(ros_env, "--passes", "2", "--real-time-factor", "1")
        lis.wait_for(lambda: lis.msgs["pass_by"], T.LAUNCH_TIMEOUT, "pass-by 0")
        f, pub = _forger(T, {"events": TrackEvent, "pass_by": PassBy,
                             "assessment": Assessment})
        lis.wait_for(lambda: all(p.get_subscription_count() >= 2 for p in pub.values()),
                     30.0, "matching with the launcher and the recorder")
        ev = TrackEvent(pass_by_id=0, kind="wheel_flat", peak_force=9e5)
        pub["events"].publish(ev)
        forged = copy.deepcopy(lis.msgs["pass_by"][0])
        forged.id = 7                   # its tag is the genuine one's: it no longer verifies
        pub["pass_by"].publish(forged)
        pub["assessment"].publish(Assessment(pass_by_id=0, receiver="geophone_00m",
                                             level=0, complete=True))
        time.sleep(0.3)
        _leave(f, pub)
        rc = g.wait()
    finally:
        if f is not None:
            _leave(f, pub)
        if g is not None:
            g.stop()
        lis.close()
        rec.send_signal(signal.SIGINT)
        rec_out, _ = rec.communicate(timeout=30)
    out = g.output
    assert "Traceback" not in out + rec_out, (out[-3000:], rec_out)
    assert rc == 4, out[-5000:]
    line = [ln for ln in out.splitlines() if "do not verify" in ln]
    assert line and "on /assessment (1), /events (1), /pass_by (1)" in line[0], line
    ch = _channels(bag / "bag_0.mcap")
    for topic in ("/events", "/pass_by", "/assessment"):
        assert len(ch.get((topic, "unverified"), [])) == 1, (topic, sorted(ch))
    assert not ch.get(("/events", "verified"))       # the default pass-by has no impacts
    # the genuine Assessments (the graph's, one per receiver) verified; the forged one not
    genuine_ass = [deserialize_message(d, Assessment) for d in ch[("/assessment", "verified")]]
    assert genuine_ass and all(m.config_digest for m in genuine_ass)
    assert not deserialize_message(ch[("/assessment", "unverified")][0], Assessment).config_digest
    assert deserialize_message(ch[("/pass_by", "unverified")][0], PassBy).id == 7
    # the genuine ones: verified, and they are what the graph published
    genuine = ch[("/pass_by", "verified")]
    assert [deserialize_message(d, PassBy).id for d in genuine] == [0, 1]
    assert "unverified" in rec_out
