"""The device records of :mod:`railvib_ros.monitoring.device` as railvib_ros/Monitor* messages."""

import array

import numpy as np

from railvib_ros.monitoring import device as m
from railvib_ros.nodes._ros import fill, stamp_from_ns

TOPICS = {m.IntervalRecord: "monitor/interval", m.TransientRecord: "monitor/transient",
          m.SohRecord: "monitor/soh", m.AlarmRecord: "monitor/alarm"}
"""Topic of each record type."""


def _ints(a, code):
    return array.array(code, np.ascontiguousarray(a).tobytes())


def to_message(rec, epoch_ns):
    """Return the message of a record, stamped at its first sample."""
    from railvib_ros.msg import MonitorAlarm, MonitorInterval, MonitorSoh, MonitorTransient
    first = rec.sample if isinstance(rec, m.AlarmRecord) else rec.start
    stamp = stamp_from_ns(int(epoch_ns) + int(round(first / rec.fs * 1e9)))
    if isinstance(rec, m.IntervalRecord):
        msg = MonitorInterval()
        msg.index, msg.start_sample, msg.end_sample = rec.index, rec.start, rec.end
        msg.complete, msg.missing_samples = bool(rec.complete), int(rec.missing)
        msg.channel_ids = list(rec.channel_ids)
        msg.channel_receivers = list(rec.channel_receivers)
        msg.components = list(rec.components)
        msg.ppv, msg.frequency, msg.kb_fmax = fill(rec.ppv), fill(rec.frequency), \
            fill(rec.kb_fmax)
        msg.peak_sample = _ints(rec.peak.astype(np.int64), "q")
        msg.receivers, msg.resultant = list(rec.receivers), fill(rec.resultant)
    elif isinstance(rec, m.TransientRecord):
        msg = MonitorTransient()
        msg.number, msg.start_sample = rec.number, rec.start
        msg.on_sample, msg.off_sample = rec.on, rec.off
        msg.n_samples, msg.trigger = int(rec.counts.shape[0]), rec.trigger
        msg.n_triggers, msg.cut, msg.missing_samples = int(rec.n_triggers), bool(rec.cut), \
            int(rec.missing)
        msg.channel_ids = list(rec.channel_ids)
        msg.counts = _ints(rec.counts.astype(np.int32), "i")
        msg.velocity, msg.ppv = fill(rec.velocity.ravel()), fill(rec.ppv)
    elif isinstance(rec, m.SohRecord):
        msg = MonitorSoh()
        msg.index, msg.start_sample, msg.end_sample = rec.index, rec.start, rec.end
        msg.delivered_samples, msg.clipped_samples = int(rec.delivered), int(rec.clipped)
        msg.gaps, msg.clock_offset = int(rec.gaps), float(rec.clock_offset_s)
        msg.clock_status = rec.clock_status
        msg.supply_voltage, msg.temperature = float(rec.supply_v), float(rec.temperature_c)
        t = rec.self_tests
        msg.self_test_channels = [s.channel_id for s in t]
        msg.self_test_status = [s.status for s in t]
        msg.self_test_natural_frequency = fill([s.natural_frequency for s in t])
        msg.self_test_damping = fill([s.damping for s in t])
        msg.self_test_sensitivity = fill([s.sensitivity for s in t])
    else:
        msg = MonitorAlarm()
        msg.sample, msg.previous_level, msg.level = rec.sample, rec.previous, rec.level
        msg.value, msg.threshold = rec.value_mm_s * m.MM, rec.threshold_mm_s * m.MM
    msg.header.stamp = stamp
    msg.header.frame_id = "track"
    msg.station, msg.sample_rate = rec.station, float(rec.fs)
    return msg


def _f64(field):
    return np.frombuffer(field, dtype=np.float64).copy() if len(field) else np.zeros(0)


def from_message(msg):
    """Return the record of a Monitor* message (the inverse of :func:`to_message`)."""
    name = type(msg).__name__
    fs = float(msg.sample_rate)
    if name == "MonitorInterval":
        return m.IntervalRecord(
            msg.station, int(msg.index), int(msg.start_sample), int(msg.end_sample), fs,
            tuple(msg.channel_ids), tuple(msg.components), _f64(msg.ppv),
            np.frombuffer(msg.peak_sample, dtype=np.int64).copy(), _f64(msg.frequency),
            _f64(msg.kb_fmax), tuple(msg.receivers), _f64(msg.resultant),
            int(msg.missing_samples), bool(msg.complete), tuple(msg.channel_receivers))
    if name == "MonitorTransient":
        n, k = int(msg.n_samples), len(msg.channel_ids)
        counts = np.frombuffer(msg.counts, dtype=np.int32).reshape(n, k)
        return m.TransientRecord(
            msg.station, int(msg.number), int(msg.start_sample), int(msg.start_sample) + n,
            int(msg.on_sample), int(msg.off_sample), fs, tuple(msg.channel_ids), counts,
            _f64(msg.velocity).reshape(n, k), _f64(msg.ppv), msg.trigger,
            int(msg.n_triggers), bool(msg.cut), int(msg.missing_samples))
    if name == "MonitorSoh":
        tests = tuple(m.SelfTest(c, float(f), float(z), float(g), st) for c, st, f, z, g in zip(
            msg.self_test_channels, msg.self_test_status, msg.self_test_natural_frequency,
            msg.self_test_damping, msg.self_test_sensitivity))
        return m.SohRecord(
            msg.station, int(msg.index), int(msg.start_sample), int(msg.end_sample), fs,
            0, int(msg.delivered_samples), int(msg.clipped_samples), int(msg.gaps),
            float(msg.clock_offset), msg.clock_status, float(msg.supply_voltage),
            float(msg.temperature), tests)
    if name == "MonitorAlarm":
        return m.AlarmRecord(msg.station, int(msg.sample), fs, int(msg.previous_level),
                             int(msg.level), float(msg.value) / m.MM,
                             float(msg.threshold) / m.MM)
    raise TypeError(f"not a Monitor* message: {name}")


def check_message(msg):
    """Return why a Monitor* message cannot be published, or None if it can."""
    name = type(msg).__name__
    if not msg.station:
        return "no station"
    fs = float(msg.sample_rate)
    if not (np.isfinite(fs) and fs > 0):
        return f"sample_rate = {fs!r}: must be a positive number of Hz"
    if name == "MonitorInterval":
        k = len(msg.channel_ids)
        if not all(len(getattr(msg, f)) == k for f in ("ppv", "frequency", "kb_fmax",
                                                       "peak_sample", "components",
                                                       "channel_receivers")):
            return f"per-channel fields of other lengths than {k} channel_ids"
        if len(msg.resultant) != len(msg.receivers):
            return "resultant and receivers of different lengths"
        vals = np.concatenate([_f64(msg.ppv), _f64(msg.frequency), _f64(msg.kb_fmax),
                               _f64(msg.resultant)])
    elif name == "MonitorTransient":
        n, k = int(msg.n_samples), len(msg.channel_ids)
        if len(msg.counts) != n * k or len(msg.velocity) != n * k or len(msg.ppv) != k:
            return f"counts/velocity/ppv lengths do not match {n} samples x {k} channels"
        vals = np.concatenate([_f64(msg.velocity), _f64(msg.ppv)])
    elif name == "MonitorSoh":
        t = len(msg.self_test_channels)
        if not all(len(getattr(msg, "self_test_" + f)) == t for f in (
                "status", "natural_frequency", "damping", "sensitivity")):
            return "self-test fields of different lengths"
        vals = np.array([msg.clock_offset, msg.supply_voltage, msg.temperature])
    else:
        vals = np.array([msg.value, msg.threshold])
    if not np.all(np.isfinite(vals)):
        return "non-finite values"
    return None
