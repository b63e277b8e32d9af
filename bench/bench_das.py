"""Benchmark of the line fast path (DAS fibre, geophone arrays) against the direct sum.

Times, in one run (CPU seconds of this process, and wall):

* ``scaling``: :class:`railvib_ros.chain.line_array.LineConvolver` (offline, time blocks of
  ``das.OFFLINE_BLOCK`` impulse lengths, single precision as the fibre's) for 16 … 4000
  channels at 1 m along the default track (300 sleepers at 0.6 m, 4 s impulse responses
  at 1 kHz), CPU s per s of data;
  the ``reference``, :func:`railvib_ros.chain.coupling.convolve_blocks` with the full
  (taps × sleepers × channels) responses (today's path), timed at 16 channels in the same
  run (equal to 1e-6 of the peak), its cost ∝ channels × sleepers extrapolated to the
  others;
* ``floor``: the FFT flop count of the method (:meth:`LineConvolver.flops`: 5 N log2 N per
  complex transform, 2.5 N log2 N per real one, plus the products) over the rate this
  machine's scipy FFT reaches on the same transform sizes in the same run: the time the
  method cannot go below, against the measured;
* ``offline``: :func:`railvib_ros.chain.das.predict_das` of the default scenario (the passenger
  train at 25 m/s) with the default fibre (1 km at y = 3 m, 1 m channels, 10 m gauge:
  991 channels, 1 kHz, ``ground.table_max_distance`` 620 m), warm ground cache (a first
  untimed call fills it), split into the track model (force record), the kernel (read from
  the cache) and the convolution; the real-time factor = record seconds / wall; target ≥ 10;
* ``live``: per 100-sample block (``stream.block_length``, real-time budget 100 ms) the
  :class:`railvib_ros.chain.line_array.LineBlockConvolver` of ground_propagation for 100
  geophones on a line (2 m apart, y = 10 m; both streams, process_pair) and for the
  1000-channel fibre, partitioned (the live path) against the former overlap-add
  (``partitioned=False``) on the same blocks, and
  :class:`railvib_ros.stream.SparseBlockConvolver` (the direct live path) for 16 of the
  geophones in the same run: CPU per block (with ``prepare``, the sums over past frames
  the node does after publishing) and the latency part (the block's call, without it);
* ``graph``: ``railvib_launch`` live at factor 1 with those 100 geophones (ROS needed):
  the latency of every geophone block (receipt − wall time of its last sample, as
  ``bench_graph.py``), target p95 ≤ 200 ms;
* ``site``: the installation (``railvib_launch`` on site_demo, its first two trains
  moved to 5 and 20 s, 40 s, factor 1: the first computed before the clock starts, the
  second by the world's worker while the stream runs) with the default 1 km fibre (991
  channels): the latency of every das/strain_rate block (receipt − wall time of its last
  sample on the site clock, from ``site/clock``'s time_ref, as ``bench_installation.py``),
  target p95 ≤ 200 ms, and the CPU of ground_propagation (and of its train worker) while
  the fibre streams.
* ``site-array``: the installation (``railvib_launch`` on site_demo, 40 s, factor 1)
  with 100 geophones on a line (2 m apart, y = 10 m, x = −99 … 99 m, z = 0) in four
  stations of 25 receivers (``site.stations``), a passenger train at 25 m/s at 5 s and a
  locomotive at 20 m/s at 20 s: the world computes each train's response by the line fast
  path (:meth:`railvib_ros.chain.hybrid.Chain.receiver_velocity`); the latency of every
  ``geophones/velocity`` block and of every station's ``sensors/raw`` block (receipt −
  wall time of its last sample on the site clock, as ``bench_installation.py``), target
  p95 ≤ 200 ms, blocks lost, and the CPU of ground_propagation (its train worker apart)
  and of each instruments process while the site streams; the reference timed just before
  in the same run: a bare publisher process of one station's SensorRaw blocks at the block
  period (``bench_installation.py``'s), the DDS and scheduling floor at that load.

Kernels of the scaling and live parts are random (the cost does not depend on their
values); the offline part is the real chain. ``--quick`` (CI): 16 and 64 channels only.
Machine load is printed: on a shared machine compare the ratios.
"""

import argparse
import os
import sys
import time

import numpy as np

FS = 1000.0
N_TAPS = 4000
N_S = 300
SPACING = 0.6


def _sleepers():
    return (np.arange(N_S) - (N_S - 1) / 2.0) * SPACING


def _timed(fn):
    c0, w0 = time.process_time(), time.perf_counter()
    out = fn()
    return time.process_time() - c0, time.perf_counter() - w0, out


def _fft_rate(conv):
    """Return the FFT rate (flop/s, 5 N log2 N) of this machine on the method's sizes."""
    from scipy import fft as sfft
    rng = np.random.default_rng(0)
    n_f = conv.n_fft // 2 + 1
    rows = min(n_f, 512)
    a = rng.standard_normal((rows, conv._Lq)) + 1j * rng.standard_normal((rows, conv._Lq))
    t = min(_timed(lambda: sfft.fft(a, axis=1))[0] or 1e-9 for _ in range(3))
    return rows * 5.0 * conv._Lq * np.log2(conv._Lq) / max(t, 1e-6)


def scaling(channels, seconds):
    """Print the scaling curve; return True if the fast path equals the direct sum."""
    from railvib_ros.chain import coupling, line_array
    from railvib_ros.chain.das import OFFLINE_BLOCK
    xs = _sleepers()
    rng = np.random.default_rng(1)
    n_t = int(seconds * FS)
    forces = 1e4 * rng.standard_normal((n_t, N_S))
    print(f"scaling: {N_S} sleepers at {SPACING} m, impulse {N_TAPS} taps at {FS:g} Hz, "
          f"{seconds:g} s of data per size; CPU s per s of data")
    print(f"{'channels':>8} {'lags':>6} {'fast cpu':>9} {'wall':>7} {'GFLOP':>7} "
          f"{'floor cpu':>9} {'meas/floor':>10} {'direct cpu':>10} {'ratio':>7}")
    ok, direct_per = True, None
    for n in channels:
        line = line_array.Line(-0.5 * n, 1.0, n, 3.0)
        geo = line_array.line_geometry(line, xs)
        h = 1e-9 * rng.standard_normal((N_TAPS, geo.n_lags))
        # 4000 channels: blocks of one impulse length (kernel transform 1.3 GB, not 2 GB)
        block = (OFFLINE_BLOCK if n < 4000 else 1) * N_TAPS
        conv = line_array.LineConvolver(h, geo, block=block, single=True)
        if direct_per is None:
            # the direct sum of the same kernel (column (i, j) = lag j·p − i·q + (n_s−1)·q)
            j, i = np.arange(n)[None, :], np.arange(N_S)[:, None]
            hd = h[:, j * geo.p - i * geo.q + (N_S - 1) * geo.q]      # (n_taps, n_s, n)
            cpu_d, _, ref = _timed(lambda: coupling.convolve_blocks(forces, hd))
            del hd
            direct_per = cpu_d / seconds / n
        del h
        cpu, wall, out = _timed(lambda: conv.convolve(forces))
        if direct_per is not None and n == channels[0]:
            rel = np.max(np.abs(out[:, :, 0] - ref)) / np.max(np.abs(ref))
            ok = rel < 1e-6                           # single precision (as the fibre)
            print(f"  (fast vs direct at {n} channels: max difference {rel:.1e} of the peak "
                  f"{'EQUAL' if ok else 'DIFFERENT'})")
        del out
        flops = conv.flops(n_t)
        floor = flops / _fft_rate(conv)
        d = direct_per * n
        print(f"{n:8d} {geo.n_lags:6d} {cpu / seconds:9.4f} {wall / seconds:7.4f} "
              f"{flops / seconds / 1e9:7.2f} {floor / seconds:9.4f} {cpu / floor:10.1f} "
              f"{d:10.3f}{'' if n == channels[0] else '*'} {d / (cpu / seconds):7.0f}")
        conv = None                                   # free the kernel transform
    print("  * direct extrapolated from the first size (cost ∝ channels × sleepers); "
          f"time blocks {OFFLINE_BLOCK} impulse lengths (4000 channels: 1, for memory)")
    return ok


def offline():
    """Print the 1000-channel offline figures; return True if ≥ 10× real time."""
    from railvib_ros.chain import das, hybrid
    scn = hybrid.load(None, {"das.enabled": True, "ground.table_max_distance": 620.0})
    t0 = time.perf_counter()
    das.predict_das(scn)                                  # fills the ground cache
    cold = time.perf_counter() - t0
    chain = hybrid.Chain(scn)
    c0, w0 = time.process_time(), time.perf_counter()
    rec = chain.force_record(scn.stream.excitation)
    w_track = time.perf_counter() - w0
    model = das.DasModel(chain)
    data = model.record(rec.forces, rec.sleeper_x, rec.load_offsets)
    patch = das.das_patch(data, model.fibre, model.fs, scn.values["site.start_time"], scn)
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    secs = rec.forces.shape[0] / rec.fs
    rt = secs / wall
    print(f"offline: {model.n_channels} channels, {secs:.2f} s record "
          f"(the default passenger train at {scn.values['simulation.speed']:g} m/s), "
          f"path {model.path}; first call {cold:.1f} s (ground cache)")
    print(f"  track model {w_track:.2f} s, kernel {model.timings['kernel']:.2f} s, "
          f"convolution + strain {model.timings['convolve']:.2f} s; total wall {wall:.2f} s, "
          f"CPU {cpu:.2f} s: {rt:.1f}x real time for this one pass-by; patch {patch.shape}")
    # steady state (a site's long record: the kernel made once): the pass-by ten times over
    long = np.tile(rec.forces, (10, 1))
    c0, w0 = time.process_time(), time.perf_counter()
    model.decimate(model.strain_rate_model(long, rec.sleeper_x, rec.load_offsets), 0)
    wall_l, cpu_l = time.perf_counter() - w0, time.process_time() - c0
    secs_l = long.shape[0] / rec.fs
    rt_l = secs_l / wall_l
    print(f"  steady state, {secs_l:.1f} s of forces (kernel made): wall {wall_l:.2f} s, "
          f"CPU {cpu_l:.2f} s: {rt_l:.1f}x real time by wall, {secs_l / cpu_l:.1f}x by CPU "
          f"(target >= 10: {'PASS' if rt_l >= 10 else 'MISS'})")
    return rt_l >= 10


def _live_blocks(conv, n_blocks, rng, block=100, twin=None):
    """Return the wall and CPU ms of each block (after two warm-up blocks).

    With ``twin``: both streams of the node (the block and its windowed copy, here half
    of it) by process_pair. A partitioned convolver's sums over the past frames
    (``prepare``, which the node runs after publishing) are timed apart: (latency part,
    the whole block's CPU).
    """
    wall, cpu = [], []
    f = np.zeros((block, conv.n_sleepers))
    for k in range(n_blocks):
        lo = (5 * k) % (conv.n_sleepers - 60)
        f[:] = 0.0
        f[:, lo:lo + 60] = 1e4 * rng.standard_normal((block, 60))   # a train's 60 sleepers
        c0 = time.process_time()
        t0 = time.perf_counter()
        if twin is None:
            conv.process(f)
        else:
            conv.process_pair(f, twin, 0.5 * f)
        wall.append(time.perf_counter() - t0)
        if getattr(conv, "partitioned", False):
            conv.prepare(twin)
        cpu.append(time.process_time() - c0)
    return np.array(wall[2:]) * 1e3, np.array(cpu[2:]) * 1e3


def live(n_blocks):
    """Print the per-block times of the live convolvers; return True if the targets hold.

    Targets: the fibre's CPU per 100 ms block ≤ 100 ms (≤ 1 core) and its latency share
    p95 ≤ 200 ms; the geophones' (both streams) likewise. The former overlap-add path
    (``partitioned=False``) is timed on the same blocks in the same run.
    """
    from railvib_ros import stream
    from railvib_ros.chain import line_array
    xs = _sleepers()
    rng = np.random.default_rng(2)
    print(f"live: blocks of 100 samples at {FS:g} Hz (budget 100 ms), {n_blocks} blocks, "
          "a train on 60 sleepers; load average before: "
          f"{os.getloadavg()[0]:.1f}")
    j, i = np.arange(16)[None, :], np.arange(N_S)[:, None]
    ok = True
    for name, n, d in (("geophones", 100, 2.0), ("DAS", 1010, 1.0)):
        geo = line_array.line_geometry(line_array.Line(-0.5 * n * d, d, n, 10.0), xs)
        h = 1e-9 * rng.standard_normal((N_TAPS, geo.n_lags))
        if name == "geophones":
            hd = h[:, j * geo.p - i * geo.q + (N_S - 1) * geo.q]
            sp = stream.SparseBlockConvolver(hd, 100)
            w, c = _live_blocks(sp, n_blocks, rng, twin=sp.twin())
            del hd, sp
            print(f"  reference SparseBlockConvolver, 16 of the geophones, both streams: "
                  f"CPU p50 {np.median(c):6.1f} ms; x {n / 16:.2f} for {n}: "
                  f"{np.median(c) * n / 16:.0f} ms")
        res = {}
        for label, part in (("overlap-add (former)", False), ("partitioned", True)):
            conv = line_array.LineBlockConvolver(h, geo, 100, single=True, partitioned=part)
            twin = conv.twin() if name == "geophones" else None
            w, c = _live_blocks(conv, n_blocks, rng, twin=twin)
            res[part] = np.median(c), np.percentile(w, 95), np.percentile(c, 95)
            print(f"  {name:9s} {n:5d} channels{', both streams' if twin else ''}, {label}: "
                  f"CPU per block p50 {res[part][0]:6.1f} ms, p95 {res[part][2]:6.1f} ms "
                  f"({100.0 / res[part][0]:.1f}x real time); latency part p50 "
                  f"{np.median(w):6.1f} ms, p95 {res[part][1]:6.1f} ms")
            conv = twin = None
        del h
        print(f"  {name}: former / partitioned CPU per block {res[False][0] / res[True][0]:.1f}x")
        ok &= res[True][2] <= 100.0 and res[True][1] <= 200.0
    print(f"  load average after: {os.getloadavg()[0]:.1f}")
    return ok


def graph(domain_id):
    """Run the graph live (factor 1) with 100 geophones on a line; return True if no loss.

    The receivers 2 m apart at y = 10 m (x = −99 … 99 m); ground_propagation takes the line
    path (the direct responses would take 1 GB). The line kernel is made here first (the
    disk cache the graph reads). Latency as ``bench_graph.py``'s: receipt minus the wall
    time of a block's last sample.
    """
    import tempfile

    import yaml
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    import bench_graph
    from railvib_ros.chain import hybrid, line_array
    from railvib_ros.config import builtin_path
    n = 100
    rec = {"names": [f"g{j:03d}" for j in range(n)],
           "x": [-99.0 + 2.0 * j for j in range(n)], "y": [10.0] * n, "z": [0.0] * n}
    reach = 200.0                  # m: the far receivers to the far end of the track
    scn = hybrid.load(None, {**{f"receivers.{k}": v for k, v in rec.items()},
                             "ground.table_max_distance": reach})
    chain = hybrid.Chain(scn)
    n_s = (scn.laps + 1) * scn.track["n_bays"]
    xs = (np.arange(n_s) - (n_s - 1) / 2.0) * scn.track["sleeper_spacing"]
    t0 = time.perf_counter()
    chain.line_impulse(scn.sample_rate, xs, np.asarray(scn.ballast.load_offsets, dtype=float),
                       line_array.find_line(scn.receivers.xy), chain.components)
    print(f"graph: {n} geophones on a line, line kernel ready in "
          f"{time.perf_counter() - t0:.1f} s; railvib_launch at factor 1, 1 pass-by")
    doc = yaml.safe_load(open(builtin_path("soft_passenger")).read())
    params = next(iter(doc.values()))["ros__parameters"]
    params["receivers"] = rec
    params.setdefault("ground", {})["table_max_distance"] = reach
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "line_100.yaml")
        with open(path, "w") as fh:
            yaml.safe_dump(doc, fh, sort_keys=False)
        os.environ["ROS_DOMAIN_ID"] = str(domain_id)      # the listener's, this process
        env = bench_graph._env(domain_id)
        return bench_graph._report_latency(bench_graph.bench_latency(env, 1, path),
                                           "geophones")


def _child_cpu(parent, pattern):
    """Return the CPU s of ``parent``'s child processes whose command line has ``pattern``."""
    tick = os.sysconf("SC_CLK_TCK")
    total = 0.0
    for pid in os.listdir("/proc"):
        try:
            st = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()
            if int(st[1]) != parent:
                continue
            cmd = open(f"/proc/{pid}/cmdline", "rb").read()
            if pattern.encode() in cmd:
                total += (int(st[11]) + int(st[12])) / tick
        except (OSError, ValueError, IndexError):
            continue
    return total


def graph_das(domain_id):
    """Run the graph live (factor 1) with the default 1 km fibre; return True if none lost.

    The DAS blocks' latency (receipt minus the wall time of a block's last sample) and
    ground_propagation's CPU while the DAS streams (/proc, sampled every 0.25 s). The fibre's
    kernel is made here first (the disk cache the node reads).
    """
    import shutil
    import subprocess
    import tempfile
    import threading

    import yaml
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    import bench_graph
    from railvib_ros.chain import das, hybrid
    from railvib_ros.config import builtin_path
    from railvib_ros.msg import DasStrainRate, GeophoneArray
    from railvib_ros.nodes._probe import Listener
    over = {"das.enabled": True, "ground.table_max_distance": 620.0}
    scn = hybrid.load(None, over)
    t0 = time.perf_counter()
    model = das.DasModel(hybrid.Chain(scn))
    rec = hybrid.Chain(scn).force_record(scn.stream.excitation)
    model.kernels(rec.sleeper_x, rec.load_offsets)
    print(f"graph-das: {model.n_channels} channels, kernel ready in "
          f"{time.perf_counter() - t0:.1f} s; railvib_launch at factor 1, 1 pass-by; "
          f"load average {os.getloadavg()[0]:.1f}")
    os.environ["ROS_DOMAIN_ID"] = str(domain_id)
    env = bench_graph._env(domain_id)
    lis = Listener({"das/strain_rate": DasStrainRate, "geophones/velocity": GeophoneArray},
                   name="bench_das_listener", events=True)
    doc = yaml.safe_load(open(builtin_path("soft_passenger")).read())
    params = next(iter(doc.values()))["ros__parameters"]
    params.setdefault("das", {})["enabled"] = True
    params.setdefault("ground", {})["table_max_distance"] = 620.0
    tmp = tempfile.mkdtemp()
    path = os.path.join(tmp, "das.yaml")
    with open(path, "w") as fh:
        yaml.safe_dump(doc, fh, sort_keys=False)
    proc = subprocess.Popen([str(bench_graph.BIN / "railvib_launch"), "--params-file", path,
                             "--passes", "1", "--real-time-factor", "1.0"], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    cpu, done = [], threading.Event()

    def sample():                       # (wall, CPU s) of the graph's ground_propagation
        while not done.wait(0.25):
            cpu.append((time.time(), _child_cpu(proc.pid, "nodes.ground_propagation")))
    th = threading.Thread(target=sample, daemon=True)
    th.start()
    rc, out = bench_graph._finish(proc, 900)
    shutil.rmtree(tmp, ignore_errors=True)
    done.set()
    th.join()
    time.sleep(0.5)
    lis.close()
    msgs, t = lis.msgs["das/strain_rate"], lis.t_recv["das/strain_rate"]
    lat = np.array([tr - (m.header.stamp.sec + m.header.stamp.nanosec * 1e-9
                          + m.n_samples / m.sample_rate)
                    for m, tr in zip(msgs, t) if m.n_samples]) * 1e3
    if rc != 0 or lat.size == 0:
        print(f"   FAILED (status {rc})\n{out[-3000:]}")
        return False
    seqs = sorted(m.sequence for m in msgs)
    lost = seqs[-1] + 1 - len(set(seqs))
    span = t[-1] - t[0]
    # its CPU while the DAS streams (the first block's receipt to the last's)
    cw = np.array(cpu)
    inside = cw[(cw[:, 0] >= t[0]) & (cw[:, 0] <= t[-1])]
    cores = ((inside[-1, 1] - inside[0, 1]) / (inside[-1, 0] - inside[0, 0])
             if inside.shape[0] > 1 else float("nan"))
    p95 = np.percentile(lat, 95)
    print(f"   {lat.size} DAS blocks x {msgs[0].n_channels} channels: latency p50 "
          f"{np.median(lat):.1f} ms, p95 {p95:.1f} ms, max {lat.max():.1f} ms (of which the "
          f"convolution's lead 250 ms; target p95 <= 200 ms: "
          f"{'PASS' if p95 <= 200.0 else 'MISS'}); blocks lost {lost}")
    print(f"   ground_propagation while the DAS streams ({span:.1f} s): {cores:.2f} cores "
          f"(target <= 1: {'PASS' if cores <= 1.0 else 'MISS'}); its whole run "
          f"{cw[:, 1].max():.1f} s CPU (start-up: the fibre's kernel); load average "
          f"{os.getloadavg()[0]:.1f}")
    return lost == 0 and cores <= 1.0


def _proc_cpu():
    """Return {pid: (ppid, CPU s, command line)} of every process (/proc)."""
    tick = os.sysconf("SC_CLK_TCK")
    out = {}
    for pid in os.listdir("/proc"):
        try:
            st = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()
            cmd = open(f"/proc/{pid}/cmdline", "rb").read()
            out[int(pid)] = (int(st[1]), (int(st[11]) + int(st[12])) / tick, cmd)
        except (OSError, ValueError, IndexError):
            continue
    return out


def _launch_site(scn, directory, env):
    """Start ``railvib_launch`` on ``scn`` (written to ``directory``); return the process."""
    import subprocess
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    import bench_graph
    path = os.path.join(directory, "site.yaml")
    with open(path, "w") as fh:
        fh.write(scn.to_yaml())
    return subprocess.Popen([str(bench_graph.BIN / "railvib_launch"), "--params-file", path],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)


def site_das(domain_id, duration=40.0):
    """Run the installation live (factor 1), the 1 km fibre; True: none lost or early, p95 met.

    See the module docstring (``site``). ground_propagation's CPU: its own process and its
    train worker (its child), sampled every 0.25 s from /proc.
    """
    import tempfile
    import threading
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    import bench_graph
    from railvib_ros.config import load_scenario
    from railvib_ros.msg import DasStrainRate
    from railvib_ros.nodes._probe import Listener
    from railvib_ros.nodes._ros import QOS
    from railvib_ros.nodes._site import read_site_clock
    from sensor_msgs.msg import TimeReference
    scn = load_scenario("site_demo", {
        "traffic.times": [5.0, 20.0], "traffic.vehicles": ["passenger", "locomotive"],
        "traffic.speeds": [25.0, 20.0], "traffic.wheel_flats": [0.0, 0.0],
        "site.duration": duration,
        "stream.real_time_factor": 1.0, "das.enabled": True,
        "ground.table_max_distance": 620.0})
    print(f"site: site_demo's first two trains at 5 and 20 s, {duration:g} s at factor 1, "
          f"the default fibre; load average {os.getloadavg()[0]:.1f}", flush=True)
    env = bench_graph._env(domain_id)
    os.environ["ROS_DOMAIN_ID"] = str(domain_id)
    lis = Listener({"das/strain_rate": DasStrainRate}, name="bench_das_site_listener",
                   events=True)
    lis.subscribe("site/clock", TimeReference, QOS["site/clock"])
    with tempfile.TemporaryDirectory(prefix="bench_das_site_") as d:
        proc = _launch_site(scn, d, env)
        cpu, done = [], threading.Event()

        def sample():                   # (wall, ground_propagation CPU s, its worker's)
            while not done.wait(0.25):
                table = _proc_cpu()
                gp = [p for p, (pp, _, c) in table.items()
                      if pp == proc.pid and b"nodes.ground_propagation" in c]
                work = sum(c for p, (pp, c, _) in table.items() if gp and pp == gp[0])
                cpu.append((time.time(), sum(table[p][1] for p in gp), work))
        th = threading.Thread(target=sample, daemon=True)
        th.start()
        rc, out = bench_graph._finish(proc, duration + 900)
        done.set()
        th.join()
    time.sleep(0.5)
    lis.close()
    msgs, t = lis.msgs["das/strain_rate"], lis.t_recv["das/strain_rate"]
    clocks = lis.msgs["site/clock"]
    if rc != 0 or not msgs or not clocks:
        print(f"   FAILED (status {rc}, {len(msgs)} blocks, {len(clocks)} site/clock)\n"
              f"{out[-3000:]}")
        return False
    epoch_ns, wall_epoch_ns = read_site_clock(clocks[0])
    lat = np.array([tr - (wall_epoch_ns + m.header.stamp.sec * 10**9
                          + m.header.stamp.nanosec - epoch_ns
                          + round((m.n_samples - 1) * 1e9 / m.sample_rate)) * 1e-9
                    for m, tr in zip(msgs, t)]) * 1e3
    seqs = sorted(m.sequence for m in msgs)
    lost = seqs[-1] + 1 - len(set(seqs))
    cw = np.array(cpu)
    inside = cw[(cw[:, 0] >= t[0]) & (cw[:, 0] <= t[-1])]
    span = inside[-1, 0] - inside[0, 0] if inside.shape[0] > 1 else float("nan")
    cores = (inside[-1, 1] - inside[0, 1]) / span
    worker = (inside[-1, 2] - inside[0, 2]) / span
    p95 = np.percentile(lat, 95)
    early = int(np.sum(lat < 0))        # before the clock reached its last sample: none
    print(f"   {lat.size} DAS blocks x {msgs[0].n_channels} channels: latency min "
          f"{lat.min():.1f} ms ({early} before their last sample), p50 "
          f"{np.median(lat):.1f} ms, p95 {p95:.1f} ms, max {lat.max():.1f} ms (target p95 "
          f"<= 200 ms: {'PASS' if p95 <= 200.0 else 'MISS'}); blocks lost {lost}")
    print(f"   ground_propagation while the fibre streams ({span:.1f} s): {cores:.2f} cores, "
          f"its train worker {worker:.2f} cores; load average {os.getloadavg()[0]:.1f}")
    return lost == 0 and early == 0 and p95 <= 200.0


def site_array(domain_id, duration=40.0):
    """Run the installation live (factor 1), 100 geophones in 4 stations; True: targets met.

    See the module docstring (``site-array``). The line kernel and its transforms are made
    here first (:meth:`railvib_ros.site.SiteWorld.prepare`: the disk cache the graph reads).
    """
    import tempfile
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    import bench_graph
    import bench_installation
    from railvib_ros.config import load_scenario
    from railvib_ros.msg import GeophoneArray, SensorRaw
    from railvib_ros.nodes._probe import Listener
    from railvib_ros.nodes._ros import QOS
    from railvib_ros.nodes._site import read_site_clock
    from railvib_ros.site import SiteWorld
    from railvib_ros.stream import integrity
    from sensor_msgs.msg import TimeReference
    n, per = 100, 25
    stations = [f"S{j // per:02d}" for j in range(n)]
    scn = load_scenario("site_demo", {
        "receivers.names": [f"g{j:03d}" for j in range(n)],
        "receivers.x": [-99.0 + 2.0 * j for j in range(n)], "receivers.y": [10.0] * n,
        "receivers.z": [0.0] * n, "site.stations": stations,
        "traffic.times": [5.0, 20.0], "traffic.vehicles": ["passenger", "locomotive"],
        "traffic.speeds": [25.0, 20.0], "traffic.wheel_flats": [0.0, 0.0],
        "site.duration": duration, "stream.real_time_factor": 1.0,
        "ground.table_max_distance": 200.0})      # the far receivers to the track's far end
    t0 = time.perf_counter()
    world = SiteWorld(scn, duration)
    world.prepare()
    xs = next(iter(world._geometries.values()))
    conv = world.base.line_convolver(world.fs, xs, scn.ballast.load_offsets)
    print(f"site-array: {n} geophones on a line in {len(set(stations))} stations of {per}, "
          f"trains at 5 s (passenger, 25 m/s) and 20 s (locomotive, 20 m/s), {duration:g} s "
          f"at factor 1; world path {'line' if conv is not None else 'DIRECT'} "
          f"(ready in {time.perf_counter() - t0:.1f} s); load average "
          f"{bench_installation._uptime()}", flush=True)
    del world, conv
    _recorder_reference(scn)
    env = bench_graph._env(domain_id)
    os.environ["ROS_DOMAIN_ID"] = str(domain_id)
    with tempfile.TemporaryDirectory(prefix="bench_das_array_") as d:
        if not os.environ.get(integrity.KEY_ENV):
            os.environ[integrity.KEY_ENV] = env[integrity.KEY_ENV] = \
                str(integrity.create_key_file(d))
        lis = Listener({"sensors/raw": SensorRaw, "geophones/velocity": GeophoneArray},
                       name="bench_das_array_listener", events=True)
        lis.subscribe("site/clock", TimeReference, QOS["site/clock"])
        # the floor at this load, just before: a bare publisher of one station's blocks
        ref_lat, ref_cores = bench_installation._reference(
            lis, per, scn.stream.block_length, float(scn.values["digitiser.sample_rate"]),
            15.0, dict(env, PYTHONSAFEPATH="1"))
        if ref_lat.size:
            print(f"   reference (bare publisher process, {per} channels, {ref_lat.size} "
                  f"blocks, just before): latency p50 {1e3 * np.median(ref_lat):.1f}, p95 "
                  f"{1e3 * np.percentile(ref_lat, 95):.1f}, max {1e3 * ref_lat.max():.1f} ms, "
                  f"{ref_cores:.3f} cores; load average {bench_installation._uptime()}",
                  flush=True)
        proc = _launch_site(scn, d, env)
        sampler = bench_installation._CpuSampler(proc.pid, period=0.5)
        try:
            rc, out = bench_graph._finish(proc, duration + 900)
        finally:
            sampler.stop()
            time.sleep(0.5)
            lis.close()
    clocks = lis.msgs["site/clock"]
    raw, t_raw = lis.msgs["sensors/raw"], np.array(lis.t_recv["sensors/raw"])
    geo, t_geo = lis.msgs["geophones/velocity"], np.array(lis.t_recv["geophones/velocity"])
    if rc != 0 or not raw or not geo or not clocks:
        print(f"   FAILED (status {rc}, {len(raw)} sensors/raw, {len(geo)} velocity blocks, "
              f"{len(clocks)} site/clock)\n{out[-3000:]}")
        return False
    epoch_ns, wall_epoch_ns = read_site_clock(clocks[0])
    rtf = scn.stream.real_time_factor
    want = int(round(duration * scn.sample_rate / scn.stream.block_length))   # blocks
    ok = True

    def report(label, msgs, t_recv, streams=1):
        lat = bench_installation._latency(msgs, t_recv, epoch_ns, wall_epoch_ns, rtf) * 1e3
        got = {(m.channel_ids[0] if streams > 1 else "", int(m.sequence)) for m in msgs}
        lost = streams * want - len(got)
        early = int(np.sum(lat < 0))
        p95 = np.percentile(lat, 95)
        worst = msgs[int(np.argmax(lat))]
        at = (worst.header.stamp.sec * 10**9 + worst.header.stamp.nanosec - epoch_ns) * 1e-9
        print(f"   {label}: {len(msgs)} blocks x {len(msgs[0].receiver_names)} channels, "
              f"lost {lost} "
              f"of {streams * want}; latency min {lat.min():.1f}, p50 {np.median(lat):.1f}, p95 "
              f"{p95:.1f}, max {lat.max():.1f} ms (at site time {at:.1f} s; {early} early; "
              f"target p95 <= 200 ms: {'PASS' if p95 <= 200.0 else 'MISS'})")
        return lost == 0 and early == 0 and p95 <= 200.0
    ok &= report("geophones/velocity", geo, t_geo)
    by = {}
    for m, t in zip(raw, t_raw):               # NET.STA.LOC.CHA
        got = by.setdefault(str(m.channel_ids[0]).split(".")[1], ([], []))
        got[0].append(m)
        got[1].append(t)
    for st in sorted(set(stations)):
        ms, ts = by.get(st, ([], []))
        if not ms:
            print(f"   sensors/raw {st}: no blocks  MISS")
            ok = False
            continue
        ok &= report(f"sensors/raw {st}", ms, np.array(ts))
    ok &= report("sensors/raw, every station", raw, t_raw, len(set(stations)))
    per_node, w = sampler.window(lis.t_recv["site/clock"][0], float(t_raw.max()))
    print(f"   CPU while streaming ({w:.0f} s, site/clock to the last block), cores:")
    for lab in sorted(per_node, key=lambda k: -per_node[k]):
        print(f"     {lab:32s} {per_node[lab] / w:6.3f}")
    print(f"   load average {bench_installation._uptime()} (1, 5, 15 min; "
          f"{os.cpu_count()} cores, shared)")
    return ok


def _recorder_reference(scn, n_blocks=100):
    """Print one station's recorder CPU per block against the per-channel filter (reference).

    :class:`railvib_ros.site.StationRecorder` (a station's 25 channels: its channels of one
    sensor filtered together) on 100-sample blocks of random ground motion, and in the
    same run the former way of its transducer stage, each channel's ``sensor.apply`` alone
    (its sections made per call): the volts compared bit for bit, the CPU.
    """
    from railvib_ros.site import StationRecorder, site_channels, station_channels
    chans = site_channels(scn)
    idx = station_channels(chans, chans[0].station)
    rec = StationRecorder(scn, chans, idx, scn.sample_rate)
    rng = np.random.default_rng(5)
    blocks = [1e-4 * rng.standard_normal((100, len(idx))) for _ in range(n_blocks)]
    cpu, _, _ = _timed(lambda: [rec.record(k * 100, b) for k, b in enumerate(blocks)])
    zi, ref = [None] * len(idx), []

    def per_channel():
        for b in blocks:
            out = np.empty_like(b)
            for c, ch in enumerate(rec.channels):
                out[:, c], zi[c] = ch.sensor.apply(b[:, c], scn.sample_rate, zi[c])
            ref.append(out)
    cpu_ref, _, _ = _timed(per_channel)
    from scipy import signal
    g = rec._sensors[0]                            # the station's one sensor: all columns
    zg = np.zeros((g[2].shape[0], 2, len(g[1])))
    same = True
    for b, r in zip(blocks, ref):                  # the grouped filter, block by block
        out, zg = signal.sosfilt(g[2], b, axis=0, zi=zg)
        same &= bool(np.array_equal(out, r))
    print(f"  recorder of one station ({len(idx)} channels), per 100-sample block: "
          f"{1e3 * cpu / n_blocks:.2f} ms CPU (the whole chain); the former per-channel "
          f"transducer stage alone {1e3 * cpu_ref / n_blocks:.2f} ms "
          f"({cpu_ref / cpu:.1f}x); the grouped filter's volts "
          f"{'equal bit for bit' if same else 'DIFFERENT'}")


def main(argv=None):
    """Run the benchmark; return 0 if the paths agree and the targets are met, else 1."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="toy sizes for CI, no targets")
    ap.add_argument("--part", choices=("scaling", "offline", "live", "graph", "graph-das",
                                       "site", "site-array", "all"),
                    default="all")
    ap.add_argument("--domain-id", type=int, default=77, help="ROS domain of the graph part")
    args = ap.parse_args(argv)
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs")
    ok = True
    if args.part in ("scaling", "all"):
        ok &= scaling([16, 64] if args.quick else [16, 64, 250, 1000, 2000, 4000],
                      8.0 if args.quick else 16.0)
    if args.quick:
        return 0 if ok else 1
    if args.part in ("offline", "all"):
        ok &= offline()
    if args.part in ("live", "all"):
        ok &= live(30)
    if args.part in ("graph", "all"):
        ok &= graph(args.domain_id)
    if args.part in ("graph-das", "all"):
        ok &= graph_das(args.domain_id)
    if args.part in ("site", "all"):
        ok &= site_das(args.domain_id)
    if args.part in ("site-array", "all"):
        ok &= site_array(args.domain_id)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
