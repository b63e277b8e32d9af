"""analyser: band levels and metrics of each pass-by at every geophone.

``ros2 run railvib_ros analyser``

Subscribes ``pass_by`` (transient local) and ``geophones/velocity``; publishes, when a
pass-by's record is complete (its last block arrived) or abandoned (a block of a later
pass-by arrived, or no block came for ``_STALE`` s):

* ``octave_bands`` (railvib_ros/OctaveBands, transient local, depth 100): one message per
  receiver, the one-third octave band levels of the velocity record, computed by
  :func:`railvib_ros.octave.record_band_levels` with the window announced in the PassBy
  and the averaging time of ``analysis.averaging`` (the passage time by default);
  with ``analysis.running_interval`` = N > 0 also interim levels (``running = true``) of
  the record so far every N s of simulated time (averaging time = the time so far);
* ``metrics`` (railvib_ros/VibrationMetrics): PPV, rms over the passage time, maximum 1 s
  running rms and its level, VDV (:func:`railvib_ros.metrics.vibration_metrics`);
* ``geophones/levels`` (sensor_msgs/PointCloud2, frame ``track``): one point per receiver,
  fields x, y, z (m) and level (float32, dB re 1e-9 m/s: the energy sum of the bands).

Results of a pass-by with a lost block (a sequence gap here, or ``complete = false`` from
upstream) carry ``complete = false``. A band without energy is published as -999 dB,
never as NaN or -inf. Bad input (unannounced pass-by: a block that overtakes its PassBy
is held for up to 10 s first; wrong sizes, NaN,
other receivers than configured) is logged, counted on ``~/counters`` and dropped.
"""

import sys
import time

from railvib_ros.nodes._ros import (QOS, CounterPublisher, Node, declare_scenario, fill,
                                    read, run, stamp, stamp_to_float, watch_parameters)

import numpy as np
from sensor_msgs.msg import PointCloud2, PointField

from railvib_ros import metrics, octave, stream
from railvib_ros.msg import GeophoneArray, OctaveBands, PassBy, VibrationMetrics

_STALE = 10.0          # s of wall time without a block before a pass-by is closed
_KEEP_PASS_BYS = 20
_HOLD = 10.0           # s a block may wait for its PassBy (beyond a 3 s DDS heartbeat)


class Analyser(Node):
    """Assembles each pass-by's velocity record and publishes its levels and metrics."""

    def __init__(self, stop):
        """Validate the scenario, build the bands, create publishers and subscriptions."""
        super().__init__("analyser")
        self.scenario = declare_scenario(self)
        a = self.scenario.analysis
        self.bands = octave.third_octave_bands(a.band_min, a.band_max)
        self._nominal = fill(self.bands.nominal)
        self._exact = fill(self.bands.exact)
        rec = self.scenario.receivers
        self.receiver_names = list(rec.names)
        self.receiver_xyz = np.column_stack([rec.x, rec.y, rec.z]).astype(float)
        self.counters = stream.Counters(
            "blocks_in", "dropped_unknown_pass_by", "dropped_size", "dropped_nan",
            "dropped_length", "dropped_receivers", "dropped_old", "dropped_mid_pass_by",
            "gaps", "blocks_lost", "pass_bys_complete", "pass_bys_incomplete",
            "running_results")
        self.pub_bands = self.create_publisher(OctaveBands, "octave_bands", QOS["octave_bands"])
        self.pub_metrics = self.create_publisher(VibrationMetrics, "metrics", QOS["metrics"])
        self.pub_levels = self.create_publisher(PointCloud2, "geophones/levels",
                                                QOS["geophones/levels"])
        self.diag = CounterPublisher(self, self.counters)
        watch_parameters(self, self._apply)
        self.passes = {}
        self.pending = stream.PendingBuffer(max_age=_HOLD)   # blocks ahead of their PassBy
        self.create_timer(0.25, self._expire_pending)
        self.current = None      # dict: asm, t_last, next_running
        self.done = set()
        self.skipping = None
        self.create_subscription(PassBy, "pass_by", self._on_pass_by, QOS["pass_by"])
        self.create_subscription(GeophoneArray, "geophones/velocity", self._on_velocity,
                                 QOS["geophones/velocity"])
        self.create_timer(1.0, self._check_stale)

    # ------------------------------------------------------------------ callbacks
    def _apply(self, scenario):
        # analysis.* may change at run time; they apply to the next result published
        self.scenario = scenario
        a = scenario.analysis
        self.bands = octave.third_octave_bands(a.band_min, a.band_max)
        self._nominal = fill(self.bands.nominal)
        self._exact = fill(self.bands.exact)

    def _on_pass_by(self, msg):
        try:
            info = stream.PassByInfo(
                id=msg.id, n_samples=msg.n_samples, block_length=msg.block_length,
                sample_rate=msg.sample_rate, start_time=stamp_to_float(msg.start_time),
                passage_time=msg.passage_time, excitation=msg.excitation,
                window=msg.window, window_flat_fraction=msg.window_flat_fraction,
                config_digest=msg.config_digest, seed=msg.seed)
        except ValueError as exc:
            self._drop("dropped_size", f"PassBy {msg.id} rejected: {exc}")
            return
        old = self.passes.get(info.id)
        if old is not None and old != info:
            # the same id announcing another pass-by: vehicle_track was restarted
            self.get_logger().info(f"pass-by {info.id} announced anew: a new stream")
            if self.current is not None and self.current["asm"].info.id == info.id:
                self._finalise()
            self.done.discard(info.id)
            if self.skipping == info.id:
                self.skipping = None
        self.passes[info.id] = info
        while len(self.passes) > _KEEP_PASS_BYS:
            self.passes.pop(min(self.passes))
        for m in self.pending.pop(info.id):      # blocks that overtook their announcement
            self._on_velocity(m, counted=True)
        # the announcement of the next pass-by does not close the current one: its last
        # blocks may still be on their way through ground_propagation

    def _on_velocity(self, msg, counted=False):
        if not counted:
            self.counters.inc("blocks_in")
        pid, seq = msg.pass_by_id, msg.sequence
        info = self.passes.get(pid)
        if info is None:
            if self.passes and pid <= max(self.passes):
                self._unknown(pid, seq)           # older than what is announced: never will be
            else:
                for k, m in self.pending.add(pid, msg, time.monotonic()):
                    self._unknown(k, m.sequence)
            return
        n_rec = len(self.receiver_names)
        if list(msg.receiver_names) != self.receiver_names:
            self._drop("dropped_receivers", f"pass-by {pid} block {seq}: receivers "
                       f"{list(msg.receiver_names)}, configured {self.receiver_names}")
            return
        try:
            block = stream.check_block(read(msg.velocities), msg.n_samples, n_rec,
                                       expected_n_samples=info.block_size(seq),
                                       what="velocities")
        except stream.MalformedBlock as exc:
            self._drop("dropped_" + exc.reason, f"pass-by {pid} block {seq} dropped: {exc}")
            return
        if pid in self.done or self.skipping == pid:
            self.counters.inc("dropped_old")
            return
        cur = self.current
        if cur is None or cur["asm"].info.id != pid:
            if cur is not None:
                # blocks arrive in order: the rest of the current pass-by is lost
                self.get_logger().warning(
                    f"pass-by {pid} started before pass-by {cur['asm'].info.id} ended: "
                    "closing it as incomplete")
                self._finalise()
            if seq != 0:
                self.skipping = pid
                self.counters.inc("dropped_mid_pass_by")
                self.get_logger().warning(
                    f"joined pass-by {pid} at block {seq}: skipping to the next pass-by")
                return
            interval = self.scenario.analysis.running_interval
            cur = self.current = {"asm": stream.BlockAssembler(info, n_rec),
                                  "next_running": interval if interval > 0 else np.inf}
        cur["t_last"] = time.monotonic()
        status = cur["asm"].add(seq, block, last=msg.last, upstream_complete=msg.complete)
        if status.kind in ("old", "beyond"):
            self._drop("dropped_old", f"pass-by {pid} block {seq} dropped ({status.kind})")
            return
        if status.missing:
            self.counters.inc("gaps")
            self.counters.inc("blocks_lost", len(status.missing))
            self.get_logger().warning(
                f"pass-by {pid}: sequence gap, velocity blocks {list(status.missing)} lost; "
                "results marked incomplete")
        asm = cur["asm"]
        if asm.finished:
            self._finalise()
            return
        elapsed = asm.samples_received / info.sample_rate
        if elapsed >= cur["next_running"]:
            interval = self.scenario.analysis.running_interval
            cur["next_running"] = (np.floor(elapsed / interval) + 1) * interval
            self._publish_bands(asm, running=True)
            self.counters.inc("running_results")

    def _check_stale(self):
        cur = self.current
        if cur is not None and time.monotonic() - cur.get("t_last", 0.0) > _STALE:
            self.get_logger().warning(
                f"pass-by {cur['asm'].info.id}: no block for {_STALE:g} s, closing it as "
                "incomplete")
            self._finalise()

    # ------------------------------------------------------------------ results
    def _finalise(self):
        asm = self.current["asm"]
        self.current = None
        info = asm.info
        self.done.add(info.id)
        if len(self.done) > 4 * _KEEP_PASS_BYS:
            self.done.discard(min(self.done))
        complete = asm.finish()
        self.counters.inc("pass_bys_complete" if complete else "pass_bys_incomplete")
        levels = self._publish_bands(asm, running=False)
        self._publish_metrics(asm, complete)
        self._publish_levels(asm, levels)
        self.diag.update(force=True)
        overall = ", ".join(f"{n} {stream.overall_level(levels[:, j]):.1f} dB"
                            for j, n in enumerate(self.receiver_names))
        self.get_logger().info(
            f"pass-by {info.id} ({info.excitation}, {'complete' if complete else 'INCOMPLETE'}"
            f", {asm.n_received}/{info.n_blocks} blocks): {overall}")

    def _averaging_time(self, info):
        if self.scenario.analysis.averaging == "passage" and info.passage_time > 0:
            return info.passage_time
        return info.record_time

    def _publish_bands(self, asm, running):
        info = asm.info
        n = asm.samples_received if running else info.n_samples
        v = asm.data[:n]
        t_rec = n / info.sample_rate
        t_avg = t_rec if running else self._averaging_time(info)
        bl = octave.record_band_levels(v, info.sample_rate, self.bands, t_avg,
                                       window=info.window,
                                       flat_fraction=info.window_flat_fraction)
        levels = np.where(np.isfinite(bl.levels), bl.levels, -999.0)   # never publish NaN
        complete = asm.complete if running else asm.finish()
        t_end = stamp(info.start_time + t_rec)
        for j, name in enumerate(self.receiver_names):
            m = OctaveBands()
            m.header.stamp = t_end
            m.header.frame_id = "track"
            m.pass_by_id = info.id
            m.receiver = name
            m.receiver_x, m.receiver_y, m.receiver_z = (float(c) for c in self.receiver_xyz[j])
            m.excitation = info.excitation
            m.frequencies = self._nominal
            m.exact_frequencies = self._exact
            m.levels = fill(levels[:, j])
            m.reference_velocity = float(bl.reference_velocity)
            m.averaging_time = float(t_avg)
            m.record_time = float(t_rec)
            m.window = bl.window
            m.window_flat_fraction = float(bl.flat_fraction)
            m.running = bool(running)
            m.complete = bool(complete)
            m.config_digest = info.config_digest
            self.pub_bands.publish(m)
        return levels

    def _publish_metrics(self, asm, complete):
        info = asm.info
        t_avg = self._averaging_time(info)
        mt = metrics.vibration_metrics(asm.data, info.sample_rate, averaging_time=t_avg)
        t_end = stamp(info.end_time)
        for j, name in enumerate(self.receiver_names):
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
            m.complete = bool(complete)
            m.config_digest = info.config_digest
            self.pub_metrics.publish(m)

    def _publish_levels(self, asm, levels):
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
        self.pub_levels.publish(m)

    def _unknown(self, pid, seq):
        self._drop("dropped_unknown_pass_by",
                   f"velocity block {seq} of unannounced pass-by {pid} dropped")

    def _expire_pending(self):
        for pid, m in self.pending.expire(time.monotonic()):
            self._unknown(pid, m.sequence)

    def _drop(self, counter, text):
        self.counters.inc(counter)
        self.get_logger().warning(text, throttle_duration_sec=1.0)

    def close(self):
        """Let the last results reach their subscribers (<= 0.6 s), log the counters."""
        from rclpy.duration import Duration
        self.diag.update(force=True)
        for pub in (self.pub_bands, self.pub_metrics, self.pub_levels, self.diag.pub):
            pub.wait_for_all_acked(Duration(seconds=0.15))
        self.get_logger().info(f"counters: {self.counters.summary()}")


def main(args=None):
    """Console script ``analyser``."""
    return run(Analyser, args)


if __name__ == "__main__":
    sys.exit(main())
