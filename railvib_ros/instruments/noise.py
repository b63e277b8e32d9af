"""Background noise: the site's ground motion and the sensors' self-noise, seeded.

Site spectra (:data:`SITE_NOISE`, dB re 1e-9 m/s per one-third octave) become a one-sided
PSD (:func:`site_noise_psd`); :func:`noise_from_psd` synthesises a record of a PSD, and
:class:`NoiseSource` an endless stationary stream any segment of which is a pure function
of its seed and position (a stream cut into blocks gives the samples of one long call).
"""

from __future__ import annotations

import numpy as np

from railvib_ros.io.cache import Memo

__all__ = ["SITE_NOISE", "site_noise_psd", "noise_from_psd", "NOISE_FRAME", "NoiseSource"]


#: Site background ground-velocity spectra, dB re 1e-9 m/s per one-third octave band, at
#: nominal band centres 1 ... 500 Hz (interpolated linearly in level against lg f between
#: them, constant beyond). Engineering defaults, bracketed by Peterson's (1993) new low and
#: high noise models converted to these units (NLNM ≈ −20 dB and NHNM ≈ +56 dB in the 10 Hz
#: band): ``quiet_rural`` ~ 25 dB below 10 Hz falling to ~10 dB at 500 Hz (far from roads and
#: industry); ``busy_urban`` ~ 55 dB at 2-30 Hz (traffic, machinery) falling to 35 dB.
SITE_NOISE = {
    "quiet_rural": ((1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0, 200.0, 500.0),
                    (28.0, 27.0, 25.0, 23.0, 20.0, 17.0, 15.0, 12.0, 10.0)),
    "busy_urban": ((1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0, 200.0, 500.0),
                   (50.0, 55.0, 56.0, 56.0, 55.0, 50.0, 45.0, 40.0, 35.0)),
}


def site_noise_psd(f, site):
    """Return the one-sided ground-velocity PSD (m/s)²/Hz of a site at ``f`` Hz.

    ``site`` is a name of :data:`SITE_NOISE`, ``"none"`` (zeros) or a pair
    (band centres Hz, levels dB re 1e-9 m/s per one-third octave). A band level L at centre
    f_m is spread evenly over the band's width (10^{1/20} − 10^{−1/20})·f_m ≈ 0.2316·f_m.
    """
    f = np.asarray(f, dtype=float)
    if isinstance(site, str):
        if site == "none":
            return np.zeros(f.shape)
        if site not in SITE_NOISE:
            raise ValueError(f"site noise = {site!r} is unknown; valid: none, "
                             f"{', '.join(sorted(SITE_NOISE))}")
        site = SITE_NOISE[site]
    fc, lv = (np.asarray(a, dtype=float) for a in site)
    lg = np.log10(np.maximum(f, 1e-9))
    level = np.interp(lg, np.log10(fc), lv)
    width = (10 ** 0.05 - 10 ** -0.05) * np.maximum(f, 1e-9)
    psd = 10 ** (level / 10.0) * 1e-18 / width
    return np.where(f > 0, psd, 0.0)


def noise_from_psd(psd, n, fs, rng):
    """Return ``n`` samples at ``fs`` Hz of Gaussian noise with one-sided PSD ``psd(f)``.

    Random-phase synthesis on the DFT grid k·fs/n: X_k = √(S(f_k)·fs·n/4)·(g₁ + i g₂) with
    g standard normal, x = irfft(X), so that E[mean(x²)] = Σ_k S(f_k)·fs/n (Parseval with
    numpy's scaling). The record is periodic in n (its ends join smoothly).

    Parameters
    ----------
    psd : callable f (Hz) -> (m/s)²/Hz (or V²/Hz)
    n : int
    fs : float, Hz
    rng : numpy.random.Generator
    """
    n = int(n)
    f = np.fft.rfftfreq(n, 1.0 / fs)
    s = np.asarray(psd(f), dtype=float)
    s[0] = 0.0
    if n % 2 == 0:
        s[-1] = 0.0  # the Nyquist bin is real; drop it rather than halve it
    amp = np.sqrt(s * fs * n / 4.0)
    x = amp * (rng.standard_normal(f.size) + 1j * rng.standard_normal(f.size))
    return np.fft.irfft(x, n)


NOISE_FRAME = 32768
"""Frame length of :class:`NoiseSource`, samples (32.8 s at 1 kHz)."""


class NoiseSource:
    """Stationary Gaussian noise of a given PSD, any segment of it on demand.

    The noise is a sum of overlapping frames (hop ``frame``/2), frame k covering samples
    [k·hop, k·hop + frame), each :func:`noise_from_psd` of length ``frame`` seeded by
    ``key + [k + 1]`` and weighted by w[i] = sin(π(i + ½)/frame): two independent frames
    overlap everywhere with w₁² + w₂² = 1, so the variance is constant and the PSD is the
    given one smoothed over ~fs/frame. Any segment is a pure function of (key, start, n):
    a stream cut into blocks gives the samples of one long call bit for bit.

    Parameters
    ----------
    psd : callable f (Hz) -> one-sided PSD
    fs : float, Hz
    key : sequence of int
        Seed prefix (e.g. ``[site.seed, channel, 0]``).
    frame : int
        Even frame length, samples.
    """

    def __init__(self, psd, fs, key, frame=NOISE_FRAME):
        """Evaluate the PSD once on the frame's DFT grid."""
        self.fs, self.key, self.frame = float(fs), [int(k) for k in key], int(frame)
        self.hop = self.frame // 2
        f = np.fft.rfftfreq(self.frame, 1.0 / self.fs)
        s = np.asarray(psd(f), dtype=float)
        self._psd = lambda _f: s
        self._w = np.sin(np.pi * (np.arange(self.frame) + 0.5) / self.frame)
        # consecutive segments share their boundary frames (half-overlapping): 5 kept
        self._frames = Memo(5, "windowed noise frames")

    def _frame(self, k):
        def compute():
            x = noise_from_psd(self._psd, self.frame, self.fs,
                               np.random.default_rng(self.key + [k + 1]))
            return self._w * x
        return self._frames.get(k, compute)

    def warm(self, sample):
        """Make the frames sample ``sample`` needs (cached); return how many were made.

        The samples do not change; a stream calls it ahead of time, off its latency path,
        so that no block pays for a new frame (2-4 ms per channel every ``hop`` samples).
        """
        made = 0
        k1 = int(sample) // self.hop
        for k in (k1 - 1, k1):
            if k not in self._frames:
                self._frame(k)
                made += 1
        return made

    def segment(self, start, n):
        """Return samples [start, start + n) of the noise (n,)."""
        start, n = int(start), int(n)
        out = np.zeros(n)
        if n <= 0:
            return out
        for k in range(start // self.hop - 1, (start + n - 1) // self.hop + 1):
            a, b = max(start, k * self.hop), min(start + n, k * self.hop + self.frame)
            if a < b:
                out[a - start:b - start] += self._frame(k)[a - k * self.hop:b - k * self.hop]
        return out
