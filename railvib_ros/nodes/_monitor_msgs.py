"""The device records of :mod:`railvib_ros.monitor` as railvib_ros/Monitor* messages."""

import array

import numpy as np

from railvib_ros import monitor as m
from railvib_ros.nodes._ros import fill, stamp_from_ns

TOPICS = {m.IntervalRecord: "monitor/interval", m.TransientRecord: "monitor/transient",
          m.SohRecord: "monitor/soh"}
"""Topic of each record type published live (alarms go out over MQTT only)."""


def _ints(a, code):
    return array.array(code, np.ascontiguousarray(a).tobytes())


def to_message(rec, epoch_ns):
    """Return the message of a record (None for an alarm); stamped at its first sample."""
    from railvib_ros.msg import MonitorInterval, MonitorSoh, MonitorTransient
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
        return None
    msg.header.stamp = stamp
    msg.header.frame_id = "track"
    msg.station, msg.sample_rate = rec.station, float(rec.fs)
    return msg
