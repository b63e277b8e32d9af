"""ground_propagation: sleeper forces → ground velocity at the geophones.

``ros2 run railvib_ros ground_propagation``

On a continuous site (a scenario with ``traffic.*``) the node is the world's ground: a
continuous ``geophones/velocity`` on the site clock, every train plus the site noise
(:mod:`railvib_ros.nodes._site_world`). Otherwise, for the paper's pass-bys:

Subscribes ``pass_by`` (transient local) and ``sleeper_forces``; publishes
``geophones/velocity`` (railvib_ros/GeophoneArray, reliable, depth 1000): per force block
one velocity block with the same pass-by id, sequence number and stamp, the velocity at
every configured receiver, in the components ``receivers.components`` (default ``[z]``;
``[x, y, z]`` for three-component geophones; GeophoneArray.components, velocities
(samples, receivers, components) row-major), z **positive upward** (REP 103 z; the physics
core is downward positive, the sign of z is flipped here when packing), x along the track,
y left: the sensor stream, the response to the unwindowed forces (``window = ""``).

It also publishes ``geophones/analysis`` (GeophoneArray, same QoS, ``window`` =
PassBy.window): the response to the forces multiplied by the pass-by's analysis window
(:class:`railvib_ros.stream.BlockWindow`, PassBy.window over PassBy.n_samples), through a
second convolver of the same responses, continued with zero force after the last block
until the whole response is out. That record (:func:`railvib_ros.stream.analysis_info`)
starts ``lead`` samples before the first force sample and is
:func:`railvib_ros.chain.hybrid.spectral_length` samples long: the one whose periodogram is the
offline S_vv of :meth:`railvib_ros.chain.hybrid.Chain.band_levels`. Its blocks have the pass-by's
block length, numbered from 0, stamped at their own start (``start - lead`` for block 0);
block k needs only force blocks 0 … k, so it has no lead latency. The blocks of lost force
blocks (k < n_blocks) are not published, in either stream.

The velocity is the causal, streaming FFT convolution of the forces with the impulse
responses of the layered-ground transfer mobilities (those of the offline chain,
:meth:`railvib_ros.chain.hybrid.Chain.impulse_responses`), block by block with
:class:`railvib_ros.stream.SparseBlockConvolver`: equal to the offline
:func:`railvib_ros.chain.coupling.convolve` of the whole record. Receivers on a line parallel
to the uniform straight track (a geophone array) take the line fast path instead
(:class:`railvib_ros.chain.line_array.LineBlockConvolver`: a convolution in time and x, O(N log N)
in receivers; the same result, test_line_array). The mobility table and the
impulse responses are computed (or read from the on-disk cache, ``io/cache.py``) at
start-up, before the node subscribes to ``sleeper_forces``, so no block arrives before it
is ready; it subscribes only once the analyser of its namespace listens to
``geophones/velocity`` (or, without an analyser in the graph, another subscriber has for
3 s: :class:`~railvib_ros.nodes._gate.ConsumerGate`), so the velocity is not streamed into
the void.

The responses keep the acausal part of the hysteretic ground response, ``lead`` =
:data:`railvib_ros.chain.hybrid.IMPULSE_LEAD_SECONDS` before t = 0 (so does the offline chain):
the velocity at time t needs the forces up to t + lead. The node re-blocks its output
(:class:`railvib_ros.stream.LeadAligner`) so that velocity block k covers exactly the
samples of force block k, and after the last force block it flushes the remaining
response. vehicle_track publishes each force block when the clock reaches its last
sample, so at real-time factor 1 the velocity of time t goes out once the forces up to
t + lead are in (latency: the lead plus a block); the flushed response after the last
force block and the analysis stream are held until the clock reaches their last samples
(:class:`~railvib_ros.nodes._gate.StampGate`): no block is published before it happened.

With ``das.enabled: true`` it also streams the DAS fibre (:mod:`railvib_ros.chain.das`,
docs/das.md): ``das/strain_rate`` (railvib_ros/DasStrainRate, reliable, depth 1000), per
force block the strain-rate samples it completes (the convolution's lead, and the
decimation filter's half length, later), the channels' positions in every block, numbered
from 0 per pass-by, the last one after the whole response (``last``); and once a second
``das/waterfall`` (sensor_msgs/Image, mono8: the last 10 s, rms per 20 ms per channel
group, 40-140 dB re 1e-9 1/s) for Foxglove's Image panel.

Input checks, each logged, counted on ``~/counters`` and dropped without stopping the node:
blocks of an unannounced pass-by (a block that overtakes its PassBy is held for up to 10 s
first), wrong array lengths, non-finite values, a sample rate or
sleeper layout other than announced, duplicates. A sequence gap is counted, the missing
samples are taken as zero force (so later blocks keep their timing) and every later block
of that pass-by is marked ``complete = false``. A node that joins in the middle of a
pass-by (restarted) skips to the next pass-by.
"""

import sys
import time
from dataclasses import dataclass, field

from railvib_ros.nodes._ros import (QOS, CounterPublisher, Node, PublisherWatch, block_intake,
                                    declare_scenario, fill, pass_by_info, read, stamp_from_ns,
                                    stream_limits, watch_parameters)
from railvib_ros.nodes._gate import ConsumerGate, StampGate
from railvib_ros.nodes._run import run

import numpy as np

from railvib_ros import stream
from railvib_ros.msg import GeophoneArray, PassBy, SleeperForces
from std_msgs.msg import Header

_DIRECT_BYTES = 500e6  # direct responses' transforms above this: the line path (if a line)
_KEEP_PASS_BYS = 20    # announcements remembered (the transient-local depth is 10)
_HOLD = 10.0           # s a block may wait for its PassBy (beyond a 3 s DDS heartbeat)


class _Geometry:
    """The parts of a force record that determine the impulse responses.

    Stands in for a :class:`railvib_ros.chain.hybrid.ForceRecord` (``forces`` only has the shape
    of a record, it is never read).
    """

    def __init__(self, sleeper_x, load_offsets, fs, n_samples=4096):
        self.sleeper_x = np.array(sleeper_x, dtype=float)
        self.load_offsets = np.array(load_offsets, dtype=float)
        self.fs = float(fs)
        self.forces = np.broadcast_to(0.0, (int(n_samples), self.sleeper_x.size))


class _GroundModel:
    """Mobility table and impulse responses of the scenario, as the offline chain has them.

    :class:`railvib_ros.chain.hybrid.Chain` builds the table (from the disk cache when present)
    and the impulse responses, so the streamed velocity is the offline one. The responses
    for the uniform straight track the scenario describes are computed at start-up; another
    sleeper layout in the stream gets its own (logged) when its first block arrives.
    """

    def __init__(self, scenario):
        from railvib_ros.chain.hybrid import Chain
        self.chain = Chain(scenario)
        self.table_from_cache = bool(getattr(self.chain.table, "from_cache", False))
        from railvib_ros.io.cache import Memo
        # per sleeper layout: h (direct) or (h_K, geometry) (line fast path)
        self._h = Memo(4, "impulse responses of the streamed layouts")
        self._conv = None
        self.h_from_cache = False
        self.n_layouts = 0
        if not scenario.track["bay_lengths"]:
            from railvib_ros.track.layout import straight_sleeper_x
            xs = straight_sleeper_x(self.chain.track, self.chain.laps)
            self.convolver(xs, scenario.ballast.load_offsets, scenario.sample_rate,
                           scenario.stream.block_length)

    def lead(self, fs):
        """Return the samples the responses keep before t = 0 (the convolver's latency)."""
        return self.chain.impulse_lead(fs)

    def impulse_responses(self, sleeper_x, load_offsets, fs):
        """Return h (n_taps, n_s, n_rec·n_c) for a sleeper layout (cached by layout).

        Channel j·n_c + c is component c of receiver j (:meth:`hybrid.Chain.split_channels`).
        """
        geo = _Geometry(sleeper_x, load_offsets, fs)
        # positions to the nm: the layout predicted at start-up and the streamed one may
        # differ by rounding
        key = (geo.fs, np.round(geo.sleeper_x, 9).tobytes(),
               np.round(geo.load_offsets, 9).tobytes())
        if geo.sleeper_x.size == 0 or geo.load_offsets.size == 0:
            raise ValueError("no sleepers or no load points in the block")

        def compute():
            h = self._cached_responses(geo)
            self.n_layouts += 1
            return h
        return self._h.get(key, compute)

    def _cached_responses(self, geo):
        # keyed by exactly what h depends on (Chain.impulse_key: the mobilities' key, with
        # the ground's and their versions) and the version of the transform
        from railvib_ros.chain import hybrid
        arrays, self.h_from_cache, _ = hybrid.IMPULSE_RESPONSES.load_or_compute(
            self.chain.impulse_key(geo.fs, geo.sleeper_x, geo.load_offsets),
            lambda: {"h": self.chain.impulse_responses(geo)[0]},
            what="computing the impulse responses of the layout")
        return arrays["h"]

    def convolver(self, sleeper_x, load_offsets, fs, block_length):
        """Return a block convolver in zero state for a pass-by.

        :class:`railvib_ros.stream.SparseBlockConvolver` (the result of
        :class:`railvib_ros.chain.coupling.BlockConvolver`, skipping the sleepers without force);
        one per layout is kept and reset, so the responses are transformed once.
        """
        fast = self._line_convolver(sleeper_x, load_offsets, fs, block_length)
        if fast is not None:
            fast.reset()
            return fast
        h = self.impulse_responses(sleeper_x, load_offsets, fs)
        if (self._conv is None or self._conv[0] is not h
                or self._conv[1].block_length < block_length):
            self._conv = (h, stream.SparseBlockConvolver(h, block_length))
        conv = self._conv[1]
        conv.reset()
        return conv

    def _line_convolver(self, sleeper_x, load_offsets, fs, block_length, always=False):
        """Return the line fast path's convolver, or None where it does not apply.

        Receivers on a line parallel to the track (uniform spacing, one y, z = 0) over the
        uniform straight track (:mod:`railvib_ros.chain.line_array`): O(N log N) in receivers
        instead of receivers × sleepers, where it costs less than the direct sum over the
        loaded sleepers (:func:`~railvib_ros.chain.line_array.cheaper_than_direct`) or the direct
        responses would take more than :data:`_DIRECT_BYTES` (``always``: regardless); one
        per layout, kept like the direct one.
        """
        from railvib_ros.chain import line_array
        scn = self.chain.scenario
        if np.any(np.asarray(scn.receivers.z, dtype=float) != 0.0):
            return None
        line = line_array.find_line(scn.receivers.xy)
        if line is None:
            return None
        key = ("line", float(fs), np.round(np.asarray(sleeper_x, dtype=float), 9).tobytes(),
               np.round(np.asarray(load_offsets, dtype=float), 9).tobytes())
        got = self._h.find(key)
        if got is None:
            geo = line_array.line_geometry(line, np.asarray(sleeper_x, dtype=float))
            # live, the direct sum touches only the loaded sleepers (about n_bays of them)
            n_act = min(int(scn.track["n_bays"]), np.size(sleeper_x))
            n_c = len(self.chain.components)
            # the direct responses' transforms: 16 B × frequencies × sleepers × channels
            # (100 geophones: 1 GB, and as much again for h), the line kernel's ~1/30 of it
            from scipy.fft import next_fast_len
            from railvib_ros.chain.hybrid import IMPULSE_SECONDS
            n_taps = int(round(IMPULSE_SECONDS * fs))
            n_fft = next_fast_len(int(block_length) + n_taps - 1, real=True)
            direct_bytes = 16.0 * (n_fft // 2 + 1) * np.size(sleeper_x) * line.n * n_c
            cheaper = geo is not None and line_array.cheaper_than_direct(
                geo, n_c, n_act, n_taps, block_length)
            if geo is None or not (always or direct_bytes > _DIRECT_BYTES or cheaper):
                return None
            got = self.chain.line_impulse(fs, np.asarray(sleeper_x, dtype=float),
                                          np.asarray(load_offsets, dtype=float), line,
                                          self.chain.components)
            if got is None:
                return None
            got = self._h.put(key, got)
            self.n_layouts += 1
        if (self._conv is None or self._conv[0] is not got
                or self._conv[1].block_length < block_length):
            # single precision: ~1e-7 of the peak (the bound is 1e-6), half the kernel's reads
            self._conv = (got, line_array.LineBlockConvolver(got[0], got[1], block_length,
                                                             single=True))
        return self._conv[1]


@dataclass
class _StreamedPassBy:
    """The pass-by being streamed: its two convolutions and what they have done so far.

    The sensor stream convolves the forces, the analysis stream the windowed forces
    through a twin of the same convolver; each goes through its aligner to blocks.
    """

    info: stream.PassByInfo             # the force record, as its PassBy announced it
    analysis_info: stream.PassByInfo    # the analysis record (stream.analysis_info)
    n_sleepers: int                     # sleepers of the layout of the first block
    tracker: stream.SequenceTracker     # the force blocks' sequence numbers
    convolver: object                   # sensor stream: Sparse- or LineBlockConvolver
    aligner: stream.LeadAligner         # sensor stream: velocity block k = force block k
    analysis_convolver: object          # convolver.twin()
    analysis_aligner: stream.LeadAligner
    window: stream.BlockWindow          # PassBy.window over PassBy.n_samples
    # sequence → header of its force block, until its velocity block goes out
    headers: dict = field(default_factory=dict)
    lost: set = field(default_factory=set)      # sequences of the force blocks lost
    das: object = None                  # chain.das.DasStream (das.enabled), or None
    das_t0_ns: int = 0                  # DAS: stamp of the pass-by's first force sample
    das_sequence: int = 0               # DAS: the next DasStrainRate.sequence


class GroundPropagation(Node):
    """Streams the receiver velocities of the force blocks."""

    def __init__(self, stop):
        """Validate the scenario, build the mobility table, then subscribe."""
        super().__init__("ground_propagation")
        self.scenario = declare_scenario(self)
        self.site = None
        if self.scenario.is_site:
            # a continuous site: the world's velocity stream (nodes/_site_world.py)
            from railvib_ros.nodes._site_world import SiteGround
            self.site = SiteGround(self, self.scenario, stop)
            return
        self.counters = stream.Counters(
            "blocks_in", "blocks_out", "analysis_blocks_out", "dropped_unknown_pass_by",
            "dropped_size", "dropped_nan", "dropped_length", "dropped_layout", "dropped_old",
            "dropped_mid_pass_by", "dropped_magnitude", "dropped_sample_rate",
            "dropped_pass_by", "conflicts", "multiple_publishers", "gaps", "blocks_lost",
            "pass_bys", "das_blocks_out")
        rec = self.scenario.receivers
        self.receiver_names = list(rec.names)
        self._rx, self._ry, self._rz = fill(rec.x), fill(rec.y), fill(rec.z)
        self.components = list(rec.components)
        # core (x, y, z down) → message (x, y, z up), per channel j·n_c + c
        self._sign = np.tile([-1.0 if c == "z" else 1.0 for c in self.components], len(rec))
        t0 = time.monotonic()
        self.model = _GroundModel(self.scenario)
        self.get_logger().info(
            f"ground model ready in {time.monotonic() - t0:.2f} s (table "
            f"{'from cache' if self.model.table_from_cache else 'computed'}, impulse responses "
            f"{'from cache' if self.model.h_from_cache else 'computed'}): {len(rec)} "
            f"receivers × {''.join(self.components)}, digest {self.scenario.digest}")
        self.pub = self.create_publisher(GeophoneArray, "geophones/velocity",
                                         QOS["geophones/velocity"])
        self.pub_analysis = self.create_publisher(GeophoneArray, "geophones/analysis",
                                                  QOS["geophones/analysis"])
        self.das = None
        if self.scenario.values["das.enabled"]:
            self._start_das()
        self.diag = CounterPublisher(self, self.counters)
        # at factor 1 no block goes out before the time of its last sample: the flushed
        # response after the last force block, and the analysis stream, run ahead of it
        self.stamp_gate = StampGate(self, self.scenario.stream.real_time_factor == 1.0)
        watch_parameters(self, self._apply)
        # announcements, blocks ahead of their PassBy, drops, joins mid-stream, gaps
        # |force| on a sleeper <= 10 x the largest axle load (at least 1 MN): the
        # dynamic sleeper forces of the model stay well below one axle load
        f_max = 10.0 * max(max(self.scenario.vehicle["axle_loads"]), 1.0e5)
        self.intake = block_intake(self, self.counters, hold=_HOLD, keep=_KEEP_PASS_BYS,
                                   gap_note="results of this pass-by are marked incomplete",
                                   limits=stream_limits(self.scenario, f_max, "N"))
        PublisherWatch(self, self.intake, self.counters, ("pass_by", "sleeper_forces"))
        self.current = None     # the _StreamedPassBy being streamed
        self.create_subscription(PassBy, "pass_by", self._on_pass_by, QOS["pass_by"])
        self._forces_sub = None
        self._t_wait_log = time.monotonic()
        # vehicle_track's velocity subscription only reads acknowledgements: not a consumer
        self.consumer_gate = ConsumerGate(self, "geophones/velocity", "analyser",
                                          ignore=("vehicle_track",))
        self._wait_timer = self.create_timer(0.02, self._subscribe_when_consumed)

    def _start_das(self):
        """Make the fibre's model (das.enabled), its kernel for the layout, its publishers."""
        from railvib_ros.chain import das
        from railvib_ros.msg import DasStrainRate
        from sensor_msgs.msg import Image
        t0 = time.monotonic()
        m = self.das = das.DasModel(self.model.chain)
        scn = self.scenario
        if not scn.track["bay_lengths"]:
            from railvib_ros.track.layout import straight_sleeper_x
            xs = straight_sleeper_x(m.chain.track, m.chain.laps)
            das.DasStream(m, xs, scn.ballast.load_offsets, scn.stream.block_length)
        f = m.fibre
        self._das_channels = (fill(f.channel_s), fill(f.channel_xy[:, 0]),
                              fill(f.channel_xy[:, 1]))
        self.pub_das = self.create_publisher(DasStrainRate, "das/strain_rate",
                                             QOS["das/strain_rate"])
        self.pub_waterfall = self.create_publisher(Image, "das/waterfall",
                                                   QOS["das/waterfall"])
        self.waterfall = das.Waterfall(m.n_channels, m.fs)
        self._waterfall_stamp = None
        self.create_timer(1.0, self._publish_waterfall)
        self.get_logger().info(
            f"DAS fibre ready in {time.monotonic() - t0:.2f} s: {m.n_channels} channels, "
            f"{f.spacing:g} m apart, gauge {f.gauge:g} m, {m.fs:g} Hz, path {m.path}")

    def _das_block(self, cur, j0, eps, last=False):
        """Publish a DAS block (j0: its first output sample of the pass-by); feed the image."""
        from railvib_ros.msg import DasStrainRate
        if eps.shape[0] == 0 and not last:
            return
        m = self.das
        out = DasStrainRate()
        stamp_ns = cur.das_t0_ns + int(round(j0 * 1e9 / m.fs))
        out.header = Header(stamp=stamp_from_ns(stamp_ns), frame_id="track")
        out.pass_by_id = cur.info.id
        out.sequence = cur.das_sequence
        cur.das_sequence += 1
        out.last = bool(last)
        out.sample_rate = m.fs
        out.gauge_length = m.fibre.gauge
        out.n_samples = eps.shape[0]
        out.n_channels = m.n_channels
        out.channel_s, out.channel_x, out.channel_y = self._das_channels
        out.strain_rate = fill(np.asarray(eps, dtype=np.float32))
        self.stamp_gate.publish(self.pub_das, out)
        self.counters.inc("das_blocks_out")
        if self.waterfall.push(eps):
            self._waterfall_stamp = out.header.stamp
        if last:                       # the pass-by's picture at once (factor 0 too)
            self._publish_waterfall()

    def _publish_waterfall(self):
        """Publish the waterfall image (once a second, when it has new rows)."""
        from sensor_msgs.msg import Image
        if self._waterfall_stamp is None:
            return
        img = self.waterfall.image()
        msg = Image(header=Header(stamp=self._waterfall_stamp, frame_id="track"),
                    height=img.shape[0], width=img.shape[1], encoding="mono8",
                    is_bigendian=0, step=img.shape[1])
        msg.data = img.tobytes()
        self.pub_waterfall.publish(msg)
        self._waterfall_stamp = None

    def step(self):
        """Site mode: publish the blocks that are due (else: callbacks only)."""
        return 0.05 if self.site is None else self.site.step()

    def close(self):
        """Site mode: stop the train worker."""
        if self.site is not None:
            self.site.close()

    def _analysis_pending(self):
        """Return True while this namespace's analyser is up but not on geophones/analysis."""
        ns = self.get_namespace()
        if not any(n == "analyser" and s == ns for n, s in self.get_node_names_and_namespaces()):
            return False
        subs = self.get_subscriptions_info_by_topic(
            self.resolve_topic_name("geophones/analysis"))
        return not any(i.node_name == "analyser" and i.node_namespace == ns for i in subs)

    def _subscribe_when_consumed(self):
        # take force blocks only once the analyser (if it is up) listens to both streams
        if not self.consumer_gate.ready() or self._analysis_pending():
            if time.monotonic() - self._t_wait_log > 5.0:
                self.get_logger().info("waiting for analyser (or another geophones/velocity "
                                       "subscriber)")
                self._t_wait_log = time.monotonic()
            return
        self._wait_timer.cancel()
        self.destroy_timer(self._wait_timer)
        self._forces_sub = self.create_subscription(
            SleeperForces, "sleeper_forces", self._on_forces, QOS["sleeper_forces"])
        self.get_logger().info("subscribed to sleeper_forces")

    # ------------------------------------------------------------------ callbacks
    def _apply(self, scenario):
        # everything this node uses is read_only; the others are validated and kept
        self.scenario = scenario

    def _on_pass_by(self, msg):
        try:
            info = pass_by_info(msg)
            if not self.intake.admit(info):      # sample rate, memory budget
                return
            stream.BlockWindow(info.window, info.n_samples, info.window_flat_fraction)
        except ValueError as exc:
            self.intake.drop("dropped_size", f"PassBy {msg.id} rejected: {exc}")
            return
        renewed, parked = self.intake.announce(info.id, info)
        # renewed: the same id announcing another pass-by: vehicle_track was restarted
        if renewed and self.current is not None and self.current.info.id == info.id:
            self.current = None
        for m in parked:                         # blocks that overtook their announcement
            self._on_forces(m, counted=True)

    def _check_forces(self, msg, info):
        """Return the forces of a block (n, n_s); raise MalformedBlock if unusable.

        The one validation of the intake: sizes, finite, |force| bound, sample rate, and
        sleeper_x and load_offsets equal to those of the pass-by's first block.
        """
        return self.intake.check(
            info, msg.sequence, read(msg.forces), msg.n_samples, len(msg.sleeper_x),
            msg.sample_rate, layout={"sleeper_x": read(msg.sleeper_x),
                                     "load_offsets": read(msg.load_offsets)},
            what="forces")

    def _on_forces(self, msg, counted=False):
        if not counted:
            self.counters.inc("blocks_in")
        pid, seq = msg.pass_by_id, msg.sequence
        intake = self.intake
        info = intake.announced(pid, seq, msg, time.monotonic())
        if info is None:
            return
        block = intake.valid(pid, seq, self._check_forces, msg, info)
        if block is None:
            return
        digest = stream.payload_digest(block, read(msg.sleeper_x), read(msg.load_offsets),
                                       msg.header.stamp.sec, msg.header.stamp.nanosec)
        if intake.duplicate(pid, seq, digest) != "new":
            return
        intake.taken(pid)
        self.stamp_gate.observe(msg)    # the forces arrive when due: the clock's shift
        if intake.skipping == pid:
            self.counters.inc("dropped_mid_pass_by")
            return
        n_s = len(msg.sleeper_x)
        cur = self.current
        if cur is None or cur.info.id != pid:
            if not intake.starts(pid, seq):
                return
            try:
                n_layouts, t0 = self.model.n_layouts, time.monotonic()
                convolver = self.model.convolver(read(msg.sleeper_x), read(msg.load_offsets),
                                                 info.sample_rate, info.block_length)
                if self.model.n_layouts != n_layouts:
                    self.get_logger().warning(
                        f"pass-by {pid}: sleeper layout other than predicted at start-up; "
                        f"impulse responses made in {time.monotonic() - t0:.2f} s")
            except ValueError as exc:
                intake.drop("dropped_layout", f"pass-by {pid}: {exc}")
                intake.skipping = pid
                return
            from railvib_ros.chain.hybrid import spectral_length
            lead = self.model.lead(info.sample_rate)
            ainfo = stream.analysis_info(info, spectral_length(info.n_samples,
                                                               info.sample_rate), lead)
            n_rec = len(self.receiver_names) * len(self.components)     # channels
            cur = self.current = _StreamedPassBy(
                info=info, analysis_info=ainfo, n_sleepers=n_s,
                tracker=stream.SequenceTracker(info.n_blocks), convolver=convolver,
                aligner=stream.LeadAligner(lead, info.n_samples, info.block_length, n_rec),
                # the analysis stream: windowed forces through a second convolver
                analysis_convolver=convolver.twin(),
                analysis_aligner=stream.LeadAligner(0, ainfo.n_samples, info.block_length,
                                                    n_rec),
                window=stream.BlockWindow(info.window, info.n_samples,
                                          info.window_flat_fraction))
            self.counters.inc("pass_bys")
            if self.das is not None:
                from railvib_ros.chain import das
                try:
                    cur.das = das.DasStream(self.das, read(msg.sleeper_x),
                                            read(msg.load_offsets), info.block_length)
                except ValueError as exc:      # a layout beyond the ground's reach
                    self.get_logger().error(f"pass-by {pid}: no DAS: {exc}")
                    cur.das = None
                st = msg.header.stamp
                cur.das_t0_ns = (st.sec * 1_000_000_000 + st.nanosec
                                 - int(round(seq * info.block_length * 1e9 / info.sample_rate)))
        if n_s != cur.n_sleepers:
            intake.drop("dropped_layout", f"pass-by {pid} block {seq}: {n_s} sleepers, "
                        f"expected {cur.n_sleepers}")
            return
        status = cur.tracker.check(seq)
        if not intake.in_sequence(pid, seq, status):
            return
        conv, aligner = cur.convolver, cur.aligner
        for k in status.missing:       # keep the timing: the lost samples count as zero
            cur.lost.add(k)
            zeros = np.zeros((info.block_size(k), n_s))
            self._publish(cur, aligner.push(conv.process(zeros)))
            self._publish_analysis(cur, zeros)
            if cur.das is not None:
                self._das_block(cur, *cur.das.process(zeros))
        cur.headers[seq] = msg.header
        # both streams of the block in one pass over the responses (their main cost)
        y, y_analysis = conv.process_pair(
            block, cur.analysis_convolver, cur.window.apply(block, seq * info.block_length))
        self._publish(cur, aligner.push(y))
        self._publish_analysis(cur, None, y_analysis)
        if cur.das is not None:
            self._das_block(cur, *cur.das.process(block))
        if msg.last or seq == info.n_blocks - 1:
            while aligner.remaining:       # the response still due after the last force
                n_z = min(info.block_length, aligner.remaining)
                self._publish(cur, aligner.push(conv.process(np.zeros((n_z, n_s)))))
            if cur.das is not None:
                # before the analysis stream's end, which ends the pass-by for the graph
                # (the partitioned convolvers' flush costs as much as streaming)
                self._das_block(cur, *cur.das.flush(), last=True)
            aaligner = cur.analysis_aligner
            while aaligner.remaining:      # the whole response to the windowed forces
                n_z = min(info.block_length, aaligner.remaining)
                self._publish_analysis(cur, np.zeros((n_z, n_s)))
            self.current = None
        else:
            # the next block's sums over the past frames, now that this one is out: off
            # the latency path (the partitioned line convolver; both streams in one pass)
            if hasattr(conv, "prepare"):
                conv.prepare(cur.analysis_convolver)
            if cur.das is not None:
                cur.das.prepare()
        if msg.last or status.missing:
            self.diag.update(force=True)

    def _publish(self, cur, blocks):
        """Publish the velocity blocks completed by the aligner (not those of lost input)."""
        info = cur.info
        for k, v in blocks:
            header = cur.headers.pop(k, None)
            if header is None:          # its force block was lost: nothing to publish
                continue
            self.stamp_gate.publish(self.pub, self._geophones(header, info, k, v, cur))
            self.counters.inc("blocks_out")

    def _geophones(self, header, info, k, v, cur, window="", flat_fraction=0.0):
        """Pack velocity block ``k`` (n, n_rec·n_c), core signs, into a GeophoneArray."""
        out = GeophoneArray()
        out.header = header
        out.pass_by_id = info.id
        out.sequence = k
        out.last = k == info.n_blocks - 1
        out.complete = cur.tracker.complete and not self.intake.reasons(info.id)
        out.window = window
        out.window_flat_fraction = float(flat_fraction)
        out.sample_rate = info.sample_rate
        out.n_samples = v.shape[0]
        out.receiver_names = self.receiver_names
        out.receiver_x, out.receiver_y, out.receiver_z = self._rx, self._ry, self._rz
        out.units = "m/s"
        out.components = self.components
        # physics: z downward positive → message: z up; (samples, receivers, components)
        out.velocities = fill(v * self._sign if len(self.components) > 1 else -v)
        return out

    def _publish_analysis(self, cur, windowed, convolved=None):
        """Convolve windowed forces (n, n_s) (or take them ``convolved``); publish the blocks.

        Publishes the analysis blocks the new samples complete.
        """
        ainfo = cur.analysis_info
        if convolved is None:
            convolved = cur.analysis_convolver.process(windowed)
        for k, v in cur.analysis_aligner.push(convolved):
            if k in cur.lost:        # the block of a lost force block: not published
                continue
            # integer nanoseconds on the sample grid (float seconds would be 0.24 µs coarse)
            header = Header(stamp=stamp_from_ns(ainfo.block_start_ns(k)), frame_id="track")
            flat = ainfo.window_flat_fraction if ainfo.window == "tukey" else 0.0
            self.stamp_gate.publish(
                self.pub_analysis, self._geophones(header, ainfo, k, v, cur, ainfo.window, flat))
            self.counters.inc("analysis_blocks_out")


def main(args=None):
    """Console script ``ground_propagation``."""
    return run(GroundPropagation, args)


if __name__ == "__main__":
    sys.exit(main())
