"""Vehicle/track interaction in the time domain (§2 of Triepaischajonsak & Thompson 2015).

Layout
------
This module is the time-domain simulation: :func:`simulate` (input validation, initial state,
time stepping) and :func:`excitation_arguments`. It composes lower layers, none of which
imports it:

* :mod:`railvib_ros.track.params`: :class:`TrackParams` and :func:`boef_deflection`;
* :mod:`railvib_ros.track.result`: :class:`TrackResult`, what a run returns (``unwrap``,
  ``rail_displacement``, ``passage_time``);
* :mod:`railvib_ros.track.layout`: the straight track the circle stands for
  (:func:`straight_sleeper_x`, :func:`laps_for`);
* :mod:`railvib_ros.track.vehicle`: :class:`VehicleParams` (the wheelsets, their presets and the
  contact-law constants);
* :mod:`railvib_ros.track.fe`: finite-element assembly of the circular track, its modes
  (per Bloch wavenumber on a uniform circle, or from the whole model), the damped first-order
  modal model and the shape functions at the contact point;
* :mod:`railvib_ros.track._kernels`: the compiled time-stepping loop (with its numpy twin).

The inputs and output of a run (``TrackParams``, ``VehicleParams``, ``TrackResult``,
``boef_deflection``, ``laps_for``, ``straight_sleeper_x``, ``track_modes``) are re-exported
here, so that a caller imports a run and what it needs from one module.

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

Whole trains
------------
A train (:meth:`VehicleParams.consist`) runs like the paper's vehicle on a circle sized for it
(:meth:`TrackParams.sized_for`), for :func:`laps_for` laps or more (one circumference of
straight track passed by every axle).

Cost
----
A time step costs O(4 n_wheels n_modes) with the modal sums over the whole shape matrices.
On a uniform circle the step loop can evaluate them by Bloch wavenumber
(:mod:`railvib_ros.track._kernels`): O(period n_modes + n_wheels n_bays) per step. That pays
from about two coaches on, so :func:`simulate` takes it where the cost model of
``_bloch_sums_pay`` says it does. The ground forces of a uniform circle come from one inverse
FFT over the wavenumbers per sample (:func:`railvib_ros.track.fe.sleeper_forces`).
bench/bench_track.py times both routes and the numpy twin against the compiled kernel;
docs/design.md keeps the figures measured.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from railvib_ros.chain import decimation
from railvib_ros.io.cache import memoised
from railvib_ros.track import _kernels
from railvib_ros.track import defects as _defects
from railvib_ros.util.checks import check_range
from railvib_ros.track.fe import modal_model, track_modes
from railvib_ros.track.fe import sleeper_forces as _ground_forces
from railvib_ros.track.layout import laps_for, straight_sleeper_x
from railvib_ros.track.params import _DECAY_TOL, TrackParams, boef_deflection
from railvib_ros.track.result import TrackResult
from railvib_ros.track.unevenness import Unevenness
from railvib_ros.track.vehicle import VehicleParams

__all__ = ["TrackParams", "VehicleParams", "TrackResult", "simulate", "excitation_arguments",
           "boef_deflection", "track_modes", "laps_for", "straight_sleeper_x"]

# Default largest internal time step, s (convergence: test_track_convergence.py).
_DT_MAX = 2.5e-4

# Largest dt * mode_cutoff accepted (see simulate).
_MAX_STEP_CUTOFF = 1.0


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
                     "installation and loads it from its cache afterwards)")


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
    xs = straight_sleeper_x(track, laps)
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
        Before any work (:func:`_checked_inputs`), naming the parameter, its value and the
        valid range: a non-positive speed, a circle too short for the train (static
        deflection not decayed to 1e-3 of its peak half a circumference from the train centre),
        a step too coarse for the mode cut-off (``dt * mode_cutoff > 1``) or for the output
        rate, an unknown vehicle name or kernel, a ``contact_fs`` that is not an integer
        multiple of ``fs``; for defects (see :func:`railvib_ros.track.defects.check_defects`):
        a wheelset that does not exist, a flat longer than the wheel circumference, a rail
        defect outside the straight track that every axle passes, a flat, dip or joint with a
        linear contact law, a voided sleeper closer than half a circumference to either end of
        the train centre's run.

    Examples
    --------
    The paper's vehicle at 50 m/s once round a 40-bay circle (the numpy twin of the kernel:
    no compilation):

    >>> from railvib_ros.track import TrackParams, simulate
    >>> res = simulate(TrackParams(n_bays=40), "passenger", speed=50.0, laps=1, fs=500.0,
    ...                kernel="numpy")
    >>> res.sleeper_forces.shape              # (samples, sleepers of the circle)
    (240, 40)
    >>> # the ground carries the four 108.3 kN axle loads from the first sample on
    >>> print(f"{res.sleeper_forces[0].sum() / (4 * 108.3e3):.4f}")
    1.0000
    """
    inp = _checked_inputs(track, vehicle, speed, laps, unevenness, static_loads, fs, dt,
                          kernel, modes, defects, contact_fs)
    try:
        model = _cached_modal_model(inp.track, inp.modes)
    except TypeError:            # a track with an unhashable field (e.g. a list): uncached
        model = modal_model(inp.track, inp.modes)
    exc = _excitation(inp)
    wheels = _wheels(inp)
    state = _initial_state(inp, model, exc, wheels)
    eta_r, eta_i, contact, rough, sleeper = _run(inp, model, exc, wheels, state)
    return TrackResult(
        time=np.arange(inp.n_out) / inp.fs, sleeper_forces=sleeper, contact_forces=contact,
        roughness=rough, wheel_x=np.mod(exc.wheel_x, inp.track.circumference),
        track=inp.track, vehicle=inp.vehicle, speed=inp.speed, laps=inp.laps, fs=inp.fs,
        static_loads=bool(inp.static_loads), unevenness=inp.unevenness, dt=inp.dt,
        n_modes=model.n_modes, _eta_r=eta_r, _eta_i=eta_i, _out_dof=model.out_dof,
        _mesh=model.mesh, defects=inp.defects, contact_fs=inp.fs_c)


@dataclass(frozen=True)
class _Inputs:
    """The arguments of :func:`simulate`, checked and normalised, and the step they imply."""

    track: TrackParams
    vehicle: VehicleParams
    speed: float
    laps: int
    unevenness: Unevenness | None
    static_loads: bool
    fs: float
    q_fs: int               # contact_fs / fs
    dt: float
    n_sub: int              # internal steps per sample of the wheel quantities
    kernel: str
    modes: str
    defects: tuple
    radius: np.ndarray      # (n_axles,) wheel radii, m

    @property
    def fs_c(self):
        """Rate of the wheel quantities and of the kernel's outputs, Hz."""
        return self.fs * self.q_fs

    @property
    def n_out(self):
        """Samples at ``fs``."""
        return int(round(self.laps * self.track.circumference / self.speed * self.fs))

    @property
    def n_c(self):
        """Samples of the wheel quantities (at ``contact_fs``)."""
        return (self.n_out - 1) * self.q_fs + 1

    @property
    def n_steps(self):
        """Internal time steps."""
        return (self.n_c - 1) * self.n_sub


def _checked_inputs(track, vehicle, speed, laps, unevenness, static_loads, fs, dt, kernel,
                    modes, defects, contact_fs):
    """Check every argument of :func:`simulate` before any work; return them as :class:`_Inputs`.

    Raises
    ------
    ValueError
        As listed by :func:`simulate`, naming the parameter, its value and the valid range.
    """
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
    fs_c = fs * q_fs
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
    return _Inputs(track=track, vehicle=vehicle, speed=speed, laps=laps,
                   unevenness=unevenness, static_loads=static_loads, fs=fs, q_fs=q_fs, dt=dt,
                   n_sub=n_sub, kernel=kernel, modes=modes, defects=defects, radius=radius)


@dataclass(frozen=True)
class _Excitation:
    """Where the wheels are and what they roll over, at every internal step."""

    t_step: np.ndarray      # (n_steps + 1,) s
    x0: np.ndarray          # (n_axles,) contact positions at t = 0 on the circle (unwrapped), m
    wheel_x: np.ndarray     # (n_c, n_axles) contact positions at contact_fs (unwrapped), m
    rough: np.ndarray       # (n_steps + 1, n_axles) unevenness less defect depths, m
    rough_rate0: np.ndarray  # (n_axles,) rate of the unevenness under each wheel at t = 0, m/s


def _excitation(inp):
    """Wheel positions and the profile under each wheel (no repetition between laps)."""
    speed, circ = inp.speed, inp.track.circumference
    t_step = np.arange(inp.n_steps + 1) * inp.dt
    a_pos = np.asarray(inp.vehicle.axle_positions)
    # The train centre (middle of the axle span) runs from -laps C/2 to +laps C/2 on the
    # straight track, and straight sleeper i is circle sleeper i mod n_bays (see
    # TrackResult.unwrap): circle position = straight position - x of straight sleeper 0.
    centre0 = -0.5 * inp.laps * circ - straight_sleeper_x(inp.track, inp.laps)[0]
    x0 = centre0 + 0.5 * inp.vehicle.span - a_pos
    wheel_x = x0[None, :] + speed * (np.arange(inp.n_c) / inp.fs_c)[:, None]
    if inp.unevenness is not None:
        dist = (a_pos[-1] - a_pos)[None, :] + speed * t_step[:, None]  # profile coordinate
        px, pr = inp.unevenness.profile(float(dist.max()) + 0.01, dx=0.005)
        rough = np.interp(dist, px, pr)
        rough_rate0 = speed * np.interp(dist[0], px, np.gradient(pr, px))
    else:
        rough = np.zeros((inp.n_steps + 1, a_pos.size))
        rough_rate0 = np.zeros(a_pos.size)
    if inp.defects:  # exact at every step; depth is dip positive, unevenness bump positive
        rough = rough - _defects.wheel_depths(inp.defects, t_step, a_pos, inp.radius, speed,
                                              inp.laps, circ)
    return _Excitation(t_step=t_step, x0=x0, wheel_x=wheel_x,
                       rough=np.ascontiguousarray(rough), rough_rate0=rough_rate0)


@dataclass(frozen=True)
class _Wheels:
    """Per-wheelset constants of the kernel."""

    loads: np.ndarray       # (n_axles,) static axle loads applied, N (zeros without them)
    mass: np.ndarray        # (n_axles,) kg
    kh: np.ndarray          # (n_axles,) linearised contact stiffness, N/m
    ch: np.ndarray          # (n_axles,) Hertz constant, N/m^1.5
    law: int                # _kernels.HERTZ or _kernels.LINEAR


def _wheels(inp):
    """Return the :class:`_Wheels` of the run."""
    v = inp.vehicle
    n = len(v.axle_positions)
    return _Wheels(
        loads=np.asarray(v.axle_loads) if inp.static_loads else np.zeros(n),
        mass=np.asarray(v.wheelset_masses, dtype=float),
        kh=np.asarray(v.contact_stiffnesses, dtype=float),
        ch=np.asarray(v.hertz_constants, dtype=float),
        law=int(_kernels.HERTZ if v.contact == "hertz" else _kernels.LINEAR))


@dataclass(frozen=True)
class _State:
    """State of the time stepping; the kernel updates these arrays in place."""

    eta_r: np.ndarray       # (n_modes,) complex modal coordinates, real and imaginary parts
    eta_i: np.ndarray
    b_r: np.ndarray         # (n_modes,) modal input of the contact forces
    b_i: np.ndarray
    z: np.ndarray           # (n_axles,) wheelset displacements, m
    zd: np.ndarray          # (n_axles,) and velocities, m/s
    force: np.ndarray       # (n_axles,) contact forces, N

    def arrays(self):
        """Return the state in the kernel's argument order."""
        return self.eta_r, self.eta_i, self.b_r, self.b_i, self.z, self.zd, self.force


def _initial_state(inp, model, exc, wheels):
    """Return the quasi-static moving state at t = 0 (module docstring, Initial state)."""
    out_dof = model.out_dof
    loads = wheels.loads
    dofs0, shp0, dshp0 = model.mesh.contact_points(exc.x0)
    n_rail = out_dof.shape[0]
    f0 = np.zeros(n_rail)   # static axle loads on the rail DOFs (Hermite consistent loads)
    fd0 = np.zeros(n_rail)  # their rate as the train moves, speed * dN/dx * P
    np.add.at(f0, dofs0, shp0 * loads[:, None])
    np.add.at(fd0, dofs0, inp.speed * dshp0 * loads[:, None])
    eta = f0 @ model.init_d + fd0 @ model.init_v
    b0 = f0 @ model.in_dof
    w0 = np.real(np.einsum("ja,jan,n->j", shp0, out_dof[dofs0], eta))
    # rail velocity under the wheel (contact point moving): Re(N psi eta' + v N' psi eta)
    eta_rate = model.lam * eta + b0
    wd0 = np.real(np.einsum("ja,jan,n->j", shp0, out_dof[dofs0], eta_rate)
                  + inp.speed * np.einsum("ja,jan,n->j", dshp0, out_dof[dofs0], eta))
    # wheels on their statically compressed contact springs: no start-up transient from P
    z = w0 + inp.vehicle.static_compression(loads) - exc.rough[0]
    zd = wd0 - exc.rough_rate0
    c = np.ascontiguousarray
    return _State(eta_r=c(eta.real), eta_i=c(eta.imag), b_r=c(b0.real), b_i=c(b0.imag),
                  z=z, zd=zd, force=loads.copy())


def _step_operators(model, dt, n_wheels):
    """Trapezoidal operators of the modes and the shapes the kernel sums over.

    Returns
    -------
    gain : (n_modes,) complex
        One-step input gain ``h`` of each mode.
    arrays : tuple
        The kernel's first ten arguments (amplification, gain, output and input shapes,
        one-step flexibility rows, wavenumber blocks).
    """
    lam, out_dof, in_dof = model.lam, model.out_dof, model.in_dof
    den = 1.0 - 0.5 * dt * lam
    amp = (1.0 + 0.5 * dt * lam) / den  # trapezoidal amplification
    gain = 0.5 * dt / den
    # one-step flexibility, m/N. On a uniform circle it is block-circulant: the first block
    # row only (the kernel indexes it circulantly; the whole matrix would not stay in cache)
    period = model.period
    g_rows = (out_dof[:period] * gain).real @ in_dof.T.real - (
        out_dof[:period] * gain).imag @ in_dof.T.imag
    n_waves = 0 if model.blk_start is None else model.blk_start.size - 1
    if n_waves and _bloch_sums_pay(n_wheels, lam.size, model.blk_start, period):
        # uniform circle: the kernel sums by Bloch wavenumber from the bay-0 shapes
        shp_out, shp_in, blk_start = out_dof[:period], in_dof[:period], model.blk_start
    else:  # whole shapes (for a cyclic model: its Bloch waves over the whole circle)
        shp_out, shp_in = out_dof, in_dof
        blk_start = np.array([0, lam.size], dtype=np.int64)
    arrays = tuple(np.ascontiguousarray(v) for v in (
        amp.real, amp.imag, gain.real, gain.imag, shp_out.real, shp_out.imag, shp_in.real,
        shp_in.imag, g_rows)) + (np.ascontiguousarray(blk_start, dtype=np.int64),)
    return gain, arrays


def _advance(loop, inp, mesh, operators, wheels, state, void, vforce, x_start, rough, gate,
             eta_r_out, eta_i_out, f_out, r_out, v_out):
    """Run the kernel over the ``rough.shape[0] - 1`` steps from ``x_start``; fill the outputs."""
    with _slow_first_call(loop):
        loop(*operators, x_start, float(inp.speed * inp.dt), mesh.node_x, mesh.elem_len,
             float(mesh.circumference), rough, wheels.loads, wheels.mass, wheels.kh, wheels.ch,
             wheels.law, float(inp.dt), int(inp.n_sub), *state.arrays(), eta_r_out,
             eta_i_out, f_out, r_out, gate, void["gap"], *void["shapes"], *void["gains"],
             float(inp.track.ballast_stiffness), float(inp.track.ballast_damping), vforce,
             v_out)


def _run(inp, model, exc, wheels, state):
    """Step the run from ``state``; return the outputs of :class:`TrackResult`.

    Returns
    -------
    eta_r, eta_i : (n_out, n_modes)
        Modal state at ``fs`` (point-sampled).
    contact_forces, roughness : (n_c, n_axles)
        At ``contact_fs``.
    sleeper_forces : (n_out, n_bays) N
        At ``fs`` (with ``contact_fs > fs``: formed at ``contact_fs`` and decimated).
    """
    use_numba = inp.kernel == "numba" or (inp.kernel == "auto" and _kernels.HAVE_NUMBA)
    loop = _kernels.step_loop if use_numba else _kernels.step_loop_numpy
    gain, operators = _step_operators(model, inp.dt, len(inp.vehicle.axle_positions))
    void = _void_arrays(inp.defects, inp.track, model, gain, exc.t_step, inp.speed, inp.laps)
    vforce = np.zeros(void["gap"].size)
    n_out, n_c, q_fs, n_sub, n_modes = inp.n_out, inp.n_c, inp.q_fs, inp.n_sub, model.lam.size
    n_w = exc.x0.size
    force_out = np.empty((n_c, n_w))
    rough_out = np.empty((n_c, n_w))
    vforce_out = np.zeros((n_c, vforce.size))
    force_out[0], rough_out[0] = state.force, exc.rough[0]
    eta_out_r = np.empty((n_out, n_modes))
    eta_out_i = np.empty((n_out, n_modes))
    eta_out_r[0], eta_out_i[0] = state.eta_r, state.eta_i
    if q_fs == 1:
        _advance(loop, inp, model.mesh, operators, wheels, state, void, vforce,
                 np.ascontiguousarray(exc.x0), exc.rough, void["gate"], eta_out_r, eta_out_i,
                 force_out, rough_out, vforce_out)
        sleeper_forces = _ground_forces(model, eta_out_r, eta_out_i)
        # the voided sleepers' actual ballast force: the linear one less the correction
        np.subtract.at(sleeper_forces, (slice(None), void["sleeper"]), vforce_out)
        return eta_out_r, eta_out_i, force_out, rough_out, sleeper_forces
    # chunks of whole output intervals: the modal state at contact_fs lives one chunk at a
    # time (~8 MB), the sleeper forces at contact_fs are kept and decimated
    f_fine = np.empty((n_c, model.sleeper_map.shape[0]))
    f_fine[0] = _ground_forces(model, state.eta_r[None], state.eta_i[None])[0]
    chunk = max(1, (2 ** 19 // n_modes) // q_fs) * q_fs  # contact samples per chunk
    c0 = 0
    while c0 < n_c - 1:
        c1 = min(c0 + chunk, n_c - 1)
        s0 = c0 * n_sub
        er = np.empty((c1 - c0 + 1, n_modes))
        ei = np.empty_like(er)
        er[0], ei[0] = state.eta_r, state.eta_i
        _advance(loop, inp, model.mesh, operators, wheels, state, void, vforce,
                 np.ascontiguousarray(exc.x0 + s0 * inp.speed * inp.dt),
                 np.ascontiguousarray(exc.rough[s0:c1 * n_sub + 1]),
                 np.ascontiguousarray(void["gate"][s0:c1 * n_sub + 1]), er, ei,
                 force_out[c0:c1 + 1], rough_out[c0:c1 + 1], vforce_out[c0:c1 + 1])
        f_fine[c0 + 1:c1 + 1] = _ground_forces(model, er[1:], ei[1:])
        k = np.arange(-(-(c0 + 1) // q_fs) * q_fs, c1 + 1, q_fs)  # output samples here
        eta_out_r[k // q_fs], eta_out_i[k // q_fs] = er[k - c0], ei[k - c0]
        c0 = c1
    np.subtract.at(f_fine, (slice(None), void["sleeper"]), vforce_out)
    return eta_out_r, eta_out_i, force_out, rough_out, decimation.decimate(f_fine, q_fs, axis=0)
