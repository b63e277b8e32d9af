"""Exceedance truth of a site: the standards' assessment of each train's true ground motion.

Per train and receiver, :func:`railvib_ros.analysis.assessment.evaluate` (or
:func:`~railvib_ros.analysis.assessment.evaluate_components` for a triaxial receiver: the maximum
over components) of the ground-truth velocity (``SiteRecord.truth``: the trains and the site
noise before any transducer, m/s) over the train's window: from its first force sample to
its last plus :data:`TAIL_SECONDS`, within the record, judged with the scenario's
``assessment.*`` settings on the site clock. The values a perfect monitor reports: KB_Fmax
(DIN 4150-2), PPV and its zero-crossing frequency (DIN 4150-3), the largest 1 s running
VdB (FTA) and the alarm level reached (0 OK, 1 WARN, 2 ERROR, as the analyser's).

``railvib_site`` writes them as ``truth.csv`` (:data:`TRUTH_COLUMNS`); ``railvib_score``
reads each row as the facts ``kb_fmax``, ``ppv`` and ``vdb`` (their value), and, where the
level reached is WARN or above, ``exceedance`` (value: the level).
"""

from __future__ import annotations

import numpy as np

__all__ = ["TAIL_SECONDS", "TRUTH_COLUMNS", "LEVEL_NAMES", "train_assessments"]

TAIL_SECONDS = 2.0
"""s after a train's last force sample kept in its window (the ground's response decays)."""

TRUTH_COLUMNS = ("train", "vehicle", "speed_m_s", "station", "receiver", "start", "end",
                 "kb_fmax", "ppv_m_s", "ppv_frequency_hz", "vdb", "level", "level_name",
                 "message")
"""Columns of ``truth.csv``; times ISO 8601 UTC (site time), SI units, VdB re 2.54e-8 m/s."""

LEVEL_NAMES = ("OK", "WARN", "ERROR")


def train_assessments(record):
    """Yield a ``truth.csv`` row (dict, :data:`TRUTH_COLUMNS`) per train and receiver.

    ``record``: a :class:`railvib_ros.site.world.SiteRecord`. Trains whose window holds fewer
    than 3 samples of the record (it ends before them) are left out.
    """
    from railvib_ros.analysis import assessment
    from railvib_ros.analysis.bs6472 import component_weighting
    from railvib_ros.site.world import iso_time
    spec = record.scenario.assessment
    fs = record.fs
    import datetime as _dt
    epoch = _dt.datetime.fromisoformat(record.start_time[:-1]).replace(
        tzinfo=_dt.timezone.utc).timestamp()
    by_receiver = {}
    for c, ch in enumerate(record.channels):
        by_receiver.setdefault(ch.receiver, []).append(c)
    n = record.truth.shape[0]
    for k, (tr, end) in enumerate(zip(record.trains, record.train_ends)):
        a = max(0, int(np.floor(tr.time * fs)))
        b = min(n, int(np.ceil((end + TAIL_SECONDS) * fs)) + 1)
        if b - a < 3:
            continue
        t0 = epoch + a / fs
        for rec_name, cols in by_receiver.items():
            ch = record.channels[cols[0]]
            v = record.truth[a:b, cols]
            if len(cols) == 1:
                ev = assessment.evaluate(v, fs, spec, t0=t0,
                                         weighting=component_weighting(ch.component))
            else:
                comps = [record.channels[c].component for c in cols]
                ev = assessment.evaluate_components(v[:, None, :], fs, spec, comps,
                                                    t0=t0).max
            res = ev.assessment
            level = int(ev.level[0])
            yield {"train": k, "vehicle": tr.vehicle, "speed_m_s": "%.3f" % tr.speed,
                   "station": ch.station, "receiver": rec_name,
                   "start": iso_time(record.start_time, a / fs),
                   "end": iso_time(record.start_time, (b - 1) / fs),
                   "kb_fmax": "%.6g" % res.kb_fmax[0], "ppv_m_s": "%.6g" % res.ppv[0],
                   "ppv_frequency_hz": "%.4g" % res.dominant_frequency[0],
                   "vdb": "%.4g" % res.vdb[0], "level": level,
                   "level_name": LEVEL_NAMES[level], "message": ev.message[0]}
