"""Scenario loader: the shipped files load, bad input is refused with a clear message."""

import math

import pytest

from railvib_ros.config import (PARAMETERS, ConfigError, builtin_scenarios, load_scenario,
                                scenario_from_parameters)


def test_reference_file_is_the_schema_default():
    # soft_passenger.yaml lists every parameter; the schema defaults must be the same case,
    # so files that list only their differences mean what they say.
    from_file = load_scenario("soft_passenger")
    defaults = scenario_from_parameters({})
    assert from_file.values == defaults.values
    assert from_file.digest == defaults.digest


def test_builtin_default_is_the_paper_reference_case():
    s = load_scenario(None)
    assert s.name == "soft_passenger"
    assert s.speed == 25.0
    assert s.ground.cs == (120.0, 350.0)                       # Table 1, soft
    assert s.vehicle["axle_positions"] == (0.0, 2.6, 7.0, 9.6)   # Table 3
    assert s.receivers.y == (0.0, 8.0, 16.0, 32.0)
    assert s.receivers.x == (0.0, 0.0, 0.0, 0.0)                 # mid-section


@pytest.mark.parametrize("name", builtin_scenarios())
def test_every_shipped_scenario_loads(name):
    s = load_scenario(name)
    assert s.name == name
    assert s.to_yaml().startswith("/**:")


def test_stiff_and_freight_differ_only_where_stated():
    soft, stiff = load_scenario("soft_passenger"), load_scenario("stiff_passenger")
    diff = {k for k in soft.values if soft.values[k] != stiff.values[k]}
    assert diff == {"scenario.name", "scenario.description", "ground.cp", "ground.cs"}
    freight = load_scenario("soft_freight")
    assert freight.vehicle["axle_positions"] == (0.0, 1.8, 6.0, 7.8)   # section 8.2
    assert freight.vehicle["axle_loads"] == (100e3,) * 4


def test_yaml_round_trip_keeps_the_digest(tmp_path):
    s = load_scenario("stiff_freight")
    p = tmp_path / "again.yaml"
    p.write_text(s.to_yaml())
    assert load_scenario(p).digest == s.digest


def test_overrides_are_validated_and_change_the_digest():
    base = load_scenario(None)
    fast = base.with_overrides({"simulation.speed": 40.0})
    assert fast.speed == 40.0 and fast.digest != base.digest
    with pytest.raises(ConfigError, match=r"simulation\.speed = -1\.0 m/s: must be in"):
        base.with_overrides({"simulation.speed": -1.0})


SECTIONS = sorted({p.name.split(".")[0] for p in PARAMETERS})


@pytest.mark.parametrize("section", SECTIONS)
def test_unknown_key_in_every_section_is_rejected(section):
    with pytest.raises(ConfigError, match="unknown parameter '%s.stifness'" % section):
        load_scenario({"/**": {"ros__parameters": {section: {"stifness": 1.0}}}})


def test_misspelt_key_suggests_the_right_one():
    with pytest.raises(ConfigError, match="ballast.stiffness"):
        load_scenario({"ballast.stifness": 1.0e8})


BAD = [
    ({"ground.thickness": [-3.0]}, r"ground\.thickness\[0\] = -3\.0 m: must be finite and > 0"),
    ({"ground.thickness": [0.0]}, r"ground\.thickness\[0\] = 0\.0 m: must be finite and > 0"),
    ({"ground.cs": [260.0, 350.0]}, r"ground\.cs\[0\] = 260\.0 m/s must be < ground\.cp\[0\]"),
    ({"ground.cs": [220.0, 350.0]}, r"Poisson's ratio -2\.13\d+: must be in \(-1, 0\.5\)"),
    ({"ground.loss_factor": [-0.1, 0.1]}, r"ground\.loss_factor\[0\] = -0\.1: must be in \[0"),
    ({"ground.loss_factor": [1.0, 0.1]}, r"ground\.loss_factor\[0\] = 1\.0: must be in \[0, 1\)"),
    ({"ground.cp": [240.0]}, r"ground\.cp has 1 values: must have len\(ground\.thickness\) \+ 1"),
    ({"ground.density": [0.0, 2000.0]}, r"ground\.density\[0\] = 0\.0 kg/m\^3"),
    ({"track.pad_stiffness": -2.1e8}, r"track\.pad_stiffness = -210000000\.0 N/m: must be"),
    ({"track.sleeper_mass": 0.0}, r"track\.sleeper_mass = 0\.0 kg: must be finite and > 0"),
    ({"track.n_bays": 60.0}, r"track\.n_bays = 60\.0: must be an integer"),
    ({"vehicle.wheelset_mass": 1200}, r"vehicle\.wheelset_mass = 1200: must be a double "
                                      r"\(write 1200\.0\)"),
    ({"vehicle.axle_loads": [1.0e5]}, r"vehicle\.axle_loads has 1 values: must have one per"),
    ({"vehicle.axle_positions": [0.0, 2.6, 2.0, 9.6]}, r"must start at 0\.0 and increase"),
    ({"vehicle.length": 9.0}, r"vehicle\.length = 9\.0 m: must exceed the axle span"),
    ({"vehicle.contact": "rigid"}, r"vehicle\.contact = 'rigid': must be one of"),
    ({"simulation.speed": math.nan}, r"simulation\.speed = nan m/s: must be in \(0, 160\]"),
    ({"simulation.speed": math.inf}, r"simulation\.speed = inf m/s"),
    ({"simulation.speed": 0.0}, r"simulation\.speed = 0\.0 m/s: must be in \(0, 160\]"),
    ({"receivers.y": [0.0, 8.0, 16.0, 60.0]}, r"receivers\.x\[3\] = 0\.0 m, receivers\.y\[3\] ="
                                              r" 60\.0 m: the farthest load point"),
    ({"receivers.y": [0.0, 8.0, math.nan, 32.0]}, r"receivers\.y\[2\] = nan m: must be finite"),
    ({"receivers.z": [0.0, -1.0, 0.0, 0.0]}, r"receivers\.z\[1\] = -1\.0 m: must be 0\.0"),
    ({"receivers.names": ["a", "a", "b", "c"]}, r"'a' appears twice"),
    ({"receivers.x": [0.0]}, r"receivers\.x has 1 values: must have one per receiver"),
    ({"analysis.smooth_window": "hamming"}, r"analysis\.smooth_window = 'hamming'"),
    ({"simulation.sample_rate": 400.0}, r"upper band edge 280\.5 Hz must be below the Nyquist"),
    ({"analysis.band_max": 400.0}, r"table_max_frequency = 300\.0 Hz must cover"),
    ({"ballast.equivalent_stiffness": 7.88e7}, r"give both \(> 0\) or neither"),
    ({"unevenness.levels": [10.0]}, r"unevenness\.levels has 1 values"),
    ({"stream.excitation": "rough"}, r"stream\.excitation = 'rough': must be one of"),
    ({"ground.thickness": "3.0"}, r"ground\.thickness = '3\.0': must be a list of double"),
]


@pytest.mark.parametrize("override, message", BAD)
def test_bad_value_names_parameter_value_and_range(override, message):
    with pytest.raises(ConfigError, match=message):
        load_scenario(None, overrides=override)


def test_bad_value_in_a_file_is_reported_before_any_work(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text("/**:\n  ros__parameters:\n    simulation:\n      speed: 25\n")
    with pytest.raises(ConfigError, match=r"simulation\.speed = 25: must be a double"):
        load_scenario(p)


def test_missing_file_and_unknown_builtin_are_clear(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        load_scenario(tmp_path / "nope.yaml")
    with pytest.raises(ConfigError, match="not a built-in scenario"):
        load_scenario("soft_pasenger")


def test_homogeneous_half_space_is_allowed():
    s = load_scenario(None, overrides={"ground.thickness": [], "ground.cp": [700.0],
                                       "ground.cs": [350.0], "ground.density": [2000.0],
                                       "ground.loss_factor": [0.1]})
    assert s.ground.thickness == ()


def test_every_parameter_is_documented_with_unit_and_range():
    for p in PARAMETERS:
        assert p.description, p.name
        assert p.type in ("double", "int", "bool", "string", "double[]", "int[]",
                          "string[]"), p.name
        if p.type in ("double", "double[]"):
            # ROS typing is strict: defaults of doubles must be floats.
            vals = p.default if isinstance(p.default, list) else [p.default]
            assert all(isinstance(x, float) for x in vals), p.name


def test_schema_defaults_agree_with_the_physics_dataclasses():
    # Two places state the Table 2/3 defaults (the file schema and the API dataclasses):
    # they must describe the same track and vehicle.
    from railvib_ros.track.model import TrackParams, VehicleParams
    s = load_scenario(None)
    tp = TrackParams(ballast_stiffness=7.88e7, ballast_damping=1.16e5)
    for key, val in s.track.items():
        want = getattr(tp, key)
        assert (want or ()) == (val or ()), key
    vp = VehicleParams.passenger()
    assert tuple(vp.axle_positions) == s.vehicle["axle_positions"]
    assert tuple(vp.axle_loads) == s.vehicle["axle_loads"]
    assert vp.wheelset_mass == s.vehicle["wheelset_mass"]
    assert vp.contact_stiffness == s.vehicle["contact_stiffness"]
    assert vp.length == s.vehicle["length"] == 23.0
    assert s.vehicle_params() == vp


def test_parameter_reference_document_is_current():
    # docs/parameters.md is generated from the schema; a changed schema must regenerate it.
    import pathlib
    from railvib_ros.config import parameters_markdown
    doc = pathlib.Path(__file__).resolve().parent.parent / "docs" / "parameters.md"
    assert doc.exists(), "docs/parameters.md is missing"
    assert doc.read_text() == parameters_markdown(), "run: python -m railvib_ros.config " \
        "> docs/parameters.md"


def test_physics_digest_ignores_pacing_and_follows_the_physics():
    """Launch at factor 0 and railvib_predict name the same physics (issue 14)."""
    base = load_scenario(None)
    paced = load_scenario(None, {"stream.real_time_factor": 0.0, "stream.passes": 3,
                                 "stream.block_length": 200, "scenario.name": "other"})
    assert paced.digest != base.digest                      # the whole configuration
    assert paced.physics_digest == base.physics_digest      # the same physics
    for name, value in (("simulation.speed", 30.0), ("analysis.band_max", 200.0),
                        ("unevenness.seed", 2), ("ground.cs", [121.0, 350.0])):
        assert load_scenario(None, {name: value}).physics_digest != base.physics_digest, name
