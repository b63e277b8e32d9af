"""The ground mobility table: Y(f, r) on a grid of frequencies and distances, interpolated.

:class:`MobilityTable` (``MobilityTable.build``) evaluates :class:`LayeredGround` on the
grid, or reads it from the on-disk cache (:data:`TABLE`, keyed by the ground's digest, the
grids, the load diameter and the components), and interpolates it in distance and
frequency in log-magnitude and unwrapped phase.
"""

import dataclasses

import numpy as np

from railvib_ros.ground import _kernels as _k
from railvib_ros.ground.layered import (COMPONENTS, LayeredGround, _as_1d,
                                        _check_component, _check_finite_positive)
from railvib_ros.io import cache as _cache

__all__ = ["MobilityTable", "TABLE"]

TABLE = _cache.Computation("MobilityTable", 1)
"""The on-disk entries of :meth:`MobilityTable.build` (the ground's version is in its digest)."""


def _unwrap_along(y, x, axis, live_floor=1e-4):
    """Unwrapped phase of ``y`` along ``axis`` after removing a reference propagation phase.

    np.unwrap picks each increment nearest 0, which fails when a propagating wave turns
    the phase by close to π per step (≈ 3 rad per 0.2 m at 250 Hz on the soft ground, and
    ≈ 2πr/c per Hz along frequency at large r).  The reference slope (a wavenumber along
    distance, a delay along frequency) is estimated from the table itself: the circular
    mean of the step-to-step phase increments, over the samples within 80 dB of the
    largest.  The residual phase is unwrapped and the reference added back, so the result
    is the full unwrapped phase.

    Parameters
    ----------
    y : complex ndarray
    x : (n,) ndarray, the coordinate along ``axis`` (m or Hz)
    axis : int

    Returns
    -------
    phase : ndarray, like ``y``, rad
    """
    ym = np.moveaxis(y, axis, -1)
    if ym.shape[-1] < 2:
        return np.moveaxis(np.angle(ym), -1, axis)
    mag = np.abs(ym)
    live = mag >= live_floor * mag.max(axis=-1, keepdims=True)
    z = ym[..., 1:] * np.conj(ym[..., :-1])
    w = (live[..., 1:] & live[..., :-1]) / np.maximum(np.abs(z), _TINY)
    step = np.diff(x)
    slope = np.angle(np.sum(w * z, axis=-1)) / np.median(step)       # rad per unit x
    demod = np.unwrap(np.angle(ym * np.exp(-1j * slope[..., None] * x)), axis=-1)
    return np.moveaxis(demod + slope[..., None] * x, -1, axis)


def _edge_nodes(a, d):
    """Extra table radii around the disc edge r = a, where Y(r) has a kink.

    Both the magnitude and the phase have a (r - a) log|r - a| singularity at the edge; a
    node at r = a and two at a ± a/6 confine it, so that the piecewise cubic does not
    spread it over a whole 0.2 m interval.
    """
    nodes = np.array([a - a / 6.0, a, a + a / 6.0])
    return nodes[(nodes > d[0]) & (nodes < d[-1])]


def _interp_polar(x, logmag, phase, xq, axis):
    """Interpolate log-magnitude and unwrapped phase along ``axis`` (monotone cubic).

    PCHIP rather than a C² spline: the phase and magnitude have a kink at the disc edge
    (the loaded area moves nearly in phase, outside it the wave propagates) and a spline
    rings around it; PCHIP halved the phase error there in the table tests.
    """
    from scipy.interpolate import PchipInterpolator
    lm = PchipInterpolator(x, logmag, axis=axis)(xq)
    ph = PchipInterpolator(x, phase, axis=axis)(xq)
    return np.exp(lm + 1j * ph)


_TINY = 1e-300


@dataclasses.dataclass(frozen=True, eq=False)
class MobilityTable:
    """Precomputed transfer mobility on a (frequency, distance) grid, with interpolation.

    Made by :meth:`build` (which validates, computes or reads the arrays); every array is
    read-only.

    Attributes
    ----------
    ground : LayeredGround
    freqs : (n_f,) Hz
    distances : (n_d,) m
    load_diameter : float, m
    components : tuple of {"z", "r"}
        Components tabulated, in the order asked for.
    component_values : dict component → complex (n_f, n_d), m/(s·N), e^{+iωt}
    nodes : (n_nodes,) m
        The interpolation nodes: ``distances`` and the extra nodes at the disc edge, sorted.
    logmag, phase : dict component → (n_f, n_nodes)
        log|Y| minus the log of the static disc-load profile, and the unwrapped phase (rad),
        at ``nodes``.
    interpolants : dict component → (PchipInterpolator, PchipInterpolator)
        Of ``logmag`` and ``phase`` in distance (axis 1).
    key : str
        Digest of ground, grids, load diameter, components and algorithm versions.
    from_cache : bool
    values : complex (n_f, n_d), m/(s·N)
        The first component's table (the vertical by default): a property.

    Notes
    -----
    Interpolation is of log|Y| and of the unwrapped phase separately (never of real and
    imaginary parts), by monotone cubics (PCHIP); |Y| is first divided by the static disc-load
    profile (which carries the kink at the disc edge).  Unwrapping removes a reference
    propagation phase estimated from the table (see ``_unwrap_along``), which is what
    makes the 0.2 m grid usable at 250 Hz on the soft ground where the phase turns by
    ~3 rad per step.  Extra nodes at the disc edge r = d/2 (and d/2 ± d/12), where Y(r)
    has a kink, are computed with the table and used for interpolation only.  The radial
    component is divided by its static profile S(r) = r/(2πa²) inside the disc, 1/(2πr)
    outside (kink at r = a; zero at r = 0, where the ratio is taken at r = 1e-3 a, so
    that the interpolated Y_r(0) is exactly 0).

    Accuracy against direct evaluation at off-grid points (worst case, midpoints), where
    |Y| is within 40 dB of the driving point, soft ground, 0.2 m / 0.5 Hz grid: ≤ 0.11 dB
    and ≤ 0.4° up to 100 Hz, 0.23 dB / 1.6° at 150 Hz, 0.6 dB / 2° at 175 Hz, 4 dB / 20° at
    250 Hz (the 0.45 m Rayleigh wavelength sampled at 2.2 points).  A 0.1 m grid gives
    ≤ 0.3 dB / 1° up to 200 Hz and 1.5 dB / 6° at 250 Hz.  Pinned in
    ``test/test_ground_table.py``.
    """

    ground: LayeredGround
    freqs: np.ndarray
    distances: np.ndarray
    load_diameter: float
    components: tuple
    component_values: dict = dataclasses.field(repr=False)
    nodes: np.ndarray = dataclasses.field(repr=False)
    logmag: dict = dataclasses.field(repr=False)
    phase: dict = dataclasses.field(repr=False)
    interpolants: dict = dataclasses.field(repr=False)
    key: str = ""
    from_cache: bool = False

    @property
    def values(self):
        """The first component's table, complex (n_f, n_d), m/(s·N)."""
        return self.component_values[self.components[0]]

    @classmethod
    def build(cls, ground, freqs, distances=None, load_diameter=0.6, cache=True,
              components=("z",)):
        """Validate, then compute the table or read it from the on-disk cache.

        Parameters
        ----------
        ground : LayeredGround
        freqs : (n_f,) array_like, Hz
            Strictly increasing, > 0.
        distances : (n_d,) array_like, m
            Strictly increasing, ≥ 0; default 0–100 m every 0.2 m (paper §3).
        load_diameter : float, m
        cache : bool
            Read/write the on-disk cache (:mod:`railvib_ros.io.cache`), keyed by
            :attr:`key`.
        components : tuple of {"z", "r"}
            Components tabulated (see :meth:`LayeredGround.receptance`); several come from
            one stiffness solve.  Default ("z",), the vertical.

        Returns
        -------
        MobilityTable

        Examples
        --------
        >>> import math
        >>> from railvib_ros.ground import Layer, LayeredGround, MobilityTable
        >>> g = LayeredGround([Layer(math.inf, 700.0, 350.0, 2000.0, 0.1)])
        >>> t = MobilityTable.build(g, [10.0, 20.0], distances=[0.0, 1.0, 2.0], cache=False)
        >>> t.values.shape, t.mobility([0.5]).shape
        ((2, 3), (2, 1))
        """
        if not isinstance(ground, LayeredGround):
            raise ValueError(f"ground = {ground!r} must be a LayeredGround")
        d = np.arange(0.0, 100.2, 0.2) if distances is None else distances
        f = _as_1d("freqs", freqs, "Hz", allow_zero=False)
        d = _as_1d("distances", d, "m", allow_zero=True)
        for name, a in (("freqs", f), ("distances", d)):
            if a.size > 1 and np.any(np.diff(a) <= 0):
                raise ValueError(f"{name} must be strictly increasing")
        f.flags.writeable = False
        d.flags.writeable = False
        ld = _check_finite_positive("load_diameter", load_diameter, "m")
        comps = components
        if (isinstance(comps, str) or not comps
                or any(not isinstance(c, str) or c not in COMPONENTS for c in comps)
                or len(set(comps)) != len(comps)):
            raise ValueError(f"components = {comps!r} must be a non-empty tuple of distinct "
                             f"values from {COMPONENTS}")
        comps = tuple(comps)
        ground._check_inputs(f, d, ld)
        # extra interpolation nodes at the disc edge (see Notes), not part of ``values``
        edge = np.array([e for e in _edge_nodes(0.5 * ld, d) if not np.any(np.isclose(d, e))])
        # the vertical-only key is the one of earlier versions (their caches stay valid)
        inputs = (ground.digest(), f, d, ld, edge) + (() if comps == ("z",) else comps)

        d_all = np.concatenate([d, edge])
        order = np.argsort(d_all, kind="stable")
        d_all = d_all[order]
        a = 0.5 * ld
        r_eps = 1e-3 * a                                # stands for r = 0 in the radial ratio

        def compute():
            n_all = d_all.size
            radii = np.concatenate([d, edge] + ([[r_eps]] if "r" in comps else []))
            f_, r_, a_ = ground._check_inputs(f, radii, ld)
            ys = ground._receptances(f_, r_, a_, comps)
            out = {}
            for c, y in zip(comps, ys):
                y = (2j * np.pi * f)[:, None] * y
                y_all = y[:, :n_all][:, order]
                if c == "z":
                    # the disc edge (r = d/2) puts a logarithmic kink in |Y(r)| at every
                    # frequency (the quasi-static, large-k part of the response): dividing
                    # by the static disc profile removes it before interpolating
                    shape = np.log(_k.static_disc_displacement(d_all, a))
                else:
                    # u_r ∝ r at small r and has a kink at the edge: divide by the static
                    # profile; at r = 0 (0/0) use the ratio at r_eps
                    y_all = np.where(d_all[None, :] == 0.0, y[:, -1:], y_all)
                    shape = np.log(_k.static_disc_radial(np.where(d_all == 0.0, r_eps, d_all),
                                                         a))
                # derived arrays are cached too, so that a cache hit costs one file read
                out[f"values_{c}"] = y[:, :d.size]
                out[f"logmag_{c}"] = np.log(np.maximum(np.abs(y_all), _TINY)) - shape[None, :]
                out[f"phase_{c}"] = _unwrap_along(y_all, d_all, axis=1)
            if comps == ("z",):   # the layout of earlier versions' cache files
                out = {"values": out["values_z"], "logmag": out["logmag_z"],
                       "phase": out["phase_z"]}
            return out
        arrays, hit, key = TABLE.load_or_compute(
            inputs, compute, enabled=cache,
            what=f"computing the ground mobility table ({f.size} frequencies x "
                 f"{d.size} distances)")

        def arr(name, c):
            x = np.asarray(arrays[name if comps == ("z",) else f"{name}_{c}"])
            x.flags.writeable = False
            return x
        from scipy.interpolate import PchipInterpolator
        logmag = {c: arr("logmag", c) for c in comps}
        phase = {c: arr("phase", c) for c in comps}
        d_all.flags.writeable = False
        return cls(ground=ground, freqs=f, distances=d, load_diameter=ld, components=comps,
                   component_values={c: arr("values", c) for c in comps}, nodes=d_all,
                   logmag=logmag, phase=phase,
                   interpolants={c: (PchipInterpolator(d_all, logmag[c], axis=1),
                                     PchipInterpolator(d_all, phase[c], axis=1))
                                 for c in comps},
                   key=key, from_cache=hit)

    def mobility(self, radii, freqs=None, component="z"):
        """Interpolated transfer mobility.

        Parameters
        ----------
        radii : (n_r,) array_like, m
            Within [distances[0], distances[-1]].
        freqs : (n_f2,) array_like, Hz, optional
            Within [freqs[0], freqs[-1]]; default: the table frequencies (no
            interpolation in frequency).
        component : {"z", "r"}
            One of the table's :attr:`components`.

        Returns
        -------
        Y : complex ndarray (n_f, n_r) or (n_f2, n_r), m/(s·N), e^{+iωt}
        """
        _check_component(component)
        if component not in self.components:
            raise ValueError(f"component = {component!r} is not tabulated: table components "
                             f"are {self.components} (build the table with components="
                             f"{tuple(self.components) + (component,)!r})")
        r = _as_1d("radii", radii, "m", allow_zero=True)
        d = self.distances
        if r.min() < d[0] or r.max() > d[-1] * (1.0 + 1e-12):
            raise ValueError(f"radii must lie in [{float(d[0])!r}, {float(d[-1])!r}] m (table "
                             f"distances), got [{float(r.min())!r}, {float(r.max())!r}]")
        if d.size == 1:
            y = np.repeat(self.component_values[component], r.size, axis=1)
        else:
            rq = np.minimum(r, d[-1])
            lm, ph = self.interpolants[component]
            y = np.exp(lm(rq) + 1j * ph(rq))
            static = (_k.static_disc_displacement if component == "z"
                      else _k.static_disc_radial)
            y *= static(rq, 0.5 * self.load_diameter)[None, :]
        if freqs is None:
            return y
        f2 = _as_1d("freqs", freqs, "Hz", allow_zero=False)
        ft = self.freqs
        if f2.min() < ft[0] * (1 - 1e-12) or f2.max() > ft[-1] * (1 + 1e-12):
            raise ValueError(f"freqs must lie in [{float(ft[0])!r}, {float(ft[-1])!r}] Hz "
                             f"(table frequencies), got [{float(f2.min())!r}, "
                             f"{float(f2.max())!r}]")
        if ft.size == 1:
            return np.repeat(y, f2.size, axis=0)
        logmag = np.log(np.maximum(np.abs(y), _TINY))
        phase = _unwrap_along(y, ft, axis=0)
        return _interp_polar(ft, logmag, phase, np.clip(f2, ft[0], ft[-1]), axis=0)
