"""The rclpy side shared by the nodes: import guard, QoS, parameters, integrity, packing.

A node's parameters are declared from the one schema, :data:`railvib_ros.config.PARAMETERS`,
and validated into a :class:`~railvib_ros.config.Scenario` before the node creates any
publisher. The process around a node (init, signals, executor, teardown) is
:mod:`railvib_ros.nodes._run`; the gates that decide when a stream starts and when a block
is due are :mod:`railvib_ros.nodes._gate`.
"""

import array
import json
import time

try:
    import rclpy
    from rclpy.node import Node as _RclpyNode
    from rclpy.parameter import Parameter
    from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile,
                           ReliabilityPolicy)
    from rcl_interfaces.msg import ParameterDescriptor, ParameterType
    from std_msgs.msg import String
except ImportError as exc:  # pragma: no cover - depends on the installation
    raise ImportError(
        "railvib_ros nodes need ROS 2 (rclpy); install ROS support with "
        "pip install 'railvib_ros[ros]' or source a ROS 2 Jazzy installation "
        f"({exc})") from exc

import numpy as np

from railvib_ros import config, stream
from railvib_ros.stream import from_stamp, integrity, to_stamp

__all__ = [
    "rclpy", "Node", "QOS", "declare_scenario", "watch_parameters", "fill", "read", "stamp",
    "stamp_to_float", "stamp_from_ns", "CounterPublisher", "pass_by_info",
    "block_intake", "stream_limits", "PublisherWatch", "diagnostic_status", "GraphIntegrity",
]


def _qos(depth, reliable=True, transient_local=False):
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if transient_local
                    else DurabilityPolicy.VOLATILE))


#: QoS of each topic (docs/architecture.md). Data streams: reliable, depth 1000 (the
#: default depth 10 loses blocks on this kind of machine); announcements and results:
#: transient local, so a late joiner gets them.
QOS = {
    "pass_by": _qos(10, transient_local=True),
    "sleeper_forces": _qos(1000),
    "geophones/velocity": _qos(1000),
    "geophones/analysis": _qos(1000),
    "octave_bands": _qos(100, transient_local=True),
    "metrics": _qos(100, transient_local=True),
    "geophones/levels": _qos(10),
    "clock": _qos(1, reliable=False),
    "counters": _qos(1, transient_local=True),
    "assessment": _qos(100, transient_local=True),
    "/diagnostics": _qos(10),
    "events": _qos(1000, transient_local=True),
    "sensors/raw": _qos(1000),
    "sensors/velocity": _qos(1000),
    # one writer per station: a reader of depth 1 would keep only the latest station's
    "sensors/info": _qos(100, transient_local=True),
    "sensors/faults": _qos(100, transient_local=True),
    "site/clock": _qos(1, transient_local=True),
    "das/strain_rate": _qos(1000),
    "das/waterfall": _qos(2),
    # device records (railvib_ros.monitoring.device), one writer per station
    "monitor/interval": _qos(100, transient_local=True),
    "monitor/transient": _qos(100, transient_local=True),
    "monitor/soh": _qos(100, transient_local=True),
    "monitor/alarm": _qos(1000, transient_local=True),     # a level on |v| changes in bursts
    # a self-test on demand (std_msgs/String: a station code, '' = every station)
    "monitor/self_test": _qos(10),
}

#: the KeyValue of a /diagnostics status that carries its tag (diagnostic_msgs has no field)
DIAGNOSTICS_MAC_KEY = "railvib_mac"
#: names of the statuses the graph's nodes publish on /diagnostics
GRAPH_STATUS_PREFIXES = ("analyser:", "instruments:", "vehicle_track:", "ground_propagation:")


def _type_name(cls):
    """``pkg/msg/Name`` of a generated message class."""
    return f"{cls.__module__.split('.')[0]}/msg/{cls.__name__}"


def _has_mac(cls):
    return "mac" in getattr(cls, "_fields_and_field_types", ())


def _is_diagnostics(cls):
    return _type_name(cls) == "diagnostic_msgs/msg/DiagnosticArray"


class GraphIntegrity:
    """Tags and checks the graph's messages with the launch's key (docs/security.md).

    The graph's own messages carry the tag in their last field, ``string mac``: the hex
    HMAC-SHA256 (:func:`railvib_ros.stream.integrity.mac`) over the fully qualified topic,
    the type and the canonical bytes of every other field
    (:func:`railvib_ros.stream.integrity.canonical`; CDR would do but for its padding,
    which the middleware leaves uninitialized). On
    ``/diagnostics`` (``diagnostic_msgs/DiagnosticArray``, no such field) each status
    carries it as its last KeyValue, :data:`DIAGNOSTICS_MAC_KEY`, value
    ``<fingerprint>:<hex>``, over the status without that KeyValue and the array's stamp.
    Other types (``geophones/levels``, ``/clock``, ``~/counters``) carry none.

    ``key`` None (no :data:`railvib_ros.stream.integrity.KEY_ENV`): nothing is tagged and
    :meth:`check` returns None (unchecked).
    """

    def __init__(self, key):
        """Use ``key`` (bytes) or none."""
        self.key = key
        self.fingerprint = integrity.fingerprint(key) if key else ""
        self.rejected = {}          # topic -> messages that did not verify

    @classmethod
    def from_env(cls, environ=None):
        """Return the integrity of the key named in the environment (IntegrityError if bad)."""
        try:
            return cls(integrity.key_from_env(environ))
        except integrity.IntegrityError as exc:
            raise config.ConfigError(str(exc)) from None

    def describe(self):
        """One line for the start-up log: on (with the key's fingerprint) or off."""
        if self.key:
            return (f"graph integrity on (key {self.fingerprint}): every message of the "
                    "graph is tagged and checked, untagged or forged ones are dropped")
        return (f"graph integrity off: no key ({integrity.KEY_ENV} unset, a node started "
                "alone): messages are neither tagged nor checked")

    @staticmethod
    def covers(cls):
        """Return True if messages of type ``cls`` carry a tag."""
        return _has_mac(cls) or _is_diagnostics(cls)

    def _payload(self, msg):
        return integrity.canonical(msg)

    def sign(self, msg, topic):
        """Tag ``msg`` for the fully qualified ``topic`` (in place); return it."""
        if not self.key:
            return msg
        cls = type(msg)
        if _has_mac(cls):
            msg.mac = integrity.mac(self.key, topic, _type_name(cls), self._payload(msg))
        elif _is_diagnostics(cls):
            for st in msg.status:
                st.values = [kv for kv in st.values if kv.key != DIAGNOSTICS_MAC_KEY]
                tag = self._status_mac(st, msg.header.stamp, topic)
                from diagnostic_msgs.msg import KeyValue
                st.values.append(KeyValue(key=DIAGNOSTICS_MAC_KEY,
                                          value=f"{self.fingerprint}:{tag}"))
        return msg

    def _status_mac(self, st, stamp, topic):
        t = f"{int(stamp.sec)}.{int(stamp.nanosec):09d}".encode()
        return integrity.mac(self.key, topic, "diagnostic_msgs/msg/DiagnosticStatus",
                             t + b"\x00" + self._payload(st))

    def check_status(self, st, stamp, topic):
        """Return True/False: does status ``st`` of an array stamped ``stamp`` verify.

        None: it carries the tag of another key (another installation's status).
        """
        tags = [kv.value for kv in st.values if kv.key == DIAGNOSTICS_MAC_KEY]
        if not tags:
            return False
        fp, _, tag = tags[-1].partition(":")
        if fp != self.fingerprint:
            return None
        values = list(st.values)
        st.values = [kv for kv in values if kv.key != DIAGNOSTICS_MAC_KEY]
        try:
            return integrity.verify(self.key, topic, "diagnostic_msgs/msg/DiagnosticStatus",
                                    f"{int(stamp.sec)}.{int(stamp.nanosec):09d}".encode()
                                    + b"\x00" + self._payload(st), tag)
        finally:
            st.values = values

    def check(self, msg, topic):
        """Return True if ``msg`` received on ``topic`` verifies, False if not, None unchecked.

        None: no key, or a type without a tag. A DiagnosticArray fails when a status tagged
        with this key does not verify, or a status named as the graph's nodes name theirs
        (:data:`GRAPH_STATUS_PREFIXES`) has no tag; statuses of other nodes of the domain
        (untagged, or tagged with another installation's key) do not count against it.
        """
        if not self.key:
            return None
        cls = type(msg)
        if _has_mac(cls):
            return integrity.verify(self.key, topic, _type_name(cls), self._payload(msg),
                                    msg.mac)
        if _is_diagnostics(cls):
            for st in msg.status:
                ok = self.check_status(st, msg.header.stamp, topic)
                if ok is False and (st.name.startswith(GRAPH_STATUS_PREFIXES) or any(
                        kv.key == DIAGNOSTICS_MAC_KEY for kv in st.values)):
                    return False
            return True
        return None

    def reject(self, topic):
        """Count a message on ``topic`` that did not verify; return the count so far."""
        self.rejected[topic] = self.rejected.get(topic, 0) + 1
        return self.rejected[topic]


class _TaggingPublisher:
    """A publisher that tags each message before it goes out (the rest is the publisher's)."""

    def __init__(self, pub, graph_integrity):
        self._pub = pub
        self._integrity = graph_integrity

    def publish(self, msg):
        """Tag ``msg`` and publish it."""
        self._pub.publish(self._integrity.sign(msg, self._pub.topic_name))

    def __getattr__(self, name):
        return getattr(self._pub, name)


class Node(_RclpyNode):
    """An rclpy node of the graph: tags what it publishes, checks what it receives.

    With the launch's key (:class:`GraphIntegrity`, from the environment) every publisher
    of a tagged type tags each message, and every subscription of one drops a message that
    does not verify before the callback sees it: counted ``dropped_unverified`` on the
    node's ``counters`` (if it has them) and logged (throttled). Without a key it is a
    plain rclpy node, and says so once.
    """

    def __init__(self, *args, **kwargs):
        """As rclpy's Node; then loads the key (ConfigError for a bad key file)."""
        super().__init__(*args, **kwargs)
        self.integrity = GraphIntegrity.from_env()
        self.get_logger().info(self.integrity.describe())

    def create_publisher(self, msg_type, topic, qos_profile, **kwargs):
        """As rclpy's; a publisher of a tagged type tags its messages when keyed."""
        pub = super().create_publisher(msg_type, topic, qos_profile, **kwargs)
        gi = getattr(self, "integrity", None)
        if gi is not None and gi.key and GraphIntegrity.covers(msg_type):
            return _TaggingPublisher(pub, gi)
        return pub

    def destroy_publisher(self, publisher):
        """As rclpy's, for a tagging publisher too."""
        return super().destroy_publisher(getattr(publisher, "_pub", publisher))

    def create_subscription(self, msg_type, topic, callback, qos_profile, **kwargs):
        """As rclpy's; messages of a tagged type that do not verify are dropped when keyed."""
        gi = getattr(self, "integrity", None)
        if gi is None or not gi.key or kwargs.get("raw") or not GraphIntegrity.covers(msg_type):
            return super().create_subscription(msg_type, topic, callback, qos_profile,
                                               **kwargs)
        name = self.resolve_topic_name(topic)
        logger = self.get_logger()

        def checked(msg, *rest):
            if gi.check(msg, name) is False:
                n = gi.reject(name)
                counters = getattr(self, "counters", None)
                if counters is not None:
                    counters.inc("dropped_unverified")
                logger.warning(f"{name}: a message that does not verify with the graph's key "
                               f"dropped ({n} so far): not from this graph (forged?)",
                               throttle_duration_sec=1.0)
                return None
            return callback(msg, *rest)

        return super().create_subscription(msg_type, topic, checked, qos_profile, **kwargs)


_PTYPE = {
    "double": ParameterType.PARAMETER_DOUBLE,
    "int": ParameterType.PARAMETER_INTEGER,
    "bool": ParameterType.PARAMETER_BOOL,
    "string": ParameterType.PARAMETER_STRING,
    "double[]": ParameterType.PARAMETER_DOUBLE_ARRAY,
    "string[]": ParameterType.PARAMETER_STRING_ARRAY,
    "int[]": ParameterType.PARAMETER_INTEGER_ARRAY,
}
_ARRAY_TYPE = {
    "double[]": Parameter.Type.DOUBLE_ARRAY,
    "string[]": Parameter.Type.STRING_ARRAY,
    "int[]": Parameter.Type.INTEGER_ARRAY,
}


def declare_scenario(node):
    """Declare every schema parameter on ``node``; return the validated Scenario.

    Descriptors carry the description, the unit, the valid range and ``read_only`` from
    the schema. Arrays are declared by type (rclpy would type an empty default list as a
    byte array); rclpy reads ``[]`` in a YAML file as "not set", so an array given as
    ``[]`` is told apart from one not given by the parsed overrides.
    Raises :class:`railvib_ros.config.ConfigError` naming the bad value.
    """
    from rclpy.exceptions import InvalidParameterTypeException
    values = {}
    overrides = getattr(node, "_parameter_overrides", {})
    given = set(overrides)
    for p in config.PARAMETERS:
        description, constraints = config.parameter_descriptor_fields(p)
        desc = ParameterDescriptor(
            name=p.name, type=_PTYPE[p.type], description=description,
            additional_constraints=constraints, read_only=p.read_only)
        try:
            if p.type.endswith("[]"):
                value = node.declare_parameter(p.name, _ARRAY_TYPE[p.type], desc).value
                if value is None:
                    value = [] if p.name in given else p.default
                values[p.name] = list(value)
            else:
                values[p.name] = node.declare_parameter(p.name, p.default, desc).value
        except InvalidParameterTypeException:
            # ROS typing is strict: an override of another type is an error, as in a file
            got = overrides[p.name].value if p.name in overrides else None
            raise config.ConfigError(
                f"{p.name} = {got!r}: must be a {p.type} (ROS parameter typing; write "
                "doubles with a decimal point)") from None
    scenario = config.scenario_from_parameters(values)
    for w in scenario.warnings:
        node.get_logger().warning(w)
    return scenario


def watch_parameters(node, apply):
    """Validate runtime parameter changes against the schema; apply the accepted ones.

    ``ros2 param set`` (or a SetParameters request) on a ``read_only`` schema parameter is
    refused by rclpy; any other change is validated together with every other parameter
    (:func:`railvib_ros.config.scenario_from_parameters`) and refused with the
    configuration error as reason, or accepted: then ``apply(new_scenario)`` runs.
    Install after :func:`declare_scenario` (rclpy runs these callbacks on declaration).
    """
    from rcl_interfaces.msg import SetParametersResult
    accepted = []

    def validate(params):
        values = dict(node.scenario.values)
        for p in params:
            if p.name in config._BY_NAME:
                v = p.value
                values[p.name] = list(v) if isinstance(v, (list, tuple, array.array)) else v
        try:
            scn = config.scenario_from_parameters(values)
        except config.ConfigError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        accepted[:] = [scn]
        return SetParametersResult(successful=True)

    def post(params):
        if accepted:
            scn = accepted.pop()
            node.get_logger().info(
                "parameters changed: " + ", ".join(f"{p.name} = {p.value!r}" for p in params))
            apply(scn)

    node.add_on_set_parameters_callback(validate)
    node.add_post_set_parameters_callback(post)


def stamp(t):
    """``builtin_interfaces/Time`` of float seconds ``t``."""
    from builtin_interfaces.msg import Time
    sec, ns = to_stamp(t)
    return Time(sec=sec, nanosec=ns)


def stamp_from_ns(ns):
    """Return the ``builtin_interfaces/Time`` of an integer number of nanoseconds."""
    from builtin_interfaces.msg import Time
    ns = int(ns)
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def stamp_to_float(t):
    """Float seconds of a ``builtin_interfaces/Time``."""
    return from_stamp(t.sec, t.nanosec)


def fill(a):
    """Return a float64 ``array.array`` of ``a`` for a message field (~1 µs per 1000)."""
    return array.array("d", np.ascontiguousarray(a, dtype=np.float64).tobytes())


def read(field):
    """Zero-copy float64 view of a message array field."""
    return np.frombuffer(field, dtype=np.float64) if len(field) else np.zeros(0)


def pass_by_info(msg):
    """Return the :class:`railvib_ros.stream.PassByInfo` a PassBy message announces.

    Raises ValueError if it announces no valid record.
    """
    return stream.PassByInfo(
        id=msg.id, n_samples=msg.n_samples, block_length=msg.block_length,
        sample_rate=msg.sample_rate, start_time=stamp_to_float(msg.start_time),
        passage_time=msg.passage_time, excitation=msg.excitation,
        window=msg.window, window_flat_fraction=msg.window_flat_fraction,
        config_digest=msg.config_digest, seed=msg.seed,
        physics_digest=msg.physics_digest,
        start_ns=msg.start_time.sec * 1_000_000_000 + msg.start_time.nanosec)


def stream_limits(scenario, max_abs, unit):
    """Return the :class:`railvib_ros.stream.StreamLimits` of a stream of ``scenario``.

    The memory budget of a pass-by: 4 force records of the scenario
    (:attr:`railvib_ros.config.Scenario.record_samples`) plus one block. The channels of a
    block: the sleepers of the scenario's unwrapped track (forces, ``unit`` "N"), or its
    receivers times components (velocities).
    """
    if unit == "N":
        t = scenario.track
        n_ch = (scenario.laps + 1) * (len(t["bay_lengths"]) if t["bay_lengths"]
                                      else t["n_bays"])
    else:
        n_ch = len(scenario.receivers.names) * len(scenario.receivers.components)
    return stream.StreamLimits(
        sample_rate=scenario.sample_rate,
        max_samples=4 * scenario.record_samples + scenario.stream.block_length,
        max_abs=float(max_abs), unit=unit, max_channels=int(n_ch))


class PublisherWatch:
    """Watches the graph for more than one publisher on topics that have one.

    Every ``period`` s it lists the publishers of each topic (graph API). While a topic
    has more than one, ``intake.suspect`` names them, so every pass-by taking a block is
    marked incomplete (reason ``publishers``); each change is logged with the publishers'
    node names, counted ``multiple_publishers`` and shown on ``~/counters`` as
    ``publishers_<topic>``; :attr:`many` holds the current ones (topic → node names), for a
    node's health status on /diagnostics. rclpy 7.1 (Jazzy) gives no publisher GID with a
    message, so a pass-by cannot be locked to its announcing publisher (docs/security.md).
    """

    def __init__(self, node, intake, counters, topics, period=1.0):
        """Watch ``topics`` (relative names) of ``node``."""
        self.node, self.intake, self.counters = node, intake, counters
        self.topics = tuple(topics)
        self._last = None
        self.many = {}
        node.create_timer(period, self.check)

    def check(self):
        """List the publishers; update ``intake.suspect``, the counters and the log."""
        node = self.node
        many = {}
        for t in self.topics:
            infos = node.get_publishers_info_by_topic(node.resolve_topic_name(t))
            self.counters.set(f"publishers_{t.replace('/', '_')}", len(infos))
            if len(infos) > 1:
                many[t] = sorted(f"{i.node_namespace.rstrip('/')}/{i.node_name}"
                                 for i in infos)
        text = "; ".join(f"{t}: {', '.join(n)}" for t, n in sorted(many.items()))
        if text != self._last:
            if text:
                self.counters.inc("multiple_publishers")
                node.get_logger().warning(
                    f"more than one publisher on a topic that has one ({text}): the pass-bys "
                    "now streaming are marked incomplete (publishers)")
            elif self._last:
                node.get_logger().info("one publisher per topic again")
            self._last = text
        self.many = many
        self.intake.suspect = text


def block_intake(node, counters, throttle_s=1.0, **kwargs):
    """Return a :class:`railvib_ros.stream.BlockIntake` logging to ``node``'s logger.

    Drops are logged at most every ``throttle_s`` s; a timer on ``node`` drops the parked
    blocks whose announcement did not come in time. ``kwargs``: those of BlockIntake.
    """
    logger = node.get_logger()

    def log(text, level="warning", throttle=False):
        # one call per severity and filter: rclpy keys both to the calling line
        if level == "info":
            logger.info(text)
        elif throttle:
            logger.warning(text, throttle_duration_sec=throttle_s)
        else:
            logger.warning(text)

    intake = stream.BlockIntake(counters, log, **kwargs)
    node.create_timer(0.25, lambda: intake.expire(time.monotonic()))
    return intake


class CounterPublisher:
    """Publishes a node's counters as JSON on ``~/counters`` and logs them.

    Published (transient local, depth 1) whenever they change, at most every
    ``min_period`` s, and logged every ``log_period`` s if changed: tests and operators read
    them with ``railvib_echo /<node>/counters``.
    """

    def __init__(self, node, counters, min_period=0.2, log_period=10.0):
        self.node = node
        self.counters = counters
        self.pub = node.create_publisher(String, "~/counters", QOS["counters"])
        self._last = None
        self._last_logged = None
        self._t_pub = 0.0
        self._t_log = time.monotonic()
        self.min_period = min_period
        self.log_period = log_period
        node.create_timer(min_period, self.update)
        self.update(force=True)

    def update(self, force=False):
        """Publish the counters if they changed (and log them now and then)."""
        now = time.monotonic()
        snap = self.counters.as_dict()
        if force or (snap != self._last and now - self._t_pub >= self.min_period):
            self.pub.publish(String(data=json.dumps(snap, sort_keys=True)))
            self._last, self._t_pub = snap, now
        if now - self._t_log >= self.log_period and snap != self._last_logged:
            self.node.get_logger().info("counters: " + self.counters.summary())
            self._last_logged, self._t_log = snap, now


def diagnostic_status(level, name, message, hardware_id, values):
    """Return a ``diagnostic_msgs/DiagnosticStatus``: ``level`` 0 OK, 1 WARN, 2 ERROR.

    ``values``: mapping of str to str, the status's key/values (in order).
    """
    from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
    st = DiagnosticStatus()
    st.level = level if isinstance(level, bytes) else bytes([int(level)])
    st.name, st.message, st.hardware_id = name, message, hardware_id
    st.values = [KeyValue(key=str(k), value=str(v)) for k, v in values.items()]
    return st
