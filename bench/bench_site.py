"""Benchmark of the offline continuous site (``railvib_site``): real-time factor.

Times, in one run (ground cache warm: a first, untimed site of one train fills it and
compiles the track kernel; then each whole train's first computation, which builds its
geometry's exact-distance ground mobilities on a cold cache, is timed and reported apart):

* ``site``: :func:`railvib_ros.site.world.run_site` of ``config/site_demo.yaml`` (4 channels,
  8 trains of which two whole trains, ``emu8`` and a locomotive with 10 freight wagons;
  quiet rural noise, 4.5 Hz geophones, 24 bit at 1 kHz) for ``--duration`` s, then
  :func:`railvib_ros.io.seismo.write_site` (miniSEED, StationXML, events); target ≥ 20×
  real time;
* ``reference``: ``predict()`` of the same scenario, total excitation with velocity (one
  pass-by by the chain every train goes through), so the per-train cost is printed as a
  ratio to it and timings on a loaded machine still compare;
* per train (a fresh world, warm cache): its compute time (track model + convolution,
  what the live world's worker does ``LOOKAHEAD`` = 60 s ahead) against its pass-by
  record's duration; and the peak resident memory of the process;
* the whole trains in the live world's worker (a spawned, niced process, as
  ``ground_propagation`` runs it ``LOOKAHEAD`` = 60 s ahead): in time at factor 1?

``--cold``: a fresh temporary cache directory (first-run cost of every geometry).
``--quick`` (CI): 60 s of site (one single car, the default 100 m reach), no target.
"""

import argparse
import sys
import tempfile
import time
from pathlib import Path

CONFIG = Path(__file__).resolve().parents[1] / "config" / "site_demo.yaml"


def _live_worker(scn, duration, ks, world):
    """Time the whole trains in the live world's worker: a spawned process, niced.

    As ``nodes/_site_world.py`` runs it at real-time factor > 0 (``WORKER_NICE``), one
    train at a time, each submitted ``LOOKAHEAD`` s of site time before it is due; the
    first call also builds the worker's world (its ground responses from the cache).
    """
    import multiprocessing
    import os
    from concurrent.futures import ProcessPoolExecutor

    try:
        from railvib_ros.nodes._site_world import LOOKAHEAD, WORKER_NICE
    except ImportError:      # no rclpy: no live world either
        print("  live worker: rclpy not installed, skipped")
        return
    from railvib_ros.site.world import compute_train_in_worker
    with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn"),
                             initializer=os.nice, initargs=(WORKER_NICE,)) as ex:
        for k in ks:
            t0 = time.perf_counter()
            part = ex.submit(compute_train_in_worker, dict(scn.values), duration, k).result()
            dt = time.perf_counter() - t0
            print(f"  live worker (nice +{WORKER_NICE}), train {k} "
                  f"{world.trains[k].vehicle[:24]}: {dt:5.1f} s for a "
                  f"{part[2] / world.fs:4.1f} s record, lookahead {LOOKAHEAD:g} s: "
                  f"{'in time' if dt < LOOKAHEAD else 'LATE'} at real-time factor 1")


def main(argv=None):
    """Run the benchmark; return 0 if the checks pass."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="toy size for CI")
    ap.add_argument("--duration", type=float, default=600.0, help="site duration, s")
    ap.add_argument("--cold", action="store_true", help="fresh temporary ground cache")
    args = ap.parse_args(argv)
    if args.cold:
        import atexit
        import os
        import shutil
        cold = tempfile.mkdtemp(prefix="railvib_bench_site_")
        atexit.register(shutil.rmtree, cold, True)     # removed at exit
        os.environ["RAILVIB_CACHE_DIR"] = cold
    import resource

    from railvib_ros.config import load_scenario
    from railvib_ros.chain.prediction import predict
    from railvib_ros.site.world import SiteWorld, run_site
    duration = 60.0 if args.quick else args.duration
    # --quick: one single car, which needs only the default reach of the ground
    scn = load_scenario(CONFIG, {"ground.table_max_distance": 100.0} if args.quick else None)
    t0 = time.perf_counter()
    run_site(scn.with_overrides({"traffic.times": [1.0], "traffic.vehicles": ["passenger"],
                                 "traffic.speeds": [25.0], "traffic.wheel_flats": []}),
             15.0)  # warm caches, JIT
    print(f"warm-up (one single car, its geometry's ground cache, numba) "
          f"{time.perf_counter() - t0:6.1f} s")
    world = SiteWorld(scn, duration)
    whole = [k for k, tr in enumerate(world.trains) if "+" in tr.vehicle
             or tr.vehicle == "emu8"]
    for k in whole:   # first computation of each whole train: its geometry's ground cache
        t0 = time.perf_counter()
        world.compute_train(k)
        print(f"first run of {world.trains[k].vehicle[:40]}: "
              f"{time.perf_counter() - t0:6.1f} s (ground mobilities if not cached, "
              f"impulse responses, track model, convolution)")
    t0 = time.perf_counter()
    predict(scn, excitations=["total"])
    ref = time.perf_counter() - t0
    t0 = time.perf_counter()
    rec = run_site(scn, duration)
    t_site = time.perf_counter() - t0
    t0 = time.perf_counter()
    try:
        from railvib_ros.io import seismo
        with tempfile.TemporaryDirectory() as d:
            seismo.write_site(rec, d)
        t_write = time.perf_counter() - t0
    except ImportError:
        t_write = float("nan")
    total = t_site + (0.0 if t_write != t_write else t_write)
    n_tr = max(len(rec.trains), 1)
    print(f"reference predict (total + velocity)  {ref:6.2f} s")
    print(f"site {duration:g} s, {len(rec.channels)} channels, {len(rec.trains)} trains: "
          f"{t_site:6.2f} s compute + {t_write:5.2f} s files")
    print(f"  trains {rec.timings['trains']:6.2f} s ({rec.timings['trains'] / n_tr / ref:4.2f}"
          f" x reference per train), instruments + noise {rec.timings['instruments']:5.2f} s")
    factor = duration / total
    print(f"real-time factor {factor:6.1f} x   target 20 x")
    fresh = SiteWorld(scn, duration)
    for k, tr in enumerate(fresh.trains):
        t0 = time.perf_counter()
        part = fresh.compute_train(k)
        dt = time.perf_counter() - t0
        print(f"  train {k} {tr.vehicle[:32]:32s} {tr.speed:4.0f} m/s: {dt:5.2f} s compute "
              f"for a {part[2] / fresh.fs:5.1f} s record ({part[5]:5.2f} s passage; "
              f"{part[2] / fresh.fs / dt:5.1f} x real time)")
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2 ** 10
    print(f"peak resident memory of the process {rss:6.0f} MB")
    if whole:
        _live_worker(scn, duration, whole, fresh)
    ok = args.quick or factor >= 20.0
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
