"""ground_propagation on a continuous site: the world's ground velocity, block after block.

:class:`SiteGround` is what the ground_propagation node runs when the scenario is a site
(:attr:`railvib_ros.config.Scenario.is_site`): :class:`railvib_ros.site.world.SiteWorld` (the
response to every train of ``traffic.*`` plus the site noise ``site.noise``, at every
receiver and component, z up) published on ``geophones/velocity`` in blocks of
``stream.block_length`` model samples on the site clock, with no pause between trains.

The trains' responses are computed ahead of the clock, inside this node (a worker process,
``LOOKAHEAD`` s ahead): the hysteretic ground's response keeps an acausal part
(:data:`railvib_ros.chain.hybrid.IMPULSE_LEAD_SECONDS`), so the velocity at t needs the forces
up to t + 0.25 s, and no topic may deliver a block before its time — vehicle_track streams
the same trains' forces on ``sleeper_forces`` when they act, for observers and recorders.
Both world nodes take the trains from the same ``traffic.*`` (deterministic: seeds per
train); ground_propagation checks every ``pass_by`` vehicle_track announces against its
own train of that id and counts a mismatch (``announcements_mismatched``, logged).

Timing: once the ground responses of every train geometry are cached
(:meth:`railvib_ros.site.world.SiteWorld.prepare`: minutes each on a cold cache; a whole train
has its own), the first train's response is ready and the devices listen (every
station's ``instruments_<STATION>`` subscribed to ``geophones/velocity``, or
``START_SETTLE`` s after a first subscriber), the node starts
the site clock and publishes it on ``site/clock`` (:mod:`railvib_ros.nodes._site`). At real-time
factor F > 0 a block is published when the clock reaches the time of its last sample
(never earlier); at 0 as fast as the subscribers acknowledge. With ``site.duration`` > 0
the last block has ``last = true`` and the node ends.

GeophoneArray of this stream: ``pass_by_id`` 0, ``sequence`` the block number from site
time 0 (block k starts at model sample k·block_length), ``window`` "", ``complete`` true.

With ``das.enabled: true`` the fibre too (:class:`railvib_ros.chain.das.SiteDas`, the samples of
``railvib_site``'s das.h5): each train's strain rate computed in the worker with its
velocity, summed on the site's timeline with the interrogator noise, and published on
``das/strain_rate`` after each velocity block (the output samples up to that block's last
sample: never before their time), ``pass_by_id`` 0, ``sequence`` from site time 0;
``das/waterfall`` at most once a second.
"""

import time

import numpy as np
from rclpy.duration import Duration

from railvib_ros import stream
from railvib_ros.msg import GeophoneArray, PassBy
from railvib_ros.nodes._ros import QOS, CounterPublisher, fill, stamp_from_ns
from railvib_ros.nodes._site import (SITE_CLOCK, read_site_clock, site_clock_message,
                                     site_epoch_ns)

LOOKAHEAD = 60.0       # s of site time: trains are computed this far ahead
ENDLESS = 86400.0      # s: traffic horizon when site.duration = 0
START_SETTLE = 10.0    # s after a first device subscribed, the world starts without the rest
BURST = 20             # blocks per loop turn at real-time factor 0
WORKER_NICE = 10       # niceness added to the train worker process
NOISE_AHEAD = 5.0      # s: noise frames are made this far ahead, after publishing a block


class SiteGround:
    """The site mode of ground_propagation (see the module docstring)."""

    def __init__(self, node, scenario, stop):
        """Build the world, compute its first train, create the publishers."""
        from railvib_ros.site.world import SiteWorld
        self.node, self.scenario, self.stop = node, scenario, stop
        v = scenario.values
        self.duration = v["site.duration"] or ENDLESS
        self.endless = not v["site.duration"]
        t0 = time.monotonic()
        self.world = SiteWorld(scenario, self.duration)
        self.rtf = scenario.stream.real_time_factor
        self.block = scenario.stream.block_length
        self.fs = self.world.fs
        self.n_total = int(round(self.duration * self.fs))
        self.stations = sorted({ch.station for ch in self.world.channels})
        self.counters = stream.Counters("blocks_out", "trains", "announcements_matched",
                                        "announcements_mismatched")
        self.pub = node.create_publisher(GeophoneArray, "geophones/velocity",
                                         QOS["geophones/velocity"])
        self.pub_clock = node.create_publisher(type(site_clock_message(0, 0, 0)), SITE_CLOCK,
                                               QOS[SITE_CLOCK])
        node.create_subscription(PassBy, "pass_by", self._on_pass_by, QOS["pass_by"])
        self.diag = CounterPublisher(node, self.counters)
        rec = scenario.receivers
        self._names = list(rec.names)
        self._rx, self._ry, self._rz = fill(rec.x), fill(rec.y), fill(rec.z)
        self._components = list(rec.components)
        self._job = None
        self._executor = None
        self.das = None
        if v["das.enabled"]:
            self._start_das(node)
        if self.world.trains:
            # the ground responses of every train geometry (minutes each on a cold cache;
            # a whole train has its own) and the first train: before the clock starts, so
            # that the stream never stalls on them (the worker then only reads the cache)
            t_prep = self.world.prepare()
            if t_prep > 2.0:
                node.get_logger().info(f"ground responses of the trains' geometries ready "
                                       f"in {t_prep:.1f} s")
            self.world.store_train(0, self.world.compute_train(0))
            if self.das is not None:
                self._das_parts[0] = self.das.train_part(0)
            self.counters.inc("trains")
        if len(self.world.trains) > 1:
            self._submit(1)
        # the site noise's frames: the first ones now, the next ones a few per block after
        # publishing (every channel's new frame at once would delay one block by ~2 ms each)
        self.world.warm_noise(0)
        self._noise_budget = max(1, -(-2 * len(self.world.channels) * self.block
                                      // int(NOISE_AHEAD * self.fs)))
        self.sequence = 0
        self.epoch_ns = None           # the site clock, once started
        self.clock = None
        self._first_sub = None
        self._t_log = 0.0
        self.finished = False
        node.get_logger().info(
            f"site {scenario.name} digest {scenario.digest}: world ready in "
            f"{time.monotonic() - t0:.1f} s, {len(self.world.channels)} channels at "
            f"{self.fs:g} Hz, {len(self.world.trains)} trains in "
            f"{'endless' if self.endless else '%g s' % self.duration}, stations "
            f"{', '.join(self.stations)}, real-time factor {self.rtf:g}")

    def _start_das(self, node):
        """Make the fibre (checked before any work), its timeline and publishers."""
        from sensor_msgs.msg import Image
        from railvib_ros.chain import das
        from railvib_ros.msg import DasStrainRate
        self.das = das.SiteDas(self.world, record=False)
        m = self.das.model
        self.das_n_out = int(round(self.duration * m.fs))
        self.das_pos = 0                       # next output sample (das rate)
        self.das_seq = 0
        self._das_parts = {}                   # train index -> (j0, ε̇ float32)
        # output j needs model samples up to j·k + half: a train that starts up to that
        # much after a velocity block's end already acts in its DAS samples
        self._das_margin = (0 if m.k == 1 else (m._fir.size - 1) // 2) + m.k
        f = m.fibre
        self._das_channels = (fill(f.channel_s), fill(f.channel_xy[:, 0]),
                              fill(f.channel_xy[:, 1]))
        self.counters.set("das_blocks_out", 0)
        self.pub_das = node.create_publisher(DasStrainRate, "das/strain_rate",
                                             QOS["das/strain_rate"])
        self.pub_waterfall = node.create_publisher(Image, "das/waterfall",
                                                   QOS["das/waterfall"])
        self.waterfall = das.Waterfall(m.n_channels, m.fs)
        self._waterfall_t = 0.0
        node.get_logger().info(
            f"DAS fibre: {m.n_channels} channels, {f.spacing:g} m apart, gauge "
            f"{f.gauge:g} m, {m.fs:g} Hz")

    # ------------------------------------------------------------------ start
    def _devices_ready(self):
        """Return True when every station's device listens (or START_SETTLE s after one)."""
        node = self.node
        ns = node.get_namespace()
        subs = node.get_subscriptions_info_by_topic(node.resolve_topic_name(
            "geophones/velocity"))
        if not subs:
            self._first_sub = None
            return False
        names = {i.node_name for i in subs if i.node_namespace == ns}
        if all(f"instruments_{s}" in names for s in self.stations):
            return True
        if self._first_sub is None:
            self._first_sub = time.monotonic()
        return time.monotonic() - self._first_sub >= START_SETTLE

    def _start_clock(self):
        wall_ns = time.time_ns()
        self.epoch_ns = site_epoch_ns(self.scenario, wall_ns)
        self.wall_epoch_ns = wall_ns
        self.clock = stream.SimClock(self.rtf, wall_epoch=wall_ns * 1e-9, sim_epoch=0.0) \
            if self.rtf > 0 else None
        self.pub_clock.publish(site_clock_message(self.epoch_ns, wall_ns, self.rtf))
        self.node.get_logger().info(
            f"site clock started: site time 0 = {self.epoch_ns} ns "
            f"({'stream.start_time' if self.scenario.stream.start_time else 'wall clock'})")

    # ------------------------------------------------------------------ run loop
    def step(self):
        """Publish the blocks that are due; return the wait (s), or None when done."""
        if self.finished:
            return None
        if self.epoch_ns is None:
            if not self._devices_ready():
                if time.monotonic() - self._t_log > 5.0:
                    self.node.get_logger().info(
                        "waiting for the devices (instruments_<STATION> on "
                        "geophones/velocity) of " + ", ".join(self.stations))
                    self._t_log = time.monotonic()
                return 0.05
            self._start_clock()
        self._prefetch()
        turns = 0
        while self.world.pos < self.n_total:
            end = min(self.world.pos + self.block, self.n_total)
            job = self._job
            reach = end + (self._das_margin if self.das is not None else 0)
            if job is not None and job[0] in self.world.trains_due(reach):
                if not job[1].done():
                    return 0.005     # the worker is computing a train this block needs
                self._collect()
            if self.rtf > 0:
                # published when the clock reaches the block's last sample, never before
                delay = self.clock.wall_at((end - 1) / self.fs) - time.time()
                if delay > 0:
                    return min(delay, 0.05)
            elif turns >= BURST:
                self.pub.wait_for_all_acked(Duration(seconds=0.5))
                return 0.0
            start = self.world.pos
            truth = self.world.advance(end - start)
            self._publish(start, truth, end >= self.n_total)
            if self.das is not None:
                self._publish_das(end)
            self.world.warm_noise(NOISE_AHEAD * self.fs, self._noise_budget)
            turns += 1
        self._finish()
        return None

    def _publish(self, start, truth, last):
        msg = GeophoneArray()
        msg.header.stamp = stamp_from_ns(self.epoch_ns + int(round(start * 1e9 / self.fs)))
        msg.header.frame_id = "track"
        msg.pass_by_id = 0
        msg.sequence = self.sequence
        msg.last = bool(last)
        msg.complete = True
        msg.window = ""
        msg.sample_rate = self.fs
        msg.n_samples = truth.shape[0]
        msg.receiver_names = self._names
        msg.receiver_x, msg.receiver_y, msg.receiver_z = self._rx, self._ry, self._rz
        msg.units = "m/s"
        msg.components = self._components
        msg.velocities = fill(truth.ravel())
        self.pub.publish(msg)
        self.sequence += 1
        self.counters.inc("blocks_out")
        self.diag.update()

    def _publish_das(self, end):
        """Publish the fibre's output samples up to model sample ``end`` (exclusive)."""
        from std_msgs.msg import Header
        from railvib_ros.msg import DasStrainRate
        m = self.das.model
        j1 = min(self.das_n_out, (end - 1) // m.k + 1)
        j0 = self.das_pos
        if j1 <= j0:
            return
        n = j1 - j0
        eps = m.noise(j0, n)
        reach = j1 * m.k + self._das_margin
        for k in sorted(self.world.trains_due(reach)):
            if k not in self._das_parts:
                if self._job is not None and self._job[0] == k:
                    self._collect()           # its result (the step loop waited for it)
                else:
                    self._das_parts[k] = self.das.train_part(k)      # not ahead: in line
            a0, y = self._das_parts[k]
            a, b = max(j0, a0), min(j1, a0 + y.shape[0])
            if a < b:
                eps[a - j0:b - j0] += y[a - a0:b - a0]
        for k, (a0, y) in list(self._das_parts.items()):
            if a0 + y.shape[0] <= j1:
                self._das_parts[k] = (a0, y[:0])     # passed
        self.das_pos = j1
        out = DasStrainRate()
        out.header = Header(stamp=stamp_from_ns(self.epoch_ns + int(round(j0 * 1e9 / m.fs))),
                            frame_id="track")
        out.pass_by_id = 0
        out.sequence = self.das_seq
        self.das_seq += 1
        out.last = bool(j1 >= self.das_n_out)
        out.sample_rate = m.fs
        out.gauge_length = m.fibre.gauge
        out.n_samples = n
        out.n_channels = m.n_channels
        out.channel_s, out.channel_x, out.channel_y = self._das_channels
        out.strain_rate = fill(eps.astype(np.float32))
        self.pub_das.publish(out)
        self.counters.inc("das_blocks_out")
        if self.waterfall.push(eps) and (out.last or time.monotonic() - self._waterfall_t
                                         >= 1.0):
            self._publish_waterfall(out.header.stamp)

    def _publish_waterfall(self, stamp):
        from sensor_msgs.msg import Image
        from std_msgs.msg import Header
        img = self.waterfall.image()
        msg = Image(header=Header(stamp=stamp, frame_id="track"), height=img.shape[0],
                    width=img.shape[1], encoding="mono8", is_bigendian=0, step=img.shape[1])
        msg.data = img.tobytes()
        self.pub_waterfall.publish(msg)
        self._waterfall_t = time.monotonic()

    def _finish(self):
        t_end = time.monotonic() + 5.0
        while not self.stop.set and time.monotonic() < t_end:
            if self.pub.wait_for_all_acked(Duration(seconds=0.05)):
                break
        self.diag.update(force=True)
        self.node.get_logger().info(f"finished the site: {self.sequence} blocks; counters: "
                                    f"{self.counters.summary()}")
        self.finished = True

    # ------------------------------------------------------------------ trains
    def _on_pass_by(self, msg):
        """Check an announced site train against this world's train of that id."""
        if msg.block_length or msg.n_blocks:
            return                     # a paper pass-by, not a site train
        trains = self.world.trains
        ok = msg.id < len(trains) and trains[msg.id].vehicle == msg.vehicle \
            and abs(trains[msg.id].speed - msg.speed) < 1e-9 \
            and trains[msg.id].seed == msg.seed
        if ok:
            self.counters.inc("announcements_matched")
            return
        self.counters.inc("announcements_mismatched")
        self.node.get_logger().error(
            f"pass_by {msg.id} ({msg.vehicle} at {msg.speed:g} m/s, seed {msg.seed}) is not "
            "this world's train of that id: vehicle_track and ground_propagation run "
            "different traffic.* parameters")

    def _submit(self, k):
        from railvib_ros.site.world import compute_train_in_worker
        fut = self._pool().submit(compute_train_in_worker, dict(self.scenario.values),
                                  self.duration, k, self.das is not None)
        self._job = (k, fut)

    def _collect(self):
        k, fut = self._job
        self._job = None
        part = fut.result()
        if self.das is not None:
            part, self._das_parts[k] = part
        self.world.store_train(k, part)
        self.counters.inc("trains")

    def _prefetch(self):
        """Compute the trains due within LOOKAHEAD s in the worker (one at a time)."""
        if self._job is not None:
            if not self._job[1].done():
                return
            self._collect()
        pending = [k for k in sorted(self.world.trains_due(self.world.pos
                                                           + LOOKAHEAD * self.fs))
                   if k not in self.world.train_ends]
        if pending:
            self._submit(pending[0])

    def _pool(self):
        """Return the train worker process (spawned: no fork of a process with DDS).

        A process, not a thread: a train's track model and convolution hold the
        interpreter for seconds. Paced, it runs at a lower priority (it works LOOKAHEAD s
        ahead and can wait; the stream's next block cannot).
        """
        if self._executor is None:
            import multiprocessing
            import os
            from concurrent.futures import ProcessPoolExecutor
            self._executor = ProcessPoolExecutor(
                1, mp_context=multiprocessing.get_context("spawn"),
                initializer=os.nice, initargs=(WORKER_NICE if self.rtf > 0 else 0,))
        return self._executor

    def close(self):
        """Stop the train worker process (a computation in progress is abandoned)."""
        ex = self._executor
        if ex is not None:
            procs = list(getattr(ex, "_processes", {}).values())
            ex.shutdown(wait=False, cancel_futures=True)
            for p in procs:
                if p.is_alive():
                    p.terminate()
            self._executor = None


def wait_for_site_clock(node, callback):
    """Subscribe to ``site/clock``; call ``callback(epoch_ns, wall_epoch_ns)`` on each."""
    from sensor_msgs.msg import TimeReference
    return node.create_subscription(TimeReference, SITE_CLOCK,
                                    lambda m: callback(*read_site_clock(m)), QOS[SITE_CLOCK])
