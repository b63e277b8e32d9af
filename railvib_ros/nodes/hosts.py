"""railvib_hosts: the site installation across network hosts (Linux network namespaces).

Usage::

    railvib_hosts --params-file CONFIG --duration S [--real-time-factor F] [--record DIR]
                  [--no-multicast] [--subnet CIDR] [--link-down ST@T+D ...]
                  [--mtu ST=BYTES ...] [--kill ST@T ...] [--restart] [--summary-json FILE]

Builds a test network (:mod:`railvib_ros.nodes._netns`: one bridge, one veth link per host, a
/24 of 198.18.0.0/15 that nothing uses, names with this run's id) and runs the site's graph
across it, each host's processes started with ``ip netns exec``:

* ``world``: ``vehicle_track`` and ``ground_propagation`` (the physics, ``site/clock``);
* one host per station (``site.stations``): its ``instruments_<STATION>``;
* ``monitor``: the ``analyser`` (input: sensors), a probe (:mod:`._hosts_probe`: what
  arrives there, for the summary) and with ``--record DIR`` ``railvib_record --mseed DIR``
  (``DIR/data.mseed``, ``DIR/stations.xml``, the bag ``DIR/bag``).

DDS runs over UDPv4 only (``FASTDDS_BUILTIN_TRANSPORTS=UDPv4``): the namespaces share
``/dev/shm``, and Fast DDS's shared-memory transport would otherwise carry the data of
participants it takes for the same machine past the links. Discovery is Fast DDS's
multicast; ``--no-multicast`` turns multicast off on the bridge and the links, and every
process gets ``ROS_STATIC_PEERS`` (every other host's address). Each host's loopback is up.

Faults (site time, s; need a real-time factor > 0): ``--link-down S01@20+2`` cuts station
S01's path to the monitor for 2 s from site time 20 s, both ways (:func:`._netns.set_link`:
its sensor input, the world's blocks, still comes: the recorder keeps recording, and its
``sensors/raw`` writer's history, 1000 blocks deep, is the device's buffer: DDS resends
what the monitor did not acknowledge when the path returns); ``--mtu S01=576`` sets the
MTU of the station's path (its link, and every host's route to it: the kernel fragments
DDS's datagrams); ``--kill S02@30`` SIGKILLs every process of the station's host, and
``--restart`` starts them again at once (the time until the monitor's first block of the
new process is the rejoin time). The summary has one line per fault: when the monitor's
``analyser: health`` on ``/diagnostics`` first named the station, the blocks delivered
late (backfill) and those missing (holes in the sequence, as the analyser counts them).

The run ends when the world and every (living) station have finished, plus 3 s for the
monitor. Then it prints one summary line per host (blocks sent and received, bytes and
packets on its link as counted at the bridge: ``/sys/class/net/<link>/statistics``) and
removes every process, namespace, link and its state file; also on SIGINT/SIGTERM/SIGHUP
and when any part crashed. A run killed outright (SIGKILL) leaves its network: the next run
removes it (owner dead) and says so. Exit status: 0 clean, 1 a part failed, 2 bad input
(one line, nothing created) or not root.
"""

import json
import math
import os
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from railvib_ros.nodes import _netns
from railvib_ros.cli._args import ArgumentParser, fail

PROG = "railvib_hosts"
_GRACE = 3.0          # s after the world and the stations finished, for the monitor
_STOP_GRACE = 10.0    # s for the processes to end after SIGINT, then SIGKILL
_STATION_WAIT = 30.0  # s a station may take to finish after the world did
_RESTARTED_WAIT = 5.0  # s for a restarted one (it may have missed the world's last block)
_T0 = time.monotonic()


def _say(text):
    print(f"[{PROG}] +{time.monotonic() - _T0:.2f} s: {text}", flush=True)


def parse_args(argv):
    """Parse the options (errors: one line, status 2)."""
    p = ArgumentParser(prog=PROG, description="Run the site's graph across network "
                       "namespaces: a world host, one host per station, a monitor host.")
    p.add_argument("--params-file", required=True,
                   help="ROS parameters YAML of a site scenario, or a built-in name")
    p.add_argument("--duration", type=float, required=True,
                   help="seconds of site time (site.duration)")
    p.add_argument("--real-time-factor", type=float, default=None,
                   help="1.0 = wall-clock pace (default: stream.real_time_factor)")
    p.add_argument("--record", default=None, metavar="DIR",
                   help="also run railvib_record --mseed DIR on the monitor host")
    p.add_argument("--no-multicast", action="store_true",
                   help="multicast off on the bridge; discovery by ROS_STATIC_PEERS")
    p.add_argument("--subnet", default=None, metavar="CIDR",
                   help="the test network's IPv4 subnet (default: a free /24 of "
                        f"{_netns.POOL})")
    p.add_argument("--link-down", action="append", default=[], metavar="ST@T+D",
                   help="station ST's link down for D s from site time T s")
    p.add_argument("--mtu", action="append", default=[], metavar="ST=BYTES",
                   help="MTU of station ST's link")
    p.add_argument("--kill", action="append", default=[], metavar="ST@T",
                   help="SIGKILL every process of station ST's host at site time T s")
    p.add_argument("--restart", action="store_true",
                   help="start a killed station's processes again at once")
    p.add_argument("--summary-json", default=None, metavar="FILE",
                   help="also write the summary (hosts, links, faults, latencies) as JSON")
    opts = p.parse_args(argv)
    if not (math.isfinite(opts.duration) and opts.duration > 0):
        p.error(f"--duration {opts.duration}: must be a finite number of seconds > 0")
    f = opts.real_time_factor
    if f is not None and not (math.isfinite(f) and f >= 0):
        p.error(f"--real-time-factor {f}: must be >= 0")
    return p, opts


_NUM = r"([0-9]+(?:\.[0-9]*)?(?:[eE][+-]?[0-9]+)?)"


def parse_faults(opts, stations):
    """Return ``(faults, error)``: the faults as dicts, or the one-line error text."""
    out = []
    dur = opts.duration

    def station(opt, text, st):
        if st not in stations:
            raise ValueError(f"{opt} {text}: unknown station {st!r}; the site's stations "
                             f"are {', '.join(stations)}")
        return st

    def at(opt, text, t, end=None):
        t = float(t)
        if not 0 <= t < dur or (end is not None and end > dur):
            raise ValueError(f"{opt} {text}: site time {t:g}"
                             + (f"..{end:g}" if end is not None else "")
                             + f" s is outside the run [0, {dur:g}) s")
        return t

    try:
        for text in opts.link_down:
            m = re.fullmatch(r"(\w+)@" + _NUM + r"\+" + _NUM, text)
            if not m:
                raise ValueError(f"--link-down {text}: expected STATION@START+SECONDS, "
                                 "e.g. S01@20+2")
            d = float(m.group(3))
            if not d > 0:
                raise ValueError(f"--link-down {text}: the outage must be > 0 s")
            out.append({"kind": "link-down",
                        "host": station("--link-down", text, m.group(1)),
                        "t": at("--link-down", text, m.group(2), float(m.group(2)) + d),
                        "duration": d})
        for text in opts.mtu:
            m = re.fullmatch(r"(\w+)=([0-9]+)", text)
            if not m:
                raise ValueError(f"--mtu {text}: expected STATION=BYTES, e.g. S01=576")
            mtu = int(m.group(2))
            if not _netns.IPV4_MIN_MTU <= mtu <= _netns.MAX_MTU:
                raise ValueError(f"--mtu {text}: {mtu} bytes; must be in "
                                 f"[{_netns.IPV4_MIN_MTU}, {_netns.MAX_MTU}] (IPv4's "
                                 "minimum is 68)")
            out.append({"kind": "mtu", "host": station("--mtu", text, m.group(1)),
                        "mtu": mtu})
        for text in opts.kill:
            m = re.fullmatch(r"(\w+)@" + _NUM, text)
            if not m:
                raise ValueError(f"--kill {text}: expected STATION@TIME, e.g. S02@30")
            out.append({"kind": "kill", "host": station("--kill", text, m.group(1)),
                        "t": at("--kill", text, m.group(2))})
    except ValueError as exc:
        return None, str(exc)
    if opts.restart and not opts.kill:
        return None, "--restart: restarts a station killed by --kill; no --kill given"
    return out, None


class _Proc:
    """One process of a host (started with ``ip netns exec``)."""

    def __init__(self, host, name, argv, env, plan, stdout=None):
        self.host, self.name, self.argv, self.env = host, name, argv, env
        self.plan, self.stdout = plan, stdout
        self.proc = None
        self.killed = False        # by a --kill fault: not a failure
        self.starts = 0
        self.start()

    def start(self):
        from railvib_ros.nodes.launch import _child_setup
        self.proc = subprocess.Popen(_netns.netns_command(self.plan, self.host, self.argv),
                                     env=self.env, preexec_fn=_child_setup,
                                     stdout=self.stdout, text=True)
        self.killed = False
        self.starts += 1
        _say(f"started {self.name} on host {self.host} (pid {self.proc.pid})")

    def poll(self):
        return self.proc.poll()


class _Probe:
    """Reads the monitor probe's JSON lines (see :mod:`._hosts_probe`)."""

    def __init__(self):
        self.clock = None           # wall time (s) of site time 0
        self.counters = {}          # node → last counters
        self.raw = {}               # station → [(seq, first, n, valid, lat, t)]
        self.health = []            # (t, level, text)
        self.ready = None

    def read(self, stream):
        for line in stream:
            try:
                d = json.loads(line)
            except ValueError:
                continue
            if "clock" in d:
                self.clock = d["clock"] / 1e9
            elif "counters" in d:
                self.counters[d["counters"]] = d["data"]
            elif "raw" in d:
                self.raw.setdefault(d["raw"], []).append(
                    (d["seq"], d["first"], d["n"], d["valid"], d["lat"], d["t"]))
            elif "health" in d:
                self.health.append((d["t"], d["level"], d["health"]))
            elif "ready" in d:
                self.ready = d["ready"]


class _Stop:
    def __init__(self):
        self.signum = None

    def __call__(self, signum, frame):
        self.signum = signum


def _mb(n):
    return f"{n / 1e6:.2f} MB"


def main(argv=None):
    """Console script ``railvib_hosts``; returns the exit status."""
    argv = sys.argv[1:] if argv is None else list(argv)
    p, opts = parse_args(argv)
    from railvib_ros.config import ConfigError, load_scenario
    from railvib_ros.nodes.launch import site_stations
    over = {"site.duration": float(opts.duration), "stream.passes": 0}
    if opts.real_time_factor is not None:
        over["stream.real_time_factor"] = float(opts.real_time_factor)
    try:
        scn = load_scenario(opts.params_file, over)
    except ConfigError as exc:
        return fail(PROG, f"configuration error: {exc}")
    if not scn.is_site:
        return fail(PROG, f"--params-file {opts.params_file}: scenario {scn.name} is not a "
                    "site (no traffic.times or traffic.mean_headway; e.g. site_demo)")
    stations = list(site_stations(scn))
    faults, err = parse_faults(opts, stations)
    if err:
        return fail(PROG, err)
    factor = float(scn.stream.real_time_factor)
    if any("t" in f for f in faults) and not factor > 0:
        return fail(PROG, f"--real-time-factor {factor:g}: timed faults (--link-down, "
                    "--kill) need a factor > 0 (site time = wall time x factor)")
    if opts.record:
        from railvib_ros.cli._args import out_dir_error
        text = out_dir_error("--record", opts.record)
        if text:
            return fail(PROG, text)
    if not _netns.is_root():
        return fail(PROG, "needs root (CAP_NET_ADMIN) to create network namespaces, "
                    "links and a bridge: run it as root (sudo)")
    import shutil
    for tool in ("ip", "bridge"):
        if shutil.which(tool) is None:
            return fail(PROG, f"needs iproute2's {tool} on PATH")
    hosts = ["world", *stations, "monitor"]
    if opts.subnet:
        import ipaddress
        try:
            net = ipaddress.ip_network(opts.subnet)
            if net.version != 4 or net.num_addresses - 2 < len(hosts):
                raise ValueError
        except ValueError:
            return fail(PROG, f"--subnet {opts.subnet}: must be an IPv4 network with room "
                        f"for {len(hosts)} hosts (e.g. 198.18.5.0/24)")
        used = _netns.subnet_in_use(net)
        if used:
            return fail(PROG, f"--subnet {opts.subnet}: in use (overlaps {used})")
    # from here on a signal is a clean stop (before it, nothing to clean: the default)
    stop = _Stop()
    for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(s, stop)
    gone = _netns.clean_stale()
    if gone:
        _say(f"removed what an earlier run left behind (its owner is dead): "
             f"{', '.join(gone)}")
    run_id = _netns.new_run_id()
    plan = _netns.make_plan(run_id, opts.subnet or _netns.choose_subnet(run_id), hosts,
                            multicast=not opts.no_multicast)
    tmp = tempfile.TemporaryDirectory(prefix=f"railvib_hosts_{run_id}_")
    procs = []
    code = 1
    try:
        try:
            _netns.create(plan)
        except _netns.NetnsError as exc:
            _say(f"could not build the network: {exc}")
            return 1
        _say(f"run {run_id}: bridge {plan.bridge}, subnet {plan.subnet}, multicast "
             f"{'on' if plan.multicast else 'off (ROS_STATIC_PEERS)'}; hosts "
             + ", ".join(f"{h.name} {h.address}" for h in plan.hosts.values()))
        code = _run(plan, scn, opts, faults, stations, tmp.name, procs, stop)
    finally:
        _stop_all(procs)
        left = _netns.remove_plan(plan)
        _say(f"removed {len(left)} namespaces and links of run {run_id}")
        tmp.cleanup()
    return code


def _env(plan, host):
    env = dict(os.environ)
    env.setdefault("PYTHONUNBUFFERED", "1")
    env["RAILVIB_LAUNCHER_PID"] = str(os.getpid())
    # UDP only: shared memory (one /dev/shm for every namespace) would bypass the links
    env["FASTDDS_BUILTIN_TRANSPORTS"] = "UDPv4"
    env.pop("ROS_LOCALHOST_ONLY", None)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SUBNET"
    if plan.multicast:
        env.pop("ROS_STATIC_PEERS", None)
    else:
        env["ROS_STATIC_PEERS"] = ";".join(plan.addresses(but=host))
    return env


def _run(plan, scn, opts, faults, stations, tmpdir, procs, stop):
    from railvib_ros.nodes.launch import _graph_key, _node_command
    _say(_graph_key(tmpdir))
    params = Path(tmpdir) / "params.yaml"
    params.write_text(scn.to_yaml(), encoding="utf-8")
    ros = ["--ros-args", "--params-file", str(params)]
    for f in faults:
        if f["kind"] == "mtu":
            _netns.set_mtu(plan, f["host"], f["mtu"])
            _say(f"host {f['host']}: link MTU {f['mtu']} bytes")
    stats0 = _all_stats(plan)
    probe = _Probe()
    node_names = ["vehicle_track", "ground_propagation", "analyser",
                  *(f"instruments_{s}" for s in stations)]
    # the monitor first: it sees the stations' first blocks
    pr = _Proc("monitor", "probe", [sys.executable, "-c",
                                    "import sys\nsys.path[:] = [p for p in sys.path if p "
                                    "not in ('', '.')]\nfrom railvib_ros.nodes._hosts_probe "
                                    "import main\nsys.exit(main())", *node_names],
               _env(plan, "monitor"), plan, stdout=subprocess.PIPE)
    procs.append(pr)
    reader = threading.Thread(target=probe.read, args=(pr.proc.stdout,), daemon=True)
    reader.start()
    procs.append(_Proc("monitor", "analyser", [*_node_command("analyser"), *ros],
                       _env(plan, "monitor"), plan))
    if opts.record:
        rec = Path(opts.record)
        procs.append(_Proc("monitor", "railvib_record",
                           [*_node_command("record"), "-o", str(rec / "bag"), "--mseed",
                            str(rec), "--topics", "sensors/raw", "sensors/info",
                            "octave_bands", "/diagnostics"],
                           _env(plan, "monitor"), plan))
    for s in stations:
        procs.append(_Proc(s, f"instruments_{s}",
                           [*_node_command("instruments"), *ros, "-p", f"station:={s}"],
                           _env(plan, s), plan))
    for n in ("vehicle_track", "ground_propagation"):
        procs.append(_Proc("world", n, [*_node_command(n), *ros], _env(plan, "world"), plan))
    marks = {}
    code, events = _supervise(plan, procs, probe, faults, opts, stop, float(
        scn.stream.real_time_factor), marks)
    code = max(code, _stop_all(procs))
    reader.join(5.0)
    stats1 = _all_stats(plan)
    summary = _summary(plan, scn, stations, probe, stats0, stats1, events, procs, marks)
    for line in summary["lines"]:
        print(line, flush=True)
    if opts.summary_json:
        Path(opts.summary_json).write_text(json.dumps(
            {k: v for k, v in summary.items() if k != "lines"}, indent=1), encoding="utf-8")
    return code


def _supervise(plan, procs, probe, faults, opts, stop, factor, marks):
    """Run until the site is over, a stop or a failure; return ``(code, events)``.

    ``marks`` gets ``start`` and ``end``: (wall time, every link's counters) at the site
    clock's first sight and when the world finished: the streaming part of the run.
    """
    pending = sorted((f for f in faults if "t" in f), key=lambda f: f["t"])
    restores = []              # (wall time, fault): links to bring up again
    events = []                # what was done, with wall times
    t_done = t_world = None
    while True:
        time.sleep(0.05)
        now = time.time()
        if stop.signum is not None:
            _say(f"{signal.Signals(stop.signum).name}: stopping")
            return 0, events
        if probe.clock is not None and "start" not in marks:
            marks["start"] = (now, _all_stats(plan))
        if probe.clock is not None and factor > 0:
            site_t = (now - probe.clock) * factor
            while pending and pending[0]["t"] <= site_t:
                f = pending.pop(0)
                events.append({**f, "wall": now, "site_t": site_t})
                if f["kind"] == "link-down":
                    _netns.set_link(plan, f["host"], False)
                    restores.append((probe.clock + (f["t"] + f["duration"]) / factor, f))
                    _say(f"host {f['host']}: link to the monitor down at site time "
                         f"{site_t:.2f} s for {f['duration']:g} s")
                elif f["kind"] == "kill":
                    for p in procs:
                        if p.host == f["host"]:
                            p.killed = True
                    pids = _netns.kill_all_in(plan.hosts[f["host"]].netns, signal.SIGKILL)
                    _say(f"host {f['host']}: SIGKILL to its processes {pids} at site time "
                         f"{site_t:.2f} s")
                    if opts.restart:
                        for p in procs:
                            if p.host == f["host"]:
                                p.proc.wait()
                                p.start()
                        events.append({"kind": "restart", "host": f["host"],
                                       "wall": time.time()})
            for item in [r for r in restores if r[0] <= now]:
                restores.remove(item)
                _netns.set_link(plan, item[1]["host"], True)
                events.append({"kind": "link-up", "host": item[1]["host"], "wall": now,
                               "site_t": site_t})
                _say(f"host {item[1]['host']}: link to the monitor up at site time "
                     f"{site_t:.2f} s")
        for p in procs:
            rc = p.poll()
            if rc is None or p.killed:
                continue
            if rc == 0 and (p.host != "monitor"):
                continue           # the world ends with the site, a station after it
            why = f"exited with status {rc}" if rc >= 0 else \
                f"was killed by {signal.Signals(-rc).name}"
            _say(f"{p.name} on host {p.host} {why}: stopping every host")
            return 1, events
        if t_world is None and all(p.poll() == 0 for p in procs if p.host == "world"):
            t_world = time.monotonic()
            marks["end"] = (time.time(), _all_stats(plan))
        late = [p for p in procs if p.host not in ("world", "monitor") and p.poll() is None]
        if t_world is not None and late and time.monotonic() - t_world > _STATION_WAIT:
            _say(f"{', '.join(p.name for p in late)} not finished {_STATION_WAIT:g} s after "
                 "the world: stopping every host")
            # a restarted station that came back after the world's last block waits for
            # blocks that will not come: not a failure (its fault line says it never rejoined)
            return (0 if all(p.starts > 1 for p in late) else 1), events
        if t_world is not None and late and all(p.starts > 1 for p in late) and \
                time.monotonic() - t_world > _RESTARTED_WAIT:
            _say(f"{', '.join(p.name for p in late)} (restarted) not finished "
                 f"{_RESTARTED_WAIT:g} s after the world: it came back too late; stopping")
            return 0, events
        if t_done is None and all(p.poll() == 0 or p.killed for p in procs
                                  if p.host != "monitor"):
            t_done = time.monotonic()
            _say(f"the site is over (the world and every station finished): stopping in "
                 f"{_GRACE:g} s")
        if t_done is not None and time.monotonic() - t_done > _GRACE and not restores:
            return 0, events


def _stop_all(procs):
    """SIGINT every running process (repeated), SIGKILL what is left; 1 if one failed."""
    deadline = time.monotonic() + _STOP_GRACE
    while time.monotonic() < deadline:
        running = [p for p in procs if p.poll() is None]
        if not running:
            break
        for p in running:
            try:
                p.proc.send_signal(signal.SIGINT)
            except ProcessLookupError:
                pass
        t_next = time.monotonic() + 0.5
        while time.monotonic() < t_next and any(p.poll() is None for p in running):
            time.sleep(0.01)
    code = 0
    for p in procs:
        if p.poll() is None:
            _say(f"{p.name} on host {p.host} did not stop in {_STOP_GRACE:g} s: killed")
            p.proc.kill()
            p.proc.wait()
            code = 1
        elif p.proc.returncode != 0 and not p.killed:
            _say(f"{p.name} on host {p.host} ended with status {p.proc.returncode}")
            code = 1
    return code


def _percentile(values, q):
    import numpy as np
    return float(np.percentile(values, q)) if len(values) else float("nan")


def _all_stats(plan):
    return {h.name: _netns.link_stats(h.link) for h in plan.hosts.values()}


def _summary(plan, scn, stations, probe, stats0, stats1, events, procs, marks):
    """Return the summary: per host blocks and link bytes, latency, faults; its lines."""
    lines, hosts = [], {}
    streaming = "start" in marks and "end" in marks
    t_stream = marks["end"][0] - marks["start"][0] if streaming else 0.0
    c = probe.counters
    fs = float(scn.sample_rate)
    for h in plan.hosts.values():
        a, b = stats0[h.name], stats1[h.name]
        # the bridge's end: what it receives, the host sent
        link = {"sent_bytes": b["rx_bytes"] - a["rx_bytes"],
                "received_bytes": b["tx_bytes"] - a["tx_bytes"],
                "sent_packets": b["rx_packets"] - a["rx_packets"],
                "received_packets": b["tx_packets"] - a["tx_packets"]}
        if h.name == "world":
            sent = c.get("ground_propagation", {}).get("blocks_out", 0)
            received = c.get("ground_propagation", {}).get("blocks_in", 0)
            what = "geophones/velocity blocks"
        elif h.name == "monitor":
            sent = 0
            received = sum(len(v) for v in probe.raw.values())
            what = "sensors/raw blocks"
        else:
            cc = c.get(f"instruments_{h.name}", {})
            sent, received = cc.get("blocks_published", 0), cc.get("blocks_in", 0)
            what = "blocks (sensors/raw sent, world blocks received)"
        if streaming:
            # while the site streams (site clock to the world's end): no start-up traffic
            a, b = marks["start"][1][h.name], marks["end"][1][h.name]
            link["streaming_seconds"] = t_stream
            link["streaming_sent_bytes"] = b["rx_bytes"] - a["rx_bytes"]
            link["streaming_received_bytes"] = b["tx_bytes"] - a["tx_bytes"]
        hosts[h.name] = {"address": h.address, "netns": h.netns, "link": h.link,
                         "blocks_sent": sent, "blocks_received": received, **link}
        lines.append(f"host {h.name} ({h.address}): {what}: sent {sent}, received "
                     f"{received}; link: sent {_mb(link['sent_bytes'])} "
                     f"({link['sent_packets']} packets), received "
                     f"{_mb(link['received_bytes'])} ({link['received_packets']} packets)"
                     + (f"; while streaming {link['streaming_sent_bytes'] / t_stream / 1e3:.1f}"
                        f" kB/s sent, {link['streaming_received_bytes'] / t_stream / 1e3:.1f}"
                        " kB/s received" if streaming and t_stream > 0 else ""))
    lat = {}
    for st in stations:
        blocks = probe.raw.get(st, [])
        v = [b[4] for b in blocks]
        lat[st] = {"blocks": len(blocks), "samples": sum(b[2] for b in blocks),
                   "valid_samples": sum(b[3] for b in blocks),
                   "latency_p50": _percentile(v, 50), "latency_p95": _percentile(v, 95),
                   "latency_max": max(v) if v else float("nan")}
        lines.append(f"station {st} -> monitor: {len(blocks)} blocks "
                     f"({lat[st]['samples'] / fs:.1f} s of samples), latency p50 "
                     f"{lat[st]['latency_p50'] * 1e3:.1f} ms, p95 "
                     f"{lat[st]['latency_p95'] * 1e3:.1f} ms")
    faults = _fault_report(events, probe, c, fs)
    for f in faults:
        lines.append(f["line"])
    return {"run_id": plan.run_id, "subnet": plan.subnet, "multicast": plan.multicast,
            "faults": faults,
            "hosts": hosts, "stations": lat, "events": events,
            "health": probe.health, "counters": c,
            "raw": {k: v for k, v in probe.raw.items()},
            "restarts": {p.name: p.starts - 1 for p in procs if p.starts > 1},
            "lines": lines}


_LATE = 0.5     # s: a block that took longer from its station to the monitor came late


def _first_health(probe, station, after):
    """Wall time of the first health status after ``after`` naming ``station`` (or None)."""
    for t, level, text in probe.health:
        if t >= after and level > 0 and f"station {station}:" in text:
            return t
    return None


def _fault_report(events, probe, counters, fs):
    """Each timed fault with what the monitor saw of it (see docs/hosts.md)."""
    out = []
    for e in events:
        st = e["host"]
        blocks = probe.raw.get(st, [])
        seen = _first_health(probe, st, e["wall"])
        report = None if seen is None else seen - e["wall"]
        said = "not reported" if report is None else f"reported {report:.2f} s after"
        if e["kind"] == "link-down":
            up = next((x["wall"] for x in events if x["kind"] == "link-up" and
                       x["host"] == st and x["wall"] >= e["wall"]), None)
            late = [b for b in blocks if b[4] > _LATE and b[5] >= e["wall"]]
            seqs = sorted({b[0] for b in blocks})
            missing = (seqs[-1] + 1 - len(seqs)) if seqs else 0
            cc = counters.get(f"instruments_{st}", {})
            recorded = sum(b[2] for b in blocks) + missing * (blocks[0][2] if blocks else 0)
            an = counters.get("analyser", {})
            out.append({
                "kind": "link-down", "host": st, "site_t": e["site_t"],
                "analyser_blocks_lost": an.get("blocks_lost", 0),
                "analyser_events_incomplete": an.get("events_incomplete", 0),
                "duration": e["duration"], "report_s": report,
                "late_blocks": len(late), "late_max_s": max((b[4] for b in late),
                                                            default=0.0),
                "backfill_s": (max(b[5] for b in late) - up) if late and up else None,
                "missing_blocks": missing, "received_samples": sum(b[2] for b in blocks),
                "station_blocks": cc.get("blocks_published", 0),
                "received_blocks": len(seqs), "recorded_samples": recorded,
                "line": f"fault link-down {st} at site time {e['site_t']:.2f} s for "
                        f"{e['duration']:g} s: {said} (analyser: health); "
                        f"{len(late)} blocks delivered late (backfill, up to "
                        f"{max((b[4] for b in late), default=0.0):.2f} s late), "
                        f"{missing} missing; monitor received {len(seqs)} of the "
                        f"{cc.get('blocks_published', 0)} blocks the station published "
                        f"(analyser, every station: {an.get('blocks_lost', 0)} blocks lost, "
                        f"{an.get('events_incomplete', 0)} events incomplete)"})
        elif e["kind"] == "kill":
            restart = next((x["wall"] for x in events if x["kind"] == "restart" and
                            x["host"] == st and x["wall"] >= e["wall"]), None)
            back = None
            if restart is not None:
                back = next((b[5] - restart for b in blocks if b[5] > restart and
                             b[5] - b[4] > restart), None)
            seqs = sorted({b[0] for b in blocks})
            missing = (seqs[-1] + 1 - len(seqs)) if seqs else 0
            out.append({
                "kind": "kill", "host": st, "site_t": e["site_t"], "report_s": report,
                "restarted": restart is not None, "rejoin_s": back,
                "missing_blocks": missing,
                "line": f"fault kill {st} at site time {e['site_t']:.2f} s: {said} "
                        "(analyser: health)" + (
                            "" if restart is None else "; restarted, its first block at "
                            "the monitor " + ("never" if back is None else
                                              f"{back:.2f} s after the restart")
                            + f"; {missing} blocks missing (its absence)")})
    return out


if __name__ == "__main__":
    sys.exit(main())
