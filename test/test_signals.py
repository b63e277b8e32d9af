"""Where a stop handler must not raise: frames whose exceptions Python drops."""

import sys
import weakref

from railvib_ros.util import signals as _signals


def test_an_exception_raised_in_a_weakref_callback_or_del_is_lost():
    """The frames raise_would_be_lost names are those where Python drops an exception."""
    seen = {}

    class Holder:
        def __del__(self):
            seen["__del__"] = _signals.raise_would_be_lost(sys._getframe())

    h = Holder()
    del h
    assert seen["__del__"] is True
    assert _signals.raise_would_be_lost(sys._getframe()) is False
    assert _signals.raise_would_be_lost(None) is False

    # the import system's module-lock callback is named cb in <frozen importlib._bootstrap>
    def cb(ref):
        seen["cb"] = _signals.raise_would_be_lost(sys._getframe())
    code = cb.__code__.replace(co_filename="<frozen importlib._bootstrap>")
    cb2 = type(cb)(code, cb.__globals__, "cb", None, cb.__closure__)

    class T:
        pass
    t = T()
    r = weakref.ref(t, cb2)
    del t
    assert r() is None and seen["cb"] is True


def test_a_deferred_interrupt_is_recorded_not_raised_and_the_deferral_nests():
    import os
    import signal
    got = []

    def on_sigint(signum, frame):
        got.append(signum)
        if not _signals.interrupt_deferred():
            raise KeyboardInterrupt
    old = signal.signal(signal.SIGINT, on_sigint)
    try:
        with _signals.deferred_interrupt():
            with _signals.deferred_interrupt():
                os.kill(os.getpid(), signal.SIGINT)
            assert _signals.interrupt_deferred()
            os.kill(os.getpid(), signal.SIGINT)
        assert got == [signal.SIGINT, signal.SIGINT]
        assert not _signals.interrupt_deferred()
        raised = False
        try:
            os.kill(os.getpid(), signal.SIGINT)
            for _ in range(1000):       # the handler runs between bytecodes
                pass
        except KeyboardInterrupt:
            raised = True
        assert raised and len(got) == 3
    finally:
        signal.signal(signal.SIGINT, old)
