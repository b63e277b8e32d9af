"""One-third octave bands (IEC 61260-1, base 10) and band levels of velocity spectra.

Every band level in railvib_ros passes through :func:`band_levels`: the spectral path of
the hybrid model (S_vv from the force spectra, :mod:`railvib_ros.chain.coupling`) and the
record path of the analyser (:func:`record_band_levels`, a periodogram of a velocity
record) are thin specialisations of it.

Conventions
-----------
* Exact mid-band frequencies f_m = 1000·10^(x/10) Hz (x integer), band edges
  f_m·10^(±1/20); labelled with the nominal (R10-rounded) values of IEC 61260-1.
* PSDs are one-sided, (m/s)²/Hz, scaled so that Σ_k S(f_k)·Δf is the mean square over
  the record (Parseval); bins are taken as covering [f_k − Δf/2, f_k + Δf/2] and are
  shared between adjacent bands in proportion to their overlap, so band energies add up
  to the total exactly.
* A band mean square is the energy in the band over the record divided by the
  *averaging time* (the paper: the passage time of the vehicle, train length / speed),
  not by the record length: ``ms = Σ S Δf · record_time / averaging_time``.
* Levels L = 10·lg(ms / v0²) dB re v0 = 1e-9 m/s.
"""

from dataclasses import dataclass

import numpy as np

__all__ = ["V_REF", "NOMINAL_R10", "Bands", "BandLevels", "third_octave_bands",
           "band_weights", "band_mean_squares", "band_levels", "record_band_levels"]

V_REF = 1e-9
"""Reference velocity of all levels, m/s."""

NOMINAL_R10 = (1.0, 1.25, 1.6, 2.0, 2.5, 3.15, 4.0, 5.0, 6.3, 8.0)
"""IEC 61260-1 nominal mid-band values of one decade (one-third octave bands)."""


@dataclass(frozen=True)
class Bands:
    """A set of contiguous one-third octave bands (IEC 61260-1, base 10).

    Attributes
    ----------
    index : (n_b,) int
        Band number x in f_m = 1000·10^(x/10) Hz (x = 0 is the 1 kHz band).
    """

    index: np.ndarray

    @property
    def exact(self):
        """(n_b,) Hz, exact mid-band frequencies 1000·10^(x/10)."""
        return 1000.0 * 10.0 ** (self.index / 10.0)

    @property
    def lower(self):
        """(n_b,) Hz, lower band edges f_m·10^(-1/20)."""
        return self.exact * 10.0 ** (-1.0 / 20.0)

    @property
    def upper(self):
        """(n_b,) Hz, upper band edges f_m·10^(+1/20)."""
        return self.exact * 10.0 ** (1.0 / 20.0)

    @property
    def nominal(self):
        """(n_b,) Hz, nominal mid-band labels (1, 1.25, 1.6, ... 8 per decade)."""
        decade, step = np.divmod(self.index, 10)
        return np.array(NOMINAL_R10)[step] * 10.0 ** (decade + 3.0)

    def __len__(self):
        """Return the number of bands."""
        return len(self.index)

    def band_of(self, f):
        """Return the position in this set of the band containing frequency ``f`` (Hz).

        Raises
        ------
        ValueError
            If ``f`` is outside the set.
        """
        x = int(np.floor(10.0 * np.log10(f / 1000.0) + 0.5))
        pos = x - int(self.index[0])
        if not 0 <= pos < len(self.index):
            raise ValueError(f"f = {f} Hz is outside the bands "
                             f"[{self.lower[0]:.4g}, {self.upper[-1]:.4g}) Hz")
        return pos


def third_octave_bands(f_min=1.0, f_max=250.0):
    """Return the one-third octave bands whose nominal mid-band lies in [f_min, f_max].

    Parameters
    ----------
    f_min, f_max : float
        Hz, nominal mid-band frequencies of the first and last band (0 < f_min <= f_max).

    Returns
    -------
    Bands
        ``.nominal``, ``.exact``, ``.lower``, ``.upper`` (n_b,) Hz.
    """
    if not 0.0 < f_min <= f_max:
        raise ValueError(f"need 0 < f_min <= f_max, got f_min = {f_min} Hz, "
                         f"f_max = {f_max} Hz")
    x0 = int(np.round(10.0 * np.log10(f_min / 1000.0)))
    x1 = int(np.round(10.0 * np.log10(f_max / 1000.0)))
    return Bands(np.arange(x0, x1 + 1))


def band_weights(freqs, bands):
    """Return the fraction of each frequency bin that falls inside each band.

    Parameters
    ----------
    freqs : (n_f,) Hz
        Uniform grid k·Δf (k = k0, k0+1, ...), e.g. ``np.fft.rfftfreq``.
    bands : Bands

    Returns
    -------
    W : (n_b, n_f) float in [0, 1]
        Overlap of bin k, taken as [f_k − Δf/2, f_k + Δf/2], with band b, divided by Δf.
    """
    freqs = np.asarray(freqs, dtype=float)
    if freqs.ndim != 1 or freqs.size < 2:
        raise ValueError(f"freqs must be a 1-D grid of at least 2 bins, got shape "
                         f"{freqs.shape}")
    df = freqs[1] - freqs[0]
    if not df > 0 or not np.allclose(np.diff(freqs), df, rtol=1e-9, atol=0):
        raise ValueError("freqs must be uniform and increasing")
    lo = freqs - 0.5 * df
    hi = freqs + 0.5 * df
    ov = (np.minimum(hi[None, :], bands.upper[:, None])
          - np.maximum(lo[None, :], bands.lower[:, None]))
    return np.clip(ov, 0.0, None) / df


def band_mean_squares(freqs, psd, bands, averaging_time, record_time):
    """Return band mean squares from a one-sided PSD.

    Parameters
    ----------
    freqs : (n_f,) Hz
        Uniform frequency grid of ``psd``.
    psd : (n_f, ...) (m/s)²/Hz
        One-sided PSD, Σ psd·Δf = mean square over the record.
    bands : Bands
    averaging_time : float
        s, time the band energy is averaged over (passage time of the vehicle).
    record_time : float
        s, length of the record the PSD was computed from.

    Returns
    -------
    (n_b, ...) (m/s)²
        Band energy over the record divided by ``averaging_time``.
    """
    if not averaging_time > 0 or not record_time > 0:
        raise ValueError(f"averaging_time = {averaging_time} s and record_time = "
                         f"{record_time} s must be > 0")
    psd = np.asarray(psd)
    if psd.shape[0] != len(freqs):
        raise ValueError(f"psd has {psd.shape[0]} bins along axis 0, freqs has {len(freqs)}")
    w = band_weights(freqs, bands)
    df = freqs[1] - freqs[0]
    ms = np.tensordot(w, psd, axes=(1, 0)) * df
    return ms * (record_time / averaging_time)


def band_levels(freqs, psd, bands, averaging_time, record_time):
    """Return one-third octave band levels in dB re 1e-9 m/s from a one-sided PSD.

    Parameters
    ----------
    freqs : (n_f,) Hz
        Uniform frequency grid of ``psd``.
    psd : (n_f, ...) (m/s)²/Hz
        One-sided PSD (Σ psd·Δf = mean square over the record).
    bands : Bands
    averaging_time : float
        s, averaging time of the band mean squares (the paper: passage time).
    record_time : float
        s, record length the PSD refers to.

    Returns
    -------
    (n_b, ...) dB re 1e-9 m/s
        10·lg(ms / v0²); −inf where a band holds no energy.
    """
    ms = band_mean_squares(freqs, psd, bands, averaging_time, record_time)
    with np.errstate(divide="ignore"):
        return 10.0 * np.log10(ms / V_REF ** 2)


@dataclass(frozen=True)
class BandLevels:
    """One-third octave band levels with the metadata that defines them.

    Attributes
    ----------
    bands : Bands
    levels : (n_b, n_rec) dB re 1e-9 m/s
    averaging_time : float
        s, the band mean squares are band energy / averaging_time.
    record_time : float
        s, length of the analysed velocity record whose band energy the levels hold: on the
        spectral path the response to the (windowed) forces, force record plus the ground's
        response length (:func:`railvib_ros.chain.hybrid.spectral_length` samples), the same
        record the analyser receives on ``geophones/analysis`` (``OctaveBands.record_time``);
        on the record path the record given. Not the force record (``ForceRecord.record_time``).
    window : str
        "rectangular", "hann" or "tukey": window applied (to the forces for the
        spectral path, to the velocity for the record path).
    flat_fraction : float
        Flat fraction of the Tukey window (0 for the others).
    windowed : str
        What the window was applied to: "forces" or "velocity".
    """

    bands: Bands
    levels: np.ndarray
    averaging_time: float
    record_time: float
    window: str
    flat_fraction: float
    windowed: str
    reference_velocity: float = V_REF

    @property
    def nominal(self):
        """(n_b,) Hz, nominal band centres."""
        return self.bands.nominal

    def level_at(self, f):
        """Return the levels (n_rec,) dB of the band containing frequency ``f`` (Hz)."""
        return self.levels[self.bands.band_of(f)]


def record_band_levels(v, fs, bands, averaging_time, window="tukey", flat_fraction=0.6):
    """Return band levels of a velocity record (what the analyser node does).

    The record is windowed, transformed and reduced to a one-sided PSD by
    :func:`railvib_ros.chain.coupling.record_psd`, then passed to :func:`band_levels`, the same
    core as the spectral path. No window-power correction is applied (the paper's
    choice: the passage is a transient, not a stationary signal).

    Parameters
    ----------
    v : (n_t,) or (n_t, n_rec) m/s
        Velocity record sampled at ``fs``.
    fs : float
        Hz, sample rate.
    bands : Bands
    averaging_time : float
        s, averaging time (passage time of the vehicle).
    window : {"rectangular", "hann", "tukey"}
    flat_fraction : float
        Flat fraction of the Tukey window, in [0, 1].

    Returns
    -------
    BandLevels
        ``levels`` (n_b, n_rec) dB re 1e-9 m/s (n_rec = 1 for a 1-D record).
    """
    from railvib_ros.chain.coupling import record_psd

    v = np.asarray(v, dtype=float)
    if v.ndim == 1:
        v = v[:, None]
    freqs, s = record_psd(v, fs, window=window, flat_fraction=flat_fraction)
    t_rec = v.shape[0] / fs
    lv = band_levels(freqs, s, bands, averaging_time, t_rec)
    return BandLevels(bands, lv, float(averaging_time), t_rec, window,
                      float(flat_fraction) if window == "tukey" else 0.0, "velocity")
