"""The equivalent support is cached by a digest of exactly its inputs (memo and disk).

The reference is :func:`railvib_ros.ground.layered.equivalent_support` itself, called uncached on
the same inputs: the cache must return its value bit for bit, and any changed input must
be a miss (counted as a call of the uncached function). A coarse 11-point grid keeps
each computation cheap; it is one of the keyed inputs like the others.
"""

import math

import pytest

from railvib_ros.ground import layered as gr
from railvib_ros.ground.layered import Layer, LayeredGround
from railvib_ros.io.cache import Memo

HALF_SPACE = Layer(thickness=math.inf, cp=700.0, cs=350.0, rho=2000.0, loss_factor=0.1)
SOFT = LayeredGround([Layer(3.0, 240.0, 120.0, 1800.0, 0.1), HALF_SPACE])
STIFF = LayeredGround([Layer(3.0, 500.0, 250.0, 1800.0, 0.1), HALF_SPACE])
ARGS = dict(kb=1.89e8, cb=1.32e5, ground=SOFT, band=(10.0, 100.0), load_diameter=0.6,
            n_freqs=11)


@pytest.fixture
def counted(monkeypatch, tmp_path):
    """Empty the disk cache and memo; count the calls of the uncached function."""
    monkeypatch.setenv("RAILVIB_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(gr, "_SUPPORT_MEMO", Memo(64, "test supports"))
    calls = []
    real = gr.equivalent_support

    def spy(*a, **k):
        calls.append(a)
        return real(*a, **k)

    monkeypatch.setattr(gr, "equivalent_support", spy)
    return calls, real


def test_cached_value_equals_the_computed_one(counted, tmp_path):
    """Memo hit, then disk hit (memo cleared): the uncached value, bit for bit, computed once."""
    calls, real = counted
    want = real(**ARGS)
    assert gr.cached_equivalent_support(**ARGS) == want and len(calls) == 1
    assert gr.cached_equivalent_support(**ARGS) == want and len(calls) == 1     # memo
    gr._SUPPORT_MEMO.clear()
    assert gr.cached_equivalent_support(**ARGS) == want and len(calls) == 1     # disk
    assert len(list(tmp_path.glob("*.npz"))) == 1


@pytest.mark.parametrize("change", [
    {"kb": 1.5e8}, {"cb": 1.0e5}, {"band": (5.0, 100.0)}, {"band": (10.0, 80.0)},
    {"load_diameter": 0.5}, {"ground": STIFF}, {"n_freqs": 12}, {"reading": "disc_mean"},
    {"ground": LayeredGround([Layer(3.0, 240.0, 120.0, 1800.0, 0.12), HALF_SPACE])},
])
def test_any_changed_input_is_a_miss(counted, change):
    """Each input (ground down to one loss factor) is part of the key: a new computation."""
    calls, real = counted
    gr.cached_equivalent_support(**ARGS)
    got = gr.cached_equivalent_support(**dict(ARGS, **change))
    assert len(calls) == 2
    assert got == real(**dict(ARGS, **change))
    assert got != real(**ARGS)


def test_a_corrupt_disk_entry_is_recomputed(counted, tmp_path):
    """A truncated cache file is never trusted (the digest inside is checked): recomputed."""
    calls, real = counted
    want = gr.cached_equivalent_support(**ARGS)
    (f,) = tmp_path.glob("*.npz")
    f.write_bytes(f.read_bytes()[:20])
    gr._SUPPORT_MEMO.clear()
    assert gr.cached_equivalent_support(**ARGS) == want and len(calls) == 2


def test_invalid_input_is_refused_and_not_stored(counted, tmp_path):
    """Bad input still raises the uncached function's ValueError; nothing is cached."""
    with pytest.raises(ValueError, match="band"):
        gr.cached_equivalent_support(**dict(ARGS, band=(100.0, 10.0)))
    with pytest.raises(ValueError, match="ground"):
        gr.cached_equivalent_support(**dict(ARGS, ground="soft"))
    assert not list(tmp_path.glob("*.npz")) and not gr._SUPPORT_MEMO


def test_memo_is_bounded(counted, monkeypatch):
    """The memo keeps the most recent entries only (a long campaign of grounds stays small)."""
    monkeypatch.setattr(gr, "_SUPPORT_MEMO", Memo(2, "test supports"))
    for kb in (1.0e8, 1.1e8, 1.2e8):
        gr.cached_equivalent_support(**dict(ARGS, kb=kb))
    assert len(gr._SUPPORT_MEMO) == 2


def test_track_modes_are_shared_per_track_and_read_only():
    """The memo of the track's modes: the freshly computed model, once per distinct track."""
    import dataclasses

    import numpy as np

    from railvib_ros.track import model as tr
    from railvib_ros.track.fe import modal_model
    t1 = tr.TrackParams(n_bays=20)
    a = tr._cached_modal_model(t1, "auto")
    assert tr._cached_modal_model(tr.TrackParams(n_bays=20), "auto") is a   # equal track
    fresh = modal_model(t1)
    for f in dataclasses.fields(fresh):
        x = getattr(fresh, f.name)
        if isinstance(x, np.ndarray):
            assert np.array_equal(getattr(a, f.name), x), f.name         # same route
            assert not getattr(a, f.name).flags.writeable                # shared: frozen
    b = tr._cached_modal_model(dataclasses.replace(t1, pad_stiffness=1.0e8), "auto")
    assert b is not a and not np.array_equal(b.lam, a.lam)              # another track
