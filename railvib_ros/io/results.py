"""Files of a prediction: bands.csv, velocity NPZ, PNG plots and the configuration copy.

All file writing of the offline chain lives here; :mod:`railvib_ros.chain.hybrid` returns
arrays only. Every file carries the averaging time of the band levels, the configuration
digest and the package version (written after the computation succeeded).
"""

import csv
import json
from pathlib import Path

import numpy as np

__all__ = ["BANDS_COLUMNS", "EVENTS_COLUMNS", "write_events_csv", "write_bands_csv",
           "write_velocity_npz", "write_config",
           "plot_prediction", "write_prediction", "have_matplotlib", "plot_curves",
           "ASSESSMENT_COLUMNS", "evaluate_prediction", "write_assessment_csv",
           "write_assessment_report", "evaluate_prediction_components"]

BANDS_COLUMNS = ("excitation", "receiver", "distance_m", "band_hz", "level_db",
                 "averaging_time_s", "record_time_s", "window", "flat_fraction", "component")
"""Columns of bands.csv: the five of the issue first, then what defines the levels, then the
velocity component (x, y or z; see :func:`write_bands_csv`)."""


def write_bands_csv(pred, path):
    """Write one row per component, excitation, receiver and band (dB re 1e-9 m/s).

    ``band_hz`` is the nominal band centre; ``distance_m`` the distance from the track
    centre line; ``averaging_time_s`` the time the band mean squares are averaged over;
    ``component`` x (along the track), y (across) or z (vertical), in the order of
    ``pred.components`` (z only by default, so the vertical rows are those of earlier
    versions with the column added).
    """
    path = Path(path)
    with open(path, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(BANDS_COLUMNS)
        for comp, exc, rec, dist, band, lev in pred.component_rows():
            bl = pred.component_bands[comp][exc]
            w.writerow([exc, rec, f"{dist:g}", f"{band:g}", f"{lev:.3f}",
                        f"{bl.averaging_time:.6g}", f"{bl.record_time:.6g}", bl.window,
                        f"{bl.flat_fraction:g}", comp])
    return path


EVENTS_COLUMNS = ("excitation", "time_s", "position_m", "wheelset", "kind", "defect",
                  "peak_force_n", "peak_time_s", "min_force_n", "static_load_n",
                  "contact_lost", "digest", "version")
"""Columns of events.csv: the ground truth of every defect impact (one row per event)."""


def write_events_csv(pred, path):
    """Write one row per defect impact and excitation (``Prediction.events``).

    ``time_s`` is the kinematic time (from the start of the record) at which the defect's
    centre is at the contact, ``position_m`` the wheel's straight-track position then
    (track frame), ``defect`` the index among the scenario's defects (wheel flats, then
    rail dips, then rail joints, each in the order of ``defects.*``); forces in N. With no
    defects the file has the header only.
    """
    path = Path(path)
    with open(path, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(EVENTS_COLUMNS)
        for exc, events in pred.events.items():
            for e in events:
                w.writerow([exc, f"{e.time:.6f}", f"{e.position:.4f}", e.wheelset, e.kind,
                            e.defect, f"{e.peak_force:.6g}", f"{e.peak_time:.6f}",
                            f"{e.min_force:.6g}", f"{e.static_load:.6g}",
                            int(e.contact_lost), pred.digest, pred.version])
    return path


def write_velocity_npz(pred, path):
    """Write the receiver velocity time series (m/s) to NPZ.

    Arrays: ``time`` (n_t,) s; ``velocity_<excitation>`` (n_t, n_rec) m/s, vertical,
    positive downward (as earlier versions); ``velocity3_<excitation>`` (n_t, n_rec, n_c)
    m/s, the components ``components`` (x along the track, y left, z downward: the
    physics core's signs) in that order; ``receiver_names``, ``receiver_xy`` (n_rec, 2)
    m; scalars ``fs`` Hz, ``passage_time`` s; ``digest``, ``version``, ``convention``.
    """
    path = Path(path)
    rec = pred.receivers
    comps = tuple(pred.components)
    arrays = {f"velocity_{k}": v for k, v in pred.velocity.items()}
    arrays.update({f"velocity3_{k}": v for k, v in pred.velocity3.items()})
    np.savez_compressed(
        path, time=pred.time, receiver_names=np.array(rec.names), receiver_xy=rec.xy,
        fs=pred.fs, passage_time=pred.passage_time, digest=pred.digest,
        version=pred.version, components=np.array(comps),
        convention="velocity_*: vertical, positive downward (physics core); velocity3_*: "
                   "components x (along the track), y (left), z (downward) of the track "
                   "frame, in the order of `components`; e^{+iwt}",
        **arrays)
    return path


def write_config(pred, path):
    """Write the configuration that produced the result (ROS parameters YAML)."""
    path = Path(path)
    head = (f"# railvib_ros {pred.version}: configuration of this prediction\n"
            f"# digest: {pred.digest}\n"
            f"# physics digest: {pred.scenario.physics_digest}\n"
            + "".join(f"# warning: {w}\n" for w in pred.scenario.warnings))
    path.write_text(head + pred.scenario.to_yaml(), encoding="utf-8")
    return path


def have_matplotlib():
    """Return True if matplotlib (the ``plot`` extra) can be imported."""
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        return False
    return True


def _axes_bands(ax, title):
    ax.set_xscale("log")
    ax.set_xlabel("Frequency, Hz (one-third octave band centre)")
    ax.set_ylabel("Velocity level, dB re 1e-9 m/s")
    ax.set_title(title, fontsize=9)
    ax.grid(True, which="both", alpha=0.3)


def plot_prediction(pred, out_dir):
    """Write PNG plots like the paper's Figs. 22–23, 26 and a velocity plot.

    Returns
    -------
    list of Path
        The files written; empty if matplotlib is not installed.
    """
    if not have_matplotlib():
        return []
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    rec = pred.receivers
    files = []
    stamp = f"digest {pred.digest}, railvib_ros {pred.version}"
    for exc, bl in pred.bands.items():          # Figs. 22/23: one excitation, all distances
        fig, ax = plt.subplots(figsize=(6, 4.2))
        for j, name in enumerate(rec.names):
            ax.plot(bl.nominal, bl.levels[:, j], marker="o", ms=3,
                    label=f"{name} ({abs(rec.y[j]):g} m)")
        _axes_bands(ax, f"{pred.scenario.name}: {exc} ({bl.window}, averaged over "
                    f"{bl.averaging_time:.3g} s)\n{stamp}")
        ax.legend(fontsize=8)
        fig.tight_layout()
        files.append(out_dir / f"bands_{exc}.png")
        fig.savefig(files[-1], dpi=110)
        plt.close(fig)
    n = len(rec.names)                           # Fig. 26 style: excitations per receiver
    fig, axs = plt.subplots(1, n, figsize=(3.2 * n, 3.6), squeeze=False)
    for j, name in enumerate(rec.names):
        ax = axs[0, j]
        for exc, bl in pred.bands.items():
            ax.plot(bl.nominal, bl.levels[:, j], marker=".", label=exc)
        _axes_bands(ax, f"{name}, {abs(rec.y[j]):g} m")
        ax.legend(fontsize=7)
    fig.suptitle(f"{pred.scenario.name}: {stamp}", fontsize=8)
    fig.tight_layout()
    files.append(out_dir / "bands_by_receiver.png")
    fig.savefig(files[-1], dpi=110)
    plt.close(fig)
    if pred.velocity:
        fig, axs = plt.subplots(n, 1, figsize=(7, 1.8 * n), sharex=True, squeeze=False)
        for j, name in enumerate(rec.names):
            for exc, v in pred.velocity.items():
                axs[j, 0].plot(pred.time, -v[:, j] * 1e3, lw=0.6, label=exc)
            axs[j, 0].set_ylabel(f"{name}\nmm/s (up)", fontsize=8)
            axs[j, 0].grid(alpha=0.3)
        axs[0, 0].legend(fontsize=7, ncol=3)
        axs[-1, 0].set_xlabel("Time, s")
        fig.suptitle(f"{pred.scenario.name}: vertical velocity (z up); {stamp}", fontsize=8)
        fig.tight_layout()
        files.append(out_dir / "velocity.png")
        fig.savefig(files[-1], dpi=110)
        plt.close(fig)
    return files


ASSESSMENT_COLUMNS = (
    "excitation", "receiver", "distance_m", "kb_fmax", "kb_fti_max", "n_takte", "kb_ftm",
    "kb_ftr", "a_u", "a_o", "a_r", "din4150_2_met", "din4150_2_rule", "ppv_mm_s",
    "f_dom_zero_crossing_hz", "f_dom_fft_hz", "din4150_3_line_mm_s", "din4150_3_ok", "vdb",
    "fta_limit_vdb", "fta_ok", "vdv_b", "a_w_rms", "level", "message", "component",
    "kb_fmax_component", "ppv_component")
"""Columns of assessment.csv (DIN 4150-2 KB, DIN 4150-3 PPV, FTA VdB, BS 6472-1 Wb VDV).

``component``: x, y or z (that component alone), or ``max`` (over the components, the row
the verdicts on the receiver are; :func:`railvib_ros.analysis.assessment.evaluate_components`);
``kb_fmax_component``, ``ppv_component``: the component the row's KB_Fmax and PPV (with its
dominant frequencies and line) come from."""

_LEVEL_NAMES = ("OK", "WARN", "ERROR")


def evaluate_prediction(pred):
    """Return {excitation: :data:`railvib_ros.analysis.assessment.Evaluation`} of the vertical."""
    from railvib_ros.analysis import assessment
    spec = pred.scenario.assessment
    return {exc: assessment.evaluate(v, pred.fs, spec) for exc, v in pred.velocity.items()}


def evaluate_prediction_components(pred):
    """Return {excitation: :data:`railvib_ros.analysis.assessment.ComponentEvaluation`}.

    Of every component of ``pred.components`` (``pred.velocity3``); with the vertical only,
    the same numbers as :func:`evaluate_prediction`.
    """
    from railvib_ros.analysis import assessment
    spec = pred.scenario.assessment
    comps = tuple(getattr(pred, "components", ("z",)))
    v3 = pred.velocity3 if comps != ("z",) else {e: v[:, :, None]
                                                 for e, v in pred.velocity.items()}
    return {exc: assessment.evaluate_components(v, pred.fs, spec, comps)
            for exc, v in v3.items()}


def _assessment_rows(evaluations):
    """Yield (excitation, component label, Evaluation, kb component, ppv component) rows."""
    for exc, ev in evaluations.items():
        if not hasattr(ev, "per_component"):                 # a vertical Evaluation
            n = len(ev.level)
            yield exc, "z", ev, ["z"] * n, ["z"] * n
            continue
        for c in ev.components:
            n = len(ev.per_component[c].level)
            yield exc, c, ev.per_component[c], [c] * n, [c] * n
        if len(ev.components) > 1:
            yield exc, "max", ev.max, ev.kb_fmax_component, ev.ppv_component


def write_assessment_csv(pred, path, evaluations):
    """Write one row per excitation, component and receiver (see ASSESSMENT_COLUMNS).

    ``evaluations``: from :func:`evaluate_prediction` (vertical: rows of component z) or
    :func:`evaluate_prediction_components` (rows per component, then with more than one
    component a ``max`` row per receiver, on which the verdicts on the receiver are).
    KB quantities dimensionless (velocity in units of 1 mm/s); PPV and the DIN 4150-3 line in
    mm/s; VdB re 1 µin/s; VDV in m s^-1.75; a_w in m/s²; level OK | WARN | ERROR.
    """
    path = Path(path)
    rec = pred.receivers
    with open(path, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(ASSESSMENT_COLUMNS)
        for exc, comp, ev, kb_comp, ppv_comp in _assessment_rows(evaluations):
            r = ev.assessment
            for j, name in enumerate(rec.names):
                w.writerow([
                    exc, name, f"{abs(rec.y[j]):g}", f"{r.kb_fmax[j]:.4g}",
                    f"{np.max(r.kb_fti[:, j]):.4g}", r.kb_fti.shape[0], f"{r.kb_ftm[j]:.4g}",
                    "" if np.isnan(ev.kb_ftr[j]) else f"{ev.kb_ftr[j]:.4g}",
                    f"{ev.a_u:g}", f"{ev.a_o:g}", f"{ev.a_r:g}",
                    "" if ev.din4150_2_met[j] is None else str(ev.din4150_2_met[j]).lower(),
                    ev.din4150_2_rule[j], f"{r.ppv[j] * 1e3:.4g}",
                    f"{r.dominant_frequency[j]:.4g}", f"{r.dominant_frequency_fft[j]:.4g}",
                    f"{r.din4150_3_line[j] * 1e3:.4g}", str(bool(r.din4150_3_ok[j])).lower(),
                    f"{r.vdb[j]:.2f}", f"{ev.fta_limit:g}", str(bool(ev.fta_ok[j])).lower(),
                    f"{r.vdv_b[j]:.4g}", f"{r.a_w_rms[j]:.4g}", _LEVEL_NAMES[ev.level[j]],
                    ev.message[j], comp, kb_comp[j], ppv_comp[j]])
    return path


def _component_records(pred, evaluations, exc):
    """Return [(component, velocity (n_t, n_rec), Evaluation)] of one excitation."""
    ev = evaluations[exc]
    if not hasattr(ev, "per_component"):                     # a vertical Evaluation
        return [("z", pred.velocity[exc], ev)]
    comps = tuple(ev.components)
    v3 = (pred.velocity3[exc] if comps != ("z",) else pred.velocity[exc][:, :, None])
    return [(c, v3[:, :, i], ev.per_component[c]) for i, c in enumerate(comps)]


def _plot_assessment(pred, out_dir, evaluations):
    """KB_F(t) per component and receiver with A_u, A_o, A_r; PPV on the DIN 4150-3 chart.

    One KB_F panel per component (x, y, z as predicted; KB weights every direction alike),
    and one DIN 4150-3 chart with each component's PPV at its dominant frequency.
    """
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from railvib_ros.analysis import assessment, din4150_2, din4150_3

    spec = pred.scenario.assessment
    rec = pred.receivers
    exc = "total" if "total" in evaluations else next(iter(evaluations))
    parts = _component_records(pred, evaluations, exc)
    period = assessment.judged_period(spec)
    fig = plt.figure(figsize=(11, 2.2 + 2.0 * len(parts)))
    grid = fig.add_gridspec(len(parts), 2)
    ax2 = fig.add_subplot(grid[:, 1])
    markers = {"x": "s", "y": "^", "z": "o"}
    for i, (comp, v, ev) in enumerate(parts):
        ax1 = fig.add_subplot(grid[i, 0])
        kbf = din4150_2.kb_f(v, pred.fs, spec.kb_range)
        for j, name in enumerate(rec.names):
            ax1.plot(pred.time, kbf[:, j], lw=0.8, label=f"{name} ({abs(rec.y[j]):g} m)")
        for val, lab, ls in ((ev.a_u, "A_u", "--"), (ev.a_o, "A_o", "-"),
                             (ev.a_r, "A_r", ":")):
            ax1.axhline(val, color="k", ls=ls, lw=0.8)
            ax1.annotate(f"{lab} = {val:g}", (pred.time[0], val), fontsize=7, va="bottom")
        ax1.set_yscale("log")
        ax1.set_ylim(bottom=max(1e-3 * min(float(np.max(kbf)), ev.a_u), 1e-6))
        ax1.set_ylabel(f"KB_F, {comp}")
        ax1.set_title(f"{exc}: KB_F(t) of component {comp}, DIN 4150-2 area "
                      f"{spec.area_category}, {period}", fontsize=8)
        ax1.grid(True, which="both", alpha=0.3)
        if i == 0:
            ax1.legend(fontsize=7)
        if i == len(parts) - 1:
            ax1.set_xlabel("Time, s")
        r = ev.assessment
        f_pt = np.where(np.isfinite(r.dominant_frequency), r.dominant_frequency,
                        r.dominant_frequency_fft)
        for j, name in enumerate(rec.names):
            ax2.plot(f_pt[j], r.ppv[j] * 1e3, markers.get(comp, "o"), color=f"C{j}",
                     label=f"{name} {comp}")
    f = np.logspace(0, np.log10(200.0), 200)
    for bc, ls in ((1, "-"), (2, "--"), (3, ":")):
        ax2.plot(f, din4150_3.din4150_3_guideline(f, bc), "k", ls=ls, lw=0.9,
                 label=f"DIN 4150-3 line {bc}")
    ax2.set_xscale("log")
    ax2.set_yscale("log")
    ax2.set_xlabel("Dominant frequency (zero crossing), Hz")
    ax2.set_ylabel("PPV, mm/s")
    ax2.set_title(f"{exc}: PPV vs frequency per component, building class "
                  f"{spec.building_class}", fontsize=8)
    ax2.grid(True, which="both", alpha=0.3)
    ax2.legend(fontsize=6, ncol=2)
    fig.suptitle(f"{pred.scenario.name}: digest {pred.digest}, railvib_ros {pred.version}",
                 fontsize=8)
    fig.tight_layout()
    path = Path(out_dir) / "assessment.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_assessment_report(pred, out_dir, evaluations, plots=True):
    """Write assessment.md (one page) and, with matplotlib, assessment.png; return paths.

    ``evaluations`` as for :func:`write_assessment_csv`: with
    :func:`evaluate_prediction_components` a row per component and receiver (and a ``max``
    row, the verdict on the receiver, with more than one component) and a KB_F panel per
    component; VDV with the weighting of each component's direction (Wb vertical, Wd
    horizontal, BS 6472-1).
    """
    from railvib_ros.analysis import assessment, bs6472
    out_dir = Path(out_dir)
    spec = pred.scenario.assessment
    png = _plot_assessment(pred, out_dir, evaluations) if plots and have_matplotlib() \
        else None
    rec = pred.receivers
    lines = [f"# Assessment: {pred.scenario.name}", "",
             f"digest {pred.digest}, railvib_ros {pred.version}; velocity at {pred.fs:g} Hz, "
             f"record {pred.time[-1] - pred.time[0]:.3g} s.", "",
             f"DIN 4150-2 (KB, {spec.kb_range} range, F = 0.125 s, 30 s Takte; one KB "
             f"weighting for every direction): area category {spec.area_category}, "
             f"{assessment.judged_period(spec)}, source {spec.source}; "
             f"DIN 4150-3 building class {spec.building_class} (Table 1, foundation; each "
             "component against the line at its own dominant frequency); "
             f"FTA 2018 Table 6-3 category {spec.fta_category}, {spec.fta_events} events; "
             "BS 6472-1 VDV of the exact acceleration, Wb for the vertical (z), Wd for the "
             "horizontal (x, y) components.", "",
             "| excitation | component | receiver | KB_Fmax | KB_FTm | KB_FTr | DIN 4150-2 "
             "| PPV mm/s | f Hz | line mm/s | VdB | VDV | level |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for exc, comp, ev, _, _ in _assessment_rows(evaluations):
        r = ev.assessment
        w = "max" if comp == "max" else bs6472.component_weighting(comp)
        for j, name in enumerate(rec.names):
            kbftr = "-" if np.isnan(ev.kb_ftr[j]) else f"{ev.kb_ftr[j]:.3g}"
            lines.append(
                f"| {exc} | {comp} | {name} | {r.kb_fmax[j]:.3g} | {r.kb_ftm[j]:.3g} | "
                f"{kbftr} | {ev.din4150_2_rule[j]} | {r.ppv[j] * 1e3:.3g} | "
                f"{r.dominant_frequency[j]:.3g} | {r.din4150_3_line[j] * 1e3:.3g} | "
                f"{r.vdb[j]:.1f} | {r.vdv_b[j]:.3g} ({w}) | {_LEVEL_NAMES[ev.level[j]]} |")
    lines += ["", f"Guide values A_u = {ev.a_u:g}, A_o = {ev.a_o:g}, A_r = {ev.a_r:g}; FTA "
              f"criterion {ev.fta_limit:g} VdB.", ""]
    if png is not None:
        lines += [f"![KB_F(t) per component and PPV on the DIN 4150-3 chart]({png.name})",
                  ""]
    md = out_dir / "assessment.md"
    md.write_text("\n".join(lines), encoding="utf-8")
    return md, png


def write_prediction(pred, out_dir, plots=True):
    """Write bands.csv, velocity.npz, config.yaml, events.csv, summary.json and PNGs.

    With the velocity time series also assessment.csv and the one-page assessment report
    (assessment.md, assessment.png).

    Returns
    -------
    dict
        ``{"bands": Path, "velocity": Path, "config": Path, "events": Path,
        "summary": Path, "plots": [Path, ...], "plot_note": str, "assessment": Path | None,
        "report": Path | None}``.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    out = {"bands": write_bands_csv(pred, out_dir / "bands.csv"),
           "velocity": write_velocity_npz(pred, out_dir / "velocity.npz"),
           "config": write_config(pred, out_dir / "config.yaml"),
           "events": write_events_csv(pred, out_dir / "events.csv")}
    note = ""
    if plots and not have_matplotlib():
        note = ("matplotlib is not installed: no PNG plots written (install the `plot` "
                "extra: pip install 'railvib_ros[plot]')")
    out["plots"] = plot_prediction(pred, out_dir) if plots else []
    out["assessment"] = out["report"] = None
    if pred.velocity:
        # every component in assessment.csv and in the one-page report
        per_comp = evaluate_prediction_components(pred)
        out["assessment"] = write_assessment_csv(pred, out_dir / "assessment.csv",
                                                 per_comp)
        out["report"], png = write_assessment_report(pred, out_dir, per_comp, plots)
        if png is not None:
            out["plots"].append(png)
    out["plot_note"] = note
    summary = {
        "scenario": pred.scenario.name, "digest": pred.digest,
        "physics_digest": pred.scenario.physics_digest, "version": pred.version,
        "passage_time_s": pred.passage_time, "fs_hz": pred.fs,
        "keq_n_per_m": pred.keq, "ceq_n_s_per_m": pred.ceq,
        "bands": {k: {"window": b.window, "flat_fraction": b.flat_fraction,
                      "windowed": b.windowed, "averaging_time_s": b.averaging_time,
                      "record_time_s": b.record_time} for k, b in pred.bands.items()},
        "impulse_response_losses": dict(pred.impulse_losses),
        "timings_s": dict(pred.timings), "plot_note": note,
        "warnings": list(pred.scenario.warnings),
    }
    out["summary"] = out_dir / "summary.json"
    out["summary"].write_text(json.dumps(summary, indent=2), encoding="utf-8")
    return out


def plot_curves(path, curves, title, xlabel, ylabel, logx=False, logy=False, note=None):
    """Write one PNG with several curves; return its path, or None without matplotlib.

    Parameters
    ----------
    path : str or Path
    curves : list of dict
        Each ``{"x": (n,), "y": (n,), "label": str}`` plus optional matplotlib style keys
        (``"ls"``, ``"marker"``, ``"color"``, ``"lw"``).
    title, xlabel, ylabel : str
    logx, logy : bool
    note : str, optional
        Small text under the title (digest, averaging time).
    """
    if not have_matplotlib():
        return None
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.2, 4.2))
    for c in curves:
        style = {k: v for k, v in c.items() if k not in ("x", "y", "label")}
        ax.plot(c["x"], c["y"], label=c.get("label"), **style)
    if logx:
        ax.set_xscale("log")
    if logy:
        ax.set_yscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    import textwrap
    ax.set_title(title + ("\n" + "\n".join(textwrap.wrap(note, 90)) if note else ""),
                 fontsize=8)
    ax.grid(True, which="both", alpha=0.3)
    if any(c.get("label") for c in curves):
        ax.legend(fontsize=7)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
