"""The graph's assessment: Assessment messages equal the offline values; alarms on /diagnostics.

One pass-by of the default scenario (residential area, day; receivers at 0, 8, 16, 32 m) at
real-time factor 0: the analyser's Assessment messages must equal
:func:`railvib_ros.analysis.assessment.evaluate` of the offline chain's velocity of the same forces
(the streamed velocity equals it to 1e-6 rms, test_nodes), and /diagnostics must carry one
status per receiver with the same level plus the node's health.
"""

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from railvib_ros.nodes._probe import Listener

pytestmark = [pytest.mark.requires_ros, pytest.mark.slow]

BIN = Path(sys.executable).parent


def _exe(name):
    path = BIN / name
    return str(path) if path.exists() else shutil.which(name)


#: DIN 4150-3:2016 Table 1 line 2 (dwellings), mm/s at 1, 10, 50, 100 Hz, linear between
#: and held beyond; typed here from the standard's table, not taken from the package.
_DIN4150_3_LINE_2 = ((1.0, 10.0, 50.0, 100.0), (5.0, 5.0, 15.0, 20.0))
#: FTA 2018 Table 6-3, category 2 (residential), frequent events: 72 VdB.
_FTA_CAT2_FREQUENT = 72.0


def _expected_level(m, a_u, a_o, night):
    """Return the alarm level of an Assessment from its published values and thresholds.

    The analyser's rules (assessment.alarm_* at their defaults) applied by hand: ERROR if
    PPV exceeds the DIN 4150-3 line 2 at the published dominant frequency or KB_Fmax > A_o;
    WARN if KB_Fmax > A_u, at night a Takt maximum above 0.6 (DIN 4150-2: investigate), or
    the VdB above the FTA criterion; else OK. ``a_u``, ``a_o`` from DIN 4150-2 Table 1.
    """
    f = m.dominant_frequency if m.dominant_frequency > 0 else m.dominant_frequency_fft
    line = np.interp(f, *_DIN4150_3_LINE_2) * 1e-3
    if m.peak_particle_velocity > line or m.kb_fmax > a_o:
        return 2
    if (m.kb_fmax > a_u or (night and max(m.kb_fti) > 0.6)
            or m.vdb_max > _FTA_CAT2_FREQUENT):
        return 1
    return 0


def _utc_period(t):
    """'day' (06:00 <= UTC time of day < 22:00) or 'night', by the standard library."""
    import datetime
    hour = datetime.datetime.fromtimestamp(t, datetime.timezone.utc).hour
    return "day" if 6 <= hour < 22 else "night"


def _run_graph(ros_env, args, n_receivers, timeout, namespace="", n_messages=None):
    """Run ``railvib_launch args`` to its end; return the Listener of its results.

    Checks status 0 and no traceback; waits for ``n_messages`` (default ``n_receivers``)
    Assessment messages and a /diagnostics array of a status per receiver plus the health
    status.
    """
    from diagnostic_msgs.msg import DiagnosticArray
    from railvib_ros.msg import Assessment, PassBy
    lis = Listener({"assessment": Assessment, "/diagnostics": DiagnosticArray,
                    "pass_by": PassBy}, namespace=namespace)
    proc = subprocess.Popen([_exe("railvib_launch"), *args], env=ros_env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        out, _ = proc.communicate(timeout=timeout)
        assert proc.returncode == 0, out[-5000:]
        assert "Traceback" not in out, out[-5000:]
        lis.wait_for(lambda: len(lis.msgs["assessment"]) >= (n_messages or n_receivers),
                     10.0, "assessment messages")
        lis.wait_for(lambda: any(len(a.status) == n_receivers + 1 and a.status[0].values
                                 for a in lis.msgs["/diagnostics"]), 10.0, "diagnostics")
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
        lis.close()
    return lis


def test_graph_assessment_matches_offline_and_alarms_on_diagnostics(ros_env):
    from diagnostic_msgs.msg import DiagnosticStatus
    from railvib_ros.analysis import assessment
    from railvib_ros.chain import hybrid
    from railvib_ros.config import load_scenario

    lis = _run_graph(ros_env, ["--passes", "1", "--real-time-factor", "0"], 4, 180.0)
    scn = load_scenario(None)
    names = list(scn.receivers.names)
    chain = hybrid.Chain(scn)
    rec = chain.force_record("total")
    v_off = chain.velocity(rec)                    # downward positive; the stream is z-up
    # the record's first sample is at the PassBy's start: Takte on that (site) clock
    pb = next(p for p in lis.msgs["pass_by"] if p.id == 0)
    t0 = pb.start_time.sec + pb.start_time.nanosec * 1e-9
    ev = assessment.evaluate(-v_off, rec.fs, scn.assessment, t0=t0)
    r = ev.assessment
    got = {m.receiver: m for m in lis.msgs["assessment"] if m.pass_by_id == 0}
    assert sorted(got) == sorted(names)
    k0 = int(t0 // 30.0)                           # the Takt holding the first sample
    # the streamed velocity differs from the offline one by < 1e-6 (rms, relative): the
    # quantities agree to 1e-5; the frequencies to 1e-4 (a zero crossing moves by the
    # velocity's difference over its slope)
    for j, name in enumerate(names):
        m = got[name]
        assert m.complete and m.config_digest
        assert m.kb_fmax == pytest.approx(r.kb_fmax[j], rel=1e-5)
        np.testing.assert_allclose(m.kb_fti, r.kb_fti[:, j], rtol=1e-5)
        assert m.peak_particle_velocity == pytest.approx(r.ppv[j], rel=1e-5)
        assert m.dominant_frequency == pytest.approx(r.dominant_frequency[j], rel=1e-4)
        assert m.din4150_3_line == pytest.approx(r.din4150_3_line[j], rel=1e-4)
        assert m.vdb_max == pytest.approx(r.vdb[j], abs=1e-4)
        assert m.vdv_b == pytest.approx(r.vdv_b[j], rel=1e-5)
        # one pass-by so far: the running values are this pass-by's
        assert m.vdv_b_total == pytest.approx(m.vdv_b, rel=1e-12)
        assert m.takte_total == r.kb_fti.shape[0]
        assert (m.a_u, m.a_o, m.a_r) == (ev.a_u, ev.a_o, ev.a_r)
        assert m.level == ev.level[j]
        assert list(m.warnings) == []                # 25 m/s: below c_R = 112 m/s
        # Takte on the site clock: the first starts at a multiple of 30 s at or before t0
        assert (m.takt_start.sec, m.takt_start.nanosec) == (30 * k0, 0)
        assert m.period == "day"                                  # assessment.period
        assert m.site_period == _utc_period(t0)                   # running values: clock
        # residential (area 4) by day, rail: A_u 0.15, A_o 3 (DIN 4150-2 Table 1)
        assert (m.a_u, m.a_o) == (0.15, 3.0)
        assert m.level == _expected_level(m, 0.15, 3.0, night=False)
    # the default case spans the levels (KB_Fmax about 4 at 0 m, 0.4 at 8 m, < 0.15 at 16
    # and 32 m), so the rules above are exercised at every level
    assert {got[n].level for n in names} == {0, 1, 2}
    last = [a for a in lis.msgs["/diagnostics"] if len(a.status) == 5 and a.status[0].values]
    statuses = {s.hardware_id: s for s in last[-1].status}
    assert sorted(statuses) == sorted(names + ["analyser"])
    for name in names:
        assert statuses[name].level == bytes([got[name].level])
        values = {kv.key: kv.value for kv in statuses[name].values}
        assert float(values["kb_fmax"]) == pytest.approx(got[name].kb_fmax, rel=1e-3)
    assert statuses["analyser"].level == DiagnosticStatus.OK
    assert {kv.key: kv.value for kv in statuses["analyser"].values}["blocks_lost"] == "0"
    # published every second, not only after the pass-by
    assert len(lis.msgs["/diagnostics"]) >= 2


def test_running_values_roll_over_at_22h_on_the_site_clock(ros_env):
    """The site's running values start the night at 22:00, in the graph (DIN 4150-2 6.4).

    stream.start_time puts the simulated clock, and so the stamps, at 21:58:00 UTC; two
    pass-bys (real-time factor 0) 120 s apart: the first lies before 22:00, in the day that
    began at 06:00 UTC, the second after it, in the night from 22:00 UTC, whose running
    values hold its own Takte only. Times by the standard library (datetime), the running
    values by hand from the published Takt maxima (DIN 4150-2: KB_FTi < 0.1 as 0; KB_FTr
    over T_r = 8 h at night).
    """
    import datetime
    utc = datetime.timezone.utc
    t06 = datetime.datetime(2026, 12, 17, 6, 0, 0, tzinfo=utc).timestamp()
    t22 = datetime.datetime(2026, 12, 17, 22, 0, 0, tzinfo=utc).timestamp()
    lis = _run_graph(ros_env, ["--passes", "2", "--real-time-factor", "0", "--ros-args",
                               "-p", "stream.start_time:='2026-12-17T21:58:00Z'",
                               "-p", "stream.pass_interval:=120.0"], 4, 240.0,
                     n_messages=8)

    def seconds(st):
        return st.sec + st.nanosec * 1e-9
    pbs = {p.id: p for p in lis.msgs["pass_by"]}
    assert seconds(pbs[0].start_time) == t22 - 120.0           # the given start time
    assert seconds(pbs[0].end_time) < t22 <= seconds(pbs[1].start_time)
    got = {(m.pass_by_id, m.receiver): m for m in lis.msgs["assessment"]}
    names = sorted({m.receiver for m in got.values()})
    assert len(names) == 4 and len(got) == 8
    for name in names:
        day, night = got[0, name], got[1, name]
        assert (day.site_period, seconds(day.site_period_start)) == ("day", t06)
        assert (night.site_period, seconds(night.site_period_start)) == ("night", t22)
        # the night's running values are the second pass-by's alone
        fti = np.asarray(night.kb_fti)
        assert night.takte_total == fti.size
        kept = np.where(fti < 0.1, 0.0, fti)
        assert night.kb_ftm_total == pytest.approx(np.sqrt(np.mean(kept ** 2)), rel=1e-9)
        assert night.kb_ftr_total == pytest.approx(np.sqrt(30.0 * np.sum(kept ** 2)
                                                           / 28800.0), rel=1e-9)
        assert night.vdv_b_total == pytest.approx(night.vdv_b, rel=1e-12)
        # by day, the first pass-by's own Takte over 16 h
        fti0 = np.asarray(day.kb_fti)
        kept0 = np.where(fti0 < 0.1, 0.0, fti0)
        assert day.takte_total == fti0.size
        assert day.kb_ftr_total == pytest.approx(np.sqrt(30.0 * np.sum(kept0 ** 2)
                                                         / 57600.0), rel=1e-9)


def test_lost_block_warns_on_node_health_and_night_limits_apply(ros_env):
    """A dropped block makes the stream-health status WARN; at night the rail values apply.

    Fault injection (stream.drop_block); night, surface railway: A_o = 0.6 in every area
    category (DIN 4150-2 6.5.3.4).
    """
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from railvib_ros.msg import Assessment

    lis = Listener({"/diagnostics": DiagnosticArray, "assessment": Assessment},
                   namespace="/site_b")
    proc = subprocess.Popen([_exe("railvib_launch"), "--passes", "1", "--real-time-factor",
                             "0", "--ros-args", "-r", "__ns:=/site_b", "-p",
                             "stream.drop_block:=3", "-p", "assessment.period:=night"],
                            env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)
    try:
        out, _ = proc.communicate(timeout=180.0)
        assert proc.returncode == 0, out[-5000:]
        lis.wait_for(lambda: len(lis.msgs["assessment"]) >= 4, 10.0, "assessment messages")
        lis.wait_for(lambda: any(a.status and a.status[0].values
                                 for a in lis.msgs["/diagnostics"]), 10.0, "diagnostics")
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
        lis.close()
    got = {m.receiver: m for m in lis.msgs["assessment"]}
    assert all(not m.complete for m in got.values())
    # residential at night: A_u 0.1 (DIN 4150-2 Table 1), A_o 0.6 (surface railway, 6.5.3.4)
    assert {(m.a_u, m.a_o) for m in got.values()} == {(0.1, 0.6)}
    for m in got.values():
        assert m.period == "night"
        assert m.level == _expected_level(m, 0.1, 0.6, night=True), m.receiver
    # the night limits raise a receiver that is OK by day (KB_Fmax between 0.1 and 0.15 at
    # 16 m): at least one WARN below the ERROR at 0 m
    assert {m.level for m in got.values()} >= {1, 2}
    last = [a for a in lis.msgs["/diagnostics"] if a.status and a.status[0].values][-1]
    health = {s.hardware_id: s for s in last.status}["analyser"]
    assert health.level == DiagnosticStatus.WARN
    assert "lost blocks" in health.message
    # the one dropped force block is missing from both streams the analyser takes
    assert {kv.key: kv.value for kv in health.values}["blocks_lost"] == "2"


def test_three_component_assessment_is_the_max_over_components_as_offline(ros_env, tmp_path):
    """receivers.components = [x, y, z]: the Assessment and /diagnostics on all components.

    The published values equal :func:`railvib_ros.analysis.assessment.evaluate_components` of the
    offline chain's three components of the same forces (streamed velocity within 1e-6 rms,
    test_nodes), and the per-component KB_Fmax equal the single-channel evaluation of each
    component; the PPV comes with that component's frequency.
    """
    import yaml
    from railvib_ros.analysis import assessment
    from railvib_ros.chain import hybrid
    from railvib_ros.config import builtin_path, load_scenario

    doc = yaml.safe_load(Path(builtin_path("soft_passenger")).read_text())
    # two receivers keep a cold start's ground evaluation short; at 4 m the lateral (y)
    # component has the largest PPV and KB_Fmax, at 16 m the PPV is y's, the KB_Fmax z's
    # (offline, this scenario: PPV x, y, z 0.72, 1.99, 1.42 and 0.12, 0.34, 0.27 mm/s;
    # KB_Fmax 0.27, 0.61, 0.55 and 0.052, 0.117, 0.130)
    next(iter(doc.values()))["ros__parameters"]["receivers"] = {
        "names": ["geophone_04m", "geophone_16m"], "x": [0.0, 0.0], "y": [4.0, 16.0],
        "z": [0.0, 0.0], "components": ["x", "y", "z"]}
    params = tmp_path / "xyz.yaml"
    params.write_text(yaml.safe_dump(doc, sort_keys=False))
    lis = _run_graph(ros_env, ["--params-file", str(params), "--passes", "1",
                               "--real-time-factor", "0", "--ros-args", "-r", "__ns:=/site_c"],
                     2, 240.0, namespace="/site_c")
    scn = load_scenario(str(params))
    names = list(scn.receivers.names)
    chain = hybrid.Chain(scn)
    rec = chain.force_record("total")
    v = chain.split_channels(chain.velocity(rec), axis=1)        # core signs, z down
    v3 = np.stack([v["x"], v["y"], -v["z"]], axis=-1)             # the stream's: z up
    pb = next(p for p in lis.msgs["pass_by"] if p.id == 0)
    t0 = pb.start_time.sec + pb.start_time.nanosec * 1e-9           # Takte on this clock
    ce = assessment.evaluate_components(v3, rec.fs, scn.assessment, ("x", "y", "z"), t0=t0)
    r = ce.max.assessment
    got = {m.receiver: m for m in lis.msgs["assessment"] if m.pass_by_id == 0}
    assert sorted(got) == sorted(names)
    # tolerances as in the vertical test above (streamed velocity within 1e-6 rms)
    for j, name in enumerate(names):
        m = got[name]
        assert list(m.components) == ["x", "y", "z"]
        single = [assessment.evaluate(v3[:, :, c], rec.fs, scn.assessment).assessment
                  for c in range(3)]
        kb = np.array([s.kb_fmax[j] for s in single])
        ppv = np.array([s.ppv[j] for s in single])
        np.testing.assert_allclose(m.kb_fmax_components, kb, rtol=1e-5)
        np.testing.assert_allclose(m.ppv_components, ppv, rtol=1e-5)
        top = "xyz"[int(np.argmax(ppv))]
        assert m.ppv_component == ce.ppv_component[j] == top
        assert m.kb_fmax_component == ce.kb_fmax_component[j] == "xyz"[int(np.argmax(kb))]
        assert m.kb_fmax == pytest.approx(kb.max(), rel=1e-5)
        assert m.peak_particle_velocity == pytest.approx(ppv.max(), rel=1e-5)
        assert m.dominant_frequency == pytest.approx(
            single["xyz".index(top)].dominant_frequency[j], rel=1e-4)
        assert m.dominant_frequency_fft == pytest.approx(r.dominant_frequency_fft[j],
                                                         rel=1e-4)
        assert m.din4150_3_line == pytest.approx(r.din4150_3_line[j], rel=1e-4)
        np.testing.assert_allclose(m.kb_fti, r.kb_fti[:, j], rtol=1e-5)
        assert m.vdv_b == pytest.approx(r.vdv_b[j], rel=1e-5)
        assert m.level == ce.max.level[j]
        assert m.complete
    # the maxima come from a horizontal component, and from different ones at 16 m (else
    # this test would not test the maximum)
    assert (got["geophone_04m"].ppv_component, got["geophone_04m"].kb_fmax_component) == (
        "y", "y")
    assert (got["geophone_16m"].ppv_component, got["geophone_16m"].kb_fmax_component) == (
        "y", "z")
    last = [a for a in lis.msgs["/diagnostics"] if len(a.status) == 3 and a.status[0].values]
    statuses = {s.hardware_id: s for s in last[-1].status}
    for name in names:
        assert statuses[name].level == bytes([got[name].level])
        values = {kv.key: kv.value for kv in statuses[name].values}
        assert float(values["kb_fmax"]) == pytest.approx(got[name].kb_fmax, rel=1e-3)
        assert values["ppv_component"] == got[name].ppv_component


def test_trans_rayleigh_train_is_warned_in_every_result_and_on_diagnostics(ros_env):
    """A train faster than the ground's Rayleigh speed: the warning rides on the results.

    Default ground (top layer cp 240, cs 120 m/s: c_R = 112 m/s by
    :func:`railvib_ros.ground.rayleigh.rayleigh_speed`, itself tested against the Poisson solid's
    closed form in test_cli_errors) and 120 m/s: every OctaveBands, VibrationMetrics and
    Assessment carries the scenario's warning, and the analyser's health on /diagnostics is
    WARN with it, while the run itself succeeds (a warning, not an error).
    """
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from railvib_ros.config import load_scenario
    from railvib_ros.msg import Assessment, OctaveBands, VibrationMetrics
    from railvib_ros.ground.rayleigh import rayleigh_speed

    expected = list(load_scenario(None, {"simulation.speed": 120.0}).warnings)
    c_r = rayleigh_speed(240.0, 120.0)
    assert 110.0 < c_r < 120.0 and len(expected) == 1 and f"{c_r:.1f} m/s" in expected[0]
    lis = Listener({"octave_bands": OctaveBands, "metrics": VibrationMetrics,
                    "assessment": Assessment, "/diagnostics": DiagnosticArray},
                   namespace="/site_r")
    proc = subprocess.Popen([_exe("railvib_launch"), "--passes", "1", "--real-time-factor",
                             "0", "--ros-args", "-r", "__ns:=/site_r", "-p",
                             "simulation.speed:=120.0"], env=ros_env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    try:
        out, _ = proc.communicate(timeout=180.0)
        assert proc.returncode == 0, out[-5000:]
        assert "Traceback" not in out, out[-5000:]
        lis.wait_for(lambda: len(lis.msgs["assessment"]) >= 4, 10.0, "assessment messages")
        lis.wait_for(lambda: any(s.hardware_id == "analyser" and s.level == DiagnosticStatus.WARN
                                 for a in lis.msgs["/diagnostics"] for s in a.status),
                     10.0, "a WARN health status")
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
        lis.close()
    assert "exceeds the ground's Rayleigh wave speed" in out         # the node logs too
    for topic in ("octave_bands", "metrics", "assessment"):
        assert lis.msgs[topic], topic
        for m in lis.msgs[topic]:
            assert list(m.warnings) == expected, topic
    health = [s for a in lis.msgs["/diagnostics"] for s in a.status
              if s.hardware_id == "analyser"][-1]
    assert health.level == DiagnosticStatus.WARN
    assert f"model: {expected[0]}" in health.message
    assert {kv.key: kv.value for kv in health.values}["warnings"] == expected[0]
