"""vehicle_track's site mode (nodes/_site_traffic.SiteTraffic) driven on a fake clock.

No processes, no DDS: the publishers record, the trains' computation is a stub, the wall
clock is a variable. What the stream must do is known without the code: every train of
the timetable announced once, in order, at its time, with all its blocks, each train
computed once.
"""

import types

import numpy as np
import pytest

pytestmark = pytest.mark.requires_ros


class _Pub:
    def __init__(self):
        self.msgs = []

    def publish(self, msg):
        self.msgs.append(msg)

    def wait_for_all_acked(self, timeout):
        return True


def test_every_train_of_the_timetable_streamed_once_and_computed_once(monkeypatch):
    """site_demo's timetable (6 trains over 600 s, 60 s lookahead): all 6, in order.

    Regression: the train being streamed was prefetched again (computed twice), its
    duplicate jobs filled the two slots for ever, and the third train's job was never
    started (KeyError 2 at ~137 s of the live site_demo).
    """
    from railvib_ros import stream
    from railvib_ros.nodes import _site_traffic as st
    times = [40.0, 130.0, 215.0, 310.0, 420.0, 520.0]
    fs, n_t, block = 1000.0, 2500, 100          # a train: 2.5 s of forces, 25 blocks
    now = {"t": 0.0}
    monkeypatch.setattr(st, "time", types.SimpleNamespace(time=lambda: now["t"],
                                                          monotonic=lambda: now["t"]))
    monkeypatch.setattr(st, "pass_by_message", lambda truth, epoch: truth.index)
    monkeypatch.setattr(st, "track_event_messages", lambda truth, epoch: [])
    computed = []

    def compute(k):
        computed.append(k)
        truth = types.SimpleNamespace(index=k, start=times[k], sample_rate=fs)
        return truth, np.zeros((n_t, 3)), [0.0, 0.6, 1.2], [0.0]

    traffic = st.SiteTraffic.__new__(st.SiteTraffic)
    pub_pass, pub_forces = _Pub(), _Pub()
    traffic.__dict__.update(
        node=types.SimpleNamespace(get_logger=lambda: types.SimpleNamespace(
            info=lambda text: None)),
        scenario=types.SimpleNamespace(values={"site.duration": 600.0}),
        stop=types.SimpleNamespace(set=False), pub_pass=pub_pass, pub_forces=pub_forces,
        pub_events=_Pub(), duration=600.0, trains=[types.SimpleNamespace(time=t)
                                                   for t in times],
        rtf=1.0, block=block, counters=stream.Counters("pass_bys", "blocks_published"),
        epoch_ns=0, clock=stream.SimClock(1.0, wall_epoch=0.0, sim_epoch=0.0), k=0,
        current=None, _jobs={}, finished=False, _t_log=0.0, _compute=compute)
    announced_at = []
    from railvib_ros.util import parallel as _parallel
    with _parallel.serial():               # the jobs run in line: no thread timing
        while now["t"] < 700.0:
            n_before = len(pub_pass.msgs)
            if traffic.step() is None:
                break
            if len(pub_pass.msgs) > n_before:
                announced_at.append(now["t"])
            now["t"] += 0.01
    assert traffic.finished
    assert pub_pass.msgs == list(range(len(times)))
    assert sorted(computed) == list(range(len(times)))      # each train once
    assert np.allclose(announced_at, times, atol=0.011)
    assert [m.pass_by_id for m in pub_forces.msgs] == \
        [k for k in range(len(times)) for _ in range(n_t // block)]
