"""The line fast path (railvib_ros.chain.line_array) against the direct sum over the sleepers.

The reference is today's path, independent of the fast one: the effective sleeper
mobility of every (sleeper, receiver) pair (coupling.direct_sleeper_mobility), its impulse
responses and coupling.convolve, the n_rec × n_s sum. The fast path must agree to 1e-6 of
the peak velocity for spacing ratios 1, 5/3 (1 m channels over 0.6 m sleepers), 1/2 and 2,
vertical and horizontal components, a line longer than the track, several time blocks.
"""

import numpy as np
import pytest

from railvib_ros.chain import coupling, line_array

FS, N_TAPS, LEAD, TAPER = 200.0, 256, 16, (60.0, 90.0)


def _mobility(n_f):
    # a damped outgoing wave with geometric spreading: r-dependent phase and decay, so the
    # sum over sleepers partly cancels as the real one does
    f = coupling.impulse_grid(FS, N_TAPS)[:n_f]

    def mob(r):
        r = np.asarray(r, dtype=float)[None, :]
        k = 2 * np.pi * f[:, None] / 120.0
        return (1e-9 * (1j * f[:, None] + 0.3) * np.exp(-1j * k * r - 0.05 * k * r)
                / np.sqrt(r + 0.5))
    return mob


def _forces(n_t, sleeper_x, speed=25.0, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(n_t) / FS
    x_load = sleeper_x[0] + speed * t
    f = 1e5 * np.exp(-((sleeper_x[None, :] - x_load[:, None]) / 1.5) ** 2)
    return f * (1 + 0.1 * rng.standard_normal(f.shape))


def _direct(mob, sleeper_x, offsets, line, comp, forces):
    n_f = N_TAPS // 2 + 1
    y = coupling.direct_sleeper_mobility(mob, sleeper_x, offsets, line.xy, n_f, comp)
    h = coupling.impulse_from_mobility(y, FS, N_TAPS, TAPER, LEAD)
    return coupling.convolve(forces, h, lead=LEAD)


def _fast(mob, sleeper_x, offsets, line, comp, forces, block):
    n_f = N_TAPS // 2 + 1
    geo = line_array.line_geometry(line, sleeper_x)
    assert geo is not None
    y = line_array.kernel_mobility(mob, geo, offsets, n_f, comp)
    h = coupling.impulse_from_mobility(y, FS, N_TAPS, TAPER, LEAD)
    return line_array.LineConvolver(h, geo, block=block).convolve(forces, LEAD)[:, :, 0], geo


@pytest.mark.parametrize("d_r,comp,y0", [(0.6, "z", 3.0), (1.0, "x", 3.0), (0.3, "z", 0.0),
                                         (1.2, "x", -5.0), (1.0, "y", 2.0)])
def test_fast_path_equals_direct_sum(d_r, comp, y0):
    d_s, n_s = 0.6, 60
    sleeper_x = -17.7 + d_s * np.arange(n_s)
    offsets = np.array([-0.9, -0.3, 0.3, 0.9])
    n_rec = int(round(50.0 / d_r))
    line = line_array.Line(-26.3, d_r, n_rec, y0)     # beyond both ends of the track
    forces = _forces(700, sleeper_x)
    mob = _mobility(N_TAPS // 2 + 1)
    v_direct = _direct(mob, sleeper_x, offsets, line, comp, forces)
    v_fast, geo = _fast(mob, sleeper_x, offsets, line, comp, forces, block=300)
    assert geo.p * d_s == pytest.approx(geo.q * d_r)
    peak = np.max(np.abs(v_direct))
    assert peak > 0
    assert np.max(np.abs(v_fast - v_direct)) <= 1e-6 * peak


def test_geometry_detection():
    assert line_array.ratio(1.0, 0.6) == (5, 3)
    assert line_array.ratio(0.6, 0.6) == (1, 1)
    assert line_array.ratio(np.pi, 0.6) is None          # incommensurate: direct sum
    assert line_array.find_line([(0, 3), (1, 3), (2, 3)]).spacing == pytest.approx(1.0)
    assert line_array.find_line([(0, 3), (1, 3), (2, 4)]) is None       # not parallel
    assert line_array.find_line([(0, 3), (1, 3), (2.5, 3)]) is None     # not uniform
    line = line_array.Line(0.0, 1.0, 4, 3.0)
    assert line_array.line_geometry(line, [0.0, 0.6, 1.3]) is None      # sleepers not uniform


def test_chain_line_kernel_equals_the_chain_direct_sum_on_the_real_ground():
    """Chain.line_impulse (fast) against Chain.impulse_responses (today's path), same ground."""
    from railvib_ros.chain import hybrid
    n = 6
    scn = hybrid.load(None, {
        "receivers.names": [f"r{i}" for i in range(n)],
        "receivers.x": [-3.0 + 1.2 * i for i in range(n)], "receivers.y": [5.0] * n,
        "receivers.z": [0.0] * n, "ground.table_max_frequency": 50.0,
        "analysis.band_max": 40.0, "analysis.band_min": 4.0})
    chain = hybrid.Chain(scn)
    from railvib_ros.track.model import straight_sleeper_x
    xs = np.asarray(straight_sleeper_x(chain.track, chain.laps), dtype=float)
    rec = hybrid.ForceRecord(time=np.zeros(1), forces=np.zeros((1, xs.size)), sleeper_x=xs,
                             load_offsets=np.asarray(scn.ballast.load_offsets, dtype=float),
                             fs=1000.0, passage_time=1.0, excitation="total")
    h, _ = chain.impulse_responses(rec)
    hk, geo = chain.line_impulse(1000.0, xs, rec.load_offsets,
                                 line_array.find_line(scn.receivers.xy))
    assert (geo.p, geo.q) == (2, 1)
    lead = chain.impulse_lead(1000.0)
    forces = 1e4 * np.random.default_rng(0).standard_normal((2500, xs.size))
    v = coupling.convolve(forces, h, lead=lead)
    w = line_array.LineConvolver(hk, geo).convolve(forces, lead)[:, :, 0]
    assert np.max(np.abs(w - v)) <= 1e-6 * np.max(np.abs(v))


@pytest.mark.parametrize("d_r,comp,block,single", [(1.0, "x", 50, False), (0.6, "z", 37, True),
                                                   (1.2, "y", 64, True), (1.0, "z", 300, False)])
def test_partitioned_live_blocks_equal_the_direct_sum_for_any_cut(d_r, comp, block, single):
    """The partitioned block convolver, fed any cut of the record, = coupling.convolve.

    Cuts at random samples (blocks shorter than a frame, frames split), a silence longer
    than the kernel (the quiet state), a twin on half the forces through process_pair and
    prepare in any order; 1e-6 of the peak (single precision ~1e-7, double ~1e-13).
    """
    d_s, n_s = 0.6, 60
    sleeper_x = -17.7 + d_s * np.arange(n_s)
    offsets = np.array([-0.9, -0.3, 0.3, 0.9])
    line = line_array.Line(-26.3, d_r, int(round(50.0 / d_r)), 3.0)
    n_f = N_TAPS // 2 + 1
    mob = _mobility(n_f)
    forces = _forces(1400, sleeper_x)
    forces[400:800] = 0.0                      # > n_taps of silence: the quiet state
    y = coupling.direct_sleeper_mobility(mob, sleeper_x, offsets, line.xy, n_f, comp)
    v_direct = coupling.convolve(forces, coupling.impulse_from_mobility(y, FS, N_TAPS,
                                                                        TAPER, LEAD))
    geo = line_array.line_geometry(line, sleeper_x)
    h = coupling.impulse_from_mobility(line_array.kernel_mobility(mob, geo, offsets, n_f, comp),
                                       FS, N_TAPS, TAPER, LEAD)
    conv = line_array.LineBlockConvolver(h, geo, block, single=single)
    twin = conv.twin()
    rng = np.random.default_rng(11)
    cuts = np.unique(np.concatenate([[0, 1400], rng.integers(1, 1400, 40),
                                     np.arange(0, 1400, block)]))
    a, b = [], []
    for lo, hi in zip(cuts[:-1], cuts[1:]):
        u = rng.random()
        if u < 0.4:
            ya, yb = conv.process_pair(forces[lo:hi], twin, 0.5 * forces[lo:hi])
        else:
            ya, yb = conv.process(forces[lo:hi]), twin.process(0.5 * forces[lo:hi])
        a.append(ya)
        b.append(yb)
        if u > 0.7:
            conv.prepare(twin if u > 0.85 else None)
    a, b = np.concatenate(a), np.concatenate(b)
    peak = np.max(np.abs(v_direct))
    assert a.shape == v_direct.shape and peak > 0
    assert np.max(np.abs(a - v_direct)) <= 1e-6 * peak
    assert np.max(np.abs(b - 0.5 * v_direct)) <= 1e-6 * peak
    ref = line_array.LineBlockConvolver(h, geo, block, partitioned=False)
    c = np.concatenate([ref.process(forces[i:i + block]) for i in range(0, 1400, block)])
    assert np.max(np.abs(a - c)) <= 1e-6 * peak


@pytest.mark.parametrize("d_r,block,n_taps", [(1.0, 50, 252), (0.6, 37, 260), (2.0, 64, 64)])
def test_partitioned_blocks_with_a_random_kernel_equal_the_direct_sum(d_r, block, n_taps):
    """A random kernel (its last taps as large as the first): every partition counts.

    The direct sum with h's lag j·p − i·q as the (sleeper i, receiver j) response, to
    1e-12 of the peak in double precision; cuts as above, silences longer than the kernel.
    """
    rng = np.random.default_rng(3)
    sleeper_x = -17.7 + 0.6 * np.arange(40)
    geo = line_array.line_geometry(line_array.Line(-20.3, d_r, int(round(30.0 / d_r)), 3.0),
                                   sleeper_x)
    h = rng.standard_normal((n_taps, geo.n_lags))
    i, j = np.arange(geo.n_s)[:, None], np.arange(geo.n_rec)[None, :]
    forces = rng.standard_normal((1000, geo.n_s))
    forces[300:400] = forces[600:] = 0.0
    v_direct = coupling.convolve(forces, h[:, j * geo.p - i * geo.q - geo.m_min])
    conv = line_array.LineBlockConvolver(h, geo, block)
    cuts = np.unique(np.concatenate([[0, 1000], rng.integers(1, 1000, 30),
                                     np.arange(0, 1000, block)]))
    a = np.concatenate([conv.process(forces[lo:hi]) for lo, hi in zip(cuts[:-1], cuts[1:])])
    assert np.max(np.abs(a - v_direct)) <= 1e-12 * np.max(np.abs(v_direct))


def test_ground_propagation_streams_a_line_array_by_the_fast_path():
    """The node's model: the line convolver streamed in blocks = the direct sparse one."""
    pytest.importorskip("rclpy", reason="ROS 2 (the [ros] extra) is not installed")
    from railvib_ros import stream
    from railvib_ros.chain import hybrid
    from railvib_ros.nodes.ground_propagation import _GroundModel
    n = 5
    scn = hybrid.load(None, {
        "receivers.names": [f"r{i}" for i in range(n)],
        "receivers.x": [-4.0 + 2.4 * i for i in range(n)], "receivers.y": [6.0] * n,
        "receivers.z": [0.0] * n, "receivers.components": ["x", "z"],
        "ground.table_max_frequency": 50.0, "analysis.band_max": 40.0,
        "analysis.band_min": 4.0})
    model = _GroundModel(scn)
    n_s = (scn.laps + 1) * scn.track["n_bays"]
    xs = (np.arange(n_s) - (n_s - 1) / 2.0) * scn.track["sleeper_spacing"]
    offsets = scn.ballast.load_offsets
    # 5 receivers: the direct sum over the loaded sleepers costs less, the node takes it
    assert isinstance(model.convolver(xs, offsets, scn.sample_rate, 250),
                      stream.SparseBlockConvolver)
    fast = model._line_convolver(xs, offsets, scn.sample_rate, 250, always=True)
    assert isinstance(fast, line_array.LineBlockConvolver)
    direct = stream.SparseBlockConvolver(
        model.impulse_responses(xs, offsets, scn.sample_rate), 250)
    twin = fast.twin()
    rng = np.random.default_rng(5)
    forces = 1e4 * rng.standard_normal((1000, n_s))
    forces[250:500] = 0.0                       # an all-zero block keeps the tail
    a = np.concatenate([fast.process(forces[i:i + 250]) for i in range(0, 1000, 250)])
    b = np.concatenate([direct.process(forces[i:i + 250]) for i in range(0, 1000, 250)])
    assert a.shape == (1000, 2 * n)
    assert np.max(np.abs(a - b)) <= 1e-6 * np.max(np.abs(b))
    y, _ = twin.process_pair(forces[:250], fast.twin(), forces[:250])
    np.testing.assert_array_equal(y, a[:250])


def test_the_line_path_is_taken_where_it_costs_less():
    """The cost model: the 1000-channel fibre by the line path, 5 geophones directly."""
    xs = (np.arange(300) - 149.5) * 0.6
    fibre = line_array.line_geometry(line_array.Line(-505.0, 1.0, 1010, 3.0), xs)
    few = line_array.line_geometry(line_array.Line(-4.0, 2.4, 5, 6.0), xs)
    assert line_array.cheaper_than_direct(fibre, 1, 60, 4000, 100)
    assert not line_array.cheaper_than_direct(few, 2, 60, 4000, 100)
