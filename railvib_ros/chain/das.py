"""Distributed acoustic sensing: a fibre along the track, axial strain rate per channel.

The fibre is a polyline in the track frame (``das.fibre_x``, ``das.fibre_y``; default the
straight line y = 3 m, x = −500 … 500 m), taken **at the ground surface**: a real cable is
buried 0.3-1 m deep in a trough, but the ground model has surface receivers only; at the
wavelengths of train vibration (≥ 2 m below 100 Hz on soft ground) the difference is small
and is not modelled. Channels are ``das.channel_spacing`` apart along the fibre, the first
and last a half gauge from its ends, so that every gauge lies on the fibre.

Output: the axial strain rate ε̇ (1/s) of each channel, the derivative along the fibre of
the velocity component along it, averaged over the gauge length L:

    ε̇(s) = c · (1/L) ∫_{s−L/2}^{s+L/2} t̂·∂v/∂s' ds' = c · t̂·(v(s + L/2) − v(s − L/2)) / L,

exact on a straight stretch (t̂ the fibre's unit tangent at the channel; a gauge across a
vertex uses the channel's tangent: an approximation there), c = ``das.coupling``. L must
be a whole number m of channel spacings, so the gauge ends are one grid of n_ch + m "taps"
the channel spacing apart. v is the horizontal ground velocity: the sleeper forces are
vertical, and the ground model gives the horizontal response to a vertical load (its
radial component, :meth:`railvib_ros.ground.layered.LayeredGround.mobility` "r"), projected on x
and y (:func:`railvib_ros.chain.coupling.direct_sleeper_mobility`); the vertical component does
not enter an axial strain.

A straight fibre parallel to the track (one y, increasing x) with the channel spacing in a
small-integer ratio to the sleeper spacing takes the line fast path
(:mod:`railvib_ros.chain.line_array`: O(N log N) in channels; its kernel products in single
precision, within ~1e-7 of the peak, as the float32 output is); any other fibre the direct sum
(memory n_taps × n_sleepers × n_taps-points: a few hundred channels). The interrogator's
noise is white strain-rate noise of density ``das.noise_floor`` (1/s/√Hz, one-sided),
seeded by ``das.seed`` per channel block of :data:`NOISE_CHUNK` samples (any cut into blocks
gives the same samples). ``das.sample_rate`` is the model rate over an integer k; k > 1
decimates with a zero-phase FIR at the absolute sample phase (linear and cut-independent).
"""

import math

import numpy as np

__all__ = ["Fibre", "DasModel", "check_das", "NOISE_CHUNK", "das_patch", "write_das",
           "waterfall_png", "predict_das", "require_dascore", "memory_bytes", "SiteDas",
           "DasStream", "Waterfall"]

NOISE_CHUNK = 1024
"""Output samples per seeded noise chunk."""

OFFLINE_BLOCK = 2
"""Time block of the fast path, in impulse-response lengths: FFTs of 3 lengths (bench_das)."""


class Fibre:
    """The fibre's channels and gauge-end taps (see the module docstring).

    Parameters
    ----------
    x, y : (n_v,) m
        Polyline vertices, track frame.
    spacing, gauge : float, m
        Channel spacing and gauge length (a whole number m >= 2 of spacings).
    """

    def __init__(self, x, y, spacing, gauge):
        """Lay out the channels and taps; raise ValueError on a bad geometry."""
        x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        if x.shape != y.shape or x.ndim != 1 or x.size < 2:
            raise ValueError(f"das.fibre_x ({x.size} values) and das.fibre_y ({y.size}) "
                             "must be one vertex each, >= 2 vertices")
        seg = np.hypot(np.diff(x), np.diff(y))
        if np.any(seg <= 0):
            i = int(np.flatnonzero(seg <= 0)[0])
            raise ValueError(f"das.fibre_x[{i + 1}], das.fibre_y[{i + 1}]: vertex repeats the "
                             "previous one; consecutive vertices must differ")
        self.x, self.y, self.spacing, self.gauge = x, y, float(spacing), float(gauge)
        if not self.spacing > 0:
            raise ValueError(f"das.channel_spacing = {spacing!r} m: must be > 0")
        m = self.gauge / self.spacing
        if self.gauge < 2 * self.spacing or abs(m - round(m)) > 1e-9 * m:
            raise ValueError(f"das.gauge_length = {gauge!r} m: must be a whole number >= 2 of "
                             f"das.channel_spacing = {spacing!r} m")
        self.m = int(round(m))
        self.s_vertex = np.concatenate([[0.0], np.cumsum(seg)])
        self.length = float(self.s_vertex[-1])
        n_ch = int(math.floor((self.length - self.gauge) / self.spacing + 1e-9)) + 1
        if n_ch < 1:
            raise ValueError(f"das.gauge_length = {gauge!r} m is longer than the fibre "
                             f"({self.length:.1f} m)")
        self.n_channels = n_ch
        self.tap_s = self.spacing * np.arange(n_ch + self.m)
        self.channel_s = self.tap_s[:n_ch] + 0.5 * self.gauge
        self.tap_xy = self.at(self.tap_s)
        self.channel_xy = self.at(self.channel_s)
        self.channel_tangent = self.tangent(self.channel_s)

    def _segment(self, s):
        return np.clip(np.searchsorted(self.s_vertex, s, side="right") - 1, 0,
                       self.x.size - 2)

    def at(self, s):
        """Return (n, 2) positions at arclengths ``s`` (m)."""
        i = self._segment(s)
        w = (s - self.s_vertex[i]) / (self.s_vertex[i + 1] - self.s_vertex[i])
        return np.column_stack([self.x[i] + w * (self.x[i + 1] - self.x[i]),
                                self.y[i] + w * (self.y[i + 1] - self.y[i])])

    def tangent(self, s):
        """Return (n, 2) unit tangents at arclengths ``s``."""
        i = self._segment(s)
        d = np.column_stack([self.x[i + 1] - self.x[i], self.y[i + 1] - self.y[i]])
        return d / np.hypot(d[:, 0], d[:, 1])[:, None]

    @property
    def line(self):
        """The taps as a :class:`~railvib_ros.chain.line_array.Line` if straight along +x."""
        from railvib_ros.chain import line_array
        if np.ptp(self.y) == 0.0 and np.all(np.diff(self.x) > 0):
            return line_array.Line(self.x[0], self.spacing, self.tap_s.size, self.y[0])
        return None

    def strain_rate(self, v_xy, coupling=1.0):
        """Return ε̇ (n_t, n_ch) 1/s from the tap velocities ``v_xy`` (n_t, n_taps, 2) m/s."""
        n = self.n_channels
        dv = v_xy[:, self.m:self.m + n, :] - v_xy[:, :n, :]
        return coupling * np.einsum("tcd,cd->tc", dv, self.channel_tangent) / self.gauge

    @classmethod
    def from_values(cls, v):
        """Return the fibre of a scenario's ``das.*`` values."""
        return cls(v["das.fibre_x"], v["das.fibre_y"], v["das.channel_spacing"],
                   v["das.gauge_length"])


def _n_taps(v):
    from railvib_ros.chain.hybrid import IMPULSE_SECONDS
    return int(round(IMPULSE_SECONDS * v["simulation.sample_rate"]))


def memory_bytes(fibre, sleeper_x, fs, table_max_frequency):
    """Return (bytes, path) of the DAS response computation for these sleepers.

    Fast path: the kernel transforms (:func:`railvib_ros.chain.line_array.kernel_bytes`) and its
    mobilities; direct: the impulse responses and mobilities of x and y at every tap.
    """
    from railvib_ros.chain import line_array
    from railvib_ros.chain.hybrid import IMPULSE_SECONDS
    n_taps = int(round(IMPULSE_SECONDS * fs))
    n_fe = int(table_max_frequency * n_taps / fs)
    line = fibre.line
    geo = None if line is None else line_array.line_geometry(line, sleeper_x)
    if geo is not None:
        return (line_array.kernel_bytes(geo, n_taps, OFFLINE_BLOCK * n_taps, single=True)
                + 16 * n_fe * geo.n_lags * 2), "line"
    n_pts, n_s = fibre.tap_s.size, np.size(sleeper_x)
    return 2 * n_pts * n_s * (8 * n_taps + 16 * n_fe), "direct"


_DIRECT = "direct sum: the fibre is not straight along the track"


def check_das(v, sleeper_x=None, what="the configured"):
    """Cross-check ``das.*`` (when enabled) before any work; raise ConfigError (one line).

    Geometry (spacing, gauge ≥ 2 spacings and a whole number of them), the rate (the
    model rate over an integer), the reach (every gauge end within
    ``ground.table_max_distance`` of the farthest load point of the straight track) and
    the memory budget of the response computation. ``sleeper_x``: the straight track's
    sleepers (default: the configured uniform track).
    """
    from railvib_ros.config import ConfigError
    if not v["das.enabled"]:
        return None
    try:
        fibre = Fibre.from_values(v)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    k = v["simulation.sample_rate"] / v["das.sample_rate"]
    if abs(k - round(k)) > 1e-9 * k or round(k) < 1:
        raise ConfigError(f"das.sample_rate = {v['das.sample_rate']!r} Hz: must be "
                          f"simulation.sample_rate = {v['simulation.sample_rate']!r} Hz "
                          "divided by a whole number")
    if sleeper_x is None:
        from railvib_ros.track import TrackParams, straight_sleeper_x
        uniform = TrackParams(n_bays=v["track.n_bays"], sleeper_spacing=v["track.sleeper_spacing"])
        sleeper_x = straight_sleeper_x(uniform, v["simulation.laps"])
    sx = np.asarray(sleeper_x, dtype=float)
    rmax = v["ground.table_max_distance"]
    offsets = np.asarray(v["ballast.load_offsets"], dtype=float)
    tx, ty = fibre.tap_xy[:, 0], fibre.tap_xy[:, 1]
    dx = np.maximum(np.abs(tx - sx[0]), np.abs(tx - sx[-1]))
    dy = np.max(np.abs(ty[:, None] - offsets[None, :]), axis=1)
    far = np.hypot(dx, dy)
    if far.max() > rmax:
        i = int(np.argmax(far))
        raise ConfigError(
            f"das.fibre_x/das.fibre_y: the gauge end at x = {tx[i]:g} m, y = {ty[i]:g} m is "
            f"{far[i]:.1f} m from the farthest load point of {what} "
            f"{sx[-1] - sx[0]:.1f} m straight track, beyond ground.table_max_distance = "
            f"{rmax!r} m (raise it to >= {math.ceil(far[i])} m, or shorten the fibre)")
    need, path = memory_bytes(fibre, sx, v["simulation.sample_rate"],
                              v["ground.table_max_frequency"])
    budget = v["das.memory_budget"] * 1e6
    if need > budget:
        raise ConfigError(
            f"das.memory_budget = {v['das.memory_budget']!r} MB: {fibre.n_channels} channels "
            f"(das.channel_spacing = {fibre.spacing:g} m over {fibre.length:.0f} m of fibre, "
            f"{'line fast path' if path == 'line' else _DIRECT}) need {need / 1e6:.0f} MB; "
            "valid: <= the budget (raise das.memory_budget, widen das.channel_spacing or "
            "shorten the fibre)")
    return fibre


class DasModel:
    """Strain rate of the fibre from sleeper forces, with a scenario's ground.

    Parameters
    ----------
    chain : railvib_ros.chain.hybrid.Chain
        The scenario's chain (ground, taper, lead).
    """

    def __init__(self, chain):
        """Check the ``das.*`` values and lay out the fibre."""
        self.chain = chain
        v = self.values = chain.scenario.values
        self.fibre = check_das(dict(v, **{"das.enabled": True}))
        self.fs_model = float(v["simulation.sample_rate"])
        self.fs = float(v["das.sample_rate"])
        self.k = int(round(self.fs_model / self.fs))
        self.coupling = float(v["das.coupling"])
        self.noise_floor = float(v["das.noise_floor"])
        self.seed = int(v["das.seed"])
        self._kernels = {}
        self._respond = None
        self._block_conv = None
        self.path = None
        if self.k > 1:
            from scipy.signal import firwin
            self._fir = firwin(20 * self.k + 1, 0.8 / self.k)
        self.timings = {"kernel": 0.0, "convolve": 0.0}

    @property
    def n_channels(self):
        """Number of channels."""
        return self.fibre.n_channels

    def kernels(self, sleeper_x, load_offsets):
        """Return ``(path, h, geometry)`` of the fibre's taps for a sleeper layout (kept: 2).

        ``"line"``: the fast path's kernel h (n_taps, n_lags, 1), x only (the fibre runs
        along x), and its :class:`~railvib_ros.chain.line_array.LineGeometry`; ``"direct"``: h
        (n_taps, n_s, 2·n_pts), columns x of every tap then y of every tap, geometry None.
        Checks the reach for this layout first (ConfigError).
        """
        import time
        from railvib_ros.chain import coupling
        key = (np.round(np.asarray(sleeper_x, dtype=float), 9).tobytes(),
               np.asarray(load_offsets, dtype=float).tobytes())
        if key in self._kernels:
            return self._kernels[key]
        check_das(dict(self.values, **{"das.enabled": True}), sleeper_x, "this train's")
        t0 = time.perf_counter()
        lead = self.chain.impulse_lead(self.fs_model)
        line = self.fibre.line
        got = None if line is None else self.chain.line_impulse(
            self.fs_model, sleeper_x, load_offsets, line, ("x",))
        if got is not None:
            out = ("line", got[0], got[1])
        else:
            from railvib_ros.chain.hybrid import IMPULSE_SECONDS
            fs = self.fs_model
            n_taps = int(round(IMPULSE_SECONDS * fs))
            f = coupling.impulse_grid(fs, n_taps)
            sel = (f > 0) & (f <= self.chain.scenario.ground.table_max_frequency)
            mob = self.chain._ground_mobility(f[sel], "r")
            hs = []
            for c in ("x", "y"):
                y = np.zeros((f.size, self.fibre.tap_s.size, np.size(sleeper_x)), dtype=complex)
                y[sel] = coupling.direct_sleeper_mobility(mob, sleeper_x, load_offsets,
                                                          self.fibre.tap_xy, int(sel.sum()), c)
                hs.append(coupling.impulse_from_mobility(y, fs, n_taps, self.chain.taper(),
                                                         lead))
            out = ("direct", np.concatenate(hs, axis=2), None)
        self.path = out[0]
        self.timings["kernel"] += time.perf_counter() - t0
        if len(self._kernels) >= 2:
            self._kernels.clear()
        self._kernels[key] = out
        return out

    def strain_from(self, v, path):
        """Return ε̇ (n, n_ch) 1/s from a convolver's output (n, n_pts·n_c) of ``path``.

        The line path has x only (the fibre runs along x): its difference directly,
        without the y of zeros.
        """
        if path == "line":
            f = self.fibre
            n = f.n_channels
            vx = v.reshape(v.shape[0], f.tap_s.size)
            return (vx[:, f.m:f.m + n] - vx[:, :n]) * (
                self.coupling * f.channel_tangent[:, 0] / f.gauge)
        return self.fibre.strain_rate(self.taps_xy(v, path), self.coupling)

    def taps_xy(self, v, path):
        """Return tap velocities (n, n_pts, 2) from a convolver's output (n, n_pts·n_c)."""
        n_pts = self.fibre.tap_s.size
        if path == "line":
            v = v.reshape(v.shape[0], n_pts)
            return np.stack([v, np.zeros_like(v)], axis=2)
        return np.stack([v[:, :n_pts], v[:, n_pts:]], axis=2)

    def _responses(self, sleeper_x, load_offsets):
        """Return a function forces (n_t, n_s) → ε̇ (n_t, n_ch) 1/s, noise-free."""
        from railvib_ros.chain import coupling, line_array
        path, h, geo = self.kernels(sleeper_x, load_offsets)
        if self._respond is not None and self._respond[0] is h:
            return self._respond[1]                  # the kernel's transform, once
        lead = self.chain.impulse_lead(self.fs_model)
        if path == "line":
            conv = line_array.LineConvolver(h, geo, block=OFFLINE_BLOCK * h.shape[0],
                                            single=True)

            def respond(forces):
                return self.strain_from(conv.convolve(forces, lead)[:, :, 0], path)
        else:
            def respond(forces):
                return self.strain_from(coupling.convolve_blocks(forces, h, lead), path)
        self._respond = (h, respond)
        return respond

    def strain_rate_model(self, forces, sleeper_x, load_offsets):
        """Return ε̇ (n_t, n_ch) 1/s at the model rate, noise-free, of forces (n_t, n_s)."""
        import time
        respond = self._responses(sleeper_x, load_offsets)
        t0 = time.perf_counter()
        out = respond(np.asarray(forces, dtype=float))
        self.timings["convolve"] += time.perf_counter() - t0
        return out

    def decimate(self, x, i0):
        """Return ``(j0, y)``: ``x`` (n, n_ch) starting at model sample ``i0``, at das rate.

        Zero-phase FIR, output sample j at model sample j·k: linear and independent of
        how a record is cut (a train's part added to the site's timeline at its place).
        """
        if self.k == 1:
            return int(i0), x
        from scipy.signal import oaconvolve
        half = (self._fir.size - 1) // 2
        y = oaconvolve(x, self._fir[:, None], axes=0)        # model samples i0 − half …
        first = i0 - half
        j0 = -(-first // self.k)
        return j0, y[j0 * self.k - first::self.k]

    def noise(self, start, n):
        """Return the interrogator noise (n, n_ch) 1/s of output samples [start, start + n)."""
        out = np.zeros((n, self.n_channels))
        if self.noise_floor == 0.0 or n == 0:
            return out
        sigma = self.noise_floor * math.sqrt(0.5 * self.fs)
        c0, c1 = start // NOISE_CHUNK, (start + n - 1) // NOISE_CHUNK
        for c in range(c0, c1 + 1):
            rng = np.random.default_rng([self.seed, c])
            chunk = rng.standard_normal((NOISE_CHUNK, self.n_channels)) * sigma
            a, b = max(start, c * NOISE_CHUNK), min(start + n, (c + 1) * NOISE_CHUNK)
            out[a - start:b - start] = chunk[a - c * NOISE_CHUNK:b - c * NOISE_CHUNK]
        return out

    def record(self, forces, sleeper_x, load_offsets):
        """Return ε̇ (n_out, n_ch) 1/s at das rate, with noise, of one force record."""
        j0, y = self.decimate(self.strain_rate_model(forces, sleeper_x, load_offsets), 0)
        y = y[max(0, -j0):]                   # the FIR's ringing before t = 0: not recorded
        return y + self.noise(0, y.shape[0])


class DasStream:
    """The fibre's strain rate block by block from streamed force blocks (live).

    The same samples as :meth:`DasModel.record` of the whole record (test_das), as far as
    that record reaches: force block k in, the strain rate of every output sample whose
    inputs are all in out (the convolution's ``lead`` and, with decimation, the FIR's half
    length later), noise included. After the last force block :meth:`flush` feeds zero
    force until the whole response is out.

    Parameters
    ----------
    model : DasModel
    sleeper_x, load_offsets : the pass-by's layout
    block_length : int
        Largest force block, samples.
    """

    def __init__(self, model, sleeper_x, load_offsets, block_length):
        """Make the block convolver of the layout (the fast path where it applies)."""
        from railvib_ros import stream
        from railvib_ros.chain import line_array
        self.model = m = model
        self.path, h, geo = m.kernels(sleeper_x, load_offsets)
        kept = m._block_conv
        if kept is None or kept[0] is not h or kept[1].block_length < block_length:
            # the kernel's transforms once per layout: each pass-by a twin in zero state
            kept = m._block_conv = (h, line_array.LineBlockConvolver(h, geo, block_length,
                                                                     single=True)
                                    if self.path == "line"
                                    else stream.SparseBlockConvolver(h, block_length))
        self.conv = kept[1].twin()
        self.block_length = int(block_length)
        self.n_taps = h.shape[0]
        self.lead = m.chain.impulse_lead(m.fs_model)
        self.half = 0 if m.k == 1 else (m._fir.size - 1) // 2
        self._pushed = 0                               # force samples in
        self._buf = np.zeros((0, m.n_channels))         # model-rate ε̇ not yet decimated
        self._buf0 = 0                                  # its first model sample
        self.next_out = 0                               # next output sample (das rate)

    def process(self, block):
        """Push a force block (n_b, n_s) N; return ``(j0, ε̇ (n, n_ch))`` 1/s at das rate."""
        m = self.model
        v = self.conv.process(np.asarray(block, dtype=float))
        n_b = v.shape[0]
        eps = m.strain_from(v, self.path)
        first = self._pushed - self.lead                 # model sample of eps[0]
        self._pushed += n_b
        if first < 0:                                    # before t = 0: not in the record
            eps, first = eps[-first:], 0
        if self._buf.shape[0] == 0:
            self._buf0 = first
        self._buf = np.concatenate([self._buf, eps])
        return self._emit()

    def prepare(self):
        """Do the next block's work that needs no new input (after publishing this one)."""
        if hasattr(self.conv, "prepare"):
            self.conv.prepare()

    def _emit(self):
        m = self.model
        end = self._buf0 + self._buf.shape[0]            # model samples known: [.., end)
        # output j needs model samples up to j·k + half
        last = (end - 1 - self.half) // m.k
        j0 = self.next_out
        if last < j0:
            return j0, np.zeros((0, m.n_channels))
        if m.k == 1:
            y = self._buf[j0 - self._buf0:last + 1 - self._buf0]
        else:
            fir = m._fir
            lo = j0 * m.k - self.half                    # first model sample needed
            pad = max(0, self._buf0 - lo)                # before t = 0: zero
            x = np.concatenate([np.zeros((pad, m.n_channels)),
                                self._buf[max(0, lo - self._buf0):]])
            idx = np.arange(last + 1 - j0) * m.k          # window j starts at j·k − half
            win = np.lib.stride_tricks.sliding_window_view(x, fir.size, axis=0)
            y = np.einsum("jcl,l->jc", win[idx], fir[::-1])
        self.next_out = last + 1
        keep = self.next_out * m.k - self.half           # earliest sample still needed
        if keep > self._buf0:
            self._buf = self._buf[keep - self._buf0:]
            self._buf0 = keep
        return j0, y + m.noise(j0, y.shape[0])

    def remaining(self):
        """Return the zero-force samples that :meth:`flush` feeds (the whole response)."""
        return self.n_taps - 1 - self.lead + self.half + self.model.k

    def flush(self):
        """Feed zero force until the whole response is out; return ``(j0, ε̇)``."""
        n_s = self.conv.n_sleepers
        outs, j0 = [], self.next_out
        left = self.remaining()
        while left > 0:
            n = min(left, self.block_length)
            outs.append(self.process(np.zeros((n, n_s)))[1])
            left -= n
        return j0, np.concatenate(outs) if outs else np.zeros((0, self.model.n_channels))


class Waterfall:
    """The last ``seconds`` of a strain-rate stream as an image (rows: time, columns: channels).

    Each row is the rms over ``row_seconds`` of each channel group (at most
    ``max_columns`` columns: neighbouring channels merged by their rms), in dB re
    1e-9 1/s mapped linearly from ``db_range`` to 0 … 255 (mono8); the newest row at the
    bottom. For Foxglove's Image panel (``das/waterfall``, sensor_msgs/Image).
    """

    def __init__(self, n_channels, fs, seconds=10.0, row_seconds=0.02, max_columns=500,
                 db_range=(40.0, 140.0)):
        """Hold ``seconds`` of rows, all at the bottom of the range."""
        self.n_channels, self.fs = int(n_channels), float(fs)
        self.per_row = max(1, int(round(row_seconds * self.fs)))
        self.group = max(1, -(-self.n_channels // int(max_columns)))
        self.n_cols = -(-self.n_channels // self.group)
        self.n_rows = max(1, int(round(seconds / (self.per_row / self.fs))))
        self.db_range = tuple(float(x) for x in db_range)
        self.rows = np.zeros((self.n_rows, self.n_cols), dtype=np.uint8)
        self._acc = np.zeros((0, self.n_channels))

    def push(self, eps):
        """Add samples (n, n_channels) 1/s; return the rows completed."""
        self._acc = np.concatenate([self._acc, np.asarray(eps, dtype=float)])
        n_new = self._acc.shape[0] // self.per_row
        if n_new == 0:
            return 0
        x = self._acc[:n_new * self.per_row]
        self._acc = self._acc[n_new * self.per_row:]
        ms = np.mean(x.reshape(n_new, self.per_row, self.n_channels) ** 2, axis=1)
        pad = self.n_cols * self.group - self.n_channels
        ms = np.pad(ms, ((0, 0), (0, pad)))
        n_in = np.minimum(self.group, self.n_channels - np.arange(self.n_cols) * self.group)
        ms = ms.reshape(n_new, self.n_cols, self.group).sum(axis=2) / n_in
        db = 10.0 * np.log10(np.maximum(ms, 1e-300) / 1e-18)       # dB re 1e-9 1/s
        lo, hi = self.db_range
        row = np.clip(np.round((db - lo) / (hi - lo) * 255.0), 0, 255).astype(np.uint8)
        n_new = min(n_new, self.n_rows)
        self.rows = np.concatenate([self.rows[n_new:], row[-n_new:]])
        return n_new

    def image(self):
        """Return the image (n_rows, n_cols) uint8: newest row last."""
        return self.rows.copy()


def require_dascore():
    """Raise ImportError (one line, naming the extra) if dascore is not installed."""
    try:
        import dascore  # noqa: F401
    except ImportError:
        raise ImportError("das.enabled: true needs dascore (pip install 'railvib_ros[das]')"
                          ) from None


def predict_das(scenario, chain=None):
    """Return the dascore Patch of a pass-by scenario's fibre (``stream.excitation`` forces).

    The unwindowed force record of the excitation (the one ``velocity.npz`` holds), its
    strain rate at ``das.sample_rate`` with the interrogator noise, time 0 at
    ``site.start_time``.
    """
    from railvib_ros.chain import hybrid
    scn = hybrid.load(scenario)
    chain = chain or hybrid.Chain(scn)
    rec = chain.force_record(scn.stream.excitation)
    model = DasModel(chain)
    data = model.record(rec.forces, rec.sleeper_x, rec.load_offsets)
    return das_patch(data, model.fibre, model.fs, scn.values["site.start_time"], scn)


class SiteDas:
    """The fibre of a continuous site (``railvib_site``): every train, the interrogator noise.

    Built before the site is computed, it checks the ``das.*`` values against every train's
    straight track (the reach) and the record's memory (``duration`` × ``das.sample_rate`` ×
    channels, float32, plus the kernels) against ``das.memory_budget``: a ConfigError (one
    line) before any work. :meth:`patch` then gives each train's strain rate (the forces of
    :func:`railvib_ros.site.world.train_forces`, tapered as the site's are, zero-padded by
    ``IMPULSE_SECONDS``: its whole tail) added at its place on the site's timeline
    (decimated at the absolute sample phase), plus the noise.

    Parameters
    ----------
    world : railvib_ros.site.world.SiteWorld
        The site's world (scenario, trains, shared support, straight-track geometries).
    """

    def __init__(self, world, record=True):
        """Check the fibre against every train geometry and the memory budget.

        ``record`` False (the live stream, :mod:`railvib_ros.nodes._site_world`): no whole
        record is held, the budget is checked against the kernels only.
        """
        from railvib_ros.config import ConfigError
        self.world = world
        v = world.scenario.values
        self.model = DasModel(world.base)
        geoms = list(world._geometries.values())
        kernel = 0.0
        for xs in geoms:
            check_das(dict(v, **{"das.enabled": True}), xs, "a train's")
            kernel = max(kernel, memory_bytes(self.model.fibre, xs, self.model.fs_model,
                                              v["ground.table_max_frequency"])[0])
        self.n_out = int(round(world.duration * self.model.fs))
        need = 4.0 * self.n_out * self.model.n_channels * bool(record) + kernel
        if need > v["das.memory_budget"] * 1e6:
            raise ConfigError(
                f"das.memory_budget = {v['das.memory_budget']!r} MB: the site's DAS record "
                f"({world.duration:g} s x {self.model.fs:g} Hz x {self.model.n_channels} "
                f"channels, float32) and kernels need {need / 1e6:.0f} MB; valid: <= the "
                "budget (raise das.memory_budget, shorten --duration or the fibre)")

    def train_part(self, k):
        """Return ``(j0, ε̇ (n, n_ch) float32)`` 1/s: train ``k`` alone, from output sample j0.

        Its forces (:func:`railvib_ros.site.world.train_forces`, zero-padded by
        ``IMPULSE_SECONDS``: the whole tail) through the fibre's kernel, decimated at the
        absolute sample phase of its start on the site's timeline; no noise.
        """
        from railvib_ros.site import world as site
        from railvib_ros.chain import hybrid
        w, m = self.world, self.model
        tr = w.trains[k]
        tapered, rec, _ = site.train_forces(w.scenario, tr, w.shared)
        pad = int(round(hybrid.IMPULSE_SECONDS * rec.fs))
        forces = np.concatenate([tapered, np.zeros((pad, tapered.shape[1]))])
        eps = m.strain_rate_model(forces, rec.sleeper_x, rec.load_offsets)
        j0, y = m.decimate(eps, int(round(tr.time * m.fs_model)))
        return j0, np.asarray(y, dtype=np.float32)

    def patch(self, progress=None):
        """Return the site's dascore Patch (time 0 at ``site.start_time``)."""
        w, m = self.world, self.model
        out = np.zeros((self.n_out, m.n_channels), dtype=np.float32)
        for k, tr in enumerate(w.trains):
            if progress is not None:
                progress(min(0.99, tr.time / w.duration),
                         f"DAS: train {k + 1}/{len(w.trains)}")
            j0, y = self.train_part(k)
            a, b = max(j0, 0), min(j0 + y.shape[0], self.n_out)
            if a < b:
                out[a:b] += y[a - j0:b - j0]
        out += m.noise(0, self.n_out)
        scn = w.scenario
        return das_patch(out, m.fibre, m.fs, scn.values["site.start_time"], scn)


def das_patch(data, fibre, fs, start_time, scenario=None, t0=0.0):
    """Return a dascore Patch (time × distance) of strain rate ``data`` (n_t, n_ch) 1/s.

    ``distance`` is the channel's arclength along the fibre (m); the channel positions
    (x, y in the track frame) are coordinates on ``distance``; the attributes carry the
    gauge length, the units and (``scenario``) the name and physics digest of the
    configuration.
    """
    import dascore as dc
    t_start = np.datetime64(start_time.replace("Z", ""), "ns") + np.timedelta64(
        int(round(t0 * 1e9)), "ns")
    time = t_start + (np.arange(data.shape[0]) * (1e9 / fs)).astype("timedelta64[ns]")
    coords = {"time": time, "distance": fibre.channel_s,
              "x": ("distance", fibre.channel_xy[:, 0]),
              "y": ("distance", fibre.channel_xy[:, 1])}
    attrs = {"data_type": "strain_rate", "data_units": "1/s", "distance_units": "m",
             "gauge_length": float(fibre.gauge),
             "instrument_id": "railvib_ros DAS model", "tag": "railvib_das"}
    if scenario is not None:
        attrs["railvib_scenario"] = scenario.name
        # the digest only: a multi-line string (the YAML) breaks DASDAE's index; the
        # configuration itself is written beside (das_config.yaml)
        attrs["railvib_digest"] = scenario.physics_digest
    return dc.Patch(data=np.asarray(data, dtype=np.float32), coords=coords,
                    dims=("time", "distance"), attrs=attrs)


def write_das(patch, out_dir, png=True, scenario=None):
    """Write ``out_dir``/das.h5 (DASDAE, dascore), das_waterfall.png, das_config.yaml.

    Returns the paths written (``scenario``: its YAML as das_config.yaml).
    """
    import os
    import dascore as dc
    path = os.path.join(out_dir, "das.h5")
    if os.path.exists(path):
        os.remove(path)             # DASDAE appends to an existing file
    dc.write(patch, path, "DASDAE")
    paths = [path]
    if scenario is not None:
        with open(os.path.join(out_dir, "das_config.yaml"), "w") as fh:
            fh.write(scenario.to_yaml())
        paths.append(os.path.join(out_dir, "das_config.yaml"))
    if png:
        note = waterfall_png(patch, os.path.join(out_dir, "das_waterfall.png"))
        if note is None:
            paths.append(os.path.join(out_dir, "das_waterfall.png"))
    return paths


def waterfall_png(patch, path):
    """Draw the patch's waterfall (dascore's) into ``path``; return None or why not."""
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return "matplotlib is not installed: no das_waterfall.png"
    fig, ax = plt.subplots(figsize=(9, 5))
    patch.transpose("distance", "time").viz.waterfall(ax=ax, scale=0.5)
    ax.set_title("DAS strain rate (1/s), channel arclength (m) vs time")
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return None
