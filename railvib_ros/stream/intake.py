"""The intake of a block stream: announcements, parked blocks, drops and their counters.

Every consumer of a block stream validates each inbound message here, in one place
(:class:`BlockIntake` with the :class:`StreamLimits` of its own scenario), before it
touches it: announcements (sample rate, memory budget), blocks (sizes, finite values,
magnitude bounds, sample rate, window, layout arrays equal to the announced or first-seen
layout) and duplicates (a different payload under a (pass-by, sequence) already taken is a
*conflict*: the pass-by is marked incomplete, whichever arrived first). What the intake
cannot tell is who sent a message (see docs/security.md).
"""

import hashlib
from dataclasses import dataclass

import numpy as np

from railvib_ros.stream.blocks import MalformedBlock, check_block


@dataclass(frozen=True)
class StreamLimits:
    """What a consumer accepts on one block stream, derived from its own scenario (SI).

    sample_rate : Hz, the scenario's: announcements and blocks must have exactly this.
    max_samples : the memory budget: the largest ``PassBy.n_samples`` accepted.
    max_abs : the largest |value| of a block that is physically possible (forces: N,
        velocities: m/s); larger finite values are refused, not turned into overflow.
    unit : of ``max_abs``, for the log.
    max_channels : the most channels (sleepers, or receivers times components) a block
        may have, the scenario's own; 0 = no bound. A larger layout is refused before any
        work (a 3000-sleeper block would otherwise be a new 7 GB response table).
    """

    sample_rate: float
    max_samples: int
    max_abs: float
    unit: str = ""
    max_channels: int = 0

    def check_announcement(self, info):
        """Raise :class:`MalformedBlock` if a :class:`PassByInfo` exceeds these limits."""
        if info.sample_rate != self.sample_rate:
            raise MalformedBlock("sample_rate", f"pass-by {info.id} at {info.sample_rate} Hz,"
                                 f" the scenario's sample rate is {self.sample_rate} Hz")
        if info.n_samples > self.max_samples:
            raise MalformedBlock("budget", f"pass-by {info.id} announces {info.n_samples} "
                                 f"samples, more than the budget of {self.max_samples} "
                                 "(4 records of the scenario)")

    def check_channels(self, n_channels, what="values"):
        """Raise :class:`MalformedBlock` ``layout`` if a block has more than ``max_channels``."""
        if self.max_channels and n_channels > self.max_channels:
            raise MalformedBlock("layout", f"{what} of {n_channels} channels, more than the "
                                 f"{self.max_channels} of the scenario")

    def check_values(self, block, what="values"):
        """Raise :class:`MalformedBlock` ``magnitude`` if |block| exceeds ``max_abs``."""
        peak = float(np.max(np.abs(block))) if block.size else 0.0
        if peak > self.max_abs:
            raise MalformedBlock("magnitude", f"{what} reach {peak:.3g} {self.unit}, beyond "
                                 f"the physical bound {self.max_abs:.3g} {self.unit}")


def _layout_bytes(layout):
    """Layout arrays (name → float array or list of names) as comparable bytes."""
    out = {}
    for k, v in layout.items():
        if isinstance(v, (list, tuple)) and v and isinstance(v[0], str):
            out[k] = repr(list(v)).encode()
        else:
            out[k] = np.ascontiguousarray(v, dtype=np.float64).tobytes()
    return out


def payload_digest(*parts):
    """Return a digest of a message's payload (arrays as bytes, other parts by repr)."""
    h = hashlib.blake2b(digest_size=16)
    for p in parts:
        if isinstance(p, np.ndarray):
            h.update(np.ascontiguousarray(p).tobytes())
        else:
            h.update(repr(p).encode())
        h.update(b"\x00")
    return h.hexdigest()


class Counters:
    """Named event counters of a node (dropped messages, gaps, ...), for diagnostics."""

    def __init__(self, *names):
        self._c = {name: 0 for name in names}

    def inc(self, name, n=1):
        """Add ``n`` to counter ``name`` (created at 0 if new)."""
        self._c[name] = self._c.get(name, 0) + int(n)

    def set(self, name, value):
        """Set counter ``name`` to ``value`` (a gauge, e.g. the publishers of a topic)."""
        self._c[name] = int(value)

    def __getitem__(self, name):
        return self._c.get(name, 0)

    def as_dict(self):
        """Return a copy of all counters."""
        return dict(self._c)

    def summary(self):
        """One line ``name=value ...``, sorted by name."""
        return " ".join(f"{k}={v}" for k, v in sorted(self._c.items()))


def approx_bytes(item):
    """Return roughly the bytes ``item`` holds: its array, bytes and string fields.

    For a ROS message (slots) the sum over its fields (``array.array`` by item size,
    strings and bytes by length, lists 8 bytes an entry, nested tuples as their parts);
    other objects by ``sys.getsizeof``. A bound for budgets, not an exact size.
    """
    import array
    import sys
    if isinstance(item, tuple):
        return sum(approx_bytes(x) for x in item)
    if isinstance(item, array.array):
        return item.itemsize * len(item)
    if isinstance(item, (bytes, bytearray, str)):
        return len(item)
    slots = getattr(type(item), "__slots__", None)
    if not slots:
        return sys.getsizeof(item)
    n = 64
    for name in slots:
        v = getattr(item, name, None)
        if isinstance(v, array.array):
            n += v.itemsize * len(v)
        elif isinstance(v, (bytes, bytearray, str)):
            n += len(v)
        elif isinstance(v, (list, tuple)):
            n += 8 * len(v) + sum(len(x) for x in v if isinstance(x, str))
    return n


class PendingBuffer:
    """Holds items that arrived before their announcement, for at most ``max_age`` s.

    A block can overtake the PassBy that announces it (they travel on different topics).
    Consumers park such a block here under its pass-by id; :meth:`pop` returns the parked
    items of an id in arrival order once the announcement arrives, :meth:`expire` those
    whose announcement never came. Bounded by count and by bytes (:func:`approx_bytes`):
    the oldest go first when either is exceeded.
    """

    def __init__(self, max_age=2.0, max_items=1000, max_bytes=64 << 20):
        """Keep items up to ``max_age`` s, at most ``max_items`` and ``max_bytes`` of them."""
        self.max_age = float(max_age)
        self.max_items = int(max_items)
        self.max_bytes = int(max_bytes)
        self._items = []          # (time, key, item, bytes), in arrival order
        self.nbytes = 0

    def __len__(self):
        return len(self._items)

    def add(self, key, item, now):
        """Park ``item`` under ``key``; return the items pushed out by the size limits."""
        size = approx_bytes(item)
        self._items.append((float(now), key, item, size))
        self.nbytes += size
        out = []
        while self._items and (len(self._items) > self.max_items
                               or self.nbytes > self.max_bytes):
            _, k, it, b = self._items.pop(0)
            self.nbytes -= b
            out.append((k, it))
        return out

    def pop(self, key):
        """Remove and return the items parked under ``key``, in arrival order."""
        out = [it for _, k, it, _ in self._items if k == key]
        self._items = [e for e in self._items if e[1] != key]
        self.nbytes = sum(e[3] for e in self._items)
        return out

    def expire(self, now):
        """Remove and return ``(key, item)`` of the items older than ``max_age``."""
        old = [(k, it) for t, k, it, _ in self._items if now - t > self.max_age]
        self._items = [e for e in self._items if now - e[0] <= self.max_age]
        self.nbytes = sum(e[3] for e in self._items)
        return old


class BlockIntake:
    """The intake of a block stream that every consumer of one makes, ROS-free.

    Keeps the pass-by announcements (the latest ``keep``) and the blocks that overtook
    theirs (:class:`PendingBuffer`, ``hold`` s), and, in the order a node applies them to a
    block:

    1. :meth:`announced`: the announcement of its pass-by, or none: the block is parked
       until it comes, or counted ``dropped_unknown_pass_by`` if older than every
       announced pass-by (that announcement never will come);
    2. :meth:`valid`: the node's check of the block; a :class:`MalformedBlock` is counted
       ``dropped_<reason>``;
    3. :meth:`starts`: whether a block may open its pass-by; one that is not the first
       (a node that joined mid-stream) makes it skip the pass-by (``skipping``), counted
       ``dropped_mid_pass_by``;
    4. :meth:`in_sequence`: the :class:`SeqStatus` of the block; duplicates and blocks past
       the end are counted ``dropped_old``, gaps ``gaps`` and ``blocks_lost``.

    Each drop is counted on ``counters`` and logged through ``log``.

    Parameters
    ----------
    counters : Counters
        The node's counters.
    log : callable
        ``log(text, level="warning", throttle=False)``, level "info" or "warning": the
        node's logger; ``throttle`` for the drops, which may come in floods.
    hold : float
        Seconds a block may wait for its announcement.
    keep : int
        Announcements remembered.
    noun : str
        What a block is called in the log line of an unannounced one.
    gap_note : str
        What the log line of a sequence gap says follows from it.
    """

    def __init__(self, counters, log, hold=10.0, keep=20, noun="block",
                 gap_note="results marked incomplete", limits=None):
        """Start with no announcement and nothing parked."""
        self.counters = counters
        self.log = log
        self.keep = int(keep)
        self.noun = noun
        self.gap_note = gap_note
        self.limits = limits
        self.passes = {}            # pass-by id -> announcement
        self.pending = PendingBuffer(max_age=hold)
        self.skipping = None        # pass-by id joined mid-stream
        self._layouts = {}          # (stream, pass-by id) -> {name: bytes}, first seen
        self._digests = {}          # (stream, pass-by id) -> {sequence: payload digest}
        self._reasons = {}          # pass-by id -> set of reasons it is incomplete
        self.suspect = ""           # set while the graph shows more than one publisher

    # ------------------------------------------------------------- validation
    def admit(self, info):
        """Return True if announcement ``info`` is within the limits, else drop it."""
        if self.limits is not None:
            try:
                self.limits.check_announcement(info)
            except MalformedBlock as exc:
                self.drop("dropped_pass_by", f"PassBy {info.id} rejected: {exc}")
                return False
        return True

    def check(self, info, sequence, values, n_samples, n_channels, sample_rate,
              layout=None, window=None, expected_window=None, stream="", what="values"):
        """Validate a block of pass-by ``info``; return it as (n_samples, n_channels).

        Raises :class:`MalformedBlock`: ``size``, ``length``, ``nan`` (as
        :func:`check_block`), ``sample_rate`` (other than announced), ``window`` (other
        than ``expected_window``), ``layout`` (an array of ``layout``, name → array, not
        equal to the first one seen for this pass-by and stream, or to the one given as
        reference by :meth:`set_layout`), ``magnitude`` (beyond the limits).
        """
        if not sample_rate == info.sample_rate:
            raise MalformedBlock("sample_rate", f"block at {sample_rate} Hz, pass-by "
                                 f"{info.id} announced {info.sample_rate} Hz")
        if expected_window is not None and window != expected_window:
            raise MalformedBlock("window", f"block with window {window!r}, expected "
                                 f"{expected_window!r}")
        if self.limits is not None:
            self.limits.check_channels(n_channels, what)
        block = check_block(values, n_samples, n_channels,
                            expected_n_samples=info.block_size(sequence), what=what)
        if layout:
            key = (stream, info.id)
            seen = self._layouts.get(key)
            now = _layout_bytes(layout)
            if seen is None:
                self._layouts[key] = now
                while len(self._layouts) > 2 * self.keep:
                    self._layouts.pop(next(iter(self._layouts)))
            else:
                for k, b in now.items():
                    if seen.get(k) != b:
                        raise MalformedBlock("layout", f"{k} differs from the layout of "
                                             f"pass-by {info.id}'s first block")
        if self.limits is not None:
            self.limits.check_values(block, what)
        return block

    def set_layout(self, stream, pass_by_id, layout):
        """Give the reference layout of a stream's pass-by (the configured receivers).

        Kept if the pass-by already has one (the first given or seen wins).
        """
        if (stream, pass_by_id) not in self._layouts:
            self._layouts[(stream, pass_by_id)] = _layout_bytes(layout)

    def duplicate(self, pass_by_id, sequence, digest, stream=""):
        """Return "new", "same" (a harmless repeat: drop it) or "conflict" for a block.

        A conflict (another payload under a (pass-by, sequence) already taken, whichever
        came first) marks the pass-by incomplete (reason ``conflict``), is counted
        ``conflicts`` and logged; the block is dropped.
        """
        key = (stream, pass_by_id)
        seen = self._digests.setdefault(key, {})
        while len(self._digests) > 2 * self.keep:
            self._digests.pop(next(iter(self._digests)))
        old = seen.get(sequence)
        if old is None:
            seen[sequence] = digest
            return "new"
        if old == digest:
            self.drop("dropped_old", f"pass-by {pass_by_id} block {sequence} dropped "
                      "(a repeat)")
            return "same"
        self.taint(pass_by_id, "conflict")
        self.counters.inc("conflicts")
        self.log(f"pass-by {pass_by_id} block {sequence}{' of ' + stream if stream else ''}"
                 ": two different payloads (another publisher?): the pass-by is marked "
                 "incomplete (conflict)")
        return "conflict"

    def taint(self, pass_by_id, reason):
        """Mark pass-by ``pass_by_id`` incomplete for ``reason``."""
        self._reasons.setdefault(pass_by_id, set()).add(reason)
        while len(self._reasons) > 4 * self.keep:
            self._reasons.pop(min(self._reasons))

    def reasons(self, pass_by_id):
        """Return the sorted reasons a pass-by is incomplete for (empty: none known)."""
        return tuple(sorted(self._reasons.get(pass_by_id, ())))

    def taken(self, pass_by_id):
        """Account for a block of ``pass_by_id`` taken in: taints it while ``suspect``."""
        if self.suspect:
            self.taint(pass_by_id, "publishers")

    def announce(self, pass_by_id, info):
        """Record the announcement ``info`` of a pass-by.

        Returns
        -------
        renewed : bool
            True if the id announced another pass-by before (its producer restarted): the
            node drops what it holds of the old one.
        parked : list
            The items parked for this pass-by, in arrival order: the node takes them now.
        """
        old = self.passes.get(pass_by_id)
        renewed = old is not None and old != info
        if renewed:
            self.log(f"pass-by {pass_by_id} announced anew: a new stream", level="info")
            if self.skipping == pass_by_id:
                self.skipping = None
        self.passes[pass_by_id] = info
        while len(self.passes) > self.keep:
            self.passes.pop(min(self.passes))
        return renewed, [item for _, item in self.pending.pop(pass_by_id)]

    def announced(self, pass_by_id, sequence, item, now):
        """Return the announcement of block ``sequence``'s pass-by, or None.

        None: ``item`` is parked until the announcement comes (:meth:`announce` returns it)
        or dropped as unknown, when older than every announced pass-by.
        """
        info = self.passes.get(pass_by_id)
        if info is None:
            if self.passes and pass_by_id <= max(self.passes):
                self.unknown(pass_by_id, sequence)    # never will be announced
            else:
                for pid, (seq, _) in self.pending.add(pass_by_id, (sequence, item), now):
                    self.unknown(pid, seq)
        return info

    def valid(self, pass_by_id, sequence, check, *args):
        """Return ``check(*args)``, or None if it raises :class:`MalformedBlock` (dropped)."""
        try:
            return check(*args)
        except MalformedBlock as exc:
            self.drop("dropped_" + exc.reason,
                      f"pass-by {pass_by_id} block {sequence} dropped: {exc}")
            return None

    def starts(self, pass_by_id, sequence):
        """Return True if block ``sequence`` may open its pass-by: the first block.

        A later block means the node joined the pass-by mid-stream: it skips to the next
        one (``skipping``).
        """
        if sequence == 0:
            return True
        self.skipping = pass_by_id
        self.counters.inc("dropped_mid_pass_by")
        self.log(f"joined pass-by {pass_by_id} at block {sequence}: skipping to the next "
                 "pass-by")
        return False

    def in_sequence(self, pass_by_id, sequence, status, what=""):
        """Return False for a block to drop (``status`` "old" or "beyond"), else True.

        A gap (``status.missing``) is counted and logged (``what``: the stream's name and
        a space, or nothing).
        """
        if status.kind in ("old", "beyond"):
            self.drop("dropped_old", f"pass-by {pass_by_id} block {sequence} dropped "
                      f"({status.kind})")
            return False
        if status.missing:
            self.counters.inc("gaps")
            self.counters.inc("blocks_lost", len(status.missing))
            self.log(f"pass-by {pass_by_id}: sequence gap, {what}blocks "
                     f"{list(status.missing)} lost; {self.gap_note}")
        return True

    def expire(self, now):
        """Drop the parked items whose announcement did not come in time (unknown)."""
        for pid, (seq, _) in self.pending.expire(now):
            self.unknown(pid, seq)

    def unknown(self, pass_by_id, sequence):
        """Drop block ``sequence`` of a pass-by never announced."""
        self.drop("dropped_unknown_pass_by",
                  f"{self.noun} {sequence} of unannounced pass-by {pass_by_id} dropped")

    def drop(self, counter, text):
        """Count a dropped message on ``counter`` and log ``text`` (throttled)."""
        self.counters.inc(counter)
        self.log(text, throttle=True)
