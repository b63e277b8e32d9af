"""Benchmark of the layered-ground model: MobilityTable cold, from cache, and references.

Run ``python3 bench/bench_ground.py`` (full size: the soft-ground table, 501 distances
0–100 m × 500 frequencies 0.5–250 Hz) or ``--quick`` (toy size, for CI).  Single core:
the BLAS thread count is pinned to 1 before numpy is imported.

Printed, all in the same run so that ratios survive a noisy machine:

* cold table time and cost per frequency (all distances at once);
* time to load the same table from the on-disk cache;
* the table with both components, vertical and radial (``components=("z", "r")``, one
  stiffness solve), cold: time and ratio to the vertical table (target ≤ 1.6×), and
  that its vertical part equals the vertical table;
* reference 1, a straightforward per-frequency loop (ĝ on the full fine grid, J0(k r)
  evaluated anew for every frequency, no coarse grid or tail thinning): time per
  frequency and its largest difference from the fast path;
* reference 2, scipy.integrate.quad (adaptive Gauss–Kronrod) of the same Hankel
  integral at a few (f, r) points: time per point and largest difference.
"""

import os

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import math  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402
from scipy import integrate, special  # noqa: E402

from railvib_ros.ground import _kernels as K  # noqa: E402
from railvib_ros.ground.layered import Layer, LayeredGround  # noqa: E402
from railvib_ros.ground.table import MobilityTable  # noqa: E402
from railvib_ros.io import cache  # noqa: E402

SOFT = LayeredGround([Layer(3.0, 240.0, 120.0, 1800.0, 0.1),
                      Layer(math.inf, 700.0, 350.0, 2000.0, 0.1)])
A = 0.3                                   # disc radius of the 0.6 m load, m


def _timed(fn):
    t0 = time.perf_counter()
    c0 = time.process_time()
    out = fn()
    _timed.cpu = time.process_time() - c0
    return out, time.perf_counter() - t0


def reference_loop(ground, freqs, radii, a=A):
    """Straightforward per-frequency evaluation on the fine grid (no shortcuts)."""
    h, G, rho, kp2u, ks2u = ground._arrays()
    top = ground.layers[0]
    C = (1.0 - top.poisson_ratio) / top.shear_modulus
    q = ground.quadrature
    out = np.empty((len(freqs), len(radii)), dtype=complex)
    for i, f in enumerate(freqs):
        kmax = float(ground._k_max(np.array([f]), a)[0])
        # uniform Δk beyond the small-k grading (no knee, no coarse grid)
        eta = min(lay.loss_factor for lay in ground.layers)
        k_floor = 0.25 * 2 * math.pi * min(min(freqs), 0.1) / max(lay.cp for lay in ground.layers)
        k, w = K.wavenumber_grid(kmax, q.step_phase / q.max_radius, q.rel_step_per_eta * eta,
                                 k_floor)
        g = K.surface_compliance(k[1:], np.array([2 * math.pi * f]), h, G, rho, kp2u, ks2u)[0]
        F = np.concatenate([[-C], g * k[1:] - C])
        B = special.j0(np.outer(k, radii)) * (K.disc_factor(k, a) * w / (2 * math.pi))[:, None]
        out[i] = F @ B + C * K.static_disc_displacement(np.asarray(radii), a)
    return 2j * math.pi * np.asarray(freqs)[:, None] * out


def reference_quad(ground, f, r, a=A):
    """Adaptive quadrature of the same integral at one (f, r): mobility, m/(s·N)."""
    h, G, rho, kp2u, ks2u = ground._arrays()
    top = ground.layers[0]
    C = (1.0 - top.poisson_ratio) / top.shear_modulus
    om = np.array([2 * math.pi * f])
    kmax = 2.0 * float(ground._k_max(np.array([f]), a)[0])

    def integrand(k):
        g = K.surface_compliance(np.array([k]), om, h, G, rho, kp2u, ks2u)[0, 0]
        return (k * g - C) * K.disc_factor(np.array([k]), a)[0] * special.j0(k * r)

    # break points at the body and Rayleigh wavenumbers so the adaptive rule sees the poles
    cs = [lay.cs for lay in ground.layers]
    cp = [lay.cp for lay in ground.layers]
    pts = sorted({om[0] / c for c in cs + cp} | {1.1 * om[0] / min(cs)})
    val, _ = integrate.quad(integrand, 1e-12, kmax, points=[p for p in pts if p < kmax],
                            limit=4000, complex_func=True, epsabs=0.0, epsrel=1e-8)
    H = val / (2 * math.pi) + C * K.static_disc_displacement(np.array([r]), a)[0]
    return 2j * math.pi * f * H


def main(argv=None):
    """Run the benchmark and print the figures."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="toy size (CI)")
    args = p.parse_args(argv)
    if args.quick:
        freqs = np.linspace(0.5, 250.0, 20)
        dist = np.arange(0.0, 20.01, 1.0)
        n_loop, quad_pts = 2, [(20.0, 1.0)]
    else:
        freqs = np.arange(0.5, 250.01, 0.5)
        dist = np.arange(0.0, 100.01, 0.2)
        n_loop, quad_pts = 6, [(5.0, 0.0), (20.0, 3.0), (80.0, 1.0), (250.0, 0.6)]
    print(f"soft ground (Table 1), {freqs.size} frequencies {freqs[0]}–{freqs[-1]} Hz × "
          f"{dist.size} distances {dist[0]}–{dist[-1]} m, d = 0.6 m, 1 BLAS thread")

    with tempfile.TemporaryDirectory() as tmp:
        os.environ[cache.ENV_VAR] = tmp
        # warm-up (imports, first calls) so that the first timed table is not penalised
        MobilityTable.build(SOFT, freqs[:2], distances=dist[:3], components=("z", "r"),
                            cache=False)
        table, t_cold = _timed(lambda: MobilityTable.build(SOFT, freqs, distances=dist))
        cpu_cold = _timed.cpu
        assert not table.from_cache
        hot, t_hot = _timed(lambda: MobilityTable.build(SOFT, freqs, distances=dist))
        assert hot.from_cache
        both, t_both = _timed(lambda: MobilityTable.build(SOFT, freqs, distances=dist,
                                                          components=("z", "r")))
        cpu_both = _timed.cpu
        assert not both.from_cache
    print(f"cold table           {t_cold:8.3f} s   ({1e3 * t_cold / freqs.size:.2f} ms per "
          f"frequency for all {dist.size} distances; CPU {cpu_cold:.3f} s)")
    print(f"from cache           {t_hot:8.3f} s")
    same_z = np.array_equal(both.component_values["z"], table.values)
    print(f"both components      {t_both:8.3f} s   (ratio {t_both / t_cold:.2f}x the vertical "
          f"table, CPU {cpu_both:.3f} s: {cpu_both / max(cpu_cold, 1e-12):.2f}x; target "
          f"<= 1.6x; vertical part identical: {same_z})")

    # reference 1: per-frequency loop at evenly spread frequencies (cost grows with f)
    sel = np.linspace(0, freqs.size - 1, n_loop).astype(int)
    ref, t_ref = _timed(lambda: reference_loop(SOFT, freqs[sel], dist))
    y = table.values[sel]
    y0 = np.abs(y[:, :1])
    diff = np.max(np.abs(ref - y) / y0)
    t_fast_same = t_cold * sel.size / freqs.size
    print(f"reference loop       {1e3 * t_ref / sel.size:8.2f} ms per frequency  "
          f"(fast path {1e3 * t_cold / freqs.size:.2f}: ratio "
          f"{t_ref / max(t_fast_same, 1e-12):.1f}x); max |ΔY|/|Y(0)| = {diff:.1e}")

    # reference 2: adaptive quadrature at a few points
    t_q = 0.0
    worst = 0.0
    for f, r in quad_pts:
        yq, dt = _timed(lambda: reference_quad(SOFT, f, r))
        t_q += dt
        yf = SOFT.mobility([f], [0.0, r])[0]
        worst = max(worst, abs(yq - yf[1]) / abs(yf[0]))
    per_point_fast = t_cold / (freqs.size * dist.size)
    print(f"scipy quad           {1e3 * t_q / len(quad_pts):8.1f} ms per (f, r) point "
          f"(fast path {1e6 * per_point_fast:.2f} µs: ratio "
          f"{t_q / len(quad_pts) / per_point_fast:.0f}x); max |ΔY|/|Y(0)| = {worst:.1e}")
    ok = diff < 1e-4 and worst < 1e-4 and same_z
    print("equality check:", "OK" if ok else "FAILED")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
