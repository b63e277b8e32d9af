"""The recorder: preamp, anti-alias FIR and decimation, clock error, ADC.

:class:`Digitiser` holds the parameters and gives the channel's :class:`~railvib_ros.
instruments.response.Response` (sensor stage, ADC gain, decimation FIR);
:class:`DigitiserStream` runs it block by block (the same samples as one call on the
whole record): the Kaiser FIR of :func:`decimation_fir`, resampling at the times the
drifting clock reads (cubic Lagrange interpolation), quantisation and clipping.
:class:`Channel` pairs a sensor with its digitiser.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from railvib_ros.util.checks import check_range
from .response import FIRStage, GainStage, Response

__all__ = ["SUPPORTED_RATES", "FIR_PASS", "FIR_STOP", "FIR_ATTENUATION", "decimation_fir",
           "Digitised", "Digitiser", "DigitiserStream", "Channel"]


SUPPORTED_RATES = (250.0, 500.0, 1000.0, 2000.0)
"""Digitiser output rates, Hz."""

FIR_PASS = 0.4
"""Pass band of the decimation FIR, fraction of the output rate: 0 ... 0.4·fs_out."""
FIR_STOP = 0.5
"""Stop band from the output Nyquist frequency 0.5·fs_out."""
FIR_ATTENUATION = 100.0
"""Kaiser design: stop-band rejection ≥ 100 dB, so pass-band ripple ≤ 20·lg(1 + 1e-5) dB."""


def decimation_fir(input_rate, factor):
    """Return the anti-alias FIR (Kaiser window) for decimation by ``factor``.

    Pass band 0 ... FIR_PASS·fs_out with ripple ≤ 1e-4 dB, stop band ≥ FIR_STOP·fs_out with
    ≥ FIR_ATTENUATION dB rejection (fs_out = input_rate/factor). Odd length 2·factor·m + 1
    so the group delay (m·factor input samples) is a whole number of output samples. Σ h = 1.
    """
    from scipy import signal
    fs_out = input_rate / factor
    width = (FIR_STOP - FIR_PASS) * fs_out
    n, beta = signal.kaiserord(FIR_ATTENUATION, width / (0.5 * input_rate))
    m = int(math.ceil((n - 1) / (2.0 * factor)))
    numtaps = 2 * factor * m + 1
    h = signal.firwin(numtaps, 0.5 * (FIR_PASS + FIR_STOP) * fs_out, window=("kaiser", beta),
                      fs=input_rate)
    return h / h.sum()


@dataclass(frozen=True)
class Digitised:
    """Output of :meth:`Digitiser.digitise`.

    Attributes
    ----------
    counts : (n, n_ch) int32
    clipped : (n, n_ch) bool
        The ADC was at (or beyond) full scale: the count is the clipped value.
    fs : float, Hz
        Nominal output rate (the digitiser's own clock).
    true_times : (n,) s
        Model time at which each output sample was taken (clock error included).
    clock_times : (n,) s
        The digitiser clock's reading for each sample (its stamps): t0 + n/fs.
    """

    counts: np.ndarray
    clipped: np.ndarray
    fs: float
    true_times: np.ndarray
    clock_times: np.ndarray


@dataclass(frozen=True)
class Digitiser:
    """Preamp, anti-alias FIR and decimation, clock and ADC of a recorder.

    Parameters
    ----------
    sample_rate : float, Hz
        Output rate, one of :data:`SUPPORTED_RATES`; the model rate must be an integer
        multiple of it (checked by :meth:`check_input_rate`).
    bits : int
        ADC resolution, 8 … 32; counts in [−2^{bits−1}, 2^{bits−1} − 1].
    full_scale : float, V
        ADC input amplitude of the largest count (peak, > 0).
    gain : float
        Preamp gain, V/V (> 0).
    clock_offset : float, s
        Clock reading minus true time at t = 0.
    drift_ppm : float
        Clock rate error: the clock reads t·(1 + drift_ppm·1e-6) + offset.
    jitter : float, s
        RMS of the timestamp noise of each packet (stamps only, not sampling).
    anti_alias : {"fir"}
        The linear-phase Kaiser FIR of :func:`decimation_fir` (delay corrected).
    """

    sample_rate: float = 1000.0
    bits: int = 24
    full_scale: float = 2.5
    gain: float = 1.0
    clock_offset: float = 0.0
    drift_ppm: float = 0.0
    jitter: float = 0.0
    anti_alias: str = "fir"

    def __post_init__(self):
        """Check the parameters (ValueError naming the first one out of range)."""
        if self.sample_rate not in SUPPORTED_RATES:
            raise ValueError(f"sample_rate = {self.sample_rate} Hz must be one of "
                             f"{', '.join('%g' % r for r in SUPPORTED_RATES)} Hz")
        if isinstance(self.bits, bool) or not isinstance(self.bits, (int, np.integer)) \
                or not 8 <= self.bits <= 32:
            raise ValueError(f"bits = {self.bits!r} must be an integer in [8, 32]")
        check_range("full_scale", self.full_scale, 0.0, 1.0e3, "V")
        check_range("gain", self.gain, 0.0, 1.0e6, "V/V")
        check_range("clock_offset", self.clock_offset, -1.0e6, 1.0e6, "s", lo_open=False)
        check_range("drift_ppm", self.drift_ppm, -1.0e4, 1.0e4, "ppm", lo_open=False)
        check_range("jitter", self.jitter, 0.0, 1.0, "s", lo_open=False)
        if self.anti_alias != "fir":
            raise ValueError(f"anti_alias = {self.anti_alias!r} must be 'fir'")

    @property
    def counts_per_volt(self):
        """ADC gain at the preamp input: gain·2^{bits−1}/full_scale, counts per V."""
        return self.gain * 2.0 ** (self.bits - 1) / self.full_scale

    @property
    def max_count(self):
        """Largest count, 2^{bits−1} − 1."""
        return 2 ** (self.bits - 1) - 1

    def check_input_rate(self, input_rate, band_top=None):
        """Return the decimation factor model rate / output rate, or raise ValueError.

        ``band_top`` (Hz, optional): the highest frequency the site must record (the upper
        edge of ``analysis.band_max``); it must lie in the FIR's pass band FIR_PASS·fs_out.
        """
        q = input_rate / self.sample_rate
        if q < 1.0 - 1e-9 or abs(q - round(q)) > 1e-9:
            ok = [r for r in SUPPORTED_RATES if (input_rate / r) % 1 == 0]
            raise ValueError(
                f"sample_rate = {self.sample_rate} Hz: the model rate {input_rate} Hz "
                f"(simulation.sample_rate) must be an integer multiple of it (valid: "
                f"{', '.join('%g' % r for r in ok) or 'none'} Hz)")
        if band_top is not None and band_top > FIR_PASS * self.sample_rate:
            raise ValueError(
                f"sample_rate = {self.sample_rate} Hz: its pass band ends at "
                f"{FIR_PASS * self.sample_rate:g} Hz, below the band to record "
                f"(upper edge {band_top:.1f} Hz); use a rate >= {band_top / FIR_PASS:.0f} Hz")
        return int(round(q))

    def fir(self, input_rate):
        """Return the :class:`FIRStage` for ``input_rate`` (None when no decimation)."""
        q = self.check_input_rate(input_rate)
        if q == 1:
            return None
        h = decimation_fir(input_rate, q)
        return FIRStage(tuple(h.tolist()), float(input_rate), q,
                        (h.size - 1) / 2.0 / input_rate)

    def response(self, sensor, input_rate):
        """Return the channel's :class:`Response`: sensor PZ, ADC gain, decimation FIR."""
        pz = sensor.poles_zeros()
        stages = [pz, GainStage(self.counts_per_volt)]
        fir = self.fir(input_rate)
        if fir is not None:
            stages.append(fir)
        return Response(tuple(stages), pz.normalization_frequency)

    def digitise(self, volts, input_rate, t0=0.0):
        """Low-pass, resample (clock error included), quantise and clip sensor voltages.

        Parameters
        ----------
        volts : (n_in, n_ch) V
            Sensor output at the model rate, sample i at true time t0 + i/input_rate.
        input_rate : float, Hz
        t0 : float, s
            True time of the first input sample.

        Returns
        -------
        Digitised
            Output sample n is taken when the digitiser's clock, which reads
            c(t) = t·(1 + drift) + offset, reads c(t0) + n/fs (the FIR's delay corrected);
            samples whose true time falls outside the input record are not delivered.

        Notes
        -----
        The whole record through one :class:`DigitiserStream`: the live stream, fed block by
        block, gives the same samples bit for bit.
        """
        x = np.asarray(volts, dtype=float)
        if x.ndim == 1:
            x = x[:, None]
        st = DigitiserStream(self, input_rate, x.shape[1], t0)
        parts = [st.process(x), st.finish()]
        return Digitised(*(np.concatenate([getattr(p, k) for p in parts])
                           for k in ("counts", "clipped")), self.sample_rate,
                         *(np.concatenate([getattr(p, k) for p in parts])
                           for k in ("true_times", "clock_times")))

    def quantise(self, y):
        """Return ``(counts, clipped)`` of ADC input volts ``y`` (preamp gain applied)."""
        scaled = y * (2.0 ** (self.bits - 1) / self.full_scale)
        counts = np.rint(scaled)
        lo, hi = -(2 ** (self.bits - 1)), self.max_count
        clipped = (counts >= hi) | (counts <= lo)
        dtype = np.int64 if self.bits > 31 else np.int32
        return np.clip(counts, lo, hi).astype(dtype), clipped

    def packet_stamps(self, clock_times, packet_length, rng):
        """Return the stamp of each packet of ``packet_length`` samples, s.

        The clock time of the packet's first sample plus Gaussian jitter (rms ``jitter``).
        """
        first = np.asarray(clock_times)[::int(packet_length)]
        if self.jitter == 0.0:
            return first.copy()
        return first + self.jitter * rng.standard_normal(first.size)


class DigitiserStream:
    """A :class:`Digitiser` fed block by block: the same samples as one call on the whole.

    State: the FIR's (``scipy.signal.lfilter`` with ``zi``, causal; its output z[j] is the
    zero-phase-aligned y[j − d], d = (n_taps − 1)/2 samples), the recent y for the clock's
    interpolation, and the next output index. Output sample n is emitted as soon as the y it
    needs are known: latency d input samples (+2 with a clock error, for the interpolation).

    Clock error: y is interpolated at the fractional input position p_n of each sample's true
    time by the 4-point cubic Lagrange rule (local, so block-invariant; exact for cubics),
    indices clamped to the record at its two ends. Without clock error p_n = n·q exactly and
    y[n·q] is taken directly.

    Parameters
    ----------
    digitiser : Digitiser
    input_rate : float, Hz
    n_channels : int
    t0 : float, s
        True time of the first input sample.
    """

    def __init__(self, digitiser, input_rate, n_channels, t0=0.0):
        """Set up the FIR and the clock for a record starting at ``t0``."""
        self.dig = digitiser
        self.q = digitiser.check_input_rate(input_rate)
        self.input_rate = float(input_rate)
        self.t0 = float(t0)
        self.drift = digitiser.drift_ppm * 1e-6
        self.exact = self.drift == 0.0 and digitiser.clock_offset == 0.0
        if self.q > 1:
            self.h = decimation_fir(input_rate, self.q)
            self.d = (self.h.size - 1) // 2
            self.zi = np.zeros((self.h.size - 1, n_channels))
        else:
            self.h, self.d, self.zi = None, 0, None
        self.n_in = 0                       # input samples consumed
        self.y = np.zeros((0, n_channels))  # y[self.y0 + k]
        self.y0 = 0
        self.n_next = 0                     # next output sample index
        self.c0 = self.t0 * (1 + self.drift) + digitiser.clock_offset

    def _pos(self, n):
        """Fractional input positions and true times of output samples ``n``."""
        fs = self.dig.sample_rate
        if self.exact:
            return (n * self.q).astype(float), self.t0 + n / fs
        c = self.c0 + n / fs
        true_t = (c - self.dig.clock_offset) / (1 + self.drift)
        return (true_t - self.t0) * self.input_rate, true_t

    def _feed(self, x):
        from scipy import signal
        if self.q > 1:
            z, self.zi = signal.lfilter(self.h, [1.0], x, axis=0, zi=self.zi)
            # z[j] = y[j - d]: the first d outputs precede the record
            skip = max(0, self.d - self.n_in)
            z = z[skip:]
        else:
            z = x
        self.n_in += x.shape[0]
        self.y = np.concatenate([self.y, z]) if self.y.size else z

    def _emit(self, final):
        """Emit the output samples whose inputs are known (all remaining if ``final``)."""
        j_max = self.y0 + self.y.shape[0] - 1   # last known y index
        last = min(j_max, self.n_in - 1) if final else j_max - (0 if self.exact else 2)
        (p0, p1), _ = self._pos(np.array([0, 1]))
        slope = p1 - p0                          # positions are linear in n
        n_hi = max(self.n_next, int(np.floor((last - p0) / slope)) + 2)
        n = np.arange(self.n_next, n_hi)
        p, true_t = self._pos(n)
        ok = np.floor(p) <= last if not self.exact else p <= last
        k = ok.size if ok.all() else int(np.argmin(ok))
        n, p, true_t = n[:k], p[:k], true_t[:k]
        self.n_next += n.size
        ahead = p >= 0                            # before the record: never delivered
        p, true_t = p[ahead], true_t[ahead]
        if self.exact:
            out = self.y[p.astype(np.int64) - self.y0]
        else:
            i = np.floor(p).astype(np.int64)
            t = (p - i)[:, None]
            lo = self.y0
            taps = [self.y[np.clip(i + m, lo, j_max) - lo] for m in (-1, 0, 1, 2)]
            w = (-t * (t - 1) * (t - 2) / 6, (t + 1) * (t - 1) * (t - 2) / 2,
                 -(t + 1) * t * (t - 2) / 2, (t + 1) * t * (t - 1) / 6)
            out = w[0] * taps[0] + w[1] * taps[1] + w[2] * taps[2] + w[3] * taps[3]
        counts, clipped = self.dig.quantise(out * self.dig.gain)
        clock_t = true_t * (1 + self.drift) + self.dig.clock_offset
        # keep the y still needed: from one before the next sample's position
        (nxt,), _ = self._pos(np.array([self.n_next]))
        keep_from = min(max(self.y0, int(np.floor(nxt)) - 1), j_max + 1)
        self.y = self.y[keep_from - self.y0:]
        self.y0 = keep_from
        return Digitised(counts, clipped, self.dig.sample_rate, true_t, clock_t)

    def process(self, volts):
        """Feed ``volts`` (n, n_ch) V; return the :class:`Digitised` samples now complete."""
        self._feed(np.asarray(volts, dtype=float))
        return self._emit(False)

    def finish(self):
        """Flush the FIR (zeros after the record) and return the remaining samples."""
        if self.q > 1:
            pad = self.d
            from scipy import signal
            z, self.zi = signal.lfilter(self.h, [1.0], np.zeros((pad, self.zi.shape[1])),
                                        axis=0, zi=self.zi)
            skip = max(0, self.d - self.n_in)
            z = z[skip:]
            self.y = np.concatenate([self.y, z]) if self.y.size else z
        return self._emit(True)


@dataclass(frozen=True)
class Channel:
    """A sensor and its digitiser: the response chain of one recorded channel."""

    sensor: object
    digitiser: Digitiser = field(default_factory=Digitiser)

    def response(self, input_rate):
        """Return the :class:`Response` (counts per m/s) at the model rate ``input_rate``."""
        return self.digitiser.response(self.sensor, input_rate)
