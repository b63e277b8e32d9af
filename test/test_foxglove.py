"""The Foxglove bridge (railvib_foxglove) seen by a plain WebSocket client while a graph runs.

The client is the ``websockets`` package speaking the Foxglove WebSocket protocol by hand
(JSON ``advertise``/``subscribe``, binary MessageData frames: opcode 1, uint32 subscription
id, uint64 log time, CDR payload); the payloads are decoded by ``mcap-ros2-support``'s
dynamic CDR decoder from the advertised schema text alone, and compared with what rclpy's
own deserialiser delivers to a second subscriber of the same topic (no shared code).
"""

import json
import os
import socket
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytestmark = [pytest.mark.requires_ros, pytest.mark.slow]

websockets = pytest.importorskip("websockets")
pytest.importorskip("foxglove")

# The name of the protocol, and foxglove-sdk's (by Foxglove's statement the same
# protocol under a new name): each client offers ONE of them.
OLD, NEW = "foxglove.websocket.v1", "foxglove.sdk.v1"
TOPIC = "/geophones/velocity"
RECEIVERS = ["geophone_00m", "geophone_08m", "geophone_16m", "geophone_32m"]  # soft_passenger


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _connect(port, subprotocol, timeout=90):
    from websockets.sync.client import connect
    t0 = time.monotonic()
    while True:
        try:
            return connect(f"ws://127.0.0.1:{port}", subprotocols=[subprotocol],
                           open_timeout=20, max_size=None)
        except (OSError, websockets.exceptions.InvalidHandshake):
            if time.monotonic() - t0 > timeout:
                raise
            time.sleep(0.3)


def _bridge_subscribes(node, topic):
    return any(i.node_name == "railvib_foxglove"
               for i in node.get_subscriptions_info_by_topic(topic))


def _wait(pred, timeout, what):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if pred():
            return
        time.sleep(0.1)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def _channels(ws, topic):
    """Read advertisements until ``topic`` is advertised; return topic → channel."""
    channels = {}
    t0 = time.monotonic()
    while topic not in channels and time.monotonic() - t0 < 60:
        m = ws.recv(timeout=60)
        if isinstance(m, str):
            d = json.loads(m)
            if d["op"] == "advertise":
                channels.update({c["topic"]: c for c in d["channels"]})
    return channels


def _frames(ws, sub_id, decode, n):
    """Receive ``n`` MessageData frames of subscription ``sub_id``; return them decoded."""
    out = []
    t0 = time.monotonic()
    while len(out) < n and time.monotonic() - t0 < 90:
        m = ws.recv(timeout=90)
        if isinstance(m, bytes):
            op, sid, log_time = struct.unpack_from("<BIQ", m)
            assert op == 1 and sid == sub_id and log_time > 0
            out.append(decode(m[13:]))
    return out


def test_bridge_advertises_and_forwards_cdr_on_demand(ros_env):
    """Advertised ros2msg/cdr channels; geophone blocks decode to rclpy's very messages.

    Two clients: one offers ONLY ``foxglove.websocket.v1`` (the issue's name), the other
    ONLY ``foxglove.sdk.v1`` (foxglove-sdk's); each is answered with the subprotocol it
    offered and decodes GeophoneArray frames. The bridge subscribes to a ROS topic only
    while a client is subscribed to its channel: after the first client unsubscribes it
    still serves the second, after the second it drops the ROS subscription.
    """
    from mcap_ros2._dynamic import generate_dynamic

    from railvib_ros.msg import GeophoneArray
    from railvib_ros.nodes._probe import Listener
    lis = Listener({TOPIC[1:]: GeophoneArray}, name="fox_test_listener")  # QoS by name
    port = _free_port()
    exe = Path(sys.executable).parent / "railvib_launch"
    graph = subprocess.Popen([str(exe), "--passes", "2", "--real-time-factor", "1.0",
                              "--foxglove", str(port)], env=ros_env,
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    frames = {OLD: [], NEW: []}
    try:
        ws_old = _connect(port, OLD)
        ws_new = _connect(port, NEW)
        assert (ws_old.subprotocol, ws_new.subprotocol) == (OLD, NEW)
        channels = _channels(ws_old, TOPIC)
        ch = channels[TOPIC]
        for c in channels.values():
            assert c["encoding"] == "cdr" and c["schemaEncoding"] == "ros2msg"
        assert ch["schemaName"] == "railvib_ros/msg/GeophoneArray"
        # dependencies included, in the rosbag2 form: Header, and the Time it uses
        assert "\nMSG: std_msgs/msg/Header\n" in ch["schema"]
        assert "\nMSG: builtin_interfaces/msg/Time\n" in ch["schema"]
        ch_new = _channels(ws_new, TOPIC)[TOPIC]
        assert (ch_new["id"], ch_new["schema"]) == (ch["id"], ch["schema"])   # one server
        decode = generate_dynamic(ch["schemaName"], ch["schema"])[ch["schemaName"]]
        # nobody subscribed yet: the bridge has no ROS subscription to any topic
        assert not _bridge_subscribes(lis.node, TOPIC)
        for ws, sub_id in ((ws_old, 42), (ws_new, 43)):
            ws.send(json.dumps({"op": "subscribe",
                                "subscriptions": [{"id": sub_id, "channelId": ch["id"]}]}))
        frames[OLD] = _frames(ws_old, 42, decode, 15)
        frames[NEW] = _frames(ws_new, 43, decode, 5)
        assert _bridge_subscribes(lis.node, TOPIC)
        assert not _bridge_subscribes(lis.node, "/octave_bands")   # never asked for
        ws_old.send(json.dumps({"op": "unsubscribe", "subscriptionIds": [42]}))
        ws_old.close()
        frames[NEW] += _frames(ws_new, 43, decode, 3)     # still served after that
        assert _bridge_subscribes(lis.node, TOPIC)
        ws_new.send(json.dumps({"op": "unsubscribe", "subscriptionIds": [43]}))
        _wait(lambda: not _bridge_subscribes(lis.node, TOPIC), 20,
              "the bridge to drop its subscription")
        ws_new.close()
        out, _ = graph.communicate(timeout=240)
        assert graph.returncode == 0, out[-3000:]
    finally:
        if graph.poll() is None:
            graph.kill()
            graph.wait()
        lis.close()
    assert len(frames[OLD]) >= 15 and len(frames[NEW]) >= 8
    ref = {(m.pass_by_id, m.sequence): m for m in lis.msgs[TOPIC[1:]]}
    for f in frames[OLD] + frames[NEW]:
        r = ref[(f.pass_by_id, f.sequence)]
        assert list(f.receiver_names) == RECEIVERS == list(r.receiver_names)
        assert f.sample_rate == r.sample_rate == 1000.0 and f.n_samples == r.n_samples
        assert len(f.velocities) == f.n_samples * len(RECEIVERS)
        assert f.header.stamp.sec == r.header.stamp.sec
        assert f.header.stamp.nanosec == r.header.stamp.nanosec
        # the very bytes: equal to the last bit after both deserialisers
        assert np.array_equal(np.asarray(f.velocities), np.asarray(r.velocities))


def test_foxglove_option_is_validated():
    """``--foxglove`` takes an optional port (default 8765), checked before anything starts."""
    from railvib_ros.nodes.launch import parse_args
    assert parse_args(["--foxglove"])[0].foxglove == 8765
    assert parse_args(["--foxglove", "9000"])[0].foxglove == 9000
    assert parse_args([])[0].foxglove is None
    r = subprocess.run([str(Path(sys.executable).parent / "railvib_launch"), "--foxglove",
                        "70000"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "--foxglove 70000" in r.stderr


def test_layout_names_topics_and_fields_of_the_graph():
    """docs/foxglove-layout.json: as built by scripts/, its paths name real topics and fields.

    The committed file equals what scripts/foxglove_layout.py builds (not edited by hand), and
    every message path of a graph topic names a field of that topic's .msg definition.
    """
    import importlib.util
    import re

    from railvib_ros.io.mcap import message_definition
    from railvib_ros.nodes.record import _TYPES
    root = Path(__file__).resolve().parents[1]
    text = (root / "docs" / "foxglove-layout.json").read_text()
    spec = importlib.util.spec_from_file_location("_fox_layout",
                                                  root / "scripts" / "foxglove_layout.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert json.loads(text) == json.loads(mod.build().to_json())   # not edited by hand

    def strings(node):
        if isinstance(node, dict):
            for v in node.values():
                yield from strings(v)
        elif isinstance(node, list):
            for v in node:
                yield from strings(v)
        elif isinstance(node, str):
            yield node
    paths = {m.groups() for m in (re.match(r"(/[a-z_/]+)(?:\{[^}]*\})*\.([a-z_]+)", x)
                                  for x in strings(json.loads(text))) if m}
    graph = {(t, f) for t, f in paths if t.strip("/") in _TYPES}
    assert ("/octave_bands", "levels") in graph and ("/octave_bands", "frequencies") in graph
    for topic, field in graph:
        main = message_definition(_TYPES[topic.strip("/")]).split("=" * 80)[0]
        names = {ln.split()[1] for ln in main.splitlines()
                 if ln.strip() and not ln.startswith("#") and len(ln.split()) > 1}
        assert field in names, (topic, field)
    for topic in ("/geophones/velocity", "/metrics", "/geophones/levels"):
        assert topic in text
    for field in ("receiver_names", "velocities"):     # what the user script reads
        assert field in message_definition(_TYPES["geophones/velocity"])


def test_bench_foxglove_runs_at_toy_size(bench, ros_domain_id):
    """bench/bench_foxglove.py --quick (so the benchmark cannot rot): both runs and the client."""
    assert bench("bench_foxglove").main(["--quick", "--domain-id", str(ros_domain_id)]) == 0


def test_killing_the_bridge_does_not_stop_the_graph(ros_env):
    """The bridge is a viewer, not a vital node: killing it does not stop the graph.

    Issue 26: killing it stopped the graph (status 1). SIGKILL to it, and the graph streams
    its pass-by to the end, status 0.
    """
    import re
    import signal
    exe = Path(sys.executable).parent / "railvib_launch"
    graph = subprocess.Popen([str(exe), "--passes", "1", "--real-time-factor", "0",
                              "--foxglove", str(_free_port())], env=ros_env,
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines = []
    try:
        for line in graph.stdout:
            lines.append(line)
            m = re.search(r"started railvib_foxglove \(pid (\d+)\)", line)
            if m:
                time.sleep(1.0)
                os.kill(int(m.group(1)), signal.SIGKILL)
                break
        out, _ = graph.communicate(timeout=240)
    finally:
        if graph.poll() is None:
            graph.kill()
            graph.wait()
    out = "".join(lines) + out
    assert graph.returncode == 0, out[-3000:]
    assert "railvib_foxglove exited with status -9: the graph goes on without it" in out
    assert "1 pass-by(s) analysed" in out
