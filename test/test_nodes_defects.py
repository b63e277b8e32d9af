"""A pass-by with a wheel flat through the live graph: bands and impact ground truth.

The graph (railvib_launch, real processes) streams the ``soft_passenger_wheel_flat``
scenario; the analyser's bands must equal the offline ``predict`` of the same scenario within
0.1 dB, and the ``events`` topic must carry the impacts ``predict`` reports, at its times.
"""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

pytestmark = [pytest.mark.requires_ros, pytest.mark.slow]

HERE = Path(__file__).resolve().parent


def _load_graph_helpers():
    # test_nodes.py holds the Graph/Listener helpers; load it by path (importlib mode)
    spec = importlib.util.spec_from_file_location("_railvib_test_nodes_d", HERE / "test_nodes.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _ns(t):
    return t.sec * 10 ** 9 + t.nanosec


def test_wheel_flat_pass_by_streams_its_impacts(ros_env):
    from railvib_ros.chain import prediction
    from railvib_ros.config import builtin_path, load_scenario
    from railvib_ros.msg import TrackEvent
    h = _load_graph_helpers()
    topics = h._topics("pass_by", "octave_bands")
    topics["events"] = TrackEvent
    lis = h.Listener(topics)
    g = None
    try:
        g = h.Graph(ros_env, "--passes", "1", "--real-time-factor", "0", "--params-file",
                    str(builtin_path("soft_passenger_wheel_flat")))
        rc = g.wait()
        h._assert_clean(g, rc)
        scn = load_scenario("soft_passenger_wheel_flat")
        n_rec = len(scn.receivers.names)
        lis.wait_for(lambda: len(h._final_bands(lis)) >= n_rec and lis.msgs["events"], 10.0,
                     "bands and events")
    finally:
        lis.close()
        if g is not None:
            g.stop()
    (pb,) = lis.msgs["pass_by"]
    assert list(pb.defects) == ["wheel_flat[ws 2, 50 mm rounded]"]
    # offline: the same scenario (pass-by 0 has the base seed), the streamed excitation
    scn0 = h.load_scenario_from_text(pb.config_yaml)
    assert scn0.defects() == scn.defects()  # (the launcher's --passes etc. change the digest)
    pred = prediction.predict(scn0, excitations=["total"], velocity=False)
    truth = pred.events["total"]
    events = sorted(lis.msgs["events"], key=lambda m: m.index)
    # ~50 impacts: one per revolution of the 0.46 m wheel over 4 laps of 36 m
    assert len(truth) > 40
    assert [m.index for m in events] == list(range(len(truth)))
    assert all(m.n_events == len(truth) and m.pass_by_id == pb.id for m in events)
    t0 = _ns(pb.start_time)
    for m, e in zip(events, truth):
        assert (m.kind, m.wheelset, m.defect) == (e.kind, e.wheelset, e.defect)
        # stamps are the pass-by start plus the event time, rounded to the nanosecond
        assert abs(_ns(m.header.stamp) - t0 - e.time * 1e9) <= 1.0
        assert m.time_from_start == e.time
        assert abs(_ns(m.peak_time) - t0 - e.peak_time * 1e9) <= 1.0
        # another process's run of the same model: equal to rounding (re-associated sums
        # of the compiled kernel may differ by a few ulp between processes)
        assert m.peak_force == pytest.approx(e.peak_force, rel=1e-12)
        assert m.min_force == pytest.approx(e.min_force, rel=1e-12, abs=1e-9)
        assert m.position == e.position and m.contact_lost == e.contact_lost
    # the analyser's bands equal predict's within 0.1 dB at every receiver
    ref = pred.bands["total"]
    got = {m.receiver: m for m in h._final_bands(lis)}
    diffs = []
    for j, name in enumerate(scn.receivers.names):
        diffs.append(np.max(np.abs(np.array(got[name].levels) - ref.levels[:, j])))
    assert max(diffs) < 0.1, diffs
    print(f"wheel flat: {len(events)} impacts on events; analyser vs predict max "
          f"|difference| {max(diffs):.2e} dB; peak {max(e.peak_force for e in truth):.4g} N")
