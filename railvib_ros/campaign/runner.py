"""The run of a campaign's items on a Dask cluster (the work of ``railvib_campaign``).

Each item is one call of :func:`railvib_ros.campaign.items.run_item` (``client.map``, keyed
by the item digest, ``retries`` for lost workers and failures); results stream back with
``as_completed`` and are written as they arrive (``DIR/items/<digest>.npz``). Items whose
NPZ is already there are not submitted again, so a rerun resumes. Before the items, the
ground response of each distinct geometry is computed once (one task per geometry) into the
on-disk cache (``RAILVIB_CACHE_DIR``; on a multi-machine cluster point it at a shared
filesystem, else each machine computes each geometry on first use).
"""

import logging
import os
import signal
import time
from contextlib import contextmanager
from pathlib import Path

from railvib_ros.util import signals

__all__ = ["run_campaign", "local_cluster", "WORKER_CONFIG", "DropSyncCancelRace"]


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


class DropSyncCancelRace(logging.Filter):
    """Drop distributed's own Ctrl-C race record (:func:`_is_sync_cancel_race`)."""

    def filter(self, record):
        """Return False for that one record, True for any other."""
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
                with signals.deferred_interrupt():      # ObsPy's writer calls back from C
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
