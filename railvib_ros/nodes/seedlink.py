"""railvib_seedlink: serve every station's live counts over SeedLink (protocol 3.1).

Usage::

    railvib_seedlink [--port 18000] [--host 127.0.0.1] [--ring-mib 4] [--max-clients 256]
                     [--flush S] [--stall-timeout S] [--handshake-timeout S] [--domain-id D]
                     [--ros-args ...]

A ROS node (``railvib_seedlink``) subscribing to ``sensors/raw`` (every station's
recorder publishes there) and ``sensors/info``: each block's counts go through
:class:`railvib_ros.io.seedlink.RecordPacker` (512-byte Steim-2 records, the samples and
times ``railvib_record --mseed`` writes to data.mseed) into the rings of a
:class:`railvib_ros.io.seedlink.SeedLinkServer`, which any SeedLink client reads (ObsPy's
``obspy.clients.seedlink``, slinktool, SeisComP's ``slarchive``...). The stations'
descriptions (INFO STATIONS) come from sensors/info.

A block that is malformed (lengths that disagree, a channel id that is not NET.STA.LOC.CHA,
a rate that is not a positive number) or that repeats samples already served is logged,
dropped and counted (``~/counters``); one that does not verify with the graph's key is
dropped before (:class:`railvib_ros.nodes._ros.Node`). ``railvib_launch --seedlink [PORT]``
starts it beside the graph (not a vital node). Exit status: 0 on SIGINT/SIGTERM, 1 if the
address cannot be bound, 2 on a bad option.
"""

import math
import re
import signal
import sys
import time

from railvib_ros.cli._args import ArgumentParser, split_ros_args

_SPIN = 0.05            # s per executor slice (the stop flag, the flush timer)
_SEED_ID = re.compile(r"^[A-Z0-9]{1,2}\.[A-Z0-9]{1,5}\.[A-Z0-9]{0,2}\.[A-Z0-9]{3}$")


def check_block(msg):
    """Return why a ``railvib_ros/SensorRaw`` block cannot be served, or None if it can."""
    n, ids = int(msg.n_samples), list(msg.channel_ids)
    if not ids:
        return "no channel_ids"
    bad = [i for i in ids if not _SEED_ID.match(i)]
    if bad:
        return f"channel_ids {bad[:3]} are not SEED ids NET.STA.LOC.CHA"
    if len({i.split(".")[1] for i in ids}) != 1:
        return f"channel_ids {ids[:4]} of more than one station"
    if len(msg.counts) != n * len(ids) or len(msg.valid) != n * len(ids):
        return (f"{len(msg.counts)} counts and {len(msg.valid)} valid flags for {n} samples "
                f"x {len(ids)} channels")
    fs = float(msg.sample_rate)
    if not (math.isfinite(fs) and fs > 0):
        return f"sample_rate = {fs!r}: must be a positive number of Hz"
    return None


class Feeder:
    """The ROS side: blocks → packer → server; counters of what was served or dropped."""

    def __init__(self, node, server, packer, counters):
        from railvib_ros.msg import SensorInfo, SensorRaw
        from railvib_ros.nodes._ros import QOS
        self.node, self.server, self.packer, self.counters = node, server, packer, counters
        self.log = node.get_logger()
        node.create_subscription(SensorRaw, "sensors/raw", self.on_raw, QOS["sensors/raw"])
        node.create_subscription(SensorInfo, "sensors/info", self.on_info,
                                 QOS["sensors/info"])
        node.create_timer(0.1, self.flush)

    def on_info(self, msg):
        """Describe each station of a recorder's sensors/info (INFO STATIONS, CAT)."""
        by_station = {}
        for c in msg.channels:
            parts = c.channel_id.split(".")
            if len(parts) != 4:
                continue
            by_station.setdefault((parts[0], parts[1]), []).append(
                f"{c.receiver_name} ({c.sensor})")
        for (net, sta), names in by_station.items():
            self.server.describe(net, sta, "railvib_ros " + ", ".join(sorted(set(names))))

    def on_raw(self, msg):
        """Pack a block and serve its full records; a bad block is logged and counted."""
        why = check_block(msg)
        if why is None:
            try:
                recs = self.packer.feed(msg)
            except ValueError as exc:
                why = str(exc)
        if why is not None:
            self.counters.inc("dropped_malformed")
            self.log.warning(f"sensors/raw block {msg.sequence} dropped: {why}",
                             throttle_duration_sec=1.0)
            return
        self.counters.inc("blocks")
        self._serve(recs)

    def flush(self, everything=False):
        """Serve the partial records that waited ``flush_after`` s (or all of them)."""
        self._serve(self.packer.flush(everything))

    def _serve(self, recs):
        if recs:
            self.counters.inc("records", len(recs))
            self.server.add_records(recs)


def main(argv=None):
    """Console script ``railvib_seedlink``; returns the exit status."""
    argv = sys.argv[1:] if argv is None else list(argv)
    own, ros_args = split_ros_args(argv)
    from railvib_ros.io import seedlink as sl
    p = ArgumentParser(prog="railvib_seedlink",
                       description="Serve the stations' counts (sensors/raw) over SeedLink "
                                   "3.1: 512-byte Steim-2 miniSEED records.")
    p.add_argument("--port", type=int, default=18000, help="TCP port (default 18000)")
    p.add_argument("--host", default="127.0.0.1",
                   help="address to bind (default 127.0.0.1: this machine only)")
    p.add_argument("--ring-mib", type=float, default=sl.RING_BYTES / 2**20,
                   help="ring buffer per station, MiB (default %(default)g)")
    p.add_argument("--max-clients", type=int, default=sl.MAX_CLIENTS,
                   help="connections served at once (default %(default)d)")
    p.add_argument("--flush", type=float, default=1.0,
                   help="s a sample may wait for its record to fill (default 1)")
    p.add_argument("--stall-timeout", type=float, default=sl.STALL_TIMEOUT,
                   help="s a client may not read before it is dropped (default %(default)g)")
    p.add_argument("--handshake-timeout", type=float, default=sl.HANDSHAKE_TIMEOUT,
                   help="s a client may stay silent before streaming (default %(default)g)")
    p.add_argument("--domain-id", type=int, default=None,
                   help="ROS_DOMAIN_ID (default: the environment's)")
    opts = p.parse_args(own)
    if not 0 <= opts.port <= 65535:
        p.error(f"--port {opts.port}: must be in [0, 65535]")
    if not (math.isfinite(opts.ring_mib) and 0.01 <= opts.ring_mib <= 4096):
        p.error(f"--ring-mib {opts.ring_mib}: must be in [0.01, 4096] MiB")
    if not 1 <= opts.max_clients <= 10000:
        p.error(f"--max-clients {opts.max_clients}: must be in [1, 10000]")
    for name in ("flush", "stall_timeout", "handshake_timeout"):
        v = getattr(opts, name)
        if not (math.isfinite(v) and 0 < v <= 3600):
            p.error(f"--{name.replace('_', '-')} {v}: must be in (0, 3600] s")
    try:
        packer = sl.RecordPacker(flush_after=opts.flush)
    except ImportError as exc:
        print(f"railvib_seedlink: {exc}", file=sys.stderr)
        return 1
    from railvib_ros.nodes._ros import Node, rclpy, CounterPublisher
    from railvib_ros.nodes._run import _Executor, init_or_exit, set_domain_id
    from railvib_ros.stream import Counters
    set_domain_id(p, opts.domain_id)
    init_or_exit("railvib_seedlink", ros_args)
    stop = []
    signal.signal(signal.SIGINT, lambda *a: stop.append(1))
    signal.signal(signal.SIGTERM, lambda *a: stop.append(1))
    node = Node("railvib_seedlink")
    log = node.get_logger()
    server = sl.SeedLinkServer(opts.host, opts.port, ring_bytes=int(opts.ring_mib * 2**20),
                               max_clients=opts.max_clients,
                               stall_timeout=opts.stall_timeout,
                               handshake_timeout=opts.handshake_timeout,
                               log=lambda s: log.warning(s))
    try:
        server.start()
    except OSError as exc:
        print(f"railvib_seedlink: cannot serve on {opts.host}:{opts.port}: "
              f"{exc.strerror or exc}", file=sys.stderr)
        node.destroy_node()
        rclpy.try_shutdown()
        return 1
    counters = Counters("blocks", "records", "dropped_malformed", "dropped_unverified")
    node.counters = counters
    feeder = Feeder(node, server, packer, counters)
    CounterPublisher(node, counters)
    print(f"railvib_seedlink: serving SeedLink {sl.VERSION} on {opts.host}:{server.port} "
          f"(ring {opts.ring_mib:g} MiB per station, at most {opts.max_clients} clients)",
          flush=True)
    ex = _Executor()
    ex.add_node(node)
    t0 = time.monotonic()
    try:
        while not stop:
            ex.spin_once(timeout_sec=_SPIN)
    finally:
        feeder.flush(everything=True)
        n = server.n_records
        server.stop()
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    print(f"railvib_seedlink: stopped after {time.monotonic() - t0:.0f} s; "
          f"{counters.summary()}; {n} records in the rings, {server.n_dropped} client(s) "
          f"dropped, {server.n_refused} refused", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
