"""Radial (horizontal) surface response to a vertical load: checks against outside sources.

* Static limit: Boussinesq / the uniformly loaded disc (Johnson, Contact Mechanics §3.4),
  with the damped (complex) shear modulus.
* Far field of a lightly damped half-space: the Rayleigh wave's ellipticity and the 90°
  phase of its retrograde motion, both from the root of the Rayleigh equation solved here.
* Reciprocity with a horizontal load (Betti), through the oracle ``test/_horizontal_load.py``
  (order-one P-SV + SH from a horizontal load vector); the oracle itself is checked
  against Cerruti's static solution first.
* Convergence of the order-one transform (every step halved, every limit doubled).
* The global-matrix reference ``test/_ground_reference.py`` (potentials, Gauss–Legendre),
  radial component: 0.5 % / 0.5° on the layered grounds.
"""

import importlib.util
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy import optimize

from railvib_ros.ground.layered import Layer, LayeredGround
from railvib_ros.ground.table import MobilityTable


def _load(name, file):
    # tests run in importlib mode: helpers are loaded by path (and registered, because
    # dataclasses and the oracle look them up in sys.modules)
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, Path(__file__).resolve().parent / file)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


REF = _load("railvib_test_ground_reference", "_ground_reference.py")
ORACLE = _load("railvib_test_horizontal_load", "_horizontal_load.py")

CP, CS, RHO = 240.0, 120.0, 1800.0                  # cp = 2 cs: ν = 1/3 exactly
NU = 1.0 / 3.0
A = 0.3                                             # radius of the 0.6 m disc
SOFT = [REF.RefLayer(3.0, 240.0, 120.0, 1800.0, 0.1),
        REF.RefLayer(math.inf, 700.0, 350.0, 2000.0, 0.1)]
STIFF = [REF.RefLayer(3.0, 500.0, 250.0, 1800.0, 0.1),
         REF.RefLayer(math.inf, 700.0, 350.0, 2000.0, 0.1)]


def _production(layers, **kw):
    return LayeredGround([Layer(lay.thickness, lay.cp, lay.cs, lay.rho, lay.loss_factor)
                          for lay in layers], **kw)


def _halfspace(eta):
    return LayeredGround([Layer(math.inf, CP, CS, RHO, eta)])


# -- static limit ---------------------------------------------------------------------

def test_radial_static_limit_is_boussinesq_disc_solution():
    """0.1 ≤ r/a ≤ 100 at 0.005 Hz: u_r = -(1-2ν)/(4G*)·p r inside, -(1-2ν)P/(4πG* r) outside."""
    eta = 0.1
    G = RHO * CS ** 2 * (1.0 + 1j * eta)            # the damped modulus (complex)
    r = A * np.logspace(-1.0, 2.0, 31)              # 0.03 … 30 m
    H = _halfspace(eta).receptance([0.005], r, component="r")[0]
    p = 1.0 / (math.pi * A * A)
    ref = np.where(r <= A, -(1.0 - 2.0 * NU) * p * r / (4.0 * G),
                   -(1.0 - 2.0 * NU) / (4.0 * math.pi * G * r))
    # the 2 % on the complex ratio (so the loss factor's phase atan η = 5.7° is
    # tested too); the dynamic correction at 30 m is O((kₛr)²) with kₛr = 0.008 and the
    # quadrature error ≤ 2e-5 |H(0)|
    err = np.abs(H / ref - 1.0)
    assert err.max() < 0.02, f"worst {err.max():.2e} at r = {r[np.argmax(err)]:.3g} m"
    assert np.all(H.real < 0.0)                     # inward under a downward load


def test_radial_response_vanishes_at_the_load_centre():
    """By symmetry u_r(0) = 0 at every frequency (J1(0) = 0)."""
    H = _halfspace(0.1).receptance([1.0, 50.0], [0.0, 1.0], component="r")
    assert np.all(H[:, 0] == 0.0)
    assert np.all(np.abs(H[:, 1]) > 0.0)


# -- far field: Rayleigh ellipticity --------------------------------------------------

def _rayleigh_xi(nu):
    """Root ξ = c_R/c_s of the Rayleigh equation (2 - ξ²)² = 4 √(1 - ξ²κ²) √(1 - ξ²)."""
    kappa2 = (1.0 - 2.0 * nu) / (2.0 * (1.0 - nu))  # (cs/cp)²

    def rayleigh(xi):
        return (2.0 - xi ** 2) ** 2 - 4.0 * math.sqrt(1.0 - xi ** 2 * kappa2) \
            * math.sqrt(1.0 - xi ** 2)
    return optimize.brentq(rayleigh, 0.5, 0.99999, xtol=1e-15), kappa2


def _ellipticity(nu):
    """|u_x/u_z| of the surface Rayleigh wave: (2 - ξ² - 2qs)/(q ξ²).

    Potentials φ = A e^{-kqz}, ψ = B e^{-ksz} (z down), q = √(1 - ξ²κ²), s = √(1 - ξ²);
    σxz = 0 gives B = -2iqA/(2 - ξ²) (for e^{i(kx - ωt)}), so u_x = ikA(2 - ξ² - 2qs)/(2 - ξ²),
    u_z = kAqξ²/(2 - ξ²): u_x/u_z is i·(ellipticity), i.e. with e^{+iωt} (i → -i) the
    radial motion lags the downward motion by 90° (retrograde at the surface).
    """
    xi, kappa2 = _rayleigh_xi(nu)
    q = math.sqrt(1.0 - xi ** 2 * kappa2)
    s = math.sqrt(1.0 - xi ** 2)
    return (2.0 - xi ** 2 - 2.0 * q * s) / (q * xi ** 2), xi


def test_rayleigh_ellipticity_closed_form_value():
    """ν = 1/3: ξ = 0.9325 (Graff §6.1) and the ellipticity 0.639 quoted in the issue."""
    e, xi = _ellipticity(NU)
    assert xi == pytest.approx(0.9325, abs=5e-5)
    assert e == pytest.approx(0.639, abs=5e-4)


def test_far_field_ratio_is_rayleigh_ellipticity_and_quadrature():
    """η = 0.002, 50 Hz, k_R r = 150–330: |u_r/u_z| → ellipticity, phase → -90°.

    The residue of the Rayleigh pole gives u_r/u_z = (û/ĝ)(k_R)·H1(k_R r)/H0(k_R r), with
    H1/H0 → i(1 + O(1/kr)); what remains is the P (head) wave along the surface, which
    decays faster ((kr)^{-3/2} relative) but is radially polarised, so it shows in u_r
    more than in u_z: measured ±1.01 % at kr = 150, 0.69 % beyond 200, 0.39 % beyond 300
    (converged: refining the quadrature changes the values by 2e-5), as a beat of period
    2π/(k_R - k_P) (Δ(kr) = 11.8).  Averaged over one beat it cancels to first order.
    Light damping keeps the slower attenuation of the P wave (α_P < α_R) from amplifying
    it over the range.
    """
    eta, f = 0.002, 50.0
    e, xi = _ellipticity(NU)
    k_r = 2.0 * math.pi * f / (xi * CS)             # 2.81 rad/m
    kr = np.concatenate([np.arange(150.0, 162.0), np.linspace(170.0, 330.0, 17)])
    g = _halfspace(eta)
    Hz = g.receptance([f], kr / k_r, component="z")[0]
    Hr = g.receptance([f], kr / k_r, component="r")[0]
    ratio = Hr / Hz
    mag = np.abs(ratio) / e - 1.0
    deg = np.degrees(np.angle(ratio)) + 90.0
    # phase: the 2°, pointwise from kr = 150 (measured ≤ 0.76°)
    assert np.all(np.abs(deg) < 2.0), deg
    # magnitude: the 1 % holds pointwise from kr = 160 (0.91 %); at 150 the head
    # wave alone reaches 1.01 %, so there the bound is taken over one beat period
    # (kr = 150–161), where the interference averages out (measured 0.02 %, 0.2°)
    assert np.all(np.abs(mag[kr >= 160.0]) < 0.01), mag
    assert np.all(np.abs(mag[kr >= 200.0]) < 0.0075), mag
    beat = np.mean(ratio[:12]) / (-1j * e)
    assert abs(abs(beat) - 1.0) < 0.01 and abs(np.degrees(np.angle(beat))) < 2.0, beat


# -- reciprocity with a horizontal load -------------------------------------------------

def test_oracle_sign_of_scaled_horizontal_dof_matches_potentials():
    """The oracle's KR_HORIZONTAL_SIGN: KR-matrix U equals the global-matrix (potential) U."""
    k = np.logspace(-2.0, 3.0, 60)
    omega = 2.0 * math.pi * 20.0
    for layers in (SOFT, [REF.RefLayer(math.inf, 400.0, 200.0, 2000.0, 0.05)]):
        _, U_ref = REF.surface_compliance(k, omega, layers, radial=True)
        U = ORACLE.psv_vertical_radial(k, omega, layers)
        assert np.max(np.abs(U / U_ref - 1.0)) < 1e-10


def test_oracle_reproduces_cerruti():
    """Static horizontal point-like load (r ≥ 20 a, 0.01 Hz): Cerruti's surface field."""
    lay = REF.RefLayer(math.inf, CP, CS, RHO, 0.05)
    G = lay.mu
    r = np.array([6.0, 12.0])
    out = ORACLE.horizontal_load_response(0.01, r, [lay])
    # disc corrections are O((a/r)²) ≤ 2.5e-3, the radiation phase O(kₛr) ≤ 6e-3
    tol = 0.01
    np.testing.assert_allclose(out["ux_inline"], 1.0 / (2.0 * math.pi * G * r), rtol=tol)
    np.testing.assert_allclose(out["ux_broadside"], (1.0 - NU) / (2.0 * math.pi * G * r),
                               rtol=tol)
    np.testing.assert_allclose(out["w_ahead"], (1.0 - 2.0 * NU) / (4.0 * math.pi * G * r),
                               rtol=tol)


@pytest.mark.parametrize("layers,f", [(SOFT, 5.0), (SOFT, 40.0), (STIFF, 17.0)])
def test_reciprocity_vertical_under_horizontal_equals_minus_radial(layers, f):
    """Betti: w ahead of a horizontal load = -u_r under a vertical load (same disc, same r).

    Unit force down at O, unit force along +x at B = (r, 0): Betti gives w_O(F_B) = u_x,B(F_O)
    = u_r(r); O lies behind the horizontal load (θ = π) where w = W(r) cos π, so the
    response ahead of it, W(r), is -u_r(r).
    """
    r = np.array([0.6, 2.0, 8.0, 20.0])
    W = ORACLE.horizontal_load_response(f, r, layers)["w_ahead"]
    ur = _production(layers).receptance([f], r, component="r")[0]
    ratio = W / -ur
    # two quadratures (Gauss–Legendre with and trapezoid without the static part) of one
    # off-diagonal compliance taken from two different solves: 0.5 % / 0.5° as for the
    # vertical reference comparison
    assert np.all(np.abs(np.abs(ratio) - 1.0) < 0.005), ratio
    assert np.all(np.abs(np.degrees(np.angle(ratio))) < 0.5), ratio


# -- convergence and the independent reference -------------------------------------------

def test_order_one_transform_converges():
    """Every step halved and every upper limit doubled: < 0.1 dB and < 1° (soft ground).

    Points within 60 dB of the largest radial response at each frequency (the vertical
    component's guarantee is relative to its driving point; u_r(0) = 0, so the maximum
    over r is the reference here).
    """
    ground = _production(SOFT)
    fine = _production(SOFT, quadrature=ground.quadrature.refined(2.0))
    f = [1.0, 10.0, 50.0, 150.0, 250.0]
    r = np.array([0.1, 0.3, 0.6, 2.0, 8.0, 16.0, 32.0, 64.0, 100.0])
    H = ground.receptance(f, r, component="r")
    H2 = fine.receptance(f, r, component="r")
    live = np.abs(H2) > 1e-3 * np.abs(H2).max(axis=1, keepdims=True)
    db = 20.0 * np.log10(np.abs(H[live] / H2[live]))
    deg = np.degrees(np.angle(H[live] / H2[live]))
    assert np.abs(db).max() < 0.1 and np.abs(deg).max() < 1.0, (np.abs(db).max(),
                                                                np.abs(deg).max())


@pytest.mark.parametrize("layers", [SOFT, STIFF], ids=["soft", "stiff"])
def test_radial_matches_global_matrix_reference(layers):
    """0.5 % and 0.5° against the global-matrix reference at 2–100 Hz, 0.6–32 m."""
    f = [2.0, 8.0, 17.0, 40.0, 100.0]
    r = [0.15, 0.6, 8.0, 32.0]
    H_ref = REF.receptance(f, r, layers, component="r")
    H = _production(layers).receptance(f, r, component="r")
    ratio = H / H_ref
    mag = np.abs(np.abs(ratio) - 1.0)
    deg = np.abs(np.degrees(np.angle(ratio)))
    assert mag.max() < 0.005 and deg.max() < 0.5, (mag.max(), deg.max())


def test_reference_radial_static_limit():
    """The reference's radial component at 1e-3 Hz: Boussinesq outside the disc (1e-3)."""
    lay = REF.RefLayer(math.inf, 400.0, 200.0, 2000.0, 0.05)
    r = np.array([3.0, 10.0])
    H = REF.receptance([1e-3], r, [lay], component="r")[0]
    bous = -(1.0 - 2.0 * NU) / (4.0 * math.pi * lay.mu * r)
    assert np.max(np.abs(H / bous - 1.0)) < 2e-3


# -- API ---------------------------------------------------------------------------------

def test_mobility_is_i_omega_receptance_radial():
    g = _halfspace(0.1)
    H = g.receptance([10.0], [2.0], component="r")
    Y = g.mobility([10.0], [2.0], component="r")
    np.testing.assert_allclose(Y, 2j * math.pi * 10.0 * H, rtol=1e-14)


@pytest.mark.parametrize("bad", ["x", "R", "", None, ("z",)])
def test_unknown_component_is_rejected(bad):
    g = _halfspace(0.1)
    with pytest.raises(ValueError, match=r"component = .* must be one of \('z', 'r'\)"):
        g.receptance([10.0], [2.0], component=bad)
    with pytest.raises(ValueError, match="component"):
        g.mobility([10.0], [2.0], component=bad)


def test_vertical_component_unchanged_by_joint_solve():
    """The vertical alone and together with the radial (one stiffness solve): identical."""
    g = _production(SOFT)
    f = np.array([2.0, 30.0, 120.0])
    r = np.array([0.0, 0.6, 10.0])
    z_alone = g._receptances(f, r, 0.3, ("z",))[0]
    z, rr = g._receptances(f, r, 0.3, ("z", "r"))
    np.testing.assert_array_equal(z, z_alone)
    np.testing.assert_array_equal(rr, g._receptances(f, r, 0.3, ("r",))[0])


def test_radii_in_blocks_give_the_same_bits(monkeypatch):
    """The Bessel matrix built a few radii at a time: identical to one whole product.

    (Memory of a long unwrapped track: thousands of distances on a long-reach grid.)
    """
    from railvib_ros.ground import layered as ground
    g = _production(SOFT)
    f = np.array([2.0, 30.0, 120.0])
    r = np.array([0.0, 0.6, 10.0, 35.5, 80.0, 124.0, 3.3])
    whole = g._receptances(f, r, 0.3, ("z", "r"))
    monkeypatch.setattr(ground, "HANKEL_BLOCK_VALUES", 1)      # one radius per block
    blocks = g._receptances(f, r, 0.3, ("z", "r"))
    for a, b in zip(whole, blocks):
        np.testing.assert_array_equal(a, b)


def test_table_caches_both_components(tmp_path, monkeypatch):
    """Both components in one table; the cache key depends on the component set."""
    from railvib_ros.io import cache
    monkeypatch.setenv(cache.ENV_VAR, str(tmp_path))
    g = _production(SOFT)
    f = np.array([5.0, 10.0, 20.0])
    d = np.arange(0.0, 10.01, 0.2)
    t_z = MobilityTable.build(g, f, distances=d)
    t_zr = MobilityTable.build(g, f, distances=d, components=("z", "r"))
    assert t_z.key != t_zr.key and not t_zr.from_cache
    # one stiffness solve, the vertical bit-identical to the vertical-only table
    np.testing.assert_array_equal(t_zr.component_values["z"], t_z.values)
    np.testing.assert_array_equal(t_zr.values, t_z.values)
    np.testing.assert_allclose(t_zr.component_values["r"],
                               g.mobility(f, d, component="r"), rtol=1e-9, atol=0.0)
    hot = MobilityTable.build(g, f, distances=d, components=("z", "r"))
    assert hot.from_cache
    np.testing.assert_array_equal(hot.component_values["r"], t_zr.component_values["r"])
    # interpolation at the midpoints (r = 0 exactly 0): where |Y_r| is within 40 dB of
    # its maximum, measured ≤ 0.1 dB / 0.1° at 5–20 Hz on this 0.2 m grid (0.16 dB /
    # 0.5° at 50 Hz, 0.46 dB / 4.7° at 100 Hz in the interference dips at 4–5 m);
    # bound 0.2 dB and 0.5°
    rq = np.concatenate([[0.0], d[:-1] + 0.1])
    direct = g.mobility(f, rq, component="r")
    got = hot.mobility(rq, component="r")
    assert np.all(got[:, 0] == 0.0)
    live = np.abs(direct) > 1e-2 * np.abs(direct).max(axis=1, keepdims=True)
    q = got[live] / direct[live]
    assert np.abs(20.0 * np.log10(np.abs(q))).max() < 0.2
    assert np.abs(np.degrees(np.angle(q))).max() < 0.5
    with pytest.raises(ValueError, match="component = 'r'.*table components"):
        t_z.mobility(rq, component="r")
    with pytest.raises(ValueError, match="components"):
        MobilityTable.build(g, f, distances=d, components=("z", "q"))
