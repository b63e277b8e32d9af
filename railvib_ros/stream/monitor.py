"""The monitor of a site's recorders: per station intake, events, instrument correction.

What the analyser does with ``analyser.input: sensors`` (pure numpy, no ROS): each
station's recorder delivers blocks of counts (``SensorRaw``: sequence and first sample
numbered by that station from 0) and its channels' responses (``SensorInfo``).
:class:`StationMonitor` takes one station's blocks in order: a skipped sequence number or
first sample is a gap (reported, its samples kept as missing, never filled in), a block
already taken is dropped. It finds the events with the classic STA/LTA trigger
(:class:`railvib_ros.stream.trigger.EventSegmenter`) on the counts of the station's
trigger channel (its first vertical) and returns each event's record of every channel with
the instrument response removed as ObsPy's ``remove_response`` does
(:func:`railvib_ros.instruments.remove_response`: :data:`PAD` s more data on each side,
tapered, pre-filter :func:`pre_filter`, water level :data:`WATER_LEVEL`), m/s. An event
whose record holds a missing sample (a gap, a dropout) is ``complete = False``.

:func:`event_results` gives the bands (rectangular, averaging time = the record's
length), the metrics and the assessment of an event per receiver and component, with the
analyser's functions; :func:`overlapping` the ground-truth trains an event overlaps
(reporting only: the detection never sees them).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Tuple

import numpy as np

from railvib_ros.stream.trigger import EventSegmenter

__all__ = ["TriggerSpec", "StationChannel", "StationEvent", "StationMonitor", "PAD",
           "WATER_LEVEL", "pre_filter", "station_of", "event_results", "overlapping"]

PAD = 5.0
"""s of data on each side of an event record in its deconvolution (tapered, then cut)."""
WATER_LEVEL = 60.0
"""dB below the response's maximum: the water level of the deconvolution (ObsPy's default)."""


def pre_filter(fs):
    """Return the deconvolution's pre-filter (f1, f2, f3, f4) Hz at sample rate ``fs``.

    0.25-0.5 Hz below (the inverse of a geophone grows as f⁻² under its resonance), 0.4-0.45
    fs above (the digitiser's pass band ends at 0.4 fs).
    """
    return (0.25, 0.5, 0.4 * fs, 0.45 * fs)


def station_of(channel_id):
    """Return the station code (STA) of a SEED id NET.STA.LOC.CHA; ValueError if malformed."""
    parts = str(channel_id).split(".")
    if len(parts) != 4 or not parts[1]:
        raise ValueError(f"channel id {channel_id!r}: must be NET.STA.LOC.CHA")
    return parts[1]


@dataclass(frozen=True)
class TriggerSpec:
    """The trigger of the monitor (``analyser.trigger.*``), seconds and ratios.

    ``sta`` < ``lta`` windows; thresholds ``off`` < ``on``; ``pre``/``post`` the record
    before the onset and after the end; ``max_length`` of a record.
    """

    sta: float = 0.5
    lta: float = 10.0
    on: float = 4.0
    off: float = 1.5
    pre: float = 2.0
    post: float = 3.0
    max_length: float = 120.0

    @classmethod
    def from_values(cls, values):
        """Return the spec of a scenario's parameter values (``analyser.trigger.*``)."""
        return cls(*(float(values[f"analyser.trigger.{k}"]) for k in
                     ("sta", "lta", "on", "off", "pre", "post", "max_length")))

    def segmenter(self, fs):
        """Return the :class:`EventSegmenter` of this spec at ``fs`` Hz."""
        return EventSegmenter(int(round(self.sta * fs)), int(round(self.lta * fs)),
                              self.on, self.off, int(round(self.pre * fs)),
                              int(round(self.post * fs)), int(round(self.max_length * fs)))


@dataclass(frozen=True)
class StationChannel:
    """One channel of a station: SEED id, receiver, component (x, y, z), its Response."""

    channel_id: str
    receiver: str
    component: str
    response: object


@dataclass
class StationEvent:
    """An event of one station, its record corrected for the instrument.

    ``number`` counts the station's events from 0; ``start``/``end`` samples [start, end)
    of the station's stream (sample 0 at site time 0), ``start_ns``/``end_ns`` the site
    clock (integer ns); ``velocity`` (n, n_ch) m/s of the station's channels (the order of
    ``channels``); ``missing`` samples of the record that were not delivered; ``cut``:
    the record reached ``max_length``; ``on``/``off`` the trigger's first and last
    sample (of the first and last trigger merged into it), stream samples.
    """

    station: str
    number: int
    start: int
    end: int
    start_ns: int
    end_ns: int
    fs: float
    velocity: np.ndarray
    channels: Tuple[StationChannel, ...]
    missing: int
    n_triggers: int
    cut: bool
    on: int = -1
    off: int = -1

    @property
    def complete(self):
        """Return True when every sample of the record was delivered."""
        return self.missing == 0

    @property
    def incomplete_reason(self):
        """Return "gap" when samples are missing, "" otherwise."""
        return "" if self.complete else "gap"


class _Ring:
    """The last ``capacity`` samples of a stream (counts, valid), by absolute sample index."""

    def __init__(self, capacity, n_ch):
        self.cap = int(capacity)
        self.counts = np.zeros((self.cap, n_ch))
        self.valid = np.zeros((self.cap, n_ch), dtype=bool)
        self.end = 0          # samples written (absolute index of the next one)

    def write(self, counts, valid):
        n = counts.shape[0]
        if n >= self.cap:
            counts, valid = counts[-self.cap:], valid[-self.cap:]
            self.end += n - self.cap
            n = self.cap
        idx = (self.end + np.arange(n)) % self.cap
        self.counts[idx] = counts
        self.valid[idx] = valid
        self.end += n

    def read(self, a, b):
        """Return counts, valid of samples [a, b) (clipped to what is held) and a."""
        a = max(int(a), self.end - self.cap, 0)
        b = min(int(b), self.end)
        idx = np.arange(a, max(a, b)) % self.cap
        return self.counts[idx], self.valid[idx], a


class StationMonitor:
    """One station's stream in, its instrument-corrected events out.

    Parameters
    ----------
    station : str
    channels : sequence of StationChannel
        In the order of the station's columns in its blocks.
    fs : float, Hz
    epoch_ns : int
        Site clock of the station's sample 0 (its ``SensorInfo`` stamp).
    spec : TriggerSpec
    """

    def __init__(self, station, channels, fs, epoch_ns, spec):
        self.station = str(station)
        self.channels = tuple(channels)
        self.fs = float(fs)
        self.epoch_ns = int(epoch_ns)
        self.spec = spec
        self.segmenter = spec.segmenter(self.fs)
        comps = [c.component for c in self.channels]
        self.trigger_channel = comps.index("z") if "z" in comps else 0
        self.pad = int(round(PAD * self.fs))
        n_max = self.segmenter.max_length
        self.ring = _Ring(2 * n_max + self.segmenter.pre + 2 * self.pad + 1, len(self.channels))
        self.next_sequence = None   # None until the first block
        self.next_sample = 0
        self.origin = None          # the first sample taken (a late join starts there)
        self.queue = []             # segmenter events waiting for their padding
        self.n_events = 0
        self.blocks = 0
        self.blocks_lost = 0
        self.samples_lost = 0
        self.gaps = 0

    def add(self, sequence, first_sample, counts, valid):
        """Take one block; return ``(status, events)``.

        ``counts``, ``valid`` (n, n_ch) of this station's channels. ``status``: "ok", "gap"
        (blocks or samples were skipped before it: ``blocks_lost``, ``samples_lost``),
        "first" (the first block taken: a late join is no gap) or "old" (a block already
        taken or older: dropped).
        """
        sequence, first_sample = int(sequence), int(first_sample)
        counts = np.asarray(counts, dtype=float)
        valid = np.asarray(valid, dtype=bool)
        if counts.ndim != 2 or counts.shape[1] != len(self.channels) \
                or valid.shape != counts.shape:
            raise ValueError(f"station {self.station}: block of shape {counts.shape}, "
                             f"expected (n, {len(self.channels)})")
        status = "ok"
        if self.next_sequence is None:
            status = "first"
            self.origin = first_sample
            self.next_sample = first_sample
            self.ring.end = first_sample
            self.segmenter.pos = 0
        elif sequence < self.next_sequence or first_sample < self.next_sample:
            return "old", []
        elif sequence > self.next_sequence or first_sample > self.next_sample:
            status = "gap"
            self.gaps += 1
            self.blocks_lost += sequence - self.next_sequence
            lost = first_sample - self.next_sample
            self.samples_lost += lost
            self._take(np.zeros((lost, counts.shape[1])),
                       np.zeros((lost, counts.shape[1]), dtype=bool))
        self.next_sequence = sequence + 1
        self.blocks += 1
        out = self._take(counts, valid)
        return status, out

    def _take(self, counts, valid):
        out = []
        if counts.shape[0] == 0:
            return out
        self.ring.write(counts, valid)
        trig = np.where(valid[:, self.trigger_channel], counts[:, self.trigger_channel], 0.0)
        self.queue.extend(self.segmenter.feed(trig))
        self.next_sample += counts.shape[0]
        return self._ready()

    def _ready(self, final=False):
        out = []
        while self.queue and (final or self.origin + self.queue[0].end + self.pad
                              <= self.next_sample):
            out.append(self._event(self.queue.pop(0)))
        return out

    def finish(self):
        """End the stream (the station stopped): return the events in progress."""
        if self.origin is None:
            return []
        self.queue.extend(self.segmenter.flush())
        return self._ready(final=True)

    def _event(self, ev):
        a, b = self.origin + ev.start, self.origin + ev.end
        counts, valid, a0 = self.ring.read(a - self.pad, b + self.pad)
        counts = counts.copy()
        vel = np.empty(counts.shape)
        from railvib_ros.instruments import remove_response
        for c, ch in enumerate(self.channels):
            ok = valid[:, c]
            if not ok.all():
                counts[~ok, c] = counts[ok, c].mean() if ok.any() else 0.0
            vel[:, c] = remove_response(counts[:, c], self.fs, ch.response,
                                        pre_filt=pre_filter(self.fs),
                                        water_level=WATER_LEVEL)
        i, j = a - a0, b - a0
        missing = int((~valid[i:j]).any(axis=1).sum()) + max(0, (b - a) - (j - i))
        number = self.n_events
        self.n_events += 1
        return StationEvent(self.station, number, a, b, self.site_ns(a), self.site_ns(b),
                            self.fs, vel[i:j], self.channels, missing, ev.n_triggers,
                            ev.cut, self.origin + ev.on, self.origin + ev.off)

    def site_ns(self, sample):
        """Return the site clock (integer ns) of the station's sample index ``sample``."""
        return self.epoch_ns + int(round(int(sample) * 1e9 / self.fs))


def overlapping(start_ns, end_ns, truths):
    """Return the ids of the trains ``{id: (start_ns, end_ns)}`` overlapping [start, end)."""
    return sorted(int(k) for k, (a, b) in truths.items() if a < end_ns and b > start_ns)


@dataclass(frozen=True)
class EventResults:
    """The analyser's results of an event.

    ``levels`` (n_b, n_ch) dB (-999 no energy), ``bands``, ``averaging_time`` (s, the
    record's length), ``metrics`` (:func:`railvib_ros.analysis.metrics.vibration_metrics` of the
    n_ch), ``evaluation`` (:func:`railvib_ros.analysis.assessment.evaluate_components` of the
    ``receivers``, components ``components``) and the record's ``takt_numbers`` on the
    site clock.
    """

    levels: np.ndarray
    bands: object
    averaging_time: float
    metrics: object
    receivers: Tuple[str, ...]
    components: Tuple[str, ...]
    evaluation: object
    takt_numbers: np.ndarray


def event_results(ev, bands, spec, components):
    """Return the :class:`EventResults` of a :class:`StationEvent`.

    Bands of the record (rectangular window, averaging time = record time), metrics,
    and the assessment (``spec``: ``Scenario.assessment``) of the station's receivers whose
    channels are the components ``components`` in that order (receiver-major, as
    ``SensorRaw``); t0 = the record's start on the site clock.
    """
    from railvib_ros.analysis import assessment, metrics, octave
    from railvib_ros.analysis.din4150_2 import takt_numbers
    v = ev.velocity
    t_rec = v.shape[0] / ev.fs
    bl = octave.record_band_levels(v, ev.fs, bands, t_rec, window="rectangular")
    levels = np.where(np.isfinite(bl.levels), bl.levels, -999.0)
    mt = metrics.vibration_metrics(v, ev.fs, averaging_time=t_rec)
    n_c = len(components)
    receivers = tuple(ev.channels[k].receiver for k in range(0, len(ev.channels), n_c))
    v3 = v.reshape(v.shape[0], -1, n_c)
    t0 = ev.start_ns * 1e-9
    ce = assessment.evaluate_components(v3, ev.fs, spec, tuple(components), t0=t0)
    numbers = takt_numbers(v3.shape[0], ev.fs, t0)
    return EventResults(levels, bands, t_rec, mt, receivers, tuple(components), ce, numbers)


def channels_from_info(channel_responses, receiver_components):
    """Return ``{station: [StationChannel]}`` of ``SensorInfo.channels``-like records.

    ``channel_responses``: sequence of ``(channel_id, receiver, Response)`` in the order of
    the site's channels; ``receiver_components``: the components of every receiver
    (``receivers.components``), assigned in order to each receiver's channels.
    """
    out, seen = {}, {}
    for cid, receiver, resp in channel_responses:
        k = seen.get(receiver, 0)
        seen[receiver] = k + 1
        if k >= len(receiver_components):
            raise ValueError(f"receiver {receiver!r}: more channels than components "
                             f"{list(receiver_components)}")
        out.setdefault(station_of(cid), []).append(
            StationChannel(cid, receiver, receiver_components[k], resp))
    return out
