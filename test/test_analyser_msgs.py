"""The analyser's health policy and the sentinels of its messages, without a graph.

The policy is checked against the rules the analyser's documentation states (ERROR over
WARN over OK, each reason named); the sentinels against the definitions in msg/: a record
without energy (all zero) has levels of 10 lg 0 = -inf and no zero crossing, so its
messages must carry the documented -999 dB and -1, and no field may be NaN or infinite.
"""

import math

import numpy as np
import pytest

pytestmark = pytest.mark.requires_ros


def test_health_policy_error_over_warn_over_ok_naming_each_reason():
    from diagnostic_msgs.msg import DiagnosticStatus
    from railvib_ros.nodes.analyser import health
    level = {0: DiagnosticStatus.OK, 1: DiagnosticStatus.WARN, 2: DiagnosticStatus.ERROR}
    assert health({}, "", ()) == (0, "streams complete")
    lv, msg = health({}, "gap,stale", ())
    assert level[lv] == DiagnosticStatus.WARN and msg == "the last pass-by lost blocks"
    lv, msg = health({}, "stale", ())
    assert level[lv] == DiagnosticStatus.WARN and "incomplete (stale)" in msg
    lv, msg = health({}, "", ("train faster than the Rayleigh wave",))
    assert level[lv] == DiagnosticStatus.WARN and msg.startswith("model: train faster")
    # more than one publisher wins over every warning, and names the topic and the nodes
    lv, msg = health({"pass_by": ["/a/vehicle_track", "/b/vehicle_track"]}, "gap", ("w",))
    assert level[lv] == DiagnosticStatus.ERROR
    assert msg.startswith("more than one publisher on pass_by: /a/vehicle_track, "
                          "/b/vehicle_track;")
    assert "lost blocks" in msg and "model: w" in msg


def _finite_fields(m):
    """Return the names of m's float fields (scalars or arrays) that are not all finite."""
    bad = []
    for name, kind in m.get_fields_and_field_types().items():
        if "float" in kind:
            values = np.atleast_1d(np.asarray(getattr(m, name), dtype=float))
            if not np.all(np.isfinite(values)):
                bad.append(name)
    return bad


def _documented(type_name, field, value):
    """Return True if the definition's line of ``field`` (or its header) states ``value``."""
    from railvib_ros.io.mcap import message_definition
    text = message_definition(f"railvib_ros/msg/{type_name}").split("\n===")[0]
    lines = text.splitlines()
    own = [ln for ln in lines if ln.split("#")[0].split()[1:2] == [field]]
    header = " ".join(ln for ln in lines if ln.startswith("#"))
    return any(value in ln.split("#", 1)[-1] for ln in own) or (
        field in header and value in header)


def test_a_record_without_energy_carries_the_documented_sentinels():
    from railvib_ros import config
    from railvib_ros import analysis as assessment
    from railvib_ros.analysis import metrics, octave
    from railvib_ros.nodes import _analyser_msgs as msgs
    from railvib_ros.nodes._ros import stamp
    scn = config.load_scenario(None)
    fs = scn.sample_rate
    # receiver 0 silent; receiver 1 a 10 Hz sine (the messages of a live record)
    v = np.zeros((int(8 * fs), 2))
    v[:, 1] = 1e-4 * np.sin(2 * np.pi * 10.0 * np.arange(v.shape[0]) / fs)
    prov = msgs.Provenance(pass_by_id=1, excitation="total", incomplete_reason="",
                           config_digest="c", physics_digest="p", warnings=())
    t = stamp(8.0)
    bands = octave.third_octave_bands(scn.analysis.band_min, scn.analysis.band_max)
    bl = octave.record_band_levels(v, fs, bands, 8.0, window="rectangular")
    mt = metrics.vibration_metrics(v, fs, averaging_time=8.0)
    ce = assessment.evaluate_components(v[:, :, None], fs, scn.assessment, ["z"], t0=0.0)
    site = assessment.SiteTakte(2, utc_offset=0.0, source=scn.assessment.source)
    numbers = assessment.takt_numbers(v.shape[0], fs, 0.0)
    site.add(numbers, ce.max.assessment.kb_fti, vdv=ce.max.assessment.vdv_b)
    out = {}
    for j in (0, 1):
        out[j] = (
            msgs.octave_bands(prov, t, f"r{j}", (0.0, 8.0 * j, 0.0), "z", bands,
                              bl.levels[:, j], bl.reference_velocity, 8.0, 8.0),
            msgs.vibration_metrics(prov, t, f"r{j}", "z", mt, j, 8.0),
            msgs.assessment(prov, t, f"r{j}", j, scn.assessment, ce, site, numbers, "day",
                            ["z"]))
    for j, ms in out.items():
        for m in ms:
            assert _finite_fields(m) == [], (j, type(m).__name__)
    bands0, metrics0, assess0 = out[0]
    assert list(bands0.levels) == [msgs.NO_ENERGY_DB] * len(bands.nominal)
    assert metrics0.max_level == msgs.NO_ENERGY_DB
    assert assess0.vdb_max == msgs.NO_ENERGY_DB
    assert assess0.dominant_frequency == msgs.NOT_RATED          # no half-wave at all
    # the live receiver's values are its own: 0.1 mm/s amplitude, 10 Hz
    bands1, metrics1, assess1 = out[1]
    assert min(bands1.levels) > msgs.NO_ENERGY_DB
    assert math.isclose(assess1.peak_particle_velocity, 1e-4, rel_tol=1e-3)
    assert math.isclose(assess1.dominant_frequency, 10.0, rel_tol=0.02)
    # each sentinel the builders use is stated in msg/ beside its field
    for type_name, field, value in (
            ("OctaveBands", "levels", "-999"), ("VibrationMetrics", "max_level", "-999"),
            ("Assessment", "vdb_max", "-999"), ("Assessment", "kb_ftr", "-1"),
            ("Assessment", "din4150_2_met", "-1"), ("Assessment", "dominant_frequency", "-1"),
            ("Assessment", "dominant_frequency_fft", "-1")):
        assert _documented(type_name, field, value), (type_name, field, value)
