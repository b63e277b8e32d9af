"""Say what a slow step is doing: a notice on stderr once it has taken more than 2 s.

The expensive work of a first run (numba compiling the track kernel, the ground tables
before they are cached) would otherwise leave a program silent for tens of seconds. A
step wrapped in :func:`slow_step` prints ``railvib_ros: <what> ...`` if it is still running
after :data:`AFTER` s, and ``railvib_ros: <what>: done in X s`` when it ends; a fast step
(a cache hit, a warm kernel) prints nothing. No ROS, no logging configuration: plain
stderr, which the launcher passes through from its nodes.
"""

import contextlib
import sys
import threading
import time

__all__ = ["AFTER", "slow_step"]

#: s after which a step that is still running says what it is doing
AFTER = 2.0


@contextlib.contextmanager
def slow_step(what, after=None, stream=None):
    """Context manager: print ``what`` if the block runs longer than ``after`` s.

    ``what`` is a short present-tense description ("compiling the vehicle/track kernel
    with numba, once per installation"). Thread-safe; prints at most two lines.
    """
    after = AFTER if after is None else float(after)
    out = stream if stream is not None else sys.stderr
    t0 = time.perf_counter()
    said = threading.Event()

    def say():
        said.set()
        print(f"railvib_ros: {what} ...", file=out, flush=True)

    timer = threading.Timer(after, say)
    timer.daemon = True
    timer.start()
    try:
        yield
    finally:
        timer.cancel()
        if said.is_set():
            print(f"railvib_ros: {what}: done in {time.perf_counter() - t0:.1f} s",
                  file=out, flush=True)
