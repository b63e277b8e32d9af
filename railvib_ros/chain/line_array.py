"""Receivers on a line parallel to the track: the sum over the sleepers as a convolution in x.

On the straight track the sleepers are at x_i = s0 + i·d_s, all with the same load points
(y = ``load_offsets``). For receivers on a line y = y0 at x_j = x0 + j·d_r, the effective
sleeper mobility from sleeper i to receiver j
(:func:`railvib_ros.chain.coupling.direct_sleeper_mobility`, any component) depends only on
x_j − x_i. When d_r/d_s = p/q (small integers) both grids lie on the fine grid
g = d_s/q = d_r/p, x_j − x_i = (x0 − s0) + m·g with the lag m = j·p − i·q, and the
velocity

    v_j[n] = Σ_i Σ_τ h_K[τ, j·p − i·q] F_i[n − τ]

is a two-dimensional convolution (time × fine grid) of the forces, placed on every q-th
node of the fine grid, with one kernel h_K of n_lags = (n_rec − 1)·p + (n_s − 1)·q + 1
lags: O(N log N) in receivers and sleepers by FFT over x (:class:`LineConvolver`) instead of
the n_rec × n_s products of :func:`railvib_ros.chain.coupling.convolve`. Nothing is approximated:
the same mobility function, the same impulse-response construction
(:func:`railvib_ros.chain.coupling.impulse_from_mobility`), and a circular x-transform of length
L ≥ n_lags, which holds every lag without wrap-round (test_line_array checks it against
the direct sum).

The x-transform on the fine grid costs no more than on the coarse ones: the forces occupy
every q-th node, so their length-L transform is the length-L/q transform of the sleeper
forces repeated q times; the receivers are every p-th node, so their values are the
length-L/p inverse transform of the product folded p times.
"""

from fractions import Fraction

import numpy as np
from scipy import fft as sfft

from railvib_ros.chain import coupling

__all__ = ["Line", "find_line", "uniform_grid", "ratio", "LineGeometry", "line_geometry",
           "kernel_mobility", "LineConvolver", "LineBlockConvolver", "kernel_bytes",
           "cheaper_than_direct", "cheaper_offline",
           "MAX_DENOMINATOR"]

MAX_DENOMINATOR = 16
"""Largest p or q of the spacing ratio d_r/d_s = p/q the fast path takes (cost ∝ p·q)."""

_RTOL = 1e-9
_ROWS = 128      # frequencies per chunk of the kernel product
_CHUNK_P = 1 << 17   # complex values per chunk of the partitioned products (in cache)


class Line:
    """Receivers at x0 + j·spacing, j = 0 … n − 1, all at y (track frame, m)."""

    def __init__(self, x0, spacing, n, y):
        """Store the line; ``spacing`` > 0, ``n`` >= 1."""
        self.x0, self.spacing, self.n, self.y = float(x0), float(spacing), int(n), float(y)
        if not (self.spacing > 0 and self.n >= 1):
            raise ValueError(f"line spacing = {spacing} m must be > 0 and n = {n} >= 1")

    @property
    def x(self):
        """Receiver positions along the track, m."""
        return self.x0 + self.spacing * np.arange(self.n)

    @property
    def xy(self):
        """(n, 2) receiver positions, m."""
        return np.column_stack([self.x, np.full(self.n, self.y)])

    def __repr__(self):
        """Return the line's parameters."""
        return f"Line(x0={self.x0:g}, spacing={self.spacing:g}, n={self.n}, y={self.y:g})"


def uniform_grid(x, rtol=_RTOL):
    """Return ``(x0, spacing)`` if ``x`` (n >= 2) is increasing with a uniform step, else None.

    The tolerance is relative to the step.
    """
    x = np.asarray(x, dtype=float).ravel()
    if x.size < 2:
        return None
    d = (x[-1] - x[0]) / (x.size - 1)
    if not d > 0:
        return None
    if np.max(np.abs(x - (x[0] + d * np.arange(x.size)))) > rtol * d * max(1, x.size):
        return None
    return float(x[0]), float(d)


def find_line(receivers_xy, min_receivers=2):
    """Return the :class:`Line` the receivers form (same y, uniform increasing x), or None.

    Examples
    --------
    100 geophones 2 m apart at y = 10 m form a line; site_demo's four, along y, do not:

    >>> import numpy as np
    >>> from railvib_ros.chain.line_array import find_line
    >>> find_line(np.column_stack([np.arange(-99.0, 100.0, 2.0), np.full(100, 10.0)]))
    Line(x0=-99, spacing=2, n=100, y=10)
    >>> find_line([[0.0, 0.0], [0.0, 8.0], [0.0, 16.0], [0.0, 32.0]]) is None
    True
    """
    rxy = np.atleast_2d(np.asarray(receivers_xy, dtype=float))
    if rxy.shape[0] < max(2, min_receivers) or rxy.shape[1] not in (2, 3):
        return None
    if rxy.shape[1] == 3 and np.any(rxy[:, 2] != 0.0):
        return None
    if np.ptp(rxy[:, 1]) > _RTOL * max(1.0, abs(rxy[0, 1])):
        return None
    grid = uniform_grid(rxy[:, 0])
    if grid is None:
        return None
    return Line(grid[0], grid[1], rxy.shape[0], rxy[0, 1])


def ratio(d_r, d_s, max_denominator=MAX_DENOMINATOR, rtol=_RTOL):
    """Return ``(p, q)`` with d_r/d_s = p/q in lowest terms (p, q <= max), or None."""
    fr = Fraction(float(d_r) / float(d_s)).limit_denominator(max_denominator)
    p, q = fr.numerator, fr.denominator
    if p < 1 or p > max_denominator:
        return None
    if abs(p * d_s - q * d_r) > rtol * q * d_r:
        return None
    return p, q


class LineGeometry:
    """The lags of a line of receivers against a uniform straight track.

    Attributes: ``p``, ``q`` (d_r = p·g, d_s = q·g), ``g`` (m), ``n_rec``, ``n_s``,
    ``m_min`` = −(n_s − 1)·q, ``n_lags``, ``lag_x`` (n_lags,) m: receiver x minus sleeper x
    of each lag, and ``kernel_sleeper_x``: the sleeper positions that put those offsets
    from a receiver at (line.x0, line.y).
    """

    def __init__(self, line, s0, d_s, n_s, p, q):
        """Lay out the lags (see :func:`line_geometry`)."""
        self.line, self.s0, self.d_s, self.n_s = line, float(s0), float(d_s), int(n_s)
        self.p, self.q = int(p), int(q)
        self.g = self.d_s / self.q
        self.n_rec = line.n
        self.m_min = -(self.n_s - 1) * self.q
        self.n_lags = (self.n_rec - 1) * self.p + (self.n_s - 1) * self.q + 1
        m = self.m_min + np.arange(self.n_lags)
        self.lag_x = (line.x0 - self.s0) + m * self.g
        self.kernel_sleeper_x = self.s0 - m * self.g


def line_geometry(line, sleeper_x, max_denominator=MAX_DENOMINATOR):
    """Return the :class:`LineGeometry` of ``line`` against ``sleeper_x``, or None.

    None when the sleepers are not uniform or the spacings are not in a ratio p/q with
    p, q <= ``max_denominator`` (such receivers keep the direct sum).
    """
    grid = uniform_grid(sleeper_x)
    if grid is None:
        return None
    if line.n == 1:
        pq = (1, 1)
    else:
        pq = ratio(line.spacing, grid[1], max_denominator)
    if pq is None:
        return None
    return LineGeometry(line, grid[0], grid[1], np.size(sleeper_x), *pq)


def kernel_mobility(mobility, geometry, load_offsets, n_f, component="z"):
    """Return the effective sleeper mobility of every lag, (n_f, 1, n_lags) m/(s·N).

    :func:`railvib_ros.chain.coupling.direct_sleeper_mobility` (same ``mobility`` callable, same
    component conventions) for one receiver at (x0, y) and pseudo-sleepers at
    ``geometry.kernel_sleeper_x``: the mobility of lag m is that of every sleeper-receiver
    pair with j·p − i·q = m. Pass it to :func:`railvib_ros.chain.coupling.impulse_from_mobility`
    for h_K (n_taps, n_lags, 1).
    """
    line = geometry.line
    return coupling.direct_sleeper_mobility(mobility, geometry.kernel_sleeper_x, load_offsets,
                                            [(line.x0, line.y)], n_f, component)


def _fast_lengths(geometry):
    """Return (M, L): L = p·q·M >= n_lags, M a fast FFT length."""
    pq = geometry.p * geometry.q
    m = sfft.next_fast_len(-(-geometry.n_lags // pq))
    return m, pq * m


def kernel_bytes(geometry, n_taps, block=None, single=False):
    """Return the bytes the kernel transform of :class:`LineConvolver` takes (per component)."""
    block = max(n_taps, 2048) if block is None else int(block)
    n_fft = sfft.next_fast_len(block + n_taps - 1, real=True)
    return (8 if single else 16) * (n_fft // 2 + 1) * _fast_lengths(geometry)[1]


def cheaper_than_direct(geometry, n_c, n_active, n_taps, block):
    """Return True if a live block by the line path costs fewer flops than the direct sum.

    Per block of ``block`` samples, with responses of ``n_taps``: the partitioned line
    path (:class:`LineBlockConvolver`: P = ⌈n_taps / block⌉ spectral products of
    (block + 1) × L and the x-transforms of block + 1 frequencies; the time transforms are
    common to both) against the direct sum's complex multiply-add per loaded sleeper
    (``n_active``: the live stream's blocks load only the train's span), channel and
    frequency of its FFT of block + n_taps − 1. The 1000-channel fibre is ~5× cheaper by
    the line path, 5 geophones by the direct one.
    """
    def cfft(n):
        return 5.0 * n * np.log2(max(n, 2))
    _, L = _fast_lengths(geometry)
    n_b = int(block) + 1
    parts = -(-int(n_taps) // int(block))
    line = n_b * (cfft(L // geometry.q) + n_c * (cfft(L // geometry.p) + 8.0 * L * parts))
    n_f = sfft.next_fast_len(int(block) + int(n_taps) - 1, real=True) // 2 + 1
    return line < 8.0 * n_f * n_active * geometry.n_rec * n_c


def cheaper_offline(geometry, n_c):
    """Return True if :class:`LineConvolver` costs fewer flops than the direct sum offline.

    Per frequency of a time block (the time transforms are common to both): the line
    path's x-transforms of the forces (L/q) and of each component's output (L/p) and its
    products over the fine grid (8·L per component) against the direct sum's complex
    multiply-add per sleeper, receiver and component (8·n_s·n_rec·n_c; offline a train
    loads every sleeper in turn). Over 300 sleepers at 0.6 m, geophones 2 m apart
    (p/q = 10/3): 8 of them are 1.3× cheaper by the direct sum, 16 1.4× and 100 4.7× by
    the line path.
    """
    def cfft(n):
        return 5.0 * n * np.log2(max(n, 2))
    _, L = _fast_lengths(geometry)
    line = cfft(L // geometry.q) + n_c * (cfft(L // geometry.p) + 8.0 * L)
    return line < 8.0 * geometry.n_s * geometry.n_rec * n_c


class LineConvolver:
    """v[n, j] = Σ_i Σ_τ h_K[τ, j·p − i·q − m_min] F_i[n + lead − τ] by FFT in time and x.

    Equal to :func:`railvib_ros.chain.coupling.convolve` (``forces``, h, ``lead``) for the h
    whose column (i, j) is h_K's lag j·p − i·q (to rounding), in O(n_t·L log L) with
    L ≈ n_lags instead of O(n_t·n_s·n_rec): overlap-add in time over blocks of ``block``
    samples (FFT size N ≥ block + n_taps − 1), one x-transform of length L per frequency.

    Parameters
    ----------
    h : (n_taps, n_lags) or (n_taps, n_lags, n_c) m/(s·N) per sample
        The kernel impulse responses (:func:`kernel_mobility` →
        :func:`railvib_ros.chain.coupling.impulse_from_mobility`), one per component.
    geometry : LineGeometry
    block : int or None
        Samples per time block (default max(n_taps, 2048)). Memory: the kernel transform,
        :func:`kernel_bytes` per component.
    workers : int
        Time blocks computed at once, on as many threads (:meth:`convolve`).
    single : bool
        Keep the kernel transform and do the products in single precision (complex64):
        half the memory and its traffic, 2.2× less CPU at 1000 channels; the result
        within ~1e-7 of the peak (the DAS fibre, whose output is float32, uses it).
    """

    def __init__(self, h, geometry, block=None, workers=2, single=False):
        """Transform the kernel once (time: rfft of size N; x: fft of size L)."""
        self.workers = max(1, int(workers))
        self.dtype = np.complex64 if single else np.complex128
        h = np.asarray(h, dtype=float)
        if h.ndim == 2:
            h = h[:, :, None]
        if h.ndim != 3 or h.shape[1] != geometry.n_lags:
            raise ValueError(f"h must have shape (n_taps, {geometry.n_lags}, n_c), got "
                             f"{h.shape}")
        self.geometry = geo = geometry
        self.n_taps, _, self.n_c = h.shape
        self.block = max(self.n_taps, 2048) if block is None else int(block)
        if self.block < 1:
            raise ValueError(f"block = {block} samples must be >= 1")
        self.n_fft = sfft.next_fast_len(self.block + self.n_taps - 1, real=True)
        self.M, self.L = _fast_lengths(geo)
        p, q = geo.p, geo.q
        # receiver j is fine-grid output b = j·p + (n_s − 1)·q: that shift as a phase
        b0 = (geo.n_s - 1) * q
        phase = np.exp(2j * np.pi * np.arange(self.L) * b0 / self.L)
        self._K = []
        n_f, n_lags = self.n_fft // 2 + 1, geo.n_lags
        chunk = 256
        for c in range(self.n_c):
            # in place in the one (n_f, L) array, in chunks: the peak memory is h and K
            # (transformed in double precision, stored in self.dtype)
            k = np.zeros((n_f, self.L), dtype=self.dtype)
            for a in range(0, n_lags, chunk):
                b = min(a + chunk, n_lags)
                k[:, a:b] = sfft.rfft(h[:, a:b, c], n=self.n_fft, axis=0)
            for a in range(0, n_f, chunk):
                k[a:a + chunk] = sfft.fft(k[a:a + chunk].astype(complex), axis=1) * phase
            # (n_f, q, L/q): the sleeper transform (length L/q) broadcasts over q
            self._K.append(k.reshape(n_f, q, self.L // q))
        self._Lq, self._Lp = self.L // q, self.L // p

    def _block(self, fb):
        """Return the linear response (n_fft, n_rec, n_c) to one block of forces (n_b, n_s)."""
        geo = self.geometry
        # the time transform of the loaded sleepers only (a train's span: a fifth of the
        # track in the live stream's blocks); the others are zero
        active = np.flatnonzero(np.any(fb != 0.0, axis=0))
        F = np.zeros((self.n_fft // 2 + 1, geo.n_s), dtype=complex)
        if active.size:
            lo, hi = int(active[0]), int(active[-1]) + 1
            F[:, lo:hi] = sfft.rfft(fb[:, lo:hi], n=self.n_fft, axis=0)
        F = sfft.fft(F, n=self._Lq, axis=1, overwrite_x=True).astype(self.dtype, copy=False)
        out = np.empty((self.n_fft, geo.n_rec, self.n_c))
        n_f = F.shape[0]
        for c, K in enumerate(self._K):
            v = np.empty((n_f, geo.n_rec), dtype=self.dtype)
            # in chunks of frequencies: the product's temporaries stay small (25 % less
            # CPU at 1000 channels than whole, bench_das)
            for a in range(0, n_f, _ROWS):
                b = min(a + _ROWS, n_f)
                C = (K[a:b] * F[a:b, None, :]).reshape(b - a, geo.p, self._Lp)
                E = C.sum(axis=1)                                       # fold: every p-th
                v[a:b] = sfft.ifft(E, axis=1, overwrite_x=True)[:, :geo.n_rec]
            v /= geo.p
            out[:, :, c] = sfft.irfft(v.astype(complex, copy=False), n=self.n_fft, axis=0)
        return out

    def convolve(self, forces, lead=0):
        """Return v (n_t, n_rec, n_c) m/s for forces (n_t, n_s) N (record length, as convolve)."""
        forces = np.asarray(forces, dtype=float)
        geo = self.geometry
        if forces.ndim != 2 or forces.shape[1] != geo.n_s:
            raise ValueError(f"forces must have shape (n_t, {geo.n_s}), got {forces.shape}")
        lead = int(lead)
        if not 0 <= lead < self.n_taps:
            raise ValueError(f"lead = {lead} must be in [0, n_taps = {self.n_taps})")
        n_t = forces.shape[0]
        out = np.zeros((lead + n_t + self.n_fft, geo.n_rec, self.n_c))
        starts = [a for a in range(0, n_t, self.block) if np.any(forces[a:a + self.block])]
        # two blocks at a time on two threads (the FFTs and products release the GIL);
        # the sum in block order, so the result does not depend on the threads
        from railvib_ros.util import parallel as _parallel
        for i in range(0, len(starts), self.workers):
            group = starts[i:i + self.workers]
            parts = _parallel.thread_map(lambda a: self._block(forces[a:a + self.block]),
                                         group, self.workers)
            for a, part in zip(group, parts):
                out[a:a + self.n_fft] += part
        return out[lead:lead + n_t]

    def flops(self, n_t):
        """Return the FFT flop count (5 N log2 N per complex transform) for n_t samples."""
        n_b = -(-int(n_t) // self.block)
        n_f = self.n_fft // 2 + 1
        geo = self.geometry

        def cfft(n):
            return 5.0 * n * np.log2(max(n, 2))
        per = (2.5 * self.n_fft * np.log2(self.n_fft) * (geo.n_s + geo.n_rec * self.n_c)
               + n_f * (cfft(self._Lq) + self.n_c * cfft(self._Lp))
               + n_f * self.L * self.n_c * 8.0)                        # products and fold
        return n_b * per


class LineBlockConvolver:
    """Causal block convolution of the live stream by the line fast path.

    The interface of :class:`railvib_ros.stream.SparseBlockConvolver` (``process``,
    ``process_pair``, ``twin``, ``reset``; output (n_b, n_rec·n_c), channel j·n_c + c): the
    same result as :meth:`LineConvolver.convolve` of the whole record (its ``lead`` = 0;
    the stream's lead is the :class:`railvib_ros.stream.LeadAligner`'s), for any cut of
    the record into blocks of up to ``block_length`` samples.

    By default a uniformly partitioned overlap-save (a frequency-domain delay line): the
    kernel cut in time into P = ⌈n_taps / B⌉ parts of B = ``block_length`` samples, each
    transformed by an rfft of 2B and the x-fft of :class:`LineConvolver`; per frame of B
    samples one transform of the input (time and x), the P spectral products summed with
    the kept spectra of the last P frames, one fold and inverse transform. A block that
    does not end a frame recomputes only its frame's own part (j = 0). The sum over the
    past frames (j ≥ 1) does not need the new block: :meth:`prepare` computes it ahead,
    off the latency path (the node calls it after publishing); :meth:`process_pair` takes
    both streams' sums in one pass over the kernel. docs/das.md has the costs.

    Parameters
    ----------
    h, geometry :
        As :class:`LineConvolver`.
    block_length : int
        Largest block that :meth:`process` will be given, samples.
    single : bool
        Kernel transform and products in complex64 (as :class:`LineConvolver`).
    partitioned : bool
        False: each block by :class:`LineConvolver`'s overlap-add with an FFT over the
        whole kernel length (the former path, kept as the bench's reference).
    """

    def __init__(self, h, geometry, block_length, single=False, partitioned=True):
        """Transform the kernel for blocks of up to ``block_length`` samples."""
        self.block_length = int(block_length)
        if self.block_length < 1:
            raise ValueError(f"block_length = {block_length} must be >= 1")
        h = np.asarray(h, dtype=float)
        if h.ndim == 2:
            h = h[:, :, None]
        if h.ndim != 3 or h.shape[1] != geometry.n_lags:
            raise ValueError(f"h must have shape (n_taps, {geometry.n_lags}, n_c), got "
                             f"{h.shape}")
        self.partitioned = bool(partitioned)
        if self.partitioned:
            self._conv = _Partitioned(h, geometry, self.block_length, single)
        else:
            self._conv = LineConvolver(h, geometry, block=self.block_length, single=single)
        self.n_taps = self._conv.n_taps
        self.n_sleepers = geometry.n_s
        self.n_receivers = geometry.n_rec * self._conv.n_c
        self.reset()

    def twin(self):
        """Return a second convolver of the same transforms (shared), in zero state."""
        import copy
        other = copy.copy(self)
        other.reset()
        return other

    def reset(self):
        """Forget the past: the next block starts from zero state."""
        if not self.partitioned:
            self._tail = np.zeros((self.n_taps - 1, self.n_receivers))
            return
        kp, B, n_s = self._conv, self.block_length, self.n_sleepers
        self._ring = np.zeros((kp.P, kp.n_f, kp._Lq), dtype=kp.dtype)
        self._frame = 0                      # index of the frame being filled
        self._fill = 0                       # its samples so far
        self._window = np.zeros((2 * B, n_s))  # the previous frame, then this one
        self._past = None                    # Σ_{j ≥ 1} K_j X_{frame − j}, once computed
        self._last_loaded = -kp.P - 1        # the last frame with a nonzero force

    def _check(self, block):
        block = np.asarray(block, dtype=float)
        if block.ndim != 2 or block.shape[1] != self.n_sleepers:
            raise ValueError(f"block must have shape (n_b, {self.n_sleepers}), "
                             f"got {block.shape}")
        if block.shape[0] > self.block_length:
            raise ValueError(f"block of {block.shape[0]} samples exceeds block_length = "
                             f"{self.block_length}")
        return block

    def _quiet(self):
        """Return True if the kept spectra are all zero (the past adds nothing)."""
        # frame k's output depends on the input frames k − P … k
        return self._frame - self._last_loaded > self._conv.P

    def _state(self):
        return self._ring, self._frame % self._conv.P

    def prepare(self, twin=None):
        """Compute the past frames' sum for the next block ahead of it (no output).

        With ``twin`` (a :meth:`twin` of this one), its sum too, in the same pass.
        """
        if not self.partitioned:
            return
        todo = [c for c in ((self, twin) if twin is not None else (self,))
                if c._past is None and not c._quiet()]
        if twin is not None and twin._conv is not self._conv:
            raise ValueError("twin must be a twin() of this convolver (shared responses)")
        if todo:
            for c, past in zip(todo, self._conv.accumulate([c._state() for c in todo], 1)):
                c._past = past

    def process(self, block):
        """Convolve the next ``n_b`` samples (n_b, n_s) N; return (n_b, n_rec·n_c) m/s."""
        block = self._check(block)
        if not self.partitioned:
            return self._process_overlap_add(block)
        kp, B = self._conv, self.block_length
        outs, i = [], 0
        while i < block.shape[0]:
            m = min(B - self._fill, block.shape[0] - i)
            part = block[i:i + m]
            w = self._window
            w[B + self._fill:B + self._fill + m] = part
            if np.any(part):
                self._last_loaded = self._frame
            if self._quiet():
                outs.append(np.zeros((m, self.n_receivers)))
            else:
                self.prepare()
                X = kp.spectrum(w)
                self._ring[self._frame % kp.P] = X
                Y = self._past.copy()
                for c, K in enumerate(kp.K):
                    Y[c] += K[0] * X[:, None, :]
                outs.append(kp.output(Y)[self._fill:self._fill + m])
            self._fill += m
            i += m
            if self._fill == B:                       # the frame is complete: the next
                w[:B] = w[B:]
                w[B:] = 0.0
                self._frame += 1
                self._fill = 0
                self._past = None
                if self._quiet():
                    self._ring[self._frame % kp.P] = 0.0
        return np.concatenate(outs) if len(outs) != 1 else outs[0]

    def _process_overlap_add(self, block):
        n_b = block.shape[0]
        n_y = n_b + self.n_taps - 1
        if np.any(block):
            y = self._conv._block(block)[:n_y].reshape(n_y, self.n_receivers)
        else:
            y = np.zeros((n_y, self.n_receivers))
        y[:self.n_taps - 1] += self._tail
        self._tail = y[n_b:].copy()
        return y[:n_b]

    def process_pair(self, block, twin, twin_block):
        """Return ``(self.process(block), twin.process(twin_block))``.

        The two streams' past sums in one pass over the kernel.
        """
        if twin._conv is not self._conv:
            raise ValueError("twin must be a twin() of this convolver (shared responses)")
        self.prepare(twin)
        return self.process(block), twin.process(twin_block)


class _Partitioned:
    """The kernel of :class:`LineBlockConvolver` partitioned in time (shared by twins).

    h split into P = ⌈n_taps / B⌉ parts of B samples, each transformed by an rfft of 2B in
    time and the fft of length L in x (the phase of :class:`LineConvolver`): K (P, B + 1,
    q, L/q) per component.
    """

    def __init__(self, h, geometry, B, single):
        self.geometry = geo = geometry
        self.B = B
        self.dtype = np.complex64 if single else np.complex128
        self.n_taps, _, self.n_c = h.shape
        self.P = -(-self.n_taps // B)
        self.M, self.L = _fast_lengths(geo)
        p, q = geo.p, geo.q
        self._Lq, self._Lp = self.L // q, self.L // p
        self.n_f = B + 1
        phase = np.exp(2j * np.pi * np.arange(self.L) * (geo.n_s - 1) * q / self.L)
        self.K = []
        for c in range(self.n_c):
            k = np.empty((self.P, self.n_f, self.L), dtype=self.dtype)
            for j in range(self.P):
                part = np.zeros((2 * B, self.L))
                seg = h[j * B:(j + 1) * B, :, c]
                part[:seg.shape[0], :geo.n_lags] = seg
                k[j] = sfft.fft(sfft.rfft(part, axis=0), axis=1) * phase
            self.K.append(k.reshape(self.P, self.n_f, q, self._Lq))

    def spectrum(self, window):
        """Return X (B + 1, L/q) of a (2B, n_s) input window: rfft in time, fft in x."""
        active = np.flatnonzero(np.any(window != 0.0, axis=0))
        X = np.zeros((self.n_f, self.geometry.n_s), dtype=complex)
        if active.size:
            lo, hi = int(active[0]), int(active[-1]) + 1
            X[:, lo:hi] = sfft.rfft(window[:, lo:hi], axis=0)
        X = sfft.fft(X, n=self._Lq, axis=1, overwrite_x=True)
        return X.astype(self.dtype, copy=False)

    def accumulate(self, states, first):
        """Return, per state, Σ_{j ≥ first} K_j X_{k − j}, (n_c, B + 1, q, L/q) each.

        ``states``: (ring (P, B + 1, L/q), slot of X_k) pairs; one pass over K for all of
        them (the sensor and the analysis streams share its reads).
        """
        P, q = self.P, self.geometry.q
        outs = [np.zeros((self.n_c, self.n_f, q, self._Lq), dtype=self.dtype)
                for _ in states]
        # rows of ~1e5 values: 20-40 % less CPU than 8 rows or all of them (bench_das)
        rows = int(np.clip(_CHUNK_P // self.L, 4, self.n_f))
        tmp = np.empty((rows, q, self._Lq), dtype=self.dtype)
        for c, K in enumerate(self.K):
            for a in range(0, self.n_f, rows):
                b = min(a + rows, self.n_f)
                t = tmp[:b - a]
                for j in range(first, P):
                    Kj = K[j, a:b]
                    for (ring, slot), out in zip(states, outs):
                        np.multiply(Kj, ring[(slot - j) % P, a:b, None, :], out=t)
                        out[c, a:b] += t
        return outs

    def output(self, Y):
        """Return the last B samples of the inverse transforms of Y, (B, n_rec·n_c)."""
        geo = self.geometry
        out = np.empty((self.B, geo.n_rec, self.n_c))
        for c in range(self.n_c):
            E = Y[c].reshape(self.n_f, geo.p, self._Lp).sum(axis=1)       # fold: every p-th
            v = sfft.ifft(E, axis=1, overwrite_x=True)[:, :geo.n_rec] / geo.p
            out[:, :, c] = sfft.irfft(v.astype(complex, copy=False), n=2 * self.B,
                                      axis=0)[self.B:]
        return out.reshape(self.B, geo.n_rec * self.n_c)
