"""DAS (railvib_ros.chain.das): gauge-averaged strain rate, the fibre's ground path, das.h5.

References: the closed form of a plane wave's gauge-averaged strain rate (derived below,
not from the code), the direct sum over the sleepers at every tap (today's path) for the
line fast path, the white-noise density, and dascore itself reading das.h5 back and running
its standard processing on it.
"""

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from railvib_ros.chain import das
from railvib_ros.config import ConfigError
from railvib_ros.chain.hybrid import load

# a cheap ground: 50 Hz table on the paper's soft ground, a short fibre
SMALL = {"das.enabled": True, "das.fibre_x": [-40.0, 40.0], "das.fibre_y": [3.0, 3.0],
         "ground.table_max_frequency": 50.0, "analysis.band_max": 40.0,
         "analysis.band_min": 4.0, "ground.table_max_distance": 140.0,
         "analysis.excitations": ["total"]}


@pytest.mark.parametrize("theta_deg", [0.0, 35.0])
def test_plane_wave_strain_rate_is_the_sinc_weighted_derivative(theta_deg):
    """A plane wave v = x̂ A cos(ωt − kx); the fibre at angle θ to x.

    Along the fibre x = x_c + s cosθ, the axial strain rate t̂·∂v/∂s = A k cos²θ
    sin(ωt − kx); its mean over s in [−L/2, L/2] is
    A k cos²θ sin(ωt − k x_c) · sin(k L cosθ / 2) / (k L cosθ / 2).
    """
    a, k, w, gauge = 2e-3, 2 * math.pi / 23.0, 2 * math.pi * 7.0, 10.0
    th = math.radians(theta_deg)
    length = 120.0
    fibre = das.Fibre([0.0, length * math.cos(th)], [3.0, 3.0 + length * math.sin(th)],
                      1.0, gauge)
    t = np.linspace(0.0, 0.5, 51)
    x = fibre.tap_xy[:, 0]
    v = np.zeros((t.size, x.size, 2))
    v[:, :, 0] = a * np.cos(w * t[:, None] - k * x[None, :])
    got = fibre.strain_rate(v, coupling=0.7)
    xc = fibre.channel_xy[:, 0]
    arg = k * gauge * math.cos(th) / 2
    want = 0.7 * a * k * math.cos(th) ** 2 * np.sin(w * t[:, None] - k * xc[None, :]) * (
        math.sin(arg) / arg)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * a * k)
    assert fibre.n_channels == int((length - gauge) / 1.0 + 1e-9) + 1


def test_channels_lie_a_half_gauge_inside_the_fibre():
    f = das.Fibre([-10.0, 0.0, 0.0], [3.0, 3.0, 13.0], 1.0, 4.0)      # an L-shaped fibre
    assert f.length == pytest.approx(20.0)
    assert f.n_channels == 17
    np.testing.assert_allclose(f.channel_s, 2.0 + np.arange(17))
    np.testing.assert_allclose(f.channel_xy[0], [-8.0, 3.0])
    np.testing.assert_allclose(f.channel_xy[-1], [0.0, 11.0])
    np.testing.assert_allclose(f.channel_tangent[-1], [0.0, 1.0])
    assert f.line is None
    assert das.Fibre([-10.0, 10.0], [3.0, 3.0], 1.0, 4.0).line is not None


@pytest.mark.parametrize("overrides,match", [
    ({}, r"das\.fibre_x/das\.fibre_y: the gauge end at x = -500 m.*beyond "
         r"ground\.table_max_distance = 100\.0 m"),
    ({"das.gauge_length": 1.5}, r"das\.gauge_length = 1\.5 m: must be a whole number >= 2 "
                                r"of das\.channel_spacing = 1\.0 m"),
    ({"das.gauge_length": 2.5}, r"das\.gauge_length = 2\.5 m: must be a whole number"),
    ({"das.channel_spacing": 0.0}, r"das\.channel_spacing = 0\.0 m: must be in \(0, 1000\]"),
    ({"das.channel_spacing": -1.0}, r"das\.channel_spacing = -1\.0 m: must be in"),
    ({"ground.table_max_distance": 620.0, "das.memory_budget": 100.0},
     r"das\.memory_budget = 100\.0 MB: 991 channels .* need \d+ MB; valid: <= the budget"),
    ({"ground.table_max_distance": 620.0, "das.sample_rate": 300.0},
     r"das\.sample_rate = 300\.0 Hz: must be simulation\.sample_rate = 1000\.0 Hz divided"),
    ({"das.fibre_y": [3.0]}, r"das\.fibre_x \(2 values\) and das\.fibre_y \(1\)"),
])
def test_bad_das_input_is_one_line_naming_the_parameter(overrides, match):
    with pytest.raises(ConfigError, match=match) as err:
        load(None, {"das.enabled": True, **overrides})
    assert "\n" not in str(err.value)


def test_disabled_das_is_not_checked():
    assert not load(None, {"das.gauge_length": 1.5}).values["das.enabled"]


def test_noise_has_the_stated_density_and_is_cut_independent():
    scn = load(None, dict(SMALL, **{"das.noise_floor": 1e-8}))
    from railvib_ros.chain.hybrid import Chain
    m = das.DasModel(Chain(scn))
    n = 40000
    x = m.noise(0, n)
    assert np.std(x) == pytest.approx(1e-8 * math.sqrt(500.0), rel=0.01)
    np.testing.assert_array_equal(np.concatenate([m.noise(0, 1500), m.noise(1500, n - 1500)]),
                                  x)


def test_fibre_fast_path_equals_direct_sum_at_every_tap():
    """The fibre's line path against the direct sum over the sleepers at each of its taps."""
    from railvib_ros.chain.hybrid import Chain
    scn = load(None, dict(SMALL, **{"das.fibre_x": [-20.0, 20.0]}))     # 41 taps
    chain = Chain(scn)
    fast = das.DasModel(chain)
    direct = das.DasModel(chain)
    direct.fibre = das.Fibre([-20.0, 20.0], [3.0, 3.0], 1.0, 10.0)
    direct.fibre.__class__ = type("_NoLine", (das.Fibre,), {"line": property(lambda s: None)})
    n_s = 300
    xs = (np.arange(n_s) - (n_s - 1) / 2.0) * 0.6
    rng = np.random.default_rng(3)
    t = np.arange(2500) / 1000.0
    forces = 1e5 * np.exp(-((xs[None, :] + 80.0 - 25.0 * t[:, None]) / 2.0) ** 2)
    forces *= 1 + 0.05 * rng.standard_normal(forces.shape)
    offsets = scn.ballast.load_offsets
    a = fast.strain_rate_model(forces, xs, offsets)
    b = direct.strain_rate_model(forces, xs, offsets)
    assert fast.path == "line" and direct.path == "direct"
    peak = np.max(np.abs(b))
    assert peak > 0
    assert np.max(np.abs(a - b)) <= 1e-6 * peak


def test_predict_writes_dasdae_that_dascore_reads_and_processes(tmp_path):
    dc = pytest.importorskip("dascore", reason="the [das] extra (dascore) is not installed")
    out = tmp_path / "out"
    sets = []
    for k, v in SMALL.items():
        val = ("[" + ", ".join(repr(x) if not isinstance(x, str) else x for x in v) + "]"
               if isinstance(v, list) else ("true" if v is True else repr(v)))
        sets += ["--set", f"{k}={val}"]
    r = subprocess.run([sys.executable, "-m", "railvib_ros.cli.predict", "soft_passenger", "--out",
                        str(out), "--quiet", "--no-velocity", *sets],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    assert (out / "das_waterfall.png").stat().st_size > 1000
    spool = dc.spool(str(out / "das.h5"))
    assert len(spool) == 1
    patch = spool[0]
    assert patch.dims == ("time", "distance")
    assert patch.attrs.gauge_length == 10.0
    scn = load(None, SMALL)
    assert patch.attrs.get("railvib_digest") == scn.physics_digest
    fibre = das.Fibre.from_values(scn.values)
    np.testing.assert_allclose(patch.coords.get_array("distance"), fibre.channel_s)
    np.testing.assert_allclose(patch.coords.get_array("x"), fibre.channel_xy[:, 0])
    data = np.asarray(patch.data)
    assert data.shape[1] == fibre.n_channels and np.all(np.isfinite(data))
    # the train passes: the strain rate is far above the interrogator's noise floor
    assert np.max(np.abs(data)) > 1e3 * 1e-9 * math.sqrt(500.0)
    # dascore's standard processing
    filt = patch.pass_filter(time=(2.0, 40.0))
    dec = filt.decimate(time=4)
    assert dec.shape[0] == -(-data.shape[0] // 4)
    assert np.all(np.isfinite(np.asarray(dec.data)))
    import matplotlib
    matplotlib.use("Agg")
    ax = dec.viz.waterfall(show=False)
    assert ax is not None


def _sets(values):
    out = []
    for k, v in values.items():
        val = ("[" + ", ".join(repr(x) if not isinstance(x, str) else x for x in v) + "]"
               if isinstance(v, list) else ("true" if v is True else repr(v)))
        out += ["--set", f"{k}={val}"]
    return out


SITE = dict(SMALL, **{"traffic.times": [1.0], "traffic.vehicles": ["passenger"],
                      "traffic.speeds": [25.0], "das.sample_rate": 500.0,
                      "das.noise_floor": 0.0})


def test_site_writes_dasdae_and_a_train_later_is_the_same_record_later(tmp_path):
    """railvib_site's das.h5 (read by dascore) against the same train 0.5 s later in-process.

    Time invariance: the train at 1.5 s instead of 1.0 s gives the same strain rate
    250 samples (0.5 s at 500 Hz) later, the decimation at the absolute sample phase.
    """
    dc = pytest.importorskip("dascore", reason="the [das] extra (dascore) is not installed")
    pytest.importorskip("obspy", reason="railvib_site needs the [seismo] extra (ObsPy)")
    out = tmp_path / "site"
    r = subprocess.run([sys.executable, "-m", "railvib_ros.cli.site", "soft_passenger",
                        "--duration", "8", "--out", str(out), "--quiet", *_sets(SITE)],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    assert (out / "das_waterfall.png").stat().st_size > 1000
    patch = dc.spool(str(out / "das.h5"))[0]
    a = np.asarray(patch.data, dtype=float)
    assert a.shape == (4000, das.Fibre([-40.0, 40.0], [3.0, 3.0], 1.0, 10.0).n_channels)
    t = patch.coords.get_array("time")
    assert t[0] == np.datetime64("2026-01-01T00:00:00", "ns")
    assert (t[1] - t[0]) == np.timedelta64(2_000_000, "ns")
    from railvib_ros.site.world import SiteWorld
    later = das.SiteDas(SiteWorld(load(None, dict(SITE, **{"traffic.times": [1.5]})), 8.0))
    b = np.asarray(later.patch().data, dtype=float)
    peak = np.max(np.abs(a))
    assert peak > 0
    np.testing.assert_allclose(b[250:], a[:-250], rtol=0, atol=1e-6 * peak)


def test_site_das_bad_budget_is_one_line_before_work(tmp_path):
    r = subprocess.run([sys.executable, "-m", "railvib_ros.cli.site", "soft_passenger",
                        "--duration", "600", "--out", str(tmp_path / "x"), "--quiet",
                        *_sets(dict(SITE, **{"das.memory_budget": 150.0}))],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1
    assert "das.memory_budget = 150.0 MB: the site's DAS record" in r.stderr


@pytest.mark.parametrize("rate", [1000.0, 250.0])
def test_stream_in_blocks_equals_the_whole_record(rate):
    """The live DasStream block by block = DasModel.record of the whole record, with noise."""
    from railvib_ros.chain.hybrid import Chain
    scn = load(None, dict(SMALL, **{"das.sample_rate": rate, "das.noise_floor": 1e-8}))
    model = das.DasModel(Chain(scn))
    n_s = (scn.laps + 1) * scn.track["n_bays"]
    xs = (np.arange(n_s) - (n_s - 1) / 2.0) * scn.track["sleeper_spacing"]
    t = np.arange(1500) / 1000.0
    forces = 1e5 * np.exp(-((xs[None, :] + 30.0 - 25.0 * t[:, None]) / 2.0) ** 2)
    offsets = scn.ballast.load_offsets
    whole = model.record(forces, xs, offsets)
    st = das.DasStream(model, xs, offsets, 100)
    assert st.path == "line"
    parts, nxt = [], 0
    for a in range(0, forces.shape[0], 100):
        j0, y = st.process(forces[a:a + 100])
        assert j0 == nxt
        nxt += y.shape[0]
        parts.append(y)
    got = np.concatenate(parts)
    n = min(got.shape[0], (forces.shape[0] - 1 - st.half) // model.k)   # the record's reach
    assert n > 0.75 * whole.shape[0]
    peak = np.max(np.abs(whole))
    # both in single precision (the fibre's kernel products, ~1e-7 of the peak), with
    # different FFT sizes (blocks of 100 against 8000 samples)
    np.testing.assert_allclose(got[:n], whole[:n], rtol=0, atol=1e-6 * peak)
    j0, tail = st.flush()
    assert j0 == nxt and tail.shape[0] > 0 and np.all(np.isfinite(tail))


def test_waterfall_rows_are_the_rms_in_db_of_each_channel_group():
    """A 50 Hz sine (one period per 20 ms row): rms A/√2; groups of 3 channels, the last of 2."""
    n_ch, fs = 1001, 1000.0
    w = das.Waterfall(n_ch, fs, seconds=1.0)
    amp = 1e-6 * (1.0 + np.arange(n_ch) / n_ch)                     # 1/s
    t = np.arange(60) / fs
    eps = amp[None, :] * np.sin(2 * math.pi * 50.0 * t[:, None] + 0.3)
    assert w.push(eps[:30]) == 1 and w.push(eps[30:]) == 2            # rows of 20 samples
    img = w.image()
    assert img.shape == (50, 334) and img.dtype == np.uint8
    assert np.all(img[:-3] == 0)
    ms = amp ** 2 / 2.0
    groups = [ms[i:i + 3].mean() for i in range(0, n_ch, 3)]
    want = np.round((10 * np.log10(np.array(groups) / 1e-18) - 40.0) / 100.0 * 255.0)
    for r in (-3, -2, -1):
        np.testing.assert_array_equal(img[r], want)


@pytest.mark.requires_ros
@pytest.mark.slow
def test_live_das_blocks_equal_the_offline_record(ros_env, tmp_path):
    """railvib_launch with das.enabled: das/strain_rate blocks = DasModel.record offline.

    The streamed pass-by's forces are the offline chain's (the project's streaming
    contract), the noise is seeded by absolute sample: the concatenated blocks equal the
    offline record (float32 in the message) where the record reaches; and das/waterfall
    comes as a mono8 image of the fibre's channel groups.
    """
    import yaml
    from railvib_ros.chain import hybrid
    from railvib_ros.config import builtin_path
    from railvib_ros.msg import DasStrainRate, PassBy
    from railvib_ros.nodes._probe import Listener
    from sensor_msgs.msg import Image
    doc = yaml.safe_load(open(builtin_path("soft_passenger")).read())
    params = next(iter(doc.values()))["ros__parameters"]
    for key, value in dict(SMALL, **{"das.sample_rate": 500.0}).items():
        node = params
        *path, leaf = key.split(".")
        for p in path:
            node = node.setdefault(p, {})
        node[leaf] = value
    cfg = tmp_path / "das.yaml"
    cfg.write_text(yaml.safe_dump(doc, sort_keys=False))
    lis = Listener({"pass_by": PassBy, "das/strain_rate": DasStrainRate,
                    "das/waterfall": Image})
    try:
        r = subprocess.run([str(Path(sys.executable).parent / "railvib_launch"),
                            "--params-file", str(cfg), "--passes", "1",
                            "--real-time-factor", "0"], env=ros_env, capture_output=True,
                           text=True, timeout=300)
        assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
        lis.wait_for(lambda: any(m.last for m in lis.msgs["das/strain_rate"]), 20.0,
                     "the last DAS block")
        lis.wait_for(lambda: lis.msgs["das/waterfall"], 5.0, "a waterfall image")
    finally:
        lis.close()
    blocks = sorted(lis.msgs["das/strain_rate"], key=lambda m: m.sequence)
    assert [m.sequence for m in blocks] == list(range(len(blocks)))
    n_ch = blocks[0].n_channels
    got = np.concatenate([np.asarray(m.strain_rate, dtype=float).reshape(-1, n_ch)
                          for m in blocks])
    from railvib_ros.config import load_scenario
    scn = load_scenario(yaml.safe_load(lis.msgs["pass_by"][0].config_yaml))
    assert scn.values["das.enabled"] and scn.values["das.sample_rate"] == 500.0
    chain = hybrid.Chain(scn)
    rec = chain.force_record("total")
    model = das.DasModel(chain)
    want = model.record(rec.forces, rec.sleeper_x, rec.load_offsets)
    fibre = model.fibre
    np.testing.assert_allclose(blocks[0].channel_s, fibre.channel_s)
    np.testing.assert_allclose(blocks[3].channel_x, fibre.channel_xy[:, 0])
    assert blocks[0].sample_rate == 500.0 and blocks[0].gauge_length == 10.0
    n = (rec.forces.shape[0] - 1 - (model._fir.size - 1) // 2) // model.k
    peak = np.max(np.abs(want))
    np.testing.assert_allclose(got[:n], want[:n], rtol=0, atol=1e-6 * peak)
    img = lis.msgs["das/waterfall"][-1]
    assert img.encoding == "mono8" and img.width == n_ch and img.height == 500


def test_bench_das_runs_at_toy_size(bench):
    """bench/bench_das.py --quick (so the benchmark cannot rot): the scaling at 16, 64 channels."""
    assert bench("bench_das").main(["--quick"]) == 0


@pytest.mark.requires_ros
@pytest.mark.slow
def test_live_site_das_blocks_equal_railvib_site_record(ros_env, tmp_path):
    """A site (site_demo, two cars, 30 s) with das.enabled, live at factor 0: das.h5's samples.

    The installation's ground_propagation streams das/strain_rate continuously on the site
    clock (the train's part computed in its worker, the interrogator noise between): the
    blocks, in sequence without a gap, each starting where the one before ended, equal
    :class:`das.SiteDas`'s record (the arrays railvib_site writes to das.h5) over the whole
    site, to the float32 of the message; das/waterfall comes as the fibre's image.
    """
    from railvib_ros.config import builtin_path, load_scenario
    from railvib_ros.msg import DasStrainRate
    from railvib_ros.nodes._probe import Listener
    from railvib_ros.site.world import SiteWorld
    from sensor_msgs.msg import Image
    # two cars: the first computed before the clock starts, the second in the worker
    over = {"site.duration": 30.0, "traffic.times": [4.0, 16.0],
            "traffic.vehicles": ["passenger", "passenger"], "traffic.speeds": [30.0, 25.0],
            "traffic.wheel_flats": [0.0, 0.0], "receivers.names": ["geophone_08m"],
            "receivers.x": [0.0], "receivers.y": [8.0], "receivers.z": [0.0],
            "site.stations": ["S00"],
            "ground.table_max_distance": 150.0,          # the car's track + a 120 m fibre
            "das.enabled": True, "das.fibre_x": [-60.0, 60.0], "das.fibre_y": [3.0, 3.0],
            "das.channel_spacing": 2.0, "das.sample_rate": 500.0}
    scn = load_scenario(builtin_path("site_demo"), over)
    params = tmp_path / "site.yaml"
    params.write_text(scn.to_yaml())
    lis = Listener({"das/strain_rate": DasStrainRate, "das/waterfall": Image})
    try:
        r = subprocess.run([str(Path(sys.executable).parent / "railvib_launch"),
                            "--params-file", str(params), "--real-time-factor", "0"],
                           env=ros_env, capture_output=True, text=True, timeout=600)
        assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
        lis.wait_for(lambda: any(m.last for m in lis.msgs["das/strain_rate"]), 20.0,
                     "the last DAS block")
        lis.wait_for(lambda: lis.msgs["das/waterfall"], 5.0, "a waterfall image")
    finally:
        lis.close()
    blocks = sorted(lis.msgs["das/strain_rate"], key=lambda m: m.sequence)
    assert [m.sequence for m in blocks] == list(range(len(blocks)))
    assert blocks[-1].last and not any(m.last for m in blocks[:-1])
    t0 = blocks[0].header.stamp.sec * 10**9 + blocks[0].header.stamp.nanosec
    n_ch = blocks[0].n_channels
    pos = 0
    for m in blocks:                 # each block's stamp is the time of its first sample
        ns = m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
        assert abs(ns - t0 - pos * 2_000_000) <= 1
        pos += m.n_samples
    got = np.concatenate([np.asarray(m.strain_rate, dtype=float).reshape(-1, n_ch)
                          for m in blocks])
    want = np.asarray(das.SiteDas(SiteWorld(scn, 30.0)).patch().data, dtype=float)
    assert got.shape == want.shape == (15000, n_ch)
    np.testing.assert_allclose(blocks[0].channel_s,
                               das.Fibre([-60.0, 60.0], [3.0, 3.0], 2.0, 10.0).channel_s)
    peak = np.max(np.abs(want))
    assert peak > 100 * scn.values["das.noise_floor"]     # the trains, not only noise
    for t in (4.0, 16.0):            # each car's strain rate, well above the noise
        assert np.max(np.abs(want[int(t * 500):int((t + 8.0) * 500)])) > 0.2 * peak
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-6 * peak)
    img = lis.msgs["das/waterfall"][-1]
    assert img.encoding == "mono8" and img.width == n_ch
