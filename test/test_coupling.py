"""Tests of railvib_ros.chain.coupling on synthetic inputs with known answers.

The ground is replaced by a closed-form, causal transfer mobility (a pure delay r/c, a
geometric and material decay, and a single-degree-of-freedom resonance), so that every
reference below is independent of the code under test.
"""

import tracemalloc

import numpy as np
import pytest
from scipy import fft as sfft

from railvib_ros.chain import coupling as cp
from railvib_ros.analysis.octave import band_levels, third_octave_bands

FS = 1000.0
OFFSETS = np.array([-0.9, -0.3, 0.3, 0.9])


class ClosedFormTable:
    """A MobilityTable stand-in: Y(f, r) = iω·α, α causal, evaluated exactly.

    α(f, r) = e^{-iωr/c} e^{-r/L} / (1 + r/r0) / (K (1 − (ω/ω0)² + 2iζω/ω0)), e^{+iωt}.
    """

    def __init__(self, c=200.0, ell=30.0, r0=1.0, k=1e8, f0=20.0, zeta=0.2,
                 f_max=450.0, freqs=None):
        self.c, self.ell, self.r0, self.k, self.f0, self.zeta = c, ell, r0, k, f0, zeta
        self.freqs = np.linspace(0.5, f_max, 900) if freqs is None else np.asarray(freqs)

    def mobility(self, radii, freqs=None):
        """Return complex (n_f, n_r) m/(s·N)."""
        f = self.freqs if freqs is None else np.asarray(freqs)
        w = 2 * np.pi * f[:, None]
        r = np.asarray(radii)[None, :]
        sdof = 1.0 / (self.k * (1 - (f[:, None] / self.f0) ** 2
                                + 2j * self.zeta * f[:, None] / self.f0))
        return 1j * w * np.exp(-1j * w * r / self.c - r / self.ell) / (1 + r / self.r0) * sdof


def _forces(n_t, n_s, seed=0):
    """Random, smooth-ish sleeper forces (N): white noise low-passed by a moving mean."""
    rng = np.random.default_rng(seed)
    f = rng.normal(0.0, 1e4, (n_t + 8, n_s))
    return np.cumsum(f, axis=0)[8:] - np.cumsum(f, axis=0)[:-8]


def test_windows_match_their_definitions():
    n = 101
    t = np.arange(n) / (n - 1)
    np.testing.assert_allclose(cp.window("hann", n), 0.5 * (1 - np.cos(2 * np.pi * t)),
                               atol=1e-15)      # the paper's ½(1 − cos 2πt/T)
    np.testing.assert_array_equal(cp.window("rectangular", n), np.ones(n))
    w = cp.window("tukey", 1001, flat_fraction=0.6)
    assert np.sum(w == 1.0) == pytest.approx(601, abs=2)   # 60 % of the record is flat
    # tapers: half-Hann over 20 % at each end; w² averages 3/8 there → 0.6 + 0.4·3/8
    assert np.mean(w ** 2) == pytest.approx(0.75, abs=2e-3)
    np.testing.assert_allclose(cp.window("tukey", n, 0.0), cp.window("hann", n), atol=1e-15)
    with pytest.raises(ValueError, match="unknown window"):
        cp.window("hamming", n)
    with pytest.raises(ValueError, match="flat_fraction"):
        cp.window("tukey", n, 1.5)


def test_one_sided_psd_parseval():
    rng = np.random.default_rng(1)
    for n in (1000, 1001):                      # even and odd lengths (Nyquist bin)
        x = rng.normal(size=(n, 3))
        _, s = cp.record_psd(x, FS)
        np.testing.assert_allclose(s.sum(axis=0) * FS / n, np.mean(x ** 2, axis=0),
                                   rtol=1e-12)


def test_single_segment_identity_equals_full_load_point_matrix():
    # S_vv = Yᴴ S_FF Y with S_FF,ij = F̃_i* F̃_j / T over every load point (each load point
    # carries 1/4 of its sleeper force), built as a full matrix per frequency here. The
    # table grid is the record's DFT bins, so that no interpolation enters either side.
    n_t, n_s = 256, 12
    table = ClosedFormTable(freqs=cp.record_freqs(n_t, FS, 450.0)[1:])
    sx = (np.arange(n_s) - (n_s - 1) / 2) * 0.6
    rec = np.array([[0.0, 0.0], [1.3, 8.0]])
    forces = _forces(n_t, n_s)
    freqs = cp.record_freqs(n_t, FS, 450.0)                 # bins the table covers
    y_s = cp.sleeper_mobility(table, sx, OFFSETS, rec, freqs)
    _, s_vv = cp.spectral_response(forces, FS, y_s, window="hann")

    _, f_s = cp.spectrum(forces, FS, "hann")                   # (n_f, n_s)
    f_lp = np.repeat(f_s, 4, axis=1) / 4.0                      # (n_f, 4 n_s) load points
    t_rec = n_t / FS
    for j, (xr, yr) in enumerate(rec):
        r = np.hypot(np.repeat(sx, 4) - xr, np.tile(OFFSETS, n_s) - yr)
        y_lp = table.mobility(r, freqs)                         # (n_f, 4 n_s)
        for k in range(len(freqs)):
            s_ff = np.outer(f_lp[k].conj(), f_lp[k]) / t_rec   # (1200-style) full matrix
            # Yᴴ S_FF Y, the paper's Eq. (6), Y the column of load-point mobilities
            # (a real scalar); one-sided: ×2 except DC and Nyquist.
            full = np.real(y_lp[k].conj() @ s_ff @ y_lp[k])
            c = 1.0 if k == 0 else 2.0
            # rounding: both sum 4·n_s terms in different orders; the error is bounded by
            # ~n·eps times the sum of the moduli, (Σ|Y_i F̃_i|)²/T
            scale = c * np.sum(np.abs(y_lp[k] * f_lp[k])) ** 2 / t_rec
            assert s_vv[k, j] == pytest.approx(c * full, rel=1e-12, abs=1e-12 * scale)


def test_spectral_response_never_forms_the_load_point_matrix():
    # 300 sleepers × 4 load points: one 1200 × 1200 complex matrix is 23 MB. The whole
    # call must allocate far less than that (transfer and spectra are ~0.3 MB here).
    table = ClosedFormTable()
    n_t, n_s = 64, 300
    sx = (np.arange(n_s) - (n_s - 1) / 2) * 0.6
    freqs = cp.record_freqs(n_t, FS)
    y_s = cp.sleeper_mobility(table, sx, OFFSETS, [[0.0, 8.0]], freqs)
    forces = _forces(n_t, n_s)
    tracemalloc.start()
    cp.spectral_response(forces, FS, y_s, window="tukey")
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert peak < 1200 * 1200 * 16 / 10


def test_sleeper_mobility_is_the_mean_over_load_points():
    table = ClosedFormTable()
    sx = np.array([-1.2, 0.0, 3.0])
    freqs = np.array([1.0, 40.0, 200.0])
    y = cp.sleeper_mobility(table, sx, OFFSETS, [[0.5, 8.0]], freqs)
    for i, x in enumerate(sx):
        r = np.hypot(x - 0.5, OFFSETS - 8.0)
        # radii are rounded to 1 pm to merge repeated distances: the phase ωr/c moves by
        # ≤ 2π·200 Hz·1e-12 m / 200 m/s ≈ 6e-12 rad, hence rtol 1e-10
        np.testing.assert_allclose(y[:, 0, i], table.mobility(r, freqs).mean(axis=1),
                                   rtol=1e-10)


def test_mobility_below_the_table_vanishes_linearly_at_dc():
    table = ClosedFormTable()
    y = cp.sleeper_mobility(table, [0.0], OFFSETS, [[0.0, 0.0]], [0.0, 0.25, 0.5])
    assert y[0, 0, 0] == 0
    assert y[1, 0, 0] == pytest.approx(0.5 * y[2, 0, 0], rel=1e-12)


def _geometry(n_s=40):
    sx = (np.arange(n_s) - (n_s - 1) / 2) * 0.6
    rec = np.array([[0.0, 0.0], [0.0, 8.0], [0.0, 16.0]])
    return sx, rec


def test_impulse_response_is_one_period_that_reproduces_y_on_its_grid():
    # h is the whole inverse DFT of the tapered Y on the grid fs/n_taps, rotated by the
    # lead: its transform is Y on that grid to rounding. Causal closed form: the only
    # energy before t = 0 comes from the band-limiting taper (cos² over 150 Hz, a kernel
    # of ~10 ms), so before -16 ms (the first lead/2 samples) there is < 1e-4 of it; the
    # 20 Hz resonance (ζ = 0.2, decay 40 ms) leaves nothing in the last 1/8 of the 1 s
    # period. Between the grid points the transform is the time-limited interpolation,
    # exact for a response that fits the period: 1e-3 relative here.
    table = ClosedFormTable()
    sx, rec = _geometry()
    lead = 32
    h, loss = cp.impulse_responses(table, sx, OFFSETS, rec, FS, 1024, lead=lead,
                                   return_losses=True)
    assert h.shape == (1024, len(sx), len(rec))
    assert loss["acausal"].max() < 1e-4
    assert loss["tail"].max() < 1e-8
    f = cp.impulse_grid(FS, 1024)
    y = cp.sleeper_mobility(table, sx, OFFSETS, rec, f) * cp.taper_weights(
        f, (300.0, 450.0))[:, None, None]
    yh = cp.transfer_from_impulse(h, FS, 1024, f.size, lead)
    assert np.max(np.abs(yh - y)) < 1e-10 * np.max(np.abs(y))
    f2 = cp.record_freqs(3001, FS, 290.0)                   # off the grid
    y2 = cp.sleeper_mobility(table, sx, OFFSETS, rec, f2)
    yh2 = cp.transfer_from_impulse(h, FS, 3001, f2.size, lead)
    err = np.sqrt(np.sum(np.abs(yh2 - y2) ** 2) / np.sum(np.abs(y2) ** 2))
    assert err < 1e-3


def test_transfer_from_impulse_is_the_transform_of_the_delayed_response():
    # Naive DTFT Σ_m h[m] e^{-2πi f_k (m - lead)/fs}, also for a record shorter than h.
    rng = np.random.default_rng(3)
    h = rng.normal(size=(50, 3, 2))
    for n_t, lead in ((64, 5), (20, 7)):
        k = np.arange(n_t // 2 + 1)
        m = np.arange(50)
        e = np.exp(-2j * np.pi * np.outer(k, m - lead) / n_t)        # (n_f, n_taps)
        ref = np.einsum("fm,msr->frs", e, h)
        got = cp.transfer_from_impulse(h, FS, n_t, k.size, lead)
        np.testing.assert_allclose(got, ref, rtol=1e-10, atol=1e-10)


def test_transfer_and_convolve_share_the_transforms_of_h():
    """With one ``spectra`` dict, the second user takes the first one's transforms.

    The results equal the naive DTFT and the direct convolution (as the tests above), and
    the convolution of a record of the same FFT size reuses the spectra (same objects).
    """
    rng = np.random.default_rng(4)
    h = rng.normal(size=(50, 6, 2))
    forces = rng.normal(size=(300, 6))
    n_fft = sfft.next_fast_len(300 + 50 - 1, real=True)      # convolve's size
    spectra = {}
    got = cp.transfer_from_impulse(h, FS, n_fft, 40, 5, spectra=spectra)
    k, m = np.arange(40), np.arange(50)
    ref = np.einsum("fm,msr->frs", np.exp(-2j * np.pi * np.outer(k, m - 5) / n_fft), h)
    np.testing.assert_allclose(got, ref, rtol=1e-10, atol=1e-10)
    held = spectra[n_fft]
    v = cp.convolve(forces, h, spectra=spectra)
    assert spectra[n_fft] is held                               # taken, not recomputed
    vref = np.zeros((300, 2))
    for i in range(6):
        for j in range(2):
            vref[:, j] += np.convolve(forces[:, i], h[:, i, j])[:300]
    np.testing.assert_allclose(v, vref, rtol=1e-10, atol=1e-10)
    np.testing.assert_array_equal(cp.transfer_from_impulse(h, FS, n_fft, 40, 5), got)


def test_direct_sleeper_mobility_is_the_mean_over_exact_load_point_distances():
    table = ClosedFormTable()
    sx, rec = _geometry(7)
    f = np.array([2.0, 31.0, 140.0])
    y = cp.direct_sleeper_mobility(lambda r: table.mobility(r, freqs=f), sx, OFFSETS, rec,
                                   f.size)
    for j, (xr, yr) in enumerate(rec):
        for i, xs in enumerate(sx):
            ref = table.mobility(np.hypot(xs - xr, OFFSETS - yr), freqs=f).mean(axis=1)
            np.testing.assert_allclose(y[:, j, i], ref, rtol=1e-9)   # r rounded to 1e-12 m


def test_convolve_equals_direct_time_domain_convolution():
    rng = np.random.default_rng(5)
    h = rng.normal(size=(50, 6, 2))
    forces = rng.normal(size=(300, 6))
    ref = np.zeros((300, 2))
    for i in range(6):
        for j in range(2):
            ref[:, j] += np.convolve(forces[:, i], h[:, i, j])[:300]
    np.testing.assert_allclose(cp.convolve(forces, h), ref, rtol=1e-10, atol=1e-10)


@pytest.mark.parametrize("block", [1, 37, 50, 299, 300, 1000, None])
@pytest.mark.parametrize("lead", [0, 13])
def test_convolve_blocks_equals_direct_time_domain_convolution(block, lead):
    """Overlap-add in blocks of any size gives the direct time-domain sum.

    Blocks shorter, equal or longer than h and the record; the direct sum
    v[n] = Σ_i Σ_m h[m, i] F_i[n + lead − m]. Double-precision FFTs of these sizes agree
    with it to ~1e-13 of the signal (tolerance 1e-10).
    """
    rng = np.random.default_rng(6)
    h = rng.normal(size=(50, 6, 2))
    forces = rng.normal(size=(300, 6))
    full = np.zeros((349, 2))
    for i in range(6):
        for j in range(2):
            full[:, j] += np.convolve(forces[:, i], h[:, i, j])
    ref = full[lead:lead + 300]
    cache = {}
    got = cp.convolve_blocks(forces, h, lead=lead, spectra=cache, block=block)
    np.testing.assert_allclose(got, ref, rtol=1e-10, atol=1e-10)
    # the cached transforms serve a record of another length
    got2 = cp.convolve_blocks(forces[:120], h, lead=lead, spectra=cache, block=block)
    np.testing.assert_allclose(got2, _direct(forces[:120], h)[lead:lead + 120],
                               rtol=1e-10, atol=1e-10)


@pytest.mark.parametrize("block", [1, 37, 64, None])
def test_convolve_blocks_of_a_moving_load_window(block):
    """A moving window of loaded sleepers: the blocks still give the direct sum.

    Forces on a window of sleepers moving along the track, zero elsewhere, and a stretch
    with nothing on the track: each block sums over its loaded sleepers only.
    """
    rng = np.random.default_rng(7)
    n_t, n_s = 400, 40
    h = rng.normal(size=(50, n_s, 3))
    forces = np.zeros((n_t, n_s))
    for t in range(n_t):
        if not 150 <= t < 230:                      # nothing on the track for 80 samples
            lo = t * (n_s - 8) // n_t
            forces[t, lo:lo + 8] = rng.normal(size=8)
    got = cp.convolve_blocks(forces, h, lead=5, block=block)
    np.testing.assert_allclose(got, _direct(forces, h)[5:5 + n_t], rtol=1e-10, atol=1e-10)


def _direct(forces, h):
    n = forces.shape[0] + h.shape[0] - 1
    out = np.zeros((n, h.shape[2]))
    for i in range(h.shape[1]):
        for j in range(h.shape[2]):
            out[:, j] += np.convolve(forces[:, i], h[:, i, j])
    return out


@pytest.mark.parametrize("sizes", [[100], [1, 7, 333, 2048, 5], [4096]])
def test_block_convolver_equals_convolve(sizes):
    # Streaming must equal the offline convolution within 1e-6 relative rms (issue);
    # both are FFT convolutions in double precision, so rounding (~1e-13) is expected.
    table = ClosedFormTable()
    sx, rec = _geometry()
    h = cp.impulse_responses(table, sx, OFFSETS, rec, FS, 512)
    forces = _forces(3000, len(sx), seed=2)
    ref = cp.convolve(forces, h)
    bc = cp.BlockConvolver(h)
    out, i, k = [], 0, 0
    while i < len(forces):
        n = sizes[k % len(sizes)]
        out.append(bc.process(forces[i:i + n]))
        i += n
        k += 1
    out = np.concatenate(out)
    rel = np.sqrt(np.mean((out - ref) ** 2) / np.mean(ref ** 2))
    assert rel < 1e-6
    bc.reset()                                  # a fresh pass-by starts from zero state
    err = np.abs(bc.process(forces[:200]) - ref[:200]).max(axis=0)
    assert np.all(err < 1e-9 * np.sqrt(np.mean(ref ** 2, axis=0)))


def test_time_series_psd_equals_s_vv_per_band():
    # v = Σ h_i ∗ (w F_i), the whole response (forces zero-padded by the response length
    # and the lead), its rectangular periodogram, against S_vv of the same windowed forces
    # on the bins of the same padded length with the transform of the same h: the same
    # quantity by two routes (time-domain FFT convolution, DFT product), equal to
    # rounding; 0.2 dB per band is the tolerance. And against S_vv with the closed
    # form Y itself (no impulse response): the time-limited interpolation and the taper
    # (above 300 Hz, outside the bands) leave < 0.05 dB.
    table = ClosedFormTable()
    sx, rec = _geometry(60)
    n_t, n_taps, lead = 4000, 1024, 32
    forces = _forces(n_t, len(sx), seed=4)
    w = cp.window("hann", n_t)
    h = cp.impulse_responses(table, sx, OFFSETS, rec, FS, n_taps, lead=lead)
    n_fft = n_t + n_taps
    padded = np.vstack([np.zeros((lead, len(sx))), forces * w[:, None],
                        np.zeros((n_fft - n_t - lead, len(sx)))])
    v = cp.convolve(padded, h, lead)                             # times -lead/fs ...
    b = third_octave_bands(2.0, 250.0)
    freqs = cp.record_freqs(n_fft, FS, 290.0)
    y_h = cp.transfer_from_impulse(h, FS, n_fft, freqs.size, lead)
    f1, s_vv = cp.spectral_response(forces, FS, y_h, window="hann", n_fft=n_fft)
    f2, s_ts = cp.record_psd(v, FS, "rectangular")
    l1 = band_levels(f1, s_vv, b, 1.0, n_fft / FS)
    l2 = band_levels(f2[:len(f1)], s_ts[:len(f1)], b, 1.0, n_fft / FS)
    assert np.max(np.abs(l1 - l2)) < 1e-6
    y_s = cp.sleeper_mobility(table, sx, OFFSETS, rec, freqs)
    _, s_y = cp.spectral_response(forces, FS, y_s, window="hann", n_fft=n_fft)
    l3 = band_levels(f1, s_y, b, 1.0, n_fft / FS)
    assert np.max(np.abs(l3 - l2)) < 0.05


def test_errors_name_the_argument():
    with pytest.raises(ValueError, match="receivers_xy"):
        cp.sleeper_mobility(ClosedFormTable(), [0.0], OFFSETS, [[0.0, 1.0, 2.0]], [1.0])
    with pytest.raises(ValueError, match="transfer"):
        cp.spectral_response(np.zeros((10, 3)), FS, np.zeros((6, 1, 2)))
    with pytest.raises(ValueError, match="block"):
        cp.BlockConvolver(np.zeros((4, 3, 1))).process(np.zeros((5, 2)))


def test_bench_coupling_runs_at_toy_size(bench):
    # bench/ scripts nobody runs rot (style guide): run it in --quick mode; it checks the
    # rank-one S_vv against the full-matrix Yᴴ S_FF Y itself and returns 0 when equal.
    assert bench("bench_coupling").main(["--quick"]) == 0
