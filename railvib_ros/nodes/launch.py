"""railvib_launch: start a whole virtual installation (the three nodes) from one file.

Usage::

    railvib_launch [--params-file FILE] [--passes N] [--real-time-factor R]
                   [--excitation total|smooth|unevenness] [--domain-id D] [--respawn]
                   [--timeout S] [--foxglove [PORT]] [--seedlink [PORT]] [--mqtt HOST:PORT]
                   [--ros-args ...]

With no arguments: the paper's soft-ground passenger case (``config/soft_passenger.yaml``:
25 m/s, receivers at 0, 8, 16 and 32 m from the track), one pass-by at wall-clock pace.

The scenario (file plus options) is validated, written to one resolved ROS parameters file
and given to ``vehicle_track``, ``ground_propagation`` and ``analyser``, each started as its
own process (the same Python interpreter). Everything after ``--ros-args`` is passed to
every node, so ``--ros-args -r __ns:=/site_a`` puts the installation under ``/site_a``
(all topic names are relative) and ``-p name:=value`` overrides a parameter everywhere.

The launcher itself is a small ROS node (``railvib_launch``) that listens to
``octave_bands``: with ``--passes N`` (N > 0) it stops the graph once the band levels of N
pass-bys have arrived for every receiver; with N = 0 it runs until stopped. SIGINT and
SIGTERM are forwarded to the nodes. At the end it prints a short summary of each pass-by's
band levels. Exit status: 0 on a clean stop, 1 if a node failed (non-zero exit or killed;
with ``--respawn`` such a node is restarted instead, like ``launch_ros`` ``respawn=True``),
2 on a configuration error (one line), 3 if results were still missing when the stream
ended, 4 if more than one publisher was seen on a topic of the graph that has one (another
``vehicle_track`` in the domain, a forger): the results are then marked incomplete
(``publishers``) and not trusted; 4 too if a message that does not verify with the
launch's key came on a topic of the graph (a forger, however short-lived; docs/security.md:
the launcher makes the key, a file readable by the user only, and hands its path to the
nodes in ``RAILVIB_GRAPH_KEY``, or uses the one that variable names). A pass-by counts as
analysed only from well-formed OctaveBands (finite levels, one per band) of an announced
pass-by, receiver and digest. ``--foxglove [PORT]`` also starts ``railvib_foxglove``
(:mod:`railvib_ros.nodes.foxglove`, default port 8765) to watch the graph live in Foxglove:
not a vital node, its end (killed, failed) is logged and the graph goes on. So is
``railvib_seedlink`` (:mod:`railvib_ros.nodes.seedlink`), started by ``--seedlink [PORT]``
(default port 18000): the stations' counts served over SeedLink; and ``railvib_mqtt``
(:mod:`railvib_ros.nodes.mqtt`), started by ``--mqtt HOST:PORT`` on a site: the stations'
device records (intervals, transients, alarms, SOH) published to that broker.

A stop (SIGINT, SIGTERM, to the launcher or to its whole process group) at any moment is
status 0 without a traceback, also while the nodes are still importing: each node starts
with SIGINT ignored and takes it from its first statement on, and the launcher repeats its
SIGINT until the nodes are gone. Only a signal within the launcher interpreter's own
start-up, before this module runs (~0.1-0.3 s, twice when the ROS wheels' bootstrapper
re-executes it), gets Python's default behaviour.
"""

import ctypes
import math
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from railvib_ros.cli._args import ArgumentParser

NODES = ("vehicle_track", "ground_propagation", "analyser")
_STOP_GRACE = 10.0     # s for the nodes to exit after SIGINT before SIGKILL (their own
#                        teardown watchdog, _run.TEARDOWN_LIMIT, ends them after 5 s)
_RESULT_WAIT = 30.0    # s after vehicle_track finished for the last results
_RESEND = 0.5          # s between the SIGINTs of a stop
_SITE_GRACE = 3.0      # s after the site is over for the monitor's last results
_RESPAWN_LEASE = 30.0  # s a respawned node's predecessor may linger in the graph
# nodes whose end does not end the graph (the Foxglove bridge and the SeedLink server serve
# viewers and back-ends)
_NOT_VITAL = ("railvib_foxglove", "railvib_seedlink", "railvib_mqtt")
# topics of the graph with exactly one publisher
_SINGLE_PUBLISHER = ("pass_by", "sleeper_forces", "geophones/velocity", "geophones/analysis",
                     "octave_bands", "metrics")


def _split_ros_args(argv):
    if "--ros-args" in argv:
        i = argv.index("--ros-args")
        return argv[:i], argv[i + 1:]
    return argv, []


#: argument parser: errors one line (``railvib_launch: error: ...``), status 2; --version
_Parser = ArgumentParser


def parse_args(argv):
    """Parse the launcher's own options; return ``(options, ros_args)``."""
    own, ros_args = _split_ros_args(list(argv))
    p = _Parser(
        prog="railvib_launch",
        description="Start vehicle_track, ground_propagation and analyser from one "
                    "parameters file (default: the paper's soft-ground passenger case).",
        epilog="Arguments after --ros-args go to every node, e.g. "
               "--ros-args -r __ns:=/site_a -p stream.block_length:=200")
    p.add_argument("--params-file", default=None,
                   help="ROS parameters YAML of the scenario, or a built-in scenario name "
                        "(default: soft_passenger)")
    p.add_argument("--passes", type=int, default=None,
                   help="pass-bys to stream, 0 = until stopped (default: stream.passes)")
    p.add_argument("--real-time-factor", type=float, default=None,
                   help="1.0 = wall-clock pace, 0 = as fast as the consumers keep up "
                        "(default: stream.real_time_factor)")
    p.add_argument("--excitation", choices=("total", "smooth", "unevenness"), default=None,
                   help="streamed excitation (default: stream.excitation)")
    p.add_argument("--domain-id", type=int, default=None,
                   help="ROS_DOMAIN_ID for the nodes and the launcher")
    p.add_argument("--respawn", action="store_true",
                   help="restart a node that exits with an error or is killed")
    p.add_argument("--timeout", type=float, default=0.0,
                   help="stop after this many seconds of wall time (0 = no limit)")
    p.add_argument("--foxglove", type=int, nargs="?", const=8765, default=None,
                   metavar="PORT",
                   help="also start the Foxglove bridge railvib_foxglove on PORT "
                        "(default 8765)")
    p.add_argument("--seedlink", type=int, nargs="?", const=18000, default=None,
                   metavar="PORT",
                   help="also start the SeedLink server railvib_seedlink on PORT "
                        "(default 18000)")
    p.add_argument("--mqtt", default=None, metavar="HOST:PORT",
                   help="a site: also start railvib_mqtt, the device records to the MQTT "
                        "broker HOST:PORT")
    p.add_argument("--duration", type=float, default=None,
                   help="a site scenario (traffic.*): stop when this many seconds of "
                        "site time are over (site.duration)")
    opts = p.parse_args(own)
    if opts.foxglove is not None and not 0 <= opts.foxglove <= 65535:
        p.error(f"--foxglove {opts.foxglove}: must be in [0, 65535]")
    if opts.seedlink is not None and not 0 <= opts.seedlink <= 65535:
        p.error(f"--seedlink {opts.seedlink}: must be in [0, 65535]")
    if opts.mqtt is not None:
        from railvib_ros.io.mqtt import parse_broker
        try:
            parse_broker(opts.mqtt)
        except ValueError as exc:
            p.error(str(exc).replace("--broker", "--mqtt"))
    if opts.duration is not None and not opts.duration > 0:
        p.error(f"--duration {opts.duration}: must be > 0 s")
    if opts.passes is not None and opts.passes < 0:
        p.error(f"--passes {opts.passes}: must be >= 0")
    if opts.domain_id is not None and not 0 <= opts.domain_id <= 232:
        p.error(f"--domain-id {opts.domain_id}: must be in [0, 232]")
    if not (math.isfinite(opts.timeout) and opts.timeout >= 0.0):
        p.error(f"--timeout {opts.timeout}: must be a finite number of seconds >= 0 "
                "(0 = no limit)")
    return opts, ros_args


def ros_parameter_overrides(ros_args):
    """Return ``{name: value}`` of the ``-p name:=value`` items of ``--ros-args``.

    Values are typed as ROS types them (YAML: ``25.0`` double, ``25`` integer, ``abc``
    string, ``[a, b]`` array), so the scenario the launcher validates, shows the digest
    of and hands to the nodes is the one the nodes will declare. Raises ConfigError for
    an item that is not ``name:=value``.
    """
    import yaml
    from railvib_ros.config import ConfigError, _yaml
    out = {}
    args = list(ros_args)
    for i, a in enumerate(args):
        if a not in ("-p", "--param"):
            continue
        item = args[i + 1] if i + 1 < len(args) else ""
        name, sep, text = item.partition(":=")
        if not sep or not name:
            raise ConfigError(f"--ros-args {a} {item!r}: expected name:=value")
        try:
            out[name] = _yaml.load(text)       # numbers as YAML 1.2, as rcl reads them
        except yaml.YAMLError:
            out[name] = text
    return out


def _overrides(opts):
    out = {}
    if opts.passes is not None:
        out["stream.passes"] = int(opts.passes)
    if opts.real_time_factor is not None:
        out["stream.real_time_factor"] = float(opts.real_time_factor)
    if opts.excitation is not None:
        out["stream.excitation"] = opts.excitation
    if getattr(opts, "duration", None):
        out["site.duration"] = float(opts.duration)
        out.setdefault("stream.passes", 0)
    return out


def _node_command(name):
    """Command that runs node ``name`` with this interpreter and the installed package.

    Not ``python -m``: that puts the current directory first on ``sys.path``, and started
    from a source checkout it would import the checkout (without generated messages).
    """
    # SIGINT/SIGTERM during the imports (before the node's own handlers) end the child
    # cleanly: it starts with SIGINT ignored (:func:`_child_setup`), so one arriving during
    # the interpreter's start-up is lost, not a traceback (the launcher repeats it)
    # SIGUSR1 prints every thread's Python stack (faulthandler, async-signal-safe): the
    # launcher sends it to a node that overstays its stop, before SIGKILL
    code = ("import faulthandler, signal, sys\n"
            "faulthandler.register(signal.SIGUSR1, all_threads=True)\n"
            "sys.path[:] = [p for p in sys.path if p not in ('', '.')]\n"
            # raised in a weakref callback of the import system the interrupt would be
            # printed and dropped (_signals.raise_would_be_lost): wait for the next one
            "stopped = []\n"
            # repeats go to a no-op, not SIG_IGN: set inside a handler, SIG_IGN turns a
            # signal already pending (the group's SIGTERM with our SIGINT) into "OSError:
            # Signal 15 ignored due to race condition" (_signals.ignore)
            "def ignore(signum, frame):\n"
            "    pass\n"
            "def stop(signum, frame):\n"
            "    stopped.append(signum)\n"
            "    c = frame.f_code if frame is not None else None\n"
            "    if c is not None and (c.co_name == '__del__' or (c.co_name == 'cb' and\n"
            "            c.co_filename.startswith('<frozen importlib'))):\n"
            "        return\n"
            "    signal.signal(signal.SIGINT, ignore)\n"
            "    signal.signal(signal.SIGTERM, ignore)\n"
            "    raise KeyboardInterrupt\n"
            "signal.signal(signal.SIGINT, stop)\n"
            "signal.signal(signal.SIGTERM, stop)\n"
            # SIGTERM was ignored through the start-up (_child_setup), and with it the
            # launcher's death signal: gone meanwhile, it is not waited for
            "import os\n"
            "if os.getppid() != int(os.environ.get('RAILVIB_LAUNCHER_PID', os.getppid())):\n"
            "    os._exit(0)\n"
            "try:\n"
            f"    from railvib_ros.nodes.{name} import main\n"
            "    code = main()\n"
            "except KeyboardInterrupt:\n"
            "    code = 0\n"
            # the interrupt inside a C extension's initialisation comes out as ImportError
            # (rpyutils: "initialization failed"), inside a class body's __set_name__ as
            # RuntimeError (platform's uname_result, seen in CI): once stopped, a stop
            "except Exception:\n"
            "    if not stopped:\n"
            "        raise\n"
            "    code = 0\n"
            # the launcher repeats SIGINT: the interpreter's exit must not take it (Python
            # resets its own handlers to the default, death by SIGINT, when it finalizes)
            "signal.signal(signal.SIGINT, signal.SIG_IGN)\n"
            "signal.signal(signal.SIGTERM, signal.SIG_IGN)\n"
            # the node has torn down its ROS context (nodes/_run.run) and writes no file:
            # leave without the C libraries' exit handlers, whose order is nobody's
            "sys.stdout.flush()\n"
            "sys.stderr.flush()\n"
            "import os\n"
            "os._exit(0 if code is None else code if isinstance(code, int) else 1)\n")
    return [sys.executable, "-c", code]


def _child_setup():
    """In the child: SIGINT/SIGTERM ignored until the node's code takes them; SIGTERM if we die.

    A SIGTERM to the whole process group while a child's interpreter still starts would
    otherwise kill it (status -15, "a node failed"). PR_SET_PDEATHSIG: the child gets
    SIGTERM if the launcher dies, so no node is orphaned (a death during the start-up,
    while SIGTERM is ignored, is seen by the child's first statements: the launcher's pid
    is in ``RAILVIB_LAUNCHER_PID``).
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    try:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except OSError:
        pass


_T0 = time.monotonic()


def _say(text):
    print(f"[railvib_launch] +{time.monotonic() - _T0:.2f} s: {text}", flush=True)


class _Child:
    def __init__(self, name, cmd, env):
        self.name, self.cmd, self.env = name, cmd, env
        self.proc = None
        self.restarts = 0
        self.gone = False          # a node that is not vital, ended: not watched any more
        self.start()

    def start(self):
        self.proc = subprocess.Popen(self.cmd, env=self.env, preexec_fn=_child_setup)
        _say(f"started {self.name} (pid {self.proc.pid})")

    def poll(self):
        return None if self.proc is None else self.proc.poll()


class _Monitor:
    """Collects the pass-by band levels published by the analyser."""

    def __init__(self, ros_args, receivers, nodes=()):
        from railvib_ros.nodes._ros import QOS, rclpy
        from rclpy.signals import SignalHandlerOptions
        from railvib_ros.msg import OctaveBands
        from railvib_ros.nodes._ros import Node
        self.rclpy = rclpy
        rclpy.init(args=["railvib_launch", "--ros-args", *ros_args],
                   signal_handler_options=SignalHandlerOptions.NO)
        # a graph node: what does not verify with the launch's key is dropped and counted
        self.node = Node("railvib_launch")
        self.receivers = list(receivers)
        self.results = {}          # pass id → {receiver: msg}
        self.expected = {}         # pass id → receiver names announced in its PassBy
        self.digests = {}          # pass id → config digest announced in its PassBy
        self.n_ignored = 0         # OctaveBands not counted (unannounced, malformed)
        self.early = {}            # pass id → OctaveBands that came before its PassBy
        self.multiple = []         # texts: topics seen with more than one publisher
        # a site: the analyser's events (OctaveBands with a station), the trains, site time 0
        self.site_bands = {}       # (station, event) → {(receiver, component): msg}
        self.trains = {}           # train id → (vehicle, speed, start ns, end ns)
        self.site_t0 = None        # ns of site time 0 (site/clock)
        self.node.create_subscription(OctaveBands, "octave_bands", self._on_bands,
                                      QOS["octave_bands"])
        from railvib_ros.msg import PassBy
        from sensor_msgs.msg import TimeReference
        self.node.create_subscription(PassBy, "pass_by", self._on_pass_by, QOS["pass_by"])
        self.node.create_subscription(TimeReference, "site/clock", self._on_site_clock,
                                      QOS["site/clock"])
        self.dropped = {}          # node → its dropped_unverified (its ~/counters)
        if self.node.integrity.key:
            self._watch_integrity(nodes)
        from rclpy.executors import SingleThreadedExecutor
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)

    def _watch_integrity(self, nodes):
        """Subscribe to the graph's other results and ground truth: forged ones are counted.

        And to each node's ``~/counters``: a forged message that reached a node but not
        this one (a short-lived writer takes unacknowledged samples with it) still counts.
        """
        from std_msgs.msg import String
        from railvib_ros.nodes._ros import QOS
        for name in nodes:
            self.node.create_subscription(
                String, f"{name}/counters", lambda msg, name=name: self._on_counters(name, msg),
                QOS["counters"])
        from diagnostic_msgs.msg import DiagnosticArray
        from railvib_ros.msg import Assessment, TrackEvent, VibrationMetrics
        from railvib_ros.nodes._ros import QOS
        # pass_by: its own subscription (_on_pass_by) is checked alike
        for cls, topic in ((VibrationMetrics, "metrics"), (Assessment, "assessment"),
                           (TrackEvent, "events"), (DiagnosticArray, "/diagnostics")):
            self.node.create_subscription(cls, topic, lambda msg: None, QOS[topic])

    def _on_counters(self, name, msg):
        import json
        try:
            n = int(json.loads(msg.data).get("dropped_unverified", 0))
        except (ValueError, TypeError, AttributeError):
            return
        if n > 0:
            self.dropped[name] = max(n, self.dropped.get(name, 0))

    def unverified(self):
        """Return ``{topic: messages}`` that did not verify with the launch's key."""
        return dict(self.node.integrity.rejected)

    def _on_pass_by(self, msg):
        # the receivers of this very pass-by (a -p override may differ from the file)
        from railvib_ros.config import flatten_ros_yaml, load_yaml_text
        try:
            # bounded: an alias bomb in config_yaml is refused, not expanded
            names = flatten_ros_yaml(load_yaml_text(
                msg.config_yaml, f"PassBy {msg.id} config_yaml")).get("receivers.names")
        except Exception:  # noqa: BLE001 - fall back to the scenario file's receivers
            names = None
        self.expected[msg.id] = list(names) if names else list(self.receivers)
        self.digests[msg.id] = msg.config_digest
        for early in getattr(self, "early", {}).pop(msg.id, ()):  # bands before their PassBy
            self._on_bands(early)
        try:
            self.trains[msg.id] = (str(msg.vehicle), float(msg.speed), _ns(msg.start_time),
                                   _ns(msg.end_time))
        except (AttributeError, TypeError, ValueError):
            pass                # the summary names it without its consist

    def _on_site_clock(self, msg):
        self.site_t0 = _ns(msg.header.stamp)

    def _on_bands(self, msg):
        """Keep a pass-by result only if well-formed, of an announced pass-by."""
        import math
        if msg.running:
            return
        if msg.station:             # an event the analyser found in a station's data
            if list(msg.levels) and all(math.isfinite(x) for x in msg.levels):
                self.site_bands.setdefault((msg.station, msg.pass_by_id), {})[
                    (msg.receiver, msg.component)] = msg
            else:
                self.n_ignored += 1
            return
        names = self.expected.get(msg.pass_by_id)
        if names is None and len(self.early) < 100 and len(
                self.early.get(msg.pass_by_id, ())) < 1000:
            # its PassBy (another topic, another writer) may still be on its way: kept, and
            # judged when it comes (bounded)
            self.early.setdefault(msg.pass_by_id, []).append(msg)
            return
        levels, freqs = list(msg.levels), list(msg.frequencies)
        ok = (names is not None and msg.receiver in names
              and msg.config_digest == self.digests.get(msg.pass_by_id)
              and 0 < len(levels) == len(freqs)
              and all(math.isfinite(x) for x in levels + freqs))
        if not ok:
            self.n_ignored += 1
            if self.n_ignored == 1:
                _say(f"ignored an OctaveBands of pass-by {msg.pass_by_id} ({msg.receiver!r}): "
                     "not of an announced pass-by and receiver, or malformed")
            return
        self.results.setdefault(msg.pass_by_id, {})[msg.receiver] = msg

    def check_publishers(self, respawned):
        """Note topics with more than one publisher (not a node just respawned); return text.

        A node killed and respawned stays in the graph until its DDS lease expires (20 s
        with Fast DDS defaults): a second publisher of that node's name within
        ``_RESPAWN_LEASE`` s of its restart is that ghost.
        """
        now = time.monotonic()
        node = self.node
        found = []
        for t in _SINGLE_PUBLISHER:
            infos = node.get_publishers_info_by_topic(node.resolve_topic_name(t))
            if len(infos) <= 1:
                continue
            names = sorted(f"{i.node_namespace.rstrip('/')}/{i.node_name}" for i in infos)
            # the ghost may already have lost its name (_NODE_NAME_UNKNOWN_: the participant
            # gone, its writer not yet expired)
            known = {i.node_name for i in infos} - {"_NODE_NAME_UNKNOWN_"}
            ghost = len(known) <= 1 and any(
                now - respawned.get(n, -math.inf) < _RESPAWN_LEASE
                for n in (known or respawned))
            if not ghost:
                found.append(f"{t}: {', '.join(names)}")
        text = "; ".join(found)
        if text and text not in self.multiple:
            self.multiple.append(text)
            _say(f"more than one publisher on a topic that has one ({text}): results are "
                 "not trusted")
        return text

    def complete_passes(self):
        """Pass-by ids whose bands arrived for every receiver."""
        return sorted(pid for pid, r in self.results.items()
                      if all(n in r for n in self.expected.get(pid, self.receivers)))

    def spin(self, timeout):
        self.executor.spin_once(timeout_sec=timeout)

    def site_events(self):
        """Return the site's detected events as :class:`railvib_ros.stream.SiteEvent` s."""
        from railvib_ros.stream import SiteEvent
        t0 = self.site_t0 or 0
        out = []
        for (station, event), by_channel in sorted(self.site_bands.items()):
            m = next(iter(by_channel.values()))
            out.append(SiteEvent(
                station, int(event), (_ns(m.event_start) - t0) / 1e9,
                (_ns(m.event_end) - t0) / 1e9, tuple(int(k) for k in m.truth_pass_by_ids),
                {k: list(v.levels) for k, v in by_channel.items()},
                all(v.complete for v in by_channel.values()),
                ",".join(sorted({v.incomplete_reason for v in by_channel.values()} - {""}))))
        return out

    def summary(self):
        """Return the human summary of the pass-bys (or the site's events); never raises."""
        from railvib_ros.stream import BandSummary, summarise_pass_by, summarise_site
        import numpy as np
        if self.site_bands or self.site_t0 is not None:
            try:
                t0 = self.site_t0 or 0
                return summarise_site(self.site_events(), {
                    k: (v, s, (a - t0) / 1e9, (b - t0) / 1e9)
                    for k, (v, s, a, b) in self.trains.items()})
            except Exception as exc:  # noqa: BLE001 - a summary line must not end the run
                return f"site: no summary ({exc!r})"
        lines = []
        for pid in sorted(self.results):
            try:
                bands = []
                for name in self.expected.get(pid, self.receivers):
                    m = self.results[pid].get(name)
                    if m is None:
                        continue
                    bands.append(BandSummary(name, np.array(m.frequencies),
                                             np.array(m.levels), bool(m.complete),
                                             abs(m.receiver_y),
                                             str(m.incomplete_reason)))
                exc = next(iter(self.results[pid].values())).excitation
                lines.append(summarise_pass_by(pid, bands, exc))
            except Exception as exc:  # noqa: BLE001 - a summary line must not end the run
                lines.append(f"pass-by {pid}: no summary ({exc!r})")
        return "\n".join(lines)

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        self.rclpy.try_shutdown()


class _Stop:
    def __init__(self):
        self.signum = None

    def __call__(self, signum, frame):
        self.signum = signum


def main(argv=None):
    """Console script ``railvib_launch``; returns the exit status."""
    # first of all: a stop at any moment, even while the scenario loads, is a clean one
    stop = _Stop()
    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    argv = sys.argv[1:] if argv is None else argv
    opts, ros_args = parse_args(argv)
    from railvib_ros.config import ConfigError, load_scenario
    try:
        # the -p overrides too (they win in the nodes, over the file): validated here first
        overrides = {**_overrides(opts), **ros_parameter_overrides(ros_args)}
        scn = load_scenario(opts.params_file, overrides)
    except ConfigError as exc:
        print(f"railvib_launch: configuration error: {exc}", file=sys.stderr)
        return 2
    if opts.duration and not scn.is_site:
        print(f"railvib_launch: --duration {opts.duration:g}: scenario {scn.name} is not a "
              "site (no traffic.times or traffic.mean_headway; e.g. --params-file "
              "site_demo)", file=sys.stderr)
        return 2
    if ros_args:
        try:
            from railvib_ros.nodes._run import check_ros_args
        except ImportError:
            check_ros_args = None          # no rclpy: reported when the monitor starts
        text = check_ros_args(ros_args) if check_ros_args else None
        if text:
            print(f"railvib_launch: error: {text}", file=sys.stderr)
            return 2
    for w in scn.warnings:
        _say(f"warning: {w}")
    if opts.domain_id is not None:
        os.environ["ROS_DOMAIN_ID"] = str(opts.domain_id)
    if stop.signum is not None:
        _say(f"{signal.Signals(stop.signum).name} before any node started: stopping")
        return 0
    tmp = tempfile.TemporaryDirectory(prefix="railvib_launch_")
    try:
        _say(_graph_key(tmp.name))
    except ConfigError as exc:
        print(f"railvib_launch: configuration error: {exc}", file=sys.stderr)
        tmp.cleanup()
        return 2
    params = Path(tmp.name) / "params.yaml"
    params.write_text(scn.to_yaml(), encoding="utf-8")
    passes = scn.stream.passes
    _say(f"scenario {scn.name} (digest {scn.digest}, physics {scn.physics_digest}): "
         f"{'endless' if passes == 0 else passes} pass-by(s), real-time factor "
         f"{scn.stream.real_time_factor:g}, {len(scn.receivers)} receivers, "
         f"ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID', '0')}")
    env = dict(os.environ)
    env.setdefault("PYTHONUNBUFFERED", "1")
    env["RAILVIB_LAUNCHER_PID"] = str(os.getpid())
    # a site is the installation: the world, one recorder process per station, the monitor
    stations = site_stations(scn) if scn.is_site else ()
    names = [(n, n, ()) for n in NODES[:2]] + \
        [(f"instruments_{s}", "instruments", ("-p", f"station:={s}")) for s in stations] + \
        [(n, n, ()) for n in NODES[2:]]
    if stations:
        _say(f"site: the world (vehicle_track, ground_propagation), {len(stations)} "
             f"station(s) ({', '.join(stations)}), the analyser; "
             + (f"{scn.values['site.duration']:g} s" if scn.values["site.duration"]
                else "until stopped"))
    children = [_Child(label, [*_node_command(name), "--ros-args", "--params-file",
                               str(params), *ros_args, *extra], env)
                for label, name, extra in names]
    if opts.foxglove is not None:
        bridge = [*_node_command("foxglove"), "--port", str(opts.foxglove)]
        children.append(_Child("railvib_foxglove",
                               bridge + (["--ros-args", *ros_args] if ros_args else []), env))
    if opts.seedlink is not None:
        server = [*_node_command("seedlink"), "--port", str(opts.seedlink)]
        children.append(_Child("railvib_seedlink",
                               server + (["--ros-args", *ros_args] if ros_args else []), env))
    if opts.mqtt is not None and stations:
        children.append(_Child("railvib_mqtt", [
            *_node_command("mqtt"), "--broker", opts.mqtt, "--ros-args", "--params-file",
            str(params), *ros_args], env))
    elif opts.mqtt is not None:
        _say("--mqtt: the scenario is not a site (no traffic): railvib_mqtt not started")
    # the monitor joins after the nodes are on their way (octave_bands is transient local)
    try:
        monitor = _Monitor(ros_args, scn.receivers.names,
                           [label for label, _, _ in names])
    except ImportError as exc:
        print(f"railvib_launch: {exc}", file=sys.stderr)
        _stop_all(children)
        return 1
    code = _supervise(children, monitor, stop, 0 if stations else passes, opts,
                      site=bool(stations))
    code = max(code, _stop_all(children))
    # each reason is said, whichever came first
    if monitor.multiple and code in (0, 3, 4):
        _say("results incomplete: more than one publisher on "
             + "; ".join(monitor.multiple))
        code = 4
    forged, dropped = monitor.unverified(), dict(monitor.dropped)
    if (forged or dropped) and code in (0, 3, 4):
        _say("results not trusted: messages that do not verify with the graph's key"
             + (" on " + ", ".join(f"{t} ({n})" for t, n in sorted(forged.items()))
                if forged else "")
             + ("; dropped by the nodes: " + ", ".join(f"{k} {n}" for k, n in
                                                       sorted(dropped.items()))
                if dropped else ""))
        code = 4
    text = monitor.summary()
    if text:
        print(text, flush=True)
    if stations:
        _say(f"{len(monitor.site_events())} event(s) analysed; exit status {code}")
    else:
        _say(f"{len(monitor.complete_passes())} pass-by(s) analysed; exit status {code}")
    monitor.close()
    tmp.cleanup()
    return code


def _ns(t):
    """Integer ns of a builtin_interfaces/Time."""
    return int(t.sec) * 1_000_000_000 + int(t.nanosec)


def site_stations(scenario):
    """Return the station codes of a site scenario (``site.stations``), sorted, unique."""
    from railvib_ros.site.world import site_channels
    return tuple(sorted({ch.station for ch in site_channels(scenario)}))


def _graph_key(directory):
    """Give the nodes the launch's key (:mod:`railvib_ros.stream.integrity`); return a line.

    The key file named by ``RAILVIB_GRAPH_KEY`` if set (shared with a recorder or another
    host; checked here), else a new random one in ``directory`` (0700, removed at the end),
    readable by the user only. Raises ConfigError for a bad key file.
    """
    from railvib_ros.config import ConfigError
    from railvib_ros.stream import integrity
    path = os.environ.get(integrity.KEY_ENV, "")
    try:
        key = integrity.load_key(path) if path else None
    except integrity.IntegrityError as exc:
        raise ConfigError(str(exc)) from None
    if key is None:
        path = str(integrity.create_key_file(directory))
        key = integrity.load_key(path)
        os.environ[integrity.KEY_ENV] = path
        return (f"graph key {integrity.fingerprint(key)} made for this launch ({path}, "
                f"readable by this user only): every message is tagged and checked")
    return (f"graph key {integrity.fingerprint(key)} from {integrity.KEY_ENV}={path}: every "
            "message is tagged and checked")


def _supervise(children, monitor, stop, passes, opts, site=False):
    t_start = time.monotonic()
    t_source_done = None
    t_site_done = None
    t_graph = 0.0
    respawned = {}             # node name → monotonic time of its last respawn
    while True:
        monitor.spin(0.05)
        if time.monotonic() - t_graph > 1.0:
            monitor.check_publishers(respawned)
            t_graph = time.monotonic()
        if stop.signum is not None:
            _say(f"{signal.Signals(stop.signum).name}: stopping the nodes")
            return 0
        if passes and len(monitor.complete_passes()) >= passes:
            t_end = time.monotonic() + 0.3      # the other subscribers' copies, too
            while time.monotonic() < t_end:
                monitor.spin(0.05)
            return 0
        if opts.timeout and time.monotonic() - t_start > opts.timeout:
            _say(f"--timeout {opts.timeout:g} s reached: stopping")
            return 0
        for c in children:
            rc = c.poll()
            if rc is None or c.gone:
                continue
            if c.name in _NOT_VITAL and not (opts.respawn and rc != 0):
                # a viewer: the graph goes on without it
                c.gone = True
                _say(f"{c.name} exited with status {rc}: the graph goes on without it")
                continue
            if rc == 0 and site:
                # the world ends with the site; each station after the world's last block
                if c.name in ("vehicle_track", "ground_propagation") \
                        or c.name.startswith("instruments_"):
                    continue
            if rc == 0:
                if c.name == "vehicle_track":   # streamed all its pass-bys
                    if t_source_done is None:
                        t_source_done = time.monotonic()
                    continue
                # a node stops cleanly only when signalled (e.g. Ctrl-C on the terminal)
                _say(f"{c.name} stopped: stopping the graph")
                return 0
            why = f"exited with status {rc}" if rc >= 0 else \
                f"was killed by {signal.Signals(-rc).name}"
            if opts.respawn:
                c.restarts += 1
                _say(f"{c.name} {why}: respawning (restart {c.restarts})")
                c.start()
                respawned[c.name] = time.monotonic()
                continue
            _say(f"{c.name} {why}: stopping the graph")
            return 1
        if site and t_site_done is None and all(
                c.poll() == 0 for c in children
                if c.name == "ground_propagation" or c.name.startswith("instruments_")):
            t_site_done = time.monotonic()
            _say("the site is over (the world and every station finished): stopping in "
                 f"{_SITE_GRACE:g} s")
        if t_site_done is not None and time.monotonic() - t_site_done > _SITE_GRACE:
            return 0
        if t_source_done is not None and time.monotonic() - t_source_done > _RESULT_WAIT:
            _say(f"vehicle_track finished {_RESULT_WAIT:g} s ago but results of "
                 f"{passes - len(monitor.complete_passes())} pass-by(s) are missing")
            return 3


def _stop_all(children):
    """SIGINT every running node, SIGKILL what is left after the grace time.

    SIGINT is repeated every ``_RESEND`` s: a child still in its interpreter's start-up
    ignores it (:func:`_child_setup`) and takes the next one.
    """
    deadline = time.monotonic() + _STOP_GRACE
    while time.monotonic() < deadline:
        running = [c for c in children if c.poll() is None]
        if not running:
            break
        for c in running:
            c.proc.send_signal(signal.SIGINT)
        t_next = min(deadline, time.monotonic() + _RESEND)
        while time.monotonic() < t_next and any(c.poll() is None for c in running):
            time.sleep(0.01)
    code = 0
    for c in children:
        if c.gone:                      # a viewer that ended on its own: reported then
            continue
        try:
            rc = c.proc.wait(max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            _say(f"{c.name} did not stop within {_STOP_GRACE:g} s: its threads' stacks "
                 "follow, then it is killed")
            c.proc.send_signal(signal.SIGUSR1)
            time.sleep(0.5)
            c.proc.kill()
            c.proc.wait()
            code = 1
            continue
        if rc != 0:
            _say(f"{c.name} exited with status {rc}")
            code = 1
    return code


if __name__ == "__main__":
    sys.exit(main())
