"""The device records over MQTT (railvib_ros/io/mqtt.py) against a real mosquitto broker.

Oracles: the records railvib_ros.monitoring.device computes for a site_demo record, received by an
independent Paho subscriber (every one, by key and content); the broker killed and
restarted mid-run; an unreachable broker at start (the CLI's one line and status 2).
"""

import json
import os
import shutil
import socket
import subprocess
import sys
import threading
import time

import pytest

mqtt = pytest.importorskip("paho.mqtt.client")
MOSQUITTO = shutil.which("mosquitto") or (
    "/usr/sbin/mosquitto" if os.path.exists("/usr/sbin/mosquitto") else None)
pytestmark = pytest.mark.skipif(MOSQUITTO is None, reason="mosquitto is not installed "
                                "(.ci/run installs it: apt-get install mosquitto)")


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Broker:
    """A mosquitto on a loopback port with its own config and persistence directory."""

    def __init__(self, tmp):
        self.port = _free_port()
        self.dir = tmp
        self.conf = tmp / "mosquitto.conf"
        self.conf.write_text(f"listener {self.port} 127.0.0.1\nallow_anonymous true\n"
                             f"persistence true\npersistence_location {tmp}/\n"
                             "max_queued_messages 100000\n"
                             # as root mosquitto would drop to user mosquitto, which cannot
                             # write its persistence file into this private directory
                             + ("user root\n" if os.geteuid() == 0 else ""))
        self.proc = None

    def start(self):
        self.proc = subprocess.Popen([MOSQUITTO, "-c", str(self.conf)],
                                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        t_end = time.monotonic() + 10
        while time.monotonic() < t_end:
            try:
                socket.create_connection(("127.0.0.1", self.port), timeout=0.5).close()
                return
            except OSError:
                time.sleep(0.05)
        raise RuntimeError("mosquitto did not start")

    def stop(self):
        if self.proc is not None:
            self.proc.terminate()           # SIGTERM: mosquitto saves its sessions
            self.proc.wait(10)
            self.proc = None


@pytest.fixture
def broker(tmp_path):
    b = Broker(tmp_path)
    b.start()
    yield b
    b.stop()


class Subscriber:
    """An independent Paho client on railvib/#, persistent session (QoS 1)."""

    def __init__(self, port):
        self.msgs = []
        self.lock = threading.Lock()
        self.c = mqtt.Client(mqtt.CallbackAPIVersion.VERSION2, client_id="test-sub",
                             clean_session=False)
        self.c.reconnect_delay_set(1, 1)
        self.c.on_connect = lambda c, u, f, rc, p: c.subscribe("railvib/#", qos=1)
        self.c.on_message = self._on
        self.c.connect("127.0.0.1", port, keepalive=5)
        self.c.loop_start()

    def _on(self, c, u, msg):
        with self.lock:
            self.msgs.append((msg.topic, json.loads(msg.payload), msg.retain))

    def wait(self, pred, timeout):
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            with self.lock:
                if pred(self.msgs):
                    return True
            time.sleep(0.05)
        return False

    def close(self):
        self.c.disconnect()
        self.c.loop_stop()


@pytest.fixture(scope="module")
def site_records():
    """Return the device records of 60 s of site_demo (train at 40 s; 5 s intervals, 10 s SOH)."""
    from railvib_ros.config import load_scenario
    from railvib_ros.monitoring.device import site_device_records
    from railvib_ros.site.world import run_site
    scn = load_scenario("site_demo", {"monitor.interval": 5.0, "monitor.soh_interval": 10.0})
    rec = run_site(scn, 60.0)
    return rec, site_device_records(rec)


def _key(j):
    return (j["station"], j["record"], j.get("index", j.get("number", j.get("time_utc"))))


def _expected(rec, records):
    from railvib_ros.io.device import record_json
    net = rec.channels[0].network
    return {_key(j): j for j in (record_json(r, net, rec.start_time)
                                 for recs in records.values() for r in recs)}


def _received(msgs):
    return {_key(j): j for _, j, _ in msgs if j.get("online", True) and "index" in j
            or j.get("record") in ("alarm", "transient")}


def test_every_record_of_site_demo_reaches_a_subscriber(broker, site_records):
    from railvib_ros.io.mqtt import MqttBridge, topic
    rec, records = site_records
    want = _expected(rec, records)
    kinds = {k[1] for k in want}
    assert kinds == {"interval", "transient", "alarm", "soh"}     # the scenario has them all
    sub = Subscriber(broker.port)
    assert sub.wait(lambda m: True, 1)
    time.sleep(0.3)
    br = MqttBridge("127.0.0.1", broker.port, rec.channels[0].network, rec.start_time,
                    client_prefix="t1")
    for recs in records.values():
        br.publish(recs)
    assert br.flush(20)
    assert sub.wait(lambda m: set(want) <= set(_received(m)), 20)
    got = _received(sub.msgs)
    for k, j in want.items():
        assert got[k] == j, k
    tops = {t for t, _, _ in sub.msgs}
    net = rec.channels[0].network
    assert topic(net, "S00", "interval") in tops and topic(net, "S01", "soh") in tops
    br.close()
    # the retained SOH: a new subscriber gets the last one per station, now offline
    late = mqtt.Client(mqtt.CallbackAPIVersion.VERSION2, client_id="late")
    got_retained = []
    late.on_message = lambda c, u, msg: got_retained.append((msg.topic, msg.retain))
    late.connect("127.0.0.1", broker.port)
    late.subscribe("railvib/+/+/soh", qos=1)
    late.loop_start()
    time.sleep(1.0)
    late.loop_stop()
    assert {t for t, r in got_retained if r} == {topic(net, s, "soh") for s in records}
    sub.close()


def test_broker_restart_mid_run_delivers_the_queue(broker, site_records):
    """Broker stopped half-way, records published meanwhile, restarted: all arrive."""
    from railvib_ros.io.mqtt import RECONNECT_MAX_S, MqttBridge
    rec, records = site_records
    want = _expected(rec, records)
    sub = Subscriber(broker.port)
    assert sub.wait(lambda m: True, 1)
    time.sleep(0.3)
    br = MqttBridge("127.0.0.1", broker.port, rec.channels[0].network, rec.start_time,
                    client_prefix="t2")
    halves = [{s: r[:len(r) // 2] for s, r in records.items()},
              {s: r[len(r) // 2:] for s, r in records.items()}]
    for recs in halves[0].values():
        br.publish(recs)
    assert br.flush(10)
    broker.stop()
    time.sleep(0.5)
    for recs in halves[1].values():
        br.publish(recs)             # queued: no broker
    assert br.pending() == sum(len(r) for r in halves[1].values())
    broker.start()
    t0 = time.monotonic()
    # the bound: Paho's reconnection delay (<= RECONNECT_MAX_S) plus the queue's send
    bound = RECONNECT_MAX_S + 3.0
    assert br.flush(bound + 5)
    ok = sub.wait(lambda m: set(want) <= set(_received(m)), bound + 5)
    assert ok, sorted(set(want) - set(_received(sub.msgs)))[:10]
    took = time.monotonic() - t0
    print(f"queue of {sum(len(r) for r in halves[1].values())} delivered {took:.2f} s after "
          f"the restart (bound {bound:g} s)")
    assert took <= bound + 5
    assert br.counters["dropped_queue_full"] == 0
    br.close()
    sub.close()


def test_last_will_when_the_bridge_dies(broker):
    """A bridge process killed: the broker publishes each station's retained offline SOH."""
    code = ("import sys, time; from railvib_ros.io.mqtt import MqttBridge; "
            f"b = MqttBridge('127.0.0.1', {broker.port}, 'RV', '2026-01-01T00:00:00Z', "
            "client_prefix='t3'); [b.add_station(s) for s in ('S00', 'S01')]; "
            "b.publish_json('S00', 'soh', '{\"online\": true}'); b.flush(5); "
            "print('up', flush=True); time.sleep(60)")
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().strip() == "up"
        sub = Subscriber(broker.port)
        assert sub.wait(lambda m: any(j.get("online") for _, j, _ in m), 5)
        p.kill()
        # the will follows the keepalive's expiry (1.5 x 5 s) or the closed socket at once
        assert sub.wait(lambda m: {t for t, j, _ in m if j.get("online") is False}
                        == {"railvib/RV/S00/soh", "railvib/RV/S01/soh"}, 12)
        sub.close()
    finally:
        p.kill()
        p.wait()


def test_unreachable_broker_at_start_is_one_line_and_status_2():
    port = _free_port()
    t0 = time.monotonic()
    r = subprocess.run([sys.executable, "-m", "railvib_ros.nodes.mqtt", "--broker",
                        f"127.0.0.1:{port}", "--connect-timeout", "1.0"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, r.stderr
    lines = [x for x in r.stderr.splitlines() if x.strip()]
    assert len(lines) == 1 and f"127.0.0.1:{port}" in lines[0] and "unreachable" in lines[0]
    assert time.monotonic() - t0 < 30
    r = subprocess.run([sys.executable, "-m", "railvib_ros.nodes.mqtt", "--broker", "nohost"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "--broker" in r.stderr


# ---- live: railvib_launch site_demo --mqtt, the recorders' monitor/* topics

def _exe(name):
    from pathlib import Path
    path = Path(sys.executable).parent / name
    return str(path) if path.exists() else shutil.which(name)


@pytest.mark.requires_ros
@pytest.mark.slow
def test_live_site_demo_over_mqtt_and_monitor_topics(ros_env, broker, site_records):
    """railvib_launch site_demo --mqtt: what a Paho subscriber and monitor/* receive.

    The oracle is the offline site (railvib_site's records of the same scenario: the live
    samples are railvib_site's): every interval, transient and alarm of the first 50 s
    arrives over MQTT with the same values, and the recorders publish the same intervals
    and the start-up self-test on monitor/interval and monitor/soh.
    """
    from railvib_ros.msg import MonitorInterval, MonitorSoh, MonitorTransient
    from railvib_ros.nodes._probe import Listener
    rec, records = site_records
    sub = Subscriber(broker.port)
    assert sub.wait(lambda m: True, 1)
    lis = Listener({"monitor/interval": MonitorInterval, "monitor/soh": MonitorSoh,
                    "monitor/transient": MonitorTransient})
    try:
        r = subprocess.run([_exe("railvib_launch"), "--params-file", "site_demo",
                            "--duration", "50", "--real-time-factor", "0", "--mqtt",
                            f"127.0.0.1:{broker.port}", "--ros-args",
                            "-p", "monitor.interval:=5.0", "-p", "monitor.soh_interval:=10.0"],
                           env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                           text=True, timeout=400)
        assert r.returncode == 0, r.stdout[-3000:]
        assert "railvib_mqtt: stopped" in r.stdout and "dropped_malformed=0" in r.stdout, \
            r.stdout[-3000:]
        want = {k: j for k, j in _expected(rec, records).items()
                if (k[1] == "interval" and j["end_utc"] <= "2026-01-01T00:00:50")
                or (k[1] == "transient" and j["end_utc"] <= "2026-01-01T00:00:49")
                or (k[1] == "alarm" and j["time_utc"] <= "2026-01-01T00:00:49")}
        assert {k[1] for k in want} == {"interval", "transient", "alarm"}
        assert sub.wait(lambda m: set(want) <= set(_received(m)), 30), \
            sorted(set(want) - set(_received(sub.msgs)))[:5]
        got = _received(sub.msgs)
        for k, j in want.items():
            assert got[k] == j, k
        lis.wait_for(lambda: len(lis.msgs["monitor/interval"]) >= 4 * 10, 30, "intervals")
        live = {(m.station, m.index): m for m in lis.msgs["monitor/interval"]}
        for (sta, kind, idx), j in want.items():
            if kind == "interval":
                m = live[(sta, idx)]
                assert [round(p * 1e3, 6) for p in m.ppv] == [
                    c["ppv_mm_s"] for c in j["channels"]]
        first = [m for m in lis.msgs["monitor/soh"] if m.index == 0]
        assert {m.station for m in first} == set(records)
        assert all(set(m.self_test_status) == {"pass"} for m in first)
        assert {m.station for m in lis.msgs["monitor/transient"]} >= {"S00"}
    finally:
        lis.close()
        sub.close()


def test_launch_mqtt_option_is_checked():
    r = subprocess.run([_exe("railvib_launch"), "--mqtt", "localhost"], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 2 and "--mqtt" in r.stderr


@pytest.mark.requires_ros
def test_monitor_messages_round_trip_and_malformed_ones_are_named(site_records):
    """to_message then from_message gives the record back; a malformed message is named."""
    import numpy as np
    from railvib_ros.nodes._monitor_msgs import check_message, from_message, to_message
    _, records = site_records
    recs = records["S00"]
    assert {type(r).__name__ for r in recs} == {"IntervalRecord", "TransientRecord",
                                                "AlarmRecord", "SohRecord"}
    for r in recs:
        msg = to_message(r, 1_700_000_000 * 10**9)
        assert check_message(msg) is None
        back = from_message(msg)
        for k, x in vars(r).items():
            if k == "n_channels":
                continue
            y = getattr(back, k)
            if isinstance(x, np.ndarray):
                np.testing.assert_array_equal(x, y)
            elif k == "self_tests":
                assert [(s.channel_id, s.status, s.natural_frequency) for s in x] == [
                    (s.channel_id, s.status, s.natural_frequency) for s in y]
            else:
                assert x == y, k
    iv = to_message(next(r for r in recs if type(r).__name__ == "IntervalRecord"), 0)
    iv.ppv = iv.ppv[:0]
    assert "per-channel fields" in check_message(iv)
    tr = to_message(next(r for r in recs if type(r).__name__ == "TransientRecord"), 0)
    tr.n_samples += 1
    assert "do not match" in check_message(tr)
    al = to_message(next(r for r in recs if type(r).__name__ == "AlarmRecord"), 0)
    al.value = float("nan")
    assert check_message(al) == "non-finite values"
    al.station = ""
    assert check_message(al) == "no station"
