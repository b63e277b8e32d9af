"""SIGINT of the command-line programs: reset when inherited ignored (no ROS).

A program started as a background job of a non-interactive shell (``cmd &`` in a script,
or under a supervisor that does the same) inherits SIGINT *ignored*: POSIX shells run such
jobs with SIGINT and SIGQUIT ignored, and Python then installs no KeyboardInterrupt
handler, so SIGINT would not stop the program at all and it would finish with status 0.
The programs of this package reset SIGINT to Python's default handler (KeyboardInterrupt)
when they start, deliberately: SIGINT is how ``railvib_launch`` stops its nodes, and how a
user, a supervisor or a test stops a run (status 130 for ``railvib_predict`` and
``railvib_study``, 0 for a graph). The price: a Ctrl-C on the terminal of a script that
started one of them with ``&`` (no job control, so in the script's process group) stops it
too; start it with ``setsid`` to keep it out of the terminal's reach.
"""

import contextlib
import signal

__all__ = ["restore_sigint", "raise_would_be_lost", "ignore", "deferred_interrupt",
           "interrupt_deferred"]

_DEFERRED = []


def ignore(signum, frame):
    """Do nothing: a signal handler for signals that must neither stop nor be lost.

    Install it instead of ``SIG_IGN`` from *inside* a signal handler: CPython runs the
    Python handlers of pending signals in signal-number order after clearing their flags,
    and a signal still pending whose handler was meanwhile set to ``SIG_IGN`` is reported
    as "OSError: Signal N ignored due to race condition" (an unraisable error on stderr).
    Outside a handler ``signal.signal`` runs the pending handlers first, so ``SIG_IGN`` is
    safe there.
    """


def raise_would_be_lost(frame):
    """Return True if an exception raised by a signal handler in ``frame`` would be lost.

    A handler runs in whatever frame the main thread is in; in a weakref callback (the
    import system's module-lock ``cb``) or a ``__del__`` an exception is printed as
    "Exception ignored" and dropped. A stop handler that sees True should leave the
    signal armed and wait for the next one (the launcher repeats its SIGINT).
    """
    if frame is None:
        return False
    code = frame.f_code
    return code.co_name == "__del__" or (
        code.co_name == "cb" and code.co_filename.startswith("<frozen importlib"))


@contextlib.contextmanager
def deferred_interrupt():
    """Within it, a stop handler that asks :func:`interrupt_deferred` only records a SIGINT.

    For code that calls back from C: ObsPy's miniSEED writer calls a Python record handler
    through ctypes, and a KeyboardInterrupt raised there is printed as "Exception ignored"
    (a traceback on stderr) and lost. The caller checks for the recorded interrupt after
    the block. Main thread only.
    """
    _DEFERRED.append(True)
    try:
        yield
    finally:
        _DEFERRED.pop()


def interrupt_deferred():
    """Return True inside :func:`deferred_interrupt`: record a SIGINT, do not raise."""
    return bool(_DEFERRED)


def restore_sigint():
    """Make SIGINT raise KeyboardInterrupt if this process inherited it ignored.

    Returns True if the disposition was changed. Call from the main thread.
    """
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)
        return True
    return False
