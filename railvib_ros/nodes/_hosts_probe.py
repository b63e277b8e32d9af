"""The monitor host's probe of ``railvib_hosts``: what arrives there, as JSON lines on stdout.

``python -c 'from railvib_ros.nodes._hosts_probe import main; main()' NODE ...``

A plain rclpy node (``railvib_hosts_probe``, it publishes nothing) in the monitor host's
namespace. One JSON object per line:

* ``{"clock": wall_epoch_ns}``: ``site/clock`` (wall time of site time 0);
* ``{"counters": NODE, "data": {...}, "t": wall_s}``: each ``NODE/counters`` of the nodes
  named on the command line;
* ``{"raw": STATION, "seq": n, "first": sample, "n": samples, "valid": samples,
  "lat": s, "t": wall_s}``: each ``sensors/raw`` block, ``lat`` = its receipt here minus
  its publisher's source timestamp (one machine, one clock: the transit station → monitor);
* ``{"health": text, "level": n, "t": wall_s}``: the analyser's ``analyser: health``
  status on ``/diagnostics`` whenever its text changes.
"""

import json
import os
import signal
import sys
import time


def _out(obj):
    sys.stdout.write(json.dumps(obj, separators=(",", ":")) + "\n")
    sys.stdout.flush()


def main(argv=None):
    """Run the probe until SIGINT/SIGTERM; then leave with status 0."""
    argv = sys.argv[1:] if argv is None else argv
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import TimeReference
    from std_msgs.msg import String
    from railvib_ros.msg import SensorRaw
    from railvib_ros.nodes._ros import QOS
    from railvib_ros.nodes._site import read_site_clock
    stop = []
    signal.signal(signal.SIGINT, lambda s, f: stop.append(s))
    signal.signal(signal.SIGTERM, lambda s, f: stop.append(s))
    rclpy.init(args=["railvib_hosts_probe"], signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("railvib_hosts_probe")
    last_health = [None]

    def on_raw(msg, info):
        lat = (info["received_timestamp"] - info["source_timestamp"]) / 1e9
        _out({"raw": msg.channel_ids[0].split(".")[1] if msg.channel_ids else "",
              "seq": int(msg.sequence), "first": int(msg.first_sample),
              "n": int(msg.n_samples), "valid": int(sum(msg.valid)) // max(
                  1, len(msg.channel_ids)), "lat": lat, "t": time.time()})

    def on_diag(msg):
        for s in msg.status:
            if s.name == "analyser: health" and s.message != last_health[0]:
                last_health[0] = s.message
                _out({"health": s.message, "level": int.from_bytes(s.level, "little")
                      if isinstance(s.level, bytes) else int(s.level), "t": time.time()})

    node.create_subscription(SensorRaw, "sensors/raw", on_raw, QOS["sensors/raw"])
    node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, QOS["/diagnostics"])
    node.create_subscription(TimeReference, "site/clock",
                             lambda m: _out({"clock": read_site_clock(m)[1]}),
                             QOS["site/clock"])
    for name in argv:
        node.create_subscription(
            String, f"{name}/counters",
            lambda m, name=name: _out({"counters": name, "data": json.loads(m.data),
                                       "t": time.time()}), QOS["counters"])
    _out({"ready": time.time()})
    try:
        while not stop and rclpy.ok():
            rclpy.spin_once(node, timeout_sec=0.1)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    # the launcher repeats SIGINT until we are gone: the interpreter's finalisation (which
    # resets the handlers to the default) must not die of it
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    sys.stdout.flush()
    os._exit(0)


if __name__ == "__main__":
    sys.exit(main())
