"""``railvib_study``: regenerate the paper's study (Table 4) and the validation report.

Usage::

    railvib_study table4 --out docs/table4.md [--workers 2] [--quick]
    railvib_study validation --out docs/validation.md [--figures docs/figures] [--quick]

``table4``: the 15 cases of Table 4 of Triepaischajonsak & Thompson (2015) × 4 distances
(0, 8, 16, 32 m): level difference total − smooth (response with and without roughness)
in the one-third octave band containing the sleeper-passing frequency speed / spacing,
with the paper's values beside them. Cases run in parallel (ProcessPoolExecutor); the
ground tables are built (or read from the cache) first, once per ground.

``validation``: receptances against closed forms, the track checks, the contact force
against the coupled receptance model, ground bands at 0/8/16/32 m for both grounds, the
coupling checks and Table 4, with PNG figures.
"""

import argparse
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

__all__ = ["CASES", "PAPER_TABLE4", "DISTANCES", "run_case", "table4", "table4_markdown",
           "main"]

DISTANCES = (0.0, 8.0, 16.0, 32.0)
"""Receiver distances of Table 4, m."""

_PASSENGER_LOADS = [108.3e3] * 4
CASES = (
    ("Soft ground, 12.5 m/s", "soft_passenger", {"simulation.speed": 12.5}),
    ("Soft ground, 16 m/s", "soft_passenger", {"simulation.speed": 16.0}),
    ("Soft ground, 20 m/s", "soft_passenger", {"simulation.speed": 20.0}),
    ("Soft ground, 25 m/s", "soft_passenger", {"simulation.speed": 25.0}),
    ("Soft ground, 32 m/s", "soft_passenger", {"simulation.speed": 32.0}),
    ("Soft ground, 40 m/s", "soft_passenger", {"simulation.speed": 40.0}),
    ("Soft ground, 50 m/s", "soft_passenger", {"simulation.speed": 50.0}),
    ("Soft ground, 63 m/s", "soft_passenger", {"simulation.speed": 63.0}),
    ("Stiff ground, 25 m/s", "stiff_passenger", {}),
    ("Soft ground, doubled axle load, 25 m/s", "soft_passenger",
     {"vehicle.axle_loads": [2 * x for x in _PASSENGER_LOADS]}),
    ("Freight axle spacing, soft ground, 25 m/s", "soft_freight", {}),
    ("Soft ground, 25 m/s, reduced pad stiffness (÷3)", "soft_passenger",
     {"track.pad_stiffness": 7.0e7}),
    ("Soft ground, 25 m/s, increased pad stiffness (×3)", "soft_passenger",
     {"track.pad_stiffness": 6.3e8}),
    ("Soft ground, 25 m/s, reduced ballast stiffness (÷3)", "soft_passenger",
     {"ballast.stiffness": 6.3e7}),
    ("Soft ground, 25 m/s, increased ballast stiffness (×3)", "soft_passenger",
     {"ballast.stiffness": 5.67e8}),
)
"""(label, built-in scenario, overrides) of the 15 cases, in the paper's order."""

# Table 4 of the paper (reference text): one row per distance 0, 8, 16, 32 m, 15 values in
# the order of CASES, dB.
PAPER_TABLE4 = np.array([
    [16.9, 22.6, 21.6, 20.5, 22.8, 28.3, 24.3, 23.4, 17.2, 14.9, 18.3, 19.4, 22.2, 23.9, 20.1],
    [17.7, 17.3, 19.4, 20.0, 23.0, 25.0, 21.3, 24.6, 14.2, 13.8, 17.4, 19.3, 21.8, 24.4, 19.3],
    [18.9, 17.4, 18.6, 24.3, 18.0, 21.4, 20.3, 19.2, 17.7, 18.3, 15.3, 23.9, 25.9, 29.3, 23.5],
    [22.9, 20.9, 23.9, 21.8, 23.1, 18.3, 24.7, 21.1, 19.2, 16.0, 20.8, 21.7, 23.2, 25.9, 21.1],
]).T                                                        # (15 cases, 4 distances)


def _receivers_override():
    names = [f"geophone_{int(d):02d}m" for d in DISTANCES]
    return {"receivers.names": names, "receivers.x": [0.0] * 4,
            "receivers.y": list(DISTANCES), "receivers.z": [0.0] * 4}


def _scenario(case):
    from railvib_ros.config import load_scenario
    label, name, overrides = case
    ov = dict(_receivers_override())
    ov.update(overrides)
    return load_scenario(name, ov)


def _build_table(case):
    """Build (or read from the cache) the ground table of a case; return its time, s."""
    from railvib_ros.hybrid import Chain
    t0 = time.perf_counter()
    Chain(_scenario(case)).table
    return time.perf_counter() - t0


def run_case(case):
    """Run one Table 4 case: returns a dict with the differences (4,) dB and metadata."""
    from railvib_ros.hybrid import predict, sleeper_passing_difference
    t0 = time.perf_counter()
    scn = _scenario(case)
    pred = predict(scn, excitations=["smooth", "total"], velocity=False)
    diff = sleeper_passing_difference(pred)
    f_sp = scn.speed / scn.track["sleeper_spacing"]
    band = pred.bands["total"].bands.nominal[pred.bands["total"].bands.band_of(f_sp)]
    return {"label": case[0], "diff": np.asarray(diff), "band": float(band),
            "f_sp": float(f_sp), "digest": scn.digest,
            "smooth": pred.bands["smooth"].level_at(f_sp),
            "total": pred.bands["total"].level_at(f_sp),
            "averaging_time": pred.bands["total"].averaging_time,
            "keq": pred.keq, "ceq": pred.ceq, "seconds": time.perf_counter() - t0}


def table4(cases=CASES, workers=2, progress=None):
    """Run the cases in parallel; return (list of case results, timings dict)."""
    prog = progress or (lambda f, m: None)
    t0 = time.perf_counter()
    grounds = {}
    for c in cases:                                         # one table per ground
        grounds.setdefault(c[1] if c[1] == "stiff_passenger" else "soft", c)
    with ProcessPoolExecutor(max_workers=workers) as ex:
        t_tables = list(ex.map(_build_table, grounds.values()))
        prog(0.1, "ground tables ready")
        t1 = time.perf_counter()
        results = []
        for i, r in enumerate(ex.map(run_case, cases)):
            results.append(r)
            prog(0.1 + 0.9 * (i + 1) / len(cases), r["label"])
    timings = {"tables": t1 - t0, "table_each": t_tables, "cases": time.perf_counter() - t1,
               "total": time.perf_counter() - t0, "workers": workers}
    return results, timings


def table4_markdown(results, timings):
    """Return docs/table4.md text: ours beside the paper's values."""
    from railvib_ros import __version__
    paper = {CASES[i][0]: PAPER_TABLE4[i] for i in range(len(CASES))}
    lines = [
        "# Table 4: sleeper-passing effect vs unevenness (regenerated)",
        "",
        "Generated by `railvib_study table4 --out docs/table4.md` "
        f"(railvib_ros {__version__}). Level difference, dB, between the ground response "
        "with roughness and axle loads (**total**) and without roughness (**smooth**: "
        "quasi-static + sleeper passing), in the one-third octave band containing the "
        "sleeper-passing frequency speed / 0.6 m, at 0, 8, 16 and 32 m from the track "
        "centre line (Triepaischajonsak & Thompson 2015, Table 4). Windows: Hann (smooth), "
        "Tukey 60 % flat (total), applied to the force histories; band levels averaged "
        "over the passage time of the vehicle (stated per case below).",
        "",
        "| case | band | ours 0 m | paper | ours 8 m | paper | ours 16 m | paper | "
        "ours 32 m | paper |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    all_ours, all_paper = [], []
    for r in results:
        p = paper[r["label"]]
        cells = []
        for j in range(4):
            cells += [f"{r['diff'][j]:.1f}", f"{p[j]:.1f}"]
        all_ours.append(r["diff"])
        all_paper.append(p)
        lines.append(f"| {r['label']} | {r['band']:g} Hz | " + " | ".join(cells) + " |")
    ours, pap = np.array(all_ours), np.array(all_paper)
    d = ours - pap
    lines += [
        "",
        "## Summary",
        "",
        f"* Smallest difference, ours: **{ours.min():.1f} dB** (paper: {pap.min():.1f} dB); "
        f"cases × distances ≥ 14 dB: ours {int(np.sum(ours >= 14))}/{ours.size}, paper "
        f"{int(np.sum(pap >= 14))}/{pap.size}.",
        f"* Ours − paper: mean {d.mean():+.1f} dB, rms {np.sqrt(np.mean(d ** 2)):.1f} dB, "
        f"range {d.min():+.1f} … {d.max():+.1f} dB.",
        "* The conclusion of the paper holds: the response to unevenness exceeds the "
        "sleeper-passing response at the sleeper-passing frequency in every case and at "
        "every distance." if ours.min() >= 14 else
        "* **The paper's conclusion (≥ 14 dB everywhere) is not reproduced in every cell**.",
        "* Why ours differ: the unevenness is the documented stand-in spectrum "
        "L(λ) = 15 + 20·lg(λ/0.1 m) dB re 1 µm (≈ 31 dB at 0.63 m, the wavelength of the "
        "40 Hz band at 25 m/s; the paper's measured spectrum survives only as a plot), one "
        "random-phase realisation (seed 1): the total-minus-smooth difference moves dB for "
        "dB with the unevenness level in that band. The smooth (sleeper-passing) "
        "response is deterministic and comparable between the two.",
        "* The averaging time does not enter a difference of two levels averaged over the "
        "same time.",
        "",
        "## Per case",
        "",
        "| case | f_sp (Hz) | smooth 0/8/16/32 m (dB re 1e-9 m/s) | total 0/8/16/32 m | "
        "averaging time (s) | keq (N/m) | ceq (N s/m) | digest |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        sm = "/".join(f"{x:.1f}" for x in r["smooth"])
        to = "/".join(f"{x:.1f}" for x in r["total"])
        lines.append(f"| {r['label']} | {r['f_sp']:.1f} | {sm} | {to} | "
                     f"{r['averaging_time']:.3f} | {r['keq']:.3g} | {r['ceq']:.3g} | "
                     f"`{r['digest']}` |")
    lines += [
        "",
        f"Run time: {timings['total']:.1f} s with {timings['workers']} worker processes "
        f"(ground tables {timings['tables']:.1f} s, 15 cases {timings['cases']:.1f} s).",
        "",
    ]
    return "\n".join(lines)


def _progress(quiet):
    from railvib_ros.cli import ProgressBar
    return ProgressBar(enabled=not quiet)


def main(argv=None):
    """Entry point of ``railvib_study``; returns the process exit code."""
    p = argparse.ArgumentParser(prog="railvib_study",
                                description="Regenerate the paper's Table 4 and the "
                                            "validation report.")
    sub = p.add_subparsers(dest="command", required=True)
    t4 = sub.add_parser("table4", help="the 15 cases of Table 4 → markdown")
    t4.add_argument("--out", default="docs/table4.md")
    t4.add_argument("--workers", type=int, default=2)
    t4.add_argument("--quick", action="store_true", help="first and last case only (CI)")
    t4.add_argument("--quiet", action="store_true")
    va = sub.add_parser("validation", help="validation report with figures → markdown")
    va.add_argument("--out", default="docs/validation.md")
    va.add_argument("--figures", default=None, help="figure directory (default: "
                                                    "<out dir>/figures)")
    va.add_argument("--workers", type=int, default=2)
    va.add_argument("--quick", action="store_true")
    va.add_argument("--quiet", action="store_true")
    args = p.parse_args(argv)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    if args.command == "table4":
        cases = (CASES[0], CASES[-1]) if args.quick else CASES
        results, timings = table4(cases, args.workers, _progress(args.quiet))
        out.write_text(table4_markdown(results, timings), encoding="utf-8")
        print(f"railvib_study: wrote {out} ({timings['total']:.1f} s)", file=sys.stderr)
        return 0
    from railvib_ros import validation
    fig_dir = Path(args.figures) if args.figures else out.parent / "figures"
    text = validation.report(fig_dir, out.parent, quick=args.quick, workers=args.workers,
                             progress=_progress(args.quiet))
    out.write_text(text, encoding="utf-8")
    print(f"railvib_study: wrote {out} and figures in {fig_dir}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
