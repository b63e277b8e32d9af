"""``railvib_study``: regenerate the paper's study (Table 4) and the validation report.

Usage::

    railvib_study table4 --out docs/table4.md [--workers 2] [--quick]
    railvib_study validation --out docs/validation.md [--figures docs/figures] [--quick]

``table4``: the 15 cases of Table 4 of Triepaischajonsak & Thompson (2015) × 4 distances
(0, 8, 16, 32 m): level difference total − smooth (response with and without roughness)
in the one-third octave band containing the sleeper-passing frequency speed / spacing,
with the paper's values beside them. Cases run in parallel (a process pool); the
ground tables are built (or read from the cache) first, once per ground.

``validation``: receptances against closed forms, the track checks, the contact force
against the coupled receptance model, ground bands at 0/8/16/32 m for both grounds, the
coupling checks and Table 4, with PNG figures.
"""

import multiprocessing
import signal
import time
from pathlib import Path

import numpy as np

__all__ = ["CASES", "PAPER_TABLE4", "DISTANCES", "run_case", "table4", "table4_markdown",
           "track_receptance", "validation_report"]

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
    from railvib_ros.chain.hybrid import Chain
    t0 = time.perf_counter()
    Chain(_scenario(case)).table
    return time.perf_counter() - t0


def run_case(case):
    """Run one Table 4 case: returns a dict with the differences (4,) dB and metadata."""
    from railvib_ros.chain.prediction import predict, sleeper_passing_difference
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


def _ignore_sigint():
    # Ctrl-C is the parent's to handle: it terminates the pool (no traceback per worker)
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def table4(cases=CASES, workers=2, progress=None):
    """Run the cases in parallel; return (list of case results, timings dict)."""
    prog = progress or (lambda f, m: None)
    t0 = time.perf_counter()
    grounds = {}
    for c in cases:                                         # one table per ground
        grounds.setdefault(c[1] if c[1] == "stiff_passenger" else "soft", c)
    # the pool's exit terminates the workers, also when the parent is interrupted
    with multiprocessing.Pool(int(workers), initializer=_ignore_sigint) as pool:
        t_tables = pool.map(_build_table, list(grounds.values()))
        prog(0.1, "ground tables ready")
        t1 = time.perf_counter()
        results = []
        for i, r in enumerate(pool.imap(run_case, cases)):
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
        "sleeper-passing response at the sleeper-passing frequency by ≥ 14 dB in every case "
        "and at every distance." if ours.min() >= 14 else
        f"* **The paper's conclusion (≥ 14 dB everywhere) is not reproduced in every cell**: "
        f"{int(np.sum(ours < 14))} of {ours.size} below 14 dB (unevenness still above the "
        f"sleeper-passing response in {int(np.sum(ours > 0))}/{ours.size}).",
        "* Unevenness: the documented stand-in spectrum (`unevenness.spectrum: paper`) "
        "L(λ) = 4 + 20·lg(λ/0.1 m) dB re 1 µm (20 dB at 0.63 m, the wavelength of the "
        "40 Hz band at 25 m/s; the paper's measured spectrum survives only as a plot), about "
        "1 dB below the ISO 3095:2013 limit over 0.1–0.4 m with its slope (the paper: its "
        "rails were smoother than that limit); one random-phase realisation (seed 1). The "
        "total-minus-smooth difference moves dB for dB with the unevenness level in that "
        "band, so the mean offset says how well one level matches the paper's site; the "
        "spread between cases (speed, ground, pad, ballast) is the part the model predicts. "
        "The smooth (sleeper-passing) response is deterministic and comparable between the "
        "two. (The earlier stand-in, 15 + 20·lg(λ/0.1 m), put this table 11.3 dB above the "
        "paper on average.)",
        "* The averaging time (passage time, `vehicle.length` / speed, 23 m for both "
        "vehicles as in the paper, §6.1) does not enter a difference of two levels "
        "averaged over the same time.",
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
        f"(ground tables {timings['tables']:.1f} s, {len(results)} cases "
        f"{timings['cases']:.1f} s).",
        "",
    ]
    return "\n".join(lines)


# --------------------------------------------------------------------------- validation

def track_receptance(freqs, track, vehicle_mass=None):
    """Return the rail point receptance (m/N) of the continuously supported two-layer track.

    Rail (EI, m) on pads (kp + iωcp per sleeper), sleepers (ms), ballast+ground
    (keq + iωceq per sleeper), smeared over the sleeper spacing d (the paper's Eq. 7):
    K(ω) = K_s − mω², K_s = k_p'(k_b' − m_s'ω²)/(k_p' + k_b' − m_s'ω²), and for an
    infinite Euler beam α_r = (1/π)∫_0^∞ dk/(EI k⁴ + K) = 1/(2√2 EI^{1/4} K^{3/4})
    (principal branch; Im K > 0 with damping, e^{+iωt}).
    """
    w = 2 * np.pi * np.asarray(freqs, dtype=float)
    d = track.mean_spacing
    kp = (track.pad_stiffness + 1j * w * track.pad_damping) / d
    kb = (track.ballast_stiffness + 1j * w * track.ballast_damping) / d
    ms = track.sleeper_mass / d
    ks = kp * (kb - ms * w ** 2) / (kp + kb - ms * w ** 2)
    k = ks - track.rail_mass * w ** 2
    return 1.0 / (2 * np.sqrt(2) * track.bending_stiffness ** 0.25 * k ** 0.75)


def _fig(fig_dir, name, curves, title, xlabel, ylabel, **kw):
    from railvib_ros.io.results import plot_curves
    p = plot_curves(Path(fig_dir) / name, curves, title, xlabel, ylabel, **kw)
    if p is None:
        return f"*(figure {name} not drawn: matplotlib is not installed)*"
    return f"![{title}](figures/{name})"


def _bands_of(x, fs, bands, t_avg, window="tukey", flat=0.6):
    from railvib_ros.chain.coupling import record_psd
    from railvib_ros.analysis.octave import band_mean_squares
    f, s = record_psd(x, fs, window, flat)
    return band_mean_squares(f, s, bands, t_avg, x.shape[0] / fs)


def _v_ground(fig_dir, lines):
    """Ground receptances: homogeneous half-space against Boussinesq; two grounds."""
    import math
    from railvib_ros.ground.layered import Layer, LayeredGround
    hs = LayeredGround([Layer(math.inf, 700.0, 350.0, 2000.0, 0.01)])
    nu = (700.0 ** 2 - 2 * 350.0 ** 2) / (2 * (700.0 ** 2 - 350.0 ** 2))
    mu = 2000.0 * 350.0 ** 2 * (1 + 0.01j)
    r = np.array([2.0, 4.0, 8.0, 16.0])
    a = hs.receptance(np.array([0.2]), r, load_diameter=0.6)[0]
    bous = (1 - nu) / (2 * np.pi * mu * r)                  # static point load, r >> a
    err = 20 * np.log10(np.abs(a / bous))
    lines += [
        "## 1. Ground receptances against closed forms",
        "",
        "Homogeneous half-space (cp = 700, cs = 350 m/s, ρ = 2000 kg/m³, η = 0.01) at "
        "0.2 Hz (quasi-static: the Rayleigh wavelength is 1.6 km) against the Boussinesq "
        "point-load receptance (1 − ν)/(2πμr) (ν = 1/3, μ complex):",
        "",
        "| r (m) | model |α| (m/N) | Boussinesq (m/N) | difference (dB) |",
        "|---|---|---|---|",
    ]
    for i in range(r.size):
        lines.append(f"| {r[i]:g} | {abs(a[i]):.4e} | {abs(bous[i]):.4e} | {err[i]:+.3f} |")
    from railvib_ros.config import load_scenario
    f = np.geomspace(1.0, 100.0, 60)
    curves, dp = [], {}
    for name, ls in (("soft_passenger", "-"), ("stiff_passenger", "--")):
        g = load_scenario(name).layered_ground()
        al = g.receptance(f, np.array([0.0, 0.6, 8.0]), load_diameter=0.6)
        dp[name] = al
        for j, (rr, col) in enumerate(zip((0.0, 0.6, 8.0), ("C0", "C1", "C2"))):
            curves.append({"x": f, "y": np.abs(al[:, j]), "ls": ls, "color": col,
                           "label": f"{name.split('_')[0]} {rr:g} m"})
    soft0 = 20 * np.log10(np.abs(dp["soft_passenger"][:, 0]))
    stiff0 = 20 * np.log10(np.abs(dp["stiff_passenger"][:, 0]))
    tr = 20 * np.log10(np.abs(dp["soft_passenger"][:, 1] / dp["soft_passenger"][:, 0]))
    sel = (f >= 30) & (f <= 100)
    lines += [
        "",
        "The two grounds of Table 1 (paper Fig. 2): driving point (0 m), 0.6 m and 8 m, "
        "disc of 0.6 m. Paper §4: at 0 m about 12 dB lower on the stiff ground; transfer "
        "receptance at 0.6 m about 14 dB below 0 m (10 dB at the soft-ground peak).",
        "",
        f"* soft − stiff at 0 m, mean over 30–100 Hz: **{np.mean(soft0[sel] - stiff0[sel]):.1f}"
        f" dB** (paper ≈ 12 dB); at 1 Hz: {soft0[0] - stiff0[0]:.1f} dB.",
        f"* soft ground, 0.6 m relative to 0 m, mean over 30–100 Hz: "
        f"**{np.mean(tr[sel]):.1f} dB** (paper ≈ −14 dB); at the soft-layer peak "
        f"({f[np.argmax(soft0)]:.1f} Hz): {tr[np.argmax(soft0)]:.1f} dB (paper ≈ −10 dB).",
        "",
        _fig(fig_dir, "ground_receptance.png", curves, "Ground receptance, Table 1 grounds",
             "Frequency, Hz", "|α|, m/N", logx=True, logy=True),
        "",
    ]


def _v_track(fig_dir, lines, chain):
    """Check the static deflection, sleeper passing and contact force of the track model."""
    from railvib_ros.track.model import boef_deflection, simulate
    tr, veh, scn = chain.track, chain.vehicle, chain.scenario
    res = simulate(tr, veh, speed=scn.speed, laps=scn.laps, unevenness=None,
                   static_loads=True, fs=scn.sample_rate)
    circ = tr.circumference
    x0 = 0.5 * circ + 0.5 * tr.mean_spacing                # mid-bay, half-way round
    u = res.rail_displacement(x0)
    last = res.time >= res.time[-1] - circ / scn.speed    # last lap: steady
    d = np.mod(res.wheel_x[last] - x0 + 0.5 * circ, circ) - 0.5 * circ
    loads = np.asarray(veh.axle_loads)
    u0 = sum(boef_deflection(d[:, k], tr, loads[k]) for k in range(loads.size))
    rel = np.max(np.abs(u[last] - u0)) / np.max(u0)
    lines += [
        "## 2. Track checks",
        "",
        f"Static beam on elastic foundation (s = {tr.foundation_modulus() / 1e6:.1f} MN/m², "
        "the paper's Eq. 7) for the four axle loads against the rail displacement at a mid-bay "
        "point of the circular track during the last lap of the smooth run (paper Figs. 9, "
        "12):",
        "",
        f"* peak deflection: model **{1e3 * u[last].max():.3f} mm**, static BOEF "
        f"**{1e3 * u0.max():.3f} mm** (paper ≈ 0.65 mm on the soft ground); largest "
        f"difference {100 * rel:.1f} % of the peak (dynamics, discrete sleepers).",
        "",
        _fig(fig_dir, "track_deflection.png",
             [{"x": d[:, 0], "y": 1e3 * u[last], "label": "time-domain model"},
              {"x": d[:, 0], "y": 1e3 * u0, "label": "static BOEF", "ls": "--"}],
             "Rail deflection under the passenger vehicle, soft ground, 25 m/s",
             "Position of the leading wheel relative to the point, m", "Deflection, mm"),
        "",
    ]
    from railvib_ros.analysis.octave import third_octave_bands
    b = third_octave_bands(1.0, 250.0)
    fs = scn.sample_rate
    fc = res.contact_forces[last, 0] - np.mean(res.contact_forces[last, 0])
    f_sp = scn.speed / tr.mean_spacing
    fr, sf = __import__("railvib_ros.chain.coupling", fromlist=["x"]).record_psd(fc, fs, "hann")
    k = (fr > 20) & (fr < 80)
    f_peak = fr[k][np.argmax(sf[k])]
    lines += [
        f"* Sleeper passing: dynamic contact force of the smooth run peaks at "
        f"**{f_peak:.1f} Hz** (speed/spacing = {f_sp:.1f} Hz; paper 41.7 Hz).",
        "",
    ]
    # contact force against the coupled receptance model (paper §5.3, Fig. 14)
    un = simulate(tr, veh, speed=scn.speed, laps=scn.laps, unevenness=scn.unevenness(),
                  static_loads=False, fs=fs)
    fcu, rough = un.contact_forces[:, 0], un.roughness[:, 0]
    from railvib_ros.chain import coupling as cp
    fr, sfc = cp.record_psd(fcu, fs, "tukey", 0.6)
    _, srr = cp.record_psd(rough, fs, "tukey", 0.6)
    w = 2 * np.pi * np.maximum(fr, 1e-6)
    alpha = track_receptance(fr, tr) - 1.0 / (veh.wheelset_mass * w ** 2) \
        + 1.0 / veh.contact_stiffness
    s_model = srr / np.abs(alpha) ** 2
    t_rec = fcu.size / fs
    from railvib_ros.analysis.octave import band_mean_squares
    lf = 10 * np.log10(band_mean_squares(fr, sfc, b, t_rec, t_rec))
    lm = 10 * np.log10(band_mean_squares(fr, s_model, b, t_rec, t_rec))
    sel = (b.nominal >= 10) & (b.nominal <= 100)
    dd = lf[sel] - lm[sel]
    peak_band = b.nominal[sel][np.argmax(lf[sel])]
    lines += [
        "## 3. Contact force against the coupled receptance model",
        "",
        "Unevenness run (no axle loads), leading wheel: one-third octave contact force "
        "(dB re 1 N, Tukey 60 %) from the time-domain model against "
        "F = r/(α_r + α_w + α_c), α_w = −1/(ω²M_w), α_c = 1/k_H, α_r of the continuously "
        "supported two-layer track (above), applied to the roughness the wheel actually "
        "met (paper §5.3, Fig. 14).",
        "",
        f"* 10–100 Hz: model − hybrid mean {np.mean(-dd):+.1f} dB, largest "
        f"{np.max(np.abs(dd)):.1f} dB; the hybrid force peaks in the **{peak_band:g} Hz** "
        "band (vehicle–track resonance; paper 40–60 Hz). Differences: discrete sleepers, "
        "the other three wheels, and the frequency-independent keq, ceq.",
        "",
        "| band (Hz) | " + " | ".join(f"{x:g}" for x in b.nominal[sel]) + " |",
        "|---|" + "---|" * int(sel.sum()),
        "| hybrid (dB re 1 N) | " + " | ".join(f"{x:.1f}" for x in lf[sel]) + " |",
        "| receptance model | " + " | ".join(f"{x:.1f}" for x in lm[sel]) + " |",
        "",
        _fig(fig_dir, "contact_force.png",
             [{"x": b.nominal, "y": lf, "label": "hybrid (time domain)", "marker": "o"},
              {"x": b.nominal, "y": lm, "label": "coupled receptance model", "ls": "--"}],
             "Contact force due to unevenness, leading wheel, soft ground, 25 m/s",
             "Frequency, Hz", "Force level, dB re 1 N", logx=True),
        "",
    ]


def _v_ground_bands(fig_dir, lines, preds):
    """Ground bands at 0/8/16/32 m, both grounds (paper Figs. 22, 23)."""
    lines += ["## 4. Ground vibration at 0, 8, 16 and 32 m, both grounds", ""]
    for name, pred in preds.items():
        for exc in ("unevenness", "smooth", "total"):
            bl = pred.bands[exc]
            curves = [{"x": bl.nominal, "y": bl.levels[:, j], "marker": ".",
                       "label": f"{abs(pred.receivers.y[j]):g} m"}
                      for j in range(len(pred.receivers))]
            note = (f"{bl.window} window on the forces; averaged over "
                    f"{bl.averaging_time:.3f} s (passage); digest {pred.digest}")
            lines += [_fig(fig_dir, f"ground_{name}_{exc}.png", curves,
                           f"{name}: {exc}", "Frequency, Hz",
                           "Velocity level, dB re 1e-9 m/s", logx=True, note=note), ""]
        bl = pred.bands["total"]
        lines += [
            f"**{name}** (averaging time {bl.averaging_time:.3f} s, "
            f"analysed record {bl.record_time:.2f} s, keq = {pred.keq:.3g} N/m, "
            f"ceq = {pred.ceq:.3g} N s/m):"
            " total level, dB re 1e-9 m/s",
            "",
            "| band (Hz) | " + " | ".join(f"{abs(y):g} m" for y in pred.receivers.y) + " |",
            "|---|" + "---|" * len(pred.receivers),
        ]
        for k, f in enumerate(bl.nominal):
            lines.append(f"| {f:g} | " + " | ".join(f"{x:.1f}" for x in bl.levels[k]) + " |")
        lines.append("")


def _direct_transfer(chain, rec, f, ground=None):
    """Effective sleeper mobilities with the ground model at every bin f and exact distance."""
    from railvib_ros.chain import coupling as cp
    g = chain.ground if ground is None else ground
    d = chain.scenario.ground.load_diameter
    y = np.zeros((f.size, len(chain.scenario.receivers), rec.sleeper_x.size), dtype=complex)
    y[1:] = cp.direct_sleeper_mobility(lambda r: g.mobility(f[1:], r, d), rec.sleeper_x,
                                       rec.load_offsets, chain.scenario.receivers.xy,
                                       f.size - 1)
    return y


def _v_coupling(fig_dir, lines, chain, quick=False):
    """Spectral path against direct evaluation, time series against S_vv, windows."""
    import dataclasses

    from railvib_ros.chain import coupling as cp
    from railvib_ros.analysis.octave import band_levels, third_octave_bands
    lines += [
        "## 5. Coupling checks (soft ground, 25 m/s)",
        "",
        "One ground response serves both paths: the ground model at the exact load-point "
        "distances (2080 for this geometry) on the 0.25 Hz impulse grid; h is one 4 s period "
        "of its inverse DFT (0.25 s before t = 0) and the spectral transfer is the transform "
        "of h at the DFT bins of the windowed forces zero-padded by 4 s (hybrid.py). The "
        "single-segment identity, Parseval and the full-matrix equality are tests "
        "(test/test_coupling.py) and benches (bench/bench_coupling.py).",
        "",
    ]
    names = [f"{abs(y):g} m" for y in chain.scenario.receivers.y]
    rec = chain.force_record("smooth")
    n_fft = chain.n_fft(rec)
    bands = chain.bands()
    # the spectral path against the ground model evaluated directly at every DFT bin
    bd = third_octave_bands(1.0, 63.0) if quick else bands
    f = cp.record_freqs(n_fft, rec.fs, bd.upper[-1] + 0.5)
    y_direct = _direct_transfer(chain, rec, f)
    y_table = cp.sleeper_mobility(chain.table, rec.sleeper_x, rec.load_offsets,
                                  chain.scenario.receivers.xy, f)
    bdc = third_octave_bands(1.0, 63.0)
    fc = f[f <= bdc.upper[-1] + 0.5]
    g1 = dataclasses.replace(chain.ground, quadrature=chain.ground.quadrature.refined(2.0))
    y_ref = None if quick else _direct_transfer(chain, rec, fc, g1)
    res = {}
    for exc in ("smooth", "total"):
        r = chain.force_record(exc)
        bl = chain.band_levels(r)

        def lev(y, bb=bd, fr=f):
            _, s = cp.spectral_response(r.forces, r.fs, y, bl.window, bl.flat_fraction,
                                        n_fft=n_fft)
            return band_levels(fr, s, bb, bl.averaging_time, n_fft / r.fs)
        ld = lev(y_direct)
        conv = None if y_ref is None else lev(y_direct[:fc.size], bdc, fc) - lev(y_ref, bdc, fc)
        res[exc] = (ld, bl.levels[:len(bd)] - ld, lev(y_table) - ld, conv)
    lines += [
        "**Spectral path against the ground model evaluated at every DFT bin and every exact "
        "load-point distance** (the reference, independent of the impulse responses): "
        "level of the reference (dB re 1e-9 m/s), the chain − reference, and the former "
        "table path (0.2 m × 0.5 Hz MobilityTable interpolated in distance and frequency in "
        "log|Y| and unwrapped phase, `coupling.sleeper_mobility`) − reference, dB.",
        "",
    ]
    for exc in ("smooth", "total"):
        ld, dn, do, conv = res[exc]
        lines += [f"*{exc}*", "",
                  "| band (Hz) | " + " | ".join(f"{n}: level / chain / former" for n in names)
                  + " |", "|---|" + "---|" * len(names)]
        for k, fb in enumerate(bd.nominal):
            lines.append(f"| {fb:g} | " + " | ".join(
                f"{ld[k, j]:.1f} / {dn[k, j]:+.2f} / {do[k, j]:+.1f}"
                for j in range(len(names))) + " |")
        lines.append("")
    worst = {e: (np.max(np.abs(res[e][1])), np.max(np.abs(res[e][1][res[e][0] > 0.0])),
                 np.max(np.abs(res[e][2]))) for e in res}
    lines += [
        f"Reading: the chain is within {worst['smooth'][0]:.2f} dB (smooth) and "
        f"{worst['total'][0]:.2f} dB (total) of the reference in every band listed, at every "
        f"receiver, down to the lowest levels ({min(res['smooth'][0].min(), 0):.0f} dB): no "
        "numerical floor appears above them. The former table path was up to "
        f"{worst['smooth'][2]:.0f} dB off (smooth, 8-32 m, 10-25 and 63 Hz): off the track the "
        "smooth field is the evanescent field of a load moving far below the ground's wave "
        "speeds, Σ_i Y_i F̃_i cancels to ~1e-4 of Σ|Y_i F̃_i|, and interpolating |Y| and phase "
        "separately makes errors of ~1e-3 that are not a wave field and do not cancel "
        "(neither a 0.1 m nor a 0.125 Hz table removes them). Evaluating the exact distances "
        "removes the distance interpolation; the transform of h interpolates in frequency "
        "linearly in Y with distance-independent weights, which keeps a cancelling sum "
        "cancelled.",
        "",
    ]
    if y_ref is not None:
        lines += ["Convergence of the reference (quadrature refined 2x: steps halved, limits "
                  "doubled), 1-63 Hz: largest change of a band level "
                  f"{max(np.max(np.abs(res[e][3])) for e in res):.3f} dB.", ""]
    # time series against the spectral path
    stats = {}
    for exc in ("smooth", "total"):
        r = chain.force_record(exc)
        bl = chain.band_levels(r)
        h, losses = chain.impulse_responses(r)
        n_t, n_s = r.forces.shape
        w = cp.window(bl.window, n_t, bl.flat_fraction)
        lead = chain.impulse_lead(r.fs)
        padded = np.vstack([np.zeros((lead, n_s)), r.forces * w[:, None],
                            np.zeros((n_fft - n_t - lead, n_s))])
        v = cp.convolve(padded, h, lead)
        fq, s = cp.record_psd(v, r.fs)
        l_ts = band_levels(fq, s, bl.bands, bl.averaging_time, n_fft / r.fs)
        v_cut = cp.convolve(r.forces * w[:, None], h, lead)
        fq, s = cp.record_psd(v_cut, r.fs)
        l_cut = band_levels(fq, s, bl.bands, bl.averaging_time, r.record_time)
        v0 = cp.convolve(r.forces, h, lead)
        fq, s = cp.record_psd(v0, r.fs, bl.window, bl.flat_fraction)
        l_vw = band_levels(fq, s, bl.bands, bl.averaging_time, r.record_time)
        for title, arr in ((f"{exc}: time series (whole response) − S_vv (window {bl.window} "
                            "on forces)", l_ts - bl.levels),
                           (f"{exc}: window on the velocity − window on the forces "
                            f"({bl.window})", l_vw - bl.levels)):
            lines += [f"**{title}**, dB", "",
                      "| band (Hz) | level at 0 m | " + " | ".join(names) + " |",
                      "|---|---|" + "---|" * len(names)]
            for k, fb in enumerate(bl.nominal):
                lines.append(f"| {fb:g} | {bl.levels[k, 0]:.1f} | "
                             + " | ".join(f"{x:+.2f}" for x in arr[k]) + " |")
            lines.append("")
        stats[exc] = (np.max(np.abs(l_ts - bl.levels)),
                      np.max(np.abs(l_vw - bl.levels)[:, 0]),
                      np.max(np.abs(l_vw - bl.levels)[bl.nominal >= 16.0]),
                      np.max(np.abs(l_vw - bl.levels)[bl.nominal >= 10.0]),
                      np.max(np.abs(l_cut - bl.levels), axis=0))
        lines += [f"Impulse responses ({exc}): {h.shape[0]} taps, largest energy fraction "
                  f"at the ends of the period (before −{lead / (2 * r.fs):.3f} s) "
                  f"{losses['acausal'].max():.1e} and (last {h.shape[0] // 8 / r.fs:.1f} s) "
                  f"{losses['tail'].max():.1e}.", ""]
    cut = ", ".join(f"{n} {stats['smooth'][4][j]:.1f}/{stats['total'][4][j]:.1f}"
                    for j, n in enumerate(names))
    lines += [
        "Reading: the whole response to the windowed forces (forces zero-padded by the lead "
        "and the response length, FFT convolution with h) has the band levels of S_vv "
        f"within {max(stats[e][0] for e in stats):.1e} dB in every band at every receiver, "
        "smooth and total (the two routes share one response, so they agree to rounding). "
        "Cut to the record length instead, the time series differs by up to (smooth/total, "
        f"dB) {cut}: where the response outlasts the record (the weak smooth field off the "
        "track, the total below 8 Hz there) the cut loses its end; likewise an S_vv on the "
        "record's own bins (period T) wraps the response after the record onto its start "
        "and samples the band energy at 1/T only, which is why the chain pads. Windowing "
        "the velocity instead of the forces (what the analyser node does), total response: "
        f"at most {stats['total'][1]:.2f} dB at 0 m in any band, {stats['total'][2]:.2f} dB "
        f"from 16 Hz up and {stats['total'][3]:.2f} dB from 10 Hz up at any distance; below "
        "10 Hz off the track, and for the smooth response far from the track, it differs "
        "by up to tens of dB — which is why the paper windows the forces (its Fig. 20) and "
        "why the offline bands do too.",
        "",
    ]
    curves = {0: [], 1: []}
    y = chain.transfer(rec)
    for name, flat, ls in (("hann", 0.0, "-"), ("tukey", 0.6, "--"), ("tukey", 0.9, "-."),
                           ("rectangular", 0.0, ":")):
        fq, s_vv = cp.spectral_response(rec.forces, rec.fs, y, name, flat, n_fft=n_fft)
        lv = band_levels(fq, s_vv, bands, rec.passage_time, n_fft / rec.fs)
        label = name if name != "tukey" else f"Tukey ({100 * flat:.0f} % flat)"
        for j in (0, 1):
            curves[j].append({"x": bands.nominal, "y": lv[:, j], "ls": ls, "label": label})
    for j in (0, 1):
        d = abs(chain.scenario.receivers.y[j])
        lines += [_fig(fig_dir, f"windows_smooth_{d:g}m.png", curves[j],
                       f"Smooth track at {d:g} m: window on the forces (paper Fig. 20)",
                       "Frequency, Hz", "Velocity level, dB re 1e-9 m/s", logx=True), ""]
    # interpolation accuracy of the ground table
    f = np.array([1.13, 2.17, 7.33, 16.1, 41.7, 99.9, 201.3])
    r = np.array([0.3, 0.95, 8.0, 16.3, 32.1, 60.7])
    yd = chain.ground.mobility(f, r, chain.scenario.ground.load_diameter)
    yi = cp._interp_frequency(np.asarray(chain.table.freqs), chain.table.mobility(r), f)
    e = 20 * np.log10(np.abs(yi / yd))
    g = chain.scenario.ground
    lines += [
        f"Ground table: {len(chain.table.freqs)} frequencies ({g.table_frequency_step:g} Hz "
        f"step to {g.table_max_frequency:g} Hz) × {len(chain.table.distances)} distances "
        f"({g.table_step:g} m), interpolated in frequency (log|Y| in lg f, unwrapped "
        "phase in f) and in distance (table) by `coupling.sleeper_mobility` — the former "
        "path, no longer used by the chain (above): accurate pointwise, not for cancelling "
        "sums. Error against direct evaluation at off-grid points, dB (phase errors "
        "≤ 0.06 rad up to 32 m):",
        "",
        "| f (Hz) | " + " | ".join(f"{x:g} m" for x in r) + " |",
        "|---|" + "---|" * r.size,
    ]
    for i in range(f.size):
        lines.append(f"| {f[i]:g} | " + " | ".join(f"{x:+.3f}" for x in e[i]) + " |")
    lines.append("")


def _run_bench(name, argv):
    """Run bench/<name>.py main(argv) from the source tree; return (exit code, stdout)."""
    import contextlib
    import importlib.util
    import io
    path = Path(__file__).resolve().parents[2] / "bench" / f"{name}.py"
    if not path.exists():
        return None, f"(bench/{name}.py not found: run from the source tree)"
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = mod.main(argv)
    return rc, buf.getvalue()


def _v_speed(lines, quick):
    """Run the benches (without Table 4, timed in section 6) and quote their output."""
    import os
    lines += ["## 6. Speed (bench/, this machine, "
              f"{os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} at the start)",
              "",
              "Targets: default prediction with the ground table cached ≤ 2 s; from cold "
              "≤ 10 s; coupling alone for 16 receivers ≤ 0.2 s; Table 4 ≤ 60 s with 2 "
              "workers (section 7). Each bench times a reference in the same run and "
              "checks equality.", ""]
    for name, argv in (("bench_coupling", ["--quick"] if quick else []),
                       ("bench_predict", ["--no-table4"] + (["--quick"] if quick else []))):
        rc, out = _run_bench(name, argv)
        lines += [f"`python bench/{name}.py {' '.join(argv)}` (exit {rc}):", "", "```",
                  out.strip(), "```", ""]


def validation_report(fig_dir, doc_dir, quick=False, workers=2, progress=None):
    """Compute the checks, draw the figures and return docs/validation.md text."""
    from railvib_ros import __version__
    from railvib_ros.chain.hybrid import Chain
    from railvib_ros.chain.prediction import predict
    prog = progress or (lambda f, m: None)
    fig_dir = Path(fig_dir)
    fig_dir.mkdir(parents=True, exist_ok=True)
    lines = [
        "# Validation of the hybrid chain",
        "",
        f"Generated by `railvib_study validation --out docs/validation.md` (railvib_ros "
        f"{__version__}); figures in docs/figures/. References: closed forms, the paper "
        "(Triepaischajonsak & Thompson, J. Sound Vib. 335 (2015) 147–173) and docs/model.md. "
        "Levels in dB re 1e-9 m/s; one-sided PSDs; e^{+iωt}; velocities positive downward "
        "in the core.",
        "",
    ]
    prog(0.05, "ground receptances")
    _v_ground(fig_dir, lines)
    chain = Chain(_scenario(CASES[3]))
    chain._want_velocity = True
    prog(0.2, "track checks")
    _v_track(fig_dir, lines, chain)
    prog(0.4, "ground bands")
    preds = {"soft": predict(_scenario(CASES[3]), table=chain.table, velocity=False),
             "stiff": predict(_scenario(CASES[8]), velocity=False)}
    _v_ground_bands(fig_dir, lines, preds)
    prog(0.6, "coupling checks")
    _v_coupling(fig_dir, lines, chain, quick)
    prog(0.65, "speed")
    _v_speed(lines, quick)
    prog(0.7, "Table 4")
    cases = (CASES[3], CASES[8]) if quick else CASES
    results, timings = table4(cases, workers)
    t4 = table4_markdown(results, timings).split("\n", 2)[2].replace("\n## ", "\n### ")
    lines += ["## 7. Table 4 side by side with the paper", "", t4]
    speeds = [(float(r["label"].split(", ")[1].split(" ")[0]), r) for r in results
              if r["label"].startswith("Soft ground, ") and r["label"].endswith(" m/s")
              and "axle" not in r["label"]]
    if len(speeds) > 1:
        v = np.array([x for x, _ in speeds])
        lines += ["", _fig(fig_dir, "sleeper_passing_vs_speed.png",
                           [{"x": v, "y": [r["total"][1] for _, r in speeds], "marker": "o",
                             "label": "total, 8 m"},
                            {"x": v, "y": [r["smooth"][1] for _, r in speeds], "marker": "s",
                             "label": "smooth (sleeper passing), 8 m"}],
                           "Level in the sleeper-passing band at 8 m vs speed (paper Fig. 25)",
                           "Train speed, m/s", "Velocity level, dB re 1e-9 m/s", logx=True),
                  ""]
    prog(1.0, "done")
    return "\n".join(lines)
