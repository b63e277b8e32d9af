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
  (:class:`railvib_ros.analysis.assessment.SiteTakte`: VDV_b by the fourth-power sum, KB_FTm and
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
``complete = false`` from upstream) carry ``complete = false``. A band without energy is
published as -999 dB, never as NaN or -inf. Bad input (unannounced pass-by: a block that
overtakes its PassBy is held for up to 10 s first; wrong sizes, NaN, other receivers than
configured, an analysis block of another window than announced) is logged, counted on
``~/counters`` and dropped.
"""

import sys
import time

from railvib_ros.nodes._ros import (QOS, CounterPublisher, Node, PublisherWatch, block_intake,
                                    declare_scenario, diagnostic_status, fill, pass_by_info, read,
                                    stamp, stamp_from_ns, stream_limits, watch_parameters)
from railvib_ros.nodes._gate import StampGate
from railvib_ros.nodes._run import run

import numpy as np
from sensor_msgs.msg import PointCloud2, PointField

from railvib_ros import stream
from railvib_ros.analysis import metrics, octave
from railvib_ros.nodes._sensors import assessment_fields
from railvib_ros.msg import Assessment, GeophoneArray, OctaveBands, PassBy, VibrationMetrics

_STALE = 10.0          # s of wall time without a block before a pass-by is closed
_KEEP_PASS_BYS = 20
_HOLD = 10.0           # s a block may wait for its PassBy (beyond a 3 s DDS heartbeat)
_V_MAX = 10.0          # m/s, the largest |velocity| accepted (physical bound)


class Analyser(Node):
    """Assembles each pass-by's velocity record and publishes its levels and metrics."""

    def __init__(self, stop):
        """Validate the scenario, build the bands, create publishers and subscriptions."""
        super().__init__("analyser")
        self.scenario = declare_scenario(self)
        self._warnings = tuple(self.scenario.warnings)     # e.g. a trans-Rayleigh train
        self.sensors = None
        if self.scenario.analyser_input == "sensors":
            # the monitor of the site's recorders (issue 19): its own module
            from railvib_ros.nodes._sensors import SensorsInput
            self.sensors = SensorsInput(self)
            return
        # imported here (~0.8 s: scipy.signal), where a stop signal is a clean stop
        from railvib_ros.chain import hybrid
        self._hybrid = hybrid
        a = self.scenario.analysis
        self.bands = octave.third_octave_bands(a.band_min, a.band_max)
        self._nominal = fill(self.bands.nominal)
        self._exact = fill(self.bands.exact)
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
        self.gate = StampGate(self, self.scenario.stream.real_time_factor == 1.0)
        self._init_assessment()
        watch_parameters(self, self._apply)
        # announcements (pass-by id → PassByInfo of both streams), blocks ahead of their
        # PassBy, drops, joins mid-stream, gaps
        # |v| <= 10 m/s: ground vibration from traffic is below 0.1 m/s even at the track
        self.intake = block_intake(self, self.counters, hold=_HOLD, keep=_KEEP_PASS_BYS,
                                   noun="velocity block",
                                   limits=stream_limits(self.scenario, _V_MAX, "m/s"))
        self.publisher_watch = PublisherWatch(
            self, self.intake, self.counters,
            ("pass_by", "geophones/velocity", "geophones/analysis"))
        self.open = {}           # pass-by id → dict: v, a (assemblers), t_last, next_running
        self.done = set()
        self.create_subscription(PassBy, "pass_by", self._on_pass_by, QOS["pass_by"])
        self.create_subscription(GeophoneArray, "geophones/velocity", self._on_velocity,
                                 QOS["geophones/velocity"])
        self.create_subscription(GeophoneArray, "geophones/analysis", self._on_analysis,
                                 QOS["geophones/analysis"])
        self.create_timer(1.0, self._check_stale)

    # ------------------------------------------------------------------ callbacks
    def _apply(self, scenario):
        # analysis.* may change at run time; they apply to the next result published
        self.scenario = scenario
        self._warnings = tuple(scenario.warnings)
        if hasattr(self, "_site"):
            self._site.utc_offset = scenario.assessment.utc_offset
            self._site.source = scenario.assessment.source
        a = scenario.analysis
        self.bands = octave.third_octave_bands(a.band_min, a.band_max)
        self._nominal = fill(self.bands.nominal)
        self._exact = fill(self.bands.exact)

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
        renewed, parked = self.intake.announce(info.id, {"v": info, "a": ainfo})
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
        self._on_block(msg, "v", counted)

    def _on_analysis(self, msg, counted=False):
        self._on_block(msg, "a", counted)

    def _check_velocities(self, msg, key, infos):
        """Return the velocities of a block (n, n_rec); raise MalformedBlock if unusable.

        The one validation of the intake: sizes, finite, |v| bound, sample rate, window
        ("" on the sensor stream, the announced one on the analysis stream) and receiver
        positions equal to the configured ones.
        """
        layout = {"receiver_x": read(msg.receiver_x), "receiver_y": read(msg.receiver_y),
                  "receiver_z": read(msg.receiver_z)}
        self.intake.set_layout(key, infos["v"].id, self._layout)
        return self.intake.check(
            infos[key], msg.sequence, read(msg.velocities), msg.n_samples,
            self._n_ch, msg.sample_rate, layout=layout, window=msg.window,
            expected_window="" if key == "v" else infos["v"].window, stream=key,
            what="velocities")

    def _on_block(self, msg, key, counted=False):
        """Take a block of the sensor (``key`` "v") or analysis (``key`` "a") stream."""
        if not counted:
            self.counters.inc("blocks_in" if key == "v" else "analysis_blocks_in")
        pid, seq = msg.pass_by_id, msg.sequence
        intake = self.intake
        infos = intake.announced(pid, seq, (key, msg), time.monotonic())
        if infos is None:
            return
        info = infos["v"]
        n_rec = self._n_ch                    # assembled channels (receivers × components)
        if list(msg.receiver_names) != self.receiver_names:
            intake.drop("dropped_receivers", f"pass-by {pid} block {seq}: receivers "
                        f"{list(msg.receiver_names)}, configured {self.receiver_names}")
            return
        if (list(msg.components) or ["z"]) != self.components:     # [] = ["z"] (earlier)
            intake.drop("dropped_receivers", f"pass-by {pid} block {seq}: components "
                        f"{list(msg.components)}, configured {self.components}")
            return
        block = intake.valid(pid, seq, self._check_velocities, msg, key, infos)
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
            cur = self.open[pid] = {
                "v": stream.BlockAssembler(info, n_rec),
                "a": stream.BlockAssembler(infos["a"], n_rec),
                "next_running": interval if interval > 0 else np.inf}
        for q in sorted(self.open):
            if q < pid and not self.open[q][key].finished:
                # blocks of one stream arrive in order: the rest of pass-by q is lost
                self.get_logger().warning(
                    f"pass-by {pid} started before pass-by {q} ended: closing it as "
                    "incomplete")
                self._finalise(q)
        cur["t_last"] = time.monotonic()
        asm = cur[key]
        status = asm.add(seq, block, last=msg.last, upstream_complete=msg.complete)
        if not intake.in_sequence(pid, seq, status,
                                  "velocity " if key == "v" else "analysis "):
            return
        if cur["v"].finished and cur["a"].finished:
            self._finalise(pid)
            return
        if key != "a":
            return
        elapsed = asm.samples_received / info.sample_rate
        if elapsed >= cur["next_running"]:
            interval = self.scenario.analysis.running_interval
            cur["next_running"] = (np.floor(elapsed / interval) + 1) * interval
            self._publish_bands(cur, running=True)
            self.counters.inc("running_results")

    def _check_stale(self):
        for pid in sorted(self.open):
            if time.monotonic() - self.open[pid].get("t_last", 0.0) > _STALE:
                self.get_logger().warning(
                    f"pass-by {pid}: no block for {_STALE:g} s, closing it as incomplete")
                self.intake.taint(pid, "stale")
                self._finalise(pid)

    # ------------------------------------------------------------------ results
    def _finalise(self, pid):
        cur = self.open.pop(pid)
        asm = cur["v"]
        info = asm.info
        self.done.add(info.id)
        if len(self.done) > 4 * _KEEP_PASS_BYS:
            self.done.discard(min(self.done))
        asm.finish(), cur["a"].finish()
        reasons = self._incomplete_reasons(cur, info.id)
        complete = not reasons
        self.counters.inc("pass_bys_complete" if complete else "pass_bys_incomplete")
        levels = self._publish_bands(cur, running=False)
        self._publish_metrics(asm, reasons)
        self._publish_assessment(asm, reasons)
        self._publish_levels(asm)
        self.diag.update(force=True)
        n_c = len(self.components)
        overall = ", ".join(f"{n} {stream.overall_level(levels[:, j * n_c + self._z]):.1f} dB"
                            for j, n in enumerate(self.receiver_names))
        n_got = asm.n_received + cur["a"].n_received
        n_all = info.n_blocks + cur["a"].info.n_blocks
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
        for key in ("v", "a"):
            if not cur[key].tracker.complete:
                out.add("gap")
            if not cur[key].upstream_complete:
                out.add("upstream")
        return ",".join(sorted(out))

    def _averaging_time(self, info):
        if self.scenario.analysis.averaging == "passage" and info.passage_time > 0:
            return info.passage_time
        return info.record_time

    def _publish_bands(self, cur, running):
        """Bands of the analysis record (the response to the windowed forces), no window.

        Its periodogram is the offline S_vv; the band energy over the averaging time with
        the record time of the record (:func:`railvib_ros.analysis.octave.record_band_levels`,
        rectangular): the levels of :meth:`railvib_ros.chain.hybrid.Chain.band_levels`.
        """
        asm = cur["a"]
        ainfo, info = asm.info, cur["v"].info
        n = asm.samples_received if running else ainfo.n_samples
        t_rec = n / ainfo.sample_rate
        t_avg = t_rec if running else self._averaging_time(info)
        bl = octave.record_band_levels(asm.data[:n], ainfo.sample_rate, self.bands, t_avg,
                                       window="rectangular")
        levels = np.where(np.isfinite(bl.levels), bl.levels, -999.0)   # never publish NaN
        reasons = self._incomplete_reasons(cur, info.id)
        t_end = stamp(ainfo.start_time + t_rec)
        flat = float(info.window_flat_fraction) if info.window == "tukey" else 0.0
        for ch in range(self._n_ch):
            j, comp = divmod(ch, len(self.components))
            name = self.receiver_names[j]
            m = OctaveBands()
            m.header.stamp = t_end
            m.header.frame_id = "track"
            m.pass_by_id = info.id
            m.receiver = name
            m.receiver_x, m.receiver_y, m.receiver_z = (float(c) for c in self.receiver_xyz[j])
            m.excitation = info.excitation
            m.frequencies = self._nominal
            m.exact_frequencies = self._exact
            m.levels = fill(levels[:, ch])
            m.reference_velocity = float(bl.reference_velocity)
            m.averaging_time = float(t_avg)
            m.record_time = float(t_rec)
            m.window = info.window              # the window on the forces
            m.window_flat_fraction = flat
            m.running = bool(running)
            m.complete = not reasons
            m.incomplete_reason = reasons
            m.config_digest = info.config_digest
            m.component = self.components[comp]
            m.physics_digest = info.physics_digest
            m.warnings = list(self._warnings)
            self.gate.publish(self.pub_bands, m)
        return levels

    def _publish_metrics(self, asm, reasons):
        info = asm.info
        t_avg = self._averaging_time(info)
        mt = metrics.vibration_metrics(asm.data, info.sample_rate, averaging_time=t_avg)
        t_end = stamp(info.end_time)
        for j in range(self._n_ch):
            name = self.receiver_names[j // len(self.components)]
            m = VibrationMetrics()
            m.header.stamp = t_end
            m.header.frame_id = "track"
            m.pass_by_id = info.id
            m.receiver = name
            m.excitation = info.excitation
            m.peak_particle_velocity = float(mt.peak_particle_velocity[j])
            m.rms_velocity = float(mt.rms_velocity[j])
            m.max_running_rms = float(mt.max_running_rms[j])
            lv = float(mt.max_level[j])
            m.max_level = lv if np.isfinite(lv) else -999.0
            m.vibration_dose_value = float(mt.vibration_dose_value[j])
            m.passage_time = float(info.passage_time)
            m.complete = not reasons
            m.incomplete_reason = reasons
            m.config_digest = info.config_digest
            m.component = self.components[j % len(self.components)]
            m.physics_digest = info.physics_digest
            m.warnings = list(self._warnings)
            self.gate.publish(self.pub_metrics, m)

    def _vertical(self, data):
        """Return the vertical channels (n, n_rec) of an assembled (n, n_rec·n_c) record."""
        return data[:, self._z::len(self.components)]

    def _publish_levels(self, asm):
        # from the sensor stream: the energy sum of the bands of the geophone record (the
        # velocity windowed by the pass-by's window), what a trackside monitor shows
        info = asm.info
        vertical = self._vertical(asm.data)
        bl = octave.record_band_levels(vertical, info.sample_rate, self.bands,
                                       self._averaging_time(info), window=info.window,
                                       flat_fraction=info.window_flat_fraction)
        levels = np.where(np.isfinite(bl.levels), bl.levels, -999.0)
        overall = np.array([stream.overall_level(levels[:, j])
                            for j in range(levels.shape[1])])
        pts = np.column_stack([self.receiver_xyz, overall]).astype(np.float32)
        m = PointCloud2()
        m.header.stamp = stamp(asm.info.end_time)
        m.header.frame_id = "track"
        m.height = 1
        m.width = pts.shape[0]
        m.fields = [PointField(name=n, offset=4 * i, datatype=PointField.FLOAT32, count=1)
                    for i, n in enumerate(("x", "y", "z", "level"))]
        m.is_bigendian = sys.byteorder == "big"
        m.point_step = 16
        m.row_step = 16 * pts.shape[0]
        m.data = pts.tobytes()
        m.is_dense = True
        self.gate.publish(self.pub_levels, m)

    # ------------------------------------------------------- assessment and alarms
    # (issue 11; kept apart from the block intake above)
    def _init_assessment(self):
        """Create the assessment and /diagnostics publishers, the running site values."""
        from diagnostic_msgs.msg import DiagnosticArray
        # imported here, as hybrid is (scipy.signal): a stop signal during a module-level
        # import would be a traceback, here it is a clean stop
        from railvib_ros.analysis import assessment
        self._assessment = assessment
        self._diag_types = (DiagnosticArray,)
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
        """Return the node health status, built afresh at each publication.

        ERROR while a topic that has one publisher has more (:class:`PublisherWatch`: the
        pass-bys streaming are marked incomplete), naming the topic and the publishers'
        nodes; WARN when the last pass-by lost blocks or was otherwise incomplete (its
        reasons: conflict, publishers, upstream, stale), and while the scenario has warnings
        (:attr:`railvib_ros.config.Scenario.warnings`, e.g. a trans-Rayleigh train); OK
        otherwise. The message joins the reasons; the values carry the counters.
        """
        a = self._assessment
        c = self.counters.as_dict()
        errors, warns = [], []
        for topic, nodes in sorted(self.publisher_watch.many.items()):
            errors.append(f"more than one publisher on {topic}: {', '.join(nodes)}")
        if "gap" in self._last_reasons.split(","):
            warns.append("the last pass-by lost blocks")
        elif self._last_reasons:
            warns.append(f"the last pass-by is incomplete ({self._last_reasons})")
        warns.extend(f"model: {w}" for w in self._warnings)
        level = a.ERROR if errors else (a.WARN if warns else a.OK)
        msg = "; ".join(errors + warns) or "streams complete"
        values = {k: str(c.get(k, 0)) for k in ("blocks_lost", "gaps", "pass_bys_complete",
                                                "pass_bys_incomplete", "conflicts",
                                                "multiple_publishers")}
        for topic in self.publisher_watch.topics:
            key = f"publishers_{topic.replace('/', '_')}"
            values[key] = str(c.get(key, 0))
        values["warnings"] = " | ".join(self._warnings)
        return diagnostic_status(level, "analyser: health", msg, "analyser", values)

    def _publish_assessment(self, asm, reasons):
        """Assess the pass-by's sensor record; publish Assessment and the /diagnostics.

        ``reasons``: why the pass-by is incomplete (:meth:`_incomplete_reasons`, "" if not).
        """
        complete = not reasons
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
        ev = ce.max
        r = ev.assessment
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
            m = Assessment()
            m.header.stamp = t_end
            m.header.frame_id = "track"
            m.pass_by_id = info.id
            m.receiver = name
            m.excitation = info.excitation
            assessment_fields(m, spec, r, ev, site, j)
            m.takt_start = stamp_from_ns(int(numbers[0]) * int(assessment.TAKT) * 10 ** 9)
            m.period = period
            m.site_period = site.period
            m.site_period_start = stamp_from_ns(int(round(site.period_start)) * 10 ** 9)
            m.level = int(ev.level[j])
            m.message = ev.message[j]
            m.complete = bool(complete)
            m.config_digest = info.config_digest
            m.components = list(self.components)
            m.kb_fmax_components = fill(ce.kb_fmax_components[j])
            m.ppv_components = fill(ce.ppv_components[j])
            m.kb_fmax_component = ce.kb_fmax_component[j]
            m.ppv_component = ce.ppv_component[j]
            m.warnings = list(self._warnings)
            self.gate.publish(self.pub_assessment, m)
            values = {"pass_by_id": str(info.id), "kb_fmax": f"{m.kb_fmax:.4g}",
                      "kb_fti_max": f"{float(np.max(r.kb_fti[:, j])):.4g}",
                      "kb_ftm_total": f"{m.kb_ftm_total:.4g}",
                      "ppv_mm_s": f"{m.peak_particle_velocity * 1e3:.4g}",
                      "dominant_frequency_hz": f"{m.dominant_frequency:.4g}",
                      "din4150_3_line_mm_s": f"{m.din4150_3_line * 1e3:.4g}",
                      "vdb_max": f"{m.vdb_max:.2f}", "vdv_b": f"{m.vdv_b:.4g}",
                      "vdv_b_total": f"{m.vdv_b_total:.4g}", "period": period,
                      "site_period": site.period, "a_u": f"{m.a_u:g}",
                      "a_o": f"{m.a_o:g}", "kb_fmax_component": m.kb_fmax_component,
                      "ppv_component": m.ppv_component}
            statuses.append(diagnostic_status(int(ev.level[j]), f"analyser: {name}",
                                              ev.message[j] or "within the limits", name, values))
        self._last_reasons = reasons
        self._diag_statuses = statuses
        self._publish_diagnostics()

    def _publish_diagnostics(self):
        DiagnosticArray = self._diag_types[0]
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = list(self._diag_statuses) + [self._health_status()]
        self.pub_diagnostics.publish(arr)

    def close(self):
        """Let the last results reach their subscribers (<= 0.75 s), log the counters."""
        from rclpy.duration import Duration
        if getattr(self, "sensors", None) is not None:
            self.sensors.close()
            return
        self.gate.drain(1.0)                 # stopping: results held for < 0.2 s go out
        self.diag.update(force=True)
        # (/diagnostics is republished every second: no need to wait for it)
        for pub in (self.pub_bands, self.pub_metrics, self.pub_levels, self.diag.pub,
                    self.pub_assessment):
            pub.wait_for_all_acked(Duration(seconds=0.15))
        self.get_logger().info(f"counters: {self.counters.summary()}")


def _rated(x):
    """``x`` as a float, -1 when not rated (NaN): messages never carry NaN."""
    return float(x) if np.isfinite(x) else -1.0


def main(args=None):
    """Console script ``analyser``."""
    return run(Analyser, args)


if __name__ == "__main__":
    sys.exit(main())
