"""Whole trains: consists of car presets, the circle sized for the train, unwrapping.

References: the paper's vehicle geometry (Table 3: 0 / 2.6 / 7.0 / 9.6 m from two adjacent
23 m coaches; §8.2: 0 / 1.8 / 6.0 / 7.8 m), the static beam-on-elastic-foundation envelope
(Hetényi 1946) and bookkeeping (unwrapping moves forces; every axle passes every sleeper of
the fully passed section once).
"""

import math

import numpy as np
import pytest

from railvib_ros import config as config_mod
from railvib_ros.config import ConfigError, load_scenario
from railvib_ros.track.model import TrackParams, VehicleParams, boef_deflection, laps_for, simulate

SOFT = TrackParams()


def test_adjacent_coaches_give_the_papers_vehicle():
    # Table 3: the paper's vehicle is the rear bogie of one 23 m coach and the front bogie of
    # the next: axles 0, 2.6, 7.0, 9.6 m.
    train = VehicleParams.consist(["coach", "coach"])
    pos = np.asarray(train.axle_positions)
    np.testing.assert_allclose(pos[2:6] - pos[2], [0.0, 2.6, 7.0, 9.6], atol=1e-9)
    assert train.length == pytest.approx(46.0) and train.n_axles == 8
    ref = VehicleParams.passenger()
    assert set(train.axle_loads) == set(ref.axle_loads)
    assert set(train.wheelset_masses) == {ref.wheelset_mass}
    # §8.2: two coupled freight wagons give 0, 1.8, 6.0, 7.8 m at the coupling
    fw = np.asarray(VehicleParams.consist(["freight_wagon"] * 2).axle_positions)
    np.testing.assert_allclose(fw[2:6] - fw[2], [0.0, 1.8, 6.0, 7.8], atol=1e-9)


def test_emu8_is_32_axles_and_190_m():
    emu = VehicleParams.consist("emu8")
    assert emu.n_axles == 32 and emu.length == pytest.approx(190.0)
    assert emu.span == pytest.approx(190.0 - 2 * 2.575)   # symmetric overhang of a car
    assert VehicleParams.consist(["emu8"]).axle_positions == emu.axle_positions
    # each car keeps its own Hertz constant, linearising to its own kH at its own load
    d0 = emu.static_compression(np.asarray(emu.axle_loads))
    lin = VehicleParams.consist("emu8", contact="hertz")
    d0 = lin.static_compression(np.asarray(lin.axle_loads))
    np.testing.assert_allclose(1.5 * np.asarray(lin.hertz_constants) * np.sqrt(d0),
                               lin.contact_stiffnesses, rtol=1e-12)


def test_locomotive_axle_load_and_wheel_from_its_class():
    loco = VehicleParams.locomotive()
    # DB class 185: 85 t on four axles, 1250 mm wheels
    assert sum(loco.axle_loads) == pytest.approx(85e3 * 9.81)
    assert loco.wheel_radius == 0.625
    # Hertz scaling kH ~ P^(1/3) R^(1/6) from Table 3's 2.42e9 N/m at 108.3 kN, 0.46 m
    want = 2.42e9 * (85e3 * 9.81 / 4 / 108.3e3) ** (1 / 3) * (0.625 / 0.46) ** (1 / 6)
    assert loco.contact_stiffness == pytest.approx(want, rel=1e-12)
    train = VehicleParams.consist(["locomotive", "freight_wagon", "freight_wagon"], gap=0.5)
    assert train.length == pytest.approx(18.9 + 2 * 23.0 + 2 * 0.5)
    assert train.wheel_radii[:4] == (0.625,) * 4 and train.wheel_radii[4:] == (0.46,) * 8


def test_paper_presets_keep_their_meaning():
    assert VehicleParams.passenger().axle_positions == (0.0, 2.6, 7.0, 9.6)
    assert VehicleParams.freight().axle_positions == (0.0, 1.8, 6.0, 7.8)


@pytest.mark.parametrize("cars, gap, match", [
    ([], None, r"consist = \[\]: must list at least one car"),
    (["coach", "tram"], None, r"consist\[1\] = 'tram' is not a car preset; known: coach"),
    ("ice4", None, r"consist = 'ice4' is not a train preset; known: emu8"),
    (["coach", 3.0], None, r"consist\[1\] = 3.0 must be"),
    (["coach"], -1.0, r"gap = -1.0 m must be in \[0.0, 100.0\)"),
])
def test_bad_consists_name_the_parameter_and_the_known_presets(cars, gap, match):
    with pytest.raises(ValueError, match=match):
        VehicleParams.consist(cars, gap=gap)


def test_config_presets_match_the_vehicle_module():
    assert set(config_mod.CAR_PRESETS) == set(VehicleParams.car_presets())
    assert set(config_mod.TRAIN_PRESETS) == set(VehicleParams.train_presets())


# ---- the circle sized for the train


def test_sized_for_follows_the_static_deflection_envelope():
    # BOEF envelope sqrt(2) e^{-beta d} <= 1e-3 at half a circumference from the train centre:
    # C >= span + 2 ln(sqrt(2)/1e-3)/beta; beta from s = kp keq/(kp + keq)/spacing.
    s = 2.1e8 * 7.88e7 / (2.1e8 + 7.88e7) / 0.6
    beta = (s / (4 * 1.26e7)) ** 0.25
    for veh in (VehicleParams.passenger(), VehicleParams.consist("emu8")):
        n = SOFT.sized_for(veh)
        assert n == math.ceil((veh.span + 2 * math.log(math.sqrt(2) / 1e-3) / beta) / 0.6)
        # at the window edge the closed-form deflection of the outer axle is below 1e-3 of
        # its peak, one bay fewer it is not
        edge = 0.5 * n * 0.6 - 0.5 * veh.span
        assert boef_deflection(edge, SOFT) < 1e-3 * boef_deflection(0.0, SOFT) * math.sqrt(2)
    assert SOFT.sized_for(VehicleParams.passenger()) == 37 <= 60   # the paper's 60 suffice


def test_simulate_refuses_a_circle_too_short_naming_the_bays_needed():
    emu = VehicleParams.consist("emu8")
    with pytest.raises(ValueError, match=r"n_bays = 60 .* n_bays must be >= 329"):
        simulate(SOFT, emu, speed=40.0, laps=2)


def test_laps_for_leaves_one_circumference_passed_by_every_axle():
    assert laps_for(VehicleParams.passenger(), SOFT) == 2
    emu = VehicleParams.consist("emu8")
    track = TrackParams(n_bays=SOFT.sized_for(emu))
    assert laps_for(emu, track) == 2
    # (laps C - span) / 2 >= C / 2 at laps_for, not one lap fewer
    c = track.circumference
    assert 2 * c - emu.span >= c > 1 * c - emu.span


def test_unwrapped_train_passes_every_sleeper_of_the_section_once_with_every_axle():
    # A three-coach train (12 axles, 64.6 m span) on its sized circle, 2 laps, smooth track.
    # Bookkeeping: the straight track carries what the circle carries; each sleeper within
    # fully_passed() of the middle carries the whole train once: one contiguous loaded
    # interval, and the time integral of its force is the train's impulse there, sum(P)
    # times the time one axle takes to cross one bay's share of the support (spacing /
    # speed), to the 1 % the discrete support and the dynamics leave on a smooth track.
    train = VehicleParams.consist(["coach"] * 3)
    track = TrackParams(n_bays=SOFT.sized_for(train))
    res = simulate(track, train, speed=30.0, laps=laps_for(train, track))
    forces, x = res.unwrap()
    nb = track.n_bays
    assert forces.shape[1] == (res.laps + 1) * nb
    np.testing.assert_allclose(forces.sum(axis=1), res.sleeper_forces.sum(axis=1),
                               rtol=1e-12)
    inside = np.abs(x) <= res.fully_passed()
    assert inside.sum() >= nb
    for i in np.flatnonzero(inside):
        idx = np.flatnonzero(forces[:, i] != 0.0)
        assert idx[-1] - idx[0] + 1 == idx.size
    # the whole impulse where the field of the outer axles (decay_length, 1e-3) is inside too
    inside = np.abs(x) <= res.fully_passed() - track.decay_length()
    impulse = forces[:, inside].sum(axis=0) / res.fs
    want = sum(train.axle_loads) * track.sleeper_spacing / res.speed
    np.testing.assert_allclose(impulse, want, rtol=0.01)
    # the middle sleeper sees the train centre pass in the middle of the run
    mid = np.argmin(np.abs(x))
    t_mid = res.time[np.argmin(np.abs(res.train_centre() - x[mid]))]
    assert abs(t_mid - res.time[-1] / 2) < 2 / res.fs + 0.6 / res.speed


# ---- configuration


def test_config_consist_builds_the_train_and_sizes_the_circle():
    s = load_scenario("soft_emu8")
    v = s.vehicle_params()
    assert v.n_axles == 32 and v.length == pytest.approx(190.0)
    assert s.passage_time == pytest.approx(190.0 / 40.0)
    tr = s.track_params(7.88e7, 1.16e5)
    assert tr.n_bays == tr.sized_for(v) == 329
    assert s.simulation_laps(tr) == 2
    # the default case is untouched: 60 bays, 4 laps, 300 straight sleepers
    d = load_scenario(None)
    t0 = d.track_params(7.88e7, 1.16e5)
    assert (t0.n_bays, d.simulation_laps(t0)) == (60, 4)
    # a user who sets more bays than needed keeps them
    more = s.with_overrides({"track.n_bays": 400, "ground.table_max_distance": 400.0})
    more = more.track_params(7.88e7, 1.16e5)
    assert more.n_bays == 400
    cars = load_scenario(None, {"vehicle.consist": ["locomotive", "coach", "coach"]})
    assert cars.vehicle_params().n_axles == 12


@pytest.mark.parametrize("override, match", [
    ({"vehicle.consist": ["coach", "tram"]},
     r"vehicle\.consist\[1\] = 'tram': must be one of 'coach', 'freight_wagon'"),
    ({"vehicle.consist": ["emu8", "coach"]}, r"a train preset \(emu8\) must be given alone"),
    ({"vehicle.consist": "coach"}, r"vehicle\.consist = 'coach': must be a list"),
    ({"unevenness.spectrum": "iso"}, r"unevenness\.spectrum = 'iso': must be one of"),
    ({"unevenness.spectrum": "user"}, r"unevenness\.wavelengths = \[\]: give the table"),
    ({"unevenness.wavelengths": [0.1], "unevenness.levels": [1.0]},
     r"set unevenness\.spectrum: user"),
])
def test_bad_consist_and_spectrum_config_is_a_config_error(override, match):
    with pytest.raises(ConfigError, match=match):
        load_scenario(None, override)


def test_config_spectrum_selects_the_unevenness():
    iso = load_scenario(None, {"unevenness.spectrum": "iso3095"}).unevenness()
    assert min(iso.wavelengths_m) == pytest.approx(0.0398, rel=1e-3)
    user = load_scenario(None, {"unevenness.spectrum": "user",
                                "unevenness.wavelengths": [0.63, 1.25],
                                "unevenness.levels": [20.0, 26.0]}).unevenness()
    assert user.levels_db_re_1um == (20.0, 26.0)
    assert load_scenario(None).unevenness().levels_db_re_1um[0] == pytest.approx(4.0)


def test_prediction_refuses_a_train_whose_track_outruns_the_ground_reach():
    # emu8 with the default 100 m ground reach: its sized straight track (987 sleepers,
    # 592 m) puts load points ~300 m from the receivers; refused before any track work.
    from railvib_ros.chain.hybrid import Chain
    scn = load_scenario("soft_emu8", {"ground.table_max_distance": 100.0,
                                      "ballast.equivalent_stiffness": 7.88e7,
                                      "ballast.equivalent_damping": 1.16e5})
    with pytest.raises(ConfigError, match=r"ground\.table_max_distance = 100\.0 m: .* raise "
                                          r"it to >= 297 m"):
        Chain(scn)
