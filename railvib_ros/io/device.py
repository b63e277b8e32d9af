"""The device records (:mod:`railvib_ros.monitoring.device`) as JSON, CSV rows and miniSEED.

One dictionary per record, the JSON of ``railvib_mqtt`` (docs/monitor.md gives the
schemas; units in the field names). Times are UTC, ISO 8601 with microseconds, of the
station's sample numbering: sample i at ``site.start_time`` + i/fs (the digitiser's FIR
delay is corrected, as in data.mseed). ``railvib_site`` writes ``intervals.csv`` (a row
per interval and channel), ``soh.csv`` (a row per SOH record and channel, the self-test
columns filled in the first), ``alarms.csv`` (a row per change of a station's alarm level)
and ``transients/<NET>.<STA>.<number>.mseed`` (the counts of every channel of a triggered
record, Steim-2).
"""

import csv
import datetime as _dt
import os
from pathlib import Path

import numpy as np

from railvib_ros.monitoring import device as m

__all__ = ["utc", "record_json", "transient_file", "INTERVAL_COLUMNS", "SOH_COLUMNS",
           "ALARM_COLUMNS", "interval_rows", "soh_rows", "alarm_row", "write_device_records",
           "DEVICE_FILES"]

SCHEMA_VERSION = 1
INTERVAL_COLUMNS = ("station", "index", "start_utc", "end_utc", "complete", "missing_samples",
                    "channel_id", "ppv_mm_s", "frequency_hz", "peak_utc", "kb_fmax",
                    "resultant_mm_s")
SOH_COLUMNS = ("station", "index", "start_utc", "end_utc", "delivered_samples",
               "clipped_samples", "gaps", "clock_offset_s", "clock_status", "supply_v",
               "temperature_c", "channel_id", "self_test_status", "self_test_f0_hz",
               "self_test_damping", "self_test_sensitivity_v_per_m_s")
ALARM_COLUMNS = ("station", "time_utc", "level", "previous_level", "state", "value_mm_s",
                 "threshold_mm_s")
DEVICE_FILES = ("intervals.csv", "soh.csv", "alarms.csv", "transients")


def _epoch(start_time):
    return _dt.datetime.fromisoformat(start_time.rstrip("Z")).replace(
        tzinfo=_dt.timezone.utc)


def utc(start_time, sample, fs):
    """Return the ISO 8601 UTC time (``...Z``) of stream ``sample`` at ``fs`` Hz."""
    t = _epoch(start_time) + _dt.timedelta(microseconds=round(sample / fs * 1e6))
    return t.strftime("%Y-%m-%dT%H:%M:%S.%fZ")


def _f(x, nd=6):
    return float(round(float(x), nd))


def transient_file(network, rec):
    """Return the file name of a transient record, ``NET.STA.NNNNNN.mseed``."""
    return f"{network}.{rec.station}.{rec.number:06d}.mseed"


def record_json(rec, network, start_time, link=""):
    """Return the JSON dictionary of a device record (docs/monitor.md).

    ``link``: where the transient's miniSEED is (a transient record's ``mseed`` field).
    """
    base = {"schema_version": SCHEMA_VERSION, "network": network, "station": rec.station}
    fs = rec.fs
    t = (lambda i: utc(start_time, i, fs))
    if isinstance(rec, m.IntervalRecord):
        rec_of = dict(zip(rec.receivers, rec.resultant))
        return {**base, "record": "interval", "index": rec.index,
                "start_utc": t(rec.start), "end_utc": t(rec.end),
                "interval_s": _f((rec.end - rec.start) / fs), "complete": bool(rec.complete),
                "missing_samples": int(rec.missing),
                "channels": [{"id": cid, "receiver": r, "component": comp,
                              "ppv_mm_s": _f(p / m.MM, 6),
                              "frequency_hz": _f(fr, 3),
                              "peak_utc": t(int(k)) if k >= 0 else None,
                              "kb_fmax": _f(kb, 6)}
                             for cid, r, comp, p, fr, k, kb in zip(
                                 rec.channel_ids, rec.channel_receivers, rec.components,
                                 rec.ppv, rec.frequency, rec.peak, rec.kb_fmax)],
                "resultant": [{"receiver": r, "ppv_mm_s": _f(v / m.MM, 6)}
                              for r, v in rec_of.items()]}
    if isinstance(rec, m.TransientRecord):
        return {**base, "record": "transient", "number": rec.number,
                "start_utc": t(rec.start), "end_utc": t(rec.end),
                "trigger_on_utc": t(rec.on), "trigger_off_utc": t(rec.off),
                "duration_s": _f((rec.end - rec.start) / fs), "sample_rate_hz": _f(fs),
                "trigger": rec.trigger, "triggers": int(rec.n_triggers), "cut": bool(rec.cut),
                "missing_samples": int(rec.missing),
                "channels": [{"id": cid, "ppv_mm_s": _f(p / m.MM, 6)}
                             for cid, p in zip(rec.channel_ids, rec.ppv)],
                "mseed": link}
    if isinstance(rec, m.AlarmRecord):
        return {**base, "record": "alarm", "time_utc": t(rec.sample),
                "level": int(rec.level), "previous_level": int(rec.previous),
                "state": "raised" if rec.level > rec.previous else "cleared",
                "value_mm_s": _f(rec.value_mm_s), "threshold_mm_s": _f(rec.threshold_mm_s)}
    if isinstance(rec, m.SohRecord):
        return {**base, "record": "soh", "index": rec.index,
                "start_utc": t(rec.start), "end_utc": t(rec.end), "online": True,
                "delivered_samples": int(rec.delivered), "clipped_samples": int(rec.clipped),
                "gaps": int(rec.gaps), "clock_offset_s": _f(rec.clock_offset_s, 9),
                "clock_status": rec.clock_status, "supply_v": _f(rec.supply_v, 3),
                "temperature_c": _f(rec.temperature_c, 3),
                "self_test": [{"id": s.channel_id, "status": s.status,
                               "natural_frequency_hz": _f(s.natural_frequency, 4),
                               "damping": _f(s.damping, 5),
                               "sensitivity_v_per_m_s": _f(s.sensitivity, 4)}
                              for s in rec.self_tests]}
    raise TypeError(f"not a device record: {type(rec).__name__}")


def interval_rows(rec, network, start_time):
    """Return the intervals.csv rows (one per channel) of an :class:`IntervalRecord`."""
    j = record_json(rec, network, start_time)
    res = {r["receiver"]: r["ppv_mm_s"] for r in j["resultant"]}
    rows = []
    for ch in j["channels"]:
        rows.append({"station": rec.station, "index": j["index"], "start_utc": j["start_utc"],
                     "end_utc": j["end_utc"], "complete": int(j["complete"]),
                     "missing_samples": j["missing_samples"], "channel_id": ch["id"],
                     "ppv_mm_s": ch["ppv_mm_s"], "frequency_hz": ch["frequency_hz"],
                     "peak_utc": ch["peak_utc"] or "", "kb_fmax": ch["kb_fmax"],
                     "resultant_mm_s": res[ch["receiver"]]})
    return rows


def soh_rows(rec, network, start_time, channel_ids):
    """Return the soh.csv rows (one per channel) of a :class:`SohRecord`."""
    j = record_json(rec, network, start_time)
    tests = {s["id"]: s for s in j["self_test"]}
    rows = []
    for cid in channel_ids:
        s = tests.get(cid)
        rows.append({**{k: j[k] for k in SOH_COLUMNS[2:11]},
                     "station": rec.station, "index": rec.index, "channel_id": cid,
                     "self_test_status": s["status"] if s else "",
                     "self_test_f0_hz": s["natural_frequency_hz"] if s else "",
                     "self_test_damping": s["damping"] if s else "",
                     "self_test_sensitivity_v_per_m_s":
                         s["sensitivity_v_per_m_s"] if s else ""})
    return rows


def alarm_row(rec, network, start_time):
    """Return the alarms.csv row of an :class:`AlarmRecord`."""
    j = record_json(rec, network, start_time)
    return {"station": rec.station, **{k: j[k] for k in ALARM_COLUMNS[1:]}}


def transient_stream(rec, network, start_time):
    """Return the ObsPy ``Stream`` of a transient record's counts (one trace per channel)."""
    from obspy import Stream, Trace, UTCDateTime
    st = Stream()
    t0 = UTCDateTime(utc(start_time, rec.start, rec.fs))
    for c, cid in enumerate(rec.channel_ids):
        net, sta, loc, cha = cid.split(".")
        tr = Trace(np.ascontiguousarray(rec.counts[:, c], dtype=np.int32))
        tr.stats.network, tr.stats.station, tr.stats.location = net, sta, loc
        tr.stats.channel, tr.stats.sampling_rate, tr.stats.starttime = cha, rec.fs, t0
        st.append(tr)
    return st


def write_device_records(records, network, start_time, out_dir):
    """Write intervals.csv, soh.csv, alarms.csv, transients/*.mseed of ``{station: [records]}``.

    Returns their paths. The files are written beside their final names and renamed into
    place (a reader never sees half a file); the transients directory is replaced whole.
    """
    import shutil
    import tempfile
    out = Path(out_dir)
    tmp = Path(tempfile.mkdtemp(prefix=".railvib_device-", dir=out))
    try:
        with open(tmp / "intervals.csv", "w", newline="", encoding="utf-8") as fi, \
                open(tmp / "soh.csv", "w", newline="", encoding="utf-8") as fs, \
                open(tmp / "alarms.csv", "w", newline="", encoding="utf-8") as fa:
            wi = csv.DictWriter(fi, fieldnames=list(INTERVAL_COLUMNS))
            ws = csv.DictWriter(fs, fieldnames=list(SOH_COLUMNS))
            wa = csv.DictWriter(fa, fieldnames=list(ALARM_COLUMNS))
            wi.writeheader()
            ws.writeheader()
            wa.writeheader()
            (tmp / "transients").mkdir()
            for station, recs in records.items():
                ids = None
                for r in sorted((r for r in recs if isinstance(r, m.IntervalRecord)),
                                key=lambda r: r.index):
                    wi.writerows(interval_rows(r, network, start_time))
                    ids = r.channel_ids
                for r in sorted((r for r in recs if isinstance(r, m.SohRecord)),
                                key=lambda r: r.index):
                    ws.writerows(soh_rows(r, network, start_time,
                                          ids or [s.channel_id for s in r.self_tests]))
                wa.writerows(alarm_row(r, network, start_time)
                             for r in sorted((r for r in recs if isinstance(r, m.AlarmRecord)),
                                             key=lambda r: r.sample))
                for r in recs:
                    if isinstance(r, m.TransientRecord):
                        transient_stream(r, network, start_time).write(
                            str(tmp / "transients" / transient_file(network, r)),
                            format="MSEED", encoding="STEIM2", reclen=512)
        paths = [out / name for name in DEVICE_FILES]
        if paths[3].exists():
            shutil.rmtree(paths[3])
        for name, dst in zip(DEVICE_FILES, paths):
            os.replace(tmp / name, dst)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return paths
