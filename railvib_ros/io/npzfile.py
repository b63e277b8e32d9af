"""Checksummed NPZ files, written atomically: the one format of the cache and of campaign items.

A file holds the caller's arrays plus two text fields: the key it was written under (a
digest of its inputs, which names the file) and :func:`checksum` of the arrays (every
array's name, dtype, shape and bytes). :func:`load` checks both, so a renamed, truncated or
rewritten file (arrays scaled or reshaped with the key kept, or one written without
checksum) raises :class:`Unverified` and is never trusted. The plain checksum guards
against accidents, not against someone who rewrites it too; keyed (``mac_key``, an
HMAC-SHA256) it guards against anyone without the key (see docs/security.md). Sizes are
checked before anything is inflated (:func:`check_sizes`).

Writes are atomic (:func:`atomic_write`: a temporary file in the same directory, then
``os.replace``): a reader, or a concurrent writer of the same file, sees the old file or
the new one, never half of one, so a file's presence can mark a finished result.
"""

import contextlib
import hashlib
import os
import tempfile
import zipfile
from pathlib import Path

import numpy as np

__all__ = ["Unverified", "checksum", "atomic_write", "save", "load", "check_sizes",
           "KEY_FIELD", "SUM_FIELD", "MAX_BYTES"]

KEY_FIELD = "__digest__"
SUM_FIELD = "__checksum__"


class Unverified(ValueError):
    """A file is unreadable, or its key or checksum does not match: the reason is the text."""


def checksum(arrays, mac_key=None):
    """SHA-256 hex digest of a file's contents: names, dtypes, shapes and bytes.

    Parameters
    ----------
    arrays : dict of str to numpy.ndarray
    mac_key : bytes, optional
        If given, the digest is an HMAC-SHA256 with this key: only who holds the key can
        write a file that verifies.

    Returns
    -------
    str
        64 hex characters; any change of a value, a shape, a dtype or a name changes it.
    """
    if mac_key:
        import hmac
        h = hmac.new(mac_key, b"railvib_ros npz\x00", hashlib.sha256)
    else:
        h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.asarray(arrays[name])
        h.update(f"{name}\x00{a.dtype.str}\x00{a.shape}\x00".encode())
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


@contextlib.contextmanager
def atomic_write(path):
    """Open a temporary file beside ``path`` for binary writing; on success it becomes ``path``.

    On an exception (or KeyboardInterrupt) the temporary file is removed and ``path`` is
    left as it was. Yields the open file object.
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem[:16]}.", suffix=f"{path.suffix}.tmp",
                               dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            yield fh
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


#: the most bytes a file's arrays may take once read, unless the caller says otherwise
MAX_BYTES = 8 << 30


def check_sizes(path, max_bytes=MAX_BYTES):
    """Raise :class:`Unverified` unless the file's members are stored as :func:`save` stores them.

    Before anything is inflated: every member uncompressed (``np.savez`` stores), its
    ``.npy`` header's shape times item size within the member, the total within
    ``max_bytes``. A zip bomb (8 MB deflating to 8 GiB) or a header that declares more
    than the file holds is refused without allocating it.
    """
    total = 0
    try:
        with zipfile.ZipFile(path) as zf:
            for info in zf.infolist():
                if info.compress_type != zipfile.ZIP_STORED:
                    raise Unverified(f"member {info.filename} is compressed (this format "
                                     "stores): not written by this package")
                total += info.file_size
                if total > max_bytes:
                    raise Unverified(f"its members hold more than {max_bytes} bytes")
                with zf.open(info) as fh:
                    version = np.lib.format.read_magic(fh)
                    if version == (1, 0):
                        shape, _, dtype = np.lib.format.read_array_header_1_0(fh)
                    else:
                        shape, _, dtype = np.lib.format.read_array_header_2_0(fh)
                    if dtype.hasobject:
                        raise Unverified(f"member {info.filename} holds objects")
                    n = dtype.itemsize
                    for d in shape:
                        n *= int(d)
                    if n > info.file_size:
                        raise Unverified(f"member {info.filename} declares {n} bytes in "
                                         f"{info.file_size}")
    except (FileNotFoundError, Unverified):
        raise
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise Unverified(f"unreadable ({type(exc).__name__})") from None


def save(path, arrays, key, mac_key=None):
    """Write ``arrays`` with ``key`` and their checksum to ``path``, atomically.

    Parameters
    ----------
    path : path-like
        The file (its directory must exist).
    arrays : dict of str to array-like
        Names must not be :data:`KEY_FIELD` or :data:`SUM_FIELD`; no object arrays.
    key : str
    mac_key : bytes, optional
        Write a keyed checksum (:func:`checksum`).

    Returns
    -------
    pathlib.Path
    """
    arrays = {n: np.asarray(a) for n, a in arrays.items()}
    with atomic_write(path) as fh:
        np.savez(fh, **arrays, **{KEY_FIELD: np.array(key),
                                  SUM_FIELD: np.array(checksum(arrays, mac_key))})
    return Path(path)


def load(path, key, mac_key=None, max_bytes=MAX_BYTES):
    """Read the arrays of a file written by :func:`save` under ``key``, verified.

    Returns
    -------
    dict of str to numpy.ndarray
        The caller's arrays (without the key and checksum fields).

    ``mac_key``: the checksum must be the keyed one (:func:`checksum`); ``max_bytes``:
    the sizes are checked first (:func:`check_sizes`).

    Raises
    ------
    FileNotFoundError
        No such file.
    Unverified
        Unreadable, not stored as :func:`save` stores, larger than ``max_bytes``, written
        under another key, without checksum, or contents that do not match their checksum.
    """
    check_sizes(path, max_bytes)
    try:
        with np.load(path, allow_pickle=False) as z:
            stored_key = str(z[KEY_FIELD]) if KEY_FIELD in z.files else None
            stored_sum = str(z[SUM_FIELD]) if SUM_FIELD in z.files else None
            arrays = {n: z[n] for n in z.files if n not in (KEY_FIELD, SUM_FIELD)}
    except FileNotFoundError:
        raise
    except (OSError, KeyError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise Unverified(f"unreadable ({type(exc).__name__})") from None
    if stored_key != key:
        raise Unverified("its digest is not its name")
    if stored_sum is None:
        raise Unverified("no checksum")
    if stored_sum != checksum(arrays, mac_key):
        raise Unverified("its contents do not match their checksum")
    return arrays
