"""Benchmark of the installation across network hosts (railvib_hosts; root needed).

Usage::

    sudo python bench/bench_hosts.py [--quick] [--duration S]

Runs ``railvib_hosts`` on site_demo (one passenger train at 8 s; four station hosts, a
world host, a monitor host) at real-time factor 1, twice: with multicast discovery and with
``--no-multicast`` (``ROS_STATIC_PEERS``), each time with ``--kill S02@T --restart`` at
30 % of the run and ``--link-down S01@T+2`` at half of it. From each run's
``--summary-json`` it reports:

* **overhead** of each station's link: the bytes the station sent (counted at the bridge,
  IP and Ethernet headers included) per second while the site streams (from the site
  clock to the world's end: no start-up traffic) against its payload, channels × rate ×
  4 bytes (int32 counts) per second; the ratio;
* **latency** station → monitor of each ``sensors/raw`` block (receipt by the monitor's
  probe minus the DDS source timestamp; one machine, one clock), p50/p95 per station and
  over the stations not killed;
* **link-down**: when the monitor reported S01's outage, the blocks that came late
  (backfill) and the missing ones;
* **rejoin**: the time from the restart of S02's processes to the monitor's first block of
  the new process (its start-up, discovery and the first block of the site it makes); and
  the time the monitor took to report the kill on ``/diagnostics``.

Reference, timed in the same run just before: a plain UDP echo (Python sockets) of a
datagram of one block's size between two namespaces of the same kind of network (veth
into a bridge): half its round trip is the floor of one-way latency on this machine at its
present load; the latencies are also printed as ratios to it. The load average is printed.

``--quick``: 12 s and one run, with ``--no-multicast`` (the mode the other tests use
less), for a check that the script works.
"""

import argparse
import json
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

BIN = Path(sys.executable).parent
CONFIG = Path(__file__).resolve().parents[1] / "config"
SHORT = {"traffic.times": [8.0], "traffic.vehicles": ["passenger"],
         "traffic.speeds": [30.0], "traffic.wheel_flats": [0.0],
         "ground.table_max_distance": 100.0}
KILL_AT = 0.3     # of the run: the restarted station's start-up takes 10-30 s when loaded
LINK_AT, LINK_DOWN = 0.5, 2.0     # S01's path to the monitor cut at half the run, for 2 s

_ECHO = ("import socket, sys\n"
         "s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)\n"
         "s.bind((sys.argv[1], 9999))\n"
         "s.settimeout(30.0)\n"
         "for _ in range(int(sys.argv[2])):\n"
         "    data, addr = s.recvfrom(65536)\n"
         "    s.sendto(data, addr)\n")
_PING = ("import socket, sys, time, json\n"
         "s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)\n"
         "s.settimeout(5.0)\n"
         "out = []\n"
         "msg = bytes(int(sys.argv[3]))\n"
         "time.sleep(0.5)\n"
         "for _ in range(int(sys.argv[2])):\n"
         "    t0 = time.perf_counter()\n"
         "    s.sendto(msg, (sys.argv[1], 9999))\n"
         "    s.recvfrom(65536)\n"
         "    out.append((time.perf_counter() - t0) / 2)\n"
         "    time.sleep(0.1)\n"
         "print(json.dumps(out))\n")


def reference(n=100, size=600):
    """Half the round trip of a UDP echo between two namespaces (s): the latency floor."""
    from railvib_ros.nodes import _netns
    rid = _netns.new_run_id()
    plan = _netns.make_plan(rid, _netns.choose_subnet(rid), ["a", "b"])
    _netns.create(plan)
    try:
        b = plan.hosts["b"].address
        echo = subprocess.Popen(_netns.netns_command(plan, "b", [
            sys.executable, "-c", _ECHO, b, str(n)]))
        out = subprocess.run(_netns.netns_command(plan, "a", [
            sys.executable, "-c", _PING, b, str(n), str(size)]), capture_output=True,
            text=True, timeout=120, check=True).stdout
        echo.wait(30)
        return np.array(json.loads(out))
    finally:
        _netns.remove_plan(plan)


def run(site, duration, no_multicast, tmp):
    """Run railvib_hosts once; return its summary (dict) and its wall time (s)."""
    summary = Path(tmp) / f"summary_{int(no_multicast)}.json"
    kill_t = round(KILL_AT * duration, 1)
    cmd = [str(BIN / "railvib_hosts"), "--params-file", str(site), "--duration",
           str(duration), "--real-time-factor", "1", "--kill", f"S02@{kill_t}", "--restart",
           "--link-down", f"S01@{round(LINK_AT * duration, 1)}+{LINK_DOWN:g}",
           "--summary-json", str(summary)]
    if no_multicast:
        cmd.append("--no-multicast")
    t0 = time.monotonic()
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=duration + 600)
    if proc.returncode != 0:
        print(proc.stdout[-4000:] + proc.stderr[-2000:])
        raise SystemExit(f"railvib_hosts status {proc.returncode}")
    return json.loads(summary.read_text()), time.monotonic() - t0


def report(s, duration, payload, ref50):
    """Print one run's figures."""
    print(f"  multicast {'on' if s['multicast'] else 'off (ROS_STATIC_PEERS)'}:")
    lat_all = []
    for st, pay in payload.items():
        h, lat = s["hosts"][st], [b[4] for b in s["raw"].get(st, [])]
        rate = h["streaming_sent_bytes"] / h["streaming_seconds"]
        print(f"    {st}: link {rate / 1e3:7.1f} kB/s sent, payload {pay / 1e3:5.1f} kB/s, "
              f"overhead x{rate / pay:5.2f}; latency p50 {np.percentile(lat, 50) * 1e3:5.1f} "
              f"ms, p95 {np.percentile(lat, 95) * 1e3:5.1f} ms ({len(lat)} blocks)")
        if st != "S02":
            lat_all += lat
    p50, p95 = np.percentile(lat_all, 50), np.percentile(lat_all, 95)
    print(f"    stations not killed: latency p50 {p50 * 1e3:.1f} ms (x{p50 / ref50:.0f} the "
          f"reference), p95 {p95 * 1e3:.1f} ms")
    kill = next(f for f in s["faults"] if f["kind"] == "kill")
    rep, back = kill["report_s"], kill["rejoin_s"]
    print(f"    kill of S02: reported on /diagnostics after "
          f"{'-' if rep is None else f'{rep:.2f} s'}; restarted, first block at the monitor "
          f"{'never' if back is None else f'{back:.2f} s'} after the restart")
    down = next(f for f in s["faults"] if f["kind"] == "link-down")
    print(f"    link-down of S01 ({down['duration']:g} s): reported after "
          f"{'-' if down['report_s'] is None else '%.2f s' % down['report_s']}; "
          f"{down['late_blocks']} blocks late (up to {down['late_max_s']:.2f} s), "
          f"{down['missing_blocks']} missing; {down['received_blocks']} of the station's "
          f"{down['station_blocks']} blocks received")
    an = s["counters"].get("analyser", {})
    gaps = s["counters"].get("instruments_S02", {}).get("world_gaps", 0)
    print(f"    analyser: {an.get('blocks_lost', 0)} blocks lost (S02's absence: its "
          f"restarted recorder counted {gaps} world gap(s)), "
          f"{an.get('events_incomplete', 0)} of {an.get('events', 0)} events incomplete")
    return p50, p95, back


def main(argv=None):
    """Run the benchmark; return 0 (1 if a run lost samples of a station not killed)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--duration", type=float, default=40.0)
    opts = ap.parse_args(argv)
    if os.geteuid() != 0:
        print("bench_hosts: needs root (network namespaces)", file=sys.stderr)
        return 2
    from railvib_ros.config import load_scenario
    from railvib_ros.site.world import site_channels
    duration = 12.0 if opts.quick else opts.duration
    scn = load_scenario(CONFIG / "site_demo.yaml", SHORT)
    payload = {}
    for ch in site_channels(scn):
        payload[ch.station] = payload.get(ch.station, 0) + ch.digitiser.sample_rate * 4
    print(f"load average {os.getloadavg()} ({os.cpu_count()} cores), host {socket.gethostname()}")
    ref = reference()
    ref50 = float(np.percentile(ref, 50))
    print(f"reference: UDP echo between two namespaces, one way p50 {ref50 * 1e3:.3f} ms, "
          f"p95 {np.percentile(ref, 95) * 1e3:.3f} ms ({ref.size} datagrams)")
    print(f"site_demo, {len(payload)} stations, {duration:g} s at factor 1, kill S02 at "
          f"{KILL_AT * duration:g} s and restart:")
    ok = True
    with tempfile.TemporaryDirectory() as tmp:
        site = Path(tmp) / "site.yaml"
        site.write_text(scn.to_yaml())
        for no_mc in ((True,) if opts.quick else (False, True)):
            s, wall = run(site, duration, no_mc, tmp)
            report(s, duration, payload, ref50)
            print(f"    ({wall:.0f} s wall, start-up included)")
            full = round(1000.0 * duration)
            ok &= all(s["stations"][st]["valid_samples"] == full for st in payload
                      if st != "S02")
    print(f"load average {os.getloadavg()} after")
    print("every sample of the stations not killed delivered" if ok else "FAILED")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
