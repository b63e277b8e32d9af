"""Layered ground: surface receptance/mobility of a layered half-space (paper §3, §4.1).

Model
-----
Horizontally layered, isotropic, hysteretically damped ground (complex Lamé constants
λ(1+iη), μ(1+iη)) over a homogeneous half-space; Kausel & Roësset (1981) direct
stiffness matrices for P-SV waves in the wavenumber domain (layer 4x4, half-space
2x2), condensed to the surface and inverted for the vertical surface compliance
ĝ(k, ω).  The vertical load is a uniform pressure over a disc of diameter d
(default 0.6 m, paper §3); the response is the vertical surface displacement at
radius r from the disc centre (``component="z"``) or the radial one (``component="r"``,
positive away from the disc centre, from the off-diagonal compliance of the same solve).
Time convention e^{+iωt}: a harmonic quantity is Re{X e^{+iωt}}; vertical displacement
and force are positive downward (compression); radial displacement positive outward, so
that the static half-space gives Boussinesq's u_r = -(1-2ν)P/(4πGr) (inward).

Hankel transform and how the wavenumber integral is done
--------------------------------------------------------
For a unit total force,

    H(r, ω) = 1/(2π) ∫₀^∞ ĝ(k, ω) L(k) J0(kr) k dk,   L(k) = 2 J1(ka)/(ka), a = d/2.

* **Static subtraction.** At large k the response is quasi-static and sees only the
  top layer: k ĝ → C = (1-ν₁)/G₁* (Boussinesq).  The integrand is split as
  (k ĝ - C) L J0 + C L J0; the second part integrates in closed form to the static
  disc-load displacement (elliptic integrals).  The remainder decays like
  (kₛ/k)² (ka)^{-3/2} (plus e^{-2kh} layer terms), so the integral can be truncated at
  k_max(f) = max(k_max_layer/h_min, k_max_disc/a, k_max_factor·ω/cₛ,min).
* **Contour.** Real axis.  With hysteretic damping η > 0 every pole (Rayleigh and
  guided modes) and branch point (kₚ, kₛ of the half-space) lies off the real axis at
  a distance ≈ ηk/2, so the integrand is smooth on the axis; no contour deformation
  is needed provided the step is small against ηk/2.  η = 0 would put the poles on the
  path; it is rejected (``min_loss_factor``) rather than silently shifted, because the
  answer would then depend on an arbitrary numerical shift.  The layers' own
  vertical wavenumbers enter only through even functions (no branch cut).
* **Grid.** Nodes equally spaced in
  t(k) = asinh(k/k₀)/β + k/Δk_far + k_knee (1/Δk - 1/Δk_far) asinh(k/k_knee):
  spacing ≈ βk at small k (β = ``rel_step_per_eta``·η_min, so a pole of half-width
  ηk/2 gets several nodes whatever the frequency), Δk = ``step_phase``/``max_radius``
  up to the knee k_knee = ``tail_start``·ω_max/cₛ,min past the slowest pole (J0(kr)
  advances by at most ``step_phase`` rad per node at the largest radius) and Δk_far
  beyond, where the integrand is smooth.  The trapezoid rule in t is used; t(k) is odd
  and analytic, so k = 0 is not a spurious end point.  The grid does not depend on the
  frequency of a row (only on the lowest and highest frequency requested), so the
  matrix Q = w L J0(k r)/(2π) is computed once and each frequency costs one row of a
  matrix product.
* **Two grids.** ĝ varies on scales ηk/2 and 1/h, far longer than the J0(kr) period at
  100 m, so it is evaluated on a coarser grid of the same form (``compliance_step``,
  relative step beyond the knee) and interpolated (4-point Lagrange) onto the Bessel
  grid; the interpolation matrix is folded into Q.  Past each frequency block's own
  last pole ĝ is evaluated only at nodes a relative ``tail_ratio`` apart and
  interpolated.  Each block of frequencies uses the prefix of the grid up to its own
  k_max(f).
* **Radial component.** u_r = 1/(2π) ∫ û L J1(kr) k dk with û the off-diagonal
  surface compliance (:func:`_ground_kernels.surface_compliances`); k û → -C_r =
  -(1-2ν₁)/(2G₁*), subtracted and added back through the closed-form static disc
  profile -C_r S(r) (S = r/(2πa²) inside, 1/(2πr) outside).  Same grids, same tail
  thinning, same interpolation; J1(kr) has the period of J0(kr), so the step and the
  aliasing distance below hold unchanged.
* **Large-r oscillation.** The J0(kr) oscillation is resolved by the step (not by an
  asymptotic or Filon rule); the trapezoid sum aliases the response at distance
  2π/Δk - r (≥ 500 m below the knee, ≥ 84 m of smooth near-field content beyond it),
  where the field is negligible.
  Radii beyond ``max_radius`` are rejected.

Accuracy (pinned in test/test_ground_*.py)
------------------------------------------
* Doubling every upper limit and halving every step changes H by < 2e-5 |H(0)| for
  0 ≤ r ≤ 100 m, 1–250 Hz, i.e. < 0.1 dB and < 1° wherever |H(r)| is within 80 dB of the
  driving point.  Further out (e.g. 30 m at 250 Hz on the soft ground, 135 dB below
  the driving point) the relative error is not controlled: the absolute error floor
  (≤ 2e-5 |H(0)|) exceeds such values, which carry no weight in any sum over load
  points.
* Against scipy.integrate.quad of the same integral: < 1e-6 |H(0)| (bench/bench_ground.py).
* Frequencies must be > 0 (mobility is 0 at 0 Hz; use e.g. 0.1 Hz for the static limit).

References: Kausel & Roësset, Bull. Seismol. Soc. Am. 71 (1981) 1743–1761;
Triepaischajonsak & Thompson, J. Sound Vib. 335 (2015) 147–173 (§3, §4.1, Table 1–2).
"""

import dataclasses
import math

import numpy as np

from railvib_ros.ground import _kernels as _k
from railvib_ros.io import cache as _cache

__all__ = ["ALGORITHM_VERSION", "Layer", "Quadrature", "COMPONENTS", "LayeredGround",
           "equivalent_support", "cached_equivalent_support", "SUPPORT"]

ALGORITHM_VERSION = "ground-kr81-2"
"""Version of the ground's response (:meth:`LayeredGround.receptance`), in its digest.

Every cached result computed from the ground has the ground's digest among its inputs, so
bumping this (on any change of the numerical algorithm that alters results) renews them
all (docs/design.md, "Caching").
"""


def _fmt(v):
    return repr(float(v))


def _check_finite_positive(name, value, unit, allow_inf=False):
    v = float(value)
    if math.isnan(v) or (math.isinf(v) and not allow_inf) or v <= 0.0:
        rng = "> 0 (math.inf for the half-space)" if allow_inf else "finite and > 0"
        raise ValueError(f"{name} = {_fmt(v)} {unit} must be {rng}")
    return v


@dataclasses.dataclass(frozen=True)
class Layer:
    """One homogeneous ground layer (or the half-space, thickness = math.inf).

    Parameters
    ----------
    thickness : float, m
        > 0; ``math.inf`` for the underlying half-space.
    cp, cs : float, m/s
        P- and S-wave speeds (undamped); 0 < cs < cp and Poisson's ratio
        ν = (cp² - 2cs²)/(2(cp² - cs²)) in (-1, 0.5).
    rho : float, kg/m³
        Density, > 0.
    loss_factor : float, -
        Hysteretic loss factor η ≥ 0 (complex moduli G(1+iη), λ(1+iη), e^{+iωt}).
    """

    thickness: float
    cp: float
    cs: float
    rho: float
    loss_factor: float

    def __post_init__(self):
        """Validate once; kernels trust the values afterwards."""
        self.validate("layer")

    def validate(self, name):
        """Raise ValueError naming ``name.<field>``, its value and the valid range."""
        _check_finite_positive(f"{name}.thickness", self.thickness, "m", allow_inf=True)
        cp = _check_finite_positive(f"{name}.cp", self.cp, "m/s")
        cs = _check_finite_positive(f"{name}.cs", self.cs, "m/s")
        _check_finite_positive(f"{name}.rho", self.rho, "kg/m^3")
        if cs >= cp:
            raise ValueError(f"{name}.cs = {_fmt(cs)} m/s must be < cp = {_fmt(cp)} m/s")
        nu = self.poisson_ratio
        if not -1.0 < nu < 0.5:
            raise ValueError(f"{name}: Poisson ratio = {nu!r} (from cp = {_fmt(cp)} m/s, "
                             f"cs = {_fmt(cs)} m/s) must be in (-1, 0.5), i.e. "
                             f"cp/cs > {math.sqrt(4.0 / 3.0):.4f}")
        eta = float(self.loss_factor)
        if not (math.isfinite(eta) and 0.0 <= eta < 1.0):
            raise ValueError(f"{name}.loss_factor = {eta!r} must be finite and in [0, 1)")

    @property
    def poisson_ratio(self):
        """Poisson's ratio ν = (cp² - 2cs²)/(2(cp² - cs²)), dimensionless."""
        cp2, cs2 = float(self.cp) ** 2, float(self.cs) ** 2
        return (cp2 - 2.0 * cs2) / (2.0 * (cp2 - cs2)) if cp2 != cs2 else math.inf

    @property
    def shear_modulus(self):
        """Damped shear modulus G(1+iη) = ρ cs² (1+iη), complex, Pa."""
        return self.rho * self.cs ** 2 * (1.0 + 1j * self.loss_factor)


@dataclasses.dataclass(frozen=True)
class Quadrature:
    """Numerical settings of the wavenumber integration (all enter the digest).

    Parameters
    ----------
    max_radius : float, m
        Largest radius the grid resolves; larger radii are rejected.
    step_phase : float, rad
        Phase advance of J0(k r) per grid step at ``max_radius`` (Δk = step_phase /
        max_radius at large k).
    far_step_phase : float, rad
        The same beyond the knee k = tail_start · ω_max/cs_min, where the integrand is
        smooth: its trapezoid sum aliases only near-field content, to 2π/Δk - r ≥ 84 m.
    rel_step_per_eta : float
        Relative step at small k is β = rel_step_per_eta · η_min.
    k_max_factor : float
        k_max(f) ≥ k_max_factor · ω / cs_min.
    k_max_layer : float
        k_max ≥ k_max_layer / h_min (layer interaction decays like e^{-2kh}).
    k_max_disc : float
        k_max ≥ k_max_disc / a: the remainder (kĝ - C) ∝ (kₛ/k)² times the disc factor
        (ka)^{-3/2} leaves a truncation error ~ (kₛa)² (k_max a)^{-5/2}, 1e-6 of the
        driving point at 5 Hz for k_max a = 25 (6e-4 if the disc were ignored).
    compliance_step : float, rad/m
        Largest step of the grid on which ĝ is evaluated; ĝ varies on scales ηk/2 and
        1/h, much longer than the J0(kr) period at large r, so it is evaluated on a
        coarser grid (same small-k grading) and interpolated (4-point Lagrange) onto
        the Bessel grid.
    tail_start, tail_ratio : float
        Beyond k = tail_start · ω/cs_min (past every pole and branch point, the slowest
        being the Rayleigh pole near 1.08 ω/cs_min) ĝ is smooth and decays like a power
        of k; there it is evaluated only at nodes spaced by the relative step
        ``tail_ratio`` and interpolated onto the compliance grid.
    min_loss_factor : float
        Smallest loss factor accepted (poles must be off the real axis).
    """

    max_radius: float = 125.0
    step_phase: float = 1.25
    far_step_phase: float = 3.75
    rel_step_per_eta: float = 0.125
    k_max_factor: float = 16.0
    k_max_layer: float = 12.0
    k_max_disc: float = 25.0
    compliance_step: float = 0.025
    tail_start: float = 1.5
    tail_ratio: float = 0.025
    min_loss_factor: float = 1e-3

    def __post_init__(self):
        """Validate the settings."""
        for f in dataclasses.fields(self):
            _check_finite_positive(f"quadrature.{f.name}", getattr(self, f.name), "")

    def refined(self, factor=2.0):
        """Return settings with the upper limit × factor and every step ÷ factor."""
        return dataclasses.replace(self, step_phase=self.step_phase / factor,
                                   far_step_phase=self.far_step_phase / factor,
                                   rel_step_per_eta=self.rel_step_per_eta / factor,
                                   compliance_step=self.compliance_step / factor,
                                   tail_start=self.tail_start * factor,
                                   tail_ratio=self.tail_ratio / factor,
                                   k_max_factor=self.k_max_factor * factor,
                                   k_max_layer=self.k_max_layer * factor,
                                   k_max_disc=self.k_max_disc * factor)


COMPONENTS = ("z", "r")
"""Components of the surface response to a vertical load: vertical (downward) and radial
(outward)."""


def _check_component(component):
    if not isinstance(component, str) or component not in COMPONENTS:
        raise ValueError(f"component = {component!r} must be one of {COMPONENTS} "
                         "(z: vertical, downward positive; r: radial, outward positive)")
    return component


def _as_1d(name, values, unit, allow_zero):
    a = np.atleast_1d(np.asarray(values, dtype=float))
    if a.ndim != 1 or a.size == 0:
        raise ValueError(f"{name} must be a non-empty 1-D array, got shape {a.shape}")
    bad = ~np.isfinite(a) | ((a < 0.0) if allow_zero else (a <= 0.0))
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        rng = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name}[{i}] = {float(a[i])!r} {unit} must be finite and {rng}")
    return a


@dataclasses.dataclass(frozen=True)
class LayeredGround:
    """Layered half-space with surface source and receiver.

    Parameters
    ----------
    layers : sequence of Layer
        Top to bottom; the last one is the half-space (thickness = math.inf), all
        others finite.  A single half-space layer is a homogeneous ground.
    quadrature : Quadrature, optional
        Numerical settings of the wavenumber integration.

    Notes
    -----
    Time convention e^{+iωt}; receptance is vertical displacement (downward) per unit
    vertical force (downward), m/N.  See the module docstring for the integration.
    """

    layers: tuple
    quadrature: Quadrature = Quadrature()

    def __post_init__(self):
        """Validate the layer stack once."""
        layers = tuple(self.layers)
        object.__setattr__(self, "layers", layers)
        if not layers:
            raise ValueError("layers = () must contain at least the half-space "
                             "(a Layer with thickness = math.inf)")
        for i, lay in enumerate(layers):
            if not isinstance(lay, Layer):
                raise ValueError(f"layers[{i}] = {lay!r} must be a Layer")
            lay.validate(f"layers[{i}]")
            last = i == len(layers) - 1
            if last and math.isfinite(lay.thickness):
                raise ValueError(f"layers[{i}].thickness = {_fmt(lay.thickness)} m: the last "
                                 "layer must be the half-space (thickness = math.inf)")
            if not last and not math.isfinite(lay.thickness):
                raise ValueError(f"layers[{i}].thickness = inf m must be finite (> 0): only "
                                 "the last layer may be the half-space")
            eta_min = self.quadrature.min_loss_factor
            if lay.loss_factor < eta_min:
                raise ValueError(
                    f"layers[{i}].loss_factor = {lay.loss_factor!r} must be >= {eta_min!r}: "
                    "the real-axis wavenumber integration needs hysteretic damping to move "
                    "the surface-wave poles off the real axis")
        if not isinstance(self.quadrature, Quadrature):
            raise ValueError(f"quadrature = {self.quadrature!r} must be a Quadrature")

    # -- derived arrays for the kernels ---------------------------------------------
    def _arrays(self):
        h = np.array([lay.thickness for lay in self.layers], dtype=float)
        rho = np.array([lay.rho for lay in self.layers], dtype=float)
        damp = np.array([1.0 + 1j * lay.loss_factor for lay in self.layers])
        G = rho * np.array([lay.cs for lay in self.layers]) ** 2 * damp
        M = rho * np.array([lay.cp for lay in self.layers]) ** 2 * damp    # λ + 2G
        return h, G, rho, rho / M, rho / G

    def digest(self):
        """Hex digest of everything that determines the response.

        Returns
        -------
        str
            SHA-256 of the layer parameters, the quadrature settings and
            :data:`ALGORITHM_VERSION`.
        """
        from railvib_ros.io.cache import digest
        return digest(ALGORITHM_VERSION, self.quadrature,
                      *[dataclasses.astuple(lay) for lay in self.layers])

    # -- response ---------------------------------------------------------------
    def receptance(self, freqs, radii, load_diameter=0.6, component="z"):
        """Surface receptance under a uniformly loaded disc (vertical load, downward).

        Parameters
        ----------
        freqs : (n_f,) array_like, Hz
            Finite, > 0.
        radii : (n_r,) array_like, m
            Distances from the disc centre, 0 ≤ r ≤ quadrature.max_radius.
        load_diameter : float, m
            Diameter d of the loaded disc (uniform pressure, total force 1 N).
        component : {"z", "r"}
            "z": vertical displacement, downward positive; "r": radial (horizontal)
            displacement, positive away from the disc centre (0 at r = 0).

        Returns
        -------
        H : complex ndarray (n_f, n_r), m/N
            Displacement per unit downward force, e^{+iωt}.

        Notes
        -----
        The radial component is the order-one Hankel transform of the off-diagonal
        surface compliance û (see :func:`_ground_kernels.surface_compliances`),

            u_r(r) = 1/(2π) ∫₀^∞ û L(k) J1(kr) k dk,   k û → -(1-2ν₁)/(2G₁*) =: -C_r,

        integrated exactly as the vertical one: k û + C_r on the same grids (the
        remainder decays like (kₛ/k)² (ka)^{-3/2}, as for the vertical), plus the
        closed-form static part -C_r S(r), S = r/(2πa²) inside the disc and 1/(2πr)
        outside (Johnson §3.4; Boussinesq's -(1-2ν)P/(4πG r) outside).  The J1(kr)
        oscillation has the period of J0(kr) and is resolved by the same step; the
        trapezoid sum aliases it to the same distance 2π/Δk - r.  Both components come
        from one stiffness solve when requested together (:meth:`mobilities`,
        :class:`railvib_ros.ground.table.MobilityTable`).

        The wavenumber grid depends on the lowest and highest frequency of the call, so
        a value may differ between calls by the quadrature tolerance (< 2e-5 |H(0)|).
        Cost ~2 ms per frequency for 500 radii (one core).

        Examples
        --------
        A homogeneous half-space at low frequency: the static disc centre (1 − ν)/(π a G*).

        >>> import math
        >>> import numpy as np
        >>> from railvib_ros.ground import Layer, LayeredGround
        >>> half = LayeredGround((Layer(thickness=math.inf, cp=700.0, cs=350.0, rho=2000.0,
        ...                             loss_factor=0.1),))
        >>> alpha = half.receptance(np.array([0.5]), np.array([0.0]))      # m/N, (n_f, n_r)
        >>> g = 2000.0 * 350.0 ** 2 * (1 + 0.1j)
        >>> nu = 1.0 / 3.0                                  # cp = 2 cs
        >>> round(float(abs(alpha[0, 0]) / abs((1 - nu) / (math.pi * 0.3 * g))), 3)
        1.0
        """
        c = _check_component(component)
        f, r, a = self._check_inputs(freqs, radii, load_diameter)
        return self._receptances(f, r, a, (c,))[0]

    def mobility(self, freqs, radii, load_diameter=0.6, component="z"):
        """Surface transfer mobility Y = iω H, complex (n_f, n_r), m/(s·N).

        Parameters and conventions as :meth:`receptance` (``component`` "z": vertical,
        downward positive; "r": radial, away from the load).
        """
        c = _check_component(component)
        f, r, a = self._check_inputs(freqs, radii, load_diameter)
        return (2j * np.pi * f)[:, None] * self._receptances(f, r, a, (c,))[0]

    def mobilities(self, freqs, radii, load_diameter=0.6, components=COMPONENTS):
        """Mobilities of several components from one stiffness solve.

        Parameters as :meth:`receptance`; ``components`` a tuple of distinct values of
        :data:`COMPONENTS`.

        Returns
        -------
        dict component → complex (n_f, n_r), m/(s·N)
        """
        comps = tuple(components) if not isinstance(components, str) else (components,)
        for c in comps:
            _check_component(c)
        if not comps or len(set(comps)) != len(comps):
            raise ValueError(f"components = {components!r} must be distinct values of "
                             f"{COMPONENTS}")
        f, r, a = self._check_inputs(freqs, radii, load_diameter)
        iw = (2j * np.pi * f)[:, None]
        return {c: iw * h for c, h in zip(comps, self._receptances(f, r, a, comps))}

    def _check_inputs(self, freqs, radii, load_diameter):
        f = _as_1d("freqs", freqs, "Hz", allow_zero=False)
        r = _as_1d("radii", radii, "m", allow_zero=True)
        rmax = self.quadrature.max_radius
        if r.max() > rmax * (1.0 + 1e-12):
            i = int(np.argmax(r))
            raise ValueError(f"radii[{i}] = {float(r[i])!r} m must be <= quadrature.max_radius = "
                             f"{rmax!r} m (raise it in Quadrature for larger distances)")
        d = _check_finite_positive("load_diameter", load_diameter, "m")
        return f, r, 0.5 * d

    def _grid(self, f_min, f_max, k_top, step, dk_far):
        q = self.quadrature
        cp_max = max(lay.cp for lay in self.layers)
        cs_min = min(lay.cs for lay in self.layers)
        eta_min = min(lay.loss_factor for lay in self.layers)
        # k0: well below the smallest wavenumber of any singularity (ω_min / cp_max)
        k_floor = 0.25 * 2.0 * np.pi * min(f_min, 0.1) / cp_max
        # knee: past every pole of the highest frequency (and the layer scale 1/h)
        finite = [lay.thickness for lay in self.layers[:-1]]
        k_knee = max(q.tail_start * 2.0 * np.pi * f_max / cs_min,
                     (4.0 / min(finite)) if finite else 0.0)
        return _k.wavenumber_grid(k_top, step, q.rel_step_per_eta * eta_min, k_floor,
                                  k_knee, dk_far)

    def _k_max(self, f, a):
        q = self.quadrature
        cs_min = min(lay.cs for lay in self.layers)
        finite = [lay.thickness for lay in self.layers[:-1]]
        k_low = max(q.k_max_layer / min(finite) if finite else 0.0, q.k_max_disc / a)
        return np.maximum(k_low, q.k_max_factor * 2.0 * np.pi * f / cs_min)

    def _tail_subset(self, k, omega_max):
        """Return the indices into ``k`` where ĝ is evaluated for one frequency block."""
        q = self.quadrature
        cs_min = min(lay.cs for lay in self.layers)
        finite = [lay.thickness for lay in self.layers[:-1]]
        # the layer interaction (scale 1/(2h)) must also be past before thinning
        k_t = max(q.tail_start * omega_max / cs_min, (4.0 / min(finite)) if finite else 0.0)
        i_t = int(np.searchsorted(k, k_t))
        if i_t >= k.size - 4:
            return np.arange(k.size)
        n_geo = int(np.ceil(np.log(k[-1] / k[i_t]) / np.log1p(q.tail_ratio))) + 1
        geo = k[i_t] * np.exp(np.linspace(0.0, np.log(k[-1] / k[i_t]), max(n_geo, 4)))
        tail = np.unique(np.clip(np.searchsorted(k, geo), i_t, k.size - 1))
        return np.unique(np.concatenate([np.arange(i_t), tail, [k.size - 1]]))

    def _receptance(self, f, r, a, kernel="centre"):
        """Trusted-input core; ``kernel='disc_mean'`` averages over the loaded disc."""
        return self._receptances(f, r, a, ("z",), kernel)[0]

    def _receptances(self, f, r, a, components, kernel="centre"):
        """Receptances of several components from one stiffness solve, tuple of (n_f, n_r).

        ``components`` ⊂ COMPONENTS (trusted); ``kernel='disc_mean'`` (vertical only)
        averages over the loaded disc.
        """
        h, G, rho, kp2u, ks2u = self._arrays()
        top = self.layers[0]
        # large-k limits of the integrands: k ĝ → C_z, k û → -C_r (top layer, static)
        lim = {"z": (1.0 - top.poisson_ratio) / top.shear_modulus,
               "r": -(1.0 - 2.0 * top.poisson_ratio) / (2.0 * top.shear_modulus)}
        q = self.quadrature
        kmax = self._k_max(f, a)
        # fine (Bessel) grid for J0/J1(kr) up to max_radius; coarse grid for ĝ, û
        dk = q.step_phase / q.max_radius
        kf, w = self._grid(f.min(), f.max(), kmax.max(), dk, q.far_step_phase / q.max_radius)
        k, _ = self._grid(f.min(), f.max(), kmax.max() * 1.0001, max(q.compliance_step, dk),
                          np.inf)
        P = _k.lagrange_matrix(k, kf)
        Qs, statics = [], []
        for c in components:
            if kernel == "disc_mean":   # mean displacement over the loaded disc: J0 → L(k)
                Qs.append((P @ (_k.disc_factor(kf, a) ** 2 * w / (2.0 * np.pi)))[:, None]
                          * np.ones(r.size))
                statics.append(np.full(r.size, 8.0 / (3.0 * np.pi ** 2 * a)))
            elif c == "z":
                Qs.append(_coarse_hankel(P, kf, w, r, a, 0))
                statics.append(_k.static_disc_displacement(r, a))
            else:
                Qs.append(_coarse_hankel(P, kf, w, r, a, 1))
                statics.append(_k.static_disc_radial(r, a))
        omega = 2.0 * np.pi * f
        n_k = np.minimum(np.searchsorted(k, kmax) + 2, k.size)
        outs = [np.empty((f.size, r.size), dtype=complex) for _ in components]
        order = np.argsort(f)
        want_r = "r" in components
        # blocks of frequencies sharing one grid prefix: cost ∝ Σ n_k(f), bounded memory
        block = max(1, min(32, int(2.0e6 // max(1, n_k.max()))))
        for start in range(0, f.size, block):
            idx = order[start:start + block]
            nk = int(n_k[idx].max())
            sub = self._tail_subset(k[:nk], omega[idx].max())
            kk = k[sub[1:]]
            if want_r:      # one stiffness solve for both components
                g = dict(zip("zr", _k.surface_compliances(kk, omega[idx], h, G, rho,
                                                          kp2u, ks2u)))
            else:
                g = {"z": _k.surface_compliance(kk, omega[idx], h, G, rho, kp2u, ks2u)}
            lag = (_k.lagrange_matrix(k[sub], k[:nk]).T if sub.size < nk else None)
            for c, Q, out in zip(components, Qs, outs):
                C = lim[c]
                F = np.empty((idx.size, sub.size), dtype=complex)
                F[:, 0] = -C                                     # k ĝ = k û = 0 at k = 0
                F[:, 1:] = g[c] * kk - C
                if lag is not None:   # smooth tail: interpolate onto the compliance grid
                    F = (lag @ F.T).T
                Qb = Q[:nk]
                out[idx] = F.real @ Qb + 1j * (F.imag @ Qb)
        for c, out, static in zip(components, outs, statics):
            out += lim[c] * static[None, :]
        return tuple(outs)


HANKEL_BLOCK_VALUES = 1 << 23
"""Values of the fine-grid Bessel matrix built at once (64 MB in float64).

The fine (Bessel) grid has n_kf ≈ 115 · max_radius nodes (14 359 for 125 m, 66 320 for the
617.5 m a 494 m reach needs), so the whole (n_kf, n_r) matrix and its temporaries for the
~6 600 distinct load-point distances of an unwrapped 1.6 km track are ~10 GB per call; the
coarse product P @ Q is (n_k, n_r) with n_k ≈ 4 000 whatever the reach.
"""


def _coarse_hankel(P, kf, w, r, a, order):
    """Return P @ hankel_matrix(kf, w, r, a, order), (n_k, n_r), built in blocks of radii.

    Each column depends on its radius alone (the Bessel values elementwise, the sparse
    product row by row), so the blocks give the same bits as one product
    (test_ground_radial), with at most :data:`HANKEL_BLOCK_VALUES` fine-grid values held.
    """
    step = max(1, HANKEL_BLOCK_VALUES // max(1, kf.size))
    if r.size <= step:
        return P @ _k.hankel_matrix(kf, w, r, a, order=order)
    out = np.empty((P.shape[0], r.size))
    for i in range(0, r.size, step):
        out[:, i:i + step] = P @ _k.hankel_matrix(kf, w, r[i:i + step], a, order=order)
    return out


def equivalent_support(kb=1.89e8, cb=1.32e5, ground=None, band=(10.0, 100.0),
                       load_diameter=0.6, n_freqs=91, reading="centre"):
    """Equivalent ballast+ground spring and damper per sleeper (paper §4.1, Eq. 3).

    The ballast of one sleeper (kb, cb) acts through four equal spring-dampers
    (kb/4, cb/4), each in series with the ground under its own 0.6 m disc.  For one
    spring, with the ground receptance Hg = Yg/(iω), compliances add in series:

        u1 = F/(kb/4 + iω cb/4) + F Yg/(iω)
        ⇒ F/u1 = ((kb/4) iω - (cb/4) ω²) / (iω + (kb/4) Yg + (cb/4) iω Yg),

    i.e. the paper's Eq. (3) with kb, cb read as the values of one spring (kb/4, cb/4).
    The sleeper has four such springs in parallel, so keq = 4·Re(F/u1) and
    ceq = 4·Im(F/u1)/ω, averaged over ``band`` on a linear grid of ``n_freqs`` points.

    Parameters
    ----------
    kb : float, N/m
        Ballast stiffness per sleeper.
    cb : float, N s/m
        Ballast damping per sleeper.
    ground : LayeredGround
    band : (float, float), Hz
    load_diameter : float, m
    n_freqs : int
        Points of the linear frequency grid over ``band`` (1 Hz spacing by default).
    reading : {"centre", "disc_mean", "coupled"}
        "centre" (default, as the paper states): Yg = driving-point mobility at the
        disc centre, discs uncoupled.  "disc_mean": Yg from the displacement averaged
        over the loaded disc (smaller than at the centre, statically by 8/(3π) = 0.85,
        so the support is stiffer).  "coupled": the four discs at lateral offsets
        ±0.3, ±0.9 m interact through the centre-to-centre transfer receptances
        (0.6, 1.2, 1.8 m) under a rigid sleeper (softer, more damped).

    Returns
    -------
    keq : float, N/m
    ceq : float, N s/m

    Notes
    -----
    Values from this code (Table 1 grounds, kb = 1.89e8 N/m, cb = 1.32e5 N s/m,
    10–100 Hz, 91 points), against the paper's Table 2:

    ============  =====================  =====================
    reading       soft keq, ceq          stiff keq, ceq
    ============  =====================  =====================
    Table 2       7.88e7, 1.16e5         1.44e8, 1.15e5
    centre        7.89e7, 1.17e5         1.45e8, 1.15e5
    disc_mean     8.94e7, 1.36e5         1.50e8, 1.22e5
    coupled       7.37e7, 1.61e5         1.34e8, 1.42e5
    kb per spring 1.09e8, 2.13e5         3.38e8, 3.18e5
    ============  =====================  =====================

    The last row reads Eq. (3) with the full kb, cb in each of the four springs (not an
    option here); it misses Table 2 by 40–130 %, so the paper used kb/4, cb/4 per spring
    and centre-point, uncoupled mobilities.
    """
    if not isinstance(ground, LayeredGround):
        raise ValueError(f"ground = {ground!r} must be a LayeredGround")
    kb = _check_finite_positive("kb", kb, "N/m")
    cb = float(cb)
    if not (math.isfinite(cb) and cb >= 0.0):
        raise ValueError(f"cb = {cb!r} N s/m must be finite and >= 0")
    lo, hi = (float(band[0]), float(band[1]))
    if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 < lo < hi):
        raise ValueError(f"band = {band!r} Hz must satisfy 0 < band[0] < band[1] < inf")
    if int(n_freqs) < 2:
        raise ValueError(f"n_freqs = {n_freqs!r} must be >= 2")
    if reading not in ("centre", "disc_mean", "coupled"):
        raise ValueError(f"reading = {reading!r} must be 'centre', 'disc_mean' or 'coupled'")
    f = np.linspace(lo, hi, int(n_freqs))
    f_, _, a = ground._check_inputs(f, [0.0], load_diameter)
    omega = 2.0 * np.pi * f
    z = kb / 4.0 + 1j * omega * cb / 4.0                        # one spring, N/m
    if reading == "centre":
        Hg = ground._receptance(f, np.array([0.0]), a)[:, 0]
        dyn = 1.0 / (1.0 / z + Hg)                                # F/u1, one spring
        total = 4.0 * dyn
    elif reading == "disc_mean":
        Hg = ground._receptance(f, np.array([0.0]), a, kernel="disc_mean")[:, 0]
        total = 4.0 / (1.0 / z + Hg)
    else:
        y = np.array([-0.9, -0.3, 0.3, 0.9])
        sep = np.abs(y[:, None] - y[None, :])
        dists = np.unique(sep)
        Hd = ground._receptance(f, dists, a)                      # (n_f, 4 distances)
        Hm = Hd[:, np.searchsorted(dists, sep)]                   # (n_f, 4, 4)
        A = Hm + (1.0 / z)[:, None, None] * np.eye(4)
        forces = np.linalg.solve(A, np.ones((f.size, 4, 1)))[..., 0]   # per unit u1
        total = forces.sum(axis=1)
    keq = float(np.mean(total.real))
    ceq = float(np.mean(total.imag / omega))
    return keq, ceq


SUPPORT = _cache.Computation("equivalent_support", 1)
"""The on-disk entries of :func:`cached_equivalent_support` (keyed by its inputs)."""
_SUPPORT_MEMO = _cache.Memo(64, "equivalent supports (keq, ceq)")
"""In-process memo of :func:`cached_equivalent_support`: key → (keq, ceq), 64 entries."""


def cached_equivalent_support(kb=1.89e8, cb=1.32e5, ground=None, band=(10.0, 100.0),
                              load_diameter=0.6, n_freqs=91, reading="centre",
                              cache=True):
    """:func:`equivalent_support`, computed once per distinct set of inputs.

    The result depends only on the ground, kb, cb, the band, the load diameter, the grid
    and the reading: it is keyed by the digest of exactly those (and
    :data:`ALGORITHM_VERSION`; :data:`SUPPORT`), looked up first in an in-process memo
    (:class:`railvib_ros.io.cache.Memo`, 64 entries), then in the on-disk cache
    (:mod:`railvib_ros.io.cache`, whose entries carry their digest and are checked on
    load), and computed on a miss. A campaign worker therefore
    pays it once per distinct ground, not once per item.

    Parameters
    ----------
    kb, cb, ground, band, load_diameter, n_freqs, reading
        As :func:`equivalent_support` (which validates them on a miss; invalid inputs are
        never stored).
    cache : bool
        False bypasses both the memo and the disk (no read, no write).

    Returns
    -------
    keq : float, N/m
    ceq : float, N s/m
    """
    if not cache:
        return equivalent_support(kb, cb, ground, band, load_diameter, n_freqs, reading)
    if not isinstance(ground, LayeredGround):
        raise ValueError(f"ground = {ground!r} must be a LayeredGround")
    try:
        parts = (float(kb), float(cb), float(band[0]), float(band[1]),
                 float(load_diameter), int(n_freqs), str(reading))
    except (TypeError, ValueError, IndexError):
        # not numbers: let the uncached function name the bad parameter
        return equivalent_support(kb, cb, ground, band, load_diameter, n_freqs, reading)
    # ALGORITHM_VERSION is in the ground's digest too; kept, the key of the existing entries
    inputs = (ALGORITHM_VERSION, ground.digest()) + parts

    def compute():
        k, c = equivalent_support(kb, cb, ground, band, load_diameter, n_freqs, reading)
        return {"keq": np.array(k), "ceq": np.array(c)}

    def read():
        arrays, _, _ = SUPPORT.load_or_compute(
            inputs, compute, what="computing the equivalent ballast+ground support")
        return float(arrays["keq"]), float(arrays["ceq"])
    return _SUPPORT_MEMO.get(SUPPORT.key(*inputs), read)
