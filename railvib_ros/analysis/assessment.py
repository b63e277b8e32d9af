"""Assessment of a vibration record to all the standards at once, with verdicts and alarms.

:func:`assess`: every quantity of one record (DIN 4150-2 KB, DIN 4150-3 PPV, FTA VdB,
BS 6472 VDV: :mod:`~railvib_ros.analysis.din4150_2`, :mod:`~railvib_ros.analysis.din4150_3`,
:mod:`~railvib_ros.analysis.fta`, :mod:`~railvib_ros.analysis.bs6472`); :func:`evaluate`:
with the verdicts and the alarm levels (the analyser's and ``railvib_predict``'s call);
:func:`evaluate_components`: of a three-component record, per component and the maximum
over components. Velocity in m/s, ``fs`` in Hz, time on axis 0.
"""

from collections import namedtuple

import numpy as np

from railvib_ros.analysis._common import (
    NOT_RATED, NotRatable, _cf, _finite_time, _method, _record, check_threshold)
from railvib_ros.analysis.bs6472 import component_weighting
from railvib_ros.analysis.din4150_2 import (
    TAKT, Din4150_2Verdict, Exposure, _kb_f_cf, _kb_range, _takt_max_cf, assessment_period,
    clock_takt_maxima, din4150_2_verdict, guide_values, kb_ftm, kb_ftr)
from railvib_ros.analysis.din4150_3 import _dominant_cf, _peak_index, din4150_3_guideline
from railvib_ros.analysis.fta import V_REF_FTA, _max_running_rms_cf, fta_verdict
from railvib_ros.analysis.weighting import _check_fs, _weighted_cf

__all__ = [
    "Assessment", "assess", "OK", "WARN", "ERROR", "ALARM_CAUSES", "Evaluation", "evaluate",
    "judged_period", "ComponentEvaluation", "evaluate_components",
]


Assessment = namedtuple("Assessment", (
    "kb_fmax", "kb_fti", "kb_ftm", "ppv", "dominant_frequency", "dominant_frequency_fft",
    "din4150_3_line", "din4150_3_ok", "vdb", "vdv_b", "a_w_rms", "a_u", "kb_fmax_over_a_u",
))
Assessment.__doc__ = """All assessment quantities of one record, each (n_ch,) (or scalar).

kb_fmax : KB_Fmax; kb_fti : (n_takt, n_ch) KB_FTi; kb_ftm : KB_FTm; ppv : m/s;
dominant_frequency (zero crossing), dominant_frequency_fft : Hz; din4150_3_line : m/s at the
zero-crossing frequency; din4150_3_ok : bool; vdb : dB re 1 µin/s; vdv_b : m s^-1.75 (Wb
of the exact acceleration); a_w_rms : m/s² (Wb); a_u : DIN 4150-2 A_u of the period;
kb_fmax_over_a_u : bool.
"""


def _vdv_weighting(weighting):
    if weighting not in ("Wb", "Wd"):
        raise ValueError(f"weighting = {weighting!r} must be 'Wb' (vertical) or 'Wd' "
                         "(horizontal)")
    return weighting


def assess(v, fs, range="building", area_category=4, period="day", building_class=2,
           source="rail", method="iir", takt=TAKT, t0=None, weighting="Wb"):
    """All assessment quantities of a velocity record ``v`` (m/s) at ``fs`` Hz.

    ``weighting``: of the VDV and a_w (fields ``vdv_b``, ``a_w_rms``): ``"Wb"`` for the
    vertical, ``"Wd"`` for a horizontal component (BS 6472-1:2008; ISO 2631-1:1997 weights
    x, y with Wd too): :func:`~railvib_ros.analysis.bs6472.component_weighting`.

    ``t0``: None, Takte from the first sample; else the site-clock time of the first sample
    (s), Takte on that clock (:func:`~railvib_ros.analysis.din4150_2.clock_takt_maxima`).

    KB with the IIR filter of the chosen range (the meter's route); Wb VDV and a_w (of the
    exact acceleration, over the record length) by ``method`` (``"iir"``: derivative folded
    into the filter; ``"fft"``: exact analogue response). The DIN 4150-3 line is taken at the
    zero-crossing frequency, or at the FFT one where the peak's half-wave is cut by the
    record's end. Returns an :data:`Assessment`.

    Examples
    --------
    1 mm/s at 16 Hz: PPV 1 mm/s, the DIN 4150-3 line 2 at 16 Hz, 5 + 10·6/40 = 6.5 mm/s.

    >>> import numpy as np
    >>> from railvib_ros.analysis import assess
    >>> v = 1e-3 * np.sin(2 * np.pi * 16 * np.arange(8000) / 1000.0)
    >>> r = assess(v, 1000.0)
    >>> round(float(r.ppv) * 1e3, 3), round(float(r.din4150_3_line) * 1e3, 3)
    (1.0, 6.5)
    >>> round(float(r.kb_fmax), 3), bool(r.din4150_3_ok)
    (0.68, True)
    """
    a = _record(v, min_samples=3)
    weighting = _vdv_weighting(weighting)
    fs = _check_fs(_check_fs(fs, _kb_range(range)), weighting)
    g = guide_values(area_category, period, source)
    x = _cf(a)
    kbf = _kb_f_cf(x, fs, range, "iir")
    fti = (_takt_max_cf(kbf, fs, takt) if t0 is None
           else clock_takt_maxima(kbf.T, fs, t0, takt)[1])
    peak = _peak_index(x)
    p = np.abs(x[np.arange(x.shape[0]), peak])
    f_zc = _dominant_cf(x, fs, "zero_crossing", peak)
    f_fft = _dominant_cf(x, fs, "fft", peak)
    f_line = np.where(np.isfinite(f_zc), f_zc, f_fft)
    line = din4150_3_guideline(f_line, building_class) * 1e-3
    aw = _weighted_cf(x, fs, weighting, "velocity", _method(method))
    with np.errstate(divide="ignore"):
        lv = 20.0 * np.log10(_max_running_rms_cf(x, fs, 1.0) / V_REF_FTA)
    kbfmax = np.max(kbf, axis=-1)
    aw2 = np.multiply(aw, aw, out=aw)          # a_w², in place (aw is not used again)
    ms = np.mean(aw2, axis=-1)
    vdv4 = np.einsum("ij,ij->i", aw2, aw2) / fs     # ∫ a_w⁴ dt without a⁴ temporary
    out = Assessment(
        kb_fmax=kbfmax, kb_fti=fti, kb_ftm=kb_ftm(fti), ppv=p, dominant_frequency=f_zc,
        dominant_frequency_fft=f_fft, din4150_3_line=line, din4150_3_ok=p <= line,
        vdb=lv, vdv_b=vdv4 ** 0.25,
        a_w_rms=np.sqrt(ms), a_u=np.full(p.shape, g.a_u),
        kb_fmax_over_a_u=kbfmax > g.a_u)
    if a.ndim == 1:
        out = Assessment(*(f[:, 0] if i == 1 else f[0] for i, f in enumerate(out)))
    return out


# ------------------------------------------------------------------- verdicts and alarms
#: Alarm levels, as diagnostic_msgs/DiagnosticStatus numbers them.
OK, WARN, ERROR = 0, 1, 2

#: Why an alarm fires, with the level it raises, in the order the message names them: PPV
#: above alarm_ppv_fraction × the DIN 4150-3 line; KB_Fmax above A_o; KB_Fmax above
#: alarm_kb_fmax (A_u if 0); at night a KB_FTi above alarm_kb_fti_night; KB_FTr above A_r;
#: the VdB above the FTA criterion.
ALARM_CAUSES = {
    "ppv_over_din4150_3_line": ERROR,
    "kb_fmax_over_a_o": ERROR,
    "kb_fmax_over_alarm": WARN,
    "kb_fti_over_night_alarm": WARN,
    "kb_ftr_over_a_r": WARN,
    "vdb_over_fta": WARN,
}

Evaluation = namedtuple("Evaluation", (
    "assessment", "a_u", "a_o", "a_r", "kb_ftr", "din4150_2_met", "din4150_2_rule",
    "fta_limit", "fta_ok", "level", "message", "din4150_2_status", "din4150_2_reason",
    "causes",
))
Evaluation.__doc__ = """An :data:`Assessment` with the standards' verdicts and alarm levels.

a_u, a_o, a_r : DIN 4150-2 guide values of the area category and period; kb_ftr : (n_ch,)
KB_FTr of ``trains_per_period`` such pass-bys (NaN if not rated); din4150_2_met : list of
True / False / None (None: not rated); din4150_2_rule : list of str (the rule that decided,
:data:`~railvib_ros.analysis.din4150_2.Din4150_2Verdict`); fta_limit : VdB; fta_ok :
(n_ch,) bool; level : (n_ch,) int, OK / WARN / ERROR; message : list of str, why, for
people (empty for OK); din4150_2_status : list of str, ``"rated"`` or ``"not_rated"``
(A_u < KB_Fmax <= A_o and no KB_FTr: ``trains_per_period`` 0); din4150_2_reason : list of
str, why not rated ("" if rated); causes : list of tuple of str, the :data:`ALARM_CAUSES`
that fired, in the message's order (empty for OK).
"""


def judged_period(spec, t0=None):
    """Return the period ("day" | "night") whose guide values judge a record.

    ``spec.period`` itself, or for ``"clock"`` the period of the record's first sample,
    ``t0`` on the site clock (:func:`~railvib_ros.analysis.din4150_2.assessment_period`
    with ``spec.utc_offset``, hours, 0 if absent); a record without a time (``t0`` None,
    offline) is judged by day.

    Examples
    --------
    >>> from types import SimpleNamespace
    >>> from railvib_ros.analysis import judged_period
    >>> clock = SimpleNamespace(period="clock", utc_offset=1.0)
    >>> judged_period(clock, 4.5 * 3600.0), judged_period(clock, 5.5 * 3600.0)
    ('night', 'day')
    >>> judged_period(clock), judged_period(SimpleNamespace(period="night"))
    ('day', 'night')
    """
    if spec.period != "clock":
        return spec.period
    if t0 is None:
        return "day"
    return assessment_period(_finite_time(t0), getattr(spec, "utc_offset", 0.0))


def evaluate(v, fs, spec, t0=None, weighting="Wb"):
    """Assess a velocity record (n_t, n_ch) and judge it with the settings ``spec``.

    ``spec``: anything with the fields of :class:`railvib_ros.config.AssessmentSpec`
    (kb_range, area_category, period, source, trains_per_period, building_class,
    fta_category, fta_events, alarm_kb_fmax, alarm_kb_fti_night, alarm_ppv_fraction;
    utc_offset optional). ``t0``: the site-clock time of the first sample (s since the
    epoch, UTC, as the ROS stamps), for Takte on the site clock and ``period = "clock"``
    (:func:`judged_period`); None (offline): Takte from the first sample. ``weighting``:
    of the VDV and a_w, "Wb" (vertical) or "Wd" (horizontal), see :func:`assess`.

    Alarm levels per column: ERROR if PPV > alarm_ppv_fraction × the DIN 4150-3 line or
    KB_Fmax > A_o; WARN if KB_Fmax > alarm_kb_fmax (0: A_u), at night a KB_FTi >
    alarm_kb_fti_night, KB_FTr > A_r, or the VdB above the FTA criterion; OK otherwise
    (:data:`ALARM_CAUSES`, the field ``causes``).

    Raises
    ------
    NotRatable
        The record is valid but cannot be rated: fewer than 3 samples, or ``fs`` not above
        twice the low-pass corner of the KB range's or ``weighting``'s band.
    ValueError
        Bad input: a record not (n_t,) or (n_t, n_ch) or not finite, a setting of ``spec``
        out of its range.

    Examples
    --------
    With the default settings (residential, day, no KB_FTr): 1 mm/s at 16 Hz is within the
    DIN 4150-3 line, but KB_Fmax 0.68 > A_u and 88.9 VdB > 72 VdB: WARN, DIN 4150-2 not
    rated.

    >>> import numpy as np
    >>> from railvib_ros.analysis import WARN, evaluate
    >>> from railvib_ros.config import load_scenario
    >>> spec = load_scenario(None).assessment
    >>> v = 1e-3 * np.sin(2 * np.pi * 16 * np.arange(8000) / 1000.0)
    >>> ev = evaluate(v[:, None], 1000.0, spec)
    >>> ev.level.tolist() == [WARN], ev.causes, ev.din4150_2_status
    (True, [('kb_fmax_over_alarm', 'vdb_over_fta')], ['not_rated'])
    >>> ev.message
    ['KB_Fmax 0.68 > 0.15; 88.9 VdB > FTA 72 VdB']
    """
    a = _record(v, min_samples=0)
    if a.shape[0] < 3:
        raise NotRatable(f"v must hold at least 3 sample(s) along axis 0, got n_t = "
                         f"{a.shape[0]}")
    for name in (_kb_range(spec.kb_range), _vdv_weighting(weighting)):
        _check_fs(fs, name, error=NotRatable)
    if a.ndim == 1:
        a = a[:, None]
    period = judged_period(spec, t0)
    res = assess(a, fs, range=spec.kb_range, area_category=spec.area_category,
                 period=period, building_class=spec.building_class, source=spec.source,
                 method="fft", t0=t0, weighting=weighting)
    return _judge(res, spec, period)


def _judge(res, spec, period):
    """Verdicts and alarm levels of an :data:`Assessment` with (n_ch,) fields (evaluate)."""
    g = guide_values(spec.area_category, period, spec.source)
    warn_kb = check_threshold("alarm_kb_fmax", spec.alarm_kb_fmax, -1.0) or g.a_u
    warn_fti = check_threshold("alarm_kb_fti_night", spec.alarm_kb_fti_night)
    ppv_fraction = check_threshold("alarm_ppv_fraction", spec.alarm_ppv_fraction)
    fta_ok, fta_limit = fta_verdict(res.vdb, spec.fta_category, spec.fta_events)
    n_ch = res.kb_fmax.shape[0]
    n_takte = res.kb_fti.shape[0]
    kbftr = np.full(n_ch, np.nan)
    verdicts, levels, messages, causes = [], np.zeros(n_ch, int), [], []
    for j in range(n_ch):
        if spec.trains_per_period > 0:
            kbftr[j] = kb_ftr([Exposure(res.kb_ftm[j],
                                        n_takte * TAKT * spec.trains_per_period, False)],
                              period)
        try:
            d = din4150_2_verdict(res.kb_fmax[j], None if np.isnan(kbftr[j]) else kbftr[j],
                                  spec.area_category, period, spec.source)
        except NotRatable as e:
            d = Din4150_2Verdict(None, "A_u<KB_Fmax<=A_o, KB_FTr not rated", *g, NOT_RATED,
                                 f"{e}: trains_per_period = {spec.trains_per_period} gives "
                                 "no KB_FTr")
        verdicts.append(d)
        why = []                    # (cause, text), in the order of ALARM_CAUSES
        if res.ppv[j] > ppv_fraction * res.din4150_3_line[j]:
            why.append(("ppv_over_din4150_3_line",
                        f"PPV {res.ppv[j] * 1e3:.3g} mm/s > {ppv_fraction:g} x DIN 4150-3 "
                        f"line {res.din4150_3_line[j] * 1e3:.3g} mm/s"))
        if res.kb_fmax[j] > g.a_o:
            why.append(("kb_fmax_over_a_o", f"KB_Fmax {res.kb_fmax[j]:.3g} > A_o {g.a_o:g}"))
        elif res.kb_fmax[j] > warn_kb:
            why.append(("kb_fmax_over_alarm", f"KB_Fmax {res.kb_fmax[j]:.3g} > {warn_kb:g}"))
        fti_max = float(np.max(res.kb_fti[:, j]))
        if period == "night" and fti_max > warn_fti:
            why.append(("kb_fti_over_night_alarm",
                        f"KB_FTi {fti_max:.3g} > {warn_fti:g} at night"))
        if d.met is False and d.rule == "KB_FTr>A_r":
            why.append(("kb_ftr_over_a_r", f"KB_FTr {kbftr[j]:.3g} > A_r {g.a_r:g}"))
        if not fta_ok[j]:
            why.append(("vdb_over_fta", f"{res.vdb[j]:.1f} VdB > FTA {fta_limit:g} VdB"))
        levels[j] = max((ALARM_CAUSES[c] for c, _ in why), default=OK)
        messages.append("; ".join(text for _, text in why))
        causes.append(tuple(c for c, _ in why))
    return Evaluation(res, g.a_u, g.a_o, g.a_r, kbftr, [d.met for d in verdicts],
                      [d.rule for d in verdicts], fta_limit, fta_ok, levels, messages,
                      [d.status for d in verdicts], [d.reason for d in verdicts], causes)


# ------------------------------------------------------------------- over components
ComponentEvaluation = namedtuple("ComponentEvaluation", (
    "components", "per_component", "max", "kb_fmax_components", "kb_fmax_component",
    "ppv_components", "ppv_component", "over_line_components",
))
ComponentEvaluation.__doc__ = """Evaluations of a multi-component record, per receiver.

components : tuple of str; per_component : dict component → :data:`Evaluation` of that
component's (n_rec,) channels; max : :data:`Evaluation` over components (see
:func:`evaluate_components`); kb_fmax_components, ppv_components : (n_rec, n_c) KB_Fmax and
PPV (m/s) per component; kb_fmax_component, ppv_component : list of str, the component of
each receiver's maximum; over_line_components : list of tuple of str, per receiver the
components whose PPV is above alarm_ppv_fraction × their own DIN 4150-3 line.
"""


def _max_over_components(per, comps):
    """Return the :data:`Assessment` over components, and the PPV component (n_rec,)."""
    rs = [per[c].assessment for c in comps]

    def stack(name):
        return np.stack([np.asarray(getattr(r, name), dtype=float) for r in rs], axis=-1)
    p = stack("ppv")
    k = np.argmax(p, axis=-1)                               # (n_rec,) PPV component

    def of_ppv(name):
        return np.take_along_axis(stack(name), k[:, None], axis=-1)[:, 0]
    kbfmax = np.max(stack("kb_fmax"), axis=-1)
    ppv_ = np.max(p, axis=-1)
    line = of_ppv("din4150_3_line")
    return Assessment(
        kb_fmax=kbfmax, kb_fti=np.max(stack("kb_fti"), axis=-1),
        kb_ftm=np.max(stack("kb_ftm"), axis=-1), ppv=ppv_,
        dominant_frequency=of_ppv("dominant_frequency"),
        dominant_frequency_fft=of_ppv("dominant_frequency_fft"), din4150_3_line=line,
        # DIN 4150-3: every component against the line at its own dominant frequency; a
        # smaller component at a lower frequency can exceed its (lower) line
        din4150_3_ok=np.all(stack("din4150_3_ok") > 0.5, axis=-1),
        vdb=np.max(stack("vdb"), axis=-1),
        vdv_b=np.max(stack("vdv_b"), axis=-1), a_w_rms=np.max(stack("a_w_rms"), axis=-1),
        a_u=rs[0].a_u, kb_fmax_over_a_u=kbfmax > rs[0].a_u), k


def _over_line(per, comps, spec):
    """Per receiver, the components whose PPV is above the alarm fraction of their line."""
    fraction = check_threshold("alarm_ppv_fraction", spec.alarm_ppv_fraction)
    n_rec = per[comps[0]].level.shape[0]
    return [tuple(c for c in comps
                  if per[c].assessment.ppv[j] > fraction * per[c].assessment.din4150_3_line[j])
            for j in range(n_rec)]


def _flag_components_over_their_line(ev, per, over, spec):
    """Raise to ERROR a receiver with any component above its own DIN 4150-3 line.

    :func:`_judge` compares the largest PPV with the line at its own frequency; a smaller
    component at a lower frequency (lower line) may exceed its line while that one does not.
    ``over``: :func:`_over_line`.
    """
    fraction = check_threshold("alarm_ppv_fraction", spec.alarm_ppv_fraction)
    cause = "ppv_over_din4150_3_line"
    for j in range(ev.level.shape[0]):
        if over[j] and cause not in ev.causes[j]:
            r = per[over[j][0]].assessment
            why = (f"PPV {r.ppv[j] * 1e3:.3g} mm/s ({over[j][0]}) > {fraction:g} x DIN 4150-3 "
                   f"line {r.din4150_3_line[j] * 1e3:.3g} mm/s")
            ev.level[j] = ERROR
            ev.message[j] = "; ".join(m for m in (why, ev.message[j]) if m)
            ev.causes[j] = (cause,) + ev.causes[j]


def evaluate_components(v3, fs, spec, components=("x", "y", "z"), t0=None):
    """Assess a multi-component record per component and over components, with verdicts.

    Parameters
    ----------
    v3 : (n_t, n_rec, n_c) array
        Velocity, m/s, components on the last axis in the order of ``components`` (signs do
        not matter: every quantity is even in the velocity).
    fs : float
        Hz.
    spec
        As for :func:`evaluate`.
    components : sequence of str
        Names of the n_c components (e.g. ``("x", "y", "z")``), unique.

    Returns
    -------
    :data:`ComponentEvaluation`
        ``per_component[c]``: :func:`evaluate` of component c alone. ``max``: the receiver's
        values over components, judged as :func:`evaluate` judges one channel:

        * DIN 4150-2 (6.2: each component assessed, the largest counts): KB_Fmax, KB_FTm
          and so KB_FTr the maximum over components; KB_FTi per Takt the maximum over
          components (the night alarm fires if any component's Takt exceeds it).
        * DIN 4150-3 (Table 1, "v_i,max", the largest of the three components): PPV the
          maximum over components, with the dominant frequencies (both methods) and the
          guideline of *that* component.
        * VdB, VDV and a_w: the maximum over components; VDV and a_w with the weighting of
          each component's direction
          (:func:`~railvib_ros.analysis.bs6472.component_weighting`: Wb vertical, Wd
          horizontal, BS 6472-1:2008; the field names keep ``vdv_b``). KB weights every
          direction alike (DIN 4150-2 / DIN 45669-1 define one KB weighting for all three
          components).

        With one component, ``max`` is that component's :data:`Evaluation` itself.
    t0 : float, optional
        Site-clock time of the first sample, s (:func:`evaluate`).

    Examples
    --------
    Two receivers of three components; the largest PPV is the z component's:

    >>> import numpy as np
    >>> from railvib_ros.analysis import evaluate_components
    >>> from railvib_ros.config import load_scenario
    >>> v = 1e-3 * np.sin(2 * np.pi * 16 * np.arange(8000) / 1000.0)
    >>> v3 = np.stack([0.5 * v, 0.2 * v, v], axis=-1)[:, None, :].repeat(2, axis=1)
    >>> ce = evaluate_components(v3, 1000.0, load_scenario(None).assessment)
    >>> ce.ppv_component, ce.over_line_components
    (['z', 'z'], [(), ()])
    """
    comps = tuple(components)
    if (not comps or len(set(comps)) != len(comps)
            or not all(isinstance(c, str) and c for c in comps)):
        raise ValueError(f"components = {components!r} must be unique non-empty names")
    a = np.asarray(v3, dtype=float)
    if a.ndim != 3 or a.shape[2] != len(comps):
        raise ValueError(f"v3 must be (n_t, n_rec, n_c = {len(comps)}) for components "
                         f"{comps}, got shape {a.shape}")
    per = {c: evaluate(a[:, :, i], fs, spec, t0, weighting=component_weighting(c))
           for i, c in enumerate(comps)}
    over = _over_line(per, comps, spec)
    if len(comps) == 1:
        ev, k = per[comps[0]], np.zeros(a.shape[1], int)
    else:
        res, k = _max_over_components(per, comps)
        ev = _judge(res, spec, judged_period(spec, t0))
        _flag_components_over_their_line(ev, per, over, spec)
    kbc = np.stack([per[c].assessment.kb_fmax for c in comps], axis=-1)
    ppc = np.stack([per[c].assessment.ppv for c in comps], axis=-1)
    return ComponentEvaluation(comps, per, ev, kbc, [comps[i] for i in np.argmax(kbc, -1)],
                               ppc, [comps[i] for i in k], over)
