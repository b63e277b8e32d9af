"""Benchmark of the offline prediction: warm (cached ground table), cold, and Table 4.

Times, in one run:

* ``warm``: ``predict()`` of the default scenario (3 excitations, 300 sleepers,
  4 receivers) with the ground table in the disk cache; bands only and with the velocity
  time series (target ≤ 2 s);
* ``cold``: the same in a fresh process with an empty cache directory, i.e. including the
  ground mobilities at the exact load-point distances (target ≤ 10 s);
* ``reference``: a naive per-frequency loop over the sleepers (the transform of each
  impulse response at the bin, Σ_m h[m] e^{-iω(m - lead)/fs}, times F̃_i, summed in
  Python) for the same S_vv on a subset of bins, extrapolated; equality (rtol 1e-9);
* ``table4``: ``railvib_study table4`` (15 cases, 2 worker processes; target ≤ 60 s);
* ``train``: warm ``predict()`` of a whole train, ``soft_emu8`` (8-car multiple unit,
  32 axles, 190 m, 40 m/s: 329 bays, 806 modes, 987 sleepers, 4 receivers; target ≤ 15 s),
  with its ratio to the warm default prediction timed above, and its CPU time (both
  threads), which a loaded machine inflates less than the wall time. Its ground cache is
  filled by a first run (several minutes cold: ~10 000 distances up to 300 m).

``--quick`` (CI): one warm repeat, the cold run and Table 4 reduced to 2 cases, and the
train section on a one-coach consist (the default geometry, so the ground cache is warm).
"""

import argparse
import os
import subprocess
import sys
import tempfile
import time

import numpy as np


def _cold(quick):
    """Time predict() in a fresh process with an empty cache; return seconds."""
    code = ("import time; t0 = time.perf_counter(); "
            "from railvib_ros.chain.prediction import predict; p = predict(None); "
            "print(time.perf_counter() - t0); "
            "print(p.timings.get('mobility', 0.0))")
    with tempfile.TemporaryDirectory() as d:
        env = dict(os.environ, RAILVIB_CACHE_DIR=d)
        out = subprocess.run([sys.executable, "-c", code], env=env, check=True,
                             capture_output=True, text=True).stdout.split()
    return float(out[0]), float(out[1])


def main(argv=None):
    """Run the benchmark; return 0 if all checks pass."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="toy size for CI")
    ap.add_argument("--no-cold", action="store_true")
    ap.add_argument("--no-table4", action="store_true")
    ap.add_argument("--no-train", action="store_true")
    args = ap.parse_args(argv)
    from railvib_ros.chain import coupling as cp
    from railvib_ros.chain.hybrid import Chain, load
    from railvib_ros.chain.prediction import predict
    from railvib_ros.chain import study

    predict(None, velocity=False)                               # fill the cache, JIT
    repeat = 1 if args.quick else 3
    warm_b = min(_timed(lambda: predict(None, velocity=False)) for _ in range(repeat))
    warm_v = min(_timed(lambda: predict(None)) for _ in range(repeat))
    print(f"warm predict, bands only          {warm_b:6.2f} s   target 2 s")
    print(f"warm predict, bands + velocity    {warm_v:6.2f} s")
    ok = True
    # reference: naive per-frequency loop over the load points
    scn = load(None)
    chain = Chain(scn)
    rec = chain.force_record("total")
    name, flat = scn.analysis.window_for("total")
    y = chain.transfer(rec)
    n_fft = chain.n_fft(rec)
    freqs, s_vv = cp.spectral_response(rec.forces, rec.fs, y, name, flat, n_fft=n_fft)
    w = cp.window(name, rec.forces.shape[0], flat)
    f_s = np.fft.rfft(rec.forces * w[:, None], n=n_fft, axis=0)[:len(freqs)] / rec.fs
    h, _ = chain.impulse_responses(rec)
    lead = chain.impulse_lead(rec.fs)
    n_ref = 3 if args.quick else 10
    ks = np.linspace(10, len(freqs) - 1, n_ref).astype(int)
    t0 = time.perf_counter()
    ref = np.zeros((n_ref, len(scn.receivers)))
    m = np.arange(h.shape[0]) - lead
    for a, k in enumerate(ks):
        e = np.exp(-2j * np.pi * k * m / n_fft)          # the transform of h at bin k
        for j in range(len(scn.receivers)):
            acc = 0j
            for i in range(len(rec.sleeper_x)):
                acc += np.dot(h[:, i, j], e) * f_s[k, i]
            ref[a, j] = 2.0 * abs(acc) ** 2 / (n_fft / rec.fs)
    t_ref = (time.perf_counter() - t0) * len(freqs) / n_ref
    err = np.max(np.abs(ref - s_vv[ks]) / np.abs(ref).max(axis=0))
    print(f"reference per-frequency loop      {t_ref:6.0f} s   (S_vv of one excitation, "
          f"extrapolated from {n_ref} bins); ratio {t_ref / warm_b * 3:.0f} x per excitation")
    print(f"max relative difference to S_vv   {err:8.1e}  "
          f"{'EQUAL' if err < 1e-9 else 'DIFFERENT'} (tolerance 1e-9)")
    ok &= err < 1e-9 and (args.quick or warm_b <= 2.0)
    if not args.no_cold:
        cold, t_table = _cold(args.quick)
        print(f"cold predict (empty cache)        {cold:6.2f} s   target 10 s "
              f"(exact-distance ground mobilities {t_table:.2f} s)")
        ok &= args.quick or cold <= 10.0
    if not args.no_table4:
        cases = (study.CASES[0], study.CASES[-1]) if args.quick else study.CASES
        t0 = time.perf_counter()
        res, tim = study.table4(cases, workers=2)
        t4 = time.perf_counter() - t0
        print(f"Table 4, {len(cases)} cases, 2 workers     {t4:6.2f} s   target 60 s")
        ok &= args.quick or t4 <= 60.0
    if not args.no_train:
        _train(args.quick, warm_v)
    print("OK" if ok else "FAILED a target or an equality check")
    return 0 if ok else 1


def _train(quick, warm_ref):
    """Warm predict() of the emu8 train (quick: one coach); print time and ratio."""
    from railvib_ros.chain.prediction import predict
    cfg, over = ("soft_passenger", {"vehicle.consist": ["coach"]}) if quick else ("soft_emu8",
                                                                                  None)
    pred = predict(cfg, over)                                   # fill the ground cache
    best, cpu = float("inf"), 0.0
    for _ in range(1 if quick else 2):
        c0 = time.process_time()
        best = min(best, _timed(lambda: predict(cfg, over)))
        cpu = time.process_time() - c0
    veh = pred.scenario.vehicle_params()
    print(f"warm predict, train {veh.name} ({veh.n_axles} axles, {veh.length:.0f} m, "
          f"{pred.scenario.speed:g} m/s, {len(pred.scenario.receivers)} receivers) "
          f"{best:6.2f} s   target 15 s; {cpu:.2f} s CPU; ratio {best / warm_ref:.1f} x the "
          "default warm predict")


def _timed(fn):
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


if __name__ == "__main__":
    sys.exit(main())
