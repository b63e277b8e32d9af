"""``railvib_predict``: run the hybrid model offline and write its results (no ROS needed).

Usage::

    railvib_predict [CONFIG] --out DIR [--set NAME=VALUE ...] [--no-plots] [--no-velocity]
                    [--quiet]

CONFIG is a ROS 2 parameters file (the same the nodes read) or a built-in scenario name;
omitted, the built-in ``soft_passenger`` (the paper's reference case). DIR receives
bands.csv, velocity.npz, events.csv (the defects' impacts; header only without defects),
config.yaml (with digest and version), summary.json, with the
velocity also assessment.csv and the one-page assessment.md (DIN 4150-2/-3, FTA, BS 6472-1),
and PNG plots (if matplotlib, the ``plot`` extra, is installed; otherwise a note says so).
With ``das.enabled: true`` also das.h5 (DASDAE, the ``das`` extra: dascore), das_config.yaml
and das_waterfall.png: the fibre's strain rate for the ``stream.excitation`` pass-by
(:func:`railvib_ros.chain.das.predict_das`).

Ctrl-C (SIGINT) stops it with one line and status 130, nothing written; SIGINT is reset
to that behaviour when inherited ignored (a background job, :mod:`railvib_ros.util.signals`).
"""

import os
import sys
import time

from railvib_ros.cli._args import ArgumentParser, out_dir_error

__all__ = ["main", "ProgressBar", "parse_overrides"]


class ProgressBar:
    """A plain-text progress bar on a stream (stderr), no dependencies.

    Call it as ``bar(fraction, message)``; it redraws one line (carriage return) when the
    stream is a terminal and prints one line per stage otherwise.
    """

    def __init__(self, stream=None, width=30, enabled=True):
        """Draw on ``stream`` (default ``sys.stderr``) with a bar of ``width`` characters."""
        self.stream = stream or sys.stderr
        self.width = width
        self.enabled = enabled
        self._t0 = time.perf_counter()
        self._last = None
        self._tty = bool(getattr(self.stream, "isatty", lambda: False)())

    def __call__(self, fraction, message):
        """Show progress ``fraction`` in [0, 1] with a stage ``message``."""
        if not self.enabled or message == self._last:
            return
        self._last = message
        fraction = min(max(float(fraction), 0.0), 1.0)
        n = int(round(fraction * self.width))
        line = (f"[{'#' * n}{'.' * (self.width - n)}] {100 * fraction:5.1f}% "
                f"{time.perf_counter() - self._t0:6.1f} s  {message}")
        if self._tty:
            self.stream.write("\r" + line.ljust(79))
            if fraction >= 1.0:
                self.stream.write("\n")
        else:
            self.stream.write(line + "\n")
        self.stream.flush()


def parse_overrides(items):
    """Parse ``NAME=VALUE`` strings into a dict; VALUE is YAML, numbers as YAML 1.2 (ROS).

    Raises ValueError (one line) for an item that is not ``NAME=VALUE`` or whose VALUE is
    not valid YAML.
    """
    from railvib_ros.config._yaml import scalar
    out = {}
    for item in items or ():
        name, sep, value = item.partition("=")
        if not sep or not name:
            raise ValueError(f"--set {item!r}: expected NAME=VALUE, e.g. simulation.speed=40.0")
        try:
            out[name.strip()] = scalar(value)
        except ValueError as exc:
            raise ValueError(f"--set {item!r}: {exc}") from None
    return out


def _averaging(pred):
    times = sorted({round(b.averaging_time, 6) for b in pred.bands.values()})
    return " / ".join(f"{t:g} s" for t in times) + (
        " (passage time)" if pred.scenario.analysis.averaging == "passage" else " (record)")


def _parser():
    p = ArgumentParser(
        prog="railvib_predict",
        description="Predict trackside ground vibration with the hybrid model of "
                    "Triepaischajonsak & Thompson (2015) and write one-third octave band "
                    "levels (dB re 1e-9 m/s), velocity time series, plots and the "
                    "configuration.")
    p.add_argument("config", nargs="?", default=None,
                   help="ROS 2 parameters YAML or built-in scenario name "
                        "(default: soft_passenger)")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--set", action="append", metavar="NAME=VALUE", default=[],
                   help="override a parameter, e.g. --set simulation.speed=40.0")
    p.add_argument("--no-plots", action="store_true", help="do not write PNG plots")
    p.add_argument("--no-velocity", action="store_true",
                   help="skip the velocity time series (bands only)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def _interrupted():
    print("\nrailvib_predict: interrupted before any output was written", file=sys.stderr)
    return 130      # the shell's status for SIGINT


def main(argv=None):
    """Entry point of ``railvib_predict``; returns the process exit code."""
    from railvib_ros.util.signals import restore_sigint
    restore_sigint()
    parser = _parser()
    args = parser.parse_args(argv)
    bad_out = out_dir_error("--out", args.out)
    if bad_out:
        parser.error(bad_out)
    try:
        # imported here (~1 s: scipy), where Ctrl-C is the one-line stop
        from railvib_ros.config import ConfigError
        from railvib_ros.chain.prediction import predict
        from railvib_ros.io.results import write_prediction
    except KeyboardInterrupt:
        return _interrupted()
    try:
        overrides = parse_overrides(args.set)
        bar = ProgressBar(enabled=not args.quiet)
        from railvib_ros.chain.hybrid import load
        scn = load(args.config, overrides)
        if scn.values["das.enabled"]:
            from railvib_ros.chain.das import require_dascore
            require_dascore()
        pred = predict(scn, velocity=not args.no_velocity, progress=bar)
    except (ConfigError, ValueError, ImportError) as exc:
        print(f"railvib_predict: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return _interrupted()
    for w in pred.scenario.warnings:
        print(f"railvib_predict: warning: {w}", file=sys.stderr)
    out = write_prediction(pred, args.out, plots=not args.no_plots)
    if out["plot_note"]:
        print(f"railvib_predict: note: {out['plot_note']}", file=sys.stderr)
    das_note = ""
    if pred.scenario.values["das.enabled"]:
        from railvib_ros.chain import das
        bar(0.99, "DAS fibre")
        try:
            paths = das.write_das(das.predict_das(pred.scenario), args.out,
                                  png=not args.no_plots, scenario=pred.scenario)
        except KeyboardInterrupt:
            return _interrupted()
        das_note = ", " + ", ".join(os.path.basename(p) for p in paths)
    assessed = ", assessment.csv, assessment.md" if out["assessment"] else ""
    print(f"railvib_predict: {pred.scenario.name} (digest {pred.digest}, physics "
          f"{pred.scenario.physics_digest}) -> {args.out}: "
          f"bands.csv, velocity.npz, events.csv, config.yaml, summary.json{assessed}{das_note}, "
          f"{len(out['plots'])} plots; "
          f"levels averaged over {_averaging(pred)}; "
          f"{pred.timings['total']:.2f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
