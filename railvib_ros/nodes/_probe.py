"""A listening probe of the node graph for tests and benchmarks: :class:`Listener`.

rclpy is imported when a Listener is made, not with this module, so a test module can
import it where ROS is absent (its ``requires_ros`` tests are skipped there).
"""

import threading
import time

__all__ = ["Listener"]


class Listener:
    """An rclpy node in its own context, spun in a thread, recording messages by topic.

    ``msgs[topic]`` holds the messages received, ``t_recv[topic]`` their wall-clock receipt
    times (``time.time()``), in arrival order. The constructor returns ``settle`` s after
    subscribing, so that this participant is discovered before the graph streams.

    Parameters
    ----------
    topics : dict
        Topic name → message class. The QoS is that of the topic in
        :data:`railvib_ros.nodes._ros.QOS`, looked up by the full name or else by its last
        part (``/site_a/analyser/counters`` → ``counters``), else that of ``counters``.
    namespace : str
        Namespace of the node ("" for the root).
    name : str
        Name of the node.
    events : bool
        Spin an :class:`~rclpy.experimental.EventsExecutor` (less overhead per message, for
        timing) instead of a SingleThreadedExecutor.
    settle : float
        Seconds to wait for discovery before returning.
    tagged : bool
        True: a node of the graph (:class:`railvib_ros.nodes._ros.Node`): with the key of
        ``RAILVIB_GRAPH_KEY`` it tags what it publishes and drops what does not verify, an
        insider. False: a plain rclpy node, an outsider (a forger without the key).
    """

    def __init__(self, topics, namespace="", name="test_listener", events=False, settle=2.0,
                 tagged=True):
        """Subscribe to ``topics``, start spinning, wait ``settle`` s."""
        import rclpy
        from rclpy.context import Context
        if events:
            from rclpy.experimental import EventsExecutor as Executor
        else:
            from rclpy.executors import SingleThreadedExecutor as Executor
        self.rclpy = rclpy
        self.ctx = Context()
        rclpy.init(context=self.ctx)
        if tagged:
            from railvib_ros.nodes._ros import Node
            self.node = Node(name, namespace=namespace or None, context=self.ctx)
        else:
            self.node = rclpy.create_node(name, namespace=namespace or None, context=self.ctx)
        self.msgs = {}
        self.t_recv = {}
        for topic, cls in topics.items():
            self.subscribe(topic, cls)
        self.executor = Executor(context=self.ctx)
        self.executor.add_node(self.node)
        self._run = True
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()
        time.sleep(settle)

    def subscribe(self, topic, cls, qos=None):
        """Record ``topic`` too (``qos``: by default as for the constructor's topics)."""
        if qos is None:
            from railvib_ros.nodes._ros import QOS
            key = topic if topic in QOS else topic.rsplit("/", 1)[-1]
            qos = QOS.get(key, QOS["counters"])
        self.msgs[topic], self.t_recv[topic] = [], []
        return self.node.create_subscription(cls, topic, self._cb(topic), qos)

    def _cb(self, topic):
        def cb(msg):
            self.t_recv[topic].append(time.time())
            self.msgs[topic].append(msg)
        return cb

    def _spin(self):
        while self._run and self.ctx.ok():
            self.executor.spin_once(timeout_sec=0.05)

    def wait_for(self, predicate, timeout, what):
        """Return once ``predicate()`` is true; AssertionError after ``timeout`` s."""
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout:
            if predicate():
                return
            time.sleep(0.05)
        raise AssertionError(f"timed out after {timeout} s waiting for {what}")

    def close(self):
        """Stop spinning and shut the context down."""
        self._run = False
        self.thread.join(5.0)
        self.executor.shutdown()
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.ctx)
