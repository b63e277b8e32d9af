"""What a vibration monitor records besides its samples: intervals, transients, alarms, SOH.

Pure numpy/scipy, no ROS. One :class:`DeviceMonitor` per station takes the station's
blocks in order (digitiser counts, the instrument-corrected velocity m/s, valid flags;
samples numbered from 0 by the station) and returns its device records:

* :class:`IntervalRecord` every ``monitor.interval`` s (samples [k·N, (k+1)·N) of the
  station's stream, N = interval·fs): per channel the peak particle velocity (PPV, max
  |v|) with its zero-crossing frequency (:func:`zero_crossing_frequency`, the half period
  between the zero crossings around the peak), the KB_F maximum (DIN 4150-2, the filters of
  :mod:`railvib_ros.analysis.assessment` run continuously across the intervals) and per receiver
  the resultant PPV (max over t of |(v_x, v_y, v_z)| of its channels).
* :class:`TransientRecord`: a triggered record of every channel (counts and velocity)
  with ``pre``/``post`` seconds, at most ``max_length``. The trigger
  (``monitor.trigger.kind``): ``level``, max |v| of the station's channels above
  ``monitor.trigger.level`` mm/s (:class:`LevelSegmenter`); or ``sta_lta``, the classic
  STA/LTA of :mod:`railvib_ros.stream.trigger` on the counts of the station's first
  vertical (as the analyser's). Overlapping records merge (the segmenter's rule).
* :class:`AlarmRecord` at each change of the alarm level: level k (1-based, of the
  ascending ``monitor.alarm_levels`` mm/s) is raised by a sample of max |v| above L_k and
  cleared by one below L_k·(1 − ``monitor.alarm_hysteresis``) (:class:`AlarmState`).
* :class:`SohRecord` every ``monitor.soh_interval`` s: delivered and clipped samples,
  the clock's offset, simulated supply voltage and temperature, and the sensor self-test
  of the start-up (:func:`self_test`).

Every record depends on the samples only, never on how the stream was cut into blocks:
``railvib_site`` (offline, :func:`station_records` over the whole record) and the live
recorder (block by block) give the same records (test).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Tuple

import numpy as np

from railvib_ros.stream.monitor import _Ring
from railvib_ros.stream.trigger import EventSegmenter, _Trigger

__all__ = ["MonitorSpec", "zero_crossing_frequency", "interval_values", "LevelSegmenter",
           "AlarmState", "KbfStream", "IntervalRecord", "TransientRecord", "AlarmRecord",
           "SohRecord", "SelfTest", "self_test", "fit_step_response", "DeviceMonitor",
           "supply_voltage", "temperature", "StationDevice", "site_device_records"]

MM = 1.0e-3
"""m/s per mm/s."""
SELF_TEST_SECONDS = 2.0
"""Length of the self-test record after the calibration step, s."""
SELF_TEST_TOLERANCE = 0.1
"""A self-test passes when f0, damping and sensitivity are within 10 % of the datasheet."""


@dataclass(frozen=True)
class MonitorSpec:
    """The device's settings (``monitor.*``), seconds, mm/s, amperes."""

    interval: float = 60.0
    trigger_kind: str = "level"
    trigger_level: float = 0.5
    sta: float = 0.5
    lta: float = 10.0
    on: float = 4.0
    off: float = 1.5
    pre: float = 2.0
    post: float = 3.0
    max_length: float = 60.0
    alarm_levels: Tuple[float, ...] = (1.0, 3.0, 5.0)
    alarm_hysteresis: float = 0.2
    soh_interval: float = 60.0
    selftest_current: float = 1.0e-4
    kb_range: str = "building"

    @classmethod
    def from_values(cls, values):
        """Return the spec of a scenario's parameter values (``monitor.*``)."""
        g = values.get
        return cls(float(g("monitor.interval", cls.interval)),
                   str(g("monitor.trigger.kind", cls.trigger_kind)),
                   *(float(g(f"monitor.trigger.{k}", getattr(cls, n))) for k, n in (
                       ("level", "trigger_level"), ("sta", "sta"), ("lta", "lta"),
                       ("on", "on"), ("off", "off"), ("pre", "pre"), ("post", "post"),
                       ("max_length", "max_length"))),
                   tuple(float(x) for x in g("monitor.alarm_levels", cls.alarm_levels)),
                   float(g("monitor.alarm_hysteresis", cls.alarm_hysteresis)),
                   float(g("monitor.soh_interval", cls.soh_interval)),
                   float(g("monitor.selftest.current", cls.selftest_current)),
                   str(g("assessment.kb_range", cls.kb_range)))


# ------------------------------------------------------------------ interval values
def zero_crossing_frequency(x, fs, i):
    """Return the zero-crossing frequency (Hz) of the half-wave of ``x`` holding sample ``i``.

    The zero crossings before and after sample ``i`` (linear interpolation between the
    samples of opposite sign) are half a period apart: f = 1/(2·(t₂ − t₁)) (the DIN 4150-3
    / DIN 45669 practice for the frequency of a PPV). 0.0 when ``x`` does not cross zero on
    both sides of ``i``.

    Examples
    --------
    >>> import numpy as np
    >>> from railvib_ros.monitoring.device import zero_crossing_frequency
    >>> fs = 1000.0
    >>> x = np.sin(2 * np.pi * 12.5 * (np.arange(400) + 0.3) / fs)   # 12.5 Hz
    >>> round(zero_crossing_frequency(x, fs, 100), 6)                  # its 2nd crest
    12.5
    """
    x = np.asarray(x, dtype=float)
    i = int(i)
    s = np.sign(x)
    if s[i] == 0:
        return 0.0
    before = np.flatnonzero(s[:i] != s[i])
    after = np.flatnonzero(s[i + 1:] != s[i])
    if before.size == 0 or after.size == 0:
        return 0.0
    a = int(before[-1])             # x[a] and x[a + 1] on opposite sides (or x[a] == 0)
    b = i + 1 + int(after[0])       # x[b - 1] and x[b]
    t1 = a + x[a] / (x[a] - x[a + 1])
    t2 = (b - 1) + x[b - 1] / (x[b - 1] - x[b])
    return float(fs / (2.0 * (t2 - t1))) if t2 > t1 else 0.0


def interval_values(v, valid, fs):
    """Return ``(ppv, peak, freq)`` per column of an interval's velocity ``v`` (n, n_ch).

    ``ppv`` max |v| over the valid samples (m/s, 0 when none), ``peak`` its sample index
    (−1 when none), ``freq`` its :func:`zero_crossing_frequency` (Hz).
    """
    v = np.asarray(v, dtype=float)
    a = np.where(valid, np.abs(v), -1.0)
    n_ch = v.shape[1]
    ppv, peak, freq = np.zeros(n_ch), np.full(n_ch, -1, dtype=np.int64), np.zeros(n_ch)
    if v.shape[0] == 0:
        return ppv, peak, freq
    k = np.argmax(a, axis=0)
    for c in range(n_ch):
        if a[k[c], c] >= 0:
            ppv[c], peak[c] = a[k[c], c], k[c]
            freq[c] = zero_crossing_frequency(np.where(valid[:, c], v[:, c], 0.0), fs, k[c])
    return ppv, peak, freq


class KbfStream:
    """KB_F(t) (DIN 4150-2) of a continuous stream, block by block, from rest.

    The filters of :func:`railvib_ros.analysis.din4150_2.kb_f` (``method="iir"``: the KB
    weighting's sections, then the F time weighting) with their states carried from one
    block to the next: the stream cut anywhere gives :func:`~railvib_ros.analysis.din4150_2.kb_f`
    of the whole (test).
    """

    def __init__(self, fs, n_ch, kb_range="building"):
        from scipy import signal
        from railvib_ros.analysis.din4150_2 import TAU_F, V0_KB
        from railvib_ros.analysis.weighting import weighting_sos
        self.fs = float(fs)
        name = "KB" if kb_range == "building" else "KB_rail"
        self.sos = weighting_sos(name, self.fs, "velocity")
        self.zi = np.zeros((self.sos.shape[0], 2, n_ch))
        self.alpha = math.exp(-1.0 / (TAU_F * self.fs))
        self.gain = (1.0 - self.alpha) / (V0_KB * V0_KB)
        self.zf = np.zeros((1, n_ch))
        self._signal = signal

    def feed(self, v):
        """Return KB_F (n, n_ch) of the next samples ``v`` (n, n_ch) m/s."""
        k, self.zi = self._signal.sosfilt(self.sos, v, axis=0, zi=self.zi)
        y, self.zf = self._signal.lfilter([self.gain], [1.0, -self.alpha], k * k, axis=0,
                                          zi=self.zf)
        return np.sqrt(np.maximum(y, 0.0))


# ------------------------------------------------------------------ triggers, alarms
class LevelSegmenter(EventSegmenter):
    """Level-trigger events of a stream of levels (e.g. max |v| in mm/s), block by block.

    On at a sample above ``level``, off at the last sample of that run above it; the record
    ``pre`` samples before the onset and ``post`` after the off, overlapping records merged,
    at most ``max_length`` samples (the rules of :class:`EventSegmenter`, whose STA/LTA is
    replaced by the level itself).
    """

    def __init__(self, level, pre, post, max_length):
        super().__init__(1, 2, 1.0, 0.0, pre, post, max_length)
        if not (math.isfinite(level) and level > 0):
            raise ValueError(f"level = {level}: must be finite and > 0")
        self.trigger = _Trigger(float(level), float(level),
                                self.max_length - self.pre - self.post - 1)

    def feed(self, x):
        """Take the next levels ``x`` (n,); return the :class:`Event` s now complete."""
        x = np.asarray(x, dtype=float)
        i0 = self.pos
        self.pos += x.size
        out = []
        for on, off in self.trigger.feed(x, i0):
            out.extend(self._trigger_done(on, off))
        return out + self._close(self.pos)


class AlarmState:
    """Alarm levels with hysteresis, sample by sample.

    ``levels`` ascending (> 0); level k is raised by a sample above ``levels[k]`` and
    cleared by one below ``levels[k]·(1 − hysteresis)``; a sample in between (or invalid)
    keeps it. The alarm level is the number of raised levels (they are nested).
    """

    def __init__(self, levels, hysteresis):
        self.levels = np.asarray(levels, dtype=float)
        if self.levels.size and (np.any(self.levels <= 0) or np.any(np.diff(self.levels) <= 0)):
            raise ValueError(f"alarm_levels = {list(self.levels)}: must be > 0 and ascending")
        if not 0.0 <= hysteresis < 1.0:
            raise ValueError(f"alarm_hysteresis = {hysteresis}: must be in [0, 1)")
        self.clear = self.levels * (1.0 - float(hysteresis))
        self.raised = np.zeros(self.levels.size, dtype=bool)
        self._last = 0

    @property
    def level(self):
        """Return the current alarm level (0: none)."""
        return int(self.raised.sum())

    def feed(self, x, valid=None):
        """Take samples ``x`` (n,); return (n,) alarm levels and the ``(i, old, new)`` changes."""
        x = np.asarray(x, dtype=float)
        n = x.size
        ok = np.ones(n, dtype=bool) if valid is None else np.asarray(valid, dtype=bool)
        total = np.zeros(n, dtype=np.int64)
        idx = np.arange(n)
        for k, (up, down) in enumerate(zip(self.levels, self.clear)):
            ev = np.where(ok & (x > up), 1, np.where(ok & (x < down), -1, 0))
            last = np.maximum.accumulate(np.where(ev != 0, idx, -1)) if n else idx
            state = np.where(last >= 0, ev[np.maximum(last, 0)] == 1, self.raised[k])
            if n:
                self.raised[k] = state[-1]
            total += state
        prev = np.concatenate([[self._last], total[:-1]]) if n else total
        ch = np.flatnonzero(total != prev)
        if n:
            self._last = int(total[-1])
        return total, [(int(i), int(prev[i]), int(total[i])) for i in ch]


# ------------------------------------------------------------------ state of health
def supply_voltage(t_utc_hours):
    """Return the simulated supply voltage of a solar-buffered 12 V battery, V (12.2-13.4)."""
    return 12.8 + 0.6 * np.sin(2 * np.pi * (np.asarray(t_utc_hours) - 9.0) / 24.0)


def temperature(t_utc_hours):
    """Return the simulated enclosure temperature, °C (diurnal, 5-15 °C, warmest at 15:00 UTC)."""
    return 10.0 + 5.0 * np.sin(2 * np.pi * (np.asarray(t_utc_hours) - 9.0) / 24.0)


@dataclass(frozen=True)
class SelfTest:
    """The result of a sensor self-test (one channel).

    ``natural_frequency`` Hz, ``damping``, ``sensitivity`` V/(m/s) as estimated from the
    calibration-step response; ``status`` "pass", "fail" (an estimate more than
    :data:`SELF_TEST_TOLERANCE` from the datasheet) or "n/a" (not a geophone: no
    calibration coil); ``residual`` the fit's relative RMS misfit.
    """

    channel_id: str
    natural_frequency: float
    damping: float
    sensitivity: float
    status: str
    residual: float = 0.0


def fit_step_response(y, fs):
    """Fit A·e^{−σt}·sin(ω_d t) to a calibration-step response ``y`` (from the step, t = n/fs).

    Initial values from the record itself (ω_d from the first zero crossing, σ from the
    logarithmic decrement of the first two extrema), then least squares
    (:func:`scipy.optimize.least_squares`). Returns ``(f0, zeta, A, omega_d, residual)``:
    ω₀ = sqrt(σ² + ω_d²), ζ = σ/ω₀, f0 = ω₀/2π, residual the relative RMS misfit.
    """
    from scipy import optimize
    y = np.asarray(y, dtype=float)
    t = np.arange(y.size) / fs
    k0 = int(np.argmax(np.abs(y)))
    sign = np.sign(y[k0])
    z = np.flatnonzero(np.sign(y[k0:]) != sign)
    if z.size == 0:
        raise ValueError("self-test: the step response does not swing back through zero")
    t_zc = t[k0 + z[0]]
    wd0 = math.pi / t_zc
    k1 = k0 + int(z[0]) + int(np.argmax(np.abs(y[k0 + z[0]:])))
    ratio = abs(y[k0]) / max(abs(y[k1]), 1e-30)
    sigma0 = max(math.log(max(ratio, 1.0 + 1e-9)) * wd0 / math.pi, 1e-3)
    a0 = y[k0] / (math.exp(-sigma0 * t[k0]) * math.sin(wd0 * t[k0]) or 1.0)

    def resid(p):
        a, s, w = p
        return a * np.exp(-s * t) * np.sin(w * t) - y

    sol = optimize.least_squares(resid, [a0, sigma0, wd0], x_scale="jac", method="lm")
    a, s, w = sol.x
    w0 = math.hypot(s, w)
    rms = float(np.sqrt(np.mean(sol.fun ** 2)) / max(np.sqrt(np.mean(y ** 2)), 1e-30))
    return float(w0 / (2 * math.pi)), float(s / w0), float(a), float(abs(w)), rms


def self_test(channel, input_rate, current):
    """Run the calibration-step self-test of one site channel; return its :class:`SelfTest`.

    A current step I in the geophone's coil drives its mass with the force G·I (G the
    open-circuit generator constant): the same as a step of ground acceleration a = G·I/m.
    The sensor model (:meth:`Geophone.apply`, at ``input_rate``) is fed that (a ramp of
    ground velocity) for :data:`SELF_TEST_SECONDS` and the channel's digitiser records
    it; the counts / (counts per volt) are fitted (:func:`fit_step_response`): the damped
    response G_eff·a·e^{−σt}·sin(ω_d t)/ω_d gives f0 and ζ, and its amplitude
    A = G_eff·G·I/(m·ω_d) with G_eff = r·G (r = R_s/(R_s + R_c), the shunt's divider, 1
    open circuit) the sensitivity G_eff = sqrt(A·m·ω_d·r/I). The datasheet's m, R_c,
    R_s are the only constants used; G, f0 and ζ come out of the fit.
    """
    from railvib_ros import instruments as ins
    s = channel.sensor
    cid = channel.seed_id
    if not isinstance(s, ins.Geophone) or s.mass is None:
        return SelfTest(cid, 0.0, 0.0, 0.0, "n/a")
    fs_in = float(input_rate)
    n = int(round(SELF_TEST_SECONDS * fs_in))
    accel = s.sensitivity * float(current) / s.mass
    ramp = accel * np.arange(n) / fs_in
    volts, _ = s.apply(ramp, fs_in)
    dig = channel.digitiser
    d = dig.digitise(volts[:, None], fs_in)
    y = d.counts[:, 0] / dig.counts_per_volt
    f0, zeta, amp, wd, res = fit_step_response(y, dig.sample_rate)
    r = 1.0 if s.shunt is None else s.shunt / (s.shunt + s.coil_resistance)
    sens = math.sqrt(abs(amp) * s.mass * wd * r / float(current))
    nominal = (s.natural_frequency, s.effective_damping, s.effective_sensitivity)
    ok = all(abs(e / t - 1.0) <= SELF_TEST_TOLERANCE
             for e, t in zip((f0, zeta, sens), nominal))
    return SelfTest(cid, f0, zeta, sens, "pass" if ok else "fail", res)


# ------------------------------------------------------------------ records
@dataclass(frozen=True)
class IntervalRecord:
    """One interval of a station: samples [start, end) of its stream (site time start_s..).

    Per channel (``channel_ids`` order): ``ppv`` m/s, ``peak`` (stream sample of it, −1
    none), ``frequency`` Hz (zero-crossing, 0 unknown), ``kb_fmax``; per receiver
    (``receivers``): ``resultant`` m/s; ``channel_receivers`` the receiver of each
    channel. ``missing``: samples not delivered (any channel).
    ``complete``: the interval ran its full length (the last one may not).
    """

    station: str
    index: int
    start: int
    end: int
    fs: float
    channel_ids: Tuple[str, ...]
    components: Tuple[str, ...]
    ppv: np.ndarray
    peak: np.ndarray
    frequency: np.ndarray
    kb_fmax: np.ndarray
    receivers: Tuple[str, ...]
    resultant: np.ndarray
    missing: int
    complete: bool = True
    channel_receivers: Tuple[str, ...] = ()

    @property
    def start_s(self):
        """Site time of the first sample, s."""
        return self.start / self.fs

    @property
    def end_s(self):
        """Site time of the sample after the last, s."""
        return self.end / self.fs


@dataclass(frozen=True)
class TransientRecord:
    """A triggered record of a station: samples [start, end), every channel.

    ``counts`` (n, n_ch) digitiser counts, ``velocity`` (n, n_ch) m/s, ``ppv`` per channel
    m/s, ``on``/``off`` the trigger's first and last sample, ``trigger`` the kind,
    ``missing`` samples not delivered, ``cut`` ended by the maximum length.
    """

    station: str
    number: int
    start: int
    end: int
    on: int
    off: int
    fs: float
    channel_ids: Tuple[str, ...]
    counts: np.ndarray
    velocity: np.ndarray
    ppv: np.ndarray
    trigger: str
    n_triggers: int
    cut: bool
    missing: int


@dataclass(frozen=True)
class AlarmRecord:
    """A change of a station's alarm level at stream sample ``sample``.

    ``level``/``previous`` (0 none, k of ``monitor.alarm_levels``), ``value_mm_s`` max |v|
    of that sample, ``threshold_mm_s`` the level crossed (raising: L_k; clearing: the
    clearing threshold of the level left).
    """

    station: str
    sample: int
    fs: float
    previous: int
    level: int
    value_mm_s: float
    threshold_mm_s: float


@dataclass(frozen=True)
class SohRecord:
    """State of health of a station over samples [start, end).

    ``delivered``/``clipped`` sample counts (all channels), ``gaps`` so far, ``clock_offset_s``
    (the recorder's clock minus true time at the first sample), ``clock_status``
    ("locked" within 1 ms, else "offset"), ``supply_v``, ``temperature_c`` (simulated,
    :func:`supply_voltage`, :func:`temperature`), ``self_tests`` (the start-up self-test
    in the first record, empty after).
    """

    station: str
    index: int
    start: int
    end: int
    fs: float
    n_channels: int
    delivered: int
    clipped: int
    gaps: int
    clock_offset_s: float
    clock_status: str
    supply_v: float
    temperature_c: float
    self_tests: Tuple[SelfTest, ...] = ()


# ------------------------------------------------------------------ the device
@dataclass
class _Acc:
    """Samples of the interval or SOH period in progress."""

    start: int
    v: list = field(default_factory=list)
    valid: list = field(default_factory=list)
    kbf: list = field(default_factory=list)
    clipped: int = 0
    delivered: int = 0
    clock: float = None


class DeviceMonitor:
    """One station's device records from its stream (see the module docstring).

    Parameters
    ----------
    station : str
    channel_ids, receivers, components : sequences (one entry per channel)
    fs : float, Hz (the digitiser's rate)
    spec : MonitorSpec
    start_hours : float
        UTC hour of day of site time 0 (the simulated supply and temperature).
    self_tests : tuple of SelfTest
        The start-up self-test, reported in the first SOH record.
    """

    def __init__(self, station, channel_ids, receivers, components, fs, spec,
                 start_hours=0.0, self_tests=()):
        self.station = str(station)
        self.ids = tuple(channel_ids)
        self.receivers = tuple(receivers)
        self.components = tuple(components)
        self.fs = float(fs)
        self.spec = spec
        self.start_hours = float(start_hours)
        self.self_tests = tuple(self_tests)
        n = len(self.ids)
        self.n_interval = max(1, int(round(spec.interval * self.fs)))
        self.n_soh = max(1, int(round(spec.soh_interval * self.fs)))
        self.kbf = KbfStream(self.fs, n, spec.kb_range)
        self.alarm = AlarmState(spec.alarm_levels, spec.alarm_hysteresis)
        pre, post = int(round(spec.pre * self.fs)), int(round(spec.post * self.fs))
        nmax = int(round(spec.max_length * self.fs))
        if spec.trigger_kind == "level":
            self.segmenter = LevelSegmenter(spec.trigger_level, pre, post, nmax)
        else:
            self.segmenter = EventSegmenter(int(round(spec.sta * self.fs)),
                                            int(round(spec.lta * self.fs)), spec.on,
                                            spec.off, pre, post, nmax)
        self.trigger_channel = self.components.index("z") if "z" in self.components else 0
        # blocks are taken in pieces of at most `chunk` samples: an event completed in a
        # piece ends at most `chunk` samples before the ring's newest sample
        self.chunk = max(1, int(round(self.fs)))
        self.ring_counts = _Ring(nmax + pre + 1 + self.chunk, n)
        self.ring_vel = _Ring(nmax + pre + 1 + self.chunk, n)
        self.pos = 0
        self.gaps = 0
        self.n_transients = 0
        self.iv = _Acc(0)
        self.soh = _Acc(0)
        self.n_iv = 0
        self.n_soh_done = 0
        self.soh_next = self.n_soh      # the SOH periods' grid (an on-demand test cuts one)
        groups = list(dict.fromkeys(self.receivers))
        self.groups = [(r, [c for c in range(n) if self.receivers[c] == r]) for r in groups]

    def add(self, first_sample, counts, velocity, valid, clipped=None, clock_offset=None):
        """Take one block (samples from ``first_sample``); return the new records.

        ``counts``, ``velocity`` (m/s), ``valid``, ``clipped`` (n, n_ch); ``clock_offset``
        (n,) recorder clock minus true time, s. Samples skipped since the last block are a
        gap (missing samples). Returns a list of Interval/Transient/Alarm/Soh records.
        """
        first_sample = int(first_sample)
        out = []
        if first_sample > self.pos:
            lost = first_sample - self.pos
            self.gaps += 1
            z = np.zeros((lost, len(self.ids)))
            for a in range(0, lost, self.chunk):
                zc = z[a:a + self.chunk]
                out += self._take(zc, zc, zc.astype(bool), zc.astype(bool), None)
        elif first_sample < self.pos:
            return out              # a block already taken
        counts = np.asarray(counts, dtype=float)
        if clipped is None:
            clipped = np.zeros(counts.shape, dtype=bool)
        vel = np.asarray(velocity, dtype=float)
        valid = np.asarray(valid, dtype=bool)
        clipped = np.asarray(clipped, dtype=bool)
        clock = None if clock_offset is None else np.asarray(clock_offset, float)
        for a in range(0, counts.shape[0], self.chunk):
            b = a + self.chunk
            out += self._take(counts[a:b], vel[a:b], valid[a:b], clipped[a:b],
                              None if clock is None else clock[a:b])
        return out

    def _take(self, counts, vel, valid, clipped, clock):
        n = counts.shape[0]
        out = []
        if n == 0:
            return out
        v0 = np.where(valid, vel, 0.0)
        kbf = self.kbf.feed(v0)
        level = np.max(np.abs(v0), axis=1) / MM
        # transients
        self.ring_counts.write(counts, valid)
        self.ring_vel.write(vel, valid)
        if isinstance(self.segmenter, LevelSegmenter):
            evs = self.segmenter.feed(np.where(valid.any(axis=1), level, 0.0))
        else:
            c = self.trigger_channel
            evs = self.segmenter.feed(np.where(valid[:, c], counts[:, c], 0.0))
        # alarms
        _, changes = self.alarm.feed(level, valid.any(axis=1))
        for i, old, new in changes:
            k = max(old, new) - 1
            thr = self.alarm.levels[k] if new > old else self.alarm.clear[k]
            out.append(AlarmRecord(self.station, self.pos + i, self.fs, old, new,
                                   float(level[i]), float(thr)))
        # intervals and SOH periods, cut at their absolute boundaries
        a = 0
        while a < n:
            # self.pos is the stream sample of block sample a
            b_iv = (self.n_iv + 1) * self.n_interval - self.pos
            b_soh = self.soh_next - self.pos
            b = min(n, a + b_iv, a + b_soh)
            self.iv.v.append(v0[a:b])
            self.iv.valid.append(valid[a:b])
            self.iv.kbf.append(kbf[a:b])
            s = self.soh
            s.delivered += int(valid[a:b].sum())
            s.clipped += int(clipped[a:b].sum())
            if s.clock is None and clock is not None:
                s.clock = float(clock[a])
            self.pos += b - a
            a = b
            if self.pos == (self.n_iv + 1) * self.n_interval:
                out.append(self._interval(True))
            if self.pos == self.soh_next:
                out.append(self._soh())
                self.soh_next += self.n_soh
        for ev in evs:
            out.append(self._transient(ev))
        return out

    def _interval(self, complete):
        acc = self.iv
        v = np.concatenate(acc.v) if acc.v else np.zeros((0, len(self.ids)))
        ok = np.concatenate(acc.valid) if acc.valid else np.zeros(v.shape, dtype=bool)
        kbf = np.concatenate(acc.kbf) if acc.kbf else np.zeros(v.shape)
        ppv, peak, freq = interval_values(v, ok, self.fs)
        kbmax = np.max(np.where(ok, kbf, 0.0), axis=0, initial=0.0)
        res = []
        for _, cols in self.groups:
            res.append(float(np.max(np.sqrt((v[:, cols] ** 2).sum(axis=1)), initial=0.0)))
        start = acc.start
        rec = IntervalRecord(self.station, self.n_iv, start, start + v.shape[0], self.fs,
                             self.ids, self.components, ppv,
                             np.where(peak >= 0, peak + start, -1), freq, kbmax,
                             tuple(r for r, _ in self.groups), np.array(res),
                             int((~ok).any(axis=1).sum()), complete, self.receivers)
        self.n_iv += 1
        self.iv = _Acc(self.pos)
        return rec

    def self_test_now(self, self_tests):
        """Report an on-demand self-test: the SOH record of the period so far, cut here.

        ``self_tests`` (tuple of SelfTest) go into that record; the next SOH period starts
        at the current sample. The stream itself is not touched (the simulated calibration
        drive does not disturb the recorded samples).
        """
        return [self._soh(tuple(self_tests))]

    def _soh(self, self_tests=None):
        s = self.soh
        hours = self.start_hours + (s.start / self.fs) / 3600.0
        clock = 0.0 if s.clock is None else s.clock
        rec = SohRecord(self.station, self.n_soh_done, s.start, self.pos, self.fs,
                        len(self.ids), s.delivered, s.clipped, self.gaps, clock,
                        "locked" if abs(clock) <= 1e-3 else "offset",
                        float(supply_voltage(hours)), float(temperature(hours)),
                        (self.self_tests if self.n_soh_done == 0 else ())
                        if self_tests is None else self_tests)
        self.n_soh_done += 1
        self.soh = _Acc(self.pos)
        return rec

    def _transient(self, ev, final=False):
        c, ok, a0 = self.ring_counts.read(ev.start, ev.end)
        v, _, _ = self.ring_vel.read(ev.start, ev.end)
        v = np.where(ok, v, 0.0)
        rec = TransientRecord(
            self.station, self.n_transients, a0, a0 + c.shape[0], ev.on, ev.off, self.fs,
            self.ids, np.rint(c).astype(np.int32), v, np.max(np.abs(v), axis=0, initial=0.0),
            self.spec.trigger_kind, ev.n_triggers, ev.cut,
            int((~ok).any(axis=1).sum()) + (ev.end - ev.start) - c.shape[0])
        self.n_transients += 1
        return rec

    def finish(self):
        """End the stream: the transient in progress, the last (partial) interval and SOH."""
        out = [self._transient(ev) for ev in self.segmenter.flush()]
        if self.pos > self.iv.start:
            out.append(self._interval(False))
        if self.pos > self.soh.start:
            out.append(self._soh())
        return out


# ------------------------------------------------------------------ a station of a site
class StationDevice:
    """The :class:`DeviceMonitor` of one station of a site, fed its digitiser counts.

    The velocity is the recorder's instrument-corrected estimate
    (:func:`railvib_ros.instruments.correction_sos` of each channel's counts/volt, from rest:
    the ``sensors/velocity`` of the live recorder); the start-up self-test runs on each of
    the station's channels. ``railvib_site`` and ``railvib_mqtt`` both use this class.
    """

    def __init__(self, scenario, channels, station):
        from railvib_ros import instruments as ins
        from railvib_ros.site.world import station_channels
        self.index = station_channels(channels, station)
        self.channels = tuple(channels[c] for c in self.index)
        self.station = station
        spec = MonitorSpec.from_values(scenario.values)
        fs = self.channels[0].digitiser.sample_rate
        self.corr = [ins.correction_sos(c.sensor, fs) for c in self.channels]
        self.zi = [np.zeros((s.shape[0], 2)) for s in self.corr]
        self.cpv = np.array([c.digitiser.counts_per_volt for c in self.channels])
        self._test_args = (scenario.sample_rate, spec.selftest_current)
        tests = self.run_self_tests()
        start = str(scenario.values["site.start_time"])
        hh, mm, ss = (float(x) for x in start[11:].rstrip("Z").split(":"))
        self.monitor = DeviceMonitor(station, [c.seed_id for c in self.channels],
                                     [c.receiver for c in self.channels],
                                     [c.component for c in self.channels], fs, spec,
                                     hh + mm / 60 + ss / 3600, tests)

    def run_self_tests(self):
        """Return the calibration-step self-test of each of the station's channels."""
        return tuple(self_test(c, *self._test_args) for c in self.channels)

    def self_test_now(self):
        """Run the self-test on demand; return the SOH record that reports it."""
        return self.monitor.self_test_now(self.run_self_tests())

    def add(self, first_sample, counts, valid, clipped=None, clock_offset=None):
        """Take a block of counts (n, n_ch) of this station; return the new records."""
        from scipy import signal
        volts = np.asarray(counts, dtype=float) / self.cpv
        vel = np.empty_like(volts)
        for c, sos in enumerate(self.corr):
            vel[:, c], self.zi[c] = signal.sosfilt(sos, volts[:, c], zi=self.zi[c])
        return self.monitor.add(first_sample, counts, vel, valid, clipped, clock_offset)

    def finish(self):
        """End the stream; return the last records."""
        return self.monitor.finish()


def site_device_records(record):
    """Return ``{station: [records]}`` of a :class:`railvib_ros.site.world.SiteRecord`."""
    d = record.digitised
    out = {}
    clock = np.asarray(d.clock_times, float) - np.asarray(d.true_times, float)
    for station in dict.fromkeys(c.station for c in record.channels):
        dev = StationDevice(record.scenario, record.channels, station)
        i = dev.index
        out[station] = dev.add(0, d.counts[:, i], record.valid[:, i], d.clipped[:, i],
                               clock) + dev.finish()
    return out
