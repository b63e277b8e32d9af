"""Test oracle: surface response to a *horizontal* disc load (tests only, not in the package).

Used to check reciprocity with the production radial response to a vertical load
(:meth:`railvib_ros.ground.layered.LayeredGround.receptance` with ``component="r"``).  It builds on
the same Kausel–Roësset stiffness matrices (:func:`railvib_ros.ground._kernels.surface_stiffness`,
P-SV) plus an SH stiffness written here, but takes a different route to the answer:

* the P-SV surface problem is solved for a *horizontal* traction (``numpy.linalg.solve``
  on the 2x2 surface stiffness, column (1, 0)), so the coupling term used is (K⁻¹)_wu,
  not the (K⁻¹)_uw of the production code;
* the order-one azimuthal decomposition is derived here from the 2-D Fourier transform
  (below), not taken from the production's order-0 formula;
* the Hankel integrals are composite Gauss–Legendre sums on the panels of
  ``test/_ground_reference.py``, with ĝ at every node (no interpolation, no trapezoid).

Derivation (e^{+iωt}; z down; unit force spread uniformly over a disc of radius a, in +x)
------------------------------------------------------------------------------------------
2-D transform f̂(k) = ∫ f e^{-ik·x} d²x, so the traction is τ̂ = L(k) x̂, L = 2J1(ka)/(ka).
For a wavevector at azimuth φ split it into its longitudinal part τ_L = L cos φ (a P-SV
problem along k̂) and its transverse part τ_T = -L sin φ (SH).  In plane strain, under a
surface traction t_x = sin kx the surface moves u_x = U_h sin kx, w = W_h cos kx (the
pairing of ``_ground_reference``); for t_x = e^{ikx} this is u_L = U_h e^{ikx},
w = i W_h e^{ikx}.  SH: u_T = V e^{ikx}.  With ∫₀^{2π} cos(nφ) e^{ix cos φ} dφ = 2π iⁿ Jₙ(x):

    w(r, θ)        = -cos θ · 1/(2π) ∫ W_h L J1(kr) k dk
    u_x(r, θ = 0)  = 1/(4π) ∫ [U_h (J0 - J2) + V (J0 + J2)] L k dk       (in line)
    u_x(r, θ = 90°) = 1/(4π) ∫ [U_h (J0 + J2) + V (J0 - J2)] L k dk      (broadside)

θ measured from the load direction.  Kausel–Roësset's symmetric P-SV form scales the
horizontal degree of freedom: physical (u, t_x) = S (ũ, t̃_x) with S = -1, so
W_h = S (K⁻¹)_wu, U_h = (K⁻¹)_uu (S² = 1).  S is checked against the potentials of
``_ground_reference`` (test_horizontal_load.py), not assumed.

Static checks (Cerruti; Johnson, Contact Mechanics §3.5, and Betti's theorem from
Boussinesq for the vertical term): u_x(θ = 0) = Q/(2πGr), u_x(90°) = (1-ν)Q/(2πGr),
w(θ = 0) = +(1-2ν)Q/(4πGr) (downward ahead of the load).
"""

import math

import numpy as np
from scipy import special

from railvib_ros.ground import _kernels as K

#: Sign of the physical horizontal amplitude relative to Kausel–Roësset's scaled dof.
KR_HORIZONTAL_SIGN = -1.0


def _arrays(layers):
    """Plain arrays of a RefLayer stack: thickness, G*, ρ, ρ/(λ+2G)*, ρ/G*."""
    h = np.array([lay.thickness for lay in layers], dtype=float)
    rho = np.array([lay.rho for lay in layers], dtype=float)
    G = np.array([lay.mu for lay in layers])
    M = np.array([lay.m_modulus for lay in layers])
    return h, G, rho, rho / M, rho / G


def psv_horizontal(k, omega, layers):
    """Return (U_h, W_h) of the plane-strain surface problem under t_x = sin kx, m/Pa.

    Solved from the condensed Kausel–Roësset P-SV stiffness with a horizontal load
    vector; (n,) complex each.
    """
    h, G, rho, kp2u, ks2u = _arrays(layers)
    b11, b12, b22 = K.surface_stiffness(np.asarray(k, float), np.array([omega]), h, G, rho,
                                        kp2u, ks2u)
    Km = np.stack([np.stack([b11[0], b12[0]], -1), np.stack([b12[0], b22[0]], -1)], -2)
    rhs = np.zeros(Km.shape[:-1], dtype=complex)
    rhs[:, 0] = KR_HORIZONTAL_SIGN                      # t̃_x = S t_x
    x = np.linalg.solve(Km, rhs[..., None])[..., 0]
    return x[:, 0] * KR_HORIZONTAL_SIGN, x[:, 1]        # u = S ũ; w unscaled


def psv_vertical_radial(k, omega, layers):
    """Return U of the plane-strain problem under a downward pressure cos kx (u_x = U sin kx).

    From the same condensed stiffness, by a solve with the vertical load vector; used to
    check :data:`KR_HORIZONTAL_SIGN` against the potentials of ``_ground_reference``.
    """
    h, G, rho, kp2u, ks2u = _arrays(layers)
    b11, b12, b22 = K.surface_stiffness(np.asarray(k, float), np.array([omega]), h, G, rho,
                                        kp2u, ks2u)
    Km = np.stack([np.stack([b11[0], b12[0]], -1), np.stack([b12[0], b22[0]], -1)], -2)
    rhs = np.zeros(Km.shape[:-1], dtype=complex)
    rhs[:, 1] = 1.0
    x = np.linalg.solve(Km, rhs[..., None])[..., 0]
    return x[:, 0] * KR_HORIZONTAL_SIGN


def sh_compliance(k, omega, layers):
    """Return the SH surface compliance V (u_T per unit transverse traction), m/Pa.

    Layer SH stiffness G ν [[coth νh, -csch νh], [-csch νh, coth νh]] (half-space G ν),
    written with e^{-νh} so that nothing overflows, condensed from the bottom up.
    """
    k2 = np.asarray(k, float) ** 2
    rw2 = [lay.rho * omega ** 2 for lay in layers]
    nu = [np.sqrt(k2 - w2 / lay.mu + 0j) for w2, lay in zip(rw2, layers)]
    b = layers[-1].mu * nu[-1]
    for j in range(len(layers) - 2, -1, -1):
        lay, n = layers[j], nu[j]
        e = np.exp(-n * lay.thickness)
        E = e * e
        k11 = lay.mu * n * (1.0 + E) / (1.0 - E)
        k12 = -lay.mu * n * 2.0 * e / (1.0 - E)
        b = k11 - k12 * k12 / (k11 + b)
    return 1.0 / b


def horizontal_load_response(f, radii, layers, load_diameter=0.6, nodes=None):
    """Surface displacement per 1 N horizontal disc load (+x), m/N, at one frequency.

    Parameters
    ----------
    f : float, Hz
    radii : (n_r,) m, > 0
    layers : sequence of RefLayer
    load_diameter : float, m
    nodes : (k, w) or None
        Quadrature nodes and weights; default the Gauss–Legendre panels of
        ``_ground_reference`` for ``radii``.

    Returns
    -------
    dict of (n_r,) complex: ``w_ahead`` (vertical, downward, at θ = 0), ``ux_inline``
    (θ = 0) and ``ux_broadside`` (θ = 90°).

    Notes
    -----
    No static subtraction: the integrands k·ĝ·L(k)·J(kr) decay like (ka)^{-3/2} (kr)^{-1/2}
    and oscillate, so cutting them at ka = 200 (the reference panels) leaves an end
    contribution ~ (k_max a)^{-3/2} (k_max r)^{-1/2} / (k_max r) of the near-field
    static value, < 1e-4 for r ≥ 0.6 m.
    """
    ref = _reference()
    r = np.atleast_1d(np.asarray(radii, dtype=float))
    a = 0.5 * float(load_diameter)
    omega = 2.0 * math.pi * float(f)
    if nodes is None:
        edges = ref._panel_edges(omega, layers, float(r.max()), a, ref.RefQuadrature())
        k, w = ref._gauss_nodes(edges, ref.RefQuadrature().n_gauss)
    else:
        k, w = nodes
    U_h, W_h = psv_horizontal(k, omega, layers)
    V = sh_compliance(k, omega, layers)
    L = 2.0 * special.j1(k * a) / (k * a) * w * k
    kr = np.outer(k, r)
    j0, j1, j2 = special.j0(kr), special.j1(kr), special.jv(2, kr)
    w_ahead = -(L * W_h) @ j1 / (2.0 * math.pi)
    inline = (L * U_h) @ (j0 - j2) + (L * V) @ (j0 + j2)
    broad = (L * U_h) @ (j0 + j2) + (L * V) @ (j0 - j2)
    return {"w_ahead": w_ahead, "ux_inline": inline / (4.0 * math.pi),
            "ux_broadside": broad / (4.0 * math.pi)}


def _reference():
    import sys
    return sys.modules["railvib_test_ground_reference"]
