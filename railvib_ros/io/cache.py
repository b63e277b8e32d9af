"""The caching policy: on-disk entries keyed by a digest and a version, one in-process memo.

The physics never opens files: a cached computation (:class:`Computation`, e.g. the ground
mobility table :class:`railvib_ros.ground.table.MobilityTable`) hands this module the
inputs that determine its result and a function that computes it; this module decides
whether to read or to compute and write. Every kind of entry declares its algorithm
version (bumped whenever the computation changes its results), which is part of its key.
In-process results are memoised by :class:`Memo` only (a bounded LRU). The policy is in
docs/design.md ("Caching").

* Directory: ``$RAILVIB_CACHE_DIR`` if set, else ``~/.cache/railvib_ros``.
* Format: one ``<digest>.npz`` per entry, a checksummed NPZ file
  (:mod:`railvib_ros.io.npzfile`: the arrays, the digest itself and a checksum of the
  contents, both checked on load). A renamed, truncated or rewritten file (arrays scaled
  or reshaped with the digest kept, or a file of an older format without checksum) is a
  miss, warned about once per file, recomputed and replaced, never an error and never
  trusted.
* Writes are atomic, so concurrent processes computing the same entry never see a
  half-written file.
* Keyed: the checksum is an HMAC-SHA256 under ``cache.key`` in the directory (random,
  readable by this user only, :func:`mac_key`), so an entry rewritten with a consistent
  plain checksum is a miss too. Sizes are checked before anything is inflated.
"""

import functools
import hashlib
import os
import threading
import warnings
from pathlib import Path

import numpy as np

from railvib_ros.io import npzfile

ENV_VAR = "RAILVIB_CACHE_DIR"


def cache_dir():
    """Return the cache directory (not created here).

    Returns
    -------
    pathlib.Path
        ``$RAILVIB_CACHE_DIR`` if set and non-empty, else ``~/.cache/railvib_ros``.
    """
    env = os.environ.get(ENV_VAR, "")
    return Path(env) if env else Path.home() / ".cache" / "railvib_ros"


def digest(*parts):
    """SHA-256 hex digest of a sequence of strings, numbers and arrays.

    Arrays are hashed by dtype, shape and bytes (as C-contiguous float64 or complex128
    when numeric), so equal inputs give equal keys and any change of value, shape or
    order changes the key.  Other objects are hashed by ``repr``.

    Parameters
    ----------
    *parts : str, float, int, numpy.ndarray or objects with a stable ``repr``

    Returns
    -------
    str
        64 hex characters.
    """
    h = hashlib.sha256()
    for p in parts:
        if isinstance(p, np.ndarray):
            a = np.ascontiguousarray(p)
            if a.dtype.kind in "biuf":
                a = a.astype(np.float64)
            elif a.dtype.kind == "c":
                a = a.astype(np.complex128)
            h.update(f"ndarray{a.dtype.str}{a.shape}".encode())
            h.update(a.tobytes())
        else:
            h.update(f"{type(p).__name__}:{p!r}".encode())
        h.update(b"\x00")
    return h.hexdigest()


checksum = npzfile.checksum    # the entries' checksum (re-exported: the format's own)


def _resolve(directory):
    """Cache directory to use: ``directory`` if given, else :func:`cache_dir`."""
    return Path(directory) if directory is not None else cache_dir()


KEY_FILE = "cache.key"


def mac_key(directory=None):
    """Return the key of the cache's keyed checksums, or None (plain checksums).

    ``<cache dir>/cache.key``: random, readable by this user only, made on first use
    (:func:`railvib_ros.stream.integrity.load_or_create_key`). Entries are checked and
    written with an HMAC-SHA256 under it, so one rewritten by anyone who cannot read the
    key is a miss, however consistent its plain checksum. None when the file can be
    neither read nor made (a read-only cache, one shared with another user): warned
    about once, entries then carry the plain checksum.
    """
    from railvib_ros.stream import integrity
    d = _resolve(directory)
    try:
        d.mkdir(parents=True, exist_ok=True)
        return integrity.load_or_create_key(d / KEY_FILE)
    except (OSError, integrity.IntegrityError) as exc:
        warnings.warn(f"railvib_ros cache {d}: no keyed checksums ({exc}): entries are "
                      "checked against accidents only", RuntimeWarning, stacklevel=2)
        return None


def load(key, directory=None):
    """Load the arrays stored under ``key``, or None if absent or unreadable.

    Parameters
    ----------
    key : str
        Digest from :func:`digest`.
    directory : path-like, optional
        Cache directory; default :func:`cache_dir`.

    Returns
    -------
    dict of str to numpy.ndarray, or None
    """
    f = _resolve(directory) / f"{key}.npz"
    try:
        if not f.exists():
            return None
        return npzfile.load(f, key, mac_key=mac_key(directory))
    except FileNotFoundError:
        return None
    except npzfile.Unverified as exc:
        # truncated, foreign or rewritten file: a miss, recomputed
        _warn(f, str(exc))
        return None


def _warn(path, why):
    # warnings' own registry shows each message once per process
    warnings.warn(f"railvib_ros cache file {path} not used ({why}): recomputing and "
                  "replacing it", RuntimeWarning, stacklevel=3)


def save(key, arrays, directory=None):
    """Store ``arrays`` under ``key`` atomically.

    Parameters
    ----------
    key : str
    arrays : dict of str to numpy.ndarray
    directory : path-like, optional

    Returns
    -------
    pathlib.Path
        The file written.
    """
    d = _resolve(directory)
    d.mkdir(parents=True, exist_ok=True)
    return npzfile.save(d / f"{key}.npz", arrays, key, mac_key=mac_key(directory))


def load_or_compute(key, compute, directory=None, enabled=True, what=None):
    """Return the cached arrays for ``key``, computing and storing them on a miss.

    A miss that takes more than 2 s says so on stderr (``what``, default "computing a
    cache entry", :func:`railvib_ros.util.notice.slow_step`).

    Parameters
    ----------
    key : str
        Digest of every input that determines the result.
    compute : callable
        ``compute() -> dict of str to numpy.ndarray``, called on a miss.
    directory : path-like, optional
    enabled : bool
        False bypasses the cache entirely (no read, no write).
    what : str, optional
        What ``compute`` computes, for the notice of a slow miss.

    Returns
    -------
    arrays : dict of str to numpy.ndarray
    hit : bool
        True when read from disk.
    """
    if enabled:
        got = load(key, directory)
        if got is not None:
            return got, True
    from railvib_ros.util.notice import slow_step
    where = f"; cached in {_resolve(directory)} afterwards" if enabled else ""
    with slow_step(f"{what or 'computing a cache entry'}{where}"):
        arrays = compute()
    if enabled:
        try:
            save(key, arrays, directory)
        except OSError:
            # a read-only or full cache directory must not break the computation
            pass
    return arrays, False


COMPUTATIONS = {}
"""Every :class:`Computation` made, by name (the test of the policy checks them all)."""


class Computation:
    """One kind of on-disk cache entry: its name, its algorithm version and its key.

    The key of an entry is :func:`digest` of the name, the version and every input that
    determines the result (``key(*inputs)``). Version 1 is the kind as it was before
    versions were declared: its key is the digest of the name and the inputs alone, the
    key its entries already have, so existing caches stay valid.

    Rule: bump ``version`` whenever the computation changes its results (its code, a
    constant, a library routine it relies on); a changed input needs no bump, it changes
    the key by itself.

    Parameters
    ----------
    name : str
        Unique; the first part of every key.
    version : int
        >= 1.

    Examples
    --------
    >>> from railvib_ros.io.cache import Computation
    >>> squares = Computation("doctest squares", 1)
    >>> squares.key(3) == squares.key(3) != squares.key(4)
    True
    """

    def __init__(self, name, version):
        """Register the kind; refuse a second one of the same name or a bad version."""
        if not isinstance(version, int) or isinstance(version, bool) or version < 1:
            raise ValueError(f"Computation {name!r}: version = {version!r} must be an "
                             "integer >= 1")
        if name in COMPUTATIONS:
            raise ValueError(f"Computation name = {name!r} is taken: every kind of cache "
                             "entry needs its own name (its keys would collide)")
        self.name, self.version = str(name), version
        COMPUTATIONS[self.name] = self

    def __repr__(self):
        """Return name and version."""
        return f"Computation({self.name!r}, version={self.version})"

    def key(self, *inputs):
        """Return the key (64 hex characters) of the entry of ``inputs``."""
        if self.version == 1:
            return digest(self.name, *inputs)
        return digest(self.name, f"version {self.version}", *inputs)

    def load_or_compute(self, inputs, compute, directory=None, enabled=True, what=None):
        """:func:`load_or_compute` under ``key(*inputs)``; return ``(arrays, hit, key)``."""
        key = self.key(*inputs)
        arrays, hit = load_or_compute(key, compute, directory, enabled, what)
        return arrays, hit, key


class Memo:
    """The in-process memo: key → value, at most ``size`` entries, least recently used out.

    Every in-process cache of the package is one of these, with its size stated where it
    is made. ``get`` makes room before computing (the least recently used entry is dropped
    first), so at most ``size`` values are held even while one is being computed; the
    computation runs outside the lock (threads computing different keys do not wait for
    each other; two computing the same key both compute it, and the first stored is
    kept). A computation that raises stores nothing. Keys must be hashable: an unhashable
    one raises TypeError before anything is computed.

    Parameters
    ----------
    size : int
        Entries kept, >= 1.
    what : str
        What the values are (for ``repr``).

    Examples
    --------
    >>> from railvib_ros.io.cache import Memo
    >>> m = Memo(2, "squares")
    >>> [m.get(x, lambda: x * x) for x in (2, 3, 2, 4)]
    [4, 9, 4, 16]
    >>> sorted(m.keys())             # 3, the least recently used, made room for 4
    [2, 4]
    """

    def __init__(self, size, what):
        """Make an empty memo of ``size`` entries."""
        if not isinstance(size, int) or isinstance(size, bool) or size < 1:
            raise ValueError(f"Memo {what!r}: size = {size!r} must be an integer >= 1")
        self.size, self.what = size, str(what)
        self._entries = {}                   # insertion order = least recently used first
        self._lock = threading.Lock()

    def __repr__(self):
        """Return what, size and fill."""
        return f"Memo({self.what!r}, {len(self)}/{self.size} entries)"

    def __len__(self):
        """Return the number of entries held."""
        return len(self._entries)

    def __contains__(self, key):
        """Return True if ``key`` is held (does not refresh it)."""
        return key in self._entries

    def keys(self):
        """Return the keys held, least recently used first."""
        with self._lock:
            return list(self._entries)

    def clear(self):
        """Drop every entry."""
        with self._lock:
            self._entries.clear()

    def find(self, key, default=None):
        """Return the value of ``key`` (now the most recently used), or ``default``."""
        with self._lock:
            if key not in self._entries:
                return default
            value = self._entries[key] = self._entries.pop(key)   # most recently used last
            return value

    def put(self, key, value):
        """Keep ``value`` under ``key`` (unless one is kept already); return the kept one."""
        with self._lock:
            value = self._entries.setdefault(key, value)
            while len(self._entries) > self.size:
                self._entries.pop(next(iter(self._entries)))
            return value

    def get(self, key, compute):
        """Return the value of ``key``, calling ``compute()`` (and keeping it) on a miss."""
        hash(key)                            # TypeError before any work
        missing = object()
        with self._lock:
            value = self._entries.pop(key, missing)
            if value is not missing:
                self._entries[key] = value   # most recently used last
                return value
            while len(self._entries) >= self.size:
                self._entries.pop(next(iter(self._entries)))
        return self.put(key, compute())


def memoised(size):
    """Return a decorator memoising a function of hashable positional arguments (a Memo).

    The memo is the wrapper's ``memo`` attribute. Unhashable arguments raise TypeError
    (the caller may then call the function itself).
    """
    def wrap(function):
        memo = Memo(size, function.__qualname__)

        @functools.wraps(function)
        def wrapper(*args):
            return memo.get(args, lambda: function(*args))
        wrapper.memo = memo
        return wrapper
    return wrap
