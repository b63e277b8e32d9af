"""Homogeneous half-space: closed forms the layered-ground model must reproduce.

Independent references: the static disc-load and Boussinesq solutions (Johnson, Contact
Mechanics §3.4), the Rayleigh speed of a Poisson solid, and the classic cosh/sinh form of
the Kausel–Roësset layer matrix.
"""

import math

import numpy as np
import pytest

from railvib_ros.ground import _kernels as K
from railvib_ros.ground.layered import Layer, LayeredGround

CP, CS, RHO, ETA = 240.0, 120.0, 1800.0, 0.1      # cp = 2 cs: ν = 1/3 exactly
NU = 1.0 / 3.0
G_DAMPED = RHO * CS ** 2 * (1.0 + 1j * ETA)         # hysteretic modulus, e^{+iωt}
A = 0.3                                             # disc radius of the 0.6 m load
HOMOGENEOUS = LayeredGround([Layer(thickness=math.inf, cp=CP, cs=CS, rho=RHO,
                                   loss_factor=ETA)])


def test_static_disc_centre_displacement():
    """At 0.1 Hz the disc centre moves (1-ν)P/(π a G*) (uniform pressure, Johnson §3.4)."""
    H = HOMOGENEOUS.receptance([0.1], [0.0])[0, 0]
    ref = (1.0 - NU) / (math.pi * A * G_DAMPED)
    # dynamic correction ~ (kₛ a)² = (2π·0.1·0.3/120)² ≈ 2.5e-7 and quadrature error
    # ~1e-6: the 2 % is loose; 0.5 % still leaves a wide margin
    assert abs(H / ref - 1.0) < 0.005


@pytest.mark.parametrize("r", [3.0, 5.0, 10.0])
def test_boussinesq_far_field(r):
    """Far from the disc (r ≥ 10 a) the static response is (1-ν)P/(2π G* r)."""
    ref = (1.0 - NU) / (2.0 * math.pi * G_DAMPED * r)
    H = HOMOGENEOUS.receptance([0.1], [r])[0, 0]
    # |H| within 2 % (issue); at 0.1 Hz the radiation term adds a phase O(kₛ r) ≤ 0.05 rad
    # at 10 m, so the complex value is checked at 0.01 Hz (kₛ r ≤ 0.005) within 1 %
    assert abs(abs(H) / abs(ref) - 1.0) < 0.02
    H_low = HOMOGENEOUS.receptance([0.01], [r])[0, 0]
    assert abs(H_low / ref - 1.0) < 0.01


def test_static_disc_closed_form_matches_boussinesq_far_away():
    """The elliptic-integral disc solution used for the static part tends to Boussinesq."""
    r = np.array([0.0, 3.0, 30.0])
    u = K.static_disc_displacement(r, A)
    assert u[0] == pytest.approx(1.0 / (math.pi * A), rel=1e-12)
    # next term of the expansion is O((a/r)²): 1 % at 3 m, 1e-4 at 30 m
    assert u[1] == pytest.approx(1.0 / (2.0 * math.pi * r[1]), rel=0.01)
    assert u[2] == pytest.approx(1.0 / (2.0 * math.pi * r[2]), rel=1e-4)


def _rayleigh(f, eta):
    """Complex Rayleigh wavenumber of the ν = 1/3 solid, rad/m.

    c_R = 0.9325 cs is the root of the Rayleigh equation for ν = 1/3 (Graff, Wave Motion
    in Elastic Solids, §6.1).  Hysteretic damping scales every wave speed by
    sqrt(1+iη), so k_R = ω/(c_R sqrt(1+iη)).
    """
    return 2.0 * math.pi * f / (0.9325 * CS * np.sqrt(1.0 + 1j * eta))


@pytest.mark.parametrize("eta", [0.1, 0.02])
def test_rayleigh_phase_velocity_far_field(eta):
    """The phase gradient over several wavelengths gives the (damped) Rayleigh speed."""
    f = 50.0
    k_R = _rayleigh(f, eta)
    lam = 2.0 * math.pi / k_R.real                     # 2.24 m
    r = np.linspace(5.0 * lam, 14.0 * lam, 120)
    ground = LayeredGround([Layer(math.inf, CP, CS, RHO, eta)])
    phase = np.unwrap(np.angle(ground.receptance([f], r)[0]))
    slope = np.polyfit(r, phase, 1)[0]
    # body waves along the surface (∝ r^-2, and for η = 0.1 the P wave attenuating
    # 2.2x slower than the Rayleigh wave) modulate the phase by a few % of a radian
    # around the Rayleigh phase; over 9 wavelengths that biases the gradient < 0.5 %
    assert 2.0 * math.pi * f / -slope == pytest.approx(2.0 * math.pi * f / k_R.real, rel=0.02)


def test_rayleigh_amplitude_decays_as_inverse_sqrt_r_times_attenuation():
    """Far-field amplitude ∝ r^-1/2 e^{-α r}, α = -Im k_R (η = 0.02, 10–30 wavelengths)."""
    f, eta = 50.0, 0.02
    k_R = _rayleigh(f, eta)
    lam = 2.0 * math.pi / k_R.real
    r = np.linspace(10.0 * lam, 30.0 * lam, 200)
    H = LayeredGround([Layer(math.inf, CP, CS, RHO, eta)]).receptance([f], r)[0]
    envelope = np.abs(H) * np.sqrt(r) * np.exp(-k_R.imag * r)
    # residual body-wave ripple decays like (k r)^-3/2: ±2.6 % measured at 10 wavelengths,
    # bound ±4 %.  With
    # η = 0.1 the slower-attenuating P wave would grow to ±25 % of the Rayleigh wave by
    # 30 wavelengths, which is physics, not error, hence the light damping here.
    assert envelope.max() / envelope.min() < 1.08
    # and the attenuation really is there: without e^{α r} the envelope falls by e^{-α Δr}
    raw = np.abs(H) * np.sqrt(r)
    assert raw[-1] / raw[0] == pytest.approx(np.exp(k_R.imag * (r[-1] - r[0])), rel=0.05)


def test_layer_of_half_space_material_is_transparent():
    """Splitting a half-space into layers of its own material changes nothing."""
    omega = np.array([2 * math.pi * 5.0, 2 * math.pi * 80.0])
    k = np.linspace(0.001, 40.0, 3000)
    lam2 = RHO * CP ** 2 * (1 + 1j * ETA)

    def g(h):
        n = len(h)
        return K.surface_compliance(k, omega, np.array(h), np.full(n, G_DAMPED),
                                    np.full(n, RHO), np.full(n, RHO / lam2),
                                    np.full(n, RHO / G_DAMPED))
    ref = g([math.inf])
    # only rounding differs (the condensation is exact algebra)
    assert np.max(np.abs(g([3.0, math.inf]) / ref - 1)) < 1e-10
    assert np.max(np.abs(g([0.5, 1.0, 2.0, math.inf]) / ref - 1)) < 1e-10


def test_layer_matrix_equals_hyperbolic_form():
    """The overflow-free layer matrix equals Kausel–Roësset's cosh/sinh form where that works."""
    h, rho = 3.0, RHO
    lam2 = rho * CP ** 2 * (1 + 1j * ETA)
    om = np.array([[2 * math.pi * 20.0]])
    k = np.array([0.3, 1.0, 2.0, 5.0])
    kp2, ks2 = om ** 2 * rho / lam2, om ** 2 * rho / G_DAMPED
    got = K.layer_stiffness(k, h, G_DAMPED, rho, om ** 2, kp2, ks2)
    c = om / k
    r = np.sqrt(1 - c ** 2 * rho / lam2)
    s = np.sqrt(1 - c ** 2 * rho / G_DAMPED)
    Cr, Sr = np.cosh(k * r * h), np.sinh(k * r * h)
    Cs, Ss = np.cosh(k * s * h), np.sinh(k * s * h)
    D = 2 * (1 - Cr * Cs) + (1 / (r * s) + r * s) * Sr * Ss
    q = k * rho * c ** 2 / D
    ref = (q * (Cr * Ss / s - r * Sr * Cs),
           q * (Cr * Cs - r * s * Sr * Ss - 1) - k * G_DAMPED * (1 + s ** 2),
           q * (r * Sr - Ss / s), q * (Cs - Cr),
           q * (Sr * Cs / r - s * Cr * Ss), q * (s * Ss - Sr / r))
    for a, b in zip(got, ref):
        # the hyperbolic form loses ~e^{2kh}·eps to cancellation (1e-10 at k = 5)
        assert np.max(np.abs(a / b - 1)) < 1e-8
