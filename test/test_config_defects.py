"""The ``defects.*`` section of the scenario schema (parallel arrays per defect kind)."""

import pytest

from railvib_ros.config import ConfigError, load_scenario
from railvib_ros.track.defects import WheelFlat

FLAT = "soft_passenger_wheel_flat"


def test_wheel_flat_scenario_builds_its_defect():
    scn = load_scenario(FLAT)
    assert scn.defects() == (WheelFlat(2, 0.05),)
    assert scn.vehicle["contact"] == "hertz"
    # the default scenario has none, and an empty section is the default
    assert load_scenario(None).defects() == ()


def test_all_kinds_in_parallel_arrays():
    scn = load_scenario(FLAT, {
        "defects.wheel_flat.wheelset": [0, 3], "defects.wheel_flat.length": [0.05, 0.04],
        "defects.wheel_flat.depth": [], "defects.wheel_flat.start": [],
        "defects.wheel_flat.shape": [],
        "defects.rail_dip.x": [1.0], "defects.rail_dip.length": [1.0],
        "defects.rail_dip.depth": [1e-3],
        "defects.rail_joint.x": [-5.0], "defects.rail_joint.gap": [0.01],
        "defects.rail_joint.dip_angle": [0.01]})
    kinds = [d.kind for d in scn.defects()]
    assert kinds == ["wheel_flat", "wheel_flat", "rail_dip", "rail_joint"]
    assert scn.defects()[1].depth is None and scn.defects()[1].shape == "rounded"


BAD = [
    ({"defects.wheel_flat.length": [0.05, 0.02]},
     r"defects\.wheel_flat\.length has 2 values: must have one per "
     r"defects\.wheel_flat\.wheelset \(1\)"),
    ({"defects.wheel_flat.shape": ["new", "new"]}, r"defects\.wheel_flat\.shape has 2 values: "
                                                   r"must be \[\] or one per"),
    ({"defects.wheel_flat.wheelset": [4]},
     r"defects\.wheel_flat\.wheelset = 4 must be in \[0, 3\] \(the vehicle has 4"),
    ({"defects.wheel_flat.wheelset": [-1]}, r"defects\.wheel_flat\.wheelset\[0\] = -1: must be"),
    ({"defects.wheel_flat.wheelset": [1.0]}, r"wheelset\[0\] = 1\.0: must be an integer"),
    ({"defects.wheel_flat.length": [0.0]}, r"defects\.wheel_flat\.length\[0\] = 0\.0 m: must "
                                           r"be in \(0, 10\]"),
    ({"defects.wheel_flat.length": [3.5]}, r"defects\.wheel_flat\.length = 3\.5 m must be in "
                                           r"\(0, 2\.89\) m \(the wheel circumference"),
    ({"defects.wheel_flat.shape": ["square"]}, r"shape\[0\] = 'square': must be one of"),
    ({"vehicle.contact": "linear"}, r"vehicle\.contact = 'linear': defects need 'hertz'"),
    ({"defects.contact_sample_rate": 1500.0},
     r"defects\.contact_sample_rate = 1500\.0 Hz must be an integer multiple"),
    ({"defects.rail_dip.x": [100.0], "defects.rail_dip.length": [1.0],
      "defects.rail_dip.depth": [1e-3]}, r"defects\.rail_dip\.x = 100 m must be in \["),
    ({"defects.rail_dip.x": [0.0], "defects.rail_dip.length": [1.0],
      "defects.rail_dip.depth": [-1e-3]}, r"defects\.rail_dip\.depth\[0\] = -0\.001 m"),
    ({"defects.rail_joint.x": [0.0], "defects.rail_joint.gap": [0.0],
      "defects.rail_joint.dip_angle": [0.01]}, r"defects\.rail_joint\.gap\[0\] = 0\.0 m"),
]


@pytest.mark.parametrize("override, message", BAD)
def test_bad_defect_values_name_parameter_value_and_range(override, message):
    with pytest.raises(ConfigError, match=message):
        load_scenario(FLAT, overrides=override)


def test_voided_sleeper_and_consist_axles():
    scn = load_scenario(FLAT, {"defects.voided_sleeper.x": [3.0],
                               "defects.voided_sleeper.gap": [1e-3]})
    assert [d.kind for d in scn.defects()] == ["wheel_flat", "voided_sleeper"]
    with pytest.raises(ConfigError, match=r"defects\.voided_sleeper\.x = 60\.0 m must be in "
                                          r"\[-54, 54\) m"):
        load_scenario(FLAT, {"defects.voided_sleeper.x": [60.0],
                             "defects.voided_sleeper.gap": [1e-3]})
    with pytest.raises(ConfigError, match=r"defects\.voided_sleeper\.gap\[0\] = 0\.0 m"):
        load_scenario(FLAT, {"defects.voided_sleeper.x": [0.0],
                             "defects.voided_sleeper.gap": [0.0]})
    # a voided sleeper alone needs no Hertz contact (no impact)
    load_scenario(None, {"defects.voided_sleeper.x": [0.0], "defects.voided_sleeper.gap": [1e-3]})


def test_wheelsets_of_a_consist():
    emu = {"vehicle.consist": ["emu8"], "defects.wheel_flat.wheelset": [31]}
    assert load_scenario(FLAT, emu).defects()[0].wheelset == 31
    emu["defects.wheel_flat.wheelset"] = [32]
    with pytest.raises(ConfigError, match=r"wheelset = 32 must be in \[0, 31\]"):
        load_scenario(FLAT, emu)
