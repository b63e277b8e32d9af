"""The SeedLink server (railvib_ros/io/seedlink.py), against real SeedLink clients only.

The oracle is ObsPy's ``obspy.clients.seedlink`` (libslink's protocol handling ported to
Python: EasySeedLinkClient for the live stream, ``basic_client.Client`` for time windows
and INFO) and, where it installs, the ``seedlink-client`` package: what they decode must
be the counts that went in (here blocks made up by the test; live, the data.mseed that
``railvib_record --mseed`` writes of the same run). Bad clients are raw sockets.
"""

import io
import socket
import threading
import time
import types

import numpy as np
import pytest

obspy = pytest.importorskip("obspy")
from obspy import UTCDateTime  # noqa: E402

from railvib_ros.io import seedlink as sl  # noqa: E402

T0 = 1767225600.0            # 2026-01-01T00:00:00Z
FS = 1000.0
N = 100                      # samples per block


def _block(seq, ids, rng, drop=(), first=None):
    """Return a railvib_ros/SensorRaw-like block: counts (random walk), valid flags, stamp."""
    first = seq * N if first is None else first
    counts = np.cumsum(rng.normal(0, 60, (N, len(ids))), axis=0).astype(np.int32) + \
        rng.integers(-2**20, 2**20)
    valid = np.ones((N, len(ids)), dtype=np.uint8)
    for c, a, b in drop:
        valid[a:b, c] = 0
    t = T0 + first / FS
    stamp = types.SimpleNamespace(sec=int(t), nanosec=int(round((t % 1) * 1e9)))
    return types.SimpleNamespace(channel_ids=list(ids), n_samples=N, sample_rate=FS,
                                 first_sample=first, sequence=seq, counts=counts.ravel(),
                                 valid=valid.tobytes(), header=types.SimpleNamespace(
                                     stamp=stamp)), counts, valid.astype(bool)


def _expected(blocks, sid):
    """Per channel: the runs (start time, counts) of delivered samples, built directly."""
    runs, cur, nxt = [], None, None
    for msg, counts, valid in blocks:
        if sid not in msg.channel_ids:
            continue
        c = msg.channel_ids.index(sid)
        for i in range(N):
            k = msg.first_sample + i
            if not valid[i, c]:
                cur = None
                continue
            if cur is None or k != nxt:
                cur = [T0 + k / FS, []]
                runs.append(cur)
            cur[1].append(counts[i, c])
            nxt = k + 1
    return [(t, np.array(v, dtype=np.int32)) for t, v in runs]


def _segments(traces):
    """Received traces of one channel merged into contiguous runs (start time, counts)."""
    out = []
    for tr in sorted(traces, key=lambda t: t.stats.starttime):
        t = float(tr.stats.starttime.timestamp)
        if out and abs(out[-1][0] + len(out[-1][1]) / FS - t) < 0.5 / FS:
            out[-1][1].extend(tr.data.tolist())
        else:
            out.append((t, tr.data.tolist()))
    return [(t, np.array(v, dtype=np.int32)) for t, v in out]


def _assert_same(got, want):
    assert len(got) == len(want), ([g[0] for g in got], [w[0] for w in want])
    for (tg, vg), (tw, vw) in zip(got, want):
        assert abs(tg - tw) < 3e-6        # 1 us miniSEED times as float64 seconds
        np.testing.assert_array_equal(vg, vw)


@pytest.fixture
def server():
    logs = []
    srv = sl.SeedLinkServer("127.0.0.1", 0, log=logs.append).start()
    srv.logs = logs
    yield srv
    srv.stop()


def _wait(cond, timeout=30.0, what="condition"):
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        if cond():
            return
        time.sleep(0.02)
    raise AssertionError(f"timed out waiting for {what}")


def _streaming(srv, n=1):
    return lambda: srv.call(lambda: sum(c.streaming for c in srv.clients)) >= n


def _easy(port, **callbacks):
    """Return an EasySeedLinkClient connected as create_client does, with a timeout.

    ObsPy 1.5.2's EasySeedLinkClient leaves its connection's timeout None, which its own
    connect() then compares with a float (TypeError): create_client's steps, with the
    timeout set before connecting.
    """
    from obspy.clients.seedlink.easyseedlink import EasySeedLinkClient
    client = EasySeedLinkClient(f"127.0.0.1:{port}", autoconnect=False)
    for name, fn in callbacks.items():
        setattr(client, name, fn)
    client.conn.timeout = 60
    client.connect()
    return client


class _Done(Exception):
    pass


class _Live(threading.Thread):
    """An EasySeedLinkClient in a thread, collecting traces and sequence numbers."""

    def __init__(self, port, streams, stop_after, seqnum=-1, begin=None):
        super().__init__(daemon=True)
        self.traces, self.seqs = [], []
        self.stop_after = stop_after
        self.client = _easy(port, on_data=self.on_data)
        for net, sta, sel in streams:
            self.client.select_stream(net, sta, sel)
        if seqnum != -1:            # resume: as a client with a state file does
            for s in self.client.conn.streams:
                s.seqnum = seqnum
        if begin is not None:
            self.client.conn.begin_time = UTCDateTime(begin)

    def on_data(self, trace):
        self.traces.append(trace)
        self.seqs.append(max(s.seqnum for s in self.client.conn.streams))
        if self.stop_after(self):
            # ObsPy's collect() clears a terminate flag set before it: leave run() so
            raise _Done

    def run(self):
        try:
            self.client.run()
        except _Done:
            self.client.close()

    def samples(self, sid):
        return sum(tr.stats.npts for tr in self.traces if tr.id == sid)


def _feed(srv, packer, blocks):
    for msg, _, _ in blocks:
        srv.add_records(packer.feed(msg))
    srv.add_records(packer.flush(everything=True))


def test_easyseedlink_receives_every_sample_with_its_gaps(server):
    """Two stations live: ObsPy's client decodes every delivered count, at its time.

    A dropout (valid = 0 on one channel) and a block lost whole are gaps: a new run with
    the start time of its first sample, as data.mseed has them.
    """
    rng = np.random.default_rng(1)
    ids = {"S00": ("RV.S00..HHZ", "RV.S00..HHN"), "S01": ("RV.S01..HHZ",)}
    blocks = []
    for k in range(40):
        blocks.append(_block(k, ids["S00"], rng, drop=[(1, 30, 70)] if k == 7 else ()))
        if k != 12:
            blocks.append(_block(k, ids["S01"], rng))
    want = {sid: _expected(blocks, sid) for v in ids.values() for sid in v}
    total = {sid: sum(len(r[1]) for r in runs) for sid, runs in want.items()}
    srv, packer = server, sl.RecordPacker()
    # the stations must exist for STATION: their descriptions (sensors/info) come first
    srv.describe("RV", "S00", "S00 test")
    srv.describe("RV", "S01", "S01 test")
    live = _Live(srv.port, [("RV", "S00", "HH?"), ("RV", "S01", "HHZ")],
                 lambda c: all(c.samples(s) >= n for s, n in total.items()))
    live.start()
    _wait(_streaming(srv), what="the client's END")
    _feed(srv, packer, blocks)
    live.join(30)
    assert not live.is_alive()
    for sid, runs in want.items():
        _assert_same(_segments([t for t in live.traces if t.id == sid]), runs)
    assert len(want["RV.S00..HHN"]) == 2 and len(want["RV.S01..HHZ"]) == 2
    # FETCH by hand: the ring's packets, "SL" + 6 hex digits + a 512-byte Steim-2
    # record each (as ObsPy reads the record on its own), then END
    s = _raw(srv.port)
    s.sendall(b"HELLO\r\n")
    s.recv(4096)
    f = s.makefile("rb")
    for cmd in (b"STATION S00 RV", b"SELECT HHZ", b"FETCH"):
        s.sendall(cmd + b"\r\n")
        assert f.readline() == b"OK\r\n"
    s.sendall(b"END\r\n")
    frames = []
    while True:
        head = f.read(8)
        if head in (b"END", b""):
            break
        frames.append((head, f.read(sl.RECLEN)))
    s.close()
    st = obspy.Stream()
    seqs = []
    for head, rec in frames:
        assert head[:2] == b"SL"
        seqs.append(int(head[2:], 16))
        st += obspy.read(io.BytesIO(rec), format="MSEED", details=True)
    assert seqs == sorted(set(seqs)) and seqs[0] <= 1      # HHN's numbers are skipped
    assert {tr.id for tr in st} == {"RV.S00..HHZ"}
    assert all(tr.stats.mseed.encoding == "STEIM2" and tr.stats.mseed.record_length == 512
               for tr in st)
    _assert_same(_segments(st), want["RV.S00..HHZ"])


def test_reconnect_with_the_last_sequence_number_no_duplicate_no_gap(server):
    """A client stops after some packets, data goes on; it resumes at its last number + 1."""
    rng = np.random.default_rng(2)
    sid = "RV.S02..HHZ"
    blocks = [_block(k, [sid], rng) for k in range(80)]
    want = _expected(blocks, sid)
    srv, packer = server, sl.RecordPacker()
    srv.describe("RV", "S02", "")
    first = _Live(srv.port, [("RV", "S02", "HHZ")], lambda c: len(c.traces) >= 5)
    first.start()
    _wait(_streaming(srv), what="the first client")
    _feed(srv, packer, blocks[:40])
    first.join(30)
    assert not first.is_alive() and len(first.traces) == 5
    _feed(srv, packer, blocks[40:])            # while it is away
    total = sum(len(r[1]) for r in want)
    got = sum(tr.stats.npts for tr in first.traces)
    second = _Live(srv.port, [("RV", "S02", "HHZ")],
                   lambda c: got + c.samples(sid) >= total, seqnum=first.seqs[-1])
    second.start()
    second.join(30)
    assert not second.is_alive()
    seqs = first.seqs + second.seqs
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs))), seqs   # no repeat, no hole
    _assert_same(_segments(first.traces + second.traces), want)


def test_time_window_and_info_levels(server):
    """basic_client.Client: a time window from the ring; INFO STATIONS and STREAMS."""
    from obspy.clients.seedlink.basic_client import Client
    from obspy.clients.seedlink.easyseedlink import EasySeedLinkClient
    from lxml import etree
    rng = np.random.default_rng(3)
    blocks = [_block(k, ["RV.S03.00.HHZ", "RV.S03.00.HHE"], rng) for k in range(60)]
    blocks += [_block(k, ["RV.S04..HHZ"], rng) for k in range(60)]
    srv, packer = server, sl.RecordPacker()
    _feed(srv, packer, blocks)
    _wait(lambda: srv.call(lambda: srv.n_records) > 0 and
          srv.call(lambda: len(srv.rings)) == 2, what="the records")
    time.sleep(0.2)
    client = Client("127.0.0.1", srv.port, timeout=20)
    assert client.get_info(level="station") == [("RV", "S03"), ("RV", "S04")]
    assert client.get_info(level="channel") == [
        ("RV", "S03", "00", "HHE"), ("RV", "S03", "00", "HHZ"), ("RV", "S04", "", "HHZ")]
    t1, t2 = UTCDateTime(T0 + 1.0), UTCDateTime(T0 + 4.0)
    st = client.get_waveforms("RV", "S03", "00", "HHZ", t1, t2)
    assert [tr.id for tr in st] == ["RV.S03.00.HHZ"]
    (t, full), = _expected(blocks, "RV.S03.00.HHZ")
    tr = st[0]
    i = int(round((float(tr.stats.starttime.timestamp) - t) * FS))
    assert tr.stats.starttime == t1 and tr.stats.endtime == t2
    np.testing.assert_array_equal(tr.data, full[i:i + tr.stats.npts])
    st = client.get_waveforms("RV", "S04", "", "HH?", t1, t2)
    assert [tr.id for tr in st] == ["RV.S04..HHZ"]
    # INFO ID as XML, and the station list with its sequence numbers
    c = EasySeedLinkClient(f"127.0.0.1:{srv.port}", autoconnect=False)
    c.conn.timeout = 20
    c.connect()
    root = etree.fromstring(c.get_info("ID").encode())
    assert root.tag == "seedlink" and root.get("software").startswith("SeedLink v3.1")
    assert "multistation" in c.capabilities
    c.close()
    xml = srv.call(lambda: srv.info_xml("STATIONS"))
    sta = etree.fromstring(xml.encode()).findall("station")
    assert [s.get("name") for s in sta] == ["S03", "S04"]
    assert all(int(s.get("end_seq"), 16) > 0 for s in sta)


def test_seedlink_client_package_receives_the_same_samples(server):
    """The ``seedlink-client`` package (EarthScope; pymseed decodes): the same counts.

    Dial-up (FETCH: the ring, then END) for a whole station; a second client resumes
    after a sequence number in the middle and gets exactly the packets after it; INFO
    STREAMS is the XML it parses.
    """
    seedlink_client = pytest.importorskip("seedlink_client")
    rng = np.random.default_rng(5)
    sid = "RV.S07..HHZ"
    blocks = [_block(k, [sid], rng, drop=[(0, 10, 20)] if k == 20 else ())
              for k in range(50)]
    srv = server
    _feed(srv, sl.RecordPacker(), blocks)
    _wait(lambda: srv.call(lambda: srv.n_records) > 10, what="the records")
    time.sleep(0.2)

    def fetch(seqnum=None):
        with seedlink_client.SeedLink("127.0.0.1", srv.port, timeout=20,
                                      dialup=True) as c:
            c.add_stream("RV_S07", "HHZ", seqnum=seqnum)
            return [(p.seqnum, p.record()) for p in c.collect(reconnect=False)]
    got = fetch()
    assert [q for q, _ in got] == list(range(len(got)))
    runs = []
    for _, r in got:
        assert r.sourceid == "FDSN:RV_S07__H_H_Z" and r.reclen == 512
        r.unpack_data()
        t = r.starttime / 1e9
        data = np.asarray(r.np_datasamples, dtype=np.int32)
        if runs and abs(runs[-1][0] + len(runs[-1][1]) / FS - t) < 0.5 / FS:
            runs[-1][1].extend(data.tolist())
        else:
            runs.append((t, data.tolist()))
    _assert_same([(t, np.array(v)) for t, v in runs], _expected(blocks, sid))
    half = len(got) // 2
    rest = fetch(seqnum=half)
    assert [q for q, _ in rest] == list(range(half + 1, len(got)))
    with seedlink_client.SeedLink("127.0.0.1", srv.port, timeout=20) as c:
        xml = c.info("STREAMS")
    assert 'seedname="HHZ"' in xml and 'name="S07"' in xml


def _raw(port, timeout=5.0):
    s = socket.create_connection(("127.0.0.1", port), timeout=timeout)
    return s


def _closed_by_server(s, timeout=10.0):
    """Return whether the server closes the socket (EOF or reset) within ``timeout``."""
    s.settimeout(timeout)
    try:
        while True:
            if not s.recv(65536):
                return True
    except ConnectionResetError:
        return True
    except socket.timeout:
        return False


def test_bad_clients_are_dropped_and_the_others_served():
    """Garbage, unknown commands, a 1 MB line, 500 connections, a reader that never reads.

    Each bad client is dropped with a log line naming why (the connections within the
    limit that never say anything after ``handshake_timeout``); a well-behaved ObsPy client
    connected all along receives every packet (consecutive sequence numbers, none lost);
    the server holds at most ``max_clients`` connections and its rings their bound.
    """
    logs = []
    limit, ring = 60, 512 << 10
    srv = sl.SeedLinkServer("127.0.0.1", 0, log=logs.append, max_clients=limit,
                            stall_timeout=1.0, write_limit=16 << 10,
                            handshake_timeout=3.0, ring_bytes=ring).start()
    try:
        rng = np.random.default_rng(4)
        # records to serve: real ones, packed once, then repeated at a steady pace
        packer = sl.RecordPacker()
        recs = []
        for k in range(30):
            recs += packer.feed(_block(k, ["RV.S05..HHZ"], rng)[0])
        srv.describe("RV", "S05", "")
        good = _Live(srv.port, [("RV", "S05", "HHZ")], lambda c: len(c.traces) >= 3000)
        good.start()
        _wait(_streaming(srv), what="the good client")
        # the reader that never reads: a tiny receive window, a request, then nothing
        lazy = socket.socket()
        lazy.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        lazy.connect(("127.0.0.1", srv.port))
        lazy.sendall(b"STATION S05 RV\r\nDATA\r\nEND\r\n")
        _wait(_streaming(srv, 2), what="the lazy reader's END")
        stop = threading.Event()

        def produce():          # 3000 packets, ~600 a second
            for i in range(3000):
                if stop.is_set():
                    return
                srv.add_records([recs[i % len(recs)]])
                time.sleep(1 / 600)
        producer = threading.Thread(target=produce, daemon=True)
        producer.start()
        garbage = _raw(srv.port)
        garbage.sendall(bytes(range(256)) * 4)
        unknown = _raw(srv.port)
        unknown.sendall(b"HELLO\r\n" + b"FROB\r\n" * sl.MAX_ERRORS)
        long_line = _raw(srv.port)
        try:
            long_line.sendall(b"A" * (1 << 20))
        except (BrokenPipeError, ConnectionResetError):
            pass
        many = [socket.create_connection(("127.0.0.1", srv.port)) for _ in range(500)]
        for s in (garbage, unknown, long_line):
            assert _closed_by_server(s)
        refused = sum(_closed_by_server(s, 0.05) for s in many)
        assert refused >= 500 - limit
        assert srv.call(lambda: len(srv.clients)) <= limit
        good.join(60)
        stop.set()
        assert not good.is_alive(), f"good client got {len(good.traces)} packets"
        assert good.seqs == list(range(good.seqs[0], good.seqs[0] + 3000))
        _wait(lambda: any("did not read" in x for x in logs), 30, "the lazy reader's drop")
        text = "\n".join(logs)
        _wait(lambda: any("before streaming" in x for x in logs), 30, "the silent ones' drop")
        for s in many:
            s.close()
        for why in ("not printable ASCII", f"{sl.MAX_ERRORS} commands refused",
                    f"longer than {sl.MAX_LINE} bytes", "refused", "did not read for",
                    "silent for"):
            assert why in text, (why, text)
        assert _closed_by_server(lazy, 5.0)
        rings = srv.call(lambda: [len(r.entries) * sl.PACKET for r in srv.rings.values()])
        assert max(rings) <= ring
        lazy.close()
    finally:
        srv.stop()


def test_protocol_answers(server):
    """The handshake as the protocol defines it: HELLO's two lines, OK/ERROR, CAT, BYE."""
    server.describe("RV", "S06", "station six")
    time.sleep(0.1)
    s = _raw(server.port)
    f = s.makefile("rb")
    s.sendall(b"HELLO\r")
    line1, line2 = f.readline(), f.readline()
    assert line1.startswith(b"SeedLink v3.1 ") and line1.endswith(b"\r\n")
    assert b"SLPROTO:3.1" in line1 and line2 == b"railvib_ros virtual installation\r\n"
    for cmd, answer in [(b"STATION S06 RV", b"OK"), (b"STATION S99 RV", b"ERROR"),
                        (b"STATION S06 RV", b"OK"), (b"SELECT 00HHZ.D", b"OK"),
                        (b"SELECT HH?", b"OK"), (b"SELECT H", b"ERROR"),
                        (b"TIME 2026,1,1,0,0,0 2026,1,1,0,0,10", b"OK"),
                        (b"DATA 00001A", b"OK"), (b"FETCH zz", b"ERROR"),
                        (b"TIME 2026,13,1,0,0,0", b"ERROR")]:
        s.sendall(cmd + b"\r\n")
        assert f.readline() == answer + b"\r\n", cmd
    s.sendall(b"CAT\r")
    assert s.recv(4096).endswith(b"END")
    s.sendall(b"BYE\r")
    assert _closed_by_server(s)


# ---- live: the installation (railvib_launch site_demo) served by railvib_seedlink

def _exe(name):
    import shutil
    import sys
    from pathlib import Path
    path = Path(sys.executable).parent / name
    return str(path) if path.exists() else shutil.which(name)


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _read_until(proc, text, timeout=60.0):
    """Lines of a child's stdout up to the one containing ``text``."""
    lines = []
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        line = proc.stdout.readline()
        if not line:
            break
        lines.append(line)
        if text in line:
            return lines
    raise AssertionError(f"no {text!r} in {lines}")


@pytest.mark.requires_ros
@pytest.mark.slow
def test_live_site_demo_is_served_as_data_mseed(ros_env, tmp_path):
    """site_demo live at factor 1: what ObsPy's clients receive = data.mseed of the run.

    railvib_seedlink and railvib_record --mseed listen to the same installation; an
    EasySeedLinkClient streams every station while the site runs (TIME from site time 0,
    sensors/info's stamp, to 6 s: the server ends the stream itself), and after the run
    basic_client.Client takes a 3 s window of each station from the rings. Both equal
    railvib_record's data.mseed sample for sample, at its times.
    """
    import subprocess
    from railvib_ros.msg import SensorInfo
    from railvib_ros.nodes._probe import Listener
    port = _free_port()
    out = tmp_path / "mseed"
    server = subprocess.Popen([_exe("railvib_seedlink"), "--port", str(port)], env=ros_env,
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    rec = subprocess.Popen([_exe("railvib_record"), "-o", str(tmp_path / "bag"), "--mseed",
                            str(out), "--topics", "sensors/raw", "sensors/info",
                            "--duration", "120"], env=ros_env, stdout=subprocess.PIPE,
                           stderr=subprocess.STDOUT, text=True)
    lis = launch = None
    try:
        _read_until(server, "serving SeedLink")
        _read_until(rec, "recording")
        lis = Listener({"sensors/info": SensorInfo})
        launch = subprocess.Popen([_exe("railvib_launch"), "--params-file", "site_demo",
                                   "--duration", "8", "--real-time-factor", "1"],
                                  env=ros_env, stdout=subprocess.PIPE,
                                  stderr=subprocess.STDOUT, text=True)
        lis.wait_for(lambda: len(lis.msgs["sensors/info"]) >= 4, 120.0, "sensors/info")
        stamp = lis.msgs["sensors/info"][0].header.stamp
        t0 = stamp.sec + 1e-9 * stamp.nanosec
        stations = ["S00", "S01", "S02", "S03"]
        _wait(lambda: _stations(port) == stations, 60.0, "the four stations' rings")
        live = _Live(port, [("RV", s, "HHZ") for s in stations], lambda c: False,
                     begin=t0)
        live.client.conn.end_time = UTCDateTime(t0 + 6.0)
        live.start()
        text, _ = launch.communicate(timeout=240)
        assert launch.returncode == 0, text
        live.join(60)
        assert not live.is_alive()
        time.sleep(8.0)          # as test_instruments_node: the recorder's last blocks
        rec.send_signal(2)
        rec.communicate(timeout=60)
        assert rec.returncode == 0
        from obspy.clients.seedlink.basic_client import Client
        # whole seconds: ObsPy sends TIME without the fraction (format_seedlink) and
        # trims what it gets to the exact window afterwards
        t1 = float(np.ceil(t0)) + 2.0
        window = [Client("127.0.0.1", port, timeout=30).get_waveforms(
            "RV", s, "", "HHZ", UTCDateTime(t1), UTCDateTime(t1 + 3.0)) for s in stations]
    finally:
        if lis is not None:
            lis.close()
        for p in (launch, rec):
            if p is not None and p.poll() is None:
                p.kill()
        server.send_signal(2)
        tail, _ = server.communicate(timeout=30)
    assert server.returncode == 0 and "stopped after" in tail, tail
    assert "dropped_malformed=0" in tail and "dropped" in tail
    ref = obspy.read(str(out / "data.mseed"))
    for s, win in zip(stations, window):
        sid = f"RV.{s}..HHZ"
        (t_ref, v_ref), = _segments(ref.select(id=sid))
        (t_live, v_live), = _segments([t for t in live.traces if t.id == sid])
        # miniSEED times are kept to 1 us (blockette 1001) and read as float64 seconds of
        # ~1.8e9 (0.24 us apart): two such times of the same sample differ by < 3 us
        assert abs(t_live - t_ref) < 3e-6 and len(v_live) >= 4.9 * FS
        np.testing.assert_array_equal(v_live, v_ref[:len(v_live)])
        (tr,) = win
        i = int(round((float(tr.stats.starttime.timestamp) - t_ref) * FS))
        assert abs(t_ref + i / FS - float(tr.stats.starttime.timestamp)) < 3e-6
        assert 3000 <= tr.stats.npts <= 3001
        np.testing.assert_array_equal(tr.data, v_ref[i:i + tr.stats.npts])


def _stations(port):
    """Station codes of INFO STATIONS that have packets (ObsPy's basic client)."""
    from obspy.clients.seedlink.basic_client import Client
    try:
        return [s for _, s in Client("127.0.0.1", port, timeout=10).get_info(
            level="station", cache=False)]
    except Exception:  # noqa: BLE001 - not up yet
        return []


def test_launch_seedlink_option():
    """railvib_launch --seedlink [PORT]: default 18000, range checked; not a vital node."""
    from railvib_ros.nodes import launch
    assert launch.parse_args(["--seedlink"])[0].seedlink == 18000
    assert launch.parse_args(["--seedlink", "18123"])[0].seedlink == 18123
    assert launch.parse_args([])[0].seedlink is None
    with pytest.raises(SystemExit):
        launch.parse_args(["--seedlink", "70000"])
    assert "railvib_seedlink" in launch._NOT_VITAL


def test_seedlink_script_refuses_bad_options():
    """railvib_seedlink: a bad option is one line naming it, status 2, before any work."""
    import subprocess
    for args, text in [(["--port", "-1"], "--port -1: must be in [0, 65535]"),
                       (["--ring-mib", "0"], "--ring-mib 0.0: must be in"),
                       (["--max-clients", "0"], "--max-clients 0: must be in"),
                       (["--flush", "nan"], "--flush nan: must be in")]:
        r = subprocess.run([_exe("railvib_seedlink"), *args], capture_output=True,
                           text=True, timeout=60)
        assert r.returncode == 2 and text in r.stderr, (args, r.stderr)
        assert r.stderr.count("\n") == 1, r.stderr


@pytest.mark.requires_ros
@pytest.mark.slow
def test_bench_seedlink_runs(bench):
    """bench/bench_seedlink.py at toy size (4 stations, 15 s; must not rot)."""
    import os
    assert bench("bench_seedlink").main(["--quick", "--domain-id",
                                         os.environ["ROS_DOMAIN_ID"]]) == 0


def test_ring_is_bounded_in_bytes_and_info_follows_it():
    """A ring of 10 packets after 100: the last 10 kept, INFO STREAMS begins with them."""
    from lxml import etree
    ring = sl._Ring("RV", "S08", 10 * sl.PACKET)
    for k in range(100):
        cha = "HHZ" if k % 2 == 0 else "HHN"
        ring.append(sl.Record("RV", "S08", "", cha, float(k), k + 0.5, 1, bytes(512)), k)
    assert len(ring.entries) == 10 and ring.first == 90 and ring.next == 100
    assert [r.start for _, r in ring.entries] == [float(k) for k in range(90, 100)]
    assert ring.streams[("", "HHZ")][::2] == [90.0, 90] and \
        ring.streams[("", "HHN")][::2] == [91.0, 91]
    assert ring.counter_of(95) == 95 and ring.counter_of(3) == 90      # older: the oldest
    assert ring.counter_of(100) == 100 and ring.counter_of(5000) == 100    # not yet: next
    assert ring.counter_of(0xFFFFF0) == 90       # 116 back across the 24-bit wrap: oldest
    srv = sl.SeedLinkServer()
    srv.rings[("RV", "S08")] = ring
    st = etree.fromstring(srv.info_xml("STREAMS").encode()).find("station")
    assert (st.get("begin_seq"), st.get("end_seq")) == ("00005A", "000064")
    assert sorted(s.get("begin_recno") for s in st.findall("stream")) == ["90", "91"]


@pytest.mark.requires_ros
@pytest.mark.slow
def test_launch_goes_on_when_the_seedlink_server_cannot_start(ros_env):
    """--seedlink on a port already taken: the server says why and exits 1, the site runs."""
    import subprocess
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        r = subprocess.run([_exe("railvib_launch"), "--params-file", "site_demo",
                            "--duration", "2", "--real-time-factor", "0", "--seedlink",
                            str(port)], env=ros_env, stdout=subprocess.PIPE,
                           stderr=subprocess.STDOUT, text=True, timeout=300)
    assert r.returncode == 0, r.stdout
    assert f"railvib_seedlink: cannot serve on 127.0.0.1:{port}" in r.stdout
    assert "railvib_seedlink exited with status 1: the graph goes on without it" in r.stdout


def test_malformed_blocks_are_named_before_packing():
    """railvib_seedlink's check of a block: each defect named; a repeat refused by the packer."""
    from railvib_ros.nodes.seedlink import check_block
    rng = np.random.default_rng(6)
    good, _, _ = _block(0, ["RV.S09..HHZ", "RV.S09..HHN"], rng)
    assert check_block(good) is None

    def bad(**kw):
        m = types.SimpleNamespace(**{**vars(good), **kw})
        return check_block(m)
    assert "not SEED ids" in bad(channel_ids=["S09_HHZ", "RV.S09..HHN"])
    assert "more than one station" in bad(channel_ids=["RV.S09..HHZ", "RV.S10..HHZ"])
    assert "199 counts" in bad(counts=good.counts[:-1])
    assert "sample_rate = nan" in bad(sample_rate=float("nan"))
    assert "no channel_ids" in bad(channel_ids=[])
    packer = sl.RecordPacker()
    packer.feed(good)
    with pytest.raises(ValueError, match="a repeat or out of order"):
        packer.feed(good)


def test_packed_records_carry_the_clock_state_of_their_blocks(tmp_path):
    """The packer's records: "clock locked" and timing quality as the blocks tell them.

    Six blocks of one channel: locked, then unlocked for two (a clock jump of 10 s ahead:
    quality 0), then locked; two blocks that do not say (CLOCK_UNKNOWN) at the end. Read
    back by obspy.io.mseed.util.get_flags record by record: locked with quality 100 in the
    locked runs, unlocked with quality 0 in the unlocked one (starting at its first block's
    stamp: the jump's step is there), neither flag nor blockette 1001 where unknown.
    """
    from obspy.io.mseed.util import get_flags
    rng = np.random.default_rng(8)
    state = [1, 2, 2, 1, 0, 0]
    step = [0.0, 10.0, 10.0, 0.0, 0.0, 0.0]
    packer = sl.RecordPacker()
    recs = []
    for k in range(6):
        msg, _, _ = _block(k, ["RV.S01..HHZ"], rng)
        t = T0 + k * N / FS + step[k]
        msg.header.stamp = types.SimpleNamespace(sec=int(t), nanosec=int(round((t % 1) * 1e9)))
        msg.clock_state, msg.timing_quality = state[k], 0 if step[k] else 100
        recs += packer.feed(msg)
    recs += packer.flush(everything=True)
    seen = []
    for r in recs:
        p = tmp_path / "r.mseed"
        p.write_bytes(r.data)
        f = get_flags(str(p))
        t = r.start - T0
        want = "unlocked" if t > 10.05 else "locked" if t < 0.35 else "unknown"
        assert 10.05 < t < 10.3 or t < 0.6, t
        assert f["io_and_clock_flags_counts"]["clock_locked"] == (want == "locked"), t
        tq = f["timing_quality"]
        assert tq.get("min") == {"locked": 100, "unlocked": 0}.get(want), (t, tq)
        seen.append(want)
    assert set(seen) == {"locked", "unlocked", "unknown"}
    assert min(r.start for r in recs if r.start - T0 > 10.05) - T0 == pytest.approx(10.1, abs=1e-6)
