"""Event detection on a continuous stream: classic STA/LTA and a block-wise segmenter.

:func:`classic_sta_lta` and :func:`trigger_onset` are the array functions as ObsPy defines
them (``obspy.signal.trigger``): the characteristic function is the ratio of the mean
square over the last ``nsta`` samples to that over the last ``nlta``, 0 for the first
``nlta - 1`` samples; an event switches on at a sample above ``thr_on`` and off after the
last sample of that run above ``thr_off``. :class:`EventSegmenter` computes the same
thing block by block on a stream of integer samples (digitiser counts): the window sums are
exact integers, so the events do not depend on where the stream is cut into blocks, and it
turns each trigger into an event record with ``pre`` samples before the onset and ``post``
after the end, triggers whose records overlap merged into one, at most ``max_length``
samples long.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["classic_sta_lta", "trigger_onset", "Event", "EventSegmenter"]


def classic_sta_lta(a, nsta, nlta):
    """Return the classic STA/LTA characteristic function of ``a`` (ObsPy's definition).

    ``cft[i] = mean(a[i-nsta+1:i+1]**2) / mean(a[i-nlta+1:i+1]**2)`` for ``i >= nlta - 1``,
    0 before; 0 where the long-term mean square is 0. ``1 <= nsta < nlta``.
    """
    nsta, nlta = int(nsta), int(nlta)
    if not 1 <= nsta < nlta:
        raise ValueError(f"nsta = {nsta}, nlta = {nlta}: must be 1 <= nsta < nlta")
    a = np.asarray(a, dtype=float)
    sq = np.concatenate([[0.0], np.cumsum(a * a)])
    n = a.size
    cft = np.zeros(n)
    if n < nlta:
        return cft
    i = np.arange(nlta - 1, n)
    sta = (sq[i + 1] - sq[i + 1 - nsta]) / nsta
    lta = (sq[i + 1] - sq[i + 1 - nlta]) / nlta
    with np.errstate(divide="ignore", invalid="ignore"):
        cft[nlta - 1:] = np.where(lta > 0, sta / np.where(lta > 0, lta, 1.0), 0.0)
    return cft


def trigger_onset(cft, thr_on, thr_off, max_len=None):
    """Return the ``(on, off)`` sample pairs of a characteristic function (ObsPy's rule).

    On at a sample above ``thr_on`` (after the previous event's off), off at the last sample
    of the run above ``thr_off`` that contains it; an event still on at the end ends at the
    last sample. ``max_len`` (samples, None = no limit): an event longer is cut at
    ``on + max_len``, and the next one starts where the function next rises above
    ``thr_on``. Returns an int64 array (n_events, 2).
    """
    seg = _Trigger(float(thr_on), float(thr_off), max_len)
    pairs = seg.feed(np.asarray(cft, dtype=float), 0)
    if seg.on is not None:
        pairs.append((seg.on, len(cft) - 1 if seg.last_above is None else seg.last_above))
    return np.array(pairs, dtype=np.int64).reshape(-1, 2)


class _Trigger:
    """The on/off state machine of :func:`trigger_onset`, fed piece by piece.

    ObsPy's rule: the onsets are the first samples of the runs above ``thr_on``, the offs
    the last samples of the runs above ``thr_off``; an event is the first onset after the
    previous event's off and the first off at or after it (cut at ``on + max_len``).
    """

    def __init__(self, thr_on, thr_off, max_len=None):
        self.thr_on, self.thr_off = thr_on, thr_off
        self.max_len = None if max_len is None else int(max_len)
        self.on = None              # onset sample of the event in progress
        self.last_above = None      # its last sample above thr_off so far
        self.after = -1             # an onset must come after this sample
        self.prev_above_on = False  # the sample before the next piece is above thr_on

    def feed(self, cft, i0):
        """Take ``cft`` of samples ``i0, i0 + 1, ...``; return the (on, off) that ended."""
        out = []
        n = cft.size
        if n == 0:
            return out
        above_on = cft > self.thr_on
        above_off = cft > self.thr_off
        run_start = above_on & ~np.concatenate([[self.prev_above_on], above_on[:-1]])
        self.prev_above_on = bool(above_on[-1])
        i = 0
        while i < n:
            if self.on is None:
                i = max(i, self.after - i0 + 1)
                k = np.flatnonzero(run_start[i:])
                if k.size == 0:
                    break
                j = int(k[0]) + i
                self.on = self.last_above = i0 + j
                i = j + 1
                continue
            below = np.flatnonzero(~above_off[i:])
            stop = n if below.size == 0 else int(below[0]) + i
            if stop > i:
                self.last_above = i0 + stop - 1
            if self.max_len is not None and self.last_above - self.on > self.max_len:
                cut = self.on + self.max_len
                out.append((self.on, cut))
                self.on = self.last_above = None
                self.after = cut
                continue
            if below.size == 0:
                break
            out.append((self.on, self.last_above))
            self.after = self.last_above
            self.on = self.last_above = None
            i = stop
        return out


@dataclass(frozen=True)
class Event:
    """A detected event of a stream, in samples of that stream.

    ``start``/``end``: its record [start, end) (onset − pre, off + 1 + post, within
    [0, stream end)); ``on``/``off``: the trigger's first and last sample above the
    thresholds (the first trigger's on and the last one's off when merged); ``n_triggers``
    merged; ``cut``: ended by the maximum length.
    """

    start: int
    end: int
    on: int
    off: int
    n_triggers: int = 1
    cut: bool = False


class EventSegmenter:
    """Classic STA/LTA events of an integer stream, block by block.

    Parameters (samples): ``nsta < nlta``; thresholds ``thr_off < thr_on``; ``pre``,
    ``post`` >= 0; ``max_length`` (of the record, > pre + post). :meth:`feed` takes the
    next samples (integers, e.g. counts; a float input is rounded) and returns the events
    whose record is complete; :meth:`flush` ends the stream. The result is the same
    whatever the block lengths (exact integer window sums).
    """

    def __init__(self, nsta, nlta, thr_on, thr_off, pre, post, max_length):
        nsta, nlta, pre, post = int(nsta), int(nlta), int(pre), int(post)
        if not 1 <= nsta < nlta:
            raise ValueError(f"nsta = {nsta}, nlta = {nlta}: must be 1 <= nsta < nlta")
        if not 0 <= thr_off < thr_on:
            raise ValueError(f"thr_off = {thr_off}, thr_on = {thr_on}: must be "
                             "0 <= thr_off < thr_on")
        if pre < 0 or post < 0 or max_length <= pre + post:
            raise ValueError(f"pre = {pre}, post = {post}, max_length = {max_length}: "
                             "must be >= 0 and max_length > pre + post")
        self.nsta, self.nlta, self.pre, self.post = nsta, nlta, pre, post
        self.max_length = int(max_length)
        # the trigger may last max_length - pre - post samples (on to off inclusive)
        self.trigger = _Trigger(float(thr_on), float(thr_off),
                                self.max_length - pre - post - 1)
        self.hist = np.zeros(0, dtype=np.int64)    # the last nlta - 1 squared samples
        self.pos = 0                               # samples taken
        self.pending = None                        # [start, on, off, n, cut] not closed

    def feed(self, x):
        """Take the next samples ``x`` (n,); return the :class:`Event` s now complete."""
        x = np.rint(np.asarray(x, dtype=float)).astype(np.int64)
        out = []
        # pieces of at most nlta samples keep the sums below 2·nlta·(2^31)^2 < 2^63
        for k in range(0, x.size, self.nlta):
            out.extend(self._feed(x[k:k + self.nlta]))
        return out

    def _feed(self, x):
        n = x.size
        sq = np.concatenate([self.hist, x * x])
        c = np.concatenate([[0], np.cumsum(sq)])
        h = self.hist.size
        # sample i of sq (stream sample pos - h + i); cft at stream sample s >= nlta - 1
        i = np.arange(h, h + n)
        s = self.pos + np.arange(n)
        cft = np.zeros(n)
        ok = s >= self.nlta - 1
        if ok.any():
            ii = i[ok]
            sta = c[ii + 1] - c[ii + 1 - self.nsta]
            lta = c[ii + 1] - c[ii + 1 - self.nlta]
            with np.errstate(divide="ignore", invalid="ignore"):
                cft[ok] = np.where(lta > 0, (sta.astype(float) * self.nlta)
                                   / (np.where(lta > 0, lta, 1).astype(float) * self.nsta),
                                   0.0)
        self.hist = sq[-(self.nlta - 1):] if self.nlta > 1 else sq[:0]
        i0 = self.pos
        self.pos += n
        out = []
        for on, off in self.trigger.feed(cft, i0):
            out.extend(self._trigger_done(on, off))
        return out + self._close(self.pos)

    def _trigger_done(self, on, off):
        """Merge the trigger [on, off] that ended into the pending event, or open one."""
        out = []
        p = self.pending
        start = max(0, on - self.pre)
        cut = off - on >= self.max_length - self.pre - self.post - 1
        if p is not None and start < p[2] + 1 + self.post:
            if off + 1 + self.post - p[0] <= self.max_length:
                p[2], p[3], p[4] = off, p[3] + 1, cut
                return out
            # the merged record would exceed max_length: the pending one is closed as is
            out.append(self._event(p))
            start = max(start, p[2] + 1 + self.post)
        elif p is not None:
            out.append(self._event(p))
        self.pending = [start, on, off, 1, cut]
        return out

    def _event(self, p):
        end = min(p[2] + 1 + self.post, p[0] + self.max_length)
        self.pending = None
        return Event(int(p[0]), int(end), int(p[1]), int(p[2]), int(p[3]), bool(p[4]))

    def _close(self, pos):
        """Close the pending event once the stream is past its record and the next pre."""
        p = self.pending
        if p is None or self.trigger.on is not None:
            return []
        # a later onset (>= pos) could still merge while its record would start inside
        if pos - self.pre >= p[2] + 1 + self.post:
            return [self._event(p)]
        return []

    @property
    def active(self):
        """Return True while a trigger is on or an event is not yet closed."""
        return self.trigger.on is not None or self.pending is not None

    def flush(self):
        """End the stream: return the events in progress, cut at the stream's end."""
        out = []
        if self.trigger.on is not None:
            on, last = self.trigger.on, self.trigger.last_above
            self.trigger.on = self.trigger.last_above = None
            out.extend(self._trigger_done(on, last))
        if self.pending is not None:
            p = self.pending
            ev = self._event(p)
            out.append(Event(ev.start, min(ev.end, self.pos), ev.on, ev.off,
                             ev.n_triggers, ev.cut))
        return out
