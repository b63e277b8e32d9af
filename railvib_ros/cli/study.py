"""``railvib_study``: the console script of :mod:`railvib_ros.chain.study`."""

import sys
from pathlib import Path

from railvib_ros.chain.study import CASES, table4, table4_markdown, validation_report

__all__ = ["main"]


def _progress(quiet):
    from railvib_ros.cli.predict import ProgressBar
    return ProgressBar(enabled=not quiet)


def main(argv=None):
    """Entry point of ``railvib_study``; returns the process exit code.

    SIGINT is reset to KeyboardInterrupt when inherited ignored (:mod:`railvib_ros.util.signals`).
    """
    from railvib_ros.util.signals import restore_sigint
    restore_sigint()
    from railvib_ros.cli._args import ArgumentParser
    p = ArgumentParser(prog="railvib_study",
                       description="Regenerate the paper's Table 4 and the validation report.")
    sub = p.add_subparsers(dest="command", required=True)
    t4 = sub.add_parser("table4", help="the 15 cases of Table 4 → markdown")
    t4.add_argument("--out", default="docs/table4.md")
    t4.add_argument("--workers", type=int, default=2)
    t4.add_argument("--quick", action="store_true", help="first and last case only (CI)")
    t4.add_argument("--quiet", action="store_true")
    va = sub.add_parser("validation", help="validation report with figures → markdown")
    va.add_argument("--out", default="docs/validation.md")
    va.add_argument("--figures", default=None, help="figure directory (default: "
                                                    "<out dir>/figures)")
    va.add_argument("--workers", type=int, default=2)
    va.add_argument("--quick", action="store_true")
    va.add_argument("--quiet", action="store_true")
    args = p.parse_args(argv)
    if args.workers < 1:
        p.error(f"--workers = {args.workers} must be >= 1")
    try:
        return _run(args)
    except KeyboardInterrupt:
        print("\nrailvib_study: interrupted; nothing written", file=sys.stderr)
        return 130      # the shell's status for SIGINT


def _run(args):
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    if args.command == "table4":
        cases = (CASES[0], CASES[-1]) if args.quick else CASES
        results, timings = table4(cases, args.workers, _progress(args.quiet))
        out.write_text(table4_markdown(results, timings), encoding="utf-8")
        print(f"railvib_study: wrote {out} ({timings['total']:.1f} s)", file=sys.stderr)
        return 0
    fig_dir = Path(args.figures) if args.figures else out.parent / "figures"
    text = validation_report(fig_dir, out.parent, quick=args.quick, workers=args.workers,
                             progress=_progress(args.quiet))
    out.write_text(text, encoding="utf-8")
    print(f"railvib_study: wrote {out} and figures in {fig_dir}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
