"""instruments: one station's recorder: the world's ground velocity in, digitised data out.

``ros2 run railvib_ros instruments --ros-args --params-file config/site_demo.yaml -p station:=S01``

One process per station (node ``instruments_<STATION>``; the site's stations and their
receivers are ``site.stations``, one code per receiver; a station may hold several). It
subscribes ``site/clock`` and ``geophones/velocity`` (the world's continuous stream,
ground_propagation), takes the channels of its receivers, and records them as its recorder
does (:class:`railvib_ros.site.world.StationRecorder`: transducer, self-noise, digitiser, clock
error, this station's faults): the same samples as ``railvib_site`` writes for them.

Publishes
  ``sensors/info`` (railvib_ros/SensorInfo, reliable, transient local): once the site
  clock is known (stamp: site time 0), the response of each of its channels (poles,
  zeros, gains, FIR, sensitivity, rate, orientation);
  ``sensors/faults`` (railvib_ros/SensorFaults, reliable, transient local): once, with
  ``sensors/info``, the faults injected into its channels (kind, SEED id, window in site
  time, amplitude and unit, hum's frequency): events.csv's fault rows, the truth a
  sensor-health monitor is scored against;
  ``sensors/raw`` (railvib_ros/SensorRaw, reliable, depth ``digitiser.buffer`` s of blocks:
  the device's buffer for a link that is down): its digitiser counts,
  one block per world block, numbered as the world's (``sequence``; ``first_sample`` from
  site time 0; the numbers of world blocks that never came are skipped, so a recorder
  restarted mid-site continues the numbering and the monitor sees its absence as a gap),
  stamped by the recorder's own clock (offset, drift, packet jitter, a clock jump acting
  at the block's first sample), with the clock's state there (``clock_state`` unlocked and
  ``timing_quality`` < 100 while a clock fault acts: the flags ``railvib_record --mseed``
  writes);
  published as soon as the world's block is in (it is not early: the world publishes at
  the time of its last sample, and the FIR delays the recorder's samples);
  ``sensors/velocity`` (railvib_ros/GeophoneArray, window "instrument-corrected"): the
  recursive estimate :func:`railvib_ros.instruments.correction_sos`, m/s, z up;
  ``monitor/interval``, ``monitor/transient``, ``monitor/soh``, ``monitor/alarm``
  (railvib_ros/MonitorInterval, MonitorTransient, MonitorSoh, MonitorAlarm; reliable,
  transient local, depth 100): the station's device records
  (:class:`railvib_ros.monitoring.device.DeviceMonitor` of its counts and sensors/velocity; the
  records ``railvib_site`` writes to intervals.csv, transients/*.mseed, soh.csv and
  alarms.csv, and ``railvib_mqtt`` publishes); a std_msgs/String on ``monitor/self_test``
  naming the station (or '') runs the self-test on demand: an SOH record reports it;
  ``/diagnostics``: one status per channel (``instruments_<STATION>: <SEED id>``: WARN
  while it clips or a scheduled fault acts on it) and one for the station's stream.

A gap in the world's sequence numbers is counted (``world_gaps``), logged and recorded as
missing samples (valid = 0, a gap in miniSEED): the recorder got no input then.
Malformed blocks (other receivers or components, wrong sizes, non-finite or implausible
velocities) are logged, counted and dropped (their samples then missing likewise). The
node ends after the world's last block (``last``), flushing the digitiser.
"""

import array
import copy
import math
import sys
import time

import numpy as np
from rclpy.duration import Duration

from railvib_ros import config, stream
from railvib_ros.msg import (ChannelResponse, GeophoneArray, InstrumentFault, SensorFaults,
                             SensorInfo, SensorRaw)
from railvib_ros.nodes._ros import (QOS, CounterPublisher, Node, declare_scenario,
                                    diagnostic_status, fill, read, stamp_from_ns)
from railvib_ros.nodes._run import run
from railvib_ros.nodes._site_world import wait_for_site_clock

_V_MAX = 10.0          # m/s, the largest |velocity| accepted (physical bound)
_HOLD_BLOCKS = 1000    # world blocks kept while the site clock has not arrived
_NOISE_AHEAD = 5.0     # s: self-noise frames are made this far ahead, after publishing


class Instruments(Node):
    """One station's recorder (see the module docstring)."""

    def __init__(self, stop, station):
        """Declare parameters, check the station, build its recorder and publishers."""
        super().__init__(f"instruments_{station}" if station else "instruments")
        from railvib_ros import instruments as ins
        from railvib_ros.site.world import StationRecorder, site_channels, station_channels
        self.stop = stop
        self.declare_parameter("station", station)
        self.scenario = declare_scenario(self)
        scn = self.scenario
        if not scn.is_site:
            raise config.ConfigError(
                "instruments: the scenario has no traffic (traffic.times or "
                "traffic.mean_headway): it is not a site (e.g. config/site_demo.yaml)")
        channels = site_channels(scn)
        stations = sorted({c.station for c in channels})
        if not station:
            if len(stations) != 1:
                raise config.ConfigError(
                    f"station = '': must be one of site.stations ({', '.join(stations)}); "
                    "e.g. -p station:=" + stations[0])
            station = stations[0]
        try:
            self.index = station_channels(channels, station)
        except ValueError as exc:
            raise config.ConfigError(str(exc)) from None
        self.station = station
        self.all_channels = channels
        self.recorder = StationRecorder(scn, channels, self.index, scn.sample_rate)
        self.channels = self.recorder.channels
        self.fs = float(scn.sample_rate)
        self.block = scn.stream.block_length
        # the self-noise's first frames now, the next ones a few per block after publishing
        self.recorder.warm_noise(0)
        self._noise_budget = max(1, -(-2 * len(self.index) * self.block
                                      // int(_NOISE_AHEAD * self.fs)))
        self.counters = stream.Counters(
            "blocks_in", "blocks_published", "blocks_missing", "world_gaps",
            "samples_lost", "dropped_malformed", "dropped_old", "self_tests")
        self.pub_info = self.create_publisher(SensorInfo, "sensors/info", QOS["sensors/info"])
        self.pub_faults = self.create_publisher(SensorFaults, "sensors/faults",
                                                QOS["sensors/faults"])
        # the device's buffer: what a link that is down may hold back (digitiser.buffer)
        raw_qos = copy.copy(QOS["sensors/raw"])
        raw_qos.depth = max(1, math.ceil(float(scn.values["digitiser.buffer"]) * self.fs
                                         / self.block))
        self.pub_raw = self.create_publisher(SensorRaw, "sensors/raw", raw_qos)
        self.pub_vel = self.create_publisher(GeophoneArray, "sensors/velocity",
                                             QOS["sensors/velocity"])
        from diagnostic_msgs.msg import DiagnosticArray
        self._diag_array = DiagnosticArray
        self.pub_diagnostics = self.create_publisher(DiagnosticArray, "/diagnostics",
                                                     QOS["/diagnostics"])
        self.diag = CounterPublisher(self, self.counters)
        self.health = ins.ChannelHealth(len(self.channels), self.recorder.faults)
        self._levels = None
        self.ids = [c.seed_id for c in self.channels]
        self.names = [c.receiver for c in self.channels]
        self.cpv = np.array([c.digitiser.counts_per_volt for c in self.channels])
        fs_out = self.channels[0].digitiser.sample_rate
        # the correction per sensor, its channels filtered together (one sosfilt)
        self.corr = []             # [sensor, columns, sections, state]
        for c, ch in enumerate(self.channels):
            g = next((g for g in self.corr if g[0] == ch.sensor), None)
            if g is None:
                self.corr.append([ch.sensor, [c], ins.correction_sos(ch.sensor, fs_out), None])
            else:
                g[1].append(c)
        for g in self.corr:
            g[3] = np.zeros((g[2].shape[0], 2, len(g[1])))
        seed = int(scn.values["site.seed"])
        self.rng = np.random.default_rng([seed, 3, stations.index(station)])  # packet jitter
        rec = scn.receivers
        self._rec_names = list(rec.names)
        self._components = list(rec.components)
        self._n_all = len(channels)
        self.epoch_ns = None
        self._held = []              # world blocks that came before the site clock
        self.expected = 0            # next world block sequence
        self.sequence = 0
        self.n_out = 0
        self.finished = False
        self._t_block = None         # monotonic time of the last world block
        # the station's device records (monitoring.device): monitor/interval, transient, soh
        from railvib_ros.monitoring.device import StationDevice
        from railvib_ros.msg import MonitorAlarm, MonitorInterval, MonitorSoh, MonitorTransient
        self.station_device = StationDevice(scn, channels, station)
        self.device = self.station_device.monitor
        self.pub_monitor = {t: self.create_publisher(cls, t, QOS[t]) for t, cls in (
            ("monitor/interval", MonitorInterval), ("monitor/transient", MonitorTransient),
            ("monitor/soh", MonitorSoh), ("monitor/alarm", MonitorAlarm))}
        from std_msgs.msg import String
        self.create_subscription(String, "monitor/self_test", self._on_self_test,
                                 QOS["monitor/self_test"])
        wait_for_site_clock(self, self._on_clock)
        self.create_subscription(GeophoneArray, "geophones/velocity", self._on_velocity,
                                 QOS["geophones/velocity"])
        self.create_timer(1.0, self._publish_diagnostics)
        self.get_logger().info(
            f"station {station} of site {scn.name} (digest {scn.digest}): "
            f"{len(self.channels)} channels ({', '.join(self.ids)}) at {fs_out:g} Hz")

    # ------------------------------------------------------------------ metadata
    def _publish_info(self):
        from railvib_ros import instruments as ins
        msg = SensorInfo()
        msg.header.stamp = stamp_from_ns(self.epoch_ns)
        msg.header.frame_id = "track"
        msg.config_digest = self.scenario.digest
        for c in self.channels:
            pz, gain = c.response.stages[0], c.response.stages[1]
            fir = next((s for s in c.response.stages if isinstance(s, ins.FIRStage)), None)
            r = ChannelResponse()
            r.channel_id, r.receiver_name, r.sensor = c.seed_id, c.receiver, repr(c.sensor)
            r.poles_real = fill([p.real for p in pz.poles])
            r.poles_imag = fill([p.imag for p in pz.poles])
            r.zeros_real = fill([z.real for z in pz.zeros])
            r.zeros_imag = fill([z.imag for z in pz.zeros])
            r.normalization_factor = float(pz.normalization_factor)
            r.normalization_frequency = float(pz.normalization_frequency)
            r.sensor_gain = float(pz.stage_gain)
            r.digitiser_gain = float(gain.stage_gain)
            r.fir_coefficients = fill(fir.coefficients if fir else [])
            r.decimation_factor = int(fir.decimation_factor if fir else 1)
            r.sample_rate = float(c.digitiser.sample_rate)
            r.sensitivity = float(c.response.sensitivity)
            r.sensitivity_frequency = float(c.response.sensitivity_frequency)
            r.azimuth, r.dip = float(c.azimuth), float(c.dip)   # SEED: from north, down
            msg.channels.append(r)
        self.pub_info.publish(msg)
        self._publish_faults()

    def _publish_faults(self):
        """sensors/faults: the faults of this station's channels (stamp: site time 0)."""
        msg = SensorFaults()
        msg.header.stamp = stamp_from_ns(self.epoch_ns)
        msg.header.frame_id = "track"
        msg.station, msg.config_digest = self.station, self.scenario.digest
        for ft in self.recorder.faults:     # channel: this recorder's column
            f = InstrumentFault()
            f.kind, f.channel_id = ft.kind, self.ids[ft.channel]
            f.start = stamp_from_ns(self.epoch_ns + int(round(ft.start * 1e9)))
            f.end = stamp_from_ns(self.epoch_ns + int(round((ft.start + ft.duration) * 1e9)))
            f.amplitude = float(ft.amplitude) if ft.unit else 0.0
            f.unit = ft.unit
            f.frequency = float(ft.frequency) if ft.kind == "hum" else 0.0
            msg.faults.append(f)
        self.pub_faults.publish(msg)

    # ------------------------------------------------------------------ intake
    def _on_clock(self, epoch_ns, wall_epoch_ns):
        first = self.epoch_ns is None
        if not first and epoch_ns != self.epoch_ns:
            self.get_logger().warning(
                f"site/clock changed ({self.epoch_ns} -> {epoch_ns} ns): kept the first")
            return
        if first:
            self.epoch_ns = epoch_ns
            self._publish_info()        # stamped at site time 0
            held, self._held = self._held, []
            for msg in held:
                self._on_velocity(msg)

    def _on_velocity(self, msg):
        if self.finished:
            return
        if self.epoch_ns is None:
            if len(self._held) < _HOLD_BLOCKS:
                self._held.append(msg)
            else:
                self.counters.inc("dropped_old")
            return
        self._t_block = time.monotonic()
        self.counters.inc("blocks_in")
        seq = int(msg.sequence)
        if seq < self.expected:
            self.counters.inc("dropped_old")
            self.get_logger().warning(f"world block {seq} again or out of order: dropped")
            return
        try:
            truth = self._check(msg)
        except ValueError as exc:
            self.counters.inc("dropped_malformed")
            self.get_logger().warning(f"world block {seq} dropped: {exc}")
            truth = None
        if seq > self.expected:
            n_lost = (seq - self.expected) * self.block
            self.counters.inc("world_gaps")
            self.counters.inc("samples_lost", n_lost)
            self.get_logger().error(
                f"world blocks {self.expected}..{seq - 1} never arrived: {n_lost} samples "
                "recorded as missing")
            self._record(self.expected * self.block, np.zeros((n_lost, len(self.index))),
                         lost=True)
            # numbered as the world's blocks: the lost ones' numbers are skipped (a gap of
            # that many blocks to the monitor), also by a recorder restarted mid-site
            self.sequence = max(self.sequence, seq)
        n = int(msg.n_samples) if truth is None else truth.shape[0]
        if truth is None:
            self.counters.inc("samples_lost", n)
            self._record(seq * self.block, np.zeros((n, len(self.index))), lost=True)
        else:
            self._record(seq * self.block, truth)
        self.expected = seq + 1
        if msg.last:
            self._send(self.recorder.finish((seq * self.block) + n), lost=False)
            self._finish()

    def _check(self, msg):
        """Return this station's (n, n_selected) velocities of a world block, or raise."""
        comps = list(msg.components) or ["z"]
        if list(msg.receiver_names) != self._rec_names or comps != self._components:
            raise ValueError(f"receivers {list(msg.receiver_names)} x {comps}: the site has "
                             f"{self._rec_names} x {self._components}")
        if abs(float(msg.sample_rate) - self.fs) > 1e-9 * self.fs:
            raise ValueError(f"sample_rate = {msg.sample_rate} Hz: the site's is {self.fs} Hz")
        n = int(msg.n_samples)
        if not 0 < n <= self.block:
            raise ValueError(f"n_samples = {n}: must be in [1, {self.block}]")
        v = read(msg.velocities)
        if v.size != n * self._n_all:
            raise ValueError(f"{v.size} velocities for {n} samples x {self._n_all} channels")
        v = v.reshape(n, self._n_all)[:, self.index]
        if not np.all(np.isfinite(v)) or np.abs(v).max(initial=0.0) > _V_MAX:
            raise ValueError(f"velocities not finite or beyond {_V_MAX:g} m/s")
        return np.array(v)

    # ------------------------------------------------------------------ recording
    def _record(self, start, truth, lost=False):
        self._send(self.recorder.record(start, truth), lost)
        self.recorder.warm_noise(start + truth.shape[0] + int(_NOISE_AHEAD * self.fs),
                                 self._noise_budget)

    def _send(self, blk, lost):
        """Publish a recorded block (samples from a lost world block: missing)."""
        from scipy import signal
        from railvib_ros import instruments as ins
        from railvib_ros.io.seismo import timing_quality
        d = blk.digitised
        n = d.counts.shape[0]
        if n == 0:
            return
        valid = blk.valid & (not lost)
        self.health.update(d.clipped, valid, d.true_times)
        if [st.level for st in self.health.status()] != self._levels:
            self._publish_diagnostics()
        seq, first = self.sequence, self.n_out
        self.sequence += 1
        self.n_out += n
        volts = d.counts / self.cpv
        vel = np.empty_like(volts)
        for g in self.corr:
            vel[:, g[1]], g[3] = signal.sosfilt(g[2], volts[:, g[1]], axis=0, zi=g[3])
        if not valid.any():
            self.counters.inc("blocks_missing")      # a sequence gap: nothing delivered
            return
        t_stamp = self.channels[0].digitiser.packet_stamps(d.clock_times, n, self.rng)[0]
        # the recorder's one clock: a clock jump acting at the block's first sample
        step = float(ins.clock_steps(self.recorder.faults, d.true_times[:1], 0)[0])
        t_stamp += step
        msg = SensorRaw()
        msg.header.stamp = stamp_from_ns(self.epoch_ns + int(round(t_stamp * 1e9)))
        msg.header.frame_id = "track"
        msg.sequence, msg.first_sample = seq, first
        msg.sample_rate, msg.n_samples = float(d.fs), n
        msg.channel_ids, msg.receiver_names = self.ids, self.names
        msg.counts = array.array("i", d.counts.astype(np.int32).tobytes())
        msg.valid = array.array("B", valid.astype(np.uint8).tobytes())
        msg.clipped = array.array("B", d.clipped.astype(np.uint8).tobytes())
        # what the recorder knows of its clock (miniSEED's flags downstream): unlocked while
        # a clock fault acts, and how far off; the offset and drift it does not know of
        if ins.clock_unlocked(self.recorder.faults, d.true_times[:1], 0)[0]:
            msg.clock_state, msg.timing_quality = SensorRaw.CLOCK_UNLOCKED, timing_quality(step)
        else:
            msg.clock_state, msg.timing_quality = SensorRaw.CLOCK_LOCKED, 100
        out = GeophoneArray()
        out.header = msg.header
        out.pass_by_id, out.sequence = 0, seq
        out.window = "instrument-corrected"
        out.complete = True
        out.sample_rate, out.n_samples = float(d.fs), n
        rec = self.scenario.receivers
        names = [self._rec_names[j] for j in dict.fromkeys(
            self.index[c] // len(self._components) for c in range(len(self.index)))]
        out.receiver_names = names
        sel = [self._rec_names.index(r) for r in names]
        out.receiver_x = fill([rec.x[j] for j in sel])
        out.receiver_y = fill([rec.y[j] for j in sel])
        out.receiver_z = fill([rec.z[j] for j in sel])
        out.units = "m/s"
        out.components = self._components
        out.velocities = fill(np.where(valid, vel, 0.0).ravel())
        self.pub_raw.publish(msg)
        self.pub_vel.publish(out)
        self.counters.inc("blocks_published")
        # the clock offset as a reader of sensors/raw sees it (railvib_mqtt: the same records)
        off = (msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec - self.epoch_ns) / 1e9 \
            - first / float(d.fs)
        self._publish_records(self.device.add(first, d.counts, vel, valid, d.clipped,
                                              np.full(n, off)))
        self.diag.update()

    def _on_self_test(self, msg):
        """Run a self-test on demand (data: this station's code, or '' for every station)."""
        if msg.data not in ("", self.station):
            return
        if self.epoch_ns is None or self.finished:
            self.get_logger().warning("self-test request before the site clock or after the "
                                      "site's end: ignored")
            return
        self.counters.inc("self_tests")
        self._publish_records(self.station_device.self_test_now())

    def _publish_records(self, recs):
        from railvib_ros.nodes._monitor_msgs import TOPICS, to_message
        for r in recs:
            self.pub_monitor[TOPICS[type(r)]].publish(to_message(r, self.epoch_ns))

    # ------------------------------------------------------------------ health, end
    def _publish_diagnostics(self):
        arr = self._diag_array()
        arr.header.stamp = self.get_clock().now().to_msg()
        statuses = self.health.status()
        name = self.get_name()
        for ch, st in zip(self.channels, statuses):
            arr.status.append(diagnostic_status(
                st.level, f"{name}: {ch.seed_id}", st.message, ch.seed_id,
                {"receiver": ch.receiver, "station": self.station, **st.values}))
        c = self.counters.as_dict()
        if self.finished:
            state, level = "finished", 0
        elif self.epoch_ns is None:
            state, level = "waiting for the world (site/clock, geophones/velocity)", 0
        elif c.get("world_gaps") or c.get("dropped_malformed"):
            state, level = "recording; world blocks lost (samples recorded as missing)", 1
        else:
            state, level = "recording", 0
        arr.status.append(diagnostic_status(level, f"{name}: stream", state, name,
                                            {"station": self.station,
                                             **{k: str(v) for k, v in sorted(c.items())}}))
        self._levels = [st.level for st in statuses]
        self.pub_diagnostics.publish(arr)

    def _finish(self):
        if self.epoch_ns is not None:
            self._publish_records(self.device.finish())
        t_end = time.monotonic() + 5.0
        while not self.stop.set and time.monotonic() < t_end:
            if self.pub_raw.wait_for_all_acked(Duration(seconds=0.05)):
                break
        self.finished = True
        self.diag.update(force=True)
        self._publish_diagnostics()
        self.pub_diagnostics.wait_for_all_acked(Duration(seconds=0.5))
        self.get_logger().info(f"station {self.station} finished: {self.sequence} blocks; "
                               f"counters: {self.counters.summary()}")

    def step(self):
        """Return None once the world's last block is recorded (the node then ends)."""
        return None if self.finished else 0.05


def station_argument(args):
    """Return the ``station`` of ``-p station:=S`` (or ``--param``) in ``args``, else ''."""
    args = list(args)
    for i, a in enumerate(args[:-1]):
        if a in ("-p", "--param"):
            name, sep, value = args[i + 1].partition(":=")
            if sep and name == "station":
                return value.strip().strip("'\"")
    return ""


def main(args=None):
    """Console script ``instruments`` (``-p station:=S``: the node ``instruments_S``)."""
    argv = sys.argv if args is None else args
    station = station_argument(argv)
    return run(lambda stop: Instruments(stop, station), args)


if __name__ == "__main__":
    sys.exit(main())
