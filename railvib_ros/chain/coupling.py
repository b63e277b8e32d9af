"""Coupling of sleeper forces to the ground: spectra, S_vv, impulse responses, convolution.

The hybrid model (Triepaischajonsak & Thompson 2015, §4.3) sums the contributions of every
load point under every sleeper at each frequency,

    S_vv(f) = Yᴴ S_FF Y,   S_FF,ij = F̃_i* F̃_j / T,

over the 1200 load points (300 sleepers × 4). With a single windowed segment S_FF has rank
one, so S_vv = |Σ_i Y_i F̃_i|² / T exactly; each sleeper force is split equally over its load
points, so the sum is first reduced to the sleepers with the *effective sleeper mobility*
Y_s = mean over the sleeper's load points (:func:`sleeper_mobility`). The 1200 × 1200
matrix is never formed.

Conventions
-----------
* Time convention e^{+iωt}; the forward transform is F̃(f_k) = Δt·Σ_n F_n e^{-2πikn/N}
  (numpy ``rfft`` times Δt, N·s), so that the continuous-time relation
  ṽ(f) = Σ_i Y_i(f) F̃_i(f) holds with Y in m/(s·N).
* PSDs are one-sided, (m/s)²/Hz: S(f_k) = c_k |ṽ(f_k)|² / T with T = N·Δt the record
  length and c_k = 2 except c_0 = 1 (and c_{N/2} = 1 for even N), so Σ_k S(f_k)·Δf
  (Δf = 1/T) is the mean square over the record (Parseval). Band levels (dB re 1e-9 m/s)
  are formed by :func:`railvib_ros.analysis.octave.band_levels`.
* Ground mobilities: the chain (:mod:`railvib_ros.chain.hybrid`) evaluates the ground model at
  the exact load-point distances (:func:`direct_sleeper_mobility`) on the impulse grid and
  reaches the DFT bins through the transform of the impulse responses
  (:func:`transfer_from_impulse`): a *linear* interpolation in frequency with weights
  independent of distance. That matters: off the track the smooth-track field is the
  evanescent field of a slowly moving load, Σ_i Y_i F̃_i cancels to ~1e-4 of Σ|Y_i F̃_i|, and
  only an error that is itself a wave field cancels with it. :func:`sleeper_mobility`
  (a table interpolated in distance by the table and in frequency here, log|Y| linear in
  lg f, the trend-unwrapped phase linear in f; ≤ 0.2 dB pointwise) has errors of ~1e-3
  that are not: it put those bands 25-50 dB too high, and is kept for tables and tests.
* The windowed forces may be zero-padded before the DFT (``spectral_response(...,
  n_fft)``): with n_fft ≥ n_t + response length the product is the spectrum of the whole
  response, which outlasts the record (on the record's own bins it wraps round).
* Forces and velocities are positive downward (the physics core); messages flip the
  velocity sign to z-up.  Horizontal velocities (:func:`direct_sleeper_mobility` with
  ``component="x"``/``"y"``) are in the track frame, x along the track, y left: the core's
  (x, y, z-down) is left-handed, the messages' (x, y, z-up) is REP 103.
* No window-power correction: the paper (§7.2) applies the window to the transient force
  histories without compensation. The same holds for :func:`record_psd`.

Impulse responses
-----------------
h is the discrete-time impulse response of Y_s: v[n] = Σ_i Σ_m h_i[m] F_i[n − m]
(units m/(s·N) per sample). It is one whole period of the inverse DFT of Y_s sampled on
the grid k·fs/n_taps (:func:`impulse_grid`), band-limited by a cos² taper to zero between
``taper[0]`` and ``taper[1]`` Hz (below Nyquist): nothing is truncated, its transform is Y_s
at the grid frequencies, and what the period cannot hold is aliased into it. Hysteretic
damping (and the band limit) make Y_s slightly acausal: h keeps ``lead`` samples before
t = 0 (h is stored delayed by ``lead``; :func:`convolve` shifts back, a streaming
:class:`BlockConvolver` has a latency of ``lead`` samples); the energy at the two ends of
the period, where aliasing lands, is returned by ``impulse_responses(...,
return_losses=True)``. :func:`convolve` returns a record of the length of its force input
(pad the forces to keep the response after the record).
"""


import numpy as np
from scipy import fft as sfft
from scipy.signal import windows as sw

from railvib_ros.util import parallel as _parallel

__all__ = ["WINDOWS", "window", "record_freqs", "spectrum", "one_sided_psd", "record_psd",
           "sleeper_mobility", "sleeper_mobilities", "spectral_response", "taper_weights",
           "impulse_grid", "impulse_responses", "impulse_from_mobility",
           "direct_sleeper_mobility", "transfer_from_impulse", "convolve", "convolve_blocks",
           "BlockConvolver",
           "COMPONENTS"]

WINDOWS = ("rectangular", "hann", "tukey")
"""Window names accepted by :func:`window`."""


def window(name, n, flat_fraction=0.6):
    """Return a window of ``n`` samples.

    Parameters
    ----------
    name : {"rectangular", "hann", "tukey"}
        "hann" is ½(1 − cos 2πt/T) over the whole record (symmetric, zero at both ends);
        "tukey" is flat over ``flat_fraction`` of the record with half-Hann tapers of
        (1 − flat_fraction)/2 at each end (the paper's "Tukey 60 % flat" is 0.6).
    n : int
        Number of samples (>= 1).
    flat_fraction : float
        In [0, 1]; used by "tukey" only (0 gives Hann, 1 rectangular).

    Returns
    -------
    (n,) float

    Examples
    --------
    >>> from railvib_ros.chain.coupling import window
    >>> window("tukey", 11, flat_fraction=0.6).round(3).tolist()
    [0.0, 0.5, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.5, 0.0]
    """
    if int(n) != n or n < 1:
        raise ValueError(f"window length n = {n!r} must be a positive integer")
    n = int(n)
    if name == "rectangular":
        return np.ones(n)
    if name == "hann":
        return sw.hann(n, sym=True) if n > 1 else np.ones(1)
    if name == "tukey":
        if not 0.0 <= flat_fraction <= 1.0:
            raise ValueError(f"flat_fraction = {flat_fraction} must be in [0, 1]")
        return sw.tukey(n, alpha=1.0 - flat_fraction, sym=True)
    raise ValueError(f"unknown window {name!r}; expected one of {WINDOWS}")


_window = window                                           # for functions with a `window` argument


def record_freqs(n_t, fs, f_max=None):
    """Return the one-sided DFT bins (Hz) of a record of ``n_t`` samples, up to ``f_max``.

    Parameters
    ----------
    n_t : int
        Samples in the record.
    fs : float
        Hz, sample rate.
    f_max : float or None
        Hz, highest bin kept (inclusive); None keeps all bins up to Nyquist.

    Returns
    -------
    (n_f,) Hz
        k·fs/n_t, k = 0 .. n_f − 1.
    """
    f = sfft.rfftfreq(int(n_t), 1.0 / fs)
    return f if f_max is None else f[f <= f_max]


def spectrum(x, fs, window_name="rectangular", flat_fraction=0.6, n_f=None):
    """Return the windowed Fourier transform Δt·rfft(w·x) along axis 0.

    Parameters
    ----------
    x : (n_t, ...) any unit u
        Record sampled at ``fs``.
    fs : float
        Hz.
    window_name : str
        See :func:`window`.
    flat_fraction : float
        Tukey flat fraction.
    n_f : int or None
        Keep only the first ``n_f`` bins.

    Returns
    -------
    freqs : (n_f,) Hz
    X : complex (n_f, ...) u·s
    """
    x = np.asarray(x, dtype=float)
    n_t = x.shape[0]
    w = window(window_name, n_t, flat_fraction)
    shape = (n_t,) + (1,) * (x.ndim - 1)
    X = sfft.rfft(x * w.reshape(shape), axis=0) / fs
    freqs = sfft.rfftfreq(n_t, 1.0 / fs)
    if n_f is not None:
        X, freqs = X[:n_f], freqs[:n_f]
    return freqs, X


def one_sided_psd(X, n_t, fs):
    """Return the one-sided PSD c_k |X_k|² / T of a transform from :func:`spectrum`.

    Parameters
    ----------
    X : complex (n_f, ...) u·s
        Δt·rfft of a record of ``n_t`` samples (first n_f bins).
    n_t : int
        Samples in the record (T = n_t / fs).
    fs : float
        Hz.

    Returns
    -------
    (n_f, ...) u²/Hz
        c_k = 1 at DC (and Nyquist for even ``n_t``), 2 elsewhere.
    """
    t_rec = n_t / fs
    k = np.arange(X.shape[0])
    c = np.where((k == 0) | (2 * k == n_t), 1.0, 2.0)
    c = c.reshape((-1,) + (1,) * (X.ndim - 1))
    return c * (X.real ** 2 + X.imag ** 2) / t_rec


def record_psd(x, fs, window="rectangular", flat_fraction=0.6):
    """Return the one-sided single-segment PSD of a record (periodogram, no correction).

    Parameters
    ----------
    x : (n_t, ...) u
    fs : float
        Hz.
    window : str
        See :func:`window`.
    flat_fraction : float

    Returns
    -------
    freqs : (n_t//2 + 1,) Hz
    S : (n_t//2 + 1, ...) u²/Hz
    """
    freqs, X = spectrum(x, fs, window, flat_fraction)
    return freqs, one_sided_psd(X, np.shape(x)[0], fs)


def _trend_unwrap(phase=None, y=None):
    """Unwrap a phase (n, ...) along axis 0, each 2π branch nearest the local trend.

    The trend is the circular mean of the wrapped increments over 9 steps (the local
    propagation delay seen in the data itself), so a wave turning the phase by close to π
    per step is still followed. Give ``phase`` or the complex values ``y`` themselves.
    Vectorised over the trailing axes.
    """
    if y is None:
        y = np.exp(1j * np.asarray(phase, dtype=float))
    y = np.asarray(y)
    p0 = np.angle(y[:1])
    if y.shape[0] < 2:
        return p0
    d = y[1:] * np.conj(y[:-1])                           # increments as unit-free phasors
    u = d / np.maximum(np.abs(d), 1e-300)
    c = np.concatenate([np.zeros((1,) + u.shape[1:], dtype=complex), np.cumsum(u, axis=0)])
    n = u.shape[0]
    i = np.arange(n)
    sm = c[np.clip(i + 5, 0, n)] - c[np.clip(i - 4, 0, n)]  # 9-step window sums
    steps = np.angle(sm) + np.angle(u * np.conj(sm))
    return np.concatenate([p0, p0 + np.cumsum(steps, axis=0)])


def _polar(y):
    """Return log|y| and the trend-unwrapped phase (along axis 0) of mobilities y."""
    return np.log(np.maximum(np.abs(y), 1e-300)), _trend_unwrap(y=y)


def _interp_frequency(ft, y, freqs, polar=None, groups=None):
    """Interpolate mobilities y (n_ft, n_r) from the grid ft to freqs (Hz).

    log|Y| linear in lg f (exact for power laws such as |Y| ∝ f at low frequency) and
    the trend-unwrapped phase linear in f (exact for a pure delay); never real/imaginary
    parts. Below ft[0] the mobility is continued as Y(ft[0])·f/ft[0] (a mobility iω·α vanishes
    linearly at DC with α tending to its static value); above ft[-1] it is zero (callers
    taper or stop below it). ``polar``: precomputed :func:`_polar` (y). ``groups``:
    int (n_c, n_g); if given, output column c is the mean of the interpolated columns
    ``groups[c]`` (the load points of one sleeper), shape (n_f, n_c).
    """
    freqs = np.asarray(freqs, dtype=float)
    if np.any(np.diff(freqs) < 0):
        raise ValueError("freqs must be non-decreasing")
    if groups is None:
        groups = np.arange(y.shape[1])[:, None]
    groups = np.asarray(groups)
    out = np.zeros((freqs.size, groups.shape[0]), dtype=complex)

    def reduce(z):
        acc = z[:, groups[:, 0]]
        for k in range(1, groups.shape[1]):
            acc += z[:, groups[:, k]]
        return acc / groups.shape[1]

    low = freqs < ft[0]
    if low.any():
        out[low] = reduce(y[:1] * (freqs[low] / ft[0])[:, None])
    if ft.size == 1:
        out[freqs == ft[0]] = reduce(y[:1])
        return out
    lm, ph = _polar(y) if polar is None else polar
    inside = np.flatnonzero((freqs >= ft[0]) & (freqs <= ft[-1]))
    if not inside.size:
        return out
    fi = freqs[inside]
    j = np.clip(np.searchsorted(ft, fi, side="right") - 1, 0, ft.size - 2)
    w = ((fi - ft[j]) / (ft[j + 1] - ft[j]))[:, None]              # phase: linear in f
    wl = (np.log(fi / ft[j]) / np.log(ft[j + 1] / ft[j]))[:, None]  # log|Y|: in lg f

    def fill(rows):
        jj, ww, wwl = j[rows], w[rows], wl[rows]
        a = lm[jj] * (1 - wwl) + lm[jj + 1] * wwl
        b = ph[jj] * (1 - ww) + ph[jj + 1] * ww
        z = np.empty(a.shape, dtype=complex)
        np.cos(b, out=z.real)
        np.sin(b, out=z.imag)
        np.exp(a, out=a)
        z *= a
        out[inside[rows]] = reduce(z)

    step = 128
    chunks = [slice(i, min(inside.size, i + step)) for i in range(0, inside.size, step)]
    if len(chunks) > 1:                                     # numpy ufuncs release the GIL
        _parallel.thread_map(fill, chunks)
    else:
        fill(chunks[0])
    return out


def sleeper_mobility(table, sleeper_x, load_offsets, receivers_xy, freqs):
    """Return the effective sleeper-to-receiver mobilities (mean over load points).

    One frequency grid; :func:`sleeper_mobilities` takes several at the cost of one.

    Parameters
    ----------
    table : MobilityTable-like
        Has ``freqs`` (n_ft,) Hz and ``mobility(radii)`` → complex (n_ft, n_r), m/(s·N),
        the surface transfer mobility at horizontal distance ``radii`` on its own
        frequency grid (interpolated in distance by the table).
    sleeper_x : (n_s,) m
        Sleeper positions along the track (track frame x; load points at y = offsets).
    load_offsets : (n_lp,) m
        Lateral offsets y of the load points of every sleeper (the force of a sleeper is
        split equally over them).
    receivers_xy : (n_rec, 2) m
        Receiver positions (x, y) on the ground surface.
    freqs : (n_f,) Hz
        Output frequencies: interpolated from the table grid linearly in log|Y| and in
        the unwrapped phase; continued ∝ f below the table, zero above it.

    Returns
    -------
    Y : complex (n_f, n_rec, n_s) m/(s·N)
        Velocity at each receiver per unit total force of each sleeper. Distances that
        repeat (symmetric geometry) are evaluated once.
    """
    return sleeper_mobilities(table, sleeper_x, load_offsets, receivers_xy, [freqs])[0]


def sleeper_mobilities(table, sleeper_x, load_offsets, receivers_xy, grids):
    """Return :func:`sleeper_mobility` on several frequency grids (list of arrays).

    The table is interpolated in distance once for all the grids.
    """
    u, groups, (n_rec, n_s) = _distances(sleeper_x, load_offsets, receivers_xy)
    ft = np.asarray(table.freqs, dtype=float)
    y_t = np.asarray(table.mobility(u))                    # (n_ft, n_u)
    polar = _polar(y_t)
    out = []
    for f in grids:
        y = _interp_frequency(ft, y_t, f, polar, groups)   # (n_f, n_rec * n_s)
        out.append(y.reshape(len(f), n_rec, n_s))
    return out


def spectral_response(forces, fs, transfer, window="hann", flat_fraction=0.6, n_fft=None):
    """Return the one-sided response PSD S_vv = |Σ_i Y_i F̃_i|²/T at each receiver.

    Parameters
    ----------
    forces : (n_t, n_s) N
        Sleeper forces (total per sleeper, downward positive), sampled at ``fs``.
    fs : float
        Hz.
    transfer : complex (n_f, n_rec, n_s) m/(s·N)
        Effective sleeper mobilities (:func:`sleeper_mobility`) at the first n_f DFT bins
        of the record, ``record_freqs(n_t, fs)[:n_f]``.
    window : str
        Window applied to the force histories (see :func:`window`).
    flat_fraction : float
    n_fft : int or None
        DFT length >= n_t: the windowed forces are zero-padded to it (T = n_fft/fs, bins
        k·fs/n_fft, ``transfer`` on those bins). With n_fft >= n_t + (length of the
        response) the DFT product is the spectrum of the whole linear response (nothing
        wraps round the record); None is n_t (the record's own bins).

    Returns
    -------
    freqs : (n_f,) Hz
    S_vv : (n_f, n_rec) (m/s)²/Hz
        One-sided; the single-segment rank-one form of Yᴴ S_FF Y (no matrix formed).
        Σ S_vv·Δf·T is the energy of the response (pass T = n_fft/fs as the record time
        of :func:`railvib_ros.analysis.octave.band_levels`).
    """
    forces = np.asarray(forces, dtype=float)
    transfer = np.asarray(transfer)
    n_t, n_s = forces.shape
    n_fft = n_t if n_fft is None else int(n_fft)
    if n_fft < n_t:
        raise ValueError(f"n_fft = {n_fft} must be >= the record length {n_t}")
    n_f = transfer.shape[0]
    if transfer.ndim != 3 or transfer.shape[2] != n_s:
        raise ValueError(f"transfer must have shape (n_f, n_rec, {n_s}), got {transfer.shape}")
    if n_f > n_fft // 2 + 1:
        raise ValueError(f"transfer has {n_f} bins, the record only {n_fft // 2 + 1}")
    w = _window(window, n_t, flat_fraction)
    F = sfft.rfft(forces * w[:, None], n=n_fft, axis=0)[:n_f] / fs
    freqs = sfft.rfftfreq(n_fft, 1.0 / fs)[:n_f]
    v = np.einsum("frs,fs->fr", transfer, F)              # (n_f, n_rec)
    return freqs, one_sided_psd(v, n_fft, fs)


def taper_weights(freqs, taper):
    """Return the band-limiting weights: 1 below taper[0], cos² to 0 at taper[1] (Hz)."""
    f0, f1 = taper
    if not 0 < f0 < f1:
        raise ValueError(f"taper = {taper} Hz must satisfy 0 < taper[0] < taper[1]")
    x = np.clip((np.asarray(freqs) - f0) / (f1 - f0), 0.0, 1.0)
    return np.cos(0.5 * np.pi * x) ** 2


def impulse_grid(fs, n_taps):
    """Return the frequency grid (Hz) the impulse responses are built on: k·fs/n_taps.

    One period: h (n_taps samples) is the whole inverse DFT of Y on this grid, so its
    transform reproduces Y exactly at these frequencies and interpolates between them by
    time limitation (see :func:`transfer_from_impulse`).
    """
    return sfft.rfftfreq(int(n_taps), 1.0 / fs)


def _receiver_xy(receivers_xy):
    """Return receiver positions as (n_rec, 2); a third column (z) must be 0 (surface)."""
    rxy = np.atleast_2d(np.asarray(receivers_xy, dtype=float))
    if rxy.ndim != 2 or rxy.shape[1] not in (2, 3):
        raise ValueError(f"receivers_xy must have shape (n_rec, 2) or (n_rec, 3), got "
                         f"{rxy.shape}")
    if rxy.shape[1] == 3:
        below = np.flatnonzero(rxy[:, 2] != 0.0)
        if below.size:
            j = int(below[0])
            raise ValueError(f"receivers_xy[{j}] z = {float(rxy[j, 2])!r} m: receivers must be on "
                             "the ground surface (z = 0); the ground model has no buried "
                             "receivers")
    return rxy[:, :2]


def _distances(sleeper_x, load_offsets, receivers_xy, cosines=False):
    """Return the unique load-point distances and the groups of each sleeper-receiver pair.

    Returns ``u`` (n_u,) m, ``groups`` int (n_rec·n_s, n_lp) indices into ``u`` and
    ``(n_rec, n_s)``; with ``cosines`` also ``(cx, cy)``, each (n_rec·n_s, n_lp): the
    direction cosines of the load-to-receiver vector (0 where the receiver is on the
    load point).
    """
    sx = np.asarray(sleeper_x, dtype=float)
    lo = np.asarray(load_offsets, dtype=float)
    rxy = _receiver_xy(receivers_xy)
    dx = sx[None, :, None] - rxy[:, 0, None, None]
    dy = lo[None, None, :] - rxy[:, 1, None, None]
    r = np.hypot(dx, dy)                                   # (n_rec, n_s, n_lp)
    u, inv = np.unique(np.round(r.ravel(), 12), return_inverse=True)
    n_rec, n_s, n_lp = r.shape
    out = (u, inv.reshape(n_rec * n_s, n_lp), (n_rec, n_s))
    if not cosines:
        return out
    with np.errstate(invalid="ignore", divide="ignore"):
        cx = np.where(r > 0.0, -dx / r, 0.0)               # receiver minus load
        cy = np.where(r > 0.0, -dy / r, 0.0)
    return out + ((cx.reshape(n_rec * n_s, n_lp), cy.reshape(n_rec * n_s, n_lp)),)


#: Receiver components and the ground-model component each one is built from.
COMPONENTS = ("x", "y", "z")


def direct_sleeper_mobility(mobility, sleeper_x, load_offsets, receivers_xy, n_f,
                            component="z"):
    """Return the effective sleeper mobilities with the ground evaluated at exact distances.

    No interpolation in distance or frequency: ``mobility(radii)`` is the ground model
    itself on the caller's frequency grid (e.g. ``lambda r: ground.mobility(f, r, d)``),
    called once with the unique load-point distances of the geometry.

    Parameters
    ----------
    mobility : callable(radii (n_u,) m) -> complex (n_f, n_u) m/(s·N)
        The vertical mobility (downward positive) for ``component="z"``; the radial one
        (:meth:`LayeredGround.mobility` with ``component="r"``, positive away from the
        load) for "x" and "y".
    sleeper_x : (n_s,) m
    load_offsets : (n_lp,) m
    receivers_xy : (n_rec, 2) m, or (n_rec, 3) with z = 0 (surface receivers only)
    n_f : int
        Number of frequencies ``mobility`` returns.
    component : {"x", "y", "z"}
        Track frame: x along the track, y across (left), z vertical (downward positive
        here, in the physics core).  The horizontal ones are Σ over the load points of
        Y_r(r) times the direction cosine (x or y) of the load-to-receiver vector.

    Returns
    -------
    Y : complex (n_f, n_rec, n_s) m/(s·N)
        Mean over the load points of each sleeper (as :func:`sleeper_mobility`).
    """
    if component not in COMPONENTS:
        raise ValueError(f"component = {component!r} must be one of {COMPONENTS}")
    horizontal = component != "z"
    geo = _distances(sleeper_x, load_offsets, receivers_xy, cosines=horizontal)
    u, groups, (n_rec, n_s) = geo[:3]
    y = np.asarray(mobility(u))
    if y.shape != (int(n_f), u.size):
        raise ValueError(f"mobility(radii) returned shape {y.shape}, expected "
                         f"({int(n_f)}, {u.size})")
    if horizontal:
        c = geo[3][0 if component == "x" else 1]
        acc = y[:, groups[:, 0]] * c[:, 0]
        for k in range(1, groups.shape[1]):
            acc += y[:, groups[:, k]] * c[:, k]
    else:
        acc = y[:, groups[:, 0]].copy()
        for k in range(1, groups.shape[1]):
            acc += y[:, groups[:, k]]
    acc /= groups.shape[1]
    return acc.reshape(int(n_f), n_rec, n_s)


def impulse_responses(table, sleeper_x, load_offsets, receivers_xy, fs, n_taps,
                      taper=(300.0, 450.0), lead=0, return_losses=False):
    """Return the discrete impulse responses of the effective sleeper mobilities.

    Parameters
    ----------
    table : MobilityTable-like
        See :func:`sleeper_mobility`; must cover frequencies up to ``taper[1]`` (a lower
        table maximum lowers the taper to (0.9, 1)·its maximum).
    sleeper_x : (n_s,) m
    load_offsets : (n_lp,) m
    receivers_xy : (n_rec, 2) m
    fs : float
        Hz, sample rate of the forces (taper[1] must be below fs/2).
    n_taps : int
        Length of h (samples) = one period of the inverse DFT of Y on
        :func:`impulse_grid` (fs/n_taps Hz apart).
    taper : (float, float)
        Hz, cos² roll-off of Y to zero.
    lead : int
        Samples of response kept before t = 0 (see :func:`impulse_from_mobility`).
    return_losses : bool
        Also return the relative energy at the ends of the period.

    Returns
    -------
    h : (n_taps, n_s, n_rec) m/(s·N) per sample
        h[m] is the response at time (m − lead)/fs.
    losses : dict, only if ``return_losses``
        See :func:`impulse_from_mobility`.
    """
    f_end = float(np.asarray(table.freqs)[-1])
    if taper[1] > f_end:
        taper = (min(taper[0], 0.9 * f_end), f_end)
    y = sleeper_mobility(table, sleeper_x, load_offsets, receivers_xy,
                         impulse_grid(fs, n_taps))
    return impulse_from_mobility(y, fs, n_taps, taper, lead, return_losses)


def impulse_from_mobility(y, fs, n_taps, taper=(300.0, 450.0), lead=0, return_losses=False):
    """Return the impulse responses from mobilities on :func:`impulse_grid` ``(fs, n_taps)``.

    h is one whole period of the inverse DFT of the tapered Y, rotated by ``lead`` so that
    index m is time (m − lead)/fs: nothing is cut off, and the DTFT of h equals the tapered
    Y at every grid frequency. What the period cannot hold (the hysteretic response's
    slowly decaying precursor before −lead/fs and tail after (n_taps − lead)/fs) is
    aliased into it; ``losses`` measure the energy at the two ends of the period, where
    that aliasing lands.

    Parameters
    ----------
    y : complex (n_taps//2 + 1, n_rec, n_s) m/(s·N)
        Effective sleeper mobilities on the grid k·fs/n_taps.
    fs : float
        Hz.
    n_taps : int
    taper : (float, float)
        Hz, cos² roll-off of Y to zero; taper[1] < fs/2.
    lead : int
        Samples kept before t = 0, 0 <= lead < n_taps/2.
    return_losses : bool

    Returns
    -------
    h : (n_taps, n_s, n_rec) m/(s·N) per sample
    losses : dict, only if ``return_losses``
        ``"acausal"``: (n_s, n_rec) energy in the first ⌈lead/2⌉ samples (t < −lead/(2fs))
        / total; ``"tail"``: (n_s, n_rec) energy in the last n_taps/8 samples / total.
    """
    n_taps = int(n_taps)
    if not taper[1] < 0.5 * fs:
        raise ValueError(f"taper end {taper[1]} Hz must be below Nyquist {0.5 * fs} Hz")
    f = impulse_grid(fs, n_taps)
    if y.shape[0] != f.size:
        raise ValueError(f"y has {y.shape[0]} bins, the grid of n_taps = {n_taps} has {f.size}")
    lead = int(lead)
    if not 0 <= lead < n_taps // 2:
        raise ValueError(f"lead = {lead} samples must be in [0, n_taps/2 = {n_taps // 2})")
    spec = y * taper_weights(f, taper)[:, None, None]
    h = sfft.irfft(spec, n=n_taps, axis=0)                 # (n_taps, n_rec, n_s)
    h = np.roll(h, lead, axis=0)                           # index m is time (m - lead)/fs
    h = np.ascontiguousarray(h.transpose(0, 2, 1))
    if not return_losses:
        return h
    e = h ** 2
    total = e.sum(axis=0)
    total = np.where(total > 0, total, 1.0)
    losses = {"acausal": e[:(lead + 1) // 2].sum(axis=0) / total,
              "tail": e[n_taps - n_taps // 8:].sum(axis=0) / total}
    return h, losses


def transfer_from_impulse(h, fs, n_t, n_f, lead=0, spectra=None):
    """Return the transform of impulse responses at the first ``n_f`` DFT bins of a record.

    Y_h(f_k) = Σ_m h[m] e^{-2πi f_k (m − lead)/fs}, f_k = k·fs/n_t: the exact
    frequency response of the convolution :func:`convolve` performs, sampled at the
    bins of a record of ``n_t`` samples. For h from :func:`impulse_from_mobility` it is
    the tapered Y at the grid frequencies and, in between, its time-limited
    (band-limited-in-time) interpolation. This interpolation is *linear* in Y with
    coefficients that do not depend on distance, so a field that cancels in the sum over
    the sleepers (the quasi-static field of a moving load, far below the individual
    terms) still cancels after it; interpolating |Y| and phase separately does not.

    Parameters
    ----------
    h : (n_taps, n_s, n_rec) m/(s·N) per sample
    fs : float
        Hz.
    n_t : int
        Samples of the record whose bins are wanted.
    n_f : int
        Bins kept (<= n_t//2 + 1).
    lead : int
        The lead h was built with.
    spectra : dict, optional
        The cache of :func:`convolve` for this ``h`` (FFT size → transforms per
        receiver): the transforms are taken from it when it holds this size, and left in
        it otherwise, so that a convolution of the same size does not repeat them.

    Returns
    -------
    complex (n_f, n_rec, n_s) m/(s·N)
        Layout of :func:`sleeper_mobility`, for :func:`spectral_response`.
    """
    h = _check_h(h)
    n_t, n_f, lead = int(n_t), int(n_f), int(lead)
    if not 0 < n_f <= n_t // 2 + 1:
        raise ValueError(f"n_f = {n_f} must be in [1, n_t//2 + 1 = {n_t // 2 + 1}]")
    m = -(-h.shape[0] // n_t)                              # zero-pad to a multiple of n_t
    out = np.empty((n_f, h.shape[2], h.shape[1]), dtype=complex)
    k = np.arange(n_f)
    shift = np.exp(2j * np.pi * k * lead / n_t)
    Hs = _spectra_of(h, m * n_t, spectra)
    for j, H in enumerate(Hs):                             # (n_f, n_s) per receiver
        out[:, j, :] = H[:m * n_f:m] * shift[:, None]
    return out


def _spectra_of(h, n_fft, spectra):
    """Return ``[rfft(h[:, :, j], n_fft) for each receiver j]``, from/into ``spectra``.

    ``spectra`` (or None) keeps one FFT size: bounded memory.
    """
    Hs = None if spectra is None else spectra.get(n_fft)
    if Hs is None:
        Hs = [sfft.rfft(h[:, :, j], n=n_fft, axis=0) for j in range(h.shape[2])]
        if spectra is not None:
            spectra.clear()
            spectra[n_fft] = Hs
    return Hs


def _check_h(h):
    h = np.asarray(h, dtype=float)
    if h.ndim != 3:
        raise ValueError(f"h must have shape (n_taps, n_s, n_rec), got {h.shape}")
    return h


def convolve(forces, h, lead=0, spectra=None):
    """Return the receiver velocities v[n] = Σ_i Σ_m h[m, i] F_i[n + lead − m] (FFT).

    Parameters
    ----------
    forces : (n_t, n_s) N
        Sleeper forces, downward positive, sampled at the rate ``h`` was built for.
    h : (n_taps, n_s, n_rec) m/(s·N) per sample
        From :func:`impulse_responses` (h[m] is the response at (m − lead)/fs).
    lead : int
        The ``lead`` h was built with: the output is shifted back by it, so that v[n] is
        the velocity at time n/fs (forces after the record are zero).
    spectra : dict, optional
        A cache owned by the caller for the transforms of this ``h`` (keyed by FFT
        size), reused by later calls with records of the same length.

    Returns
    -------
    v : (n_t, n_rec) m/s
        Downward positive; the record has the length of the force record (zero initial
        state; the response after the last force sample is not kept). With ``lead=0`` it
        equals :class:`BlockConvolver` fed the same forces in blocks of any size; with a
        lead the streamed output is this one delayed by ``lead`` samples.
    """
    forces = np.asarray(forces, dtype=float)
    h = _check_h(h)
    n_t, n_s = forces.shape
    if h.shape[1] != n_s:
        raise ValueError(f"h is for {h.shape[1]} sleepers, forces have {n_s}")
    lead = int(lead)
    if not 0 <= lead < h.shape[0]:
        raise ValueError(f"lead = {lead} must be in [0, n_taps = {h.shape[0]})")
    n_fft = sfft.next_fast_len(n_t + h.shape[0] - 1, real=True)
    F = sfft.rfft(forces, n=n_fft, axis=0)                 # (n_f, n_s)
    V = np.empty((F.shape[0], h.shape[2]), dtype=complex)
    Hs = _spectra_of(h, n_fft, spectra)
    for j, H in enumerate(Hs):                             # (n_f, n_s) per receiver
        V[:, j] = np.einsum("fs,fs->f", F, H)
    return sfft.irfft(V, n=n_fft, axis=0)[lead:lead + n_t]


def convolve_blocks(forces, h, lead=0, spectra=None, block=None):
    """:func:`convolve` by overlap-add in blocks: memory bounded by the response's length.

    The same v (to rounding) with FFTs of a fixed size N = next fast length ≥ ``block`` +
    n_taps − 1, so the transforms of ``h`` are (n_rec, N/2 + 1, n_s) whatever the record's
    length (:func:`convolve` transforms h to the record's length: n_f·n_s·n_rec complex
    values, 4 GB for a 40 s record of a 1.6 km unwrapped track at four receivers), and the
    sum over the sleepers is taken per block, over the span of sleepers with a nonzero
    force in that block (a block without any adds nothing).

    Parameters
    ----------
    forces, h, lead, spectra
        As :func:`convolve` (``spectra``: the caller's cache of h's transforms, one size;
        the block size fixes it, so records of any length share it).
    block : int or None
        Force samples per block (default: max(n_taps, 4096)).

    Returns
    -------
    v : (n_t, n_rec) m/s
    """
    forces = np.asarray(forces, dtype=float)
    h = _check_h(h)
    n_t, n_s = forces.shape
    n_taps = h.shape[0]
    if h.shape[1] != n_s:
        raise ValueError(f"h is for {h.shape[1]} sleepers, forces have {n_s}")
    lead = int(lead)
    if not 0 <= lead < n_taps:
        raise ValueError(f"lead = {lead} must be in [0, n_taps = {n_taps})")
    block = max(n_taps, 4096) if block is None else int(block)
    if block < 1:
        raise ValueError(f"block = {block} samples must be >= 1")
    n_fft = sfft.next_fast_len(block + n_taps - 1, real=True)
    Hs = _spectra_of(h, n_fft, spectra)
    n_out = lead + n_t
    out = np.zeros((n_out + n_fft, h.shape[2]))
    V = np.empty((n_fft // 2 + 1, h.shape[2]), dtype=complex)
    for a in range(0, min(n_t, n_out), block):
        # only the sleepers loaded in this block: an unwrapped train loads a window of the
        # straight track that moves along it (a long train's: under half of it per block)
        fb = forces[a:a + block]
        live = np.flatnonzero(np.any(fb != 0.0, axis=0))
        if live.size == 0:
            continue
        lo, hi = int(live[0]), int(live[-1]) + 1
        F = sfft.rfft(fb[:, lo:hi], n=n_fft, axis=0)          # (n_f, hi - lo)
        for j, H in enumerate(Hs):
            V[:, j] = np.einsum("fs,fs->f", F, H[:, lo:hi])
        out[a:a + n_fft] += sfft.irfft(V, n=n_fft, axis=0)
    return out[lead:lead + n_t]


class BlockConvolver:
    """Causal block-wise (overlap-add) convolution with the impulse responses ``h``.

    Feeding the force record in blocks of any sizes gives the same velocities as
    :func:`convolve` (``lead=0``) on the whole record (to rounding). With responses built
    with a ``lead`` (:func:`impulse_responses`), output sample n is the velocity at time
    (n − lead)/fs: the stream lags the forces by ``lead`` samples, and ``lead`` zero
    samples of force after the last block flush the end of the pass-by.

    Parameters
    ----------
    h : (n_taps, n_s, n_rec) m/(s·N) per sample
        From :func:`impulse_responses`.
    """

    def __init__(self, h):
        """Check ``h`` and start from zero state."""
        self._h = _check_h(h)
        self._H = {}
        self.reset()

    @property
    def n_sleepers(self):
        """Return the number of force channels expected per sample."""
        return self._h.shape[1]

    @property
    def n_receivers(self):
        """Return the number of output channels."""
        return self._h.shape[2]

    def reset(self):
        """Forget the past: the next block starts from zero state."""
        self._tail = np.zeros((self._h.shape[0] - 1, self._h.shape[2]))

    def _spectrum(self, n_fft):
        H = self._H.get(n_fft)
        if H is None:
            H = sfft.rfft(self._h, n=n_fft, axis=0)
            self._H = {n_fft: H}                           # keep one size: bounded memory
        return H

    def process(self, block):
        """Convolve one block and return its velocities.

        Parameters
        ----------
        block : (n_b, n_s) N
            The next n_b samples of the sleeper forces.

        Returns
        -------
        (n_b, n_rec) m/s
        """
        block = np.asarray(block, dtype=float)
        if block.ndim != 2 or block.shape[1] != self.n_sleepers:
            raise ValueError(f"block must have shape (n_b, {self.n_sleepers}), "
                             f"got {block.shape}")
        n_b = block.shape[0]
        if n_b == 0:
            return np.zeros((0, self.n_receivers))
        n_taps = self._h.shape[0]
        n_y = n_b + n_taps - 1
        n_fft = 1 << int(np.ceil(np.log2(n_y)))
        F = sfft.rfft(block, n=n_fft, axis=0)
        y = sfft.irfft(np.matmul(F[:, None, :], self._spectrum(n_fft))[:, 0, :],
                       n=n_fft, axis=0)[:n_y]
        y[:n_taps - 1] += self._tail
        self._tail = y[n_b:].copy()
        return y[:n_b]
