"""Vertical track unevenness (rail roughness) from a one-third octave wavelength spectrum.

The profile is a sum of sine waves with random phases (§2 and §4.4 of Triepaischajonsak &
Thompson 2015). Within every one-third octave wavelength band the sines share the band's mean
square equally, so the profile reproduces the band level exactly when analysed over its own
length (see :meth:`Unevenness.profile`).

Sign convention
---------------
``r(x) > 0`` is a **bump**: the running surface stands higher than its mean line by ``r``. With
the project's downward-positive displacements the wheel/rail contact compression is
``delta = z_wheel - u_rail + r`` (a bump pushes the wheel up relative to the rail, i.e. it
compresses the contact), see :mod:`railvib_ros.track.model`.

Default spectrum
----------------
The paper's measured spectrum (its Fig. 8, a "relatively smooth" site) survives only as a plot.
:meth:`Unevenness.default` (``spectrum="paper"``) ships a **stated stand-in**, not the paper's
data: ``L(lambda) = 4 + 20 lg(lambda / 0.1 m)`` dB re 1 um for one-third octave band centres
from 0.1 m to 31.5 m (26 bands). At ``lambda = 0.63 m`` (the sleeper-passing wavelength at
25 m/s with 0.6 m spacing: 25 / 0.6 = 41.7 Hz, in the 40 Hz band) the level is **20.0 dB re
1 um**; at 31.5 m it is 54 dB. Over 0.1-0.4 m it lies about 1 dB below the ISO 3095:2013
rail-roughness limit (:data:`ISO_3095_LIMIT`: 4.9 dB at 0.1 m, 17.1 dB at 0.4 m; stand-in 4.0
and 16.0 dB) with the limit's slope (20.3 dB/decade there), as the paper says its rails were
smoother than that limit. The paper's finding that unevenness dominates the sleeper-passing
effect in the ground response (Table 4, 14-29 dB) depends on the level at 0.63 m: each dB less
unevenness there takes one dB off that margin.

Named spectra (:meth:`Unevenness.named`, config ``unevenness.spectrum``)
-----------------------------------------------------------------------
* ``"paper"``: the default above.
* ``"iso3095"``: the ISO 3095:2013 limit table (0.04-0.4 m, :data:`ISO_3095_LIMIT`),
  **extended above 0.4 m** by the same 20 dB/decade slope from its 0.4 m value,
  ``17.1 + 20 lg(lambda / 0.4 m)``, on the one-third octave centres up to 31.5 m. Why extend:
  the limit is a rolling-noise specification and stops at 0.4 m, but ground vibration up to
  the sleeper-passing band is excited by longer wavelengths (at 25 m/s the 1-80 Hz bands are
  25-0.31 m); stopping at 0.4 m would remove every rough-track band below v / 0.45 m (56 Hz at
  25 m/s), the sleeper-passing band included, which is no "limit" track at all. The slope is
  the limit's own over its longest decade (0.04-0.4 m: 20.3 dB/decade) and that of the paper's
  stand-in, so the extension is the limit spectrum's shape continued, ~1 dB above ``"paper"``.
* ``"user"``: a table of (wavelength, level) given by the user.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["Unevenness", "ISO_3095_LIMIT", "DEFAULT_WAVELENGTHS", "SPECTRA", "default_levels",
           "iso3095_levels"]

#: ISO 3095:2013 rail-roughness limit, (wavelength m, level dB re 1 um), from physics.md §2.
ISO_3095_LIMIT = (
    (0.4, 17.1), (0.315, 15.0), (0.25, 13.0), (0.2, 11.0), (0.16, 9.0), (0.125, 7.0),
    (0.1, 4.9), (0.08, 2.9), (0.063, 0.9), (0.05, -1.1), (0.04, -3.2),
)

#: Exact base-10 one-third octave wavelength band centres 0.1 m ... 31.5 m (m).
DEFAULT_WAVELENGTHS = 0.1 * 10.0 ** (np.arange(26) / 10.0)

_REF = 1e-6  # m, level reference 1 um
_HALF_BAND = 10.0 ** (1.0 / 20.0)  # ratio band centre / lower edge, base-10 one-third octave


#: Named spectra of :meth:`Unevenness.named` (``"user"``: the caller's table).
SPECTRA = ("paper", "iso3095", "user")

_ISO_SLOPE = 20.0  # dB/decade, extension of the ISO 3095 limit above 0.4 m (module docstring)


def iso3095_levels(wavelengths_m):
    """ISO 3095:2013 limit levels, dB re 1 um; above 0.4 m extended at 20 dB/decade.

    At the table's nominal wavelengths (0.04-0.4 m, :data:`ISO_3095_LIMIT`) the printed
    values, matched to the nearest base-10 one-third octave centre; above 0.4 m
    ``17.1 + 20 lg(lambda / 0.398 m)`` (from the exact centre of the 0.4 m band; see the
    module docstring for why).

    Parameters
    ----------
    wavelengths_m : array_like, m
        Band centres, each a table wavelength (within 3 %) or > 0.4 m.

    Returns
    -------
    ndarray, dB re 1 um
    """
    lam = np.asarray(wavelengths_m, dtype=float)
    tab_lam = np.array([w for w, _ in ISO_3095_LIMIT])
    tab_lev = np.array([v for _, v in ISO_3095_LIMIT])
    out = np.empty(lam.shape)
    for i, w in np.ndenumerate(lam):
        j = int(np.argmin(np.abs(np.log(tab_lam / w))))
        if abs(tab_lam[j] / w - 1.0) <= 0.03:
            out[i] = tab_lev[j]
        elif w > 0.4:
            out[i] = 17.1 + _ISO_SLOPE * np.log10(w / 10.0 ** -0.4)  # from the 0.4 m centre
        else:
            raise ValueError(f"wavelength {w} m is not a band of the ISO 3095 limit table "
                             "(0.04-0.4 m) nor above 0.4 m")
    return out


def default_levels(wavelengths_m):
    """Stand-in band levels ``4 + 20 lg(lambda / 0.1 m)``, dB re 1 um ("paper" spectrum).

    Parameters
    ----------
    wavelengths_m : array_like, m
        Band centre wavelengths.

    Returns
    -------
    ndarray, dB re 1 um
    """
    return 4.0 + 20.0 * np.log10(np.asarray(wavelengths_m, dtype=float) / 0.1)


def _snap_to_band_centres(wavelengths):
    """Exact base-10 one-third octave centres nearest to (nominal) ``wavelengths``, m."""
    index = np.round(10.0 * np.log10(wavelengths))
    exact = 10.0 ** (index / 10.0)
    return exact, index


@dataclass(frozen=True)
class Unevenness:
    """One-third octave wavelength spectrum of the vertical running-surface profile.

    Parameters
    ----------
    wavelengths_m : (n_b,) array_like, m
        Band centre wavelengths. Nominal values (0.63, 0.315, ...) are accepted and snapped to
        the exact base-10 centres ``10**(k/10)`` m; each must lie within 3 % of one, and no two
        may name the same band.
    levels_db_re_1um : (n_b,) array_like, dB re 1 um
        Band levels ``20 lg(r_rms / 1 um)`` of the profile in each band.
    seed : int or None
        Seed of the ``numpy.random.Generator`` that draws the phases (and which grid
        wavenumbers carry the band's power when a band holds more than
        ``max_sines_per_band``). Same seed, same profile.
    max_sines_per_band : int
        Upper limit on the number of sines per band (>= 1).

    Examples
    --------
    A profile over its own length holds exactly the mean square of the spectrum (Parseval):

    >>> import numpy as np
    >>> from railvib_ros.track import Unevenness
    >>> rough = Unevenness.default(seed=1)        # 4 + 20 lg(lambda / 0.1 m) dB re 1 um
    >>> x, r = rough.profile(100.0)               # every 5 mm
    >>> total = np.sqrt(np.sum(rough.rms_m() ** 2))
    >>> print(f"{np.sqrt(np.mean(r ** 2)) * 1e3:.4f} mm rms; spectrum {total * 1e3:.4f} mm")
    0.8250 mm rms; spectrum 0.8250 mm
    """

    wavelengths_m: tuple = field(default_factory=lambda: tuple(DEFAULT_WAVELENGTHS))
    levels_db_re_1um: tuple = field(
        default_factory=lambda: tuple(default_levels(DEFAULT_WAVELENGTHS)))
    seed: int | None = 1
    max_sines_per_band: int = 64

    def __post_init__(self):
        lam = np.asarray(self.wavelengths_m, dtype=float).ravel()
        lev = np.asarray(self.levels_db_re_1um, dtype=float).ravel()
        if lam.size == 0 or lam.size != lev.size:
            raise ValueError(
                f"wavelengths_m ({lam.size} values) and levels_db_re_1um ({lev.size} values) "
                "must be non-empty and of equal length")
        if not np.all(np.isfinite(lam)) or np.any(lam <= 0.0):
            raise ValueError(f"wavelengths_m = {lam.tolist()} m must all be finite and > 0")
        if not np.all(np.isfinite(lev)):
            raise ValueError(f"levels_db_re_1um = {lev.tolist()} dB must all be finite")
        exact, index = _snap_to_band_centres(lam)
        bad = np.abs(lam / exact - 1.0) > 0.03
        if np.any(bad):
            raise ValueError(
                f"wavelengths_m = {lam[bad].tolist()} m are not within 3 % of a base-10 "
                "one-third octave band centre 10**(k/10) m")
        if np.unique(index).size != index.size:
            raise ValueError(f"wavelengths_m = {lam.tolist()} m name the same band twice")
        if int(self.max_sines_per_band) < 1:
            raise ValueError(
                f"max_sines_per_band = {self.max_sines_per_band} must be >= 1")
        order = np.argsort(exact)
        object.__setattr__(self, "wavelengths_m", tuple(exact[order].tolist()))
        object.__setattr__(self, "levels_db_re_1um", tuple(lev[order].tolist()))

    @classmethod
    def default(cls, seed=1):
        """Documented stand-in spectrum ``4 + 20 lg(lambda / 0.1 m)`` dB, 0.1-31.5 m.

        Parameters
        ----------
        seed : int or None
            RNG seed.
        """
        return cls(tuple(DEFAULT_WAVELENGTHS), tuple(default_levels(DEFAULT_WAVELENGTHS)),
                   seed=seed)

    @classmethod
    def named(cls, spectrum, seed=1, wavelengths_m=(), levels_db_re_1um=()):
        """Spectrum by name: ``"paper"`` (:meth:`default`), ``"iso3095"`` or ``"user"``.

        Parameters
        ----------
        spectrum : {"paper", "iso3095", "user"}
            See the module docstring; ``"iso3095"`` covers the limit table's 0.04-0.4 m and
            its 20 dB/decade extension on the one-third octave centres up to 31.5 m.
        seed : int or None
        wavelengths_m, levels_db_re_1um : array_like
            The table of ``"user"`` (required then, refused otherwise).
        """
        if spectrum not in SPECTRA:
            raise ValueError(f"spectrum = {spectrum!r} must be one of {', '.join(SPECTRA)}")
        given = len(wavelengths_m) > 0 or len(levels_db_re_1um) > 0
        if (spectrum == "user") != given:
            raise ValueError(f"spectrum = {spectrum!r}: a (wavelength, level) table is "
                             + ("required" if spectrum == "user" else "only for 'user'"))
        if spectrum == "user":
            return cls(tuple(wavelengths_m), tuple(levels_db_re_1um), seed=seed)
        if spectrum == "paper":
            return cls.default(seed)
        iso = np.array([w for w, _ in ISO_3095_LIMIT])
        longer = 10.0 ** (np.arange(-3, 16) / 10.0)  # 0.5 ... 31.6 m, exact centres
        lam = np.concatenate([iso, longer])
        return cls(tuple(lam), tuple(iso3095_levels(lam)), seed=seed)

    @property
    def band_edges_m(self):
        """(n_b, 2) lower and upper wavelength of each band, m (base-10 one-third octave)."""
        lam = np.asarray(self.wavelengths_m)
        return np.stack([lam / _HALF_BAND, lam * _HALF_BAND], axis=1)

    def rms_m(self):
        """(n_b,) rms profile amplitude in each band, m."""
        return _REF * 10.0 ** (np.asarray(self.levels_db_re_1um) / 20.0)

    def profile(self, length_m, dx=0.005):
        """Random-phase profile sampled every ``dx`` over at least ``length_m``.

        The sines sit on the wavenumber grid ``m / (n dx)`` of the returned record (``n``
        samples), strictly inside their band, so the DFT of the record over its own length puts
        exactly the band's mean square into the band (no leakage), and the profile does not
        repeat within the record. A band too narrow to hold a grid wavenumber (record shorter
        than about 4.4 band-centre wavelengths) gets one sine at its centre wavenumber, which is
        then reproduced only approximately (leakage).

        Parameters
        ----------
        length_m : float, m
            Length to cover (> 0); the record is ``n = ceil(length_m / dx) + 1`` samples.
        dx : float, m
            Spatial sampling step (> 0); must be < 1/4 of the shortest band's lower edge
            wavelength so every band is sampled well above Nyquist.

        Returns
        -------
        x : (n,) m
            Positions ``0, dx, 2 dx, ...``.
        r : (n,) m
            Profile height, positive = bump (see the module docstring).
        """
        if not (np.isfinite(length_m) and length_m > 0.0):
            raise ValueError(f"length_m = {length_m} m must be finite and > 0")
        lam_min = min(self.wavelengths_m) / _HALF_BAND
        if not (np.isfinite(dx) and 0.0 < dx <= lam_min / 4.0):
            raise ValueError(
                f"dx = {dx} m must be in (0, {lam_min / 4.0:.4g}] m (1/4 of the shortest band "
                "edge wavelength)")
        n = int(np.ceil(length_m / dx)) + 1
        n_fft = n  # the record itself is the period of the grid sines
        rec_len = n_fft * dx
        rng = np.random.default_rng(self.seed)
        spec = np.zeros(n_fft // 2 + 1, dtype=complex)
        r = np.zeros(n_fft)
        x = np.arange(n) * dx
        off_grid = []
        for lam_c, rms in zip(self.wavelengths_m, self.rms_m()):
            k_lo = 1.0 / (lam_c * _HALF_BAND)  # cycles/m, band edges
            k_hi = _HALF_BAND / lam_c
            m_lo = int(np.floor(k_lo * rec_len)) + 1  # strictly inside the band
            m_hi = int(np.ceil(k_hi * rec_len)) - 1
            m = np.arange(m_lo, m_hi + 1)
            m = m[(m > 0) & (m < n_fft / 2.0)]
            phases = None
            if m.size == 0:
                off_grid.append((1.0 / lam_c, rms))
                continue
            if m.size > self.max_sines_per_band:
                m = np.sort(rng.choice(m, self.max_sines_per_band, replace=False))
            phases = rng.uniform(0.0, 2.0 * np.pi, m.size)
            amp = rms * np.sqrt(2.0 / m.size)  # n sines of amplitude A carry n A^2 / 2
            # irfft of spec gives sum of amp cos(2 pi m x / L + phase) when spec = amp n/2 e^{i ph}
            spec[m] = 0.5 * amp * n_fft * np.exp(1j * phases)
        r += np.fft.irfft(spec, n_fft)
        for k, rms in off_grid:
            phase = rng.uniform(0.0, 2.0 * np.pi)
            r += rms * np.sqrt(2.0) * np.cos(2.0 * np.pi * k * x + phase)
        return x, r
