"""``railvib_campaign``: run a campaign of pass-bys on Dask and write a dataset.

Usage::

    railvib_campaign SPEC.yaml --out DIR [--scheduler tcp://host:8786] [--workers N]
                     [--retries R] [--quiet]

SPEC is a campaign spec (:mod:`railvib_ros.campaign.items`). Without ``--scheduler`` a
``LocalCluster`` of N worker processes (one thread each; default: the cores) runs the
items; with it, any Dask scheduler does. The spec is parsed and every item resolved and
validated before anything is started; a bad spec or an unreachable scheduler is one line
on stderr and status 2.

Each item is one call of :func:`railvib_ros.campaign.items.run_item` (``client.map``, keyed by
the item digest, ``retries`` for lost workers and failures); results stream back with
``as_completed`` and are written as they arrive (``DIR/items/<digest>.npz``). Items whose
NPZ is already there are not submitted again, so rerunning the command resumes. Before
the items, the ground response of each distinct geometry is computed once (one task per
geometry) into the on-disk cache (``RAILVIB_CACHE_DIR``; on a multi-machine cluster point
it at a shared filesystem, else each machine computes each geometry on first use). At the
end: ``items.parquet``, ``bands.parquet``, ``events.parquet``, ``campaign.yaml``.

Progress: done / failed / rate / ETA on stderr. Ctrl-C: one line, finished items kept and
tabled, status 130. Exit status 0 when every item is done, 1 if some failed.
"""

import logging
import os
import signal
import sys
import time
from contextlib import contextmanager
from pathlib import Path

from railvib_ros._cli import ArgumentParser

__all__ = ["main", "run_campaign", "local_cluster", "WORKER_CONFIG"]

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


@contextmanager
def _sigint_ignored():
    """Ignore SIGINT while starting worker processes, so that they inherit SIG_IGN.

    Ctrl-C then interrupts this process only (one line, not a traceback per worker); the
    workers are stopped by closing the cluster.
    """
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


def _is_sync_cancel_race(record):
    """Whether a log record is distributed's own race in ``sync`` on Ctrl-C.

    ``distributed.utils.sync`` schedules ``cancel`` when a KeyboardInterrupt lands in its
    wait; if that happens before its coroutine has made its future, ``cancel`` raises
    NameError ('future' unbound) in the event loop's thread and tornado logs a traceback.
    Nothing is lost (the interrupt is handled here), so that one record is not shown.
    """
    exc = record.exc_info[1] if record.exc_info else None
    if not isinstance(exc, NameError):
        return False
    tb = exc.__traceback__
    while tb is not None and tb.tb_next is not None:
        tb = tb.tb_next
    code = tb.tb_frame.f_code if tb is not None else None
    return (code is not None and code.co_name == "cancel"
            and code.co_filename.endswith(os.path.join("distributed", "utils.py")))


class _DropSyncCancelRace(logging.Filter):
    def filter(self, record):
        return not _is_sync_cancel_race(record)


WORKER_CONFIG = {
    "distributed.worker.profile.enabled": False,
    "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None,
}
"""Dask settings of the LocalCluster's workers (two defaults that cost an item CPU).

* Dask's statistical profiler samples every thread's stack every 10 ms under the GIL;
  off, an item costs ~8 % less CPU in a worker (measured on 16 items).
* Dask's nannies set ``MALLOC_TRIM_THRESHOLD_=65536`` for their workers, which also turns
  off glibc's dynamic mmap threshold: every large temporary of an item (the spectra and
  impulse responses, MBs each) is then a fresh ``mmap`` paid in page faults, 10-35 % more
  CPU per item measured in one process with and without it. Unset, the worker reuses
  its heap (an item's temporaries are of the same sizes every time).

A user's own cluster (``--scheduler``) keeps its settings; set these in its Dask config.
"""


def local_cluster(n_workers):
    """Start a ``LocalCluster`` of ``n_workers`` processes of one thread; return it.

    Everything binds the loopback (scheduler, workers, dashboard on a free port of
    127.0.0.1). The workers get :data:`WORKER_CONFIG`, also a worker that its nanny restarts (a
    deep copy of the configuration is handed to the nannies: they keep a shallow one,
    which ``dask.config.set`` would restore under them).
    """
    import copy

    import dask
    from distributed import LocalCluster
    with _sigint_ignored(), dask.config.set(WORKER_CONFIG):
        config = copy.deepcopy(dask.config.config)
        # scheduler, workers and dashboard on the loopback only (the dashboard would bind
        # every interface with ":0"): nothing of a campaign is reachable off the machine
        return LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True,
                            host="127.0.0.1", dashboard_address="127.0.0.1:0",
                            silence_logs=logging.ERROR, config=config)


def run_campaign(client, spec, items, out_dir, progress=None, retries=2, velocity=True,
                 on_result=None, should_stop=None):
    """Run the items not done yet on a Dask client and write their NPZ files.

    Parameters
    ----------
    client : distributed.Client
    spec : CampaignSpec
    items : list of Item
        From :func:`railvib_ros.campaign.items.expand`.
    out_dir : path-like
    progress : callable(done, failed, final=False), optional
    retries : int
        Dask retries per item (a lost worker or an exception).
    velocity : bool
        Compute and store the velocity records.
    on_result : callable(item), optional
        Called after each item's NPZ is written (tests use it to kill a worker).
    should_stop : callable() -> bool, optional
        Asked after each item: True raises KeyboardInterrupt there (a SIGINT that Python
        swallowed, e.g. one landing in a ctypes callback of ObsPy's miniSEED writer).

    Returns
    -------
    dict
        ``computed`` (items run now), ``skipped`` (already done), ``failures`` (digest →
        error text), ``seconds`` (wall time, warm-up included), ``warm_seconds`` (the
        ground responses of the distinct geometries).
    """
    from distributed import as_completed
    from railvib_ros.campaign import items as campaign
    out_dir = Path(out_dir)
    todo = [it for it in items if campaign.read_item(out_dir, it.digest) is None]
    stats = {"computed": 0, "skipped": len(items) - len(todo), "failures": {},
             "seconds": 0.0, "warm_seconds": 0.0}
    if not todo:
        return stats
    t0 = time.perf_counter()
    geos = {}
    for it in todo:
        geos.setdefault(it.geometry, it)
    warm = client.map(campaign.warm_geometry, [it.values for it in geos.values()],
                      key=[f"railvib-warm-{g}" for g in geos], retries=retries)
    client.gather(warm)
    stats["warm_seconds"] = time.perf_counter() - t0
    by_key = {f"railvib-item-{it.digest}": it for it in todo}
    futures = client.map(campaign.run_item, [it.values for it in todo],
                         key=list(by_key), retries=retries, velocity=velocity)
    done, failed = 0, 0
    try:
        for fut in as_completed(futures):
            it = by_key[fut.key]
            if fut.status == "finished":
                campaign.write_item(out_dir, it, fut.result())
                done += 1
                if on_result is not None:
                    on_result(it)
            else:
                exc = fut.exception()
                stats["failures"][it.digest] = f"{type(exc).__name__}: {exc}"
                failed += 1
            fut.release()
            if progress is not None:
                progress(done, failed)
            if should_stop is not None and should_stop():
                raise KeyboardInterrupt
    finally:
        stats["computed"] = done
        stats["seconds"] = time.perf_counter() - t0
        if progress is not None:
            progress(done, failed, final=True)
    return stats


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
    # (nohup, `&`: SIGINT ignored); the interrupt is also remembered, since Python swallows
    # one that lands in a ctypes callback ("Exception ignored ..."): the loop stops there
    interrupts = []

    def on_sigint(signum, frame):
        interrupts.append(signum)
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
    if not any(isinstance(f, _DropSyncCancelRace) for f in app_log.filters):
        app_log.addFilter(_DropSyncCancelRace())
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
