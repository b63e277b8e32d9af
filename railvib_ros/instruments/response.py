"""The response of a recorded channel as a chain of stages, as ObsPy and StationXML hold it.

A channel's response (``obspy.core.inventory.response``): the sensor's poles and zeros in
rad/s (Laplace) with a normalisation factor A0 at a stated frequency and a stage gain, then
the digitiser's gain in counts per volt, then the decimation FIR (gain 1 at 0 Hz), and an
overall sensitivity at one frequency that the product of the stages reproduces
(:class:`Response`). Conventions: e^{+iωt}, s = iω = 2πif.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Tuple

import numpy as np

__all__ = ["PolesZerosStage", "GainStage", "FIRStage", "Response", "remove_response",
           "cosine_taper", "frequency_taper"]


@dataclass(frozen=True)
class PolesZerosStage:
    """An analogue stage in the StationXML/ObsPy form.

    H(s) = stage_gain · A0 · Π(s − z_k) / Π(s − p_k), s = 2πif (rad/s), with A0 such that
    |A0 · Π(s − z)/Π(s − p)| = 1 at ``normalization_frequency``; then |H| = stage_gain
    there.

    Attributes
    ----------
    zeros, poles : tuple of complex, rad/s
    normalization_factor : float
        A0.
    normalization_frequency : float, Hz
        Also the frequency of ``stage_gain``.
    stage_gain : float
        Output units per input unit at ``normalization_frequency``.
    input_units, output_units : str
        SEED unit names, e.g. ``"M/S"`` and ``"V"``.
    """

    zeros: Tuple[complex, ...]
    poles: Tuple[complex, ...]
    normalization_factor: float
    normalization_frequency: float
    stage_gain: float
    input_units: str = "M/S"
    output_units: str = "V"

    def response(self, f):
        """Return the complex response at ``f`` (Hz), output per input unit."""
        s = 2j * np.pi * np.asarray(f, dtype=float)
        num = np.ones_like(s)
        for z in self.zeros:
            num = num * (s - z)
        den = np.ones_like(s)
        for p in self.poles:
            den = den * (s - p)
        return self.stage_gain * self.normalization_factor * num / den


@dataclass(frozen=True)
class GainStage:
    """A frequency-independent stage (the digitiser: counts per volt)."""

    stage_gain: float
    input_units: str = "V"
    output_units: str = "COUNTS"

    def response(self, f):
        """Return ``stage_gain`` at every frequency in ``f``."""
        return np.full(np.shape(f), self.stage_gain, dtype=complex)


@dataclass(frozen=True)
class FIRStage:
    """A linear-phase decimation FIR (counts to counts), gain 1 at 0 Hz.

    Attributes
    ----------
    coefficients : (n_taps,) tuple of float
        Σ = 1.
    input_rate : float, Hz
    decimation_factor : int
    delay : float, s
        Group delay (n_taps − 1)/2/input_rate; the digitiser corrects it (``correction``
        equals ``delay``): its output sample n is the filtered signal at n/output_rate.
    """

    coefficients: Tuple[float, ...]
    input_rate: float
    decimation_factor: int
    delay: float
    input_units: str = "COUNTS"
    output_units: str = "COUNTS"
    stage_gain: float = 1.0

    def response(self, f):
        """Return the delay-corrected (zero-phase) response at ``f`` Hz."""
        h = np.asarray(self.coefficients)
        m = np.arange(h.size) - (h.size - 1) / 2.0
        w = 2 * np.pi * np.asarray(f, dtype=float)[..., None] / self.input_rate
        return (h * np.exp(-1j * w * m)).sum(axis=-1).astype(complex)


@dataclass(frozen=True)
class Response:
    """The response of one channel: a chain of stages and its overall sensitivity.

    Attributes
    ----------
    stages : tuple
        :class:`PolesZerosStage`, :class:`GainStage`, :class:`FIRStage`, in signal order.
    sensitivity_frequency : float, Hz
        Frequency of the overall sensitivity (the sensor's normalisation frequency).
    """

    stages: tuple
    sensitivity_frequency: float

    @property
    def sensitivity(self):
        """Overall sensitivity, counts per m/s at ``sensitivity_frequency``: |Π stages|."""
        return float(abs(self.response(np.array([self.sensitivity_frequency]))[0]))

    @property
    def stage_gain_product(self):
        """Π stage gains (what ObsPy's ``recalculate_overall_sensitivity`` compares with)."""
        return float(np.prod([s.stage_gain for s in self.stages]))

    def response(self, f):
        """Return the complex response (counts per m/s) at ``f`` Hz: the product of stages."""
        out = np.ones(np.shape(f), dtype=complex)
        for s in self.stages:
            out = out * s.response(f)
        return out


def _nfft(n):
    """FFT length of a deconvolution of ``n`` samples, as ObsPy's ``_npts2nfft``.

    2·n (2·(n + 1) for odd n) against wrap-around; above 5000 the first of the next ten
    even lengths whose prime factors are all below 500, else the next power of 2.
    """
    nfft = 2 * (n + 1) if n % 2 else 2 * n

    def good(x):
        # largest prime factor below 500
        m, f, big = x, 2, 1
        while f * f <= m:
            while m % f == 0:
                big, m = f, m // f
            f += 1
        return max(big, m) < 500

    if nfft > 5000 and not good(nfft):
        for i in range(1, 11):
            if good(nfft + 2 * i):
                return nfft + 2 * i
        return 1 << (nfft - 1).bit_length()
    return nfft


def cosine_taper(n, fraction):
    """Return ObsPy's time-domain cosine taper (``cosine_taper(n, p, sactaper=True)``).

    ``fraction`` of the ``n`` samples is tapered, half at each end, by a quarter cosine
    from 0 to 1.
    """
    frac = int(n * fraction / 2.0 + (0.0 if fraction in (0.0, 1.0) else 0.5))
    i1, i2, i3, i4 = 0, frac, n - frac - 1, n - 1      # SAC: the 2nd, 3rd are tapered
    if i1 == i2:
        i2 += 1
    if i3 == i4:
        i3 -= 1
    w = np.zeros(n)
    w[i1:i2 + 1] = np.cos(-(np.pi / 2.0 * (float(i2) - np.arange(i1, i2 + 1)) / (i2 - i1)))
    w[i2 + 1:i3] = 1.0
    w[i3:i4 + 1] = np.cos(np.pi / 2.0 * (float(i3) - np.arange(i3, i4 + 1)) / (i4 - i3))
    if i1 == i2:
        w[i1] = 0.0
    if i3 == i4:
        w[i3] = 0.0
    return w


def frequency_taper(f, corners):
    """Return the pre-filter (f1, f2, f3, f4) Hz: 0 outside, 1 on [f2, f3], cosine flanks."""
    f1, f2, f3, f4 = corners
    f = np.asarray(f, dtype=float)
    w = np.zeros_like(f)
    a = (f1 <= f) & (f <= f2)
    w[a] = 0.5 * (1.0 - np.cos(np.pi * (f[a] - f1) / (f2 - f1)))
    w[(f2 < f) & (f < f3)] = 1.0
    c = (f3 <= f) & (f <= f4)
    w[c] = 0.5 * (1.0 + np.cos(np.pi * (f[c] - f3) / (f4 - f3)))
    return w


def remove_response(data, fs, response, pre_filt=None, water_level=60.0, zero_mean=True,
                    taper=True, taper_fraction=0.05):
    """Return the input (m/s for a velocity sensor) of recorded ``data`` (counts).

    The deconvolution of ObsPy's ``Trace.remove_response(output="VEL")``: demean, cosine
    taper of ``taper_fraction`` (:func:`cosine_taper`), real FFT of :func:`_nfft` points,
    the pre-filter ``pre_filt`` (f1, f2, f3, f4) Hz (:func:`frequency_taper`) or none,
    division by the response (:meth:`Response.response`, counts per m/s) with its
    magnitude raised to ``water_level`` dB below its maximum (None: no water level, the
    0 Hz bin set to 0), inverse FFT, the first n samples.

    Parameters
    ----------
    data : (n,) or (n, k) counts, along axis 0
    fs : float, Hz
        Sample rate of ``data``.
    response : Response
    """
    x = np.array(data, dtype=float)
    one = x.ndim == 1
    if one:
        x = x[:, None]
    n = x.shape[0]
    if n < 2:
        raise ValueError(f"remove_response: {n} samples, need at least 2")
    if zero_mean:
        x = x - x.mean(axis=0)
    if taper:
        x = x * cosine_taper(n, taper_fraction)[:, None]
    nfft = _nfft(n)
    spec = np.fft.rfft(x, n=nfft, axis=0)
    f = np.fft.rfftfreq(nfft, 1.0 / fs)
    h = np.asarray(response.response(f), dtype=complex)
    if pre_filt is not None:
        spec = spec * frequency_taper(f, pre_filt)[:, None]
    inv = np.zeros_like(h)
    if water_level is None:
        inv[1:] = 1.0 / h[1:]
    else:
        mag = np.abs(h)
        swamp = mag.max() * 10.0 ** (-water_level / 20.0)
        low = (mag < swamp) & (mag > 0.0)
        h = h.copy()
        h[low] *= swamp / mag[low]
        nz = np.abs(h) > 0.0
        inv[nz] = 1.0 / h[nz]
    spec = spec * inv[:, None]
    spec[-1] = np.abs(spec[-1]) + 0.0j
    out = np.fft.irfft(spec, n=nfft, axis=0)[:n]
    return out[:, 0] if one else out
