"""Bounded memory and time, and files that say what they hold (issue 26, sections 2 and 3).

Each test is one row of the issue; the hostile input is built here, the expectation is
the rule (refused before any work, one line, memory bounded, the old truth kept).
"""

import array
import asyncio
import os
import socket
import subprocess
import sys
import textwrap
import threading
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from railvib_ros import config

# ~700 bytes of YAML whose mappings nest 9 deep, 9 wide: 9^9 ≈ 3.9e8 dotted parameter
# names once walked (the bomb has this shape: a list bomb is not walked, only its
# aliases stored)
_KEYS = ", ".join(f"k{i}: *{{p}}" for i in range(9))
ALIAS_BOMB = "a: &a {" + ", ".join(f"k{i}: 1" for i in range(9)) + "}\n" + "".join(
    f"{c}: &{c} {{{_KEYS.format(p=p)}}}\n" for p, c in zip("abcdefgh", "bcdefghi")) + \
    "/**: {ros__parameters: {receivers: *i}}\n"


def _bounded(code, timeout=60.0, mem_bytes=3 << 30, env=None):
    """Run ``code`` in a fresh interpreter under a memory cap; return the CompletedProcess.

    The cap keeps a regression (today's main expands the bombs) from taking the machine's
    memory; a run that exceeds it fails with MemoryError, one that hangs with the timeout.
    """
    pre = ("import resource\n"
           f"resource.setrlimit(resource.RLIMIT_AS, ({mem_bytes}, {mem_bytes}))\n")
    return subprocess.run([sys.executable, "-c", pre + textwrap.dedent(code)],
                          capture_output=True, text=True, timeout=timeout, env=env)


# --------------------------------------------------------------------------- 2: YAML bomb

def test_alias_bomb_in_config_yaml_is_refused_before_expansion():
    """The bomb expands to ~4e8 nodes; the bound (1e5) stops the count at once."""
    with pytest.raises(config.ConfigError, match="more than 100000 YAML nodes"):
        config.load_yaml_text(ALIAS_BOMB, "PassBy 3 config_yaml")
    # a genuine configuration (~300 nodes) passes unchanged
    text = config.load_scenario(None).to_yaml()
    assert config.flatten_ros_yaml(config.load_yaml_text(text, "x")) == \
        config.flatten_ros_yaml(__import__("yaml").safe_load(text))


def test_launcher_reading_a_passby_with_an_alias_bomb_falls_back_at_once():
    """The launcher's PassBy handler takes the file's receivers (observed: 20 s, 1.1 GB).

    Within 10 s and 400 MB (today's main walks the bomb: out of time, or out of the 3 GiB
    cap that keeps a regression from taking the machine, then the same fallback).
    """
    r = _bounded(f"""
        import types, time
        from railvib_ros.nodes import launch
        mon = types.SimpleNamespace(receivers=["r0", "r1"], expected={{}}, digests={{}})
        msg = types.SimpleNamespace(id=3, config_digest="d", config_yaml={ALIAS_BOMB!r})
        launch._Monitor._on_pass_by(mon, msg)
        # VmHWM, not getrusage's ru_maxrss: that one survives execve (getrusage(2)) and
        # reports the forking pytest's own peak late in a full run
        hwm = [ln for ln in open("/proc/self/status") if ln.startswith("VmHWM:")]
        print(mon.expected[3], hwm[0].split()[1])
        """, timeout=10.0, mem_bytes=3 << 30)
    assert r.returncode == 0, r.stderr[-2000:]
    names, peak_kib = r.stdout.rsplit(maxsplit=1)
    assert names == "['r0', 'r1']"
    assert int(peak_kib) < 400 << 10          # the interpreter and imports: ~100 MB


def test_scenario_file_with_an_alias_bomb_is_one_configuration_error(tmp_path):
    """The same bomb as a scenario file: one ConfigError (under the cap, in 30 s)."""
    f = tmp_path / "bomb.yaml"
    f.write_text(ALIAS_BOMB, encoding="utf-8")
    r = _bounded(f"""
        from railvib_ros import config
        try:
            config.load_scenario({str(f)!r})
        except config.ConfigError as exc:
            print("refused:", exc)
        """, timeout=30.0, mem_bytes=2 << 30)
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.startswith("refused:") and "YAML nodes" in r.stdout, r.stdout


# --------------------------------------------------------------------------- 2: big blocks

class _Msg:
    """A stand-in of a ROS message: slots holding an array field, as the generated ones."""

    __slots__ = ("_velocities", "_receiver_names")

    def __init__(self, n_bytes):
        self._velocities = array.array("d", bytes(n_bytes))
        self._receiver_names = ["a", "b"]


def test_unannounced_blocks_are_bounded_in_bytes_not_only_in_count():
    """100 blocks of 8 MB for an unannounced pass-by: at most 64 MiB stay parked.

    Observed: +1.6 GB (the buffer was bounded by a count of 1000). The oldest are pushed
    out and counted as unknown, in arrival order.
    """
    from railvib_ros.stream import BlockIntake, Counters
    counters = Counters()
    intake = BlockIntake(counters, lambda *a, **k: None)
    for seq in range(100):
        intake.announced(7, seq, _Msg(8 << 20), now=0.0)
    assert intake.pending.nbytes <= 64 << 20
    assert len(intake.pending) == (64 << 20) // ((8 << 20) + 64)        # 7 of 8 MiB + slots
    assert counters["dropped_unknown_pass_by"] == 100 - len(intake.pending)


def test_a_layout_with_more_channels_than_the_scenario_is_refused_before_any_work():
    """A 3000-sleeper block against a scenario of 300 sleepers: MalformedBlock 'layout'."""
    from railvib_ros.stream import BlockIntake, Counters, MalformedBlock, PassByInfo, StreamLimits
    limits = StreamLimits(sample_rate=1000.0, max_samples=10_000, max_abs=1e6, unit="N",
                          max_channels=300)
    intake = BlockIntake(Counters(), lambda *a, **k: None, limits=limits)
    info = PassByInfo(id=1, n_samples=200, block_length=100, sample_rate=1000.0,
                      start_time=0.0, passage_time=1.0, excitation="total", window="hann",
                      window_flat_fraction=0.0, config_digest="d", seed=0)
    with pytest.raises(MalformedBlock) as exc:
        intake.check(info, 0, np.zeros(100 * 3000), 100, 3000, 1000.0,
                     layout={"sleeper_x": np.arange(3000.0)}, what="forces")
    assert exc.value.reason == "layout"
    ok = intake.check(info, 0, np.zeros(100 * 300), 100, 300, 1000.0, what="forces")
    assert ok.shape == (100, 300)


@pytest.mark.requires_ros
def test_force_limits_allow_exactly_the_sleepers_vehicle_track_streams():
    """max_channels of the force stream = the sleepers of the unwrapped track the stream has.

    Independently: the straight unwrapped track holds every sleeper of laps + 1 turns of
    the ring (docs/architecture.md), for a uniform track and for given bay lengths.
    """
    from railvib_ros.nodes._ros import stream_limits
    for overrides in ({}, {"track.n_bays": 60, "track.bay_lengths": [0.6, 0.65] * 30}):
        scn = config.load_scenario(None, overrides or None)
        n_bays = len(overrides.get("track.bay_lengths", ())) or scn.track["n_bays"]
        lim = stream_limits(scn, 1e6, "N")
        assert lim.max_channels == (scn.laps + 1) * n_bays
        assert stream_limits(scn, 10.0, "m/s").max_channels == \
            len(scn.receivers.names) * len(scn.receivers.components)


# --------------------------------------------------------------------------- 2: Foxglove

def test_relay_drops_a_client_that_never_reads_and_bounds_what_it_holds():
    """A backend that streams 64 MiB to a client that never reads: the client is dropped.

    Observed: 50 such clients grew the bridge from 0.13 to 2.28 GB. The relay now reads the
    server side at once and queues at most ``max_client_bytes`` for the client.
    """
    from railvib_ros.io.wsalias import SubprotocolAlias
    sent = []

    async def backend(reader, writer):
        await reader.readuntil(b"\r\n\r\n")
        writer.write(b"HTTP/1.1 101 Switching Protocols\r\nUpgrade: websocket\r\n\r\n")
        chunk = bytes(1 << 20)
        try:
            for _ in range(64):
                writer.write(chunk)
                await writer.drain()
                sent.append(len(chunk))
        except (ConnectionError, OSError):
            pass
        writer.close()

    loop = asyncio.new_event_loop()
    server = loop.run_until_complete(asyncio.start_server(backend, "127.0.0.1", 0))
    port = server.sockets[0].getsockname()[1]
    t = threading.Thread(target=loop.run_forever, daemon=True)
    t.start()
    front = SubprotocolAlias(port, max_client_bytes=1 << 20).start()
    try:
        c = socket.create_connection(("127.0.0.1", front.port))
        c.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        c.sendall(b"GET / HTTP/1.1\r\nHost: x\r\nSec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n")
        t0 = time.monotonic()
        while front.dropped == 0 and time.monotonic() - t0 < 20.0:
            time.sleep(0.05)
        assert front.dropped == 1
        # the backend was not held up: what it sent is what the front took in, < 64 MiB
        assert sum(sent) < 64 << 20
        c.close()
    finally:
        front.stop()
        loop.call_soon_threadsafe(loop.stop)
        t.join(5.0)


# --------------------------------------------------------------------------- 2: campaign, site

@pytest.mark.parametrize("grid", [
    "grid: {simulation.speed: {range: [0.0, 1000000000.0, 1.0]}}",
    "grid: {simulation.speed: {linspace: [10.0, 40.0, 1000000000]}}",
    "random: {n: 1000000000, seed: 1, simulation.speed: {uniform: [10.0, 40.0]}}",
    "grid: {simulation.speed: {range: [10.0, 40.0, 0.001]}, "
    "simulation.sample_rate: {range: [500.0, 2000.0, 0.1]}}",
])
def test_campaign_spec_of_1e9_items_is_refused_before_expanding(tmp_path, grid):
    """A range, a linspace, random.n or a product of 10^9: one SpecError naming the limit.

    Observed: MemoryError traceback. Run under a 1 GiB memory cap.
    """
    f = tmp_path / "spec.yaml"
    f.write_text(grid + "\n", encoding="utf-8")
    r = _bounded(f"""
        from railvib_ros.campaign import items as campaign
        try:
            campaign.load_spec({str(f)!r})
        except campaign.SpecError as exc:
            print("refused:", exc)
        """, timeout=60.0, mem_bytes=1 << 30)
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.startswith("refused:") and "limit of 100000 items" in r.stdout, r.stdout


def test_site_duration_that_cannot_fit_in_memory_is_refused_before_work(tmp_path):
    """``railvib_site --duration 1e7``: status 2, one line naming --duration; nothing written.

    Observed: ArrayMemoryError traceback. 1e7 s at the model rate is ~10^13 bytes on any
    machine.
    """
    pytest.importorskip("obspy")
    out = tmp_path / "out"
    exe = Path(sys.executable).parent / "railvib_site"
    r = subprocess.run([str(exe), "--duration", "1e7", "--out", str(out), "--quiet"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, r.stderr[-2000:]
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "--duration = 1e+07 s" in lines[0] and "GiB" in lines[0]
    assert "Traceback" not in r.stderr
    assert not out.exists()


# --------------------------------------------------------------------------- 2, 3: cache

def _zip_bomb(path, key, n_bytes):
    """Write a file in the NPZ layout whose one member deflates to ``n_bytes`` of zeros."""
    header = np.lib.format.header_data_from_array_1_0(np.zeros(0))
    header["shape"] = (n_bytes // 8,)
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        with zf.open("h.npy", "w", force_zip64=True) as fh:
            np.lib.format.write_array_header_1_0(fh, header)
            zero = bytes(1 << 20)
            for _ in range(n_bytes >> 20):
                fh.write(zero)
        zf.writestr("__digest__.npy", b"")


def test_cache_zip_bomb_is_a_miss_without_inflating_it(tmp_path):
    """A 256 MiB member in a 256 kB entry: a miss, and nothing near its size is allocated.

    Observed: the 8 MB entry holding 8 GiB was inflated whole before any check.
    """
    import tracemalloc
    import warnings
    from railvib_ros.io import cache
    key = "b" * 64
    _zip_bomb(tmp_path / f"{key}.npz", key, 256 << 20)
    assert (tmp_path / f"{key}.npz").stat().st_size < 2 << 20
    tracemalloc.start()
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        got = cache.load(key, tmp_path)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert got is None
    assert peak < 32 << 20, peak
    assert any("compressed" in str(x.message) for x in w)


def test_cache_entry_rewritten_with_a_consistent_plain_checksum_is_a_miss(tmp_path):
    """Arrays scaled by 2 (+6.02 dB) and a matching SHA-256: not trusted (keyed checksum).

    Observed: trusted. The cache's key (cache.key, 0600) is made on the first save.
    """
    import warnings
    from railvib_ros.io import cache, npzfile
    key = cache.digest("table", 1.0)
    cache.save(key, {"h": np.arange(4.0)}, tmp_path)
    assert (tmp_path / "cache.key").stat().st_mode & 0o777 == 0o600
    assert np.array_equal(cache.load(key, tmp_path)["h"], np.arange(4.0))
    # the forger rewrites the entry with the plain checksum, consistent with its contents
    npzfile.save(tmp_path / f"{key}.npz", {"h": 2 * np.arange(4.0)}, key)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert cache.load(key, tmp_path) is None
    # and deleting the key does not bring the plain checksum back: a new key, still a miss
    (tmp_path / "cache.key").unlink()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert cache.load(key, tmp_path) is None


# --------------------------------------------------------------------------- 3: site files

def test_site_output_killed_while_rewriting_keeps_the_old_set(tmp_path, monkeypatch):
    """Killed after the new data.mseed, before stations.xml: the old files are all intact.

    Observed: a new partial data.mseed beside the old truth.mseed, stations.xml, events.csv.
    """
    from railvib_ros.io import seismo
    monkeypatch.setattr(seismo, "require_obspy", lambda: None)

    class _Writes:
        def __init__(self, text):
            self.text = text

        def write(self, path, **kw):
            Path(path).write_text(self.text)

    class _Killed:
        def write(self, path, **kw):
            raise KeyboardInterrupt

    out = tmp_path / "site"
    out.mkdir()
    for name in seismo.SITE_FILES:
        (out / name).write_text(f"old {name}")
    record = type("R", (), {"events": lambda self: []})()
    monkeypatch.setattr(seismo, "_write_data",
                        lambda rec, path, tmp: _Writes("new data").write(path))
    from railvib_ros.analysis import exceedance
    monkeypatch.setattr(exceedance, "train_assessments", lambda rec: [])
    monkeypatch.setattr(seismo, "truth_stream", lambda rec: _Writes("new truth"))
    monkeypatch.setattr(seismo, "inventory", lambda rec: _Killed())
    with pytest.raises(KeyboardInterrupt):
        seismo.write_site(record, out)
    assert sorted(p.name for p in out.iterdir()) == sorted(seismo.SITE_FILES)
    for name in seismo.SITE_FILES:
        assert (out / name).read_text() == f"old {name}"
    # completed, the new set replaces the old one whole
    monkeypatch.setattr(seismo, "inventory", lambda rec: _Writes("new stations"))
    seismo.write_site(record, out)
    assert (out / "data.mseed").read_text() == "new data"
    assert (out / "stations.xml").read_text() == "new stations"
    assert sorted(p.name for p in out.iterdir()) == sorted(seismo.SITE_FILES)


# --------------------------------------------------------------------------- 3: recover

def test_recover_on_random_bytes_says_not_an_mcap_and_changes_nothing(tmp_path):
    """Status 2, one line; the file stays as it was, no .orig, no metadata.yaml.

    Observed: "recovered ()", status 0, the file renamed and an empty bag written.
    """
    bag = tmp_path / "bag"
    bag.mkdir()
    data = np.random.default_rng(26).bytes(100_000)
    (bag / "bag_0.mcap").write_bytes(data)
    r = subprocess.run([sys.executable, "-m", "railvib_ros.nodes.record", "--recover",
                        str(bag)], capture_output=True, text=True, timeout=60,
                       cwd=tmp_path)
    assert r.returncode == 2, (r.stdout, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "is not an MCAP file" in lines[0]
    assert sorted(os.listdir(bag)) == ["bag_0.mcap"]
    assert (bag / "bag_0.mcap").read_bytes() == data


# --------------------------------------------------------------------------- 3: Dask

def test_local_cluster_dashboard_binds_the_loopback_only():
    """The LocalCluster's dashboard and scheduler listen on 127.0.0.1 (observed: 0.0.0.0)."""
    pytest.importorskip("distributed")
    from railvib_ros.campaign import runner as campaign_cli
    cluster = campaign_cli.local_cluster(1)
    try:
        http = cluster.scheduler.http_server
        hosts = {s.getsockname()[0] for s in http._sockets.values()}
        assert hosts == {"127.0.0.1"}, hosts
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
    finally:
        cluster.close()
