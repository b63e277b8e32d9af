"""The device records to an MQTT broker (Eclipse Paho), one connection per station.

Topics ``railvib/<network>/<station>/{interval,transient,alarm,soh}``, the JSON of
:func:`railvib_ros.io.device.record_json` (docs/mqtt.md), QoS 1; SOH retained. Each
station's connection carries its last will: a retained SOH ``{"online": false, ...}`` on
its soh topic, which the broker publishes when the connection is lost without a
DISCONNECT (a killed bridge, a cut network).

Queueing: a QoS-1 message stays in the station's Paho queue until the broker acknowledges
it (PUBACK); while the broker is away, new records join that queue and Paho re-sends the
lot after its automatic reconnection (every :data:`RECONNECT_MAX_S` s at most). The queue
holds at most ``queue_limit`` messages per station: a record beyond it is dropped and
counted (``dropped_queue_full``), never blocking the graph. Delivery is at least once (a
message whose PUBACK was lost is sent again, flagged DUP).
"""

import json
import socket
import threading
import time

__all__ = ["MqttBridge", "BrokerUnreachable", "topic", "parse_broker", "RECONNECT_MAX_S",
           "QUEUE_LIMIT"]

RECONNECT_MIN_S = 1
RECONNECT_MAX_S = 2
"""Paho's reconnection delay doubles from 1 s up to this, s."""
QUEUE_LIMIT = 10000
"""Messages queued per station (not yet acknowledged) before new ones are dropped."""
KEEPALIVE_S = 5


class BrokerUnreachable(RuntimeError):
    """The broker did not accept a connection within the start-up timeout."""


def parse_broker(text):
    """Return ``(host, port)`` of ``HOST:PORT``; ValueError naming ``--broker`` otherwise."""
    host, sep, port = str(text).rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"--broker = {text!r}: must be HOST:PORT with PORT in 1..65535")
    return host.strip("[]"), int(port)


def topic(network, station, kind):
    """Return the topic of a record kind (interval, transient, alarm, soh)."""
    return f"railvib/{network}/{station}/{kind}"


class MqttBridge:
    """Publish device records of several stations to one broker.

    Parameters
    ----------
    host, port : the broker
    network : str
        SEED network code (the topics' second level).
    start_time : str
        ``site.start_time`` (the records' UTC times).
    client_prefix : str
        Client ids are ``<client_prefix>-<station>``.
    queue_limit : int
        Messages per station queued before new ones are dropped.
    link : callable(TransientRecord) -> str or None
        The link to a transient's miniSEED (its ``mseed`` field).
    """

    def __init__(self, host, port, network, start_time, client_prefix="railvib",
                 queue_limit=QUEUE_LIMIT, link=None, log=None):
        self.host, self.port = host, int(port)
        self.network, self.start_time = network, start_time
        self.prefix, self.queue_limit = client_prefix, int(queue_limit)
        self.link = link or (lambda rec: "")
        self.log = log or (lambda text: None)
        self.clients = {}
        self.connected = {}
        self.counters = {"published": 0, "acknowledged": 0, "dropped_queue_full": 0,
                         "connects": 0, "disconnects": 0}
        self._lock = threading.Lock()

    # ------------------------------------------------------------------ connections
    def _client(self, station):
        import paho.mqtt.client as mqtt
        c = self.clients.get(station)
        if c is not None:
            return c
        c = mqtt.Client(mqtt.CallbackAPIVersion.VERSION2, client_id=f"{self.prefix}-{station}",
                        clean_session=True)
        c.max_queued_messages_set(self.queue_limit)
        c.max_inflight_messages_set(100)
        c.reconnect_delay_set(RECONNECT_MIN_S, RECONNECT_MAX_S)
        c.will_set(topic(self.network, station, "soh"), json.dumps(
            {"schema_version": 1, "network": self.network, "station": station,
             "record": "soh", "online": False}), qos=1, retain=True)
        c.on_connect = lambda cl, u, f, rc, p=None, s=station: self._on_connect(s, rc)
        c.on_disconnect = lambda cl, u, f, rc, p=None, s=station: self._on_disconnect(s, rc)
        c.on_publish = lambda cl, u, mid, rc=None, p=None: self._count("acknowledged")
        self.clients[station] = c
        self.connected[station] = threading.Event()
        c.connect_async(self.host, self.port, keepalive=KEEPALIVE_S)
        c.loop_start()
        return c

    def _count(self, key, n=1):
        with self._lock:
            self.counters[key] += n

    def _on_connect(self, station, rc):
        if not rc.is_failure:
            self._count("connects")
            self.connected[station].set()
            self.log(f"mqtt: {station} connected to {self.host}:{self.port}")

    def _on_disconnect(self, station, rc):
        self.connected[station].clear()
        self._count("disconnects")
        self.log(f"mqtt: {station} lost the broker ({rc}); reconnecting "
                 f"(every {RECONNECT_MAX_S} s at most)")

    def check_reachable(self, timeout):
        """Raise :class:`BrokerUnreachable` unless a TCP connection opens within ``timeout``.

        Tried every 0.5 s (a broker starting beside the bridge has that long to come up).
        """
        t_end = time.monotonic() + float(timeout)
        while True:
            try:
                socket.create_connection((self.host, self.port), timeout=1.0).close()
                return
            except OSError as exc:
                if time.monotonic() >= t_end:
                    raise BrokerUnreachable(
                        f"broker {self.host}:{self.port} unreachable after {timeout:g} s "
                        f"({exc.strerror or exc})") from None
                time.sleep(0.5)

    def add_station(self, station):
        """Open the connection of ``station`` (with its last will); idempotent."""
        self._client(station)

    # ------------------------------------------------------------------ records
    def publish(self, records):
        """Queue the JSON of each record on its station's connection (never blocks)."""
        from railvib_ros.monitoring import device as m
        from railvib_ros.io.device import record_json
        kinds = {m.IntervalRecord: "interval", m.TransientRecord: "transient",
                 m.AlarmRecord: "alarm", m.SohRecord: "soh"}
        for rec in records:
            kind = kinds[type(rec)]
            link = self.link(rec) if kind == "transient" else ""
            payload = json.dumps(record_json(rec, self.network, self.start_time, link),
                                 separators=(",", ":"))
            self.publish_json(rec.station, kind, payload)

    def publish_json(self, station, kind, payload):
        """Queue one payload to ``railvib/<network>/<station>/<kind>``."""
        import paho.mqtt.client as mqtt
        info = self._client(station).publish(topic(self.network, station, kind), payload,
                                             qos=1, retain=(kind == "soh"))
        if info.rc == mqtt.MQTT_ERR_QUEUE_SIZE:
            self._count("dropped_queue_full")
        else:
            self._count("published")

    def pending(self):
        """Return the messages queued and not yet acknowledged (all stations)."""
        with self._lock:
            return self.counters["published"] - self.counters["acknowledged"]

    def flush(self, timeout):
        """Wait until every queued message is acknowledged; return True if so."""
        t_end = time.monotonic() + float(timeout)
        while self.pending() > 0:
            if time.monotonic() >= t_end:
                return False
            time.sleep(0.02)
        return True

    def close(self, online=False):
        """Disconnect every station cleanly (its will is then not published).

        ``online=False`` first publishes a retained offline SOH, as the will would.
        """
        for station, c in self.clients.items():
            if not online:
                c.publish(topic(self.network, station, "soh"), json.dumps(
                    {"schema_version": 1, "network": self.network, "station": station,
                     "record": "soh", "online": False}), qos=1, retain=True)
        self.flush(2.0)
        for c in self.clients.values():
            c.disconnect()
            c.loop_stop()
