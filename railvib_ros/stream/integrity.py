"""Graph integrity: a key per launch and an HMAC-SHA256 over every message (ROS-free).

``railvib_launch`` makes a random 256-bit key (:func:`create_key_file`) in a file only the
user can read and hands its path to the nodes it starts in the environment variable
:data:`KEY_ENV`. Each node loads it (:func:`key_from_env`) and tags every message it
publishes on a topic of the graph with :func:`mac` over the topic, the message type and the
message's :func:`canonical` bytes (every field but the tag); every consumer, the launcher and
the recorder check the tag with :func:`verify`. A node started without the variable has no
key: it neither tags nor checks, as before, and says so at start-up. The rclpy side
(which messages carry a tag, and how) is :class:`railvib_ros.nodes._ros.GraphIntegrity`;
the design and what it does not cover are in docs/security.md.
"""

import hashlib
import hmac
import os
import secrets
import stat
from pathlib import Path

__all__ = ["KEY_ENV", "KEY_BYTES", "IntegrityError", "create_key_file", "load_key",
           "load_or_create_key", "key_from_env", "canonical", "mac", "verify", "fingerprint"]

#: environment variable holding the path of the graph's key file
KEY_ENV = "RAILVIB_GRAPH_KEY"
#: bytes of a key (HMAC-SHA256: the hash's block-size-independent strength, 256 bit)
KEY_BYTES = 32
_DOMAIN = b"railvib_ros graph mac v1\x00"


class IntegrityError(ValueError):
    """A key file that cannot be used (missing, readable by others, malformed)."""


def create_key_file(directory):
    """Write a new random key into ``directory/graph.key`` (mode 0600); return its path.

    ``directory`` should be private to the user (e.g. a fresh ``tempfile.mkdtemp``, 0700).
    The file is created exclusively: an existing one is an error, not overwritten.
    """
    path = Path(directory) / "graph.key"
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w", encoding="ascii") as fh:
        fh.write(secrets.token_hex(KEY_BYTES) + "\n")
    return path


def load_or_create_key(path):
    """Return the key in file ``path``, creating it (random, mode 0600) if absent.

    Created atomically (a hard link of a finished temporary file), so concurrent callers
    all read the same key. Raises :class:`IntegrityError` for a file that cannot be used
    and OSError if it can be neither read nor created.
    """
    path = Path(path)
    if not path.exists():
        import tempfile
        tmp = Path(tempfile.mkdtemp(prefix=".key.", dir=path.parent))
        try:
            made = create_key_file(tmp)
            try:
                os.link(made, path)
            except FileExistsError:
                pass
        finally:
            for f in tmp.iterdir():
                f.unlink()
            tmp.rmdir()
    return load_key(path)


def load_key(path):
    """Return the key in file ``path``.

    Raises :class:`IntegrityError` (one line naming the file) if it is not a regular file
    of this user, is readable or writable by group or others, or does not hold
    ``2 * KEY_BYTES`` hexadecimal digits.
    """
    path = Path(path)
    try:
        st = path.stat()
    except OSError as exc:
        raise IntegrityError(f"key file {path}: cannot read the key file "
                             f"({exc.strerror})") from None
    if not stat.S_ISREG(st.st_mode):
        raise IntegrityError(f"key file {path}: not a regular file")
    if st.st_uid != os.getuid():
        raise IntegrityError(f"key file {path}: owned by uid {st.st_uid}, not by this "
                             f"user ({os.getuid()})")
    if st.st_mode & 0o077:
        raise IntegrityError(f"key file {path}: mode {stat.S_IMODE(st.st_mode):04o}, "
                             "must be readable by its owner only (chmod 600)")
    if st.st_size > 4 * KEY_BYTES:
        raise IntegrityError(f"key file {path}: {st.st_size} bytes, a key file holds "
                             f"{2 * KEY_BYTES} hexadecimal digits")
    text = path.read_text(encoding="ascii", errors="replace").strip()
    try:
        key = bytes.fromhex(text)
    except ValueError:
        key = b""
    if len(key) != KEY_BYTES:
        raise IntegrityError(f"key file {path}: must hold {2 * KEY_BYTES} hexadecimal "
                             "digits (a key made by railvib_launch)")
    return key


def key_from_env(environ=None):
    """Return the key named by :data:`KEY_ENV` in ``environ`` (default os.environ), or None.

    None when the variable is unset or empty (a node started alone); a bad file raises
    :class:`IntegrityError`.
    """
    environ = os.environ if environ is None else environ
    path = environ.get(KEY_ENV, "")
    return load_key(path) if path else None


def canonical(msg, skip=("mac",)):
    """Return the canonical bytes of a ROS message: every field, in declaration order.

    Not the CDR serialization: the middleware leaves its alignment padding uninitialized,
    so the same message can serialize to different bytes. Here each value is encoded with
    a type letter and its length: numbers as IEEE 754 doubles or decimal integers, strings
    as UTF-8, arrays (``array.array``, numpy) as their type, length and raw bytes, nested
    messages and sequences recursively. Fields named in ``skip`` (the tag) are left out at
    the top level.
    """
    out = bytearray()
    _encode(msg, out, skip)
    return bytes(out)


def _encode(v, out, skip=()):
    import array
    import struct
    fields = getattr(v, "get_fields_and_field_types", None)
    if fields is not None:
        names = [n for n in fields() if n not in skip]
        out += b"M%d:" % len(names)
        for n in names:
            out += n.encode() + b"="
            _encode(getattr(v, n), out)
    elif isinstance(v, bool):
        out += b"T" if v else b"F"
    elif isinstance(v, int):
        out += b"I%d;" % v
    elif isinstance(v, float):
        out += b"D" + struct.pack("<d", v)
    elif isinstance(v, str):
        b = v.encode("utf-8", "surrogatepass")
        out += b"S%d:" % len(b) + b
    elif isinstance(v, (bytes, bytearray)):
        out += b"B%d:" % len(v) + bytes(v)
    elif isinstance(v, array.array):
        out += b"A" + v.typecode.encode() + b"%d:" % len(v) + v.tobytes()
    elif hasattr(v, "dtype") and hasattr(v, "tobytes"):          # numpy array
        out += b"N" + v.dtype.str.encode() + b"%d:" % v.size + v.tobytes()
    elif isinstance(v, (list, tuple)):
        out += b"L%d:" % len(v)
        for x in v:
            _encode(x, out)
    else:
        raise TypeError(f"cannot encode a {type(v).__name__} for the graph's MAC")


def mac(key, topic, type_name, payload):
    """Return the hex HMAC-SHA256 of one message.

    Parameters
    ----------
    key : bytes
        The graph's key.
    topic : str
        Fully qualified topic name (``/site_a/pass_by``): a message moved to another topic
        or installation does not verify.
    type_name : str
        ``pkg/msg/Name`` of the message.
    payload : bytes
        The message's :func:`canonical` bytes (without its tag).
    """
    h = hmac.new(key, _DOMAIN, hashlib.sha256)
    h.update(topic.encode() + b"\x00" + type_name.encode() + b"\x00")
    h.update(payload)
    return h.hexdigest()


def verify(key, topic, type_name, payload, tag):
    """Return True if ``tag`` is the :func:`mac` of the message (constant-time compare)."""
    if not isinstance(tag, str) or len(tag) != 2 * hashlib.sha256().digest_size:
        return False
    return hmac.compare_digest(mac(key, topic, type_name, payload), tag)


def fingerprint(key):
    """Return a short public fingerprint of ``key`` (8 hex digits), for logs."""
    return hashlib.sha256(b"railvib fingerprint\x00" + key).hexdigest()[:8]
