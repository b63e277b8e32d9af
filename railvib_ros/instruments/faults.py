"""Instrument faults, each scheduled in a time window and seeded where random.

A fault acts at one stage of the chain (:attr:`Fault.stage`): on the ground motion
(misorientation), on the sensor's volts (hum, polarity) or on the counts (dropout, spike,
dead, stuck; :class:`CountFaults`, block by block).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._checks import check_range

__all__ = ["FAULT_KINDS", "Fault", "apply_ground_faults", "apply_volt_faults", "CountFaults",
           "apply_count_faults"]


FAULT_KINDS = ("dropout", "spike", "dead", "stuck", "hum", "polarity", "misorientation")
"""Fault kinds: samples missing; spikes; a dead (zero) channel; a stuck value; 50 Hz mains
hum; reversed polarity; a tilted (misoriented) sensor."""

_FAULT_STAGE = {"hum": "volts", "polarity": "volts", "misorientation": "ground",
                "dropout": "counts", "spike": "counts", "dead": "counts", "stuck": "counts"}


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
        vertical-only one tilted by θ (:func:`apply_ground_faults`).
        Unused by the other kinds.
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

    @property
    def stage(self):
        """Where the fault acts: ``"ground"``, ``"volts"`` or ``"counts"``."""
        return _FAULT_STAGE[self.kind]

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
    """Apply the voltage-stage faults (hum, polarity) to ``volts`` (n, n_ch) in place."""
    for ft in faults:
        if ft.stage != "volts" or ft.channel >= volts.shape[1]:
            continue
        m = ft.mask(times)
        if ft.kind == "polarity":
            volts[m, ft.channel] *= -1.0
        else:  # hum
            phase = 2 * np.pi * ft.frequency * np.asarray(times)[m]
            volts[m, ft.channel] += ft.amplitude * np.sin(phase)
    return volts


class CountFaults:
    """The count-stage faults of a recorder, applied block by block.

    ``dropout``: samples missing (``valid`` False: the recorder never delivers them; gaps in
    miniSEED, sequence gaps in the stream). ``dead``: zeros. ``stuck``: the count at the
    window's first sample, held. ``spike``: single-sample spikes of ±amplitude·max_count
    at seeded times (on average one per second of the window, at least one), drawn once
    from ``[seed, 2, index of the fault]``: a stream gives the same spikes in any blocks.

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
        """Draw the spike times and signs; no stuck value held yet."""
        self.faults = [f for f in faults if f.stage == "counts"]
        self.columns = None if channels is None else {int(c): j for j, c in enumerate(channels)}
        self.max_count, self.fs = int(max_count), float(fs)
        self.spikes = {}
        for j, ft in enumerate(self.faults):
            if ft.kind == "spike":
                rng = np.random.default_rng([int(seed), 2, j])
                n_sp = max(1, int(rng.poisson(ft.duration)))
                t = np.sort(ft.start + ft.duration * rng.random(n_sp))
                self.spikes[j] = (t, rng.choice([-1, 1], size=n_sp))
        self.stuck = {}

    def apply(self, counts, times):
        """Return ``(counts, valid)`` for a block of output samples at ``times`` (s)."""
        counts = np.array(counts, copy=True)
        valid = np.ones(counts.shape, dtype=bool)
        t = np.asarray(times)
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
                counts[idx, c] = 0
            else:  # stuck
                if j not in self.stuck:
                    self.stuck[j] = counts[idx[0], c]
                counts[idx, c] = self.stuck[j]
        return counts, valid


def apply_count_faults(faults, counts, times, max_count, seed=0, fs=None):
    """Apply the count-stage faults to a whole record; return ``(counts, valid)``.

    See :class:`CountFaults` (``fs`` defaults to 1/median spacing of ``times``).
    """
    t = np.asarray(times)
    if fs is None:
        fs = 1.0 / float(np.median(np.diff(t))) if t.size > 1 else 1.0
    return CountFaults(faults, max_count, seed, fs).apply(counts, t)
