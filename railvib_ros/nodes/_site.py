"""What the nodes of a continuous site share: the site clock and the ground-truth messages.

The site clock: site time 0 is ``stream.start_time`` (a given UTC time) or, without one,
the wall-clock time at which the world starts streaming; every stamp of the installation
is that instant plus the site time, in integer nanoseconds (a device's ``sensors/raw``
stamps add its recorder's clock error). ground_propagation, the world's stream, owns the
clock: once its ground responses are ready it publishes ``site/clock``
(sensor_msgs/TimeReference, reliable, transient local) with

* ``header.stamp``: the stamp of site time 0;
* ``time_ref``: the wall-clock time at which site time 0 is (was) reached, for pacing
  (site time t is due at ``time_ref + t / real_time_factor``);
* ``source``: ``"railvib_ros site clock, real-time factor F"``.

vehicle_track and the devices wait for it, so every process of the installation paces by
one clock however long each took to start.
"""

from railvib_ros import __version__
from railvib_ros.nodes._ros import fill, stamp_from_ns

SITE_CLOCK = "site/clock"


def site_clock_message(epoch_ns, wall_epoch_ns, rtf):
    """Return the ``site/clock`` TimeReference (see the module docstring)."""
    from sensor_msgs.msg import TimeReference
    msg = TimeReference()
    msg.header.stamp = stamp_from_ns(int(epoch_ns))
    msg.header.frame_id = "track"
    msg.time_ref = stamp_from_ns(int(wall_epoch_ns))
    msg.source = f"railvib_ros site clock, real-time factor {float(rtf):g}"
    return msg


def read_site_clock(msg):
    """Return ``(epoch_ns, wall_epoch_ns)`` of a ``site/clock`` message (integer ns)."""
    return (int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec),
            int(msg.time_ref.sec) * 1_000_000_000 + int(msg.time_ref.nanosec))


def site_epoch_ns(scenario, wall_ns):
    """Return the stamp of site time 0: ``stream.start_time``, else ``wall_ns``."""
    import datetime as dt
    text = scenario.stream.start_time
    if not text:
        return int(wall_ns)
    t0 = dt.datetime.fromisoformat(text[:-1]).replace(tzinfo=dt.timezone.utc)
    epoch = dt.datetime(1970, 1, 1, tzinfo=dt.timezone.utc)
    return (t0 - epoch) // dt.timedelta(microseconds=1) * 1000


def pass_by_message(truth, epoch_ns):
    """Return the PassBy of a :class:`railvib_ros.site.world.TrainTruth` on the site clock.

    ``start_time`` is its first force sample, ``end_time`` the time after its last (as
    vehicle_track's pass-bys; events.csv's train row ends at the last sample);
    ``block_length`` and ``n_blocks`` 0: a site train's forces are not the analysis stream
    of the paper's pass-bys.
    """
    from railvib_ros.msg import PassBy
    scn = truth.scenario
    excitation = scn.stream.excitation
    window, flat = scn.analysis.window_for(excitation)
    t0_ns = epoch_ns + int(round(truth.start * 1e9))
    msg = PassBy()
    msg.header.stamp = stamp_from_ns(t0_ns)
    msg.header.frame_id = "track"
    msg.id = truth.index
    msg.vehicle = truth.train.vehicle
    msg.speed = float(truth.train.speed)
    msg.axle_positions = fill(scn.vehicle["axle_positions"])
    msg.axle_loads = fill(scn.vehicle["axle_loads"])
    msg.excitation = excitation
    msg.seed = int(truth.train.seed)
    msg.start_time = stamp_from_ns(t0_ns)
    msg.end_time = stamp_from_ns(t0_ns + int(round(truth.n_samples * 1e9 / truth.sample_rate)))
    msg.sample_rate = float(truth.sample_rate)
    msg.n_samples = int(truth.n_samples)
    msg.block_length, msg.n_blocks = 0, 0
    msg.passage_time = float(truth.passage_time)
    msg.window, msg.window_flat_fraction = window, float(flat)
    msg.config_digest = scn.digest
    msg.physics_digest = scn.physics_digest
    msg.config_yaml = scn.to_yaml()
    msg.software_version = __version__
    msg.defects = list(truth.defects)
    return msg


def track_event_messages(truth, epoch_ns):
    """Return the TrackEvent messages of a train's impacts (time order), site clock."""
    import math
    from railvib_ros.msg import TrackEvent

    def ns(t):
        return epoch_ns + int(round(t * 1e9))
    out = []
    for k, e in enumerate(truth.events):
        peak = e.peak_time if math.isfinite(e.peak_time) else e.time
        msg = TrackEvent()
        msg.header.stamp = stamp_from_ns(ns(truth.start + e.time))
        msg.header.frame_id = "track"
        msg.pass_by_id = truth.index
        msg.index, msg.n_events = k, len(truth.events)
        msg.kind, msg.defect, msg.wheelset = e.kind, int(e.defect), int(e.wheelset)
        msg.position = float(e.position)
        msg.time_from_start = float(e.time)
        msg.peak_force = float(e.peak_force)
        msg.peak_time = stamp_from_ns(ns(truth.start + max(peak, e.time)))
        msg.min_force = float(e.min_force)
        msg.static_load = float(e.static_load)
        msg.contact_lost = bool(e.contact_lost)
        out.append(msg)
    return out
