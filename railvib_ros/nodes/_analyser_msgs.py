"""The analyser's messages, each built in one function from a typed result.

Both inputs of the analyser publish through these: the ideal streams
(:mod:`railvib_ros.nodes.analyser`) and the site's recorders (:mod:`railvib_ros.nodes._sensors`).
A result message carries its values and the :class:`Provenance` of its pass-by (or event).

Messages never carry NaN or -inf. Where a value has none, a sentinel stands in, each
documented beside its field in msg/:

* :data:`NO_ENERGY_DB`, -999 dB: a level of zero energy. OctaveBands.levels (a band),
  VibrationMetrics.max_level and Assessment.vdb_max (a running rms of zero). A
  ``geophones/levels`` point whose bands all have none sums them:
  -999 dB + 10 lg(number of bands).
* :data:`NOT_RATED`, -1: a value the standard leaves unrated. Assessment.kb_ftr,
  dominant_frequency (the half-wave around the peak is cut by the record's end),
  dominant_frequency_fft, and din4150_2_met (then neither met nor not met).
"""

import sys
from dataclasses import dataclass

import numpy as np
from sensor_msgs.msg import PointCloud2, PointField

from railvib_ros.msg import Assessment, OctaveBands, VibrationMetrics
from railvib_ros.nodes._ros import diagnostic_status, fill, stamp_from_ns

__all__ = ["NO_ENERGY_DB", "NOT_RATED", "Provenance", "no_energy", "rated", "octave_bands",
           "vibration_metrics", "assessment", "pass_by_alarm", "event_alarm", "levels_cloud",
           "health_status", "diagnostic_array"]

NO_ENERGY_DB = -999.0
"""dB: the level published for zero energy (a level is 10 lg of a mean square)."""
NOT_RATED = -1.0
"""The value published for a quantity the standard leaves unrated (NaN in the core)."""


@dataclass(frozen=True)
class Provenance:
    """What every result message of one pass-by (or event) carries besides its values."""

    pass_by_id: int             # PassBy.id, or the station's event number (sensors)
    excitation: str             # "smooth", "unevenness" or "total"
    incomplete_reason: str      # comma-separated reasons; "" = complete
    config_digest: str
    physics_digest: str
    warnings: tuple             # the scenario's warnings (config.Scenario.warnings)
    # analyser.input sensors: the event's station, site-clock span and ground truth
    station: str = ""
    event_start: object = None  # builtin_interfaces/Time, or None (ideal input)
    event_end: object = None
    truth_pass_by_ids: tuple = ()

    @property
    def complete(self):
        """True when no reason makes the result incomplete."""
        return not self.incomplete_reason


def no_energy(levels):
    """Return ``levels`` (dB, any shape) with every non-finite one :data:`NO_ENERGY_DB`."""
    levels = np.asarray(levels, dtype=float)
    return np.where(np.isfinite(levels), levels, NO_ENERGY_DB)


def rated(x):
    """Return ``x`` as a float, :data:`NOT_RATED` when not rated (NaN)."""
    return float(x) if np.isfinite(x) else NOT_RATED


def _fill_provenance(m, prov, stamp, reason_fields=True):
    """Set the header (frame ``track``) and ``prov``'s fields of result message ``m``.

    ``reason_fields``: the message has incomplete_reason and physics_digest (Assessment
    has neither).
    """
    m.header.stamp = stamp
    m.header.frame_id = "track"
    m.pass_by_id = prov.pass_by_id
    m.excitation = prov.excitation
    m.complete = bool(prov.complete)
    m.config_digest = prov.config_digest
    m.warnings = list(prov.warnings)
    if reason_fields:
        m.incomplete_reason = prov.incomplete_reason
        m.physics_digest = prov.physics_digest
    if prov.event_start is not None:
        m.station = prov.station
        m.event_start, m.event_end = prov.event_start, prov.event_end
        m.truth_pass_by_ids = [int(k) for k in prov.truth_pass_by_ids]
    return m


def octave_bands(prov, stamp, receiver, xyz, component, bands, levels, reference_velocity,
                 averaging_time, record_time, window="rectangular", window_flat_fraction=0.0,
                 running=False):
    """Return the OctaveBands of one receiver's component.

    ``bands`` (:class:`railvib_ros.analysis.octave.Bands`), ``levels`` (n_bands,) dB re
    ``reference_velocity`` m/s over ``averaging_time`` s of a record of ``record_time`` s;
    ``window`` is the window on the forces (ideal input), ``xyz`` the receiver's position (m).
    """
    m = _fill_provenance(OctaveBands(), prov, stamp)
    m.receiver = receiver
    m.receiver_x, m.receiver_y, m.receiver_z = (float(c) for c in xyz)
    m.component = component
    m.frequencies = fill(bands.nominal)
    m.exact_frequencies = fill(bands.exact)
    m.levels = fill(no_energy(levels))
    m.reference_velocity = float(reference_velocity)
    m.averaging_time = float(averaging_time)
    m.record_time = float(record_time)
    m.window = window
    m.window_flat_fraction = float(window_flat_fraction)
    m.running = bool(running)
    return m


def vibration_metrics(prov, stamp, receiver, component, mt, ch, passage_time):
    """Return the VibrationMetrics of channel ``ch`` of ``mt``.

    ``mt``: :func:`railvib_ros.analysis.metrics.vibration_metrics` of the record's channels.
    """
    m = _fill_provenance(VibrationMetrics(), prov, stamp)
    m.receiver = receiver
    m.component = component
    m.peak_particle_velocity = float(mt.peak_particle_velocity[ch])
    m.rms_velocity = float(mt.rms_velocity[ch])
    m.max_running_rms = float(mt.max_running_rms[ch])
    m.max_level = float(no_energy(mt.max_level[ch]))
    m.vibration_dose_value = float(mt.vibration_dose_value[ch])
    m.passage_time = float(passage_time)
    return m


def assessment(prov, stamp, receiver, j, spec, ce, site, takt_numbers, period, components):
    """Return the Assessment of receiver ``j``.

    ``spec``: the scenario's assessment section; ``ce``:
    :func:`railvib_ros.analysis.assessment.evaluate_components` of the record (judged on
    ``ce.max``, the maximum over ``components``); ``site``: the running values
    (:class:`railvib_ros.analysis.din4150_2.SiteTakte`, this record added);
    ``takt_numbers``: the record's Takte on the site clock; ``period``: "day" or "night",
    whose guide values judge it.
    """
    from railvib_ros.analysis.assessment import TAKT
    evm = ce.max
    r = evm.assessment
    m = _fill_provenance(Assessment(), prov, stamp, reason_fields=False)
    m.receiver = receiver
    m.kb_range = spec.kb_range
    m.kb_fmax = float(r.kb_fmax[j])
    m.kb_fti = fill(r.kb_fti[:, j])
    m.kb_ftm = float(r.kb_ftm[j])
    m.kb_ftr = rated(evm.kb_ftr[j])
    m.a_u, m.a_o, m.a_r = float(evm.a_u), float(evm.a_o), float(evm.a_r)
    met = evm.din4150_2_met[j]
    m.din4150_2_met = int(NOT_RATED) if met is None else int(bool(met))
    m.din4150_2_rule = evm.din4150_2_rule[j]
    m.peak_particle_velocity = float(r.ppv[j])
    m.dominant_frequency = rated(r.dominant_frequency[j])
    m.dominant_frequency_fft = rated(r.dominant_frequency_fft[j])
    m.din4150_3_line = float(r.din4150_3_line[j])
    m.din4150_3_ok = bool(r.din4150_3_ok[j])
    m.vdb_max = float(no_energy(r.vdb[j]))
    m.fta_limit = float(evm.fta_limit)
    m.fta_ok = bool(evm.fta_ok[j])
    m.vdv_b = float(r.vdv_b[j])
    m.a_w_rms = float(r.a_w_rms[j])
    m.vdv_b_total = float(site.vdv[j])
    m.kb_ftm_total = float(site.kb_ftm[j])
    m.takte_total = int(site.n_takte)
    m.kb_ftr_total = float(site.kb_ftr[j])
    m.takt_start = stamp_from_ns(int(takt_numbers[0]) * int(TAKT) * 10 ** 9)
    m.period = period
    m.site_period = site.period
    m.site_period_start = stamp_from_ns(int(round(site.period_start)) * 10 ** 9)
    m.level = int(evm.level[j])
    m.message = evm.message[j]
    m.components = list(components)
    m.kb_fmax_components = fill(ce.kb_fmax_components[j])
    m.ppv_components = fill(ce.ppv_components[j])
    m.kb_fmax_component = ce.kb_fmax_component[j]
    m.ppv_component = ce.ppv_component[j]
    return m


def _alarm(m, values):
    """Return the /diagnostics status of Assessment ``m``: its level, message and values."""
    return diagnostic_status(m.level, f"analyser: {m.receiver}",
                             m.message or "within the limits", m.receiver, values)


def pass_by_alarm(m, kb_fti):
    """Return the /diagnostics status of a pass-by's Assessment ``m`` (ideal input).

    ``kb_fti``: the receiver's Takt maxima (``m.kb_fti``, as numbers).
    """
    return _alarm(m, {
        "pass_by_id": str(m.pass_by_id), "kb_fmax": f"{m.kb_fmax:.4g}",
        "kb_fti_max": f"{float(np.max(kb_fti)):.4g}",
        "kb_ftm_total": f"{m.kb_ftm_total:.4g}",
        "ppv_mm_s": f"{m.peak_particle_velocity * 1e3:.4g}",
        "dominant_frequency_hz": f"{m.dominant_frequency:.4g}",
        "din4150_3_line_mm_s": f"{m.din4150_3_line * 1e3:.4g}",
        "vdb_max": f"{m.vdb_max:.2f}", "vdv_b": f"{m.vdv_b:.4g}",
        "vdv_b_total": f"{m.vdv_b_total:.4g}", "period": m.period,
        "site_period": m.site_period, "a_u": f"{m.a_u:g}",
        "a_o": f"{m.a_o:g}", "kb_fmax_component": m.kb_fmax_component,
        "ppv_component": m.ppv_component})


def event_alarm(m, kb_fti, start_ns, end_ns):
    """Return the /diagnostics status of an event's Assessment ``m`` (sensors input).

    ``kb_fti``: the receiver's Takt maxima; ``start_ns``, ``end_ns``: the event's span on
    the site clock.
    """
    return _alarm(m, {
        "station": m.station, "event": str(m.pass_by_id),
        "event_start_s": f"{start_ns * 1e-9:.3f}",
        "event_end_s": f"{end_ns * 1e-9:.3f}",
        "complete": str(m.complete).lower(),
        "kb_fmax": f"{m.kb_fmax:.4g}",
        "kb_fti_max": f"{float(np.max(kb_fti)):.4g}",
        "kb_ftm_total": f"{m.kb_ftm_total:.4g}",
        "kb_ftr_total": f"{m.kb_ftr_total:.4g}",
        "ppv_mm_s": f"{m.peak_particle_velocity * 1e3:.4g}",
        "dominant_frequency_hz": f"{m.dominant_frequency:.4g}",
        "vdb_max": f"{m.vdb_max:.2f}", "vdv_b": f"{m.vdv_b:.4g}",
        "vdv_b_total": f"{m.vdv_b_total:.4g}", "period": m.period,
        "site_period": m.site_period, "truth_pass_by_ids":
        ",".join(str(k) for k in m.truth_pass_by_ids)})


def levels_cloud(stamp, xyz, level):
    """Return the ``geophones/levels`` PointCloud2: x, y, z (m) and level (dB) per receiver.

    ``xyz`` (n_rec, 3) m in frame ``track``, ``level`` (n_rec,) dB re 1e-9 m/s; float32.
    """
    pts = np.column_stack([xyz, level]).astype(np.float32)
    m = PointCloud2()
    m.header.stamp = stamp
    m.header.frame_id = "track"
    m.height = 1
    m.width = pts.shape[0]
    m.fields = [PointField(name=n, offset=4 * i, datatype=PointField.FLOAT32, count=1)
                for i, n in enumerate(("x", "y", "z", "level"))]
    m.is_bigendian = sys.byteorder == "big"
    m.point_step = 16
    m.row_step = 16 * pts.shape[0]
    m.data = pts.tobytes()
    m.is_dense = True
    return m


def health_status(level, message, counters, watched_topics, warnings):
    """Return the ``analyser: health`` status (ideal input): ``level``, ``message``, values.

    The values carry the stream counters, the publishers per ``watched_topics`` topic
    (``counters``: :meth:`railvib_ros.stream.Counters.as_dict`) and the scenario's warnings.
    """
    values = {k: str(counters.get(k, 0)) for k in (
        "blocks_lost", "gaps", "pass_bys_complete", "pass_bys_incomplete", "conflicts",
        "multiple_publishers")}
    for topic in watched_topics:
        key = f"publishers_{topic.replace('/', '_')}"
        values[key] = str(counters.get(key, 0))
    values["warnings"] = " | ".join(warnings)
    return diagnostic_status(level, "analyser: health", message, "analyser", values)


def diagnostic_array(stamp, statuses):
    """Return a ``diagnostic_msgs/DiagnosticArray`` of ``statuses`` stamped ``stamp``."""
    from diagnostic_msgs.msg import DiagnosticArray
    arr = DiagnosticArray()
    arr.header.stamp = stamp
    arr.status = list(statuses)
    return arr
