"""Independent reference for the layered-ground surface receptance (tests only).

The production model (:mod:`railvib_ros.ground.layered`) condenses Kausel–Roësset stiffness
matrices and integrates on a graded trapezoid grid with interpolated compliance.  This
module computes the same quantity by different means, so that agreement between the two
tests the physics and the numerics rather than one implementation against itself:

* **Global matrix method** for the surface compliance ĝ(k, ω).  In every layer the
  P and SV potentials are sums of up- and down-going exponentials; the amplitudes of all
  layers are unknowns of one linear system (2 surface traction conditions, 4 continuity
  conditions per interface), solved per wavenumber by ``numpy.linalg.solve``.  Nothing
  is condensed and no stiffness matrix is formed.
* **Composite Gauss–Legendre quadrature** of the Hankel integral with ĝ evaluated at
  every node (no interpolation), on panels graded to the pole half-width near the
  surface-wave poles and bounded by the J0(kr) period beyond.
* **Static subtraction** of the top layer's k → ∞ compliance, added back through the
  closed-form static displacement of a uniformly loaded disc on a half-space
  (Johnson, Contact Mechanics, 1985, §3.4, Eqs. 3.41–3.42; elliptic integrals).

Conventions (as the production code documents them): time factor e^{+iωt}; hysteretic
moduli λ(1+iη), μ(1+iη); z downward; force and displacement positive downward; a 1 N
force spread as a uniform pressure over a disc of radius a; the receiver is the point
at radius r (kernel J0(kr)).  The radial component (outward positive) is the horizontal
amplitude U of the same global-matrix solution, with J1(kr) (``component="r"``).

    H(r, ω) = 1/(2π) ∫₀^∞ ĝ(k, ω) L(k) J0(kr) k dk,   L(k) = 2 J1(ka)/(ka).

Accuracy: see :func:`receptance` and the convergence study pinned in
``test/test_ground_reference.py``.
"""

import dataclasses
import math

import numpy as np
from scipy import special


@dataclasses.dataclass(frozen=True)
class RefLayer:
    """One layer of the reference model (thickness ``math.inf`` for the half-space).

    Parameters
    ----------
    thickness : float, m
    cp, cs : float, m/s
        Undamped P and S speeds.
    rho : float, kg/m³
    loss_factor : float
        Hysteretic loss factor η (> 0 for a real-axis integral).
    """

    thickness: float
    cp: float
    cs: float
    rho: float
    loss_factor: float

    @property
    def mu(self):
        """Complex shear modulus ρ cs² (1+iη), Pa."""
        return self.rho * self.cs ** 2 * (1.0 + 1j * self.loss_factor)

    @property
    def m_modulus(self):
        """Complex P-wave modulus λ + 2μ = ρ cp² (1+iη), Pa."""
        return self.rho * self.cp ** 2 * (1.0 + 1j * self.loss_factor)

    @property
    def static_compliance(self):
        """Large-k limit of k ĝ (static half-space): (1-ν)/μ = (λ+2μ)/(2μ(λ+μ)), 1/Pa."""
        m, mu = self.m_modulus, self.mu
        return m / (2.0 * mu * (m - mu))

    @property
    def static_radial_compliance(self):
        """Large-k limit of -k U (static half-space): (1-2ν)/(2μ) = 1/(2(λ+μ)), 1/Pa."""
        return 1.0 / (2.0 * (self.m_modulus - self.mu))


def _p_column(k, s, mu, a):
    """Return the displacement-stress vector (W, U, S, T) of the P term f = e^{s z}.

    Plane-strain fields u_z = W cos kx, u_x = U sin kx, σzz = S cos kx, σxz = T sin kx;
    their z equations are those of the axisymmetric problem under the Hankel transform
    (J0 ↔ cos, J1 ↔ sin, d/dr J0(kr) = -k J1 ↔ d/dx cos kx = -k sin kx), so the
    vertical surface compliance is the same.  Potentials φ = f(z) cos kx,
    ψ = g(z) sin kx, u = ∇φ + ∇×(ψ e_y), f'' = νp² f, g'' = νs² g:

        W = f' + k g,  U = -(k f + g'),
        S = a f + 2μk g',  T = -(2μk f' + a g),   a = μ(2k² - ks²) = 2μk² - ρω².

    ``s`` is -ν (down-going) or +ν (up-going).
    """
    one = np.ones_like(s)
    return np.stack([s, -k * one, a * one, -2.0 * mu * k * s])


def _s_column(k, s, mu, a):
    """Return (W, U, S, T) of the SV term g = e^{s z} (see :func:`_p_column`)."""
    one = np.ones_like(s)
    return np.stack([k * one, -s, 2.0 * mu * k * s, -a * one])


def _delta(k2, kp2, ks2, nu_p, nu_s):
    """Return δ = k² - νp νs without cancellation.

    For k² ≥ |ks²| the two terms are both ≈ k² and their difference is O(ω²): use
    (k⁴ - νp²νs²)/(k² + νpνs) = (k²(kp² + ks²) - kp²ks²)/(k² + νpνs).  Below, νpνs is
    (nearly) imaginary or negative, so the direct difference is exact enough, while the
    rationalised form would be 0/0 near k² = kp²ks²/(kp² + ks²).
    """
    direct = k2 - nu_p * nu_s
    with np.errstate(divide="ignore", invalid="ignore"):
        rational = (k2 * (kp2 + ks2) - kp2 * ks2) / (k2 + nu_p * nu_s)
    return np.where(k2 >= abs(ks2), rational, direct)


def _layer_columns(k, omega, lay, direction, face):
    """Return the columns of one layer and direction at one face, shape (4, n, 2).

    Parameters
    ----------
    direction : {-1, +1}
        -1: down-going terms e^{-ν(z - z_top)}; +1: up-going e^{-ν(z_bot - z)}.
    face : {"start", "far"}
        The face the terms are normalised at (value 1) or the opposite one (e^{-νh}).

    Notes
    -----
    The plain P and SV columns of one direction become parallel as k → ∞ (both tend
    to the static solutions e^{-kz}, z e^{-kz}): their difference is O((ks/k)²), so a
    solver working on them loses (k/ks)² of the 16 digits (3e-3 relative at k/ks = 6e6,
    measured against the closed-form half-space).  The pair is therefore replaced by
    the P column c_P and the combination

        D = k c_P(σνp) - σνp c_S(σνs)
          = (0, -δ, k(2μδ - ρω²), -σ ρω² νp)       at the start face, δ = k² - νpνs,

    written out so that its O(ω²) entries are computed directly, not as differences of
    O(k²) numbers.  At the far face D = e_p D_start - σνp c_S (e_s - e_p), with
    e_s - e_p = e_p expm1((νp - νs) h) and νp - νs = (ks² - kp²)/(νp + νs).  The span of
    the two columns is that of the P and SV exponentials: only the amplitudes differ.
    """
    k2 = k * k
    rw2 = lay.rho * omega ** 2
    kp2 = rw2 / lay.m_modulus
    ks2 = rw2 / lay.mu
    nu_p = np.sqrt(k2 - kp2 + 0j)          # principal root: Re ν ≥ 0 (radiation condition)
    nu_s = np.sqrt(k2 - ks2 + 0j)
    a = 2.0 * lay.mu * k2 - rw2
    sig = float(direction)
    delta = _delta(k2, kp2, ks2, nu_p, nu_s)
    zero = np.zeros_like(nu_p)
    d_start = np.stack([zero, -delta, k * (2.0 * lay.mu * delta - rw2), -sig * rw2 * nu_p])
    c_p = _p_column(k, sig * nu_p, lay.mu, a)
    if face == "start":
        return np.stack([c_p, d_start], axis=-1)
    h = lay.thickness
    e_p = np.exp(-nu_p * h)
    e_s = np.exp(-nu_s * h)
    dh = (ks2 - kp2) / (nu_p + nu_s) * h
    # e_s - e_p: small difference of two exponentials where |Δh| < 1, plain otherwise
    # (where e_p alone might underflow while e_s does not)
    with np.errstate(over="ignore", invalid="ignore"):
        diff = np.where(abs(dh) < 1.0, e_p * np.expm1(dh), e_s - e_p)
    d_far = e_p * d_start - sig * nu_p * _s_column(k, sig * nu_s, lay.mu, a) * diff
    return np.stack([c_p * e_p, d_far], axis=-1)


def surface_compliance(k, omega, layers, radial=False):
    """Return the vertical surface compliance ĝ(k, ω) by the global matrix method.

    Parameters
    ----------
    k : (n,) ndarray, rad/m
        Real wavenumbers, > 0.
    omega : float, rad/s
        Angular frequency (≥ 0).
    layers : sequence of RefLayer
        Top to bottom; the last is the half-space.

    Returns
    -------
    g : (n,) complex ndarray, m/Pa
        Surface displacement W(0) for a surface traction σzz(0) = -1, σxz(0) = 0
        (unit downward pressure), so that ĝ > 0 statically.
    u : (n,) complex ndarray, m/Pa, only if ``radial``
        The horizontal amplitude U(0) of the same solution (u_x = U sin kx; in the
        axisymmetric problem u_r = U J1(kr), outward positive); statically
        k U → -(1-2ν)/(2μ) (the surface moves inward).

    Notes
    -----
    Unknowns: 4 amplitudes per finite layer (down-going P and D, up-going P and D, see
    :func:`_layer_columns`) and 2 for the half-space (down-going only: Re ν ≥ 0 puts
    every outgoing or decaying wave in e^{-νz}, the radiation condition).  Equations: σzz
    and σxz at the surface, continuity of (W, U, S, T) at every interface.  Each
    exponential is normalised at the face it starts from (e^{-ν(z - z_top)} down,
    e^{-ν(z_bot - z)} up), so every entry is bounded by its value at that face and
    nothing overflows at large k.  Displacement rows are divided by k and stress rows
    by μ_ref k², which makes the entries O(1) for partial pivoting.
    """
    k = np.asarray(k, dtype=float)
    n_lay = len(layers)
    n_unk = 4 * (n_lay - 1) + 2
    A = np.zeros((k.size, n_unk, n_unk), dtype=complex)
    b = np.zeros((k.size, n_unk), dtype=complex)
    mu_ref = abs(layers[0].mu)
    row_scale = np.stack([1.0 / k, 1.0 / k,
                          1.0 / (mu_ref * k * k), 1.0 / (mu_ref * k * k)])[:, :, None]

    def face(j, which):
        """Return the (4, n, n_cols) row-scaled columns of layer j at its top or bottom."""
        lay = layers[j]
        down = _layer_columns(k, omega, lay, -1, "start" if which == "top" else "far")
        if not math.isfinite(lay.thickness):
            return down * row_scale
        up = _layer_columns(k, omega, lay, +1, "far" if which == "top" else "start")
        return np.concatenate([down, up], axis=-1) * row_scale

    top = face(0, "top")
    nc0 = top.shape[-1]
    A[:, 0, :nc0] = top[2]                  # σzz(0) = -1
    A[:, 1, :nc0] = top[3]                  # σxz(0) = 0
    b[:, 0] = -row_scale[2, :, 0]
    for j in range(n_lay - 1):              # layer j bottom = layer j+1 top
        upper, lower = face(j, "bottom"), face(j + 1, "top")
        rows, c0 = slice(2 + 4 * j, 6 + 4 * j), 4 * j
        A[:, rows, c0:c0 + 4] = np.moveaxis(upper, 0, 1)
        A[:, rows, c0 + 4:c0 + 4 + lower.shape[-1]] = -np.moveaxis(lower, 0, 1)
    x = np.linalg.solve(A, b[..., None])[..., 0]
    g = np.sum(top[0] * x[:, :nc0], axis=-1) * k
    if radial:
        return g, np.sum(top[1] * x[:, :nc0], axis=-1) * k
    return g


def static_disc_displacement(r, a):
    """Return the static surface displacement under a unit disc load, per unit (1-ν)/G.

    Uniform pressure p = 1/(πa²) over r < a on a half-space of compliance (1-ν)/G = 1
    (Johnson 1985, §3.4, Eqs. 3.41–3.42, with (1-ν²)/E = (1-ν)/(2G)):

        r ≤ a:  u = (2 p a/π) E(r/a)
        r > a:  u = (2 p r/π) [E(a/r) - (1 - a²/r²) K(a/r)]

    with the complete elliptic integrals of modulus k (scipy takes the parameter
    m = k²).  Checks: u(0) = 1/(πa); u → 1/(2πr) (Boussinesq) for r ≫ a.

    Parameters
    ----------
    r : array_like, m
    a : float, m

    Returns
    -------
    u : ndarray, m per N per unit (1-ν)/G
    """
    r = np.atleast_1d(np.asarray(r, dtype=float))
    p = 1.0 / (math.pi * a * a)
    u = np.empty_like(r)
    inside = r <= a
    u[inside] = 2.0 * p * a / math.pi * special.ellipe((r[inside] / a) ** 2)
    ro = r[~inside]
    m = (a / ro) ** 2
    u[~inside] = 2.0 * p * ro / math.pi * (special.ellipe(m) - (1.0 - m) * special.ellipk(m))
    return u


def static_disc_radial(r, a):
    """Return the static radial surface displacement under a unit disc load, per unit C_r.

    Uniform pressure p = 1/(πa²) over r < a on a half-space (Johnson 1985, §3.4), with
    C_r = (1-2ν)/(2μ) = 1 and outward positive:

        r ≤ a:  u_r = -p r/2 = -r/(2πa²)
        r > a:  u_r = -p a²/(2r) = -1/(2πr)     (Boussinesq: -(1-2ν)P/(4πμr))

    Parameters
    ----------
    r : array_like, m
    a : float, m

    Returns
    -------
    u_r : ndarray, m per N per unit (1-2ν)/(2μ)
    """
    r = np.atleast_1d(np.asarray(r, dtype=float))
    p = 1.0 / (math.pi * a * a)
    return np.where(r <= a, -0.5 * p * r, -0.5 * p * a * a / np.maximum(r, a))


@dataclasses.dataclass(frozen=True)
class RefQuadrature:
    """Panel layout of the composite Gauss–Legendre rule.

    Parameters
    ----------
    n_gauss : int
        Nodes per panel.
    pole_width : float
        Panel width / (η_min k) in the pole region; the poles and branch points sit
        ≈ ηk/2 off the real axis, so 0.5 puts the nearest singularity one panel width
        away (Gauss–Legendre error ~ ρ^{-2n}, ρ ≈ 4 for that distance).
    oscillation_width : float
        Panel width × max(r_max, 2a) / (2π): J0(kr) periods per panel.
    pole_region : float
        The graded pole region ends at pole_region × max Re(ks) over the layers (the
        slowest pole, the top layer's Rayleigh pole, is at ≈ 1.1 ks).
    ka_max : float
        Upper limit of the integral in units of 1/a (remainder ∝ (ks/k)² (ka)^{-3/2}).
    ks_max_factor : float
        The upper limit is also at least ks_max_factor × max Re(ks).
    """

    n_gauss: int = 16
    pole_width: float = 0.5
    oscillation_width: float = 2.0
    pole_region: float = 2.0
    ka_max: float = 200.0
    ks_max_factor: float = 40.0

    def refined(self, factor=2.0):
        """Return settings with every panel width ÷ factor and every limit × factor."""
        return dataclasses.replace(self, pole_width=self.pole_width / factor,
                                   oscillation_width=self.oscillation_width / factor,
                                   pole_region=self.pole_region * factor,
                                   ka_max=self.ka_max * factor,
                                   ks_max_factor=self.ks_max_factor * factor)


def _panel_edges(omega, layers, r_max, a, q):
    """Return panel edges on [0, k_max]: a few below any singularity, graded, uniform."""
    eta = min(lay.loss_factor for lay in layers)
    ks_max = max((omega / (lay.cs * np.sqrt(1.0 + 1j * lay.loss_factor))).real
                 for lay in layers)
    kp_min = min((omega / (lay.cp * np.sqrt(1.0 + 1j * lay.loss_factor))).real
                 for lay in layers)
    w_osc = q.oscillation_width * 2.0 * math.pi / max(r_max, 2.0 * a)
    k_max = max(q.ka_max / a, q.ks_max_factor * ks_max)
    k_a = 0.25 * kp_min                    # nothing singular below: 4 panels
    edges = list(np.linspace(0.0, k_a, 5)) if k_a > 0 else [0.0]
    k_b = q.pole_region * ks_max
    k = edges[-1]
    while k < k_b:                         # graded: width = pole_width · η k
        k = k + min(q.pole_width * eta * max(k, 1e-12), w_osc)
        edges.append(min(k, k_b))
    n_tail = max(1, int(math.ceil((k_max - edges[-1]) / w_osc)))
    edges.extend(np.linspace(edges[-1], k_max, n_tail + 1)[1:])
    return np.unique(np.asarray(edges))


def _gauss_nodes(edges, n):
    x, w = np.polynomial.legendre.leggauss(n)
    lo, hi = edges[:-1, None], edges[1:, None]
    half = 0.5 * (hi - lo)
    return (lo + half * (x + 1.0)).ravel(), (half * w).ravel()


def receptance(freqs, radii, layers, load_diameter=0.6, quadrature=RefQuadrature(),
               component="z"):
    """Return the surface receptance H(r, f) under a uniform 1 N vertical disc load, m/N.

    Parameters
    ----------
    freqs : (n_f,) array_like, Hz
        > 0.
    radii : (n_r,) array_like, m
        ≥ 0.
    layers : sequence of RefLayer
    load_diameter : float, m
    quadrature : RefQuadrature
    component : {"z", "r"}
        Vertical (downward positive) or radial (outward positive) displacement.

    Returns
    -------
    H : (n_f, n_r) complex ndarray, m/N, e^{+iωt}.

    Notes
    -----
    H = C·u_static(r) + 1/(2π) ∫₀^{k_max} (k ĝ - C) L(k) J0(kr) dk with C the top
    layer's (1-ν)/G*.  The remainder decays like (ks/k)² L(k), so the neglected tail
    beyond k_max is ~ (ks a)² (k_max a)^{-5/2} of the driving point.  The radial
    component is the same with U for ĝ, J1 for J0, C_r = (1-2ν)/(2G*) and
    :func:`static_disc_radial`: H_r = C_r·u_r,static + 1/(2π) ∫ (k U + C_r) L J1 dk.

    Error of the default settings, measured against ``RefQuadrature(n_gauss=24)
    .refined(4)`` (all widths ÷ 4, all limits × 4) on the cases of
    ``test/test_ground_reference.py`` (soft and stiff grounds at 2–100 Hz and
    0–32 m, homogeneous half-space at 10 and 50 Hz): ≤ 6e-8 relative at every point,
    including points 98 dB below the driving point; it is set by ``ka_max`` (2e-6 at
    ka_max = 50).  The global-matrix compliance itself agrees with the closed-form
    half-space to 1e-15 for 1e-3 ≤ k ≤ 1e4 rad/m.
    """
    f = np.atleast_1d(np.asarray(freqs, dtype=float))
    r = np.atleast_1d(np.asarray(radii, dtype=float))
    a = 0.5 * float(load_diameter)
    if component == "z":
        C = layers[0].static_compliance
        static = C * static_disc_displacement(r, a)
        bessel = special.j0
    elif component == "r":
        C = -layers[0].static_radial_compliance          # k U → C
        static = -C * static_disc_radial(r, a)
        bessel = special.j1
    else:
        raise ValueError(f"component = {component!r} must be 'z' or 'r'")
    out = np.empty((f.size, r.size), dtype=complex)
    for i, fi in enumerate(f):
        omega = 2.0 * math.pi * fi
        edges = _panel_edges(omega, layers, float(r.max()), a, quadrature)
        k, w = _gauss_nodes(edges, quadrature.n_gauss)
        g = surface_compliance(k, omega, layers, radial=component == "r")
        if component == "r":
            g = g[1]
        ka = k * a
        disc = 2.0 * special.j1(ka) / ka
        integrand = (k * g - C) * disc * w / (2.0 * math.pi)
        out[i] = integrand @ bessel(np.outer(k, r)) + static
    return out


def halfspace_compliance(k, omega, layer):
    """Return the closed-form surface compliance of a homogeneous half-space (self-check).

    ĝ = -ks² νp / (μ R),  R = (2k² - ks²)² - 4k² νp νs  (Lamb's problem; e.g. Graff,
    Wave Motion in Elastic Solids, §6.1), with the same sign and conventions as
    :func:`surface_compliance`.  R is rewritten without the catastrophic cancellation
    of its two O(k⁴) terms: 4k²(k² - νpνs) = 4k²(k²(kp²+ks²) - kp²ks²)/(k² + νpνs).

    Parameters
    ----------
    k : (n,) ndarray, rad/m
    omega : float, rad/s
    layer : RefLayer

    Returns
    -------
    g : (n,) complex ndarray
    """
    k = np.asarray(k, dtype=float)
    k2 = k * k
    kp2 = layer.rho * omega ** 2 / layer.m_modulus
    ks2 = layer.rho * omega ** 2 / layer.mu
    nu_p = np.sqrt(k2 - kp2 + 0j)
    nu_s = np.sqrt(k2 - ks2 + 0j)
    k2_minus = _delta(k2, kp2, ks2, nu_p, nu_s)
    R = 4.0 * k2 * k2_minus - 4.0 * k2 * ks2 + ks2 * ks2
    return -ks2 * nu_p / (layer.mu * R)
