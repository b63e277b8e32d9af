"""vehicle_track on a continuous site: the traffic's trains, their forces and ground truth.

:class:`SiteTraffic` is what the vehicle_track node runs when the scenario is a site
(:attr:`railvib_ros.config.Scenario.is_site`): the trains of ``traffic.*`` (timetable or
generator, :func:`railvib_ros.site.traffic.trains`), each the vehicle/track model of the
scenario with the train's overrides and the site's equivalent support, its forces tapered
in and out (:func:`railvib_ros.site.world.train_forces`, the forces the world's ground responds
to). On the site clock (``site/clock``, started by ground_propagation):

* ``pass_by`` (PassBy, the ground truth: id = train number, consist, speed, seed, defects,
  start and end on the site clock, ``block_length`` = ``n_blocks`` = 0) and its impacts on
  ``events`` (TrackEvent), published when the clock reaches the train's first force
  sample;
* ``sleeper_forces``: its forces in blocks of ``stream.block_length`` samples numbered
  from 0 within the train, each published when the clock reaches its last sample.

Trains are computed ``LOOKAHEAD`` s ahead (a worker thread: the track model releases the
interpreter). At real-time factor 0 the blocks go out as fast as the subscribers
acknowledge. With ``site.duration`` > 0 the node ends after the last train that starts
within it.
"""

import time

from rclpy.duration import Duration

from railvib_ros import stream
from railvib_ros.util import parallel as _parallel
from railvib_ros.msg import SleeperForces
from railvib_ros.nodes._ros import fill, stamp_from_ns
from railvib_ros.nodes._site import pass_by_message, track_event_messages
from railvib_ros.nodes._site_world import ENDLESS, wait_for_site_clock

LOOKAHEAD = 60.0       # s of site time: trains are computed this far ahead
BURST = 20             # blocks per loop turn at real-time factor 0


class SiteTraffic:
    """The site mode of vehicle_track (see the module docstring)."""

    def __init__(self, node, scenario, stop, publishers):
        """Build the traffic and the shared support; wait for the site clock."""
        from railvib_ros.site import traffic
        from railvib_ros.chain import hybrid
        self.node, self.scenario, self.stop = node, scenario, stop
        self.pub_pass, self.pub_forces, self.pub_events = publishers
        v = scenario.values
        self.duration = v["site.duration"] or ENDLESS
        self.trains = traffic.trains(scenario, self.duration)
        base = hybrid.Chain(scenario)
        self.shared = {"ballast.equivalent_stiffness": float(base.keq),
                       "ballast.equivalent_damping": float(base.ceq)}
        self.rtf = scenario.stream.real_time_factor
        self.block = scenario.stream.block_length
        self.counters = node.counters
        self.epoch_ns = None
        self.clock = None
        self.k = 0                     # the train being streamed
        self.current = None            # (truth, forces, sleeper_x, load_offsets, next block)
        self._jobs = {}                # train index -> Background computing it
        self.finished = False
        self._t_log = 0.0
        wait_for_site_clock(node, self._on_clock)
        node.get_logger().info(
            f"site {scenario.name}: {len(self.trains)} trains in "
            f"{'endless' if not v['site.duration'] else '%g s' % self.duration}, "
            "waiting for the site clock (ground_propagation)")

    def _on_clock(self, epoch_ns, wall_epoch_ns):
        if self.epoch_ns is None:
            self.epoch_ns = epoch_ns
            self.clock = stream.SimClock(self.rtf, wall_epoch=wall_epoch_ns * 1e-9,
                                         sim_epoch=0.0) if self.rtf > 0 else None

    def _compute(self, k):
        from railvib_ros.site.world import TrainTruth, train_forces
        tr = self.trains[k]
        forces, rec, scn = train_forces(self.scenario, tr, self.shared)
        n_t = forces.shape[0]
        truth = TrainTruth(k, tr, scn, tr.time, tr.time + (n_t - 1) / rec.fs, n_t, rec.fs,
                           float(rec.passage_time), tuple(rec.defects), tuple(rec.events))
        return truth, forces, fill(rec.sleeper_x), fill(rec.load_offsets)

    def _prefetch(self, now_site):
        """Start the trains due within LOOKAHEAD s of ``now_site``, two jobs at most.

        From the train after the one being streamed: its job is consumed, and counting
        it again would compute it twice and hold a slot of the two for ever.
        """
        for k in range(self.k + (self.current is not None), len(self.trains)):
            if self.trains[k].time > now_site + LOOKAHEAD:
                break
            if k not in self._jobs and len(self._jobs) < 2:
                self._jobs[k] = _parallel.Background(self._compute, k)

    def _due(self, t_site):
        """Seconds until site time ``t_site`` is reached (<= 0: due)."""
        if self.clock is None:
            return 0.0
        return self.clock.wall_at(t_site) - time.time()

    def step(self):
        """Publish what is due; return the wait (s), or None when done."""
        if self.finished:
            return None
        if self.epoch_ns is None:
            self._prefetch(0.0)
            return 0.05
        now_site = self.clock.now(time.time()) if self.clock else float("inf")
        self._prefetch(self.trains[self.k].time if self.clock is None and
                       self.k < len(self.trains) else now_site)
        turns = 0
        while True:
            if self.current is None:
                if self.k >= len(self.trains):
                    return self._finish()
                job = self._jobs.get(self.k)
                if job is None:        # due before the lookahead reached it: start it now
                    job = self._jobs[self.k] = _parallel.Background(self._compute, self.k)
                wait = self._due(self.trains[self.k].time)
                if wait > 0:
                    return min(wait, 0.05)
                if not job.done():
                    return 0.005
                truth, forces, sx, lo = job.result()
                del self._jobs[self.k]
                self.pub_pass.publish(pass_by_message(truth, self.epoch_ns))
                for msg in track_event_messages(truth, self.epoch_ns):
                    self.pub_events.publish(msg)
                self.counters.inc("pass_bys")
                self.current = [truth, forces, sx, lo, 0]
            truth, forces, sx, lo, b = self.current
            n_t = forces.shape[0]
            a = b * self.block
            e = min(a + self.block, n_t)
            wait = self._due(truth.start + (e - 1) / truth.sample_rate)
            if wait > 0:
                return min(wait, 0.05)
            if self.clock is None and turns >= BURST:
                self.pub_forces.wait_for_all_acked(Duration(seconds=0.5))
                return 0.0
            msg = SleeperForces()
            msg.header.stamp = stamp_from_ns(self.epoch_ns + int(round(
                (truth.start + a / truth.sample_rate) * 1e9)))
            msg.header.frame_id = "track"
            msg.pass_by_id = truth.index
            msg.sequence = b
            msg.last = e >= n_t
            msg.sample_rate = float(truth.sample_rate)
            msg.n_samples = e - a
            msg.sleeper_x, msg.load_offsets = sx, lo
            msg.forces = fill(forces[a:e])
            self.pub_forces.publish(msg)
            self.counters.inc("blocks_published")
            turns += 1
            if e >= n_t:
                self.current = None
                self.k += 1
            else:
                self.current[4] = b + 1

    def _finish(self):
        if self.scenario.values["site.duration"] == 0:
            return 1.0                 # endless traffic: nothing more within the horizon
        wait = self._due(self.duration)
        if wait > 0:
            return min(wait, 0.5)      # the site runs on: end with it
        t_end = time.monotonic() + 5.0
        while not self.stop.set and time.monotonic() < t_end:
            if (self.pub_forces.wait_for_all_acked(Duration(seconds=0.05))
                    and self.pub_pass.wait_for_all_acked(Duration(seconds=0.05))):
                break
        self.node.get_logger().info(f"site traffic finished: {self.k} trains; counters: "
                                    f"{self.counters.summary()}")
        self.finished = True
        return None
