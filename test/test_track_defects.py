"""Impacts of local defects in the vehicle/track model (track.simulate(defects=...)).

One Hertz wheelset (100 kN, 1200 kg, the paper's kH) on the reference track, one lap: each check
against something independent of the time stepping — a closed form (the quasi-static wheel
following the flat, the rigid-rail contact-loss speed), Newton's second law over a revolution,
the linear-contact limit, a convergence study, the track's own sleeper-passing modulation, and
scipy's decimation of the undecimated run.
"""

import math

import numpy as np
import pytest
from scipy import signal

from railvib_ros.chain.decimation import decimate
from railvib_ros.track.defects import RailDip, RailJoint, VoidedSleeper, WheelFlat
from railvib_ros.track.model import TrackParams, VehicleParams, simulate

P, MW, R = 100e3, 1200.0, 0.46
FLAT = WheelFlat(0, 0.05, start=3.0)  # 50 mm rounded, depth L^2/(16 R) = 0.34 mm


def wheelset(load=P, contact_stiffness=2.42e9):
    return VehicleParams(name="one", axle_positions=(0.0,), axle_loads=(load,),
                         wheelset_mass=MW, contact_stiffness=contact_stiffness,
                         contact="hertz")


def peaks(res, n=4):
    return np.array([e.peak_force for e in res.events()[:n]])


def test_low_speed_flat_follows_the_quasi_static_geometry():
    # At 0.5 m/s a 100 mm flat (depth 1.36 mm) passes in 0.2 s: forcing at 5 Hz, far below
    # the wheel-on-track resonance (~46 Hz = sqrt(k_track / Mw) / 2 pi). The wheel then drops
    # into the flat along its profile r(t) and the contact force is P - Mw r''(t): it
    # *unloads* as the wheel starts to drop (r'' > 0 at the leading edge), is loaded at the
    # middle. The flat's edges (r'' jumps) also ring the resonance; both signals are
    # low-passed at 15 Hz to compare the quasi-static parts. Tolerance 5 % of the peak:
    # the neglected compliance term is (f / 46 Hz)^2 = 1.2 % at 5 Hz, ~5 % at 10 Hz.
    L, v, start = 0.1, 0.5, 3.0
    res = simulate(TrackParams(n_bays=24), wheelset(), speed=v, laps=1, fs=2000.0,
                   defects=[WheelFlat(0, L, start=start)])
    t, f = res.contact_time, res.contact_forces[:, 0]
    d = L ** 2 / (16 * R)
    sp = v * t - start
    inside = (sp >= 0) & (sp < L)
    rdd = np.where(inside, 0.5 * d * (2 * np.pi * v / L) ** 2 * np.cos(2 * np.pi * sp / L), 0)
    sos = signal.butter(4, 15.0, fs=res.contact_fs, output="sos")
    got = signal.sosfiltfilt(sos, f - P)
    expected = signal.sosfiltfilt(sos, -MW * rdd)
    near = np.abs(t - start / v) < 1.5
    assert np.max(np.abs(got[near] - expected[near])) < 0.05 * np.max(np.abs(expected))
    # the wheel unloads first: the force just after the leading edge is below P
    entry = (sp > 0) & (sp < 0.1 * L)
    assert np.mean(got[entry]) < -0.5 * np.max(np.abs(expected))


def test_wheel_loses_contact_above_a_speed():
    # Rigid-rail bound: the wheel keeps contact while gravity-free load P can give it the
    # acceleration the profile asks, Mw d/2 (2 pi v/L)^2 <= P; for d = L^2/(16R) that is
    # v <= sqrt(32 P R / Mw) / (2 pi) = 5.57 m/s whatever L. A flexible track rises as it
    # unloads and helps the wheel follow, so below that speed contact is certainly kept.
    v_rigid = math.sqrt(32 * P * R / MW) / (2 * math.pi)
    slow = simulate(TrackParams(), wheelset(), speed=0.9 * v_rigid, laps=1, fs=20000.0,
                    defects=[FLAT])
    assert all(e.min_force > 0.1 * P for e in slow.events())
    fast = simulate(TrackParams(), wheelset(), speed=30.0, laps=1, fs=20000.0,
                    defects=[FLAT])
    ev = fast.events()
    assert ev and all(e.contact_lost for e in ev)
    # while in the air the Hertz force is exactly zero over a stretch of samples (not a dip
    # through zero): at least 0.5 ms of the 1.7 ms the flat takes to pass
    f = fast.contact_forces[:, 0]
    assert np.max(np.convolve(f == 0.0, np.ones(10), "valid")) == 10


def test_peak_force_grows_with_speed_then_levels_off():
    # Published trend (Steenbergen 2008, Wear 265: stiffness-governed, nonlinear dependence at
    # low speed, contact loss beyond a critical speed; the wheel that has left the rail lands
    # from a height bounded by the flat depth, so the impact cannot grow without limit): the
    # peak rises with speed, and at high speed its growth slows down.
    speeds = [5.0, 10.0, 20.0, 40.0, 60.0]
    pk = {v: peaks(simulate(TrackParams(), wheelset(), speed=v, laps=1, fs=20000.0,
                            defects=[FLAT])).max() for v in speeds}
    assert P < pk[5.0] < pk[10.0] < pk[40.0]
    assert pk[20.0] < pk[40.0] <= pk[60.0] * 1.02
    slope_mid = (pk[40.0] - pk[20.0]) / 20.0
    slope_high = (pk[60.0] - pk[40.0]) / 20.0
    assert slope_high < 0.5 * slope_mid


def test_peak_scaling_with_flat_depth_and_axle_load():
    # A linear wheel/track system gives a dynamic increment F_peak - P proportional to the
    # flat depth (+6.02 dB per doubling) and independent of the static load (superposition).
    # * 10 m/s, contact kept: the contact spring (kH = 2.42e9 N/m) carries < 5 % of the
    #   compliance of the wheel on the track (~1e8 N/m), so its nonlinearity hardly shows:
    #   +6.02 dB within 0.3 dB.
    # * 30 m/s, the wheel leaves the rail and lands: the Hertz law with loss of contact makes
    #   the depth scaling differ from +6 dB by more than 1 dB, and the increment depends on
    #   the load. For the load, the Hertz constant C_H (wheel/rail geometry) is kept: kH of
    #   the twice-loaded wheelset is 2^(1/3) x (kH = 1.5 C_H^(2/3) P^(1/3)).
    def increment(speed, depth, load=P):
        veh = wheelset(load, contact_stiffness=2.42e9 * (load / P) ** (1 / 3))
        res = simulate(TrackParams(), veh, speed=speed, laps=1, fs=20000.0,
                       defects=[WheelFlat(0, 0.05, depth=depth, start=3.0)])
        return peaks(res).max() - load
    assert wheelset(2 * P, contact_stiffness=2.42e9 * 2 ** (1 / 3)).hertz_constant() == \
        pytest.approx(wheelset().hertz_constant(), rel=1e-12)
    sub = 20 * math.log10(increment(10.0, 2e-4) / increment(10.0, 1e-4))
    assert sub == pytest.approx(6.02, abs=0.3)
    base = increment(30.0, 2e-4)
    deep = 20 * math.log10(increment(30.0, 4e-4) / base)
    heavy = 20 * math.log10(increment(30.0, 2e-4, 2 * P) / base)
    assert abs(deep - 6.02) > 1.0
    assert abs(heavy) > 1.0


def test_impulse_balance_over_one_revolution():
    # Newton: over a window between two impacts, integral (F - P) dt = Mw (zdot_end -
    # zdot_start). Midway between impacts the wheel's vertical velocity is the small
    # sleeper-passing motion (~1 mm/s: Mw zdot ~ 1 N s) against an impact impulse
    # integral |F - P| dt of ~100 N s: tolerance 2 % of the latter.
    res = simulate(TrackParams(), wheelset(), speed=30.0, laps=1, fs=20000.0, defects=[FLAT])
    t, f = res.contact_time, res.contact_forces[:, 0]
    ev = res.events()
    rev = 2 * math.pi * R / 30.0
    for e in ev[1:3]:
        w = (t >= e.time - 0.5 * rev) & (t < e.time + 0.5 * rev)
        net = np.trapezoid(f[w] - P, t[w])
        gross = np.trapezoid(np.abs(f[w] - P), t[w])
        assert gross > 50.0
        assert abs(net) < 0.02 * gross


def test_impact_peak_converges_in_step_and_mode_cutoff():
    # Halving the internal step and doubling the mode cut-off each change the peak
    # impact force by < 2 %. At 30 m/s the wheel leaves the rail and lands (the sharpest
    # impact of the speed range). Converged from a 6 kHz cut-off (the paper's 3 kHz is 3 %
    # off: config/soft_passenger_wheel_flat.yaml sets 6 kHz).
    def run(fc, dt):
        return peaks(simulate(TrackParams(mode_cutoff=fc), wheelset(), speed=30.0, laps=1,
                              fs=20000.0, dt=dt, defects=[FLAT]))
    ref = run(6000.0, 5e-5)
    half_step = run(6000.0, 2.5e-5)
    more_modes = run(12000.0, 5e-5)
    assert np.max(np.abs(half_step / ref - 1)) < 0.02
    assert np.max(np.abs(more_modes / ref - 1)) < 0.02


def test_dip_response_does_not_depend_on_where_it_is():
    # The circle is periodic in the sleeper spacing (0.6 m) and the dip is evaluated exactly
    # under the wheel: a dip moved by whole bays gives the same impact (start transients only:
    # 0.5 %); moved by half a bay, it differs by at most the sleeper-passing modulation: the
    # relative peak-to-peak of the smooth-track contact force (the support stiffness under
    # the wheel varies along a bay by the same fraction for any load), applied to the peak.
    def run(x, defects=True):
        return simulate(TrackParams(), wheelset(), speed=30.0, laps=1, fs=20000.0,
                        defects=[RailDip(x, 0.5, 1e-3)] if defects else ())
    at = {x: run(x).events()[0] for x in (0.0, 6.0, -12.0, 0.3)}
    smooth = run(0.0, defects=False).contact_forces[:, 0]
    steady = smooth[smooth.size // 3:]
    mod = steady.max() - steady.min()
    assert mod > 0
    for x in (6.0, -12.0):
        assert at[x].peak_force == pytest.approx(at[0.0].peak_force, rel=5e-3)
        assert at[x].time - at[0.0].time == pytest.approx(x / 30.0, abs=1e-12)
    assert abs(at[0.3].peak_force - at[0.0].peak_force) <= mod / P * at[0.0].peak_force


def test_decimated_sleeper_forces_equal_scipy_on_the_full_rate_run():
    # contact_fs runs the kernel in chunks and decimates the sleeper forces; the same run at
    # fs = 20 kHz (one chunk) decimated afterwards must agree to rounding, and so must the
    # contact forces (same steps).
    fine = simulate(TrackParams(), wheelset(), speed=30.0, laps=1, fs=20000.0, defects=[FLAT])
    both = simulate(TrackParams(), wheelset(), speed=30.0, laps=1, fs=1000.0,
                    contact_fs=20000.0, defects=[FLAT])
    n = both.contact_forces.shape[0]
    scale = np.max(np.abs(fine.contact_forces))
    assert np.max(np.abs(both.contact_forces - fine.contact_forces[:n])) < 1e-9 * scale
    ref = decimate(fine.sleeper_forces[:n], 20)
    assert np.max(np.abs(both.sleeper_forces - ref)) < 1e-9 * np.max(np.abs(ref))
    assert both.sleeper_forces.shape == (both.time.size, 60)
    assert [e.time for e in both.events()] == [e.time for e in fine.events()]


def test_events_are_in_time_order_with_their_kinematics():
    veh = VehicleParams.passenger(contact="hertz")
    res = simulate(TrackParams(), veh, speed=25.0, laps=1, fs=20000.0,
                   defects=[WheelFlat(2, 0.05), RailDip(0.0, 1.0, 5e-4),
                            RailJoint(4.0, 0.008, 0.01)])
    ev = res.events()
    times = [e.time for e in ev]
    assert times == sorted(times)
    kinds = {k: [e for e in ev if e.kind == k] for k in ("wheel_flat", "rail_dip",
                                                         "rail_joint")}
    # every axle passes each rail defect once; the flat hits once per revolution
    assert sorted(e.wheelset for e in kinds["rail_dip"]) == [0, 1, 2, 3]
    assert sorted(e.wheelset for e in kinds["rail_joint"]) == [0, 1, 2, 3]
    n_rev = res.time[-1] * 25.0 / (2 * math.pi * 0.46)
    assert abs(len(kinds["wheel_flat"]) - n_rev) <= 1
    for e in ev:  # the peak lies in the event window, and exceeds the static load
        assert e.time - 0.05 <= e.peak_time <= e.time + math.pi * 0.46 / 25.0
        assert e.peak_force > e.static_load


@pytest.mark.parametrize("kwargs, match", [
    (dict(defects=[WheelFlat(4, 0.05)]), r"wheel_flat\.wheelset = 4 must be in \[0, 3\]"),
    (dict(defects=[WheelFlat(0, 3.0)]), r"wheel_flat\.length = 3 m must be in \(0, 2\.89"),
    (dict(defects=[RailDip(-70.0, 1.0, 1e-3)]), r"rail_dip\.x = -70 m must be in \["),
    (dict(defects=[VoidedSleeper(0.0, 1e-3)]), r"voided_sleeper\.x = 0 m must be in \[-0, 0\) m: "
                                               r"half a circumference"),
    (dict(defects=[FLAT], contact_fs=1500.0), r"contact_fs = 1500 Hz must be an integer"),
])
def test_bad_defect_input_is_refused_before_any_work(kwargs, match):
    veh = VehicleParams.passenger(contact="hertz")
    with pytest.raises(ValueError, match=match):
        simulate(TrackParams(), veh, speed=25.0, laps=1, **kwargs)


def test_defects_need_the_hertz_contact():
    with pytest.raises(ValueError, match=r"defects need vehicle contact = 'hertz'"):
        simulate(TrackParams(), VehicleParams.passenger(), laps=1, defects=[FLAT])


# --------------------------------------------------------------------------- voided sleeper

def _voided(gap, x=0.0, **kw):
    veh = VehicleParams.passenger(contact="hertz")
    return simulate(TrackParams(), veh, speed=25.0, laps=4, fs=1000.0,
                    defects=[VoidedSleeper(x, gap)], **kw)


@pytest.fixture(scope="module")
def sound():
    return simulate(TrackParams(), VehicleParams.passenger(contact="hertz"), speed=25.0,
                    laps=4, fs=1000.0)


def test_voided_sleeper_kernel_and_numpy_twin_agree():
    from railvib_ros.track import _kernels
    if not _kernels.HAVE_NUMBA:
        pytest.skip("numba not installed: the twin is the only kernel")
    veh = VehicleParams.passenger(contact="hertz")
    args = dict(speed=25.0, laps=2, fs=1000.0, defects=[VoidedSleeper(0.0, 2e-4)])
    a = simulate(TrackParams(), veh, kernel="numba", **args)
    b = simulate(TrackParams(), veh, kernel="numpy", **args)
    # same maths; Newton stops at 1e-11 of the load and LU vs solve round differently
    scale = np.max(np.abs(a.sleeper_forces))
    np.testing.assert_allclose(a.sleeper_forces, b.sleeper_forces, rtol=0, atol=1e-8 * scale)
    np.testing.assert_allclose(a.contact_forces, b.contact_forces, rtol=0,
                               atol=1e-8 * np.max(a.contact_forces))


def test_wide_void_carries_nothing_and_its_load_goes_to_the_neighbours(sound):
    # A 5 mm void is wider than any deflection (0.6 mm): the straight sleeper never touches
    # its ballast, so the ground force under it is zero (to rounding) all the time. The
    # circular sleeper stands for four other straight sleepers (the other laps): those are
    # sound, and carry what they carry without the void (1 %: the ring-down of the pass
    # over the void has long decayed when the train comes round again).
    res = _voided(5e-3)
    f, xs = res.unwrap()
    f0, _ = sound.unwrap()
    i = int(np.argmin(np.abs(xs)))
    nb = res.track.n_bays
    assert np.max(np.abs(f[:, i])) < 1e-6
    for other in (i - nb, i + nb):
        assert f[:, other].max() == pytest.approx(f0[:, other].max(), rel=1e-2)
    # the neighbours take over: their peak grows (by 28 % measured)
    assert f[:, i - 1].max() > 1.1 * f0[:, i - 1].max()
    assert f[:, i + 1].max() > 1.1 * f0[:, i + 1].max()
    # vertical equilibrium: the correction is internal, the ground still carries the axle
    # loads; same tolerance as the sound track's own sum (dynamic part, < 1 %)
    p_total = sum(res.vehicle.axle_loads)
    assert np.max(np.abs(f.sum(axis=1) - p_total)) < 0.01 * p_total
    assert np.max(np.abs(f0.sum(axis=1) - p_total)) < 0.01 * p_total


def test_closing_void_carries_the_ballast_force_less_the_gap(sound):
    # A 0.2 mm void under a sleeper whose loaded deflection is ~0.46 mm (keq = 7.88e7 N/m,
    # 36.4 kN peak): the sleeper closes the gap under the axles and then presses the ballast
    # by keq (u - gap) + ceq u' >= 0; while it hangs the force is zero. Independent bounds
    # (monotonicity of a support made weaker): the voided sleeper deflects at least as much
    # as the sound one, u >= u0, so its peak force is >= the sound peak - keq gap; and the
    # weaker support attracts less load than the sound one: peak < sound peak.
    gap = 2e-4
    res = _voided(gap)
    f, xs = res.unwrap()
    f0, _ = sound.unwrap()
    i = int(np.argmin(np.abs(xs)))
    keq = res.track.ballast_stiffness
    assert f0[:, i].max() - keq * gap <= f[:, i].max() < f0[:, i].max()
    assert f[:, i].min() >= -1e-6                       # a support cannot pull
    # a vanishing gap is the sound sleeper where the linear ballast is in compression
    thin, _ = _voided(1e-12).unwrap()
    loaded = f0[:, i] > 0.05 * f0[:, i].max()
    np.testing.assert_allclose(thin[loaded, i], f0[loaded, i], rtol=0,
                               atol=2e-2 * f0[:, i].max())


def test_voided_sleeper_is_gated_to_its_straight_sleeper():
    # events: every axle passes the voided sleeper once, at its position
    res = _voided(5e-3, x=6.0)
    ev = [e for e in res.events() if e.kind == "voided_sleeper"]
    assert sorted(e.wheelset for e in ev) == [0, 1, 2, 3]
    with pytest.raises(ValueError, match=r"voided_sleeper\.x = 60 m must be in \[-54, 54\)"):
        _voided(5e-3, x=60.0)
