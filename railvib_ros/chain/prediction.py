"""The offline prediction: a scenario in, band levels, velocities, metrics and truth out.

:func:`predict` runs the whole hybrid chain (:class:`railvib_ros.chain.hybrid.Chain`) for
each excitation and returns a :class:`Prediction`; :func:`sleeper_passing_difference` is
the paper's Table 4 quantity. Levels in dB re 1e-9 m/s; velocities m/s, downward positive
in the core; e^{+iωt}.
"""

import dataclasses
import time as _time
from dataclasses import dataclass, field
from typing import Callable, Dict, Mapping, Optional

import numpy as np

from railvib_ros import __version__
from railvib_ros.analysis.octave import BandLevels
from railvib_ros.chain.hybrid import EXCITATIONS, Chain, load
from railvib_ros.util import parallel as _parallel

__all__ = ["Prediction", "predict", "sleeper_passing_difference"]


@dataclass(frozen=True)
class Prediction:
    """Result of :func:`predict`.

    Attributes
    ----------
    scenario : Scenario
    bands : dict excitation → BandLevels
        Vertical: ``bands["total"].levels`` (n_b, n_rec) dB re 1e-9 m/s, ``.nominal``
        (n_b,) Hz, ``.averaging_time`` s, ``.window``.
    velocity : dict excitation → (n_t, n_rec) m/s
        Vertical receiver velocities, downward positive (empty if not requested).
    time : (n_t,) s
    fs : float
        Hz.
    passage_time : float
        s.
    keq, ceq : float
        Equivalent ballast+ground support per sleeper, N/m and N s/m.
    impulse_losses : dict
        Max relative energy cut off the impulse responses: "acausal", "tail".
    timings : dict
        s per stage.
    version : str
    events : dict excitation → tuple of railvib_ros.track.defects.Event
        Ground truth of the defect impacts (time from the start of the record, straight-track
        position, wheelset, kind, peak and minimum contact force); empty tuples without
        defects.
    components : tuple of str
        Receiver components computed (``receivers.components``), in x, y, z order.
    component_bands : dict component → dict excitation → BandLevels
        Per component; ``component_bands["z"]`` is :attr:`bands`.
    component_velocity : dict component → dict excitation → (n_t, n_rec) m/s
        Per component; ``component_velocity["z"]`` is :attr:`velocity`.

    Notes
    -----
    Components in the physics core's signs: x along the track, y left (track frame),
    z vertical *downward* positive (as the forces); the messages flip z to up (REP 103).
    """

    scenario: object
    bands: Dict[str, BandLevels]
    velocity: Dict[str, np.ndarray]
    time: np.ndarray
    fs: float
    passage_time: float
    keq: float
    ceq: float
    impulse_losses: Mapping[str, float] = field(default_factory=dict)
    timings: Mapping[str, float] = field(default_factory=dict)
    version: str = __version__
    events: Mapping[str, tuple] = field(default_factory=dict)
    components: tuple = ("z",)
    component_bands: Optional[Dict[str, Dict[str, BandLevels]]] = None
    component_velocity: Optional[Dict[str, Dict[str, np.ndarray]]] = None

    def __post_init__(self):
        """Fill the per-component dicts with the vertical results when not given."""
        if self.component_bands is None:
            object.__setattr__(self, "component_bands", {"z": self.bands})
        if self.component_velocity is None:
            object.__setattr__(self, "component_velocity", {"z": self.velocity})

    @property
    def velocity3(self):
        """Dict excitation → (n_t, n_rec, n_c) m/s, components in :attr:`components` order.

        Core signs (x along, y left, z down); e.g. ``velocity3["total"][:, j, 2]`` is the
        vertical velocity of receiver j when ``components == ("x", "y", "z")``.
        """
        cv = self.component_velocity
        return {exc: np.stack([cv[c][exc] for c in self.components], axis=-1)
                for exc in cv["z"]}

    def metrics(self, excitation="total", component="z", window=1.0):
        """Return the metrics of one excitation and component (:func:`metrics.vibration_metrics`).

        Averaging time: that of the band levels (passage time or record length).
        """
        from railvib_ros.analysis.metrics import vibration_metrics
        if component not in self.components:
            raise ValueError(f"component = {component!r} was not computed: components are "
                             f"{self.components} (receivers.components)")
        v = self.component_velocity[component].get(excitation)
        if v is None:
            raise ValueError(f"excitation = {excitation!r} has no velocity: computed "
                             f"{sorted(self.component_velocity[component])}")
        t_avg = self.component_bands[component][excitation].averaging_time
        return vibration_metrics(v, self.fs, averaging_time=t_avg, window=window)

    def component_rows(self):
        """Yield ``(component, excitation, receiver, distance_m, band_hz, level_db)`` rows."""
        rec = self.scenario.receivers
        for comp in self.components:
            for exc, bl in self.component_bands[comp].items():
                for j, name in enumerate(rec.names):
                    for b, f in enumerate(bl.nominal):
                        yield comp, exc, name, abs(rec.y[j]), float(f), float(bl.levels[b, j])

    @property
    def digest(self):
        """Return the digest of the configuration that produced this result."""
        return self.scenario.digest

    @property
    def receivers(self):
        """Return the scenario's receivers (names, x, y, z)."""
        return self.scenario.receivers

    def rows(self):
        """Yield ``(excitation, receiver, distance_m, band_hz, level_db)`` rows.

        ``distance_m`` is the receiver's distance from the track centre line, |y|.
        """
        rec = self.scenario.receivers
        for exc, bl in self.bands.items():
            for j, name in enumerate(rec.names):
                for b, f in enumerate(bl.nominal):
                    yield exc, name, abs(rec.y[j]), float(f), float(bl.levels[b, j])


def predict(config=None, overrides=None, *, table=None, excitations=None, velocity=True,
            progress: Optional[Callable[[float, str], None]] = None):
    """Run the hybrid model and return band levels (and velocities) at the receivers.

    Parameters
    ----------
    config : Scenario, str, Path, mapping or None
        A scenario or a ROS parameters file (the same the nodes read); None → the
        built-in ``soft_passenger`` (the paper's reference case).
    overrides : mapping, optional
        Dotted parameter names → values, e.g. ``{"simulation.speed": 40.0}``.
    table : MobilityTable, optional
        Precomputed ground table (must match the scenario's ground); kept for the API,
        the prediction evaluates the ground at the exact distances instead.
    excitations : sequence of str, optional
        Default ``analysis.excitations`` (smooth, unevenness, total).
    velocity : bool
        Also compute the velocity time series (FFT convolution).
    progress : callable(fraction in [0, 1], message), optional

    Returns
    -------
    Prediction

    Examples
    --------
    The paper's soft-ground passenger case (a few seconds: the ground's mobilities are
    computed once, then read from the cache):

    >>> from railvib_ros.chain.prediction import predict
    >>> result = predict("soft_passenger", velocity=False)
    >>> sorted(result.bands)
    ['smooth', 'total', 'unevenness']
    >>> result.bands["total"].levels.shape            # (bands, receivers), dB re 1e-9 m/s
    (25, 4)
    """
    scn = load(config, overrides)
    prog = progress or (lambda frac, msg: None)
    excitations = tuple(excitations or scn.analysis.excitations)
    bad = [e for e in excitations if e not in EXCITATIONS]
    if bad or not excitations:
        raise ValueError(f"excitations = {list(excitations)!r}: each must be one of "
                         f"{EXCITATIONS} (at least one)")
    t_start = _time.perf_counter()
    prog(0.0, "equivalent support")
    chain = Chain(scn, table=table, progress=prog)
    chain._want_velocity = bool(velocity)
    n = len(excitations)
    bands, vel, losses, recs = {}, {}, {}, {}
    # The transfer depends only on the geometry of the first record: it is computed in a
    # thread while the track model (numba, nogil) runs the other excitations. The second
    # excitation's track model runs in a thread from the start (two cores: a long train's
    # three runs are most of a warm prediction).
    # A linear model's total is the sum of the other two (one track run less; a long
    # train's runs are most of its prediction)
    summed = ({"smooth", "unevenness", "total"} <= set(excitations) and chain.superposes())
    runs = [e for e in excitations if not (summed and e == "total")]
    fut = None
    second = (_parallel.Background(chain.force_record, runs[1]) if len(runs) > 1 else None)
    for i, exc in enumerate(runs):
        prog((i + 0.1) / n * 0.7, f"track model: {exc}")
        recs[exc] = second.result() if i == 1 else chain.force_record(exc)
        if fut is None:
            fut = _parallel.Background(chain.transfer, recs[exc])       # and h
    if summed:
        recs["total"] = chain.superposed(recs["smooth"], recs["unevenness"])
    prog(0.75, "ground response")
    fut.result()
    if velocity:
        # one worker: the velocities in the background while the bands are formed here
        job = _parallel.Background(
            lambda: {exc: chain.velocity(recs[exc]) for exc in excitations})
    for exc in excitations:
        bands[exc] = chain.band_levels(recs[exc])
    if velocity:
        vel = job.result()
    if velocity:
        _, lo = chain.impulse_responses(recs[excitations[0]])
        losses = {k: float(np.max(a)) for k, a in lo.items()}
    rec = recs[excitations[-1]] if excitations else None
    timings = dict(chain.timings)
    timings["total"] = _time.perf_counter() - t_start
    comps = chain.components
    # receiver channels j·n_c + c → one dict per component (n_c = 1: unchanged)
    cb = {c: {} for c in comps}
    cv = {c: {} for c in comps}
    for exc, bl in bands.items():
        for c, lv in chain.split_channels(bl.levels, axis=1).items():
            cb[c][exc] = bl if len(comps) == 1 else dataclasses.replace(bl, levels=lv)
    for exc, v in vel.items():
        for c, vc in chain.split_channels(v, axis=1).items():
            cv[c][exc] = v if len(comps) == 1 else np.ascontiguousarray(vc)
    prog(1.0, "done")
    return Prediction(scenario=scn, bands=cb["z"], velocity=cv["z"],
                      time=rec.time if rec is not None else np.zeros(0),
                      fs=float(scn.sample_rate),
                      passage_time=rec.passage_time if rec is not None else float("nan"),
                      keq=float(chain.keq), ceq=float(chain.ceq), impulse_losses=losses,
                      timings=timings, events={e: recs[e].events for e in excitations},
                      components=comps, component_bands=cb,
                      component_velocity=cv)


def sleeper_passing_difference(pred, smooth="smooth", rough="total"):
    """Return the level difference rough − smooth (n_rec,) dB in the sleeper-passing band.

    The band is the one-third octave containing speed / sleeper spacing (Table 4 of the
    paper: "level difference between response including roughness and without
    roughness at the sleeper-passing frequency").
    """
    scn = pred.scenario
    f_sp = scn.speed / scn.track["sleeper_spacing"]
    return pred.bands[rough].level_at(f_sp) - pred.bands[smooth].level_at(f_sp)
