"""MobilityTable: interpolation against direct evaluation, and the on-disk cache."""

import dataclasses
import math

import numpy as np
import pytest

from railvib_ros.ground.layered import Layer, LayeredGround
from railvib_ros.ground.table import MobilityTable
from railvib_ros.io import cache

HALF_SPACE = Layer(thickness=math.inf, cp=700.0, cs=350.0, rho=2000.0, loss_factor=0.1)
SOFT = LayeredGround([Layer(3.0, 240.0, 120.0, 1800.0, 0.1), HALF_SPACE])
FREQS = np.arange(0.5, 150.01, 0.5)               # 0.5 Hz grid (paper-like)


@pytest.fixture(scope="module")
def table(tmp_path_factory):
    """Build the soft-ground table on the default 0.2 m grid, bypassing the user cache."""
    return MobilityTable.build(SOFT, FREQS, distances=np.arange(0.0, 100.01, 0.2), cache=False)


def _errors(y, ref):
    """Level (dB) and phase (deg) differences where |ref| is within 40 dB of r = 0."""
    y0 = np.abs(ref[:, :1])
    live = np.abs(ref) >= 1e-2 * y0
    d_db = np.abs(20.0 * np.log10(np.abs(y) / np.abs(ref)))
    d_deg = np.degrees(np.abs(np.angle(y / ref)))
    return np.where(live, d_db, 0.0).max(axis=1), np.where(live, d_deg, 0.0).max(axis=1)


# Tolerances.  Measured on the 0.2 m grid: ≤ 0.11 dB and ≤ 0.4° up to 100 Hz, 0.23 dB and
# 1.6° at 150 Hz, 0.6 dB / 2° at 175 Hz, 4 dB / 20° at 250 Hz, where the 0.45 m Rayleigh
# wavelength of the soft layer is sampled at 2.2 points: the 0.2 dB / 2° holds on
# this grid up to 125 Hz; above, a 0.1 m grid is needed (test below).  "Within 40 dB of the
# driving point" excludes interference notches and the attenuated far field, where a level
# error is not a physical error (the same points are converged only in absolute terms,
# see test_wavenumber_integration_converged).
def test_interpolation_in_distance_matches_direct_evaluation(table):
    """Off-grid radii (midpoints: worst case) against LayeredGround.mobility."""
    r = np.arange(0.1, 100.0, 0.2)
    f_idx = np.searchsorted(FREQS, [1.0, 5.0, 10.0, 17.5, 30.0, 50.0, 75.0, 100.0, 125.0])
    d_db, d_deg = _errors(table.mobility(r)[f_idx], SOFT.mobility(FREQS[f_idx], r))
    assert d_db.max() < 0.2
    assert d_deg.max() < 2.0


def test_interpolation_in_frequency_and_distance_matches_direct_evaluation(table):
    """Off-grid frequencies (quarter-Hz) and radii together, same rule in frequency."""
    r = np.arange(0.1, 100.0, 0.2)
    f2 = np.array([1.25, 5.25, 10.25, 17.75, 30.25, 50.25, 75.25, 100.25, 124.75])
    d_db, d_deg = _errors(table.mobility(r, freqs=f2), SOFT.mobility(f2, r))
    assert d_db.max() < 0.2
    assert d_deg.max() < 2.0


def test_grid_nodes_are_reproduced_exactly(table):
    """Interpolation passes through the table values."""
    y = table.mobility(table.distances[::50])
    np.testing.assert_allclose(y, table.values[:, ::50], rtol=1e-9)


def test_high_frequencies_need_the_finer_distance_grid():
    """150–200 Hz on a 0.1 m grid: ≤ 0.3 dB and ≤ 1° (measured 0.28 dB, 1.0° at 200 Hz)."""
    f = np.array([150.0, 175.0, 200.0])
    t = MobilityTable.build(SOFT, f, distances=np.arange(0.0, 40.01, 0.1), cache=False)
    r = np.arange(0.05, 40.0, 0.1)
    d_db, d_deg = _errors(t.mobility(r), SOFT.mobility(f, r))
    assert d_db.max() < 0.3
    assert d_deg.max() < 1.2


def test_phase_unwrapping_survives_three_radians_per_step():
    """At 250 Hz the phase turns by ~3 rad per 0.2 m (Rayleigh wavelength ~0.45 m).

    The table's unwrapped phase must equal the phase unwrapped on a 20x finer grid, where
    plain np.unwrap is safe (< 0.3 rad per step); one wrong 2π branch would show as 6.3 rad.
    """
    t = MobilityTable.build(SOFT, [250.0], distances=np.arange(0.0, 10.01, 0.2), cache=False)
    r_fine = np.arange(0.0, 10.0001, 0.01)
    ref = np.unwrap(np.angle(SOFT.mobility([250.0], r_fine)[0]))
    steps = np.abs(np.diff(t.phase["z"][0]))
    assert steps.max() > 2.5                       # the hard case really is exercised
    np.testing.assert_allclose(t.phase["z"][0], np.interp(t.nodes, r_fine, ref), atol=0.05)


@pytest.fixture
def cache_dir(tmp_path, monkeypatch):
    """Point RAILVIB_CACHE_DIR at a private directory."""
    monkeypatch.setenv(cache.ENV_VAR, str(tmp_path))
    return tmp_path


def test_table_is_read_back_from_the_cache(cache_dir):
    """Second construction is a cache hit with identical values; no temporary file left."""
    f, d = np.array([2.0, 20.0]), np.arange(0.0, 5.01, 0.2)
    t1 = MobilityTable.build(SOFT, f, distances=d)
    t2 = MobilityTable.build(SOFT, f, distances=d)
    assert not t1.from_cache and t2.from_cache
    np.testing.assert_array_equal(t1.values, t2.values)
    # one entry (beside it the cache's checksum key, cache.key)
    assert sorted(p.name for p in cache_dir.iterdir() if p.name != "cache.key") == [
        f"{t1.key}.npz"]


def test_cache_key_changes_with_every_input(cache_dir):
    """Ground, quadrature, freqs, distances and load diameter all enter the digest."""
    f, d = np.array([2.0, 20.0]), np.arange(0.0, 1.01, 0.2)
    base = MobilityTable.build(SOFT, f, distances=d, cache=False).key
    stiffer = LayeredGround([dataclasses.replace(SOFT.layers[0], cs=121.0), HALF_SPACE])
    finer = LayeredGround(SOFT.layers, SOFT.quadrature.refined())
    keys = {base,
            MobilityTable.build(stiffer, f, distances=d, cache=False).key,
            MobilityTable.build(finer, f, distances=d, cache=False).key,
            MobilityTable.build(SOFT, f + 0.5, distances=d, cache=False).key,
            MobilityTable.build(SOFT, f, distances=d[:-1], cache=False).key,
            MobilityTable.build(SOFT, f, distances=d, load_diameter=0.5, cache=False).key}
    assert len(keys) == 6
    assert SOFT.digest() != stiffer.digest() != finer.digest()


def test_corrupt_cache_file_is_recomputed(cache_dir):
    """A truncated file is a miss, never trusted."""
    f, d = np.array([2.0]), np.arange(0.0, 1.01, 0.2)
    t = MobilityTable.build(SOFT, f, distances=d)
    (cache_dir / f"{t.key}.npz").write_bytes(b"not a zip file")
    t2 = MobilityTable.build(SOFT, f, distances=d)
    assert not t2.from_cache
    np.testing.assert_array_equal(t.values, t2.values)


def test_cache_directory_default_and_override(monkeypatch, tmp_path):
    """RAILVIB_CACHE_DIR wins; otherwise ~/.cache/railvib_ros."""
    monkeypatch.setenv(cache.ENV_VAR, str(tmp_path / "x"))
    assert cache.cache_dir() == tmp_path / "x"
    monkeypatch.delenv(cache.ENV_VAR)
    monkeypatch.setenv("HOME", str(tmp_path))
    assert cache.cache_dir() == tmp_path / ".cache" / "railvib_ros"


def test_table_values_are_read_only(table):
    """Table values are shared with the cache: they must not be modified in place."""
    with pytest.raises(ValueError):
        table.values[0, 0] = 0.0
