"""Instrument faults, each scheduled in a time window and seeded where random.

A fault acts at one stage of the chain (:attr:`Fault.stage`): on the ground motion
(misorientation), on the sensor's volts (hum, polarity, gain drift), on the counts (dropout,
spike, dead, stuck; :class:`CountFaults`, block by block) or on the recorder's clock (clock
jump, :func:`clock_steps`). Each looks as that fault does in a real recorder:

* ``stuck``: the ADC's output freezes: the last count delivered before the window, held;
* ``dead``: an open coil (broken cable, failed sensor): nothing reaches the preamp, so the
  recorder delivers its own noise, not exact zeros: white Gaussian, rms
  :func:`adc_noise_counts` (the digitiser's dynamic range :data:`ADC_DYNAMIC_RANGE`), seeded;
* ``clock_jump``: the clock's reading steps by ``amplitude`` s for the window (a GPS
  re-lock or a leap handled late): the samples are taken as before, stamped off by it;
* ``gain_drift``: the sensitivity changes linearly over the window, by ``amplitude``
  (relative) at its end (a coil or a preamp ageing, temperature), back to nominal after it
  (recalibrated).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from railvib_ros.util.checks import check_range

__all__ = ["FAULT_KINDS", "FAULT_UNITS", "ADC_DYNAMIC_RANGE", "Fault", "adc_noise_counts",
           "apply_ground_faults", "apply_volt_faults", "clock_steps", "clock_unlocked",
           "CountFaults",
           "apply_count_faults"]


FAULT_KINDS = ("dropout", "spike", "dead", "stuck", "hum", "polarity", "misorientation",
               "clock_jump", "gain_drift")
"""Fault kinds: samples missing; spikes; a dead channel (the recorder's own noise); a stuck
value; 50 Hz mains hum; reversed polarity; a tilted (misoriented) sensor; a step in the
recorder's clock; a drifting sensitivity."""

_FAULT_STAGE = {"hum": "volts", "polarity": "volts", "gain_drift": "volts",
                "misorientation": "ground", "dropout": "counts", "spike": "counts",
                "dead": "counts", "stuck": "counts", "clock_jump": "clock"}

FAULT_UNITS = {"spike": "fraction of full scale", "hum": "V", "misorientation": "deg",
               "clock_jump": "s", "gain_drift": "relative"}
"""Unit of :attr:`Fault.amplitude` per kind (the others take none)."""

ADC_DYNAMIC_RANGE = 130.0
"""dB: a full-scale sine's rms over the recorder's own noise rms at its output rate. 130 dB
is a 24-bit seismic recorder's figure at 1 kHz (at 100 Hz they reach 135-140 dB); the
noise is what a :data:`dead <FAULT_KINDS>` channel delivers."""

_DEAD_FRAME = 4096      # output samples per seeded frame of a dead channel's noise


def adc_noise_counts(max_count, dynamic_range=ADC_DYNAMIC_RANGE):
    """Return the recorder's own noise rms, counts: 2^{bits−1}/(√2·10^{DR/20}).

    A full-scale sine has the amplitude 2^{bits−1} counts (``max_count`` + 1), its rms over
    √2; the dynamic range ``DR`` dB below it. 24 bits: 1.9 counts; 16 bits or fewer: below
    one count (such a dead channel reads mostly 0).
    """
    return (int(max_count) + 1) / (math.sqrt(2.0) * 10.0 ** (dynamic_range / 20.0))


@dataclass(frozen=True)
class Fault:
    """One scheduled fault of one channel.

    Attributes
    ----------
    kind : str
        One of :data:`FAULT_KINDS`.
    channel : int
        Channel (receiver) index.
    start, duration : float, s
        Time window (true time; digitiser output times for the count-stage faults).
    amplitude : float
        ``spike``: spike height as a fraction of full scale (a spike per second on average,
        seeded, within the window); ``hum``: hum amplitude, V at the sensor output;
        ``misorientation``: degrees; a triaxial sensor turned by θ about the vertical, a
        vertical-only one tilted by θ (:func:`apply_ground_faults`); ``clock_jump``: the
        step of the clock's reading, s (positive: the clock reads ahead);
        ``gain_drift``: the relative sensitivity change reached at the window's end
        (> −1), linear from 0 at its start. Unused by the other kinds.
    frequency : float, Hz
        ``hum`` only: mains frequency (50 Hz).
    """

    kind: str
    channel: int
    start: float
    duration: float
    amplitude: float = 0.0
    frequency: float = 50.0

    def __post_init__(self):
        """Check the kind, the channel and the window."""
        if self.kind not in FAULT_KINDS:
            raise ValueError(f"fault kind = {self.kind!r} is unknown; valid: "
                             f"{', '.join(FAULT_KINDS)}")
        if isinstance(self.channel, bool) or int(self.channel) != self.channel \
                or self.channel < 0:
            raise ValueError(f"fault channel = {self.channel!r} must be an integer >= 0")
        check_range("fault start", self.start, 0.0, 1.0e9, "s", lo_open=False)
        check_range("fault duration", self.duration, 0.0, 1.0e9, "s")
        if self.kind == "misorientation":
            check_range("misorientation amplitude", self.amplitude, -180.0, 180.0, "deg",
                        lo_open=False)
        elif self.kind == "clock_jump":
            check_range("clock_jump amplitude", self.amplitude, -1.0e6, 1.0e6, "s",
                        lo_open=False)
        elif self.kind == "gain_drift":
            check_range("gain_drift amplitude", self.amplitude, -1.0, 1.0e3, "(relative)")

    @property
    def stage(self):
        """Where the fault acts: ``"ground"``, ``"volts"``, ``"counts"`` or ``"clock"``."""
        return _FAULT_STAGE[self.kind]

    @property
    def unit(self):
        """Unit of :attr:`amplitude` (:data:`FAULT_UNITS`; ``""`` for the kinds without)."""
        return FAULT_UNITS.get(self.kind, "")

    def mask(self, times):
        """Boolean mask of ``times`` inside the window [start, start + duration)."""
        t = np.asarray(times)
        return (t >= self.start) & (t < self.start + self.duration)


def apply_ground_faults(faults, v, times, horizontal=None, triaxial=None):
    """Apply the ground-stage faults (misorientation) to ``v`` (n, n_ch) m/s in place.

    ``triaxial``: mapping channel → ``(ix, iy)``, the x and y channels of the triaxial
    sensor that channel belongs to. A misorientation of such a sensor (a fault on any of
    its channels; applied once) is a rotation by θ = ``amplitude`` about the vertical: the
    sensor's axes are the track frame's turned by θ counter-clockwise seen from above, so
    it records ``x' = x cos θ + y sin θ``, ``y' = −x sin θ + y cos θ``, ``z' = z``. A
    vertical-only sensor records ``v_z cos θ + v_h sin θ`` (a tilt; ``horizontal`` v_h, else
    0).
    """
    triaxial = triaxial or {}
    done = set()
    for ft in faults:
        if ft.stage != "ground" or ft.channel >= v.shape[1]:
            continue
        if ft.channel in triaxial:
            ix, iy = triaxial[ft.channel]
            if (ix, iy, ft.start, ft.duration, ft.amplitude) in done:
                continue
            done.add((ix, iy, ft.start, ft.duration, ft.amplitude))
            m = ft.mask(times)
            th = math.radians(ft.amplitude)
            x, y = v[m, ix].copy(), v[m, iy].copy()
            v[m, ix] = x * math.cos(th) + y * math.sin(th)
            v[m, iy] = -x * math.sin(th) + y * math.cos(th)
            continue
        m = ft.mask(times)
        th = math.radians(ft.amplitude)
        vh = 0.0 if horizontal is None else horizontal[m, ft.channel]
        v[m, ft.channel] = v[m, ft.channel] * math.cos(th) + vh * math.sin(th)
    return v


def apply_volt_faults(faults, volts, times):
    """Apply the voltage-stage faults (hum, polarity, gain drift) to ``volts`` in place.

    ``volts`` (n, n_ch) at ``times`` (n,) s. ``gain_drift``: the sensor's output times
    1 + amplitude·(t − start)/duration inside the window.
    """
    for ft in faults:
        if ft.stage != "volts" or ft.channel >= volts.shape[1]:
            continue
        m = ft.mask(times)
        if ft.kind == "polarity":
            volts[m, ft.channel] *= -1.0
        elif ft.kind == "gain_drift":
            frac = (np.asarray(times)[m] - ft.start) / ft.duration
            volts[m, ft.channel] *= 1.0 + ft.amplitude * frac
        else:  # hum
            phase = 2 * np.pi * ft.frequency * np.asarray(times)[m]
            volts[m, ft.channel] += ft.amplitude * np.sin(phase)
    return volts


def clock_steps(faults, true_times, channel):
    """Return the clock jumps of ``channel`` at ``true_times`` (n,) s: add to its stamps.

    A ``clock_jump`` adds ``amplitude`` s to the clock's reading of every sample whose true
    time is in its window. A recorder has one clock: :func:`railvib_ros.site.world.site_faults`
    schedules a jump on every channel of the station, and the digitiser's ``clock_times``
    are the clock without its jumps (the samples are taken at the same true times).
    """
    t = np.asarray(true_times, dtype=float)
    out = np.zeros(t.shape)
    for ft in faults:
        if ft.stage == "clock" and ft.channel == channel:
            out[ft.mask(t)] += ft.amplitude
    return out


def clock_unlocked(faults, true_times, channel):
    """Return (n,) bool: whether a clock fault acts on ``channel`` at ``true_times`` (s).

    What the recorder knows of its clock: unlocked (its GPS lost) while a ``clock_jump``
    acts, whatever its amplitude; miniSEED's "clock locked" flag is the complement.
    """
    t = np.asarray(true_times, dtype=float)
    out = np.zeros(t.shape, dtype=bool)
    for ft in faults:
        if ft.stage == "clock" and ft.channel == channel:
            out |= ft.mask(t)
    return out


class CountFaults:
    """The count-stage faults of a recorder, applied block by block.

    ``dropout``: samples missing (``valid`` False: the recorder never delivers them; gaps in
    miniSEED, sequence gaps in the stream). ``dead``: the recorder's own noise, white
    Gaussian of rms :func:`adc_noise_counts`, rounded to counts, drawn per frame of
    4096 output samples from ``[seed, 4, index of the fault, frame]``. ``stuck``: the ADC's
    count of the sample before the window (the last one it delivered before freezing;
    the window's first sample's if the record starts inside it), held. ``spike``:
    single-sample spikes of ±amplitude·max_count at seeded times (on average one per second
    of the window, at least one), drawn once from ``[seed, 2, index of the fault]``.

    The samples must be fed in order, each once (:meth:`apply` counts them): any cut into
    blocks gives the same counts.

    Parameters
    ----------
    faults : sequence of Fault
    max_count : int
    seed : int
    fs : float, Hz
        Output rate (a spike lands on the sample whose interval holds its time).
    channels : sequence of int or None
        The channel (``Fault.channel``) of each column of the counts (None: column c is
        channel c): a recorder of some of the channels draws the spikes of the whole list.
    """

    def __init__(self, faults, max_count, seed, fs, channels=None):
        """Draw the spike times and signs; no sample seen yet."""
        self.faults = [f for f in faults if f.stage == "counts"]
        self.columns = None if channels is None else {int(c): j for j, c in enumerate(channels)}
        self.max_count, self.fs, self.seed = int(max_count), float(fs), int(seed)
        self.noise_rms = adc_noise_counts(max_count)
        self.spikes = {}
        for j, ft in enumerate(self.faults):
            if ft.kind == "spike":
                rng = np.random.default_rng([int(seed), 2, j])
                n_sp = max(1, int(rng.poisson(ft.duration)))
                t = np.sort(ft.start + ft.duration * rng.random(n_sp))
                self.spikes[j] = (t, rng.choice([-1, 1], size=n_sp))
        self.stuck = {}
        self.n_seen = 0          # output samples fed so far (the next one's index)
        self.last = None         # the ADC's counts (n_ch,) of the last sample fed
        self._frame = (None, None)

    def _noise(self, j, n):
        """Return the dead-channel noise of fault ``j`` at output indices ``n``, counts."""
        out = np.empty(n.size)
        frames = n // _DEAD_FRAME
        for fr in np.unique(frames):
            if self._frame[0] != (j, fr):
                rng = np.random.default_rng([self.seed, 4, j, int(fr)])
                self._frame = ((j, fr), rng.standard_normal(_DEAD_FRAME))
            sel = frames == fr
            out[sel] = self._frame[1][n[sel] - fr * _DEAD_FRAME]
        return np.rint(self.noise_rms * out)

    def apply(self, counts, times):
        """Return ``(counts, valid)`` for the next block of output samples at ``times`` (s)."""
        raw = np.asarray(counts)
        counts = np.array(counts, copy=True)
        valid = np.ones(counts.shape, dtype=bool)
        t = np.asarray(times)
        n0 = self.n_seen
        for j, ft in enumerate(self.faults):
            c = ft.channel if self.columns is None else self.columns.get(ft.channel, -1)
            if not 0 <= c < counts.shape[1]:
                continue
            if ft.kind == "spike":
                ts, sign = self.spikes[j]
                idx = np.searchsorted(t, ts, side="right") - 1
                hit = (idx >= 0) & (idx < t.size)
                hit[hit] &= ts[hit] - t[idx[hit]] < 1.0 / self.fs
                height = int(round(ft.amplitude * self.max_count))
                where = idx[hit]
                counts[where, c] = np.clip(counts[where, c].astype(np.int64)
                                           + sign[hit] * height, -self.max_count - 1,
                                           self.max_count)
                continue
            idx = np.flatnonzero(ft.mask(t))
            if idx.size == 0:
                continue
            if ft.kind == "dropout":
                valid[idx, c] = False
            elif ft.kind == "dead":
                counts[idx, c] = np.clip(self._noise(j, n0 + idx), -self.max_count - 1,
                                         self.max_count)
            else:  # stuck: the last count before the window
                if j not in self.stuck:
                    if idx[0] > 0:
                        self.stuck[j] = raw[idx[0] - 1, c]
                    elif self.last is not None:
                        self.stuck[j] = self.last[c]
                    else:
                        self.stuck[j] = raw[0, c]
                counts[idx, c] = self.stuck[j]
        if raw.shape[0]:
            self.last = raw[-1].copy()
        self.n_seen += raw.shape[0]
        return counts, valid


def apply_count_faults(faults, counts, times, max_count, seed=0, fs=None):
    """Apply the count-stage faults to a whole record; return ``(counts, valid)``.

    See :class:`CountFaults` (``fs`` defaults to 1/median spacing of ``times``).
    """
    t = np.asarray(times)
    if fs is None:
        fs = 1.0 / float(np.median(np.diff(t))) if t.size > 1 else 1.0
    return CountFaults(faults, max_count, seed, fs).apply(counts, t)
