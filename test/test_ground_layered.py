"""Layered grounds of the paper's Table 1: dispersion, paper findings, convergence.

Independent references: the surface-wave dispersion code ``disba`` (Thomson–Haskell /
Dunkin, elastic, units km, km/s, g/cm³) and the findings of Triepaischajonsak & Thompson
(2015) §3 (docs/model.md, Validation).
"""

import math

import numpy as np
import pytest

from railvib_ros.ground.layered import Layer, LayeredGround

HALF_SPACE = Layer(thickness=math.inf, cp=700.0, cs=350.0, rho=2000.0, loss_factor=0.1)
TOP = {"soft": Layer(thickness=3.0, cp=240.0, cs=120.0, rho=1800.0, loss_factor=0.1),
       "stiff": Layer(thickness=3.0, cp=500.0, cs=250.0, rho=1800.0, loss_factor=0.1)}
SOFT = LayeredGround([TOP["soft"], HALF_SPACE])
STIFF = LayeredGround([TOP["stiff"], HALF_SPACE])


def _db(x):
    return 20.0 * np.log10(np.abs(x))


# Frequencies where the fundamental mode dominates the surface response within 100 m:
# on the soft ground above the ~18 Hz cut-on peak, on the stiff one above ~15 Hz.  Below,
# the response within 100 m (< 2 wavelengths at 5 Hz) is near field plus the half-space
# Rayleigh/leaky waves, and a phase gradient is not a modal phase velocity.
@pytest.mark.parametrize("name, freqs", [("soft", [20.0, 30.0, 50.0, 80.0, 150.0]),
                                         ("stiff", [15.0, 25.0, 40.0, 60.0, 100.0, 150.0])])
def test_fundamental_rayleigh_dispersion_matches_disba(name, freqs):
    """Phase velocity of the surface response = disba's fundamental Rayleigh mode (3 %)."""
    disba = pytest.importorskip("disba")
    top = TOP[name]
    ground = LayeredGround([top, HALF_SPACE])
    # disba: thickness km, vp km/s, vs km/s, density g/cm³; the half-space is the last row
    model = np.array([[top.thickness / 1e3, top.cp / 1e3, top.cs / 1e3, top.rho / 1e3],
                      [1.0, HALF_SPACE.cp / 1e3, HALF_SPACE.cs / 1e3, HALF_SPACE.rho / 1e3]])
    f = np.asarray(freqs)
    curve = disba.PhaseDispersion(*model.T)(np.sort(1.0 / f), mode=0, wave="rayleigh")
    c_ref = 1e3 * np.interp(f, 1.0 / curve.period[::-1], curve.velocity[::-1])
    for fi, ci in zip(f, c_ref):
        lam = ci / fi
        r = np.linspace(min(2.0 * lam, 50.0), min(8.0 * lam, 100.0), 80)
        phase = np.unwrap(np.angle(ground.receptance([fi], r)[0]))
        c = 2.0 * math.pi * fi / -np.polyfit(r, phase, 1)[0]
        # disba is elastic; η = 0.1 raises phase speeds by 1/Re(1/sqrt(1+iη)) - 1 = 0.4 %,
        # and higher modes/body waves bias a 6-wavelength gradient by < 1 % (measured
        # ≤ 0.9 %); 3 % is the tolerance
        assert c == pytest.approx(ci, rel=0.03), f"{name} ground, {fi} Hz"


def test_soft_over_stiff_driving_point_is_12_db_at_low_frequency():
    """§3: driving-point receptance ≈ 4x (12 dB) higher on the soft ground (∝ cs² ratio)."""
    f = np.array([1.0, 2.0, 5.0])
    ratio = _db(SOFT.receptance(f, [0.0])) - _db(STIFF.receptance(f, [0.0]))
    # (250/120)² = 12.75 dB for a homogeneous top layer; the half-space below the 3 m layer
    # stiffens the soft ground slightly more (measured 12.5 dB); paper: "around 12 dB"
    assert np.all(np.abs(ratio - 12.0) < 1.5)


def test_soft_ground_broad_peak_between_15_and_20_hz():
    """§3: a broad cut-on peak of the soft layer below 20 Hz (driving point and at 8 m)."""
    f = np.arange(2.0, 60.0, 0.5)
    H = SOFT.receptance(f, [0.0, 8.0])
    f_peak_0 = f[np.argmax(np.abs(H[:, 0]))]
    assert 15.0 <= f_peak_0 <= 20.0
    f_peak_8 = f[np.argmax(np.abs(H[:, 1]))]
    assert 15.0 <= f_peak_8 <= 20.0
    # broad: within 3 dB of the peak over more than 5 Hz at the driving point
    lev = _db(H[:, 0])
    assert np.ptp(f[lev > lev.max() - 3.0]) > 5.0


def test_transfer_receptance_at_0_6_m_below_driving_point():
    """§3: at 0.6 m ≈ 14 dB below 0 m (12–15 dB at 1–5 Hz), ≈ 10 dB at the soft peak."""
    f = np.array([1.0, 2.0, 3.0, 5.0])
    for ground in (SOFT, STIFF):
        H = ground.receptance(f, [0.0, 0.6])
        drop = _db(H[:, 0]) - _db(H[:, 1])
        assert np.all((drop > 12.0) & (drop < 15.0))
    f = np.arange(14.0, 22.0, 0.5)
    H = SOFT.receptance(f, [0.0, 0.6])
    at_peak = (_db(H[:, 0]) - _db(H[:, 1]))[np.argmax(np.abs(H[:, 0]))]
    # "about 10 dB (factor of 3)": ±1.5 dB, the reading accuracy of a factor from a plot
    assert abs(at_peak - 10.0) < 1.5


def test_soft_and_stiff_equal_at_8_m_at_low_frequency():
    """§3: at 8 m the two grounds agree at low frequency (the common half-space dominates).

    Measured: within 1 dB up to 5 Hz (0.7 dB at 1 Hz, 0.6 dB at 5 Hz), 2.8 dB at 8 Hz and
    5.9 dB at 10 Hz, where the soft layer's cut-on (peak near 18 Hz) takes over.  The
    paper's "equal at low frequencies" is therefore tested below 5 Hz, not up to 10 Hz.
    """
    f = np.arange(1.0, 5.01, 0.5)
    diff = _db(SOFT.receptance(f, [8.0])) - _db(STIFF.receptance(f, [8.0]))
    assert np.all(np.abs(diff) < 1.0)


def test_wavenumber_integration_converged():
    """Doubling the upper limit and halving every step changes |H| < 0.1 dB, phase < 1°.

    Checked for 0 ≤ r ≤ 100 m, 1–250 Hz, wherever |H(r)| ≥ 1e-4 |H(0)| (within 80 dB of
    the driving point).  Further out the response is a numerical floor: at 250 Hz the soft
    ground's transfer receptance at 30 m is already 135 dB below the driving point
    (material attenuation e^{-η k r/2}), and the absolute change there, bounded below,
    is what matters to any sum over load points.
    """
    f = np.array([1.0, 5.0, 16.0, 35.0, 80.0, 150.0, 250.0])
    r = np.arange(0.0, 100.01, 0.5)          # 0.5 m: the refined J0 grid is costly
    for ground in (SOFT, STIFF):
        refined = LayeredGround(ground.layers, ground.quadrature.refined(2.0))
        # one frequency per call: each then uses only its own k_max(f) (in a batch, a block
        # of frequencies shares the largest k_max of the block, which would flatter the test)
        coarse = np.vstack([ground.receptance([fi], r) for fi in f])
        fine = np.vstack([refined.receptance([fi], r) for fi in f])
        h0 = np.abs(fine[:, :1])
        # absolute change below 2e-5 of the driving point everywhere (measured ≤ 9e-6)
        assert np.max(np.abs(coarse - fine) / h0) < 2e-5
        live = np.abs(fine) >= 1e-4 * h0
        d_db = np.abs(_db(coarse) - _db(fine))[live]
        d_deg = np.degrees(np.abs(np.angle(coarse / fine)))[live]
        assert d_db.max() < 0.1
        assert d_deg.max() < 1.0


def test_three_layer_dispersion_matches_disba():
    """Three layers over a half-space (condensation applied three times) match disba.

    Velocity increasing with depth, η = 0.05.  A 0.1 m disc is used: with the 0.6 m disc
    the Rayleigh wavenumber at 200 Hz (k a ≈ 4) sits near the first zero of 2J1(ka)/(ka),
    which suppresses the fundamental mode (physics, not error; measured +43 % there).
    """
    disba = pytest.importorskip("disba")
    layers = [Layer(1.0, 200.0, 100.0, 1800.0, 0.05), Layer(2.0, 360.0, 180.0, 1850.0, 0.05),
              Layer(4.0, 600.0, 300.0, 1900.0, 0.05), Layer(math.inf, 900.0, 450.0, 2000.0, 0.05)]
    ground = LayeredGround(layers)
    model = np.array([[lay.thickness / 1e3 if math.isfinite(lay.thickness) else 1.0,
                       lay.cp / 1e3, lay.cs / 1e3, lay.rho / 1e3] for lay in layers])
    f = np.array([50.0, 80.0, 120.0, 200.0])
    curve = disba.PhaseDispersion(*model.T)(np.sort(1.0 / f), mode=0, wave="rayleigh")
    c_ref = 1e3 * np.interp(f, 1.0 / curve.period[::-1], curve.velocity[::-1])
    for fi, ci in zip(f, c_ref):
        lam = ci / fi
        r = np.linspace(4.0 * lam, 12.0 * lam, 120)
        H = ground.receptance([fi], r, load_diameter=0.1)[0]
        c = 2.0 * math.pi * fi / -np.polyfit(r, np.unwrap(np.angle(H)), 1)[0]
        # measured ≤ 0.8 %; damping alone shifts phase speeds by +0.1 % at η = 0.05
        assert c == pytest.approx(ci, rel=0.03), f"{fi} Hz"


def test_response_hardly_depends_on_the_other_frequencies_requested():
    """A value changes by the quadrature tolerance only when other frequencies are added.

    The grid depends on the lowest and highest frequency of a call (k₀, knee, k_max):
    < 2e-5 |H(0)|, measured 1.3e-5 at 100 Hz when 250 Hz is added, 1e-8 at 5 Hz.
    """
    r = np.arange(0.0, 100.01, 0.5)
    for f in (1.0, 5.0, 20.0, 100.0):
        alone = SOFT.receptance([f], r)[0]
        batch = SOFT.receptance([0.5, f, 250.0], r)[1]
        assert np.max(np.abs(alone - batch)) < 2e-5 * abs(batch[0])


def test_mobility_is_i_omega_times_receptance():
    """One code path: Y = iω H (e^{+iωt})."""
    f, r = np.array([3.0, 40.0]), np.array([0.0, 8.0])
    np.testing.assert_allclose(SOFT.mobility(f, r),
                               2j * np.pi * f[:, None] * SOFT.receptance(f, r), rtol=1e-14)
