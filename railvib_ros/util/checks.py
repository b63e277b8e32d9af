"""Range check shared by every parameter class: errors name the parameter, value and range."""

from __future__ import annotations

import math

__all__ = ["check_range"]


def check_range(name, value, lo, hi, unit, lo_open=True, hi_open=False):
    """Return ``value`` as a float, or raise ValueError naming ``name``, its value and range.

    Parameters
    ----------
    name : str
        Parameter name, as the caller spells it (it appears in the message).
    value : object
        Anything ``float()`` accepts; NaN and infinities are refused.
    lo, hi : float
        Range bounds, in ``unit``.
    unit : str
        Unit of ``value`` (SI), for the message.
    lo_open, hi_open : bool
        Whether the bound itself is excluded.

    Returns
    -------
    float
        ``value`` in ``unit``.

    Raises
    ------
    ValueError
        For a non-number or a value outside the range.
    """
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} = {value!r} must be a number ({unit})") from None
    above = v > lo if lo_open else v >= lo
    below = v < hi if hi_open else v <= hi
    ok = math.isfinite(v) and above and below
    if not ok:
        lb = "(" if lo_open else "["
        rb = ")" if hi_open else "]"
        raise ValueError(f"{name} = {value} {unit} must be in {lb}{lo}, {hi}{rb}")
    return v
