"""Outcome of a vehicle/track run: :class:`TrackResult`, and its map onto the straight track.

:func:`railvib_ros.track.model.simulate` returns it: the sleeper forces on the ground of the
circular track, the wheel quantities and the modal state history, with what follows from them
(the rail displacement anywhere, the defect impacts, the forces unwrapped onto the straight
track of :mod:`railvib_ros.track.layout`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from railvib_ros.track import defects as _defects
from railvib_ros.track.fe import Mesh
from railvib_ros.track.layout import straight_sleeper_x
from railvib_ros.track.params import TrackParams
from railvib_ros.track.unevenness import Unevenness
from railvib_ros.track.vehicle import VehicleParams

__all__ = ["TrackResult"]


@dataclass(frozen=True)
class TrackResult:
    """Outcome of :func:`railvib_ros.track.model.simulate` (arrays sampled at ``fs``).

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
            v.axle_loads if self.static_loads else 0.0, np.asarray(v.wheel_radii, dtype=float),
            self.speed, self.laps, self.track.circumference)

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
