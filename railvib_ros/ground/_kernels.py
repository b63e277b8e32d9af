"""Vectorised kernels of the layered-ground model (private; inputs are trusted).

Everything here works on plain float/complex arrays; validation happens once in
:mod:`railvib_ros.ground.layered`.  Time convention e^{+iωt}: hysteretic damping enters as
complex moduli G(1+iη), λ(1+iη).

Direct stiffness matrices after Kausel & Roësset (1981) for the P-SV problem,
written in the symmetric form where the horizontal degree of freedom is scaled so
that the matrices are real for an elastic medium (the scaling drops out of the
vertical surface compliance).  Every hyperbolic function of ν h (ν = sqrt(k² - kₚ²))
is rewritten in terms of e^{-νh} so that large wavenumbers neither overflow nor
lose the (ω/k)² small quantities to cancellation: the classic form
``2(1 - cosh cosh) + (1/(rs) + rs) sinh sinh`` is a difference of two numbers of
size e^{2kh} whose sum is O((ω/k)⁴).
"""

import numpy as np
from scipy import special


def _nu(k2, kw2):
    """Vertical wavenumber ν = sqrt(k² - k_w²) with Re ν ≥ 0 (downward decay)."""
    return np.sqrt(k2 - kw2)


def _one_minus_rs(k2, nup, nus, kp2, ks2):
    """Return Δ = k² - νₚνₛ without cancellation; 1 - rs = Δ/k².

    For Re(νₚνₛ) > 0 (large k) the direct difference cancels, so use
    Δ = (k²(kₚ²+kₛ²) - kₚ²kₛ²)/(k² + νₚνₛ); otherwise the direct form is safe and the
    rationalised one could divide by a near-zero k² + νₚνₛ.
    """
    prod = nup * nus
    direct = k2 - prod
    with np.errstate(divide="ignore", invalid="ignore"):
        stable = (k2 * (kp2 + ks2) - kp2 * ks2) / (k2 + prod)
    return np.where(prod.real > 0.0, stable, direct)


def halfspace_stiffness(k, omega, G, kp2, ks2):
    """Kausel–Roësset 2x2 P-SV stiffness of a half-space (surface tractions/displacements).

    Parameters
    ----------
    k : (n_k,) rad/m, > 0
    omega : (n_f, 1) rad/s
    G : complex, Pa (damped shear modulus)
    kp2, ks2 : complex (n_f, 1), rad²/m² (squared body-wave wavenumbers)

    Returns
    -------
    k11, k12, k22 : complex (n_f, n_k), N/m³ (per unit area per unit displacement)
    """
    k2 = k * k
    nup = _nu(k2, kp2)
    nus = _nu(k2, ks2)
    delta = _one_minus_rs(k2, nup, nus, kp2, ks2)
    # K = 2kG [ (1-s²)/(2(1-rs)) [[r, 1], [1, s]] - [[0, 1], [1, 0]] ], r = νₚ/k, s = νₛ/k
    f = G * ks2 / delta
    return f * nup, k * (f - 2.0 * G), f * nus


def layer_stiffness(k, h, G, rho, omega2, kp2, ks2):
    """Kausel–Roësset 4x4 P-SV stiffness of a layer, in overflow-free form.

    Returns the six independent entries (k11, k12, k13, k14, k22, k24); the full
    symmetric matrix for dofs (u_top, w_top, u_bot, w_bot) is
    [[k11, k12, k13, k14], [k12, k22, -k14, k24], [k13, -k14, k11, -k12],
    [k14, k24, -k12, k22]].  Shapes (n_f, n_k), complex, N/m³.
    """
    # complex divisions cost ~3 multiplications: every reciprocal is formed once
    k2 = k * k
    inv_k = 1.0 / k
    nup = _nu(k2, kp2)
    nus = _nu(k2, ks2)
    r = nup * inv_k
    s = nus * inv_k
    inv_r = 1.0 / r
    inv_s = 1.0 / s
    omr = _one_minus_rs(k2, nup, nus, kp2, ks2) * (inv_k * inv_k)    # 1 - rs, accurate
    ep1 = np.exp(-h * nup)
    es1 = np.exp(-h * nus)
    Ep = ep1 * ep1
    Es = es1 * es1
    ip = 1.0 / (1.0 + Ep)
    i_s = 1.0 / (1.0 + Es)
    inv_den = ip * i_s                                      # 1 / ((1+Ep)(1+Es))
    # e^{-xp} - e^{-xs} via expm1 of the (accurately computed) difference xs - xp
    dx = h * (kp2 - ks2) / (nus + nup)                      # = xs - xp
    dpe = -ep1 * np.expm1(-dx)                              # e^{-xp} - e^{-xs}
    dE = -Ep * np.expm1(-2.0 * dx)                          # e^{-2xp} - e^{-2xs}
    tp = (1.0 - Ep) * ip
    ts = (1.0 - Es) * i_s
    sp = 2.0 * ep1 * ip
    ss = 2.0 * es1 * i_s
    tpts = tp * ts
    pexp = ep1 * es1
    sq = 2.0 * dpe * dpe * inv_den
    # D / (cosh cosh): (1-rs)²/(rs) tanh tanh - 2 (e^{-xp} - e^{-xs})² / den
    Dn = omr * omr * (inv_r * inv_s) * tpts - 2.0 * sq
    q = (rho * omega2) * inv_k / Dn                         # kρc² / D, c = ω/k
    ts_m_tp = 2.0 * dE * inv_den                            # tanh xs - tanh xp
    tes = -2.0 * dpe * (1.0 + pexp) * inv_den               # tp·ss - ts·sp
    k11 = q * ((ts_m_tp + tp * omr) * inv_s)
    k22 = q * ((ts * omr - ts_m_tp) * inv_r)
    k12 = q * (omr * tpts + sq) - k * G * (1.0 + s * s)
    k13 = q * ((tes - omr * tp * ss) * inv_s)
    k14 = q * (2.0 * dpe * (1.0 - pexp) * inv_den)          # q · (sp - ss)
    k24 = q * ((-tes - omr * ts * sp) * inv_r)
    return k11, k12, k13, k14, k22, k24


def surface_stiffness(k, omega, h, G, rho, kp2_unit, ks2_unit):
    """Condensed 2x2 P-SV surface stiffness (k11, k12, k22) of the layered half-space.

    The layers are condensed from the bottom up: with the stiffness Kb below a layer,
    the 2x2 stiffness seen at its top is A - B (D + Kb)⁻¹ Bᵀ (closed-form 2x2 algebra,
    batched over the whole (ω, k) grid).  Degrees of freedom (horizontal, vertical) in
    Kausel–Roësset's symmetric scaling.  Arguments as :func:`surface_compliance`.

    Returns
    -------
    b11, b12, b22 : complex (n_f, n_k), N/m³
    """
    om = omega[:, None]
    om2 = om * om
    n = len(h)
    b11, b12, b22 = halfspace_stiffness(k, om, G[-1], om2 * kp2_unit[-1], om2 * ks2_unit[-1])
    for j in range(n - 2, -1, -1):
        k11, k12, k13, k14, k22, k24 = layer_stiffness(
            k, h[j], G[j], rho[j], om2, om2 * kp2_unit[j], om2 * ks2_unit[j])
        # M = D + Kb, D = [[k11, -k12], [-k12, k22]] (bottom block)
        m11 = k11 + b11
        m12 = -k12 + b12
        m22 = k22 + b22
        det = m11 * m22 - m12 * m12
        i11 = m22 / det
        i12 = -m12 / det
        i22 = m11 / det
        # B = [[k13, k14], [-k14, k24]];  B M⁻¹ Bᵀ
        x11 = k13 * i11 + k14 * i12
        x12 = k13 * i12 + k14 * i22
        x21 = -k14 * i11 + k24 * i12
        x22 = -k14 * i12 + k24 * i22
        b11 = k11 - (x11 * k13 + x12 * k14)
        b12 = k12 - (x11 * (-k14) + x12 * k24)
        b22 = k22 - (x21 * (-k14) + x22 * k24)
    return b11, b12, b22


def surface_compliance(k, omega, h, G, rho, kp2_unit, ks2_unit):
    """Vertical surface compliance ĝ(k, ω) of the layered half-space.

    ĝ = (K_surface⁻¹)_ww of :func:`surface_stiffness`.

    Parameters
    ----------
    k : (n_k,) rad/m, > 0
    omega : (n_f,) rad/s, > 0
    h : (n_l,) m, layer thicknesses (last = inf, ignored)
    G : complex (n_l,), Pa, damped shear moduli
    rho : (n_l,) kg/m³
    kp2_unit, ks2_unit : complex (n_l,), s²/m², ρ/(λ+2G), ρ/G so that kₚ² = ω² ρ/(λ+2G)

    Returns
    -------
    g : complex (n_f, n_k), m³/N (displacement per unit traction in the 2-D
        wavenumber domain)
    """
    b11, b12, b22 = surface_stiffness(k, omega, h, G, rho, kp2_unit, ks2_unit)
    return b11 / (b11 * b22 - b12 * b12)


def surface_compliances(k, omega, h, G, rho, kp2_unit, ks2_unit):
    """Vertical and radial surface compliances of one stiffness solve.

    Returns ``(g, u)``: g = (K⁻¹)_ww as :func:`surface_compliance`; u = b12/det the
    amplitude of the horizontal displacement paired with J1 (order one) in the
    axisymmetric field of a vertical load, outward positive, for a downward traction.
    Kausel–Roësset's symmetric scaling of the horizontal degree of freedom makes the
    physical radial amplitude -(K⁻¹)_uw = +b12/det: statically k u → -(1-2ν)/(2G)
    (Boussinesq: the surface moves inward), and it equals the global-matrix
    amplitude U of ``test/_ground_reference.py`` derived from potentials.
    """
    b11, b12, b22 = surface_stiffness(k, omega, h, G, rho, kp2_unit, ks2_unit)
    det = b11 * b22 - b12 * b12
    return b11 / det, b12 / det          # g exactly as surface_compliance computes it


def wavenumber_grid(k_max, dk_max, rel_step, k_floor, k_knee=None, dk_far=np.inf):
    """Nodes and trapezoid weights of the graded wavenumber grid on [0, k_max].

    The nodes are equally spaced in

        t(k) = asinh(k/k₀)/β + k/Δk_far + k_knee (1/Δk - 1/Δk_far) asinh(k/k_knee):

    the spacing is ≈ β k at small k (resolving poles whose width is ∝ ηk), ≈ Δk between
    there and k_knee (resolving J0(kr) up to the largest r where the integrand has its
    poles) and tends to Δk_far beyond k_knee, where the integrand is smooth (for the
    coarse compliance grid Δk_far = inf: a constant relative step Δk/k_knee).  t is an
    odd, analytic function of k, so the trapezoid rule in t keeps its accuracy at k = 0.

    Returns
    -------
    k : (n_k,) rad/m, k[0] = 0
    w : (n_k,) rad/m, weights (dk/dt; the k = 0 node carries half weight)
    """
    if k_knee is None:                    # no knee: uniform Δk at large k
        k_knee, dk_far = 1.0, dk_max
    c = k_knee * (1.0 / dk_max - 1.0 / dk_far)

    def t_of(kk):
        return np.arcsinh(kk / k_floor) / rel_step + kk / dk_far + c * np.arcsinh(kk / k_knee)

    def dt_dk(kk):
        return (1.0 / (rel_step * np.sqrt(kk * kk + k_floor * k_floor)) + 1.0 / dk_far
                + c / np.sqrt(kk * kk + k_knee * k_knee))

    n = int(np.ceil(t_of(k_max)))
    t = np.arange(n + 1, dtype=float)
    # start from the inverse of the small-k term, capped by the Δk line; Newton then
    # converges monotonically (t is increasing and concave in k)
    kk = np.minimum(k_floor * np.sinh(np.minimum(t * rel_step, 700.0)), t * dk_max)
    for _ in range(100):
        step = (t_of(kk) - t) / dt_dk(kk)
        kk = np.maximum(kk - step, 0.0)
        if np.max(np.abs(step) / (kk + k_floor)) < 1e-13:
            break
    w = 1.0 / dt_dk(kk)
    w[0] *= 0.5
    return kk, w


def lagrange_matrix(xc, xf):
    """Sparse matrix P (n_c, n_fine) of 4-point Lagrange interpolation from xc to xf.

    ``values_fine = values_coarse @ P``; folding P into the quadrature matrix
    (P @ Q) turns "evaluate ĝ on a coarse grid, interpolate, integrate on the fine
    Bessel grid" into one product with an (n_c, n_r) matrix.
    """
    from scipy import sparse
    n_c = xc.size
    i0 = np.clip(np.searchsorted(xc, xf) - 2, 0, n_c - 4)
    idx = i0[:, None] + np.arange(4)[None, :]
    x = xc[idx]                                               # (n_fine, 4)
    wts = np.ones((xf.size, 4))
    for j in range(4):
        for m in range(4):
            if m != j:
                wts[:, j] *= (xf - x[:, m]) / (x[:, j] - x[:, m])
    cols = np.repeat(np.arange(xf.size), 4)
    return sparse.csr_matrix((wts.ravel(), (idx.ravel(), cols)), shape=(n_c, xf.size))


def disc_factor(k, a):
    """Hankel transform of a unit-force uniform disc load of radius a: 2 J1(ka)/(ka)."""
    x = k * a
    out = np.ones_like(x)
    nz = x > 0
    out[nz] = 2.0 * special.j1(x[nz]) / x[nz]
    return out


def static_disc_displacement(r, a):
    """Return the static surface displacement under a unit-force uniform disc load.

    Closed form (Johnson, Contact Mechanics, §3.4) for a homogeneous half-space, scaled
    so that the half-space factor (1-ν)/G is 1: u = (2 p a/π) E(r/a) for r ≤ a,
    u = (2 p r/π)[E(a/r) - (1 - a²/r²) K(a/r)] for r > a, p = 1/(πa²).
    scipy's ellipk/ellipe take the parameter m = modulus².

    Returns (n_r,) in 1/m (multiply by (1-ν)/G for m/N).
    """
    r = np.asarray(r, dtype=float)
    p = 1.0 / (np.pi * a * a)
    out = np.empty_like(r)
    inside = r <= a
    ri = r[inside]
    out[inside] = 2.0 * p * a / np.pi * special.ellipe((ri / a) ** 2)
    ro = r[~inside]
    m = (a / ro) ** 2
    out[~inside] = 2.0 * p * ro / np.pi * (special.ellipe(m) - (1.0 - m) * special.ellipk(m))
    return out


def static_disc_radial(r, a):
    """Return the static radial surface displacement under a unit-force disc load.

    Closed form (Johnson, Contact Mechanics, §3.4) for a homogeneous
    half-space, per unit (1-2ν)/(2G) and with the sign of an outward displacement
    removed: u_r = -(1-2ν)/(2G) · S(r), S = r/(2πa²) for r ≤ a, 1/(2πr) for r > a
    (outside the disc exactly Boussinesq's -(1-2ν)P/(4πGr)).  S is also
    1/(2π) ∫ L(k) J1(kr) dk.

    Returns (n_r,) in 1/m.
    """
    r = np.asarray(r, dtype=float)
    out = np.empty_like(r)
    inside = r <= a
    out[inside] = r[inside] / (2.0 * np.pi * a * a)
    out[~inside] = 1.0 / (2.0 * np.pi * r[~inside])
    return out


def hankel_matrix(k, w, radii, a, order=0):
    """Quadrature matrix Q[n, j] = w_n · L(k_n) · J_order(k_n r_j) / (2π), (n_k, n_r)."""
    L = disc_factor(k, a) * w / (2.0 * np.pi)
    bessel = special.j0 if order == 0 else special.j1
    return bessel(np.outer(k, radii)) * L[:, None]
