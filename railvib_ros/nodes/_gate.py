"""When a node's stream may start, and when each of its blocks is due.

:class:`ConsumerGate`: a stream starts once its real consumer listens (graph API).
:class:`StampGate`: at real-time factor 1 a block goes out once the clock has reached the
time of its last sample. Both take the node they watch or publish for; neither imports
rclpy.
"""

import collections
import time

__all__ = ["ConsumerGate", "StampGate"]


class ConsumerGate:
    """Decides when a stream may start: its real consumer must be listening.

    Ready when a node called ``consumer`` (e.g. ``ground_propagation``) in this node's
    namespace has subscribed to ``topic``. Other subscribers alone (a recorder, an echo, a
    custom consumer when ``consumer`` is not part of the graph) make it ready only after
    ``settle`` seconds in which no node called ``consumer`` showed up in the graph: node
    discovery takes a moment, and a consumer still computing its tables is up but not yet
    subscribed. Subscriptions of the nodes named in ``ignore`` never count.
    """

    def __init__(self, node, topic, consumer, ignore=(), settle=3.0):
        """Watch ``topic`` for ``consumer``."""
        self.node, self.topic, self.consumer = node, topic, consumer
        self.ignore = tuple(ignore)
        self.settle = float(settle)
        self._others_since = None

    def ready(self):
        """Return True when the stream may start (see the class docstring)."""
        node = self.node
        ns = node.get_namespace()
        subs = [i for i in node.get_subscriptions_info_by_topic(
            node.resolve_topic_name(self.topic)) if i.node_name not in self.ignore]
        if any(i.node_name == self.consumer and i.node_namespace == ns for i in subs):
            return True
        running = any(n == self.consumer and s == ns
                      for n, s in node.get_node_names_and_namespaces())
        if not subs or running:
            self._others_since = None
            return False
        now = time.monotonic()
        if self._others_since is None:
            self._others_since = now
        return now - self._others_since >= self.settle


class StampGate:
    """Holds blocks until the clock has reached the time of their last sample.

    At real-time factor 1 a live consumer must never receive a block "from the future":
    :meth:`publish` passes a message on at once if it is due, else queues it (in order,
    per publisher: a topic's blocks keep their order, and a block due now never waits
    behind another topic's later one) and a timer publishes it when it is. Due is the stamp
    of its last sample (``header.stamp`` + (``n_samples`` − 1)/``sample_rate``, for a
    message with those fields) on the wall clock. Simulated time runs on the wall clock
    shifted by a constant (``stream.start_time``): :meth:`observe` learns that shift from
    the input blocks, which arrive once they are due (the smallest lag seen; the wall clock
    itself until then). With ``enabled`` False (other factors: simulated time runs apart
    from the wall clock) it publishes at once.
    """

    def __init__(self, node, enabled, period=0.01):
        """Gate the publications of ``node``."""
        self.enabled = bool(enabled)
        self.shift_ns = None          # wall − simulated time, ns (learnt by observe)
        self._queues = {}             # publisher → deque of (due ns, message), in order
        if self.enabled:
            node.create_timer(period, self.flush)

    @staticmethod
    def last_sample_ns(msg):
        """Return the stamp of the last sample of a block message (its stamp otherwise), ns."""
        t = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        n, fs = getattr(msg, "n_samples", 0), getattr(msg, "sample_rate", 0.0)
        if n > 1 and fs > 0:
            t += int(round((n - 1) * 1e9 / fs))
        return t

    def observe(self, msg):
        """Learn the clock shift from an input block ``msg`` arriving now (due by now)."""
        lag = time.time_ns() - self.last_sample_ns(msg)
        if self.shift_ns is None or lag < self.shift_ns:
            self.shift_ns = lag

    @property
    def pending(self):
        """Number of messages held."""
        return sum(len(q) for q in self._queues.values())

    def publish(self, pub, msg):
        """Publish ``msg`` on ``pub`` once the clock reaches its last sample."""
        due = self.last_sample_ns(msg) + (self.shift_ns or 0)
        queue = self._queues.get(pub)
        if not self.enabled or (not queue and time.time_ns() >= due):
            pub.publish(msg)
            return
        if queue is None:
            queue = self._queues[pub] = collections.deque()
        queue.append((due, msg))

    def flush(self):
        """Publish the queued messages that are due."""
        now = time.time_ns()
        for pub, queue in self._queues.items():
            while queue and queue[0][0] <= now:
                pub.publish(queue.popleft()[1])

    def drain(self, timeout):
        """Publish what is queued as it falls due, for at most ``timeout`` s (stopping)."""
        t_end = time.monotonic() + float(timeout)
        while self.pending and time.monotonic() < t_end:
            self.flush()
            time.sleep(0.01)
