"""Benchmark of the coupling (S_vv at the receivers) against the full-matrix reference.

Times, in one run:

* ``spectral``: S_vv = |Σ_i Y_i F̃_i|²/T for the 300 sleepers of the default track and the 16
  receivers of ``config/soft_passenger_16_receivers.yaml``, given the effective sleeper
  mobilities (the coupling proper, paper Eq. 6; target ≤ 0.2 s);
* ``transfer``: building those mobilities on the bins of the padded record from the
  impulse responses (exact-distance ground mobilities, cached on disk by geometry; the
  transform of h, ``coupling.transfer_from_impulse``);
* ``reference``: the paper's Eq. (6) as written, Yᴴ S_FF Y with the full 1200 × 1200
  load-point matrix per frequency, on a subset of bins (extrapolated to all bins; each
  load point carries its sleeper's effective mobility and a quarter of its force);

checks that both give the same S_vv on the subset (rtol 1e-9) and prints the ratio; and

* ``streaming``: the block convolution the ground node runs live
  (``stream.SparseBlockConvolver``: per block, one batched product over the loaded
  sleepers), per block of ``stream.block_length`` samples, against
  ``coupling.BlockConvolver`` (every sleeper, every block) timed on the same blocks; both
  equal to ``coupling.convolve`` of the whole record (rtol 1e-9). The real-time budget of a
  block is block_length / fs.

``--quick`` (CI): 4 receivers, 4 reference bins.
"""

import argparse
import sys
import time

import numpy as np


def _best(fn, repeat):
    best, out = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def main(argv=None):
    """Run the benchmark; return 0 if equal and within the target, else 1."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="toy size for CI")
    args = ap.parse_args(argv)
    from railvib_ros.chain import coupling as cp
    from railvib_ros.chain.hybrid import Chain, load

    scn = load(None if args.quick else "soft_passenger_16_receivers")
    chain = Chain(scn)
    chain.table
    rec = chain.force_record("total")
    n_t, n_s = rec.forces.shape
    name, flat = scn.analysis.window_for("total")
    repeat = 1 if args.quick else 3
    chain.impulse_responses(rec)                               # ground (disk cache) and h
    n_fft = chain.n_fft(rec)

    def transfer():
        chain._transfers.clear()                 # recomputed (h and its transforms kept)
        return chain.transfer(rec)
    t_tr, y = _best(transfer, repeat)
    t_sp, (freqs, s_vv) = _best(lambda: cp.spectral_response(rec.forces, rec.fs, y, name,
                                                             flat, n_fft=n_fft), repeat)
    # reference: full load-point matrix per frequency (Eq. 6 as written)
    n_lp = rec.load_offsets.size
    w = cp.window(name, n_t, flat)
    f_s = np.fft.rfft(rec.forces * w[:, None], n=n_fft, axis=0)[:len(freqs)] / rec.fs
    n_ref = 4 if args.quick else 12
    ks = np.linspace(1, len(freqs) - 1, n_ref).astype(int)
    t_rec = n_fft / rec.fs
    ref = np.empty((n_ref, len(scn.receivers)))
    # (n_rec) × (n_ref, 1200): each load point carries its sleeper's mobility
    y_lp = [np.repeat(y[ks, j, :], n_lp, axis=1) for j in range(len(scn.receivers))]
    t0 = time.perf_counter()
    for a, k in enumerate(ks):
        f_lp = np.repeat(f_s[k], n_lp) / n_lp                  # (1200,) load-point forces
        s_ff = np.outer(f_lp.conj(), f_lp) / t_rec              # (1200, 1200) S_FF
        for j in range(len(scn.receivers)):
            y = y_lp[j][a]
            ref[a, j] = 2.0 * np.real(y.conj() @ s_ff @ y)      # Yᴴ S_FF Y, one-sided
    t_ref = (time.perf_counter() - t0) * len(freqs) / n_ref
    rel = np.max(np.abs(ref - s_vv[ks]) / np.abs(ref).max(axis=0))
    ok_eq = rel < 1e-9
    print(f"receivers {len(scn.receivers)}, sleepers {n_s}, load points {n_s * n_lp}, "
          f"bins {len(freqs)} (record {n_t / rec.fs:.2f} s zero-padded to T = {t_rec:.2f} s)")
    print(f"spectral S_vv (coupling)      {t_sp * 1e3:8.1f} ms   target 200 ms")
    print(f"transfer (h → Y_s on the bins) {t_tr * 1e3:8.1f} ms")
    print(f"reference Yᴴ S_FF Y (1200²)    {t_ref:8.1f} s  (extrapolated from {n_ref} bins)")
    print(f"ratio reference / spectral     {t_ref / t_sp:8.0f} x; "
          f"ratio reference / (spectral + transfer) {t_ref / (t_sp + t_tr):.0f} x")
    print(f"max relative difference        {rel:.2e}   {'EQUAL' if ok_eq else 'DIFFERENT'}")
    ok_t = args.quick or t_sp <= 0.2
    ok_stream = _bench_streaming(chain, rec, scn.stream.block_length)
    return 0 if ok_eq and ok_t and ok_stream else 1


def _bench_streaming(chain, rec, block_length):
    """Time the live block convolution per block; return True if equal to the offline one."""
    from railvib_ros.chain import coupling as cp
    from railvib_ros import stream
    h = chain.impulse_responses(rec)[0]
    starts = range(0, rec.forces.shape[0], block_length)
    t0 = time.perf_counter()
    sparse = stream.SparseBlockConvolver(h, block_length)
    t_setup = time.perf_counter() - t0

    def run(conv):
        conv.reset()
        t0 = time.perf_counter()
        v = np.vstack([conv.process(rec.forces[k:k + block_length]) for k in starts])
        return v, (time.perf_counter() - t0) / len(starts)
    dense = cp.BlockConvolver(h)
    run(dense)                                                 # its transforms, once
    v_d, t_d = run(dense)
    v_s, t_s = run(sparse)
    ref = cp.convolve(rec.forces, h)
    scale = np.abs(ref).max()
    rel = max(np.abs(v_s - ref).max(), np.abs(v_d - ref).max()) / scale
    budget = block_length / rec.fs
    print(f"streaming, {h.shape[2]} receivers, blocks of {block_length} samples "
          f"(real-time budget {budget * 1e3:.0f} ms per block)")
    print(f"  SparseBlockConvolver        {t_s * 1e3:8.2f} ms per block "
          f"({budget / t_s:.0f}x real time; set-up {t_setup:.2f} s)")
    print(f"  reference BlockConvolver    {t_d * 1e3:8.2f} ms per block; ratio {t_d / t_s:.1f} x")
    print(f"  max relative difference to coupling.convolve {rel:.2e}   "
          f"{'EQUAL' if rel < 1e-9 else 'DIFFERENT'}")
    return rel < 1e-9


if __name__ == "__main__":
    sys.exit(main())
