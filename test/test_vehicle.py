"""Vehicle parameters: per-axle quantities, their validation and their use by the track model.

References: bookkeeping identities (a per-axle tuple of equal values is the same vehicle as
the scalar) and the Hertz law's own algebra (linearisation at the static load).
"""

import numpy as np
import pytest

from railvib_ros.track.model import TrackParams, VehicleParams, simulate
from railvib_ros.track.unevenness import Unevenness


def test_per_axle_fields_broadcast_and_keep_scalars():
    v = VehicleParams.passenger()
    assert v.wheelset_mass == 1200.0  # old call sites keep a float
    assert v.wheelset_masses == (1200.0,) * 4
    assert v.wheel_radius == 0.46 and v.wheel_radii == (0.46,) * 4
    assert v.contact_stiffnesses == (2.42e9,) * 4
    w = VehicleParams.passenger(wheelset_mass=[1000, 1100, 1200, 1300.0],
                                wheel_radius=(0.45, 0.46, 0.47, 0.48))
    assert w.wheelset_mass == (1000.0, 1100.0, 1200.0, 1300.0)
    assert w.wheel_radii == (0.45, 0.46, 0.47, 0.48)
    assert hash(w) is not None  # still a frozen, hashable record


def test_hertz_constants_per_axle_linearise_to_each_contact_stiffness():
    # P = C_H d0^1.5 and kH = 1.5 C_H d0^0.5 at the static load (Hertz algebra): with one
    # kH for the vehicle, every axle gets the same C_H (from the mean load).
    v = VehicleParams.passenger(contact="hertz")
    ch = np.asarray(v.hertz_constants)
    d0 = v.static_compression(np.asarray(v.axle_loads))
    np.testing.assert_allclose(1.5 * ch * np.sqrt(d0), v.contact_stiffness, rtol=1e-12)
    with pytest.raises(ValueError, match="hertz_coefficient"):
        VehicleParams.passenger(contact_stiffness=(2.4e9, 2.5e9, 2.4e9, 2.5e9)).hertz_constant()


@pytest.mark.parametrize("field, value, match", [
    ("wheelset_mass", 0.0, r"wheelset_mass = 0.0 kg must be in \(0.0, inf\)"),
    ("wheelset_mass", (1200.0, -1.0, 1200.0, 1200.0), r"wheelset_mass\[1\] = -1.0 kg"),
    ("wheelset_mass", (1200.0, 1200.0), r"one per axle \(4 values\)"),
    ("wheel_radius", 0.0, r"wheel_radius = 0.0 m must be in \(0.2, 0.75\]"),
    ("wheel_radius", -0.46, r"wheel_radius = -0.46 m"),
    ("wheel_radius", 460.0, r"wheel_radius = 460.0 m must be in"),  # mm for m
    ("wheel_radius", (0.46, 0.46, 0.0, 0.46), r"wheel_radius\[2\] = 0.0 m"),
    ("contact_stiffness", -1.0, r"contact_stiffness = -1.0 N/m"),
    ("hertz_coefficient", 0.0, r"hertz_coefficient = 0.0 N/m\^1.5"),
])
def test_bad_per_axle_values_name_parameter_value_and_range(field, value, match):
    with pytest.raises(ValueError, match=match):
        VehicleParams.passenger(**{field: value})


def test_equal_per_axle_values_give_the_scalar_vehicle_exactly():
    # The kernel takes one mass, kH and C_H per wheel; a tuple of equal values is the same
    # vehicle as the scalar, and the same arithmetic runs: results equal to the bit.
    track = TrackParams()
    rough = Unevenness.default(seed=5)
    a = simulate(track, VehicleParams.passenger(contact="hertz"), laps=1, unevenness=rough)
    b = simulate(track, VehicleParams.passenger(contact="hertz", wheelset_mass=(1200.0,) * 4,
                                                contact_stiffness=(2.42e9,) * 4),
                 laps=1, unevenness=rough)
    np.testing.assert_array_equal(a.contact_forces, b.contact_forces)
    np.testing.assert_array_equal(a.sleeper_forces, b.sleeper_forces)
