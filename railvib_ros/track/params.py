"""Parameters of the ballasted track (Table 2 of Triepaischajonsak & Thompson 2015).

:class:`TrackParams` holds the track structure on its equivalent support and what follows from
it alone: bay lengths and sleeper positions on the circle, the static support per metre, the
decay of the static deflection and the circle a vehicle needs (:meth:`TrackParams.sized_for`);
:func:`boef_deflection` is the closed-form static deflection of the beam on elastic foundation.
The parameters are validated on construction, each error naming the parameter, its value, unit
and valid range.

Pad rotational stiffness
------------------------
Not given in the paper (it says only that it is included). Default ``kp a^2 / 12`` =
3.94e5 N m/rad: the rotational stiffness of a uniform elastic pad of vertical stiffness kp =
2.1e8 N/m spread over a length a = 0.15 m along the rail (about the rail-foot width of a UIC60
rail, i.e. the size of a pad under a flat-bottom rail). Against zero it lowers the static
deflection peak by 0.3 % (0.632 instead of 0.634 mm).

Circle length
-------------
A train runs on a circle sized for it (:meth:`TrackParams.sized_for`): the static deflection of
the outer axles has decayed to 1e-3 of its peak half a circumference from the train centre,
i.e. before the circle closes on the train's tail; :func:`railvib_ros.track.model.simulate`
refuses a shorter circle and names the bays needed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from railvib_ros.util.checks import check_range

__all__ = ["TrackParams", "boef_deflection", "DEFAULT_PAD_ROTATIONAL_STIFFNESS"]
# Pad rotational stiffness: not given in the paper. A uniform elastic pad of vertical stiffness
# kp spread over a length a along the rail has rotational stiffness kp a^2 / 12 about its centre
# (integral of (kp/a) x^2 dx over -a/2..a/2). With a = 0.15 m (rail-foot / pad length along the
# rail of a UIC60 baseplate-less fastening) and kp = 2.1e8 N/m for both rails:
_PAD_LENGTH = 0.15  # m
DEFAULT_PAD_ROTATIONAL_STIFFNESS = 2.1e8 * _PAD_LENGTH ** 2 / 12.0  # = 3.94e5 N m/rad

# Decay criterion for the circle length: the static BOEF deflection envelope sqrt(2) e^{-beta d}
# must have fallen below this fraction of its peak at the window edge (30 bays from the centre
# for 60 bays) beyond the outer axles.
_DECAY_TOL = 1e-3


@dataclass(frozen=True)
class TrackParams:
    """Ballasted track on an equivalent support (Table 2 of the paper; both rails together).

    Parameters
    ----------
    bending_stiffness : float, N m^2
        EI of both rails together (Table 2: 1.26e7).
    rail_mass : float, kg/m
        Mass per length of both rails (Table 2: 120).
    pad_stiffness : float, N/m
        Rail pad vertical stiffness per sleeper, both rails (Table 2: 2.1e8).
    pad_damping : float, N s/m
        Rail pad viscous damping per sleeper (Table 2: 1.84e4).
    pad_rotational_stiffness : float, N m/rad
        Pad stiffness against rail rotation about the transverse axis, per sleeper. Not in the
        paper (which says it is included but not its value); default ``kp a^2 / 12`` = 3.94e5
        for a uniform pad of length a = 0.15 m along the rail. Its effect on the results is
        small (-0.3 % on the static deflection peak against zero).
    sleeper_mass : float, kg
        Per sleeper (Table 2: 294).
    sleeper_spacing : float, m
        Uniform bay length (Table 2: 0.6); ignored when ``bay_lengths`` is given.
    n_bays : int
        Sleepers (bays) on the circle (paper: 60).
    elements_per_bay : int
        Beam elements per bay (paper: 4).
    ballast_stiffness : float, N/m
        Equivalent ballast + ground support keq per sleeper to a rigid base (Table 2, soft
        ground: 7.88e7; the project computes it with ``ground.equivalent_support``).
    ballast_damping : float, N s/m
        Equivalent ceq per sleeper (Table 2, soft ground: 1.16e5).
    mode_cutoff : float, Hz
        Highest undamped track natural frequency kept (paper: 3 kHz). ``math.inf`` keeps all.
    bay_lengths : tuple of float or None, m
        Optional non-uniform bay lengths (``n_bays`` values); default uniform spacing.

    Examples
    --------
    >>> from railvib_ros.track import TrackParams, VehicleParams
    >>> track = TrackParams()                # the paper's track on the soft ground
    >>> round(track.circumference, 9)        # 60 bays of 0.6 m
    36.0
    >>> track.sized_for(VehicleParams.passenger())   # bays the paper's 9.6 m vehicle needs
    37
    >>> TrackParams(n_bays=2)
    Traceback (most recent call last):
    ...
    ValueError: n_bays = 2 must be in [3, 100000]
    """

    bending_stiffness: float = 1.26e7
    rail_mass: float = 120.0
    pad_stiffness: float = 2.1e8
    pad_damping: float = 1.84e4
    pad_rotational_stiffness: float = DEFAULT_PAD_ROTATIONAL_STIFFNESS
    sleeper_mass: float = 294.0
    sleeper_spacing: float = 0.6
    n_bays: int = 60
    elements_per_bay: int = 4
    ballast_stiffness: float = 7.88e7
    ballast_damping: float = 1.16e5
    mode_cutoff: float = 3000.0
    bay_lengths: tuple | None = None

    def __post_init__(self):
        inf = math.inf
        check_range("bending_stiffness", self.bending_stiffness, 0.0, inf, "N m^2", hi_open=True)
        check_range("rail_mass", self.rail_mass, 0.0, inf, "kg/m", hi_open=True)
        check_range("pad_stiffness", self.pad_stiffness, 0.0, inf, "N/m", hi_open=True)
        check_range("pad_damping", self.pad_damping, 0.0, inf, "N s/m", lo_open=False,
                    hi_open=True)
        check_range("pad_rotational_stiffness", self.pad_rotational_stiffness, 0.0, inf,
                    "N m/rad", lo_open=False, hi_open=True)
        check_range("sleeper_mass", self.sleeper_mass, 0.0, inf, "kg", hi_open=True)
        check_range("sleeper_spacing", self.sleeper_spacing, 0.0, 10.0, "m")
        check_range("ballast_stiffness", self.ballast_stiffness, 0.0, inf, "N/m", hi_open=True)
        check_range("ballast_damping", self.ballast_damping, 0.0, inf, "N s/m", lo_open=False,
                    hi_open=True)
        try:
            fc = float(self.mode_cutoff)
        except (TypeError, ValueError):
            fc = math.nan
        if not fc > 0.0:  # also rejects nan
            raise ValueError(f"mode_cutoff = {self.mode_cutoff!r} Hz must be in (0, inf]")
        for name in ("n_bays", "elements_per_bay"):
            v = getattr(self, name)
            if isinstance(v, bool) or int(v) != v:
                raise ValueError(f"{name} = {v!r} must be an integer")
        if not 3 <= self.n_bays <= 100000:
            raise ValueError(f"n_bays = {self.n_bays} must be in [3, 100000]")
        if not 1 <= self.elements_per_bay <= 64:
            raise ValueError(f"elements_per_bay = {self.elements_per_bay} must be in [1, 64]")
        object.__setattr__(self, "n_bays", int(self.n_bays))
        object.__setattr__(self, "elements_per_bay", int(self.elements_per_bay))
        if self.bay_lengths is not None:
            bl = np.asarray(self.bay_lengths, dtype=float).ravel()
            if bl.size != self.n_bays:
                raise ValueError(
                    f"bay_lengths has {bl.size} values, must have n_bays = {self.n_bays}")
            if not np.all(np.isfinite(bl)) or np.any(bl <= 0.0) or np.any(bl > 10.0):
                raise ValueError(f"bay_lengths = {bl.tolist()} m must all be in (0, 10] m")
            object.__setattr__(self, "bay_lengths", tuple(bl.tolist()))

    @property
    def bays(self):
        """(n_bays,) bay lengths, m."""
        if self.bay_lengths is None:
            return np.full(self.n_bays, float(self.sleeper_spacing))
        return np.asarray(self.bay_lengths, dtype=float)

    @property
    def circumference(self):
        """Length of the circular track, m."""
        return float(np.sum(self.bays))

    @property
    def sleeper_positions(self):
        """(n_bays,) sleeper positions on the circle, m (sleeper 0 at x = 0)."""
        return np.concatenate([[0.0], np.cumsum(self.bays)[:-1]])

    @property
    def mean_spacing(self):
        """Mean sleeper spacing, m."""
        return self.circumference / self.n_bays

    def decay_length(self, tol=_DECAY_TOL):
        """Distance beyond an axle at which the static deflection envelope falls to ``tol``, m.

        The static BOEF deflection under a point load has the envelope ``sqrt(2) e^{-beta d}``
        of its peak (:func:`boef_deflection`), so ``d = ln(sqrt(2) / tol) / beta`` (6.2 m for
        the soft-ground track and tol = 1e-3).
        """
        beta = (self.foundation_modulus() / (4.0 * self.bending_stiffness)) ** 0.25
        return math.log(math.sqrt(2.0) / tol) / beta

    def sized_for(self, vehicle, tol=_DECAY_TOL):
        """Smallest number of bays of this track's spacing whose circle holds ``vehicle``.

        Criterion (the one :func:`railvib_ros.track.model.simulate` enforces): half a
        circumference from the middle of the axle span, i.e. at the edge of the unwrapping
        window and where the circle closes on the train's own tail, the static deflection
        envelope of the outer axles has fallen below ``tol`` (1e-3) of its peak:
        ``C / 2 - span / 2 >= decay_length(tol)``,
        ``n_bays = ceil((span + 2 decay_length) / mean_spacing)``, at least 3. For the
        paper's 9.6 m vehicle on the soft ground 37 bays (the paper uses 60); for the
        184.85 m span of ``emu8`` 329.

        Parameters
        ----------
        vehicle : VehicleParams
        tol : float
            Fraction of the peak deflection, in (0, 0.5).

        Returns
        -------
        int
        """
        tol = check_range("tol", tol, 0.0, 0.5, "", hi_open=True)
        need = vehicle.span + 2.0 * self.decay_length(tol)
        return max(3, int(math.ceil(need / self.mean_spacing - 1e-9)))

    def foundation_modulus(self):
        """Return the static support per metre ``s = (kp in series with keq) / spacing``, N/m^2."""
        kp, kb = self.pad_stiffness, self.ballast_stiffness
        return kp * kb / (kp + kb) / self.mean_spacing


def boef_deflection(x, track, load=1.0):
    """Return the static beam-on-elastic-foundation deflection under a point load at x = 0.

    ``u = F0 beta / (2 s) e^{-beta|x|} (cos beta|x| + sin beta|x|)``,
    ``beta = (s / 4 EI)^{1/4}``, ``s`` = :meth:`TrackParams.foundation_modulus`.

    Parameters
    ----------
    x : array_like, m
    track : TrackParams
    load : float, N

    Returns
    -------
    ndarray, m (downward positive)

    Examples
    --------
    >>> from railvib_ros.track import TrackParams, boef_deflection
    >>> u = boef_deflection([0.0, 1.0], TrackParams(), load=108.3e3)   # one passenger axle
    >>> print(f"{u[0] * 1e3:.3f} mm under the load, {u[1] / u[0]:.2f} of it 1 m away")
    0.665 mm under the load, 0.41 of it 1 m away
    """
    s = track.foundation_modulus()
    beta = (s / (4.0 * track.bending_stiffness)) ** 0.25
    ax = np.abs(np.asarray(x, dtype=float))
    return load * beta / (2.0 * s) * np.exp(-beta * ax) * (np.cos(beta * ax) + np.sin(beta * ax))
