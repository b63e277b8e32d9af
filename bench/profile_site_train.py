"""Memory and time of one train of a site, stage by stage (what a whole train costs).

For one train of ``config/site_demo.yaml`` (``--vehicle``, ``--speed``; ``--set`` overrides
the scenario, e.g. ``--set simulation.laps=4 --set ground.table_max_distance=494``) runs
the stages of :func:`railvib_ros.site.world.train_velocity` one after the other and prints, per
stage, its wall time and the peak of the memory numpy and Python hold during it
(tracemalloc: every array; not the interpreter or library code), with the sizes that set
it: sleepers, distinct load-point distances, the fine Bessel grid of the ground's reach.

Stages: the train's chain (support, circle sized for it, laps); the track model (circular
track, unwrapped onto the straight one); the exact-distance ground mobilities (every
sleeper-receiver distance; on a cold cache: ``RAILVIB_CACHE_DIR`` is a fresh temporary
directory unless ``--warm``); the impulse responses; the block convolution (padded
forces, as :func:`railvib_ros.site.world.train_velocity`). ``--before`` (a diagnostic) also
builds the fine-grid Bessel matrix of the mobilities in one piece, as each of the two
frequency-range threads did before it was built in blocks of radii.

Measured (2-core shared machine, load 5-7, cold cache): ``emu8`` at 30 m/s, 2 laps, 300 m
reach: 987 sleepers, 10 045 distances on a 40 736-node Bessel grid, the one-piece matrix
6.2 GB (twice at once), in blocks 0.8 GB for the whole mobility stage (69 s); a locomotive
with 10 freight wagons at 20 m/s, 390 m: 1284 sleepers, 12 879 distances, 1.0 GB (111 s);
peak RSS 2.0 GB.
"""

import argparse
import os
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

CONFIG = Path(__file__).resolve().parents[1] / "config" / "site_demo.yaml"


def _stage(name, fn, rows):
    tracemalloc.reset_peak()
    base = tracemalloc.get_traced_memory()[0]
    t0 = time.perf_counter()
    out = fn()
    dt = time.perf_counter() - t0
    peak = tracemalloc.get_traced_memory()[1] - base
    rows.append((name, dt, peak))
    print(f"  {name:34s} {dt:8.2f} s   peak {peak / 2 ** 20:9.1f} MB", flush=True)
    return out


def main(argv=None):
    """Profile one train; return 0."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vehicle", default="emu8")
    ap.add_argument("--speed", type=float, default=30.0)
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE")
    ap.add_argument("--warm", action="store_true", help="use the configured cache")
    ap.add_argument("--before", action="store_true",
                    help="also the one-piece Bessel matrix (memory before the fix)")
    args = ap.parse_args(argv)
    if not args.warm:
        import atexit
        import shutil
        cold = tempfile.mkdtemp(prefix="railvib_profile_")
        atexit.register(shutil.rmtree, cold, True)     # removed at exit
        os.environ["RAILVIB_CACHE_DIR"] = cold
    import numpy as np

    from railvib_ros.site import world as site, traffic
    from railvib_ros.chain import coupling, hybrid
    from railvib_ros.cli.predict import parse_overrides
    from railvib_ros.config import load_scenario
    scn = load_scenario(CONFIG, parse_overrides(args.set) or None)
    tr = traffic.Train(0.0, args.vehicle, args.speed, 1)
    tracemalloc.start()
    rows = []
    print(f"{args.vehicle} at {args.speed:g} m/s, {' '.join(args.set) or 'site_demo'}")
    world = _stage("site chain (support)", lambda: site.SiteWorld(scn, 1.0), rows)
    shared = world.shared
    tscn = traffic.train_scenario(scn, tr, shared)
    chain = _stage("train chain", lambda: hybrid.Chain(tscn), rows)
    print(f"    {chain.track.n_bays} bays, {chain.laps} laps, "
          f"straight track {(chain.laps + 1) * chain.track.circumference:.0f} m, reach "
          f"{tscn.ground.table_max_distance:g} m (Bessel grid max radius "
          f"{chain.ground.quadrature.max_radius:g} m)")
    rec = _stage("track model + unwrap", lambda: chain.force_record("total"), rows)
    n_t, n_s = rec.forces.shape
    u = coupling._distances(rec.sleeper_x, rec.load_offsets,
                            np.asarray(scn.receivers.xy, dtype=float))[0]
    print(f"    {n_t} samples x {n_s} sleepers ({rec.forces.nbytes / 2 ** 20:.0f} MB), "
          f"{u.size} distinct distances")
    if args.before:
        from railvib_ros.ground import _kernels as _k
        g = chain.ground

        def one_piece():
            q = g.quadrature
            f = np.array([1.0, scn.ground.table_max_frequency])
            kmax = g._k_max(f, 0.5 * scn.ground.load_diameter)
            dk = q.step_phase / q.max_radius
            kf, w = g._grid(f.min(), f.max(), kmax.max(), dk, q.far_step_phase / q.max_radius)
            print(f"    fine Bessel grid {kf.size} nodes x {u.size} distances")
            return _k.hankel_matrix(kf, w, u, 0.5 * scn.ground.load_diameter).shape
        _stage("one-piece Bessel matrix (before)", one_piece, rows)
    base = world.base
    _stage("exact-distance mobilities", lambda: base._grid_mobility(
        rec.fs, rec.sleeper_x, rec.load_offsets), rows)
    h, _ = _stage("impulse responses", lambda: base.impulse_responses(rec), rows)
    pad = int(round(hybrid.IMPULSE_SECONDS * rec.fs))

    def convolution():
        forces = np.concatenate([rec.forces, np.zeros((pad, n_s))])
        return coupling.convolve_blocks(forces, h, lead=base.impulse_lead(rec.fs),
                                        spectra={})
    _stage("block convolution (padded forces)", convolution, rows)
    import resource
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2 ** 10
    print(f"  peak RSS of the process {rss:.0f} MB; passage {rec.passage_time:.2f} s, "
          f"record {n_t / rec.fs:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
