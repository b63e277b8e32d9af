"""FTA (Transit Noise and Vibration Impact Assessment Manual, 2018): VdB and its criteria.

:func:`vdb` (the maximum 1 s running rms velocity level, dB re 1 µin/s),
:data:`FTA_GBV_CRITERIA` and :func:`fta_verdict`. Velocity in m/s, ``fs`` in Hz.
"""

import numpy as np

from railvib_ros.analysis._common import _cf, _positive, _record

__all__ = ["V_REF_FTA", "FTA_GBV_CRITERIA", "vdb", "fta_verdict"]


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

    Examples
    --------
    The 1 s rms of a 16 Hz sine of 1 mm/s is 1/√2 mm/s: 20 log10(7.07e-4/2.54e-8) dB.

    >>> import numpy as np
    >>> from railvib_ros.analysis import vdb
    >>> v = 1e-3 * np.sin(2 * np.pi * 16 * np.arange(8000) / 1000.0)
    >>> round(float(vdb(v, 1000.0)), 2)
    88.89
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
    """Return (VdB ≤ the FTA criterion, the criterion in VdB).

    Examples
    --------
    Category 2 (residences), frequent events: 72 VdB.

    >>> from railvib_ros.analysis import fta_verdict
    >>> ok, limit = fta_verdict(70.0, 2)
    >>> bool(ok), limit
    (True, 72.0)
    """
    if category not in FTA_GBV_CRITERIA:
        raise ValueError(f"category = {category!r} must be one of {list(FTA_GBV_CRITERIA)}")
    row = FTA_GBV_CRITERIA[category]
    if events not in row:
        raise ValueError(f"events = {events!r} must be one of {list(row)}")
    limit = row[events]
    return np.asarray(vdb_, dtype=float) <= limit, limit
