"""Vehicle/track time-domain model: checks against closed forms and independent variants.

Reference values come from the beam-on-elastic-foundation formula (Hetényi 1946), from
statics (the ground carries the axle loads), from kinematics (sleeper-passing at v / spacing)
and from bookkeeping (unwrapping moves forces, it does not make them).
"""

import math

import numpy as np
import pytest

from railvib_ros.track import _kernels
from railvib_ros.track import model as track_mod
from railvib_ros.track.layout import straight_sleeper_x
from railvib_ros.track.model import (TrackParams, VehicleParams, boef_deflection,
                                     excitation_arguments, simulate)
from railvib_ros.track.unevenness import Unevenness, default_levels

SOFT = TrackParams(ballast_stiffness=7.88e7, ballast_damping=1.16e5)  # Table 2, soft ground


@pytest.fixture(scope="module")
def smooth():
    """Passenger vehicle, smooth track, axle loads, 25 m/s, 4 laps (the paper's reference)."""
    return simulate(SOFT, VehicleParams.passenger(), speed=25.0, laps=4, static_loads=True)


def _line_amplitude(signal, fs, f0):
    """Amplitude (same unit as ``signal``) of the DFT line nearest f0, mean removed."""
    x = signal - signal.mean()
    spec = np.abs(np.fft.rfft(x)) * 2.0 / x.size
    f = np.fft.rfftfreq(x.size, 1.0 / fs)
    return spec[np.argmin(np.abs(f - f0))], f, spec


# ---- 1. statics


@pytest.mark.parametrize("x0", [18.0, 18.3])  # over a sleeper, and mid-bay
def test_rail_deflection_matches_beam_on_elastic_foundation(smooth, x0):
    # Reference: BOEF u(x) = F0 beta/(2s) e^{-beta|x|}(cos + sin), s = kp*keq/(kp+keq)/0.6,
    # superposed over the four axles at their positions (nearest image on the 36 m circle).
    # 3 % of the peak (brief): covers the discrete support (the continuous formula has no
    # sleeper-bay variation, ~1 %) and the small dynamic amplification at 25 m/s.
    res = smooth
    u = res.rail_displacement(x0)
    circ = SOFT.circumference
    lead = res.wheel_x[:, 0]
    # wheels advance at the train speed, independently of res.wheel_x bookkeeping
    np.testing.assert_allclose(np.diff(np.unwrap(lead, period=circ)), 25.0 / res.fs,
                               rtol=1e-9)
    ref = np.zeros_like(u)
    for a, p in zip(res.vehicle.axle_positions, res.vehicle.axle_loads):
        d = np.mod(lead - a - x0 + 0.5 * circ, circ) - 0.5 * circ
        ref += boef_deflection(d, SOFT, p)
    peak = ref.max()
    assert peak == pytest.approx(0.64e-3, rel=0.02)  # the paper's ~0.65 mm peak (soft ground)
    assert np.max(np.abs(u - ref)) < 0.03 * peak


def test_sleeper_forces_add_up_to_the_axle_loads(smooth):
    # Statics: the rigid base carries the total axle load; only the (small) inertia of rail
    # and sleepers in the sleeper-passing motion makes the instantaneous sum differ. 0.5 %.
    total = sum(smooth.vehicle.axle_loads)
    s = smooth.sleeper_forces.sum(axis=1)
    assert np.max(np.abs(s / total - 1.0)) < 0.005


def test_sleeper_forces_are_compressive_under_the_train(smooth):
    # Compression > 0: the sleeper nearest the leading axle carries a positive force.
    k = np.argmin(np.abs(np.mod(smooth.wheel_x[:, 0:1] - SOFT.sleeper_positions
                                + 18.0, 36.0) - 18.0), axis=1)
    f = smooth.sleeper_forces[np.arange(k.size), k]
    assert np.all(f > 0.1 * 108.3e3)


# ---- 2. sleeper passing


def test_sleeper_passing_line_at_speed_over_spacing(smooth):
    # Kinematics: the support stiffness under a wheel repeats every 0.6 m, so the contact force
    # of the smooth track has its largest dynamic line at v / d = 25 / 0.6 = 41.67 Hz (the
    # 5.76 s record puts it exactly on DFT bin 240).
    amp, f, spec = _line_amplitude(smooth.contact_forces[:, 0], smooth.fs, 25.0 / 0.6)
    band = (f > 2.0) & (f < 500.0)
    assert f[band][np.argmax(spec[band])] == pytest.approx(25.0 / 0.6, abs=0.01)
    assert amp > 100.0  # N, a real line, not rounding


def test_sleeper_passing_line_disappears_on_nearly_continuous_support(smooth):
    # Independent variant: the same support per metre on sleepers 8 x closer (0.075 m:
    # pad, ballast and sleeper mass per sleeper / 8). The support stiffness then repeats at
    # 333 Hz, and nothing is left at 41.67 Hz but the (tiny) leakage of other components.
    # Required drop: 20 dB (the nominal line is ~ 1 kN, so < 100 N is left).
    fine = TrackParams(pad_stiffness=2.1e8 / 8, pad_damping=1.84e4 / 8,
                       pad_rotational_stiffness=SOFT.pad_rotational_stiffness / 8,
                       sleeper_mass=294.0 / 8, sleeper_spacing=0.075, n_bays=480,
                       elements_per_bay=1, ballast_stiffness=7.88e7 / 8,
                       ballast_damping=1.16e5 / 8)
    res = simulate(fine, VehicleParams.passenger(), speed=25.0, laps=2)
    nominal, _, _ = _line_amplitude(smooth.contact_forces[:, 0], smooth.fs, 25.0 / 0.6)
    left, _, _ = _line_amplitude(res.contact_forces[:, 0], res.fs, 25.0 / 0.6)
    assert left < 0.1 * nominal


def test_sleeper_passing_line_vanishes_with_the_wheelset_mass(smooth):
    # A massless wheel transmits its static load unchanged whatever the rail does; with
    # Mw = 1.2 kg (1/1000 of 1200 kg) the inertial force and so the line fall ~1000 x (60 dB).
    # Required: 40 dB.
    light = VehicleParams.passenger(wheelset_mass=1.2)
    res = simulate(SOFT, light, speed=25.0, laps=4)
    nominal, _, _ = _line_amplitude(smooth.contact_forces[:, 0], smooth.fs, 25.0 / 0.6)
    left, _, _ = _line_amplitude(res.contact_forces[:, 0], res.fs, 25.0 / 0.6)
    assert left < 0.01 * nominal


# ---- 6. nonlinear Hertz contact


def test_hertz_contact_loses_contact_stays_stable_and_never_pulls():
    # 30 + 20 lg(lambda / 0.1 m) dB, 26 dB above the default stand-in (4 + 20 lg): dynamic
    # forces (rms ~ 85 kN) comparable with the 108 kN static load, so the wheels leave the
    # rail (F = 0, ~17 % of the time here).
    # Stable: the second lap is not larger than the first (no growth), the force stays bounded
    # (10 x static), and halving the step leaves the rms force within 2 % (converged).
    lam = Unevenness.default().wavelengths_m
    rough = Unevenness(lam, tuple(default_levels(lam) + 26.0), seed=5)
    hertz = VehicleParams.passenger(contact="hertz")
    res = simulate(SOFT, hertz, speed=25.0, laps=2, unevenness=rough, static_loads=True)
    f = res.contact_forces
    assert np.all(np.isfinite(f))
    assert np.all(f >= 0.0)
    assert np.mean(f == 0.0) > 0.01  # loss of contact happens
    assert f.max() < 10 * 108.3e3
    n = f.shape[0] // 2
    assert np.std(f[n:]) < 1.5 * np.std(f[:n])
    half = simulate(SOFT, hertz, speed=25.0, laps=2, unevenness=rough, dt=res.dt / 2)
    assert np.std(half.contact_forces) == pytest.approx(np.std(f), rel=0.02)
    # the static equilibrium is the linearisation point: no transient on a smooth track
    still = simulate(SOFT, hertz, speed=25.0, laps=1, static_loads=True)
    linear = simulate(SOFT, VehicleParams.passenger(), speed=25.0, laps=1, static_loads=True)
    np.testing.assert_allclose(still.contact_forces, linear.contact_forces, rtol=5e-3)


def test_hertz_constant_linearises_to_kh_at_the_static_load():
    # F = C delta^1.5 ; dF/ddelta at F = P must be kH (closed form, no simulation).
    v = VehicleParams.passenger()
    c = v.hertz_constant()
    p = 108.3e3
    delta = (p / c) ** (2.0 / 3.0)
    assert 1.5 * c * math.sqrt(delta) == pytest.approx(v.contact_stiffness, rel=1e-12)


# ---- 7. unwrapping


def test_unwrap_conserves_force_and_loads_each_sleeper_during_one_passage(smooth):
    forces, x = smooth.unwrap()
    assert forces.shape == (smooth.time.size, 300)
    np.testing.assert_allclose(x, (np.arange(300) - 149.5) * 0.6, atol=1e-9)
    # bookkeeping: at every instant the straight track carries what the circle carries
    np.testing.assert_allclose(forces.sum(axis=1), smooth.sleeper_forces.sum(axis=1),
                               rtol=1e-12)
    # every straight sleeper is non-zero during one contiguous interval, at most one
    # circumference / speed long (1.44 s = 1440 samples), the 30 end sleepers partly
    loaded = forces != 0.0
    for i in range(300):
        idx = np.flatnonzero(loaded[:, i])
        assert idx.size > 0
        assert idx[-1] - idx[0] + 1 == idx.size  # one contiguous passage
        assert idx.size <= 1441
    # the circle is long enough: 15-18 m from the train centre (window edge 18 m) the forces
    # have decayed to < 1e-3 of the peak (BOEF envelope e^{-beta x}: ~1e-7 at 15 m - 4.8 m)
    d = np.abs(x[None, :] - smooth.train_centre()[:, None])
    assert np.max(np.abs(forces[d > 15.0])) < 1e-3 * np.max(np.abs(forces))
    # the middle sleeper (x = +-0.3 m) sees the train pass in the middle of the run
    mid = forces[:, 150]
    assert abs(smooth.time[np.argmax(mid)] - smooth.time[-1] / 2) < 0.5


def test_unwrap_generalises_to_other_lap_counts():
    res = simulate(SOFT, VehicleParams.freight(), speed=30.0, laps=2)
    forces, x = res.unwrap()
    assert forces.shape == (res.time.size, 180)
    np.testing.assert_allclose(forces.sum(axis=1), res.sleeper_forces.sum(axis=1),
                               rtol=1e-12)
    assert res.passage_time == pytest.approx(23.0 / 30.0)


@pytest.mark.parametrize("laps", [1, 2, 4])
def test_straight_sleeper_layout_is_the_centred_uniform_row(laps):
    # Uniform spacing: (i - (n - 1) / 2) spacing for n = (laps + 1) n_bays sleepers.
    track = TrackParams(n_bays=7, sleeper_spacing=0.55)
    n = (laps + 1) * 7
    np.testing.assert_allclose(straight_sleeper_x(track, laps),
                               (np.arange(n) - (n - 1) / 2) * 0.55, rtol=0, atol=1e-12)


def test_straight_sleeper_layout_of_uneven_bays_repeats_the_circle():
    # Bays 0.5, 0.7, 0.6 m: every lap copies the circle one circumference (1.8 m) on, and the
    # row is symmetric about 0 (first and last sleeper at -+ (laps C + 1.2 m) / 2).
    track = TrackParams(n_bays=3, bay_lengths=(0.5, 0.7, 0.6))
    xs = straight_sleeper_x(track, 2)
    np.testing.assert_allclose(np.diff(xs), [0.5, 0.7, 0.6, 0.5, 0.7, 0.6, 0.5, 0.7],
                               rtol=0, atol=1e-12)
    assert xs[0] == pytest.approx(-(2 * 1.8 + 1.2) / 2, abs=1e-12)
    assert xs[-1] == pytest.approx(-xs[0], abs=1e-12)


def test_default_step_follows_the_mode_cutoff_without_defects():
    # The wheel-flat scenario keeps modes to 6 kHz for its impacts; its unevenness-only run
    # has no defect (so no impact rate): the default step must still resolve those modes
    # (falling back to 0.25 ms, simulate would refuse its own choice).
    # Converged: halving the chosen step moves the sleeper forces by < 1 % rms.
    track = TrackParams(ballast_stiffness=7.88e7, ballast_damping=1.16e5, mode_cutoff=6000.0)
    rough = Unevenness.default()
    run = dict(speed=25.0, laps=1, unevenness=rough, static_loads=False)
    res = simulate(track, VehicleParams.passenger(), **run)
    assert res.dt * track.mode_cutoff <= 1.0
    half = simulate(track, VehicleParams.passenger(), dt=res.dt / 2, **run)
    diff = half.sleeper_forces - res.sleeper_forces
    assert np.sqrt(np.mean(diff ** 2)) < 0.01 * np.sqrt(np.mean(half.sleeper_forces ** 2))


# ---- 8. bad input


@pytest.fixture
def no_work(monkeypatch):
    """Make any track computation fail loudly: errors must come before any work."""
    def boom(*args, **kwargs):
        raise AssertionError("the modal model was built before the input was validated")
    # simulate builds (or fetches) the track's modal model first thing once the input is
    # accepted; the cache is replaced too, since an earlier test may have filled it.
    monkeypatch.setattr(track_mod, "modal_model", boom)
    monkeypatch.setattr(track_mod, "_cached_modal_model", boom)


@pytest.mark.parametrize("kwargs, match", [
    (dict(speed=0.0), "speed"),
    (dict(speed=-25.0), "speed"),
    (dict(track=TrackParams(n_bays=20)), "too short"),
    (dict(dt=1e-3), "too coarse for mode_cutoff"),
    (dict(vehicle="tgv"), "unknown"),
    (dict(laps=0), "laps"),
    (dict(static_loads=False), "nothing excites"),
    (dict(kernel="cuda"), "kernel"),
    (dict(modes="lanczos"), "modes"),
    (dict(unevenness="rough"), "unevenness"),
    (dict(dt=3e-4), "integer number of steps"),
])
def test_bad_input_is_rejected_before_any_work(no_work, kwargs, match):
    args = dict(track=SOFT, vehicle=VehicleParams.passenger(), speed=25.0, laps=1)
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        simulate(**args)


def test_bad_parameters_name_parameter_value_and_range():
    with pytest.raises(ValueError, match=r"ballast_stiffness = -1.0 N/m must be in \(0.0"):
        TrackParams(ballast_stiffness=-1.0)
    with pytest.raises(ValueError, match="bay_lengths"):
        TrackParams(bay_lengths=(0.6,) * 59)
    with pytest.raises(ValueError, match="contact"):
        VehicleParams.passenger(contact="rigid")
    with pytest.raises(ValueError, match="unknown"):
        VehicleParams.from_name("tram")
    with pytest.raises(ValueError, match="excitation"):
        excitation_arguments("rough")


def test_excitation_helper_maps_the_three_runs():
    assert excitation_arguments("smooth") == {"static_loads": True, "unevenness": None}
    assert excitation_arguments("unevenness")["static_loads"] is False
    total = excitation_arguments("total", seed=4)
    assert total["static_loads"] is True and total["unevenness"].seed == 4


# ---- kernels


def test_numba_kernel_and_numpy_twin_agree_to_rounding():
    # Same maths in two implementations (loops compiled by numba / vectorised numpy): the
    # only differences are the order of additions, i.e. rounding (~1e-12 relative).
    pytest.importorskip("numba")
    rough = Unevenness.default(seed=2)
    # the last one has per-axle masses, contact stiffnesses and Hertz constants, so that the
    # per-wheel indexing of both implementations is compared too
    uneven = VehicleParams.passenger(contact="hertz", wheelset_mass=(1200.0, 900.0, 1500.0,
                                                                     1200.0),
                                     contact_stiffness=(2.42e9, 2.0e9, 2.42e9, 3.0e9),
                                     hertz_coefficient=(1.0e11, 0.9e11, 1.1e11, 1.0e11))
    for vehicle in (VehicleParams.passenger(), VehicleParams.passenger(contact="hertz"),
                    uneven):
        a = simulate(SOFT, vehicle, laps=1, unevenness=rough, kernel="numba")
        b = simulate(SOFT, vehicle, laps=1, unevenness=rough, kernel="numpy")
        scale = np.max(np.abs(a.contact_forces))
        np.testing.assert_allclose(a.contact_forces, b.contact_forces, rtol=0,
                                   atol=1e-9 * scale)
        np.testing.assert_allclose(a.sleeper_forces, b.sleeper_forces, rtol=0,
                                   atol=1e-9 * scale)


def test_numba_and_numpy_agree_for_a_train_on_the_dense_route():
    # The dense route (whole-model shapes, no Bloch sums) with 12 wheels of different masses
    # and contact constants: the kernel's per-wheel loops against the twin's matrices.
    pytest.importorskip("numba")
    train = VehicleParams.consist(["locomotive", "coach"], contact="hertz")
    track = TrackParams(n_bays=SOFT.sized_for(train), mode_cutoff=1500.0)
    rough = Unevenness.default(seed=3)
    a = simulate(track, train, speed=40.0, laps=1, unevenness=rough, modes="dense",
                 kernel="numba")
    b = simulate(track, train, speed=40.0, laps=1, unevenness=rough, modes="dense",
                 kernel="numpy")
    c = simulate(track, train, speed=40.0, laps=1, unevenness=rough, modes="cyclic")
    scale = np.max(np.abs(a.contact_forces))
    assert c.n_modes == a.n_modes
    for other in (b, c):  # rounding only (as in the tests above)
        np.testing.assert_allclose(a.contact_forces, other.contact_forces, rtol=0,
                                   atol=1e-9 * scale)
        np.testing.assert_allclose(a.sleeper_forces, other.sleeper_forces, rtol=0,
                                   atol=1e-9 * scale)


def test_bloch_and_plain_sums_agree_without_and_with_defects(monkeypatch):
    # A uniform circle can run on either summation route of the kernel: sums by Bloch
    # wavenumber from the bay-0 shapes, or plain sums over the whole shapes (the route
    # simulate takes for small runs, _bloch_sums_pay). The modes are the same; only the
    # order of additions differs, so rounding: 1e-12 of the peak force (measured 2e-14).
    # With defects (a flat at contact_fs > fs, chunked; a voided sleeper in the Newton
    # solve) the same holds, and the defect terms stay on the whole shapes either way.
    pytest.importorskip("numba")
    from railvib_ros.track.defects import VoidedSleeper, WheelFlat
    rough = Unevenness.default(seed=2)
    cases = [dict(vehicle=VehicleParams.passenger(), laps=1, unevenness=rough),
             dict(vehicle=VehicleParams.passenger(contact="hertz"), laps=2, unevenness=rough,
                  defects=[WheelFlat(1, 0.05), VoidedSleeper(0.3, 1e-3)],
                  contact_fs=4000.0)]
    for kw in cases:
        monkeypatch.setattr(track_mod, "_bloch_sums_pay", lambda *a: True)
        a = simulate(SOFT, speed=25.0, **kw)
        monkeypatch.setattr(track_mod, "_bloch_sums_pay", lambda *a: False)
        b = simulate(SOFT, speed=25.0, **kw)
        scale = np.max(np.abs(a.contact_forces))
        for x, y in ((a.contact_forces, b.contact_forces),
                     (a.sleeper_forces, b.sleeper_forces)):
            np.testing.assert_allclose(x, y, rtol=0, atol=1e-12 * scale)


def test_bloch_and_plain_sums_agree_on_an_odd_circle_of_three_elements_per_bay(monkeypatch):
    # An odd number of wavenumbers has no self-paired p = N/2 in the folded twiddle sums, and
    # with 3 elements per bay one element in 3 ends in the next bay (two twiddle rows): the
    # Bloch route must still equal the plain sums to rounding (1e-12 of the peak force).
    pytest.importorskip("numba")
    tr = TrackParams(n_bays=61, elements_per_bay=3)
    run = dict(laps=1, unevenness=Unevenness.default(seed=3))
    monkeypatch.setattr(track_mod, "_bloch_sums_pay", lambda *a: True)
    a = simulate(tr, VehicleParams.passenger(), **run)
    monkeypatch.setattr(track_mod, "_bloch_sums_pay", lambda *a: False)
    b = simulate(tr, VehicleParams.passenger(), **run)
    scale = np.max(np.abs(b.contact_forces))
    for x, y in ((a.contact_forces, b.contact_forces), (a.sleeper_forces, b.sleeper_forces)):
        np.testing.assert_allclose(x, y, rtol=0, atol=1e-12 * scale)


def test_summation_route_follows_the_measured_costs():
    # The kernel's costs measured section by section on both routes (track._bloch_sums_pay):
    # the 4-axle run on 60 bays (147 modes, 8 rail DOFs per bay) is cheaper on the plain
    # sums, emu8 on its 329 bays (806 modes) on the Bloch sums; bench/bench_track.py times
    # both routes of both runs.
    train = VehicleParams.consist("emu8")
    for track, n_wheels, bloch in ((TrackParams(), 4, False),
                                   (TrackParams(n_bays=TrackParams().sized_for(train)), 32,
                                    True)):
        model = track_mod.modal_model(track, "cyclic")
        assert track_mod._bloch_sums_pay(n_wheels, model.lam.size, model.blk_start,
                                         model.period) == bloch


def test_non_uniform_spacing_keeps_statics():
    # Alternating 0.55 / 0.65 m bays: the ground still carries the axle loads (0.5 %), and
    # the sleepers sit where the bay lengths put them.
    bays = tuple([0.55, 0.65] * 30)
    tr = TrackParams(bay_lengths=bays)
    res = simulate(tr, VehicleParams.passenger(), speed=25.0, laps=1)
    assert tr.circumference == pytest.approx(36.0)
    np.testing.assert_allclose(tr.sleeper_positions[:3], [0.0, 0.55, 1.2])
    s = res.sleeper_forces.sum(axis=1)
    assert np.max(np.abs(s / (4 * 108.3e3) - 1.0)) < 0.005
    forces, x = res.unwrap()
    np.testing.assert_allclose(forces.sum(axis=1), s, rtol=1e-12)
    assert x[0] == pytest.approx(-x[-1])


def test_kernel_codes_are_distinct():
    assert _kernels.LINEAR != _kernels.HERTZ


def test_cyclic_and_dense_modal_solutions_agree_to_rounding():
    # Two routes to the same truncated damped modal model: Bloch waves per wavenumber on the
    # uniform circle, and the whole 540-DOF finite-element model. Only rounding separates
    # them (1e-9 of the peak force; measured ~1e-10). 61 bays x 3 elements: odd count.
    rough = Unevenness.default(seed=3)
    for tr in (SOFT, TrackParams(n_bays=61, elements_per_bay=3)):
        a = simulate(tr, VehicleParams.passenger(), laps=1, unevenness=rough, modes="cyclic")
        b = simulate(tr, VehicleParams.passenger(), laps=1, unevenness=rough, modes="dense")
        assert a.n_modes == b.n_modes
        scale = np.max(np.abs(b.contact_forces))
        np.testing.assert_allclose(a.contact_forces, b.contact_forces, rtol=0,
                                   atol=1e-9 * scale)
        np.testing.assert_allclose(a.sleeper_forces, b.sleeper_forces, rtol=0,
                                   atol=1e-9 * scale)
        np.testing.assert_allclose(a.rail_displacement(3.1), b.rail_displacement(3.1),
                                   rtol=0, atol=1e-9 * 1e-3)


def test_sleeper_forces_by_fft_equal_the_matrix_product():
    # On a uniform circle the ground forces go through one inverse FFT over the Bloch
    # wavenumbers (_track_fe.sleeper_forces); the matrix product Re(sleeper_map @ eta) is
    # the definition. Random modal states, even and odd bay counts: rounding only (1e-12
    # of the largest force).
    from railvib_ros.track.fe import modal_cyclic, sleeper_forces
    rng = np.random.default_rng(7)
    for tr in (TrackParams(n_bays=24), TrackParams(n_bays=25, elements_per_bay=3)):
        model = modal_cyclic(tr)
        er, ei = rng.standard_normal((2, 300, model.lam.size)) * 1e-6
        ref = er @ model.sleeper_map.real.T - ei @ model.sleeper_map.imag.T
        got = sleeper_forces(model, er, ei)
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12 * np.max(np.abs(ref)))


def test_uniform_bay_lengths_override_the_spacing():
    # bay_lengths of 0.5 m everywhere (sleeper_spacing left at 0.6): the cyclic route must use
    # 0.5 m, as the dense route does; the sleeper-passing line moves to 25 / 0.5 = 50 Hz.
    tr = TrackParams(bay_lengths=(0.5,) * 72, n_bays=72)
    a = simulate(tr, VehicleParams.passenger(), laps=1, modes="cyclic")
    b = simulate(tr, VehicleParams.passenger(), laps=1, modes="dense")
    np.testing.assert_allclose(a.sleeper_forces, b.sleeper_forces, rtol=0, atol=1e-4)
    _, f, spec = _line_amplitude(a.contact_forces[:, 0], a.fs, 50.0)
    band = (f > 2.0) & (f < 500.0)
    assert f[band][np.argmax(spec[band])] == pytest.approx(50.0, abs=0.7)
