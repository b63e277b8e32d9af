"""The offline hybrid chain: scenario → track forces → ground velocity → one-third octaves.

``predict(config)`` runs the three calculations of the paper (§6): smooth track with axle
loads ("smooth": quasi-static + sleeper passing), rough track without axle loads
("unevenness"), rough track with axle loads ("total"); for each it unwraps the circular
track forces onto the straight track (§7.1), windows them (Hann for smooth, Tukey 60 % flat
for unevenness and total, §7.2, from ``analysis.*``), forms S_vv = |Σ_i Y_i F̃_i|²/T at every
receiver (:mod:`railvib_ros.chain.coupling`) and reduces it to band levels
(:func:`railvib_ros.analysis.octave.band_levels`).

Ground response (one for spectrum and time series)
--------------------------------------------------
The ground model is evaluated at the *exact* load-point distances of the geometry
(:func:`coupling.direct_sleeper_mobility`, 2080 distances for the reference case, cached on
disk keyed by ground, grid and geometry) on the impulse grid fs/n_taps (0.25 Hz for
``IMPULSE_SECONDS`` = 4 s) up to ``ground.table_max_frequency``, tapered above the highest
band (:meth:`Chain.taper`). The impulse responses h are one whole period of its inverse DFT
(:func:`coupling.impulse_from_mobility`), stored ``IMPULSE_LEAD_SECONDS`` late; the spectral
transfer at the DFT bins is the transform of that same h
(:func:`coupling.transfer_from_impulse`), i.e. the exact values interpolated in frequency by
time limitation, which is linear in Y with distance-independent weights.

Spectral sampling: the windowed forces are zero-padded to :meth:`Chain.n_fft` (record +
IMPULSE_SECONDS) before the DFT, so Σ_i Y_i F̃_i is the spectrum of the whole response to
them, which outlasts the record by the propagation time and the hysteretic tail. The band
levels are the band energy of the whole response over the averaging time.

Averaging time: band mean squares are the band energy divided by the passage time of the
vehicle (``analysis.averaging: passage``: ``TrackResult.passage_time``, train length /
speed) or by the record length (``record``); every result states it.

Velocity time series: v(t) = Σ_i (h_i ∗ F_i)(t) with the *unwindowed* forces (what a
geophone records; :func:`railvib_ros.chain.coupling.convolve`), same length as the force record
(the response after the last force sample is not kept), aligned in time, positive downward
(the nodes flip to z-up). The energy at the ends of the period of h, where its aliasing
lands, is reported (``Prediction.impulse_losses``, ~1e-7). Streaming (nodes) with the same
h has a latency of the lead. The unwrapped record starts (and ends) with the train on the
track, i.e. with a step of the static loads: off the track the unwindowed time series shows
a start transient (≈ 0.05 mm/s at 32 m within the first 0.5 s on the reference case, a
third of the pass-by peak there). The band levels window the *forces*: the spectral path
here, and in the node graph the analysis stream ``geophones/analysis`` (the whole response
to the windowed forces, computed offline by :func:`coupling.convolve` of the padded
windowed forces), which has exactly the band levels of the spectral path. Windowing the
velocity record (``geophones/velocity``) does *not* remove the transient band by band: off
the track the smooth field differs from the spectral path by up to ~60 dB at 8-32 m. For
band levels, window the forces (or take ``geophones/analysis``), not the velocity record.

The effective sleeper mobilities depend only on the geometry: computed once per prediction
(in a thread, while the track model runs the other excitations) and shared by the three
excitations. The history of these choices is in docs/design.md.
"""

import dataclasses
import threading
import time as _time
from dataclasses import dataclass

import numpy as np

from railvib_ros.chain import coupling
from railvib_ros.io import cache
from railvib_ros.util import parallel as _parallel
from railvib_ros.analysis.octave import BandLevels, band_levels, third_octave_bands

__all__ = ["ForceRecord", "Chain", "force_record", "load", "EXCITATIONS", "IMPULSE_SECONDS",
           "IMPULSE_LEAD_SECONDS", "impulse_lead", "spectral_length"]

EXCITATIONS = ("smooth", "unevenness", "total")
IMPULSE_SECONDS = 4.0
"""Length of the impulse responses, s: one period of the response on a 0.25 Hz grid.

The slowest wave (≈110 m/s) crosses 100 m in 0.9 s; the rest of the period holds the slowly
decaying hysteretic tail, so that little is aliased (2 s: up to 0.4 dB against direct
evaluation off the track at 1-2 Hz; 4 s: ≤ 0.2 dB, docs/validation.md).
"""
IMPULSE_LEAD_SECONDS = 0.25
"""Part of the (acausal, hysteretic) impulse responses kept before t = 0, s.

h is stored delayed by this much: offline :func:`coupling.convolve` shifts back, streaming
(nodes) has this latency. The precursor (≈8 % of the energy of the nearest sleeper's
response at 0 m) must not wrap round onto the end of the period of h; with 0.25 s the
energy before −0.125 s is ~1e-7 of the total.
"""


def load(config=None, overrides=None):
    """Return a validated Scenario from a Scenario, a path/name, a mapping or None.

    ``None`` is the built-in default (``config/soft_passenger.yaml``).
    """
    from railvib_ros.config import Scenario, load_scenario
    if isinstance(config, Scenario):
        return config.with_overrides(overrides) if overrides else config
    return load_scenario(config, overrides)


@dataclass(frozen=True)
class ForceRecord:
    """Forces of the sleepers of the straight (unwrapped) track on the ground.

    Attributes
    ----------
    time : (n_t,) s
    forces : (n_t, n_s) N
        Total force of each sleeper on the ground, downward (compression) positive; split
        equally over ``load_offsets``.
    sleeper_x : (n_s,) m
        Track-frame x of the sleepers.
    load_offsets : (n_lp,) m
        Lateral offsets y of the load points of every sleeper.
    fs : float
        Hz.
    passage_time : float
        s, train length / speed.
    excitation : str
        "smooth", "unevenness" or "total".
    events : tuple of railvib_ros.track.defects.Event
        The defect impacts of this record (ground truth), times from its first sample.
    defects : tuple of str
        Labels of the defects of the scenario that act on this record.
    """

    time: np.ndarray
    forces: np.ndarray
    sleeper_x: np.ndarray
    load_offsets: np.ndarray
    fs: float
    passage_time: float
    excitation: str
    events: tuple = ()
    defects: tuple = ()

    @property
    def record_time(self):
        """Return the record length n_t / fs, s."""
        return self.forces.shape[0] / self.fs


class Chain:
    """The physics objects of one scenario, built once and shared by its excitations.

    Parameters
    ----------
    scenario : Scenario
    table : MobilityTable or None
        A precomputed ground table (else built, from the disk cache when present).
    progress : callable(fraction, message) or None
    """

    def __init__(self, scenario, table=None, progress=None):
        """Build the ground, the equivalent support, the track and the vehicle."""
        self.scenario = scenario
        self._progress = progress or (lambda frac, msg: None)
        self.timings = {}
        t0 = _time.perf_counter()
        self.ground = scenario.layered_ground()
        self.keq, self.ceq = scenario.equivalent_support(self.ground)
        self.track = scenario.track_params(self.keq, self.ceq)  # sized for the train
        self.vehicle = scenario.vehicle_params()
        self.laps = scenario.simulation_laps(self.track)
        self._check_reach()
        self.timings["support"] = _time.perf_counter() - t0
        self._table = table
        # per record geometry, for the chain's lifetime (docs/design.md, "Caching"): h,
        # the spectral transfers and the transforms of h (spectra_cache)
        self._responses = cache.Memo(8, "impulse responses (h, losses) by geometry")
        self._transfers = cache.Memo(8, "spectral transfers by record length and geometry")
        self._spectra = cache.Memo(8, "transforms of impulse responses by use")
        self._line = cache.Memo(2, "line convolvers by layout")
        self._want_velocity = False

    def _check_reach(self):
        """Refuse a straight track whose load points lie beyond the ground's reach.

        The circle and laps may have been enlarged for a train (config's check saw the
        configured ``track.n_bays`` and ``simulation.laps``); checked here, before any track
        or ground work, with the sized ones.
        """
        from railvib_ros.config import ConfigError
        scn = self.scenario
        half = 0.5 * (self.laps + 1) * self.track.circumference
        rmax = scn.ground.table_max_distance
        for i, (x, y) in enumerate(scn.receivers.xy):
            far = max(np.hypot(abs(x) + half, y - o) for o in scn.ballast.load_offsets)
            if far > rmax:
                raise ConfigError(
                    f"ground.table_max_distance = {rmax!r} m: receiver {i} at x = {x:g} m, "
                    f"y = {y:g} m is {far:.1f} m from the farthest load point of the "
                    f"{2 * half:.1f} m straight track of this train ({self.track.n_bays} bays "
                    f"sized for it, {self.laps} laps); raise it to >= {np.ceil(far):.0f} m")

    @property
    def components(self):
        """Receiver components computed, ``receivers.components`` (x, y, z order)."""
        return tuple(getattr(self.scenario.receivers, "components", ("z",)))

    def split_channels(self, a, axis=-1):
        """Split receiver channels (j·n_c + c) into a dict component → (…, n_rec, …)."""
        comps = self.components
        a = np.moveaxis(np.asarray(a), axis, -1)
        return {c: np.moveaxis(a[..., i::len(comps)], -1, axis) for i, c in enumerate(comps)}

    def table_freqs(self):
        """Frequency grid of the ground table, Hz: step, 2·step, ... ≤ max frequency."""
        g = self.scenario.ground
        n = int(np.floor(g.table_max_frequency / g.table_frequency_step + 1e-9))
        return np.arange(1, n + 1) * g.table_frequency_step

    @property
    def table(self):
        """Return the ground mobility table (computed or read from the cache on first use)."""
        if self._table is None:
            from railvib_ros.ground.table import MobilityTable
            t0 = _time.perf_counter()
            self._progress(0.0, "ground mobility table")
            g = self.scenario.ground
            self._table = MobilityTable.build(self.ground, self.table_freqs(),
                                              distances=g.table_distances,
                                              load_diameter=g.load_diameter, cache=True)
            self.timings["table"] = _time.perf_counter() - t0
        return self._table

    def force_record(self, excitation):
        """Return the :class:`ForceRecord` of one excitation (runs the track model)."""
        from railvib_ros.track.model import simulate
        if excitation not in EXCITATIONS:
            raise ValueError(f"excitation = {excitation!r}; expected one of {EXCITATIONS}")
        from railvib_ros.track.defects import describe
        scn = self.scenario
        rough = excitation in ("unevenness", "total")
        loaded = excitation != "unevenness"
        # defects act with the axle loads (smooth, total): without them the Hertz contact
        # carries nothing to impact with, and a void never closes; an impact (flat, dip,
        # joint) is resolved at defects.contact_sample_rate and the sleeper forces are
        # decimated to the stream rate
        from railvib_ros.track.defects import VoidedSleeper
        defects = scn.defects() if loaded else ()
        extra = {"defects": defects} if defects else {}
        # the internal rate is the scenario's, whichever excitation: the unevenness alone
        # drops the defects, but its Hertz contact still opens and closes (without the axle
        # loads the wheels are off the rail 99.9 % of the time in soft_passenger_wheel_flat)
        # and those short contacts want the impact rate and its anti-alias decimation too
        # (sleeper forces at 1/6000 s point-sampled: 1.1 % rms from half that step; at
        # 20 kHz decimated: 0.15 %). simulate's own default step honours the mode cut-off.
        if any(not isinstance(d, VoidedSleeper) for d in scn.defects()):
            extra["contact_fs"] = scn.values["defects.contact_sample_rate"]
        t0 = _time.perf_counter()
        res = simulate(self.track, self.vehicle, speed=scn.speed, laps=self.laps,
                       unevenness=scn.unevenness() if rough else None,
                       static_loads=loaded, fs=scn.sample_rate, **extra)
        forces, sleeper_x = res.unwrap()
        self.timings["track_" + excitation] = _time.perf_counter() - t0
        n_t = forces.shape[0]
        passage = getattr(res, "passage_time", None)
        if passage is None:
            passage = scn.train_length / scn.speed
        return ForceRecord(time=np.arange(n_t) / scn.sample_rate, forces=forces,
                           sleeper_x=np.asarray(sleeper_x, dtype=float),
                           load_offsets=np.asarray(scn.ballast.load_offsets, dtype=float),
                           fs=float(scn.sample_rate), passage_time=float(passage),
                           excitation=excitation, events=tuple(res.events()),
                           defects=describe(defects))

    def superposes(self):
        """Return True if the vehicle/track model of the scenario is linear.

        Linear contact springs (the paper's, tension allowed) and no defect (an impact or a
        void is a nonlinear support): then the response to the loads and the unevenness
        together is the sum of the responses to each (:meth:`superposed`).
        """
        return self.vehicle.contact == "linear" and not self.scenario.defects()

    def superposed(self, smooth, unevenness):
        """Return the "total" :class:`ForceRecord` as ``smooth`` + ``unevenness``.

        Exact for a linear model (:meth:`superposes`; to rounding, test_hybrid); the two
        records must come from the same time grid and sleepers.
        """
        if not self.superposes():
            raise ValueError("superposed: the scenario's vehicle/track model is not linear "
                             "(Hertz contact or defects): run the total excitation")
        if (smooth.forces.shape != unevenness.forces.shape
                or not np.array_equal(smooth.sleeper_x, unevenness.sleeper_x)):
            raise ValueError(f"superposed: records of shapes {smooth.forces.shape} and "
                             f"{unevenness.forces.shape} (or other sleepers) do not add")
        return dataclasses.replace(smooth, forces=smooth.forces + unevenness.forces,
                                   excitation="total", events=(), defects=())

    def bands(self):
        """Return the one-third octave bands of ``analysis.band_min`` … ``band_max``."""
        a = self.scenario.analysis
        return third_octave_bands(a.band_min, a.band_max)

    def impulse_lead(self, fs):
        """Return the samples kept before t = 0 in :meth:`impulse_responses` (the latency)."""
        return impulse_lead(fs)

    def n_fft(self, rec):
        """DFT length of the spectral path: record + impulse-response length (a fast size).

        The windowed forces are zero-padded by IMPULSE_SECONDS, so that the DFT product
        Σ_i Y_i F̃_i is the spectrum of the whole response to them (the response after the
        record does not wrap round onto its start) and equals the spectrum of the velocity
        time series :func:`coupling.convolve` computes from the same windowed forces.
        """
        return spectral_length(rec.forces.shape[0], rec.fs)

    def _n_f(self, rec):
        """Bins kept: up to the upper edge of the highest band (within the table)."""
        top = self.scenario.ground.table_max_frequency
        return coupling.record_freqs(self.n_fft(rec), rec.fs,
                                     min(self.bands().upper[-1], top)).size

    def taper(self):
        """Return the cos² roll-off of the responses to zero, Hz: above the highest band."""
        top = self.scenario.ground.table_max_frequency
        edge = float(self.bands().upper[-1])
        return (edge if 0.9 * top < edge < top else 0.9 * top), top

    def _grid_key(self, fs, sleeper_x, load_offsets):
        """Return ``(key, f, sel, inputs)``: the key of :meth:`_grid_mobility`, grid, bins.

        ``f`` is :func:`coupling.impulse_grid` (Hz), ``sel`` the bins evaluated; the key
        is :data:`SLEEPER_MOBILITY`'s of ``inputs``, everything the mobilities depend on.
        """
        n_taps = int(round(IMPULSE_SECONDS * fs))
        f = coupling.impulse_grid(fs, n_taps)
        sel = (f > 0) & (f <= self.scenario.ground.table_max_frequency)
        rxy = np.asarray(self.scenario.receivers.xy, dtype=float)
        parts = (self.ground.digest(), f[sel], np.asarray(sleeper_x, dtype=float),
                 np.asarray(load_offsets, dtype=float), rxy,
                 float(self.scenario.ground.load_diameter))
        # vertical only: the key (and values) of earlier versions
        comps = self.components
        inputs = parts if comps == ("z",) else parts + comps
        return SLEEPER_MOBILITY.key(*inputs), f, sel, inputs

    def _grid_mobility(self, fs, sleeper_x, load_offsets):
        """Effective sleeper mobilities on :func:`coupling.impulse_grid`, exact distances.

        The ground model is evaluated at the exact load-point distances of this geometry
        (no interpolation in distance or frequency) on the impulse grid, for 0 < f <=
        ``ground.table_max_frequency`` (zero elsewhere); cached on disk, keyed by the ground,
        the grid and the geometry (and the components, if not vertical only).

        Receiver channels: shape (n_f, n_rec·n_c, n_s), channel j·n_c + c is component
        :attr:`components` [c] of receiver j (n_c = 1: the receivers themselves).
        """
        _, f, sel, inputs = self._grid_key(fs, sleeper_x, load_offsets)
        d = self.scenario.ground.load_diameter
        rxy = np.asarray(self.scenario.receivers.xy, dtype=float)
        comps = self.components
        fe = f[sel]
        # two frequency ranges of about equal cost (the wavenumber range grows with f above
        # ~100 Hz), one per core: the ground kernels release the GIL (BLAS, numpy)
        split = fe <= 0.6 * fe[-1]
        ranges = [m for m in (split, ~split) if m.any()]

        def ground_mobility(r):
            return np.concatenate(_parallel.thread_map(
                lambda m: self.ground.mobility(fe[m], r, d), ranges))

        def ground_mobilities(r):
            # vertical and radial from one stiffness solve per range
            parts = _parallel.thread_map(
                lambda m: self.ground.mobilities(fe[m], r, d, ("z", "r")), ranges)
            return {c: np.concatenate([p[c] for p in parts]) for c in ("z", "r")}

        def compute():
            if comps == ("z",):
                return {"y": coupling.direct_sleeper_mobility(ground_mobility, sleeper_x,
                                                              load_offsets, rxy, fe.size)}
            memo = {}

            def of(ground_component):
                def mobility(r):
                    if "z" not in memo:
                        memo.update(ground_mobilities(r))
                    return memo[ground_component]
                return mobility
            ys = [coupling.direct_sleeper_mobility(of("z" if c == "z" else "r"), sleeper_x,
                                                   load_offsets, rxy, fe.size, component=c)
                  for c in comps]
            y = np.stack(ys, axis=2)                       # (n_f, n_rec, n_c, n_s)
            return {"y": y.reshape(fe.size, -1, y.shape[-1])}
        arrays, _, _ = SLEEPER_MOBILITY.load_or_compute(
            inputs, compute, what=f"computing the ground mobilities at the exact load-point "
                                  f"distances ({fe.size} frequencies)")
        y = np.asarray(arrays["y"])
        full = np.zeros((f.size,) + y.shape[1:], dtype=complex)
        full[sel] = y
        return full

    def _ground_mobility(self, fe, component):
        """Return ``mobility(radii)`` → (n_fe, n_r) of the ground, "z" or "r", at ``fe`` Hz.

        Two frequency ranges of about equal cost, one per core (as :meth:`_grid_mobility`).
        """
        d = self.scenario.ground.load_diameter
        split = fe <= 0.6 * fe[-1]
        ranges = [m for m in (split, ~split) if m.any()]

        def mobility(r):
            return np.concatenate(_parallel.thread_map(
                lambda m: self.ground.mobility(fe[m], r, d, component=component), ranges))
        return mobility

    def line_impulse(self, fs, sleeper_x, load_offsets, line, components=("z",)):
        """Return ``(h_K, geometry)`` of the line fast path, or None if the line does not fit.

        :mod:`railvib_ros.chain.line_array`: the kernel of every lag of ``line`` (a
        :class:`~railvib_ros.chain.line_array.Line` parallel to the track) against the uniform
        ``sleeper_x``, the exact-distance ground mobility on the impulse grid (cached on disk,
        keyed by the ground, the grid and the geometry), made impulse responses as
        :meth:`impulse_responses` makes them (same taper and lead): h_K (n_taps, n_lags,
        n_c) for :class:`~railvib_ros.chain.line_array.LineConvolver`. Components in the core's
        frame (z downward positive; x, y the radial response's projections).
        """
        from railvib_ros.chain import line_array
        geo = line_array.line_geometry(line, sleeper_x)
        if geo is None:
            return None
        n_taps = int(round(IMPULSE_SECONDS * fs))
        f = coupling.impulse_grid(fs, n_taps)
        sel = (f > 0) & (f <= self.scenario.ground.table_max_frequency)
        fe = f[sel]
        comps = tuple(components)
        inputs = (self.ground.digest(), fe, geo.s0, geo.d_s, geo.n_s, geo.p, geo.q, line.x0,
                  line.y, line.n, np.asarray(load_offsets, dtype=float),
                  float(self.scenario.ground.load_diameter), *comps)

        def compute():
            ys = [line_array.kernel_mobility(
                self._ground_mobility(fe, "z" if c == "z" else "r"), geo, load_offsets,
                fe.size, c)[:, 0, :] for c in comps]
            return {"y": np.stack(ys, axis=1)}                 # (n_fe, n_c, n_lags)
        arrays, _, _ = LINE_KERNEL.load_or_compute(
            inputs, compute, what=f"computing the line kernel's ground mobilities "
                                  f"({geo.n_lags} lags, {fe.size} frequencies)")
        y = np.zeros((f.size, len(comps), geo.n_lags), dtype=complex)
        y[sel] = arrays["y"]
        h = coupling.impulse_from_mobility(y, fs, n_taps, taper=self.taper(),
                                           lead=self.impulse_lead(fs))
        return h, geo

    @staticmethod
    def _geometry(rec):
        """Return what h depends on in a record: its rate, sleepers and load points (a key)."""
        return (rec.fs, rec.sleeper_x.tobytes(), rec.load_offsets.tobytes())

    def impulse_key(self, fs, sleeper_x, load_offsets):
        """Return the key of :meth:`impulse_responses`: exactly what h depends on.

        ``(mobilities' key, n_taps, taper, lead)``: the digest of the exact-distance
        mobilities (:meth:`_grid_key`: ground, grid, sleepers, load points, receivers,
        components) and the length, taper and lead of h.
        """
        return (self._grid_key(fs, sleeper_x, load_offsets)[0],
                int(round(IMPULSE_SECONDS * fs)), self.taper(), self.impulse_lead(fs))

    def _impulse(self, rec):
        """Return h and its losses for a record's geometry (:data:`_IMPULSE_MEMO` or computed).

        h is one period of the inverse DFT of the exact-distance mobilities; the arrays
        are read-only (shared by the chains of one process).
        """
        mk = self.impulse_key(rec.fs, rec.sleeper_x, rec.load_offsets)
        n_taps, lead = mk[1], mk[3]
        self.timings["mobility"] = self.timings["impulse"] = 0.0

        def compute():
            t0 = _time.perf_counter()
            y = self._grid_mobility(rec.fs, rec.sleeper_x, rec.load_offsets)
            self.timings["mobility"] = _time.perf_counter() - t0
            t0 = _time.perf_counter()
            got = coupling.impulse_from_mobility(
                y, rec.fs, n_taps, taper=self.taper(), lead=lead, return_losses=True)
            for a in (got[0], *got[1].values()):
                a.setflags(write=False)
            self.timings["impulse"] = _time.perf_counter() - t0
            return got
        return _IMPULSE_MEMO.get(mk, compute)

    def spectra_cache(self, h, use):
        """Return the cache of the transforms of ``h`` for one use (``spectra`` of coupling).

        The dict :func:`coupling.convolve`, :func:`coupling.convolve_blocks` and
        :func:`coupling.transfer_from_impulse` keep h's transforms in (FFT size →
        transforms, one size at a time), one per ``use`` (a name: "record", the
        whole-record transforms of :meth:`transfer` and :meth:`velocity`; "blocks",
        those of block convolutions), so that the sizes of two uses do not evict each
        other. Keyed by the responses object: the entry holds ``h``, so its identity
        is not reused while the entry lives; 8 entries kept (:data:`Chain._spectra`).
        """
        return self._spectra.get((str(use), id(h)), lambda: (h, {}))[1]

    def transfer(self, rec):
        """Effective sleeper mobilities (n_f, n_rec, n_s) on the DFT bins of :meth:`n_fft`.

        The transform of :meth:`impulse_responses` at the bins k·fs/n_fft up to the upper edge
        of the highest band (within the table): the exact-distance ground mobility,
        interpolated in frequency by time limitation (linear in Y). Computed once per
        record geometry (length, sleepers) and reused by every excitation.
        """
        h, _ = self.impulse_responses(rec)

        def compute():
            t0 = _time.perf_counter()
            y = coupling.transfer_from_impulse(
                h, rec.fs, self.n_fft(rec), self._n_f(rec), self.impulse_lead(rec.fs),
                spectra=self.spectra_cache(h, "record"))
            self.timings["transfer"] = _time.perf_counter() - t0
            return y
        return self._transfers.get((rec.forces.shape[0],) + self._geometry(rec), compute)

    def impulse_responses(self, rec):
        """Return ``(h, losses)`` for the record's sleepers and the scenario receivers.

        h (n_taps, n_s, n_rec) m/(s·N) per sample, n_taps = IMPULSE_SECONDS·fs: one whole
        period of the inverse DFT of the exact-distance mobilities on the grid
        fs/n_taps (0.25 Hz at 1 kHz), h[m] the response at (m − lead)/fs with lead =
        :meth:`impulse_lead` (IMPULSE_LEAD_SECONDS); Y tapered (cos²) to zero over
        :meth:`taper`. ``losses``: energy at the ends of the period, see
        :func:`railvib_ros.chain.coupling.impulse_from_mobility`. Only ``rec.fs``,
        ``rec.sleeper_x`` and ``rec.load_offsets`` are used; the arrays are read-only.
        """
        return self._responses.get(self._geometry(rec), lambda: self._impulse(rec))

    def line_convolver(self, fs, sleeper_x, load_offsets, always=False):
        """Return the offline line fast path's convolver of the receivers, or None.

        A :class:`~railvib_ros.chain.line_array.LineConvolver` (double precision) of
        :meth:`line_impulse` for the scenario's receivers and components when they lie at
        z = 0 on a line parallel to the track (:func:`~railvib_ros.chain.line_array.find_line`)
        over uniform sleepers in a spacing ratio it takes
        (:func:`~railvib_ros.chain.line_array.line_geometry`) and, unless ``always``, it costs
        fewer flops than the direct sum (:func:`~railvib_ros.chain.line_array.cheaper_offline`).
        None: the direct path (:meth:`impulse_responses`). One per layout, two kept.
        """
        from railvib_ros.chain import line_array
        rec = self.scenario.receivers
        if np.any(np.asarray(rec.z, dtype=float) != 0.0):
            return None
        line = line_array.find_line(rec.xy)
        xs = np.asarray(sleeper_x, dtype=float)
        geo = None if line is None else line_array.line_geometry(line, xs)
        if geo is None or not (always or line_array.cheaper_offline(geo, len(self.components))):
            return None
        offsets = np.asarray(load_offsets, dtype=float)
        key = (float(fs), np.round(xs, 9).tobytes(), offsets.tobytes())

        def build():
            h, g = self.line_impulse(fs, xs, offsets, line, self.components)
            return line_array.LineConvolver(h, g, block=max(h.shape[0], 2048))
        with _LINE_LOCK:             # the trains of a site on two threads: one build
            return self._line.get(key, build)

    def receiver_velocity(self, rec, forces, path=None):
        """Return v (n_t, n_rec·n_c) m/s at the receivers of ``forces`` on ``rec``'s sleepers.

        The sum over the sleepers of the impulse responses (lead :meth:`impulse_lead`),
        channels j·n_c + c, z downward positive: by the line fast path
        (:meth:`line_convolver`) where it applies and is cheaper, else directly
        (:meth:`impulse_responses`, :func:`coupling.convolve_blocks` in blocks: the
        transforms of h stay one size whatever the record's length). ``path``: force
        ``"line"`` (ValueError if the receivers do not fit it) or ``"direct"``. Both give
        the same v to rounding (test_site). ``forces`` (n_t, n_s) N, ``rec`` a
        :class:`ForceRecord` (only its ``fs``, ``sleeper_x``, ``load_offsets`` used).
        """
        if path not in (None, "line", "direct"):
            raise ValueError(f"path = {path!r}: must be None, 'line' or 'direct'")
        lead = self.impulse_lead(rec.fs)
        conv = None if path == "direct" else self.line_convolver(
            rec.fs, rec.sleeper_x, rec.load_offsets, always=path == "line")
        if conv is not None:
            v = conv.convolve(forces, lead)
            return v.reshape(v.shape[0], -1)
        if path == "line":
            raise ValueError("path = 'line': the receivers are not on a line parallel to "
                             "the track at z = 0 over uniform sleepers (find_line, "
                             "line_geometry)")
        h, _ = self.impulse_responses(rec)
        return coupling.convolve_blocks(forces, h, lead=lead,
                                        spectra=self.spectra_cache(h, "blocks"))

    def averaging_time(self, rec):
        """Averaging time of the band mean squares, s (passage time or record length)."""
        if self.scenario.analysis.averaging == "record":
            return rec.record_time
        return rec.passage_time

    def band_levels(self, rec):
        """Return the :class:`BandLevels` of a force record by the spectral path."""
        t0 = _time.perf_counter()
        name, flat = self.scenario.analysis.window_for(rec.excitation)
        n_fft = self.n_fft(rec)
        freqs, s_vv = coupling.spectral_response(rec.forces, rec.fs, self.transfer(rec),
                                                 window=name, flat_fraction=flat, n_fft=n_fft)
        bands = self.bands()
        lv = band_levels(freqs, s_vv, bands, self.averaging_time(rec), n_fft / rec.fs)
        self.timings["spectral_" + rec.excitation] = _time.perf_counter() - t0
        # record_time: the analysed record, the response to the windowed forces (n_fft
        # samples), as OctaveBands.record_time of the analysis stream; not the force record
        return BandLevels(bands, lv, self.averaging_time(rec), n_fft / rec.fs, name,
                          flat if name == "tukey" else 0.0, "forces")

    def velocity(self, rec):
        """Return the velocity (n_t, n_rec) m/s (downward positive) of unwindowed forces."""
        h, _ = self.impulse_responses(rec)
        t0 = _time.perf_counter()
        v = coupling.convolve(rec.forces, h, lead=self.impulse_lead(rec.fs),
                              spectra=self.spectra_cache(h, "record"))
        self.timings["convolve_" + rec.excitation] = _time.perf_counter() - t0
        return v


SLEEPER_MOBILITY = cache.Computation("hybrid sleeper mobility, exact distances v2 (two ranges)",
                                     1)
"""On-disk entries of :meth:`Chain._grid_mobility` (its name is the key's first part as it
was before versions were declared: version 1 keeps those entries valid)."""
LINE_KERNEL = cache.Computation("line kernel mobility v1", 1)
"""On-disk entries of the line fast path's kernel mobilities (:meth:`Chain.line_impulse`)."""
IMPULSE_RESPONSES = cache.Computation("ground_propagation impulse responses", 4)
"""On-disk entries of :meth:`Chain.impulse_responses` (the ground_propagation node keeps
them, keyed by :meth:`Chain.impulse_key`; versions 1-3 were in the name)."""

_LINE_LOCK = threading.Lock()
"""One build of a line convolver at a time (a site's trains run on two threads)."""

_IMPULSE_MEMO = cache.Memo(4, "impulse responses (h, losses) by impulse_key")
"""In-process memo of :meth:`Chain.impulse_responses` across chains: 4 entries.

Keyed by :meth:`Chain.impulse_key`, exactly what h depends on. A campaign worker runs many
items of one geometry; it reads the mobilities from the disk cache and transforms them
once, not once per item. The arrays are read-only.
"""


def impulse_lead(fs):
    """Return the samples the impulse responses keep before t = 0 at ``fs`` Hz."""
    return int(round(IMPULSE_LEAD_SECONDS * fs))


def spectral_length(n_samples, fs):
    """DFT length of the spectral path for a record of ``n_samples`` at ``fs`` Hz.

    :meth:`Chain.n_fft`: record + IMPULSE_SECONDS, a fast size. Also the length of the
    analysis stream of the nodes (the whole response to the windowed forces).
    """
    from scipy import fft as sfft
    return sfft.next_fast_len(int(n_samples) + int(round(IMPULSE_SECONDS * fs)), real=True)


def force_record(scenario, excitation):
    """Return the :class:`ForceRecord` of one excitation of a scenario.

    Parameters
    ----------
    scenario : Scenario, path, name, mapping or None
        See :func:`load`.
    excitation : {"smooth", "unevenness", "total"}
    """
    return Chain(load(scenario)).force_record(excitation)
