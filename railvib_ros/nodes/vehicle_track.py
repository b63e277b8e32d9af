"""vehicle_track: streams the sleeper forces of each pass-by.

``ros2 run railvib_ros vehicle_track``

On a continuous site (a scenario with ``traffic.*``) the node streams the traffic's trains
on the site clock (:mod:`railvib_ros.nodes._site_traffic`). Otherwise, the paper's
pass-bys:

Publishes
  ``pass_by`` (railvib_ros/PassBy, reliable, transient local): one per pass-by, before its
  first block, with the configuration digest and YAML of exactly that pass-by;
  ``sleeper_forces`` (railvib_ros/SleeperForces, reliable, depth 1000): the unwrapped
  sleeper forces in blocks of ``stream.block_length`` samples, numbered from 0 within each
  pass-by, header stamp = simulated time of the first sample;
  ``/clock`` (rosgraph_msgs/Clock) if ``stream.publish_clock``;
  ``events`` (railvib_ros/TrackEvent, reliable, transient local, depth 1000): one per defect
  impact of the pass-by (the ground truth of :attr:`railvib_ros.chain.hybrid.ForceRecord.events`,
  stamped with the simulated time of the impact), all published with the PassBy (whose
  ``defects`` lists the defects), before the first block: they are known once the
  vehicle/track model has run, which it does in the worker like any pass-by, so a defect
  adds no latency beyond its longer computation.
Subscribes
  ``geophones/velocity``, only as acknowledgements for flow control (below).

Pass-by ``i`` (id ``i`` = 0, 1, ...) uses the unevenness seed ``unevenness.seed + i``, so
pass-bys differ and each is reproducible from the YAML in its PassBy message.

Timing: the simulated clock starts at the wall-clock time of start-up (or at
``stream.start_time``, a given UTC time: e.g. just before 22:00 to cross the day/night
roll-over) and runs at ``stream.real_time_factor`` (1.0 from the wall clock: the stamps are
wall-clock times, as from a live installation). A block is published when the simulated
time reaches its last sample, never before (the ground response keeps an acausal part of
:data:`railvib_ros.chain.hybrid.IMPULSE_LEAD_SECONDS`, 0.25 s, so ground_propagation's velocity
of time t goes out once the forces up to t + 0.25 s are in). Pass-bys follow
each other after ``stream.pass_interval`` s of simulated time (or later, if computing the
next one took longer). With real-time factor 0 the stream runs as
fast as the consumers keep up: after the ``sleeper_forces`` subscribers are matched, at most
``_WINDOW`` blocks are in flight ahead of the last velocity block published by
ground_propagation (if one is running; else each block waits for the DDS acknowledgements).
Before each pass-by the node waits until ground_propagation (in its namespace) has
subscribed to ``sleeper_forces`` (it does so once its tables are ready and its own
consumer, the analyser, listens); another subscriber alone starts the stream only after
3 s without a ground_propagation node in the graph (:class:`~railvib_ros.nodes._gate.
ConsumerGate`), so a recorder or an echo started first does not start it early.

Fault injection for tests: ``stream.drop_block = k`` skips block k of every pass-by.

Parameters: the whole schema of :mod:`railvib_ros.config`; the ``read_only`` ones cannot
change at run time, the others are validated on set (refused with the reason) and apply
from the next pass-by (``stream.real_time_factor``) or block (``stream.drop_block``).
"""

import sys
import time

from railvib_ros.nodes._ros import (QOS, CounterPublisher, Node, declare_scenario, fill, stamp,
                                    stamp_from_ns, watch_parameters)
from railvib_ros.nodes._gate import ConsumerGate
from railvib_ros.nodes._run import run
from rclpy.duration import Duration
from rclpy._rclpy_pybind11 import RCLError

from railvib_ros import __version__, stream
from railvib_ros.util import parallel as _parallel
from railvib_ros.msg import GeophoneArray, PassBy, SleeperForces, TrackEvent

_WINDOW = 64           # blocks in flight at real-time factor 0
_STALL = 3.0           # s without acknowledgement before the window is reopened
_RETRIES = 200         # publish() attempts under overload (RCLError), 1 ms apart
_SLICE = 0.02          # s of publishing per loop turn at real-time factor 0
_SETTLE = 0.5          # s of unchanged discovery before the first pass-by
_SETTLE_MAX = 3.0      # s at most (the Fast DDS participant announcement period)


class VehicleTrack(Node):
    """Runs the vehicle/track model per pass-by and streams the forces."""

    def __init__(self, stop):
        """Declare parameters, validate the scenario and create the publishers."""
        super().__init__("vehicle_track")
        self.stop = stop
        self.scenario = declare_scenario(self)
        s = self.scenario.stream
        self.rtf = s.real_time_factor
        self.block_length = s.block_length
        self.counters = stream.Counters("blocks_published", "publish_retries",
                                        "blocks_dropped_injected", "pass_bys",
                                        "window_stalls")
        self.pub_pass = self.create_publisher(PassBy, "pass_by", QOS["pass_by"])
        self.pub_forces = self.create_publisher(SleeperForces, "sleeper_forces",
                                                QOS["sleeper_forces"])
        self.pub_events = self.create_publisher(TrackEvent, "events", QOS["events"])
        self.site = None
        if self.scenario.is_site:
            # a continuous site: the traffic's trains on the site clock (nodes/_site_traffic.py)
            from railvib_ros.nodes._site_traffic import SiteTraffic
            self.site = SiteTraffic(self, self.scenario, stop,
                                    (self.pub_pass, self.pub_forces, self.pub_events))
            return
        self.pub_clock = None
        if s.publish_clock:
            from rosgraph_msgs.msg import Clock
            self._clock_cls = Clock
            self.pub_clock = self.create_publisher(Clock, "/clock", QOS["clock"])
        self.create_subscription(GeophoneArray, "geophones/velocity", self._on_velocity,
                                 QOS["geophones/velocity"])
        self.credits = stream.CreditWindow(_WINDOW)
        self.gate = ConsumerGate(self, "sleeper_forces", "ground_propagation")
        # stream.start_time: the simulated clock (the stamps) from a given UTC time, else
        # from the wall clock
        self.clock = stream.SimClock(self.rtf, wall_epoch=time.time(),
                                     sim_epoch=s.start_epoch)
        self.diag = CounterPublisher(self, self.counters)
        watch_parameters(self, self._apply)
        self.index = 0
        self._prepared = None    # (index, seed, scenario, ForceRecord, compute time)
        self._job = None         # the worker computing the next _prepared
        self.current = None
        self.previous_end = None
        self._t_wait_log = 0.0
        self._t_open = None                 # first-pass-by settling (see _settled)
        self._t_matched, self._matched = None, None
        self._t_last_ack = time.monotonic()
        self._t_clock = 0.0
        self.finished = False
        self.get_logger().info(
            f"scenario {self.scenario.name} digest {self.scenario.digest}: "
            f"{'endless' if s.passes == 0 else s.passes} pass-by(s), excitation "
            f"{s.excitation}, real-time factor {self.rtf:g}, block {self.block_length}")

    # ------------------------------------------------------------------ callbacks
    def _apply(self, scenario):
        # read_only parameters cannot change; the others apply from the next pass-by
        # (real-time factor) or the next block (fault injection)
        self.scenario = scenario

    def _on_velocity(self, msg):
        self.credits.ack(msg.pass_by_id, msg.sequence)
        self._t_last_ack = time.monotonic()

    # ------------------------------------------------------------------ run loop
    def step(self):
        """Publish what is due; return the time the loop may wait, or None when done."""
        if self.site is not None:
            return self.site.step()
        now = time.time()
        self._tick_clock(now)
        if self.finished:
            return None
        if self.current is None:
            passes = self.scenario.stream.passes
            if passes and self.index >= passes:
                self._finish()
                return None
            if self._prepared is None:
                # computed in a worker while the consumers come up; the loop keeps spinning,
                # so the node answers (and stops) while the model runs
                if self._job is None:
                    self._job = self._prepare(self.index)
                if not self._job.done():
                    return 0.02
                self._prepared, self._job = self._job.result(), None
                return 0.0
            if not self.gate.ready():
                self._t_open = None
                if now - self._t_wait_log > 5.0:
                    self.get_logger().info("waiting for ground_propagation (or another "
                                           "sleeper_forces subscriber)")
                    self._t_wait_log = now
                return 0.05
            if self.index == 0 and not self._settled(now):
                return 0.05
            self._start_pass()
            return 0.0
        return self._stream_blocks()

    def _settled(self, now):
        """Return True once discovery has matched the graph's other subscribers.

        Before the first pass-by: at least ``_SETTLE`` s after the consumer came, and until
        the subscribers matched by the pass_by and sleeper_forces publishers have not
        changed for ``_SETTLE`` s (recorders and monitors already running are found by then
        on a loaded machine too), at most ``_SETTLE_MAX`` s.
        """
        matched = (self.pub_pass.get_subscription_count(),
                   self.pub_forces.get_subscription_count())
        if self._t_open is None:
            self._t_open, self._t_matched, self._matched = now, now, matched
        if matched != self._matched:
            self._t_matched, self._matched = now, matched
        return (now - self._t_open >= _SETTLE_MAX
                or (now - self._t_open >= _SETTLE and now - self._t_matched >= _SETTLE))

    def _prepare(self, i):
        """Start the vehicle/track model of pass-by ``i`` (seed = base seed + i).

        Returns the worker; its result is (i, seed, scenario, ForceRecord, compute time s).
        """
        from railvib_ros.chain.hybrid import force_record
        seed = stream.pass_seed(self.scenario.unevenness_seed, i)
        scn = self.scenario.with_overrides({"unevenness.seed": seed})

        def compute():
            t_compute = time.monotonic()
            rec = force_record(scn, scn.stream.excitation)
            return i, seed, scn, rec, time.monotonic() - t_compute
        return _parallel.Background(compute)

    def _start_pass(self):
        rtf = self.scenario.stream.real_time_factor
        if rtf != self.rtf:           # changed at run time: re-anchor the simulated clock
            wall = time.time()
            sim = self.clock.now(wall) if self.rtf > 0 else (self.previous_end or wall)
            self.rtf = rtf
            self.clock = stream.SimClock(rtf, wall_epoch=wall, sim_epoch=sim)
        i = self.index
        if self._prepared is None or self._prepared[0] != i:
            self._prepare(i)
        _, seed, scn, rec, t_compute = self._prepared
        self._prepared = None
        excitation = scn.stream.excitation
        forces = rec.forces
        n_t, n_s = forces.shape
        wall = time.time()
        gap = self.scenario.stream.pass_interval
        prev = None if self.previous_end is None else self.previous_end + gap
        # start on a whole nanosecond; every stamp is then that integer plus an offset, so
        # block stamps are exactly one block apart (float seconds near 1.8e9 would not be)
        t0_ns = int(round(self.clock.next_start(prev, wall) * 1e9))
        t0 = t0_ns * 1e-9
        window, flat = scn.analysis.window_for(excitation)
        info = stream.PassByInfo(
            id=i, n_samples=n_t, block_length=self.block_length, sample_rate=float(rec.fs),
            start_time=t0, passage_time=float(rec.passage_time), excitation=excitation,
            window=window, window_flat_fraction=flat, config_digest=scn.digest, seed=seed,
            physics_digest=scn.physics_digest)
        msg = PassBy()
        msg.header.stamp = stamp_from_ns(t0_ns)
        msg.header.frame_id = "track"
        msg.id = i
        msg.vehicle = str(scn.vehicle["name"])
        msg.speed = float(scn.speed)
        msg.axle_positions = fill(scn.vehicle["axle_positions"])
        msg.axle_loads = fill(scn.vehicle["axle_loads"])
        msg.excitation = excitation
        msg.seed = seed
        msg.start_time = stamp_from_ns(t0_ns)
        msg.end_time = stamp_from_ns(t0_ns + _offset_ns(n_t, info.sample_rate))
        msg.sample_rate = info.sample_rate
        msg.n_samples = n_t
        msg.block_length = self.block_length
        msg.n_blocks = info.n_blocks
        msg.passage_time = info.passage_time
        msg.window = window
        msg.window_flat_fraction = float(flat)
        msg.config_digest = scn.digest
        msg.physics_digest = scn.physics_digest
        msg.config_yaml = scn.to_yaml()
        msg.software_version = __version__
        msg.defects = list(rec.defects)
        # no waiting for acknowledgements here (that can take a heartbeat period): a block
        # that overtakes its announcement is parked by the consumers until it arrives
        self.pub_pass.publish(msg)
        self._publish_events(i, rec, t0_ns)
        self.current = {
            "info": info, "forces": forces, "sleeper_x": fill(rec.sleeper_x),
            "load_offsets": fill(rec.load_offsets), "next": 0,
            "slices": stream.block_slices(n_t, self.block_length), "n_s": n_s,
            "t0_ns": t0_ns,
        }
        self.counters.inc("pass_bys")
        self.get_logger().info(
            f"pass-by {i}: seed {seed}, {n_t} samples x {n_s} sleepers at {rec.fs:g} Hz, "
            f"{info.n_blocks} blocks, passage {info.passage_time:.3f} s, computed in "
            f"{t_compute:.2f} s, digest {scn.digest}")

    def _publish_events(self, pass_id, rec, t0_ns):
        """Publish the defect impacts of the pass-by (TrackEvent), stamped from its start."""
        events = rec.events
        for k, e in enumerate(events):
            msg = TrackEvent()
            msg.header.stamp = stamp_from_ns(t0_ns + int(round(e.time * 1e9)))
            msg.header.frame_id = "track"
            msg.pass_by_id = pass_id
            msg.index = k
            msg.n_events = len(events)
            msg.kind = e.kind
            msg.defect = e.defect
            msg.wheelset = e.wheelset
            msg.position = float(e.position)
            msg.time_from_start = float(e.time)
            msg.peak_force = float(e.peak_force)
            msg.peak_time = stamp_from_ns(t0_ns + int(round(e.peak_time * 1e9)))
            msg.min_force = float(e.min_force)
            msg.static_load = float(e.static_load)
            msg.contact_lost = e.contact_lost
            self.pub_events.publish(msg)
        if events:
            self.get_logger().info(f"pass-by {pass_id}: {len(events)} defect impact(s) on "
                                   f"events ({', '.join(rec.defects)})")

    def _stream_blocks(self):
        cur = self.current
        info = cur["info"]
        t_slice = time.monotonic()
        while cur["next"] < info.n_blocks:
            k = cur["next"]
            sl = cur["slices"][k]
            t_end = info.start_time + sl.stop / info.sample_rate
            if self.rtf > 0.0:
                # when the clock reaches its last sample, never before (ground_propagation's
                # velocity then lags by the acausal lead of the ground's response)
                delay = self.clock.wall_at(t_end - 1.0 / info.sample_rate) - time.time()
                if delay > 0.0:
                    return delay
            else:
                if not self._window_open():
                    return 0.002
                if time.monotonic() - t_slice > _SLICE:
                    return 0.0
            self._publish_block(info, k, sl, cur)
            cur["next"] = k + 1
            if self.pub_clock is not None and self.rtf == 0.0:
                self._publish_clock(t_end)
        self.previous_end = info.end_time
        self.index += 1
        self.current = None
        return 0.0

    def _window_open(self):
        if self.credits.open:
            return True
        if self.count_publishers("geophones/velocity") == 0:
            # no ground_propagation to acknowledge: rely on the DDS acknowledgements
            if self.pub_forces.wait_for_all_acked(Duration(seconds=0.05)):
                self.credits.ack_all()
                return True
            return False
        if time.monotonic() - self._t_last_ack > _STALL:
            self.counters.inc("window_stalls")
            self.get_logger().warning(
                f"no velocity acknowledgement for {_STALL:g} s: reopening the window")
            self.credits.ack_all()
            self._t_last_ack = time.monotonic()
            return True
        return False

    def _publish_block(self, info, k, sl, cur):
        drop = self.scenario.stream.drop_block
        if drop >= 0 and k == drop:
            self.counters.inc("blocks_dropped_injected")
            self.get_logger().warning(f"fault injection: block {k} of pass-by {info.id} "
                                      "not published (stream.drop_block)")
            return
        msg = SleeperForces()
        msg.header.stamp = stamp_from_ns(cur["t0_ns"] + _offset_ns(sl.start, info.sample_rate))
        msg.header.frame_id = "track"
        msg.pass_by_id = info.id
        msg.sequence = k
        msg.last = k == info.n_blocks - 1
        msg.sample_rate = info.sample_rate
        msg.n_samples = sl.stop - sl.start
        msg.sleeper_x = cur["sleeper_x"]
        msg.load_offsets = cur["load_offsets"]
        msg.forces = fill(cur["forces"][sl])
        for attempt in range(_RETRIES):
            try:
                self.pub_forces.publish(msg)
                break
            except RCLError:
                self.counters.inc("publish_retries")
                time.sleep(0.001)
        else:
            raise RuntimeError(f"publish of block {k} failed {_RETRIES} times")
        self.credits.sent(info.id, k)
        self.counters.inc("blocks_published")

    def _tick_clock(self, wall):
        if self.pub_clock is None or self.rtf == 0.0:
            return
        if wall - self._t_clock >= 0.01:
            self._publish_clock(self.clock.now(wall))
            self._t_clock = wall

    def _publish_clock(self, t):
        self.pub_clock.publish(self._clock_cls(clock=stamp(t)))

    def _finish(self):
        # everything published must reach the subscribers before the process exits (in
        # short slices: a SIGINT meanwhile still stops the node at once)
        t_end = time.monotonic() + 5.0
        while not self.stop.set and time.monotonic() < t_end:
            if (self.pub_forces.wait_for_all_acked(Duration(seconds=0.05))
                    and self.pub_pass.wait_for_all_acked(Duration(seconds=0.05))
                    and self.pub_events.wait_for_all_acked(Duration(seconds=0.05))):
                break
        self.diag.update(force=True)
        self.get_logger().info(f"finished {self.index} pass-by(s); counters: "
                               f"{self.counters.summary()}")
        self.finished = True


def _offset_ns(n_samples, fs):
    """Return the duration of ``n_samples`` samples at ``fs`` Hz in integer nanoseconds."""
    return int(round(n_samples * 1e9 / fs))


def main(args=None):
    """Console script ``vehicle_track``."""
    return run(VehicleTrack, args)


if __name__ == "__main__":
    sys.exit(main())
