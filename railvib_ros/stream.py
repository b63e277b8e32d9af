"""Stream bookkeeping of the node graph (pure numpy, no ROS).

A pass-by record of ``n_samples`` samples is streamed as blocks of ``block_length``
samples (the last block may be shorter), numbered 0, 1, ... within the pass-by. The nodes
use the pieces here to

* split a record into blocks (:func:`block_slices`) and put it back together
  (:class:`BlockAssembler`, which leaves lost blocks as zeros and says so);
* detect sequence gaps, duplicates and mid-pass-by joins (:class:`SequenceTracker`);
* validate an incoming block before touching it (:func:`check_block`, raising
  :class:`MalformedBlock` with the reason);
* take the blocks of a stream in, whatever the node does with them (:class:`BlockIntake`:
  announcements, blocks ahead of theirs, malformed blocks, mid-stream joins, gaps);
* count what was dropped (:class:`Counters`), pace a stream on a simulated clock
  (:class:`SimClock`) and bound the blocks in flight (:class:`CreditWindow`);
* convert between float seconds and ROS ``(sec, nanosec)`` stamps.

Seeds: pass-by ``i`` (0, 1, ...) of a run uses unevenness seed ``base_seed + i``
(:func:`pass_seed`), so consecutive pass-bys differ and every one is reproducible.
"""

from dataclasses import dataclass, field
import math

import numpy as np


class MalformedBlock(ValueError):
    """An incoming block that cannot be used; ``reason`` is a short counter key."""

    def __init__(self, reason, detail):
        super().__init__(f"{reason}: {detail}")
        self.reason = reason
        self.detail = detail


def n_blocks(n_samples, block_length):
    """Return the number of blocks of ``block_length`` that hold ``n_samples`` samples."""
    n_samples, block_length = int(n_samples), int(block_length)
    if block_length < 1:
        raise ValueError(f"block_length = {block_length} must be >= 1")
    if n_samples < 0:
        raise ValueError(f"n_samples = {n_samples} must be >= 0")
    return -(-n_samples // block_length)


def block_slices(n_samples, block_length):
    """Sample slices of the blocks of a record, in sequence order."""
    nb = n_blocks(n_samples, block_length)
    return [slice(k * block_length, min((k + 1) * block_length, n_samples)) for k in range(nb)]


def block_size(sequence, n_samples, block_length):
    """Return the number of samples in block ``sequence`` of a record (0 past the end)."""
    start = int(sequence) * int(block_length)
    return max(0, min(int(block_length), int(n_samples) - start))


def pass_seed(base_seed, index):
    """Unevenness seed of pass-by ``index`` (0, 1, ...) of a run: ``base_seed + index``."""
    if index < 0:
        raise ValueError(f"pass-by index = {index} must be >= 0")
    return int(base_seed) + int(index)


def to_stamp(t):
    """Float seconds → ``(sec, nanosec)`` of a ROS time, rounded to the nanosecond."""
    ns = int(round(float(t) * 1e9))
    return ns // 1_000_000_000, ns % 1_000_000_000


def from_stamp(sec, nanosec):
    """``(sec, nanosec)`` of a ROS time → float seconds."""
    return int(sec) + int(nanosec) * 1e-9


def check_block(values, n_samples, n_channels, expected_n_samples=None, what="values"):
    """Check a flattened (n_samples × n_channels) block; return it as (n_samples, n_channels).

    Raises :class:`MalformedBlock` with reason ``"size"`` (wrong lengths), ``"nan"``
    (non-finite values) or ``"length"`` (``n_samples`` other than the expected size of
    that block).
    """
    a = np.asarray(values, dtype=np.float64)
    n_samples, n_channels = int(n_samples), int(n_channels)
    if n_samples < 1 or n_channels < 1:
        raise MalformedBlock("size", f"n_samples = {n_samples}, channels = {n_channels}")
    if a.ndim != 1 or a.size != n_samples * n_channels:
        raise MalformedBlock(
            "size", f"{what} has {a.size} values, expected n_samples × channels = "
            f"{n_samples} × {n_channels} = {n_samples * n_channels}")
    if expected_n_samples is not None and n_samples != int(expected_n_samples):
        raise MalformedBlock(
            "length", f"block has {n_samples} samples, expected {int(expected_n_samples)}")
    if not np.all(np.isfinite(a)):
        raise MalformedBlock("nan", f"{what} holds {np.count_nonzero(~np.isfinite(a))} "
                             "non-finite values")
    return a.reshape(n_samples, n_channels)


@dataclass(frozen=True)
class PassByInfo:
    """What a PassBy message announces, as plain numbers (SI units).

    start_time : s, simulated time of the first sample; sample_rate : Hz;
    passage_time : s, the averaging time of the band levels.
    """

    id: int
    n_samples: int
    block_length: int
    sample_rate: float
    start_time: float = 0.0
    passage_time: float = 0.0
    excitation: str = "total"
    window: str = "rectangular"
    window_flat_fraction: float = 0.0
    config_digest: str = ""
    seed: int = 0

    def __post_init__(self):
        if self.n_samples < 1:
            raise ValueError(f"pass-by {self.id}: n_samples = {self.n_samples} must be >= 1")
        if self.block_length < 1:
            raise ValueError(f"pass-by {self.id}: block_length = {self.block_length} must be"
                             " >= 1")
        if not (self.sample_rate > 0 and math.isfinite(self.sample_rate)):
            raise ValueError(f"pass-by {self.id}: sample_rate = {self.sample_rate} must be > 0")

    @property
    def n_blocks(self):
        """Return the number of blocks of the pass-by."""
        return n_blocks(self.n_samples, self.block_length)

    @property
    def record_time(self):
        """Return the length of the record, s."""
        return self.n_samples / self.sample_rate

    @property
    def end_time(self):
        """Return the simulated time after the last sample, s."""
        return self.start_time + self.record_time

    def block_size(self, sequence):
        """Return the number of samples in block ``sequence``."""
        return block_size(sequence, self.n_samples, self.block_length)

    def block_start_time(self, sequence):
        """Return the simulated time of the first sample of block ``sequence``, s."""
        return self.start_time + sequence * self.block_length / self.sample_rate


@dataclass
class SeqStatus:
    """Result of :meth:`SequenceTracker.check`.

    kind : "ok" (the expected block), "gap" (a later block: ``missing`` were lost),
    "first_late" (the first block seen has sequence > 0: joined mid-pass-by),
    "old" (duplicate or out of order: drop it) or "beyond" (past the announced end).
    """

    kind: str
    missing: tuple = ()


class SequenceTracker:
    """Checks the block sequence numbers of one pass-by, in arrival order."""

    def __init__(self, n_blocks_expected=None):
        self.n_blocks = n_blocks_expected
        self.next = 0
        self.received = 0
        self.missing = []

    @property
    def complete(self):
        """Return True while no block has been lost."""
        return not self.missing

    def check(self, sequence):
        """Account for block ``sequence`` arriving; return a :class:`SeqStatus`."""
        sequence = int(sequence)
        if self.n_blocks is not None and sequence >= self.n_blocks:
            return SeqStatus("beyond")
        if sequence < self.next:
            return SeqStatus("old")
        if self.received == 0 and sequence > 0:
            lost = tuple(range(0, sequence))
            kind = "first_late"
        elif sequence > self.next:
            lost = tuple(range(self.next, sequence))
            kind = "gap"
        else:
            lost, kind = (), "ok"
        self.missing.extend(lost)
        self.next = sequence + 1
        self.received += 1
        return SeqStatus(kind, lost)

    def finish(self):
        """Mark the blocks never received at the end of the pass-by as missing."""
        if self.n_blocks is not None and self.next < self.n_blocks:
            self.missing.extend(range(self.next, self.n_blocks))
            self.next = self.n_blocks
        return self.complete


class BlockAssembler:
    """Puts the blocks of one pass-by back into an (n_samples, n_channels) record.

    Lost blocks stay zero and make the record incomplete. ``finished`` turns true when the
    last block arrives or every block has arrived.
    """

    def __init__(self, info, n_channels):
        self.info = info
        self.data = np.zeros((info.n_samples, int(n_channels)))
        self.tracker = SequenceTracker(info.n_blocks)
        self.last_seen = False
        self.upstream_complete = True

    @property
    def n_channels(self):
        """Return the number of channels (receivers)."""
        return self.data.shape[1]

    @property
    def n_received(self):
        """Return the number of blocks received so far."""
        return self.tracker.received

    @property
    def samples_received(self):
        """Return the number of samples up to the end of the latest block received."""
        return min(self.info.n_samples, self.tracker.next * self.info.block_length)

    @property
    def finished(self):
        """Return True once the last block arrived or all blocks did."""
        return self.last_seen or self.tracker.next >= self.info.n_blocks

    @property
    def complete(self):
        """Return True if every block so far arrived and upstream reported no loss."""
        return self.tracker.complete and self.upstream_complete

    def add(self, sequence, block, last=False, upstream_complete=True):
        """Store block ``sequence`` (n, n_channels); return the :class:`SeqStatus`.

        Blocks of the wrong size raise :class:`MalformedBlock`; duplicates and blocks past
        the end are not stored (status "old" or "beyond").
        """
        block = np.asarray(block, dtype=float)
        expected = self.info.block_size(sequence)
        if block.ndim != 2 or block.shape != (expected, self.n_channels):
            raise MalformedBlock("size", f"block {sequence} has shape {block.shape}, expected "
                                 f"({expected}, {self.n_channels})")
        status = self.tracker.check(sequence)
        if status.kind in ("old", "beyond"):
            return status
        start = int(sequence) * self.info.block_length
        self.data[start:start + expected] = block
        self.last_seen = self.last_seen or bool(last)
        self.upstream_complete = self.upstream_complete and bool(upstream_complete)
        return status

    def finish(self):
        """Close the record: blocks not received count as missing; return ``complete``."""
        self.tracker.finish()
        return self.complete


class Counters:
    """Named event counters of a node (dropped messages, gaps, ...), for diagnostics."""

    def __init__(self, *names):
        self._c = {name: 0 for name in names}

    def inc(self, name, n=1):
        """Add ``n`` to counter ``name`` (created at 0 if new)."""
        self._c[name] = self._c.get(name, 0) + int(n)

    def __getitem__(self, name):
        return self._c.get(name, 0)

    def as_dict(self):
        """Return a copy of all counters."""
        return dict(self._c)

    def summary(self):
        """One line ``name=value ...``, sorted by name."""
        return " ".join(f"{k}={v}" for k, v in sorted(self._c.items()))


class SimClock:
    """A simulated clock ticking at ``real_time_factor`` times the wall clock.

    sim(wall) = sim_epoch + (wall - wall_epoch)·rtf. With rtf = 0 the clock does not pace:
    every simulated time is due at once (``wall_at`` returns -inf).
    """

    def __init__(self, real_time_factor, wall_epoch, sim_epoch=None):
        rtf = float(real_time_factor)
        if not (rtf >= 0.0 and math.isfinite(rtf)):
            raise ValueError(f"real_time_factor = {rtf} must be >= 0")
        self.rtf = rtf
        self.wall_epoch = float(wall_epoch)
        self.sim_epoch = float(wall_epoch if sim_epoch is None else sim_epoch)

    def now(self, wall):
        """Return the simulated time at wall-clock time ``wall`` (sim_epoch if not pacing)."""
        if self.rtf == 0.0:
            return self.sim_epoch
        return self.sim_epoch + (float(wall) - self.wall_epoch) * self.rtf

    def wall_at(self, sim):
        """Wall-clock time at which simulated time ``sim`` is reached."""
        if self.rtf == 0.0:
            return -math.inf
        return self.wall_epoch + (float(sim) - self.sim_epoch) / self.rtf

    def next_start(self, previous_end, wall):
        """Start time of the next pass-by: right after the previous one, not in the past."""
        if previous_end is None:
            return self.now(wall)
        return max(float(previous_end), self.now(wall))


class CreditWindow:
    """Bounds the blocks in flight between a producer and the consumer that acknowledges.

    ``sent`` counts published blocks by a running index; ``ack`` records the running index
    of the latest block the consumer has processed. ``in_flight`` = sent - acknowledged.
    """

    def __init__(self, size):
        if int(size) < 1:
            raise ValueError(f"window size = {size} must be >= 1")
        self.size = int(size)
        self.n_sent = 0
        self.n_acked = 0
        self._index = {}

    def sent(self, pass_by_id, sequence):
        """Record a published block; return its running index."""
        self._index[(int(pass_by_id), int(sequence))] = self.n_sent
        self.n_sent += 1
        if len(self._index) > 4 * self.size:  # forget blocks long acknowledged
            keep = self.n_sent - 2 * self.size
            self._index = {k: v for k, v in self._index.items() if v >= keep}
        return self.n_sent - 1

    def ack(self, pass_by_id, sequence):
        """Record that the consumer processed this block (and so all earlier ones)."""
        i = self._index.get((int(pass_by_id), int(sequence)))
        if i is not None:
            self.n_acked = max(self.n_acked, i + 1)

    def ack_all(self):
        """Forget the blocks in flight (the consumer went away)."""
        self.n_acked = self.n_sent

    @property
    def in_flight(self):
        """Return the number of blocks published but not yet acknowledged."""
        return self.n_sent - self.n_acked

    @property
    def open(self):
        """Return True if another block may be published."""
        return self.in_flight < self.size


@dataclass
class BandSummary:
    """Band levels of one receiver for one pass-by, for a human summary line."""

    receiver: str
    frequencies: np.ndarray
    levels: np.ndarray
    complete: bool = True
    distance: float = field(default=float("nan"))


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
        flag = "" if b.complete else "  INCOMPLETE (blocks lost)"
        lines.append(f"  {b.receiver:>10s}{where}: overall {overall_level(lv):5.1f} dB re 1e-9"
                     f" m/s, {peak}{flag}")
    return "\n".join(lines)


class SparseBlockConvolver:
    """Causal block convolution v[n] = Σ_i Σ_m h[m, i] F_i[n − m] for sparse force blocks.

    Same result as :class:`railvib_ros.coupling.BlockConvolver` (and so as
    :func:`railvib_ros.coupling.convolve` of the whole record), made fast enough for the
    live stream: the responses are transformed once for one FFT size (blocks of up to
    ``block_length`` samples), stored per sleeper, and a block only touches the sleepers
    whose force in it is not all zero. On the unwrapped track only the ``n_bays`` sleepers
    around the train carry force at any instant, a fifth of them for the paper's case.

    Parameters
    ----------
    h : (n_taps, n_s, n_rec) m/(s·N) per sample
        From :func:`railvib_ros.coupling.impulse_responses`.
    block_length : int
        Largest block that :meth:`process` will be given, samples.
    """

    def __init__(self, h, block_length):
        """Transform ``h`` for blocks of up to ``block_length`` samples."""
        from scipy import fft as sfft
        self._fft = sfft
        h = np.asarray(h, dtype=float)
        if h.ndim != 3:
            raise ValueError(f"h must have shape (n_taps, n_s, n_rec), got {h.shape}")
        self.block_length = int(block_length)
        if self.block_length < 1:
            raise ValueError(f"block_length = {block_length} must be >= 1")
        self.n_taps, self.n_sleepers, self.n_receivers = h.shape
        self.n_fft = sfft.next_fast_len(self.block_length + self.n_taps - 1, real=True)
        # (n_f, n_s, n_rec): per frequency, the sleepers of a block are one contiguous
        # (n_active, n_rec) matrix, so the sum over sleepers is one batched product
        self._H = sfft.rfft(h, n=self.n_fft, axis=0)
        self.reset()

    def twin(self):
        """Return a second convolver of the same responses (shared), in zero state."""
        import copy
        other = copy.copy(self)
        other.reset()
        return other

    def reset(self):
        """Forget the past: the next block starts from zero state."""
        self._tail = np.zeros((self.n_taps - 1, self.n_receivers))

    def process(self, block):
        """Convolve the next ``n_b`` samples (n_b, n_s) N; return (n_b, n_rec) m/s."""
        block = np.asarray(block, dtype=float)
        if block.ndim != 2 or block.shape[1] != self.n_sleepers:
            raise ValueError(f"block must have shape (n_b, {self.n_sleepers}), "
                             f"got {block.shape}")
        n_b = block.shape[0]
        if n_b > self.block_length:
            raise ValueError(f"block of {n_b} samples exceeds block_length = "
                             f"{self.block_length}")
        n_y = n_b + self.n_taps - 1
        active = np.flatnonzero(np.any(block != 0.0, axis=0))
        if active.size:
            # the loaded sleepers surround the train: one span, the zero columns inside it
            # add nothing
            lo, hi = int(active[0]), int(active[-1]) + 1
            F = self._fft.rfft(block[:, lo:hi], n=self.n_fft, axis=0)    # (n_f, n_a)
            V = np.matmul(F[:, None, :], self._H[:, lo:hi, :])[:, 0, :]   # (n_f, n_rec)
            y = self._fft.irfft(V, n=self.n_fft, axis=0)[:n_y]
        else:
            y = np.zeros((n_y, self.n_receivers))
        y[:self.n_taps - 1] += self._tail
        self._tail = y[n_b:].copy()
        return y[:n_b]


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
                               start_time=info.start_time - lead / info.sample_rate)


class PendingBuffer:
    """Holds items that arrived before their announcement, for at most ``max_age`` s.

    A block can overtake the PassBy that announces it (they travel on different topics).
    Consumers park such a block here under its pass-by id; :meth:`pop` returns the parked
    items of an id in arrival order once the announcement arrives, :meth:`expire` those
    whose announcement never came.
    """

    def __init__(self, max_age=2.0, max_items=1000):
        """Keep items up to ``max_age`` seconds, at most ``max_items`` of them."""
        self.max_age = float(max_age)
        self.max_items = int(max_items)
        self._items = []          # (time, key, item), in arrival order

    def __len__(self):
        return len(self._items)

    def add(self, key, item, now):
        """Park ``item`` under ``key``; return the items pushed out by the size limit."""
        self._items.append((float(now), key, item))
        over = len(self._items) - self.max_items
        if over > 0:
            out, self._items = self._items[:over], self._items[over:]
            return [(k, it) for _, k, it in out]
        return []

    def pop(self, key):
        """Remove and return the items parked under ``key``, in arrival order."""
        out = [it for _, k, it in self._items if k == key]
        self._items = [e for e in self._items if e[1] != key]
        return out

    def expire(self, now):
        """Remove and return ``(key, item)`` of the items older than ``max_age``."""
        old = [(k, it) for t, k, it in self._items if now - t > self.max_age]
        self._items = [e for e in self._items if now - e[0] <= self.max_age]
        return old


class LeadAligner:
    """Re-blocks a streamed convolution output that runs ``lead`` samples late.

    Impulse responses stored with ``lead`` samples before t = 0 (the acausal part of a
    hysteretically damped response, :func:`railvib_ros.coupling.impulse_responses`) make a
    causal block convolver emit sample n of the velocity only with input sample
    n + ``lead``. Pushing the convolver output here drops the first ``lead`` samples and
    hands back the velocity in the blocks of the input (same numbering, same sizes), so
    the stream equals :func:`railvib_ros.coupling.convolve` with that ``lead``. After the
    last input block, feed ``remaining`` zero samples through the convolver to get the
    rest.

    Parameters
    ----------
    lead : int
        Samples the output runs late.
    n_samples : int
        Samples of the record (of the pass-by).
    block_length : int
        Samples per block (the last one may be shorter).
    n_channels : int
        Output channels (receivers).
    """

    def __init__(self, lead, n_samples, block_length, n_channels):
        """Start a record; nothing pushed yet."""
        if int(lead) < 0:
            raise ValueError(f"lead = {lead} must be >= 0")
        self.lead = int(lead)
        self.n_samples = int(n_samples)
        self.block_length = int(block_length)
        self._buf = np.zeros((0, int(n_channels)))
        self._pushed = 0           # convolver output samples received
        self._next = 0             # next block to hand out

    @property
    def remaining(self):
        """Return the output samples still needed to complete the record."""
        return max(0, self.n_samples + self.lead - self._pushed)

    @property
    def done(self):
        """Return True once every block has been handed out."""
        return self._next >= n_blocks(self.n_samples, self.block_length)

    def push(self, y):
        """Add convolver output (n, n_channels); return the completed ``[(sequence, block)]``."""
        y = np.asarray(y, dtype=float)
        start = self._pushed
        self._pushed += y.shape[0]
        skip = max(0, min(y.shape[0], self.lead - start))     # before t = 0
        self._buf = np.vstack([self._buf, y[skip:]])
        out = []
        while not self.done:
            size = block_size(self._next, self.n_samples, self.block_length)
            if self._buf.shape[0] < size:
                break
            out.append((self._next, self._buf[:size].copy()))
            self._buf = self._buf[size:]
            self._next += 1
        return out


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
                 gap_note="results marked incomplete"):
        """Start with no announcement and nothing parked."""
        self.counters = counters
        self.log = log
        self.keep = int(keep)
        self.noun = noun
        self.gap_note = gap_note
        self.passes = {}            # pass-by id -> announcement
        self.pending = PendingBuffer(max_age=hold)
        self.skipping = None        # pass-by id joined mid-stream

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
