"""Traffic on a continuous site: which trains pass, when, and how fast.

A train is a set of scenario overrides (:meth:`Train.overrides`): the vehicle preset's
fields or a whole consist (``vehicle.consist``), the speed, the unevenness seed and an
optional wheel flat (``defects.wheel_flat.*`` on the leading wheelset, Hertzian contact).
The pass-by itself is computed by the offline chain (:mod:`railvib_ros.chain.hybrid`) with the
scenario changed by those overrides.

Two sources, both from the scenario (``traffic.*``, parallel arrays because ROS parameters
cannot hold lists of mappings):

* a timetable: ``traffic.times`` (s, site time of the start of each pass-by record),
  ``traffic.vehicles`` (a vehicle preset, a train preset or car presets joined by ``+``),
  ``traffic.speeds`` and ``traffic.wheel_flats`` (flat length per train, m, 0 = none);
* a generator (``traffic.mean_headway`` > 0): Poisson arrivals (exponential headways of that
  mean, but never closer than one pass-by record plus the response tail, so pass-bys do not
  overlap), vehicles drawn from ``traffic.mix`` with ``traffic.mix_probabilities``, speeds
  normal (``speed_mean``, ``speed_std``) clipped to ``speed_range``; seeded by
  ``traffic.seed``.

Each train gets its own unevenness seed (timetable: ``unevenness.seed`` + index; generator:
drawn), so two trains of one kind do not repeat the same roughness excitation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Tuple

import numpy as np

__all__ = ["Train", "trains", "record_seconds", "train_scenario", "site_laps"]

VEHICLE_PRESETS = ("passenger", "freight")
"""Single-vehicle presets of :meth:`railvib_ros.track.vehicle.VehicleParams.from_name`."""


@dataclass(frozen=True)
class Train:
    """One train of the traffic.

    Attributes
    ----------
    time : float, s
        Site time of the first sample of its pass-by record.
    vehicle : str
        Vehicle preset (:meth:`railvib_ros.track.vehicle.VehicleParams.from_name`), or a whole
        train (``vehicle.consist``): one train preset (``emu8``) or car presets joined by
        ``+`` (``locomotive+freight_wagon+freight_wagon``), leading car first.
    speed : float, m/s
    seed : int
        Unevenness seed of this pass-by.
    flat_length : float, m
        Length of a rounded wheel flat on the leading wheelset (0: none); with a flat the
        contact is Hertzian (``vehicle.contact: hertz``, as the defects need).
    """

    time: float
    vehicle: str
    speed: float
    seed: int
    flat_length: float = 0.0

    def overrides(self):
        """Return the scenario overrides (dotted names) that make this train's pass-by."""
        from railvib_ros.track.vehicle import VehicleParams
        common = {"simulation.speed": float(self.speed), "unevenness.seed": int(self.seed)}
        if self.flat_length > 0:
            common.update({"defects.wheel_flat.wheelset": [0],
                           "defects.wheel_flat.length": [float(self.flat_length)],
                           "vehicle.contact": "hertz"})
        if self.vehicle not in VEHICLE_PRESETS:
            return {"vehicle.name": self.vehicle.replace("+", "_"),
                    "vehicle.consist": self.vehicle.split("+"),
                    "vehicle.contact": "linear", **common}
        vp = VehicleParams.from_name(self.vehicle)
        return {
            "vehicle.name": vp.name,
            "vehicle.consist": [],
            "vehicle.axle_positions": [float(x) for x in vp.axle_positions],
            "vehicle.axle_loads": [float(x) for x in vp.axle_loads],
            "vehicle.length": float(vp.length),
            "vehicle.wheelset_mass": float(vp.wheelset_mass),
            "vehicle.contact_stiffness": float(vp.contact_stiffness),
            "vehicle.contact": vp.contact,
            **common,
        }


def site_laps(scenario, track):
    """Laps a train of the site runs on its circle ``track`` (``scenario``: the train's).

    On the configured circle (``track.n_bays``, the train fits) ``simulation.laps``, as
    :meth:`Scenario.simulation_laps`. On a circle enlarged for a long train
    (:meth:`TrackParams.sized_for`) the laps are counted in distance: the fewest that run
    at least ``simulation.laps`` configured circumferences, and at least
    :func:`railvib_ros.track.model.laps_for` (one circumference of straight track passed by
    every axle). So the nearest axle starts (and the last one ends) at least as far from
    the middle of the straight track as on the configured circle, and farther for a long
    train: (laps C - span) / 2 = 105 m for ``emu8`` (2 laps of 197 m), against 67 m for a
    passenger car (4 laps of 36 m); the 4 laps of the configured count would put the far
    end of an ``emu8``'s straight track 494 m away instead of 296 m (docs/design.md).
    """
    from railvib_ros.track.model import laps_for
    v = scenario.values
    bays = v["track.bay_lengths"]
    if bays or track.n_bays <= v["track.n_bays"]:
        return scenario.simulation_laps(track)
    run = v["simulation.laps"] * v["track.n_bays"] * v["track.sleeper_spacing"]
    return max(laps_for(scenario.vehicle_params(), track),
               int(math.ceil(run / track.circumference - 1e-9)))


def train_scenario(scenario, train, support=None):
    """Return the site's ``scenario`` with ``train``'s overrides and its laps (:func:`site_laps`).

    ``support``: overrides common to every train (the site's equivalent support,
    ``ballast.equivalent_*``), which also size the circle (else the scenario's support).
    """
    support = dict(support or {})
    scn = scenario.with_overrides({**support, **train.overrides()})
    keq = support.get("ballast.equivalent_stiffness")
    ceq = support.get("ballast.equivalent_damping")
    track = scn.track_params(keq, ceq)
    laps = site_laps(scn, track)
    return scn if laps == scn.simulation_laps(track) else scn.with_overrides(
        {"simulation.laps": laps})


def record_seconds(scenario, speed, train=None, support=None):
    """Length of one pass-by record at ``speed`` (m/s) plus the response tail, s.

    The track model runs ``simulation.laps`` laps of the circular track; the response
    outlasts the forces by :data:`railvib_ros.chain.hybrid.IMPULSE_SECONDS`. With ``train``
    (a :class:`Train`), the circle and the laps are those its vehicle needs (a long
    consist enlarges the circle: :meth:`railvib_ros.config.Scenario.track_params`, whose
    circle depends on the support: ``support`` = (keq, ceq), default the scenario's; the
    laps: :func:`site_laps`).
    """
    from railvib_ros.chain.hybrid import IMPULSE_SECONDS
    v = scenario.values
    if train is not None:
        keq, ceq = support or scenario.equivalent_support()
        scn = train_scenario(scenario, train, {"ballast.equivalent_stiffness": float(keq),
                                               "ballast.equivalent_damping": float(ceq)})
        track = scn.track_params()
        return scn.simulation_laps(track) * track.circumference / speed + IMPULSE_SECONDS
    bays = v["track.bay_lengths"]
    circumference = sum(bays) if bays else v["track.n_bays"] * v["track.sleeper_spacing"]
    return v["simulation.laps"] * circumference / speed + IMPULSE_SECONDS


def trains(scenario, duration) -> Tuple[Train, ...]:
    """Return the trains of a scenario whose pass-by starts within ``duration`` s.

    Examples
    --------
    >>> from railvib_ros.config import load_scenario
    >>> from railvib_ros.site.traffic import trains
    >>> trains(load_scenario("site_demo"), 100.0)
    (Train(time=40.0, vehicle='passenger', speed=25.0, seed=1, flat_length=0.0),)

    Raises
    ------
    ValueError
        ``duration`` ≤ 0, or timetabled trains that overlap (a train starting before the
        previous pass-by record and its response tail have ended).
    """
    if not duration > 0:
        raise ValueError(f"duration = {duration} s must be > 0")
    v = scenario.values
    out = []
    if v["traffic.mean_headway"] > 0:
        rng = np.random.default_rng([int(v["traffic.seed"]), 0x7AF1C])
        mix, prob = list(v["traffic.mix"]), np.asarray(v["traffic.mix_probabilities"])
        lo, hi = v["traffic.speed_range"]
        t = float(rng.exponential(v["traffic.mean_headway"]))
        while t < duration:
            veh = mix[int(rng.choice(len(mix), p=prob / prob.sum()))]
            speed = float(np.clip(v["traffic.speed_mean"]
                                  + v["traffic.speed_std"] * rng.standard_normal(), lo, hi))
            out.append(Train(t, veh, speed, int(rng.integers(0, 2 ** 31 - 1))))
            gap = max(float(rng.exponential(v["traffic.mean_headway"])),
                      record_seconds(scenario, speed))
            t += gap
    else:
        base = int(v["unevenness.seed"])
        flats = list(v["traffic.wheel_flats"]) or [0.0] * len(v["traffic.times"])
        for i, (t, veh, speed, flat) in enumerate(zip(v["traffic.times"], v["traffic.vehicles"],
                                                      v["traffic.speeds"], flats)):
            if t < duration:
                out.append(Train(float(t), veh, float(speed), (base + i) % (2 ** 31 - 1),
                                 float(flat)))
        support = scenario.equivalent_support() if len(out) > 1 else None
        for a, b in zip(out, out[1:]):
            end = a.time + record_seconds(scenario, a.speed, a, support)
            if b.time < end:
                raise ValueError(
                    f"traffic.times: the train at {b.time} s starts before the pass-by at "
                    f"{a.time} s has ended ({end:.1f} s incl. the response tail); trains "
                    "must not overlap")
    return tuple(out)
