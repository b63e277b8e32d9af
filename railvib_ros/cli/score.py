"""``railvib_score``: the console script of :mod:`railvib_ros.monitoring.score`."""

import math
import sys
from pathlib import Path

from railvib_ros.monitoring.score import (ASSESSED, BASELINE_KINDS, DEFAULT_TOLERANCE,
                                          TOLERANCES, ScoreError, baseline, markdown, match,
                                          read_detections, read_truth, score,
                                          write_detections, write_report)

__all__ = ["main"]


def _tolerance(text):
    kind, sep, value = text.partition("=")
    try:
        s = float(value)
    except ValueError:
        s = math.nan
    if not sep or not kind or not math.isfinite(s) or s < 0:
        raise ValueError(f"--tolerance {text!r}: must be KIND=SECONDS, SECONDS >= 0 "
                         "(e.g. train=2.0)")
    return kind, s


def main(argv=None):
    """``railvib_score TRUTH_DIR [DETECTIONS.csv] [--baseline] [--out DIR]``."""
    from railvib_ros.cli._args import ArgumentParser, fail, out_dir_error
    from railvib_ros.config import FAULT_KINDS
    prog = "railvib_score"
    p = ArgumentParser(prog=prog, description=(
        "Score a monitor's detections (CSV: kind,station,start,end[,value], ISO 8601 UTC) "
        "against a railvib_site output directory's ground truth: per kind true positives, "
        "false positives, misses, precision, recall, F1, onset and value errors."))
    p.add_argument("truth_dir", help="a railvib_site --out directory (events.csv, truth.mseed)")
    p.add_argument("detections", nargs="?", help="the monitor's detections CSV")
    p.add_argument("--baseline", action="store_true",
                   help="score the built-in baselines instead (a classic STA/LTA train "
                        "trigger, a wheel-flat detector, channel-health checks: flat line, "
                        "spikes, 50 Hz hum, polarity; on data.mseed); their detections go "
                        "to --out DIR/baseline_detections.csv")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="write score.csv, score.md, matches.csv and timeline.png there")
    p.add_argument("--tolerance", action="append", default=[], metavar="KIND=SECONDS",
                   help="s each side of a truth interval a detection may be off "
                        f"(defaults: {', '.join(f'{k}={v:g}' for k, v in TOLERANCES.items())},"
                        f" other kinds {DEFAULT_TOLERANCE:g})")
    opts = p.parse_args(argv)
    if (opts.detections is None) == (not opts.baseline):
        return fail(prog, "give a DETECTIONS.csv or --baseline (one of them)")
    try:
        tol = dict(_tolerance(t) for t in opts.tolerance)
    except ValueError as exc:
        return fail(prog, exc)
    if opts.out and out_dir_error("--out", opts.out):
        return fail(prog, out_dir_error("--out", opts.out))
    try:
        truth, extent = read_truth(opts.truth_dir)
        kinds = (set(TOLERANCES) | set(FAULT_KINDS) | set(ASSESSED) | {"exceedance"}
                 | {x.kind for x in truth})
        if opts.baseline:
            dets = baseline(opts.truth_dir)
            truth = [x for x in truth if x.kind in BASELINE_KINDS]
        else:
            dets = read_detections(opts.detections, kinds, extent, tol)
    except (ScoreError, ImportError) as exc:
        return fail(prog, exc)
    scores = score(truth, dets, tol)
    print(markdown(scores), flush=True)
    if opts.out:
        if opts.baseline:
            Path(opts.out).mkdir(parents=True, exist_ok=True)
            write_detections(Path(opts.out) / "baseline_detections.csv", dets)
        paths = write_report(opts.out, scores, match(truth, dets, tol), extent)
        print(f"{prog}: wrote {', '.join(str(x) for x in paths)}", file=sys.stderr)
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
