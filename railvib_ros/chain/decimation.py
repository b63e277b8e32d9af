"""Anti-alias decimation of force records (the impact rate down to the stream rate).

Impacts of wheel flats need the contact at a fine step (20 kHz); the ground model and the
stream run at the scenario's sample rate (1 kHz). Keeping every ``q``-th sample would fold the
impact's energy above the new Nyquist frequency into the band levels, so the record is
low-pass filtered first.

Filter: a linear-phase FIR low-pass, Kaiser window (``scipy.signal.kaiserord`` /
``firwin``), pass-band edge :data:`PASS_FRACTION` x the output rate (400 Hz at 1 kHz), stop-band
edge the output Nyquist frequency (500 Hz at 1 kHz), :data:`STOP_ATTENUATION_DB` = 80 dB in the
stop-band, hence pass-band ripple ``<= 20 lg(1 + 1e-4)`` ≈ 0.001 dB. Components between the
stop-band edge and ``fs_out - f_pass`` (500-600 Hz) fold into 400-500 Hz, above the pass-band;
nothing folds into the pass-band unattenuated. The project's one-third octave bands end at
250 Hz (``analysis.band_max``), well inside the pass-band. Applied by
``scipy.signal.resample_poly`` with the FIR's delay removed (zero phase: output sample ``k`` is
the filtered record at time ``k / fs_out``, aligned with the input's sample ``k q``) and a
linear trend removed before and restored after (``padtype="line"``), so the static axle loads
at the ends of the record cause no edge transient.
"""

from __future__ import annotations

import numpy as np

__all__ = ["PASS_FRACTION", "STOP_ATTENUATION_DB", "anti_alias_filter", "decimate"]

PASS_FRACTION = 0.4
"""Pass-band edge as a fraction of the output sample rate."""

STOP_ATTENUATION_DB = 80.0
"""Stop-band attenuation from the output Nyquist frequency upwards, dB."""


def anti_alias_filter(q):
    """Return the FIR taps (odd length, symmetric, unit DC gain) for decimation by ``q``.

    Parameters
    ----------
    q : int
        Decimation factor (>= 2).

    Returns
    -------
    (n_taps,) float
        Designed at the input rate: pass-band to ``PASS_FRACTION / q``, stop-band from
        ``0.5 / q`` (fractions of the input rate).
    """
    from scipy import signal
    q = int(q)
    if q < 2:
        raise ValueError(f"q = {q} must be an integer >= 2")
    width = (0.5 - PASS_FRACTION) / q * 2.0          # transition, fraction of input Nyquist
    # kaiserord's estimate falls ~0.6 dB short of its target here: design with 3 dB to spare
    n_taps, beta = signal.kaiserord(STOP_ATTENUATION_DB + 3.0, width)
    n_taps |= 1                                       # odd: integer group delay
    cutoff = 0.5 * (PASS_FRACTION + 0.5) / q * 2.0    # middle of the transition band
    return signal.firwin(n_taps, cutoff, window=("kaiser", beta))


def decimate(x, q, axis=0):
    """Low-pass filter (see the module) and keep every ``q``-th sample along ``axis``.

    Parameters
    ----------
    x : array_like
        Record at the input rate; sample 0 at t = 0.
    q : int
        Decimation factor; ``q = 1`` returns ``x`` unchanged.
    axis : int

    Returns
    -------
    ndarray
        ``ceil(n / q)`` samples along ``axis``, sample ``k`` at time ``k q`` input samples.
    """
    from scipy import signal
    x = np.asarray(x, dtype=float)
    if int(q) == 1:
        return x
    h = anti_alias_filter(q)
    return signal.resample_poly(x, 1, int(q), axis=axis, window=h, padtype="line")
