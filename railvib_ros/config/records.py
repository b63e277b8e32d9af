"""The validated scenario records: :class:`Scenario` and its parts (frozen dataclasses).

A :class:`Scenario` is built only by :func:`railvib_ros.config.load_scenario` (or
:func:`~railvib_ros.config.scenario_from_parameters`) from values already checked; its
``values`` (dotted name → value, read-only) are the single source of the other fields and
of the digests. The builders of the physics objects import their modules lazily, so the
configuration stays light.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from typing import Any, Mapping, Optional, Tuple

from railvib_ros.config.checks import _defects_from_values
from railvib_ros.config.schema import _NOT_PHYSICS, TRAIN_PRESETS


@dataclasses.dataclass(frozen=True)
class GroundSpec:
    """Layered ground of the scenario (finite layers top-down, then the half-space)."""

    thickness: Tuple[float, ...]
    cp: Tuple[float, ...]
    cs: Tuple[float, ...]
    density: Tuple[float, ...]
    loss_factor: Tuple[float, ...]
    load_diameter: float
    table_max_distance: float
    table_step: float
    table_frequency_step: float
    table_max_frequency: float

    @property
    def table_distances(self):
        """Distances of the mobility table, 0 ... table_max_distance, m."""
        import numpy as np
        n = int(round(self.table_max_distance / self.table_step))
        return np.arange(n + 1) * self.table_step


@dataclasses.dataclass(frozen=True)
class BallastSpec:
    """Ballast and its coupling to the ground (section 4.1)."""

    stiffness: float
    damping: float
    load_offsets: Tuple[float, ...]
    support_band: Tuple[float, float]
    equivalent_stiffness: float
    equivalent_damping: float


@dataclasses.dataclass(frozen=True)
class Receivers:
    """Virtual geophones on the ground surface (track frame, m)."""

    names: Tuple[str, ...]
    x: Tuple[float, ...]
    y: Tuple[float, ...]
    z: Tuple[float, ...]
    components: Tuple[str, ...] = ("z",)

    def __len__(self):
        return len(self.names)

    @property
    def xy(self):
        """(n_receivers, 2) positions x, y, m."""
        import numpy as np
        return np.column_stack([self.x, self.y]).astype(float)


@dataclasses.dataclass(frozen=True)
class AnalysisSpec:
    """Spectral analysis settings."""

    excitations: Tuple[str, ...]
    smooth_window: str
    rough_window: str
    tukey_flat_fraction: float
    band_min: float
    band_max: float
    averaging: str
    reference_velocity: float
    running_interval: float

    def window_for(self, excitation):
        """Return ``(window name, flat fraction)`` used for an excitation.

        The paper's choice (section 7.2): Hann for the smooth track, Tukey with a 60 %
        flat part for unevenness and total.
        """
        name = self.smooth_window if excitation == "smooth" else self.rough_window
        return name, (self.tukey_flat_fraction if name == "tukey" else 0.0)


@dataclasses.dataclass(frozen=True)
class StreamSpec:
    """Streaming settings of the node graph."""

    excitation: str
    block_length: int
    real_time_factor: float
    passes: int
    pass_interval: float
    publish_clock: bool
    drop_block: int
    start_time: str = ""

    @property
    def start_epoch(self):
        """``start_time`` in s since the epoch (UTC), or None for the wall clock."""
        if not self.start_time:
            return None
        import datetime
        return datetime.datetime.fromisoformat(self.start_time[:-1]).replace(
            tzinfo=datetime.timezone.utc).timestamp()


@dataclasses.dataclass(frozen=True)
class AssessmentSpec:
    """Assessment and alarm settings (``assessment.*``; :mod:`railvib_ros.analysis.assessment`)."""

    kb_range: str
    area_category: int
    period: str
    source: str
    trains_per_period: int
    building_class: int
    fta_category: int
    fta_events: str
    alarm_kb_fmax: float
    alarm_kb_fti_night: float
    alarm_ppv_fraction: float
    utc_offset: float = 0.0


@dataclasses.dataclass(frozen=True)
class Scenario:
    """A validated scenario. Build it with :func:`load_scenario`.

    ``values`` holds every parameter (dotted name → value) and is the single source of
    the other fields, of :attr:`digest` and of :meth:`to_yaml`.
    """

    values: Mapping[str, Any]
    name: str
    ground: GroundSpec
    ballast: BallastSpec
    track: Mapping[str, Any]
    vehicle: Mapping[str, Any]
    speed: float
    laps: int
    sample_rate: float
    unevenness_seed: int
    unevenness_table: Optional[Tuple[Tuple[float, ...], Tuple[float, ...]]]
    receivers: Receivers
    analysis: AnalysisSpec
    stream: StreamSpec
    unevenness_spectrum: str = "paper"

    @property
    def digest(self):
        """16-hex-digit SHA-256 digest of every parameter value (canonical JSON)."""
        return _digest(self.values)

    @property
    def physics_digest(self):
        """Return the digest of what determines the results (16 hex digits).

        :attr:`digest` of the parameters but ``stream.*`` (pacing, block size, fault
        injection), ``monitor.*`` (the device records' settings),
        ``analysis.running_interval`` (interim results only) and the labels ``scenario.name``
        and ``vehicle.name``.

        Equal for ``railvib_predict`` and a graph run at any real-time factor of the same
        physics; every result (offline and live) carries it.
        """
        return _digest({k: v for k, v in self.values.items() if k not in _NOT_PHYSICS
                        and not k.startswith(("stream.", "monitor."))})

    def to_yaml(self, node="/**"):
        """Return the full configuration as a ROS 2 parameters YAML text."""
        from railvib_ros.config import to_yaml  # the loader imports this module
        return to_yaml(self.values, node=node)

    def with_overrides(self, overrides):
        """Return a new, validated scenario with some parameters changed."""
        # the loader imports this module: import it at call time
        from railvib_ros.config import _check_override_keys, scenario_from_parameters
        merged = dict(self.values)
        merged.update(_check_override_keys(overrides))
        return scenario_from_parameters(merged)

    @property
    def is_site(self):
        """True for a continuous site: traffic from a timetable or a generator (``traffic.*``).

        The graph then runs as an installation (a continuous ground-velocity stream, one
        recorder per station); otherwise it streams the paper's pass-bys.
        """
        v = self.values
        return bool(v["traffic.times"]) or v["traffic.mean_headway"] > 0

    @property
    def analyser_input(self):
        """Return "ideal" or "sensors": ``analyser.input``, ``auto`` resolved.

        ``auto`` is ``sensors`` for a site scenario (a ``traffic.*`` timetable or generator:
        its trains come from the site's recorders), ``ideal`` otherwise.
        """
        mode = self.values.get("analyser.input", "auto")
        if mode != "auto":
            return mode
        return "sensors" if self.is_site else "ideal"

    @property
    def assessment(self):
        """The :class:`AssessmentSpec` of the ``assessment.*`` parameters."""
        return AssessmentSpec(**{f.name: self.values["assessment." + f.name]
                                 for f in dataclasses.fields(AssessmentSpec)})

    # ---- builders of the physics objects (imported lazily: config stays light)
    def layered_ground(self):
        """Return the :class:`railvib_ros.ground.layered.LayeredGround` of the scenario."""
        from railvib_ros.ground.layered import Layer, LayeredGround, Quadrature
        g = self.ground
        n = len(g.thickness)
        layers = [Layer(thickness=(g.thickness[i] if i < n else math.inf), cp=g.cp[i],
                        cs=g.cs[i], rho=g.density[i], loss_factor=g.loss_factor[i])
                  for i in range(n + 1)]
        # the wavenumber grid must resolve the farthest load point: 1.25 x the table range,
        # which is the default 125 m for the default 100 m (a long train's track needs more)
        rmax = max(Quadrature.max_radius, 1.25 * g.table_max_distance)
        if rmax == Quadrature.max_radius:
            return LayeredGround(layers)
        return LayeredGround(layers, quadrature=Quadrature(max_radius=rmax))

    def equivalent_support(self, ground=None):
        """Return ``(keq, ceq)`` per sleeper: given values, or from the ground model."""
        b = self.ballast
        if b.equivalent_stiffness > 0 and b.equivalent_damping > 0:
            return b.equivalent_stiffness, b.equivalent_damping
        from railvib_ros.ground.layered import cached_equivalent_support
        # keyed by the ground, kb, cb, band and load diameter: once per distinct ground
        keq, ceq = cached_equivalent_support(
            kb=b.stiffness, cb=b.damping, ground=ground or self.layered_ground(),
            band=tuple(b.support_band), load_diameter=self.ground.load_diameter)
        return (b.equivalent_stiffness or keq), (b.equivalent_damping or ceq)

    def track_params(self, keq=None, ceq=None):
        """Return the :class:`railvib_ros.track.model.TrackParams` (keq, ceq computed if None)."""
        from railvib_ros.track.model import TrackParams
        if keq is None or ceq is None:
            k, c = self.equivalent_support()
            keq = k if keq is None else keq
            ceq = c if ceq is None else ceq
        kw = dict(self.track)
        kw["bay_lengths"] = tuple(kw["bay_lengths"]) or None
        track = TrackParams(ballast_stiffness=float(keq), ballast_damping=float(ceq), **kw)
        if kw["bay_lengths"] is None:
            # the circle must hold the train: n_bays from sized_for unless the user set more
            # (the paper's 60 bays hold its 9.6 m vehicle: 37 needed, unchanged)
            need = track.sized_for(self.vehicle_params())
            if need > track.n_bays:
                track = dataclasses.replace(track, n_bays=need)
        return track

    def simulation_laps(self, track):
        """Laps to run: ``simulation.laps``, or more if the train needs them.

        At least :func:`railvib_ros.track.model.laps_for` (one circumference of straight track
        passed by every axle); the paper's 4 laps exceed the 2 its vehicle needs.
        """
        from railvib_ros.track.model import laps_for
        return max(int(self.laps), laps_for(self.vehicle_params(), track))

    def vehicle_params(self):
        """Return the :class:`railvib_ros.track.vehicle.VehicleParams` of the scenario.

        With ``vehicle.consist`` the train of :meth:`VehicleParams.consist` (named
        ``vehicle.name``, contact law ``vehicle.contact``), else the explicit axles.
        """
        from railvib_ros.track.vehicle import VehicleParams
        v = self.vehicle
        if v["consist"]:
            cars = list(v["consist"])
            return VehicleParams.consist(cars[0] if cars[0] in TRAIN_PRESETS else cars,
                                         name=v["name"], contact=v["contact"])
        return VehicleParams(name=v["name"], axle_positions=tuple(v["axle_positions"]),
                             axle_loads=tuple(v["axle_loads"]),
                             wheelset_mass=v["wheelset_mass"],
                             contact_stiffness=v["contact_stiffness"], contact=v["contact"],
                             length=v["length"])

    def unevenness(self, seed=None):
        """Return the :class:`railvib_ros.track.unevenness.Unevenness` (seed overridable).

        ``unevenness.spectrum``: paper (default), iso3095 or user (the table).
        """
        from railvib_ros.track.unevenness import Unevenness
        s = self.unevenness_seed if seed is None else int(seed)
        if self.unevenness_table is None:
            return Unevenness.named(self.unevenness_spectrum, seed=s)
        wl, lv = self.unevenness_table
        return Unevenness(list(wl), list(lv), seed=s)

    def defects(self):
        """Return the local defects (tuple of :mod:`railvib_ros.track.defects` objects)."""
        return _defects_from_values(self.values)

    @property
    def warnings(self):
        """Return the warnings about the scenario (texts), e.g. a trans-Rayleigh speed.

        The train is faster than the ground's Rayleigh wave speed when it outruns the
        slowest layer's (:func:`railvib_ros.ground.rayleigh.rayleigh_speed`): the equivalent
        support and the model's assumptions do not hold there.
        """
        from railvib_ros.ground.rayleigh import rayleigh_speed
        g = self.ground
        c_r = min(rayleigh_speed(cp, cs) for cp, cs in zip(g.cp, g.cs))
        out = []
        if self.speed > c_r:
            out.append("simulation.speed = %g m/s exceeds the ground's Rayleigh wave speed "
                       "%.1f m/s (slowest layer): a trans-Rayleigh train, for which the "
                       "equivalent support and the model's assumptions do not hold"
                       % (self.speed, c_r))
        return tuple(out)

    @property
    def record_samples(self):
        """Samples of one pass-by's force record: laps × circumference / speed × fs."""
        t = self.track
        circumference = (sum(t["bay_lengths"]) if t["bay_lengths"]
                         else t["n_bays"] * t["sleeper_spacing"])
        return int(math.ceil(self.laps * circumference / self.speed * self.sample_rate))

    @property
    def passage_time(self):
        """Vehicle (train) length / speed, s: the averaging time of the band levels (§7)."""
        if self.vehicle["consist"]:
            return self.vehicle_params().length / self.speed
        return self.vehicle["length"] / self.speed


class _FrozenDict(dict):
    """A dict that refuses mutation (scenarios are immutable records)."""

    def _ro(self, *a, **k):
        raise TypeError("scenario values are read-only; use Scenario.with_overrides()")

    __setitem__ = __delitem__ = update = pop = popitem = clear = setdefault = _ro

    def __hash__(self):
        return hash(_digest(self))


def _digest(values):
    canon = json.dumps({k: values[k] for k in sorted(values)}, sort_keys=True,
                       separators=(",", ":"))
    return hashlib.sha256(canon.encode()).hexdigest()[:16]
