"""Benchmark of railvib_mqtt: the bridge's CPU at 16 channels against the bare graph, live.

Starts a mosquitto on a free loopback port, runs the installation (``railvib_launch
--mqtt``) on ``config/site_demo.yaml`` widened to ``--receivers`` stations (one receiver
and channel each, 0, 2, 4, ... m; 1 s intervals and SOH, so that the bridge has work) for
``--duration`` s at real-time factor 1, with a Paho subscriber on ``railvib/#``, and
reports:

* CPU seconds of the railvib_mqtt process and of the graph's nodes (the world, the
  stations, the analyser) from the first record on (the interpreters' imports left out),
  from /proc; the bridge's share as a ratio; its resident memory;
* the reference in the same run: the device records' own cost inside the recorders,
  timed offline here (:class:`railvib_ros.monitoring.device.StationDevice` over the same seconds of
  one station's counts) against the recorder itself (:class:`StationRecorder`);
* the records received per kind, and the latency of the interval records (arrival at the
  subscriber − the wall time of the interval's end), p50/p95/max;
* the load average at the start and end (2 cores, shared).

``--quick``: 4 stations, 15 s.
"""

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_seedlink import _cpu_seconds, _free_port, _rss_mib  # noqa: E402

CONFIG = Path(__file__).resolve().parents[1] / "config" / "site_demo.yaml"


def _mosquitto(d, port):
    conf = Path(d) / "mosquitto.conf"
    conf.write_text(f"listener {port} 127.0.0.1\nallow_anonymous true\n")
    exe = shutil.which("mosquitto") or "/usr/sbin/mosquitto"
    proc = subprocess.Popen([exe, "-c", str(conf)], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    import socket
    for _ in range(100):
        try:
            socket.create_connection(("127.0.0.1", port), timeout=0.5).close()
            return proc
        except OSError:
            time.sleep(0.05)
    raise RuntimeError("mosquitto did not start")


def _offline_reference(scn, seconds):
    """CPU s of StationDevice and of StationRecorder over ``seconds`` of one station."""
    from railvib_ros.monitoring.device import StationDevice
    from railvib_ros.site.world import StationRecorder, site_channels, station_channels
    ch = site_channels(scn)
    idx = station_channels(ch, ch[0].station)
    recd = StationRecorder(scn, ch, idx, scn.sample_rate)
    rng = np.random.default_rng(1)
    n = int(seconds * scn.sample_rate)
    truth = rng.normal(0, 1e-4, (n, len(idx)))
    block = scn.stream.block_length
    t0 = time.process_time()
    blocks = [recd.record(a, truth[a:a + block]) for a in range(0, n, block)]
    t_rec = time.process_time() - t0
    dev = StationDevice(scn, ch, ch[0].station)
    t0 = time.process_time()
    first = 0
    for b in blocks:
        d = b.digitised
        dev.add(first, d.counts, b.valid, d.clipped, None)
        first += d.counts.shape[0]
    return time.process_time() - t0, t_rec


def main(argv=None):
    """Run the benchmark; return 0 if it ran."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="toy size")
    ap.add_argument("--receivers", type=int, default=16)
    ap.add_argument("--duration", type=float, default=60.0, help="s of site time")
    ap.add_argument("--domain-id", default=os.environ.get("ROS_DOMAIN_ID", "79"))
    args = ap.parse_args(argv)
    n_rec, duration = (4, 15.0) if args.quick else (args.receivers, args.duration)
    import paho.mqtt.client as mqtt
    from railvib_ros.config import load_scenario
    from railvib_ros.nodes._probe import Listener
    from railvib_ros.nodes._site import SITE_CLOCK, read_site_clock
    from sensor_msgs.msg import TimeReference
    scn = load_scenario(CONFIG, {
        "receivers.names": ["g%02d" % i for i in range(n_rec)],
        "receivers.x": [0.0] * n_rec, "receivers.y": [2.0 * i for i in range(n_rec)],
        "receivers.z": [0.0] * n_rec, "site.stations": ["S%02d" % i for i in range(n_rec)],
        "site.duration": duration, "monitor.interval": 1.0, "monitor.soh_interval": 1.0})
    os.environ["ROS_DOMAIN_ID"] = str(args.domain_id)
    env = dict(os.environ)
    launch = shutil.which("railvib_launch") or str(Path(sys.executable).parent /
                                                   "railvib_launch")
    port = _free_port()
    load = os.getloadavg()
    lis = Listener({SITE_CLOCK: TimeReference})
    got, lock = [], threading.Lock()
    pids, cpu, lines, rss = {}, {}, [], []
    with tempfile.TemporaryDirectory() as d:
        broker = _mosquitto(d, port)
        sub = mqtt.Client(mqtt.CallbackAPIVersion.VERSION2, client_id="bench-sub")

        def on_msg(c, u, msg):
            with lock:
                got.append((time.time(), json.loads(msg.payload)))
        sub.on_message = on_msg
        sub.on_connect = lambda c, u, f, rc, p: c.subscribe("railvib/#", qos=1)
        sub.connect("127.0.0.1", port)
        sub.loop_start()
        params = Path(d) / "site.yaml"
        params.write_text(scn.to_yaml())
        proc = subprocess.Popen([launch, "--params-file", str(params), "--real-time-factor",
                                 "1", "--mqtt", f"127.0.0.1:{port}"], env=env,
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)

        def read():
            for line in proc.stdout:
                lines.append(line)
                m = re.search(r"started (\S+) \(pid (\d+)\)", line)
                if m:
                    pids[m.group(1)] = int(m.group(2))
        reader = threading.Thread(target=read, daemon=True)
        reader.start()
        try:
            t_end = time.monotonic() + 300.0
            while not got and time.monotonic() < t_end and proc.poll() is None:
                time.sleep(0.2)
            cpu0 = {name: _cpu_seconds(pid) or 0.0 for name, pid in pids.items()}
            t_steady = time.monotonic()
            while proc.poll() is None:
                for name, pid in list(pids.items()):
                    v = _cpu_seconds(pid)
                    if v is not None:
                        cpu[name] = v
                    if name == "railvib_mqtt":
                        rss.append(_rss_mib(pid) or 0.0)
                time.sleep(0.5)
            steady = time.monotonic() - t_steady
        finally:
            if proc.poll() is None:
                proc.kill()
            reader.join(5)
            time.sleep(1.0)
            sub.loop_stop()
            broker.terminate()
            broker.wait(10)
            lis.close()
    load_end = os.getloadavg()
    clocks = lis.msgs.get(SITE_CLOCK, [])
    if not clocks or not got:
        print("".join(lines[-40:]))
        return 1
    epoch_ns, wall_ns = read_site_clock(clocks[-1])
    from datetime import datetime
    t0_site = datetime.fromisoformat(str(scn.values["site.start_time"]).rstrip("Z") +
                                     "+00:00").timestamp()

    def wall(utc):                    # factor 1: wall = wall epoch + site time
        t = datetime.fromisoformat(utc.rstrip("Z") + "+00:00").timestamp() - t0_site
        return wall_ns * 1e-9 + t
    kinds = {}
    lat = []
    for t, j in got:
        kinds[j.get("record")] = kinds.get(j.get("record"), 0) + 1
        if j.get("record") == "interval":
            lat.append(t - wall(j["end_utc"]))
    lat = np.array(lat)
    total = {k: v - cpu0.get(k, 0.0) for k, v in cpu.items()}
    bridge = total.get("railvib_mqtt", float("nan"))
    graph = sum(v for k, v in total.items() if k != "railvib_mqtt")
    t_dev, t_rec = _offline_reference(scn, min(duration, 30.0))
    print(f"load average {load[0]:.1f} at the start, {load_end[0]:.1f} at the end (2 cores)")
    print(f"{n_rec} stations x 1 channel at {scn.sample_rate:g} Hz, {duration:g} s at "
          "factor 1, 1 s intervals and SOH")
    print("records received: " + ", ".join(f"{k} {v}" for k, v in sorted(kinds.items())))
    print(f"interval latency at the subscriber ({lat.size}): p50 {1e3 * np.median(lat):.0f} ms"
          f"  p95 {1e3 * np.percentile(lat, 95):.0f} ms  max {1e3 * lat.max():.0f} ms")
    print(f"CPU over the {steady:.0f} s: railvib_mqtt {bridge:.2f} s, the graph's "
          f"{len(total) - 1} nodes {graph:.1f} s (bridge / graph = {bridge / graph:.3f}); "
          f"the bridge {bridge / steady * 100:.1f} % of a core, resident memory "
          f"{max(rss) if rss else float('nan'):.0f} MiB at most")
    print(f"reference, offline, one station: the device records {t_dev:.3f} s CPU, the "
          f"recorder {t_rec:.3f} s (records / recorder = {t_dev / t_rec:.2f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
