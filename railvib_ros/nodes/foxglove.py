"""railvib_foxglove: serve the graph's topics live to Foxglove (``foxglove.websocket.v1``).

Usage::

    railvib_foxglove [--port 8765] [--host 127.0.0.1] [--ros-args ...]

With the PyPI ROS wheels there is no rviz, rqt or ``ros2 topic echo``; this bridge lets
the Foxglove app (or any ``foxglove.websocket.v1`` or ``foxglove.sdk.v1`` client) watch a
running graph. It uses the ``foxglove-sdk`` WebSocket server:

* every topic of the graph is advertised as a channel with its ``ros2msg`` schema (the
  ``.msg`` text with every type it uses, concatenated as rosbag2/MCAP store it:
  :func:`railvib_ros.io.mcap.message_definition`) and message encoding ``cdr``, so the app
  decodes our custom messages natively; topics are rediscovered every second (a topic
  whose definition is not found is reported once and skipped);
* the ROS subscription of a topic exists only while at least one client is subscribed to
  its channel (created on the first client subscription, destroyed on the last
  unsubscription): nobody watching costs nothing, not even the DDS traffic; and a new
  subscription to a transient-local topic (``pass_by``, ``octave_bands``, ``metrics``)
  delivers its latest results at once;
* messages are forwarded as the raw CDR bytes (``raw=True``: nothing is deserialised or
  re-serialised), stamped with the receive time.

The protocol is served under both its names. foxglove-sdk's server (every release up to
0.30) accepts only clients offering the subprotocol ``foxglove.sdk.v1`` (Foxglove: the
Foxglove WebSocket protocol under a new name) and has no option for the old one, so it
listens on a free loopback port behind a :class:`railvib_ros.io.wsalias.SubprotocolAlias`
on the public address: that front relays every byte and only renames
``foxglove.websocket.v1`` in the opening handshake (and back in the answer), so a client
offering only ``foxglove.websocket.v1`` is served too.

The bridge is a separate process: a slow client never blocks a node of the graph (the
SDK drops the oldest queued message of a client whose buffer is full). ``railvib_launch
--foxglove [PORT]`` starts it with the graph. The server binds to 127.0.0.1 by default
(``--host 0.0.0.0`` exposes the graph's data to the network: see docs/security.md).
"""

import signal
import sys
import threading
import time

from railvib_ros.cli._args import ArgumentParser, split_ros_args

_DISCOVERY_PERIOD = 1.0   # s between topic discoveries (a timer)
_SERVICE_PERIOD = 0.1     # s between applications of the clients' subscription requests
_SPIN = 0.25              # s per executor slice (only to check the stop flag)


class Bridge:
    """The channels of the graph's topics and their on-demand ROS subscriptions.

    Subscription requests arrive on the WebSocket server's thread
    (:meth:`on_subscribe`, :meth:`on_unsubscribe`); they are queued and applied by a timer
    of the node (:meth:`service`, every 0.1 s): only the rclpy thread touches the node.
    (rclpy's EventsExecutor, which costs least per message, supports no guard conditions.)

    Parameters
    ----------
    node : rclpy.node.Node
    log : callable(str)
    """

    def __init__(self, node, log=print):
        """Hold no channel yet; call :meth:`discover` and :meth:`service` periodically."""
        self.node = node
        self.log = log
        self.channels = {}        # topic → (foxglove Channel, type name)
        self.by_id = {}           # channel id → topic
        self.subs = {}            # topic → rclpy Subscription
        self.clients = {}         # topic → set of client ids subscribed
        self.skipped = set()
        self.forwarded = {}       # topic → messages forwarded
        self._lock = threading.Lock()
        self._requests = []       # (channel id, +1/-1, client id)
        self._timers = (node.create_timer(_SERVICE_PERIOD, self.service),
                        node.create_timer(_DISCOVERY_PERIOD, self.discover))

    # ---- the WebSocket server's thread
    def on_subscribe(self, client, channel):
        """Count a client on a channel: it subscribed (server thread)."""
        self._queue(channel.id, +1, client.id)

    def on_unsubscribe(self, client, channel):
        """Count a client off a channel: it unsubscribed or disconnected (server thread)."""
        self._queue(channel.id, -1, client.id)

    def _queue(self, channel_id, delta, client_id):
        with self._lock:
            self._requests.append((channel_id, delta, client_id))

    # ---- the rclpy thread
    def discover(self):
        """Advertise a channel for every new topic of the graph."""
        from foxglove import Channel, Schema

        from railvib_ros.io.mcap import message_definition
        for topic, types in self.node.get_topic_names_and_types():
            if topic in self.channels or topic in self.skipped or not types:
                continue
            type_name = types[0]
            try:
                text = message_definition(type_name)
            except (FileNotFoundError, ValueError) as exc:
                self.skipped.add(topic)
                self.log(f"not advertising {topic} ({type_name}): {exc}")
                continue
            ch = Channel(topic, message_encoding="cdr",
                         schema=Schema(name=type_name, encoding="ros2msg",
                                       data=text.encode()))
            self.channels[topic] = (ch, type_name)
            self.by_id[ch.id()] = topic
            self.clients[topic] = set()
            self.forwarded[topic] = 0

    def service(self):
        """Apply the queued subscription requests (create/destroy ROS subscriptions)."""
        with self._lock:
            requests, self._requests = self._requests, []
        for channel_id, delta, client_id in requests:
            topic = self.by_id.get(channel_id)
            if topic is None:
                continue
            watchers = self.clients[topic]
            if delta > 0:
                watchers.add(client_id)
            else:
                watchers.discard(client_id)
            if watchers and topic not in self.subs:
                self._subscribe(topic)
            elif not watchers and topic in self.subs:
                self.node.destroy_subscription(self.subs.pop(topic))

    def _subscribe(self, topic):
        from railvib_ros.nodes.echo import _qos_for, message_class
        ch, type_name = self.channels[topic]
        try:
            cls = message_class(type_name)
        except (ImportError, AttributeError, ValueError) as exc:
            self.log(f"cannot subscribe to {topic} ({type_name}): {exc}")
            return

        def forward(data, ch=ch, topic=topic):
            ch.log(bytes(data), log_time=time.time_ns())
            self.forwarded[topic] += 1

        self.subs[topic] = self.node.create_subscription(cls, topic, forward,
                                                         _qos_for(self.node, topic), raw=True)

    def close(self):
        """Destroy the subscriptions and close (unadvertise) the channels."""
        for sub in self.subs.values():
            self.node.destroy_subscription(sub)
        self.subs.clear()
        for ch, _ in self.channels.values():
            ch.close()


def main(argv=None):
    """Console script ``railvib_foxglove``; returns the exit status."""
    argv = sys.argv[1:] if argv is None else list(argv)
    own, ros_args = split_ros_args(argv)
    p = ArgumentParser(
        prog="railvib_foxglove",
        description="Serve the graph's topics to Foxglove (WebSocket, subprotocol "
                    "foxglove.websocket.v1 or foxglove.sdk.v1, ros2msg schemas, CDR messages).")
    p.add_argument("--port", type=int, default=8765, help="TCP port (default 8765)")
    p.add_argument("--host", default="127.0.0.1",
                   help="address to bind (default 127.0.0.1: this machine only)")
    opts = p.parse_args(own)
    if not 0 <= opts.port <= 65535:
        p.error(f"--port {opts.port}: must be in [0, 65535]")
    try:
        import foxglove
        from foxglove.websocket import ServerListener
    except ImportError as exc:
        print(f"railvib_foxglove: foxglove-sdk is not installed ({exc}): "
              "pip install 'railvib_ros[ros]'", file=sys.stderr)
        return 1
    from railvib_ros.nodes._ros import rclpy
    from railvib_ros.nodes._run import _Executor, init_or_exit

    stop = []
    init_or_exit("railvib_foxglove", ros_args)
    signal.signal(signal.SIGINT, lambda *a: stop.append(1))
    signal.signal(signal.SIGTERM, lambda *a: stop.append(1))
    node = rclpy.create_node("railvib_foxglove")
    bridge = Bridge(node, log=lambda s: print(f"railvib_foxglove: {s}", flush=True))

    class _Listener(ServerListener):
        def on_subscribe(self, client, channel):
            bridge.on_subscribe(client, channel)

        def on_unsubscribe(self, client, channel):
            bridge.on_unsubscribe(client, channel)

    from railvib_ros.io.wsalias import FOXGLOVE_ALIASES, SubprotocolAlias
    server = front = None
    try:
        # the SDK's server on a free loopback port, behind the front on the public address
        server = foxglove.start_server(name="railvib_ros", host="127.0.0.1", port=0,
                                       server_listener=_Listener(),
                                       supported_encodings=["cdr"])
        front = SubprotocolAlias(server.port, host=opts.host, port=opts.port).start()
    except Exception as exc:  # noqa: BLE001 - the SDK raises its own error types
        print(f"railvib_foxglove: cannot serve on {opts.host}:{opts.port}: {exc}",
              file=sys.stderr)
        if server is not None:
            server.stop()
        node.destroy_node()
        rclpy.try_shutdown()
        return 1
    names = sorted({*FOXGLOVE_ALIASES, *FOXGLOVE_ALIASES.values()})
    print(f"railvib_foxglove: serving ws://{opts.host}:{front.port} "
          f"(subprotocol {' or '.join(names)})", flush=True)
    ex = _Executor()
    ex.add_node(node)
    bridge.discover()
    try:
        while not stop:
            ex.spin_once(timeout_sec=_SPIN)
    finally:
        counts = ", ".join(f"{t} {n}" for t, n in bridge.forwarded.items() if n)
        bridge.close()
        front.stop()
        server.stop()
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    print(f"railvib_foxglove: stopped; forwarded {counts or 'nothing'}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
