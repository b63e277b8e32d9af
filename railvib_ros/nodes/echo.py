"""railvib_echo: print a one-line summary of each message on a topic.

Usage::

    railvib_echo TOPIC [--count N] [--timeout S] [--type pkg/msg/Name] [--ros-args ...]

``ros2 topic echo`` is not available with the PyPI wheels; this is the small equivalent
for the railvib topics. The message type is discovered from the graph (or given with
``--type``), and the QoS follows the publishers (transient local when they offer it, so
``railvib_echo pass_by`` shows the announcements already made). Relative names resolve in
the namespace given by ``--ros-args -r __ns:=/site_a``.

Each line: type, header stamp, the sizes of array fields and, for band levels, the levels
by band; ``--full`` prints every field.
"""

import importlib
import sys
import time

import numpy as np

from railvib_ros.cli._args import ArgumentParser, split_ros_args

_SCALAR_TYPES = (bool, int, float, str)


def message_class(type_name):
    """Import a message class from ``pkg/msg/Name`` (or ``pkg/Name``)."""
    parts = type_name.split("/")
    if len(parts) == 2:
        parts = [parts[0], "msg", parts[1]]
    if len(parts) != 3:
        raise ValueError(f"message type {type_name!r}: expected pkg/msg/Name")
    module = importlib.import_module(f"{parts[0]}.{parts[1]}")
    return getattr(module, parts[2])


def _stamp(msg):
    header = getattr(msg, "header", None)
    if header is None:
        return ""
    t = header.stamp.sec + header.stamp.nanosec * 1e-9
    return f"stamp {t:.6f}"


def summarise(msg, full=False):
    """Return a one-line (or, with ``full``, a complete) text summary of a message."""
    name = type(msg).__name__
    parts = [name]
    st = _stamp(msg)
    if st:
        parts.append(st)
    for field in msg.get_fields_and_field_types():
        if field == "header":
            continue
        val = getattr(msg, field)
        if isinstance(val, _SCALAR_TYPES):
            if isinstance(val, str) and len(val) > 60 and not full:
                val = val[:57] + "..."
            if field == "data" and name == "String":
                parts.append(str(val))
            else:
                parts.append(f"{field}={val}")
        elif hasattr(val, "__len__") and not isinstance(val, str):
            n = len(val)
            if full or (field in ("receiver_names",) and n <= 8):
                parts.append(f"{field}={list(val)}")
            else:
                parts.append(f"{field}[{n}]")
        elif hasattr(val, "sec") and hasattr(val, "nanosec"):
            parts.append(f"{field}={val.sec + val.nanosec * 1e-9:.6f}")
    line = " ".join(parts)
    if name == "OctaveBands":
        f = np.asarray(msg.frequencies)
        lv = np.asarray(msg.levels)
        bands = " ".join(f"{fi:g}:{li:.1f}" for fi, li in zip(f, lv))
        line = (f"OctaveBands {st} pass_by={msg.pass_by_id} receiver={msg.receiver} "
                f"excitation={msg.excitation} complete={msg.complete} "
                f"running={msg.running} levels dB re {msg.reference_velocity:g} m/s by band "
                f"Hz: {bands}")
    return line


def _qos_for(node, topic):
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    infos = node.get_publishers_info_by_topic(topic)
    transient = bool(infos) and all(
        i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos)
    reliable = bool(infos) and all(
        i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in infos)
    return QoSProfile(
        depth=1000,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if transient
                    else DurabilityPolicy.VOLATILE))


def main(argv=None):
    """Console script ``railvib_echo``; returns the exit status."""
    argv = sys.argv[1:] if argv is None else argv
    own, ros_args = split_ros_args(list(argv))
    p = ArgumentParser(prog="railvib_echo",
                       description="Print a summary of each message on a topic.")
    p.add_argument("topic", help="topic name (relative names use the node namespace)")
    p.add_argument("--count", type=int, default=0, help="exit after N messages (0 = never)")
    p.add_argument("--timeout", type=float, default=0.0,
                   help="exit after S seconds of wall time (0 = never)")
    p.add_argument("--type", default=None, help="message type, e.g. railvib_ros/msg/PassBy")
    p.add_argument("--full", action="store_true", help="print every field")
    p.add_argument("--domain-id", type=int, default=None,
                   help="ROS_DOMAIN_ID to listen on (default: the environment's), as "
                        "railvib_launch --domain-id")
    opts = p.parse_args(own)

    from railvib_ros.nodes._ros import rclpy
    from railvib_ros.nodes._run import init_or_exit, set_domain_id
    import signal
    set_domain_id(p, opts.domain_id)
    stop = []
    init_or_exit("railvib_echo", ros_args)
    signal.signal(signal.SIGINT, lambda *a: stop.append(1))
    signal.signal(signal.SIGTERM, lambda *a: stop.append(1))
    node = rclpy.create_node("railvib_echo")
    topic = node.resolve_topic_name(opts.topic)
    t0 = time.monotonic()
    code = 0
    n = [0]
    try:
        type_name = opts.type
        while type_name is None and not stop:
            found = dict(node.get_topic_names_and_types())
            if topic in found:
                type_name = found[topic][0]
                break
            if opts.timeout and time.monotonic() - t0 > opts.timeout:
                print(f"railvib_echo: no publisher of {topic} within {opts.timeout:g} s",
                      file=sys.stderr)
                return 1
            time.sleep(0.1)
        if type_name is None:
            return 0
        cls = message_class(type_name)

        def on_msg(msg):
            n[0] += 1
            print(summarise(msg, opts.full), flush=True)

        node.create_subscription(cls, topic, on_msg, _qos_for(node, topic))
        from rclpy.executors import SingleThreadedExecutor
        ex = SingleThreadedExecutor()
        ex.add_node(node)
        while not stop and not (opts.count and n[0] >= opts.count):
            if opts.timeout and time.monotonic() - t0 > opts.timeout:
                break
            ex.spin_once(timeout_sec=0.1)
        ex.shutdown()
    except (ValueError, ImportError, AttributeError) as exc:
        print(f"railvib_echo: {exc}", file=sys.stderr)
        code = 1
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    return code


if __name__ == "__main__":
    sys.exit(main())
