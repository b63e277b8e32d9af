"""The process around a node: init, signals, the executor loop and a bounded teardown.

Every node process follows one idiom (Jazzy): ``rclpy.init(args=sys.argv,
signal_handler_options=SignalHandlerOptions.NO)``, its own SIGINT/SIGTERM flag, an
:class:`~rclpy.experimental.EventsExecutor` spun in short slices until the flag is set,
then ``destroy_node()``, ``rclpy.try_shutdown()`` and the context's destruction, all
within :data:`TEARDOWN_LIMIT` s of the stop (a watchdog reports a stall with every
thread's stack and ends the process). Bad ROS arguments are one line and exit status 2
(:func:`init_or_exit`, :func:`check_ros_args`).
"""

import os
import signal
import sys

# the import guard first: without ROS, _ros raises the one ImportError that says what to install
from railvib_ros.nodes._ros import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.signals import SignalHandlerOptions

try:
    from rclpy.experimental import EventsExecutor as _Executor
except ImportError:  # pragma: no cover - older rclpy
    from rclpy.executors import SingleThreadedExecutor as _Executor

from railvib_ros import config
from railvib_ros.util import parallel as _parallel, signals as _signals

__all__ = ["run", "TEARDOWN_LIMIT", "init_or_exit", "set_domain_id", "ros_args_error",
           "check_ros_args"]


class _StopFlag:
    """Set by SIGINT/SIGTERM; the run loop checks it between executor slices.

    While the node is still being built (tables computed, caches read) there is no loop
    to check it: then the signal interrupts the construction at once (KeyboardInterrupt,
    handled as a clean stop).
    """

    def __init__(self):
        self.set = False
        self.signum = None
        self.interrupt = True
        self.watchdog = _TeardownWatchdog()

    def __call__(self, signum, frame):
        self.set = True
        self.signum = signum
        self.watchdog.arm()
        if self.interrupt and _signals.raise_would_be_lost(frame):
            return          # the interrupt would be swallowed here: the next signal raises
        # the first signal is the stop; repeats (the launcher repeats SIGINT until its
        # children are gone) are taken by a no-op now and ignored by the kernel from the
        # teardown on (run's finally), so they cannot interrupt its system calls over and
        # over. Not SIG_IGN here: inside a handler that turns a signal already pending (a
        # SIGTERM to the process group with the launcher's SIGINT) into CPython's "OSError:
        # Signal 15 ignored due to race condition"
        signal.signal(signal.SIGINT, _signals.ignore)
        signal.signal(signal.SIGTERM, _signals.ignore)
        if self.interrupt:
            self.interrupt = False
            raise KeyboardInterrupt


#: s a node may take from its stop (a signal, or its work done) to the end of its teardown
TEARDOWN_LIMIT = 5.0


class _TeardownWatchdog:
    """Ends the process if the stop and teardown of a node take over :data:`TEARDOWN_LIMIT`.

    A node that has been told to stop must go, within the launcher's grace and without its
    SIGKILL, whatever a callback still in progress or the middleware's teardown (DDS
    participant, transports, executor threads) waits on. Past the limit it prints every
    thread's stack (faulthandler) and a warning naming the node, flushes, and leaves with
    ``os._exit(code)``: the stall is reported, its cause is in the stacks.
    """

    def __init__(self):
        import threading
        self.code = 0
        self.name = os.path.basename(sys.argv[0]) if sys.argv else "node"
        self._done = threading.Event()
        self._thread = None

    def arm(self, limit=None):
        """Start counting (once); ``limit`` s, default :data:`TEARDOWN_LIMIT`.

        A second, C-level timer (faulthandler) ends the process 1 s later if this thread
        cannot run at all (the teardown blocked in C code holding the GIL): stacks, then
        exit status 1.
        """
        if self._thread is None:
            import faulthandler
            import threading
            limit = TEARDOWN_LIMIT if limit is None else float(limit)
            faulthandler.dump_traceback_later(limit + 1.0, exit=True)
            self._thread = threading.Thread(target=self._watch, args=(limit,), daemon=True,
                                            name="railvib-teardown-watchdog")
            self._thread.start()

    def disarm(self):
        """Stop counting: the teardown is complete."""
        import faulthandler
        self._done.set()
        faulthandler.cancel_dump_traceback_later()

    def _watch(self, limit):
        if self._done.wait(limit):
            return
        import faulthandler
        print(f"[WARN] [{self.name}]: stop and teardown not done after {limit:g} s: "
              "leaving without waiting for them (every thread's stack follows)",
              file=sys.stderr, flush=True)
        faulthandler.dump_traceback(file=sys.stderr, all_threads=True)
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(self.code)


def ros_args_error(exc):
    """Return the one-line text of an error of ``rclpy.init`` about its arguments, or None.

    rcl refuses unknown ROS arguments, a ``--params-file`` it cannot read or parse, and
    malformed ``-p``/``-r`` items (``UnknownROSArgsError``, ``RCLInvalidROSArgsError``,
    ``RCLError`` "failed to initialize rcl"); the text keeps rcl's own reason (its first
    line, without the C source location).
    """
    name = type(exc).__name__
    if name not in ("UnknownROSArgsError", "RCLInvalidROSArgsError", "RCLError"):
        return None
    if name == "UnknownROSArgsError":
        import ast
        try:
            unknown = " ".join(ast.literal_eval(str(exc)))
        except (ValueError, SyntaxError, TypeError):
            unknown = str(exc)
        return (f"unknown --ros-args argument(s): {unknown} (valid: --params-file FILE, "
                "-p name:=value, -r from:=to, --log-level LEVEL, --enclave NAME)")
    text = " ".join(str(exc).split())
    # rcl appends ", at ./src/rcl/arguments.c:406" and the error state's history
    text = text.split(", at /")[0].split(", at ./")[0]
    return f"invalid --ros-args ({text})"


class _Stderr:
    """Holds what the C libraries write to file descriptor 2 during a call.

    rcl logs an argument error itself, before it raises; :meth:`release` writes the held
    text out after all (the call went well).
    """

    def __enter__(self):
        import tempfile
        sys.stderr.flush()
        self._file = tempfile.TemporaryFile()
        self._saved = os.dup(2)
        os.dup2(self._file.fileno(), 2)
        return self

    def __exit__(self, *exc):
        os.dup2(self._saved, 2)
        os.close(self._saved)
        self._file.seek(0)
        self.text = self._file.read().decode("utf-8", "replace")
        self._file.close()
        return False

    def release(self):
        """Write the held output to stderr (the call went well: its warnings stay)."""
        if self.text:
            sys.stderr.write(self.text)
            sys.stderr.flush()


def _init(context_init, args, **kwargs):
    """Call ``context_init(args=args, **kwargs)``; return the one-line argument error or None.

    rcl's own log line about a bad argument is dropped (the returned line names it);
    anything else it writes is kept.
    """
    with _Stderr() as held:
        try:
            context_init(args=args, **kwargs)
            error = None
        except Exception as exc:  # noqa: BLE001 - rcl's argument errors; others re-raised
            error = exc
    if error is None:
        held.release()
        return None
    text = ros_args_error(error)
    if text is None:
        held.release()
        raise error
    return text


def init_or_exit(prog, ros_args, **kwargs):
    """``rclpy.init`` with ``[prog, *ros_args]``; a bad argument is one line and exit 2.

    ``kwargs`` go to ``rclpy.init`` (the signal handlers are off by default).
    """
    kwargs.setdefault("signal_handler_options", SignalHandlerOptions.NO)
    text = _init(rclpy.init, [prog, *ros_args], **kwargs)
    if text is not None:
        from railvib_ros.cli._args import fail
        raise SystemExit(fail(prog, text))


def check_ros_args(ros_args):
    """Return the one-line error of ``--ros-args ros_args``, or None if rcl accepts them.

    Parsed by rcl itself in a throwaway context (no DDS participant is created), so a
    launcher can refuse bad arguments before it starts any node.
    """
    from rclpy.context import Context
    ctx = Context()
    text = _init(ctx.init, ["railvib", "--ros-args", *ros_args])
    if text is None:
        ctx.try_shutdown()
        ctx.destroy()
    return text


def set_domain_id(parser, domain_id):
    """Set ``ROS_DOMAIN_ID`` from a ``--domain-id`` option (None: keep the environment's).

    A value outside [0, 232] is a parser error (one line, status 2).
    """
    if domain_id is None:
        return
    if not 0 <= domain_id <= 232:
        parser.error(f"--domain-id {domain_id}: must be in [0, 232]")
    os.environ["ROS_DOMAIN_ID"] = str(domain_id)


def _own_options(node_class, args):
    """Answer ``--help``/``--version`` given before ``--ros-args``; return the status or None.

    A node's own command line has no options but these: the rest is ROS's (``--ros-args
    --params-file FILE -p name:=value``). Nothing is started.
    """
    own = list(args[1:])
    if "--ros-args" in own:
        own = own[:own.index("--ros-args")]
    prog = os.path.basename(args[0]) if args else "node"
    if prog in ("-c", ""):
        prog = getattr(node_class, "node_name", node_class.__name__)
    from railvib_ros.cli._args import version_text
    if "--version" in own:
        print(version_text(prog))
        return 0
    if "-h" in own or "--help" in own:
        doc = (sys.modules[node_class.__module__].__doc__ or "").strip()
        print(f"usage: {prog} [--help] [--version] [--ros-args [--params-file FILE] "
              "[-p name:=value ...] [-r __ns:=/NS] ...]\n")
        if doc:
            print(doc + "\n")
        print("Parameters: every one of railvib_ros.config.PARAMETERS (docs/parameters.md); "
              "a scenario file as --ros-args --params-file config/soft_passenger.yaml.")
        return 0
    return None


def _caused_by_interrupt(exc):
    """Return True if ``exc`` was raised from a KeyboardInterrupt (its cause or context)."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        seen.add(id(exc))
        if isinstance(exc, KeyboardInterrupt):
            return True
        exc = exc.__cause__ or exc.__context__
    return False


def run(node_class, args=None):
    """Run one node in this process until SIGINT/SIGTERM or the node is done.

    ``node_class(stop)`` builds the node (``stop`` is the flag object); the node may define
    ``step() -> float | None``: called between executor slices, returning how long the loop
    may wait for events (s) or None when the node has finished its work. ``--help`` and
    ``--version`` (before ``--ros-args``) are answered without starting anything. Returns
    the exit code: 0 on a clean stop, 2 on a configuration error or bad ROS arguments (one
    line), 1 on an unexpected error.
    """
    args = sys.argv if args is None else args
    answered = _own_options(node_class, args)
    if answered is not None:
        return answered
    stop = _StopFlag()
    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    node = None
    executor = None
    code = 0
    try:
        text = _init(rclpy.init, args, signal_handler_options=SignalHandlerOptions.NO)
        if text is not None:
            raise config.ConfigError(text)
        node = node_class(stop)
        stop.interrupt = False
        executor = _Executor()
        executor.add_node(node)
        step = getattr(node, "step", None)
        while not stop.set and rclpy.ok():
            wait = 0.05 if step is None else step()
            if wait is None:
                break
            executor.spin_once(timeout_sec=max(0.0, min(wait, 0.05)))
    except config.ConfigError as exc:
        _log(node, f"configuration error: {exc}")
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception as exc:  # noqa: BLE001 - reported once, then a non-zero exit
        # a stop that lands in a C extension's module initialisation (a node imports its
        # physics lazily) surfaces as ImportError 'initialization failed' (pybind11,
        # rpyutils), one in a class body's __set_name__ as a RuntimeError caused by the
        # KeyboardInterrupt: a stop all the same
        if not (stop.set and (isinstance(exc, ImportError) or _caused_by_interrupt(exc))):
            import traceback
            _log(node, f"failed: {exc!r}\n{traceback.format_exc()}")
            code = 1
    finally:
        # a late SIGINT/SIGTERM (a launcher stopping a node that is already exiting) must
        # not interrupt the teardown (signal.signal first runs the handlers of signals
        # pending: they must not raise here)
        stop.interrupt = False
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        stop.watchdog.code = code
        stop.watchdog.arm()
        if node is not None and hasattr(node, "close"):
            try:
                node.close()
            except Exception as exc:  # noqa: BLE001
                _log(node, f"error while closing: {exc!r}")
        context = node.context if node is not None else None
        if executor is not None:
            executor.shutdown()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        if context is not None:
            # the DDS participant goes here, under the watchdog, not in the garbage
            # collection of the interpreter's exit
            context.destroy()
        stop.watchdog.disarm()
    if _parallel.busy():
        # stopped while a worker computes (a cold start): the node is shut down; end the
        # process now rather than run the C libraries' exit handlers under that worker
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    return code


def _log(node, text):
    if node is not None:
        node.get_logger().error(text)
    else:
        print(f"[ERROR] {text}", file=sys.stderr, flush=True)
