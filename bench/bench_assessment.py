"""Benchmark of the assessment: all metrics of 16 receivers over 10 minutes at 1 kHz (≤ 1 s).

Times, in one run, on the same seeded record (rail-like noise, 4-100 Hz, with pass-by bursts):

* ``assess``: :func:`railvib_ros.analysis.assessment.assess` (KB_F, KB_Fmax, KB_FTi/KB_FTm, PPV,
  dominant frequency by zero crossing and FFT, DIN 4150-3 line, VdB, Wb VDV and a_w) with the
  Wb weighting by the exact frequency-domain route (the analyser's) and by the IIR route;
* ``evaluate``: :func:`railvib_ros.analysis.assessment.evaluate`, all of that by the exact route
  with
  the verdicts and alarm levels (what the analyser and ``railvib_predict`` call; the issue's
  target: <= 1 s of one core for 16 receivers x 10 min at 1 kHz);
* ``reference``: the same quantities by the single public functions, one receiver at a time
  (what a script would write); equality with ``assess`` (rtol 1e-9) is checked;
* ``floor``: one biquad (:func:`scipy.signal.sosfilt`) over the record, the cost of touching
  every sample once in a filter: ratios against it say what the machine's load was.

* ``evaluate_components`` of three components against :func:`evaluate` of the same
  3·n_rec channels (the cost of the maximum over components and its verdicts);

``--quick`` (CI): 2 receivers, 60 s.

``--live``: the analyser in the graph at real-time factor 1.0 with 16 receivers
(config/soft_passenger_16_receivers.yaml, 4 pass-bys): its CPU time (``/proc/<pid>/stat``)
between consecutive pass-by results over the wall time between them (target < 5 % of one
core), with the cost of :func:`railvib_ros.analysis.assessment.evaluate` on one such pass-by timed
here as the reference (the assessment's share of it).
"""

import argparse
import os
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
from scipy import signal


def _record(n_rec, seconds, fs, seed=5):
    rng = np.random.default_rng(seed)
    n = int(seconds * fs)
    v = rng.standard_normal((n, n_rec)) * 2e-5
    sos = signal.butter(4, [4.0, 100.0], "bandpass", fs=fs, output="sos")
    v = signal.sosfilt(sos, v, axis=0)
    t = np.arange(n) / fs
    for t0 in np.arange(20.0, seconds - 10.0, 90.0):     # a pass-by every 90 s, ~8 s long
        env = np.exp(-0.5 * ((t - t0 - 4.0) / 2.0) ** 2)[:, None]
        v += env * 1e-3 * np.sin(2 * np.pi * 12.0 * t)[:, None] * rng.uniform(0.2, 1.0, n_rec)
    return v


def _timed(fn, repeat):
    """Best of ``repeat`` runs: (CPU seconds of this process, wall seconds, result).

    CPU time is what the target is about on a machine shared with other jobs (wall time
    there includes waiting for a core); both are printed.
    """
    best, best_wall, out = np.inf, np.inf, None
    for _ in range(repeat):
        c0, t0 = time.process_time(), time.perf_counter()
        out = fn()
        best = min(best, time.process_time() - c0)
        best_wall = min(best_wall, time.perf_counter() - t0)
    return best, best_wall, out


def _reference(a, v, fs, method):
    """Compute the quantities of ``assess`` by the single public functions, column by column."""
    cols = []
    for j in range(v.shape[1]):
        x = v[:, j]
        f_zc = a.dominant_frequency(x, fs, "zero_crossing")
        f_fft = a.dominant_frequency(x, fs, "fft")
        fti = a.takt_maxima(x, fs)
        cols.append((a.kb_fmax(x, fs), a.kb_ftm(fti), a.ppv(x), f_zc, f_fft,
                     a.din4150_3_guideline(f_zc if np.isfinite(f_zc) else f_fft, 2) * 1e-3,
                     a.vdb(x, fs), a.vdv(x, fs, "Wb", "velocity", method),
                     a.weighted_rms(x, fs, "Wb", "velocity", method)))
    return np.array(cols).T


def _cpu_seconds(pid):
    """User + system CPU seconds of process ``pid`` (Linux /proc)."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def live(passes=4):
    """Analyser CPU at real-time factor 1.0 with 16 receivers; return 0 if < 5 % of a core."""
    from railvib_ros import analysis as a
    from railvib_ros.config import load_scenario
    repo = Path(__file__).resolve().parents[1]
    cfg = repo / "config" / "soft_passenger_16_receivers.yaml"
    env = dict(os.environ, ROS_DOMAIN_ID=str(150 + os.getpid() % 50), PYTHONUNBUFFERED="1")
    env.pop("_ROS_WHEELS_BOOTSTRAP_COMPLETE", None)
    env.pop("LD_LIBRARY_PATH", None)
    exe = Path(sys.executable).parent / "railvib_launch"
    proc = subprocess.Popen([str(exe), "--params-file", str(cfg), "--passes", str(passes),
                             "--real-time-factor", "1.0"], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    marks, lines, pid = [], [], {}

    def read():
        for line in proc.stdout:
            lines.append(line)
            m = re.search(r"started analyser \(pid (\d+)\)", line)
            if m:
                pid["analyser"] = int(m.group(1))
            if "analyser" in pid and re.search(r"pass-by \d+ \(total, ", line):
                marks.append((time.monotonic(), _cpu_seconds(pid["analyser"])))
    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    rc = proc.wait(timeout=120 + 30 * passes)
    reader.join(5.0)
    if rc != 0 or len(marks) < 2:
        print(f"live: FAILED (status {rc}, {len(marks)} pass-by results)\n"
              + "".join(lines[-30:]))
        return 1
    wall = np.diff([m[0] for m in marks])
    cpu = np.diff([m[1] for m in marks])
    frac = cpu / wall
    scn = load_scenario(str(cfg))
    n_t = int(round(wall.mean() * scn.sample_rate))       # a record of one period, upper bound
    v = _record(len(scn.receivers.names), n_t / scn.sample_rate, scn.sample_rate)
    t_eval, _, _ = _timed(lambda: a.evaluate(v, scn.sample_rate, scn.assessment), 3)
    print(f"live: analyser, 16 receivers, real-time factor 1.0, {len(wall)} pass-by periods "
          f"of {wall.mean():.2f} s: CPU {100 * frac.mean():.2f} % of one core (max "
          f"{100 * frac.max():.2f} %; target < 5 %: {'met' if frac.max() < 0.05 else 'NOT met'})"
          f"; evaluate() of one such pass-by {1e3 * t_eval:.1f} ms CPU = "
          f"{100 * t_eval / cpu.mean():.0f} % of the analyser's CPU per pass-by")
    return 0 if frac.max() < 0.05 else 1


def main(argv=None):
    """Run the benchmark; return 0 if the equality checks pass."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="toy size for CI")
    ap.add_argument("--live", action="store_true",
                    help="only the analyser's CPU in the graph (needs the ros extra)")
    args = ap.parse_args(argv)
    if args.live:
        return live()
    from railvib_ros import analysis as a

    fs = 1000.0
    n_rec, seconds = (2, 60.0) if args.quick else (16, 600.0)
    repeat = 1 if args.quick else 3
    v = _record(n_rec, seconds, fs)
    print(f"record: {n_rec} receivers x {seconds:g} s at {fs:g} Hz "
          f"({v.size / 1e6:.1f} M samples); load average "
          + ", ".join(f"{x:.2f}" for x in os.getloadavg()))
    biquad = signal.butter(2, 10.0, "highpass", fs=fs, output="sos")
    vt = np.ascontiguousarray(v.T)
    t_floor, w_floor, _ = _timed(lambda: signal.sosfilt(biquad, vt, axis=-1), repeat)
    print(f"floor (one biquad over the record)  {t_floor:6.3f} s CPU ({w_floor:.3f} s wall)")
    ok = True
    from railvib_ros.config import load_scenario
    spec = load_scenario(None).assessment
    t_e, w_e, ev = _timed(lambda: a.evaluate(v, fs, spec), repeat)
    same = np.allclose(ev.assessment.vdv_b, a.assess(v, fs, method="fft").vdv_b, rtol=1e-12)
    ok &= bool(same)
    target = "" if args.quick else ("  target 1 s: " + (
        "met" if t_e <= 1.0 else "NOT met") + " (CPU)")
    print(f"evaluate (exact route, verdicts)    {t_e:6.3f} s CPU ({w_e:.3f} s wall) = "
          f"{t_e / t_floor:5.1f} floors; equal to assess: {same}{target}")
    for method in ("fft", "iir"):
        t_a, w_a, res = _timed(lambda: a.assess(v, fs, method=method), repeat)
        t_r, _, ref = _timed(lambda: _reference(a, v, fs, method), 1)
        got = np.array([res.kb_fmax, res.kb_ftm, res.ppv, res.dominant_frequency,
                        res.dominant_frequency_fft, res.din4150_3_line, res.vdb,
                        res.vdv_b, res.a_w_rms])
        same = np.allclose(got, ref, rtol=1e-9, atol=0.0, equal_nan=True)
        ok &= bool(same)
        target = "" if args.quick else ("  target 1 s: " + (
            "met" if t_a <= 1.0 else "NOT met") + " (CPU)")
        print(f"assess (Wb {method})                {t_a:6.3f} s CPU ({w_a:.3f} s wall) = "
              f"{t_a / t_floor:5.1f} floors; reference per receiver {t_r:6.3f} s CPU "
              f"({t_r / t_a:4.1f}x); equal: {same}{target}")
    print(f"KB_Fmax of receiver 0: {res.kb_fmax[0]:.3f}, PPV {res.ppv[0] * 1e3:.3f} mm/s "
          f"at {res.dominant_frequency[0]:.1f} Hz, VdB {res.vdb[0]:.1f}, "
          f"VDV_b {res.vdv_b[0]:.4f} m s^-1.75")
    ok &= _components(a, v, fs, repeat)
    print("load average (1, 5, 15 min): " + ", ".join(f"{x:.2f}" for x in os.getloadavg()))
    return 0 if ok else 1


def _components(a, v, fs, repeat):
    """evaluate_components of x, y, z against evaluate of the same 3·n_rec channels."""
    from railvib_ros.config import load_scenario
    spec = load_scenario(None).assessment
    v3 = np.stack([0.5 * v[:, ::-1], 0.8 * np.roll(v, 7, axis=0), v], axis=-1)
    t_c, w_c, ce = _timed(lambda: a.evaluate_components(v3, fs, spec), repeat)
    flat = v3.reshape(v3.shape[0], -1)                    # channel j·3 + c
    t_e, _, ev = _timed(lambda: a.evaluate(flat, fs, spec), repeat)
    same = (np.allclose(ce.kb_fmax_components, ev.assessment.kb_fmax.reshape(-1, 3),
                        rtol=1e-12, atol=0.0)
            and np.allclose(ce.max.assessment.ppv,
                            ev.assessment.ppv.reshape(-1, 3).max(axis=1), rtol=1e-12))
    print(f"evaluate_components (x, y, z)       {t_c:6.3f} s CPU ({w_c:.3f} s wall) = "
          f"{t_c / t_e:4.2f}x evaluate() of the same {flat.shape[1]} channels; "
          f"equal: {same}")
    return bool(same)


if __name__ == "__main__":
    sys.exit(main())
