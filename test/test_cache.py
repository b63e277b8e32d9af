"""The on-disk cache cannot lie: a rewritten entry is a miss, recomputed and replaced."""

import math
import warnings

import numpy as np
import pytest

from railvib_ros.ground.layered import Layer, LayeredGround, MobilityTable
from railvib_ros.io import cache

# the soft ground of test_ground_table (paper, Table 1): 3 m over a half-space
SOFT = LayeredGround([Layer(3.0, 240.0, 120.0, 1800.0, 0.1),
                      Layer(math.inf, 700.0, 350.0, 2000.0, 0.1)])


@pytest.fixture
def cache_dir(tmp_path, monkeypatch):
    """Point RAILVIB_CACHE_DIR at a private directory."""
    monkeypatch.setenv(cache.ENV_VAR, str(tmp_path))
    return tmp_path


def _rewrite(path, change):
    """Rewrite a cache file with ``change(arrays)``, keeping its digest and checksum fields."""
    with np.load(path, allow_pickle=False) as z:
        fields = {n: z[n] for n in z.files}
    data = {n: a for n, a in fields.items() if not n.startswith("__")}
    data = change(data)
    meta = {n: a for n, a in fields.items() if n.startswith("__")}
    with open(path, "wb") as fh:
        np.savez(fh, **data, **meta)


@pytest.mark.parametrize("what, change", [
    # arrays x 2 with the digest kept: observed +6.02 dB everywhere, offline and live
    ("scaled", lambda d: {n: a * 2 if a.dtype.kind in "fc" else a for n, a in d.items()}),
    # another shape with the digest kept: observed a numpy error naming no cache
    ("reshaped", lambda d: {n: (a[..., :-1] if a.ndim else a) for n, a in d.items()}),
])
def test_rewritten_cache_entry_is_a_miss_recomputed_and_replaced(cache_dir, what, change):
    """The second table equals a computation without cache; one warning; file replaced."""
    f, d = np.array([2.0, 20.0]), np.arange(0.0, 2.01, 0.2)
    ref = MobilityTable(SOFT, f, distances=d, cache=False)      # independent: no cache
    t1 = MobilityTable(SOFT, f, distances=d)
    path = cache_dir / f"{t1.key}.npz"
    _rewrite(path, change)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        t2 = MobilityTable(SOFT, f, distances=d)
    assert not t2.from_cache
    np.testing.assert_array_equal(t2.values, ref.values)
    msgs = [str(w.message) for w in caught if "cache file" in str(w.message)]
    assert len(msgs) == 1 and "checksum" in msgs[0] and str(path) in msgs[0]
    t3 = MobilityTable(SOFT, f, distances=d)                    # the file was replaced
    assert t3.from_cache
    np.testing.assert_array_equal(t3.values, ref.values)


def test_checksum_covers_values_shapes_dtypes_and_names():
    """Any change of a value, a shape, a dtype or a name changes the checksum."""
    a = {"x": np.arange(6.0).reshape(2, 3), "y": np.array(1.5)}
    base = cache.checksum(a)
    assert cache.checksum({"x": a["x"].copy(), "y": np.array(1.5)}) == base
    variants = [{"x": a["x"] * 2, "y": a["y"]}, {"x": a["x"].reshape(3, 2), "y": a["y"]},
                {"x": a["x"].astype(np.float32), "y": a["y"]}, {"z": a["x"], "y": a["y"]},
                {"x": a["x"], "y": np.array([1.5])}]
    assert len({cache.checksum(v) for v in variants} | {base}) == len(variants) + 1


def test_entry_without_checksum_is_a_miss(cache_dir):
    """A file of the former format (digest only) is recomputed, never trusted."""
    key = cache.digest("test entry")
    with open(cache_dir / f"{key}.npz", "wb") as fh:
        np.savez(fh, v=np.ones(3), __digest__=np.array(key))
    with pytest.warns(RuntimeWarning, match="no checksum"):
        assert cache.load(key) is None
    got, hit = cache.load_or_compute(key, lambda: {"v": np.zeros(3)})
    assert not hit
    assert cache.load(key)["v"].tolist() == [0.0, 0.0, 0.0]


def test_the_test_run_leaves_the_users_cache_alone():
    # test/conftest.py points the cache of the whole run (and of the node processes it
    # spawns, through the environment) at a temporary directory, never ~/.cache/railvib_ros
    import os
    import tempfile
    from pathlib import Path
    here = cache.cache_dir().resolve()
    assert here != (Path.home() / ".cache" / "railvib_ros").resolve()
    keep = os.environ.get("RAILVIB_TEST_CACHE_DIR", "").strip()
    if keep:
        assert here == Path(keep).resolve()
    else:
        assert Path(tempfile.gettempdir()).resolve() in here.parents
        assert here.name.startswith("railvib_test_cache_")
