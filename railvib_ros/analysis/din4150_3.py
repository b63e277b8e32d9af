"""DIN 4150-3 (effects on structures): PPV, the dominant frequency, guideline curves, verdicts.

:func:`ppv`, :func:`dominant_frequency` (zero crossing and FFT), :func:`ppv_components`
(maximum over components), :func:`din4150_3_guideline` (Table 1) and
:func:`din4150_3_verdict`. Velocity in m/s, ``fs`` in Hz, time on axis 0.
"""

from collections import namedtuple

import numpy as np
from scipy import fft as sfft

from railvib_ros.analysis._common import _cf, _positive, _record

__all__ = [
    "ppv", "dominant_frequency", "FFT_SEGMENT", "PpvComponents", "ppv_components",
    "DIN4150_3_TABLE1", "din4150_3_guideline", "din4150_3_verdict",
]


def ppv(v):
    """Peak particle velocity max |v| per column, m/s (DIN 4150-3 v_i,max of a component).

    Examples
    --------
    >>> import numpy as np
    >>> from railvib_ros.analysis import ppv
    >>> ppv(np.array([[0.0, 1e-3], [-2e-3, 0.5e-3]])).tolist()
    [0.002, 0.001]
    """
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

    Examples
    --------
    >>> import numpy as np
    >>> from railvib_ros.analysis import dominant_frequency
    >>> v = 1e-3 * np.sin(2 * np.pi * 16 * np.arange(8000) / 1000.0)
    >>> round(float(dominant_frequency(v, 1000.0)), 3)
    16.0
    >>> round(float(dominant_frequency(v, 1000.0, "fft")), 3)
    16.0
    """
    a = _record(v, min_samples=3)
    f = _dominant_cf(_cf(a), _positive("fs", fs), method)
    return f if a.ndim == 2 else f[0]


PpvComponents = namedtuple("PpvComponents", "ppv frequency component")


def ppv_components(v3, fs, method="zero_crossing"):
    """DIN 4150-3 PPV as the maximum over components, with that component's frequency.

    ``v3``: (n_t, n_comp) for one receiver or (n_t, n_rec, n_comp), components last, m/s.
    Returns ``PpvComponents(ppv, frequency, component)``: scalars or (n_rec,) arrays.

    Examples
    --------
    The largest of three components is the third (index 2):

    >>> import numpy as np
    >>> from railvib_ros.analysis import ppv_components
    >>> v = 1e-3 * np.sin(2 * np.pi * 16 * np.arange(8000) / 1000.0)
    >>> p = ppv_components(np.stack([v, 0.5 * v, 2 * v], axis=-1), 1000.0)
    >>> round(float(p.ppv) * 1e3, 3), round(float(p.frequency), 2), int(p.component)
    (2.0, 16.0, 2)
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

    Examples
    --------
    Line 2 (dwellings): 5 mm/s up to 10 Hz, 10 mm/s half-way from 10 to 50 Hz, 20 mm/s
    above 100 Hz:

    >>> from railvib_ros.analysis import din4150_3_guideline
    >>> din4150_3_guideline([5.0, 30.0, 200.0], 2).tolist()
    [5.0, 10.0, 20.0]
    """
    row = DIN4150_3_TABLE1[_building_class(building_class)]
    f = np.asarray(f, dtype=float)
    return np.interp(f, DIN4150_3_TABLE1["frequencies"], row) + np.where(np.isnan(f),
                                                                         np.nan, 0.0)


def din4150_3_verdict(ppv_, f, building_class):
    """Return (PPV ≤ the DIN 4150-3 line at ``f``, PPV / line); PPV in m/s.

    Examples
    --------
    12 mm/s at 30 Hz against line 2's 10 mm/s:

    >>> from railvib_ros.analysis import din4150_3_verdict
    >>> ok, ratio = din4150_3_verdict(12e-3, 30.0, 2)
    >>> bool(ok), round(float(ratio), 3)
    (False, 1.2)
    """
    line = din4150_3_guideline(f, building_class) * 1e-3
    ratio = np.asarray(ppv_, dtype=float) / line
    return ratio <= 1.0, ratio
