"""Three-component receivers through the hybrid chain (coupling, prediction.predict, io.results).

References: the direction cosines of the load-to-receiver vector (hand geometry), the mirror
symmetry of the track about its centre line (y → -y: v_x, v_z even, v_y odd, so v_y = 0 on
the centre line), and the vertical-only run of the same scenario, which the three-component
run must reproduce (same ground solve: the vertical is computed identically).
"""

import csv
import math

import numpy as np
import pytest

from railvib_ros.chain import coupling as cp
from railvib_ros.chain.prediction import predict

RECEIVERS = {"receivers.names": ["geophone_00m", "geophone_08m", "geophone_m08m"],
             "receivers.x": [0.0, 0.0, 0.0], "receivers.y": [0.0, 8.0, -8.0],
             "receivers.z": [0.0, 0.0, 0.0]}


def test_horizontal_sleeper_mobility_is_radial_times_direction_cosines():
    """One load point at the origin: Y_x = Y_r cos θ, Y_y = Y_r sin θ (θ: +x to receiver)."""
    theta = np.radians([0.0, 30.0, 90.0, 200.0])
    r = 5.0
    rxy = np.column_stack([r * np.cos(theta), r * np.sin(theta)])

    def radial(radii):                                 # any radial mobility, (n_f, n_u)
        return np.outer([1.0 + 2.0j, -0.5j], np.exp(-radii))
    yr = radial(np.array([r]))[:, 0]
    yx = cp.direct_sleeper_mobility(radial, [0.0], [0.0], rxy, 2, component="x")[:, :, 0]
    yy = cp.direct_sleeper_mobility(radial, [0.0], [0.0], rxy, 2, component="y")[:, :, 0]
    np.testing.assert_allclose(yx, yr[:, None] * np.cos(theta)[None, :], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(yy, yr[:, None] * np.sin(theta)[None, :], rtol=1e-12, atol=1e-15)
    # two load points at y = ±0.9 and a receiver on x = 0 ahead along +x: the y parts cancel
    y2 = cp.direct_sleeper_mobility(radial, [-10.0], [-0.9, 0.9], [[0.0, 0.0]], 2,
                                    component="y")
    assert np.max(np.abs(y2)) < 1e-15 * np.max(np.abs(yr))


def test_receiver_below_the_surface_and_unknown_component_are_rejected():
    def radial(radii):
        return np.ones((1, np.size(radii)), dtype=complex)
    with pytest.raises(ValueError, match=r"receivers_xy\[1\] z = -2.0 m.*surface \(z = 0\)"):
        cp.direct_sleeper_mobility(radial, [0.0], [0.0], [[1.0, 0.0, 0.0], [2.0, 0.0, -2.0]],
                                   1, component="x")
    with pytest.raises(ValueError, match=r"component = 'r' must be one of \('x', 'y', 'z'\)"):
        cp.direct_sleeper_mobility(radial, [0.0], [0.0], [[1.0, 0.0]], 1, component="r")


def test_receivers_components_config_is_validated():
    from railvib_ros.config import ConfigError
    from railvib_ros.chain.hybrid import load
    assert load(None).receivers.components == ("z",)
    assert load(None, {"receivers.components": ["x", "y", "z"]}).receivers.components == (
        "x", "y", "z")
    for bad in (["z", "x"], ["x", "y"], ["z", "q"], []):
        with pytest.raises(ConfigError, match="receivers.components"):
            load(None, {"receivers.components": bad})


@pytest.fixture(scope="module")
def preds():
    """Predict the same three receivers, vertical only and three-component (total)."""
    z = predict(None, dict(RECEIVERS), excitations=["total"])
    xyz = predict(None, dict(RECEIVERS, **{"receivers.components": ["x", "y", "z"]}),
                  excitations=["total"])
    return z, xyz


def test_three_component_run_keeps_the_vertical_results(preds):
    z, xyz = preds
    assert z.components == ("z",) and xyz.components == ("x", "y", "z")
    # the vertical comes from the same stiffness solve and the same sums: identical up to
    # the summation order of the band sums over the wider receiver axis (rounding)
    np.testing.assert_allclose(xyz.bands["total"].levels, z.bands["total"].levels,
                               rtol=0.0, atol=1e-9)
    np.testing.assert_allclose(xyz.velocity["total"], z.velocity["total"], rtol=1e-12,
                               atol=1e-12 * np.abs(z.velocity["total"]).max())
    v3 = xyz.velocity3["total"]
    assert v3.shape == z.velocity["total"].shape + (3,)
    np.testing.assert_array_equal(v3[..., 2], xyz.velocity["total"])
    assert np.array_equal(xyz.component_bands["z"]["total"].levels, xyz.bands["total"].levels)


def test_centre_line_receiver_has_no_lateral_motion_and_mirror_symmetry(preds):
    _, xyz = preds
    v = xyz.velocity3["total"]                          # (n_t, 3 receivers, x y z)
    scale = np.abs(v).max()
    # centre line at mid-section: v_y = 0 by symmetry, to rounding
    assert np.abs(v[:, 0, 1]).max() < 1e-12 * scale
    assert np.abs(v[:, 0, 0]).max() > 1e-3 * scale      # while v_x is not
    # y → -y: v_x and v_z even, v_y odd (to rounding)
    np.testing.assert_allclose(v[:, 2, 0], v[:, 1, 0], rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(v[:, 2, 1], -v[:, 1, 1], rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(v[:, 2, 2], v[:, 1, 2], rtol=0, atol=1e-12 * scale)
    # the horizontal field off the track is of the order of the vertical one (Rayleigh
    # ellipticity ~0.64 for a half-space; layered and near field: within a factor 10)
    rms = np.sqrt(np.mean(v ** 2, axis=0))
    assert 0.1 < math.hypot(rms[1, 0], rms[1, 1]) / rms[1, 2] < 10.0


def test_metrics_and_files_per_component(preds, tmp_path):
    from railvib_ros.io import results
    _, xyz = preds
    m = {c: xyz.metrics("total", c) for c in xyz.components}
    v = xyz.velocity3["total"]
    for i, c in enumerate(xyz.components):
        np.testing.assert_allclose(m[c].peak_particle_velocity, np.abs(v[..., i]).max(axis=0))
    with pytest.raises(ValueError, match="component = 'r'"):
        xyz.metrics("total", "r")
    results.write_bands_csv(xyz, tmp_path / "bands.csv")
    results.write_velocity_npz(xyz, tmp_path / "velocity.npz")
    with open(tmp_path / "bands.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    n_b = xyz.bands["total"].levels.shape[0]
    assert len(rows) == 3 * 3 * n_b
    assert [r["component"] for r in rows[::3 * n_b]] == ["x", "y", "z"]
    for c in "xyz":
        lv = [float(r["level_db"]) for r in rows if r["component"] == c
              and r["receiver"] == "geophone_08m"]
        j = xyz.components.index(c)
        np.testing.assert_allclose(lv, xyz.component_bands[c]["total"].levels[:, 1],
                                   atol=5e-4)           # written with 3 decimals
        assert j == "xyz".index(c)
    npz = np.load(tmp_path / "velocity.npz")
    assert list(npz["components"]) == ["x", "y", "z"]
    np.testing.assert_array_equal(npz["velocity3_total"], v)
    np.testing.assert_array_equal(npz["velocity_total"], xyz.velocity["total"])


def test_assessment_csv_per_component_and_max_of_a_prediction(preds, tmp_path):
    # railvib_predict's files: with components x, y, z, assessment.csv has rows per
    # component (each the single-channel evaluate of that component's velocity) and a max
    # row; the vertical-only run's rows equal the z rows of the three-component run
    from railvib_ros.analysis import assessment
    from railvib_ros.io import results
    z, xyz = preds
    out_z = results.write_prediction(z, tmp_path / "z", plots=False)
    out = results.write_prediction(xyz, tmp_path / "xyz", plots=False)
    with open(out["assessment"], newline="") as f:
        rows = list(csv.DictReader(f))
    with open(out_z["assessment"], newline="") as f:
        rows_z = list(csv.DictReader(f))
    names = list(xyz.scenario.receivers.names)
    assert [r["component"] for r in rows_z] == ["z"] * len(names)
    assert [r["component"] for r in rows] == [c for c in ("x", "y", "z", "max")
                                              for _ in names]
    by = {(r["component"], r["receiver"]): r for r in rows}
    spec = xyz.scenario.assessment
    v3 = xyz.velocity3["total"]
    single = {c: assessment.evaluate(v3[..., i], xyz.fs, spec) for i, c in enumerate("xyz")}
    for j, name in enumerate(names):
        for c in "xyz":
            assert float(by[c, name]["kb_fmax"]) == pytest.approx(
                single[c].assessment.kb_fmax[j], rel=1e-3)          # written with 4 digits
        ppv = {c: single[c].assessment.ppv[j] for c in "xyz"}
        top = max(ppv, key=ppv.get)
        mx = by["max", name]
        assert mx["ppv_component"] == top
        assert float(mx["ppv_mm_s"]) == pytest.approx(ppv[top] * 1e3, rel=1e-3)
        assert mx["f_dom_zero_crossing_hz"] == by[top, name]["f_dom_zero_crossing_hz"]
        assert float(mx["kb_fmax"]) == pytest.approx(
            max(single[c].assessment.kb_fmax[j] for c in "xyz"), rel=1e-3)
        # vertical-only output unchanged in meaning: same numbers as the z rows (the
        # vertical velocities agree to 1e-12, test above)
        zr = next(r for r in rows_z if r["receiver"] == name)
        for col in ("kb_fmax", "ppv_mm_s", "f_dom_zero_crossing_hz", "level"):
            assert zr[col] == by["z", name][col], (name, col)
