"""A continuous monitoring site offline: traffic, ground truth, instruments, recordings.

:func:`run_site` places every train of the traffic (:mod:`railvib_ros.site.traffic`) on one
continuous time axis, adds the site's background ground motion (never silence between
trains), and records it through each receiver's instrument (:mod:`railvib_ros.instruments`):
sensor, self-noise, faults, digitiser. ``railvib_site`` writes the result in seismology formats
(:mod:`railvib_ros.io.seismo`, ObsPy, the ``seismo`` extra).

Per train (the offline chain, :mod:`railvib_ros.chain.hybrid`): the scenario with the train's
overrides gives the sleeper forces of the ``stream.excitation`` (default total) pass-by;
they are tapered in and out over :data:`RAMP_SECONDS` (cos², the train approaching and
leaving: an unwindowed record starts with a step of the static loads), zero-padded by
``IMPULSE_SECONDS`` and convolved with the scenario's impulse responses (one set for all
trains: same track, same receivers), so each train contributes its whole response including
the tail. The equivalent support keq, ceq is computed once and shared.

Ground truth (``SiteRecord.truth``): velocity at the model rate, m/s, z up (the hybrid
model's downward-positive velocity negated), trains + site background noise: the ground
motion before the transducer. With ``receivers.components`` [x, y, z] each receiver is a
triaxial sensor of three channels (REP 103 track frame, x along the track at azimuth
``site.track_bearing``, y left, z up; :func:`orientation` gives the SEED azimuth, dip and
orientation code), each with its own sensor, noise and response; a fault of a receiver
acts on all its channels, and a misorientation turns its horizontal pair. The vibration
of the trains is band-limited to ``ground.table_max_frequency`` (the transfer is tapered
there); the digitiser's pass band (0.4 × its rate, checked to cover ``analysis.band_max``)
above it carries site noise only.

Instrument chain per channel: misorientation (on the ground motion) → sensor (bilinear
realisation at the model rate) + self-noise (the equivalent-input PSD × |H|², generated at
the output: the same thing, without the 1/|H|² divergence below f₀) → hum, polarity (V) →
digitiser (FIR, clock, ADC) → dropouts, spikes, dead, stuck (counts). Seeds: the site noise
of channel c from ``[site.seed, c, 0]``, its self-noise ``[site.seed, c, 1]``, the spikes
``[site.seed, 2]``: the same scenario gives the same samples.
"""

from __future__ import annotations

import datetime as _dt
import threading
import time as _time
from dataclasses import dataclass
from typing import Mapping, Tuple

import numpy as np

from railvib_ros import instruments as ins
from railvib_ros.io import cache as _cache

__all__ = ["SiteChannel", "SiteRecord", "SiteBlock", "SiteStream", "site_channels",
           "site_faults", "orientation", "triaxial_frames", "run_site", "compute_train_in_worker",
           "SiteWorld", "StationRecorder", "station_channels",
           "train_velocity", "train_forces", "iso_time", "RAMP_SECONDS", "TrainTruth"]

RAMP_SECONDS = 1.0
"""cos² taper of each end of a train's force record, s (arrival and departure)."""


@dataclass(frozen=True)
class SiteChannel:
    """One recorded channel: receiver, SEED codes, sensor, digitiser and response chain.

    ``component``: the track-frame component it records (x, y or z, REP 103);
    ``azimuth`` (degrees clockwise from north) and ``dip`` (degrees down from the
    horizontal: −90 = up, SEED) its orientation.
    """

    receiver: str
    network: str
    station: str
    location: str
    channel: str
    x: float
    y: float
    sensor: object
    digitiser: ins.Digitiser
    response: ins.Response
    component: str = "z"
    azimuth: float = 0.0
    dip: float = -90.0

    @property
    def seed_id(self):
        """``NET.STA.LOC.CHA``."""
        return f"{self.network}.{self.station}.{self.location}.{self.channel}"


@dataclass(frozen=True)
class SiteRecord:
    """Result of :func:`run_site`.

    Attributes
    ----------
    scenario : Scenario
    duration : float, s
    fs : float, Hz
        Model rate (of ``truth``).
    truth : (n, n_ch) m/s
        Ground velocity, z up, trains + site noise, sample i at site time i/fs.
    digitised : instruments.Digitised
        ``counts`` (n_out, n_ch), ``clipped``, ``clock_times`` (the recorder's stamps, site
        time plus clock error), ``true_times``.
    valid : (n_out, n_ch) bool
        False where the recorder delivered no sample (dropouts).
    channels : tuple of SiteChannel
    trains : tuple of traffic.Train
    train_ends : tuple of float, s
        Site time of the last force sample of each train.
    faults : tuple of instruments.Fault
    start_time : str
        UTC of site time 0 (``site.start_time``).
    timings : dict, s per stage
    train_events : tuple of tuple of defects.Event
        Per train, its impacts (``ForceRecord.events``), times from the train's start.
    """

    scenario: object
    duration: float
    fs: float
    truth: np.ndarray
    digitised: ins.Digitised
    valid: np.ndarray
    channels: Tuple[SiteChannel, ...]
    trains: tuple
    train_ends: tuple
    faults: tuple
    start_time: str
    timings: Mapping[str, float]
    train_events: tuple = ()

    def events(self):
        """Yield event rows (:data:`railvib_ros.io.seismo.EVENT_COLUMNS`, times ISO UTC).

        ``kind, start, end, station, vehicle, speed_m_s, channel, amplitude, unit, detail``,
        one row per channel (``channel`` its SEED id). One ``train`` row per train, from its
        first to its last force sample (the train on the modelled track). One ``impact``
        row per impact of a train's wheel defects (:attr:`train_events`): ``start`` when the
        defect's centre is at the contact (``Event.time``), ``end`` at the peak contact
        force (``peak_time``, ``start`` if unknown), both shifted by the train's start.
        Train and impact rows are in site time (the time base of ``truth.mseed``, and of
        ``data.mseed`` for a recorder without clock error). ``clipped`` rows: runs of
        samples at the ADC's full scale (recorder time, the miniSEED time base of
        ``data.mseed``). A row per injected fault (:attr:`faults`, kind
        :data:`instruments.FAULT_KINDS`), its window in site time, ``amplitude`` in
        ``unit`` (:attr:`instruments.Fault.unit`; empty for the kinds without) and a
        ``detail``: hum's frequency, the count a stuck channel holds, a dead channel's
        noise rms.
        """
        blank = {"vehicle": "", "speed_m_s": "", "amplitude": "", "unit": "", "detail": ""}
        evs = self.train_events or ((),) * len(self.trains)
        for tr, end, impacts in zip(self.trains, self.train_ends, evs):
            for ch in self.channels:
                yield {**blank, "kind": "train", "start": iso_time(self.start_time, tr.time),
                       "end": iso_time(self.start_time, end), "station": ch.station,
                       "vehicle": tr.vehicle, "speed_m_s": "%.3f" % tr.speed,
                       "channel": ch.seed_id}
            for ev in impacts:
                stop = ev.peak_time if np.isfinite(ev.peak_time) else ev.time
                for ch in self.channels:
                    yield {**blank, "kind": "impact",
                           "start": iso_time(self.start_time, tr.time + ev.time),
                           "end": iso_time(self.start_time, tr.time + max(stop, ev.time)),
                           "station": ch.station, "vehicle": tr.vehicle,
                           "speed_m_s": "%.3f" % tr.speed, "channel": ch.seed_id}
        d = self.digitised
        for c, ch in enumerate(self.channels):
            stamps = d.clock_times + ins.clock_steps(self.faults, d.true_times, c)
            m = np.concatenate([[False], d.clipped[:, c], [False]]).astype(np.int8)
            edges = np.diff(m)
            for a, b in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)):
                yield {**blank, "kind": "clipped",
                       "start": iso_time(self.start_time, stamps[a]),
                       "end": iso_time(self.start_time, stamps[b - 1]),
                       "station": ch.station, "channel": ch.seed_id}
        for ft in self.faults:
            yield self._fault_row(ft)

    def _fault_row(self, ft):
        """Return the events.csv row of one injected fault (see :meth:`events`)."""
        ch = self.channels[ft.channel]
        detail = ""
        if ft.kind == "hum":
            detail = f"frequency {ft.frequency:g} Hz"
        elif ft.kind == "dead":
            rms = ins.adc_noise_counts(ch.digitiser.max_count)
            detail = f"the recorder's own noise: white, {rms:.3g} counts rms"
        elif ft.kind == "stuck":
            d = self.digitised
            idx = np.flatnonzero(ft.mask(d.true_times))
            if idx.size:
                detail = f"holds {int(d.counts[idx[0], ft.channel])} counts"
        return {"kind": ft.kind, "start": iso_time(self.start_time, ft.start),
                "end": iso_time(self.start_time, ft.start + ft.duration),
                "station": ch.station, "vehicle": "", "speed_m_s": "",
                "channel": ch.seed_id, "amplitude": "%.9g" % ft.amplitude if ft.unit else "",
                "unit": ft.unit, "detail": detail}


def iso_time(start, seconds):
    """Return ``start`` (ISO 8601 UTC, ``...Z``) plus ``seconds`` as ISO 8601 UTC (µs)."""
    t0 = _dt.datetime.fromisoformat(start[:-1]).replace(tzinfo=_dt.timezone.utc)
    t = t0 + _dt.timedelta(seconds=float(seconds))
    return t.strftime("%Y-%m-%dT%H:%M:%S.%fZ")


def orientation(component, bearing):
    """Return ``(azimuth, dip, code)`` of a track-frame component (degrees, SEED).

    REP 103 track frame: x along the track at azimuth ``bearing`` (clockwise from north),
    y to its left (azimuth ``bearing`` − 90), z up (dip −90: SEED measures dip down from
    the horizontal). The orientation code is ``Z``, or ``N``/``E`` for a horizontal axis
    on the compass axes, else ``1`` (x) / ``2`` (y), SEED's codes for other orientations.
    """
    if component == "z":
        return 0.0, -90.0, "Z"
    az = float(bearing if component == "x" else bearing - 90.0) % 360.0
    for code, ref in (("N", 0.0), ("E", 90.0), ("N", 180.0), ("E", 270.0)):
        if abs(az - ref) < 1e-9:
            return az, 0.0, code
    return az, 0.0, "1" if component == "x" else "2"


def site_channels(scenario):
    """Return the :class:`SiteChannel` of each receiver and component of a scenario.

    Channel ``j·n_c + c`` is component ``receivers.components[c]`` of receiver j (the
    hybrid model's order); the codes share ``site.channel``'s band and instrument codes
    (:func:`orientation` the last letter). Receivers that share a station
    (``site.stations``) get the location codes 00, 01, ... in their order; a station of
    one receiver ``site.location``.
    """
    v = scenario.values
    rec = scenario.receivers
    n = len(rec)
    comps = tuple(getattr(rec, "components", ("z",)))
    inst = list(v["receivers.instrument"]) or ["ideal"]
    inst = inst * n if len(inst) == 1 else inst
    stations = list(v["site.stations"]) or ["S%02d" % i for i in range(n)]
    # receivers sharing a station are told apart by their location codes 00, 01, ...
    rank = [stations[:i].count(stations[i]) for i in range(n)]
    shared = {s for s in stations if stations.count(s) > 1}
    dig = digitiser(scenario)
    out = []
    for i in range(n):
        loc = "%02d" % rank[i] if stations[i] in shared else v["site.location"]
        for comp in comps:
            az, dip, code = orientation(comp, v["site.track_bearing"])
            cha = v["site.channel"] if comp == "z" else v["site.channel"][:2] + code
            sensor = ins.sensor_preset(inst[i])
            out.append(SiteChannel(rec.names[i], v["site.network"], stations[i],
                                   loc, cha, rec.x[i], rec.y[i], sensor, dig,
                                   dig.response(sensor, scenario.sample_rate), comp, az, dip))
    return tuple(out)


def digitiser(scenario):
    """Return the :class:`instruments.Digitiser` of a scenario (``digitiser.*``)."""
    v = scenario.values
    return ins.Digitiser(sample_rate=v["digitiser.sample_rate"], bits=v["digitiser.bits"],
                         full_scale=v["digitiser.full_scale"], gain=v["digitiser.gain"],
                         clock_offset=v["digitiser.clock_offset"],
                         drift_ppm=v["digitiser.drift_ppm"], jitter=v["digitiser.jitter"])


def site_faults(scenario):
    """Return the scheduled :class:`instruments.Fault` list of a scenario (``faults.*``).

    A fault of a receiver acts on each of its channels (:func:`site_channels` order); a fault
    naming a station (``site.stations``, not a receiver name) on every channel of each of
    its receivers, e.g. a recorder's dropout. A ``clock_jump`` acts on the recorder's one
    clock: on every channel of the station of the receiver it names.
    """
    v = scenario.values
    names = list(scenario.receivers.names)
    n_c = len(tuple(getattr(scenario.receivers, "components", ("z",))))
    stations = list(v["site.stations"]) or ["S%02d" % i for i in range(len(names))]

    def receivers(kind, target):
        if target in names:
            if kind != "clock_jump":
                return [names.index(target)]
            target = stations[names.index(target)]
        return [j for j, s in enumerate(stations) if s == target]

    return tuple(ins.Fault(k, j * n_c + c, s, d, a) for k, r, s, d, a in zip(
        v["faults.kinds"], v["faults.receivers"], v["faults.starts"], v["faults.durations"],
        v["faults.amplitudes"]) for j in receivers(k, r) for c in range(n_c))


def triaxial_frames(channels):
    """Return channel → ``(ix, iy)``: the x and y channels of each triaxial receiver."""
    by = {}
    for c, ch in enumerate(channels):
        by.setdefault(ch.receiver, {})[ch.component] = c
    return {c: (d["x"], d["y"]) for d in by.values() if {"x", "y"} <= set(d)
            for c in d.values()}


def train_forces(scenario, train, shared):
    """Return ``(forces, record, train scenario)``: the sleeper forces a train puts in.

    ``forces`` (n, n_s) N: the pass-by record of ``stream.excitation``
    (:meth:`hybrid.Chain.force_record` of :func:`traffic.train_scenario`: the scenario with
    the train's overrides, its laps and the ``shared`` ones, the site's equivalent
    support), tapered in and out over
    :data:`RAMP_SECONDS` (cos²: the train approaching and leaving; an unwindowed record
    starts with a step of the static loads). ``record``: the :class:`hybrid.ForceRecord`.
    """
    from railvib_ros.site import traffic
    from railvib_ros.chain import hybrid
    scn = traffic.train_scenario(scenario, train, shared)
    rec = hybrid.Chain(scn).force_record(scn.stream.excitation)
    n_t = rec.forces.shape[0]
    ramp = min(int(round(RAMP_SECONDS * rec.fs)), n_t // 2)
    w = np.ones(n_t)
    if ramp > 0:
        r = np.sin(0.5 * np.pi * (np.arange(ramp) + 0.5) / ramp) ** 2
        w[:ramp], w[n_t - ramp:] = r, r[::-1]
    return rec.forces * w[:, None], rec, scn


def train_velocity(base, scenario, train, shared):
    """Return ``(v, n_forces, events, defects, passage_time)``: a train's response, its truth.

    ``v`` (n, n_ch) m/s, the hybrid model's channels (z downward positive): the response to
    :func:`train_forces` zero-padded by ``IMPULSE_SECONDS`` (its whole tail); ``events``
    the :class:`railvib_ros.track.defects.Event` of its wheel defects, times from its first
    force sample (``ForceRecord.events``); ``defects`` their labels
    (``ForceRecord.defects``); ``passage_time`` (s) the train's length over its speed.

    ``base``: the site's :class:`hybrid.Chain` (its responses,
    :meth:`hybrid.Chain.receiver_velocity`: the line fast path for receivers on a line
    parallel to the track); ``shared``: overrides common to all trains (the equivalent
    support).
    """
    from railvib_ros.chain import hybrid
    tapered, rec, _ = train_forces(scenario, train, shared)
    n_t = rec.forces.shape[0]
    pad = int(round(hybrid.IMPULSE_SECONDS * rec.fs))
    forces = np.concatenate([tapered, np.zeros((pad, rec.forces.shape[1]))])
    # receivers on a line parallel to the track by the line fast path, others directly
    v = base.receiver_velocity(rec, forces)
    return v, n_t, tuple(rec.events), tuple(rec.defects), float(rec.passage_time)


@dataclass(frozen=True)
class TrainTruth:
    """The ground truth of one train of a site: what its PassBy and TrackEvents announce.

    Attributes
    ----------
    index : int
        Train number (time order), the announcement's ``PassBy.id``.
    train : traffic.Train
    scenario : Scenario
        The site's scenario with the train's overrides (its vehicle, speed, seed, defects).
    start, end : float, s
        Site time of its first and last force sample (``events.csv``'s train row).
    n_samples : int
        Force samples of its pass-by record, at ``sample_rate`` (Hz, the model rate).
    sample_rate : float
    passage_time : float, s
    defects : tuple of str
        Labels of the defects acting in it.
    events : tuple of defects.Event
        Its impacts, times from ``start`` (``events.csv``'s impact rows are ``start`` plus
        them).
    """

    index: int
    train: object
    scenario: object
    start: float
    end: float
    n_samples: int
    sample_rate: float
    passage_time: float
    defects: tuple
    events: tuple


@dataclass(frozen=True)
class SiteBlock:
    """One block of :class:`SiteStream`.

    Attributes
    ----------
    start : int
        Model-rate index of the first ``truth`` sample.
    truth : (n, n_ch) m/s
        Ground velocity, z up, trains + site noise.
    digitised : instruments.Digitised
        The recorder's samples completed by this block (they lag ``truth`` by the FIR's
        delay when the digitiser decimates).
    valid : (n_out, n_ch) bool
        False where the recorder delivers nothing (dropouts).
    """

    start: int
    truth: np.ndarray
    digitised: ins.Digitised
    valid: np.ndarray


class SiteWorld:
    """The site's ground motion, block by block: traffic, trains' responses, site noise.

    The world half of the installation (``ground_propagation`` runs it live): the ground
    velocity at every channel, z up, m/s, at the model rate, before any transducer. The
    trains' responses are computed when the stream first reaches them (or ahead:
    :meth:`prefetch`, or :meth:`compute_train` in a worker and :meth:`store_train`); the
    site noise of channel c is a pure function of ``[site.seed, c, 0]`` and the position, so
    any cut into blocks gives the same samples.

    Parameters
    ----------
    scenario : Scenario, path, name, mapping or None
    duration : float, s
        Horizon of the traffic (trains starting before it).
    progress : callable(fraction, message) or None
    """

    def __init__(self, scenario, duration, progress=None):
        """Build the channels, the traffic, the chain and the noise sources."""
        from railvib_ros.site import traffic
        from railvib_ros.chain import hybrid
        scn = hybrid.load(scenario)
        if not (np.isfinite(duration) and duration > 0):
            raise ValueError(f"duration = {duration} s must be finite and > 0")
        self.scenario, self.duration = scn, float(duration)
        self.progress = progress or (lambda frac, msg: None)
        self.channels = site_channels(scn)
        self.trains = traffic.trains(scn, duration)
        # z up: the hybrid model's vertical is downward positive, its x, y are REP 103
        self.signs = np.array([-1.0 if ch.component == "z" else 1.0
                               for ch in self.channels])
        self.fs = float(scn.sample_rate)
        v = scn.values
        self.base = hybrid.Chain(scn)
        self.shared = {"ballast.equivalent_stiffness": float(self.base.keq),
                       "ballast.equivalent_damping": float(self.base.ceq)}
        # every train's straight track within the ground's reach (ConfigError naming
        # ground.table_max_distance), before any train is computed: the circle and laps of
        # a long train are only known here
        from railvib_ros.track.model import straight_sleeper_x
        self._geometries = {}   # straight sleeper positions (bytes) -> array
        for veh in sorted({tr.vehicle for tr in self.trains}):
            first = next(tr for tr in self.trains if tr.vehicle == veh)
            chain = hybrid.Chain(traffic.train_scenario(scn, first, self.shared))
            xs = straight_sleeper_x(chain.track, chain.laps)
            self._geometries.setdefault(xs.tobytes(), xs)
        seed = int(v["site.seed"])
        self.site_noise = [None if v["site.noise"] == "none" else ins.NoiseSource(
            lambda f: ins.site_noise_psd(f, v["site.noise"]), self.fs, [seed, c, 0])
            for c in range(len(self.channels))]
        self.pos = 0
        self._parts = {}     # train index -> (i0, z-up velocity (n, n_ch))
        self.train_ends = {}
        self.train_events = {}   # train index -> its impacts (times from its start)
        self._train_meta = {}    # train index -> (n forces, defect labels, passage time)
        self.timings = {"trains": 0.0}
        self._lock = threading.Lock()     # timings, from the threads of compute_trains

    def prepare(self):
        """Fill the disk cache of the ground responses of every train geometry; return s.

        One geometry per straight track (the single cars on the configured circle share
        one; each whole train has its own): its exact-distance mobilities (receivers on a
        line parallel to the track: the line kernel, :meth:`hybrid.Chain.line_convolver`),
        minutes on a cold cache (a whole train: 1-2 min), read in about a second once
        cached. The live world calls this before its clock starts, so that its worker,
        computing each train ``LOOKAHEAD`` s ahead, only reads them.
        """
        t0 = _time.perf_counter()
        offsets = np.asarray(self.scenario.ballast.load_offsets, dtype=float)
        for xs in self._geometries.values():
            if self.base.line_convolver(self.fs, xs, offsets) is None:
                self.base._grid_mobility(self.fs, xs, offsets)
        return _time.perf_counter() - t0

    def compute_train(self, k):
        """Return train ``k``'s response and truth (for :meth:`store_train`); no state change.

        ``(i0, v z up (n, n_ch), n forces, events, defect labels, passage time)``.

        Safe to call from a worker thread while the stream advances (:meth:`store_train`
        then makes it known; a train the stream reaches first is computed in line).
        """
        t0 = _time.perf_counter()
        tr = self.trains[k]
        self.progress(min(0.99, tr.time / self.duration),
                      f"train {k + 1}/{len(self.trains)}: {tr.vehicle} at "
                      f"{tr.speed:g} m/s, t = {tr.time:g} s")
        vel, n_t, events, labels, passage = train_velocity(self.base, self.scenario, tr,
                                                           self.shared)
        with self._lock:
            self.timings["trains"] += _time.perf_counter() - t0
        return int(round(tr.time * self.fs)), vel * self.signs, n_t, events, labels, passage

    def compute_trains(self, ks=None, workers=2):
        """Compute and store the trains ``ks`` (default: all) on up to ``workers`` threads.

        The longest records first (a whole train's track model is most of the site's
        work; it releases the interpreter, as the FFTs do). Each train is a pure function
        of the scenario, so the samples are those computed in line (test). Memory: the
        working set of two trains at once (a whole train's: up to ~1.5 GB).
        """
        from railvib_ros.site import traffic
        from railvib_ros.util import parallel as _parallel
        ks = [k for k in (range(len(self.trains)) if ks is None else ks)
              if k not in self.train_ends]
        support = (self.base.keq, self.base.ceq)
        length = {k: traffic.record_seconds(self.scenario, self.trains[k].speed,
                                            self.trains[k], support) for k in ks}
        order = sorted(ks, key=lambda k: -length[k])
        for k, part in zip(order, _parallel.thread_map(self.compute_train, order, workers)):
            self.store_train(k, part)

    def store_train(self, k, part):
        """Make a :meth:`compute_train` result known to the stream (first one wins)."""
        if k not in self.train_ends:
            i0, vel, n_t, events, labels, passage = part
            self._parts[k] = (i0, vel)
            self.train_events[k] = tuple(events)
            self.train_ends[k] = self.trains[k].time + (n_t - 1) / self.fs
            self._train_meta[k] = (int(n_t), tuple(labels), float(passage))

    def train_truth(self, k):
        """Return the :class:`TrainTruth` of train ``k`` (computing the train if need be)."""
        self._train(k)
        from railvib_ros.site import traffic
        tr = self.trains[k]
        n_t, labels, passage = self._train_meta[k]
        return TrainTruth(k, tr, traffic.train_scenario(self.scenario, tr, self.shared),
                          tr.time, self.train_ends[k], n_t, self.fs, passage, labels,
                          self.train_events[k])

    def _train(self, k):
        if k not in self.train_ends:
            self.store_train(k, self.compute_train(k))
        return self._parts[k]

    def trains_due(self, end):
        """Return the indices of the trains that start before model sample ``end``."""
        return {k for k, tr in enumerate(self.trains) if int(round(tr.time * self.fs)) < end}

    def prefetch(self, seconds):
        """Compute the responses of the trains starting within ``seconds`` of the stream."""
        for k in self.trains_due(self.pos + seconds * self.fs):
            self._train(k)

    def truth(self, start, n):
        """Return the ground truth (n, n_ch) m/s, z up, of model samples [start, start + n)."""
        out = np.zeros((n, len(self.channels)))
        for k, tr in enumerate(self.trains):
            if int(round(tr.time * self.fs)) >= start + n:
                break
            if k in self.train_ends and self._parts[k][1].shape[0] == 0:
                continue   # passed
            i0, vel = self._train(k)
            a, b = max(start, i0), min(start + n, i0 + vel.shape[0])
            if a < b:
                out[a - start:b - start] += vel[a - i0:b - i0]
        for c, src in enumerate(self.site_noise):
            if src is not None:
                out[:, c] += src.segment(start, n)
        return out

    def warm_noise(self, ahead, budget=None):
        """Make the site noise frames sample ``pos + ahead`` needs, at most ``budget``.

        Off the latency path (the live world calls it after publishing a block, and once
        before its clock starts): a new noise frame of every channel, ~2 ms each, every
        16.4 s would else land on one block. Returns the frames made.
        """
        return _warm(self.site_noise, self.pos + int(ahead), budget)

    def advance(self, n):
        """Return the ground truth of the next ``n`` model samples; forget passed trains."""
        start, n = self.pos, int(n)
        out = self.truth(start, n)
        self.pos += n
        for k, (i0, vel) in list(self._parts.items()):
            if i0 + vel.shape[0] <= self.pos:
                self._parts[k] = (i0, vel[:0])   # the stream has passed it
        return out


def _warm(sources, sample, budget):
    """:meth:`instruments.NoiseSource.warm` of ``sources`` (None skipped), up to ``budget``."""
    made = 0
    for src in sources:
        if src is not None and (budget is None or made < budget):
            made += src.warm(sample)
    return made


def station_channels(channels, station):
    """Return the indices of ``channels`` (:class:`SiteChannel`) of station ``station``.

    Raises ValueError naming the station and the site's stations when it has none.
    """
    idx = [c for c, ch in enumerate(channels) if ch.station == station]
    if not idx:
        names = sorted({ch.station for ch in channels})
        raise ValueError(f"station = {station!r} has no receivers: must be one of "
                         f"site.stations ({', '.join(names)})")
    return idx


class StationRecorder:
    """One recorder of the site, fed the ground truth block by block (a device).

    Its channels' instrument chain: misorientation (on the ground motion) → sensor +
    self-noise (seed ``[site.seed, c, 1]``, c the site channel index) → hum, polarity →
    digitiser (FIR, clock, ADC) → dropouts, spikes, dead, stuck. Every stage acts on each
    channel alone (a triaxial sensor's three channels together), so the recorders of the
    stations together give the samples of one recorder of every channel (test).

    Parameters
    ----------
    scenario : Scenario
    channels : tuple of SiteChannel
        All channels of the site (:func:`site_channels`).
    select : sequence of int or None
        Site channel indices of this recorder (None: all).
    fs : float, Hz
        Model rate of the truth it is fed.
    """

    def __init__(self, scenario, channels, select, fs):
        """Build the per-channel state of the selected channels."""
        v = scenario.values
        self.index = list(range(len(channels))) if select is None else [int(c) for c in select]
        self.channels = tuple(channels[c] for c in self.index)
        self.fs = float(fs)
        local = {c: j for j, c in enumerate(self.index)}
        # the site's faults on site channels; spikes are drawn per fault of the whole list
        every = site_faults(scenario)
        for ft in every:
            if ft.kind == "spike" and not 0 < ft.amplitude <= 1:
                raise ValueError(f"faults.amplitudes = {ft.amplitude} for a spike: must be "
                                 "in (0, 1], a fraction of full scale")
        self.faults = tuple(ins.Fault(ft.kind, local[ft.channel], ft.start, ft.duration,
                                      ft.amplitude, ft.frequency)
                            for ft in every if ft.channel in local)
        self.frames = triaxial_frames(self.channels)
        seed = int(v["site.seed"])
        self.self_noise = []
        for c, ch in zip(self.index, self.channels):
            sensor = ch.sensor
            use = v["site.self_noise"] and not isinstance(sensor, ins.Ideal)
            self.self_noise.append(ins.NoiseSource(
                lambda f, s=sensor: s.self_noise_psd(f) * np.abs(s.response(f)) ** 2,
                self.fs, [seed, c, 1]) if use else None)
        # the channels of one sensor filtered together: one sosfilt over their columns
        # (per column the arithmetic of a channel alone; its sections made once): a
        # 25-channel station 7-13x less CPU per block (bench_das --part site-array)
        self._sensors = []     # [sensor, columns, its sections or None (Ideal), state]
        for c, ch in enumerate(self.channels):
            g = next((g for g in self._sensors if g[0] == ch.sensor), None)
            if g is None:
                sos = None if isinstance(ch.sensor, ins.Ideal) else ch.sensor.sos(self.fs)
                self._sensors.append([ch.sensor, [c], sos, None])
            else:
                g[1].append(c)
        dig = channels[0].digitiser
        self.dig = ins.DigitiserStream(dig, self.fs, len(self.channels))
        self.count_faults = ins.CountFaults(every, dig.max_count, seed, dig.sample_rate,
                                            channels=self.index)
        self.timings = {"instruments": 0.0}

    def record(self, start, truth):
        """Record model samples [start, start + n) of ``truth`` (n, n_selected) m/s, z up.

        Returns the :class:`SiteBlock` (its recorder samples lag by the FIR's delay).
        """
        from scipy import signal
        t1 = _time.perf_counter()
        n = truth.shape[0]
        times = (start + np.arange(n)) / self.fs
        ground = ins.apply_ground_faults(self.faults, truth.copy(), times,
                                         triaxial=self.frames)
        volts = np.empty_like(ground)
        for g in self._sensors:
            sensor, cols, sos, zi = g
            if sos is None:
                volts[:, cols], g[3] = sensor.apply(ground[:, cols], self.fs, zi)
            else:
                zi = np.zeros((sos.shape[0], 2, len(cols))) if zi is None else zi
                volts[:, cols], g[3] = signal.sosfilt(sos, ground[:, cols], axis=0, zi=zi)
        for c, src in enumerate(self.self_noise):
            if src is not None:
                volts[:, c] += src.segment(start, n)
        ins.apply_volt_faults(self.faults, volts, times)
        block = self._block(self.dig.process(volts), start, truth)
        self.timings["instruments"] += _time.perf_counter() - t1
        return block

    def warm_noise(self, sample, budget=None):
        """Make the self-noise frames model sample ``sample`` needs (as SiteWorld's)."""
        return _warm(self.self_noise, sample, budget)

    def finish(self, start):
        """Flush the digitiser; return the last :class:`SiteBlock` (no new truth)."""
        return self._block(self.dig.finish(), start, np.zeros((0, len(self.channels))))

    def _block(self, d, start, truth):
        counts, valid = self.count_faults.apply(d.counts, d.true_times)
        return SiteBlock(start, truth, ins.Digitised(counts, d.clipped, d.fs, d.true_times,
                                                     d.clock_times), valid)


class SiteStream:
    """A continuous site computed block by block: the world and one recorder of every channel.

    :class:`SiteWorld` (the ground truth) fed into a :class:`StationRecorder` of all
    channels; the blocks of any cut give the same samples. :func:`run_site` is this
    stream in one block; the live graph runs the same two objects in separate processes
    (ground_propagation the world, one instruments process per station).

    Parameters
    ----------
    scenario : Scenario, path, name, mapping or None
    duration : float, s
        Horizon of the traffic (trains starting before it).
    progress : callable(fraction, message) or None
    """

    def __init__(self, scenario, duration, progress=None):
        """Build the world and the recorder."""
        self.world = SiteWorld(scenario, duration, progress)
        w = self.world
        self.scenario, self.duration, self.progress = w.scenario, w.duration, w.progress
        self.channels, self.trains, self.fs = w.channels, w.trains, w.fs
        self.recorder = StationRecorder(w.scenario, w.channels, None, w.fs)
        self.faults = site_faults(w.scenario)

    # the world's trains and truth
    compute_train = property(lambda self: self.world.compute_train)
    store_train = property(lambda self: self.world.store_train)
    train_truth = property(lambda self: self.world.train_truth)
    prefetch = property(lambda self: self.world.prefetch)
    truth = property(lambda self: self.world.truth)
    pos = property(lambda self: self.world.pos)
    train_ends = property(lambda self: self.world.train_ends)
    train_events = property(lambda self: self.world.train_events)

    @property
    def timings(self):
        """Seconds spent per stage: ``trains`` (the world), ``instruments`` (the recorder)."""
        return {**self.world.timings, **self.recorder.timings}

    def advance(self, n):
        """Compute the next ``n`` model samples; return the :class:`SiteBlock`."""
        start = self.world.pos
        return self.recorder.record(start, self.world.advance(n))

    def finish(self):
        """Flush the digitiser; return the last :class:`SiteBlock` (no new truth)."""
        return self.recorder.finish(self.world.pos)


_WORKER_WORLDS = _cache.Memo(1, "the worker's site world (scenario digest, duration)")
_WORKER_FIBRES = _cache.Memo(1, "the worker's site DAS fibre (scenario digest, duration)")


def compute_train_in_worker(values, duration, k, das=False):
    """:meth:`SiteWorld.compute_train` of train ``k``, for a worker process.

    ``values``: the scenario's parameters (``Scenario.values``, picklable). The stream (its
    chain and impulse responses) is built once per process and scenario (one kept:
    ``_WORKER_WORLDS``). ``das``: return ``(part, (j0, ε̇))``, the train's fibre strain
    rate too (:meth:`railvib_ros.chain.das.SiteDas.train_part`).
    """
    from railvib_ros.config import scenario_from_parameters
    scn = scenario_from_parameters(dict(values))
    key = (scn.digest, float(duration))
    world = _WORKER_WORLDS.get(key, lambda: SiteWorld(scn, duration))
    part = world.compute_train(k)
    if not das:
        return part
    from railvib_ros.chain import das as das_mod
    # of this world (it holds it: the id is not reused while the entry lives)
    fibre = _WORKER_FIBRES.get((key, id(world)), lambda: das_mod.SiteDas(world, record=False))
    return part, fibre.train_part(k)


def run_site(scenario, duration, progress=None):
    """Compute a continuous site of ``duration`` s; return a :class:`SiteRecord`.

    Parameters
    ----------
    scenario : Scenario, path, name, mapping or None
        See :func:`railvib_ros.chain.hybrid.load`.
    duration : float, s
        > 0.
    progress : callable(fraction, message) or None

    Notes
    -----
    :class:`SiteStream` in one block (then flushed), its trains computed two at a time
    (:meth:`SiteWorld.compute_trains`): a stream fed in blocks gives the same samples.
    """
    t0 = _time.perf_counter()
    st = SiteStream(scenario, duration, progress)
    st.world.compute_trains()          # two at a time (two cores)
    blocks = [st.advance(int(round(duration * st.fs))), st.finish()]
    d = ins.Digitised(*(np.concatenate([getattr(b.digitised, k) for b in blocks])
                        for k in ("counts", "clipped")), st.channels[0].digitiser.sample_rate,
                      *(np.concatenate([getattr(b.digitised, k) for b in blocks])
                        for k in ("true_times", "clock_times")))
    valid = np.concatenate([b.valid for b in blocks])
    timings = dict(st.timings, total=_time.perf_counter() - t0)
    st.progress(1.0, "done")
    ends = tuple(st.train_ends[k] for k in range(len(st.trains)))
    events = tuple(st.train_events[k] for k in range(len(st.trains)))
    return SiteRecord(st.scenario, float(duration), st.fs, blocks[0].truth, d, valid,
                      st.channels, st.trains, ends, st.faults,
                      st.scenario.values["site.start_time"], timings, events)
