"""Vehicle/track interaction in the time domain (§2 of Triepaischajonsak & Thompson 2015).

Layout
------
This module is the time-domain simulation and its inputs and outputs: :class:`TrackParams`,
:func:`simulate` with its input validation, :class:`TrackResult` (``unwrap``,
``rail_displacement``, ``passage_time``), :func:`excitation_arguments` and the closed-form
:func:`boef_deflection`. It composes three lower layers, none of which imports it:

* :mod:`railvib_ros.track.vehicle`: :class:`VehicleParams` (the wheelsets, their presets and the
  contact-law constants), re-exported here because the public API fixed by the issue is
  ``from railvib_ros.track.model import TrackParams, VehicleParams, simulate``;
* :mod:`railvib_ros.track.fe`: finite-element assembly of the circular track, its modes
  (per Bloch wavenumber on a uniform circle, or from the whole model), the damped first-order
  modal model and the shape functions at the contact point; ``track_modes`` is re-exported;
* :mod:`railvib_ros.track._kernels`: the compiled time-stepping loop (with its numpy twin).

Model
-----
* Track (details in :mod:`railvib_ros.track.fe`): both rails as one Euler-Bernoulli beam of
  Hermite elements on rail pads, sleeper masses and the **equivalent ballast + ground
  support** keq, ceq per sleeper, ``n_bays`` bays closed into a **circle**; solved by modal
  summation, undamped modes up to ``mode_cutoff`` (3 kHz as in the paper: 147 modes for the
  reference track) with the non-proportional damping kept as the full modal damping matrix,
  diagonalised once as a first-order system so that a time step costs
  O(n_modes x n_wheels).
* Wheelsets in physical coordinates (:mod:`railvib_ros.track.vehicle`): unsprung masses Mw carrying
  the static axle loads P on a contact spring (linear kH, or Hertz ``F = C_H delta^{3/2}`` with
  loss of contact, ``C_H`` such that the linearisation at the static load is kH). The rail
  displacement under a wheel and the distribution of the contact force to the rail DOFs use
  the Hermite shape functions of the element under the moving contact point: this is what
  creates the sleeper-passing excitation at ``speed / sleeper_spacing`` (and a small
  element-passing artefact at ``speed / element length``, quantified in
  :mod:`railvib_ros.track.fe`; use ``elements_per_bay=8`` when the smooth-track spectrum
  above ~120 Hz itself matters).
* Ground forces ``F_i = keq u_i + ceq du_i/dt`` under every sleeper (Eq. 4), compression > 0.

Time integration
----------------
Trapezoidal rule (= Newmark average acceleration) applied to the whole coupled system (track
modes and wheelsets), with the contact forces at the end of each step solved implicitly: an
``n_wheels`` x ``n_wheels`` linear system, or Newton iterations for Hertz. For the linear
system the rule is A-stable, so the step is set by accuracy, not by the 3 kHz modes. Default
step: the largest integer fraction of the output interval <= 0.25 ms (``_DT_MAX``) and <= ``1 /
mode_cutoff`` (whatever excites the track). Measured (tests and bench): halving it changes the
sleeper forces by 0.11 % rms and the contact-force one-third octave bands 2.5-250 Hz by < 0.4
dB; modes to 3 kHz against all 540 modes change the sleeper forces by 0.11 % rms. A step
coarser than ``1 / mode_cutoff`` is refused: the trapezoidal rule maps a mode of frequency f to
``atan(pi f dt) / (pi dt)``, and beyond ``f dt = 1`` the kept high modes are pulled down into
the band where the wheel/rail contact dynamics live (measured at dt = 1 ms, f dt = 3: 2.3 % rms
on the sleeper forces, 3 dB on the contact-force bands).

Signs and frames
----------------
Displacements, velocities and forces are **positive downward** (compression), as in the paper
and docs/architecture.md. Positions ``x`` on the circular track run from 0 at sleeper 0 in the
direction of travel; sleepers sit at the nodes ``x_k = sum(bay_lengths[:k])``. Unevenness
``r > 0`` is a bump; contact compression ``delta = z_wheel - u_rail(x_wheel) + r``.

Initial state
-------------
The run starts from the quasi-static moving state: track deflection of the truncated modal model
under the axle loads at their initial positions, with the velocity of that shape convected at
the train speed, wheels on their statically compressed contact springs (with unevenness: at rest
relative to the profile under them). There is therefore no start-up transient from the axle
loads (the sleeper-force sum stays within 0.15 % of the axle loads from the first sample);
what remains, the small dynamic part of the moving-load response and the wheels picking up
the profile, dies out within ~0.1 s (track damping), a fraction of one lap.

Pad rotational stiffness
------------------------
Not given in the paper (it says only that it is included). Default ``kp a^2 / 12`` =
3.94e5 N m/rad: the rotational stiffness of a uniform elastic pad of vertical stiffness kp =
2.1e8 N/m spread over a length a = 0.15 m along the rail (about the rail-foot width of a UIC60
rail, i.e. the size of a pad under a flat-bottom rail). Against zero it lowers the static
deflection peak by 0.3 % (0.632 instead of 0.634 mm).

Whole trains
------------
A train (:meth:`VehicleParams.consist`) runs like the paper's vehicle on a circle sized for it
(:meth:`TrackParams.sized_for`: the static deflection of the outer axles has decayed to 1e-3
of its peak half a circumference from the train centre, i.e. before the circle closes on the
train's tail; :func:`simulate` refuses a shorter circle and names the bays needed), for
:func:`laps_for` laps or more (one circumference of straight track passed by every axle).

Performance
-----------
4-lap passenger run (147 modes, 23 040 steps of 0.25 ms, 5.76 s simulated), one core, measured
by bench/bench_track.py on a shared 2-core machine (load 4-5): 0.08-0.12 s once compiled
(50-70 x real time), 21-44 x faster than the numpy twin of the step loop; a fresh process
takes 1.1-2.5 s with the numba cache.
On a uniform circle the step loop can evaluate the modal sums by Bloch wavenumber
(:mod:`railvib_ros.track._kernels`): per step O(period n_modes + n_wheels n_bays) instead of
O(4 n_wheels n_modes) over the whole shape matrices. This pays from about two coaches on, so
:func:`simulate` takes it where the cost model of ``_bloch_sums_pay`` says it does: the 4-lap
passenger run is 1.3-1.7 x faster on the plain sums, the 8-car train ``emu8`` (32 axles, 329
bays, 806 modes, 2 laps at 40 m/s, 39 480 steps) 1.75 x faster on the Bloch sums, 3.2-3.5 s
wall (bench, load 2-3.7 on 2 cores; the kernel 59 us per step). The ground forces of a
uniform circle come from one inverse FFT over the wavenumbers per sample
(:func:`railvib_ros.track.fe.sleeper_forces`). Compilation with an empty numba cache takes
about 20 s CPU.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from railvib_ros.chain import decimation
from railvib_ros.io.cache import memoised
from railvib_ros.track import _kernels
from railvib_ros.track import defects as _defects
from railvib_ros.util.checks import check_range
from railvib_ros.track.fe import Mesh, modal_model, track_modes
from railvib_ros.track.fe import sleeper_forces as _ground_forces
from railvib_ros.track.unevenness import Unevenness
from railvib_ros.track.vehicle import VehicleParams

__all__ = ["TrackParams", "VehicleParams", "TrackResult", "simulate", "excitation_arguments",
           "boef_deflection", "track_modes", "laps_for", "straight_sleeper_x"]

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

# Default largest internal time step, s (convergence: test_track_convergence.py).
_DT_MAX = 2.5e-4

# Largest dt * mode_cutoff accepted (see simulate).
_MAX_STEP_CUTOFF = 1.0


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

        Criterion (the one :func:`simulate` enforces): half a circumference from the middle
        of the axle span, i.e. at the edge of the unwrapping window and where the circle
        closes on the train's own tail, the static deflection envelope of the outer axles has
        fallen below ``tol`` (1e-3) of its peak: ``C / 2 - span / 2 >= decay_length(tol)``,
        ``n_bays = ceil((span + 2 decay_length) / mean_spacing)``, at least 3. For the
        paper's 9.6 m vehicle on the soft ground 37 bays (the paper uses 60); for the 184.85 m
        span of ``emu8`` 329.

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


def laps_for(vehicle, track):
    """Smallest number of laps whose straight track has one circumference passed by every axle.

    The train centre runs ``laps C`` along the straight track (``C`` the circumference),
    from ``-laps C / 2`` to ``+laps C / 2``; a straight sleeper at ``X`` is passed by every
    axle within the record iff ``|X| <= (laps C - span) / 2`` (the leading axle reaches it
    after the start, the last axle leaves it before the end; see :meth:`TrackResult.unwrap`).
    That section is at least one circumference (``n_bays`` sleepers) long iff
    ``laps >= 1 + span / C``: 2 for the paper's vehicle (which uses 4) and for ``emu8`` on
    its sized circle (329 bays).

    Parameters
    ----------
    vehicle : VehicleParams
    track : TrackParams

    Returns
    -------
    int
    """
    return int(math.ceil(1.0 + vehicle.span / track.circumference - 1e-12))


def straight_sleeper_x(track, laps):
    """((laps + 1) n_bays,) sleeper positions of the unwrapped straight track, m, centred on 0.

    Those of :meth:`TrackResult.unwrap` for ``laps`` laps round ``track``, known before
    the track model runs (the ground responses of a geometry depend on them alone).
    """
    n_copies = int(round(laps)) + 1
    raw = (np.arange(n_copies)[:, None] * track.circumference
           + track.sleeper_positions[None, :]).ravel()
    return raw - 0.5 * (raw[0] + raw[-1])


def excitation_arguments(excitation, seed=1):
    """Map a run name of §6 to ``simulate`` keyword arguments.

    Parameters
    ----------
    excitation : {"smooth", "unevenness", "total"}
        Smooth track with axle loads; rough track without axle loads; rough with axle loads.
    seed : int
        Seed of the default unevenness.

    Returns
    -------
    dict with ``static_loads`` and ``unevenness``.
    """
    table = {"smooth": (True, False), "unevenness": (False, True), "total": (True, True)}
    if excitation not in table:
        raise ValueError(f"excitation = {excitation!r} must be one of {sorted(table)}")
    loads, rough = table[excitation]
    return {"static_loads": loads, "unevenness": Unevenness.default(seed) if rough else None}


def boef_deflection(x, track, load=1.0):
    """Return the static beam-on-elastic-foundation deflection under a point load at x = 0.

    ``u = F0 beta / (2 s) e^{-beta|x|} (cos beta|x| + sin beta|x|)``,
    ``beta = (s / 4 EI)^{1/4}``, ``s`` = :meth:`TrackParams.foundation_modulus`.

    Parameters
    ----------
    x : array_like, m
    track : TrackParams
    load : float, N
    """
    s = track.foundation_modulus()
    beta = (s / (4.0 * track.bending_stiffness)) ** 0.25
    ax = np.abs(np.asarray(x, dtype=float))
    return load * beta / (2.0 * s) * np.exp(-beta * ax) * (np.cos(beta * ax) + np.sin(beta * ax))


# ---------------------------------------------------------------------------------------------
# Results


@dataclass(frozen=True)
class TrackResult:
    """Outcome of :func:`simulate` (all arrays sampled at ``fs``).

    Attributes
    ----------
    time : (n_t,) s
    sleeper_forces : (n_t, n_bays) N
        Force on the ground under each circular-track sleeper, ``keq u + ceq du/dt``,
        compression > 0. With ``contact_fs > fs``: computed at ``contact_fs`` and decimated
        to ``fs`` by :func:`railvib_ros.chain.decimation.decimate` (anti-alias FIR).
    contact_forces : (n_c, n_axles) N
        Wheel/rail contact force of each wheelset, compression > 0, at ``contact_fs``
        (``n_c = n_t`` when ``contact_fs == fs``).
    roughness : (n_c, n_axles) m
        Unevenness each wheel was rolling over (zero on a smooth track), defects included
        (their depth subtracted), at ``contact_fs``.
    wheel_x : (n_c, n_axles) m
        Contact positions on the circle (in [0, circumference)), at ``contact_fs``.
    track, vehicle : TrackParams, VehicleParams
    speed : float, m/s
    laps : float
    fs : float, Hz
    static_loads : bool
    unevenness : Unevenness or None
    dt : float, s
        Internal time step.
    n_modes : int
        Undamped track modes kept.
    defects : tuple
        The :mod:`railvib_ros.track.defects` of the run.
    contact_fs : float, Hz
        Sample rate of the wheel quantities (an integer multiple of ``fs``).
    """

    time: np.ndarray
    sleeper_forces: np.ndarray
    contact_forces: np.ndarray
    roughness: np.ndarray
    wheel_x: np.ndarray
    track: TrackParams
    vehicle: VehicleParams
    speed: float
    laps: float
    fs: float
    static_loads: bool
    unevenness: Unevenness | None
    dt: float
    n_modes: int
    _eta_r: np.ndarray = field(repr=False)       # (n_t, n) complex modal state history, real
    _eta_i: np.ndarray = field(repr=False)       # and imaginary parts
    _out_dof: np.ndarray = field(repr=False)     # (n_dof_rail, n) complex
    _mesh: Mesh = field(repr=False)
    defects: tuple = ()
    contact_fs: float | None = None

    def __post_init__(self):
        if self.contact_fs is None:
            object.__setattr__(self, "contact_fs", float(self.fs))

    @property
    def contact_time(self):
        """(n_c,) s, the sample times of the wheel quantities (``contact_fs``)."""
        return np.arange(self.contact_forces.shape[0]) / self.contact_fs

    def events(self):
        """Return the defect impacts of the run (list of :class:`railvib_ros.track.defects.Event`).

        One per wheel and pass over a rail defect, one per wheel revolution of a flat: the
        kinematic time and straight-track position of the defect's centre at the contact,
        with the peak and minimum contact force around it (at ``contact_fs``).
        """
        if not self.defects:
            return []
        v = self.vehicle
        return _defects.impact_events(
            self.defects, self.contact_time, self.contact_forces, v.axle_positions,
            v.axle_loads if self.static_loads else 0.0, _wheel_radius(v), self.speed,
            self.laps, self.track.circumference)

    @property
    def passage_time(self):
        """Vehicle length / speed, s (the averaging time of the paper's band levels, §6.1)."""
        return self.vehicle.length / self.speed

    @property
    def sleeper_x(self):
        """(n_bays,) sleeper positions on the circle, m."""
        return self.track.sleeper_positions

    def rail_displacement(self, x):
        """Rail displacement history at circle position ``x`` (wrapped), m, downward positive.

        Parameters
        ----------
        x : float, m

        Returns
        -------
        (n_t,) m
            At ``fs``; with ``contact_fs > fs`` the modal state is point-sampled at ``fs``
            (not anti-alias filtered like :attr:`sleeper_forces`).
        """
        mesh = self._mesh
        dofs, n, _ = mesh.contact_points(np.array([float(x)]))
        psi = n[0] @ self._out_dof[dofs[0]]  # (n,) complex
        return self._eta_r @ psi.real - self._eta_i @ psi.imag

    def train_centre(self):
        """(n_t,) position of the middle of the axle span on the straight track, m."""
        span_distance = self.laps * self.track.circumference
        return -0.5 * span_distance + self.speed * self.time

    def straight_sleeper_x(self):
        """((laps_int + 1) n_bays,) straight-track sleeper positions, m, centred on 0."""
        return straight_sleeper_x(self.track, self.laps)

    def fully_passed(self):
        """Half-length of the straight section passed by every axle, m: ``(laps C - span)/2``.

        A straight sleeper at ``|X| <=`` this is passed exactly once by each axle during the
        record (the train moves monotonically and every straight sleeper is its own copy);
        sleepers beyond it see part of the train only. Negative: no such sleeper (too few
        laps, see :func:`laps_for`).
        """
        return 0.5 * (self.laps * self.track.circumference - self.vehicle.span)

    def unwrap(self):
        """Map the circular-track sleeper forces onto a straight track (§7.1).

        The train runs ``laps`` circumferences; the straight track has ``(laps + 1) n_bays``
        sleepers (for 60 bays and 4 laps: 300, i.e. 30 before and 30 after the 240 traversed;
        for ``emu8`` on 329 bays and 2 laps: 987).
        At each instant the ``n_bays`` straight sleepers nearest the train (offset from the
        middle of the axle span in [-C/2, C/2), C the circumference) carry the forces of the
        circular-track sleepers at the same offset; all others carry zero. Straight sleeper
        ``i`` corresponds to circular sleeper ``i mod n_bays``. The same holds for any train:
        the circle holds the whole train (:meth:`TrackParams.sized_for`), the window follows
        its centre, and the sleepers within :meth:`fully_passed` of the middle are passed
        once by every axle (:func:`laps_for` gives the laps for one circumference of them).

        Returns
        -------
        forces : (n_t, (laps + 1) n_bays) N, compression > 0
        sleeper_x : ((laps + 1) n_bays,) m
            Track frame: along the direction of travel, origin at the middle of the straight
            section (``(i - (n - 1)/2) spacing`` for uniform spacing).
        """
        nb = self.track.n_bays
        circ = self.track.circumference
        xs = self.straight_sleeper_x()
        n_s = xs.size
        xc = self.train_centre()  # (n_t,)
        # straight position of copy 0 of each circular sleeper; copies are circ apart
        base = xs[:nb]
        offset = np.mod(base[None, :] - xc[:, None] + 0.5 * circ, circ) - 0.5 * circ
        copy = np.rint((xc[:, None] + offset - base[None, :]) / circ).astype(int)
        idx = copy * nb + np.arange(nb)[None, :]
        inside = (idx >= 0) & (idx < n_s)
        forces = np.zeros((self.time.size, n_s))
        rows = np.broadcast_to(np.arange(self.time.size)[:, None], idx.shape)
        forces[rows[inside], idx[inside]] = self.sleeper_forces[inside]
        return forces, xs


# ---------------------------------------------------------------------------------------------
# Simulation


_FIRST_CALL = []     # the first numba call of this process has been announced


def _slow_first_call(loop):
    """Context of a kernel call: a notice if numba's first call is slow (compiling).

    One notice per process, whichever thread calls first (the smooth and rough runs of a
    prediction start together).
    """
    import contextlib
    if getattr(loop, "signatures", None) != [] or _FIRST_CALL:
        return contextlib.nullcontext()     # the numpy twin, or compiled/announced already
    _FIRST_CALL.append(True)
    from railvib_ros.util.notice import slow_step
    return slow_step("preparing the vehicle/track kernel (numba compiles it once per "
                     "installation, ~15 s, and loads it from its cache afterwards)")


def _default_dt(fs, speed, unevenness, defects=(), radius=_defects.DEFAULT_WHEEL_RADIUS,
                mode_cutoff=math.inf):
    """Choose the internal step and the number of steps per output sample.

    At most ``_DT_MAX`` (converged, see the tests), ``_MAX_STEP_CUTOFF / mode_cutoff`` (the
    finest step :func:`simulate` accepts for the modes kept), 1/8 of the time the shortest
    roughness wavelength takes to pass and 1/40 of the time the shortest defect takes to
    pass under a wheel (a rounded flat is one raised-cosine period: 40 steps resolve it, the
    impact after it is set by the contact resonance and the output rate); an integer
    fraction of the output interval.
    """
    dt_max = _DT_MAX
    if not math.isinf(mode_cutoff):
        # the modes kept set a step of their own, whatever excites the track: a run without
        # the defects (the unevenness alone) must not fall back to a step too coarse for them
        dt_max = min(dt_max, _MAX_STEP_CUTOFF / mode_cutoff)
    if unevenness is not None:
        lam_min = min(unevenness.wavelengths_m) / 10.0 ** (1.0 / 20.0)
        dt_max = min(dt_max, lam_min / speed / 8.0)
    for d in defects:
        extent = _defect_extent(d, radius)
        if extent is not None:
            dt_max = min(dt_max, extent / speed / 40.0)
    n_sub = max(1, int(math.ceil(1.0 / (fs * dt_max) - 1e-9)))
    return 1.0 / (fs * n_sub), n_sub


def _defect_extent(d, radius):
    """Length of track or tread a defect occupies under a wheel, m (None: not a profile)."""
    if isinstance(d, _defects.WheelFlat):
        return d.arc(float(np.max(radius)))
    if isinstance(d, (_defects.RailDip, _defects.RailJoint)):
        return 2.0 * d.half_extent
    return None


def _wheel_radius(vehicle):
    """Wheel radius per wheelset (n_axles,) m (:attr:`VehicleParams.wheel_radii`)."""
    return np.asarray(vehicle.wheel_radii, dtype=float)


def _bloch_sums_pay(n_wheels, n_modes, blk_start, period):
    """Whether the kernel's sums by Bloch wavenumber beat the plain sums over whole shapes.

    Per step the plain sums (rail displacement under each wheel, modal input of the contact
    forces) cost ~ ``n_wheels n_modes`` (4 rail DOFs per wheel, each a contiguous row of
    shapes). The sums by wavenumber cost ~ ``n_slots period`` (the per-wavenumber local sums
    over ``n_slots = N max_p(modes of p)`` padded slots), ~ ``n_wheels (N // 2 + 1)`` (one
    folded twiddle row per wheel) and ~ ``period N`` (folding), for N Bloch wavenumbers
    (bays). Both routes give the same result to rounding (test_track.py). Constants: cycles
    per unit, measured section by section in the kernel on both routes (4-axle passenger on
    60 bays, two coaches on 90, ``emu8`` on 329): plain 9.6, local sums 5.2, twiddle rows
    6.2, folding 3.8. They put the 4-axle run on the plain sums (5.6k against 10.1k cycles
    per step) and ``emu8`` on the Bloch sums (84k against 248k); the two cost about the same
    near 8 axles on a circle sized for them. bench/bench_track.py times the route not taken
    (sections "routes" and "train").
    """
    n_waves = blk_start.size - 1
    n_slots = n_waves * int(np.max(np.diff(blk_start)))
    plain = 9.6 * n_wheels * n_modes
    bloch = (5.2 * n_slots * period + 6.2 * n_wheels * (n_waves // 2 + 1)
             + 3.8 * period * n_waves)
    return bloch < plain


def _void_arrays(defects, track, model, gain, t_step, speed, laps):
    """Kernel inputs of the voided sleepers (:class:`railvib_ros.track.defects.VoidedSleeper`).

    The void exists under one straight-track sleeper only, but the circular track repeats
    every lap: circular sleeper ``c = i mod n_bays`` stands for straight sleeper ``i`` only
    while ``i`` is in the unwrap window (:meth:`TrackResult.unwrap`: within ``[-C/2, C/2)``
    of the train centre). The nonlinear support therefore acts on circular sleeper ``c`` only
    then (``gate`` = 1), and the sleeper is linear the rest of the time, when it stands for
    the straight sleepers of the other laps.

    Returns
    -------
    dict with ``gap`` (n_v,), ``sleeper`` (n_v,) circular indices, ``gate``
    (n_steps + 1, n_v), ``shapes`` (6 arrays (n_v, n)) and ``gains`` (5 arrays).
    """
    voids = [d for d in defects if isinstance(d, _defects.VoidedSleeper)]
    n = model.lam.size
    n_rail = model.out_dof.shape[0]
    if not voids:
        z = np.zeros((0, n))
        return {"gap": np.zeros(0), "sleeper": np.zeros(0, dtype=int),
                "gate": np.zeros((t_step.size, 0)), "shapes": (z, z, z, z, z, z),
                "gains": (np.zeros((n_rail, 0)), np.zeros((0, n_rail)), np.zeros((0, n_rail)),
                          np.zeros((0, 0)), np.zeros((0, 0)))}
    nb, circ = track.n_bays, track.circumference
    n_copies = laps + 1
    raw = (np.arange(n_copies)[:, None] * circ + track.sleeper_positions[None, :]).ravel()
    xs = raw - 0.5 * (raw[0] + raw[-1])          # straight sleepers, as TrackResult.unwrap
    idx = np.array([int(np.argmin(np.abs(xs - d.x))) for d in voids])
    centre = -0.5 * laps * circ + speed * t_step  # TrackResult.train_centre at every step
    off = xs[idx][None, :] - centre[:, None]
    gate = ((off >= -0.5 * circ) & (off < 0.5 * circ)).astype(float)
    c = idx % nb
    vs = model.sleeper_out[c]
    vv = model.lam[None, :] * vs                  # velocity shape: eigenvector bottom = lam top
    vi = model.sleeper_in[c]

    def re(a, b):  # Re(a @ b.T) with the one-step gain h on the modal axis
        return ((a * gain).real @ b.T.real - (a * gain).imag @ b.T.imag)
    gains = (re(model.out_dof, vi), re(vs, model.in_dof), re(vv, model.in_dof), re(vs, vi),
             re(vv, vi))
    parts = (vs.real, vs.imag, vv.real, vv.imag, vi.real, vi.imag)
    shapes = tuple(np.ascontiguousarray(x) for x in parts)
    return {"gap": np.array([d.gap for d in voids]), "sleeper": c,
            "gate": np.ascontiguousarray(gate), "shapes": shapes,
            "gains": tuple(np.ascontiguousarray(g) for g in gains)}


@memoised(8)
def _cached_modal_model(track, modes):
    """Return :func:`modal_model`, once per distinct (frozen, hashable) track and route (8 kept).

    The modes depend only on the track's parameters, not on the vehicle, speed or
    unevenness: a campaign's items on one track share them (~20 ms each otherwise). The
    arrays are made read-only, so that no caller can change the shared model.
    """
    model = modal_model(track, modes)
    for f in dataclasses.fields(model):
        x = getattr(model, f.name)
        if isinstance(x, np.ndarray):
            x.setflags(write=False)
    return model


def simulate(track, vehicle, speed=25.0, laps=4, unevenness=None, static_loads=True,
             fs=1000.0, dt=None, kernel="auto", modes="auto", defects=(), contact_fs=None):
    """Run the train ``laps`` times round the circular track.

    Parameters
    ----------
    track : TrackParams
    vehicle : VehicleParams or str
        A string is resolved by :meth:`VehicleParams.from_name`.
    speed : float, m/s
        Train speed (> 0).
    laps : int
        Number of times the train runs round the circle (>= 1); the simulated time is
        ``laps * circumference / speed``.
    unevenness : Unevenness or None
        Vertical profile spectrum; ``None`` for a smooth track. The profile is generated over
        the whole distance run, so it does not repeat between laps; each wheel meets it with
        its own delay (axle position / speed).
    static_loads : bool
        Apply the static axle loads (``False``: unevenness excitation alone).
    fs : float, Hz
        Output sampling rate (>= 2x the highest frequency of interest).
    dt : float, s, optional
        Internal step; must divide ``1/fs`` into an integer number of steps. Default: the
        largest such step <= 0.25 ms (and <= 1/8 of the passage time of the shortest
        roughness wavelength).
    kernel : {"auto", "numba", "numpy"}
        Step loop implementation (same result to rounding).
    modes : {"auto", "cyclic", "dense"}
        How the track modes are found (same result to rounding): ``"cyclic"`` uses the
        rotational symmetry of a uniformly spaced circle (Bloch waves, one small eigenproblem
        per circumferential wavenumber), ``"dense"`` the whole finite-element model;
        ``"auto"`` takes cyclic when the spacing is uniform.
    defects : sequence of WheelFlat, RailDip, RailJoint, VoidedSleeper
        Local defects (:mod:`railvib_ros.track.defects`). Flats, dips and joints: their depth (dip
        positive) is subtracted from the unevenness under each wheel, evaluated exactly at
        every internal step; they need ``vehicle.contact == "hertz"`` (loss of contact).
        A voided sleeper (straight sleeper nearest ``x``): a nonlinear support solved with
        the contact forces in the implicit step, a correction force on the sleeper that
        removes the linear ballast force ``keq u + ceq u'`` and puts back the actual one,
        zero until the sleeper has closed its gap, ``keq (u - gap) + ceq u'`` (>= 0) after.
        The circle repeats every lap but the void is under one straight sleeper only: it is
        *time-gated*, acting on its circular sleeper only while that sleeper stands for the
        voided straight sleeper in the unwrap window (within half a circumference of the
        train centre); the other laps see a sound sleeper. ``sleeper_forces`` give the
        actual ballast force under it.
    contact_fs : float, Hz, optional
        Sample rate of the wheel quantities (contact forces, roughness, wheel positions), an
        integer multiple ``q`` of ``fs``; default ``fs``. The internal step divides
        ``1 / contact_fs``. The track runs in chunks; the sleeper forces are formed at
        ``contact_fs`` and decimated to ``fs`` with the anti-alias FIR of
        :mod:`railvib_ros.chain.decimation` (pass-band 0.4 fs, >= 80 dB from fs/2).

        Why two rates: an impact (a flat, a joint) needs the contact resolved at 20 kHz
        (its peak converges to < 2 % there), while the ground model and the stream need the
        sleeper forces at the stream rate only, without the impact's energy above fs/2
        folded into the band levels. Recording the whole modal state at 20 kHz would cost
        ``n_modes`` x 16 B per sample (270 MB for the reference 4-lap run); the chunks keep
        it to a few MB. ``simulate(..., fs=20000.0)`` alone gives every output at 20 kHz.

    Returns
    -------
    TrackResult

    Raises
    ------
    ValueError
        Before any work, for a non-positive speed, a circle too short for the train (static
        deflection not decayed to 1e-3 of its peak half a circumference from the train centre),
        a step too coarse for the mode cut-off (``dt * mode_cutoff > 1``) or for the output
        rate, an unknown vehicle name or kernel; for defects (see
        :func:`railvib_ros.track.defects.check_defects`): a wheelset that does not exist, a flat
        longer than the wheel circumference, a rail defect outside the straight track that
        every axle passes, a linear contact law, a voided sleeper (not modelled yet); a
        ``contact_fs`` that is not an integer multiple of ``fs``; a voided sleeper closer than
        half a circumference to either end of the train centre's run.
    """
    # ---- validation, all before any work
    if isinstance(vehicle, str):
        vehicle = VehicleParams.from_name(vehicle)
    if not isinstance(track, TrackParams):
        raise ValueError(f"track = {track!r} must be a TrackParams")
    if not isinstance(vehicle, VehicleParams):
        raise ValueError(f"vehicle = {vehicle!r} must be a VehicleParams or a vehicle name")
    speed = check_range("speed", speed, 0.0, 400.0, "m/s")
    fs = check_range("fs", fs, 0.0, 1e6, "Hz")
    if isinstance(laps, bool) or int(laps) != laps or laps < 1:
        raise ValueError(f"laps = {laps!r} must be an integer >= 1")
    laps = int(laps)
    if unevenness is not None and not isinstance(unevenness, Unevenness):
        raise ValueError(f"unevenness = {unevenness!r} must be an Unevenness or None")
    if not static_loads and unevenness is None:
        raise ValueError("static_loads = False with unevenness = None: nothing excites the "
                         "track")
    if kernel not in ("auto", "numba", "numpy"):
        raise ValueError(f"kernel = {kernel!r} must be 'auto', 'numba' or 'numpy'")
    if kernel == "numba" and not _kernels.HAVE_NUMBA:
        raise ValueError("kernel = 'numba' but numba is not installed")
    if modes not in ("auto", "cyclic", "dense"):
        raise ValueError(f"modes = {modes!r} must be 'auto', 'cyclic' or 'dense'")
    if modes == "cyclic" and track.bay_lengths is not None and np.ptp(track.bays) > 0.0:
        raise ValueError("modes = 'cyclic' needs uniform bay lengths")
    circ = track.circumference
    if contact_fs is None:
        q_fs = 1
    else:
        contact_fs = check_range("contact_fs", contact_fs, 0.0, 1e6, "Hz")
        q_fs = int(round(contact_fs / fs))
        if q_fs < 1 or abs(q_fs * fs - contact_fs) > 1e-9 * contact_fs:
            raise ValueError(f"contact_fs = {contact_fs:g} Hz must be an integer multiple of "
                             f"fs = {fs:g} Hz")
    fs_c = fs * q_fs  # rate of the wheel quantities and of the kernel's outputs
    radius = _wheel_radius(vehicle)
    defects = _defects.check_defects(defects, vehicle.n_axles, radius, vehicle.span, speed,
                                     laps, circ)
    impacts = [d for d in defects if not isinstance(d, _defects.VoidedSleeper)]
    if impacts and vehicle.contact != "hertz":
        raise ValueError(f"defects need vehicle contact = 'hertz' (loss of contact at an "
                         f"impact); contact = {vehicle.contact!r}")
    for d in defects:
        # the void acts while its straight sleeper is in the unwrap window; that window must
        # open and close within the run (the sleeper then carries no load: no jump)
        lo, hi = -0.5 * (laps - 1) * circ, 0.5 * (laps - 1) * circ
        if isinstance(d, _defects.VoidedSleeper) and not lo <= d.x < hi:
            raise ValueError(
                f"voided_sleeper.x = {d.x:g} m must be in [{lo:.4g}, {hi:.4g}) m: half a "
                f"circumference ({0.5 * circ:.4g} m) inside both ends of the train centre's "
                f"run, so that the void acts only while the train is near it (laps = {laps})")
    margin = 0.5 * circ - 0.5 * vehicle.span  # from outer axle to the window edge
    need = track.decay_length()
    if margin < need:
        raise ValueError(
            f"n_bays = {track.n_bays} (circumference {circ:.4g} m) is too short for a "
            f"{vehicle.span:.4g} m axle span: the edge of the window half a circumference "
            f"from the train centre is {margin:.3g} m beyond the outer axle, the static "
            f"deflection needs >= {need:.3g} m to decay to {_DECAY_TOL:g} of its peak; "
            f"n_bays must be >= {track.sized_for(vehicle)} (TrackParams.sized_for)")
    if dt is None:
        dt, n_sub = _default_dt(fs_c, speed, unevenness, defects, radius,
                                track.mode_cutoff)
    else:
        dt = check_range("dt", dt, 0.0, 1.0 / fs_c, "s")
        n_sub = int(round(1.0 / (fs_c * dt)))
        if abs(n_sub * dt * fs_c - 1.0) > 1e-9:
            raise ValueError(f"dt = {dt} s must divide the output interval 1/fs = {1 / fs_c} s"
                             " into an integer number of steps")
    if not math.isinf(track.mode_cutoff) and dt * track.mode_cutoff > _MAX_STEP_CUTOFF:
        raise ValueError(
            f"dt = {dt:.3g} s is too coarse for mode_cutoff = {track.mode_cutoff} Hz: "
            f"dt * mode_cutoff must be <= {_MAX_STEP_CUTOFF}")

    # ---- track modes, diagonalised damped first-order system
    try:
        model = _cached_modal_model(track, modes)
    except TypeError:            # a track with an unhashable field (e.g. a list): uncached
        model = modal_model(track, modes)
    lam, out_dof, in_dof, mesh = model.lam, model.out_dof, model.in_dof, model.mesh
    sleeper_map = model.sleeper_map
    den = 1.0 - 0.5 * dt * lam
    amp = (1.0 + 0.5 * dt * lam) / den  # trapezoidal amplification
    gain = 0.5 * dt / den
    # one-step flexibility, m/N. On a uniform circle it is block-circulant: the first block
    # row only (the kernel indexes it circulantly; the whole matrix would not stay in cache)
    period = model.period
    g_rows = (out_dof[:period] * gain).real @ in_dof.T.real - (
        out_dof[:period] * gain).imag @ in_dof.T.imag

    # ---- kinematics: wheel positions on the circle at every step
    n_out = int(round(laps * circ / speed * fs))
    n_c = (n_out - 1) * q_fs + 1        # samples of the wheel quantities
    n_steps = (n_c - 1) * n_sub
    t_step = np.arange(n_steps + 1) * dt
    a_pos = np.asarray(vehicle.axle_positions)
    # Start so that the train centre (middle of the axle span) runs from -laps C/2 to +laps C/2
    # on the straight track, and straight sleeper i is circle sleeper i mod n_bays (see
    # TrackResult.unwrap): circle position = straight position - x of straight sleeper 0.
    n_copies = laps + 1
    raw = (np.arange(n_copies)[:, None] * circ + track.sleeper_positions[None, :]).ravel()
    x0_straight = raw[0] - 0.5 * (raw[0] + raw[-1])
    centre0 = -0.5 * laps * circ - x0_straight
    lead0 = centre0 + 0.5 * vehicle.span
    x0 = lead0 - a_pos                      # contact positions at t = 0 (unwrapped), m
    dofs0, shp0, dshp0 = mesh.contact_points(x0)
    wheel_x = x0[None, :] + speed * (np.arange(n_c) / fs_c)[:, None]  # at contact_fs

    # ---- unevenness along the distance each wheel rolls (no repetition between laps)
    if unevenness is not None:
        dist = (a_pos[-1] - a_pos)[None, :] + speed * t_step[:, None]  # profile coordinate
        px, pr = unevenness.profile(float(dist.max()) + 0.01, dx=0.005)
        rough = np.interp(dist, px, pr)
        slope0 = np.gradient(pr, px)
        rough_rate0 = speed * np.interp(dist[0], px, slope0)
    else:
        rough = np.zeros((n_steps + 1, a_pos.size))
        rough_rate0 = np.zeros(a_pos.size)
    if defects:  # exact at every step; depth is dip positive, unevenness bump positive
        rough = rough - _defects.wheel_depths(defects, t_step, a_pos, radius, speed, laps,
                                              circ)
    rough = np.ascontiguousarray(rough)

    # ---- initial quasi-static moving state
    loads = np.asarray(vehicle.axle_loads) if static_loads else np.zeros(a_pos.size)
    n_rail = out_dof.shape[0]
    f0 = np.zeros(n_rail)   # static axle loads on the rail DOFs (Hermite consistent loads)
    fd0 = np.zeros(n_rail)  # their rate as the train moves, speed * dN/dx * P
    np.add.at(f0, dofs0, shp0 * loads[:, None])
    np.add.at(fd0, dofs0, speed * dshp0 * loads[:, None])
    eta = f0 @ model.init_d + fd0 @ model.init_v
    b0 = f0 @ in_dof
    w0 = np.real(np.einsum("ja,jan,n->j", shp0, out_dof[dofs0], eta))
    # rail velocity under the wheel (contact point moving): Re(N psi eta' + v N' psi eta)
    eta_rate = model.lam * eta + b0
    wd0 = np.real(np.einsum("ja,jan,n->j", shp0, out_dof[dofs0], eta_rate)
                  + speed * np.einsum("ja,jan,n->j", dshp0, out_dof[dofs0], eta))
    kh = np.asarray(vehicle.contact_stiffnesses, dtype=float)
    ch = np.asarray(vehicle.hertz_constants, dtype=float)
    mass = np.asarray(vehicle.wheelset_masses, dtype=float)
    law = _kernels.HERTZ if vehicle.contact == "hertz" else _kernels.LINEAR
    # wheels on their statically compressed contact springs: no start-up transient from P
    z = w0 + vehicle.static_compression(loads) - rough[0]
    zd = wd0 - rough_rate0
    force = loads.copy()

    n_waves = 0 if model.blk_start is None else model.blk_start.size - 1
    if n_waves and _bloch_sums_pay(a_pos.size, lam.size, model.blk_start, period):
        # uniform circle: the kernel sums by Bloch wavenumber from the bay-0 shapes
        shp_out, shp_in, blk_start = out_dof[:period], in_dof[:period], model.blk_start
    else:  # whole shapes (for a cyclic model: its Bloch waves over the whole circle)
        shp_out, shp_in = out_dof, in_dof
        blk_start = np.array([0, lam.size], dtype=np.int64)
    args = [np.ascontiguousarray(v) for v in (
        amp.real, amp.imag, gain.real, gain.imag, shp_out.real, shp_out.imag, shp_in.real,
        shp_in.imag, g_rows)] + [np.ascontiguousarray(blk_start, dtype=np.int64)]
    state = [np.ascontiguousarray(eta.real), np.ascontiguousarray(eta.imag),
             np.ascontiguousarray(b0.real), np.ascontiguousarray(b0.imag), z, zd, force]
    use_numba = kernel == "numba" or (kernel == "auto" and _kernels.HAVE_NUMBA)
    loop = _kernels.step_loop if use_numba else _kernels.step_loop_numpy

    void = _void_arrays(defects, track, model, gain, t_step, speed, laps)
    vforce = np.zeros(void["gap"].size)

    def run(x_start, rough_part, eta_r_out, eta_i_out, f_out, r_out, gate_part, v_out):
        with _slow_first_call(loop):
            _loop(x_start, rough_part, eta_r_out, eta_i_out, f_out, r_out, gate_part, v_out)

    def _loop(x_start, rough_part, eta_r_out, eta_i_out, f_out, r_out, gate_part, v_out):
        loop(*args, x_start, float(speed * dt), mesh.node_x, mesh.elem_len,
             float(mesh.circumference), rough_part, loads, mass, kh, ch, int(law), float(dt),
             int(n_sub), *state, eta_r_out, eta_i_out, f_out, r_out, gate_part, void["gap"],
             *void["shapes"], *void["gains"], float(track.ballast_stiffness),
             float(track.ballast_damping), vforce, v_out)

    force_out = np.empty((n_c, a_pos.size))
    rough_out = np.empty((n_c, a_pos.size))
    vforce_out = np.zeros((n_c, vforce.size))
    force_out[0], rough_out[0] = force, rough[0]
    if q_fs == 1:
        eta_out_r = np.empty((n_out, lam.size))
        eta_out_i = np.empty((n_out, lam.size))
        eta_out_r[0], eta_out_i[0] = eta.real, eta.imag
        run(np.ascontiguousarray(x0), rough, eta_out_r, eta_out_i, force_out, rough_out,
            void["gate"], vforce_out)
        sleeper_forces = _ground_forces(model, eta_out_r, eta_out_i)
        # the voided sleepers' actual ballast force: the linear one less the correction
        np.subtract.at(sleeper_forces, (slice(None), void["sleeper"]), vforce_out)
    else:
        # chunks of whole output intervals: the modal state at contact_fs lives one chunk
        # at a time (~8 MB), the sleeper forces at contact_fs are kept and decimated
        eta_out_r = np.empty((n_out, lam.size))
        eta_out_i = np.empty((n_out, lam.size))
        eta_out_r[0], eta_out_i[0] = eta.real, eta.imag
        f_fine = np.empty((n_c, sleeper_map.shape[0]))
        f_fine[0] = _ground_forces(model, eta.real[None], eta.imag[None])[0]
        chunk = max(1, (2 ** 19 // lam.size) // q_fs) * q_fs  # contact samples per chunk
        c0 = 0
        while c0 < n_c - 1:
            c1 = min(c0 + chunk, n_c - 1)
            s0 = c0 * n_sub
            er = np.empty((c1 - c0 + 1, lam.size))
            ei = np.empty_like(er)
            er[0], ei[0] = state[0], state[1]
            run(np.ascontiguousarray(x0 + s0 * speed * dt),
                np.ascontiguousarray(rough[s0:c1 * n_sub + 1]), er, ei,
                force_out[c0:c1 + 1], rough_out[c0:c1 + 1],
                np.ascontiguousarray(void["gate"][s0:c1 * n_sub + 1]),
                vforce_out[c0:c1 + 1])
            f_fine[c0 + 1:c1 + 1] = _ground_forces(model, er[1:], ei[1:])
            k = np.arange(-(-(c0 + 1) // q_fs) * q_fs, c1 + 1, q_fs)  # output samples here
            eta_out_r[k // q_fs], eta_out_i[k // q_fs] = er[k - c0], ei[k - c0]
            c0 = c1
        np.subtract.at(f_fine, (slice(None), void["sleeper"]), vforce_out)
        sleeper_forces = decimation.decimate(f_fine, q_fs, axis=0)

    time = np.arange(n_out) / fs
    return TrackResult(
        time=time, sleeper_forces=sleeper_forces, contact_forces=force_out,
        roughness=rough_out, wheel_x=np.mod(wheel_x, circ), track=track,
        vehicle=vehicle, speed=speed, laps=laps, fs=fs, static_loads=bool(static_loads),
        unevenness=unevenness, dt=dt, n_modes=model.n_modes, _eta_r=eta_out_r,
        _eta_i=eta_out_i, _out_dof=out_dof, _mesh=mesh, defects=defects, contact_fs=fs_c)
