"""Frequency weightings of vibration records (DIN 45669-1 KB, ISO 8041-1 / ISO 2631 W).

Analogue pole-zero definitions (:func:`weighting_zpk`, :func:`weighting_response`):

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

Functions over arrays in the manner of :mod:`scipy.signal`: time on axis 0, ``(n_t,)`` or
``(n_t, n_ch)``; the sample rate ``fs`` (Hz) is always explicit. Velocity in m/s,
acceleration in m/s².
"""

from collections import namedtuple

import numpy as np
from scipy import fft as sfft
from scipy import signal

from railvib_ros.analysis._common import _back, _cf, _method, _positive, _record

__all__ = [
    "WEIGHTINGS", "ISO8041_PARAMETERS", "KB_F0", "KB_RANGES", "KB_CORNER_FACTOR",
    "weighting_zpk", "weighting_response", "weighting_sos", "weighted", "acceleration",
]


#: DIN 45669-1 / DIN 4150-2 KB corner frequency, Hz: |H_KB| = 1/sqrt(1 + (f0/f)²).
KB_F0 = 5.6
#: KB working ranges (f_u, f_o), Hz (DIN 45669-1:2010 5.2.3.1: building 1-80, railway 4-315).
KB_RANGES = {"building": (1.0, 80.0), "rail": (4.0, 315.0)}
#: DIN 45669-1:2010 5.2.3.2: the band limitation's high-pass corner is at 0.8·f_u and its
#: low-pass corner at f_o/0.8 (the 1-80 Hz range is made by corners at 0.8 and 100 Hz).
KB_CORNER_FACTOR = 0.8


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

    Examples
    --------
    KB is a velocity weighting: the band-limiting high-pass (two zeros at s = 0), the KB
    high-pass (one), the low-pass (none); five poles.

    >>> from railvib_ros.analysis import weighting_zpk
    >>> z, p, k = weighting_zpk("KB", "velocity")
    >>> len(z), len(p), bool(abs(z).max() == 0.0)
    (3, 5, True)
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

    Examples
    --------
    The KB high-pass is 1/√2 at its corner f0 = 5.6 Hz; the band limitation (corners at
    0.8 and 100 Hz) takes off 1.5e-4 more there:

    >>> from railvib_ros.analysis import weighting_response
    >>> round(float(abs(weighting_response("KB", 5.6))), 4)
    0.707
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


def _check_fs(fs, name, error=ValueError):
    """``fs`` as a float above twice weighting ``name``'s low-pass corner; ``error`` if not."""
    fs = _positive("fs", fs)
    _, f_upper = _factors(name)
    if not fs > 2.0 * f_upper:
        raise error(f"fs = {fs:g} Hz is too low for weighting {name!r}: it must be "
                    f"> 2·{f_upper:g} Hz = {2 * f_upper:g} Hz (its low-pass corner)")
    return fs


def weighting_sos(name, fs, input=None):
    """Second-order sections of weighting ``name`` at ``fs`` Hz (bilinear, pre-warped).

    Each analogue factor (band-limiting high-pass, low-pass, transition, step, KB high-pass)
    is transformed on its own, pre-warped at its corner, so that the digital response equals
    the analogue one at every corner. The derivative zero (velocity input to a W weighting)
    is folded into the factor with a spare zero and the lowest corner (the transition).

    Examples
    --------
    The digital Wb at 1 kHz matches the analogue one within 0.01 % at 4 and 16 Hz:

    >>> import numpy as np
    >>> from scipy import signal
    >>> from railvib_ros.analysis import weighting_response, weighting_sos
    >>> sos = weighting_sos("Wb", 1000.0)
    >>> _, h = signal.sosfreqz(sos, [4.0, 16.0], fs=1000.0)
    >>> bool(np.allclose(abs(h), abs(weighting_response("Wb", [4.0, 16.0])), rtol=1e-4))
    True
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


# ------------------------------------------------------------------------ filtering core
def _pad_seconds(name):
    # the slowest analogue pole decays as exp(-σ t); 25/σ leaves e^-25 of it to wrap around
    _, p, _ = weighting_zpk(name, WEIGHTINGS[name])
    return 25.0 / float(np.min(-np.real(p)))


#: Transform length of the overlap-add blocks of the exact route, samples (a few MB per
#: channel: a record's blocks stay in the cache, where one transform of a 10-minute record
#: does not; the speed-up measured is in docs/assessment.md).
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

    Examples
    --------
    Away from the ends, the acceleration of A sin ωt has the amplitude Aω (0.1005 m/s² for
    1 mm/s at 16 Hz):

    >>> import numpy as np
    >>> from railvib_ros.analysis import acceleration
    >>> t = np.arange(8000) / 1000.0
    >>> acc = acceleration(1e-3 * np.sin(2 * np.pi * 16 * t), 1000.0)
    >>> round(float(acc[1000:7000].max()), 4)
    0.1006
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

    Examples
    --------
    A steady 16 Hz sine of 1 mm/s, KB-weighted: its amplitude times |H_KB(16 Hz)| = 0.943.

    >>> import numpy as np
    >>> from railvib_ros.analysis import weighted
    >>> t = np.arange(8000) / 1000.0
    >>> kb_v = weighted(1e-3 * np.sin(2 * np.pi * 16 * t), 1000.0, "KB", method="fft")
    >>> round(float(kb_v[4000:].max() * 1e3), 3)
    0.943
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
