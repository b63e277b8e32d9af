"""Assessment of a vibration record to the standards monitoring reports to (pure numpy/scipy).

Functions over arrays in the manner of :mod:`scipy.signal`: time on axis 0, ``(n_t,)`` or
``(n_t, n_ch)`` input, one value per column out; the sample rate ``fs`` (Hz) is always
explicit. Velocity in m/s, acceleration in m/s².

Weightings (analogue pole-zero definitions, :func:`weighting_zpk`, :func:`weighting_response`)

* ``"KB"``, ``"KB_rail"`` -- DIN 45669-1 / DIN 4150-2 KB weighting of the velocity,
  |H_KB(f)| = 1/sqrt(1 + (f0/f)²), f0 = 5.6 Hz (a first-order high-pass, s/(s + 2π f0)),
  times the band limitation of the working range f_u-f_o: 1-80 Hz (building range,
  ``"KB"``) or 4-315 Hz (railway range, ``"KB_rail"``). The band limitation is DIN
  45669-1:2010 Formula (3): a second-order Butterworth high-pass and low-pass (Q = 1/√2)
  with their corners at 0.8·f_u and f_o/0.8 (:data:`KB_CORNER_FACTOR`; 0.8 and 100 Hz for
  the building range, 3.2 and 393.75 Hz for the railway range), |H| =
  1/sqrt((1 + (0.8 f_u/f)⁴)(1 + (0.8 f/f_o)⁴)). Its Table 9 and 6.2.3.12 test indications
  are tested (test_assessment_din45669).
* ``"Wb"``, ``"Wk"``, ``"Wd"``, ``"Wm"`` -- ISO 8041-1 (ISO 2631-1:1997 Annex A, ISO 2631-2,
  BS 6472-1 for Wb) acceleration weightings H = K·H_h·H_l·H_t·H_s with

  - band limiting H_h = s²/(s² + ω1 s/Q1 + ω1²), H_l = ω2²/(s² + ω2 s/Q1 + ω2²), Q1 = 1/√2;
  - acceleration-velocity transition H_t = (1 + s/ω3)/(1 + s/(Q4 ω4) + s²/ω4²);
  - upward step H_s = (s² + ω5 s/Q5 + ω5²)/(s² + ω6 s/Q6 + ω6²) (unity at high frequency),

  ω_i = 2π f_i and the f_i, Q_i, K of :data:`ISO8041_PARAMETERS`.

Digital filters (``method="iir"``): each factor of the analogue zpk is converted on its own
with :func:`scipy.signal.bilinear_zpk`, pre-warped at its corner frequency (so that each
corner lands where the standard puts it), and the factors are cascaded as second-order
sections applied with :func:`scipy.signal.sosfilt` from rest. ``method="fft"`` applies the
exact analogue response in the frequency domain instead (zero-padded: the linear convolution
of the record, zero before its start; a record longer than 2^16 samples less the response's
decay by overlap-add in blocks of that length). Acceleration from velocity is exact in the
band in both routes: ``iir`` folds s into the weighting (a zero at s = 0), ``fft`` multiplies by iω
(:func:`acceleration`).

Metrics

* DIN 4150-2 (people in buildings): :func:`kb`, :func:`kb_f` (F time weighting, τ = 0.125 s),
  :func:`kb_fmax`, :func:`takt_maxima` (KB_FTi, 30 s Takte), :func:`kb_ftm`, :func:`kb_ftr`,
  the guide values :data:`DIN4150_2_GUIDE_VALUES` and :func:`din4150_2_verdict`. On a site
  clock (seconds since the epoch, UTC, as the ROS stamps): :func:`clock_takt_maxima` and
  :func:`takt_numbers` (Takt k = [30 k, 30 k + 30) s), :func:`assessment_period` and
  :func:`period_start` (day 06-22 h, night 22-06 h, local time = UTC + ``utc_offset`` h),
  :func:`rest_period` (the day's rest periods, 6.4.2), :class:`SiteTakte` (the running
  values of a continuous site, per period).
* DIN 4150-3 (structures): :func:`ppv`, :func:`dominant_frequency` (zero-crossing and FFT),
  :func:`ppv_components` (maximum over components), :func:`din4150_3_guideline`,
  :func:`din4150_3_verdict`.
* FTA (2018 manual): :func:`vdb`, :data:`FTA_GBV_CRITERIA`, :func:`fta_verdict`.
* BS 6472-1 / ISO 2631: :func:`weighted`, :func:`weighted_rms`, :func:`vdv`, :func:`vdv_total`,
  :data:`BS6472_VDV_RANGES`; Wb for the vertical, Wd for the horizontal components
  (:func:`component_weighting`).
* :func:`assess`: all of them for one record; :func:`evaluate`: with the verdicts and the
  alarm levels (the analyser's and ``railvib_predict``'s call); :func:`evaluate_components`:
  of a three-component record, per component and the maximum over components.

Sources of the data tables and rules are cited beside each (DIN 4150-2's text itself was not
available: public summaries of it, listed in docs/assessment.md); what no public source found
states is labelled "as recalled".
"""

from collections import namedtuple

import numpy as np
from scipy import fft as sfft
from scipy import signal

__all__ = [
    "WEIGHTINGS", "ISO8041_PARAMETERS", "KB_F0", "KB_RANGES", "KB_CORNER_FACTOR", "V0_KB",
    "TAU_F", "TAKT",
    "weighting_zpk", "weighting_response", "weighting_sos", "weighted", "acceleration",
    "kb", "kb_f", "kb_fmax", "takt_maxima", "clock_takt_maxima", "takt_numbers", "kb_ftm",
    "Exposure", "exposure", "kb_ftr", "ASSESSMENT_PERIODS", "assessment_period",
    "period_start", "SiteTakte", "rest_period", "REST_PERIODS_WORKDAY", "REST_PERIODS_SUNDAY",
    "REST_PERIOD_WEIGHT", "UNWEIGHTED_REST_SOURCES", "KB_FTI_ZERO",
    "DIN4150_2_GUIDE_VALUES", "AREA_CATEGORIES", "guide_values", "din4150_2_verdict",
    "ppv", "dominant_frequency", "ppv_components", "DIN4150_3_TABLE1",
    "din4150_3_guideline", "din4150_3_verdict",
    "V_REF_FTA", "vdb", "FTA_GBV_CRITERIA", "fta_verdict",
    "weighted_rms", "vdv", "vdv_total", "BS6472_VDV_RANGES",
    "Assessment", "assess", "check_threshold", "OK", "WARN", "ERROR", "Evaluation",
    "evaluate", "judged_period", "ComponentEvaluation", "evaluate_components",
    "component_weighting",
]

# ---------------------------------------------------------------------------- weightings
#: DIN 45669-1 / DIN 4150-2 KB corner frequency, Hz: |H_KB| = 1/sqrt(1 + (f0/f)²).
KB_F0 = 5.6
#: KB working ranges (f_u, f_o), Hz (DIN 45669-1:2010 5.2.3.1: building 1-80, railway 4-315).
KB_RANGES = {"building": (1.0, 80.0), "rail": (4.0, 315.0)}
#: DIN 45669-1:2010 5.2.3.2: the band limitation's high-pass corner is at 0.8·f_u and its
#: low-pass corner at f_o/0.8 (the 1-80 Hz range is made by corners at 0.8 and 100 Hz).
KB_CORNER_FACTOR = 0.8
#: KB reference velocity, m/s: KB is the weighted velocity in units of 1 mm/s.
V0_KB = 1e-3
#: DIN 45669-1 "F" exponential time weighting constant, s.
TAU_F = 0.125
#: DIN 4150-2 clock interval (Takt), s.
TAKT = 30.0

_Q_BUTTERWORTH = 1.0 / np.sqrt(2.0)

#: ISO 8041-1 / ISO 2631-1:1997 Table A.2 / ISO 2631-2:2003 / BS 6472-1:2008 pole-zero
#: parameters: f1, f2 band limits (Hz), f3, f4, Q4 transition, f5, Q5, f6, Q6 upward step
#: (None: factor absent), K gain. Wb's K = 1.024 with the unity-at-high-frequency step
#: (BS 6841:1987 writes the same filter as K = 0.4 with the step normalised at DC:
#: 0.4·(4/2.5)² = 1.024).
ISO8041_PARAMETERS = {
    "Wb": dict(f1=0.4, f2=100.0, f3=16.0, f4=16.0, q4=0.55, f5=2.5, q5=0.9, f6=4.0,
               q6=0.95, k=1.024),
    "Wk": dict(f1=0.4, f2=100.0, f3=12.5, f4=12.5, q4=0.63, f5=2.37, q5=0.91, f6=3.35,
               q6=0.91, k=1.0),
    "Wd": dict(f1=0.4, f2=100.0, f3=2.0, f4=2.0, q4=0.63, f5=None, q5=None, f6=None,
               q6=None, k=1.0),
    "Wm": dict(f1=10 ** -0.1, f2=100.0, f3=5.684, f4=5.684, q4=0.5, f5=None, q5=None,
               f6=None, q6=None, k=1.0),
}

#: Names :func:`weighting_response` knows, and what each weights.
WEIGHTINGS = {"KB": "velocity", "KB_rail": "velocity", "Wb": "acceleration",
              "Wk": "acceleration", "Wd": "acceleration", "Wm": "acceleration"}

# A factor of the analogue filter: zeros, poles (rad/s), gain, the frequency (Hz) at which
# its bilinear transform is pre-warped.
_Factor = namedtuple("_Factor", "z p k f_warp")


def _quadratic_poles(w, q):
    """Roots of s² + (w/q) s + w² (rad/s)."""
    return list(np.roots([1.0, w / q, w * w]))


def _factors(name):
    """Return the analogue factors of weighting ``name`` and its highest corner (Hz)."""
    if name in ("KB", "KB_rail"):
        f_u, f_o = KB_RANGES["building" if name == "KB" else "rail"]
        f_hp, f_lp = KB_CORNER_FACTOR * f_u, f_o / KB_CORNER_FACTOR
        wu, wo, w0 = 2 * np.pi * f_hp, 2 * np.pi * f_lp, 2 * np.pi * KB_F0
        return [
            _Factor([0.0, 0.0], _quadratic_poles(wu, _Q_BUTTERWORTH), 1.0, f_hp),
            _Factor([0.0], [-w0], 1.0, KB_F0),
            _Factor([], _quadratic_poles(wo, _Q_BUTTERWORTH), wo * wo, f_lp),
        ], f_lp
    try:
        p = ISO8041_PARAMETERS[name]
    except KeyError:
        raise ValueError(f"weighting = {name!r} must be one of {sorted(WEIGHTINGS)}") from None
    w1, w2 = 2 * np.pi * p["f1"], 2 * np.pi * p["f2"]
    out = [_Factor([0.0, 0.0], _quadratic_poles(w1, _Q_BUTTERWORTH), 1.0, p["f1"]),
           _Factor([], _quadratic_poles(w2, _Q_BUTTERWORTH), w2 * w2, p["f2"])]
    w3, w4 = 2 * np.pi * p["f3"], 2 * np.pi * p["f4"]
    # (1 + s/w3)/(1 + s/(q4 w4) + s²/w4²) = (w4²/w3)(s + w3)/(s² + w4 s/q4 + w4²)
    out.append(_Factor([-w3], _quadratic_poles(w4, p["q4"]), w4 * w4 / w3, p["f4"]))
    if p["f5"] is not None:
        w5, w6 = 2 * np.pi * p["f5"], 2 * np.pi * p["f6"]
        out.append(_Factor(_quadratic_poles(w5, p["q5"]), _quadratic_poles(w6, p["q6"]),
                           1.0, p["f6"]))
    out[0] = out[0]._replace(k=out[0].k * p["k"])
    return out, p["f2"]


def weighting_zpk(name, input="acceleration"):
    """Analogue zeros, poles (rad/s) and gain of weighting ``name``.

    Parameters
    ----------
    name : {"KB", "KB_rail", "Wb", "Wk", "Wd", "Wm"}
    input : {"acceleration", "velocity"}
        What the filter is fed. The W weightings are defined on acceleration; fed velocity,
        a zero at s = 0 (the exact derivative) is folded in. The KB weightings are defined on
        velocity and accept only that.

    Returns
    -------
    z, p : complex ndarray, rad/s
    k : float
    """
    factors, _ = _factors(name)
    z = np.concatenate([np.asarray(f.z, complex) for f in factors])
    p = np.concatenate([np.asarray(f.p, complex) for f in factors])
    k = float(np.prod([f.k for f in factors]))
    if _fold_derivative(name, input):
        z = np.append(z, 0.0)
    return z, p, k


def _fold_derivative(name, input):
    if input not in ("acceleration", "velocity"):
        raise ValueError(f"input = {input!r} must be 'acceleration' or 'velocity'")
    kind = WEIGHTINGS.get(name)
    if kind is None:
        raise ValueError(f"weighting = {name!r} must be one of {sorted(WEIGHTINGS)}")
    if kind == "velocity" and input != "velocity":
        raise ValueError(f"weighting {name!r} weights velocity: input must be 'velocity', "
                         f"got {input!r}")
    return kind == "acceleration" and input == "velocity"


def weighting_response(name, f, input=None):
    """Complex frequency response of the analogue weighting ``name`` at ``f`` (Hz).

    ``input`` defaults to the quantity the weighting is defined on (velocity for KB,
    acceleration for W): the response is then the standard's dimensionless weighting. With
    ``input="velocity"`` for a W weighting the response includes the derivative iω (s⁻¹).
    Convention e^{+iωt}: H(iω) = k Π(iω - z)/Π(iω - p).
    """
    if input is None:
        input = WEIGHTINGS.get(name, "acceleration")
    z, p, k = weighting_zpk(name, input)
    s = 2j * np.pi * np.asarray(f, dtype=float)
    h = np.full(s.shape, complex(k))
    tmp = np.empty_like(h)          # in place: one temporary for all the factors
    for zi in z:
        h *= np.subtract(s, zi, out=tmp)
    for pi_ in p:
        h /= np.subtract(s, pi_, out=tmp)
    return h if h.ndim else h[()]


def _check_fs(fs, name):
    fs = _positive("fs", fs)
    _, f_upper = _factors(name)
    if not fs > 2.0 * f_upper:
        raise ValueError(f"fs = {fs:g} Hz is too low for weighting {name!r}: it must be "
                         f"> 2·{f_upper:g} Hz = {2 * f_upper:g} Hz (its low-pass corner)")
    return fs


def weighting_sos(name, fs, input=None):
    """Second-order sections of weighting ``name`` at ``fs`` Hz (bilinear, pre-warped).

    Each analogue factor (band-limiting high-pass, low-pass, transition, step, KB high-pass)
    is transformed on its own, pre-warped at its corner, so that the digital response equals
    the analogue one at every corner. The derivative zero (velocity input to a W weighting)
    is folded into the factor with a spare zero and the lowest corner (the transition).
    """
    if input is None:
        input = WEIGHTINGS.get(name, "acceleration")
    fs = _check_fs(fs, name)
    factors, _ = _factors(name)
    if _fold_derivative(name, input):
        # into the factor with a spare zero and the lowest corner: the bilinear s is exact
        # at its pre-warp frequency, so a low one keeps the derivative right in the band
        # (folded into the 100 Hz low-pass it read 3.3 % low at all low frequencies)
        i = min((j for j, f in enumerate(factors) if len(f.z) < len(f.p)),
                key=lambda j: factors[j].f_warp)
        factors[i] = factors[i]._replace(z=list(factors[i].z) + [0.0])
    sos = []
    for f in factors:
        w = 2 * np.pi * f.f_warp
        # bilinear_zpk maps s = 2 fs' (z - 1)/(z + 1); fs' = w / (2 tan(w / 2 fs)) pre-warps w
        fs_w = w / (2.0 * np.tan(w / (2.0 * fs)))
        zd, pd, kd = signal.bilinear_zpk(np.asarray(f.z, complex), np.asarray(f.p, complex),
                                         f.k, fs_w)
        sos.append(signal.zpk2sos(zd, pd, kd))
    return np.vstack(sos)


# --------------------------------------------------------------------------- input checks
def _positive(name, value):
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} = {value!r} must be a number > 0") from None
    if not (v > 0.0 and np.isfinite(v)):
        raise ValueError(f"{name} = {value!r} must be a finite number > 0")
    return v


def _record(x, name="v", min_samples=1):
    """``x`` as float (n_t,) or (n_t, n_ch), checked finite and long enough."""
    a = np.asarray(x, dtype=float)
    if a.ndim not in (1, 2):
        raise ValueError(f"{name} must be (n_t,) or (n_t, n_ch), got shape {a.shape}")
    if a.shape[0] < min_samples:
        raise ValueError(f"{name} must hold at least {min_samples} sample(s) along axis 0, "
                         f"got n_t = {a.shape[0]}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite, got NaN or inf")
    return a


def _cf(a):
    """(n_t,) or (n_t, n_ch) -> C-contiguous (n_ch, n_t): filters then run on rows."""
    return np.ascontiguousarray(a.T if a.ndim == 2 else a[None, :])


def _back(y_cf, ndim):
    """Inverse of :func:`_cf` for an output with time on the last axis."""
    return y_cf.T if ndim == 2 else y_cf[0]


def check_threshold(name, value, lo=0.0, hi=np.inf):
    """Return ``value`` as a float in (lo, hi); ValueError naming ``name`` otherwise.

    For the thresholds of verdicts and alarms (a string or None is not a number).
    """
    if isinstance(value, bool):
        raise ValueError(f"{name} = {value!r} must be a number in ({lo:g}, {hi:g})")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} = {value!r} must be a number in ({lo:g}, {hi:g})") from None
    if not (lo < v < hi):
        raise ValueError(f"{name} = {v!r} must be in ({lo:g}, {hi:g})")
    return v


# ------------------------------------------------------------------------ filtering core
def _method(method):
    if method not in ("iir", "fft"):
        raise ValueError(f"method = {method!r} must be 'iir' or 'fft'")
    return method


def _pad_seconds(name):
    # the slowest analogue pole decays as exp(-σ t); 25/σ leaves e^-25 of it to wrap around
    _, p, _ = weighting_zpk(name, WEIGHTINGS[name])
    return 25.0 / float(np.min(-np.real(p)))


#: Transform length of the overlap-add blocks of the exact route, samples (a few MB per
#: channel: a record's blocks stay in the cache, where one transform of a 10-minute record
#: does not: 1.4 times faster, measured, bench_assessment).
_OLA_BLOCK = 1 << 16
#: Samples of the exact response's acausal part kept per block. Sampled on the DFT grid the
#: analogue response is not causal (it is not zero at fs/2): its discrete kernel has a
#: decaying tail at negative lags, 6e-7 of the peak output beyond 2048 samples on a 4-100 Hz
#: signal, up to 8e-5 on white noise (measured against one transform of the whole record).
_OLA_ACAUSAL = 2048


def _fft_plan(n, pad):
    """Return (transform length, samples per block) of the exact route for ``n`` samples.

    ``pad``: samples of the response's causal decay. One transform of the whole record
    zero-padded by ``pad`` (5-smooth length) if that is no longer than an overlap-add block;
    else blocks of that many samples, each transformed zero-padded by ``pad`` and
    :data:`_OLA_ACAUSAL`.
    """
    n_whole = sfft.next_fast_len(n + pad, real=True)
    n_b = sfft.next_fast_len(max(_OLA_BLOCK, 4 * (pad + _OLA_ACAUSAL)), real=True)
    if n_whole <= n_b:
        return n_whole, n
    return n_b, n_b - pad - _OLA_ACAUSAL


def _fft_filter(x_cf, fs, weighting, pad, velocity=False):
    """Apply the exact response of ``weighting`` along the last axis of (n_ch, n) rows.

    The linear convolution of the record, zero outside it: one transform of the record
    zero-padded by ``pad`` samples (:func:`_fft_plan`), or overlap-add over blocks (the
    response sampled on the block's DFT grid, the acausal part kept to :data:`_OLA_ACAUSAL`
    samples). ``velocity``: the rows are velocity and ``weighting`` a W weighting: the
    derivative is folded in (see :func:`_weighted_cf`): the rows less their end-to-end line
    are weighted by iω·H, the line's constant derivative adds its slope times H's response
    to the record's rectangle, added on each block's spectrum. One core (``workers=1``);
    spectra modified in place.
    """
    n_ch, n = x_cf.shape
    n_t, m = _fft_plan(n, pad)
    f = np.fft.rfftfreq(n_t, 1.0 / fs)
    h = weighting_response(weighting, f)
    rect = {}
    if velocity:
        first, last = x_cf[:, 0].copy(), x_cf[:, -1].copy()
        slope = (last - first) * fs / (n - 1)
        ramp = np.arange(n) / (n - 1)
        h_rect = h.copy()
        h *= 2j * np.pi * f                # iω·H

        def rect_of(length):               # H applied to a unit rectangle of the block
            if length not in rect:
                rect[length] = sfft.rfft(np.ones(length), n_t, workers=1) * h_rect
            return rect[length]
    single = m >= n
    out = np.empty((n_ch, n)) if single else np.zeros((n_ch, n + n_t))
    lead = 0 if single else _OLA_ACAUSAL      # out[:, lead + t] is time t
    buf = np.empty((n_ch, n_t))
    for s in range(0, n, m):
        e = min(n, s + m)
        blk = buf[:, :e - s]
        if velocity:
            # r = x - first - (last - first)·t/(n - 1): zero at both ends of the record
            np.subtract(x_cf[:, s:e], first[:, None], out=blk)
            for i in range(n_ch):
                blk[i] -= (last[i] - first[i]) * ramp[s:e]
        else:
            blk[...] = x_cf[:, s:e]
        buf[:, e - s:] = 0.0
        spec = sfft.rfft(buf, axis=-1, workers=1)
        spec *= h
        if velocity:
            g = rect_of(e - s)
            for i in range(n_ch):
                spec[i] += slope[i] * g
        y = sfft.irfft(spec, n_t, axis=-1, overwrite_x=True, workers=1)
        if single:
            out[...] = y[:, :n]
            break
        # causal part: times s .. s + n_t - A; acausal (the end of the circular result):
        # the A samples before s
        a_ = _OLA_ACAUSAL
        out[:, lead + s:lead + s + n_t - a_] += y[:, :n_t - a_]
        out[:, lead + s - a_:lead + s] += y[:, n_t - a_:]
    return out[:, lead:lead + n]


def acceleration(v, fs):
    """Acceleration dv/dt of a velocity record, exact in the band (spectral derivative), m/s².

    The straight line through the first and last samples is taken out (its derivative, a
    constant, added back), so that the periodic extension of the rest is continuous; the rest
    is differentiated by iω on its DFT. For a band-limited record this is exact (a sine of
    whole periods: to rounding, at any frequency below fs/2); central differences instead keep
    sin(ωΔt)/(ωΔt) of the amplitude (0.64 at fs/4). Near the ends a jump of the derivative of
    the periodic extension rings (Gibbs) over a few samples.
    """
    a = _record(v, "v", min_samples=3)
    return _back(_acceleration_cf(_cf(a), _positive("fs", fs)), a.ndim)


def _acceleration_cf(x, fs):
    n = x.shape[-1]
    first, last = x[:, :1], x[:, -1:]
    r = x - first - (last - first) * (np.arange(n) / (n - 1))
    w = 2j * np.pi * np.fft.rfftfreq(n, 1.0 / fs)
    if n % 2 == 0:
        w[-1] = 0.0       # the Nyquist bin of a real signal has no derivative that is real
    return sfft.irfft(sfft.rfft(r, axis=-1) * w, n, axis=-1) + (last - first) * fs / (n - 1)


def weighted(x, fs, weighting, input=None, method="iir"):
    """Frequency-weighted signal, time on axis 0, same shape as ``x``.

    Parameters
    ----------
    x : (n_t,) or (n_t, n_ch) array
        Velocity (m/s) or acceleration (m/s²), see ``input``.
    fs : float
        Sample rate, Hz; must exceed twice the weighting's low-pass corner.
    weighting : {"KB", "KB_rail", "Wb", "Wk", "Wd", "Wm"}
    input : {"acceleration", "velocity"}, optional
        Default: what the weighting is defined on.
    method : {"iir", "fft"}
        ``"iir"``: :func:`weighting_sos` with :func:`scipy.signal.sosfilt` from rest (s folded
        into the filter for velocity input); ``"fft"``: the exact analogue response applied in
        the frequency domain (velocity input: :func:`acceleration` first).

    Returns
    -------
    ndarray
        KB weighting: weighted velocity, m/s; W weightings: weighted acceleration, m/s².
    """
    if input is None:
        input = WEIGHTINGS.get(weighting, "acceleration")
    fold = _fold_derivative(weighting, input)
    fs = _check_fs(fs, weighting)
    a = _record(x, "v" if input == "velocity" else "acc", min_samples=3 if fold else 1)
    return _back(_weighted_cf(_cf(a), fs, weighting, input, _method(method)), a.ndim)


def _weighted_cf(x, fs, weighting, input, method):
    """:func:`weighted` on a checked (n_ch, n_t) array."""
    if method == "iir":
        if _fold_derivative(weighting, input):
            # the record's first value is no step from rest: its derivative inside the
            # record is the same without it, and no impulse at t = 0 (as the fft route)
            x = x - x[:, :1]
        return signal.sosfilt(weighting_sos(weighting, fs, input), x, axis=-1)
    pad = int(np.ceil(_pad_seconds(weighting) * fs))
    # velocity in: the derivative of :func:`acceleration` folded into the same transform.
    # The record less its end-to-end line, r (r = 0 at both ends, so zero-padding adds no
    # jump), is differentiated and weighted at once by iω·H; the line's derivative, a
    # constant c over the record, adds c times H's response to a unit rectangle, added on
    # the spectrum (c·H·DFT of the rectangle): one transform pair per block for all rows.
    return _fft_filter(x, fs, weighting, pad, velocity=_fold_derivative(weighting, input))


# ------------------------------------------------------------------- DIN 4150-2 / 45669-1
def _kb_range(range):
    if range not in KB_RANGES:
        raise ValueError(f"range = {range!r} must be one of {sorted(KB_RANGES)}")
    return "KB" if range == "building" else "KB_rail"


def kb(v, fs, range="building", method="iir"):
    """KB(t): the KB-weighted velocity in units of 1 mm/s (DIN 4150-2 3.4, DIN 45669-1).

    ``range``: ``"building"`` (band limitation 1-80 Hz) or ``"rail"`` (4-315 Hz).
    Dimensionless, same shape as ``v`` (m/s).
    """
    return weighted(v, fs, _kb_range(range), "velocity", method) / V0_KB


def _f_weighting(x2, fs, tau=TAU_F, gain=1.0):
    """Exponential time weighting of a squared signal, from rest, along the last axis.

    y_n = α y_{n-1} + (1 - α)·gain·x_n, α = exp(-1/(τ fs)): the discrete form of
    (1/τ) ∫_0^t e^{-(t-ξ)/τ} x(ξ) dξ (DIN 45669-1 / DIN 4150-2 3.5.1, IEC 61672 "F"), a
    recursive one-pole filter (O(n)); ``gain`` scales the input on the way in.
    """
    alpha = np.exp(-1.0 / (tau * fs))
    return signal.lfilter([(1.0 - alpha) * gain], [1.0, -alpha], x2, axis=-1)


def kb_f(v, fs, range="building", method="iir"):
    """KB_F(t) = sqrt((1/τ) ∫_0^t e^{-(t-ξ)/τ} KB²(ξ) dξ), τ = 0.125 s, from rest.

    DIN 4150-2:1999 3.5.1 (gleitender Effektivwert, time weighting "F" of DIN 45669-1).
    Dimensionless, same shape as ``v`` (m/s). For a steady sine of KB amplitude Â the mean of
    KB_F² is Â²/2 and KB_F ripples at 2f: max KB_F = (Â/√2)·sqrt(1 + 1/sqrt(1 + (4π f τ)²)).
    """
    a = _record(v)
    return _back(_kb_f_cf(_cf(a), _check_fs(fs, _kb_range(range)), range, method), a.ndim)


def _kb_f_cf(x, fs, range, method):
    k = _weighted_cf(x, fs, _kb_range(range), "velocity", _method(method))
    # in place: three passes over a record of up to 10^7 samples, no temporaries; the
    # 1/(1 mm/s)² of KB² rides on the F filter's gain. A one-pole filter with positive
    # coefficients keeps a non-negative input non-negative (so the sqrt is real)
    np.multiply(k, k, out=k)
    y = _f_weighting(k, fs, gain=1.0 / (V0_KB * V0_KB))
    return np.sqrt(y, out=y)


def kb_fmax(v, fs, range="building", method="iir"):
    """KB_Fmax: maximum of :func:`kb_f` over the record, per column (DIN 4150-2 3.5.2)."""
    return np.max(kb_f(v, fs, range, method), axis=0)


def _takt_max_cf(kbf, fs, takt):
    """(n_ch, n_t) KB_F -> (n_takt, n_ch) Takt maxima."""
    n_ch, n_t = kbf.shape
    n_takt = max(1, int(round(_positive("takt", takt) * fs)))
    n_whole = n_t // n_takt
    # whole Takte by a reshape (a view, no copy), a last partial one on its own
    out = [kbf[:, :n_whole * n_takt].reshape(n_ch, n_whole, n_takt).max(axis=2)]
    if n_whole * n_takt < n_t:
        out.append(kbf[:, n_whole * n_takt:].max(axis=1, keepdims=True))
    return np.concatenate(out, axis=1).T


def takt_maxima(v, fs, takt=TAKT, range="building", method="iir", t0=None):
    """KB_FTi: the maximum of KB_F in each clock interval (Takt) of ``takt`` s.

    DIN 4150-2:1999 section 3 (Taktmaximalwert, Takt 30 s). ``t0`` None: Takte start at the
    first sample, a last, partial Takt counts as one. ``t0`` the time of the first sample on
    the site clock (s, e.g. a ROS stamp): Takte on that clock, ``[k·takt, (k+1)·takt)``, the
    first and last possibly partial (:func:`clock_takt_maxima`). Returns (n_takt,) or
    (n_takt, n_ch).
    """
    a = _record(v)
    fs = _check_fs(fs, _kb_range(range))
    kbf = _kb_f_cf(_cf(a), fs, range, method)
    out = (_takt_max_cf(kbf, fs, takt) if t0 is None
           else clock_takt_maxima(kbf.T, fs, t0, takt)[1])
    return out if a.ndim == 2 else out[:, 0]


def clock_takt_maxima(kbf, fs, t0, takt=TAKT):
    """Takt maxima of a KB_F(t) record on the site clock, with the Takte's numbers.

    Sample i is at t = t0 + i/fs (s on the site clock, e.g. seconds since the epoch of the
    ROS stamps); it belongs to Takt number k = floor(t / takt), the Takt [k·takt, (k+1)·takt).
    So Takte of different records on the same clock line up, and a Takt that two records
    share is one Takt (:class:`SiteTakte` takes the larger maximum).

    Parameters
    ----------
    kbf : (n_t,) or (n_t, n_ch) array
        KB_F(t) (:func:`kb_f`), dimensionless.
    fs : float
        Hz.
    t0 : float
        Site-clock time of the first sample, s (finite).
    takt : float
        Takt length, s.

    Returns
    -------
    numbers : (n_takt,) int64
        The Takt numbers k the record touches, ascending, consecutive.
    maxima : (n_takt,) or (n_takt, n_ch) ndarray
        Max of KB_F over the samples of each Takt.
    """
    a = _record(kbf, "kbf")
    fs, takt, t0 = _positive("fs", fs), _positive("takt", takt), _finite_time(t0)
    k = _clock_takt_index(a.shape[0], fs, t0, takt)
    starts = np.concatenate([[0], np.flatnonzero(np.diff(k)) + 1])
    return k[starts], np.maximum.reduceat(a, starts, axis=0)


def _clock_takt_index(n_t, fs, t0, takt):
    """Site-clock Takt number of each of ``n_t`` samples from ``t0`` (checked floats)."""
    k0 = np.floor(t0 / takt)
    # in samples from the start of Takt k0 (t0 - k0·takt keeps the precision of t0 near
    # 1.8e9 s: ~2e-7 s, far below a sample); 1e-9 of a sample absorbs that rounding at a
    # sample that falls on a boundary
    into = (t0 - k0 * takt) * fs
    k = np.floor((into + np.arange(n_t)) / (takt * fs) + 1e-9).astype(np.int64)
    return k + np.int64(k0)


def takt_numbers(n_t, fs, t0, takt=TAKT):
    """Site-clock Takt numbers (int64, ascending) that ``n_t`` samples from ``t0`` touch.

    As :func:`clock_takt_maxima` numbers them: Takt k is [k·takt, (k+1)·takt) s.
    """
    k = _clock_takt_index(int(n_t), _positive("fs", fs), _finite_time(t0),
                          _positive("takt", takt))
    return k[np.concatenate([[0], np.flatnonzero(np.diff(k)) + 1])] if n_t else k


def _finite_time(t0):
    try:
        t0 = float(t0)
    except (TypeError, ValueError):
        raise ValueError(f"t0 = {t0!r} must be a finite time in s") from None
    if not np.isfinite(t0):
        raise ValueError(f"t0 = {t0!r} must be a finite time in s")
    return t0


#: DIN 4150-2: Takt maxima KB_FTi below 0.1 count as zero in KB_FTm and KB_FTr. Source:
#: akustikbuero.de/glossar/din-4150-2/ ("Takte mit einem Maximalwert von KB < 0,1 werden
#: mit dem Wert 0 belegt"): strictly below, a Takt of exactly 0.1 counts.
KB_FTI_ZERO = 0.1


def _zero_quiet_takte(a, zero_below=KB_FTI_ZERO):
    """Takt maxima with those below ``zero_below`` set to zero (DIN 4150-2, see above)."""
    return np.where(a < zero_below, 0.0, a)


def kb_ftm(kb_fti, axis=0, zero_below=KB_FTI_ZERO):
    """Taktmaximal-Effektivwert KB_FTm = sqrt(Σ KB_FTi² / N) over the N Takte.

    DIN 4150-2:1999 section 3 / 6.4 (Taktmaximal-Effektivwert: the rms of the Takt maxima).
    Takt maxima below ``zero_below`` count as zero (0.1, :data:`KB_FTI_ZERO`; pass 0 to
    keep them all). N counts all Takte.
    """
    a = np.asarray(kb_fti, dtype=float)
    if a.size == 0 or a.shape[axis] == 0:
        raise ValueError("kb_fti must hold at least one Takt maximum, got none")
    if not np.all(np.isfinite(a)):
        raise ValueError("kb_fti must be finite, got NaN or inf")
    a = _zero_quiet_takte(a, zero_below)
    return np.sqrt(np.mean(a * a, axis=axis))


Exposure = namedtuple("Exposure", "kb_ftm exposure_time rest_period")
Exposure.__doc__ = """One class of events in an assessment period (DIN 4150-2 6.4).

kb_ftm : KB_FTm of the class (dimensionless); exposure_time : T_e, s (number of Takte the
events cover × 30 s, summed over the events of the class); rest_period : bool, the events
fall in the rest periods of the day (6.4.2: T_e2, weighted by :data:`REST_PERIOD_WEIGHT`).
"""


def exposure(kb_fti, takt=TAKT, count=1, rest_period=False):
    """Return the :class:`Exposure` of one event's Takt maxima, repeated ``count`` times.

    DIN 4150-2 Annex A (railway): the Takte of one train, counted from its start (the start
    of each pass-by may be put at the start of a Takt, Aymans & Breuer, EI 7/2006, Peutz:
    yumpu.com/de/document/view/5225566), give its KB_FTm and its exposure time; ``count``
    such trains expose T_e = (Takte per train) × 30 s × count (T_e is the exposure time,
    "Einwirkzeit", hlnug.de, see :func:`kb_ftr`).
    """
    a = np.asarray(kb_fti, dtype=float).ravel()
    count = _positive("count", count)
    return Exposure(float(kb_ftm(a)), float(a.size * _positive("takt", takt) * count),
                    bool(rest_period))


#: DIN 4150-2 6.4: assessment periods T_r, s (day 06-22 h: 16 h; night 22-06 h: 8 h;
#: "Beurteilungszeit tags 16 h, nachts 8 h", hlnug.de/themen/erschuetterungen/beurteilung/
#: einwirkungen-auf-menschen-in-gebaeude).
ASSESSMENT_PERIODS = {"day": 16 * 3600.0, "night": 8 * 3600.0}
#: Local times of day at which the day and the night begin (DIN 4150-2 6.4), s.
DAY_BEGINS, NIGHT_BEGINS = 6 * 3600.0, 22 * 3600.0
#: DIN 4150-2 6.4.2 rest periods (Ruhezeiten) of the day, local time, s: on working days
#: (Werktage, Monday to Saturday) 06-07 h and 19-22 h, on Sundays and public holidays
#: 06-22 h (hlnug.de, as above). Public holidays are not known here: only Sundays.
REST_PERIODS_WORKDAY = ((6 * 3600.0, 7 * 3600.0), (19 * 3600.0, 22 * 3600.0))
REST_PERIODS_SUNDAY = ((6 * 3600.0, 22 * 3600.0),)
#: DIN 4150-2 6.4.2: weight of the exposure in the rest periods in KB_FTr² (T_e2 counts
#: this many times). The weighting is stated by the sources (akustikbuero.de: "Gewichts-
#: faktor für Einwirkungen, die in den Ruhezeiten auftreten"; hlnug.de: T_e2, KB_FTm2), its
#: value 2 is as recalled: no public source found states it.
REST_PERIOD_WEIGHT = 2.0
#: Sources whose rest-period exposure is not weighted: for road and railway traffic T_e2 = 0
#: (hlnug.de, as above: "für Straßen- und Schienenverkehr ist Te2 = 0 zu setzen").
UNWEIGHTED_REST_SOURCES = ("rail", "light_rail")


def _utc_offset(utc_offset):
    v = check_threshold("utc_offset", utc_offset, -12.25, 14.25)
    if abs(v * 4 - round(v * 4)) > 1e-9:
        # the period boundaries then fall on whole Takte of 30 s
        raise ValueError(f"utc_offset = {v!r} h must be a whole number of quarter hours "
                         "in [-12, 14]")
    return v * 3600.0


def assessment_period(t, utc_offset=0.0):
    """Return the DIN 4150-2 assessment period ("day" | "night") of site-clock time ``t``.

    ``t``: s since the epoch (1970-01-01 00:00 UTC), as ROS stamps count; the local time of
    day is (t + 3600·utc_offset) mod 24 h, ``utc_offset`` in hours (0: UTC; a whole number
    of quarter hours in [-12, 14]; no daylight saving). Day: 06:00 <= local < 22:00.
    """
    local = (float(t) + _utc_offset(utc_offset)) % 86400.0
    return "day" if DAY_BEGINS <= local < NIGHT_BEGINS else "night"


def period_start(t, utc_offset=0.0):
    """Return the site-clock time (s) at which the assessment period holding ``t`` began.

    The last 06:00 or 22:00 local time at or before ``t`` (see :func:`assessment_period`).
    """
    off = _utc_offset(utc_offset)
    t = float(t)
    local = t + off
    midnight = np.floor(local / 86400.0) * 86400.0
    tod = local - midnight
    if tod >= NIGHT_BEGINS:
        begin = midnight + NIGHT_BEGINS
    elif tod >= DAY_BEGINS:
        begin = midnight + DAY_BEGINS
    else:
        begin = midnight - 86400.0 + NIGHT_BEGINS
    return float(begin - off)


def _within(tod, spans):
    out = np.zeros(np.shape(tod), dtype=bool)
    for lo, hi in spans:
        out |= (tod >= lo) & (tod < hi)
    return out


def rest_period(t, utc_offset=0.0):
    """Return whether site-clock time ``t`` (s, scalar or array) is in a DIN 4150-2 rest period.

    Local time as :func:`assessment_period`; rest periods :data:`REST_PERIODS_WORKDAY` on
    Monday to Saturday, :data:`REST_PERIODS_SUNDAY` on Sundays (the epoch, 1970-01-01, was
    a Thursday; public holidays are not known here). They lie in the day: the night has none.
    """
    local = np.asarray(t, dtype=float) + _utc_offset(utc_offset)
    day = np.floor(local / 86400.0)
    tod = local - day * 86400.0
    sunday = (day + 3.0) % 7.0 == 6.0           # days since a Thursday: Monday = 0
    out = np.where(sunday, _within(tod, REST_PERIODS_SUNDAY),
                   _within(tod, REST_PERIODS_WORKDAY))
    return bool(out) if out.ndim == 0 else out


class SiteTakte:
    """The running DIN 4150-2 values of a continuous site, on the site clock, per period.

    Takt maxima come in as (Takt number, KB_FTi per channel) from :func:`clock_takt_maxima`;
    a Takt already held (two pass-bys in one Takt) keeps the larger maximum. The values are
    those of the current assessment period (:func:`assessment_period` of the Takt's start):
    a Takt of a later period starts a new one (day 06-22 h, night 22-06 h local time); a
    Takt of an earlier period than the current one is not counted (returned by :meth:`add`).
    VDV (the ISO 2631-1 eq. (11) fourth-power sum) is accumulated in the same periods.

    Parameters
    ----------
    n_ch : int
        Channels (receivers).
    takt : float
        s.
    utc_offset : float
        Hours east of UTC of the site's local time (see :func:`assessment_period`).
    source : {"rail", "light_rail", "general"}
        DIN 4150-2 source rules: for "general", Takte that start in a rest period of the
        day (:func:`rest_period`) count :data:`REST_PERIOD_WEIGHT` times in KB_FTr (6.4.2);
        for railway traffic they count once (:data:`UNWEIGHTED_REST_SOURCES`, T_e2 = 0).
    """

    def __init__(self, n_ch, takt=TAKT, utc_offset=0.0, source="rail"):
        """Hold no Takt yet (no period begun)."""
        self.n_ch = int(n_ch)
        self.takt = _positive("takt", takt)
        self.utc_offset = float(utc_offset)
        _utc_offset(utc_offset)
        if source not in _SOURCES:
            raise ValueError(f"source = {source!r} must be one of {list(_SOURCES)}")
        self.source = source
        self.period = None          # "day" | "night" of the current period
        self.period_start = None    # s, site clock
        self._fti = {}              # Takt number → (n_ch,) KB_FTi
        self._vdv4 = np.zeros(self.n_ch)

    def _roll(self, t):
        start = period_start(t, self.utc_offset)
        if self.period_start is not None and start < self.period_start:
            return False
        if start != self.period_start:
            self.period_start = start
            self.period = assessment_period(t, self.utc_offset)
            self._fti = {}
            self._vdv4 = np.zeros(self.n_ch)
        return True

    def add(self, numbers, maxima, vdv=None):
        """Take a record's Takt maxima (and its VDV, m s^-1.75, (n_ch,)); return Takte skipped.

        ``numbers`` (n_takt,) ascending, ``maxima`` (n_takt, n_ch). The VDV counts in the
        period of the record's last Takt.
        """
        numbers = np.asarray(numbers, dtype=np.int64).ravel()
        maxima = np.asarray(maxima, dtype=float).reshape(numbers.size, self.n_ch)
        if not np.all(np.isfinite(maxima)):
            raise ValueError("maxima must be finite, got NaN or inf")
        skipped = 0
        for k, m in zip(numbers.tolist(), maxima):
            if not self._roll(k * self.takt):
                skipped += 1
                continue
            old = self._fti.get(k)
            self._fti[k] = m.copy() if old is None else np.maximum(old, m)
        if vdv is not None and numbers.size and self._roll(int(numbers[-1]) * self.takt):
            self._vdv4 += np.asarray(vdv, dtype=float) ** 4
        return skipped

    @property
    def n_takte(self):
        """Takte held in the current period."""
        return len(self._fti)

    @property
    def kb_fti(self):
        """(n_takte, n_ch) KB_FTi of the current period, in Takt order."""
        if not self._fti:
            return np.zeros((0, self.n_ch))
        return np.array([self._fti[k] for k in sorted(self._fti)])

    @property
    def kb_ftm(self):
        """(n_ch,) KB_FTm over the Takte of the period (:func:`kb_ftm`; 0 if none)."""
        return kb_ftm(self.kb_fti) if self._fti else np.zeros(self.n_ch)

    @property
    def rest_takte(self):
        """(n_takte,) bool: the period's Takte (in Takt order) weighted as rest-period ones.

        By day, for a source whose rest periods count (not railway traffic), the Takte that
        start in a rest period (:func:`rest_period`); none at night or for railway traffic.
        """
        keys = np.array(sorted(self._fti), dtype=np.int64)
        if self.period != "day" or self.source in UNWEIGHTED_REST_SOURCES:
            return np.zeros(keys.size, dtype=bool)
        return np.atleast_1d(rest_period(keys * self.takt, self.utc_offset))

    @property
    def kb_ftr(self):
        """(n_ch,) KB_FTr of the period: sqrt(takt · Σ w_k KB_FTi,k² / T_r).

        KB_FTi < 0.1 as 0; w_k = :data:`REST_PERIOD_WEIGHT` for the :attr:`rest_takte`, else
        1: the :func:`kb_ftr` of the period's Takte, each Takt one event of 30 s.
        """
        if not self._fti:
            return np.zeros(self.n_ch)
        kept = _zero_quiet_takte(self.kb_fti)
        w = np.where(self.rest_takte, REST_PERIOD_WEIGHT, 1.0)
        return np.sqrt(self.takt * (w @ (kept * kept)) / ASSESSMENT_PERIODS[self.period])

    @property
    def vdv(self):
        """(n_ch,) VDV of the period so far, (Σ VDV⁴)^¼, m s^-1.75."""
        return self._vdv4 ** 0.25


def kb_ftr(events, period="day", source="general"):
    """Beurteilungs-Schwingstärke KB_FTr over a day or a night of events.

    DIN 4150-2:1999 3.8 and 6.4: KB_FTr = sqrt((1/T_r) Σ_j c_j T_e,j KB_FTm,j²), T_r =
    16 h by day, 8 h by night (:data:`ASSESSMENT_PERIODS`).

    * 6.4.1, outside rest periods (c_j = 1): the Taktmaximal-Effektivwert over the whole
      assessment time, KB_FTr = KB_FTm sqrt(T_e/T_r) for one class -- "über die
      Beurteilungszeit (Tag bzw. Nacht) ermittelter Taktmaximal-Effektivwert"
      (akustikbuero.de/glossar/din-4150-2/): the rms of the Takt maxima over all
      T_r / 30 s Takte of the period, those without exposure being zero.
    * 6.4.2, in the day's rest periods: c_j = :data:`REST_PERIOD_WEIGHT` (the weighting is
      sourced, its value 2 as recalled), except for railway traffic
      (:data:`UNWEIGHTED_REST_SOURCES`, T_e2 = 0, hlnug.de): there c_j = 1.

    Parameters
    ----------
    events : iterable of :class:`Exposure` (or (kb_ftm, exposure_time[, rest_period]))
    period : {"day", "night"}
    source : {"general", "rail", "light_rail"}
        DIN 4150-2 source rules (:func:`guide_values`); only the rest-period weighting
        depends on it.
    """
    if period not in ASSESSMENT_PERIODS:
        raise ValueError(f"period = {period!r} must be 'day' or 'night'")
    if source not in _SOURCES:
        raise ValueError(f"source = {source!r} must be one of {list(_SOURCES)}")
    t_r = ASSESSMENT_PERIODS[period]
    weighted_rest = period == "day" and source not in UNWEIGHTED_REST_SOURCES
    total = 0.0
    for e in events:
        e = Exposure(*e) if len(e) == 3 else Exposure(e[0], e[1], False)
        c = REST_PERIOD_WEIGHT if (e.rest_period and weighted_rest) else 1.0
        total += c * _positive("exposure_time", e.exposure_time) * float(e.kb_ftm) ** 2
    if total > t_r * 1e12 or not np.isfinite(total):
        raise ValueError("kb_ftr: KB_FTm values must be finite")
    return float(np.sqrt(total / t_r))


#: DIN 4150-2:1999 Table 1 guide values (A_u, A_o, A_r) for dwellings and similar rooms, by
#: area category (row): 1 industrial (GI), 2 commercial (GE), 3 core/village/mixed (MK, MD,
#: MI), 4 residential (WA, WR, WS), 5 special (hospitals, health resorts, SO). Cross-checked
#: against Metra Mess- und Frequenztechnik's summary (backup.mmf.de/vm-doc/anhaltswerte.htm).
DIN4150_2_GUIDE_VALUES = {
    1: {"day": (0.4, 6.0, 0.2), "night": (0.3, 0.6, 0.15)},
    2: {"day": (0.3, 6.0, 0.15), "night": (0.2, 0.4, 0.1)},
    3: {"day": (0.2, 5.0, 0.1), "night": (0.15, 0.3, 0.07)},
    4: {"day": (0.15, 3.0, 0.07), "night": (0.1, 0.2, 0.05)},
    5: {"day": (0.1, 3.0, 0.05), "night": (0.1, 0.15, 0.05)},
}
#: Names of the area categories accepted in place of the row number.
AREA_CATEGORIES = {"industrial": 1, "commercial": 2, "mixed": 3, "residential": 4,
                   "special": 5}
#: DIN 4150-2 6.5.3.4: for surface railway traffic other than ÖPNV ("rail") A_o at night
#: is 0.6 in every area category; 6.5.3.3, surface ÖPNV ("light_rail"): A_u and A_r are
#: 1.5 times Table 1's, A_o at night 0.6 too, A_o by day as Table 1. Both as the guide-value
#: tables of Metra (backup.mmf.de/vm-doc/anhaltswerte.htm, "Erschütterungen durch
#: Schienenverkehr (ÖPNV)" / "(außer ÖPNV)") and innomic (innomic.com/fileadmin/
#: VibroMatrix_Doku_HTML/anhaltswerte.htm) print them. 6.5.3.5 ("Abweichende Bedeutung des
#: (oberen) Anhaltswertes", a heading of the standard's contents, planenundbauen-online.de)
#: gives A_o another meaning for railways; its text was not found: the verdict applies the
#: general rule (KB_Fmax > A_o: not met).
_SOURCES = ("general", "rail", "light_rail")

GuideValues = namedtuple("GuideValues", "a_u a_o a_r")


def _area(area_category):
    if isinstance(area_category, str) and area_category in AREA_CATEGORIES:
        return AREA_CATEGORIES[area_category]
    if (isinstance(area_category, (int, np.integer)) and not isinstance(area_category, bool)
            and area_category in DIN4150_2_GUIDE_VALUES):
        return int(area_category)
    raise ValueError(f"area_category = {area_category!r} must be 1..5 or one of "
                     f"{sorted(AREA_CATEGORIES)}")


def guide_values(area_category, period="day", source="rail"):
    """DIN 4150-2 guide values (A_u, A_o, A_r) of an area category, period and source."""
    row = DIN4150_2_GUIDE_VALUES[_area(area_category)]
    if period not in row:
        raise ValueError(f"period = {period!r} must be 'day' or 'night'")
    if source not in _SOURCES:
        raise ValueError(f"source = {source!r} must be one of {list(_SOURCES)}")
    a_u, a_o, a_r = row[period]
    if source == "light_rail":
        a_u, a_r = 1.5 * a_u, 1.5 * a_r
    if source in ("rail", "light_rail") and period == "night":
        a_o = 0.6
    return GuideValues(a_u, a_o, a_r)


Din4150_2Verdict = namedtuple("Din4150_2Verdict", "met rule a_u a_o a_r")


def din4150_2_verdict(kb_fmax_, kb_ftr_=None, area_category=4, period="day", source="rail"):
    """Return the DIN 4150-2 6.2 verdict: whether the requirements are met.

    KB_Fmax ≤ A_u: met (rule "KB_Fmax<=A_u"); KB_Fmax > A_o: not met ("KB_Fmax>A_o");
    otherwise met if KB_FTr ≤ A_r ("KB_FTr<=A_r" / "KB_FTr>A_r"; KB_FTr must then be given).
    Scalars in; a :data:`Din4150_2Verdict` (met: bool, rule: str, the guide values) out.
    """
    g = guide_values(area_category, period, source)
    x = float(kb_fmax_)
    if not np.isfinite(x):
        raise ValueError(f"kb_fmax = {kb_fmax_!r} must be finite")
    if x <= g.a_u:
        return Din4150_2Verdict(True, "KB_Fmax<=A_u", *g)
    if x > g.a_o:
        return Din4150_2Verdict(False, "KB_Fmax>A_o", *g)
    if kb_ftr_ is None:
        raise ValueError("kb_ftr is needed when A_u < KB_Fmax <= A_o")
    ok = float(kb_ftr_) <= g.a_r
    return Din4150_2Verdict(ok, "KB_FTr<=A_r" if ok else "KB_FTr>A_r", *g)


# ------------------------------------------------------------------------------ DIN 4150-3
def ppv(v):
    """Peak particle velocity max |v| per column, m/s (DIN 4150-3 v_i,max of a component)."""
    return np.max(np.abs(_record(v)), axis=0)


def _peak_index(x):
    """Index of the first sample of largest |x| per row, as argmax(|x|), without an |x| copy."""
    hi, lo = np.argmax(x, axis=-1), np.argmin(x, axis=-1)
    rows = np.arange(x.shape[0])
    up, down = x[rows, hi], -x[rows, lo]
    return np.where(up > down, hi, np.where(up < down, lo, np.minimum(hi, lo)))


def _other_sign(seg, negative):
    """Mark the samples of ``seg`` not of the peak's sign (the other sign, or zero)."""
    return (np.signbit(seg) != negative) | (seg == 0.0)


def _last_other_before(x, i, negative):
    """Largest j < i with x[j] not of the peak's sign, or -1; searched outward from i."""
    w, hi = 256, i
    while hi > 0:
        lo = max(0, hi - w)
        j = np.flatnonzero(_other_sign(x[lo:hi], negative))
        if j.size:
            return lo + int(j[-1])
        hi, w = lo, 4 * w
    return -1


def _first_other_after(x, i, negative):
    """Smallest j > i with x[j] not of the peak's sign, or -1; searched outward from i."""
    w, lo, n = 256, i + 1, x.shape[0]
    while lo < n:
        hi = min(n, lo + w)
        j = np.flatnonzero(_other_sign(x[lo:hi], negative))
        if j.size:
            return lo + int(j[0])
        lo, w = hi, 4 * w
    return -1


def _zero_crossing_frequency(x, fs, i=None):
    """Return 1/(2 Δt) of the half-wave holding the peak of one row (DIN 4150-3 Annex).

    ``i``: the peak's index (:func:`_peak_index`), found here if None.
    """
    i = int(np.argmax(np.abs(x))) if i is None else int(i)
    if x[i] == 0.0:
        return np.nan           # no signal
    # the half-wave: the run of samples of the peak's sign around the peak
    negative = np.signbit(x[i])
    before = _last_other_before(x, i, negative)
    after = _first_other_after(x, i, negative)
    if before < 0 or after < 0:
        return np.nan           # the half-wave is cut by the record's end
    left, right = before + 1, after - 1
    # crossings by linear interpolation between the samples on either side of zero
    t0 = (left - 1) + x[left - 1] / (x[left - 1] - x[left])
    t1 = right + x[right] / (x[right] - x[right + 1])
    return fs / (2.0 * (t1 - t0))


#: Length of the segment around the peak whose spectrum gives the FFT dominant frequency, s.
FFT_SEGMENT = 4.0


def _fft_frequency_cf(x, fs, segment=FFT_SEGMENT, peak=None):
    """Frequency of the maximum of the amplitude spectrum around each row's peak, Hz.

    The ``segment`` seconds centred on the peak sample (the whole row if shorter; shifted to
    stay inside the record), Hann-windowed, zero-padded to at least 16 s (bins of 1/16 Hz),
    the peak refined by a parabola through log|X| at the three bins around the maximum.
    """
    n = x.shape[-1]
    m = min(n, max(3, int(round(segment * fs))))
    start = np.clip((_peak_index(x) if peak is None else peak) - m // 2, 0, n - m)
    seg = x[np.arange(x.shape[0])[:, None], start[:, None] + np.arange(m)]
    n_fft = sfft.next_fast_len(max(m, int(np.ceil(16.0 * fs))), real=True)
    seg = seg - seg.mean(axis=-1, keepdims=True)      # an offset is no vibration frequency
    mag = np.abs(sfft.rfft(seg * np.hanning(m), n_fft, axis=-1))
    mag[:, 0] = 0.0
    k = np.clip(np.argmax(mag, axis=-1), 1, mag.shape[-1] - 2)
    rows = np.arange(mag.shape[0])
    lm, l0, lp = (np.log(np.maximum(mag[rows, k + d], 1e-300)) for d in (-1, 0, 1))
    den = lm - 2 * l0 + lp
    safe = np.where(den < 0, den, -1.0)
    delta = np.where(den < 0, 0.5 * (lm - lp) / safe, 0.0)
    return (k + delta) * fs / n_fft


def _dominant_cf(x, fs, method, peak=None):
    """Dominant frequency per row; ``peak``: the rows' peak indices if known."""
    if peak is None:
        peak = _peak_index(x)
    if method == "zero_crossing":
        return np.array([_zero_crossing_frequency(row, fs, i) for row, i in zip(x, peak)])
    if method == "fft":
        return _fft_frequency_cf(x, fs, peak=peak)
    raise ValueError(f"method = {method!r} must be 'zero_crossing' or 'fft'")


def dominant_frequency(v, fs, method="zero_crossing"):
    """Dominant frequency of the peak, Hz, per column (DIN 4150-3:2016 Annex, informative).

    ``"zero_crossing"``: 1/(2Δt) from the zero crossings that enclose the half-wave holding
    the peak (linear interpolation between samples); NaN if that half-wave is cut by the
    record's end. ``"fft"``: the frequency of the maximum of the amplitude spectrum of the
    :data:`FFT_SEGMENT` (4 s) around the peak (Hann-windowed, zero-padded), refined by a
    parabola through log|X| at the spectral peak.
    """
    a = _record(v, min_samples=3)
    f = _dominant_cf(_cf(a), _positive("fs", fs), method)
    return f if a.ndim == 2 else f[0]


PpvComponents = namedtuple("PpvComponents", "ppv frequency component")


def ppv_components(v3, fs, method="zero_crossing"):
    """DIN 4150-3 PPV as the maximum over components, with that component's frequency.

    ``v3``: (n_t, n_comp) for one receiver or (n_t, n_rec, n_comp), components last, m/s.
    Returns ``PpvComponents(ppv, frequency, component)``: scalars or (n_rec,) arrays.
    """
    a = np.asarray(v3, dtype=float)
    if a.ndim not in (2, 3):
        raise ValueError(f"v3 must be (n_t, n_comp) or (n_t, n_rec, n_comp), got {a.shape}")
    flat = a.reshape(a.shape[0], -1)
    p = ppv(flat).reshape(a.shape[1:])
    comp = np.argmax(p, axis=-1)
    pick = np.take_along_axis(a, comp[None, ..., None] * np.ones((a.shape[0],) + (1,) *
                                                                 (a.ndim - 1), int),
                              axis=-1)[..., 0]
    f = dominant_frequency(pick, fs, method)
    return PpvComponents(np.max(p, axis=-1), f, comp)


#: DIN 4150-3:2016 Table 1, guideline values of v_i,max at the foundation for short-term
#: vibration, mm/s, at 1, 10, 50, 100 Hz (linear between; above 100 Hz the 100 Hz value):
#: line 1 commercial/industrial, 2 dwellings, 3 sensitive/listed buildings.
DIN4150_3_TABLE1 = {"frequencies": (1.0, 10.0, 50.0, 100.0),
                    1: (20.0, 20.0, 40.0, 50.0),
                    2: (5.0, 5.0, 15.0, 20.0),
                    3: (3.0, 3.0, 8.0, 10.0)}


def _building_class(building_class):
    if (isinstance(building_class, (int, np.integer)) and not isinstance(building_class, bool)
            and building_class in (1, 2, 3)):
        return int(building_class)
    raise ValueError(f"building_class = {building_class!r} must be 1, 2 or 3 "
                     "(DIN 4150-3 Table 1 lines)")


def din4150_3_guideline(f, building_class):
    """DIN 4150-3 Table 1 guideline velocity at frequency ``f`` (Hz), mm/s.

    Piecewise linear in f between 1, 10, 50 and 100 Hz; held at the 1 Hz value below 1 Hz and
    the 100 Hz value above 100 Hz (the standard: "at least the 100 Hz value"). NaN f gives NaN.
    """
    row = DIN4150_3_TABLE1[_building_class(building_class)]
    f = np.asarray(f, dtype=float)
    return np.interp(f, DIN4150_3_TABLE1["frequencies"], row) + np.where(np.isnan(f),
                                                                         np.nan, 0.0)


def din4150_3_verdict(ppv_, f, building_class):
    """Return (PPV ≤ the DIN 4150-3 line at ``f``, PPV / line); PPV in m/s."""
    line = din4150_3_guideline(f, building_class) * 1e-3
    ratio = np.asarray(ppv_, dtype=float) / line
    return ratio <= 1.0, ratio


# -------------------------------------------------------------------------------------- FTA
#: FTA velocity reference, m/s: 1 µin/s = 2.54e-8 m/s (FTA 2018 manual, Section 5: the
#: vibration velocity level L_v = 20 log10(v_rms / v_ref), v_rms averaged over 1 s).
V_REF_FTA = 2.54e-8

#: FTA Transit Noise and Vibration Impact Assessment Manual (FTA Report 0123, Sept. 2018),
#: Section 6.2, Table 6-3: indoor ground-borne vibration impact criteria, VdB re 1 µin/s,
#: by land-use category and event frequency (frequent > 70 events/day, occasional 30-70,
#: infrequent < 30); Table 6-4: special buildings.
FTA_GBV_CRITERIA = {
    1: {"frequent": 65.0, "occasional": 65.0, "infrequent": 65.0},
    2: {"frequent": 72.0, "occasional": 75.0, "infrequent": 80.0},
    3: {"frequent": 75.0, "occasional": 78.0, "infrequent": 83.0},
    "concert_hall": {"frequent": 65.0, "occasional": 65.0, "infrequent": 65.0},
    "tv_studio": {"frequent": 65.0, "occasional": 65.0, "infrequent": 65.0},
    "recording_studio": {"frequent": 65.0, "occasional": 65.0, "infrequent": 65.0},
    "auditorium": {"frequent": 72.0, "occasional": 80.0, "infrequent": 80.0},
    "theater": {"frequent": 72.0, "occasional": 80.0, "infrequent": 80.0},
}


def vdb(v, fs, window=1.0):
    """FTA vibration velocity level: max of the 1 s running rms, dB re 1 µin/s, per column.

    L_v = 20 log10(v_rms / 2.54e-8 m/s) (FTA 2018 manual Section 5, 1 s rms); the running
    rms is :func:`railvib_ros.analysis.metrics.running_rms` (rectangular, causal).
    -inf for silence.
    """
    a = _record(v)
    r = _max_running_rms_cf(_cf(a), _positive("fs", fs), _positive("window", window))
    with np.errstate(divide="ignore"):
        out = 20.0 * np.log10(r / V_REF_FTA)
    return out if a.ndim == 2 else out[0]


def _max_running_rms_cf(x, fs, window):
    """Max over each row of the causal rectangular running rms (as metrics.running_rms)."""
    n_w = max(1, int(round(window * fs)))
    c = np.multiply(x, x)
    np.cumsum(c, axis=-1, out=c)               # in place
    n = c.shape[-1]
    top = np.max(c[:, :n_w], axis=-1)          # windows still filling from rest
    # the full windows' sums c[j] - c[j - n_w], in blocks (one small temporary)
    step = max(n_w, 1 << 15)
    tmp = np.empty((c.shape[0], step))
    for j in range(n_w, n, step):
        e = min(n, j + step)
        d = np.subtract(c[:, j:e], c[:, j - n_w:e - n_w], out=tmp[:, :e - j])
        np.maximum(top, np.max(d, axis=-1), out=top)
    return np.sqrt(np.maximum(top, 0.0) / n_w)


def fta_verdict(vdb_, category, events="frequent"):
    """Return (VdB ≤ the FTA criterion, the criterion in VdB)."""
    if category not in FTA_GBV_CRITERIA:
        raise ValueError(f"category = {category!r} must be one of {list(FTA_GBV_CRITERIA)}")
    row = FTA_GBV_CRITERIA[category]
    if events not in row:
        raise ValueError(f"events = {events!r} must be one of {list(row)}")
    limit = row[events]
    return np.asarray(vdb_, dtype=float) <= limit, limit


# ------------------------------------------------------------------------- BS 6472 / ISO 2631
def weighted_rms(x, fs, weighting="Wb", input="acceleration", method="fft",
                 averaging_time=None):
    """Frequency-weighted rms acceleration a_w, m/s² (ISO 2631-1:1997 6.1, eq. (1)).

    sqrt(∫ a_w² dt / T) with T = ``averaging_time`` (default the record length), per column.
    """
    aw = weighted(x, fs, weighting, input, method)
    t = aw.shape[0] / fs if averaging_time is None else _positive("averaging_time",
                                                                  averaging_time)
    return np.sqrt(np.sum(aw * aw, axis=0) / fs / t)


def vdv(acc, fs, weighting="Wb", input="acceleration", method="fft"):
    """Vibration dose value VDV = (∫ a_w⁴ dt)^¼, m s^-1.75, per column.

    BS 6472-1:2008 eq. (1), ISO 2631-1:1997 6.3.2 eq. (8).

    ``weighting=None`` gives the unweighted VDV of the acceleration (with ``input="velocity"``
    of the exact derivative, :func:`acceleration`). ``method``: see :func:`weighted`.
    """
    if weighting is None:
        a = acceleration(acc, fs) if input == "velocity" else _record(acc, "acc")
        if input not in ("velocity", "acceleration"):
            raise ValueError(f"input = {input!r} must be 'acceleration' or 'velocity'")
        fs = _positive("fs", fs)
    else:
        a = weighted(acc, fs, weighting, input, method)
    return (np.sum(a ** 4, axis=0) / fs) ** 0.25


def vdv_total(vdvs, axis=0):
    """VDV of consecutive periods combined: (Σ VDV_i⁴)^¼ (ISO 2631-1:1997 6.3.2, eq. (11))."""
    a = np.asarray(vdvs, dtype=float)
    if not np.all(np.isfinite(a)) or np.any(a < 0):
        raise ValueError("vdvs must be finite and >= 0")
    return np.sum(a ** 4, axis=axis) ** 0.25


#: BS 6472-1:2008 Table 1: VDV ranges (m s^-1.75) which might result in various
#: probabilities of adverse comment within residential buildings: (low probability, adverse
#: comment possible, adverse comment probable) lower bounds, for the 16 h day and 8 h night.
BS6472_VDV_RANGES = {"day": (0.2, 0.4, 0.8, 1.6), "night": (0.1, 0.2, 0.4, 0.8)}


# -------------------------------------------------------------------------------- all at once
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


def assess(v, fs, range="building", area_category=4, period="day", building_class=2,
           source="rail", method="iir", takt=TAKT, t0=None, weighting="Wb"):
    """All assessment quantities of a velocity record ``v`` (m/s) at ``fs`` Hz.

    ``weighting``: of the VDV and a_w (fields ``vdv_b``, ``a_w_rms``): ``"Wb"`` for the
    vertical, ``"Wd"`` for a horizontal component (BS 6472-1:2008; ISO 2631-1:1997 weights
    x, y with Wd too): :func:`component_weighting`.

    ``t0``: None, Takte from the first sample; else the site-clock time of the first sample
    (s), Takte on that clock (:func:`clock_takt_maxima`).

    KB with the IIR filter of the chosen range (the meter's route); Wb VDV and a_w (of the
    exact acceleration, over the record length) by ``method`` (``"iir"``: derivative folded
    into the filter; ``"fft"``: exact analogue response). The DIN 4150-3 line is taken at the
    zero-crossing frequency, or at the FFT one where the peak's half-wave is cut by the
    record's end. Returns an :data:`Assessment`.
    """
    a = _record(v, min_samples=3)
    if weighting not in ("Wb", "Wd"):
        raise ValueError(f"weighting = {weighting!r} must be 'Wb' (vertical) or 'Wd' "
                         "(horizontal)")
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

Evaluation = namedtuple("Evaluation", (
    "assessment", "a_u", "a_o", "a_r", "kb_ftr", "din4150_2_met", "din4150_2_rule",
    "fta_limit", "fta_ok", "level", "message",
))
Evaluation.__doc__ = """An :data:`Assessment` with the standards' verdicts and alarm levels.

a_u, a_o, a_r : DIN 4150-2 guide values of the area category and period; kb_ftr : (n_ch,)
KB_FTr of ``trains_per_period`` such pass-bys (NaN if not rated); din4150_2_met : list of
True / False / None (None: A_u < KB_Fmax <= A_o and KB_FTr not rated); din4150_2_rule :
list of str; fta_limit : VdB; fta_ok : (n_ch,) bool; level : (n_ch,) int, OK / WARN /
ERROR; message : list of str, why (empty for OK).
"""


def judged_period(spec, t0=None):
    """Return the period ("day" | "night") whose guide values judge a record.

    ``spec.period`` itself, or for ``"clock"`` the period of the record's first sample,
    ``t0`` on the site clock (:func:`assessment_period` with ``spec.utc_offset``, hours, 0
    if absent); a record without a time (``t0`` None, offline) is judged by day.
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
    alarm_kb_fti_night, KB_FTr > A_r, or the VdB above the FTA criterion; OK otherwise.
    """
    a = _record(v, min_samples=3)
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
    met, rules, levels, messages = [], [], np.zeros(n_ch, int), []
    for j in range(n_ch):
        if spec.trains_per_period > 0:
            kbftr[j] = kb_ftr([Exposure(res.kb_ftm[j],
                                        n_takte * TAKT * spec.trains_per_period, False)],
                              period)
        try:
            d = din4150_2_verdict(res.kb_fmax[j], None if np.isnan(kbftr[j]) else kbftr[j],
                                  spec.area_category, period, spec.source)
            met.append(d.met)
            rules.append(d.rule)
        except ValueError:
            met.append(None)
            rules.append("A_u<KB_Fmax<=A_o, KB_FTr not rated")
        why_err, why_warn = [], []
        if res.ppv[j] > ppv_fraction * res.din4150_3_line[j]:
            why_err.append(f"PPV {res.ppv[j] * 1e3:.3g} mm/s > {ppv_fraction:g} x DIN 4150-3 "
                           f"line {res.din4150_3_line[j] * 1e3:.3g} mm/s")
        if res.kb_fmax[j] > g.a_o:
            why_err.append(f"KB_Fmax {res.kb_fmax[j]:.3g} > A_o {g.a_o:g}")
        elif res.kb_fmax[j] > warn_kb:
            why_warn.append(f"KB_Fmax {res.kb_fmax[j]:.3g} > {warn_kb:g}")
        fti_max = float(np.max(res.kb_fti[:, j]))
        if period == "night" and fti_max > warn_fti:
            why_warn.append(f"KB_FTi {fti_max:.3g} > {warn_fti:g} at night")
        if met[-1] is False and rules[-1] == "KB_FTr>A_r":
            why_warn.append(f"KB_FTr {kbftr[j]:.3g} > A_r {g.a_r:g}")
        if not fta_ok[j]:
            why_warn.append(f"{res.vdb[j]:.1f} VdB > FTA {fta_limit:g} VdB")
        levels[j] = ERROR if why_err else (WARN if why_warn else OK)
        messages.append("; ".join(why_err + why_warn))
    return Evaluation(res, g.a_u, g.a_o, g.a_r, kbftr, met, rules, fta_limit, fta_ok,
                      levels, messages)


# ------------------------------------------------------------------- over components
def component_weighting(component):
    """Return the ISO 2631-1 / BS 6472-1 weighting of a component: "Wb" for "z", else "Wd".

    BS 6472-1:2008 (people in buildings): Wb for vertical (z-axis) vibration, Wd for
    horizontal (x- and y-axis) vibration. ISO 2631-1:1997 weights x and y with Wd as well
    (z there with Wk, for health and comfort). The names are the axes of the stream,
    "x" along the track, "y" across it, "z" vertical.
    """
    return "Wb" if component == "z" else "Wd"


ComponentEvaluation = namedtuple("ComponentEvaluation", (
    "components", "per_component", "max", "kb_fmax_components", "kb_fmax_component",
    "ppv_components", "ppv_component",
))
ComponentEvaluation.__doc__ = """Evaluations of a multi-component record, per receiver.

components : tuple of str; per_component : dict component → :data:`Evaluation` of that
component's (n_rec,) channels; max : :data:`Evaluation` over components (see
:func:`evaluate_components`); kb_fmax_components, ppv_components : (n_rec, n_c) KB_Fmax and
PPV (m/s) per component; kb_fmax_component, ppv_component : list of str, the component of
each receiver's maximum.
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


def _flag_components_over_their_line(ev, per, comps, spec):
    """Raise to ERROR a receiver with any component above its own DIN 4150-3 line.

    :func:`_judge` compares the largest PPV with the line at its own frequency; a smaller
    component at a lower frequency (lower line) may exceed its line while that one does not.
    """
    fraction = check_threshold("alarm_ppv_fraction", spec.alarm_ppv_fraction)
    for j in range(ev.level.shape[0]):
        over = [c for c in comps
                if per[c].assessment.ppv[j] > fraction * per[c].assessment.din4150_3_line[j]]
        flagged = "DIN 4150-3" in ev.message[j]
        if over and not flagged:
            r = per[over[0]].assessment
            why = (f"PPV {r.ppv[j] * 1e3:.3g} mm/s ({over[0]}) > {fraction:g} x DIN 4150-3 "
                   f"line {r.din4150_3_line[j] * 1e3:.3g} mm/s")
            ev.level[j] = ERROR
            ev.message[j] = "; ".join(m for m in (why, ev.message[j]) if m)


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
          each component's direction (:func:`component_weighting`: Wb vertical, Wd
          horizontal, BS 6472-1:2008; the field names keep ``vdv_b``). KB weights every
          direction alike (DIN 4150-2 / DIN 45669-1 define one KB weighting for all three
          components).

        With one component, ``max`` is that component's :data:`Evaluation` itself.
    t0 : float, optional
        Site-clock time of the first sample, s (:func:`evaluate`).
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
    if len(comps) == 1:
        ev, k = per[comps[0]], np.zeros(a.shape[1], int)
    else:
        res, k = _max_over_components(per, comps)
        ev = _judge(res, spec, judged_period(spec, t0))
        _flag_components_over_their_line(ev, per, comps, spec)
    kbc = np.stack([per[c].assessment.kb_fmax for c in comps], axis=-1)
    ppc = np.stack([per[c].assessment.ppv for c in comps], axis=-1)
    return ComponentEvaluation(comps, per, ev, kbc, [comps[i] for i in np.argmax(kbc, -1)],
                               ppc, [comps[i] for i in k])
