"""Recording ROS 2 messages to MCAP, laid out as a rosbag2 bag (no ROS needed here).

A recording is a directory ``<name>/`` holding ``<name>_0.mcap`` and ``metadata.yaml``, as
``ros2 bag record -s mcap`` writes it: ``ros2 bag info``/``play`` open the directory,
Foxglove and the ``mcap`` tools open the ``.mcap`` file, and ``rosbags`` (``AnyReader``)
reads either. Messages are stored as serialized CDR (``message_encoding: cdr``) with a
``ros2msg`` schema per type: the ``.msg`` text followed by the texts of every type it
uses, each after a line of 80 ``=`` and ``MSG: pkg/msg/Name`` (the rosbag2 convention).

The writer takes already-serialized messages (``rclpy.serialization.serialize_message``
or a raw subscription), so recording costs no deserialization.

Crash safety: messages go into MCAP chunks of at most ``chunk_seconds`` (1 s) of log time;
each chunk is written and flushed to the file as it closes (:meth:`Rosbag2McapWriter.tick`
also closes one older than that when no message comes). A recorder killed (SIGKILL, power
loss) leaves a file without summary and no ``metadata.yaml``; :func:`recover` rebuilds a
readable MCAP and the ``metadata.yaml`` keeping every complete chunk. ``metadata.yaml`` is
written in the layout of rosbag2 **version 9**, the one ROS 2 Jazzy's rosbag2 (0.26) writes
(``ros_distro``, ``custom_data``, ``type_description_hash``, QoS profiles as a list of
named policies): Jazzy is the distribution this package targets.
"""

import re
import sys
from pathlib import Path

__all__ = ["message_definition", "msg_search_dirs", "Rosbag2McapWriter", "recover",
           "METADATA_VERSION", "MCAP_MAGIC", "NotAnMcap"]

METADATA_VERSION = 9      # rosbag2 metadata.yaml of ROS 2 Jazzy (rosbag2 0.26)
CHUNK_SECONDS = 1.0       # s of log time per MCAP chunk at most

_BUILTIN = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
            "int32", "uint32", "int64", "uint64", "string", "wstring"}
_SEP = "=" * 80


def msg_search_dirs():
    """Return the directories searched for ``<pkg>/msg/<Name>.msg``.

    The environment's ``share``, the ``AMENT_PREFIX_PATH`` prefixes, and this source tree
    (for ``railvib_ros``).
    """
    import os
    dirs = [Path(sys.prefix) / "share"]
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if prefix:
            dirs.append(Path(prefix) / "share")
    dirs.append(_SourceTree())
    return dirs


class _SourceTree:
    """Resolves ``railvib_ros/msg/X.msg`` to the repository's ``msg/`` directory."""

    root = Path(__file__).resolve().parents[2]

    def __truediv__(self, pkg):
        return self.root if pkg == "railvib_ros" else Path("/nonexistent")


def _find_msg(pkg, name, dirs):
    for d in dirs:
        p = d / pkg / "msg" / f"{name}.msg"
        if p.is_file():
            return p.read_text(encoding="utf-8")
    raise FileNotFoundError(f"definition of {pkg}/msg/{name} not found under "
                            f"{', '.join(str(getattr(d, 'root', d)) for d in dirs)}")


def _dependencies(text, pkg):
    """Type names ``pkg/msg/Name`` used by the fields of a ``.msg`` text, in order."""
    out = []
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        ftype = line.split()[0]
        if "=" in line.split()[1] if len(line.split()) > 1 else False:
            continue                         # a constant
        base = re.sub(r"\[.*\]$", "", ftype)
        base = re.sub(r"<=\d+$", "", base)
        if base in _BUILTIN:
            continue
        if "/" in base:
            p, _, n = base.partition("/")
            n = n.split("/")[-1]
        else:
            p, n = pkg, base
        full = f"{p}/msg/{n}"
        if full not in out:
            out.append(full)
    return out


def message_definition(type_name, search_dirs=None):
    """Return the ``ros2msg`` schema text of ``pkg/msg/Name`` with all its dependencies.

    Parameters
    ----------
    type_name : str
        e.g. ``"railvib_ros/msg/OctaveBands"`` or ``"sensor_msgs/msg/PointCloud2"``.
    search_dirs : list of path-like, optional
        ``share`` directories holding ``<pkg>/msg/*.msg`` (default :func:`msg_search_dirs`).
    """
    dirs = msg_search_dirs() if search_dirs is None else [Path(d) for d in search_dirs]
    pkg, _, name = type_name.split("/")
    main = _find_msg(pkg, name, dirs)
    seen, order, todo = {type_name}, [], _dependencies(main, pkg)
    while todo:
        dep = todo.pop(0)
        if dep in seen:
            continue
        seen.add(dep)
        p, _, n = dep.split("/")
        text = _find_msg(p, n, dirs)
        order.append((dep, text))
        todo.extend(d for d in _dependencies(text, p) if d not in seen)
    parts = [main.rstrip("\n")]
    for dep, text in order:
        parts.append(f"{_SEP}\nMSG: {dep}\n{text.rstrip(chr(10))}")
    return "\n".join(parts) + "\n"


class Rosbag2McapWriter:
    """Write serialized ROS 2 messages into a rosbag2-layout MCAP recording.

    Parameters
    ----------
    directory : path-like
        The bag directory to create (must not exist yet, as with ``ros2 bag record -o``).
    search_dirs : list of path-like, optional
        Where the ``.msg`` definitions are found (see :func:`message_definition`).
    """

    def __init__(self, directory, search_dirs=None, chunk_seconds=CHUNK_SECONDS):
        """Create the directory and open ``<name>_0.mcap``."""
        from mcap.writer import Writer
        self.directory = Path(directory)
        if self.directory.exists():
            raise FileExistsError(f"recording directory {self.directory} already exists")
        self.directory.mkdir(parents=True)
        self.file_name = f"{self.directory.name}_0.mcap"
        self._fh = open(self.directory / self.file_name, "wb")
        self._writer = Writer(self._fh)
        self.chunk_ns = int(round(float(chunk_seconds) * 1e9))
        self._chunk_t0 = None        # log time of the open chunk's first message
        self._writer.start(profile="ros2", library="railvib_ros")
        self._search = search_dirs
        self._schemas = {}
        self._channels = {}          # topic → (channel id, type, qos yaml)
        self._unverified = {}        # topic → channel id of its messages that did not verify
        self._counts = {}
        self.unverified_counts = {}  # topic → messages written that did not verify
        self.integrity = ""          # the graph key's fingerprint when checked, else ""
        self._t_first = None
        self._t_last = None
        self.closed = False

    def add_topic(self, topic, type_name, offered_qos_profiles="", integrity="unchecked"):
        """Register a topic of type ``pkg/msg/Name``; return its channel id.

        ``integrity``: what the channel's metadata ``railvib_integrity`` says of its
        messages, ``"verified"`` (each checked with the graph's key) or ``"unchecked"``;
        messages that did not verify go to a second channel of the topic, ``"unverified"``
        (:meth:`write`).
        """
        if topic in self._channels:
            return self._channels[topic][0]
        cid = self._register(topic, type_name, offered_qos_profiles, integrity)
        self._channels[topic] = (cid, type_name, offered_qos_profiles)
        self._counts[topic] = 0
        return cid

    def _register(self, topic, type_name, qos, integrity):
        sid = self._schemas.get(type_name)
        if sid is None:
            text = message_definition(type_name, self._search)
            sid = self._writer.register_schema(name=type_name, encoding="ros2msg",
                                               data=text.encode())
            self._schemas[type_name] = sid
        return self._writer.register_channel(
            topic=topic, message_encoding="cdr", schema_id=sid,
            metadata={"offered_qos_profiles": qos, "railvib_integrity": integrity})

    def write(self, topic, data, log_time_ns, publish_time_ns=None, verified=None):
        """Append one serialized (CDR) message of a registered topic.

        ``verified`` False: the message did not verify with the graph's key; it goes to
        the topic's ``railvib_integrity: unverified`` channel (made on first use), kept as
        evidence, never beside the verified ones.
        A message more than ``chunk_seconds`` after the open chunk's first closes that
        chunk first (written and flushed).
        """
        cid = self._channels[topic][0]
        if verified is False:
            if topic not in self._unverified:
                _, typ, qos = self._channels[topic]
                self._unverified[topic] = self._register(topic, typ, qos, "unverified")
            cid = self._unverified[topic]
            self.unverified_counts[topic] = self.unverified_counts.get(topic, 0) + 1
        seq = self._counts[topic]
        t = int(log_time_ns)
        if self._chunk_t0 is not None and t - self._chunk_t0 >= self.chunk_ns:
            self.flush()
        if self._chunk_t0 is None:
            self._chunk_t0 = t
        self._writer.add_message(channel_id=cid, log_time=int(log_time_ns), data=bytes(data),
                                 publish_time=int(publish_time_ns or log_time_ns),
                                 sequence=seq)
        self._counts[topic] = seq + 1
        t = int(log_time_ns)
        self._t_first = t if self._t_first is None else min(self._t_first, t)
        self._t_last = t if self._t_last is None else max(self._t_last, t)

    def flush(self):
        """Close the open chunk: write it and flush the file."""
        self._writer.flush()
        self._chunk_t0 = None

    def tick(self, now_ns):
        """Close the open chunk if it began ``chunk_seconds`` or more before ``now_ns``."""
        if self._chunk_t0 is not None and int(now_ns) - self._chunk_t0 >= self.chunk_ns:
            self.flush()

    def integrity_summary(self):
        """Return ``{"key": fingerprint or "", topic: "N verified, M unverified"}`` (text)."""
        out = {"key": self.integrity}
        for topic, n in self._counts.items():
            bad = self.unverified_counts.get(topic, 0)
            out[topic] = (f"{n - bad} verified, {bad} unverified" if self.integrity
                          else f"{n} unchecked")
        return out

    @property
    def message_counts(self):
        """Messages written per topic."""
        return dict(self._counts)

    def close(self):
        """Finish the MCAP file and write ``metadata.yaml``; return the bag directory."""
        if self.closed:
            return self.directory
        summary = self.integrity_summary()
        self._writer.add_metadata("railvib_integrity", summary)
        self._writer.finish()
        self._fh.close()
        self.closed = True
        _write_metadata(self.directory, self.file_name,
                        [(topic, typ, qos, self._counts[topic])
                         for topic, (_, typ, qos) in self._channels.items()],
                        self._t_first or 0, self._t_last or 0,
                        custom_data={f"railvib_integrity.{k}": v for k, v in summary.items()})
        return self.directory

    def __enter__(self):
        """Use as a context manager: closed on exit."""
        return self

    def __exit__(self, *exc):
        """Close the recording."""
        self.close()


def _qos_v9(text):
    """Offered QoS profiles of a channel (rosbag2 YAML text, enums as integers) in v9 form."""
    import yaml
    names = {"history": {0: "system_default", 1: "keep_last", 2: "keep_all"},
             "reliability": {0: "system_default", 1: "reliable", 2: "best_effort"},
             "durability": {0: "system_default", 1: "transient_local", 2: "volatile"},
             "liveliness": {0: "system_default", 1: "automatic", 3: "manual_by_topic"}}
    try:
        profiles = yaml.safe_load(text) or []
    except yaml.YAMLError:
        return []
    out = []
    for p in profiles if isinstance(profiles, list) else []:
        q = dict(p)
        for key, table in names.items():
            if isinstance(q.get(key), int):
                q[key] = table.get(q[key], "unknown")
        out.append(q)
    return out


def _write_metadata(directory, file_name, topics, t_first, t_last, custom_data=None):
    """Write ``metadata.yaml`` (rosbag2 version 9) for ``(topic, type, qos, count)``."""
    import yaml
    t0, dur = int(t_first), max(0, int(t_last) - int(t_first))
    total = sum(n for *_, n in topics)
    meta = {"rosbag2_bagfile_information": {
        "version": METADATA_VERSION,
        "storage_identifier": "mcap",
        "duration": {"nanoseconds": dur},
        "starting_time": {"nanoseconds_since_epoch": t0},
        "message_count": total,
        "topics_with_message_count": [
            {"topic_metadata": {"name": topic, "type": typ, "serialization_format": "cdr",
                                "offered_qos_profiles": _qos_v9(qos),
                                "type_description_hash": ""},
             "message_count": n}
            for topic, typ, qos, n in topics],
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [file_name],
        "files": [{"path": file_name, "starting_time": {"nanoseconds_since_epoch": t0},
                   "duration": {"nanoseconds": dur}, "message_count": total}],
        "custom_data": dict(custom_data or {}),
        "ros_distro": "jazzy",
    }}
    text = yaml.safe_dump(meta, sort_keys=False)
    tmp = Path(directory) / "metadata.yaml.tmp"
    tmp.write_text(text, encoding="utf-8")
    tmp.replace(Path(directory) / "metadata.yaml")


#: the first bytes of every MCAP file (MCAP specification, "Magic")
MCAP_MAGIC = b"\x89MCAP0\r\n"


class NotAnMcap(ValueError):
    """A file given as MCAP does not begin with :data:`MCAP_MAGIC`."""


def recover(directory):
    """Rebuild the MCAP file and ``metadata.yaml`` of a bag whose recorder was killed.

    Reads ``<name>_0.mcap`` record by record up to the first incomplete one (a chunk cut
    by the kill), writes every message of the complete chunks, with their schemas and
    channels, into a new, finished MCAP (the original is kept as ``<file>.orig``) and
    writes ``metadata.yaml``. Returns ``{topic: messages kept}``.

    Raises FileNotFoundError if the directory holds no ``.mcap`` file, and
    :class:`NotAnMcap` (changing nothing) if that file does not begin as an MCAP file.
    """
    from mcap.records import Channel, Message, Schema
    from mcap.stream_reader import StreamReader
    from mcap.writer import Writer
    directory = Path(directory)
    files = sorted(directory.glob("*.mcap"))
    if not files:
        raise FileNotFoundError(f"no .mcap file in {directory}")
    src = files[0]
    orig = src.with_name(src.name + ".orig")
    with open(orig if orig.exists() else src, "rb") as fh:
        head = fh.read(len(MCAP_MAGIC))
    if head != MCAP_MAGIC:
        # nothing is renamed or written: the file is left as it is
        raise NotAnMcap(f"{orig if orig.exists() else src} is not an MCAP file (it does not "
                        "begin with the MCAP magic bytes): nothing recovered, nothing changed")
    if not orig.exists():
        src.replace(orig)
    schemas, channels, messages = {}, {}, []
    with open(orig, "rb") as fh:
        try:
            for rec in StreamReader(fh, skip_magic=False).records:
                if isinstance(rec, Schema):
                    schemas[rec.id] = rec
                elif isinstance(rec, Channel):
                    channels[rec.id] = rec
                elif isinstance(rec, Message):
                    messages.append(rec)
        except Exception:  # noqa: BLE001 - the end of what the killed recorder wrote
            pass
    counts = {c.topic: 0 for c in channels.values()}
    t_first = t_last = None
    with open(src, "wb") as out:
        w = Writer(out)
        w.start(profile="ros2", library="railvib_ros (recovered)")
        sid = {k: w.register_schema(name=s.name, encoding=s.encoding, data=s.data)
               for k, s in schemas.items()}
        cid = {k: w.register_channel(topic=c.topic, message_encoding=c.message_encoding,
                                     schema_id=sid.get(c.schema_id, 0), metadata=c.metadata)
               for k, c in channels.items()}
        for m in messages:
            if m.channel_id not in cid:
                continue
            w.add_message(channel_id=cid[m.channel_id], log_time=m.log_time, data=m.data,
                          publish_time=m.publish_time, sequence=m.sequence)
            counts[channels[m.channel_id].topic] += 1
            t_first = m.log_time if t_first is None else min(t_first, m.log_time)
            t_last = m.log_time if t_last is None else max(t_last, m.log_time)
        w.finish()
    topics = [(c.topic, schemas[c.schema_id].name if c.schema_id in schemas else "",
               c.metadata.get("offered_qos_profiles", ""), counts[c.topic])
              for c in channels.values()]
    _write_metadata(directory, src.name, topics, t_first or 0, t_last or 0)
    return counts
