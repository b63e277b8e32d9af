"""Input checks and the array layout shared by the analysis modules.

Records are time on axis 0, ``(n_t,)`` or ``(n_t, n_ch)``; the filters run on C-contiguous
``(n_ch, n_t)`` rows (:func:`_cf`, :func:`_back`). Each check names the parameter, its value
and the valid range.
"""

import numpy as np

__all__ = ["check_threshold", "RATED", "NOT_RATED", "NotRatable"]

#: Status of a standard's verdict: rated, or not rated (the inputs, valid, do not suffice for
#: one; the verdict's ``reason`` says why).
RATED, NOT_RATED = "rated", "not_rated"


class NotRatable(ValueError):
    """Valid inputs that do not suffice for a standard's verdict: it is then not rated.

    A ValueError, so that the caller of one verdict function sees it as an input it must
    complete; the functions that rate several standards at once catch this type only and
    record :data:`NOT_RATED` with the reason.
    """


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

    Examples
    --------
    >>> from railvib_ros.analysis import check_threshold
    >>> check_threshold("alarm_ppv_fraction", "0.5")
    0.5
    >>> check_threshold("alarm_ppv_fraction", None)
    Traceback (most recent call last):
    ...
    ValueError: alarm_ppv_fraction = None must be a number in (0, inf)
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


def _method(method):
    if method not in ("iir", "fft"):
        raise ValueError(f"method = {method!r} must be 'iir' or 'fft'")
    return method


def _finite_time(t0):
    try:
        t0 = float(t0)
    except (TypeError, ValueError):
        raise ValueError(f"t0 = {t0!r} must be a finite time in s") from None
    if not np.isfinite(t0):
        raise ValueError(f"t0 = {t0!r} must be a finite time in s")
    return t0
