"""Defect profiles, their validation and the kinematic ground truth (railvib_ros.track.defects).

Pure numpy: the profiles against closed forms and an independent geometric construction, the
passage times against the maxima of the sampled profiles (a second route).
"""

import math

import numpy as np
import pytest

from railvib_ros.track.defects import (JOINT_RAMP, RailDip, RailJoint, VoidedSleeper,
                                       WheelFlat, check_defects, passages, straight_range,
                                       wheel_depths)

R = 0.46  # m


def test_rounded_flat_profile_closed_form():
    L = 0.05
    flat = WheelFlat(0, L, start=0.1)
    d = L ** 2 / (16 * R)  # default depth, Newton & Clark (1979)
    assert flat.depth_for(R) == pytest.approx(d, rel=1e-15)
    circ = 2 * math.pi * R
    # centre of the flat, and the same point one and three revolutions later
    for n in (0, 1, 3):
        assert flat.profile(0.1 + L / 2 + n * circ, R) == pytest.approx(d, rel=1e-12)
    # zero outside [start, start + L) and at the leading edge
    s = np.array([0.0, 0.0999, 0.1, 0.1 + L + 1e-6, 0.1 + circ / 2])
    assert np.allclose(flat.profile(s, R), 0.0, atol=1e-18)
    # mean depth over the flat: d/2 (integral of the raised cosine)
    s = np.linspace(0.1, 0.1 + L, 20001)
    mean = np.trapezoid(flat.profile(s, R), s) / L
    assert mean == pytest.approx(d / 2, rel=1e-6)  # trapezoid error O(h^2)


def test_new_flat_is_the_chord_of_the_wheel_circle():
    L = 0.06
    flat = WheelFlat(1, L, shape="new")
    d0 = R - math.sqrt(R ** 2 - L ** 2 / 4)  # sagitta of the chord
    assert flat.depth_for(R) == pytest.approx(d0, rel=1e-14)
    assert d0 == pytest.approx(L ** 2 / (8 * R), rel=2e-3)  # the shallow-chord L^2/(8R)
    # independent construction: intersect rays from the wheel centre with the chord AB
    half = math.asin(L / (2 * R))
    a = np.array([R * math.sin(-half), -R * math.cos(half)])
    b = np.array([R * math.sin(half), -R * math.cos(half)])
    phi = np.linspace(-0.99 * half, 0.99 * half, 41)
    expected = []
    for p in phi:
        ray = np.array([math.sin(p), -math.cos(p)])
        # centre + t ray = a + u (b - a)
        t, _ = np.linalg.solve(np.column_stack([ray, a - b]), a)
        expected.append(R - t)
    s = (phi + half) * R  # tread distance from the leading edge
    assert np.allclose(flat.profile(s, R), expected, rtol=1e-10, atol=1e-15)


def test_rail_dip_and_joint_profiles():
    dip = RailDip(x=2.0, length=1.5, depth=2e-3)
    assert dip.profile(2.0) == pytest.approx(2e-3, rel=1e-15)
    assert np.allclose(dip.profile([2.0 - 0.75, 2.0 + 0.75, 5.0]), 0.0, atol=1e-18)
    x = np.linspace(0.0, 4.0, 40001)
    # integral of d/2 (1 + cos(2 pi u / L)) over |u| <= L/2 is d L / 2
    assert np.trapezoid(dip.profile(x), x) == pytest.approx(2e-3 * 1.5 / 2, rel=1e-6)
    joint = RailJoint(x=-1.0, gap=0.01, dip_angle=0.01)
    # at the joint: V of slope alpha = dip_angle/2 over the ramp, plus the gap's sagitta
    assert joint.profile(-1.0, R) == pytest.approx(0.005 * JOINT_RAMP + 0.01 ** 2 / (8 * R))
    assert joint.profile(-1.0 + 0.2, R) == pytest.approx(0.005 * (JOINT_RAMP - 0.2))
    assert joint.profile(-1.0 - JOINT_RAMP - 1e-3, R) == 0.0


@pytest.mark.parametrize("make, match", [
    (lambda: WheelFlat(0, 0.0), r"wheel_flat\.length = 0\.0 m must be in \(0"),
    (lambda: WheelFlat(0, -0.05), r"wheel_flat\.length = -0\.05 m"),
    (lambda: WheelFlat(0, 0.05, depth=0.0), r"wheel_flat\.depth = 0\.0 m must be in"),
    (lambda: WheelFlat(0, 0.05, depth=-1e-4), r"wheel_flat\.depth"),
    (lambda: WheelFlat(-1, 0.05), r"wheel_flat\.wheelset = -1 must be an integer >= 0"),
    (lambda: WheelFlat(0, 0.05, shape="square"), r"wheel_flat\.shape = 'square'"),
    (lambda: WheelFlat(0, 0.05, depth=1e-4, shape="new"), r"wheel_flat\.depth .*None"),
    (lambda: RailDip(0.0, 0.0, 1e-3), r"rail_dip\.length = 0\.0 m must be in \(0"),
    (lambda: RailDip(0.0, 1.0, -1e-3), r"rail_dip\.depth = -0\.001 m"),
    (lambda: RailJoint(0.0, 0.0, 0.01), r"rail_joint\.gap = 0\.0 m"),
    (lambda: RailJoint(0.0, 0.01, -0.01), r"rail_joint\.dip_angle = -0\.01 rad"),
    (lambda: VoidedSleeper(0.0, 0.0), r"voided_sleeper\.gap = 0\.0 m"),
    (lambda: VoidedSleeper(0.0, -1e-3), r"voided_sleeper\.gap = -0\.001 m"),
])
def test_bad_defect_parameters_name_value_and_range(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_placement_is_checked_against_vehicle_and_run():
    circ, span, v, laps = 36.0, 9.6, 25.0, 4
    ok = check_defects([WheelFlat(3, 0.05), RailDip(0.0, 1.0, 1e-3)], 4, R, span, v, laps,
                       circ)
    assert len(ok) == 2
    with pytest.raises(ValueError, match=r"wheel_flat\.wheelset = 4 must be in \[0, 3\]"):
        check_defects([WheelFlat(4, 0.05)], 4, R, span, v, laps, circ)
    # longer than the circumference 2 pi R = 2.89 m
    with pytest.raises(ValueError, match=r"wheel_flat\.length = 3 m must be in \(0, 2\.89\) m "
                                         r"\(the wheel circ"):
        check_defects([WheelFlat(0, 3.0)], 4, R, span, v, laps, circ)
    with pytest.raises(ValueError, match=r"wheel_flat\.length = 1 m must be in \(0, 0\.92\) m "
                                         r"\(the wheel diam"):
        check_defects([WheelFlat(0, 1.0, shape="new")], 4, R, span, v, laps, circ)
    lo, hi = straight_range(span, v, laps, circ)
    # the lead axle starts at -laps C/2 + span/2 = -67.2 m, 0.1 s at 25 m/s = 2.5 m later
    assert lo == pytest.approx(-72.0 + 4.8 + 2.5)
    assert hi == pytest.approx(72.0 - 4.8 - 2.5)
    with pytest.raises(ValueError, match=r"rail_dip\.x = 70 m must be in \[-64\.2, 64\.2\] m"):
        check_defects([RailDip(70.0, 1.0, 1e-3)], 4, R, span, v, laps, circ)
    with pytest.raises(ValueError, match=r"defects\[0\] = 'flat' must be"):
        check_defects(["flat"], 4, R, span, v, laps, circ)


def test_passage_times_are_the_maxima_of_the_profiles():
    circ, axles, v, laps = 36.0, np.array([0.0, 2.6, 7.0, 9.6]), 20.0, 2
    defects = [WheelFlat(2, 0.04, start=0.3), RailDip(5.0, 0.8, 1e-3)]
    duration = laps * circ / v
    ev = passages(defects, axles, R, v, laps, circ, duration)
    t = np.arange(0.0, duration, 2e-6)
    depth = wheel_depths(defects[:1], t, axles, R, v, laps, circ)[:, 2]
    # second route: the flat's centre is where the sampled profile peaks, once per revolution
    rev = 2 * math.pi * R / v
    flat_t = [e.time for e in ev if e.kind == "wheel_flat"]
    assert len(flat_t) == int((v * duration - 0.3 - 0.02) // (v * rev)) + 1
    for tc in flat_t:
        win = np.abs(t - tc) < 0.25 * rev
        assert t[win][np.argmax(depth[win])] == pytest.approx(tc, abs=4e-6)  # grid 2 us
    depth_dip = wheel_depths(defects[1:], t, axles, R, v, laps, circ)
    dip_ev = sorted((e for e in ev if e.kind == "rail_dip"), key=lambda e: e.wheelset)
    assert [e.wheelset for e in dip_ev] == [0, 1, 2, 3]  # every axle once
    for e in dip_ev:
        assert t[np.argmax(depth_dip[:, e.wheelset])] == pytest.approx(e.time, abs=4e-6)
        assert e.position == 5.0
    # the leading axle reaches the dip first, the others their spacing / speed later
    assert np.allclose(np.diff([e.time for e in dip_ev]), np.diff(axles) / v, atol=1e-12)


def test_events_csv_has_one_row_per_event(tmp_path):
    import csv
    from types import SimpleNamespace

    from railvib_ros.track.defects import Event
    from railvib_ros.io.results import EVENTS_COLUMNS, write_events_csv
    ev = (Event(0.25, -3.5, 2, "wheel_flat", 0, 2.5e5, 0.2504, 0.0, 1.083e5),
          Event(0.5, 1.0, 0, "rail_dip", 1, 1.5e5, 0.5012, 4.0e4, 1.083e5))
    pred = SimpleNamespace(events={"total": ev, "smooth": ()}, digest="abc", version="9")
    with open(write_events_csv(pred, tmp_path / "events.csv"), newline="") as f:
        rows = list(csv.DictReader(f))
    assert tuple(rows[0]) == EVENTS_COLUMNS and len(rows) == 2
    for row, e in zip(rows, ev):
        assert row["excitation"] == "total" and row["kind"] == e.kind
        assert float(row["time_s"]) == e.time and int(row["wheelset"]) == e.wheelset
        assert float(row["peak_force_n"]) == e.peak_force
        assert row["contact_lost"] == str(int(e.min_force <= 0))
