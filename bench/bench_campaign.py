"""Benchmark of railvib_campaign: throughput on 1 and N Dask workers, Dask's per-item overhead.

Usage::

    python bench/bench_campaign.py [--quick] [--items N] [--workers W]

Items: single-coach pass-bys of the reference case (soft_passenger: one passenger coach, four
receivers at 0, 8, 16, 32 m), excitation ``total`` over two laps, speed and unevenness seed
drawn at random (one geometry, so the ground response is read from the warm cache). In one
run, on the same items:

1. **plain loop**: :func:`railvib_ros.campaign.items.run_item` called in this process, the first
   ``n_ref`` items (BLAS/OpenMP limited to one thread, as in a Dask worker) — the cost of an
   item without Dask;
2. **1 worker**: the same ``n_ref`` items through ``railvib_campaign``'s driver (NPZ written
   per item) on a LocalCluster of one process;
3. **W workers** (default 2): all N items (200; 24 with ``--quick``) on a second
   LocalCluster; 2 and 3 run in alternating chunks (4 rounds; 2 with ``--quick``), so that
   both see the same load of a shared machine;
4. **Dask alone**: N no-op tasks on the W-worker cluster (scheduling round trip per task).

Per-item overhead of Dask + outputs = (time of 2 − time of 1) / n_ref; the CPU time of each
item in its worker (``cpu_seconds``, load-independent) gives the throughput that idle cores
would reach (cores / CPU per item), which on a shared machine the wall clock cannot. Each
worker runs one item before its clock starts (imports, compiled kernels, cached ground
response loaded: the steady state of a long campaign); the driver's geometry warm-up is not
timed either. Each item runs on one core (``run_item``: no threads within an item), the
workers with :data:`railvib_ros.campaign.runner.WORKER_CONFIG` (no Dask profiler, glibc's own
heap trimming). Targets on this 2-core machine: W-worker throughput >= 1.7 x the 1-worker
throughput, and >= 2 items/s. Results of 2 equal those of 1 bit for bit (checked). Exits 1
only if an item failed or the results differ (timings depend on the machine's load).
"""

import argparse
import os
import sys
import tempfile
import time


def _spec(n):
    from railvib_ros.campaign import items as campaign
    return campaign.load_spec({
        "base": "soft_passenger",
        "grid": {"analysis.excitations": [["total"]], "simulation.laps": [2]},
        "random": {"n": n, "seed": 2015, "simulation.speed": {"uniform": [15.0, 45.0]},
                   "unevenness.seed": {"integers": [1, 100000]}}})


def _uncached(ground):
    """Return the equivalent support without its cache (the per-item cost before it)."""
    def support(*a, cache=True, **k):
        return ground.equivalent_support(*a, **k)
    return support


def _noop(x):
    return x


def _start(n_workers, warm_values):
    from distributed import Client

    from railvib_ros.campaign import items as campaign
    from railvib_ros.campaign.runner import local_cluster
    cluster = local_cluster(n_workers)
    client = Client(cluster)
    # steady state: imports, compiled kernels and the warm cache loaded in every worker
    # before the clock starts (a campaign of thousands amortises them)
    client.run(campaign.run_item, warm_values, False)
    return cluster, client


def _interleaved(n_workers, spec, items1, items_w, d1, dw, rounds):
    """Run items1 on 1 worker and items_w on W, in alternating chunks (the same load).

    Returns ``(seconds on 1, seconds on W, failures, no-op seconds on W)``.
    """
    import logging

    from railvib_ros.campaign.runner import run_campaign
    one = _start(1, items1[0].values)
    many = _start(n_workers, items1[0].values)
    t1 = tw = 0.0
    failures = {}
    try:
        for r in range(rounds):
            for (_, client), its, out, add in ((one, items1, d1, 1), (many, items_w, dw, 0)):
                chunk = its[r * len(its) // rounds:(r + 1) * len(its) // rounds]
                st = run_campaign(client, spec, chunk, out)
                failures.update(st["failures"])
                if add:
                    t1 += st["seconds"] - st["warm_seconds"]
                else:
                    tw += st["seconds"] - st["warm_seconds"]
        t0 = time.perf_counter()
        many[1].gather(many[1].map(_noop, range(len(items_w)), pure=False))
        t_noop = time.perf_counter() - t0
    finally:
        logging.getLogger("distributed").setLevel(logging.CRITICAL)   # shutdown races
        for cluster, client in (one, many):
            client.close()
            cluster.close()
    return t1, tw, failures, t_noop


def main(argv=None):
    """Run the benchmark; return the exit status."""
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--quick", action="store_true", help="24 items, 8 for the reference (CI)")
    p.add_argument("--items", type=int, default=200)
    p.add_argument("--workers", type=int, default=2)
    opts = p.parse_args(argv)
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = "1"            # as Dask's nanny sets them for its workers
    import numpy as np                   # after: BLAS reads them when loaded

    from railvib_ros.campaign import items as campaign
    n = 24 if opts.quick else opts.items
    n_ref = 8 if opts.quick else max(8, n // 5)
    spec = _spec(n)
    items, _ = campaign.expand(spec)
    t0 = time.perf_counter()
    campaign.warm_geometry(items[0].values)
    print(f"bench_campaign: {len(items)} single-coach pass-bys (4 receivers, total, 2 laps); "
          f"ground response warm in {time.perf_counter() - t0:.1f} s; {os.cpu_count()} cores, "
          f"load average {os.getloadavg()[0]:.1f}")
    campaign.run_item(items[0].values)                  # numba compiled / loaded here
    t0, c0 = time.perf_counter(), time.process_time()
    for it in items[:n_ref]:
        campaign.run_item(it.values)
    t_plain, c_plain = time.perf_counter() - t0, time.process_time() - c0
    print(f"  plain loop   : {n_ref} items in {t_plain:.2f} s = {t_plain / n_ref:.3f} s/item "
          f"(CPU {c_plain / n_ref:.3f} s/item)")
    # the same items with the equivalent support recomputed per item (before its cache)
    from railvib_ros.ground import layered as ground
    cached = ground.cached_equivalent_support
    ground.cached_equivalent_support = _uncached(ground)
    try:
        c0 = time.process_time()
        for it in items[:n_ref]:
            campaign.run_item(it.values)
        c_unc = time.process_time() - c0
    finally:
        ground.cached_equivalent_support = cached
    print(f"  plain loop, support recomputed per item: CPU {c_unc / n_ref:.3f} s/item; "
          f"cached support saves {(c_unc - c_plain) / n_ref:.3f} s/item "
          f"({c_unc / c_plain:.2f} x)")
    ok = True
    with tempfile.TemporaryDirectory() as d1, tempfile.TemporaryDirectory() as dw:
        t1, tw, failures, t_noop = _interleaved(opts.workers, spec, items[:n_ref], items,
                                                d1, dw, rounds=2 if opts.quick else 4)
        r1 = n_ref / t1
        print(f"  1 worker     : {n_ref} items in {t1:.2f} s = {r1:.2f} items/s "
              f"(Dask + NPZ overhead {(t1 - t_plain) / n_ref * 1e3:+.0f} ms/item)")
        rw = len(items) / tw
        print(f"  {opts.workers} workers    : {len(items)} items in {tw:.2f} s = "
              f"{rw:.2f} items/s, {rw / r1:.2f} x one worker (target >= 1.7: "
              f"{'PASS' if rw / r1 >= 1.7 else 'MISS'}); >= 2 items/s: "
              f"{'PASS' if rw >= 2 else 'MISS'}")
        print(f"  Dask alone   : {len(items)} no-op tasks in {t_noop:.2f} s = "
              f"{t_noop / len(items) * 1e3:.1f} ms/task on {opts.workers} workers")
        # load-independent: the CPU an item costs in a worker (its process, all threads)
        cpu = np.array([campaign.read_item(dw, it.digest)["cpu_seconds"] for it in items])
        wall = np.array([campaign.read_item(dw, it.digest)["seconds"] for it in items])
        ncpu = os.cpu_count() or 1
        print(f"  per item in a worker: CPU {np.median(cpu):.3f} s median (wall "
              f"{np.median(wall):.3f} s: the machine's load); {ncpu} idle cores would run "
              f"{ncpu / np.median(cpu):.2f} items/s (cores / CPU per item)")
        # the same from CPU time: W workers on W idle cores against one worker on one
        cpu1 = np.median([campaign.read_item(d1, it.digest)["cpu_seconds"]
                          for it in items[:n_ref]])
        rc = (min(opts.workers, ncpu) / np.median(cpu)) / (1.0 / cpu1)
        print(f"  CPU-based: 1 worker {cpu1:.3f} s/item, {opts.workers} workers "
              f"{np.median(cpu):.3f} s/item: {rc:.2f} x one worker on idle cores (target "
              f">= 1.7: {'PASS' if rc >= 1.7 else 'MISS'}); "
              f"{min(opts.workers, ncpu) / np.median(cpu):.2f} items/s (>= 2: "
              f"{'PASS' if min(opts.workers, ncpu) / np.median(cpu) >= 2 else 'MISS'})")
        if failures:
            print(f"  FAILED items: {list(failures.values())[:3]}")
            ok = False
        for it in items[:n_ref]:
            a = campaign.read_item(d1, it.digest, velocity=True)
            b = campaign.read_item(dw, it.digest, velocity=True)
            if not (np.array_equal(a["velocity"]["total"], b["velocity"]["total"])
                    and np.array_equal(a["bands"]["level_db"], b["bands"]["level_db"])):
                print(f"  item {it.digest}: 1-worker and {opts.workers}-worker results differ")
                ok = False
    print(f"  load average at the end {os.getloadavg()[0]:.1f}")
    if ok:
        print(f"  results of the {n_ref} reference items identical bit for bit on 1 and "
              f"{opts.workers} workers")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
