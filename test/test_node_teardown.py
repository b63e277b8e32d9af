"""A node whose stop stalls still leaves on its own: the teardown watchdog of ``_run.run``.

The stall is made on purpose (a ``close`` that would sleep for an hour, standing for a
middleware teardown that waits on a peer); the node must report it with every thread's
stack and exit with its own status, not wait for the launcher's SIGKILL.
"""

import signal
import subprocess
import sys
import textwrap

import pytest

pytestmark = [pytest.mark.requires_ros]

_NODE = textwrap.dedent("""
    import sys, time
    from railvib_ros.nodes import _ros, _run
    _run.TEARDOWN_LIMIT = 1.0

    class Stalling(_ros.Node):
        def __init__(self, stop):
            super().__init__("stalling_node")
            self.steps = 0

        def step(self):
            # from the loop, not the constructor: a stop now is a stop of a running node
            self.steps += 1
            if self.steps == 1:
                print("ready", flush=True)
            return 0.05

        def close(self):
            time.sleep(3600.0)      # a teardown that waits on something that never comes

    sys.exit(_run.run(Stalling))
""")


@pytest.mark.signals
def test_a_stalled_teardown_is_reported_and_the_node_leaves(ros_env):
    proc = subprocess.Popen([sys.executable, "-c", _NODE], env=ros_env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        for line in proc.stdout:
            if line.strip() == "ready":
                break
        proc.send_signal(signal.SIGINT)
        # a node that waited for its close() would run for an hour: the timeout only ends
        # a broken run, it bounds nothing the test asserts
        out, _ = proc.communicate(timeout=600)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, out
    assert "stop and teardown not done after 1 s" in out, out
    # the stack names the call that stalled
    assert " in close" in out, out


_IMPORT_NODE = textwrap.dedent("""
    import os, signal, sys, time
    from railvib_ros.nodes import _ros, _run

    class Importing(_ros.Node):
        def __init__(self, stop):
            super().__init__("importing_node")
            # a C extension's module init that the stop interrupts: the KeyboardInterrupt
            # raised in it comes out of the import as ImportError (pybind11, rpyutils)
            try:
                if sys.argv[1] == "stop":
                    os.kill(os.getpid(), signal.SIGINT)
                    time.sleep(10.0)
                raise ImportError("initialization failed")
            except KeyboardInterrupt:
                raise ImportError("initialization failed")

    sys.exit(_run.run(Importing))
""")


@pytest.mark.signals
@pytest.mark.parametrize("case, status", [("stop", 0), ("no_stop", 1)])
def test_an_import_a_stop_interrupts_is_a_clean_stop(ros_env, case, status):
    # With a stop, the failed import is the stop's doing: status 0, no traceback. Without
    # one it is a real failure: status 1 and the traceback in the log.
    # the timeout only ends a broken run; it bounds nothing the test asserts
    result = subprocess.run([sys.executable, "-c", _IMPORT_NODE, case], env=ros_env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            timeout=600)
    assert result.returncode == status, result.stdout
    assert ("Traceback" in result.stdout) == (status != 0), result.stdout


def test_teardown_watchdog_ends_a_process_whose_teardown_holds_the_gil():
    """A teardown stuck in C code holding the GIL is ended too.

    Issue 26: over 10 s in destroy_node, the 5 s watchdog thread could not run.

    Stand-in for the stuck C call: a regular expression that backtracks for hours, inside
    one call of the re module (which holds the GIL). The C-level timer of the watchdog
    ends the process 1 s after the limit, with every thread's stack.
    """
    code = ("from railvib_ros.nodes import _run\n"
            "import re\n"
            "w = _run._TeardownWatchdog()\n"
            "w.arm(0.5)\n"
            "re.match(r'(a+)+$', 'a' * 64 + 'b')\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode != 0
    # the stuck frame: re.match (re.py before Python 3.11, re/__init__.py since)
    assert "Timeout" in r.stderr and " in match" in r.stderr, r.stderr[-2000:]


def test_stamp_gate_holds_each_block_until_its_last_sample_and_per_topic():
    """StampGate: a block goes out once the clock reaches its last sample, in order per topic.

    Seen with bench_graph at factor 1: one queue for every topic let the next pass-by's
    velocity blocks wait behind the previous pass-by's analysis blocks (stamped seconds
    later): p95 2.3 s instead of the lead plus a block. Blocks of another topic due later
    must not hold a block that is due.
    """
    import time
    from types import SimpleNamespace as NS
    from railvib_ros.nodes._gate import StampGate

    class Node:
        def create_timer(self, period, cb):
            return None

    class Pub:
        def __init__(self):
            self.out = []

        def publish(self, msg):
            self.out.append((msg.name, time.time_ns()))

    def block(name, t_first_ns, n=100, fs=1000.0):
        return NS(name=name, n_samples=n, sample_rate=fs,
                  header=NS(stamp=NS(sec=t_first_ns // 10**9, nanosec=t_first_ns % 10**9)))

    gate = StampGate(Node(), True)
    gate.shift_ns = 0
    vel, ana = Pub(), Pub()
    now = time.time_ns()
    gate.publish(ana, block("ana_late", now + 10**9))          # due in ~1.1 s
    gate.publish(vel, block("vel_due", now - 2 * 10**8))        # due already
    gate.publish(vel, block("vel_soon", now + 10**8))           # due in ~0.2 s
    gate.publish(vel, block("vel_after", now + 2 * 10**8))      # due in ~0.3 s
    assert [n for n, _ in vel.out] == ["vel_due"] and ana.out == []
    t_end = time.monotonic() + 3.0
    while gate.pending and time.monotonic() < t_end:
        gate.flush()
        time.sleep(0.005)
    assert [n for n, _ in vel.out] == ["vel_due", "vel_soon", "vel_after"]
    assert [n for n, _ in ana.out] == ["ana_late"]
    due = {"vel_soon": now + 10**8, "vel_after": now + 2 * 10**8, "ana_late": now + 10**9}
    for name, t in vel.out[1:] + ana.out:
        assert t >= due[name] + int(99e6), name      # not before its last sample
    assert ana.out[0][1] > vel.out[-1][1]
