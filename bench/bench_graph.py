"""Benchmark of the node graph: start-up to results, live latency, soak without loss.

Usage::

    python bench/bench_graph.py [--quick] [--domain-id D] [--soak-rtf R]

Runs ``railvib_launch`` as a user would (separate processes) and listens with rclpy:

1. **one pass-by at real-time factor 0**, cached ground table: wall time from starting
   ``railvib_launch`` to the last OctaveBands received (target <= 10 s, start-up
   included), and to the launcher's exit; the streamed result is checked against the
   offline chain of the same forces (velocity relative rms against the convolution; band
   levels in dB against the spectral path S_vv = |Σ Y_i F̃_i|²/T, hybrid.Chain.band_levels);
2. **live latency** at real-time factor 1.0 with 16 receivers: for every geophone block,
   wall-clock receipt minus the wall-clock time of its last sample (the stamps are
   wall-clock times at factor 1); target p95 <= 200 ms; then the same with 16
   three-component receivers (``receivers.components: [x, y, z]``, 48 channels), and no
   block lost;
3. **soak**: consecutive pass-bys (100; 5 with ``--quick``) at the live real-time factor 1.0
   (``--soak-rtf``; 100 live pass-bys take ~12 min; ``--quick`` uses 4), 16 receivers:
   every velocity block of every pass-by must arrive (no sequence gap) and every result
   must be complete;
4. **stop**: SIGINT to ``railvib_launch`` until it has exited (children gone), live at
   factor 1.0 and at moments of a cold start (empty ground and numba caches, so the
   ground model and the compilation are running); target <= 2 s, status 0, no traceback.

Prints the figures and PASS/MISS per target; exits 1 if a correctness check (equality or
no loss) fails, 0 otherwise (timings depend on the machine's load).
"""

import argparse
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from railvib_ros.nodes._probe import Listener

BIN = Path(sys.executable).parent


def _env(domain_id):
    env = dict(os.environ)
    env.pop("_ROS_WHEELS_BOOTSTRAP_COMPLETE", None)
    env.pop("LD_LIBRARY_PATH", None)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env["PYTHONUNBUFFERED"] = "1"
    return env


def _listener(topics):
    """Return a probe listening to ``topics`` (EventsExecutor: receipt times are timed).

    It returns once discovered (2 s, not part of the timing).
    """
    return Listener(topics, name="bench_listener", events=True)


def _launch(env, *args):
    return subprocess.Popen([str(BIN / "railvib_launch"), *args], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _finish(proc, timeout):
    try:
        out, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=20)
    return proc.returncode, out


def _types():
    from railvib_ros.msg import GeophoneArray, OctaveBands, SleeperForces
    return GeophoneArray, OctaveBands, SleeperForces


def bench_one_pass(env, runs):
    """Figure 1: start-up to the last OctaveBands of one pass-by at factor 0."""
    from railvib_ros.chain import coupling, hybrid
    from railvib_ros.config import load_scenario
    GeophoneArray, OctaveBands, SleeperForces = _types()
    scn = load_scenario(None)
    t0 = time.perf_counter()
    hybrid.Chain(scn).table             # warm the on-disk ground-table cache
    print(f"  ground table ready (cache warm) in {time.perf_counter() - t0:.2f} s")
    times, exits, ok = [], [], True
    r = retries = 0
    while r < runs:
        lis = _listener({"octave_bands": OctaveBands, "geophones/velocity": GeophoneArray,
                        "sleeper_forces": SleeperForces})
        t_start = time.time()
        rc, out = _finish(_launch(env, "--passes", "1", "--real-time-factor", "0"), 300)
        t_exit = time.time() - t_start
        time.sleep(0.5)
        lis.close()
        n_f, n_v = len(lis.msgs["sleeper_forces"]), len(lis.msgs["geophones/velocity"])
        if rc == 0 and (n_f != n_v or n_f == 0) and retries < 2:
            # this listener was not matched in time (DDS discovery), not a graph fault
            print(f"  run {r}: bench listener got {n_f} force / {n_v} velocity blocks: "
                  "not discovered in time, run repeated")
            retries += 1
            continue
        bands = [m for m in lis.msgs["octave_bands"] if not m.running]
        if rc != 0 or len(bands) != len(scn.receivers):
            print(f"  run {r}: FAILED (status {rc}, {len(bands)} bands)\n{out[-3000:]}")
            return None, None, False
        t_last = max(lis.t_recv["octave_bands"]) - t_start
        times.append(t_last)
        exits.append(t_exit)
        print(f"  run {r}: last OctaveBands {t_last:.2f} s after start, launcher exited "
              f"after {t_exit:.2f} s")
        r += 1
    # equality check of the last run against the offline chain of the same forces
    n_s = len(lis.msgs["sleeper_forces"][0].sleeper_x)
    f = np.vstack([np.frombuffer(m.forces).reshape(-1, n_s) for m in lis.msgs["sleeper_forces"]])
    n_r = len(scn.receivers)
    v = -np.vstack([np.frombuffer(m.velocities).reshape(-1, n_r)
                    for m in lis.msgs["geophones/velocity"]])
    rec = hybrid.force_record(scn, "total")
    t0 = time.perf_counter()
    chain = hybrid.Chain(scn)
    h, _ = chain.impulse_responses(rec)
    v_off = coupling.convolve(f, h, lead=chain.impulse_lead(rec.fs))   # = chain.velocity
    t_off = time.perf_counter() - t0
    rel = np.sqrt(np.mean((v - v_off) ** 2, axis=0) / np.mean(v_off ** 2, axis=0))
    # the bands against the offline spectral path S_vv = |sum Y F|^2/T of the same forces
    # (hybrid.Chain.band_levels: the window on the forces)
    t0 = time.perf_counter()
    spec = chain.band_levels(rec).levels
    t_spec = time.perf_counter() - t0
    got = {m.receiver: np.array(m.levels) for m in bands}
    ddb = max(np.max(np.abs(got[n] - spec[:, j])) for j, n in enumerate(scn.receivers.names))
    force_err = np.max(np.abs(f - rec.forces)) / np.max(np.abs(rec.forces))
    print(f"  equality: forces max rel diff {force_err:.1e}; velocity rel rms vs offline "
          f"convolution max {rel.max():.1e} (target 1e-6); bands vs the offline spectral "
          f"path S_vv max {ddb:.2e} dB (target 0.1 dB); offline convolution took "
          f"{t_off:.2f} s, S_vv path {t_spec:.2f} s")
    ok = rel.max() < 1e-6 and ddb < 0.1 and force_err < 1e-9
    return times, exits, ok


def three_component_params(directory):
    """Write the 16-receiver scenario with ``receivers.components: [x, y, z]``; return its path."""
    import yaml
    from railvib_ros.config import builtin_path
    doc = yaml.safe_load(Path(builtin_path("soft_passenger_16_receivers")).read_text())
    params = next(iter(doc.values()))["ros__parameters"]
    params["receivers"]["components"] = ["x", "y", "z"]
    path = Path(directory) / "soft_passenger_16_receivers_xyz.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return str(path)


def bench_latency(env, passes, params_file="soft_passenger_16_receivers"):
    """Figure 2: latency of the geophone blocks at factor 1.0, 16 receivers."""
    GeophoneArray, OctaveBands, _ = _types()
    lis = _listener({"geophones/velocity": GeophoneArray, "octave_bands": OctaveBands})
    rc, out = _finish(_launch(env, "--params-file", params_file,
                              "--passes", str(passes), "--real-time-factor", "1.0"),
                      120 + 30 * passes)
    time.sleep(0.5)
    lis.close()
    lat = []
    for m, t in zip(lis.msgs["geophones/velocity"], lis.t_recv["geophones/velocity"]):
        t_end = m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 + m.n_samples / m.sample_rate
        lat.append(t - t_end)
    lat = np.array(lat) * 1e3
    gaps = _gaps(lis.msgs["geophones/velocity"])
    first = lis.msgs["geophones/velocity"][0] if lat.size else None
    n_rec = (f"{len(first.receiver_names)} x {''.join(first.components)}" if lat.size else "0")
    return rc, lat, gaps, n_rec, out


def _gaps(blocks):
    by_pass = {}
    for m in blocks:
        by_pass.setdefault(m.pass_by_id, []).append(m.sequence)
    lost = 0
    for seqs in by_pass.values():
        lost += (max(seqs) + 1) - len(set(seqs))
    return lost


def bench_soak(env, passes, rtf):
    """Figure 3: consecutive pass-bys without a lost block."""
    GeophoneArray, OctaveBands, _ = _types()
    lis = _listener({"geophones/velocity": GeophoneArray, "octave_bands": OctaveBands})
    t0 = time.time()
    rc, out = _finish(_launch(env, "--params-file", "soft_passenger_16_receivers",
                              "--passes", str(passes), "--real-time-factor", str(rtf)),
                      120 + 20 * passes)
    wall = time.time() - t0
    time.sleep(0.5)
    lis.close()
    blocks = lis.msgs["geophones/velocity"]
    by_pass = {}
    for m in blocks:
        by_pass.setdefault(m.pass_by_id, set()).add(m.sequence)
    last = {m.pass_by_id: m.sequence for m in blocks if m.last}
    complete_blocks = sum(1 for p, s in by_pass.items()
                          if p in last and s == set(range(last[p] + 1)))
    bands = [m for m in lis.msgs["octave_bands"] if not m.running]
    n_complete = sum(1 for m in bands if m.complete)
    return rc, wall, len(by_pass), complete_blocks, len(bands), n_complete, len(blocks), out


def bench_stop(env, delays, live_delay):
    """Figure 4: SIGINT to the launcher's exit, cold start at ``delays`` s and live."""
    import tempfile
    runs = []
    for delay, live in [(d, False) for d in delays] + [(live_delay, True)]:
        with tempfile.TemporaryDirectory() as tmp:
            e = dict(env)
            if not live:
                e.update(RAILVIB_CACHE_DIR=os.path.join(tmp, "cache"),
                         NUMBA_CACHE_DIR=os.path.join(tmp, "numba"))
            proc = _launch(e, "--passes", "0" if live else "1", "--real-time-factor",
                           "1" if live else "0")
            time.sleep(delay)
            t0 = time.monotonic()
            proc.send_signal(signal.SIGINT)
            try:
                out, _ = proc.communicate(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
                out, _ = proc.communicate()
            runs.append((live, delay, time.monotonic() - t0, proc.returncode,
                         "Traceback" in out))
    return runs


def _report_latency(result, what):
    """Print a latency result of :func:`bench_latency`; return True if no block was lost."""
    rc, lat, gaps, n_rec, out = result
    if rc != 0 or lat.size == 0:
        print(f"   FAILED (status {rc})\n{out[-3000:]}")
        return False
    p95 = np.percentile(lat, 95)
    print(f"   {lat.size} blocks x {n_rec} {what}: latency p50 {np.median(lat):.1f} ms, "
          f"p95 {p95:.1f} ms, max {lat.max():.1f} ms (target p95 <= 200 ms: "
          f"{'PASS' if p95 <= 200.0 else 'MISS'}); blocks lost {gaps}")
    return gaps == 0


def main(argv=None):
    """Run the three measurements and print the figures."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="toy sizes for CI")
    p.add_argument("--domain-id", type=int, default=None)
    p.add_argument("--soak-rtf", type=float, default=None,
                   help="real-time factor of the soak (default 1.0, 4 with --quick, which "
                        "CI runs); a node that falls behind loses blocks and reports it")
    opts = p.parse_args(argv)
    domain = opts.domain_id if opts.domain_id is not None else 150 + os.getpid() % 50
    os.environ["ROS_DOMAIN_ID"] = str(domain)
    env = _env(domain)
    ok = True
    print(f"bench_graph ({'quick' if opts.quick else 'full'}), ROS_DOMAIN_ID={domain}, "
          f"{os.cpu_count()} cores")

    print("1. one pass-by, real-time factor 0, cached ground table")
    times, exits, eq_ok = bench_one_pass(env, 1 if opts.quick else 3)
    ok &= eq_ok
    if times:
        worst = max(times)
        print(f"   start -> last OctaveBands: median {np.median(times):.2f} s, max {worst:.2f} s"
              f" (target <= 10 s: {'PASS' if worst <= 10.0 else 'MISS'}); launcher exit "
              f"median {np.median(exits):.2f} s")

    n_live = 1 if opts.quick else 3
    print(f"2. live latency, real-time factor 1.0, 16 receivers, {n_live} pass-by(s)")
    ok &= _report_latency(bench_latency(env, n_live), "receivers")
    import tempfile
    with tempfile.TemporaryDirectory() as tmp:
        print(f"2b. live latency, real-time factor 1.0, 16 three-component receivers, "
              f"{n_live} pass-by(s)")
        result = bench_latency(env, n_live, three_component_params(tmp))
    ok &= _report_latency(result, "channels")

    n_soak = 5 if opts.quick else 100
    if opts.soak_rtf is None:
        opts.soak_rtf = 4.0 if opts.quick else 1.0
    print(f"3. soak: {n_soak} pass-bys at real-time factor {opts.soak_rtf:g}, 16 receivers")
    soak = bench_soak(env, n_soak, opts.soak_rtf)
    rc, wall, n_pass, n_full, n_bands, n_ok, n_blocks, out = soak
    lost_ok = rc == 0 and n_pass == n_soak and n_full == n_soak and n_ok == n_bands == 16 * n_soak
    print(f"   {wall:.0f} s wall: {n_blocks} velocity blocks, {n_full}/{n_soak} pass-bys with "
          f"every block, {n_ok}/{16 * n_soak} complete band results, status {rc} "
          f"({'PASS' if lost_ok else 'FAIL'}: no block lost)")
    if not lost_ok:
        print(out[-3000:])
    ok &= lost_ok
    delays = [2.0] if opts.quick else [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
    print(f"4. stop: SIGINT to exit, cold start at {delays} s after launch, and live")
    for live, delay, dt, rc, tb in bench_stop(env, delays, 8.0):
        clean = rc == 0 and not tb
        print(f"   {'live (factor 1.0)' if live else 'cold start'} at +{delay:g} s: stopped "
              f"in {dt:.2f} s (target <= 2 s: {'PASS' if dt <= 2.0 else 'MISS'}), status "
              f"{rc}{', traceback' if tb else ''} ({'PASS' if clean else 'FAIL'}: clean)")
        ok &= clean
    print("bench_graph: " + ("all correctness checks passed" if ok else "CHECK FAILED"))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
