"""The on-disk cache cannot lie: a rewritten entry is a miss, recomputed and replaced."""

import math
import warnings
from pathlib import Path

import numpy as np
import pytest

from railvib_ros.ground.layered import Layer, LayeredGround
from railvib_ros.ground.table import MobilityTable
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
    ref = MobilityTable.build(SOFT, f, distances=d, cache=False)      # independent: no cache
    t1 = MobilityTable.build(SOFT, f, distances=d)
    path = cache_dir / f"{t1.key}.npz"
    _rewrite(path, change)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        t2 = MobilityTable.build(SOFT, f, distances=d)
    assert not t2.from_cache
    np.testing.assert_array_equal(t2.values, ref.values)
    msgs = [str(w.message) for w in caught if "cache file" in str(w.message)]
    assert len(msgs) == 1 and "checksum" in msgs[0] and str(path) in msgs[0]
    t3 = MobilityTable.build(SOFT, f, distances=d)                    # the file was replaced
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


# ---- the caching policy (docs/design.md, "Caching") ------------------------------------

PACKAGE = Path(__file__).resolve().parents[1] / "railvib_ros"


def _sources():
    return {p: p.read_text(encoding="utf-8") for p in PACKAGE.rglob("*.py")
            if "msg" not in p.relative_to(PACKAGE).parts}


def test_every_disk_entry_is_a_versioned_computation():
    """Package code reaches the disk cache through a Computation only, each with a version.

    The modules that declare one are imported (found by their text, so a new one cannot be
    missed); every Computation of the registry has an integer version >= 1 and a unique
    name, and no module calls the module-level ``load_or_compute`` itself.
    """
    import importlib
    import re
    declaring = []
    for path, text in _sources().items():
        rel = path.relative_to(PACKAGE.parent).with_suffix("")
        if path.name == "cache.py" and path.parent.name == "io":
            continue
        assert not re.search(r"\b_?cache\.load_or_compute\(", text), rel
        if re.search(r"\bComputation\(", text):
            declaring.append(".".join(rel.parts))
    assert len(declaring) >= 3
    for name in declaring:
        importlib.import_module(name)
    kinds = {c.name: c for c in cache.COMPUTATIONS.values() if not c.name.startswith("test")}
    assert {"MobilityTable", "equivalent_support", "line kernel mobility v1",
            "hybrid sleeper mobility, exact distances v2 (two ranges)",
            "ground_propagation impulse responses"} <= set(kinds)
    for c in kinds.values():
        assert isinstance(c.version, int) and c.version >= 1, c


def test_no_other_in_process_cache_policy():
    """One memo type: no functools cache, no digest of source text anywhere in the package."""
    for path, text in _sources().items():
        for banned in ("lru_cache", "functools.cache", "inspect.getsource"):
            assert banned not in text, (path, banned)


def test_the_version_is_part_of_the_key():
    """Version 1 keys are the digest of name and inputs (the existing entries); others differ."""
    v1, v2 = cache.Computation("test kind a", 1), cache.Computation("test kind b", 2)
    assert v1.key(1.5, np.arange(3)) == cache.digest("test kind a", 1.5, np.arange(3))
    assert v2.key(1.5) != cache.digest("test kind b", 1.5)
    assert v2.key(1.5) == v2.key(1.5) != v2.key(1.25)
    with pytest.raises(ValueError, match="is taken"):
        cache.Computation("test kind a", 3)
    with pytest.raises(ValueError, match="version = 0"):
        cache.Computation("test kind c", 0)


def test_existing_keys_are_kept():
    """The keys of the entries made before versions were declared are unchanged.

    Reference: the key composed by hand as the former code composed it (digest of the tag
    string and the inputs), so a user's cached ground tables stay valid.
    """
    from railvib_ros.ground import layered
    f, d = np.array([2.0, 20.0]), np.arange(0.0, 1.01, 0.2)
    t = MobilityTable.build(SOFT, f, distances=d, cache=False)
    edge = np.array([0.25, 0.3, 0.35])        # the disc-edge nodes a ± a/6, a (a = 0.3 m)
    assert t.key == cache.digest("MobilityTable", SOFT.digest(), f, d, 0.6, edge)
    parts = (1.89e8, 1.32e5, 10.0, 100.0, 0.6, 11, "centre")
    assert layered.SUPPORT.key(layered.ALGORITHM_VERSION, SOFT.digest(), *parts) == \
        cache.digest("equivalent_support", layered.ALGORITHM_VERSION, SOFT.digest(), *parts)


def test_memo_keeps_the_most_recently_used():
    """LRU of a stated size: hits refresh, the least recently used goes, failures store nothing."""
    m = cache.Memo(2, "test")
    calls = []

    def square(x):
        calls.append(x)
        return x * x
    assert [m.get(x, lambda x=x: square(x)) for x in (2, 3, 2, 4, 2, 3)] == [4, 9, 4, 16, 4, 9]
    assert calls == [2, 3, 4, 3] and m.keys() == [2, 3] and len(m) == 2
    with pytest.raises(ZeroDivisionError):
        m.get(5, lambda: 1 / 0)
    assert 5 not in m and m.find(5, "absent") == "absent"
    assert m.put(3, "other") == 9                     # the kept value stays
    with pytest.raises(TypeError):
        m.get([1], lambda: calls.append("computed"))  # unhashable: before any work
    assert "computed" not in calls
    with pytest.raises(ValueError, match="size = 0"):
        cache.Memo(0, "test")


def test_memoised_function():
    """The decorator's memo: one call per distinct argument tuple, bounded."""
    calls = []

    @cache.memoised(1)
    def twice(x):
        calls.append(x)
        return 2 * x
    assert [twice(1), twice(1), twice(2), twice(1)] == [2, 2, 4, 2]
    assert calls == [1, 2, 1] and len(twice.memo) == 1
