"""The analyser's ``analyser.input: sensors`` mode: the monitor of the site's recorders.

Subscribes every station's ``sensors/info`` (railvib_ros/SensorInfo, transient local: one
per station writer; this reader's history is :data:`_INFO_DEPTH` deep, not 1, so that it
keeps every station's) and ``sensors/raw`` (railvib_ros/SensorRaw: the station's counts,
sequence and first sample numbered by the station from 0; a message may hold several
stations' channels, each taken by its own station), and :data:`TRUTH_TOPIC` (PassBy, the ground
truth, for reporting only: which trains an event's record overlaps). Per station
(:class:`railvib_ros.stream.monitor.StationMonitor`): gaps (a skipped sequence or sample:
logged, counted, the samples kept missing), the classic STA/LTA trigger on its vertical
counts (``analyser.trigger.*``) and the instrument correction of each event's record
(ObsPy's ``remove_response`` with the poles, zeros and gains of its SensorInfo).

Per event and per receiver and component of the station: ``octave_bands`` (the record's
one-third octave bands, rectangular, averaging time = record time), ``metrics`` and
``assessment`` (per receiver, maximum over components; the running values KB_FTm, KB_FTr,
VDV of the period from the station's events, :class:`railvib_ros.analysis.din4150_2.SiteTakte`),
``pass_by_id`` = the station's event number, with ``station``, ``event_start``,
``event_end`` (site clock: the station's SensorInfo stamp + sample / rate) and
``truth_pass_by_ids``; ``complete = false`` (``incomplete_reason`` "gap") when a sample of
the record was not delivered, "stopped" for an event cut by the node's stop.

``/diagnostics`` every second: per receiver the alarm of its last event (as the ideal
input's), and ``analyser: health``: WARN naming each station that delivered no block for
:data:`STALE_STATION` s (or :data:`STALE_BLOCKS` blocks' wall time, if longer: within 2 s of
an outage at the default pace, the diagnostics being published every second) or lost
blocks in its last event; with no station at all the one status saying what it waits for.
Malformed messages are logged, counted on ``~/counters`` and dropped.
"""

import time

import numpy as np

from railvib_ros import stream
from railvib_ros.analysis import octave
from railvib_ros.msg import (Assessment, OctaveBands, PassBy, SensorInfo, SensorRaw,
                             VibrationMetrics)
from railvib_ros.nodes import _analyser_msgs as msgs
from railvib_ros.nodes._ros import QOS, CounterPublisher, _qos, diagnostic_status, stamp_from_ns
from railvib_ros.stream import monitor

TRUTH_TOPIC = "pass_by"
"""The ground-truth trains (PassBy, from the world; reporting only)."""
STALE_STATION = 1.0    # s of wall time without a block: the station is WARN (at least
STALE_BLOCKS = 5       # this many blocks' wall time: a slow real-time factor is not stale)
_INFO_DEPTH = 256      # the reader's history of sensors/info: one sample per station writer
_LOG_EVERY = 5.0       # s between repeated warnings of one kind


class SensorsInput:
    """Wires the sensors mode onto the analyser ``node`` (its scenario is declared)."""

    def __init__(self, node):
        """Create the publishers, subscriptions and the diagnostics timer."""
        from diagnostic_msgs.msg import DiagnosticArray
        from railvib_ros import analysis as assessment  # the public names of all standards
        self.node = node
        self._assessment = assessment
        self._diag_array = DiagnosticArray
        scn = node.scenario
        self.scenario = scn
        self.spec = monitor.TriggerSpec.from_values(scn.values)
        self.components = list(scn.receivers.components)
        rec = scn.receivers
        self.xyz = {n: (float(x), float(y), float(z))
                    for n, x, y, z in zip(rec.names, rec.x, rec.y, rec.z)}
        a = scn.analysis
        self.bands = octave.third_octave_bands(a.band_min, a.band_max)
        self.counters = stream.Counters(
            "info_in", "blocks_in", "truth_in", "dropped_malformed", "dropped_no_info",
            "dropped_old", "gaps", "blocks_lost", "samples_lost", "events",
            "events_incomplete")
        self.pub_bands = node.create_publisher(OctaveBands, "octave_bands",
                                               QOS["octave_bands"])
        self.pub_metrics = node.create_publisher(VibrationMetrics, "metrics", QOS["metrics"])
        self.pub_assessment = node.create_publisher(Assessment, "assessment",
                                                    QOS["assessment"])
        self.pub_diagnostics = node.create_publisher(DiagnosticArray, "/diagnostics",
                                                     QOS["/diagnostics"])
        self.diag = CounterPublisher(node, self.counters)
        self.stations = {}       # station → StationMonitor
        self.last_block = {}     # station → monotonic time of its last block (or info)
        factor = float(scn.stream.real_time_factor)
        block_wall = scn.stream.block_length / float(scn.sample_rate) / factor \
            if factor > 0 else 0.0
        self.stale = max(STALE_STATION, STALE_BLOCKS * block_wall)
        self.delivered = set()   # stations that sent a block
        self.sites = {}          # station → SiteTakte (running values of its receivers)
        self.incomplete = {}     # station → reason its last event was incomplete
        self.statuses = {}       # receiver → its DiagnosticStatus
        self.truths = {}         # ground-truth train id → (start_ns, end_ns)
        self._logged = {}
        # each station's writer keeps its one SensorInfo (depth 1, transient local), but a
        # reader of depth 1 keeps only the last of all writers' samples until its callback
        # runs: a late joiner would learn one station. The reader's history holds many.
        node.create_subscription(SensorInfo, "sensors/info", self._on_info,
                                 _qos(_INFO_DEPTH, transient_local=True))
        node.create_subscription(SensorRaw, "sensors/raw", self._on_raw, QOS["sensors/raw"])
        node.create_subscription(PassBy, TRUTH_TOPIC, self._on_truth, QOS["pass_by"])
        node.create_timer(1.0, self.publish_diagnostics)
        node.get_logger().info(
            f"analyser.input = sensors: waiting for sensors/info and sensors/raw; trigger "
            f"STA/LTA {self.spec.sta:g}/{self.spec.lta:g} s, on {self.spec.on:g}, off "
            f"{self.spec.off:g}, pre {self.spec.pre:g} s, post {self.spec.post:g} s, max "
            f"{self.spec.max_length:g} s")

    # ------------------------------------------------------------------ intake
    def _warn(self, key, text):
        """Log ``text`` at most every _LOG_EVERY s per ``key``."""
        now = time.monotonic()
        if now - self._logged.get(key, -1e9) >= _LOG_EVERY:
            self._logged[key] = now
            self.node.get_logger().warning(text)

    def _on_truth(self, msg):
        self.counters.inc("truth_in")
        a = msg.start_time.sec * 10 ** 9 + msg.start_time.nanosec
        b = msg.end_time.sec * 10 ** 9 + msg.end_time.nanosec
        self.truths[int(msg.id)] = (a, max(a, b))

    def _on_info(self, msg):
        from railvib_ros.io.seismo import response_from_message
        self.counters.inc("info_in")
        try:
            entries, rates = [], {}
            for r in msg.channels:
                fs = float(r.sample_rate)
                if not (np.isfinite(fs) and fs > 0):
                    raise ValueError(f"{r.channel_id}: sample_rate = {fs!r} Hz, must be > 0")
                resp, _ = response_from_message(r)
                st = monitor.station_of(r.channel_id)
                if rates.setdefault(st, fs) != fs:
                    raise ValueError(f"station {st}: channels at {rates[st]:g} and {fs:g} Hz")
                entries.append((r.channel_id, r.receiver_name, resp))
            groups = monitor.channels_from_info(entries, self.components)
        except (ValueError, TypeError, ZeroDivisionError) as exc:
            self.counters.inc("dropped_malformed")
            self.node.get_logger().warning(f"sensors/info rejected: {exc}")
            return
        epoch = msg.header.stamp.sec * 10 ** 9 + msg.header.stamp.nanosec
        for st, channels in groups.items():
            old = self.stations.get(st)
            ids = [c.channel_id for c in channels]
            if old is not None and [c.channel_id for c in old.channels] == ids \
                    and old.epoch_ns == epoch:
                continue                  # the same station announced again
            if old is not None:
                # a restarted recorder (new site time 0 or channels): its old stream ends
                self._publish_events(old.finish(), stopped=True)
            self.stations[st] = monitor.StationMonitor(st, channels, rates[st], epoch,
                                                       self.spec)
            self.last_block[st] = time.monotonic()
            n_rec = len({c.receiver for c in channels})
            a = self.scenario.assessment
            self.sites[st] = self._assessment.SiteTakte(n_rec, utc_offset=a.utc_offset,
                                                        source=a.source)
            self.node.get_logger().info(
                f"station {st}: {len(channels)} channel(s) {', '.join(ids)} at "
                f"{rates[st]:g} Hz")

    def _on_raw(self, msg):
        self.counters.inc("blocks_in")
        ids = list(msg.channel_ids)
        n, n_ch = int(msg.n_samples), len(ids)
        counts = np.asarray(msg.counts, dtype=np.int64).ravel()
        valid = np.asarray(msg.valid, dtype=np.uint8).ravel()
        if n_ch == 0 or counts.size != n * n_ch or valid.size != n * n_ch \
                or len(msg.receiver_names) != n_ch:
            self.counters.inc("dropped_malformed")
            self._warn("size", f"sensors/raw block {msg.sequence}: {counts.size} counts, "
                       f"{valid.size} valid flags for {n} samples x {n_ch} channels: dropped")
            return
        try:
            stations = [monitor.station_of(c) for c in ids]
        except ValueError as exc:
            self.counters.inc("dropped_malformed")
            self._warn("id", f"sensors/raw block {msg.sequence}: {exc}: dropped")
            return
        counts = counts.reshape(n, n_ch)
        valid = valid.reshape(n, n_ch).astype(bool)
        for st in dict.fromkeys(stations):
            cols = [k for k, s in enumerate(stations) if s == st]
            mon = self.stations.get(st)
            if mon is None:
                self.counters.inc("dropped_no_info")
                self._warn(("info", st), f"station {st}: sensors/raw before its "
                           "sensors/info: dropped")
                continue
            if [ids[k] for k in cols] != [c.channel_id for c in mon.channels] \
                    or float(msg.sample_rate) != mon.fs:
                self.counters.inc("dropped_malformed")
                self._warn(("layout", st), f"station {st} block {msg.sequence}: channels "
                           f"{[ids[k] for k in cols]} at {msg.sample_rate:g} Hz, announced "
                           f"{[c.channel_id for c in mon.channels]} at {mon.fs:g} Hz: "
                           "dropped")
                continue
            lost = (mon.blocks_lost, mon.samples_lost)
            status, events = mon.add(msg.sequence, msg.first_sample, counts[:, cols],
                                     valid[:, cols])
            if status == "old":
                self.counters.inc("dropped_old")
                continue
            self.last_block[st] = time.monotonic()
            self.delivered.add(st)
            if status == "gap":
                self.counters.inc("gaps")
                self.counters.inc("blocks_lost", mon.blocks_lost - lost[0])
                self.counters.inc("samples_lost", mon.samples_lost - lost[1])
                self.node.get_logger().warning(
                    f"station {st}: {mon.blocks_lost - lost[0]} block(s), "
                    f"{mon.samples_lost - lost[1]} sample(s) lost before block "
                    f"{msg.sequence}")
            self._publish_events(events)

    # ------------------------------------------------------------------ results
    def _publish_events(self, events, stopped=False):
        for ev in events:
            try:
                self._publish_event(ev, "stopped" if stopped else ev.incomplete_reason)
            except ValueError as exc:     # e.g. a record too short for the assessment
                self.node.get_logger().warning(
                    f"station {ev.station} event {ev.number}: not assessed: {exc}")

    def _publish_event(self, ev, reason):
        res = monitor.event_results(ev, self.bands, self.scenario.assessment, self.components)
        truth = monitor.overlapping(ev.start_ns, ev.end_ns, self.truths)
        complete = not reason
        self.counters.inc("events")
        if not complete:
            self.counters.inc("events_incomplete")
            self.incomplete[ev.station] = f"event {ev.number}: {reason}"
        else:
            self.incomplete.pop(ev.station, None)
        t0, t1 = stamp_from_ns(ev.start_ns), stamp_from_ns(ev.end_ns)
        scn = self.scenario
        t_rec = res.averaging_time
        passage = (ev.end - ev.start) / ev.fs
        prov = msgs.Provenance(
            pass_by_id=ev.number, excitation=scn.stream.excitation, incomplete_reason=reason,
            config_digest=scn.digest, physics_digest=scn.physics_digest,
            warnings=tuple(scn.warnings), station=ev.station, event_start=t0, event_end=t1,
            truth_pass_by_ids=tuple(int(k) for k in truth))
        for ch, chan in enumerate(ev.channels):
            xyz = self.xyz.get(chan.receiver, (0.0, 0.0, 0.0))
            # the record's bands, rectangular, averaging time = record time
            self.pub_bands.publish(msgs.octave_bands(
                prov, t1, chan.receiver, xyz, chan.component, self.bands, res.levels[:, ch],
                1e-9, t_rec, t_rec))
            self.pub_metrics.publish(msgs.vibration_metrics(
                prov, t1, chan.receiver, chan.component, res.metrics, ch, passage))
        self._publish_assessment(ev, res, prov, t1)
        self.node.get_logger().info(
            f"station {ev.station} event {ev.number}: {ev.start_ns * 1e-9:.3f}-"
            f"{ev.end_ns * 1e-9:.3f} s ({t_rec:.2f} s, {ev.n_triggers} trigger(s)"
            f"{', cut' if ev.cut else ''}){'' if complete else ', incomplete: ' + reason}; "
            f"ground truth {truth or 'none'}")
        self.publish_diagnostics()

    def _publish_assessment(self, ev, res, prov, t_end):
        a = self._assessment
        spec = self.scenario.assessment
        ce = res.evaluation
        r = ce.max.assessment
        site = self.sites[ev.station]
        skipped = site.add(res.takt_numbers, r.kb_fti, vdv=r.vdv_b)
        if skipped:
            self._warn("takt", f"station {ev.station} event {ev.number}: {skipped} Takt(e) "
                       "of an assessment period that has ended not counted")
        period = a.judged_period(spec, ev.start_ns * 1e-9)
        for j, name in enumerate(res.receivers):
            m = msgs.assessment(prov, t_end, name, j, spec, ce, site, res.takt_numbers,
                                period, self.components)
            self.pub_assessment.publish(m)
            self.statuses[name] = msgs.event_alarm(m, r.kb_fti[:, j], ev.start_ns, ev.end_ns)

    # ------------------------------------------------------------------ diagnostics
    def health(self):
        """Return the ``analyser: health`` status (see the module doc)."""
        a = self._assessment
        c = self.counters.as_dict()
        values = {k: str(c.get(k, 0)) for k in sorted(c)}
        values["stations"] = ",".join(sorted(self.stations))
        if not self.stations:
            return diagnostic_status(
                a.WARN, "analyser: health", "waiting for the stations: no sensors/info yet "
                "(analyser.input = sensors reads every station's sensors/info and "
                "sensors/raw)", "analyser", values)
        warns = []
        now = time.monotonic()
        for st in sorted(self.stations):
            idle = now - self.last_block.get(st, now)
            if st not in self.delivered and idle > self.stale:
                warns.append(f"station {st}: no sensors/raw block yet ({idle:.0f} s)")
            elif idle > self.stale:
                warns.append(f"station {st}: no block for {idle:.1f} s")
            if st in self.incomplete:
                warns.append(f"station {st}: {self.incomplete[st]}")
        msg = "; ".join(warns) or f"stations {', '.join(sorted(self.stations))} delivering"
        return diagnostic_status(a.WARN if warns else a.OK, "analyser: health", msg,
                                 "analyser", values)

    def publish_diagnostics(self):
        """Publish the receivers' alarms and the health on /diagnostics."""
        arr = self._diag_array()
        arr.header.stamp = self.node.get_clock().now().to_msg()
        arr.status = [self.statuses[k] for k in sorted(self.statuses)] + [self.health()]
        self.pub_diagnostics.publish(arr)

    def close(self):
        """Publish the events in progress (incomplete: "stopped"), log the counters."""
        from rclpy.duration import Duration
        for st in sorted(self.stations):
            self._publish_events(self.stations[st].finish(), stopped=True)
        self.diag.update(force=True)
        for pub in (self.pub_bands, self.pub_metrics, self.pub_assessment, self.diag.pub):
            pub.wait_for_all_acked(Duration(seconds=0.15))
        self.node.get_logger().info(f"counters: {self.counters.summary()}")
