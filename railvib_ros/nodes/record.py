"""railvib_record: record the installation's topics to an MCAP bag (rosbag2 layout).

Usage::

    railvib_record [-o DIR] [--topics T ...] [--pass-bys N] [--duration S] [--ros-args ...]
    railvib_record --recover DIR

Subscribes (serialized) to the topics, by default the seven
``pass_by``, ``sleeper_forces``, ``geophones/velocity``, ``geophones/analysis``,
``octave_bands``, ``metrics`` and ``geophones/levels`` (:data:`DEFAULT_TOPICS`) in the node
namespace, and writes them with
:class:`railvib_ros.io.mcap.Rosbag2McapWriter`: ``DIR/metadata.yaml`` plus
``DIR/DIR_0.mcap`` (ros2msg schemas, CDR messages), which ``ros2 bag``, Foxglove and
``rosbags`` open. The announcements and results (transient local) published before the
recorder started are recorded too. Each message's MCAP ``log_time`` is the recorder's
receive time and its ``publish_time`` the publisher's source timestamp (rclpy's message
info), as rosbag2 writes them.

Stops on SIGINT/SIGTERM, after ``--duration`` seconds, or with ``--pass-bys N`` once N
pass-bys have been analysed (``geophones/levels``, the analyser's last output of a pass-by,
received N times). Prints the message count per topic.

Graph integrity: with the launch's key (``RAILVIB_GRAPH_KEY``, docs/security.md) each
message of a tagged type is checked; each topic's channel carries the metadata
``railvib_integrity: verified``, and messages that do not verify go to a second channel of
the same topic marked ``unverified``; the MCAP metadata record and ``metadata.yaml``'s
``custom_data`` give the counts. Without a key every channel is ``unchecked``.

Crash-safe: the data go to disk in chunks of at most 1 s, each flushed as it closes. After
a kill (SIGKILL, power loss) ``railvib_record --recover DIR`` rebuilds a readable MCAP and
the ``metadata.yaml`` (rosbag2 version 9, Jazzy) keeping every complete chunk
(:func:`railvib_ros.io.mcap.recover`).
"""

import signal
import sys
import time
from datetime import datetime

from railvib_ros.cli._args import ArgumentParser, split_ros_args

DEFAULT_TOPICS = ("pass_by", "sleeper_forces", "geophones/velocity", "geophones/analysis",
                  "octave_bands", "metrics", "geophones/levels")
_TYPES = {
    "pass_by": "railvib_ros/msg/PassBy",
    "sleeper_forces": "railvib_ros/msg/SleeperForces",
    "geophones/velocity": "railvib_ros/msg/GeophoneArray",
    "geophones/analysis": "railvib_ros/msg/GeophoneArray",
    "octave_bands": "railvib_ros/msg/OctaveBands",
    "metrics": "railvib_ros/msg/VibrationMetrics",
    "geophones/levels": "sensor_msgs/msg/PointCloud2",
    "clock": "rosgraph_msgs/msg/Clock",
    "events": "railvib_ros/msg/TrackEvent",
    "sensors/raw": "railvib_ros/msg/SensorRaw",
    "sensors/velocity": "railvib_ros/msg/GeophoneArray",
    "sensors/info": "railvib_ros/msg/SensorInfo",
    "sensors/faults": "railvib_ros/msg/SensorFaults",
    "assessment": "railvib_ros/msg/Assessment",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
    "das/strain_rate": "railvib_ros/msg/DasStrainRate",
    "das/waterfall": "sensor_msgs/msg/Image",
}
# a node's ``~/counters`` (``analyser/counters``, ``/site_a/vehicle_track/counters``)
_COUNTERS_TYPE = "std_msgs/msg/String"
_GRACE = 0.5   # s after the last awaited message, for the other topics' last messages


def _qos_yaml(q):
    # the rosbag2 form of an offered QoS profile list (one profile)
    return ("- history: 1\n  depth: %d\n  reliability: %d\n  durability: %d\n"
            "  deadline:\n    sec: 2147483647\n    nsec: 4294967295\n"
            "  lifespan:\n    sec: 2147483647\n    nsec: 4294967295\n"
            "  liveliness: 1\n  liveliness_lease_duration:\n    sec: 2147483647\n"
            "    nsec: 4294967295\n  avoid_ros_namespace_conventions: false\n"
            % (q.depth, int(q.reliability), int(q.durability)))


def main(argv=None):
    """Console script ``railvib_record``; returns the exit status."""
    argv = sys.argv[1:] if argv is None else list(argv)
    own, ros_args = split_ros_args(argv)
    p = ArgumentParser(prog="railvib_record",
                       description="Record railvib topics to an MCAP bag.")
    p.add_argument("-o", "--output", default=None,
                   help="bag directory to create (default railvib_YYYYmmdd_HHMMSS)")
    p.add_argument("--topics", nargs="+", default=list(DEFAULT_TOPICS),
                   help=f"topics (default: {' '.join(DEFAULT_TOPICS)})")
    p.add_argument("--pass-bys", type=int, default=0,
                   help="stop after N analysed pass-bys (0 = no limit)")
    p.add_argument("--duration", type=float, default=0.0,
                   help="stop after S seconds (0 = no limit)")
    p.add_argument("--recover", metavar="DIR", default=None,
                   help="rebuild the MCAP and metadata.yaml of a bag whose recorder was "
                        "killed, keeping every complete chunk")
    p.add_argument("--mseed", default=None, metavar="DIR",
                   help="also write sensors/raw as DIR/data.mseed and sensors/info as "
                        "DIR/stations.xml, every station's (needs the [seismo] extra)")
    p.add_argument("--domain-id", type=int, default=None,
                   help="ROS_DOMAIN_ID to record from (default: the environment's), "
                        "as railvib_launch --domain-id")
    opts = p.parse_args(own)
    if opts.recover:
        from railvib_ros.io.mcap import NotAnMcap, recover
        try:
            counts = recover(opts.recover)
        except (FileNotFoundError, NotADirectoryError, NotAnMcap) as exc:
            print(f"railvib_record: {exc}", file=sys.stderr)
            return 2
        kept = ", ".join(f"{t} {n}" for t, n in counts.items())
        print(f"railvib_record: recovered {opts.recover}/ ({kept})", flush=True)
        return 0
    unknown = [t for t in opts.topics if _type_key(t) is None]
    if unknown:
        p.error(f"unknown topic(s) {unknown}: known are {sorted(_TYPES)} and any "
                "<node>/counters")
    if opts.pass_bys and "geophones/levels" not in opts.topics:
        p.error("--pass-bys needs the topic geophones/levels")
    out = opts.output or datetime.now().strftime("railvib_%Y%m%d_%H%M%S")

    from railvib_ros.nodes._ros import QOS, rclpy
    from railvib_ros.nodes._run import init_or_exit, set_domain_id
    from railvib_ros.nodes.echo import message_class
    from railvib_ros.io.mcap import Rosbag2McapWriter

    set_domain_id(p, opts.domain_id)
    from railvib_ros.config import ConfigError
    from railvib_ros.nodes._ros import GraphIntegrity
    try:
        gi = GraphIntegrity.from_env()
    except ConfigError as exc:
        print(f"railvib_record: {exc}", file=sys.stderr)
        return 2
    from rclpy.serialization import deserialize_message

    stop = []
    init_or_exit("railvib_record", ros_args)
    signal.signal(signal.SIGINT, lambda *a: stop.append(1))
    signal.signal(signal.SIGTERM, lambda *a: stop.append(1))
    try:
        writer = Rosbag2McapWriter(out)
    except OSError as exc:      # exists, not writable, no such parent, /proc
        print(f"railvib_record: -o {out}: cannot create the recording: "
              f"{exc.strerror or exc}", file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    node = rclpy.create_node("railvib_record")
    levels_seen = []
    t_done = [None]
    for topic in opts.topics:
        key = _type_key(topic)
        type_name = _topic_type(key)
        qos = QOS.get(key, QOS["sleeper_forces"])
        name = node.resolve_topic_name("/diagnostics" if key == "/diagnostics" else topic)
        cls = message_class(type_name)
        checked = bool(gi.key) and GraphIntegrity.covers(cls)
        writer.add_topic(name, type_name, _qos_yaml(qos),
                         integrity="verified" if checked else "unchecked")

        def on_msg(data, info, name=name, key=key, cls=cls, checked=checked):
            now = time.time_ns()
            verified = gi.check(deserialize_message(data, cls), name) if checked else None
            # publish time: the publisher's source timestamp (0 if the middleware gave none)
            writer.write(name, data, now, info.get("source_timestamp") or now,
                         verified=verified)
            if key == "geophones/levels":
                levels_seen.append(now)
                if opts.pass_bys and len(levels_seen) >= opts.pass_bys and t_done[0] is None:
                    t_done[0] = time.monotonic()

        node.create_subscription(cls, name, on_msg, qos, raw=True)
    live = {"info": [], "raw": []}
    if opts.mseed:
        from railvib_ros.msg import SensorInfo, SensorRaw
        node.create_subscription(SensorInfo, "sensors/info", live["info"].append,
                                 QOS["sensors/info"])
        node.create_subscription(SensorRaw, "sensors/raw", live["raw"].append,
                                 QOS["sensors/raw"])
    writer.integrity = gi.fingerprint
    print(f"railvib_record: {gi.describe()}", flush=True)
    print(f"railvib_record: recording {len(opts.topics)} topic(s) to {out}/", flush=True)
    from rclpy.executors import SingleThreadedExecutor
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    t0 = time.monotonic()
    try:
        while not stop:
            ex.spin_once(timeout_sec=0.05)
            writer.tick(time.time_ns())        # no chunk stays open more than 1 s
            if opts.duration and time.monotonic() - t0 > opts.duration:
                break
            if t_done[0] is not None and time.monotonic() - t_done[0] > _GRACE:
                break
    finally:
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
        writer.close()
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    counts = ", ".join(f"{t} {n}" for t, n in writer.message_counts.items())
    print(f"railvib_record: wrote {out}/ ({counts})", flush=True)
    if writer.unverified_counts:
        bad = ", ".join(f"{t} {n}" for t, n in writer.unverified_counts.items())
        print(f"railvib_record: messages that do not verify with the graph's key ({bad}) "
              "are stored apart, in channels marked railvib_integrity: unverified",
              file=sys.stderr, flush=True)
    if opts.mseed:
        if not (live["info"] and live["raw"]):
            print(f"railvib_record: --mseed: no sensors/info or sensors/raw received "
                  f"({len(live['info'])} info, {len(live['raw'])} raw): nothing written",
                  file=sys.stderr)
            return 1
        from railvib_ros.io import seismo
        paths = seismo.write_live(opts.mseed, live["info"], live["raw"])
        print(f"railvib_record: wrote {' and '.join(map(str, paths))} "
              f"({len(live['raw'])} blocks)", flush=True)
    return 0


def _type_key(topic):
    """Return the key of ``topic`` in :data:`_TYPES` (or ``counters``), None if unknown.

    A relative topic of the graph may be given with a namespace (``/site_a/pass_by``);
    ``/diagnostics`` is absolute; ``<node>/counters`` is any node's counters.
    """
    if topic.strip() in ("/diagnostics", "diagnostics"):
        return "/diagnostics"
    t = topic.strip("/")
    if t.endswith("counters") and (t == "counters" or t.endswith("/counters")):
        return "counters"
    parts = t.split("/")
    for i in range(len(parts)):
        key = "/".join(parts[i:])
        if key in _TYPES and key != "/diagnostics":
            return key
    return None


def _topic_type(key):
    return _COUNTERS_TYPE if key == "counters" else _TYPES[key]


if __name__ == "__main__":
    sys.exit(main())
