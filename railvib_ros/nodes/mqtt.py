"""railvib_mqtt: every station's device records (intervals, transients, alarms, SOH) over MQTT.

Usage::

    railvib_mqtt --broker HOST:PORT [--connect-timeout S] [--queue N] [--transients-dir DIR]
                 [--domain-id D] --ros-args --params-file SITE.yaml

A ROS node (``railvib_mqtt``) subscribing to ``monitor/interval``, ``monitor/transient``,
``monitor/alarm`` and ``monitor/soh`` (transient local: every station's recorder publishes
its device records there, the records ``railvib_site`` writes to intervals.csv, soh.csv and
transients/; a bridge joining late still gets the last 100 of each) and out as JSON
(docs/mqtt.md) through a :class:`railvib_ros.io.mqtt.MqttBridge`: topics
``railvib/<network>/<station>/{interval,transient,alarm,soh}``, QoS 1, SOH retained, a
last will (retained ``online: false`` SOH) per station. ``--transients-dir``: each
transient is also written there as miniSEED and its JSON links to it (``file://``).
``railvib_launch --mqtt HOST:PORT`` starts it beside the graph (not a vital node).

At start the broker must accept a TCP connection within ``--connect-timeout`` s (tried
every 0.5 s; default 10): otherwise one line and exit status 2. Later outages are
bridged: Paho reconnects (every 2 s at most) and re-sends the queue (``--queue``
messages per station at most; beyond, records are dropped and counted). Malformed records
are logged, counted and dropped. Exit status: 0 on SIGINT/SIGTERM, 2 on a bad option or
an unreachable broker.
"""

import math
import signal
import sys
import time

from railvib_ros.cli._args import ArgumentParser, split_ros_args

_SPIN = 0.05


class Feeder:
    """monitor/* (the recorders' device records) → the MQTT bridge."""

    def __init__(self, node, bridge, counters, transients_dir=None):
        from railvib_ros.msg import MonitorAlarm, MonitorInterval, MonitorSoh, MonitorTransient
        from railvib_ros.nodes._ros import QOS
        self.node, self.bridge, self.counters = node, bridge, counters
        self.dir = transients_dir
        self.log = node.get_logger()
        self.seen = set()
        for t, cls in (("monitor/interval", MonitorInterval),
                       ("monitor/transient", MonitorTransient), ("monitor/soh", MonitorSoh),
                       ("monitor/alarm", MonitorAlarm)):
            node.create_subscription(cls, t, self.on_record, QOS[t])

    def on_record(self, msg):
        """Publish one record; a malformed one is logged, counted and dropped."""
        from railvib_ros.monitoring import device as m
        from railvib_ros.nodes._monitor_msgs import check_message, from_message
        why = check_message(msg)
        if why is not None:
            self.counters.inc("dropped_malformed")
            self.log.warning(f"{type(msg).__name__} of {msg.station!r} dropped: {why}",
                             throttle_duration_sec=1.0)
            return
        rec = from_message(msg)
        # a transient-local record delivered again (a rematch) is published once
        key = (type(rec).__name__, rec.station,
               getattr(rec, "index", getattr(rec, "number", getattr(rec, "sample", 0))))
        if key in self.seen:
            return
        self.seen.add(key)
        if self.dir is not None and isinstance(rec, m.TransientRecord):
            from railvib_ros.io import device
            path = self.dir / device.transient_file(self.bridge.network, rec)
            device.transient_stream(rec, self.bridge.network, self.bridge.start_time).write(
                str(path), format="MSEED", encoding="STEIM2", reclen=512)
        self.counters.inc("records")
        self.bridge.publish([rec])


def main(argv=None):
    """Console script ``railvib_mqtt``; returns the exit status."""
    argv = sys.argv[1:] if argv is None else list(argv)
    own, ros_args = split_ros_args(argv)
    from railvib_ros.io import mqtt
    p = ArgumentParser(prog="railvib_mqtt",
                       description="Publish every station's device records (intervals, "
                                   "transients, alarms, SOH) as JSON to an MQTT broker.")
    p.add_argument("--broker", required=True, help="HOST:PORT of the MQTT broker")
    p.add_argument("--connect-timeout", type=float, default=10.0,
                   help="s the broker may take to accept a connection at start (default 10)")
    p.add_argument("--queue", type=int, default=mqtt.QUEUE_LIMIT,
                   help="messages queued per station while the broker is away "
                        "(default %(default)d)")
    p.add_argument("--transients-dir", default=None,
                   help="also write each transient there as miniSEED (its JSON links to it)")
    p.add_argument("--client-prefix", default="railvib",
                   help="MQTT client ids are PREFIX-STATION (default railvib)")
    p.add_argument("--domain-id", type=int, default=None,
                   help="ROS_DOMAIN_ID (default: the environment's)")
    opts = p.parse_args(own)
    try:
        host, port = mqtt.parse_broker(opts.broker)
    except ValueError as exc:
        p.error(str(exc))
    if not (math.isfinite(opts.connect_timeout) and 0 <= opts.connect_timeout <= 3600):
        p.error(f"--connect-timeout {opts.connect_timeout}: must be in [0, 3600] s")
    if not 1 <= opts.queue <= 10**7:
        p.error(f"--queue {opts.queue}: must be in [1, 1e7]")
    tdir = None
    if opts.transients_dir is not None:
        from pathlib import Path
        tdir = Path(opts.transients_dir).resolve()
        if not tdir.is_dir():
            p.error(f"--transients-dir {opts.transients_dir}: not a directory")
    try:
        import paho.mqtt.client  # noqa: F401
    except ImportError:
        print("railvib_mqtt: error: needs paho-mqtt (pip install 'railvib_ros[mqtt]')",
              file=sys.stderr)
        return 2
    probe = mqtt.MqttBridge(host, port, "", "")
    try:
        probe.check_reachable(opts.connect_timeout)
    except mqtt.BrokerUnreachable as exc:
        print(f"railvib_mqtt: error: {exc}", file=sys.stderr)
        return 2
    from railvib_ros import config
    from railvib_ros.nodes._ros import CounterPublisher, Node, declare_scenario, rclpy
    from railvib_ros.nodes._run import _Executor, init_or_exit, set_domain_id
    from railvib_ros.stream import Counters
    set_domain_id(p, opts.domain_id)
    init_or_exit("railvib_mqtt", ros_args)
    stop = []
    signal.signal(signal.SIGINT, lambda *a: stop.append(1))
    signal.signal(signal.SIGTERM, lambda *a: stop.append(1))
    node = Node("railvib_mqtt")
    log = node.get_logger()
    try:
        scn = declare_scenario(node)
        if not scn.is_site:
            raise config.ConfigError("railvib_mqtt: the scenario has no traffic: it is not a "
                                     "site (e.g. --params-file config/site_demo.yaml)")
    except config.ConfigError as exc:
        print(f"railvib_mqtt: error: {exc}", file=sys.stderr)
        node.destroy_node()
        rclpy.try_shutdown()
        return 2
    counters = Counters("records", "dropped_malformed", "dropped_unverified")
    node.counters = counters
    bridge = mqtt.MqttBridge(host, port, str(scn.values["site.network"]),
                             str(scn.values["site.start_time"]),
                             client_prefix=opts.client_prefix, queue_limit=opts.queue,
                             link=(lambda r: "file://" + str(tdir / _file(scn, r)))
                             if tdir else None,
                             log=lambda s: log.warning(s))
    Feeder(node, bridge, counters, tdir)
    CounterPublisher(node, counters)
    print(f"railvib_mqtt: publishing the device records to {host}:{port} "
          f"(railvib/{bridge.network}/<station>/...)", flush=True)
    ex = _Executor()
    ex.add_node(node)
    t0 = time.monotonic()
    try:
        while not stop:
            ex.spin_once(timeout_sec=_SPIN)
    finally:
        ok = bridge.flush(5.0)
        c = dict(bridge.counters)
        bridge.close()
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    print(f"railvib_mqtt: stopped after {time.monotonic() - t0:.0f} s; {counters.summary()}; "
          f"{c['published']} messages, {c['dropped_queue_full']} dropped (queue full)"
          + ("" if ok else "; some not acknowledged by the broker"), flush=True)
    return 0


def _file(scn, rec):
    from railvib_ros.io.device import transient_file
    return transient_file(str(scn.values["site.network"]), rec)


if __name__ == "__main__":
    sys.exit(main())
