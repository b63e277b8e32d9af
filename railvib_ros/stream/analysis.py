"""The analysis of a streamed record: its window, its analysis stream, summaries."""

from dataclasses import dataclass, field
import math

import numpy as np


class BlockWindow:
    """A record's analysis window applied block by block at the blocks' sample offsets.

    ``apply(block, start)`` returns ``block * w[start:start + n]`` (per channel), with
    ``w`` = :func:`railvib_ros.coupling.window` (``name``, ``n_samples``,
    ``flat_fraction``): the blocks of a record windowed one by one equal the windowed
    record.
    """

    def __init__(self, name, n_samples, flat_fraction=0.0):
        """Build the window of a record of ``n_samples``."""
        from railvib_ros.coupling import window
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
    length, :func:`railvib_ros.hybrid.spectral_length`), starting ``lead`` samples before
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
