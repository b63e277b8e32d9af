"""railvib_hosts: the site's graph across network namespaces (issue 20).

The network tests need root (network namespaces, veth links, a bridge) and skip without
it, saying so. Every test removes what it made even when it fails: a fixture removes each
namespace and link named ``rvh...`` that was not there before the test, and the processes
in them.
"""

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from railvib_ros.nodes import _netns

CONFIG = Path(__file__).resolve().parents[1] / "config"
BIN = Path(sys.executable).parent
IS_ROOT = os.geteuid() == 0
needs_root = pytest.mark.skipif(
    not IS_ROOT, reason="needs root (CAP_NET_ADMIN) to create network namespaces")
# one passenger train at 8 s in 25 s of site: four stations, a short ground table
SHORT = {"traffic.times": [8.0], "traffic.vehicles": ["passenger"],
         "traffic.speeds": [30.0], "traffic.wheel_flats": [0.0],
         "ground.table_max_distance": 100.0}
DURATION = 25.0
TIMEOUT = 400.0


def _exe(name):
    path = BIN / name
    return str(path) if path.exists() else shutil.which(name)


def _ours():
    return {n for n in _netns.list_netns() + _netns.list_links()
            if n.startswith(_netns.PREFIX)}


@pytest.fixture
def no_leftovers():
    """Yield the names of ours present before; afterwards remove (and report) new ones."""
    before = _ours() if IS_ROOT else set()
    yield before
    if not IS_ROOT:
        return
    new = _ours() - before
    if new:
        ns = [n for n in new if n in set(_netns.list_netns())]
        _netns.remove("", "", ns, [n for n in new if n not in ns])


@pytest.fixture
def site_file(tmp_path):
    """Write a short site_demo (one train) as a resolved parameters file."""
    from railvib_ros.config import load_scenario
    path = tmp_path / "site.yaml"
    path.write_text(load_scenario(CONFIG / "site_demo.yaml", SHORT).to_yaml())
    return path


class Hosts:
    """A running railvib_hosts with its output collected line by line."""

    def __init__(self, env, *args):
        self.proc = subprocess.Popen([_exe("railvib_hosts"), *args], env=env,
                                     stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     text=True, start_new_session=True)
        self.lines = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        for line in self.proc.stdout:
            self.lines.append(line.rstrip("\n"))

    @property
    def output(self):
        return "\n".join(self.lines)

    def wait_line(self, pattern, timeout):
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            for line in list(self.lines):
                m = re.search(pattern, line)
                if m:
                    return m
            if self.proc.poll() is not None and not self._reader.is_alive():
                break
            time.sleep(0.1)
        raise AssertionError(f"no line matching {pattern!r}:\n{self.output[-6000:]}")

    def wait(self, timeout=TIMEOUT):
        try:
            rc = self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.kill()
            raise AssertionError(f"railvib_hosts did not end in {timeout} s:\n"
                                 f"{self.output[-6000:]}")
        self._reader.join(5.0)
        return rc

    def pids(self):
        return [int(m.group(1)) for m in (re.search(r"\(pid (\d+)\)", x) for x in self.lines)
                if m]

    def run_id(self):
        m = re.search(r"run ([0-9a-f]{6}):", self.output)
        return m.group(1) if m else None

    def kill(self):
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(30.0)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait()


@pytest.fixture
def hosts(ros_env, no_leftovers):
    """``start(*args) -> Hosts``; every one started is stopped at the end."""
    started = []

    def start(*args):
        h = Hosts(ros_env, *args)
        started.append(h)
        return h
    yield start
    for h in started:
        h.kill()


def _alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:
        return Path(f"/proc/{pid}/stat").read_text().split(") ")[-1][:1] != "Z"
    except OSError:
        return False


def _nothing_left(h, before):
    """No namespace, link or process of the run is left."""
    assert h.run_id(), h.output[-3000:]
    assert not [n for n in _ours() - before if h.run_id() in n], _ours()
    assert not (_netns.RUN_DIR / f"{h.run_id()}.json").exists()
    t_end = time.monotonic() + 10.0
    while time.monotonic() < t_end and any(_alive(p) for p in h.pids()):
        time.sleep(0.1)
    assert not [p for p in h.pids() if _alive(p)]


# ---------------------------------------------------------------- bad input, no network
def _run(args, env=None, timeout=120):
    return subprocess.run([_exe("railvib_hosts"), *args], capture_output=True, text=True,
                          env=env, timeout=timeout)


@pytest.mark.parametrize("args, text", [
    (["--link-down", "S09@5+1"], "unknown station 'S09'"),
    (["--kill", "S01@30"], "site time 30 s is outside the run [0, 25) s"),
    (["--link-down", "S01@20+6"], "site time 20..26 s is outside the run"),
    (["--mtu", "S01=67"], "must be in [68, 65535]"),
    (["--mtu", "S01"], "expected STATION=BYTES"),
    (["--restart"], "no --kill given"),
    (["--subnet", "192.0.2.0/24"], None),
])
def test_bad_input_is_one_line_and_creates_nothing(args, text, site_file, no_leftovers):
    """One line naming the option and value, status 2, no namespace or link made."""
    if args[0] == "--subnet":
        # a subnet this machine uses: the address of its first global IPv4 interface
        nets = [n for n in _netns.used_networks() if not n.is_link_local]
        if not nets:
            pytest.skip("no IPv4 network in use here to collide with")
        args, text = ["--subnet", str(nets[0])], f"--subnet {nets[0]}: in use"
        if not IS_ROOT:
            pytest.skip("the subnet is checked after root")
    before = (_netns.list_netns(), _netns.list_links()) if IS_ROOT else None
    r = _run(["--params-file", str(site_file), "--duration", str(DURATION),
              "--real-time-factor", "1", *args])
    assert r.returncode == 2, r.stdout + r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and text in lines[0] and r.stdout == "", r.stderr
    if IS_ROOT:
        assert (_netns.list_netns(), _netns.list_links()) == before


def test_without_root_one_line_status_2(site_file, monkeypatch, capsys):
    """Not root: one line saying root is needed, status 2 (checked in-process)."""
    from railvib_ros.nodes import hosts
    monkeypatch.setattr(_netns, "is_root", lambda: False)
    assert hosts.main(["--params-file", str(site_file), "--duration", "5"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "needs root" in err[0]


def test_parse_faults():
    """The fault options, parsed: stations, site times, MTUs."""
    from railvib_ros.nodes import hosts
    _, opts = hosts.parse_args(["--params-file", "x", "--duration", "60", "--link-down",
                                "S01@20+2", "--mtu", "S01=576", "--kill", "S02@30.5",
                                "--restart"])
    faults, err = hosts.parse_faults(opts, ["S00", "S01", "S02"])
    assert err is None
    assert faults == [{"kind": "link-down", "host": "S01", "t": 20.0, "duration": 2.0},
                      {"kind": "mtu", "host": "S01", "mtu": 576},
                      {"kind": "kill", "host": "S02", "t": 30.5}]


def test_plan_names_fit_and_addresses_are_distinct():
    """Interface names within Linux's 15 characters; one address per host in the subnet."""
    import ipaddress
    plan = _netns.make_plan("abc123", "198.18.7.0/24",
                            ["world", *(f"S{i:02d}" for i in range(40)), "monitor"])
    names = [plan.bridge] + [h.link for h in plan.hosts.values()] + \
        [h.peer for h in plan.hosts.values()]
    assert max(len(n) for n in names) <= 15 and len(set(names)) == len(names)
    addrs = [ipaddress.ip_address(h.address) for h in plan.hosts.values()]
    net = ipaddress.ip_network("198.18.7.0/24")
    assert len(set(addrs)) == len(addrs) and all(
        a in net and a not in (net.network_address, net.broadcast_address) for a in addrs)


# ---------------------------------------------------------------- the network itself
_MC_SEND = ("import socket, time\n"
            "s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)\n"
            "s.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, 1)\n"
            "for i in range(30):\n"
            "    for dst in (('239.255.0.1', 7400), ('{peer}', 7401)):\n"
            "        try:\n"
            "            s.sendto(b'x' * 100, dst)\n"
            "        except OSError:\n"
            "            pass\n"
            "    time.sleep(0.05)\n")
_MC_RECV = ("import socket, struct, time\n"
            "got = {{7400: 0, 7401: 0}}\n"
            "socks = []\n"
            "for port in (7400, 7401):\n"
            "    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)\n"
            "    s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)\n"
            "    s.bind(('', port))\n"
            "    s.setblocking(False)\n"
            "    socks.append((port, s))\n"
            "mreq = struct.pack('4s4s', socket.inet_aton('239.255.0.1'),\n"
            "                   socket.inet_aton('{me}'))\n"
            "try:\n"
            "    socks[0][1].setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP, mreq)\n"
            "except OSError:\n"
            "    pass\n"
            "t_end = time.time() + 4.0\n"
            "while time.time() < t_end:\n"
            "    for port, s in socks:\n"
            "        try:\n"
            "            s.recv(2000)\n"
            "            got[port] += 1\n"
            "        except BlockingIOError:\n"
            "            pass\n"
            "    time.sleep(0.005)\n"
            "print(got[7400], got[7401])\n")


@needs_root
@pytest.mark.parametrize("multicast", [True, False])
def test_multicast_crosses_the_bridge_only_when_on(multicast, no_leftovers):
    """Multicast datagrams from one host reach another only with multicast on; unicast always.

    Plain UDP sockets (no DDS): the network the hosts' DDS discovery runs on.
    """
    rid = _netns.new_run_id()
    plan = _netns.make_plan(rid, _netns.choose_subnet(rid), ["a", "b"], multicast=multicast)
    _netns.create(plan)
    try:
        b = plan.hosts["b"]
        recv = subprocess.Popen(_netns.netns_command(plan, "b", [
            sys.executable, "-c", _MC_RECV.format(me=b.address)]), stdout=subprocess.PIPE,
            text=True)
        time.sleep(0.5)
        subprocess.run(_netns.netns_command(plan, "a", [
            sys.executable, "-c", _MC_SEND.format(peer=b.address)]), check=True, timeout=30)
        out = recv.communicate(timeout=30)[0].split()
        n_mc, n_uc = int(out[0]), int(out[1])
        assert n_uc > 20                         # unicast: the link works both ways
        if multicast:
            assert n_mc > 20
        else:
            assert n_mc == 0
    finally:
        _netns.remove_plan(plan)
    assert not [n for n in _ours() if rid in n]


# ---------------------------------------------------------------- the graph across hosts
def _mseed_samples(path):
    obspy = pytest.importorskip("obspy")
    st = obspy.read(str(path))
    out = {}
    for tr in st:
        out[tr.stats.station] = out.get(tr.stats.station, 0) + tr.stats.npts
    return out


@pytest.mark.requires_ros
@pytest.mark.slow
@needs_root
def test_site_across_hosts_delivers_every_block_over_the_links(hosts, site_file, tmp_path,
                                                               no_leftovers):
    """world, 4 station hosts, monitor: every sample of each station crosses its link.

    Independent checks: each station's samples = rate x duration (the scenario); the
    blocks the monitor's probe received = the blocks the station says it published; the
    bytes on each station's link >= its payload (channels x rate x 4 bytes x duration:
    the data crossed the veth, not shared memory); the recorded miniSEED (ObsPy) holds
    every sample; nothing of the run is left afterwards.
    """
    summary = tmp_path / "summary.json"
    rec = tmp_path / "rec"
    h = hosts("--params-file", str(site_file), "--duration", str(DURATION),
              "--real-time-factor", "1", "--record", str(rec), "--summary-json", str(summary))
    rc = h.wait()
    assert rc == 0, h.output[-6000:]
    s = json.loads(summary.read_text())
    fs, stations = 1000.0, ["S00", "S01", "S02", "S03"]
    assert sorted(s["hosts"]) == sorted(["world", "monitor", *stations])
    for st in stations:
        cc = s["counters"][f"instruments_{st}"]
        assert s["stations"][st]["samples"] == s["stations"][st]["valid_samples"] \
            == round(fs * DURATION), st
        assert s["stations"][st]["blocks"] == cc["blocks_published"] == \
            s["hosts"][st]["blocks_sent"]
        payload = 1 * fs * 4 * DURATION           # one channel per station, int32 counts
        assert s["hosts"][st]["sent_bytes"] >= payload, s["hosts"][st]
    assert s["hosts"]["monitor"]["received_bytes"] >= 4 * 1 * fs * 4 * DURATION
    assert s["hosts"]["world"]["sent_bytes"] > 0
    assert _mseed_samples(rec / "data.mseed") == {st: round(fs * DURATION) for st in stations}
    assert re.search(r"host S01 \(198\.1[89]\.\d+\.\d+\): .*sent \d+", h.output)
    _nothing_left(h, no_leftovers)


@pytest.mark.requires_ros
@pytest.mark.slow
@pytest.mark.signals
@needs_root
def test_killed_runner_is_cleaned_by_the_next_and_ctrl_c_cleans_up(hosts, site_file,
                                                                   no_leftovers):
    """SIGKILL of railvib_hosts: its processes die; the next run removes its network, says so.

    That next run, stopped by SIGINT mid-site: status 0, nothing of it left.
    """
    first = hosts("--params-file", str(site_file), "--duration", str(DURATION),
                  "--real-time-factor", "1")
    first.wait_line(r"started ground_propagation", 120)
    os.kill(first.proc.pid, signal.SIGKILL)
    first.proc.wait()
    rid = first.run_id()
    t_end = time.monotonic() + 15.0
    while time.monotonic() < t_end and any(_alive(p) for p in first.pids()):
        time.sleep(0.1)
    assert not [p for p in first.pids() if _alive(p)]
    assert [n for n in _ours() if rid in n]          # its network is left behind
    second = hosts("--params-file", str(site_file), "--duration", str(DURATION),
                   "--real-time-factor", "1")
    m = second.wait_line(r"removed what an earlier run left behind.*", 60)
    assert rid in m.group(0)
    assert not [n for n in _ours() if rid in n]
    second.wait_line(r"started ground_propagation", 120)
    time.sleep(3.0)
    second.proc.send_signal(signal.SIGINT)
    assert second.wait(60) == 0, second.output[-6000:]
    _nothing_left(second, no_leftovers)


@pytest.mark.requires_ros
@pytest.mark.slow
@needs_root
def test_crash_of_a_station_stops_every_host_and_cleans_up(hosts, site_file, no_leftovers):
    """A station's process killed from outside (not --kill): status 1, nothing left."""
    h = hosts("--params-file", str(site_file), "--duration", str(DURATION),
              "--real-time-factor", "1")
    m = h.wait_line(r"started instruments_S01 on host S01 \(pid (\d+)\)", 120)
    h.wait_line(r"started ground_propagation", 120)
    time.sleep(2.0)
    os.kill(int(m.group(1)), signal.SIGKILL)
    assert h.wait(120) == 1, h.output[-6000:]
    assert "instruments_S01 on host S01 was killed by SIGKILL: stopping every host" \
        in h.output
    _nothing_left(h, no_leftovers)


@pytest.mark.requires_ros
@pytest.mark.slow
@needs_root
def test_link_down_mtu_and_kill_restart(hosts, tmp_path, no_leftovers):
    """One run with three faults: S01's link down 3 s, S02's MTU 576, S03 killed and restarted.

    S01, whose recorder buffers 1.5 s (``digitiser.buffer``): the blocks of the outage's
    last 1.5 s are delivered late (backfill), the older ones are lost and reported missing;
    nothing is lost silently: the blocks the monitor received plus the holes in their
    sequence = the blocks the station published, and the holes of every station are the
    analyser's ``blocks_lost``; the outage is on /diagnostics naming S01 during it. S02:
    every sample arrives through datagrams fragmented to 576 bytes. S03: reported after its
    kill; after the restart (early: a loaded machine takes 10-30 s to start a node) its
    blocks reach the monitor again and the analyser takes them, its absence a gap; the
    other stations are untouched.
    """
    from railvib_ros.config import load_scenario
    site_file = tmp_path / "site.yaml"
    site_file.write_text(load_scenario(CONFIG / "site_demo.yaml",
                                       dict(SHORT, **{"digitiser.buffer": 1.5})).to_yaml())
    summary = tmp_path / "summary.json"
    h = hosts("--params-file", str(site_file), "--duration", str(DURATION),
              "--real-time-factor", "1", "--link-down", "S01@10+3", "--mtu", "S02=576",
              "--kill", "S03@4", "--restart", "--summary-json", str(summary))
    assert h.wait() == 0, h.output[-6000:]
    s = json.loads(summary.read_text())
    full = round(1000.0 * DURATION)
    faults = {f["kind"]: f for f in s["faults"]}
    down = faults["link-down"]
    seqs = {st: sorted({b[0] for b in s["raw"][st]}) for st in s["raw"]}
    gaps = {st: v[-1] + 1 - len(v) for st, v in seqs.items()}
    holes = gaps["S01"]
    assert len(seqs["S01"]) + holes == s["counters"]["instruments_S01"]["blocks_published"]
    assert holes == down["missing_blocks"]
    # every hole the monitor's probe saw in any station's sequence, the analyser reported,
    # give or take the round trip's few blocks: the probe and the analyser are two readers,
    # each acknowledging on its own, so at the outage's edges one may still get a block the
    # other's history no longer held (CI at load: 48 against 45)
    an = s["counters"]["analyser"]
    assert abs(an["blocks_lost"] - sum(gaps.values())) <= 5, (an, gaps)
    assert an["blocks_lost"] >= gaps["S03"] > 0, (an, gaps)
    # 30 blocks published during the outage, the buffer holds 15: the older ones lost
    # (their holes reported), the newer ones delivered late; a block's ack may be lost
    # with the link, so the split is 15 give or take the round trip's few blocks
    assert 15 - 5 <= holes <= 15 + 5 and down["late_blocks"] >= 15 - 5, (holes, down)
    assert s["stations"]["S01"]["valid_samples"] == full - 100 * holes
    # reported during the outage, not at the end of the site (its delay is a figure of
    # bench_hosts.py: within 2 s on an idle machine)
    assert down["report_s"] is not None and down["report_s"] < 2.0 + 3.0, down
    assert s["stations"]["S02"]["valid_samples"] == full           # MTU 576
    assert s["stations"]["S00"]["valid_samples"] == full           # untouched
    kill = faults["kill"]
    assert kill["report_s"] is not None and kill["rejoin_s"] is not None, kill
    assert s["restarts"] == {"instruments_S03": 1}
    # the restarted recorder's blocks are taken (none dropped as old), its absence a gap
    assert an["dropped_old"] == 0 and gaps["S03"] == kill["missing_blocks"] > 0, (an, gaps)
    src = [b[5] - b[4] for b in s["raw"]["S03"]]
    restart = next(e["wall"] for e in s["events"] if e["kind"] == "restart")
    assert any(t > restart for t in src)
    _nothing_left(h, no_leftovers)


# ---------------------------------------------------------------- a campaign over the network
CAMPAIGN_BASE = {
    "analysis.excitations": ["total"], "analysis.band_max": 63.0,
    "simulation.laps": 2, "simulation.sample_rate": 500.0, "track.n_bays": 40,
    "ground.table_max_frequency": 100.0,
    "receivers.names": ["g00", "g08"], "receivers.x": [0.0, 0.0],
    "receivers.y": [0.0, 8.0], "receivers.z": [0.0, 0.0],
}


def _campaign_tables(out):
    pd = pytest.importorskip("pandas")
    items = pd.read_parquet(out / "items.parquet").drop(columns=["seconds", "cpu_seconds"])
    bands = pd.read_parquet(out / "bands.parquet")
    return (items.sort_values("digest").reset_index(drop=True),
            bands.sort_values(list(bands.columns)).reset_index(drop=True))


@pytest.mark.slow
@needs_root
def test_campaign_over_hosts_equals_local_cluster_and_survives_a_lost_worker(
        tmp_path, no_leftovers, ros_env):
    """``dask scheduler`` on one host, ``dask worker`` on two, railvib_campaign on a fourth.

    Its tables and records equal those of a LocalCluster run bit for bit; the second
    worker's host, SIGKILLed after the first item is written, costs no item (retried).
    """
    pytest.importorskip("distributed")
    pd = pytest.importorskip("pandas")
    import numpy as np
    import yaml
    from railvib_ros.campaign import items as campaign
    from railvib_ros.config import load_scenario
    base = tmp_path / "cheap.yaml"
    base.write_text(load_scenario("soft_passenger", CAMPAIGN_BASE).to_yaml())
    spec = tmp_path / "spec.yaml"
    spec.write_text(yaml.safe_dump({
        "base": str(base), "grid": {"unevenness.seed": {"range": [1, 4]},
                                    "track.pad_stiffness": [1.0e8, 2.1e8]}}))
    env = dict(ros_env, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1")
    local = tmp_path / "local"
    r = subprocess.run([_exe("railvib_campaign"), str(spec), "--out", str(local),
                        "--workers", "2", "--quiet"], env=env, capture_output=True,
                       text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    rid = _netns.new_run_id()
    plan = _netns.make_plan(rid, _netns.choose_subnet(rid), ["sched", "w1", "w2", "client"])
    _netns.create(plan)
    procs = []
    try:
        sched = f"tcp://{plan.hosts['sched'].address}:8786"
        dask = [_exe("dask")]
        procs.append(subprocess.Popen(_netns.netns_command(plan, "sched", [
            *dask, "scheduler", "--host", plan.hosts["sched"].address, "--port", "8786",
            "--no-dashboard"]), env=env, stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL))
        for w in ("w1", "w2"):
            procs.append(subprocess.Popen(_netns.netns_command(plan, w, [
                *dask, "worker", sched, "--host", plan.hosts[w].address, "--nthreads",
                "1", "--nworkers", "1", "--no-dashboard"]), env=env,
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        out = tmp_path / "net"
        camp = subprocess.Popen(_netns.netns_command(plan, "client", [
            _exe("railvib_campaign"), str(spec), "--out", str(out), "--scheduler", sched,
            "--quiet"]), env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
            text=True)
        killed = []
        t_end = time.monotonic() + 600
        while camp.poll() is None and time.monotonic() < t_end:
            if not killed and (out / "items").is_dir() and any((out / "items").glob("*.npz")):
                killed = _netns.kill_all_in(plan.hosts["w2"].netns, signal.SIGKILL)
            time.sleep(0.05)
        text = camp.communicate(timeout=60)[0]
        assert camp.returncode == 0, text
        assert killed, "the campaign ended before the second worker could be killed"
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
            p.wait()
        _netns.remove_plan(plan)
    assert not [n for n in _ours() if rid in n]
    a, b = _campaign_tables(local), _campaign_tables(out)
    assert len(a[0]) == 6 and set(b[0]["status"]) == {"done"}
    pd.testing.assert_frame_equal(a[0], b[0], check_exact=True)
    pd.testing.assert_frame_equal(a[1], b[1], check_exact=True)
    for digest in a[0]["digest"]:
        v1 = campaign.read_item(local, digest, velocity=True)["velocity"]["total"]
        v2 = campaign.read_item(out, digest, velocity=True)["velocity"]["total"]
        assert np.array_equal(v1, v2)


@pytest.mark.requires_ros
@pytest.mark.slow
@needs_root
def test_bench_hosts_runs_at_toy_size_and_no_multicast_discovers_by_static_peers(
        bench, no_leftovers, capsys):
    """bench/bench_hosts.py --quick: one 12 s run with ``--no-multicast``.

    Multicast off on the bridge and the links, discovery by ROS_STATIC_PEERS: every sample
    of the stations not killed arrives (the bench's check), a killed one is reported.
    """
    assert bench("bench_hosts").main(["--quick"]) == 0
    out = capsys.readouterr().out
    assert "multicast off (ROS_STATIC_PEERS)" in out and "kill of S02: reported" in out, out
    assert not (_ours() - no_leftovers)
