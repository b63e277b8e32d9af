"""LayeredGround.receptance against an independent reference (test/_ground_reference.py).

The reference solves the P-SV surface problem by a global matrix method (all layer
amplitudes in one linear system per wavenumber, no stiffness condensation) and
integrates the Hankel transform by composite Gauss–Legendre quadrature with ĝ evaluated
at every node; it shares no code with railvib_ros.ground.layered or railvib_ros.ground._kernels.
It is validated here first (closed-form half-space, static limits, a half-space split by
an interface, self-convergence), then compared with the production code.

Tolerance of the comparison: 0.5 % in magnitude (0.043 dB) and 0.5° in phase at every
frequency and radius tested.  The reference's own error is ≤ 6e-8 relative (convergence
study in ``_ground_reference.receptance``; pinned at 1e-5 below), so the tolerance is a
bound on the production code's error alone.  Measured production deviations: ≤ 9e-5
(0.0008 dB) and ≤ 0.004° wherever |H| is within 60 dB of the driving point; the largest
are at 32 m and 100 Hz: 0.22 % (0.0195 dB) and 0.013° on the stiff ground, 77 dB below the
driving point, and 0.09 % and 0.047° on the soft ground, 98 dB below, where the
production docstring promises only 2e-5 |H(0)| absolute (which would allow ~100 %).
0.5 % leaves a factor 2 over the worst point; 0.1 % would fail there.
"""

import importlib.util
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from railvib_ros.ground.layered import Layer, LayeredGround


def _load_reference():
    # tests run in importlib mode (no test directory on sys.path): load the helper by
    # path; registered in sys.modules before execution because dataclasses look it up
    name = "railvib_test_ground_reference"
    if name in sys.modules:
        return sys.modules[name]
    path = Path(__file__).resolve().parent / "_ground_reference.py"
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


REF = _load_reference()
A = 0.3                                              # radius of the 0.6 m disc

HALF_SPACE = REF.RefLayer(math.inf, 700.0, 350.0, 2000.0, 0.1)
GROUNDS = {
    "soft": [REF.RefLayer(3.0, 240.0, 120.0, 1800.0, 0.1), HALF_SPACE],
    "stiff": [REF.RefLayer(3.0, 500.0, 250.0, 1800.0, 0.1), HALF_SPACE],
}
HOMOGENEOUS = REF.RefLayer(math.inf, 400.0, 200.0, 2000.0, 0.05)   # ν = 1/3
NU_HOMOGENEOUS = 1.0 / 3.0

FREQS = [2.0, 8.0, 17.0, 40.0, 100.0]
RADII = [0.0, 0.6, 8.0, 32.0]
MAG_TOL = 0.005                                     # relative, |H_prod|/|H_ref| - 1
PHASE_TOL_DEG = 0.5


def _production(layers):
    """Build the model under test from the same parameters (values only)."""
    return LayeredGround([Layer(thickness=lay.thickness, cp=lay.cp, cs=lay.cs, rho=lay.rho,
                                loss_factor=lay.loss_factor) for lay in layers])


def _db(x):
    return 20.0 * np.log10(np.abs(x))


# -- the reference itself -----------------------------------------------------------

@pytest.mark.parametrize("f", [0.05, 10.0, 50.0])
def test_global_matrix_matches_closed_form_halfspace(f):
    # one-layer global matrix (2x2 solve) against Lamb's closed form, from far below the
    # branch points to k/ks = 1e7, where the plain P/SV basis lost 3e-3 to cancellation
    k = np.logspace(-3.0, 4.0, 300)
    omega = 2.0 * math.pi * f
    g = REF.surface_compliance(k, omega, [HOMOGENEOUS])
    ref = REF.halfspace_compliance(k, omega, HOMOGENEOUS)
    assert np.max(np.abs(g / ref - 1.0)) < 1e-12
    # and k ĝ → (1-ν)/G* (the static subtraction's constant)
    assert k[-1] * g[-1] == pytest.approx(HOMOGENEOUS.static_compliance, rel=1e-6)


def test_static_disc_closed_form():
    # the elliptic-integral profile: 1/(πa) at the centre, Boussinesq 1/(2πr) far away
    # (next term +(a/r)²/8: 1.25e-3 at 3 m, 1.1e-5 at 32 m)
    r = np.array([0.0, 3.0, 32.0])
    u = REF.static_disc_displacement(r, A)
    assert u[0] == pytest.approx(1.0 / (math.pi * A), rel=1e-14)
    for ri, ui in zip(r[1:], u[1:]):
        bous = 1.0 / (2.0 * math.pi * ri)
        assert ui / bous - 1.0 == pytest.approx((A / ri) ** 2 / 8.0, rel=0.05, abs=1e-7)


def test_static_limit_disc_centre():
    # 0.05 Hz: the dynamic correction at the centre is O(ks a) = 5e-4 (measured 2.9e-4)
    H = REF.receptance([0.05], [0.0], [HOMOGENEOUS])[0, 0]
    ref = (1.0 - NU_HOMOGENEOUS) / (math.pi * A * HOMOGENEOUS.mu)
    assert abs(H / ref - 1.0) < 0.002


@pytest.mark.parametrize("r", [3.0, 10.0, 32.0])
def test_static_limit_boussinesq(r):
    # r ≥ 10 a.  The first dynamic term is a radiation phase ≈ ks r (0.016 rad at 10 m
    # and 0.05 Hz for cs = 200 m/s: physics, not error), so the static limit is taken at
    # 1e-3 Hz (ks r ≤ 1e-3); measured deviation ≤ 1.3e-3, mostly the disc's (a/r)²/8
    H = REF.receptance([1e-3], [r], [HOMOGENEOUS])[0, 0]
    bous = (1.0 - NU_HOMOGENEOUS) / (2.0 * math.pi * HOMOGENEOUS.mu * r)
    assert abs(H / bous - 1.0) < 0.01
    disc = HOMOGENEOUS.static_compliance * REF.static_disc_displacement([r], A)[0]
    assert abs(H / disc - 1.0) < 2e-3


@pytest.mark.parametrize("f", [10.0, 50.0])
def test_halfspace_split_by_interface_is_unchanged(f):
    # a 3 m and a 2 m layer of the half-space's own material: the 10x10 system with two
    # interfaces must reproduce the 2x2 half-space (checks the continuity equations and
    # the far-face columns); both use the same panels, so only rounding differs
    split = [REF.RefLayer(3.0, 400.0, 200.0, 2000.0, 0.05),
             REF.RefLayer(2.0, 400.0, 200.0, 2000.0, 0.05), HOMOGENEOUS]
    k = np.linspace(0.01, 4.0 * 2.0 * math.pi * f / 200.0, 500)
    omega = 2.0 * math.pi * f
    g1 = REF.surface_compliance(k, omega, [HOMOGENEOUS])
    g2 = REF.surface_compliance(k, omega, split)
    assert np.max(np.abs(g2 / g1 - 1.0)) < 1e-11
    H1 = REF.receptance([f], RADII, [HOMOGENEOUS])
    H2 = REF.receptance([f], RADII, split)
    assert np.max(np.abs(H2 / H1 - 1.0)) < 1e-9


def test_reference_self_convergence():
    # every panel width halved and every limit doubled: the change bounds the
    # reference's own error; pinned at 1e-5 (measured 6e-8 at default settings), two
    # orders below the comparison tolerance
    layers = GROUNDS["soft"]
    f = [2.0, 17.0, 100.0]
    H = REF.receptance(f, RADII, layers)
    H2 = REF.receptance(f, RADII, layers, quadrature=REF.RefQuadrature().refined(2.0))
    assert np.max(np.abs(H2 / H - 1.0)) < 1e-5


# -- the production code against the reference ----------------------------------------

def _compare(H, H_ref, label):
    ratio = H / H_ref
    mag = np.abs(ratio) - 1.0
    phase = np.degrees(np.angle(ratio))
    worst = int(np.argmax(np.abs(mag) + np.abs(phase) / PHASE_TOL_DEG * MAG_TOL))
    msg = (f"{label}: worst |H|/|H_ref| - 1 = {mag.flat[worst]:+.2e}, phase "
           f"{phase.flat[worst]:+.3f}° (max |Δ|: {np.abs(mag).max():.2e}, "
           f"{np.abs(phase).max():.3f}°)")
    assert np.all(np.abs(mag) < MAG_TOL), msg
    assert np.all(np.abs(phase) < PHASE_TOL_DEG), msg


@pytest.mark.parametrize("name", sorted(GROUNDS))
def test_layered_ground_matches_reference(name):
    layers = GROUNDS[name]
    H_ref = REF.receptance(FREQS, RADII, layers)
    H = _production(layers).receptance(FREQS, RADII)
    _compare(H, H_ref, f"{name} ground")


def test_homogeneous_halfspace_matches_reference():
    r = [0.0, 0.6, 2.0, 8.0, 16.0, 32.0]
    f = [10.0, 50.0]
    H_ref = REF.receptance(f, r, [HOMOGENEOUS])
    H = _production([HOMOGENEOUS]).receptance(f, r)
    _compare(H, H_ref, "homogeneous half-space")


def test_soft_minus_stiff_at_8_m():
    """Level difference soft - stiff at 8 m, dB: reference and production.

    Both methods (reference | production), 20 log10 |H_soft/H_stiff| at r = 8 m:

    ====  ======  ======
    f Hz  ref     prod
    ====  ======  ======
    2     -0.554  -0.554
    4     +0.100  +0.100
    5     +0.570  +0.570
    6     +1.141  +1.140
    8     +2.772  +2.773
    10    +5.915  +5.914
    ====  ======  ======

    The paper's "equal at low frequency" at 8 m holds within 1 dB below ~6 Hz only.
    """
    f = [2.0, 4.0, 5.0, 6.0, 8.0, 10.0]
    ref = _db(REF.receptance(f, [8.0], GROUNDS["soft"])[:, 0]
              / REF.receptance(f, [8.0], GROUNDS["stiff"])[:, 0])
    prod = _db(_production(GROUNDS["soft"]).receptance(f, [8.0])[:, 0]
               / _production(GROUNDS["stiff"]).receptance(f, [8.0])[:, 0])
    assert np.max(np.abs(prod - ref)) < 0.01
    assert np.all(np.abs(ref[:3]) < 1.0)          # 2-5 Hz: within 1 dB
    assert ref[4] > 2.5                           # 8 Hz: the soft ground is louder
