"""Rayleigh wave speed of an elastic layer, and the trans-Rayleigh check of a scenario.

A load moving faster than the ground's Rayleigh wave speed radiates a Mach cone of
surface waves (the "ground boom" of high-speed lines on soft soil); the equivalent
support of the sleepers and the model's quasi-static assumptions (paper §2) do not
hold there. The scenario check warns (it does not refuse: such runs are studied).
"""

import math

import numpy as np

__all__ = ["rayleigh_speed"]


def rayleigh_speed(cp, cs):
    """Return the Rayleigh wave speed c_R, m/s, of a half-space of wave speeds cp, cs, m/s.

    c_R/cs is the root in (0, 1) of the Rayleigh equation in x = (c/cs)²,
    x³ − 8x² + (24 − 16κ²)x − 16(1 − κ²) = 0 with κ = cs/cp (Achenbach, *Wave
    Propagation in Elastic Solids*, 1973, §5.11). Requires 0 < cs < cp (the configuration
    also keeps Poisson's ratio in (-1, 0.5)).

    Examples
    --------
    Poisson's ratio 1/4 (cp = √3 cs): c_R = √(2 − 2/√3) cs = 0.9194 cs.

    >>> from railvib_ros.ground import rayleigh_speed
    >>> round(rayleigh_speed(cp=3 ** 0.5 * 100.0, cs=100.0), 2)
    91.94
    """
    cp, cs = float(cp), float(cs)
    if not (cs > 0.0 and cp > cs):
        raise ValueError(f"cs = {cs} m/s, cp = {cp} m/s: need 0 < cs < cp")
    k2 = (cs / cp) ** 2
    roots = np.roots([1.0, -8.0, 24.0 - 16.0 * k2, -16.0 * (1.0 - k2)])
    x = [r.real for r in roots if abs(r.imag) < 1e-9 and 0.0 < r.real < 1.0]
    if not x:
        raise ValueError(f"cs = {cs} m/s, cp = {cp} m/s: no Rayleigh wave (check cp, cs)")
    return cs * math.sqrt(min(x))
