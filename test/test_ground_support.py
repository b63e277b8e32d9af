"""Equivalent ballast+ground support (paper §4.1, Eq. 3) against the paper's Table 2."""

import math

import pytest

from railvib_ros.ground.layered import Layer, LayeredGround, equivalent_support

HALF_SPACE = Layer(thickness=math.inf, cp=700.0, cs=350.0, rho=2000.0, loss_factor=0.1)
SOFT = LayeredGround([Layer(3.0, 240.0, 120.0, 1800.0, 0.1), HALF_SPACE])
STIFF = LayeredGround([Layer(3.0, 500.0, 250.0, 1800.0, 0.1), HALF_SPACE])
KB, CB = 1.89e8, 1.32e5          # ballast per sleeper, paper Table 2


@pytest.mark.parametrize("ground, keq_paper, ceq_paper", [(SOFT, 7.88e7, 1.16e5),
                                                          (STIFF, 1.44e8, 1.15e5)])
def test_equivalent_support_reproduces_table_2(ground, keq_paper, ceq_paper):
    """Four uncoupled discs, centre mobility, kb/4 and cb/4 per spring, 10–100 Hz mean."""
    keq, ceq = equivalent_support(kb=KB, cb=CB, ground=ground, band=(10.0, 100.0))
    # Table 2 values are the check (10 % is the tolerance; measured within 1 %)
    assert keq == pytest.approx(keq_paper, rel=0.10)
    assert ceq == pytest.approx(ceq_paper, rel=0.10)


def test_other_readings_of_eq_3_differ_from_table_2():
    """The alternatives the paper did not use move keq/ceq by more than the 1 % match.

    Disc-averaged displacement is smaller than the centre one (static ratio 8/(3π) =
    0.85), so the support is stiffer; coupling the four discs through the ground makes it
    softer and more damped.  Values measured with this code are quoted in
    ``equivalent_support``'s docstring.
    """
    k_c, c_c = equivalent_support(KB, CB, SOFT)
    k_m, c_m = equivalent_support(KB, CB, SOFT, reading="disc_mean")
    k_x, c_x = equivalent_support(KB, CB, SOFT, reading="coupled")
    assert k_m > 1.05 * k_c and c_m > c_c
    assert k_x < 0.97 * k_c and c_x > 1.2 * c_c


def test_rigid_ground_gives_the_ballast_alone():
    """With a very stiff ground, F/u1 → kb + iω cb (four springs of kb/4 in parallel)."""
    rock = LayeredGround([Layer(math.inf, 2.0e5, 1.0e5, 3000.0, 0.1)])
    keq, ceq = equivalent_support(KB, CB, rock)
    # ground compliance ~ (1-ν)/(π a G) = 2.4e-12 m/N vs 1/(kb/4) = 2.1e-8 m/N: 1e-4 effect
    assert keq == pytest.approx(KB, rel=1e-3)
    assert ceq == pytest.approx(CB, rel=1e-2)
