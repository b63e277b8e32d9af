"""Bad input is rejected once, at the API edge, naming the parameter, value and range."""

import math

import numpy as np
import pytest

from railvib_ros.ground.layered import Layer, LayeredGround, Quadrature, equivalent_support
from railvib_ros.ground.table import MobilityTable

HALF_SPACE = Layer(thickness=math.inf, cp=700.0, cs=350.0, rho=2000.0, loss_factor=0.1)
TOP = dict(thickness=3.0, cp=240.0, cs=120.0, rho=1800.0, loss_factor=0.1)
SOFT = LayeredGround([Layer(**TOP), HALF_SPACE])


@pytest.mark.parametrize("field, value, match", [
    ("thickness", 0.0, r"layer\.thickness = 0\.0 m must be > 0"),
    ("thickness", -1.0, r"layer\.thickness = -1\.0 m must be > 0"),
    ("thickness", math.nan, r"layer\.thickness = nan m"),
    ("cs", 260.0, r"layer\.cs = 260\.0 m/s must be < cp = 240\.0 m/s"),
    ("cs", 240.0, r"layer\.cs = 240\.0 m/s must be < cp = 240\.0 m/s"),
    ("cs", 0.0, r"layer\.cs = 0\.0 m/s must be finite and > 0"),
    ("cp", math.inf, r"layer\.cp = inf m/s must be finite and > 0"),
    ("cs", 215.0, r"Poisson ratio = .* must be in \(-1, 0\.5\)"),      # cp/cs < sqrt(4/3)
    ("rho", -1800.0, r"layer\.rho = -1800\.0 kg/m\^3 must be finite and > 0"),
    ("loss_factor", -0.1, r"layer\.loss_factor = -0\.1 must be finite and in \[0, 1\)"),
])
def test_bad_layer_parameter_names_field_value_and_range(field, value, match):
    """Each Layer field is checked when the Layer is built."""
    with pytest.raises(ValueError, match=match):
        Layer(**{**TOP, field: value})


def test_poisson_ratio_of_one_half_cannot_be_reached():
    """ν ≥ 0.5 would need cp = ∞ or cs = 0 (both rejected above): ν < 0.5 for finite cp.

    ν = (cp² - 2cs²)/(2(cp² - cs²)) = 0.5 - cs²/(2(cp² - cs²)) < 0.5 whenever cs > 0, so
    the incompressible limit is caught by the cp and cs checks; the ν > -1 bound is the
    Poisson check proper (parametrised case cs = 215 m/s above).
    """
    assert 0.49 < Layer(**{**TOP, "cp": 1e4}).poisson_ratio < 0.5


def test_no_layers():
    """An empty stack has no half-space."""
    with pytest.raises(ValueError, match=r"layers = \(\) must contain at least the half-space"):
        LayeredGround([])


def test_finite_last_layer():
    """The last layer must be the half-space."""
    with pytest.raises(ValueError, match=r"layers\[1\]\.thickness = 5\.0 m: the last layer "
                                         r"must be the half-space"):
        LayeredGround([Layer(**TOP), Layer(5.0, 700.0, 350.0, 2000.0, 0.1)])


def test_half_space_above_another_layer():
    """Only the last layer may have infinite thickness."""
    with pytest.raises(ValueError, match=r"layers\[0\]\.thickness = inf m must be finite"):
        LayeredGround([HALF_SPACE, HALF_SPACE])


def test_undamped_layer_is_rejected_by_the_model():
    """η = 0 is a valid material but not for the real-axis integration (poles on the path)."""
    with pytest.raises(ValueError, match=r"layers\[0\]\.loss_factor = 0\.0 must be >= 0\.001"):
        LayeredGround([Layer(**{**TOP, "loss_factor": 0.0}), HALF_SPACE])


def test_not_a_layer():
    """Items must be Layer instances."""
    with pytest.raises(ValueError, match=r"layers\[0\] = .* must be a Layer"):
        LayeredGround([dict(TOP), HALF_SPACE])


@pytest.mark.parametrize("freqs, match", [
    ([10.0, -1.0], r"freqs\[1\] = -1\.0 Hz must be finite and > 0"),
    ([0.0], r"freqs\[0\] = 0\.0 Hz must be finite and > 0"),
    ([np.nan], r"freqs\[0\] = nan Hz"),
    ([np.inf], r"freqs\[0\] = inf Hz"),
    ([], r"freqs must be a non-empty 1-D array"),
])
def test_bad_frequencies(freqs, match):
    """Frequencies must be finite and positive."""
    with pytest.raises(ValueError, match=match):
        SOFT.receptance(freqs, [0.0])


@pytest.mark.parametrize("radii, match", [
    ([0.0, -0.2], r"radii\[1\] = -0\.2 m must be finite and >= 0"),
    ([np.nan], r"radii\[0\] = nan m"),
    ([np.inf], r"radii\[0\] = inf m"),
    ([200.0], r"radii\[0\] = 200\.0 m must be <= quadrature\.max_radius = 125\.0 m"),
])
def test_bad_radii(radii, match):
    """Radii must be finite, non-negative and within the resolved range."""
    with pytest.raises(ValueError, match=match):
        SOFT.mobility([10.0], radii)


def test_bad_load_diameter():
    """The loaded disc needs a positive diameter."""
    with pytest.raises(ValueError, match=r"load_diameter = 0\.0 m must be finite and > 0"):
        SOFT.receptance([10.0], [0.0], load_diameter=0.0)


def test_bad_quadrature_setting():
    """Numerical settings are validated too."""
    with pytest.raises(ValueError, match=r"quadrature\.step_phase = -1\.0"):
        Quadrature(step_phase=-1.0)


def test_table_rejects_unsorted_grids_and_out_of_range_queries():
    """Grids strictly increasing; queries inside the table."""
    with pytest.raises(ValueError, match="distances must be strictly increasing"):
        MobilityTable.build(SOFT, [10.0], distances=[0.0, 0.4, 0.2], cache=False)
    t = MobilityTable.build(SOFT, [10.0, 20.0], distances=[0.0, 0.2, 0.4], cache=False)
    with pytest.raises(ValueError, match=r"radii must lie in \[0\.0, 0\.4\] m"):
        t.mobility([0.5])
    with pytest.raises(ValueError, match=r"freqs must lie in \[10\.0, 20\.0\] Hz"):
        t.mobility([0.1], freqs=[25.0])


def test_equivalent_support_bad_band():
    """The averaging band must be an increasing, positive pair."""
    with pytest.raises(ValueError, match=r"band = \(100\.0, 10\.0\) Hz must satisfy"):
        equivalent_support(1.89e8, 1.32e5, SOFT, band=(100.0, 10.0))
    with pytest.raises(ValueError, match=r"kb = -1\.0 N/m must be finite and > 0"):
        equivalent_support(-1.0, 1.32e5, SOFT)
