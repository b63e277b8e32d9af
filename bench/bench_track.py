"""Benchmark of the vehicle/track time-domain model (railvib_ros.track.model.simulate).

Times, on one core (BLAS limited to one thread):

* the 4-lap passenger run (60 bays, modes to 3 kHz, 25 m/s, unevenness and axle loads,
  5.76 s simulated) once warm, best of several runs, and its real-time factor;
* the reference in the same run: the numpy twin of the step loop (same maths, one vectorised
  numpy step at a time), with an equality check, so the speed-up survives a noisy machine;
* a fresh interpreter doing the same run, with the numba cache as it is and with an empty
  cache (compilation included).

* the summation route (section "routes"): the same 4-lap run with the kernel forced onto its
  sums by Bloch wavenumber (the route ``_bloch_sums_pay`` does not take for it), ratio and
  equality;
* a whole train (section "train"): the 8-car multiple unit ``emu8`` (32 axles, 190 m) at
  40 m/s on its sized circle (329 bays, 806 modes to 3 kHz, dt = 0.25 ms, 2 laps: 9.9 s
  simulated), smooth and rough, warm, with the ratio to the 4-axle run above timed in the
  same process (target <= 5 s each on one core) and, smooth, the other summation route
  (plain sums over the whole shapes) as a reference; at toy size (``--quick``: two
  coaches) also its equality with the numpy twin;
* whole predictions (section "predict", full size only): warm ``predict`` of ``soft_emu8``
  (4 receivers; target <= 15 s) with the warm ``predict`` of the default scenario timed in
  the same run as its reference (the emu8 ground cache is filled by a first, untimed run:
  minutes when it is cold).

Also prints the checks a reader wants beside the times: static deflection against the beam on
elastic foundation, the sleeper-passing line, and what a 800 Hz mode cut-off does to the
smooth-track rail displacement spectrum.

Usage: ``python3 bench/bench_track.py [--quick]`` (``--quick``: toy size, for CI).
"""

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")  # one core: set before numpy loads BLAS
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import argparse  # noqa: E402
import math  # noqa: E402
import resource  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from railvib_ros.track import _kernels  # noqa: E402
from railvib_ros.track import model as track_mod  # noqa: E402
from railvib_ros.track.model import (TrackParams, VehicleParams,  # noqa: E402
                                     boef_deflection, laps_for, simulate)
from railvib_ros.track.unevenness import Unevenness  # noqa: E402


def _best(func, repeat):
    """Best wall time (s) of ``repeat`` calls and the last result."""
    best, out = math.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = func()
        best = min(best, time.perf_counter() - t0)
    return best, out


def _on_route(bloch, func):
    """Call ``func`` with the kernel forced onto one summation route (True: Bloch sums)."""
    chosen = track_mod._bloch_sums_pay
    track_mod._bloch_sums_pay = lambda *a: bloch
    try:
        return func()
    finally:
        track_mod._bloch_sums_pay = chosen


def _route_of(func):
    """Call ``func``; return its result and whether the kernel summed by Bloch wavenumber."""
    chosen = track_mod._bloch_sums_pay
    seen = []

    def spy(*a):
        seen.append(chosen(*a))
        return seen[-1]
    track_mod._bloch_sums_pay = spy
    try:
        out = func()
    finally:
        track_mod._bloch_sums_pay = chosen
    return out, bool(seen and seen[-1])  # not asked (no uniform circle): plain sums


def _max_diff(a, b):
    """Largest contact or sleeper force difference of two results, / their peak force."""
    return max(np.max(np.abs(a.contact_forces - b.contact_forces)),
               np.max(np.abs(a.sleeper_forces - b.sleeper_forces))) / np.max(
        np.abs(a.contact_forces))


def _fresh_process(kind, env_extra):
    """Wall time and CPU time (s) of a fresh interpreter doing the ``kind`` run once.

    The CPU time (user + system of the child) is what a quiet machine's wall time would be;
    the wall time also counts the other processes competing for the cores.
    """
    env = dict(os.environ)
    env.update(env_extra)
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run([sys.executable, os.path.abspath(__file__), "--fresh", kind], check=True,
                   env=env)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def _bands(x, fs, centres):
    spec = np.abs(np.fft.rfft(np.hanning(x.size) * x)) ** 2
    f = np.fft.rfftfreq(x.size, 1.0 / fs)
    return np.array([10 * np.log10(spec[(f >= c * 10 ** -0.05) & (f < c * 10 ** 0.05)].sum())
                     for c in centres])


def main(argv=None):
    """Run the benchmark and print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="toy size (CI)")
    parser.add_argument("--fresh", choices=("quick", "full"),
                        help="internal: the run timed in a fresh process")
    args = parser.parse_args(argv)
    if args.fresh:
        _fresh_run(args.fresh)
        return 0
    if args.quick:
        track = TrackParams(n_bays=24, mode_cutoff=1500.0)
        vehicle = VehicleParams(name="single", axle_positions=(0.0,), axle_loads=(1e5,),
                                wheelset_mass=1200.0, contact_stiffness=2.42e9)
        laps, repeat = 1, 2
    else:
        track, vehicle, laps, repeat = TrackParams(), VehicleParams.passenger(), 4, 5
    rough = Unevenness.default(seed=1)
    run = dict(speed=25.0, laps=laps, unevenness=rough, static_loads=True)
    print(f"numba installed: {_kernels.HAVE_NUMBA}")
    simulate(track, vehicle, **dict(run, laps=1))  # warm-up (compilation, caches)
    cpu0 = time.process_time()
    t_fast, fast = _best(lambda: simulate(track, vehicle, **run), repeat)
    cpu_mean = (time.process_time() - cpu0) / repeat
    t_ref, ref = _best(lambda: simulate(track, vehicle, kernel="numpy", **run), 1)
    simulated = fast.time[-1] + 1.0 / fast.fs
    scale = np.max(np.abs(ref.contact_forces))
    diff = max(np.max(np.abs(fast.contact_forces - ref.contact_forces)),
               np.max(np.abs(fast.sleeper_forces - ref.sleeper_forces))) / scale
    print(f"run: {track.n_bays} bays, {fast.n_modes} modes <= {track.mode_cutoff:g} Hz, "
          f"{vehicle.n_axles} axles, {simulated:.2f} s simulated, dt = {fast.dt * 1e3:.3f} ms")
    print(f"warm wall time (best of {repeat}): {t_fast:.3f} s = "
          f"{simulated / t_fast:.1f} x real time (mean CPU {cpu_mean:.3f} s)")
    print(f"reference (numpy twin, same maths): {t_ref:.3f} s; ratio {t_ref / t_fast:.1f} x; "
          f"max difference {diff:.1e} of the peak force")
    ok = diff < 1e-9  # same maths, different order of additions: rounding only
    print(f"equality check: {'OK' if ok else 'FAILED'}")
    if not ok:
        return 1
    if not _routes(track, vehicle, run, t_fast, repeat):
        return 1
    kind = "quick" if args.quick else "full"
    w_cached, c_cached = _fresh_process(kind, {})
    with tempfile.TemporaryDirectory() as cache:
        w_cold, c_cold = _fresh_process(kind, {"NUMBA_CACHE_DIR": cache})
    print(f"fresh process (imports + run): {w_cached:.2f} s wall ({c_cached:.2f} s CPU) with "
          f"the numba cache, {w_cold:.2f} s wall ({c_cold:.2f} s CPU) with an empty cache "
          "(compilation included)")
    print(f"load average now: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    if not _train(args.quick, t_fast):
        return 1
    if args.quick:
        return 0
    _predict()

    smooth = simulate(track, vehicle, speed=25.0, laps=4)
    u = smooth.rail_displacement(18.0)
    circ = track.circumference
    refu = sum(boef_deflection(np.mod(smooth.wheel_x[:, 0] - a - 18.0 + circ / 2, circ)
                               - circ / 2, track, p)
               for a, p in zip(vehicle.axle_positions, vehicle.axle_loads))
    print(f"static deflection peak: {u.max() * 1e3:.3f} mm (BOEF {refu.max() * 1e3:.3f} mm), "
          f"max deviation {np.max(np.abs(u - refu)) / refu.max() * 100:.2f} % of the peak")
    total = sum(vehicle.axle_loads)
    s = smooth.sleeper_forces.sum(axis=1) / total - 1.0
    print(f"sum of sleeper forces / axle loads - 1: {s.min() * 100:+.3f} % .. "
          f"{s.max() * 100:+.3f} %")
    fc = smooth.contact_forces[:, 0] - smooth.contact_forces[:, 0].mean()
    spec = np.abs(np.fft.rfft(fc)) * 2 / fc.size
    f = np.fft.rfftfreq(fc.size, 1 / smooth.fs)
    band = (f > 2) & (f < 500)
    k = np.argmax(spec[band])
    print(f"smooth-track contact force: largest line {f[band][k]:.2f} Hz "
          f"({spec[band][k]:.0f} N amplitude); v/spacing = {25.0 / 0.6:.2f} Hz")
    centres = 10.0 ** (np.arange(4, 25) / 10.0)
    lv = {}
    for cut in (800.0, 3000.0, math.inf):
        r = simulate(TrackParams(mode_cutoff=cut), vehicle, speed=25.0, laps=4)
        lv[cut] = _bands(r.rail_displacement(18.3), r.fs, centres)
    print("smooth-track rail displacement (x = 18.3 m), one-third octave bands, "
          "level re all modes, dB:")
    print("  band Hz " + " ".join(f"{c:6.1f}" for c in centres))
    print("  800 Hz  " + " ".join(f"{d:6.1f}" for d in lv[800.0] - lv[math.inf]))
    print("  3 kHz   " + " ".join(f"{d:6.1f}" for d in lv[3000.0] - lv[math.inf]))
    return 0


def _routes(track, vehicle, run, t_fast, repeat):
    """Time the run above on the route not chosen; print the ratio; return the check."""
    fast, chosen = _route_of(lambda: simulate(track, vehicle, **run))
    t_other, other = _best(
        lambda: _on_route(not chosen, lambda: simulate(track, vehicle, **run)), repeat)
    diff = _max_diff(fast, other)
    names = {True: "Bloch sums", False: "plain sums"}
    ok = diff < 1e-12  # same modes, other order of additions (test_track.py: 1e-12)
    print(f"routes: chosen {names[chosen]} {t_fast:.3f} s; {names[not chosen]} "
          f"{t_other:.3f} s (best of {repeat}), ratio {t_other / t_fast:.2f}; max difference "
          f"{diff:.1e} of the peak force ({'OK' if ok else 'FAILED'})")
    return ok


def _predict():
    """Warm predict() of soft_emu8 against the warm default predict(), same run."""
    from railvib_ros.chain.prediction import predict
    times = {}
    for cfg in ("soft_passenger", "soft_emu8"):
        predict(cfg)  # fills the ground cache (minutes for emu8 when cold), JIT
        best, cpu = math.inf, math.inf
        for _ in range(2):
            c0 = time.process_time()
            t0 = time.perf_counter()
            pred = predict(cfg)
            best = min(best, time.perf_counter() - t0)
            cpu = min(cpu, time.process_time() - c0)
        times[cfg] = best
        veh = pred.scenario.vehicle_params()
        print(f"predict {cfg} ({veh.n_axles} axles, {len(pred.scenario.receivers)} "
              f"receivers), warm, best of 2: {best:.2f} s wall ({cpu:.2f} s CPU, two threads)")
    print(f"  soft_emu8 / soft_passenger: {times['soft_emu8'] / times['soft_passenger']:.1f} x;"
          " target 15 s for soft_emu8")


def _train(quick, t_ref):
    """Time a whole train (emu8; quick: two coaches, 1.5 kHz modes); return the check."""
    if quick:
        train = VehicleParams.consist(["coach", "coach"])
        base = TrackParams(mode_cutoff=1500.0)
    else:
        train, base = VehicleParams.consist("emu8"), TrackParams()
    track = TrackParams(n_bays=base.sized_for(train), mode_cutoff=base.mode_cutoff)
    laps = laps_for(train, track)
    print(f"train: {train.name}, {train.n_axles} axles, {train.length:.1f} m, 40 m/s, "
          f"{track.n_bays} bays (sized_for), {laps} laps (laps_for)")
    ok = True
    for label, rough in (("smooth", None), ("rough", Unevenness.default(seed=1))):
        run = dict(speed=40.0, laps=laps, unevenness=rough)
        cpu0 = time.process_time()
        t, (res, bloch) = _best(lambda: _route_of(lambda: simulate(track, train, **run)),
                                1 if quick else 2)
        cpu = (time.process_time() - cpu0) / (1 if quick else 2)
        print(f"  {label}: {res.n_modes} modes, {res.time.size} samples, dt = "
              f"{res.dt * 1e3:.3f} ms: {t:.2f} s wall (mean CPU {cpu:.2f} s), "
              f"{t / t_ref:.1f} x the 4-axle run; target 5 s")
        if rough is None:  # the other summation route as a reference (one run)
            t_o, other = _best(
                lambda: _on_route(not bloch, lambda: simulate(track, train, **run)), 1)
            diff = _max_diff(res, other)
            ok &= diff < 1e-12
            print(f"    route {'Bloch' if bloch else 'plain'} sums; the "
                  f"{'plain' if bloch else 'Bloch'} sums take {t_o:.2f} s, ratio "
                  f"{t_o / t:.2f}; max difference {diff:.1e} of the peak force")
    if quick:  # equality with the numpy twin (same maths; ~20 x slower, so at toy size)
        short = dict(speed=40.0, laps=1, unevenness=Unevenness.default(seed=1))
        a = simulate(track, train, **short)
        b = simulate(track, train, kernel="numpy", **short)
        diff = _max_diff(a, b)
        ok = diff < 1e-9
        print(f"  numpy twin: max difference {diff:.1e} of the peak force "
              f"({'OK' if ok else 'FAILED'})")
    return ok


def _fresh_run(kind):
    """Body of the fresh-process timing: the same run as the benchmark, once."""
    if kind == "quick":
        track = TrackParams(n_bays=24, mode_cutoff=1500.0)
        vehicle = VehicleParams(name="single", axle_positions=(0.0,), axle_loads=(1e5,),
                                wheelset_mass=1200.0, contact_stiffness=2.42e9)
        laps = 1
    else:
        track, vehicle, laps = TrackParams(), VehicleParams.passenger(), 4
    simulate(track, vehicle, speed=25.0, laps=laps, unevenness=Unevenness.default(seed=1))


if __name__ == "__main__":
    sys.exit(main())
