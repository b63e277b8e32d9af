"""Benchmark of railvib_seedlink: latency to ObsPy's client and the server's CPU, live.

Runs the installation (``railvib_launch --seedlink``) on ``config/site_demo.yaml`` widened
to ``--receivers`` stations (one receiver and channel each, 0, 2, 4, ... m) for
``--duration`` s at real-time factor 1, with an ObsPy ``EasySeedLinkClient`` streaming
every station (``DATA``: the next packets), and reports:

* latency of each record: its arrival at the client (wall clock) − the wall-clock time of
  its last sample (site time of the stamp mapped by ``site/clock``; the recorder's clock
  has no error in this scenario), p50/p95/max;
* the reference, in the same run: the same latency of the ``sensors/raw`` blocks
  themselves at a listener here (the bare graph's delivery), and the time a record needs
  to fill (its samples / rate: a record cannot be complete earlier);
* CPU seconds of the railvib_seedlink process and of the graph's nodes (the world, the
  stations, the analyser) while the site streams (from the client's start: the
  interpreters' imports left out), from /proc; the server's share as a ratio; its
  resident memory (VmRSS) at the start and its maximum;
* the load average at the start and end (2 cores, shared).

``--abuse N``: N idle connections and a client that never reads are opened too. The
well-behaved client must see each station's sequence numbers without a hole (status 1
otherwise).
``--quick`` (CI): 4 stations, 15 s, no target.
"""

import argparse
import os
import re
import shutil
import socket
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

CONFIG = Path(__file__).resolve().parents[1] / "config" / "site_demo.yaml"


def _cpu_seconds(pid):
    """Return the CPU seconds (user + system) of a process, None once it is gone."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return None


def _rss_mib(pid):
    """Return the resident memory of a process (MiB), None once it is gone."""
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024
    except (OSError, ValueError):
        return None
    return None


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _stations(port):
    from obspy.clients.seedlink.basic_client import Client
    try:
        return Client("127.0.0.1", port, timeout=5).get_info(level="station", cache=False)
    except Exception:  # noqa: BLE001 - not up yet
        return []


class _Client(threading.Thread):
    """ObsPy's EasySeedLinkClient streaming every station; arrival and end of each record."""

    def __init__(self, port, stations):
        super().__init__(daemon=True)
        from obspy.clients.seedlink.easyseedlink import EasySeedLinkClient
        self.rows = []                 # (arrival wall s, last sample s, npts, seq)
        self.names = []                # the station of each row
        c = EasySeedLinkClient(f"127.0.0.1:{port}", autoconnect=False)
        c.conn.timeout = 3600         # ObsPy 1.5.2 leaves it None and fails to connect
        c.on_data = self.on_data
        c.connect()
        for net, sta in stations:
            c.select_stream(net, sta, "???")
        self.client = c

    def on_data(self, tr):
        seq = next(s.seqnum for s in self.client.conn.streams if s.station == tr.stats.station)
        self.rows.append((time.time(), float(tr.stats.endtime.timestamp), tr.stats.npts, seq))
        self.names.append(tr.stats.station)

    def run(self):
        try:
            self.client.run()
        except Exception:  # noqa: BLE001 - the server went away at the end of the run
            pass


def main(argv=None):
    """Run the benchmark; return 0 if it ran (and, with --abuse, nothing was lost)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="toy size for CI")
    ap.add_argument("--receivers", type=int, default=16)
    ap.add_argument("--duration", type=float, default=120.0, help="s of site time")
    ap.add_argument("--abuse", type=int, default=0, help="idle connections opened too")
    ap.add_argument("--domain-id", default=os.environ.get("ROS_DOMAIN_ID", "78"))
    args = ap.parse_args(argv)
    n_rec, duration = (4, 15.0) if args.quick else (args.receivers, args.duration)
    from railvib_ros.config import load_scenario
    from railvib_ros.msg import SensorRaw
    from railvib_ros.nodes._probe import Listener
    from railvib_ros.nodes._site import SITE_CLOCK, read_site_clock
    from sensor_msgs.msg import TimeReference
    scn = load_scenario(CONFIG, {
        "receivers.names": ["g%02d" % i for i in range(n_rec)],
        "receivers.x": [0.0] * n_rec, "receivers.y": [2.0 * i for i in range(n_rec)],
        "receivers.z": [0.0] * n_rec, "site.stations": ["S%02d" % i for i in range(n_rec)],
        "site.duration": duration})
    os.environ["ROS_DOMAIN_ID"] = str(args.domain_id)
    env = dict(os.environ)
    launch = shutil.which("railvib_launch") or str(Path(sys.executable).parent /
                                                   "railvib_launch")
    port = _free_port()
    load = os.getloadavg()
    lis = Listener({"sensors/raw": SensorRaw, SITE_CLOCK: TimeReference}, events=True)
    pids, cpu, lines, rss = {}, {}, [], []
    import subprocess
    with tempfile.TemporaryDirectory() as d:
        params = Path(d) / "site.yaml"
        params.write_text(scn.to_yaml())
        proc = subprocess.Popen([launch, "--params-file", str(params), "--real-time-factor",
                                 "1", "--seedlink", str(port)], env=env,
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)

        def read():
            for line in proc.stdout:
                lines.append(line)
                m = re.search(r"started (\S+) \(pid (\d+)\)", line)
                if m:
                    pids[m.group(1)] = int(m.group(2))
        reader = threading.Thread(target=read, daemon=True)
        reader.start()
        client = None
        bad = []
        try:
            t_end = time.monotonic() + 300.0
            while len(_stations(port)) < n_rec and time.monotonic() < t_end:
                time.sleep(0.5)
            client = _Client(port, _stations(port))
            client.start()
            # CPU from here on: the steady state, not the interpreters' imports
            cpu0 = {name: _cpu_seconds(pid) or 0.0 for name, pid in pids.items()}
            t_steady = time.monotonic()
            if args.abuse:
                bad = [socket.create_connection(("127.0.0.1", port))
                       for _ in range(args.abuse)]
                lazy = socket.socket()
                lazy.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
                lazy.connect(("127.0.0.1", port))
                lazy.sendall(b"STATION * RV\r\nDATA\r\nEND\r\n")
                bad.append(lazy)
            while proc.poll() is None:
                for name, pid in list(pids.items()):
                    v = _cpu_seconds(pid)
                    if v is not None:
                        cpu[name] = v
                    if name == "railvib_seedlink":
                        rss.append(_rss_mib(pid) or 0.0)
                time.sleep(0.5)
        finally:
            if proc.poll() is None:
                proc.kill()
            reader.join(5)
            for s in bad:
                s.close()
            lis.close()
    load_end = os.getloadavg()
    clocks = lis.msgs.get(SITE_CLOCK, [])
    if not clocks or client is None or not client.rows:
        print("".join(lines[-40:]))
        return 1
    epoch_ns, wall_ns = read_site_clock(clocks[-1])

    def wall(t):                     # factor 1: wall = wall epoch + site time
        return wall_ns * 1e-9 + (t - epoch_ns * 1e-9)
    rows = np.array(client.rows)
    lat = rows[:, 0] - wall(rows[:, 1])
    fill = rows[:, 2] / scn.sample_rate
    blocks = lis.msgs["sensors/raw"]
    blat = np.array(lis.t_recv["sensors/raw"]) - np.array(
        [wall(m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec
              + (m.n_samples - 1) / m.sample_rate) for m in blocks])
    steady = time.monotonic() - t_steady
    total = {k: v - cpu0.get(k, 0.0) for k, v in cpu.items()}
    server = total.get("railvib_seedlink", float("nan"))
    graph = sum(v for k, v in total.items() if k != "railvib_seedlink")

    def pct(x):
        return (f"p50 {1e3 * np.median(x):6.1f} ms  p95 {1e3 * np.percentile(x, 95):6.1f} ms"
                f"  max {1e3 * x.max():6.1f} ms")
    print(f"load average {load[0]:.1f} at the start, {load_end[0]:.1f} at the end (2 cores)")
    abuse = f", {args.abuse} idle connections + 1 reader that never reads" if args.abuse else ""
    print(f"{n_rec} stations x 1 channel at {scn.sample_rate:g} Hz, {duration:g} s at "
          f"factor 1{abuse}")
    print(f"record latency at ObsPy's client ({len(rows)} records): {pct(lat)}")
    print(f"reference, sensors/raw blocks at a listener ({len(blocks)} blocks): {pct(blat)}")
    print(f"record fill time (samples/rate): {pct(fill)}; the server adds p95 "
          f"{1e3 * (np.percentile(lat, 95) - np.percentile(blat, 95)):.0f} ms to the graph")
    print(f"CPU over the {steady:.0f} s of streaming: railvib_seedlink {server:.2f} s, the "
          f"graph's {len(total) - 1} nodes {graph:.1f} s (server / graph = "
          f"{server / graph:.3f}); the server {server / steady * 100:.1f} % of a core, "
          f"resident memory {rss[0] if rss else float('nan'):.0f} MiB at the client's start, "
          f"{max(rss) if rss else float('nan'):.0f} MiB at most")
    # the well-behaved client: every packet, each station's numbers without a hole
    holes = 0
    for name in set(client.names):
        seq = [r[3] for r, n in zip(client.rows, client.names) if n == name]
        holes += int(np.sum(np.diff(seq) != 1))
    print(f"the client received {len(rows)} records ({len(rows) / duration:.1f} per s of "
          f"site time), {holes} hole(s) in the sequence numbers")
    return 0 if holes == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
