"""A test network of Linux network namespaces: one bridge, one veth link per host (no ROS).

Used by ``railvib_hosts`` (:mod:`railvib_ros.nodes.hosts`). Everything of one run carries
its run id (6 hex digits) in its name, so parallel and aborted runs never collide:

* namespaces ``rvh<ID>-<host>`` (``ip netns``),
* the bridge ``rvh<ID>b`` in the caller's namespace, no address (processes outside the
  test network cannot reach it),
* per host ``i`` a veth pair: ``rvh<ID>h<i>`` on the bridge (its counters are the host's
  link: rx = what the host sent), its peer moved into the namespace as ``eth0``,
* the state file ``/run/railvib_hosts/<ID>.json`` (owner pid, subnet, names), so a later
  run finds what a killed one left behind (:func:`stale_runs`, :func:`remove_run`).

Addresses: a /24 of 198.18.0.0/15 (RFC 2544, reserved for benchmarks of networks: in no
real network) not overlapping any address or route of the caller's namespace, of any
existing namespace, or of a live run (:func:`choose_subnet`). Host ``i`` is ``.(i + 1)``.

Multicast (DDS discovery) is on by default: each namespace has the route 224.0.0.0/4 on
``eth0``. Without it (``multicast=False``) the namespaces' links have multicast off and
no multicast route, and the bridge does not flood multicast to any port: discovery then
needs unicast peers (``ROS_STATIC_PEERS``).

Every function runs ``ip``/``bridge`` (iproute2) and needs CAP_NET_ADMIN (root).
"""

import ipaddress
import json
import os
import secrets
import subprocess
from dataclasses import dataclass, field
from pathlib import Path

PREFIX = "rvh"
RUN_DIR = Path(os.environ.get("RAILVIB_HOSTS_RUN_DIR", "/run/railvib_hosts"))
#: the pool the test subnets are taken from (RFC 2544 benchmarking range)
POOL = ipaddress.ip_network("198.18.0.0/15")
IPV4_MIN_MTU = 68          # RFC 791: every IPv4 host must accept 68-octet datagrams
MAX_MTU = 65535


class NetnsError(RuntimeError):
    """A command of the network plumbing failed (its text is one line)."""


@dataclass
class Host:
    """One host of the test network: its namespace, its link and its address."""

    name: str
    netns: str
    link: str          # veth end on the bridge (caller's namespace)
    peer: str          # its other end before it moves into the namespace as eth0
    address: str       # IPv4 address, without the prefix length


@dataclass
class Plan:
    """The names and addresses of one run's network (nothing is created by building it)."""

    run_id: str
    subnet: str
    multicast: bool
    hosts: dict = field(default_factory=dict)     # host name → Host

    @property
    def bridge(self):
        """The bridge's name."""
        return f"{PREFIX}{self.run_id}b"

    @property
    def state_file(self):
        """The run's state file."""
        return RUN_DIR / f"{self.run_id}.json"

    def addresses(self, but=None):
        """Every host's address (except host ``but``'s)."""
        return [h.address for n, h in self.hosts.items() if n != but]


def new_run_id():
    """Return a fresh run id (6 hex digits) that names nothing existing."""
    existing = set(list_netns()) | set(list_links())
    while True:
        rid = secrets.token_hex(3)
        if not any(f"{PREFIX}{rid}" in n for n in existing):
            return rid


def make_plan(run_id, subnet, host_names, multicast=True):
    """Return the :class:`Plan` of hosts ``host_names`` (in order) in ``subnet`` (a /24)."""
    net = ipaddress.ip_network(subnet)
    if len(host_names) > net.num_addresses - 2:
        raise ValueError(f"{len(host_names)} hosts do not fit in {subnet}")
    plan = Plan(run_id, str(net), multicast)
    for i, name in enumerate(host_names):
        plan.hosts[name] = Host(name, f"{PREFIX}{run_id}-{name}", f"{PREFIX}{run_id}h{i}",
                                f"{PREFIX}{run_id}p{i}", str(net.network_address + i + 1))
    return plan


def _ip(*args, check=True, ns=None):
    cmd = ["ip", *(("-n", ns) if ns else ()), *args]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if check and r.returncode != 0:
        raise NetnsError(f"{' '.join(cmd)}: {' '.join(r.stderr.split()) or r.returncode}")
    return r


def list_netns():
    """Return the names of the existing network namespaces."""
    r = _ip("netns", "list", check=False)
    return [line.split()[0] for line in r.stdout.splitlines() if line.strip()]


def list_links():
    """Return the names of the links of the caller's namespace."""
    r = _ip("-j", "link", "show", check=False)
    try:
        return [x["ifname"] for x in json.loads(r.stdout or "[]")]
    except ValueError:
        return []


def _networks_of(ns=None):
    nets = []
    r = _ip("-j", "-4", "addr", "show", check=False, ns=ns)
    try:
        for link in json.loads(r.stdout or "[]"):
            for a in link.get("addr_info", ()):
                nets.append(ipaddress.ip_network(f"{a['local']}/{a['prefixlen']}",
                                                 strict=False))
    except (ValueError, KeyError):
        pass
    r = _ip("-j", "-4", "route", "show", "table", "all", check=False, ns=ns)
    try:
        for rt in json.loads(r.stdout or "[]"):
            dst = rt.get("dst", "")
            if dst and dst != "default" and rt.get("type", "unicast") == "unicast":
                nets.append(ipaddress.ip_network(dst, strict=False))
    except ValueError:
        pass
    return nets


def used_networks():
    """Return the IPv4 networks in use: this namespace's, every namespace's, live runs'."""
    nets = _networks_of()
    for ns in list_netns():
        nets += _networks_of(ns)
    for state in _states():
        try:
            nets.append(ipaddress.ip_network(state["subnet"]))
        except (KeyError, ValueError):
            pass
    return [n for n in nets if not n.is_loopback]


def subnet_in_use(subnet):
    """Return a used network overlapping ``subnet`` (text), or None."""
    net = ipaddress.ip_network(subnet)
    for used in used_networks():
        if net.overlaps(used):
            return str(used)
    return None


def choose_subnet(run_id):
    """Return a /24 of :data:`POOL` overlapping nothing in use (searched from the run id on)."""
    used = used_networks()
    subs = list(POOL.subnets(new_prefix=24))
    start = int(run_id, 16) % len(subs)
    for net in subs[start:] + subs[:start]:
        if not any(net.overlaps(u) for u in used):
            return str(net)
    raise NetnsError(f"every /24 of {POOL} is in use")


def _states():
    out = []
    for path in sorted(RUN_DIR.glob("*.json")) if RUN_DIR.is_dir() else ():
        try:
            out.append(json.loads(path.read_text(encoding="utf-8")))
        except (OSError, ValueError):
            continue
    return out


def _alive(pid):
    try:
        os.kill(int(pid), 0)
    except ProcessLookupError:
        return False
    except (PermissionError, ValueError, TypeError):
        return True
    # a zombie is dead
    try:
        return Path(f"/proc/{int(pid)}/stat").read_text().split(") ")[-1][:1] != "Z"
    except OSError:
        return False


def create(plan):
    """Create the plan's network (state file first); on any failure remove it and raise."""
    RUN_DIR.mkdir(parents=True, exist_ok=True)
    plan.state_file.write_text(json.dumps({
        "run_id": plan.run_id, "pid": os.getpid(), "subnet": plan.subnet,
        "bridge": plan.bridge, "netns": [h.netns for h in plan.hosts.values()],
        "links": [h.link for h in plan.hosts.values()]}), encoding="utf-8")
    try:
        _ip("link", "add", plan.bridge, "type", "bridge")
        if not plan.multicast:
            # no snooping: with it the bridge would still forward to ports with listeners
            _ip("link", "set", plan.bridge, "type", "bridge", "mcast_snooping", "0")
        _ip("link", "set", plan.bridge, "up")
        prefix = ipaddress.ip_network(plan.subnet).prefixlen
        for h in plan.hosts.values():
            _ip("netns", "add", h.netns)
            _ip("link", "set", "lo", "up", ns=h.netns)
            _ip("link", "add", h.link, "type", "veth", "peer", "name", h.peer)
            _ip("link", "set", h.peer, "netns", h.netns)
            _ip("link", "set", h.peer, "name", "eth0", ns=h.netns)
            _ip("addr", "add", f"{h.address}/{prefix}", "dev", "eth0", ns=h.netns)
            _ip("link", "set", h.link, "master", plan.bridge)
            if not plan.multicast:
                _ip("link", "set", "eth0", "multicast", "off", ns=h.netns)
                r = subprocess.run(["bridge", "link", "set", "dev", h.link, "mcast_flood",
                                    "off"], capture_output=True, text=True)
                if r.returncode:
                    raise NetnsError(f"bridge link set dev {h.link} mcast_flood off: "
                                     f"{' '.join(r.stderr.split())}")
            _ip("link", "set", h.link, "up")
            _ip("link", "set", "eth0", "up", ns=h.netns)
            if plan.multicast:
                _ip("route", "add", "224.0.0.0/4", "dev", "eth0", ns=h.netns)
    except BaseException:
        remove(plan.run_id, plan.bridge, [h.netns for h in plan.hosts.values()],
               [h.link for h in plan.hosts.values()])
        raise


def pids_in(netns):
    """Return the pids of the processes in namespace ``netns``."""
    r = _ip("netns", "pids", netns, check=False)
    return [int(x) for x in r.stdout.split() if x.isdigit()]


def kill_all_in(netns, signum=9):
    """Send ``signum`` to every process in ``netns``; return their pids."""
    pids = pids_in(netns)
    for pid in pids:
        try:
            os.kill(pid, signum)
        except ProcessLookupError:
            pass
    return pids


def remove(run_id, bridge, netns, links):
    """Remove a run's processes, namespaces, links and state file; return what was removed."""
    import time
    gone = []
    existing = set(list_netns())
    for ns in netns:
        if ns in existing:
            kill_all_in(ns)
    t_end = time.monotonic() + 5.0
    while time.monotonic() < t_end and any(pids_in(ns) for ns in netns if ns in existing):
        time.sleep(0.05)
    for ns in netns:
        if ns in existing and _ip("netns", "del", ns, check=False).returncode == 0:
            gone.append(ns)
    present = set(list_links())
    for link in [*links, bridge]:
        if link in present and _ip("link", "del", link, check=False).returncode == 0:
            gone.append(link)
    try:
        (RUN_DIR / f"{run_id}.json").unlink()
    except FileNotFoundError:
        pass
    return gone


def remove_plan(plan):
    """:func:`remove` of a plan's run."""
    return remove(plan.run_id, plan.bridge, [h.netns for h in plan.hosts.values()],
                  [h.link for h in plan.hosts.values()])


def stale_runs():
    """Return the state of runs whose owner is dead, and names of ours no state file knows.

    ``(states, orphans)``: ``orphans`` are namespaces and links named ``rvh<ID>...`` of a
    run with no state file (and no live state) at all.
    """
    states = _states()
    live = {s.get("run_id") for s in states if _alive(s.get("pid"))}
    dead = [s for s in states if s.get("run_id") not in live]
    known = {s.get("run_id") for s in states}
    orphans = [n for n in list_netns() + list_links()
               if n.startswith(PREFIX) and len(n) > len(PREFIX) + 6
               and n[len(PREFIX):len(PREFIX) + 6] not in known]
    return dead, orphans


def clean_stale():
    """Remove what dead runs left behind; return the names removed."""
    dead, orphans = stale_runs()
    gone = []
    for s in dead:
        gone += remove(s.get("run_id", ""), s.get("bridge", ""), s.get("netns", []),
                       s.get("links", []))
    ns = [n for n in orphans if n in set(list_netns())]
    links = [n for n in orphans if n not in ns]
    # an orphan's id: remove by name only (no state file to delete)
    gone += remove("", "", ns, links)
    return gone


def link_stats(link):
    """Return ``{rx_bytes, tx_bytes, rx_packets, tx_packets, rx_dropped, tx_dropped}``."""
    out = {}
    base = Path("/sys/class/net") / link / "statistics"
    for k in ("rx_bytes", "tx_bytes", "rx_packets", "tx_packets", "rx_dropped",
              "tx_dropped"):
        try:
            out[k] = int((base / k).read_text())
        except (OSError, ValueError):
            out[k] = 0
    return out


def set_link(plan, host, up, peer="monitor"):
    """Cut (``up=False``) or restore the path between hosts ``host`` and ``peer``, both ways.

    Blackhole routes to each other's address in both namespaces: their unicast traffic
    (DDS's data, heartbeats and acknowledgements) is discarded, every other host's still
    flows (the world's blocks: a station's sensor, not a network). Multicast, DDS's
    discovery announcements, still crosses.
    """
    a, b = plan.hosts[host], plan.hosts[peer]
    for me, other in ((a, b), (b, a)):
        _ip("route", "add" if not up else "del", "blackhole", f"{other.address}/32",
            ns=me.netns)


def set_mtu(plan, host, mtu):
    """Set the MTU of host ``host``'s path: its link's both ends, the routes to it.

    A bridge does not fragment, it drops a frame larger than the port's MTU: so every
    other host routes to this host's address with that MTU (its kernel fragments the
    datagrams), and multicast with the smallest MTU of the run.
    """
    h = plan.hosts[host]
    mtu = str(int(mtu))
    _ip("link", "set", h.link, "mtu", mtu)
    _ip("link", "set", "eth0", "mtu", mtu, ns=h.netns)
    for other in plan.hosts.values():
        if other.name == host:
            continue
        _ip("route", "replace", f"{h.address}/32", "dev", "eth0", "mtu", mtu,
            ns=other.netns)
        if plan.multicast:
            r = _ip("-j", "route", "show", "224.0.0.0/4", check=False, ns=other.netns)
            try:
                cur = int(json.loads(r.stdout or "[]")[0].get("metrics", [{}])[0]
                          .get("mtu", MAX_MTU))
            except (ValueError, IndexError, AttributeError, KeyError, TypeError):
                cur = MAX_MTU
            if int(mtu) < cur:
                _ip("route", "replace", "224.0.0.0/4", "dev", "eth0", "mtu", mtu,
                    ns=other.netns)


def netns_command(plan, host, argv):
    """Return the command that runs ``argv`` in host ``host``'s namespace."""
    return ["ip", "netns", "exec", plan.hosts[host].netns, *argv]


def is_root():
    """Return whether this process may create namespaces (effective uid 0)."""
    return os.geteuid() == 0
