"""A SeedLink server (protocol 3.1) of the live digitiser counts, and their record packer.

No Python library implements the server side of SeedLink; this module does, from the
protocol's description (SeisComP ``seedlink`` documentation, libslink/ObsPy clients):

* **Framing.** A data packet is ``SL`` + the six hex digits of the station's sequence number
  (24 bit, wrapping) + one 512-byte miniSEED record (Steim-2 counts, blockette 1000); an
  INFO packet is ``SLINFO *`` (more follow) or ``SLINFO  `` (the last) + a 512-byte ASCII
  miniSEED record carrying part of the XML document.
* **Handshake.** Commands are ASCII lines ending in CR and/or LF: ``HELLO`` (two lines:
  ``SeedLink v3.1 (...) :: SLPROTO:3.1 NSWILDCARD`` and the organization), ``CAT``,
  ``INFO ID|CAPABILITIES|STATIONS|STREAMS|GAPS|CONNECTIONS|ALL``, ``BYE``; multi-station mode
  ``STATION sta [net]`` (``?``/``*`` wildcards), ``SELECT [!][LL]CCC[.T]`` (``?``
  wildcards, ``-`` a blank of the location), one action ``DATA [seq [time]]``, ``FETCH
  [seq [time]]`` or ``TIME begin [end]`` per station, then ``END`` starts the stream;
  without ``STATION`` the action selects every station and starts at once (uni-station
  mode). Each command but ``END`` is answered ``OK`` or ``ERROR``; times are
  ``YYYY,MM,DD,hh,mm,ss``.
* **Resume.** ``DATA n`` starts with the station's packet ``n`` (what ObsPy sends after a
  reconnect: its last sequence number + 1), so a client that reconnects loses and repeats
  nothing while the packet is still in the ring; a number older than the ring starts at
  its oldest packet, one not yet used (or no number) at the next packet.
* **Windows.** ``TIME b e`` (and ``DATA n b``) sends the packets that overlap the window
  from the ring; once every selected station's streams have passed ``e`` the server
  sends ``END`` and closes, as ``FETCH`` does when the ring is exhausted.

Bounds (memory is stations × ``ring_bytes`` + clients × (``write_limit`` + one line +
the kernel's send buffer, :data:`SNDBUF`)):

* a ring per station of at most ``ring_bytes`` (default :data:`RING_BYTES`, 4 MiB: 8066
  packets; site_demo's quiet 1 kHz channel packs 721 samples a record: 97 min of it): the
  oldest packets go first;
* at most ``max_clients`` connections (default :data:`MAX_CLIENTS`); one more is closed at
  once, logged (one line a second at most);
* a command line of at most :data:`MAX_LINE` bytes, printable ASCII: a longer line, or
  binary bytes, drop the client with a log line; :data:`MAX_ERRORS` commands answered
  ``ERROR`` drop it too;
* each client's send buffer holds at most ``write_limit`` bytes (default
  :data:`WRITE_LIMIT`): past that the client is not written to (its packets wait in the
  ring); one that has not read for ``stall_timeout`` s (default :data:`STALL_TIMEOUT`) is
  dropped with a log line. The others are served from the same event loop meanwhile;
* a client silent for ``handshake_timeout`` s (default :data:`HANDSHAKE_TIMEOUT`) before it
  starts streaming is dropped with a log line (a connection that holds a slot for nothing).

The server runs an asyncio event loop in one thread (no thread per client): the producer
(:class:`railvib_ros.nodes.seedlink` 's ROS callbacks) hands records over with
:meth:`SeedLinkServer.add_records`, which is thread-safe. It binds to 127.0.0.1 unless
told otherwise.

The records come from :class:`RecordPacker`: the counts of each channel of the
``railvib_ros/SensorRaw`` blocks, one contiguous run of delivered samples after another
(a dropout or a lost block is a gap), timed and traced as ``railvib_record --mseed``
writes them (:func:`railvib_ros.io.seismo.live_trace`), packed by ObsPy into 512-byte
Steim-2 records: a record goes out when full, or when its first sample has waited
``flush_after`` s (then partly filled).
"""

from __future__ import annotations

import asyncio
import fnmatch
import io
import re
import socket
import threading
import time
from collections import deque
from dataclasses import dataclass
from xml.sax.saxutils import quoteattr

import numpy as np

__all__ = ["Record", "RecordPacker", "SeedLinkServer", "RING_BYTES", "MAX_CLIENTS",
           "WRITE_LIMIT", "STALL_TIMEOUT", "MAX_LINE", "MAX_ERRORS", "RECLEN", "PACKET"]

RECLEN = 512                 # bytes of a miniSEED record (SeedLink 3)
PACKET = 8 + RECLEN          # bytes of a SeedLink packet
SEQ_MOD = 1 << 24            # sequence numbers: 6 hex digits
RING_BYTES = 4 << 20         # per station
MAX_CLIENTS = 256
WRITE_LIMIT = 256 << 10      # bytes queued per client before it is not written to
SNDBUF = 64 << 10            # the kernel's send buffer per client (Linux doubles it)
STALL_TIMEOUT = 30.0         # s a client may not read before it is dropped
HANDSHAKE_TIMEOUT = 60.0     # s a client may stay silent before its END
MAX_LINE = 255               # bytes of a command line
MAX_ERRORS = 8               # commands answered ERROR before the client is dropped
VERSION = "3.1"
SOFTWARE = f"SeedLink v{VERSION} (railvib_ros)"
CAPABILITIES = f"SLPROTO:{VERSION} NSWILDCARD"
# INFO CAPABILITIES (what ObsPy's EasySeedLinkClient asks before multi-station mode)
_INFO_CAPS = ("dialup", "multistation", "window-extraction", "info:id", "info:capabilities",
              "info:stations", "info:streams", "info:gaps", "info:connections", "info:all")
_SELECTOR = re.compile(r"^(!?)([A-Z0-9?\-]{2})?([A-Z0-9?]{3})(?:\.([DECTLO]))?$")


def _mseed(trace, encoding):
    """Return ``trace`` as 512-byte big-endian miniSEED records (ObsPy's libmseed writer).

    ObsPy's own MSEED writer, called directly: ``Trace.write(format="MSEED")`` finds it
    through the package metadata's entry points on every call, three quarters of the
    cost of a 512-byte record (measured, bench/bench_seedlink.py).
    """
    from obspy import Stream
    buf = io.BytesIO()
    try:
        from obspy.io.mseed.core import _write_mseed
    except ImportError:  # pragma: no cover - another ObsPy layout
        trace.write(buf, format="MSEED", reclen=RECLEN, encoding=encoding, byteorder=">")
    else:
        _write_mseed(Stream([trace]), buf, encoding=encoding, reclen=RECLEN, byteorder=">")
    return buf.getvalue()


@dataclass(frozen=True)
class Record:
    """One 512-byte miniSEED record of a channel; times in s since 1970 (UTC)."""

    net: str
    sta: str
    loc: str
    cha: str
    start: float        # first sample
    end: float          # last sample
    n: int              # samples
    data: bytes


class _Run:
    """The samples of a channel not yet in a full record (one contiguous run)."""

    __slots__ = ("t0", "offset", "chunks", "n", "next_index", "waiting_since", "clock")

    def __init__(self, t0, index, now, clock=(0, 0)):
        self.t0 = t0                 # time of the run's first sample
        self.clock = clock           # its blocks' (clock_state, timing_quality)
        self.offset = 0              # samples of the run already in records
        self.chunks = []
        self.n = 0
        self.next_index = index      # the stream index of the next sample expected
        self.waiting_since = now     # monotonic time the oldest pending sample came


class RecordPacker:
    """Packs SensorRaw blocks into 512-byte Steim-2 records, channel by channel.

    Parameters
    ----------
    flush_after : float
        s a sample may wait for its record to fill before a partial record is sent.
    clock : callable
        monotonic seconds (tests give their own).

    :meth:`feed` takes a block and returns the records completed; :meth:`flush` returns
    the partial records of runs that waited too long (all with ``everything=True``). A
    block that goes back in a channel's stream (a repeat) is refused (ValueError). A run
    ends where the blocks' clock state changes (as :func:`railvib_ros.io.seismo.write_live`
    cuts its traces); its records carry "clock locked" and blockette 1001's timing quality
    where the blocks tell them (SensorRaw ``clock_state``, ``timing_quality``).
    """

    def __init__(self, flush_after=1.0, clock=time.monotonic):
        from railvib_ros.io.seismo import require_obspy
        require_obspy()
        self.flush_after = float(flush_after)
        self.clock = clock
        self.runs = {}               # seed id → _Run
        self.rates = {}              # seed id → Hz
        self.full = {}               # seed id → samples in its last full record
        self.expected = {}           # seed id → the next stream index expected

    def feed(self, msg):
        """Add a ``railvib_ros/SensorRaw`` block; return the records it completes."""
        from railvib_ros.io.seismo import _runs, block_start
        ids = list(msg.channel_ids)
        n, n_ch = int(msg.n_samples), len(ids)
        fs = float(msg.sample_rate)
        counts = np.asarray(msg.counts, dtype=np.int32).reshape(n, n_ch)
        valid = np.frombuffer(bytes(msg.valid), dtype=np.uint8).reshape(n, n_ch).astype(bool)
        first = int(msg.first_sample)
        for sid in ids:
            if first < self.expected.get(sid, 0):
                raise ValueError(f"{sid}: block of samples {first}.. after "
                                 f"{self.expected[sid]}: a repeat or out of order")
        t_block = block_start(msg)
        clock = (int(getattr(msg, "clock_state", 0)), int(getattr(msg, "timing_quality", 0)))
        now = self.clock()
        out = []
        for c, sid in enumerate(ids):
            self.expected[sid] = first + n
            if self.rates.get(sid, fs) != fs:
                out += self._close(sid)
            self.rates[sid] = fs
            for a, b in _runs(valid[:, c]):
                run = self.runs.get(sid)
                if run is not None and (run.next_index != first + a or run.clock != clock):
                    out += self._close(sid)      # a gap or the clock's state: the run ends
                    run = None
                if run is None:
                    run = self.runs[sid] = _Run(t_block + a / fs, first + a, now, clock)
                if run.n == 0:
                    run.waiting_since = now
                run.chunks.append(counts[a:b, c])
                run.n += b - a
                run.next_index = first + b
                out += self._pack(sid, final=False)
        return out

    def flush(self, everything=False):
        """Return the partial records of the runs waiting longer than ``flush_after``."""
        now = self.clock()
        out = []
        for sid in list(self.runs):
            run = self.runs[sid]
            if run.n and (everything or now - run.waiting_since >= self.flush_after):
                out += self._pack(sid, final=True)
        return out

    def _close(self, sid):
        out = self._pack(sid, final=True) if sid in self.runs else []
        self.runs.pop(sid, None)
        return out

    def _pack(self, sid, final):
        """Encode the run's pending samples; keep the last, not full, record's unless final."""
        run = self.runs[sid]
        if not run.n or (not final and run.n <= self.full.get(sid, 0)):
            return []          # not more than a full record holds: spare the encoder
        from railvib_ros.io.seismo import live_trace
        fs = self.rates[sid]
        data = np.concatenate(run.chunks) if len(run.chunks) > 1 else run.chunks[0]
        tr = live_trace(sid, data, fs, run.t0 + run.offset / fs)
        if run.clock[0]:
            from obspy.core import AttribDict
            tr.stats.mseed = AttribDict(blkt1001=AttribDict(timing_quality=run.clock[1]))
        raw = _mseed(tr, "STEIM2")
        recs = [raw[i:i + RECLEN] for i in range(0, len(raw), RECLEN)]
        if run.clock[0] == 1:        # SensorRaw.CLOCK_LOCKED: the fixed header's bit 5
            recs = [r[:37] + bytes([r[37] | 0x20]) + r[38:] for r in recs]
        sizes = [int.from_bytes(r[30:32], "big") for r in recs]
        keep = 0 if final else sizes[-1]
        if not final and len(recs) < 2:
            self.full[sid] = max(self.full.get(sid, 0), run.n)
            return []
        if not final:
            recs, sizes = recs[:-1], sizes[:-1]
            self.full[sid] = sizes[-1]
        net, sta, loc, cha = sid.split(".")
        out = []
        done = 0
        for r, k in zip(recs, sizes):
            t = run.t0 + (run.offset + done) / fs
            out.append(Record(net, sta, loc, cha, t, t + (k - 1) / fs, k, r))
            done += k
        run.offset += done
        run.chunks = [data[done:]] if keep else []
        run.n = keep
        run.waiting_since = self.clock()
        return out


class _Ring:
    """A station's packets: counter (monotonic), arrival number, Record; bounded in bytes."""

    def __init__(self, net, sta, limit):
        self.net, self.sta = net, sta
        self.limit = max(int(limit), PACKET)
        self.entries = deque()
        self.first = 0               # counter of entries[0]
        self.next = 0                # counter of the next packet
        self.description = f"{net} {sta}"
        self.streams = {}            # (loc, cha) → [begin, end, first counter, last counter]

    def append(self, rec, arrival):
        self.entries.append((arrival, rec))
        st = self.streams.setdefault((rec.loc, rec.cha), [rec.start, rec.end,
                                                          self.next, self.next])
        st[1], st[3] = rec.end, self.next
        self.next += 1
        while len(self.entries) * PACKET > self.limit:
            _, old = self.entries.popleft()
            self.first += 1
            # the stream now begins with its next packet (INFO STREAMS): channels are
            # interleaved, so it is near the front
            key = (old.loc, old.cha)
            nxt = next(((self.first + i, r) for i, (_, r) in enumerate(self.entries)
                        if (r.loc, r.cha) == key), None)
            if nxt is None:
                del self.streams[key]
            else:
                self.streams[key][0], self.streams[key][2] = nxt[1].start, nxt[0]

    def get(self, counter):
        return self.entries[counter - self.first]

    def counter_of(self, seq):
        """Return the counter to start at for sequence number ``seq`` (24-bit)."""
        d = (self.next - seq) % SEQ_MOD
        if d == 0 or d > SEQ_MOD // 2:          # the next packet, or one not yet used
            return self.next
        return max(self.next - d, self.first)


class _Selection:
    """A STATION of a client: patterns, selectors, action and its cursors."""

    def __init__(self, net, sta):
        self.net, self.sta = net, sta
        self.selectors = []          # (negated, loc pattern | None, cha pattern, type)
        self.action = None           # DATA, FETCH or TIME
        self.seq = None
        self.begin = None
        self.end = None

    def matches_station(self, ring):
        return fnmatch.fnmatchcase(ring.sta, self.sta) and \
            fnmatch.fnmatchcase(ring.net, self.net)

    def wants(self, rec):
        """Return whether the record passes the selectors and the time window."""
        if self.begin is not None and rec.end < self.begin:
            return False
        if self.end is not None and rec.start >= self.end:
            return False
        if not self.selectors:
            return True
        loc = (rec.loc + "  ")[:2]

        def hit(s):
            # a blank of the location is "-" in a selector
            return s[3] in (None, "D") and fnmatch.fnmatchcase(rec.cha, s[2]) and \
                (s[1] is None or fnmatch.fnmatchcase(loc, s[1].replace("-", " ")))
        pos = [s for s in self.selectors if not s[0]]
        if pos and not any(hit(s) for s in pos):
            return False
        return not any(hit(s) for s in self.selectors if s[0])


def _parse_time(text):
    """Seconds since 1970 of ``YYYY,MM,DD[,hh[,mm[,ss[.ffff]]]]``; ValueError if not one."""
    import calendar
    parts = text.split(",")
    if not 3 <= len(parts) <= 6:
        raise ValueError(text)
    y, mo, d, h, mi = ([int(p) for p in parts[:5]] + [0, 0])[:5]
    s = float(parts[5]) if len(parts) == 6 else 0.0
    if not (1 <= mo <= 12 and 1 <= d <= 31 and 0 <= h < 24 and 0 <= mi < 60 and
            0 <= s < 61):
        raise ValueError(text)
    return calendar.timegm((y, mo, d, h, mi, 0, 0, 0, 0)) + s


def _fmt_time(t):
    frac = t % 1.0
    return time.strftime("%Y/%m/%d %H:%M:%S", time.gmtime(t)) + f".{int(frac * 1e4):04d}"


class _Client(asyncio.Protocol):
    """One connection: the handshake, then its packets from the rings."""

    def __init__(self, server):
        self.server = server
        self.transport = None
        self.peer = "?"
        self.inbuf = bytearray()
        self.errors = 0
        self.selections = []
        self.current = None
        self.streaming = False
        self.cursors = {}            # ring key → [selection, counter]
        self.paused_since = None
        self.closing = False
        self.sent = 0
        self.t_connect = time.time()
        self.t_heard = time.monotonic()

    # ---- asyncio callbacks
    def connection_made(self, transport):
        self.transport = transport
        peer = transport.get_extra_info("peername")
        self.peer = f"{peer[0]}:{peer[1]}" if peer else "?"
        srv = self.server
        if len(srv.clients) >= srv.max_clients:
            srv.refused(self.peer)
            self.closing = True
            transport.abort()
            return
        transport.set_write_buffer_limits(high=srv.write_limit)
        sock = transport.get_extra_info("socket")
        if sock is not None:         # the kernel's share of the bound, too
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, SNDBUF)
        srv.clients.add(self)

    def connection_lost(self, exc):
        self.closing = True
        self.server.clients.discard(self)

    def pause_writing(self):
        self.paused_since = time.monotonic()

    def resume_writing(self):
        self.paused_since = None
        self.pump()

    def data_received(self, data):
        if self.closing:
            return
        self.t_heard = time.monotonic()
        self.inbuf += data
        while not self.closing:
            i = next((k for k, b in enumerate(self.inbuf[:MAX_LINE + 2]) if b in (10, 13)),
                     -1)
            if i < 0:
                if len(self.inbuf) > MAX_LINE:
                    self.drop(f"a command line longer than {MAX_LINE} bytes")
                return
            line = bytes(self.inbuf[:i])
            del self.inbuf[:i + 1]
            if any(b < 32 or b > 126 for b in line.replace(b"\t", b" ")):
                self.drop("bytes that are not a SeedLink command (not printable ASCII)")
                return
            text = line.decode("ascii").strip()
            if text:
                self.command(text)

    # ---- handling
    def drop(self, why):
        """Close the connection, saying why in the server's log."""
        if self.closing:
            return
        self.closing = True
        self.server.n_dropped += 1
        self.server.log(f"seedlink: client {self.peer} dropped: {why}")
        self.transport.abort()

    def reply(self, ok):
        self.transport.write(b"OK\r\n" if ok else b"ERROR\r\n")
        if not ok:
            self.errors += 1
            if self.errors >= MAX_ERRORS:
                self.drop(f"{MAX_ERRORS} commands refused (ERROR)")

    def command(self, text):
        words = text.split()
        verb, args = words[0].upper(), words[1:]
        srv = self.server
        if verb == "BYE":
            self.closing = True
            self.transport.close()
            return
        if verb == "INFO":
            doc = srv.info_xml(args[0].upper() if args else "", self)
            if doc is None:
                self.reply(False)
            else:
                self.write_info(doc)
            return
        if self.streaming:
            return                   # only INFO and BYE mean something while streaming
        if verb == "HELLO":
            self.transport.write(f"{SOFTWARE} :: {CAPABILITIES}\r\n"
                                 f"{srv.organization}\r\n".encode("ascii", "replace"))
        elif verb == "CAT":
            lines = "".join(f"{r.net:<2} {r.sta:<5} {r.description}\r\n"
                            for r in srv.rings.values())
            self.transport.write((lines + "END").encode("ascii", "replace"))
        elif verb == "CAPABILITIES":
            self.reply(True)
        elif verb == "STATION":
            if not 1 <= len(args) <= 2:
                self.reply(False)
                return
            sel = _Selection(args[1].upper() if len(args) > 1 else "*", args[0].upper())
            ok = any(sel.matches_station(r) for r in srv.rings.values())
            if ok:
                self.current = sel
                self.selections.append(sel)
            self.reply(ok)
        elif verb == "SELECT":
            sel = self._target()
            if not args:
                sel.selectors = []
                self.reply(True)
                return
            parsed = [_SELECTOR.match(a.upper()) for a in args]
            if not all(parsed):
                self.reply(False)
                return
            for m in parsed:
                sel.selectors.append((m.group(1) == "!", m.group(2), m.group(3),
                                      m.group(4)))
            self.reply(True)
        elif verb in ("DATA", "FETCH", "TIME"):
            self._action(verb, args)
        elif verb == "END":
            if not any(s.action for s in self.selections):
                self.reply(False)
                return
            self.start()
        else:
            self.reply(False)

    def _target(self):
        """Return the station a SELECT or action applies to (uni-station: every one)."""
        if self.current is None:
            self.current = _Selection("*", "*")
            self.current.uni = True
            self.selections.append(self.current)
        return self.current

    def _action(self, verb, args):
        try:
            if verb == "TIME":
                if not 1 <= len(args) <= 2:
                    raise ValueError(args)
                begin = _parse_time(args[0])
                end = _parse_time(args[1]) if len(args) > 1 else None
                seq = None
            else:
                if len(args) > 2:
                    raise ValueError(args)
                seq = int(args[0], 16) % SEQ_MOD if args else None
                begin = _parse_time(args[1]) if len(args) > 1 else None
                end = None
        except ValueError:
            self.reply(False)
            return
        sel = self._target()
        sel.action, sel.seq, sel.begin, sel.end = verb, seq, begin, end
        self.reply(True)
        if getattr(sel, "uni", False):
            self.start()             # uni-station mode: the action starts the stream

    def start(self):
        self.streaming = True
        self.current = None
        self.server.attach(self)
        self.pump()

    def attach(self, ring):
        """Give the new or newly matching ``ring`` a cursor, if one of the stations wants it."""
        key = (ring.net, ring.sta)
        if key in self.cursors:
            return
        for sel in self.selections:
            if sel.action and sel.matches_station(ring):
                if sel.seq is not None:
                    c = ring.counter_of(sel.seq)
                elif sel.begin is not None or sel.action == "FETCH":
                    c = ring.first
                else:
                    c = ring.next
                self.cursors[key] = [sel, c, ring]
                return

    def write_info(self, doc):
        """Send an XML document as SLINFO packets (the last marked by a blank)."""
        recs = self.server.info_records(doc)
        for i, r in enumerate(recs):
            self.transport.write((b"SLINFO *" if i < len(recs) - 1 else b"SLINFO  ") + r)

    def pump(self):
        """Write the client's next packets, in arrival order, until its buffer is full."""
        if not self.streaming or self.closing:
            return
        w = self.transport.write
        while self.paused_since is None and not self.closing:
            best = None
            for key, cur in self.cursors.items():
                sel, c, ring = cur
                if c < ring.first:
                    self.server.log(f"seedlink: client {self.peer} fell behind the ring "
                                    f"of {ring.net}.{ring.sta}: {ring.first - c} "
                                    "packet(s) lost")
                    c = cur[1] = ring.first
                while c < ring.next and not sel.wants(ring.get(c)[1]):
                    c += 1
                cur[1] = c
                if c < ring.next:
                    arrival = ring.get(c)[0]
                    if best is None or arrival < best[0]:
                        best = (arrival, cur)
            if best is None:
                break
            cur = best[1]
            _, rec = cur[2].get(cur[1])
            w(b"SL%06X" % (cur[1] % SEQ_MOD) + rec.data)
            cur[1] += 1
            self.sent += 1
        if not self.closing and self._finished():
            self.transport.write(b"END")
            self.closing = True
            self.transport.close()

    def _finished(self):
        """FETCH: every station's ring sent; TIME with an end: every stream past it."""
        if not self.cursors:
            return False
        for sel, c, ring in self.cursors.values():
            if sel.action == "FETCH" and c >= ring.next:
                continue
            if sel.end is not None and c >= ring.next and ring.streams and all(
                    st[1] >= sel.end for st in ring.streams.values()):
                continue
            return False
        return True


class SeedLinkServer:
    """A SeedLink 3.1 server of :class:`Record` s, in its own event-loop thread.

    Parameters
    ----------
    host, port : str, int
        address to listen on (port 0: a free one, see :attr:`port` after :meth:`start`).
    ring_bytes, max_clients, write_limit, stall_timeout, handshake_timeout :
        the bounds of the module docstring.
    organization : str
        the second line of the HELLO answer and INFO's ``organization``.
    log : callable(str)
        where the server's lines go (drops, refusals).
    """

    def __init__(self, host="127.0.0.1", port=18000, *, ring_bytes=RING_BYTES,
                 max_clients=MAX_CLIENTS, write_limit=WRITE_LIMIT,
                 stall_timeout=STALL_TIMEOUT, handshake_timeout=HANDSHAKE_TIMEOUT,
                 organization="railvib_ros virtual installation", log=print):
        self.host, self.port = host, int(port)
        self.ring_bytes = int(ring_bytes)
        self.max_clients = int(max_clients)
        self.write_limit = int(write_limit)
        self.stall_timeout = float(stall_timeout)
        self.handshake_timeout = float(handshake_timeout)
        self.organization = organization
        self.log = log
        self.rings = {}              # (net, sta) → _Ring
        self.clients = set()
        self.n_records = 0
        self.n_dropped = 0
        self.n_refused = 0
        self._refused_logged = 0.0
        self._arrival = 0
        self.started = time.time()
        self.loop = None
        self._thread = None
        self._server = None

    # ---- producer side (any thread)
    def start(self):
        """Bind and serve in a thread; return self. OSError if the address cannot be bound."""
        ready = threading.Event()
        failure = []

        def run():
            loop = asyncio.new_event_loop()
            self.loop = loop
            try:
                self._server = loop.run_until_complete(loop.create_server(
                    lambda: _Client(self), self.host, self.port, reuse_address=True,
                    backlog=1024))
            except OSError as exc:
                failure.append(exc)
                ready.set()
                loop.close()
                return
            self.port = self._server.sockets[0].getsockname()[1]
            loop.call_later(0.5, self._watch)
            ready.set()
            try:
                loop.run_forever()
            finally:
                loop.close()

        self._thread = threading.Thread(target=run, name="seedlink", daemon=True)
        self._thread.start()
        ready.wait()
        if failure:
            raise failure[0]
        return self

    def add_records(self, records):
        """Append records (thread-safe) to their stations' rings and serve them."""
        if records:
            self.loop.call_soon_threadsafe(self._append, list(records))

    def describe(self, net, sta, description):
        """Set a station's description (INFO STATIONS, CAT); creates its ring."""
        self.loop.call_soon_threadsafe(self._describe, net, sta, description)

    def call(self, fn, timeout=5.0):
        """Run ``fn()`` in the server's loop and return its result (for a snapshot)."""
        fut = asyncio.run_coroutine_threadsafe(self._call(fn), self.loop)
        return fut.result(timeout)

    async def _call(self, fn):
        return fn()

    def stop(self):
        """Close every connection and the listening socket; join the thread."""
        if self.loop is None or not self._thread.is_alive():
            return

        def shutdown():
            self._server.close()
            for c in list(self.clients):
                c.closing = True
                c.transport.abort()
            self.loop.stop()
        self.loop.call_soon_threadsafe(shutdown)
        self._thread.join(5.0)

    # ---- the loop's thread
    def _ring(self, net, sta):
        ring = self.rings.get((net, sta))
        if ring is None:
            ring = self.rings[(net, sta)] = _Ring(net, sta, self.ring_bytes)
            for c in self.clients:
                if c.streaming:
                    c.attach(ring)
        return ring

    def _describe(self, net, sta, description):
        self._ring(net, sta).description = description

    def _append(self, records):
        for rec in records:
            # the record's own sequence field: the SeedLink number, in decimal
            ring = self._ring(rec.net, rec.sta)
            data = b"%06d" % (ring.next % 1000000) + rec.data[6:]
            ring.append(Record(rec.net, rec.sta, rec.loc, rec.cha, rec.start, rec.end,
                               rec.n, data), self._arrival)
            self._arrival += 1
            self.n_records += 1
        for c in list(self.clients):
            c.pump()

    def attach(self, client):
        """Give a client that has just sent END its cursors in the rings."""
        for ring in self.rings.values():
            client.attach(ring)

    def refused(self, peer):
        """Count a connection refused (over ``max_clients``); log it, once a second at most."""
        self.n_refused += 1
        now = time.monotonic()
        if now - self._refused_logged >= 1.0:
            self._refused_logged = now
            self.log(f"seedlink: connection from {peer} refused: {self.max_clients} clients "
                     f"already ({self.n_refused} refused so far)")

    def _watch(self):
        now = time.monotonic()
        for c in list(self.clients):
            if c.paused_since is not None and now - c.paused_since > self.stall_timeout:
                c.drop(f"did not read for {now - c.paused_since:.0f} s "
                       f"({c.transport.get_write_buffer_size()} bytes waiting)")
            elif not c.streaming and now - c.t_heard > self.handshake_timeout:
                c.drop(f"silent for {now - c.t_heard:.0f} s before streaming")
        self.loop.call_later(0.5, self._watch)

    def info_xml(self, level, client=None):
        """Return the XML of INFO ``level``, or None for a level not served."""
        head = (f'<?xml version="1.0"?>\n<seedlink software={quoteattr(SOFTWARE)} '
                f'organization={quoteattr(self.organization)} '
                f'started="{_fmt_time(self.started)}"')
        if level == "ID":
            return head + "/>"
        if level == "CAPABILITIES":
            return head + ">" + "".join(f'<capability name="{c}"/>' for c in _INFO_CAPS) + \
                "</seedlink>"
        if level not in ("STATIONS", "STREAMS", "GAPS", "ALL", "CONNECTIONS"):
            return None
        body = []
        if level == "CONNECTIONS":
            for c in sorted(self.clients, key=lambda c: c.t_connect):
                host, _, port = c.peer.rpartition(":")
                body.append(f'<station name="" network=""><connection host="{host}" '
                            f'port="{port}" ctime="{_fmt_time(c.t_connect)}" '
                            f'txcount="{c.sent}"/></station>')
        for (net, sta), r in sorted(self.rings.items()):
            if level == "CONNECTIONS":
                break
            attrs = (f'name={quoteattr(sta)} network={quoteattr(net)} '
                     f'description={quoteattr(r.description)} '
                     f'begin_seq="{r.first % SEQ_MOD:06X}" end_seq="{r.next % SEQ_MOD:06X}" '
                     'stream_check="enabled"')
            if level == "STATIONS":
                body.append(f"<station {attrs}/>")
                continue
            streams = "".join(
                f'<stream location={quoteattr(loc)} seedname={quoteattr(cha)} type="D" '
                f'begin_time="{_fmt_time(b)}" end_time="{_fmt_time(e)}" '
                f'begin_recno="{fc}" end_recno="{lc}" gap_check="disabled" '
                'gap_treshold="0"/>'
                for (loc, cha), (b, e, fc, lc) in sorted(r.streams.items()))
            body.append(f"<station {attrs}>{streams}</station>")
        return head + ">" + "".join(body) + "</seedlink>"

    def info_records(self, doc):
        """Return the 512-byte ASCII miniSEED records carrying ``doc``."""
        from obspy import Trace, UTCDateTime
        tr = Trace(np.frombuffer(doc.encode("utf-8"), dtype="|S1"))
        tr.stats.network, tr.stats.station, tr.stats.channel = "SL", "INFO", "INF"
        tr.stats.starttime = UTCDateTime(time.time())
        raw = _mseed(tr, "ASCII")
        return [raw[i:i + RECLEN] for i in range(0, len(raw), RECLEN)]
