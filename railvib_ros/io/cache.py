"""On-disk cache of precomputed arrays (ground mobility tables), keyed by a digest.

The physics never opens files: :class:`railvib_ros.ground.layered.MobilityTable` hands this
module a digest of everything that determines the table and a function that computes
it; this module decides whether to read or to compute and write.

* Directory: ``$RAILVIB_CACHE_DIR`` if set, else ``~/.cache/railvib_ros``.
* Format: one ``<digest>.npz`` per table, a checksummed NPZ file
  (:mod:`railvib_ros.io.npzfile`: the arrays, the digest itself and a checksum of the
  contents, both checked on load). A renamed, truncated or rewritten file (arrays scaled
  or reshaped with the digest kept, or a file of an older format without checksum) is a
  miss, warned about once per file, recomputed and replaced, never an error and never
  trusted.
* Writes are atomic, so concurrent processes computing the same table never see a
  half-written file.
* Keyed: the checksum is an HMAC-SHA256 under ``cache.key`` in the directory (random,
  readable by this user only, :func:`mac_key`), so an entry rewritten with a consistent
  plain checksum is a miss too. Sizes are checked before anything is inflated.
"""

import hashlib
import os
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
