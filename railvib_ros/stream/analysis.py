"""The analysis of a streamed record: its window, its analysis stream, summaries."""

from dataclasses import dataclass, field
import math

import numpy as np


class BlockWindow:
    """A record's analysis window applied block by block at the blocks' sample offsets.

    ``apply(block, start)`` returns ``block * w[start:start + n]`` (per channel), with
    ``w`` = :func:`railvib_ros.chain.coupling.window` (``name``, ``n_samples``,
    ``flat_fraction``): the blocks of a record windowed one by one equal the windowed
    record.
    """

    def __init__(self, name, n_samples, flat_fraction=0.0):
        """Build the window of a record of ``n_samples``."""
        from railvib_ros.chain.coupling import window
        self.name = str(name)
        self.flat_fraction = float(flat_fraction) if self.name == "tukey" else 0.0
        self.w = window(self.name, int(n_samples), float(flat_fraction))

    def apply(self, block, start):
        """Return ``block`` (n, n_channels) times the window at samples start … start+n."""
        block = np.asarray(block, dtype=float)
        start = int(start)
        if start < 0 or start + block.shape[0] > self.w.size:
            raise ValueError(f"block of {block.shape[0]} samples at {start} is outside the "
                             f"record of {self.w.size} samples")
        return block * self.w[start:start + block.shape[0], None]


def analysis_info(info, n_samples, lead):
    """Return the :class:`PassByInfo` of the analysis stream of pass-by ``info``.

    The whole response to the windowed forces, ``n_samples`` long (the spectral DFT
    length, :func:`railvib_ros.chain.hybrid.spectral_length`), starting ``lead`` samples before
    the first force sample; same id, block length, sample rate and window.
    """
    import dataclasses
    n_samples, lead = int(n_samples), int(lead)
    if n_samples < info.n_samples + lead:
        raise ValueError(f"analysis record of {n_samples} samples is shorter than the "
                         f"record + lead = {info.n_samples + lead}")
    return dataclasses.replace(info, n_samples=n_samples,
                               start_time=info.start_time - lead / info.sample_rate,
                               start_ns=info.start_ns - int(round(lead * 1e9
                                                                  / info.sample_rate)))


@dataclass
class BandSummary:
    """Band levels of one receiver for one pass-by, for a human summary line."""

    receiver: str
    frequencies: np.ndarray
    levels: np.ndarray
    complete: bool = True
    distance: float = field(default=float("nan"))
    #: why ``complete`` is False (``OctaveBands.incomplete_reason``: gap, upstream, conflict,
    #: publishers, stale, comma-separated); "" if not known
    reason: str = ""


def overall_level(levels):
    """Energy sum of band levels, 10 lg Σ 10^(L/10), dB (-inf if empty)."""
    levels = np.asarray(levels, dtype=float)
    if levels.size == 0:
        return -math.inf
    return float(10.0 * np.log10(np.sum(10.0 ** (levels / 10.0))))


def summarise_pass_by(pass_by_id, bands, excitation="total"):
    """Short human summary of one pass-by: per receiver the overall and peak band level."""
    lines = [f"pass-by {pass_by_id} ({excitation}):"]
    for b in bands:
        lv = np.asarray(b.levels, dtype=float)
        fr = np.asarray(b.frequencies, dtype=float)
        if lv.size:
            k = int(np.argmax(lv))
            peak = f"peak {lv[k]:5.1f} dB at {fr[k]:g} Hz"
        else:
            peak = "no bands"
        where = "" if math.isnan(b.distance) else f" ({b.distance:g} m)"
        flag = "" if b.complete else f"  INCOMPLETE ({b.reason or 'reason not given'})"
        lines.append(f"  {b.receiver:>10s}{where}: overall {overall_level(lv):5.1f} dB re 1e-9"
                     f" m/s, {peak}{flag}")
    return "\n".join(lines)


@dataclass(frozen=True)
class SiteEvent:
    """One event a monitor detected at a station (for :func:`summarise_site`).

    ``start``/``end`` in s of site time; ``levels`` one OctaveBands' levels per
    ``(receiver, component)``, dB re 1e-9 m/s; ``truth`` the ground-truth train ids it
    overlaps.
    """

    station: str
    event: int
    start: float
    end: float
    truth: tuple
    levels: dict
    complete: bool = True
    reason: str = ""


def summarise_site(events, trains):
    """Short human summary of a monitored site: each event, then each train found or missed.

    ``events``: :class:`SiteEvent` s; ``trains``: ground-truth train id → ``(vehicle,
    speed m/s, start s, end s)``. A train is found at a station when one of the station's
    events overlaps it; an event overlapping no train is a false event.
    """
    lines = []
    stations = sorted({e.station for e in events})
    lines.append(f"site: {len(trains)} train(s) in the ground truth, {len(events)} event(s) "
                 f"detected at {len(stations)} station(s)")
    for e in sorted(events, key=lambda e: (e.station, e.start)):
        if e.levels:
            (rec, comp), lv = max(e.levels.items(), key=lambda kv: overall_level(kv[1]))
            loudest = f"loudest {rec} {comp} {overall_level(lv):5.1f} dB re 1e-9 m/s"
        else:
            loudest = "no bands"
        truth = ("train " + ", ".join(str(t) for t in e.truth)) if e.truth else "NO TRAIN"
        flag = "" if e.complete else f"  INCOMPLETE ({e.reason or 'reason not given'})"
        lines.append(f"  {e.station} event {e.event}: {e.start:.2f}-{e.end:.2f} s, {truth}; "
                     f"{loudest}{flag}")
    for tid in sorted(trains):
        vehicle, speed, t0, t1 = trains[tid]
        at = sorted({e.station for e in events if tid in e.truth})
        missed = [s for s in stations if s not in at]
        found = f"found at {', '.join(at)}" if at else "NOT FOUND"
        lines.append(f"  train {tid} ({vehicle}, {speed:g} m/s, {t0:.2f}-{t1:.2f} s): {found}"
                     + (f"; missed at {', '.join(missed)}" if at and missed else ""))
    false = [e for e in events if not e.truth]
    if false:
        lines.append(f"  {len(false)} event(s) overlapping no train: "
                     + ", ".join(f"{e.station} event {e.event}" for e in false))
    return "\n".join(lines)
