"""Two-core parallelism on daemon threads that a stop signal does not have to wait for.

The heavy work here (BLAS products, numpy ufuncs, numba ``nogil`` kernels) releases the GIL,
so threads give both cores without pickling. ``concurrent.futures.ThreadPoolExecutor`` is
not used because its workers are joined at interpreter exit and its context manager waits
for every queued task: a SIGINT during a multi-second task (a node building its ground
responses) would then wait for the task. These workers are daemon threads and the caller
waits on an event that a signal interrupts, so an interrupted caller returns at once and the
abandoned work ends with the process. Nothing a worker computes is published or written to
the cache unless the caller receives it.

Inside ``with serial():`` (a context variable, so only the calling thread's context) both
run in the caller's thread instead: where the parallelism is elsewhere, as in a campaign
whose workers each run one item on one core, threads within an item only contend for the
cores the other workers use.
"""

import contextlib
import contextvars
import itertools
import threading

__all__ = ["Background", "busy", "serial", "thread_map"]

_THREAD_NAME = "railvib-worker"
_SERIAL = contextvars.ContextVar("railvib_serial", default=False)


@contextlib.contextmanager
def serial():
    """Run :class:`Background` and :func:`thread_map` in the calling thread while inside."""
    token = _SERIAL.set(True)
    try:
        yield
    finally:
        _SERIAL.reset(token)


def busy():
    """Return True while a worker of this module is still running (e.g. abandoned on a stop).

    A process that ends then should leave with ``os._exit`` after flushing its output:
    the interpreter does not join daemon threads, but the C libraries' exit handlers
    (LLVM's, for a numba compilation) would run under them.
    """
    return any(t.name == _THREAD_NAME and t.is_alive() for t in threading.enumerate())


class Background:
    """Run ``func(*args)`` on a daemon thread; :meth:`result` waits for it (interruptible).

    Under :func:`serial`, ``func`` runs at once in the caller's thread.
    """

    def __init__(self, func, *args):
        self._done = threading.Event()
        self._value = None
        self._error = None
        if _SERIAL.get():
            try:
                self._value = func(*args)
            except Exception as exc:  # noqa: BLE001 - re-raised by result(), as threaded
                self._error = exc
            self._done.set()
            return

        def target():
            try:
                self._value = func(*args)
            except BaseException as exc:  # noqa: BLE001 - re-raised in the caller
                self._error = exc
            finally:
                self._done.set()

        threading.Thread(target=target, daemon=True, name=_THREAD_NAME).start()

    def done(self):
        """Return True once the function has returned or raised."""
        return self._done.is_set()

    def result(self):
        """Return the value, or raise what the function raised."""
        # a timed wait in a loop: the main thread handles signals between the waits
        while not self._done.wait(0.1):
            pass
        if self._error is not None:
            raise self._error
        return self._value


def thread_map(func, items, workers=2):
    """Return ``[func(x) for x in items]``, computed by up to ``workers`` daemon threads.

    Items are handed out in order to whichever worker is free, so put the costly ones
    first. With one item or one worker, or under :func:`serial`, the call runs in the
    caller's thread. The first exception raised by ``func`` is raised here; the other
    items are then skipped.
    """
    items = list(items)
    n = 1 if _SERIAL.get() else min(int(workers), len(items))
    if n <= 1:
        return [func(x) for x in items]
    out = [None] * len(items)
    counter = itertools.count()
    lock = threading.Lock()
    failed = threading.Event()

    def work():
        while not failed.is_set():
            with lock:
                i = next(counter)
            if i >= len(items):
                return
            try:
                out[i] = func(items[i])
            except BaseException:
                failed.set()
                raise

    jobs = [Background(work) for _ in range(n)]
    for job in jobs:
        job.result()
    return out
