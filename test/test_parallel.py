"""railvib_ros.util.parallel: results in order, errors raised, and a signal need not wait."""

import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from railvib_ros.util import parallel as _parallel


def test_thread_map_keeps_the_order_of_the_items():
    items = list(range(23))
    assert _parallel.thread_map(lambda x: x * x, items) == [x * x for x in items]
    assert _parallel.thread_map(lambda x: x, []) == []
    assert _parallel.thread_map(lambda x: -x, [4], workers=2) == [-4]


def test_thread_map_runs_two_items_at_once():
    """Two workers: two items are in progress together (a barrier of two lets them pass).

    Run one after the other, the first would wait at the barrier until its timeout and fail;
    no wall-clock bound is needed (the timeout only ends a broken run).
    """
    import threading
    barrier = threading.Barrier(2, timeout=60.0)

    def meet(_):
        barrier.wait()
        return threading.get_ident()

    idents = _parallel.thread_map(meet, [0, 1, 2, 3], workers=2)
    assert len(set(idents)) == 2


def test_errors_reach_the_caller():
    def f(x):
        if x == 3:
            raise ValueError("item 3")
        return x

    with pytest.raises(ValueError, match="item 3"):
        _parallel.thread_map(f, range(6))
    job = _parallel.Background(np.linalg.inv, np.zeros((2, 2)))
    with pytest.raises(np.linalg.LinAlgError):
        job.result()
    assert _parallel.Background(np.add, 2, 3).result() == 5


@pytest.mark.signals
def test_an_interrupted_caller_does_not_wait_for_the_workers():
    """SIGINT while two workers are in 30 s tasks: the process ends in well under 30 s.

    A ThreadPoolExecutor would wait for both tasks (its context manager and its exit hook
    join the workers); a node stopping during its cold start must not.
    """
    script = textwrap.dedent("""
        import signal, sys, time
        from railvib_ros.util import parallel as _parallel
        signal.setitimer(signal.ITIMER_REAL, 0.3)
        signal.signal(signal.SIGALRM, signal.default_int_handler)
        try:
            _parallel.thread_map(time.sleep, [3600.0, 3600.0, 3600.0])
        except KeyboardInterrupt:
            sys.exit(0)
        sys.exit(3)
    """)
    # a process that waited for its workers would run for an hour: the timeout (no bound
    # on how fast a loaded machine starts Python) tells the two apart
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr


def test_busy_while_a_worker_runs():
    """busy() is what a stopping node asks before it leaves without joining."""
    job = _parallel.Background(time.sleep, 0.3)
    assert _parallel.busy()
    job.result()
    t0 = time.monotonic()
    while _parallel.busy() and time.monotonic() - t0 < 5.0:
        time.sleep(0.01)                # the thread ends just after setting its result
    assert not _parallel.busy()


def test_serial_runs_everything_in_the_callers_thread():
    """Under ``serial()``: no worker thread, the same results and errors; restored after."""
    import threading
    me = threading.current_thread()
    with _parallel.serial():
        assert _parallel.thread_map(lambda x: (x * x, threading.current_thread()),
                                    range(5)) == [(x * x, me) for x in range(5)]
        job = _parallel.Background(threading.current_thread)
        assert job.done() and job.result() is me
        with pytest.raises(np.linalg.LinAlgError):      # raised by result(), as threaded
            _parallel.Background(np.linalg.inv, np.zeros((2, 2))).result()
        with _parallel.serial():                        # nested: still serial
            assert _parallel.Background(threading.current_thread).result() is me
        assert not _parallel.busy()
    assert _parallel.Background(threading.current_thread).result() is not me
