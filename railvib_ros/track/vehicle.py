"""Vehicle side of the vehicle/track model: the wheelsets and their wheel/rail contact law.

The paper (Triepaischajonsak & Thompson 2015, Table 3 and §8.2) models a vehicle by its unsprung
masses only: one rigid wheelset mass Mw per axle, carrying its static axle load P down onto the
rail through a contact spring; the suspensions and the sprung masses are not modelled. This
module holds that description, :class:`VehicleParams` with the paper's two vehicles
(``passenger``, ``freight``), and the constants of the contact law: ``F = kH delta`` (linear,
may pull) or ``F = C_H max(delta, 0)^{3/2}`` (Hertz, loss of contact), with ``C_H`` such that
the linearisation at the static load is kH.

It is separate from :mod:`railvib_ros.track.model` because it is a different body with its own
parameters and presets, and knows nothing of the track: the track model reads it (axle
positions, loads, Mw, the contact law) and executes the contact law in the time-stepping kernel
(:mod:`railvib_ros.track._kernels`, integer law codes there). ``VehicleParams`` is
re-exported by :mod:`railvib_ros.track.model` (``from railvib_ros.track import TrackParams,
VehicleParams, simulate``).

Sign convention as in the track model: contact compression ``delta > 0``, forces positive
downward (compression).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from railvib_ros.util.checks import check_range

__all__ = ["VehicleParams", "WHEEL_RADIUS_RANGE", "hertz_stiffness_scaled"]

# Accepted wheel rolling radii, m: (lo, hi]. Railway wheels run from ~0.33 m (small freight /
# low-floor wheels, 660 mm) to 0.625 m (1250 mm locomotive wheels); the bounds leave room
# beyond that while refusing unit mistakes (mm for m) and non-positive values.
WHEEL_RADIUS_RANGE = (0.2, 0.75)


def _per_axle(obj, name, n_axles, lo, hi, unit, hi_open=True):
    """Validate a scalar-or-per-axle field and store it (float, or tuple of n_axles floats).

    Raises ValueError naming the field, its value and the valid range (or the expected count).
    """
    value = getattr(obj, name)
    arr = np.asarray(value, dtype=float) if not isinstance(value, str) else None
    if arr is None or arr.ndim > 1 or (arr.ndim == 1 and arr.size != n_axles):
        raise ValueError(f"{name} = {value!r} must be one number ({unit}) or one per axle "
                         f"({n_axles} values)")
    if arr.ndim == 0:
        stored = check_range(name, value, lo, hi, unit, hi_open=hi_open)
    else:
        stored = tuple(check_range(f"{name}[{i}]", v, lo, hi, unit, hi_open=hi_open)
                       for i, v in enumerate(arr.tolist()))
    object.__setattr__(obj, name, stored)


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
    wheelset_mass : float or tuple of float, kg
        Unsprung mass Mw of each wheelset (> 0): a scalar applies to all axles and is kept a
        float; a sequence (one value per axle) is stored as a tuple. Per-axle values:
        :attr:`wheelset_masses`.
    contact_stiffness : float or tuple of float, N/m
        Linearised Hertz stiffness kH of the two wheels of a wheelset at the static load, a
        scalar or one value per axle (stored like ``wheelset_mass``; :attr:`contact_stiffnesses`).
    contact : {"linear", "hertz"}
        ``"linear"``: F = kH delta (the paper's contact, may pull). ``"hertz"``:
        F = C_H max(delta, 0)^{3/2} with ``C_H`` such that dF/ddelta = kH at the static load.
    length : float or None, m
        Vehicle length used for the passage time (the paper averages its band levels over the
        23 m coach, §6.1). ``None``: axle span plus the first axle spacing (one bogie
        wheelbase), i.e. the length over which the axle pattern would repeat.
    wheel_radius : float or tuple of float, m
        Rolling radius of the wheels of each wheelset, in (0.2, 0.75] m (default 0.46 m, a new
        920 mm passenger wheel); scalar or one value per axle (:attr:`wheel_radii`).
    hertz_coefficient : float, tuple of float or None, N/m^1.5
        ``C_H`` of each wheelset. ``None`` (default): one value for all axles, from kH at the
        mean axle load (:meth:`hertz_constant`). Set per axle by :meth:`consist`, which keeps
        each car's own constant (see there).

    Examples
    --------
    >>> from railvib_ros.track import VehicleParams
    >>> coach = VehicleParams.passenger()     # the paper's vehicle: 4 axles of 108.3 kN
    >>> coach.n_axles, coach.span, coach.length
    (4, 9.6, 23.0)
    >>> train = VehicleParams.consist("emu8")     # 8 cars, leading car first
    >>> train.n_axles, round(train.span, 2)
    (32, 184.85)
    """

    name: str
    axle_positions: tuple
    axle_loads: tuple
    wheelset_mass: float | tuple
    contact_stiffness: float | tuple
    contact: str = "linear"
    length: float | None = None
    wheel_radius: float | tuple = 0.46
    hertz_coefficient: float | tuple | None = None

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
        n_ax = pos.size
        _per_axle(self, "wheelset_mass", n_ax, 0.0, math.inf, "kg")
        _per_axle(self, "contact_stiffness", n_ax, 0.0, math.inf, "N/m")
        _per_axle(self, "wheel_radius", n_ax, WHEEL_RADIUS_RANGE[0], WHEEL_RADIUS_RANGE[1],
                  "m", hi_open=False)
        if self.hertz_coefficient is not None:
            _per_axle(self, "hertz_coefficient", n_ax, 0.0, math.inf, "N/m^1.5")
        if self.contact not in ("linear", "hertz"):
            raise ValueError(f"contact = {self.contact!r} must be 'linear' or 'hertz'")
        length = self.length
        if length is None:
            length = float(pos[-1] + (pos[1] - pos[0] if pos.size > 1 else 0.0)) or 1.0
        check_range("length", length, 0.0, math.inf, "m", hi_open=True)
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

    # ---- car presets and whole trains

    @classmethod
    def coach(cls, **changes):
        """Return a 23 m passenger coach on two bogies of 2.6 m wheelbase (the paper's coach).

        Source: Table 3 and §6.1 of the paper (Mw = 1200 kg, 108.3 kN per axle, kH =
        2.42e9 N/m, 23 m coaches whose adjacent bogies are 4.4 m apart). Axles at 2.2, 4.8,
        18.2 and 20.8 m from the front end (symmetric, 2.2 m end overhang, bogie centres
        16.0 m apart), so that the rear bogie of one coach and the front bogie of the next
        are the paper's 0 / 2.6 / 7.0 / 9.6 m vehicle. Wheel radius 0.46 m (920 mm new
        wheel, the usual passenger-coach size; the paper gives none).
        """
        values = dict(name="coach", axle_positions=(0.0, 2.6, 16.0, 18.6),
                      axle_loads=(108.3e3,) * 4, wheelset_mass=1200.0,
                      contact_stiffness=2.42e9, contact="linear", length=23.0,
                      wheel_radius=0.46)
        values.update(changes)
        return cls(**values)

    @classmethod
    def freight_wagon(cls, **changes):
        """Return a four-axle bogie wagon with the paper's freight spacing (§8.2), 100 kN per axle.

        Source: §8.2 of the paper: bogie wheelbase 1.8 m (a Y25 bogie), 4.2 m between the
        adjacent axles of two wagons, 100 kN per axle; as in :meth:`freight`, the unsprung
        mass and contact stiffness of the passenger case (1200 kg, 2.42e9 N/m) and the 23 m
        length. Axles at 2.1, 3.9, 19.1, 20.9 m from the front end (2.1 m overhang at both
        ends, so two coupled wagons give the paper's 0 / 1.8 / 6.0 / 7.8 m group). Wheel
        radius 0.46 m (920 mm, the standard wagon wheel).
        """
        values = dict(name="freight_wagon", axle_positions=(0.0, 1.8, 17.0, 18.8),
                      axle_loads=(100.0e3,) * 4, wheelset_mass=1200.0,
                      contact_stiffness=2.42e9, contact="linear", length=23.0,
                      wheel_radius=0.46)
        values.update(changes)
        return cls(**values)

    @classmethod
    def locomotive(cls, **changes):
        """Return a Bo'Bo' electric locomotive after the DB class 185 (Bombardier TRAXX F140 AC).

        Source (published data of the class): 18.9 m over buffers, 85 t in service, i.e.
        208.5 kN per axle (85 t x 9.81 / 4); bogie wheelbase 2.6 m, bogie centres 10.44 m
        apart, 1250 mm new wheels (radius 0.625 m). The F140 AC has nose-suspended traction
        motors, so about half of each motor's mass is unsprung: Mw = 3000 kg is an estimate
        (a ~2 t wheelset with brake discs plus ~1 t of motor and gear), not a published value.
        Contact stiffness from the paper's kH scaled by Hertz theory for a near-circular
        contact (:func:`hertz_stiffness_scaled`): kH ~ P^(1/3) R^(1/6).
        """
        p, r = 85.0e3 * 9.81 / 4.0, 0.625
        values = dict(name="locomotive", axle_positions=(0.0, 2.6, 10.44, 13.04),
                      axle_loads=(p,) * 4, wheelset_mass=3000.0,
                      contact_stiffness=hertz_stiffness_scaled(p, r), contact="linear",
                      length=18.9, wheel_radius=r)
        values.update(changes)
        return cls(**values)

    @classmethod
    def emu_car(cls, motor=True, **changes):
        """Return one car of the 8-car multiple unit ``"emu8"``: 23.75 m, coach bogie geometry.

        A representative car, not a particular class: 23.75 m over couplers (8 cars:
        190 m, the length of 8-car units with ~24 m cars), the coach's bogies (2.6 m
        wheelbase, bogie centres 16.0 m, symmetric overhang 2.575 m). Trailer car: the
        paper's Table 3 values (108.3 kN, 1200 kg). Motor car (``motor=True``): 130 kN per
        axle and Mw = 1700 kg (axle-mounted gearbox and half the drive; assumed values of
        the order of modern EMU motor bogies), kH scaled for the load as for
        :meth:`locomotive`.
        """
        p, mw = (130.0e3, 1700.0) if motor else (108.3e3, 1200.0)
        kh = hertz_stiffness_scaled(p, 0.46)
        values = dict(name="emu_motor" if motor else "emu_trailer",
                      axle_positions=(0.0, 2.6, 16.0, 18.6), axle_loads=(p,) * 4,
                      wheelset_mass=mw, contact_stiffness=kh, contact="linear",
                      length=23.75, wheel_radius=0.46)
        values.update(changes)
        return cls(**values)

    @classmethod
    def car_presets(cls):
        """Return ``{name: maker}`` of the car presets :meth:`consist` accepts by name."""
        return {"coach": cls.coach, "freight_wagon": cls.freight_wagon,
                "locomotive": cls.locomotive, "emu_motor": lambda: cls.emu_car(True),
                "emu_trailer": lambda: cls.emu_car(False), "passenger": cls.passenger,
                "freight": cls.freight}

    @classmethod
    def train_presets(cls):
        """Return ``{name: list of car names}`` of the whole-train presets.

        ``"emu8"``: 8-car multiple unit, 32 axles, 190 m: trailer driving cars at both ends,
        motor and trailer cars alternating in pairs (T M M T T M M T), 4 motor cars.
        """
        t, m = "emu_trailer", "emu_motor"
        return {"emu8": [t, m, m, t, t, m, m, t]}

    @classmethod
    def consist(cls, names_or_vehicles, gap=None, name=None, contact=None):
        """Return one train from car presets and/or :class:`VehicleParams`, coupled in order.

        Each car occupies its ``length`` (over couplers/buffers); its axles sit symmetrically
        in it, ``(length - span) / 2`` behind its front end (true of every preset). Cars are
        coupled front to back with ``gap`` between them.

        Parameters
        ----------
        names_or_vehicles : sequence of str or VehicleParams, or str
            Car preset names (:meth:`car_presets`), :class:`VehicleParams`, or one train
            preset name (:meth:`train_presets`, e.g. ``"emu8"``), leading car first.
        gap : float or None, m
            Extra distance between consecutive cars (>= 0, < 100 m); None = 0 (car lengths
            are over couplers).
        name : str, optional
            Name of the train (default: the preset name, or the car names joined by "+").
        contact : {"linear", "hertz"}, optional
            Contact law of every wheelset (default: that of the cars, which must agree).

        Returns
        -------
        VehicleParams
            All axles from the leading one (positions, loads, unsprung masses, wheel radii,
            kH per axle), ``length`` = train length (sum of car lengths and gaps), and
            ``hertz_coefficient`` per axle: each car keeps its own ``C_H`` from its kH at
            its own mean axle load. Why: ``C_H`` is a constant of the wheel/rail geometry and
            materials (Hertz), so it must not follow another car's load; within a car one
            value serves all axles (same wheels), as for a single vehicle.

        Raises
        ------
        ValueError
            Before any work: an empty consist, an unknown car or train preset (naming it and
            the known ones), a negative gap, a non-VehicleParams item, mixed contact laws.
        """
        cars_in = names_or_vehicles
        label = name
        trains = cls.train_presets()
        if isinstance(cars_in, str):
            if cars_in not in trains:
                raise ValueError(f"consist = {cars_in!r} is not a train preset; known: "
                                 f"{', '.join(sorted(trains))} (or give a list of cars: "
                                 f"{', '.join(sorted(cls.car_presets()))})")
            label = label or cars_in
            cars_in = trains[cars_in]
        cars_in = list(cars_in)
        if not cars_in:
            raise ValueError("consist = []: must list at least one car (car presets: "
                             f"{', '.join(sorted(cls.car_presets()))}; train presets: "
                             f"{', '.join(sorted(trains))})")
        if len(cars_in) == 1 and isinstance(cars_in[0], str) and cars_in[0] in trains:
            return cls.consist(cars_in[0], gap=gap, name=name, contact=contact)
        g = 0.0 if gap is None else check_range("gap", gap, 0.0, 100.0, "m", lo_open=False,
                                                hi_open=True)
        makers = cls.car_presets()
        cars = []
        for i, car in enumerate(cars_in):
            if isinstance(car, str):
                if car not in makers:
                    raise ValueError(
                        f"consist[{i}] = {car!r} is not a car preset; known: "
                        f"{', '.join(sorted(makers))} (train presets, alone: "
                        f"{', '.join(sorted(trains))})")
                car = makers[car]()
            elif not isinstance(car, VehicleParams):
                raise ValueError(f"consist[{i}] = {car!r} must be a car preset name or a "
                                 "VehicleParams")
            cars.append(car)
        laws = {c.contact for c in cars}
        if contact is None and len(laws) > 1:
            raise ValueError(f"consist mixes contact laws {sorted(laws)}: give contact=")
        law = contact or laws.pop()
        pos, loads, mw, kh, ch, rw = [], [], [], [], [], []
        front = 0.0
        for car in cars:
            overhang = 0.5 * (car.length - car.span)
            if overhang < 0.0:
                raise ValueError(f"car {car.name!r}: length = {car.length} m is shorter than "
                                 f"its axle span {car.span} m")
            pos += [front + overhang + a for a in car.axle_positions]
            loads += list(car.axle_loads)
            mw += list(car.wheelset_masses)
            kh += list(car.contact_stiffnesses)
            ch += list(car.hertz_constants)
            rw += list(car.wheel_radii)
            front += car.length + g
        length = front - g
        lead = pos[0]
        label = label or "+".join(c.name for c in cars)
        return cls(name=label, axle_positions=tuple(round(x - lead, 9) for x in pos),
                   axle_loads=tuple(loads), wheelset_mass=tuple(mw),
                   contact_stiffness=tuple(kh), contact=law, length=length,
                   wheel_radius=tuple(rw), hertz_coefficient=tuple(ch))

    @property
    def n_axles(self):
        """Return the number of wheelsets."""
        return len(self.axle_positions)

    @property
    def span(self):
        """Distance from the first to the last axle, m."""
        return self.axle_positions[-1]

    @property
    def wheelset_masses(self):
        """(n_axles,) tuple: unsprung mass of each wheelset, kg."""
        return _broadcast(self.wheelset_mass, self.n_axles)

    @property
    def contact_stiffnesses(self):
        """(n_axles,) tuple: linearised contact stiffness kH of each wheelset, N/m."""
        return _broadcast(self.contact_stiffness, self.n_axles)

    @property
    def wheel_radii(self):
        """(n_axles,) tuple: wheel rolling radius of each wheelset, m."""
        return _broadcast(self.wheel_radius, self.n_axles)

    @property
    def hertz_constants(self):
        """(n_axles,) tuple: ``C_H`` of each wheelset, N/m^1.5.

        ``hertz_coefficient`` when given, else :meth:`hertz_constant` for every axle.
        """
        if self.hertz_coefficient is None:
            return (self.hertz_constant(),) * self.n_axles
        return _broadcast(self.hertz_coefficient, self.n_axles)

    def hertz_constant(self):
        """``C_H`` (N/m^1.5) of ``F = C_H delta^{3/2}`` with dF/ddelta = kH at the mean load.

        ``kH = 1.5 C_H delta0^{1/2}`` and ``P = C_H delta0^{3/2}`` give ``delta0 = 1.5 P / kH``.
        One value for the vehicle: needs a single ``contact_stiffness`` (or a uniform
        ``hertz_coefficient``); per-axle values are :attr:`hertz_constants`.
        """
        if self.hertz_coefficient is not None:
            ch = set(_broadcast(self.hertz_coefficient, self.n_axles))
            if len(ch) == 1:
                return ch.pop()
            raise ValueError(f"hertz_coefficient = {self.hertz_coefficient!r} differs between "
                             "axles: use hertz_constants")
        kh = set(self.contact_stiffnesses)
        if len(kh) != 1:
            raise ValueError(f"contact_stiffness = {self.contact_stiffness!r} differs between "
                             "axles: give hertz_coefficient (see consist)")
        p = float(np.mean(self.axle_loads))
        d0 = 1.5 * p / kh.pop()
        return p / d0 ** 1.5

    def static_compression(self, loads):
        """Contact compression under static wheel loads, by the inverse of the contact law.

        Used for the initial state of :func:`railvib_ros.track.model.simulate`: each wheel
        starts on its statically compressed contact spring, so the axle loads cause no
        start-up transient.

        Parameters
        ----------
        loads : (n_axles,) array_like, N
            Static contact force of each wheelset (zero without axle loads).

        Returns
        -------
        (n_axles,) m
            ``delta0 = P / kH`` (linear) or ``(P / C_H)^{2/3}`` (Hertz), compression > 0.
        """
        loads = np.asarray(loads, dtype=float)
        if self.contact == "hertz":
            return (loads / np.asarray(self.hertz_constants)) ** (2.0 / 3.0)
        return loads / np.asarray(self.contact_stiffnesses)


def hertz_stiffness_scaled(load, wheel_radius, ref_load=108.3e3, ref_radius=0.46,
                           ref_stiffness=2.42e9):
    """Linearised contact stiffness kH scaled from the paper's wheelset by Hertz theory, N/m.

    For a near-circular Hertz contact ``F = (4/3) E* Re^{1/2} delta^{3/2}`` with the
    effective radius ``Re = (R_wheel R_rail)^{1/2}``, so ``C_H ~ R_wheel^{1/4}`` and the
    stiffness at the static load ``kH = 1.5 C_H^{2/3} P^{1/3} ~ R_wheel^{1/6} P^{1/3}``.
    Reference: Table 3 of the paper (2.42e9 N/m at 108.3 kN), wheel radius 0.46 m.

    Parameters
    ----------
    load : float, N
        Static axle load.
    wheel_radius : float, m
    ref_load, ref_radius, ref_stiffness : float
        The reference wheelset (N, m, N/m).
    """
    return float(ref_stiffness * (load / ref_load) ** (1.0 / 3.0)
                 * (wheel_radius / ref_radius) ** (1.0 / 6.0))


def _broadcast(value, n):
    """Return a scalar-or-tuple field as a tuple of ``n`` floats."""
    if isinstance(value, tuple):
        return value
    return (float(value),) * n
