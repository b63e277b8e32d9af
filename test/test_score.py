"""The scorer (railvib_score) by hand: truth scores 1, shifted detections 0, n/(n+1) precision.

The truth directory is written here (events.csv by hand, a truth.mseed giving the site's
extent), so every expected count follows from the rows, not from the scorer.
"""

import csv
import math
from pathlib import Path

import numpy as np
import pytest

obspy = pytest.importorskip("obspy")

from railvib_ros.cli import score as score_cli  # noqa: E402
from railvib_ros.monitoring import score  # noqa: E402

T0 = "2026-01-01T00:00:00"
STATIONS = ("S00", "S01")
#: (kind, start s, end s) of the truth at every station
FACTS = [("train", 10.0, 20.0), ("impact", 12.0, 12.004), ("train", 40.0, 55.0),
         ("impact", 45.0, 45.003), ("clipped", 41.0, 41.2), ("train", 80.0, 86.0)]


def _iso(s):
    return (obspy.UTCDateTime(T0) + s).strftime("%Y-%m-%dT%H:%M:%S.%fZ")


@pytest.fixture
def truth_dir(tmp_path):
    """events.csv (a row per fact and station, twice for S01: a triaxial's channels)."""
    d = tmp_path / "site"
    d.mkdir()
    with open(d / "events.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["kind", "start", "end", "station", "vehicle", "speed_m_s"])
        for kind, a, b in FACTS:
            for st in STATIONS + ("S01",):
                w.writerow([kind, _iso(a), _iso(b), st, "passenger", "30.000"])
    head = {"station": "S00", "location": "GT", "sampling_rate": 10.0,
            "starttime": obspy.UTCDateTime(T0)}
    tr = obspy.Trace(np.zeros(2001), header=head)             # the site: 0 ... 200 s
    obspy.Stream([tr]).write(str(d / "truth.mseed"), format="MSEED")
    return d


def _detections(path, rows, header=("kind", "station", "start", "end")):
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        w.writerows(rows)
    return path


def _truth_rows(shift=0.0):
    return [(k, st, _iso(a + shift), _iso(b + shift)) for k, a, b in FACTS for st in STATIONS]


def _read_scores(out):
    return {r["kind"]: r for r in csv.DictReader(open(out / "score.csv"))}


def test_the_truth_itself_scores_one_on_every_kind(truth_dir, tmp_path):
    dets = _detections(tmp_path / "d.csv", _truth_rows())
    out = tmp_path / "report"
    assert score_cli.main([str(truth_dir), str(dets), "--out", str(out)]) == 0
    s = _read_scores(out)
    assert sorted(s) == ["clipped", "impact", "train"]
    n = {k: sum(1 for f in FACTS if f[0] == k) * len(STATIONS) for k in s}
    for kind, r in s.items():
        assert int(r["n_truth"]) == int(r["tp"]) == n[kind]      # one per station, not 3
        assert int(r["fp"]) == int(r["fn"]) == 0
        assert float(r["precision"]) == float(r["recall"]) == float(r["f1"]) == 1.0
        assert float(r["onset_median_s"]) == 0.0 and float(r["onset_p95_s"]) == 0.0
    assert (out / "score.md").read_text().startswith("| kind | truth |")
    matches = list(csv.DictReader(open(out / "matches.csv")))
    assert {m["status"] for m in matches} == {"TP"} and len(matches) == sum(n.values())


def test_detections_shifted_beyond_the_tolerance_score_zero(truth_dir, tmp_path):
    """Every train 100 s late (beyond every train and its 2 s tolerance): none overlaps."""
    rows = [r for r in _truth_rows() if r[0] == "train"]
    late = [(k, st, _iso(score._time(a) - obspy.UTCDateTime(T0).timestamp + 100.0),
             _iso(score._time(b) - obspy.UTCDateTime(T0).timestamp + 100.0))
            for k, st, a, b in rows]
    truth, extent = score.read_truth(truth_dir)
    dets = score.read_detections(_detections(tmp_path / "d.csv", late), {"train"}, extent)
    (train,) = [s for s in score.score(truth, dets) if s.kind == "train"]
    assert train.tp == 0 and train.fp == train.fn == len(rows)
    assert train.precision == train.recall == train.f1 == 0.0
    # within the tolerance: 1.5 s late on a 2 s tolerance is still the train, onset error 1.5
    near = score.read_detections(_detections(tmp_path / "n.csv", [
        ("train", "S00", _iso(81.5), _iso(87.5))]), {"train"}, extent)
    (train,) = [s for s in score.score(truth, near) if s.kind == "train"]
    assert train.tp == 1 and train.onset_median == pytest.approx(1.5, abs=1e-6)
    assert train.precision == 1.0 and train.recall == pytest.approx(1 / 6)


def test_one_false_event_gives_precision_n_over_n_plus_one(truth_dir, tmp_path):
    rows = [r for r in _truth_rows() if r[0] == "train"]
    n = len(rows)
    rows.append(("train", "S01", _iso(65.0), _iso(70.0)))     # between two trains
    truth, extent = score.read_truth(truth_dir)
    dets = score.read_detections(_detections(tmp_path / "d.csv", rows), {"train"}, extent)
    (train,) = [s for s in score.score(truth, dets) if s.kind == "train"]
    assert train.tp == n and train.fp == 1 and train.fn == 0
    assert train.precision == pytest.approx(n / (n + 1)) and train.recall == 1.0
    assert train.f1 == pytest.approx(2 * n / (2 * n + 1))


def test_one_to_one_the_closer_detection_is_the_match(truth_dir, tmp_path):
    """Two detections of one train: the one of smaller onset error matches, the other is FP."""
    truth, extent = score.read_truth(truth_dir)
    dets = score.read_detections(_detections(tmp_path / "d.csv", [
        ("train", "S00", _iso(11.0), _iso(19.0)), ("train", "S00", _iso(10.2), _iso(20.0))]),
        {"train"}, extent)
    pairs, false, missed = score.match(truth, dets)["train"]
    assert [d.start for _, d in pairs] == [pytest.approx(obspy.UTCDateTime(T0).timestamp
                                                         + 10.2)]
    assert len(false) == 1 and len(missed) == 5


def test_values_are_scored_where_both_have_one(tmp_path, truth_dir):
    truth = [score.Label("exceedance", "S00", 10.0, 20.0, 2.0),
             score.Label("exceedance", "S00", 40.0, 50.0, 4.0)]
    dets = [score.Label("exceedance", "S00", 10.0, 20.0, 2.5),
            score.Label("exceedance", "S00", 40.0, 50.0, 3.0)]
    (s,) = score.score(truth, dets)
    assert s.value_median == pytest.approx(-0.25)       # median of +0.5 and -1.0
    assert s.value_p95 == pytest.approx(np.percentile([0.5, 1.0], 95))


@pytest.mark.parametrize("header, row, where", [
    (("kind", "station", "start", "end"), ("tran", "S00", _iso(10), _iso(20)),
     "row 2, column kind: 'tran': must be one of"),
    (("kind", "station", "start"), ("train", "S00", _iso(10)),
     "column 'end' missing (the header is kind,station,start;"),
    (("kind", "station", "start", "end"), ("train", "S00", "yesterday", _iso(20)),
     "row 2, column start: 'yesterday': not an ISO 8601 time"),
    (("kind", "station", "start", "end"), ("train", "S00", _iso(10), _iso(500)),
     "row 2, column end: 2026-01-01T00:08:20.000000Z: outside the site"),
    (("kind", "station", "start", "end", "value"), ("train", "S00", _iso(10), _iso(20), "nan"),
     "row 2, column value: 'nan': must be finite"),
    (("kind", "station", "start", "end"), ("train", "S00", _iso(20), _iso(10)),
     "row 2, column end: 2026-01-01T00:00:10.000000Z: before start"),
    (("kind", "station", "start", "end", "value"), ("ppv", "S00", _iso(10), _iso(20), "fast"),
     "row 2, column value: 'fast': not a number"),
    (("kind", "station", "start", "end", "value"), ("ppv", "S00", _iso(10), _iso(20), "-inf"),
     "row 2, column value: '-inf': must be finite"),
    (("kind", "station", "start", "end"), ("train", " ", _iso(10), _iso(20)),
     "row 2, column station: empty"),
    (("kind", "station", "start", "end"), ("train", "S00", _iso(10)),
     "row 2, column end: missing: the row has fewer fields than the header"),
    (("kind", "station", "start", "end"), ("train", "S00", _iso(-30), _iso(20)),
     "row 2, column start: 2025-12-31T23:59:30.000000Z: outside the site"),
])
def test_bad_detections_are_one_line_naming_row_and_column(truth_dir, tmp_path, capsys,
                                                           header, row, where):
    dets = _detections(tmp_path / "d.csv", [row], header)
    assert score_cli.main([str(truth_dir), str(dets)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("railvib_score: error: ")
    assert where in err[0], err[0]


def test_bad_command_lines_are_one_line(truth_dir, tmp_path, capsys):
    assert score_cli.main([str(tmp_path / "nowhere"), "--baseline"]) == 2
    assert "no events.csv" in capsys.readouterr().err
    assert score_cli.main([str(truth_dir)]) == 2
    assert "give a DETECTIONS.csv or --baseline" in capsys.readouterr().err
    assert score_cli.main([str(truth_dir), str(tmp_path / "x.csv"), "--tolerance", "train"]) == 2
    assert "--tolerance 'train': must be KIND=SECONDS" in capsys.readouterr().err
    garbage = tmp_path / "g.csv"
    garbage.write_bytes(bytes(range(256)))
    assert score_cli.main([str(truth_dir), str(garbage)]) == 2
    assert "is not UTF-8 text" in capsys.readouterr().err


def test_tolerance_option_widens_the_match(truth_dir, tmp_path):
    """An impact 0.1 s late misses at the default 0.05 s tolerance, matches at 0.2 s."""
    dets = _detections(tmp_path / "d.csv", [("impact", "S00", _iso(12.1), _iso(12.104))])
    for tol, tp in ((None, 0), ("impact=0.2", 1)):
        out = tmp_path / f"r{tp}"
        assert score_cli.main([str(truth_dir), str(dets), "--out", str(out)]
                              + (["--tolerance", tol] if tol else [])) == 0
        assert int(_read_scores(out)["impact"]["tp"]) == tp
    assert math.isnan(float(_read_scores(out)["train"]["precision"]))   # no train detected


def test_timeline_picture_is_written_with_matplotlib(truth_dir, tmp_path):
    pytest.importorskip("matplotlib")
    out = tmp_path / "report"
    dets = _detections(tmp_path / "d.csv", _truth_rows()[:3])
    assert score_cli.main([str(truth_dir), str(dets), "--out", str(out)]) == 0
    png = Path(out / "timeline.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 5000


def test_module_runs_as_the_command(truth_dir, tmp_path):
    """``python -m railvib_ros.cli.score`` is railvib_score; status 2 on bad rows."""
    import subprocess
    import sys
    dets = _detections(tmp_path / "d.csv", _truth_rows())
    r = subprocess.run([sys.executable, "-m", "railvib_ros.cli.score", str(truth_dir),
                        str(dets)],
                       capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "| train | 6 | 6 | 6 | 0 | 0 | 1 | 1 | 1 |" in r.stdout, r.stdout
    bad = _detections(tmp_path / "b.csv", [("tran", "S00", _iso(10), _iso(20))])
    r = subprocess.run([sys.executable, "-m", "railvib_ros.cli.score", str(truth_dir),
                        str(bad)],
                       capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
