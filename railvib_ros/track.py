"""Vehicle/track interaction in the time domain (§2 of Triepaischajonsak & Thompson 2015).

Model
-----
* Both rails as one Euler-Bernoulli beam (``bending_stiffness`` EI, ``rail_mass`` m per metre,
  no rail damping), ``elements_per_bay`` Hermite beam elements per sleeper bay, ``n_bays`` bays
  closed into a **circle** (the last element ends on the first node: same displacement and
  rotation).
* At every sleeper: a rail pad (vertical ``pad_stiffness``, ``pad_damping`` between the rail
  node and the sleeper; ``pad_rotational_stiffness`` resisting the rail rotation about the
  transverse axis, the sleeper itself not rotating), the sleeper mass, and the **equivalent
  ballast + ground support** ``ballast_stiffness`` keq, ``ballast_damping`` ceq to a rigid base.
* Track solved by modal summation: undamped modes up to ``mode_cutoff`` (3 kHz as in the paper:
  147 modes for the reference track) with the non-proportional damping kept as the full modal
  damping matrix ``D = Phi^T C Phi``. The first-order modal system
  ``d/dt [q, q'] = [[0, I], [-Omega^2, -D]] [q, q'] + [0, Phi^T f]`` is diagonalised once
  (complex modes), so a time step costs O(n_modes x n_wheels). On a uniformly spaced circle the
  modes are found per circumferential wavenumber (Bloch waves: 60 problems of 9 DOFs instead of
  one of 540; identical result, see ``_modal_cyclic``); otherwise from the whole model.
* Wheelsets in physical coordinates: unsprung masses Mw carrying the static axle loads P on a
  contact spring (linear kH, or Hertz ``F = C_H delta^{3/2}`` with loss of contact, ``C_H``
  such that the linearisation at the static load is kH). The rail displacement under a wheel
  and the distribution of the contact force to the rail DOFs use the Hermite shape functions of
  the element under the moving contact point: this is what creates the sleeper-passing
  excitation at ``speed / sleeper_spacing``.
* Ground forces ``F_i = keq u_i + ceq du_i/dt`` under every sleeper (Eq. 4), compression > 0.

Time integration
----------------
Trapezoidal rule (= Newmark average acceleration) applied to the whole coupled system (track
modes and wheelsets), with the contact forces at the end of each step solved implicitly: an
``n_wheels`` x ``n_wheels`` linear system, or Newton iterations for Hertz. For the linear system
the rule is A-stable, so the step is set by accuracy, not by the 3 kHz modes. Default step:
the largest integer fraction of the output interval <= 0.25 ms (``_DT_MAX``). Measured
(tests and bench): halving it changes the sleeper forces by 0.11 % rms and the contact-force
one-third octave bands 2.5-250 Hz by < 0.4 dB; modes to 3 kHz against all 540 modes change the
sleeper forces by 0.11 % rms. A step coarser than ``1 / mode_cutoff`` is refused: the
trapezoidal rule maps a mode of frequency f to ``atan(pi f dt) / (pi dt)``, and beyond
``f dt = 1`` the kept high modes are pulled down into the band where the wheel/rail contact
dynamics live (measured at dt = 1 ms, f dt = 3: 2.3 % rms on the sleeper forces, 3 dB on the
contact-force bands).

Element-passing artefact
------------------------
The Hermite interpolation makes the rail under a moving load slightly stiffer at the nodes
than mid-element, a parametric excitation at ``speed / element length`` (166.7 Hz at 25 m/s
with the paper's 4 elements of 0.15 m). It coincides with the 4th sleeper-passing harmonic:
on the smooth track it raises the sleeper forces in the 160 Hz band by 5 dB with modes to
3 kHz (16 dB with all modes) against 8 elements per bay, where the band is converged. That is
still 54 dB below the unevenness response in that band, so totals are unaffected; use
``elements_per_bay=8`` when the smooth-track spectrum above ~120 Hz itself matters.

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

Performance
-----------
4-lap passenger run (147 modes, 23 040 steps of 0.25 ms, 5.76 s simulated), one core, measured
by bench/bench_track.py on a shared 2-core machine (load 4-5): 0.08-0.12 s once compiled
(50-70 x real time), 21 x faster than the numpy twin of the step loop; a fresh process takes
1.1-1.9 s with the numba cache and about 4 s (CPU and wall) with an empty one (compilation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

from . import _kernels
from .unevenness import Unevenness

__all__ = ["TrackParams", "VehicleParams", "TrackResult", "simulate", "excitation_arguments",
           "boef_deflection", "track_modes"]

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


def _check(name, value, lo, hi, unit, lo_open=True, hi_open=False):
    """Raise ValueError naming ``name`` if ``value`` is not a finite float in the range."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} = {value!r} must be a number ({unit})") from None
    above = v > lo if lo_open else v >= lo
    below = v < hi if hi_open else v <= hi
    ok = math.isfinite(v) and above and below
    if not ok:
        lb = "(" if lo_open else "["
        rb = ")" if hi_open else "]"
        raise ValueError(f"{name} = {value} {unit} must be in {lb}{lo}, {hi}{rb}")
    return v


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
        _check("bending_stiffness", self.bending_stiffness, 0.0, math.inf, "N m^2",
               hi_open=True)
        _check("rail_mass", self.rail_mass, 0.0, math.inf, "kg/m", hi_open=True)
        _check("pad_stiffness", self.pad_stiffness, 0.0, math.inf, "N/m", hi_open=True)
        _check("pad_damping", self.pad_damping, 0.0, math.inf, "N s/m", lo_open=False,
               hi_open=True)
        _check("pad_rotational_stiffness", self.pad_rotational_stiffness, 0.0, math.inf,
               "N m/rad", lo_open=False, hi_open=True)
        _check("sleeper_mass", self.sleeper_mass, 0.0, math.inf, "kg", hi_open=True)
        _check("sleeper_spacing", self.sleeper_spacing, 0.0, 10.0, "m")
        _check("ballast_stiffness", self.ballast_stiffness, 0.0, math.inf, "N/m",
               hi_open=True)
        _check("ballast_damping", self.ballast_damping, 0.0, math.inf, "N s/m",
               lo_open=False, hi_open=True)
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

    def foundation_modulus(self):
        """Return the static support per metre ``s = (kp in series with keq) / spacing``, N/m^2."""
        kp, kb = self.pad_stiffness, self.ballast_stiffness
        return kp * kb / (kp + kb) / self.mean_spacing


@dataclass(frozen=True)
class VehicleParams:
    """Unsprung masses of a vehicle (Table 3 of the paper), one wheelset per axle.

    Parameters
    ----------
    name : str
        Label.
    axle_positions : tuple of float, m
        Distance of each axle behind the leading axle (first value 0, increasing).
    axle_loads : tuple of float or float, N
        Static load of each axle (a scalar applies to all).
    wheelset_mass : float, kg
        Unsprung mass Mw per wheelset (> 0).
    contact_stiffness : float, N/m
        Linearised Hertz stiffness kH of the two wheels of a wheelset at the static load.
    contact : {"linear", "hertz"}
        ``"linear"``: F = kH delta (the paper's contact, may pull). ``"hertz"``:
        F = C_H max(delta, 0)^{3/2} with ``C_H`` such that dF/ddelta = kH at the static load.
    length : float or None, m
        Vehicle length used for the passage time (the paper averages its band levels over the
        23 m coach, §6.1). ``None``: axle span plus the first axle spacing (one bogie
        wheelbase), i.e. the length over which the axle pattern would repeat.
    """

    name: str
    axle_positions: tuple
    axle_loads: tuple
    wheelset_mass: float
    contact_stiffness: float
    contact: str = "linear"
    length: float | None = None

    def __post_init__(self):
        pos = np.asarray(self.axle_positions, dtype=float).ravel()
        if pos.size == 0 or not np.all(np.isfinite(pos)):
            raise ValueError(f"axle_positions = {self.axle_positions!r} m must be finite, "
                             "at least one")
        if pos[0] != 0.0 or np.any(np.diff(pos) <= 0.0):
            raise ValueError(f"axle_positions = {pos.tolist()} m must start at 0 and increase")
        loads = np.broadcast_to(np.asarray(self.axle_loads, dtype=float), pos.shape).copy()
        if not np.all(np.isfinite(loads)) or np.any(loads <= 0.0):
            raise ValueError(f"axle_loads = {loads.tolist()} N must all be finite and > 0")
        _check("wheelset_mass", self.wheelset_mass, 0.0, math.inf, "kg", hi_open=True)
        _check("contact_stiffness", self.contact_stiffness, 0.0, math.inf, "N/m",
               hi_open=True)
        if self.contact not in ("linear", "hertz"):
            raise ValueError(f"contact = {self.contact!r} must be 'linear' or 'hertz'")
        length = self.length
        if length is None:
            length = float(pos[-1] + (pos[1] - pos[0] if pos.size > 1 else 0.0)) or 1.0
        _check("length", length, 0.0, math.inf, "m", hi_open=True)
        object.__setattr__(self, "axle_positions", tuple(pos.tolist()))
        object.__setattr__(self, "axle_loads", tuple(loads.tolist()))
        object.__setattr__(self, "length", float(length))

    @classmethod
    def passenger(cls, **changes):
        """Table 3: bogies of two adjacent 23 m coaches, axles at 0, 2.6, 7.0, 9.6 m.

        Mw = 1200 kg, 108.3 kN per axle, kH = 2.42e9 N/m; ``length`` = 23 m (the coach length
        the paper averages over, §6.1). Keyword ``changes`` override fields.
        """
        values = dict(name="passenger", axle_positions=(0.0, 2.6, 7.0, 9.6),
                      axle_loads=(108.3e3,) * 4, wheelset_mass=1200.0,
                      contact_stiffness=2.42e9, contact="linear", length=23.0)
        values.update(changes)
        return cls(**values)

    @classmethod
    def freight(cls, **changes):
        """§8.2: wheelbase 1.8 m, 4.2 m between axles 2 and 3 (0, 1.8, 6.0, 7.8 m), 100 kN.

        The paper gives no unsprung mass or contact stiffness for it: the passenger values
        (1200 kg, 2.42e9 N/m) are kept, as the paper changes only the axle spacing and load.
        ``length`` = 23 m too, so that passage times compare with the reference vehicle.
        """
        values = dict(name="freight", axle_positions=(0.0, 1.8, 6.0, 7.8),
                      axle_loads=(100.0e3,) * 4, wheelset_mass=1200.0,
                      contact_stiffness=2.42e9, contact="linear", length=23.0)
        values.update(changes)
        return cls(**values)

    @classmethod
    def from_name(cls, name, **changes):
        """``"passenger"`` or ``"freight"``; anything else is a ValueError."""
        makers = {"passenger": cls.passenger, "freight": cls.freight}
        if name not in makers:
            raise ValueError(f"vehicle = {name!r} is unknown; known: {sorted(makers)}")
        return makers[name](**changes)

    @property
    def n_axles(self):
        """Return the number of wheelsets."""
        return len(self.axle_positions)

    @property
    def span(self):
        """Distance from the first to the last axle, m."""
        return self.axle_positions[-1]

    def hertz_constant(self):
        """``C_H`` (N/m^1.5) of ``F = C_H delta^{3/2}`` with dF/ddelta = kH at the mean load.

        ``kH = 1.5 C_H delta0^{1/2}`` and ``P = C_H delta0^{3/2}`` give ``delta0 = 1.5 P / kH``.
        """
        p = float(np.mean(self.axle_loads))
        d0 = 1.5 * p / self.contact_stiffness
        return p / d0 ** 1.5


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
# Finite elements and modes


def _element_matrices(ei, m, le):
    """Hermite beam element stiffness and consistent mass, DOFs (w1, th1, w2, th2)."""
    k = ei / le ** 3 * np.array([[12.0, 6 * le, -12.0, 6 * le],
                                 [6 * le, 4 * le ** 2, -6 * le, 2 * le ** 2],
                                 [-12.0, -6 * le, 12.0, -6 * le],
                                 [6 * le, 2 * le ** 2, -6 * le, 4 * le ** 2]])
    mm = m * le / 420.0 * np.array([[156.0, 22 * le, 54.0, -13 * le],
                                    [22 * le, 4 * le ** 2, 13 * le, -3 * le ** 2],
                                    [54.0, 13 * le, 156.0, -22 * le],
                                    [-13 * le, -3 * le ** 2, -22 * le, 4 * le ** 2]])
    return k, mm


@dataclass(frozen=True)
class _Mesh:
    node_x: np.ndarray     # (n_nodes,) m
    elem_len: np.ndarray   # (n_el,) m
    n_nodes: int
    sleeper_nodes: np.ndarray  # (n_bays,)
    circumference: float


def _assemble(track):
    """Dense K, M, C of the circular track; rail DOFs 2i (w), 2i+1 (theta); sleepers after."""
    nb, epb = track.n_bays, track.elements_per_bay
    n_nodes = nb * epb
    elem_len = np.repeat(track.bays / epb, epb)
    node_x = np.concatenate([[0.0], np.cumsum(elem_len)[:-1]])
    ndof = 2 * n_nodes + nb
    K = np.zeros((ndof, ndof))
    M = np.zeros((ndof, ndof))
    C = np.zeros((ndof, ndof))
    for e in range(n_nodes):
        ke, me = _element_matrices(track.bending_stiffness, track.rail_mass, elem_len[e])
        e2 = (e + 1) % n_nodes  # circular: the last element ends on node 0
        idx = np.array([2 * e, 2 * e + 1, 2 * e2, 2 * e2 + 1])
        K[np.ix_(idx, idx)] += ke
        M[np.ix_(idx, idx)] += me
    sleeper_nodes = np.arange(nb) * epb
    for k, node in enumerate(sleeper_nodes):
        r, th, s = 2 * node, 2 * node + 1, 2 * n_nodes + k
        kp, cp = track.pad_stiffness, track.pad_damping
        K[r, r] += kp
        K[s, s] += kp
        K[r, s] -= kp
        K[s, r] -= kp
        C[r, r] += cp
        C[s, s] += cp
        C[r, s] -= cp
        C[s, r] -= cp
        K[th, th] += track.pad_rotational_stiffness
        K[s, s] += track.ballast_stiffness
        C[s, s] += track.ballast_damping
        M[s, s] += track.sleeper_mass
    mesh = _Mesh(node_x, elem_len, n_nodes, sleeper_nodes, float(np.sum(elem_len)))
    return K, M, C, mesh


def track_modes(track, mode_cutoff=None):
    """Undamped modes of the circular track up to ``mode_cutoff``.

    Parameters
    ----------
    track : TrackParams
    mode_cutoff : float, Hz, optional
        Defaults to ``track.mode_cutoff``; ``math.inf`` keeps all modes.

    Returns
    -------
    freqs : (n_m,) Hz
    phi : (n_dof, n_m)
        Mass-normalised mode shapes (``phi^T M phi = I``).
    damping : (n_m, n_m) 1/s
        Full modal damping matrix ``phi^T C phi``.
    mesh : _Mesh
    """
    K, M, C, mesh = _assemble(track)
    fc = track.mode_cutoff if mode_cutoff is None else mode_cutoff
    if math.isinf(fc):
        w2, phi = scipy.linalg.eigh(K, M)
    else:
        w2, phi = scipy.linalg.eigh(K, M, subset_by_value=(-np.inf, (2 * np.pi * fc) ** 2))
    freqs = np.sqrt(np.maximum(w2, 0.0)) / (2 * np.pi)
    return freqs, phi, phi.T @ C @ phi, mesh


@dataclass(frozen=True)
class _ModalModel:
    """Complex (damped, first-order) modal model of the truncated track.

    The state ``y = [q, q']`` of the undamped modal coordinates is ``y = Re(V w eta)`` over the
    kept complex modes (one of each conjugate pair, weight ``w`` = 2; real eigenvalues weight
    1), ``d eta / dt = lam eta + in^T f`` for physical forces ``f`` on the rail DOFs.
    """

    lam: np.ndarray          # (n,) complex eigenvalues, 1/s
    out_dof: np.ndarray      # (n_rail, n) rail DOF displacement = Re(out_dof @ eta)
    in_dof: np.ndarray       # (n_rail, n) d eta/dt contribution of a unit force at a DOF
    init_d: np.ndarray       # (n_rail, n) eta of the static response to a unit force
    init_v: np.ndarray       # (n_rail, n) eta of the modal velocity Omega^-2 Phi^T df/dt
    sleeper_map: np.ndarray  # (n_bays, n) ground force keq u + ceq u' = Re(map @ eta)
    n_modes: int             # undamped modes kept
    mesh: _Mesh
    period: int              # rail DOFs per repeating block (all rail DOFs if not cyclic)


def _state_modes(w2, dmat):
    """Eigen-decomposition of ``[[0, I], [-diag(w2), -D]]``: eigenvalues, V, V^-1."""
    n = w2.size
    a_mat = np.zeros((2 * n, 2 * n), dtype=np.result_type(dmat, float))
    a_mat[:n, n:] = np.eye(n)
    a_mat[n:, :n] = -np.diag(w2)
    a_mat[n:, n:] = -dmat
    lam, vec = scipy.linalg.eig(a_mat, overwrite_a=True, check_finite=False)
    left = scipy.linalg.inv(vec, check_finite=False)
    return lam, vec, left


def _modal_dense(track):
    """Modal model from the whole finite-element model (any spacing)."""
    freqs, phi, dmat, mesh = track_modes(track)
    n_m = freqs.size
    w2 = (2 * np.pi * freqs) ** 2
    lam, vec, left = _state_modes(w2, dmat)
    keep = lam.imag >= 0.0  # real eigenvalues: real vectors, weight 1
    weight = np.where(lam.imag[keep] > 0.0, 2.0, 1.0)
    n_rail = 2 * mesh.n_nodes
    phi_rail, phi_sl = phi[:n_rail], phi[n_rail:]
    v_top = vec[:n_m, keep] * weight
    v_bot = vec[n_m:, keep] * weight
    left = left[keep]
    sleeper_map = (track.ballast_stiffness * (phi_sl @ v_top)
                   + track.ballast_damping * (phi_sl @ v_bot))
    return _ModalModel(
        lam=lam[keep], out_dof=phi_rail @ v_top, in_dof=phi_rail @ left[:, n_m:].T,
        init_d=phi_rail @ (left[:, :n_m] / w2).T, init_v=phi_rail @ (left[:, n_m:] / w2).T,
        sleeper_map=sleeper_map, n_modes=n_m, mesh=mesh, period=n_rail)


def _bay_matrices(track):
    """Bay blocks of the uniform circle: K0, M0, C0 (own DOFs) and K1, M1 (to the next bay).

    DOFs of a bay: (w, theta) of its ``elements_per_bay`` rail nodes (node 0 over the
    sleeper), then the sleeper. The last element ends on node 0 of the next bay.
    """
    epb = track.elements_per_bay
    nd = 2 * epb + 1
    le = float(track.bays[0]) / epb
    ke, me = _element_matrices(track.bending_stiffness, track.rail_mass, le)
    kx = np.zeros((nd + 2, nd + 2))  # own DOFs + (w, theta) of the next bay's node 0
    mx = np.zeros((nd + 2, nd + 2))
    for e in range(epb):
        idx = np.array([2 * e, 2 * e + 1, 2 * e + 2, 2 * e + 3])
        if e == epb - 1:
            idx[2:] = [nd, nd + 1]
        kx[np.ix_(idx, idx)] += ke
        mx[np.ix_(idx, idx)] += me
    blocks = []
    for x in (kx, mx):
        own = x[:nd, :nd].copy()
        own[:2, :2] += x[nd:, nd:]  # the next bay's node-0 terms, by translation, are ours
        couple = np.zeros((nd, nd))
        couple[:, :2] = x[:nd, nd:]
        blocks.append((own, couple))
    (k0, k1), (m0, m1) = blocks
    c0 = np.zeros((nd, nd))
    s, kp, cp = nd - 1, track.pad_stiffness, track.pad_damping
    k0[0, 0] += kp
    k0[s, s] += kp + track.ballast_stiffness
    k0[0, s] -= kp
    k0[s, 0] -= kp
    k0[1, 1] += track.pad_rotational_stiffness
    m0[s, s] += track.sleeper_mass
    c0[0, 0] += cp
    c0[s, s] += cp + track.ballast_damping
    c0[0, s] -= cp
    c0[s, 0] -= cp
    return k0, m0, c0, k1, m1


def _modal_cyclic(track):
    """Modal model of a uniformly spaced circle by Bloch waves (rotational symmetry).

    With ``u_j = N^-1/2 sum_p e^{i theta_p j} u_p`` (bay j, ``theta_p = 2 pi p / N``) the
    block-circulant K, M, C become Hermitian ``X_p = X0 + X1 e^{i theta_p} + X1^T
    e^{-i theta_p}`` per wavenumber p. Each block's undamped modes below the cut-off are the
    same modes as those of the whole model (degenerate +-p pairs span the same space as the
    real cos/sin pairs), and C couples only modes of the same p, so the truncated damped problem
    splits exactly into one small problem per p. Same result as :func:`_modal_dense` up to
    rounding (a test checks it), for a fraction of the cost.
    """
    nb, epb = track.n_bays, track.elements_per_bay
    nd = 2 * epb + 1
    k0, m0, c0, k1, m1 = _bay_matrices(track)
    theta = 2 * np.pi * np.arange(nb) / nb
    ph = np.exp(1j * theta)[:, None, None]
    kp_ = k0 + k1 * ph + k1.T * ph.conj()
    mp_ = m0 + m1 * ph + m1.T * ph.conj()
    # generalised Hermitian eigenproblems, batched: M = L L^H, L^-1 K L^-H y = w2 y
    chol = np.linalg.cholesky(mp_)
    linv = np.linalg.inv(chol)
    w2_all, y = np.linalg.eigh(linv @ kp_ @ np.conj(np.swapaxes(linv, 1, 2)))
    psi_all = np.conj(np.swapaxes(linv, 1, 2)) @ y  # (nb, nd, nd), psi^H M psi = I
    wc2 = (2 * np.pi * track.mode_cutoff) ** 2
    j = np.arange(nb)
    outs, ins, ids, ivs, sls, lams = [], [], [], [], [], []
    n_modes = 0
    s = nd - 1
    for p in range(nb):
        sel = w2_all[p] <= wc2
        n_p = int(sel.sum())
        if n_p == 0:
            continue
        n_modes += n_p
        w2 = np.maximum(w2_all[p][sel], 0.0)
        psi = psi_all[p][:, sel]
        dmat = psi.conj().T @ c0 @ psi  # C is real and bay-local: C_p = C0
        lam, vec, left = _state_modes(w2, dmat)
        # one of each conjugate pair over the whole circle: eigenvalue (p, lam) pairs with
        # (nb - p, conj lam); real eigenvalues pair p with nb - p (self-paired at 0, nb/2)
        self_paired = p == 0 or 2 * p == nb
        real = lam.imag == 0.0
        keep = (lam.imag > 0.0) | (real & (self_paired | (2 * p < nb)))
        weight = np.where(real[keep] & self_paired, 1.0, 2.0)
        top = psi @ vec[:n_p, keep] * weight      # (nd, n_k) bay displacement shapes
        bot = psi @ vec[n_p:, keep] * weight
        lk = left[keep]
        inp = (lk[:, n_p:] @ psi.conj().T).T      # (nd, n_k)
        ini_d = ((lk[:, :n_p] / w2) @ psi.conj().T).T
        ini_v = ((lk[:, n_p:] / w2) @ psi.conj().T).T
        e_out = np.exp(1j * theta[p] * j) / np.sqrt(nb)  # (nb,)
        e_in = e_out.conj()
        outs.append((e_out[:, None, None] * top[None, :2 * epb]).reshape(nb * 2 * epb, -1))
        ins.append((e_in[:, None, None] * inp[None, :2 * epb]).reshape(nb * 2 * epb, -1))
        ids.append((e_in[:, None, None] * ini_d[None, :2 * epb]).reshape(nb * 2 * epb, -1))
        ivs.append((e_in[:, None, None] * ini_v[None, :2 * epb]).reshape(nb * 2 * epb, -1))
        sls.append(e_out[:, None] * (track.ballast_stiffness * top[s]
                                     + track.ballast_damping * bot[s])[None, :])
        lams.append(lam[keep])
    elem_len = np.full(nb * epb, float(track.bays[0]) / epb)
    node_x = np.arange(nb * epb) * elem_len[0]
    mesh = _Mesh(node_x, elem_len, nb * epb, np.arange(nb) * epb, track.circumference)
    return _ModalModel(lam=np.concatenate(lams), out_dof=np.hstack(outs),
                       in_dof=np.hstack(ins), init_d=np.hstack(ids), init_v=np.hstack(ivs),
                       sleeper_map=np.hstack(sls), n_modes=n_modes, mesh=mesh,
                       period=2 * epb)


def _modal_model(track, modes="auto"):
    """Modal model by the cyclic (uniform spacing) or the dense route."""
    uniform = track.bay_lengths is None or np.ptp(track.bays) == 0.0
    if modes == "dense" or not uniform:
        return _modal_dense(track)
    return _modal_cyclic(track)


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
        compression > 0.
    contact_forces : (n_t, n_axles) N
        Wheel/rail contact force of each wheelset, compression > 0.
    roughness : (n_t, n_axles) m
        Unevenness each wheel was rolling over (zero on a smooth track).
    wheel_x : (n_t, n_axles) m
        Contact positions on the circle (in [0, circumference)).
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
    _mesh: _Mesh = field(repr=False)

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
        """
        mesh = self._mesh
        dofs, n, _ = _kernels.contact_points_numpy(np.array([float(x)]), mesh.node_x,
                                                   mesh.elem_len, mesh.circumference)
        psi = n[0] @ self._out_dof[dofs[0]]  # (n,) complex
        return self._eta_r @ psi.real - self._eta_i @ psi.imag

    def train_centre(self):
        """(n_t,) position of the middle of the axle span on the straight track, m."""
        span_distance = self.laps * self.track.circumference
        return -0.5 * span_distance + self.speed * self.time

    def straight_sleeper_x(self):
        """((laps_int + 1) n_bays,) straight-track sleeper positions, m, centred on 0."""
        n_copies = int(round(self.laps)) + 1
        raw = (np.arange(n_copies)[:, None] * self.track.circumference
               + self.track.sleeper_positions[None, :]).ravel()
        return raw - 0.5 * (raw[0] + raw[-1])

    def unwrap(self):
        """Map the circular-track sleeper forces onto a straight track (§7.1).

        The train runs ``laps`` circumferences; the straight track has ``(laps + 1) n_bays``
        sleepers (for 60 bays and 4 laps: 300, i.e. 30 before and 30 after the 240 traversed).
        At each instant the ``n_bays`` straight sleepers nearest the train (offset from the
        middle of the axle span in [-C/2, C/2), C the circumference) carry the forces of the
        circular-track sleepers at the same offset; all others carry zero. Straight sleeper
        ``i`` corresponds to circular sleeper ``i mod n_bays``.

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


def _default_dt(fs, speed, unevenness):
    """Choose the internal step and the number of steps per output sample.

    At most ``_DT_MAX`` (converged, see the tests) and 1/8 of the time the shortest roughness
    wavelength takes to pass; an integer fraction of the output interval.
    """
    dt_max = _DT_MAX
    if unevenness is not None:
        lam_min = min(unevenness.wavelengths_m) / 10.0 ** (1.0 / 20.0)
        dt_max = min(dt_max, lam_min / speed / 8.0)
    n_sub = max(1, int(math.ceil(1.0 / (fs * dt_max) - 1e-9)))
    return 1.0 / (fs * n_sub), n_sub


def simulate(track, vehicle, speed=25.0, laps=4, unevenness=None, static_loads=True,
             fs=1000.0, dt=None, kernel="auto", modes="auto"):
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

    Returns
    -------
    TrackResult

    Raises
    ------
    ValueError
        Before any work, for a non-positive speed, a circle too short for the train (static
        deflection not decayed to 1e-3 of its peak half a circumference from the train centre),
        a step too coarse for the mode cut-off (``dt * mode_cutoff > 1``) or for the output
        rate, an unknown vehicle name or kernel.
    """
    # ---- validation, all before any work
    if isinstance(vehicle, str):
        vehicle = VehicleParams.from_name(vehicle)
    if not isinstance(track, TrackParams):
        raise ValueError(f"track = {track!r} must be a TrackParams")
    if not isinstance(vehicle, VehicleParams):
        raise ValueError(f"vehicle = {vehicle!r} must be a VehicleParams or a vehicle name")
    speed = _check("speed", speed, 0.0, 400.0, "m/s")
    fs = _check("fs", fs, 0.0, 1e6, "Hz")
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
    s_mod = track.foundation_modulus()
    beta = (s_mod / (4.0 * track.bending_stiffness)) ** 0.25
    margin = 0.5 * circ - 0.5 * vehicle.span  # from outer axle to the window edge
    need = math.log(math.sqrt(2.0) / _DECAY_TOL) / beta
    if margin < need:
        raise ValueError(
            f"circumference = {circ:.4g} m is too short for a {vehicle.span:.4g} m axle span: "
            f"the edge of the window half a circumference from the train centre is "
            f"{margin:.3g} m beyond the outer axle, the static deflection needs >= {need:.3g} m "
            f"(1/beta = {1 / beta:.3g} m) to decay to {_DECAY_TOL:g} of its peak; use more "
            "n_bays")
    if dt is None:
        dt, n_sub = _default_dt(fs, speed, unevenness)
    else:
        dt = _check("dt", dt, 0.0, 1.0 / fs, "s")
        n_sub = int(round(1.0 / (fs * dt)))
        if abs(n_sub * dt * fs - 1.0) > 1e-9:
            raise ValueError(f"dt = {dt} s must divide the output interval 1/fs = {1 / fs} s "
                             "into an integer number of steps")
    if not math.isinf(track.mode_cutoff) and dt * track.mode_cutoff > _MAX_STEP_CUTOFF:
        raise ValueError(
            f"dt = {dt:.3g} s is too coarse for mode_cutoff = {track.mode_cutoff} Hz: "
            f"dt * mode_cutoff must be <= {_MAX_STEP_CUTOFF}")

    # ---- track modes, diagonalised damped first-order system
    model = _modal_model(track, modes)
    lam, out_dof, in_dof, mesh = model.lam, model.out_dof, model.in_dof, model.mesh
    sleeper_map = model.sleeper_map
    den = 1.0 - 0.5 * dt * lam
    amp = (1.0 + 0.5 * dt * lam) / den  # trapezoidal amplification
    gain = 0.5 * dt / den
    # one-step flexibility, m/N. On a uniform circle it is block-circulant: compute the first
    # block row only and tile it (the kernel then indexes a plain matrix)
    period = model.period
    g_rows = (out_dof[:period] * gain).real @ in_dof.T.real - (
        out_dof[:period] * gain).imag @ in_dof.T.imag
    n_rail = out_dof.shape[0]
    gfull = np.empty((n_rail, n_rail))
    for blk in range(n_rail // period):
        gfull[blk * period:(blk + 1) * period] = np.roll(g_rows, blk * period, axis=1)

    # ---- kinematics: wheel positions on the circle at every step
    n_out = int(round(laps * circ / speed * fs))
    n_steps = (n_out - 1) * n_sub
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
    dofs0, shp0, dshp0 = _kernels.contact_points_numpy(x0, mesh.node_x, mesh.elem_len,
                                                       mesh.circumference)
    wheel_x = x0[None, :] + speed * (np.arange(n_out) / fs)[:, None]  # at output times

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
    kh = vehicle.contact_stiffness
    ch = vehicle.hertz_constant()
    law = _kernels.HERTZ if vehicle.contact == "hertz" else _kernels.LINEAR
    if law == _kernels.HERTZ:
        delta0 = (loads / ch) ** (2.0 / 3.0)
    else:
        delta0 = loads / kh
    z = w0 + delta0 - rough[0]
    zd = wd0 - rough_rate0
    force = loads.copy()

    eta_out_r = np.empty((n_out, lam.size))
    eta_out_i = np.empty((n_out, lam.size))
    force_out = np.empty((n_out, a_pos.size))
    rough_out = np.empty((n_out, a_pos.size))
    eta_out_r[0], eta_out_i[0] = eta.real, eta.imag
    force_out[0], rough_out[0] = force, rough[0]
    args = [np.ascontiguousarray(v) for v in (
        amp.real, amp.imag, gain.real, gain.imag, out_dof.real, out_dof.imag, in_dof.real,
        in_dof.imag, gfull)]
    state = [np.ascontiguousarray(eta.real), np.ascontiguousarray(eta.imag),
             np.ascontiguousarray(b0.real), np.ascontiguousarray(b0.imag), z, zd, force]
    use_numba = kernel == "numba" or (kernel == "auto" and _kernels.HAVE_NUMBA)
    loop = _kernels.step_loop if use_numba else _kernels.step_loop_numpy
    loop(*args, np.ascontiguousarray(x0), float(speed * dt), mesh.node_x, mesh.elem_len,
         float(mesh.circumference), rough, loads, float(vehicle.wheelset_mass), float(kh),
         float(ch), int(law), float(dt), int(n_sub), *state, eta_out_r, eta_out_i, force_out,
         rough_out)

    sleeper_forces = eta_out_r @ sleeper_map.real.T - eta_out_i @ sleeper_map.imag.T
    time = np.arange(n_out) / fs
    return TrackResult(
        time=time, sleeper_forces=sleeper_forces, contact_forces=force_out,
        roughness=rough_out, wheel_x=np.mod(wheel_x, circ), track=track,
        vehicle=vehicle, speed=speed, laps=laps, fs=fs, static_loads=bool(static_loads),
        unevenness=unevenness, dt=dt, n_modes=model.n_modes, _eta_r=eta_out_r,
        _eta_i=eta_out_i, _out_dof=out_dof, _mesh=mesh)
