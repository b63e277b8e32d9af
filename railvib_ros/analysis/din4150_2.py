"""DIN 4150-2 (people in buildings) and DIN 45669-1: KB, its time weighting, Takte, verdicts.

:func:`kb`, :func:`kb_f` (F time weighting, τ = 0.125 s), :func:`kb_fmax`,
:func:`takt_maxima` (KB_FTi, 30 s Takte), :func:`kb_ftm`, :func:`kb_ftr`, the guide values
:data:`DIN4150_2_GUIDE_VALUES` and :func:`din4150_2_verdict`. On a site clock (seconds since
the epoch, UTC, as the ROS stamps): :func:`clock_takt_maxima` and :func:`takt_numbers`
(Takt k = [30 k, 30 k + 30) s), :func:`assessment_period` and :func:`period_start` (day
06-22 h, night 22-06 h, local time = UTC + ``utc_offset`` h), :func:`rest_period` (the day's
rest periods, 6.4.2), :class:`SiteTakte` (the running values of a continuous site, per
period).

DIN 4150-2's text itself was not available: its rules are implemented from public summaries
of it, cited beside each and listed in docs/assessment.md; what no public source found
states is labelled "as recalled". Velocity in m/s, ``fs`` in Hz, time on axis 0.
"""

from collections import namedtuple

import numpy as np
from scipy import signal

from railvib_ros.analysis._common import (
    RATED, NotRatable, _back, _cf, _finite_time, _method, _positive, _record, check_threshold)
from railvib_ros.analysis.weighting import KB_RANGES, _check_fs, _weighted_cf, weighted

__all__ = [
    "V0_KB", "TAU_F", "TAKT", "kb", "kb_f", "kb_fmax", "takt_maxima", "clock_takt_maxima",
    "takt_numbers", "KB_FTI_ZERO", "kb_ftm", "Exposure", "exposure", "kb_ftr",
    "ASSESSMENT_PERIODS", "DAY_BEGINS", "NIGHT_BEGINS", "assessment_period", "period_start",
    "REST_PERIODS_WORKDAY", "REST_PERIODS_SUNDAY", "REST_PERIOD_WEIGHT",
    "UNWEIGHTED_REST_SOURCES", "rest_period", "SiteTakte",
    "DIN4150_2_GUIDE_VALUES", "AREA_CATEGORIES", "GuideValues", "guide_values",
    "Din4150_2Verdict", "din4150_2_verdict",
]


#: KB reference velocity, m/s: KB is the weighted velocity in units of 1 mm/s.
V0_KB = 1e-3
#: DIN 45669-1 "F" exponential time weighting constant, s.
TAU_F = 0.125
#: DIN 4150-2 clock interval (Takt), s.
TAKT = 30.0


def _kb_range(range):
    if range not in KB_RANGES:
        raise ValueError(f"range = {range!r} must be one of {sorted(KB_RANGES)}")
    return "KB" if range == "building" else "KB_rail"


def kb(v, fs, range="building", method="iir"):
    """KB(t): the KB-weighted velocity in units of 1 mm/s (DIN 4150-2 3.4, DIN 45669-1).

    ``range``: ``"building"`` (band limitation 1-80 Hz) or ``"rail"`` (4-315 Hz).
    Dimensionless, same shape as ``v`` (m/s).

    Examples
    --------
    A steady 16 Hz sine of 1 mm/s: KB's amplitude is |H_KB(16 Hz)| = 0.943.

    >>> import numpy as np
    >>> from railvib_ros.analysis import kb
    >>> t = np.arange(8000) / 1000.0
    >>> round(float(kb(1e-3 * np.sin(2 * np.pi * 16 * t), 1000.0)[4000:].max()), 3)
    0.943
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

    Examples
    --------
    Per column; KB_F is linear in the velocity:

    >>> import numpy as np
    >>> from railvib_ros.analysis import kb_f
    >>> t = np.arange(8000) / 1000.0
    >>> v = 1e-3 * np.sin(2 * np.pi * 16 * t)
    >>> kbf = kb_f(np.column_stack([v, 2 * v]), 1000.0)
    >>> kbf.shape, round(float(kbf[:, 1].max() / kbf[:, 0].max()), 6)
    ((8000, 2), 2.0)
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
    """KB_Fmax: maximum of :func:`kb_f` over the record, per column (DIN 4150-2 3.5.2).

    Examples
    --------
    1 mm/s at 16 Hz: (0.943/√2)·sqrt(1 + 1/sqrt(1 + (4π·16·0.125)²)) = 0.680.

    >>> import numpy as np
    >>> from railvib_ros.analysis import kb_fmax
    >>> t = np.arange(8000) / 1000.0
    >>> round(float(kb_fmax(1e-3 * np.sin(2 * np.pi * 16 * t), 1000.0)), 3)
    0.68
    """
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

    Examples
    --------
    A 16 s record is one (partial) Takt from its first sample; on the site clock, starting
    10 s before a Takt boundary, it touches two:

    >>> import numpy as np
    >>> from railvib_ros.analysis import takt_maxima
    >>> v = 1e-3 * np.sin(2 * np.pi * 16 * np.arange(16000) / 1000.0)
    >>> takt_maxima(v, 1000.0).shape, takt_maxima(v, 1000.0, t0=1_700_000_030.0).shape
    ((1,), (2,))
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

    Examples
    --------
    >>> import numpy as np
    >>> from railvib_ros.analysis import clock_takt_maxima
    >>> numbers, maxima = clock_takt_maxima(np.ones(16000), 1000.0, 1_700_000_030.0)
    >>> numbers.tolist(), maxima.tolist()
    ([56666667, 56666668], [1.0, 1.0])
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

    Examples
    --------
    >>> from railvib_ros.analysis import takt_numbers
    >>> takt_numbers(16000, 1000.0, 1_700_000_030.0).tolist()
    [56666667, 56666668]
    """
    k = _clock_takt_index(int(n_t), _positive("fs", fs), _finite_time(t0),
                          _positive("takt", takt))
    return k[np.concatenate([[0], np.flatnonzero(np.diff(k)) + 1])] if n_t else k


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

    Examples
    --------
    sqrt((0.3² + 0 + 0.4²)/3): the 0.05 Takt is below 0.1 and counts as zero.

    >>> from railvib_ros.analysis import kb_ftm
    >>> round(float(kb_ftm([0.3, 0.05, 0.4])), 4)
    0.2887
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

    Examples
    --------
    Ten trains of two Takte each: KB_FTm of the two, T_e = 10·2·30 s.

    >>> from railvib_ros.analysis import exposure
    >>> e = exposure([0.3, 0.4], count=10)
    >>> round(e.kb_ftm, 4), e.exposure_time
    (0.3536, 600.0)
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

    Examples
    --------
    >>> from railvib_ros.analysis import assessment_period
    >>> assessment_period(0.0), assessment_period(8 * 3600.0), assessment_period(0.0, 8)
    ('night', 'day', 'day')
    """
    local = (float(t) + _utc_offset(utc_offset)) % 86400.0
    return "day" if DAY_BEGINS <= local < NIGHT_BEGINS else "night"


def period_start(t, utc_offset=0.0):
    """Return the site-clock time (s) at which the assessment period holding ``t`` began.

    The last 06:00 or 22:00 local time at or before ``t`` (see :func:`assessment_period`).

    Examples
    --------
    08:00 UTC on the epoch's day: the day began at 06:00.

    >>> from railvib_ros.analysis import period_start
    >>> period_start(8 * 3600.0) / 3600.0
    6.0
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

    Examples
    --------
    1970-01-01 was a Thursday: 06:30 is in its morning rest period, 12:00 is not.

    >>> from railvib_ros.analysis import rest_period
    >>> rest_period(6.5 * 3600.0), rest_period(12 * 3600.0)
    (True, False)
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

    Examples
    --------
    Two records sharing a Takt: the Takt keeps the larger maximum; by night (00:00 UTC),
    KB_FTr = sqrt(30 s · 0.4² / 8 h).

    >>> import numpy as np
    >>> from railvib_ros.analysis import SiteTakte
    >>> site = SiteTakte(1)
    >>> site.add([100], [[0.3]]), site.add([100, 101], [[0.4], [0.05]])
    (0, 0)
    >>> site.period, site.n_takte, site.kb_fti[:, 0].tolist()
    ('night', 2, [0.4, 0.05])
    >>> bool(np.isclose(site.kb_ftr[0], np.sqrt(30 * 0.4 ** 2 / 28800)))
    True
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

    Examples
    --------
    KB_FTm 0.2 for 3000 s of a night of 8 h: 0.2·sqrt(3000/28800).

    >>> from railvib_ros.analysis import kb_ftr
    >>> round(kb_ftr([(0.2, 3000.0)], "night"), 4)
    0.0645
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
    """DIN 4150-2 guide values (A_u, A_o, A_r) of an area category, period and source.

    Examples
    --------
    Residential (area category 4), day, DIN 4150-2 Table 1:

    >>> from railvib_ros.analysis import guide_values
    >>> guide_values(4, "day")
    GuideValues(a_u=0.15, a_o=3.0, a_r=0.07)
    """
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


Din4150_2Verdict = namedtuple("Din4150_2Verdict", "met rule a_u a_o a_r status reason")
Din4150_2Verdict.__doc__ = """The DIN 4150-2 6.2 verdict on one channel.

met : True / False (None if not rated); rule : str, the rule that decided ("KB_Fmax<=A_u",
"KB_Fmax>A_o", "KB_FTr<=A_r", "KB_FTr>A_r"; or why not rated); a_u, a_o, a_r : the guide
values applied; status : :data:`~railvib_ros.analysis.RATED` or
:data:`~railvib_ros.analysis.NOT_RATED`; reason : str, why not rated ("" if rated).
"""


def din4150_2_verdict(kb_fmax_, kb_ftr_=None, area_category=4, period="day", source="rail"):
    """Return the DIN 4150-2 6.2 verdict: whether the requirements are met.

    KB_Fmax ≤ A_u: met (rule "KB_Fmax<=A_u"); KB_Fmax > A_o: not met ("KB_Fmax>A_o");
    otherwise met if KB_FTr ≤ A_r ("KB_FTr<=A_r" / "KB_FTr>A_r"). Scalars in; a rated
    :data:`Din4150_2Verdict` out.

    Raises
    ------
    NotRatable
        A_u < KB_Fmax <= A_o and ``kb_ftr_`` is None: the verdict needs KB_FTr.
    ValueError
        A guide-value argument out of range, or KB_Fmax not finite.

    Examples
    --------
    >>> from railvib_ros.analysis import NotRatable, din4150_2_verdict
    >>> d = din4150_2_verdict(0.5, 0.08, 4, "day")
    >>> d.met, d.rule, d.status
    (False, 'KB_FTr>A_r', 'rated')
    >>> try:
    ...     din4150_2_verdict(0.5, None, 4, "day")
    ... except NotRatable as e:
    ...     print(e)
    kb_ftr is needed when A_u < KB_Fmax <= A_o
    """
    g = guide_values(area_category, period, source)
    x = float(kb_fmax_)
    if not np.isfinite(x):
        raise ValueError(f"kb_fmax = {kb_fmax_!r} must be finite")
    if x <= g.a_u:
        return Din4150_2Verdict(True, "KB_Fmax<=A_u", *g, RATED, "")
    if x > g.a_o:
        return Din4150_2Verdict(False, "KB_Fmax>A_o", *g, RATED, "")
    if kb_ftr_ is None:
        raise NotRatable("kb_ftr is needed when A_u < KB_Fmax <= A_o")
    ok = float(kb_ftr_) <= g.a_r
    return Din4150_2Verdict(ok, "KB_FTr<=A_r" if ok else "KB_FTr>A_r", *g, RATED, "")
