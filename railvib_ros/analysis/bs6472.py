"""BS 6472-1 / ISO 2631-1: weighted rms acceleration and the vibration dose value.

:func:`weighted_rms` (a_w), :func:`vdv`, :func:`vdv_total`, :data:`BS6472_VDV_RANGES`; Wb
for the vertical, Wd for the horizontal components (:func:`component_weighting`). The
weightings themselves are :mod:`railvib_ros.analysis.weighting`'s.
"""

import numpy as np

from railvib_ros.analysis._common import _positive, _record
from railvib_ros.analysis.weighting import acceleration, weighted

__all__ = ["weighted_rms", "vdv", "vdv_total", "BS6472_VDV_RANGES", "component_weighting"]


def weighted_rms(x, fs, weighting="Wb", input="acceleration", method="fft",
                 averaging_time=None):
    """Frequency-weighted rms acceleration a_w, m/s² (ISO 2631-1:1997 6.1, eq. (1)).

    sqrt(∫ a_w² dt / T) with T = ``averaging_time`` (default the record length), per column.

    Examples
    --------
    A 16 Hz sine of 1 mm/s: a_w = |W_b(16 Hz)|·ω·1 mm/s/√2, 0.0576 m/s².

    >>> import numpy as np
    >>> from railvib_ros.analysis import weighted_rms
    >>> v = 1e-3 * np.sin(2 * np.pi * 16 * np.arange(8000) / 1000.0)
    >>> round(float(weighted_rms(v, 1000.0, "Wb", "velocity")), 4)
    0.0575
    """
    aw = weighted(x, fs, weighting, input, method)
    t = aw.shape[0] / fs if averaging_time is None else _positive("averaging_time",
                                                                  averaging_time)
    return np.sqrt(np.sum(aw * aw, axis=0) / fs / t)


def vdv(acc, fs, weighting="Wb", input="acceleration", method="fft"):
    """Vibration dose value VDV = (∫ a_w⁴ dt)^¼, m s^-1.75, per column.

    BS 6472-1:2008 eq. (1), ISO 2631-1:1997 6.3.2 eq. (8).

    ``weighting=None`` gives the unweighted VDV of the acceleration (with ``input="velocity"``
    of the exact derivative, :func:`~railvib_ros.analysis.weighting.acceleration`).
    ``method``: see :func:`~railvib_ros.analysis.weighting.weighted`.

    Examples
    --------
    A steady sine of weighted amplitude Â over T: VDV = Â (3T/8)^¼; 8 s of 1 mm/s at 16 Hz
    (Â = |W_b(16 Hz)|·ω·1 mm/s): 0.107 m s^-1.75.

    >>> import numpy as np
    >>> from railvib_ros.analysis import vdv
    >>> v = 1e-3 * np.sin(2 * np.pi * 16 * np.arange(8000) / 1000.0)
    >>> round(float(vdv(v, 1000.0, "Wb", "velocity")), 3)
    0.107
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
    """VDV of consecutive periods combined: (Σ VDV_i⁴)^¼ (ISO 2631-1:1997 6.3.2, eq. (11)).

    Examples
    --------
    >>> from railvib_ros.analysis import vdv_total
    >>> round(float(vdv_total([0.1, 0.1])), 4)
    0.1189
    """
    a = np.asarray(vdvs, dtype=float)
    if not np.all(np.isfinite(a)) or np.any(a < 0):
        raise ValueError("vdvs must be finite and >= 0")
    return np.sum(a ** 4, axis=axis) ** 0.25


#: BS 6472-1:2008 Table 1: VDV ranges (m s^-1.75) which might result in various
#: probabilities of adverse comment within residential buildings: (low probability, adverse
#: comment possible, adverse comment probable) lower bounds, for the 16 h day and 8 h night.
BS6472_VDV_RANGES = {"day": (0.2, 0.4, 0.8, 1.6), "night": (0.1, 0.2, 0.4, 0.8)}


def component_weighting(component):
    """Return the ISO 2631-1 / BS 6472-1 weighting of a component: "Wb" for "z", else "Wd".

    BS 6472-1:2008 (people in buildings): Wb for vertical (z-axis) vibration, Wd for
    horizontal (x- and y-axis) vibration. ISO 2631-1:1997 weights x and y with Wd as well
    (z there with Wk, for health and comfort). The names are the axes of the stream,
    "x" along the track, "y" across it, "z" vertical.

    Examples
    --------
    >>> from railvib_ros.analysis import component_weighting
    >>> [component_weighting(c) for c in "xyz"]
    ['Wd', 'Wd', 'Wb']
    """
    return "Wb" if component == "z" else "Wd"
