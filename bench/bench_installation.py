"""Benchmark of the site installation live: every sample delivered, latency, CPU per node.

Usage::

    python bench/bench_installation.py [--quick] [--duration S] [--domain-id D]

Runs ``railvib_launch --params-file site_demo --duration S`` as a user would (the world:
vehicle_track and ground_propagation; one ``instruments_<STATION>`` process per station;
the analyser on the sensors) at real-time factor 1.0, listens beside the analyser (an
rclpy node of the graph in this process, with the launch's key) and reports:

* **delivery**: per station and channel the samples received on ``sensors/raw`` (valid
  flags) against the expected ``digitiser.sample_rate`` × duration, the sequence numbers
  and first samples without gap or repeat, and the counts equal, sample for sample, to
  those of :func:`railvib_ros.site.world.run_site` of the same scenario (offline);
* **latency** of each block: its receipt here minus the wall-clock time of its last
  sample (the site clock: stamp + (n − 1)/fs, mapped to wall time by ``site/clock``'s
  ``time_ref``), p50/p95/max; target p95 ≤ 200 ms;
* **CPU**: every process of the launch (its tree in ``/proc``: the launcher, each node,
  ground_propagation's train worker) sampled every second; per node and in total, in
  cores (CPU s / wall s) over the site's streaming (from ``site/clock`` to the last
  block), and the whole run's total CPU with the start-up (``getrusage`` of the
  children); target ≤ 1.5 cores on average while streaming;
* **the live analyser**: its events per station (``octave_bands``, sensors input) against
  the trains of the offline truth (every train once, no false event) and its
  instrument-corrected band levels against those of the ground truth (``run_site``'s
  ``truth``, the same record samples, rectangular) over the one-third octave bands
  8-100 Hz, raw (GT) and limited to the correction's pass band (as in
  ``bench_analyser_sensors.py``: the geophone does not record the motion below 0.5 Hz,
  which leaks into a quiet train's 8 Hz band through the rectangular window); target
  ≤ 0.5 dB against the latter.

Reference, timed in the same run just before: a bare rclpy publisher process sending
SensorRaw blocks of one station's size at the block period (published when their last
sample is due), received by the same listener: the DDS, Python and scheduling floor of
latency on this machine at its present load, and its CPU (cores) as the floor of one
process of the graph. Latencies and CPU are also printed as ratios to it. The load
average (``uptime``) is printed before and after.

``--quick`` (CI): 30 s, one train at 15 s, reference 5 s; correctness checks (delivery,
offline equality, detection) only, no timing target. Exits 1 if a check fails (with the
timing targets unless ``--quick``).
"""

import argparse
import os
import resource
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

BIN = Path(sys.executable).parent
_REF_TOPIC = "bench/reference_raw"
QUICK = {"traffic.times": [15.0], "traffic.vehicles": ["passenger"],
         "traffic.speeds": [25.0], "traffic.wheel_flats": [0.0],
         "ground.table_max_distance": 100.0}         # one single car: the default reach
_TICK = os.sysconf("SC_CLK_TCK")


# ---------------------------------------------------------------------- reference
def _reference_publisher(n_ch, block, fs, seconds):
    """Publish SensorRaw blocks of ``n_ch`` channels every ``block``/``fs`` s (reference)."""
    import array
    import rclpy
    from railvib_ros.msg import SensorRaw
    from railvib_ros.nodes._ros import QOS, Node, stamp
    rclpy.init()
    node = Node("bench_reference_publisher")
    pub = node.create_publisher(SensorRaw, _REF_TOPIC, QOS["sensors/raw"])
    t_end = time.monotonic() + 30.0      # discovery: the listener must be matched
    while pub.get_subscription_count() == 0 and time.monotonic() < t_end:
        time.sleep(0.05)
    time.sleep(0.5)
    period = block / fs
    counts = array.array("i", bytes(4 * block * n_ch))
    flags = array.array("B", bytes(block * n_ch))
    cpu0, t0 = time.process_time(), time.time()
    for k in range(int(seconds / period)):
        due = t0 + (k + 1) * period      # the wall-clock time of the block's last sample
        time.sleep(max(0.0, due - time.time()))
        msg = SensorRaw()
        msg.header.stamp = stamp(due - (block - 1) / fs)
        msg.sequence, msg.first_sample = k, k * block
        msg.sample_rate, msg.n_samples = float(fs), block
        msg.channel_ids = msg.receiver_names = ["c%02d" % c for c in range(n_ch)]
        msg.counts, msg.valid, msg.clipped = counts, flags, flags
        pub.publish(msg)
    print(f"cores {(time.process_time() - cpu0) / (time.time() - t0):.5f}", flush=True)
    time.sleep(1.0)
    node.destroy_node()
    rclpy.try_shutdown()


def _reference(lis, n_ch, block, fs, seconds, env):
    """Run the reference publisher; return (latencies s, its cores while publishing)."""
    from railvib_ros.msg import SensorRaw
    from railvib_ros.nodes._ros import QOS
    lis.subscribe(_REF_TOPIC, SensorRaw, QOS["sensors/raw"])
    proc = subprocess.run([sys.executable, __file__, "--reference-publisher", str(n_ch),
                           str(block), str(fs), str(seconds)], env=env, capture_output=True,
                          text=True, timeout=seconds + 90.0)
    time.sleep(0.5)
    if proc.returncode != 0:
        print(proc.stdout[-2000:] + proc.stderr[-2000:])
        return np.zeros(0), float("nan")
    cores = float(proc.stdout.split("cores")[-1].split()[0])
    msgs, t_recv = lis.msgs[_REF_TOPIC], np.array(lis.t_recv[_REF_TOPIC])
    last = np.array([m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec
                     + (m.n_samples - 1) / m.sample_rate for m in msgs])
    return t_recv - last, cores


# ---------------------------------------------------------------------- CPU per process
def _proc_table():
    """Return ``{pid: (ppid, user + system CPU s)}`` of every process (Linux /proc)."""
    out = {}
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/stat") as f:
                text = f.read()
        except OSError:
            continue
        rest = text[text.rindex(")") + 2:].split()   # the fields after "(comm)"
        out[int(d)] = (int(rest[1]), (int(rest[11]) + int(rest[12])) / _TICK)
    return out


def _label(pid):
    """Return the node a child of the launcher runs (from its command line)."""
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            args = f.read().decode(errors="replace").split("\0")
    except OSError:
        return f"pid {pid}"
    text = " ".join(args)
    name = text.split("railvib_ros.nodes.", 1)[-1].split()[0] \
        if "railvib_ros.nodes." in text else os.path.basename(args[0])
    for a in args:
        if a.startswith("station:="):
            return f"instruments_{a.split(':=', 1)[1]}"
    return name


class _CpuSampler:
    """Samples the CPU time of a process tree every ``period`` s, in a thread.

    ``snapshots``: ``(wall time, {pid: (label, CPU s)})``; a child of the root is labelled
    by the node it runs, a deeper descendant by its ancestor's label + " worker".
    """

    def __init__(self, root, period=1.0):
        """Start sampling the tree of process ``root``."""
        self.root, self.period = root, period
        self.labels = {root: "railvib_launch"}
        self.snapshots = []
        self._run = True
        self.thread = threading.Thread(target=self._loop, daemon=True)
        self.thread.start()

    def _loop(self):
        while self._run:
            table = _proc_table()
            snap = {}
            for pid, (ppid, cpu) in table.items():
                if pid in self.labels:
                    snap[pid] = (self.labels[pid], cpu)
                elif ppid in self.labels:
                    lab = _label(pid) if ppid == self.root else \
                        self.labels[ppid].removesuffix(" worker") + " worker"
                    self.labels[pid] = lab
                    snap[pid] = (lab, cpu)
            self.snapshots.append((time.time(), snap))
            time.sleep(self.period)

    def stop(self):
        """Stop sampling."""
        self._run = False
        self.thread.join(5.0)

    def window(self, t_a, t_b):
        """Return ``({label: CPU s}, wall s)`` between the snapshots nearest ``t_a``, ``t_b``."""
        snaps = [s for s in self.snapshots if t_a <= s[0] <= t_b]
        if len(snaps) < 2:
            return {}, 0.0
        (ta, a), (tb, b) = snaps[0], snaps[-1]
        out = {}
        for pid in set(a) | set(b):
            lab = (b.get(pid) or a.get(pid))[0]
            last = b[pid][1] if pid in b else max(s[1][pid][1] for s in snaps if pid in s[1])
            out[lab] = out.get(lab, 0.0) + last - (a[pid][1] if pid in a else 0.0)
        return out, tb - ta


def _children_cpu():
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


# ---------------------------------------------------------------------- checks
def _delivery(msgs, rec, duration):
    """Check the sensors/raw blocks against the offline record; return (ok, lines)."""
    fs_out = rec.digitised.fs
    want = int(round(duration * fs_out))
    by_station = {}
    for m in msgs:
        st = str(m.channel_ids[0]).split(".")[1]
        by_station.setdefault(st, []).append(m)
    ok, lines = True, []
    ids = [ch.seed_id for ch in rec.channels]
    for st in sorted({ch.station for ch in rec.channels}):
        ms = sorted(by_station.get(st, []), key=lambda m: m.sequence)
        seq = np.array([m.sequence for m in ms], dtype=np.int64)
        first = np.array([m.first_sample for m in ms], dtype=np.int64)
        n = np.array([m.n_samples for m in ms], dtype=np.int64)
        gaps = int(np.sum(np.diff(seq) != 1)) + (1 if seq.size and seq[0] != 0 else 0)
        holes = int(np.sum(first[1:] != first[:-1] + n[:-1])) if seq.size else 0
        chans = list(ms[0].channel_ids) if ms else []
        counts = np.concatenate([np.asarray(m.counts, dtype=np.int64).reshape(
            m.n_samples, len(chans)) for m in ms]) if ms else np.zeros((0, 0))
        valid = np.concatenate([np.asarray(m.valid, dtype=np.uint8).reshape(
            m.n_samples, len(chans)) for m in ms]) if ms else np.zeros((0, 0))
        got = valid.sum(axis=0).tolist() if ms else [0]
        cols = [ids.index(c) for c in chans]
        ref = rec.digitised.counts[:, cols]
        equal = counts.shape == ref.shape and bool(np.array_equal(counts, ref))
        n_diff = int(np.sum(counts != ref)) if counts.shape == ref.shape else -1
        good = bool(ms) and all(g == want for g in got) and gaps == 0 and holes == 0 and equal
        ok &= good
        lines.append(f"  {st}: {len(ms)} blocks, samples per channel {got} / {want} "
                     f"expected; sequence gaps {gaps}, sample gaps {holes}; counts "
                     + ("equal to railvib_site offline" if equal else
                        f"NOT equal to offline ({counts.shape} vs {ref.shape}, "
                        f"{n_diff} differ)")
                     + ("" if good else "  MISS"))
    return ok, lines


def _latency(msgs, t_recv, epoch_ns, wall_epoch_ns, rtf):
    """Return receipt − wall time of each block's last sample (site clock → wall), s."""
    out = np.empty(len(msgs))
    for k, m in enumerate(msgs):
        last_ns = m.header.stamp.sec * 10 ** 9 + m.header.stamp.nanosec \
            + round((m.n_samples - 1) * 1e9 / m.sample_rate)
        out[k] = t_recv[k] - (wall_epoch_ns + (last_ns - epoch_ns) / rtf) * 1e-9
    return out


def _sibling(name):
    """Return ``bench/<name>.py`` loaded as a module."""
    import importlib.util
    spec = importlib.util.spec_from_file_location(name, Path(__file__).with_name(f"{name}.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _analyser(bands_msgs, rec, epoch_ns):
    """Check the live analyser's events and bands; return (ok, worst dB, lines).

    The band error against the ground truth (GT) and against the truth limited to the
    correction's pass band (bench_analyser_sensors.truth_in_passband: the target).
    """
    from railvib_ros.analysis import octave
    from railvib_ros.stream import monitor as mon
    passband = _sibling("bench_analyser_sensors").truth_in_passband
    fs = rec.fs
    bands = octave.third_octave_bands(8.0, 100.0)
    truths = {k: (epoch_ns + int(round(tr.time * 1e9)), epoch_ns + int(round(end * 1e9)))
              for k, (tr, end) in enumerate(zip(rec.trains, rec.train_ends))}
    events = {}
    for m in bands_msgs:
        if m.running or not m.station:
            continue
        events.setdefault(m.station, {})[int(m.pass_by_id)] = m
    ok, worst, worst_raw, lines = True, 0.0, 0.0, []
    for st in sorted({ch.station for ch in rec.channels}):
        evs = [events.get(st, {})[k] for k in sorted(events.get(st, {}))]
        found, raw, lim = [], [], []
        for m in evs:
            a_ns = m.event_start.sec * 10 ** 9 + m.event_start.nanosec
            b_ns = m.event_end.sec * 10 ** 9 + m.event_end.nanosec
            found.append(mon.overlapping(a_ns, b_ns, truths))
            a = int(round((a_ns - epoch_ns) * fs / 1e9))
            b = int(round((b_ns - epoch_ns) * fs / 1e9))
            c = next(i for i, ch in enumerate(rec.channels)
                     if ch.station == st and ch.receiver == m.receiver
                     and ch.component == (m.component or "z"))
            f = np.array(m.frequencies)
            lv = np.array(m.levels)[(f >= 8.0 / 2 ** (1 / 6)) & (f <= 100.0 * 2 ** (1 / 6))]

            def level(x):
                return octave.record_band_levels(x, fs, bands, (b - a) / fs,
                                                 window="rectangular").levels[:, 0]
            raw.append(float(np.max(np.abs(lv - level(rec.truth[a:b, c])))))
            lim.append(float(np.max(np.abs(lv - level(passband(rec.truth[:, c], fs, a, b))))))
        good = found == [[k] for k in range(len(rec.trains))]
        ok &= good
        worst, worst_raw = max([worst] + lim), max([worst_raw] + raw)
        lines.append(f"  {st}: {len(evs)} events, trains {found} "
                     f"({'every train once, no false event' if good else 'MISSED/FALSE'}); "
                     f"band error 8-100 Hz max {max(raw, default=float('nan')):.3f} dB vs "
                     f"GT, {max(lim, default=float('nan')):.3f} dB vs GT in the pass band")
    lines.append(f"  band error max {worst_raw:.3f} dB vs GT; {worst:.3f} dB vs GT in the "
                 "correction's pass band (target <= 0.5)")
    return ok, worst, lines


# ---------------------------------------------------------------------- main
_DOMAIN_LOCK = []


def _claim_domain_id():
    """Claim a ROS domain id 1-100 that no test run or bench holds; return it.

    The lock files of test/conftest.py (one per id, held while the process lives): a
    test run choosing its domain then never shares this bench's, which runs for minutes.
    """
    import fcntl
    lock_dir = Path(tempfile.gettempdir()) / "railvib_ros_domain_ids"
    lock_dir.mkdir(exist_ok=True)
    for domain_id in range(100, 0, -1):
        handle = open(lock_dir / f"{domain_id}.lock", "w")
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        handle.write(f"{os.getpid()}\n")
        handle.flush()
        _DOMAIN_LOCK.append(handle)
        return domain_id
    raise RuntimeError("every ROS domain id 1-100 is held: pass --domain-id")


def _pct(x):
    return (f"p50 {1e3 * np.median(x):6.1f} ms  p95 {1e3 * np.percentile(x, 95):6.1f} ms  "
            f"max {1e3 * x.max():6.1f} ms")


def _uptime():
    with open("/proc/loadavg") as f:
        return " ".join(f.read().split()[:3])


def main(argv=None):
    """Run the benchmark; return 0 if the checks pass."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="toy size for CI (30 s, 1 train)")
    ap.add_argument("--duration", type=float, default=600.0, help="site duration, s")
    ap.add_argument("--reference-seconds", type=float, default=30.0,
                    help="s of the reference publisher (5 with --quick)")
    ap.add_argument("--domain-id", default=None,
                    help="ROS_DOMAIN_ID (default: one no test run or bench holds, claimed)")
    ap.add_argument("--reference-publisher", nargs=4, metavar=("N_CH", "BLOCK", "FS", "S"),
                    help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.reference_publisher:
        n_ch, block, fs, sec = args.reference_publisher
        _reference_publisher(int(n_ch), int(block), float(fs), float(sec))
        return 0
    duration = 30.0 if args.quick else args.duration
    domain_id = args.domain_id if args.domain_id is not None else _claim_domain_id()
    ref_seconds = 5.0 if args.quick else args.reference_seconds
    from railvib_ros.config import load_scenario
    from railvib_ros.msg import OctaveBands, SensorRaw
    from railvib_ros.nodes._probe import Listener
    from railvib_ros.nodes._ros import QOS
    from railvib_ros.site.world import run_site
    from railvib_ros.stream import integrity
    from sensor_msgs.msg import TimeReference
    scn = load_scenario("site_demo", {**(QUICK if args.quick else {}),
                                      "stream.real_time_factor": 1.0,
                                      "site.duration": duration})
    rtf = scn.stream.real_time_factor
    stations = sorted(set(scn.values["site.stations"]))
    load0 = _uptime()
    with tempfile.TemporaryDirectory(prefix="bench_installation_") as d:
        if not os.environ.get(integrity.KEY_ENV):
            os.environ[integrity.KEY_ENV] = str(integrity.create_key_file(d))
        os.environ["ROS_DOMAIN_ID"] = str(domain_id)
        env = dict(os.environ, PYTHONUNBUFFERED="1", PYTHONSAFEPATH="1")
        env.pop("_ROS_WHEELS_BOOTSTRAP_COMPLETE", None)
        params = Path(d) / "site.yaml"
        params.write_text(scn.to_yaml())
        lis = Listener({}, name="bench_installation_listener", events=True, settle=0.5)
        n_ch = len(scn.receivers.names) // len(stations) * len(scn.receivers.components)
        ref_lat, ref_cores = _reference(lis, max(1, n_ch), scn.stream.block_length,
                                        float(scn.values["digitiser.sample_rate"]),
                                        ref_seconds, env)
        lis.subscribe("sensors/raw", SensorRaw, QOS["sensors/raw"])
        lis.subscribe("site/clock", TimeReference, QOS["site/clock"])
        lis.subscribe("octave_bands", OctaveBands, QOS["octave_bands"])
        time.sleep(1.0)
        cpu0, t0 = _children_cpu(), time.time()
        proc = subprocess.Popen([str(BIN / "railvib_launch"), "--params-file", str(params),
                                 "--duration", f"{duration:g}"], env=env,
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                start_new_session=True)
        sampler = _CpuSampler(proc.pid)
        try:
            out, _ = proc.communicate(timeout=duration + 600.0)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGINT)
            out, _ = proc.communicate(timeout=30)
        finally:
            sampler.stop()
            time.sleep(1.0)
            lis.close()
        wall = time.time() - t0
        cpu_run = _children_cpu() - cpu0
    load1 = _uptime()
    msgs, t_recv = lis.msgs["sensors/raw"], np.array(lis.t_recv["sensors/raw"])
    clocks = lis.msgs["site/clock"]
    if proc.returncode != 0 or not msgs or not clocks:
        print(out[-4000:])
        print(f"railvib_launch status {proc.returncode}, {len(msgs)} blocks, "
              f"{len(clocks)} site/clock: FAILED")
        return 1
    from railvib_ros.nodes._site import read_site_clock
    epoch_ns, wall_epoch_ns = read_site_clock(clocks[0])
    t_clock, t_last = lis.t_recv["site/clock"][0], float(t_recv.max())
    lat = _latency(msgs, t_recv, epoch_ns, wall_epoch_ns, rtf)
    t = time.perf_counter()
    rec = run_site(scn, duration)
    t_site = time.perf_counter() - t
    ok_delivery, lines_delivery = _delivery(msgs, rec, duration)
    ok_analyser, worst, lines_analyser = _analyser(lis.msgs["octave_bands"], rec, epoch_ns)
    per_node, w = sampler.window(t_clock, t_last)
    total = sum(per_node.values()) / w if w else float("nan")

    print(f"load average (1, 5, 15 min) {load0} before, {load1} after ({os.cpu_count()} "
          "cores, shared)")
    print(f"site_demo {duration:g} s at factor {rtf:g}, {len(stations)} stations, "
          f"{len(rec.trains)} trains: launch to exit {wall:.0f} s wall (site clock started "
          f"{t_clock - t0:.1f} s after the launch; ROS_DOMAIN_ID {domain_id})")
    print("delivery (sensors/raw, received here):")
    print("\n".join(lines_delivery))
    print(f"latency, last sample to receipt beside the analyser ({lat.size} blocks): "
          f"{_pct(lat)}   target p95 200 ms")
    if ref_lat.size:
        print(f"reference (bare publisher process, {n_ch} channel(s), {ref_lat.size} blocks): "
              f"{_pct(ref_lat)}; the installation adds p95 "
              f"{1e3 * (np.percentile(lat, 95) - np.percentile(ref_lat, 95)):.1f} ms "
              f"({np.percentile(lat, 95) / np.percentile(ref_lat, 95):.1f}x)")
    print(f"CPU while streaming ({w:.0f} s wall, site/clock to the last block), cores:")
    for lab in sorted(per_node, key=lambda k: -per_node[k]):
        c = per_node[lab] / w
        ratio = f"  ({c / ref_cores:5.1f}x the reference publisher)" if ref_cores > 0 else ""
        print(f"  {lab:28s} {c:6.3f}{ratio}")
    print(f"  {'whole graph':28s} {total:6.3f}   target <= 1.5 cores")
    print(f"  reference publisher {ref_cores:.4f} cores (one process, one station's "
          "blocks)")
    print(f"whole run, start-up included: {cpu_run:.1f} s CPU over {wall:.0f} s wall = "
          f"{cpu_run / wall:.3f} cores")
    print(f"live analyser (octave_bands, sensors input) against the offline truth "
          f"(run_site {t_site:.1f} s):")
    print("\n".join(lines_analyser))
    ok = ok_delivery and ok_analyser and worst <= 0.5
    if not args.quick:
        ok &= bool(np.percentile(lat, 95) <= 0.2) and total <= 1.5
    print("all targets met" if ok else "FAILED")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
