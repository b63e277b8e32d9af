"""Contact force from unevenness against the coupled receptance model (§5.3 of the paper).

Reference (independent of the time-domain code): a single wheelset on an infinite, continuously
supported two-layer track, in the frequency domain,

    F(w) = r(w) / (alpha_r + alpha_w + alpha_c),  alpha_w = -1/(w^2 Mw),  alpha_c = 1/kH,

alpha_r the point receptance of an Euler beam (EI, m) with distributed rotational pad stiffness
K = k_theta / d on the layers pad (kp + iw cp)/d, sleeper mass ms/d, support (keq + iw ceq)/d:

    EI w'''' - K w'' + (s(w) - m w^2) w = F delta(x),
    alpha_r = 1/(2 pi) int dk / (EI k^4 + K k^2 + S) = (1/c1 - 1/c2) / (2 EI (z1 - z2)),

with z1, z2 the roots of EI z^2 + K z + S = 0 and c_i = sqrt(-z_i), Re c_i > 0 (residues; for
K = 0 and w = 0 this is the BOEF 1/(8 EI beta^3)). e^{+iwt} convention.
"""

import numpy as np
import pytest

from railvib_ros.track.model import TrackParams, VehicleParams, simulate
from railvib_ros.track.unevenness import Unevenness

SOFT = TrackParams(ballast_stiffness=7.88e7, ballast_damping=1.16e5)


def continuous_track_receptance(freqs, tr):
    """Point receptance (m/N, complex, e^{+iwt}) of the continuously supported track."""
    w = 2 * np.pi * np.asarray(freqs, dtype=float)
    d = tr.sleeper_spacing
    kp = (tr.pad_stiffness + 1j * w * tr.pad_damping) / d
    kb = (tr.ballast_stiffness + 1j * w * tr.ballast_damping) / d
    ms = tr.sleeper_mass / d
    s = kp * (kb - w ** 2 * ms) / (kp + kb - w ** 2 * ms)
    S = s - tr.rail_mass * w ** 2
    EI = tr.bending_stiffness
    K = tr.pad_rotational_stiffness / d
    disc = np.sqrt(K ** 2 - 4 * EI * S + 0j)
    z1 = (-K + disc) / (2 * EI)
    z2 = (-K - disc) / (2 * EI)
    c1 = np.sqrt(-z1 + 0j)
    c2 = np.sqrt(-z2 + 0j)
    return (1 / c1 - 1 / c2) / (2 * EI * (z1 - z2))


def test_receptance_formula_reduces_to_beam_on_elastic_foundation():
    # static limit with K = 0: 1/(8 EI beta^3), beta = (s/4EI)^{1/4}
    tr = TrackParams(pad_rotational_stiffness=0.0)
    s = tr.foundation_modulus()
    beta = (s / (4 * tr.bending_stiffness)) ** 0.25
    got = continuous_track_receptance([1e-6], tr)[0]
    assert got.real == pytest.approx(1 / (8 * tr.bending_stiffness * beta ** 3), rel=1e-6)


def _bands(f_nominal_min=2.5, f_nominal_max=250.0):
    k = np.arange(-6, 25)  # exact base-10 centres 10**(k/10)
    centres = 10.0 ** (k / 10.0)
    return centres[(centres > f_nominal_min * 0.95) & (centres < f_nominal_max * 1.05)]


def test_contact_force_from_unevenness_matches_coupled_receptance_model():
    # One wheelset (the receptance model knows one contact), unevenness alone, 25 m/s, 4 laps.
    single = VehicleParams(name="single", axle_positions=(0.0,), axle_loads=(108.3e3,),
                           wheelset_mass=1200.0, contact_stiffness=2.42e9, length=23.0)
    res = simulate(SOFT, single, speed=25.0, laps=4, unevenness=Unevenness.default(seed=4),
                   static_loads=False)
    fs = res.fs
    r = res.roughness[:, 0]  # what the wheel actually rolled over
    f_sim = res.contact_forces[:, 0]
    n = r.size
    freqs = np.fft.rfftfreq(n, 1.0 / fs)
    alpha = np.zeros(freqs.size, dtype=complex)
    w = 2 * np.pi * freqs[1:]
    alpha[1:] = (continuous_track_receptance(freqs[1:], SOFT) - 1 / (w ** 2 * 1200.0)
                 + 1 / 2.42e9)
    h = np.zeros_like(alpha)
    h[1:] = 1 / alpha[1:]
    f_model = np.fft.irfft(np.fft.rfft(r) * h, n)
    # Hann window on both: removes the start-up of the simulation and the wrap-around of the
    # circular filtering (impulse response << 5.76 s) alike.
    win = np.hanning(n)
    s_sim = np.abs(np.fft.rfft(win * f_sim)) ** 2
    s_mod = np.abs(np.fft.rfft(win * f_model)) ** 2
    errors = []
    for fc in _bands():
        inside = (freqs >= fc * 10 ** -0.05) & (freqs < fc * 10 ** 0.05)
        errors.append(10 * np.log10(s_sim[inside].sum() / s_mod[inside].sum()))
    errors = np.array(errors)
    # 1 dB in every band (brief). Differences left: discrete support (sleeper-passing
    # modulation, ~0.1-0.3 dB), the 36 m circle instead of an infinite beam.
    print("band errors dB", np.round(errors, 2))
    assert np.max(np.abs(errors)) < 1.0, np.round(errors, 2)
