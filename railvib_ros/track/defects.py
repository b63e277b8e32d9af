"""Local defects of wheels and track, and the ground truth of the impacts they cause.

A trackside monitor exists to find what is wrong with wheels and track; this module describes
the defects it should find and, for each, when and where every wheel meets it (the ground
truth of the detection). Pure numpy: the track model (:func:`railvib_ros.track.model.simulate`)
adds the profiles below to the unevenness under each wheel, evaluated exactly at every
internal step (not through the 5 mm unevenness profile grid).

Defects
-------
:class:`WheelFlat`
    A flat on the tread of one wheelset. Rounded (worn) flat, the profile deviation of
    Newton & Clark (1979) and Baeza et al. (2006): ``r_w(s') = d/2 (1 - cos(2 pi s'/L))``
    for ``0 <= s' < L``, ``s' = (s - start) mod 2 pi R``, ``s`` the distance the wheelset has
    rolled since t = 0, default depth ``d = L^2 / (16 R)``. New (fresh, sharp-edged) flat:
    the chord of length ``L`` of the wheel circle, radial depth
    ``R - (R - d0) / cos(phi)`` over the arc it cuts, ``d0 = R - sqrt(R^2 - L^2/4)`` ≈
    ``L^2 / (8 R)``.
:class:`RailDip`
    A dip of the rail head at one straight-track position,
    ``r = d/2 (1 + cos(2 pi (x' - x) / L))`` for ``|x' - x| <= L/2``; every axle passes it
    once.
:class:`RailJoint`
    A dipped rail joint, modelled as a dip plus a gap: the rail ends sag into a V of total
    angle ``dip_angle`` (each rail end slopes down by ``dip_angle / 2`` towards the joint
    over ``ramp`` = 0.5 m, Jenkins et al. 1974's dipped-joint geometry), and the wheel bridges
    the open gap of width ``gap`` as a chord of its circle (an extra circular dip of depth
    ``gap^2 / (8 R)`` over the gap). No height step between the rail ends (a misaligned
    joint is a V with a step; not modelled).
:class:`VoidedSleeper`
    A sleeper of the straight track hanging ``gap`` above its ballast (nonlinear support:
    no ballast force until the gap closes). Described and validated here; the track model
    simulates it as a nonlinear support element, time-gated (see
    :func:`railvib_ros.track.model.simulate`).

Every profile is a *depth* (material missing), dip positive; the track model subtracts it from
its unevenness, whose positive sense is a bump.

Frames
------
Straight-track positions ``x`` are in the track frame of :meth:`TrackResult.unwrap`: along the
direction of travel, 0 at mid-section. The leading axle is at
``-laps C / 2 + span / 2 + v t`` (``C`` the circumference of the circular track, ``v`` the
speed), axle ``j`` ``axle_positions[j]`` behind it.

Ground truth
------------
:func:`passages` lists, for each defect and wheelset concerned, the times the defect is at
the contact point (the flat centre, the dip centre, the joint): kinematics only, independent of
the dynamics. :func:`impact_events` adds what the contact force did around each passage
(:class:`Event`: peak force and its time, minimum force, loss of contact).

References
----------
Newton S.G., Clark R.A. (1979) An investigation into the dynamic effects on the track of
wheelflats on railway vehicles. J. Mech. Eng. Sci. 21, 287-297.
Jenkins H.H. et al. (1974) The effect of track and vehicle parameters on wheel/rail vertical
dynamic forces. Railway Eng. J. 3, 2-16.
Baeza L., Roda A., Nielsen J.C.O. (2006) Railway vehicle/track interaction analysis using a
modal substructuring approach. J. Sound Vib. 293, 112-124.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from railvib_ros.util.checks import check_range

__all__ = ["WheelFlat", "RailDip", "RailJoint", "VoidedSleeper", "Event", "KINDS",
           "check_defects", "wheel_depths", "passages", "impact_events", "describe",
           "DEFAULT_WHEEL_RADIUS", "JOINT_RAMP", "MARGIN_SECONDS"]

DEFAULT_WHEEL_RADIUS = 0.46  # m, a 920 mm passenger wheel (used when the vehicle has none)

JOINT_RAMP = 0.5  # m, length of each sagging rail end of a dipped joint (Jenkins et al. 1974)

#: A rail dip or joint must be met by the leading axle at least this long after the start and
#: left by the last axle at least this long before the end of the run: the start transient
#: (and the wheel picking up the profile) has died out, and the ring-down is recorded (track
#: damping: ~0.1 s, see :mod:`railvib_ros.track.model`).
MARGIN_SECONDS = 0.1

KINDS = ("wheel_flat", "rail_dip", "rail_joint", "voided_sleeper")


def _positive(name, value, unit, hi=math.inf):
    return check_range(name, value, 0.0, hi, unit, hi_open=math.isinf(hi))


@dataclass(frozen=True)
class WheelFlat:
    """A flat on the tread of one wheelset (both wheels; dip positive).

    Parameters
    ----------
    wheelset : int
        Index of the wheelset (0 = leading axle).
    length : float, m
        Flat length along the tread, in (0, 2 pi R) (rounded) or (0, 2 R) (new).
    depth : float or None, m
        Depth of a rounded flat; default ``L^2 / (16 R)``. Must be None for ``"new"`` (the
        chord's depth follows from its length).
    start : float, m
        Tread distance of the flat's leading edge from the contact point at t = 0 (>= 0).
    shape : {"rounded", "new"}

    Examples
    --------
    >>> from railvib_ros.track import WheelFlat
    >>> flat = WheelFlat(wheelset=0, length=0.05)     # a 50 mm rounded flat
    >>> print(f"{flat.depth_for(0.46) * 1e3:.3f} mm deep")   # L^2 / (16 R), R = 0.46 m
    0.340 mm deep
    >>> flat.label()
    'wheel_flat[ws 0, 50 mm rounded]'
    """

    wheelset: int
    length: float
    depth: float | None = None
    start: float = 0.0
    shape: str = "rounded"

    kind = "wheel_flat"

    def __post_init__(self):
        if isinstance(self.wheelset, bool) or int(self.wheelset) != self.wheelset \
                or self.wheelset < 0:
            raise ValueError(f"wheel_flat.wheelset = {self.wheelset!r} must be an integer >= 0")
        object.__setattr__(self, "wheelset", int(self.wheelset))
        object.__setattr__(self, "length", _positive("wheel_flat.length", self.length, "m",
                                                     10.0))
        if self.shape not in ("rounded", "new"):
            raise ValueError(f"wheel_flat.shape = {self.shape!r} must be 'rounded' or 'new'")
        if self.depth is not None:
            if self.shape == "new":
                raise ValueError(f"wheel_flat.depth = {self.depth!r} m must be None for "
                                 "shape 'new' (the chord's depth follows from its length)")
            object.__setattr__(self, "depth", _positive("wheel_flat.depth", self.depth, "m",
                                                        0.1))
        object.__setattr__(self, "start", check_range("wheel_flat.start", self.start, 0.0,
                                                      100.0, "m", lo_open=False))

    def check(self, radius):
        """Raise ValueError if the flat does not fit a wheel of ``radius`` m."""
        if self.shape == "new":
            hi, what = 2.0 * radius, "the wheel diameter: a chord"
        else:
            hi, what = 2.0 * math.pi * radius, "the wheel circumference 2 pi R"
        if not self.length < hi:
            raise ValueError(f"wheel_flat.length = {self.length:g} m must be in (0, {hi:.4g}) "
                             f"m ({what}, wheel radius R = {radius:g} m)")
        if self.depth is not None and not self.depth < radius:
            raise ValueError(f"wheel_flat.depth = {self.depth:g} m must be in (0, {radius:g})"
                             " m (the wheel radius)")

    def arc(self, radius):
        """Tread length the flat occupies, m (the chord's arc for a new flat)."""
        if self.shape == "new":
            return 2.0 * radius * math.asin(0.5 * self.length / radius)
        return self.length

    def depth_for(self, radius):
        """Return the flat's maximum depth, m, on a wheel of ``radius`` m."""
        if self.shape == "new":
            return radius - math.sqrt(radius ** 2 - 0.25 * self.length ** 2)
        if self.depth is not None:
            return self.depth
        return self.length ** 2 / (16.0 * radius)

    def profile(self, s, radius):
        """Depth of the tread at the contact after rolling ``s`` m, m (dip positive).

        Parameters
        ----------
        s : array_like, m
            Distance rolled since t = 0.
        radius : float, m

        Returns
        -------
        ndarray, same shape as ``s``, m
        """
        arc = self.arc(radius)
        sp = np.mod(np.asarray(s, dtype=float) - self.start, 2.0 * math.pi * radius)
        inside = sp < arc
        if self.shape == "new":
            phi = (np.where(inside, sp, 0.0) - 0.5 * arc) / radius
            r = radius - (radius - self.depth_for(radius)) / np.cos(phi)
            return np.where(inside, np.maximum(r, 0.0), 0.0)
        d = self.depth_for(radius)
        return np.where(inside, 0.5 * d * (1.0 - np.cos(2.0 * math.pi * sp / arc)), 0.0)

    def centres(self, radius, s_end):
        """Return the rolled distances (n,) m at which the flat centre is at the contact.

        Those in [0, ``s_end``].
        """
        circ = 2.0 * math.pi * radius
        first = self.start + 0.5 * self.arc(radius)
        n0 = math.ceil(-first / circ)
        n1 = math.floor((s_end - first) / circ)
        return first + circ * np.arange(n0, n1 + 1)

    def label(self):
        """Short description, e.g. ``wheel_flat[ws 2, 50 mm rounded]``."""
        return f"wheel_flat[ws {self.wheelset}, {self.length * 1e3:.0f} mm {self.shape}]"


@dataclass(frozen=True)
class RailDip:
    """A dip of the rail head at straight-track position ``x`` (dip positive).

    Parameters
    ----------
    x : float, m
        Centre, track frame (0 at mid-section).
    length : float, m
        Dip length, in (0, 10] m.
    depth : float, m
        Dip depth at the centre, in (0, 0.05] m.

    Examples
    --------
    >>> from railvib_ros.track import RailDip
    >>> dip = RailDip(x=0.0, length=1.0, depth=1e-3)
    >>> dip.profile([-0.5, 0.0, 0.25]) * 1e3     # mm: edge, centre, half-way
    array([0. , 1. , 0.5])
    """

    x: float
    length: float
    depth: float

    kind = "rail_dip"

    def __post_init__(self):
        object.__setattr__(self, "x", check_range("rail_dip.x", self.x, -1e5, 1e5, "m"))
        object.__setattr__(self, "length", _positive("rail_dip.length", self.length, "m",
                                                     10.0))
        object.__setattr__(self, "depth", _positive("rail_dip.depth", self.depth, "m", 0.05))

    @property
    def half_extent(self):
        """Half the length of track the dip occupies, m."""
        return 0.5 * self.length

    def profile(self, x, radius=DEFAULT_WHEEL_RADIUS):
        """Depth of the rail head at straight-track positions ``x``, m (dip positive)."""
        u = np.asarray(x, dtype=float) - self.x
        inside = np.abs(u) <= 0.5 * self.length
        return np.where(inside, 0.5 * self.depth * (1.0 + np.cos(
            2.0 * math.pi * u / self.length)), 0.0)

    def label(self):
        """Short description."""
        return (f"rail_dip[x {self.x:g} m, {self.length:g} m, "
                f"{self.depth * 1e3:.2g} mm]")


@dataclass(frozen=True)
class RailJoint:
    """A dipped rail joint at straight-track position ``x`` (dip plus gap, see the module).

    Parameters
    ----------
    x : float, m
        Joint position, track frame.
    gap : float, m
        Opening between the rail ends, in (0, 0.05] m.
    dip_angle : float, rad
        Total dip angle 2 alpha of the sagging rail ends, in (0, 0.1] rad.

    Examples
    --------
    At the joint: the V, ``(dip_angle / 2) ramp`` = 2.5 mm, plus the chord over the gap,
    ``gap^2 / (8 R)`` = 0.017 mm for R = 0.46 m:

    >>> from railvib_ros.track import RailJoint
    >>> joint = RailJoint(x=4.0, gap=0.008, dip_angle=0.01)
    >>> print(f"{joint.profile([4.0], radius=0.46)[0] * 1e3:.4f} mm")
    2.5174 mm
    """

    x: float
    gap: float
    dip_angle: float

    kind = "rail_joint"

    def __post_init__(self):
        object.__setattr__(self, "x", check_range("rail_joint.x", self.x, -1e5, 1e5, "m"))
        object.__setattr__(self, "gap", _positive("rail_joint.gap", self.gap, "m", 0.05))
        object.__setattr__(self, "dip_angle", _positive("rail_joint.dip_angle",
                                                        self.dip_angle, "rad", 0.1))

    @property
    def half_extent(self):
        """Half the length of track the joint's dip occupies, m."""
        return JOINT_RAMP + 0.5 * self.gap

    def profile(self, x, radius=DEFAULT_WHEEL_RADIUS):
        """Depth of the rail under a wheel of ``radius`` at positions ``x``, m (dip positive).

        V dip ``(dip_angle / 2) (ramp - |u|)`` for ``|u| <= ramp`` (``u`` from the joint)
        plus the wheel's chord over the gap, ``(gap^2/4 - u^2) / (2 R)`` for
        ``|u| <= gap / 2``.
        """
        u = np.abs(np.asarray(x, dtype=float) - self.x)
        v = 0.5 * self.dip_angle * np.maximum(JOINT_RAMP - u, 0.0)
        g = np.maximum(0.25 * self.gap ** 2 - u ** 2, 0.0) / (2.0 * radius)
        return v + g

    def label(self):
        """Short description."""
        return (f"rail_joint[x {self.x:g} m, gap {self.gap * 1e3:.3g} mm, "
                f"{self.dip_angle * 1e3:.3g} mrad]")


@dataclass(frozen=True)
class VoidedSleeper:
    """A sleeper of the straight track hanging ``gap`` above its ballast.

    Parameters
    ----------
    x : float, m
        Position of the sleeper, track frame (the nearest straight-track sleeper).
    gap : float, m
        Void between sleeper and ballast, in (0, 0.02] m.

    Examples
    --------
    >>> from railvib_ros.track import VoidedSleeper
    >>> VoidedSleeper(x=0.6, gap=1e-3).label()
    'voided_sleeper[x 0.6 m, gap 1 mm]'
    >>> VoidedSleeper(x=0.6, gap=0.05)
    Traceback (most recent call last):
    ...
    ValueError: voided_sleeper.gap = 0.05 m must be in (0.0, 0.02]
    """

    x: float
    gap: float

    kind = "voided_sleeper"
    half_extent = 0.0  # m: the passage is over the sleeper itself

    def __post_init__(self):
        object.__setattr__(self, "x", check_range("voided_sleeper.x", self.x, -1e5, 1e5,
                                                  "m"))
        object.__setattr__(self, "gap", _positive("voided_sleeper.gap", self.gap, "m", 0.02))

    def label(self):
        """Short description."""
        return f"voided_sleeper[x {self.x:g} m, gap {self.gap * 1e3:.3g} mm]"


_TRACK_DEFECTS = (RailDip, RailJoint)                 # profiles of the rail
_AT_X = (RailDip, RailJoint, VoidedSleeper)           # at one straight-track position
_ALL = (WheelFlat, RailDip, RailJoint, VoidedSleeper)


def describe(defects):
    """Return the short labels of ``defects`` (tuple of str), e.g. for a pass-by message."""
    return tuple(d.label() for d in defects)


def check_defects(defects, n_axles, radius, span, speed, laps, circumference):
    """Validate where the defects sit against the vehicle and the run; return them as a tuple.

    Parameters
    ----------
    defects : sequence of WheelFlat, RailDip, RailJoint, VoidedSleeper
    n_axles : int
    radius : float or (n_axles,) m
        Wheel radius (per wheelset).
    span : float, m
        First to last axle.
    speed : float, m/s
    laps : int
    circumference : float, m
        Of the circular track.

    Raises
    ------
    ValueError
        Naming the parameter, its value and the valid range: a wheelset that does not exist,
        a flat longer than its wheel's circumference (or deeper than the radius), a dip or
        joint outside the part of the straight track every axle passes with
        :data:`MARGIN_SECONDS` to spare at both ends, or an object that is not a defect.
    """
    defects = tuple(defects or ())
    radii = np.broadcast_to(np.asarray(radius, dtype=float), (n_axles,))
    lo, hi = straight_range(span, speed, laps, circumference)
    for i, d in enumerate(defects):
        if not isinstance(d, _ALL):
            raise ValueError(f"defects[{i}] = {d!r} must be a WheelFlat, RailDip, RailJoint "
                             "or VoidedSleeper")
        if isinstance(d, WheelFlat):
            if d.wheelset >= n_axles:
                raise ValueError(f"wheel_flat.wheelset = {d.wheelset} must be in "
                                 f"[0, {n_axles - 1}] (the vehicle has {n_axles} wheelsets)")
            d.check(float(radii[d.wheelset]))
        elif isinstance(d, _AT_X):
            e = d.half_extent
            if not lo + e <= d.x <= hi - e:
                raise ValueError(
                    f"{d.kind}.x = {d.x:g} m must be in [{lo + e:.4g}, {hi - e:.4g}] m: the "
                    f"part of the straight track every axle passes, {MARGIN_SECONDS:g} s of "
                    f"run from either end, less the {e:g} m half-extent of the defect")
    return defects


def straight_range(span, speed, laps, circumference):
    """Straight-track interval (m) every axle runs over, ``MARGIN_SECONDS`` from the ends."""
    half = 0.5 * laps * circumference
    margin = MARGIN_SECONDS * speed
    return -half + 0.5 * span + margin, half - 0.5 * span - margin


def lead_start(span, laps, circumference):
    """Straight-track position of the leading axle at t = 0, m (see the module's Frames)."""
    return -0.5 * laps * circumference + 0.5 * span


def wheel_depths(defects, t, axle_positions, radius, speed, laps, circumference):
    """Depth of the defects under each wheel at times ``t``, m (dip positive).

    Parameters
    ----------
    defects : sequence
        Checked by :func:`check_defects`; voided sleepers are skipped (not a profile).
    t : (n_t,) s
    axle_positions : (n_axles,) m
    radius : float or (n_axles,) m
    speed : float, m/s
    laps : int
    circumference : float, m

    Returns
    -------
    (n_t, n_axles) m
    """
    t = np.asarray(t, dtype=float)
    a = np.asarray(axle_positions, dtype=float)
    radii = np.broadcast_to(np.asarray(radius, dtype=float), a.shape)
    out = np.zeros((t.size, a.size))
    s = speed * t
    x_lead = lead_start(a[-1], laps, circumference) + s
    for d in defects:
        if isinstance(d, WheelFlat):
            j = d.wheelset
            out[:, j] += d.profile(s, float(radii[j]))
        elif isinstance(d, _TRACK_DEFECTS):
            for j in range(a.size):
                out[:, j] += d.profile(x_lead - a[j], float(radii[j]))
    return out


@dataclass(frozen=True)
class Event:
    """One wheel meeting one defect: the ground truth of an impact.

    Attributes
    ----------
    time : float, s
        When the defect's centre is at the contact point (kinematic; the flat centre, the dip
        centre, the joint), from the start of the run.
    position : float, m
        Straight-track position of the wheel then (track frame).
    wheelset : int
    kind : str
        One of :data:`KINDS`.
    defect : int
        Index of the defect in the list given to the simulation.
    peak_force : float, N
        Largest contact force of that wheelset from the defect entering the contact to half
        a wheel revolution after its centre (NaN from :func:`passages`, which has no forces).
    peak_time : float, s
    min_force : float, N
        Smallest contact force over the same window (0: the wheel lost contact).
    static_load : float, N
    """

    time: float
    position: float
    wheelset: int
    kind: str
    defect: int
    peak_force: float = math.nan
    peak_time: float = math.nan
    min_force: float = math.nan
    static_load: float = math.nan

    @property
    def contact_lost(self):
        """True if the contact force fell to zero during the impact."""
        return bool(self.min_force <= 0.0)


def passages(defects, axle_positions, radius, speed, laps, circumference, duration):
    """Kinematic ground truth: every time a wheel meets a defect's centre, sorted by time.

    Returns
    -------
    list of Event
        ``peak_*``, ``min_force`` NaN (see :func:`impact_events`).
    """
    a = np.asarray(axle_positions, dtype=float)
    radii = np.broadcast_to(np.asarray(radius, dtype=float), a.shape)
    x_lead0 = lead_start(a[-1], laps, circumference)
    s_end = speed * duration
    out = []
    for i, d in enumerate(defects):
        if isinstance(d, WheelFlat):
            for s in d.centres(float(radii[d.wheelset]), s_end):
                out.append(Event(float(s / speed), float(x_lead0 - a[d.wheelset] + s),
                                 d.wheelset, d.kind, i))
        elif isinstance(d, _AT_X):
            for j in range(a.size):
                t = (d.x - (x_lead0 - a[j])) / speed
                if 0.0 <= t <= duration:
                    out.append(Event(float(t), float(d.x), j, d.kind, i))
    out.sort(key=lambda e: (e.time, e.wheelset))
    return out


def impact_events(defects, time, contact_forces, axle_positions, loads, radius, speed, laps,
                  circumference):
    """Return :func:`passages` with the contact force around each (peak, minimum).

    Parameters
    ----------
    defects : sequence
    time : (n_t,) s
    contact_forces : (n_t, n_axles) N
    axle_positions, loads : (n_axles,) m, N
    radius : float or (n_axles,) m
    speed : float, m/s
    laps : int
    circumference : float, m

    Returns
    -------
    list of Event, sorted by time

    Notes
    -----
    The window of an event runs from the defect entering the contact (flat: its leading
    edge; dip or joint: its near end) to half a wheel revolution after its centre, so that
    the impact after a flat, which at speed comes after the flat has passed, is included,
    and the next revolution of a flat is not.
    """
    time = np.asarray(time, dtype=float)
    f = np.asarray(contact_forces, dtype=float)
    radii = np.broadcast_to(np.asarray(radius, dtype=float), (f.shape[1],))
    loads = np.broadcast_to(np.asarray(loads, dtype=float), (f.shape[1],))
    duration = float(time[-1]) if time.size else 0.0
    events = []
    for e in passages(defects, axle_positions, radii, speed, laps, circumference, duration):
        d = defects[e.defect]
        r = float(radii[e.wheelset])
        if isinstance(d, WheelFlat):
            before = 0.5 * d.arc(r) / speed
        else:
            before = max(d.half_extent, 0.1) / speed  # (a voided sleeper: from 0.1 m before)
        after = math.pi * r / speed
        idx = np.flatnonzero((time >= e.time - before) & (time <= e.time + after))
        if idx.size == 0:  # a record coarser than the impact: the nearest sample
            idx = np.array([int(np.argmin(np.abs(time - e.time)))])
        seg = f[idx, e.wheelset]
        k = int(np.argmax(seg))
        events.append(Event(e.time, e.position, e.wheelset, e.kind, e.defect,
                            float(seg[k]), float(time[idx[k]]), float(seg.min()),
                            float(loads[e.wheelset])))
    return events
