"""analyser: band levels and metrics of each pass-by at every geophone.

``ros2 run railvib_ros analyser``

Subscribes ``pass_by`` (transient local), ``geophones/velocity`` (the sensor stream: the
response to the unwindowed forces) and ``geophones/analysis`` (the response to the
windowed forces, :mod:`railvib_ros.nodes.ground_propagation`); publishes, when both streams
of a pass-by are complete (their last blocks arrived) or abandoned (a block of a later
pass-by arrived on a stream not yet finished, or no block came for ``_STALE`` s):

* ``octave_bands`` (railvib_ros/OctaveBands, transient local, depth 100): one message per
  receiver and component (``receivers.components``, ``OctaveBands.component``, in the
  stream's order x, y, z), the one-third octave band levels of the analysis record with no further
  window (:func:`railvib_ros.analysis.octave.record_band_levels`, rectangular; averaging time of
  ``analysis.averaging``, the passage time by default; record time = the analysis record,
  :func:`railvib_ros.chain.hybrid.spectral_length` samples): equal to the offline spectral path
  :meth:`railvib_ros.chain.hybrid.Chain.band_levels` (forces → S_vv → bands) of the same forces.
  ``window``/``window_flat_fraction`` state the window on the forces. With
  ``analysis.running_interval`` = N > 0 also interim levels (``running = true``) of the
  analysis record so far every N s of it (averaging time = record time = the time so far);
* ``metrics`` (railvib_ros/VibrationMetrics, one per receiver and component), from the
  sensor stream: PPV, rms over the
  passage time, maximum 1 s running rms and its level, VDV
  (:func:`railvib_ros.analysis.metrics.vibration_metrics`);
* ``assessment`` (railvib_ros/Assessment, transient local, depth 100), from the sensor
  stream: per receiver the standards' quantities and verdicts
  (:func:`railvib_ros.analysis.assessment.evaluate` with the ``assessment.*`` parameters: KB_Fmax,
  KB_FTi of the Takte covered, KB_FTm/KB_FTr, PPV and its dominant frequency against the
  DIN 4150-3 line, VdB, VDV_b) and the running values of the current assessment period
  (:class:`railvib_ros.analysis.din4150_2.SiteTakte`: VDV_b by the fourth-power sum, KB_FTm and
  KB_FTr over its Takte). Takte run on the site clock, the stamps (30 s boundaries at
  multiples of 30 s since the epoch; a Takt two pass-bys share is one), and the running
  values roll over at 06:00 and 22:00 local time, UTC + ``assessment.utc_offset`` h;
  ``assessment.period = clock`` also takes the guide values of the period each pass-by
  starts in. For the horizontal components VDV and a_w are Wd-weighted (BS 6472-1), the
  vertical Wb; KB is the same for every direction (DIN 4150-2). With three-component
  receivers the maximum over components
  (:func:`railvib_ros.analysis.assessment.evaluate_components`), with KB_Fmax and PPV per component
  and the components the maxima come from;
* ``/diagnostics`` (diagnostic_msgs/DiagnosticArray, every second and after each pass-by):
  one status per receiver, on the maximum over components (OK / WARN / ERROR by the
  ``assessment.alarm_*`` thresholds:
  KB_Fmax above A_u (WARN) or A_o (ERROR), a KB_FTi above 0.6 at night (WARN), PPV above
  the DIN 4150-3 line (ERROR)) and one for the node's health (ERROR while a topic that
  has one publisher has more, naming the topic and the publishers' nodes; WARN when the
  last pass-by lost blocks or the scenario has warnings, e.g. a trans-Rayleigh train);
* ``geophones/levels`` (sensor_msgs/PointCloud2, frame ``track``): one point per receiver,
  fields x, y, z (m) and level (float32, dB re 1e-9 m/s: the energy sum of the bands of
  the vertical component of the sensor stream's record, windowed by the pass-by's window).

With ``analyser.input`` = ``sensors`` (``auto``, the default, chooses it for a site
scenario: a ``traffic.*`` timetable or generator) the analyser reads the site's recorders
instead: every station's ``sensors/raw`` and ``sensors/info``, instrument-corrected, the
events found by its own trigger (``analyser.trigger.*``), results per event
(:mod:`railvib_ros.nodes._sensors`). Everything below is the ``ideal`` input.

The scenario's warnings (:attr:`railvib_ros.config.Scenario.warnings`: a train faster
than the ground's Rayleigh wave speed) ride on every OctaveBands, VibrationMetrics and
Assessment (``warnings``), as in railvib_predict's summary.json.

Results of a pass-by with a lost block (a sequence gap in either stream here, or
``complete = false`` from upstream) carry ``complete = false``. No message carries NaN or
-inf: a level without energy is -999 dB, an unrated value -1
(:mod:`railvib_ros.nodes._analyser_msgs`, which builds every message). Bad input
(unannounced pass-by: a block that overtakes its PassBy is held for up to 10 s first; wrong
sizes, NaN, other receivers than configured, an analysis block of another window than
announced) is logged, counted on ``~/counters`` and dropped.
"""

import sys
import time
from dataclasses import dataclass

from railvib_ros.nodes._ros import (QOS, CounterPublisher, Node, PublisherWatch, block_intake,
                                    declare_scenario, diagnostic_status, pass_by_info, read,
                                    stamp, stream_limits, watch_parameters)
from railvib_ros.nodes._gate import StampGate
from railvib_ros.nodes._run import run

import numpy as np
from sensor_msgs.msg import PointCloud2

from railvib_ros import stream
from railvib_ros.analysis import metrics, octave
from railvib_ros.nodes import _analyser_msgs as msgs
from railvib_ros.msg import Assessment, GeophoneArray, OctaveBands, PassBy, VibrationMetrics

_STALE = 10.0          # s of wall time without a block before a pass-by is closed
_KEEP_PASS_BYS = 20
_HOLD = 10.0           # s a block may wait for its PassBy (beyond a 3 s DDS heartbeat)
_V_MAX = 10.0          # m/s, the largest |velocity| accepted (physical bound)
# the two streams of a pass-by, as the intake keys them
_SENSOR = "v"          # geophones/velocity: the response to the unwindowed forces
_ANALYSIS = "a"        # geophones/analysis: the response to the windowed forces


@dataclass(frozen=True)
class _Announcement:
    """A pass-by's two streams as its PassBy announces them."""

    sensor: stream.PassByInfo       # the force record's
    analysis: stream.PassByInfo     # the analysis record's (stream.analysis_info)

    def of(self, key):
        """Return the announcement of stream ``key`` (_SENSOR or _ANALYSIS)."""
        return self.sensor if key == _SENSOR else self.analysis


@dataclass
class _OpenPassBy:
    """A pass-by whose two streams are being assembled."""

    sensor: stream.BlockAssembler
    analysis: stream.BlockAssembler
    next_running: float             # s of analysis record when the next interim is due
    t_last: float = 0.0             # monotonic s of its last block (closed after _STALE)

    def of(self, key):
        """Return the assembler of stream ``key`` (_SENSOR or _ANALYSIS)."""
        return self.sensor if key == _SENSOR else self.analysis

    @property
    def info(self):
        """The pass-by's announcement (of the sensor stream)."""
        return self.sensor.info


# ------------------------------------------------------------------ health policy
_OK, _WARN, _ERROR = 0, 1, 2        # diagnostic_msgs/DiagnosticStatus levels


def health(many_publishers, last_reasons, warnings):
    """Return (level, message) of the analyser's health: the policy, a pure function.

    ERROR while a topic that has one publisher has more (``many_publishers``: topic →
    publishing nodes, :attr:`~railvib_ros.nodes._ros.PublisherWatch.many`: the pass-bys
    streaming are marked incomplete), naming the topic and the nodes; WARN when the last
    pass-by lost blocks or was otherwise incomplete (``last_reasons``, comma-separated:
    gap, conflict, publishers, upstream, stale), and while the scenario has ``warnings``
    (:attr:`railvib_ros.config.Scenario.warnings`, e.g. a trans-Rayleigh train); OK
    otherwise. The message joins the reasons.
    """
    errors = [f"more than one publisher on {topic}: {', '.join(nodes)}"
              for topic, nodes in sorted(many_publishers.items())]
    warns = []
    if "gap" in last_reasons.split(","):
        warns.append("the last pass-by lost blocks")
    elif last_reasons:
        warns.append(f"the last pass-by is incomplete ({last_reasons})")
    warns.extend(f"model: {w}" for w in warnings)
    level = _ERROR if errors else (_WARN if warns else _OK)
    return level, "; ".join(errors + warns) or "streams complete"


class Analyser(Node):
    """Assembles each pass-by's velocity record and publishes its levels and metrics."""

    def __init__(self, stop):
        """Validate the scenario, build the bands, create publishers and subscriptions."""
        super().__init__("analyser")
        self.scenario = declare_scenario(self)
        self._warnings = tuple(self.scenario.warnings)     # e.g. a trans-Rayleigh train
        self.sensors = None
        if self.scenario.analyser_input == "sensors":
            # the monitor of the site's recorders: its own module
            from railvib_ros.nodes._sensors import SensorsInput
            self.sensors = SensorsInput(self)
            return
        # imported here (~0.8 s: scipy.signal), where a stop signal is a clean stop
        from railvib_ros.chain import hybrid
        self._hybrid = hybrid
        a = self.scenario.analysis
        self.bands = octave.third_octave_bands(a.band_min, a.band_max)
        rec = self.scenario.receivers
        self.receiver_names = list(rec.names)
        self.receiver_xyz = np.column_stack([rec.x, rec.y, rec.z]).astype(float)
        # channels of the streams: j·n_c + c is component c of receiver j
        self.components = list(rec.components)
        self._n_ch = len(self.receiver_names) * len(self.components)
        self._z = self.components.index("z")
        self._layout = {"receiver_x": np.array(rec.x, float),
                        "receiver_y": np.array(rec.y, float),
                        "receiver_z": np.array(rec.z, float)}
        self.counters = stream.Counters(
            "blocks_in", "analysis_blocks_in", "dropped_unknown_pass_by", "dropped_size",
            "dropped_nan",
            "dropped_length", "dropped_receivers", "dropped_old", "dropped_mid_pass_by",
            "dropped_magnitude", "dropped_sample_rate", "dropped_window", "dropped_layout",
            "dropped_pass_by", "conflicts", "multiple_publishers",
            "gaps", "blocks_lost", "pass_bys_complete", "pass_bys_incomplete",
            "running_results")
        self.pub_bands = self.create_publisher(OctaveBands, "octave_bands", QOS["octave_bands"])
        self.pub_metrics = self.create_publisher(VibrationMetrics, "metrics", QOS["metrics"])
        self.pub_levels = self.create_publisher(PointCloud2, "geophones/levels",
                                                QOS["geophones/levels"])
        self.diag = CounterPublisher(self, self.counters)
        # at factor 1 no result is published before the wall clock reaches its stamp
        self.stamp_gate = StampGate(self, self.scenario.stream.real_time_factor == 1.0)
        self._init_assessment()
        watch_parameters(self, self._apply)
        # announcements (pass-by id → _Announcement of both streams), blocks ahead of their
        # PassBy, drops, joins mid-stream, gaps
        # |v| <= 10 m/s: ground vibration from traffic is below 0.1 m/s even at the track
        self.intake = block_intake(self, self.counters, hold=_HOLD, keep=_KEEP_PASS_BYS,
                                   noun="velocity block",
                                   limits=stream_limits(self.scenario, _V_MAX, "m/s"))
        self.publisher_watch = PublisherWatch(
            self, self.intake, self.counters,
            ("pass_by", "geophones/velocity", "geophones/analysis"))
        self.open = {}           # pass-by id → _OpenPassBy
        self.done = set()
        self.create_subscription(PassBy, "pass_by", self._on_pass_by, QOS["pass_by"])
        self.create_subscription(GeophoneArray, "geophones/velocity", self._on_velocity,
                                 QOS["geophones/velocity"])
        self.create_subscription(GeophoneArray, "geophones/analysis", self._on_analysis,
                                 QOS["geophones/analysis"])
        self.create_timer(1.0, self._check_stale)

    # ------------------------------------------------------------------ intake
    def _apply(self, scenario):
        # analysis.* may change at run time; they apply to the next result published
        self.scenario = scenario
        self._warnings = tuple(scenario.warnings)
        if hasattr(self, "_site"):
            self._site.utc_offset = scenario.assessment.utc_offset
            self._site.source = scenario.assessment.source
        a = scenario.analysis
        self.bands = octave.third_octave_bands(a.band_min, a.band_max)

    def _on_pass_by(self, msg):
        try:
            info = pass_by_info(msg)
            if not self.intake.admit(info):      # sample rate, memory budget
                return
            ainfo = stream.analysis_info(
                info, self._hybrid.spectral_length(info.n_samples, info.sample_rate),
                self._hybrid.impulse_lead(info.sample_rate))
        except ValueError as exc:
            self.intake.drop("dropped_size", f"PassBy {msg.id} rejected: {exc}")
            return
        renewed, parked = self.intake.announce(info.id, _Announcement(info, ainfo))
        if renewed:
            # the same id announcing another pass-by: vehicle_track was restarted
            if info.id in self.open:
                self._finalise(info.id)
            self.done.discard(info.id)
        for key, m in parked:                    # blocks that overtook their announcement
            self._on_block(m, key, counted=True)
        # the announcement of the next pass-by does not close the current one: its last
        # blocks may still be on their way through ground_propagation

    def _on_velocity(self, msg, counted=False):
        self._on_block(msg, _SENSOR, counted)

    def _on_analysis(self, msg, counted=False):
        self._on_block(msg, _ANALYSIS, counted)

    def _check_velocities(self, msg, key, ann):
        """Return the velocities of a block (n, n_rec); raise MalformedBlock if unusable.

        The one validation of the intake: sizes, finite, |v| bound, sample rate, window
        ("" on the sensor stream, the announced one on the analysis stream) and receiver
        positions equal to the configured ones.
        """
        layout = {"receiver_x": read(msg.receiver_x), "receiver_y": read(msg.receiver_y),
                  "receiver_z": read(msg.receiver_z)}
        self.intake.set_layout(key, ann.sensor.id, self._layout)
        return self.intake.check(
            ann.of(key), msg.sequence, read(msg.velocities), msg.n_samples,
            self._n_ch, msg.sample_rate, layout=layout, window=msg.window,
            expected_window="" if key == _SENSOR else ann.sensor.window, stream=key,
            what="velocities")

    def _on_block(self, msg, key, counted=False):
        """Take a block of the sensor (``key`` _SENSOR) or analysis (_ANALYSIS) stream."""
        if not counted:
            self.counters.inc("blocks_in" if key == _SENSOR else "analysis_blocks_in")
        pid, seq = msg.pass_by_id, msg.sequence
        intake = self.intake
        ann = intake.announced(pid, seq, (key, msg), time.monotonic())
        if ann is None:
            return
        if list(msg.receiver_names) != self.receiver_names:
            intake.drop("dropped_receivers", f"pass-by {pid} block {seq}: receivers "
                        f"{list(msg.receiver_names)}, configured {self.receiver_names}")
            return
        if (list(msg.components) or ["z"]) != self.components:     # [] = ["z"] (earlier)
            intake.drop("dropped_receivers", f"pass-by {pid} block {seq}: components "
                        f"{list(msg.components)}, configured {self.components}")
            return
        block = intake.valid(pid, seq, self._check_velocities, msg, key, ann)
        if block is None:
            return
        digest = stream.payload_digest(block, msg.header.stamp.sec, msg.header.stamp.nanosec,
                                       msg.complete)
        if intake.duplicate(pid, seq, digest, stream=key) != "new":
            return
        intake.taken(pid)
        if pid in self.done or intake.skipping == pid:
            self.counters.inc("dropped_old")
            return
        cur = self.open.get(pid)
        if cur is None:
            if not intake.starts(pid, seq):
                return
            interval = self.scenario.analysis.running_interval
            # assembled channels: receivers × components
            cur = self.open[pid] = _OpenPassBy(
                sensor=stream.BlockAssembler(ann.sensor, self._n_ch),
                analysis=stream.BlockAssembler(ann.analysis, self._n_ch),
                next_running=interval if interval > 0 else np.inf)
        for q in sorted(self.open):
            if q < pid and not self.open[q].of(key).finished:
                # blocks of one stream arrive in order: the rest of pass-by q is lost
                self.get_logger().warning(
                    f"pass-by {pid} started before pass-by {q} ended: closing it as "
                    "incomplete")
                self._finalise(q)
        cur.t_last = time.monotonic()
        asm = cur.of(key)
        status = asm.add(seq, block, last=msg.last, upstream_complete=msg.complete)
        if not intake.in_sequence(pid, seq, status,
                                  "velocity " if key == _SENSOR else "analysis "):
            return
        if cur.sensor.finished and cur.analysis.finished:
            self._finalise(pid)
            return
        if key != _ANALYSIS:
            return
        elapsed = asm.samples_received / ann.sensor.sample_rate
        if elapsed >= cur.next_running:
            interval = self.scenario.analysis.running_interval
            cur.next_running = (np.floor(elapsed / interval) + 1) * interval
            self._publish_bands(cur, running=True)
            self.counters.inc("running_results")

    def _check_stale(self):
        for pid in sorted(self.open):
            if time.monotonic() - self.open[pid].t_last > _STALE:
                self.get_logger().warning(
                    f"pass-by {pid}: no block for {_STALE:g} s, closing it as incomplete")
                self.intake.taint(pid, "stale")
                self._finalise(pid)

    # ------------------------------------------------------------------ results
    def _finalise(self, pid):
        cur = self.open.pop(pid)
        asm = cur.sensor
        info = asm.info
        self.done.add(info.id)
        if len(self.done) > 4 * _KEEP_PASS_BYS:
            self.done.discard(min(self.done))
        asm.finish(), cur.analysis.finish()
        reasons = self._incomplete_reasons(cur, info.id)
        complete = not reasons
        self.counters.inc("pass_bys_complete" if complete else "pass_bys_incomplete")
        levels = self._publish_bands(cur, running=False)
        prov = self._provenance(info, reasons)
        self._publish_metrics(asm, prov)
        self._publish_assessment(asm, prov)
        self._publish_levels(asm)
        self.diag.update(force=True)
        n_c = len(self.components)
        overall = ", ".join(f"{n} {stream.overall_level(levels[:, j * n_c + self._z]):.1f} dB"
                            for j, n in enumerate(self.receiver_names))
        n_got = asm.n_received + cur.analysis.n_received
        n_all = info.n_blocks + cur.analysis.info.n_blocks
        self.get_logger().info(
            f"pass-by {info.id} ({info.excitation}, "
            f"{'complete' if complete else 'INCOMPLETE: ' + reasons}"
            f", {n_got}/{n_all} blocks): {overall}")

    def _incomplete_reasons(self, cur, pid):
        """Return why a pass-by is incomplete, comma-separated ("" if it is complete).

        gap: blocks lost here; upstream: a block marked incomplete by its producer;
        conflict, publishers, stale: from the intake (:class:`railvib_ros.stream.BlockIntake`).
        """
        out = set(self.intake.reasons(pid))
        for asm in (cur.sensor, cur.analysis):
            if not asm.tracker.complete:
                out.add("gap")
            if not asm.upstream_complete:
                out.add("upstream")
        return ",".join(sorted(out))

    def _provenance(self, info, reasons):
        """Return the :class:`~railvib_ros.nodes._analyser_msgs.Provenance` of a pass-by."""
        return msgs.Provenance(
            pass_by_id=info.id, excitation=info.excitation, incomplete_reason=reasons,
            config_digest=info.config_digest, physics_digest=info.physics_digest,
            warnings=self._warnings)

    def _averaging_time(self, info):
        if self.scenario.analysis.averaging == "passage" and info.passage_time > 0:
            return info.passage_time
        return info.record_time

    def _publish_bands(self, cur, running):
        """Bands of the analysis record (the response to the windowed forces), no window.

        Its periodogram is the offline S_vv; the band energy over the averaging time with
        the record time of the record (:func:`railvib_ros.analysis.octave.record_band_levels`,
        rectangular): the levels of :meth:`railvib_ros.chain.hybrid.Chain.band_levels`.
        Returns the levels (n_bands, channels), dB.
        """
        asm = cur.analysis
        ainfo, info = asm.info, cur.info
        n = asm.samples_received if running else ainfo.n_samples
        t_rec = n / ainfo.sample_rate
        t_avg = t_rec if running else self._averaging_time(info)
        bl = octave.record_band_levels(asm.data[:n], ainfo.sample_rate, self.bands, t_avg,
                                       window="rectangular")
        levels = msgs.no_energy(bl.levels)
        prov = self._provenance(info, self._incomplete_reasons(cur, info.id))
        t_end = stamp(ainfo.start_time + t_rec)
        flat = float(info.window_flat_fraction) if info.window == "tukey" else 0.0
        n_c = len(self.components)
        for ch in range(self._n_ch):
            j, comp = divmod(ch, n_c)
            m = msgs.octave_bands(
                prov, t_end, self.receiver_names[j], self.receiver_xyz[j],
                self.components[comp], self.bands, levels[:, ch], bl.reference_velocity,
                t_avg, t_rec, window=info.window,        # the window on the forces
                window_flat_fraction=flat, running=running)
            self.stamp_gate.publish(self.pub_bands, m)
        return levels

    def _publish_metrics(self, asm, prov):
        info = asm.info
        t_avg = self._averaging_time(info)
        mt = metrics.vibration_metrics(asm.data, info.sample_rate, averaging_time=t_avg)
        t_end = stamp(info.end_time)
        n_c = len(self.components)
        for ch in range(self._n_ch):
            m = msgs.vibration_metrics(prov, t_end, self.receiver_names[ch // n_c],
                                       self.components[ch % n_c], mt, ch, info.passage_time)
            self.stamp_gate.publish(self.pub_metrics, m)

    def _publish_levels(self, asm):
        # from the sensor stream: the energy sum of the bands of the geophone record (the
        # velocity windowed by the pass-by's window), what a trackside monitor shows
        info = asm.info
        vertical = asm.data[:, self._z::len(self.components)]      # (n, n_rec)
        bl = octave.record_band_levels(vertical, info.sample_rate, self.bands,
                                       self._averaging_time(info), window=info.window,
                                       flat_fraction=info.window_flat_fraction)
        levels = msgs.no_energy(bl.levels)
        overall = np.array([stream.overall_level(levels[:, j])
                            for j in range(levels.shape[1])])
        self.stamp_gate.publish(self.pub_levels,
                                msgs.levels_cloud(stamp(info.end_time), self.receiver_xyz,
                                                  overall))

    # ------------------------------------------------------- assessment and alarms
    # kept apart from the block intake above
    def _init_assessment(self):
        """Create the assessment and /diagnostics publishers, the running site values."""
        from diagnostic_msgs.msg import DiagnosticArray
        # imported here, as hybrid is (scipy.signal): a stop signal during a module-level
        # import would be a traceback, here it is a clean stop
        from railvib_ros import analysis as assessment  # the public names of all standards
        self._assessment = assessment
        self.pub_assessment = self.create_publisher(Assessment, "assessment",
                                                    QOS["assessment"])
        self.pub_diagnostics = self.create_publisher(DiagnosticArray, "/diagnostics",
                                                     QOS["/diagnostics"])
        # running values of a continuous site: Takte on the stamps' clock, per day/night
        self._site = assessment.SiteTakte(len(self.receiver_names),
                                          utc_offset=self.scenario.assessment.utc_offset,
                                          source=self.scenario.assessment.source)
        self._diag_statuses = [diagnostic_status(0, f"analyser: {name}",
                                                 "no pass-by assessed yet", name, {})
                               for name in self.receiver_names]
        self._last_reasons = ""                   # why the last pass-by was incomplete
        self.create_timer(1.0, self._publish_diagnostics)

    def _health_status(self):
        """Return the node health status (:func:`health`), built afresh at each publication."""
        level, message = health(self.publisher_watch.many, self._last_reasons, self._warnings)
        return msgs.health_status(level, message, self.counters.as_dict(),
                                  self.publisher_watch.topics, self._warnings)

    def _publish_assessment(self, asm, prov):
        """Assess the pass-by's sensor record; publish Assessment and the /diagnostics."""
        info = asm.info
        assessment = self._assessment
        spec = self.scenario.assessment
        # every component (channel j·n_c + c), judged on the maximum over components
        n_c = len(self.components)
        v3 = asm.data.reshape(asm.data.shape[0], -1, n_c)
        # the record's first sample is at the PassBy's start (integer ns): Takte and the
        # day/night period on that clock
        t0 = info.start_ns * 1e-9
        ce = assessment.evaluate_components(v3, info.sample_rate, spec, self.components,
                                            t0=t0)
        r = ce.max.assessment
        numbers = assessment.takt_numbers(v3.shape[0], info.sample_rate, t0)
        site = self._site
        skipped = site.add(numbers, r.kb_fti, vdv=r.vdv_b)
        if skipped:
            self.get_logger().warning(
                f"pass-by {info.id}: {skipped} Takt(e) of an assessment period that has "
                "ended not counted in the running values")
        period = assessment.judged_period(spec, t0)
        t_end = stamp(info.end_time)
        statuses = []
        for j, name in enumerate(self.receiver_names):
            m = msgs.assessment(prov, t_end, name, j, spec, ce, site, numbers, period,
                                self.components)
            self.stamp_gate.publish(self.pub_assessment, m)
            statuses.append(msgs.pass_by_alarm(m, r.kb_fti[:, j]))
        self._last_reasons = prov.incomplete_reason
        self._diag_statuses = statuses
        self._publish_diagnostics()

    def _publish_diagnostics(self):
        self.pub_diagnostics.publish(msgs.diagnostic_array(
            self.get_clock().now().to_msg(), self._diag_statuses + [self._health_status()]))

    def close(self):
        """Let the last results reach their subscribers (<= 0.75 s), log the counters."""
        from rclpy.duration import Duration
        if getattr(self, "sensors", None) is not None:
            self.sensors.close()
            return
        self.stamp_gate.drain(1.0)           # stopping: results held for < 0.2 s go out
        self.diag.update(force=True)
        # (/diagnostics is republished every second: no need to wait for it)
        for pub in (self.pub_bands, self.pub_metrics, self.pub_levels, self.diag.pub,
                    self.pub_assessment):
            pub.wait_for_all_acked(Duration(seconds=0.15))
        self.get_logger().info(f"counters: {self.counters.summary()}")


def main(args=None):
    """Console script ``analyser``."""
    return run(Analyser, args)


if __name__ == "__main__":
    sys.exit(main())
