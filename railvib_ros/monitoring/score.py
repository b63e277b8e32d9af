"""Score a monitoring system's detections against a site's ground truth (``railvib_score``).

Truth: a ``railvib_site`` output directory, its ``events.csv`` rows (``kind, start, end,
station``, ISO 8601 UTC; :mod:`railvib_ros.io.seismo`: trains, impacts, clipping, injected
faults), its ``truth.csv`` rows (:mod:`railvib_ros.analysis.exceedance`: the facts ``kb_fmax``,
``ppv``, ``vdb`` with values, ``exceedance`` where an alarm level is reached) and the site's
extent (the first and last sample of ``truth.mseed``). Detections: a CSV with the columns
``kind, station, start, end`` and optionally ``value`` (ISO 8601 times, UTC; a time without
an offset is read as UTC), one row per detection.

Matching (:func:`match`): per kind and station, one to one, among the pairs whose intervals
overlap once the truth's is widened by the kind's tolerance on each side (``tolerances``, s;
:data:`TOLERANCES`); of those, the assignment of least total onset error
(``scipy.optimize.linear_sum_assignment``). A matched pair is a true positive, a detection
left over a false positive, a truth left over a miss. Onset error = detection start − truth
start (s); value error = detection value − truth value where both have one.

Baselines, something to beat (``--baseline``): :func:`baseline_trains` (STA/LTA),
:func:`baseline_wheel_flats` (impulses at a wheel's revolution period) and
:func:`baseline_health` (flat line, spikes, 50 Hz hum, polarity against the neighbours).
"""

from __future__ import annotations

import csv
import datetime as _dt
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["TOLERANCES", "DEFAULT_TOLERANCE", "Label", "KindScore", "ScoreError",
           "read_truth", "read_detections", "match", "score", "write_report",
           "baseline_trains", "baseline_wheel_flats", "timetable", "baseline_health",
           "baseline", "BASELINE_KINDS", "write_detections", "SCORE_COLUMNS"]

#: s each side of a truth interval within which a detection may still overlap it
TOLERANCES = {"train": 2.0, "impact": 0.05, "clipped": 0.1, "spike": 0.01, "stuck": 0.1,
              "dead": 10.0, "hum": 10.0, "polarity": 2.0}
#: tolerance of a kind not in :data:`TOLERANCES`, s
DEFAULT_TOLERANCE = 1.0
#: columns a detections CSV must have, and the optional one
COLUMNS = ("kind", "station", "start", "end")
VALUE = "value"


class ScoreError(ValueError):
    """A truth directory or a detections file that cannot be scored (one line)."""


@dataclass(frozen=True)
class Label:
    """One fact of the truth or one detection: ``kind`` at ``station`` from ``start`` to ``end``.

    Times in s since the POSIX epoch (UTC); ``value`` NaN when there is none.
    """

    kind: str
    station: str
    start: float
    end: float
    value: float = math.nan


@dataclass(frozen=True)
class KindScore:
    """The score of one kind: counts, precision, recall, F1 and the errors of the matches.

    ``precision`` is NaN with no detection, ``recall`` NaN with no truth, ``f1`` NaN when
    either is; onset and value errors in s and in the value's unit: median of the signed
    error and 95th percentile of its magnitude (NaN without a match or a value).
    """

    kind: str
    n_truth: int
    n_detected: int
    tp: int
    fp: int
    fn: int
    precision: float
    recall: float
    f1: float
    onset_median: float
    onset_p95: float
    value_median: float
    value_p95: float


def _time(text):
    """Return s since the epoch of an ISO 8601 time (UTC if it has no offset), or None."""
    try:
        t = _dt.datetime.fromisoformat(text.strip().replace("Z", "+00:00"))
    except (ValueError, AttributeError):
        return None
    if t.tzinfo is None:
        t = t.replace(tzinfo=_dt.timezone.utc)
    return t.timestamp()


def _iso(seconds):
    return _dt.datetime.fromtimestamp(seconds, _dt.timezone.utc).strftime(
        "%Y-%m-%dT%H:%M:%S.%fZ")


def read_truth(truth_dir):
    """Return ``(labels, (t_first, t_last))`` of a railvib_site output directory.

    The labels are the distinct rows of ``events.csv`` (a row per channel collapses to one
    per station); the extent is that of ``truth.mseed`` (ObsPy, ``seismo`` extra).
    """
    d = Path(truth_dir)
    events, truth = d / "events.csv", d / "truth.mseed"
    for p in (events, truth):
        if not p.is_file():
            raise ScoreError(f"{d}: no {p.name} (not a railvib_site output directory?)")
    labels = []
    with open(events, newline="", encoding="utf-8") as f:
        for n, row in enumerate(csv.DictReader(f), start=2):
            a, b = _time(row.get("start", "")), _time(row.get("end", ""))
            if a is None or b is None:
                raise ScoreError(f"{events}: row {n}: start/end not ISO 8601 times")
            value = row.get(VALUE) or ""
            labels.append(Label(row["kind"], row["station"], a, b,
                                float(value) if value else math.nan))
    labels += _exceedance_labels(d / "truth.csv")
    labels = sorted(set(labels), key=lambda x: (x.kind, x.station, x.start, x.end))
    from railvib_ros.io.seismo import require_obspy
    obspy = require_obspy()
    st = obspy.read(str(truth), headonly=True)
    if not len(st):
        raise ScoreError(f"{truth}: no traces")
    extent = (min(tr.stats.starttime.timestamp for tr in st),
              max(tr.stats.endtime.timestamp for tr in st))
    return labels, extent


#: truth.csv's columns read as facts of a kind with a value
#: (:mod:`railvib_ros.analysis.exceedance`)
ASSESSED = {"kb_fmax": "kb_fmax", "ppv": "ppv_m_s", "vdb": "vdb"}


def _exceedance_labels(path):
    """Return the facts of ``truth.csv`` (none if absent).

    Per train and receiver ``kb_fmax``, ``ppv`` (m/s) and ``vdb`` with their values, and
    ``exceedance`` (value: the alarm level, 1 WARN, 2 ERROR) where the level reached is WARN
    or above.
    """
    if not path.is_file():
        return []
    out = []
    with open(path, newline="", encoding="utf-8") as f:
        for n, row in enumerate(csv.DictReader(f), start=2):
            a, b = _time(row.get("start", "")), _time(row.get("end", ""))
            try:
                level = int(row["level"])
                vals = {k: float(row[c]) for k, c in ASSESSED.items()}
            except (KeyError, TypeError, ValueError):
                raise ScoreError(f"{path}: row {n}: level, kb_fmax, ppv_m_s and vdb must be "
                                 "numbers") from None
            if a is None or b is None:
                raise ScoreError(f"{path}: row {n}: start/end not ISO 8601 times")
            out += [Label(k, row["station"], a, b, v) for k, v in vals.items()]
            if level >= 1:
                out.append(Label("exceedance", row["station"], a, b, float(level)))
    return out


def read_detections(path, kinds, extent, tolerances=None):
    """Return the :class:`Label` s of a detections CSV; ScoreError naming row and column.

    ``kinds``: the kinds that may be scored; ``extent``: the site's first and last time (s);
    a detection must lie within it, widened by its kind's tolerance.
    """
    tol = {**TOLERANCES, **(tolerances or {})}
    p = Path(path)
    try:
        f = open(p, newline="", encoding="utf-8")
    except OSError as exc:
        raise ScoreError(f"{p}: {exc.strerror}") from None
    out = []
    with f:
        try:
            reader = csv.DictReader(f)
            header = reader.fieldnames or []
            missing = [c for c in COLUMNS if c not in header]
            if missing:
                raise ScoreError(f"{p}: column {missing[0]!r} missing (the header is "
                                 f"{','.join(header) or 'empty'}; needs "
                                 f"{','.join(COLUMNS)}[,{VALUE}])")
            for n, row in enumerate(reader, start=2):
                out.append(_detection(p, n, row, kinds, extent, tol))
        except UnicodeDecodeError as exc:
            raise ScoreError(f"{p} is not UTF-8 text (byte {exc.start})") from None
        except csv.Error as exc:
            raise ScoreError(f"{p}: not a CSV file ({exc})") from None
    return out


def _detection(p, n, row, kinds, extent, tol):
    def bad(column, why):
        return ScoreError(f"{p}: row {n}, column {column}: {why}")
    kind = (row.get("kind") or "").strip()
    if kind not in kinds:
        raise bad("kind", f"{kind!r}: must be one of {', '.join(sorted(kinds))}")
    station = (row.get("station") or "").strip()
    if not station:
        raise bad("station", "empty: must be a station code")
    t = {}
    for c in ("start", "end"):
        if row.get(c) is None:
            raise bad(c, "missing: the row has fewer fields than the header")
        t[c] = _time(row.get(c) or "")
        if t[c] is None:
            raise bad(c, f"{row.get(c)!r}: not an ISO 8601 time "
                         "(e.g. 2026-01-01T00:00:12.5Z)")
    if t["end"] < t["start"]:
        raise bad("end", f"{row['end']}: before start {row['start']}")
    slack = tol.get(kind, DEFAULT_TOLERANCE)
    lo, hi = extent[0] - slack, extent[1] + slack
    for c in ("start", "end"):
        if not lo <= t[c] <= hi:
            raise bad(c, f"{row[c]}: outside the site ({_iso(extent[0])} to "
                         f"{_iso(extent[1])}, ± {slack:g} s)")
    value = math.nan
    text = (row.get(VALUE) or "").strip()
    if text:
        try:
            value = float(text)
        except ValueError:
            raise bad(VALUE, f"{text!r}: not a number") from None
        if not math.isfinite(value):
            raise bad(VALUE, f"{text!r}: must be finite")
    return Label(kind, station, t["start"], t["end"], value)


def match(truth, detections, tolerances=None):
    """Return ``{kind: (pairs, false, missed)}``: matched (truth, detection) pairs, the rest.

    One to one per kind and station, see the module's description.
    """
    from scipy.optimize import linear_sum_assignment
    tol = {**TOLERANCES, **(tolerances or {})}
    kinds = sorted({x.kind for x in truth} | {x.kind for x in detections})
    out = {}
    for kind in kinds:
        pairs, false, missed = [], [], []
        stations = sorted({x.station for x in truth + detections if x.kind == kind})
        for st in stations:
            T = [x for x in truth if x.kind == kind and x.station == st]
            D = [x for x in detections if x.kind == kind and x.station == st]
            w = tol.get(kind, DEFAULT_TOLERANCE)
            if T and D:
                ts = np.array([[x.start, x.end] for x in T])
                ds = np.array([[x.start, x.end] for x in D])
                ok = ((ds[None, :, 0] <= ts[:, None, 1] + w)
                      & (ds[None, :, 1] >= ts[:, None, 0] - w))
                err = np.abs(ds[None, :, 0] - ts[:, None, 0])
                big = 1.0 + 2.0 * float(err.max()) * max(len(T), len(D))
                rows, cols = linear_sum_assignment(np.where(ok, err, big))
                used = [(i, j) for i, j in zip(rows, cols) if ok[i, j]]
            else:
                used = []
            pairs += [(T[i], D[j]) for i, j in used]
            ti, dj = {i for i, _ in used}, {j for _, j in used}
            missed += [x for i, x in enumerate(T) if i not in ti]
            false += [x for j, x in enumerate(D) if j not in dj]
        out[kind] = (pairs, false, missed)
    return out


def _ratio(a, b):
    return a / b if b else math.nan


def score(truth, detections, tolerances=None):
    """Return a :class:`KindScore` per kind of the truth or the detections, sorted by kind.

    Examples
    --------
    Two trains in the truth; one found 0.5 s late, one missed, one false detection:

    >>> from railvib_ros.monitoring.score import Label, score
    >>> truth = [Label("train", "S00", 100.0, 130.0), Label("train", "S00", 400.0, 420.0)]
    >>> found = [Label("train", "S00", 100.5, 129.0), Label("train", "S00", 250.0, 260.0)]
    >>> s, = score(truth, found)
    >>> (s.tp, s.fp, s.fn, s.precision, s.recall, s.onset_median)
    (1, 1, 1, 0.5, 0.5, 0.5)
    """
    out = []
    for kind, (pairs, false, missed) in match(truth, detections, tolerances).items():
        tp, fp, fn = len(pairs), len(false), len(missed)
        p, r = _ratio(tp, tp + fp), _ratio(tp, tp + fn)
        if math.isnan(p) or math.isnan(r):
            f1 = math.nan
        else:
            f1 = 2 * p * r / (p + r) if p + r > 0 else 0.0
        onset = np.array([d.start - t.start for t, d in pairs])
        val = np.array([d.value - t.value for t, d in pairs
                        if math.isfinite(d.value) and math.isfinite(t.value)])

        def stats(e):
            if not e.size:
                return math.nan, math.nan
            return float(np.median(e)), float(np.percentile(np.abs(e), 95))
        out.append(KindScore(kind, tp + fn, tp + fp, tp, fp, fn, p, r, f1, *stats(onset),
                             *stats(val)))
    return out


_FIELDS = ("kind", "n_truth", "n_detected", "tp", "fp", "fn", "precision", "recall", "f1",
           "onset_median", "onset_p95", "value_median", "value_p95")
#: the columns of score.csv (onset errors in s)
SCORE_COLUMNS = tuple(c + ("_s" if c.startswith("onset") else "") for c in _FIELDS)
_HEAD = ("kind", "truth", "detected", "TP", "FP", "missed", "precision", "recall", "F1",
         "onset median (s)", "onset p95 |err| (s)", "value median", "value p95 |err|")


def _fmt(x):
    if isinstance(x, float):
        return "n/a" if math.isnan(x) else f"{x:.4g}"
    return str(x)


def markdown(scores):
    """Return the scores as a Markdown table."""
    lines = ["| " + " | ".join(_HEAD) + " |", "|" + "---|" * len(_HEAD)]
    for s in scores:
        lines.append("| " + " | ".join(_fmt(getattr(s, f)) for f in _FIELDS) + " |")
    return "\n".join(lines)


def write_report(out_dir, scores, matches, extent=None):
    """Write ``score.csv``, ``score.md``, ``matches.csv`` and ``timeline.png``; return paths.

    ``timeline.png`` (a row per station, the truth above the detections, colour by kind)
    needs matplotlib (the ``plot`` extra); without it the other three are written.
    Units: the CSV columns ``onset_*`` are s (``*_s`` in the names), values in the
    detections' unit.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / "score.csv", out / "score.md", out / "matches.csv"]
    with open(paths[0], "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(SCORE_COLUMNS)
        for s in scores:
            w.writerow([getattr(s, c) for c in _FIELDS])
    paths[1].write_text(markdown(scores) + "\n", encoding="utf-8")
    with open(paths[2], "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(["kind", "station", "status", "truth_start", "truth_end",
                    "detection_start", "detection_end", "onset_error_s"])
        for kind, (pairs, false, missed) in matches.items():
            for t, d in pairs:
                w.writerow([kind, t.station, "TP", _iso(t.start), _iso(t.end), _iso(d.start),
                            _iso(d.end), f"{d.start - t.start:.6f}"])
            for d in false:
                w.writerow([kind, d.station, "FP", "", "", _iso(d.start), _iso(d.end), ""])
            for t in missed:
                w.writerow([kind, t.station, "missed", _iso(t.start), _iso(t.end), "", "",
                            ""])
    try:
        paths.append(_timeline(out / "timeline.png", matches, extent))
    except ImportError:
        pass
    return paths


def _timeline(path, matches, extent):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    rows = {}
    for kind, (pairs, false, missed) in matches.items():
        for t, d in pairs:
            rows.setdefault(t.station, []).append((kind, t, "truth"))
            rows.setdefault(d.station, []).append((kind, d, "found"))
        for t in missed:
            rows.setdefault(t.station, []).append((kind, t, "missed"))
        for d in false:
            rows.setdefault(d.station, []).append((kind, d, "false"))
    stations = sorted(rows)
    t0 = extent[0] if extent else min(x.start for r in rows.values() for _, x, _ in r)
    kinds = sorted(matches)
    colour = {k: plt.get_cmap("tab10")(i % 10) for i, k in enumerate(kinds)}
    fig, ax = plt.subplots(figsize=(12, 1.0 + 0.8 * max(len(stations), 1)))
    for i, st in enumerate(stations):
        for kind, x, what in rows[st]:
            y = i + (0.2 if what in ("truth", "missed") else -0.2)
            style = {"missed": dict(alpha=0.35, hatch="//"), "false": dict(alpha=0.35,
                                                                           hatch="xx")}
            ax.broken_barh([(x.start - t0, max(x.end - x.start, 0.05))], (y - 0.15, 0.3),
                           color=colour[kind], **style.get(what, {}))
    ax.set_yticks(range(len(stations)), stations)
    ax.set_xlabel("site time (s); per station: truth above, detections below; "
                  "hatched: missed (//), false (xx)")
    for k in kinds:
        ax.plot([], [], color=colour[k], lw=6, label=k)
    ax.legend(loc="upper right", fontsize="small")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def baseline_trains(truth_dir, sta=1.0, lta=20.0, on=4.0, off=1.5, band=(5.0, 100.0)):
    """Return train detections of a classic STA/LTA on each station's data (ObsPy).

    The baseline a monitor has to beat: each vertical channel of ``data.mseed`` (``??Z``,
    else every channel) corrected with ``stations.xml`` (``remove_response`` to velocity),
    band-passed to ``band`` Hz (the geophone's flat range), ObsPy's ``classic_sta_lta``
    (``sta``, ``lta`` s) and ``trigger_onset`` (``on``, ``off``); the triggers of a station's
    channels that overlap are one ``train`` detection.
    """
    from railvib_ros.io.seismo import require_obspy
    obspy = require_obspy()
    from obspy.signal.trigger import classic_sta_lta, trigger_onset
    d = Path(truth_dir)
    st = obspy.read(str(d / "data.mseed"))
    inv = obspy.read_inventory(str(d / "stations.xml"))
    out = []
    for station in sorted({tr.stats.station for tr in st}):
        sel = st.select(station=station, channel="??Z") or st.select(station=station)
        sel = sel.copy().merge(fill_value=0)
        sel.remove_response(inventory=inv, output="VEL", water_level=None,
                            pre_filt=(0.4 * band[0], 0.8 * band[0], 3.0 * band[1],
                                      4.0 * band[1]))
        sel.filter("bandpass", freqmin=band[0], freqmax=band[1], corners=4)
        spans = []
        for tr in sel:
            fs, t0 = tr.stats.sampling_rate, tr.stats.starttime.timestamp
            cft = classic_sta_lta(tr.data, int(sta * fs), int(lta * fs))
            spans += [(t0 + a / fs, t0 + b / fs) for a, b in trigger_onset(cft, on, off)]
        merged = []
        for a, b in sorted(spans):
            if merged and a <= merged[-1][1]:
                merged[-1][1] = max(merged[-1][1], b)
            else:
                merged.append([a, b])
        out += [Label("train", station, a, b) for a, b in merged]
    return out


def _channels(truth_dir):
    """Return ``{station: [(seed id, counts trace, …)]}`` of data.mseed, vertical first."""
    from railvib_ros.io.seismo import require_obspy
    obspy = require_obspy()
    st = obspy.read(str(Path(truth_dir) / "data.mseed"))
    out = {}
    for tr in st:
        out.setdefault(tr.stats.station, []).append(tr)
    return out


def _merge(times, gap, station, kind, pad=0.0):
    """Return one Label per cluster of ``times`` (s) closer than ``gap`` s."""
    out = []
    for t in sorted(times):
        if out and t - out[-1][1] <= gap:
            out[-1][1] = t
        else:
            out.append([t, t])
    return [Label(kind, station, a - pad, b + pad) for a, b in out]


def _spans(mask, t, dt):
    """Return (start, end) s of the True runs of ``mask`` over window starts ``t``."""
    m = np.concatenate([[False], mask, [False]]).astype(np.int8)
    d = np.diff(m)
    return [(t[a], t[b - 1] + dt)
            for a, b in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1))]


#: channel-health baseline settings (see :func:`baseline_health`)
FLAT_SECONDS = 0.5
SPIKE_FACTOR = 50.0
HUM_DB = 20.0
HEALTH_WINDOW = 10.0


def baseline_health(truth_dir, flat_seconds=FLAT_SECONDS, spike_factor=SPIKE_FACTOR,
                    hum_db=HUM_DB, window=HEALTH_WINDOW, spike_floor=1.0e4, trains=None):
    """Return channel-health detections on data.mseed: flat line, spikes, 50 Hz hum, polarity.

    The checks a network operator runs on each channel's counts (the baseline of the
    sensor-health kinds):

    * flat line: a run of ≥ ``flat_seconds`` s of one count (``stuck``), or ``window``-s
      windows whose spectrum is white, the 5-50 Hz band no stronger per Hz than 150-400 Hz
      (``dead``: a sensor's output is coloured by the site and its response, the recorder's
      own noise is not; the first window of a run is dropped with a trace's start);
    * spikes: samples off the median of their 5-sample neighbourhood by more than
      ``spike_factor`` times the median of that residual over 0.2 s and 10 times their
      neighbours' residual (a single sample, not a train's peak), and by more than
      ``spike_floor`` counts (0.1 % of a 24-bit full scale) (``spike``); spikes
      within ``window`` s are one detection (and left out of the spectra below);
    * hum: the 50 Hz bin of a ``window``-s Welch spectrum ``hum_db`` dB above the median of
      the bins 2-10 Hz either side (``hum``; windows within 3 ``window`` one detection);
    * polarity against a neighbour: in each train the station's trigger finds
      (``trains``, default :func:`baseline_trains`), the 2-10 Hz counts of each station's
      vertical channel correlated with every other station's at the lag (±0.2 s) of
      largest |ρ|; a station
      whose correlation-weighted sign is negative against the others is reversed
      (``polarity``; needs three stations or more).
    """
    from scipy import signal
    out = []
    by_station = _channels(truth_dir)
    for station, traces in sorted(by_station.items()):
        hums = []
        for tr in traces:
            fs, t0 = tr.stats.sampling_rate, tr.stats.starttime.timestamp
            x = tr.data.astype(float)
            n = x.size
            # flat line: runs of one count
            same = np.concatenate([[False], np.diff(x) == 0])
            for a, b in _spans_idx(same):
                if (b - a + 1) / fs >= flat_seconds:
                    out.append(Label("stuck", station, t0 + (a - 1) / fs, t0 + (b - 1) / fs))
            w = int(window * fs)
            if n < w:
                continue
            # spikes: a sample off the 5-point median of its neighbourhood by more than
            # spike_factor times the local (0.2 s) median of that residual
            smooth = signal.medfilt(x, 5)
            r = np.abs(x - smooth)
            scale = _block_median(r, int(0.2 * fs))
            # ... and a single sample: its neighbours on the median (a train's peak is not)
            nb = np.maximum(np.concatenate([[0.0], r[:-1]]), np.concatenate([r[1:], [0.0]]))
            spikes = np.flatnonzero((r > spike_factor * np.maximum(scale, 1.0))
                                    & (r > 10.0 * np.maximum(nb, 1.0)) & (r > spike_floor))
            x = x.copy()
            x[spikes] = smooth[spikes]            # the spectra below without them
            starts = np.arange(0, n - w + 1, w)
            white, hum = [], []
            for a in starts:
                f, p = signal.welch(x[a:a + w], fs=fs, nperseg=min(w, int(4 * fs)))
                lo = p[(f >= 5) & (f < 50)].mean()
                hi = p[(f >= 150) & (f < min(400, 0.45 * fs))].mean()
                white.append(np.ptp(x[a:a + w]) > 0 and lo < 3.0 * hi)
                f, p = signal.welch(x[a:a + w], fs=fs, nperseg=w)
                k = int(np.argmin(np.abs(f - 50.0)))
                side = p[(np.abs(f - 50.0) >= 2) & (np.abs(f - 50.0) <= 10)]
                hum.append(p[k] > 10 ** (hum_db / 10) * np.median(side))
            ts = t0 + starts / fs
            out += [Label("dead", station, a, b)
                    for a, b in _spans(np.array(white), ts, window)]
            hums += _spans(np.array(hum), ts, window)
            out += _merge([t0 + i / fs for i in spikes], window, station, "spike")
        # a train's own lines may hide the hum for a window or two, and a trace ends at a
        # dropout or a clock jump: one hum
        merged = []
        for a, b in sorted(hums):
            if merged and a - merged[-1][1] <= 3 * window:
                merged[-1][1] = max(merged[-1][1], b)
            else:
                merged.append([a, b])
        out += [Label("hum", station, a, b) for a, b in merged]
    out += _polarity(truth_dir, by_station, trains)
    return out


def _block_median(x, k):
    """Return the median of ``x`` over blocks of ``k`` samples, per sample (piecewise)."""
    k = max(1, int(k))
    n = x.size
    m = np.array([np.median(x[a:a + k]) for a in range(0, n, k)])
    return np.repeat(m, k)[:n]


def _spans_idx(mask):
    m = np.concatenate([[False], mask, [False]]).astype(np.int8)
    d = np.diff(m)
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1))


def _polarity(truth_dir, by_station, trains=None, lag=0.2, band=(2.0, 10.0)):
    """Polarity against the neighbours in each detected train (:func:`baseline_health`)."""
    from scipy import signal
    if len(by_station) < 3:
        return []
    trains = baseline_trains(truth_dir) if trains is None else trains
    vert = {}
    for sta, trs in by_station.items():
        z = [t for t in trs if t.stats.channel.endswith("Z")] or trs
        vert[sta] = z
    out = []
    for tr_label in trains:
        a, b = tr_label.start, tr_label.end
        seg = {}
        for sta, trs in vert.items():
            for t in trs:
                fs, t0 = t.stats.sampling_rate, t.stats.starttime.timestamp
                i, j = int((a - t0) * fs), int((b - t0) * fs)
                if i >= 0 and j <= t.data.size and j - i > 4 * fs:
                    sos = signal.butter(4, band, "bandpass", fs=fs, output="sos")
                    seg[sta] = (signal.sosfiltfilt(sos, t.data[i:j].astype(float)), fs)
                    break
        sta = tr_label.station
        if sta not in seg or len(seg) < 3:
            continue
        x, fs = seg[sta]
        vote = 0.0
        for other, (y, _) in seg.items():
            if other == sta:
                continue
            m = min(x.size, y.size)
            c = signal.correlate(x[:m], y[:m], mode="full")
            mid = m - 1
            k = int(lag * fs)
            c = c[mid - k:mid + k + 1] / (np.linalg.norm(x[:m]) * np.linalg.norm(y[:m]) + 1e-30)
            vote += c[int(np.argmax(np.abs(c)))]
        if vote < 0:
            out.append(Label("polarity", sta, a, b))
    return out


#: wheel radius the wheel-flat baseline assumes, m (a 920 mm passenger wheel)
WHEEL_RADIUS = 0.46
#: the band (Hz) where a flat's impacts stand out of a train's own rumble, and the envelope
#: kurtosis in it above which a train is taken to carry a flat (see baseline_wheel_flats)
FLAT_BAND = (180.0, 320.0)
FLAT_KURTOSIS = 30.0
#: m from the track within which a station decides on flats (see baseline_wheel_flats)
FLAT_NEAR = 4.0


def track_offsets(truth_dir):
    """Return ``{station: |y| m}``, each station's distance from the track, from stations.xml.

    The installation's own metadata (each site's description, ``... y = 8 m (track
    frame)``); a station without one is left out.
    """
    import re
    from railvib_ros.io.seismo import require_obspy
    inv = require_obspy().read_inventory(str(Path(truth_dir) / "stations.xml"))
    out = {}
    for net in inv:
        for sta in net:
            found = re.search(r"\by = (-?[0-9.eE+-]+) m", sta.site.description or "")
            if found:
                out[sta.code] = min(out.get(sta.code, math.inf), abs(float(found.group(1))))
    return out


def timetable(truth_dir):
    """Return the timetable of a site, ``[(start s, speed m/s)]``, from events.csv's train rows.

    What a line's monitor knows without measuring it: when each train is due and at what
    speed (the train rows' ``start`` and ``speed_m_s``; no impact or fault row is read).
    """
    out = set()
    with open(Path(truth_dir) / "events.csv", newline="", encoding="utf-8") as f:
        for row in csv.DictReader(f):
            if row["kind"] == "train" and row.get("speed_m_s"):
                out.add((_time(row["start"]), float(row["speed_m_s"])))
    return sorted(out)


def _despike(x, factor=SPIKE_FACTOR):
    """Return ``x`` with its single-sample spikes (baseline_health's test) on their median."""
    from scipy import signal
    smooth = signal.medfilt(x, 5)
    r = np.abs(x - smooth)
    nb = np.maximum(np.concatenate([[0.0], r[:-1]]), np.concatenate([r[1:], [0.0]]))
    bad = (r > factor * np.maximum(np.median(r), 1.0)) & (r > 10.0 * np.maximum(nb, 1.0))
    y = x.copy()
    y[bad] = smooth[bad]
    return y


def baseline_wheel_flats(truth_dir, radius=WHEEL_RADIUS, band=FLAT_BAND,
                         kurtosis=FLAT_KURTOSIS, near=FLAT_NEAR, seen=10.0, trains=None,
                         speeds=None):
    """Return ``impact`` detections: a comb at a flat wheel's revolution period, per train.

    Per station within ``near`` m of the track (:func:`track_offsets`) and train the trigger
    finds there (``trains``, default :func:`baseline_trains`), on the vertical channel's
    counts (single-sample spikes removed):

    1. *is there a flat?* The envelope (|Hilbert|) of the ``band`` Hz band, where a flat's
       broadband impacts stand out of the train's own rumble (sleeper passing and roughness,
       below ~150 Hz), over the train: a flat makes it impulsive, its kurtosis
       E[e⁴]/E[e²]² above ``kurtosis``. Measured at the station on the track (S00): the
       35 m/s passenger with its 50 mm flat 37 on site_faults (47 on site_demo), the seven
       other trains 7-24, the same train alone without its flat 23 (a 45 s site). At 8 m and
       beyond the band's kurtosis is that of a train rising out of the noise (2-180 on
       site_faults, the flat's train within the others' spread), so only a station near the
       track decides.
    2. *its period*: T = 2πR/v, R = ``radius`` (assumed, not measured), v the train's speed
       from the line's timetable (:func:`timetable`, what a monitor knows: the speed is not
       what is scored; or ``speeds``, ``[(start s, speed m/s)]``).
    3. *its phase*: the envelope's maximum over the train, the loudest arrival: the impact
       nearest the station, whose path to it is the shortest (a station on the track: a
       few ms; the arrivals before and after lag their impacts by the path, Doppler-shifted
       as the wheel comes and goes, so a fold over the whole train would not pin the phase).
    4. *the impacts*: the comb's teeth where the band carries the train (the envelope,
       smoothed over 0.1 s, ``seen`` × above the channel's median: its noise), each an
       ``impact`` of 1 ms.

    Scored with the impact tolerance (0.05 s) at 35 m/s (T = 83 ms) a tooth matches an
    impact whatever its phase: the onset error tells the phase, the counts the decision
    per train and the period.
    """
    from scipy import ndimage, signal
    trains = baseline_trains(truth_dir) if trains is None else trains
    table = timetable(truth_dir) if speeds is None else sorted(speeds)
    chans = _channels(truth_dir)
    offsets = track_offsets(truth_dir)
    out = []
    for lab in trains:
        if offsets.get(lab.station, math.inf) > near:
            continue
        due = [v for t, v in table if lab.start - 10.0 <= t <= lab.end]
        z = [t for t in chans.get(lab.station, []) if t.stats.channel.endswith("Z")] or \
            chans.get(lab.station, [])
        tr = next((t for t in z if t.stats.starttime.timestamp <= lab.start
                   and t.stats.endtime.timestamp >= lab.end), None)
        if not due or tr is None or band[1] >= 0.5 * tr.stats.sampling_rate:
            continue
        fs, t0 = tr.stats.sampling_rate, tr.stats.starttime.timestamp
        sos = signal.butter(4, band, "bandpass", fs=fs, output="sos")
        whole = np.abs(signal.hilbert(signal.sosfiltfilt(sos, _despike(
            tr.data.astype(float)))))
        i, j = int((lab.start - t0) * fs), int((lab.end - t0) * fs)
        env = whole[i:j]
        if env.size < fs or np.mean(env ** 4) < kurtosis * np.mean(env ** 2) ** 2:
            continue
        period = 2 * math.pi * radius / due[0]
        loudest = lab.start + int(np.argmax(env)) / fs
        smooth = ndimage.uniform_filter1d(env, max(1, int(0.1 * fs)))
        noise = np.median(whole)
        teeth = loudest + period * np.arange(-int((loudest - lab.start) / period),
                                             int((lab.end - loudest) / period) + 1)
        k = np.clip(((teeth - lab.start) * fs).astype(int), 0, env.size - 1)
        out += [Label("impact", lab.station, t, t + 0.001)
                for t in teeth[smooth[k] > seen * noise]]
    return out


def baseline(truth_dir):
    """Return every baseline's detections: trains, wheel-flat impacts, channel health."""
    trains = baseline_trains(truth_dir)
    return trains + baseline_wheel_flats(truth_dir, trains=trains) + \
        baseline_health(truth_dir, trains=trains)


#: the kinds the baselines detect (a truth of another kind is not scored with --baseline)
BASELINE_KINDS = ("train", "impact", "stuck", "dead", "spike", "hum", "polarity")


def write_detections(path, labels):
    """Write detections (or labels) as a detections CSV (``kind,station,start,end,value``)."""
    with open(path, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow([*COLUMNS, VALUE])
        for x in labels:
            w.writerow([x.kind, x.station, _iso(x.start), _iso(x.end),
                        "" if math.isnan(x.value) else repr(x.value)])
    return Path(path)
