"""``railvib_campaign``: run a campaign of pass-bys on Dask and write a dataset.

Usage::

    railvib_campaign SPEC.yaml --out DIR [--scheduler tcp://host:8786] [--workers N]
                     [--retries R] [--quiet]

SPEC is a campaign spec (:mod:`railvib_ros.campaign.items`). Without ``--scheduler`` a
``LocalCluster`` of N worker processes (one thread each; default: the cores) runs the
items; with it, any Dask scheduler does. The spec is parsed and every item resolved and
validated before anything is started; a bad spec or an unreachable scheduler is one line
on stderr and status 2.

The items run as :mod:`railvib_ros.campaign.runner` says (resumable: a rerun submits
only the items not done). At the end: ``items.parquet``, ``bands.parquet``,
``events.parquet``, ``campaign.yaml``.

Progress: done / failed / rate / ETA on stderr. Ctrl-C: one line, finished items kept and
tabled, status 130. Exit status 0 when every item is done, 1 if some failed.
"""

import logging
import os
import signal
import sys
import time
from pathlib import Path

from railvib_ros.campaign.runner import DropSyncCancelRace, local_cluster, run_campaign
from railvib_ros.cli._args import ArgumentParser
from railvib_ros.util import signals

__all__ = ["main"]

_PROG = "railvib_campaign"


class _Progress:
    """One progress line (done / failed / rate / ETA) on a stream, redrawn on a TTY."""

    def __init__(self, total, stream=None, every=2.0, enabled=True):
        self.total, self.every, self.enabled = total, every, enabled
        self.stream = stream or sys.stderr
        self._tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self._t0 = time.perf_counter()
        self._last = -1e9

    def __call__(self, done, failed, final=False):
        if not self.enabled:
            return
        now = time.perf_counter()
        if not final and not self._tty and now - self._last < self.every:
            return
        self._last = now
        dt = now - self._t0
        rate = done / dt if dt > 0 else 0.0
        left = self.total - done - failed
        eta = f"{left / rate:.0f} s" if rate > 0 else "?"
        line = (f"{_PROG}: {done}/{self.total} done, {failed} failed, "
                f"{rate:.2f} items/s, ETA {eta}")
        if self._tty:
            self.stream.write("\r" + line.ljust(79) + ("\n" if final else ""))
        else:
            self.stream.write(line + "\n")
        self.stream.flush()


def _parser():
    p = ArgumentParser(
        prog=_PROG,
        description="Run a campaign of pass-by predictions (a grid and/or seeded random "
                    "draws of parameters) on Dask and write items/bands/events parquet "
                    "tables and per-item sensor records.")
    p.add_argument("spec", help="campaign spec YAML (base, grid, random)")
    p.add_argument("--out", required=True, help="output directory (resumed if it exists)")
    p.add_argument("--scheduler", default=None,
                   help="address of a Dask scheduler, e.g. tcp://host:8786 "
                        "(default: a LocalCluster on this machine)")
    p.add_argument("--workers", type=int, default=None,
                   help="worker processes of the LocalCluster (default: the cores)")
    p.add_argument("--retries", type=int, default=2,
                   help="Dask retries per item (lost worker, error; default 2)")
    p.add_argument("--no-velocity", action="store_true",
                   help="bands only: no velocity records and no metrics")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    return p


def _fail(text, code=2):
    print(f"{_PROG}: error: {text}", file=sys.stderr)
    return code


def main(argv=None):
    """Entry point of ``railvib_campaign``; returns the exit status."""
    # Ctrl-C / SIGINT stops the campaign cleanly, also when started in the background
    # (nohup, `&`: SIGINT ignored); the interrupt is remembered, and only remembered while an
    # item is written (ObsPy's miniSEED writer calls back from C, where a KeyboardInterrupt
    # would be printed as "Exception ignored" and lost): the loop stops after the item
    interrupts = []

    def on_sigint(signum, frame):
        interrupts.append(signum)
        if not signals.interrupt_deferred():
            raise KeyboardInterrupt

    original = signal.signal(signal.SIGINT, on_sigint)
    try:
        return _main(argv, interrupts)
    finally:
        signal.signal(signal.SIGINT, original if original is not None
                      else signal.default_int_handler)


def _main(argv, interrupts):
    args = _parser().parse_args(argv)
    if args.workers is not None and args.workers < 1:
        return _fail(f"--workers {args.workers}: must be >= 1")
    if args.retries < 0:
        return _fail(f"--retries {args.retries}: must be >= 0")
    if args.scheduler is not None and args.workers is not None:
        return _fail("--workers applies to the LocalCluster only; the scheduler at "
                     f"{args.scheduler} has its own workers")
    from railvib_ros.campaign import items as campaign
    from railvib_ros.config import ConfigError
    try:
        spec = campaign.load_spec(args.spec)
        items, n_dup = campaign.expand(spec)
    except (campaign.SpecError, ConfigError) as exc:
        return _fail(str(exc))
    try:
        import distributed  # noqa: F401
        import pandas  # noqa: F401
        import pyarrow  # noqa: F401
    except ImportError as exc:
        return _fail(f"{exc.name} is not installed: pip install 'railvib_ros[campaign]'")
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        return _fail(f"--out {out}: {exc.strerror}")
    cluster = client = None
    sigint = signal.getsignal(signal.SIGINT)
    stats = {"computed": 0, "skipped": 0, "failures": {}, "seconds": 0.0}
    code = 0
    t0 = time.perf_counter()
    app_log = logging.getLogger("tornado.application")
    if not any(isinstance(f, DropSyncCancelRace) for f in app_log.filters):
        app_log.addFilter(DropSyncCancelRace())
    try:
        from distributed import Client
        try:
            if args.scheduler:
                client = Client(args.scheduler, timeout="5s")
            else:
                cluster = local_cluster(args.workers or os.cpu_count() or 1)
                client = Client(cluster)
        except (OSError, TimeoutError, ValueError) as exc:
            return _fail(f"cannot connect to the Dask scheduler "
                         f"{args.scheduler or '(LocalCluster)'}: {exc}")
        campaign.write_campaign_yaml(out, spec, items, n_dup)
        bar = _Progress(len(items), enabled=not args.quiet)
        stats = run_campaign(client, spec, items, out, progress=bar, retries=args.retries,
                             velocity=not args.no_velocity,
                             should_stop=lambda: bool(interrupts))
        if interrupts:
            code = 130
    except KeyboardInterrupt:
        code = 130      # the shell's status for SIGINT
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN)    # a second Ctrl-C: no traceback
        logging.getLogger("distributed").setLevel(logging.CRITICAL)
        if client is not None:
            client.close(timeout=5)
        if cluster is not None:
            cluster.close(timeout=5)
    counts = campaign.write_tables(out, spec, items, stats["failures"])
    signal.signal(signal.SIGINT, sigint)
    if code == 130:
        print(f"\n{_PROG}: interrupted: {counts['done']} of {len(items)} items done and "
              f"kept in {out}/ (rerun the command to resume)", file=sys.stderr)
        return code
    failed = stats["failures"]
    print(f"{_PROG}: {len(items)} items ({stats['skipped']} already done, "
          f"{stats['computed']} computed, {len(failed)} failed) -> {out}/: items.parquet, "
          f"bands.parquet, events.parquet, items/*.npz; {time.perf_counter() - t0:.1f} s",
          file=sys.stderr)
    for digest, err in list(failed.items())[:5]:
        print(f"{_PROG}: item {digest} failed: {err}", file=sys.stderr)
    return 1 if failed or counts["missing"] else 0


if __name__ == "__main__":
    sys.exit(main())
