"""Campaigns: many labelled pass-bys of one base scenario (spec, items, one item, outputs).

A campaign spec (YAML) names a base scenario and the parameters to vary::

    base: soft_passenger            # a config name or path, as railvib_predict takes
    grid:                           # full factorial over dotted parameter names
      simulation.speed: [20.0, 25.0, 30.0]
      unevenness.seed: {range: [1, 3]}          # 1, 2 (start, stop[, step]; stop excluded)
    random:                         # and/or n seeded draws
      n: 100
      seed: 7
      simulation.speed: {uniform: [15.0, 45.0]}

Grid axes are lists, ``{range: [start, stop, step]}`` (stop excluded, as Python's) or
``{linspace: [first, last, n]}``. Random axes are distributions: ``uniform: [low, high]``,
``loguniform: [low, high]`` (0 < low), ``normal: [mean, sd]``, ``integers: [low, high]``
(both included) or ``choice: [a, b, ...]``. With both sections the items are the product:
every random draw at every grid point; draws come from ``numpy.random.default_rng(seed)``,
axis by axis in spec order, so the items do not depend on how many workers run them.

Every item is resolved to a full, validated scenario before any work (a bad axis fails the
whole spec with the parameter, its value and the valid range) and is keyed by its
scenario digest; items with equal digests are run once. :func:`run_item` is the pure
per-item function (parameter values in, arrays out) that the Dask workers call;
:func:`write_item` / :func:`read_item` store its result as one NPZ per item (the sensor
records, or a miniSEED file of them when ObsPy is importable, plus everything the tables
need), and :func:`write_tables` builds
``items.parquet``, ``bands.parquet`` and ``events.parquet`` from those files. Dask is only
imported by :mod:`railvib_ros.campaign.runner`.
"""

import dataclasses
import hashlib
import itertools
import json
import math
import time
from pathlib import Path

import numpy as np

from railvib_ros import __version__
from railvib_ros.io import npzfile

__all__ = ["CampaignSpec", "Item", "SpecError", "load_spec", "expand", "geometry_key",
           "warm_geometry", "run_item", "write_item", "read_item", "item_path", "records_path",
           "write_tables", "write_campaign_yaml", "EVENT_COLUMNS", "ASSESSMENT_FIELDS"]

_DISTRIBUTIONS = ("uniform", "loguniform", "normal", "integers", "choice")
_GRID_FORMS = ("range", "linspace")
EVENT_COLUMNS = ("digest", "excitation", "kind", "defect", "wheelset", "time", "position",
                 "peak_force", "peak_time", "min_force", "static_load", "contact_lost")
"""Columns of events.parquet (the ground truth of defects, :class:`defects.Event`; forces N,
times s, positions m along the straight track; ``contact_lost``: the force fell to 0)."""
ASSESSMENT_FIELDS = ("kb_fmax", "kb_fti_max", "kb_ftm", "kb_ftr", "ppv", "dominant_frequency",
                     "dominant_frequency_fft", "din4150_3_line", "din4150_3_ok", "vdb",
                     "vdv_b", "a_w_rms", "fta_ok", "level")
"""Per-receiver assessment metrics of an item (:func:`railvib_ros.analysis.assessment.evaluate`).

items.parquet has a column ``assessment.<field>.<receiver>`` for each: KB_Fmax, the
largest KB_FTi, KB_FTm, KB_FTr (NaN if not rated) dimensionless (velocity in units of
1 mm/s, DIN 4150-2); PPV m/s; dominant frequency (zero crossing, FFT) Hz; DIN 4150-3
line m/s and whether the PPV is below it; VdB re 1 µin/s and whether it meets the FTA
criterion; Wb VDV m s^-1.75 and a_w rms m/s² (BS 6472-1); the alarm level OK | WARN |
ERROR (the analyser's /diagnostics levels).
"""
_LEVEL_NAMES = ("OK", "WARN", "ERROR")
_GEOMETRY = ("track.n_bays", "track.sleeper_spacing", "track.bay_lengths",
             "ballast.load_offsets", "simulation.laps", "simulation.sample_rate")
_EVENT_TYPES = {"digest": str, "excitation": str, "kind": str, "defect": int,
                "wheelset": int, "contact_lost": bool}


class SpecError(ValueError):
    """A campaign spec is malformed: names the key, its value and what is valid."""


@dataclasses.dataclass(frozen=True)
class CampaignSpec:
    """A parsed, validated campaign spec.

    Attributes
    ----------
    base : str
        Config name or path of the base scenario (as ``railvib_predict`` takes it).
    grid : tuple of (name, tuple of values)
        Grid axes in spec order, values expanded.
    random_n, random_seed : int
        Number of random draws (0: no random section) and the generator seed.
    random : tuple of (name, distribution, tuple of arguments)
        Random axes in spec order.
    """

    base: str
    grid: tuple
    random_n: int
    random_seed: int
    random: tuple

    @property
    def axes(self):
        """Names of the varied parameters, grid axes first."""
        return tuple(n for n, _ in self.grid) + tuple(n for n, _, _ in self.random)

    def as_dict(self):
        """Return the resolved spec (grid values expanded) as plain YAML-able data."""
        out = {"base": self.base}
        if self.grid:
            out["grid"] = {n: list(v) for n, v in self.grid}
        if self.random_n:
            r = {"n": self.random_n, "seed": self.random_seed}
            r.update({n: {d: list(a)} for n, d, a in self.random})
            out["random"] = r
        return out

    @property
    def digest(self):
        """16-hex-digit digest of the resolved spec."""
        text = json.dumps(self.as_dict(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclasses.dataclass(frozen=True)
class Item:
    """One pass-by of a campaign.

    Attributes
    ----------
    index : int
        Position in the campaign (grid order, then draw order).
    labels : tuple of (name, value)
        The varied parameters and their values.
    values : dict
        Every parameter of the scenario (dotted name → value): what a worker needs.
    digest : str
        The scenario digest (:attr:`railvib_ros.config.Scenario.digest`).
    geometry : str
        :func:`geometry_key` of the scenario.
    """

    index: int
    labels: tuple
    values: dict = dataclasses.field(repr=False, compare=False)
    digest: str
    geometry: str


def _param(name, where):
    from railvib_ros.config import PARAMETERS, _near
    for p in PARAMETERS:
        if p.name == name:
            return p
    raise SpecError(f"{where}: unknown parameter {name!r}; valid parameters: "
                    f"{', '.join(_near(name))}")


def _number(x, where):
    if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
        raise SpecError(f"{where} = {x!r}: must be a finite number")
    return x


def _typed(p, x):
    """Return a drawn or generated number in the type of ``p`` (ROS typing is strict)."""
    if p.type == "int":
        return int(round(x))
    if p.type == "double":
        return float(x)
    return x


#: the most items a campaign spec may give (grid points times random draws), and the
#: longest axis: checked before anything is expanded (each item is a validated scenario,
#: ~20 kB, and one pass-by of work; 10^5 of them is a week on a cluster of 100 cores)
MAX_ITEMS = 100_000


def _check_count(n, where):
    if n > MAX_ITEMS:
        raise SpecError(f"{where}: gives {n:.6g} values, more than the limit of {MAX_ITEMS} "
                        "items of a campaign (split it into several campaigns)")
    return n


def _grid_axis(name, spec):
    where = f"grid.{name}"
    p = _param(name, "grid")
    if isinstance(spec, list):
        values = list(spec)
    elif isinstance(spec, dict) and len(spec) == 1 and next(iter(spec)) in _GRID_FORMS:
        form, args = next(iter(spec.items()))
        if not isinstance(args, list):
            raise SpecError(f"{where}.{form} = {args!r}: must be a list")
        args = [_number(a, f"{where}.{form}[{i}]") for i, a in enumerate(args)]
        if form == "range":
            if len(args) not in (2, 3):
                raise SpecError(f"{where}.range = {args!r}: expected [start, stop] or "
                                "[start, stop, step]")
            start, stop = args[:2]
            step = args[2] if len(args) == 3 else 1
            if step == 0:
                raise SpecError(f"{where}.range = {args!r}: step must not be 0")
            n = _check_count(max(0, math.ceil((stop - start) / step - 1e-9)),
                             f"{where}.range = {args!r}")
            values = [start + i * step for i in range(n)]
        else:
            if len(args) != 3 or int(args[2]) != args[2] or args[2] < 1:
                raise SpecError(f"{where}.linspace = {args!r}: expected [first, last, n] "
                                "with an integer n >= 1")
            _check_count(args[2], f"{where}.linspace = {args!r}")
            values = list(np.linspace(args[0], args[1], int(args[2])))
        values = [_typed(p, v) for v in values]
    else:
        raise SpecError(f"{where} = {spec!r}: expected a list of values, "
                        "{range: [start, stop, step]} or {linspace: [first, last, n]}")
    if not values:
        raise SpecError(f"{where} = {spec!r}: the axis is empty (it must give at least "
                        "one value)")
    return name, tuple(values)


def _check_dist(name, dist, args):
    where = f"random.{name}.{dist}"
    if dist == "choice":
        if not isinstance(args, list) or not args:
            raise SpecError(f"{where} = {args!r}: must be a non-empty list of values")
        return tuple(args)
    if not isinstance(args, list) or len(args) != 2:
        raise SpecError(f"{where} = {args!r}: expected two numbers")
    a, b = (_number(x, f"{where}[{i}]") for i, x in enumerate(args))
    if dist == "normal":
        if not b > 0:
            raise SpecError(f"{where} = {args!r}: the standard deviation must be > 0")
    elif dist == "integers":
        if int(a) != a or int(b) != b or a > b:
            raise SpecError(f"{where} = {args!r}: expected integers low <= high")
        a, b = int(a), int(b)
    else:
        if not a < b:
            raise SpecError(f"{where} = {args!r}: expected low < high")
        if dist == "loguniform" and not a > 0:
            raise SpecError(f"{where} = {args!r}: low must be > 0")
    return a, b


def _random_section(sec):
    if not isinstance(sec, dict):
        raise SpecError(f"random = {sec!r}: must be a mapping with n, seed and axes")
    n = sec.get("n")
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise SpecError(f"random.n = {n!r}: must be an integer >= 1")
    _check_count(n, f"random.n = {n!r}")
    seed = sec.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise SpecError(f"random.seed = {seed!r}: must be an integer >= 0")
    axes = []
    for name, spec in sec.items():
        if name in ("n", "seed"):
            continue
        _param(name, "random")
        if not (isinstance(spec, dict) and len(spec) == 1):
            raise SpecError(f"random.{name} = {spec!r}: expected one distribution, e.g. "
                            "{uniform: [15.0, 45.0]}; valid: " + ", ".join(_DISTRIBUTIONS))
        dist, args = next(iter(spec.items()))
        if dist not in _DISTRIBUTIONS:
            raise SpecError(f"random.{name}: unknown distribution {dist!r}; valid: "
                            + ", ".join(_DISTRIBUTIONS))
        axes.append((name, dist, _check_dist(name, dist, args)))
    if not axes:
        raise SpecError("random: names no parameter to draw")
    return n, seed, tuple(axes)


def load_spec(source):
    """Parse and validate a campaign spec (path or mapping); return a :class:`CampaignSpec`.

    Raises
    ------
    SpecError
        Naming the key, its value and what is valid (unknown parameter, empty axis,
        invalid distribution parameters, unknown key).
    """
    if not isinstance(source, dict):
        import yaml
        from railvib_ros.config import _yaml
        path = Path(source)
        try:
            # numbers as YAML 1.2 (1.0e8 is a float), as ROS reads parameter files
            doc = _yaml.load(path.read_text(encoding="utf-8"))
        except OSError as exc:
            raise SpecError(f"campaign spec {path}: {exc.strerror}") from None
        except UnicodeDecodeError as exc:
            raise SpecError(f"campaign spec {path} is not UTF-8 text (a binary file?): "
                            f"byte {exc.start}") from None
        except yaml.YAMLError as exc:
            what = " ".join(str(exc).split())
            raise SpecError(f"campaign spec {path} is not valid YAML: {what}") from None
        from railvib_ros.config import ConfigError, check_yaml_size
        try:
            source = check_yaml_size(doc, f"campaign spec {path}")
        except ConfigError as exc:
            raise SpecError(str(exc)) from None
    if not isinstance(source, dict):
        raise SpecError(f"campaign spec: top level must be a mapping, got {source!r}")
    unknown = sorted(set(source) - {"base", "grid", "random"})
    if unknown:
        raise SpecError(f"campaign spec: unknown key {unknown[0]!r}; valid: base, grid, random")
    base = source.get("base", "soft_passenger")
    if not isinstance(base, str) or not base:
        raise SpecError(f"base = {base!r}: must be a config name or path")
    grid = source.get("grid") or {}
    if not isinstance(grid, dict):
        raise SpecError(f"grid = {grid!r}: must be a mapping of parameter names to values")
    axes = tuple(_grid_axis(n, s) for n, s in grid.items())
    n, seed, rand = 0, 0, ()
    if source.get("random") is not None:
        n, seed, rand = _random_section(source["random"])
    names = [a[0] for a in axes] + [a[0] for a in rand]
    dup = sorted({x for x in names if names.count(x) > 1})
    if dup:
        raise SpecError(f"parameter {dup[0]!r} is both a grid and a random axis")
    if not names:
        raise SpecError("campaign spec: neither grid nor random names a parameter to vary")
    total = math.prod(len(v) for _, v in axes) * max(1, n)
    _check_count(total, "campaign spec: grid points x random draws "
                 f"({' x '.join([str(len(v)) for _, v in axes] + ([str(n)] if n else []))})")
    return CampaignSpec(base=base, grid=axes, random_n=n, random_seed=seed, random=rand)


def _draws(spec):
    """Return the random draws, (n,) per axis in spec order, typed like their parameters."""
    rng = np.random.default_rng(spec.random_seed)
    n = spec.random_n
    out = []
    for name, dist, args in spec.random:
        p = _param(name, "random")
        if dist == "uniform":
            x = rng.uniform(args[0], args[1], n)
        elif dist == "loguniform":
            x = np.exp(rng.uniform(math.log(args[0]), math.log(args[1]), n))
        elif dist == "normal":
            x = rng.normal(args[0], args[1], n)
        elif dist == "integers":
            x = rng.integers(args[0], args[1], n, endpoint=True)
        else:
            x = [args[i] for i in rng.integers(0, len(args), n)]
        out.append([x[i] if dist == "choice" else _typed(p, x[i].item()) for i in range(n)])
    return out


def geometry_key(scenario):
    """Digest of what the ground response of a scenario depends on.

    The exact-distance sleeper mobilities (:meth:`railvib_ros.chain.hybrid.Chain._grid_mobility`,
    the expensive shared state) depend on the ground, the sleepers of the unwrapped track
    (``track.n_bays``, ``track.sleeper_spacing``, ``track.bay_lengths``,
    ``simulation.laps``), the load points, the receivers and the sample rate; not on the
    vehicle, its speed, the track's stiffnesses or the unevenness.
    """
    v = scenario.values
    keep = {k: v[k] for k in sorted(v) if k.split(".")[0] in ("ground", "receivers")
            or k in _GEOMETRY}
    text = json.dumps(keep, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def expand(spec):
    """Resolve every item of a spec to a validated scenario; return ``(items, n_duplicates)``.

    Examples
    --------
    >>> from railvib_ros.campaign.items import expand, load_spec
    >>> spec = load_spec({"base": "soft_passenger",
    ...                   "grid": {"simulation.speed": [20.0, 30.0]}})
    >>> items, n_duplicates = expand(spec)
    >>> [it.labels for it in items], n_duplicates
    ([(('simulation.speed', 20.0),), (('simulation.speed', 30.0),)], 0)

    Raises :class:`railvib_ros.config.ConfigError` (naming the item's labels) if an item's
    parameter values are invalid: before any work.
    """
    from railvib_ros.config import ConfigError, load_scenario
    base = load_scenario(spec.base)
    grid_names = [n for n, _ in spec.grid]
    points = list(itertools.product(*[v for _, v in spec.grid])) if spec.grid else [()]
    draws = _draws(spec) if spec.random_n else []
    rand_names = [n for n, _, _ in spec.random]
    combos = []
    for pt in points:
        if draws:
            for i in range(spec.random_n):
                combos.append(tuple(zip(grid_names, pt))
                              + tuple((n, d[i]) for n, d in zip(rand_names, draws)))
        else:
            combos.append(tuple(zip(grid_names, pt)))
    items, seen = [], set()
    for labels in combos:
        try:
            scn = base.with_overrides(dict(labels))
        except ConfigError as exc:
            lab = ", ".join(f"{n}={v!r}" for n, v in labels)
            raise ConfigError(f"item ({lab}): {exc}") from None
        if scn.digest in seen:
            continue
        seen.add(scn.digest)
        items.append(Item(index=len(items), labels=labels, values=dict(scn.values),
                          digest=scn.digest, geometry=geometry_key(scn)))
    return items, len(combos) - len(items)


def _scenario(values):
    from railvib_ros.config import scenario_from_parameters
    return scenario_from_parameters(values)


def warm_geometry(values):
    """Compute (or read) the cached ground response of a scenario's geometry; return s.

    Runs the track model of the first excitation (for the sleeper positions) and
    :meth:`railvib_ros.chain.hybrid.Chain.impulse_responses`, which stores the exact-distance
    sleeper mobilities in the on-disk cache (:mod:`railvib_ros.io.cache`), so that every item of
    that geometry reads them instead of computing them.
    """
    from railvib_ros.chain.hybrid import Chain
    t0 = time.perf_counter()
    scn = _scenario(values)
    chain = Chain(scn)
    rec = chain.force_record(scn.analysis.excitations[0])
    chain.impulse_responses(rec)
    return time.perf_counter() - t0


def _events_rows(events, digest):
    """Rows (dicts of :data:`EVENT_COLUMNS`) of ``Prediction.events`` (list or by excitation)."""
    if not events:
        return []
    groups = events.items() if isinstance(events, dict) else [("", events)]
    rows = []
    for exc, evs in groups:
        for e in evs:
            d = dataclasses.asdict(e) if dataclasses.is_dataclass(e) else dict(e)
            row = {c: d.get(c, math.nan) for c in EVENT_COLUMNS}
            row["digest"], row["excitation"] = digest, str(d.get("excitation", exc))
            row["contact_lost"] = bool(row["min_force"] <= 0.0)     # NaN (no forces): False
            rows.append(row)
    return rows


def _overall_db(levels):
    """Energy sum of band levels (n_b, n_rec) dB → (n_rec,) dB (same reference)."""
    return 10.0 * np.log10(np.sum(10.0 ** (np.asarray(levels) / 10.0), axis=0))


def _assessment(v, fs, spec):
    """:data:`ASSESSMENT_FIELDS` → (n_rec,) arrays of ``assessment.evaluate(v, fs, spec)``.

    Empty if the record cannot be assessed (too short, or ``fs`` below a weighting's
    band): the metrics are then absent, not invented.
    """
    from railvib_ros.analysis import NotRatable, assessment
    try:
        ev = assessment.evaluate(v, fs, spec)
    except NotRatable:
        return {}
    r = ev.assessment
    cols = {"kb_fmax": r.kb_fmax, "kb_fti_max": np.max(r.kb_fti, axis=0),
            "kb_ftm": r.kb_ftm, "kb_ftr": ev.kb_ftr, "ppv": r.ppv,
            "dominant_frequency": r.dominant_frequency,
            "dominant_frequency_fft": r.dominant_frequency_fft,
            "din4150_3_line": r.din4150_3_line, "din4150_3_ok": r.din4150_3_ok,
            "vdb": r.vdb, "vdv_b": r.vdv_b, "a_w_rms": r.a_w_rms, "fta_ok": ev.fta_ok,
            "level": ev.level}
    return {k: np.asarray(cols[k]) for k in ASSESSMENT_FIELDS}


def run_item(values, velocity=True):
    """Predict one item: the pure per-item function of a campaign.

    The item runs in the calling thread (:func:`railvib_ros.util.parallel.serial`: the
    prediction's own two-thread overlap is off), so a worker of one thread uses one core
    and W workers use W; the results are the same to the bit as with the threads.

    Parameters
    ----------
    values : dict
        Every scenario parameter (dotted name → value), as :attr:`Item.values`.
    velocity : bool
        Also return the velocity records (the sensor records).

    Returns
    -------
    dict
        ``digest``, ``version``, ``seconds`` (wall time of the prediction),
        ``cpu_seconds`` (CPU time of this process meanwhile, all threads), ``fs`` Hz,
        ``passage_time`` s, ``receiver_names`` (n_rec,), ``receiver_xy`` (n_rec, 2) m,
        ``bands`` (dict of the bands.csv columns, one array each), ``excitation`` (the
        one of ``overall_db`` and metrics: ``stream.excitation`` if computed, else the
        last), ``overall_db`` (n_rec,) dB re 1e-9 m/s (energy sum of its bands),
        ``metrics`` (dict of :data:`railvib_ros.analysis.metrics.Metrics` fields, (n_rec,) each,
        from its velocity record), ``assessment`` (dict of :data:`ASSESSMENT_FIELDS`,
        (n_rec,) each, of :func:`railvib_ros.analysis.assessment.evaluate` of that record with the
        scenario's ``assessment.*`` settings; empty without velocity or if it cannot be
        assessed), ``events`` (list of :data:`EVENT_COLUMNS` rows) and
        ``velocity`` (dict excitation → (n_t, n_rec) m/s, downward positive).
    """
    from railvib_ros.analysis import metrics
    from railvib_ros.chain import prediction
    from railvib_ros.util import parallel as _parallel
    from railvib_ros.io.results import BANDS_COLUMNS
    t0, c0 = time.perf_counter(), time.process_time()
    scn = _scenario(values)
    with _parallel.serial():         # one core per item: the workers are the parallelism
        pred = prediction.predict(scn, velocity=velocity)
    exc = scn.stream.excitation if scn.stream.excitation in pred.bands else list(pred.bands)[-1]
    cols = {c: [] for c in BANDS_COLUMNS}
    for comp, e, rec, dist, band, lev in pred.component_rows():     # as bands.csv
        bl = pred.component_bands[comp][e]
        for c, x in zip(BANDS_COLUMNS, (e, rec, dist, band, lev, bl.averaging_time,
                                        bl.record_time, bl.window, bl.flat_fraction, comp),
                        strict=True):
            cols[c].append(x)
    out = {
        "digest": scn.digest, "version": pred.version, "fs": pred.fs,
        "passage_time": pred.passage_time,
        "receiver_names": list(scn.receivers.names),
        "receiver_xy": np.asarray(scn.receivers.xy, dtype=float),
        "bands": {c: np.asarray(v) for c, v in cols.items()},
        "excitation": exc, "overall_db": _overall_db(pred.bands[exc].levels),
        "metrics": {}, "assessment": {},
        "events": _events_rows(getattr(pred, "events", None), scn.digest),
        "velocity": dict(pred.velocity),
    }
    if velocity:
        m = metrics.vibration_metrics(pred.velocity[exc], pred.fs, pred.passage_time)
        out["metrics"] = {k: np.asarray(x, dtype=float) for k, x in m._asdict().items()}
        out["assessment"] = _assessment(pred.velocity[exc], pred.fs, scn.assessment)
    out["seconds"] = time.perf_counter() - t0
    out["cpu_seconds"] = time.process_time() - c0
    return out


# --------------------------------------------------------------------------- files

def item_path(out_dir, digest):
    """Path of an item's NPZ: ``DIR/items/<digest>.npz``."""
    return Path(out_dir) / "items" / f"{digest}.npz"


def records_path(out_dir, digest):
    """Path of an item's miniSEED sensor records: ``DIR/items/<digest>.mseed``."""
    return Path(out_dir) / "items" / f"{digest}.mseed"


def _obspy():
    """Return the ``obspy`` module if importable (the ``[seismo]`` extra), else None."""
    try:
        import obspy
    except ImportError:
        return None
    return obspy


def _band_code(fs):
    """SEED band code of a broadband-like sample rate (F >= 1 kHz, C >= 250 Hz, else H)."""
    return "F" if fs >= 1000.0 else ("C" if fs >= 250.0 else "H")


def _write_mseed(obspy, path, velocity, fs):
    """Write the velocity records as FLOAT64 miniSEED (lossless), atomically.

    One trace per excitation k and receiver j: network ``RV``, station ``R<j:03d>``,
    location ``<k:02d>`` (the excitation's index in the NPZ's ``meta.excitations``),
    channel ``<band>HZ`` (vertical velocity, m/s, downward positive), starting at the
    epoch (time from the start of the run).
    """
    st = obspy.Stream()
    for k, v in enumerate(velocity.values()):
        for j in range(v.shape[1]):
            st += obspy.Trace(np.ascontiguousarray(v[:, j], dtype=np.float64), header={
                "network": "RV", "station": f"R{j:03d}", "location": f"{k:02d}",
                "channel": f"{_band_code(fs)}HZ", "sampling_rate": float(fs),
                "starttime": obspy.UTCDateTime(0)})
    with npzfile.atomic_write(path) as fh:
        st.write(fh, format="MSEED", encoding="FLOAT64")
    return _file_sha256(path)


def _file_sha256(path):
    """SHA-256 hex digest of a file's bytes (read in 1 MiB pieces)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for piece in iter(lambda: fh.read(1 << 20), b""):
            h.update(piece)
    return h.hexdigest()


def _read_mseed(obspy, path, excitations, n_rec):
    """Read :func:`_write_mseed`'s records back: excitation → (n_t, n_rec) m/s."""
    st = obspy.read(str(path), format="MSEED")
    out = {}
    for k, exc in enumerate(excitations):
        cols = [st.select(station=f"R{j:03d}", location=f"{k:02d}")[0].data
                for j in range(n_rec)]
        out[exc] = np.stack(cols, axis=1).astype(np.float64)
    return out


def write_item(out_dir, item, result, records="auto"):
    """Store one item's result (sensor records and table data) as NPZ, atomically.

    Arrays: ``velocity_<excitation>`` (n_t, n_rec) m/s downward positive, ``fs`` Hz,
    ``receiver_names``, ``receiver_xy`` (n_rec, 2) m, ``band_<column>`` (the bands.csv
    columns), ``overall_db`` (n_rec,), ``metric_<name>`` (n_rec,), ``assess_<field>``
    (n_rec,) each, :data:`ASSESSMENT_FIELDS`, and JSON texts
    ``labels``, ``events``, ``meta`` (digest, version, seconds, excitation, passage time).
    The file is a checksummed NPZ under the item's digest (:mod:`railvib_ros.io.npzfile`);
    it appears complete or not at all: its presence marks the item done.

    ``records``: ``"auto"`` writes the sensor records as miniSEED
    (:func:`records_path`, FLOAT64, lossless) instead of the NPZ's ``velocity_*`` arrays
    when ObsPy is importable (the ``[seismo]`` extra), else into the NPZ; ``"npz"`` or
    ``"mseed"`` force one. The miniSEED file is written first, so the NPZ still marks a
    complete item.
    """
    path = item_path(out_dir, item.digest)
    path.parent.mkdir(parents=True, exist_ok=True)
    if records not in ("auto", "npz", "mseed"):
        raise ValueError(f"records = {records!r}: must be 'auto', 'npz' or 'mseed'")
    obspy = _obspy() if records != "npz" else None
    if records == "mseed" and obspy is None:
        raise ValueError("records = 'mseed' needs ObsPy: pip install 'railvib_ros[seismo]'")
    velocity = result["velocity"]
    as_mseed = obspy is not None and bool(velocity)
    records_sha256 = ""
    if as_mseed:
        records_sha256 = _write_mseed(obspy, records_path(out_dir, item.digest), velocity,
                                      result["fs"])
        arrays = {}
    else:
        arrays = {f"velocity_{k}": v for k, v in velocity.items()}
    arrays.update({f"band_{k}": v for k, v in result["bands"].items()})
    arrays.update({f"metric_{k}": v for k, v in result["metrics"].items()})
    arrays.update({f"assess_{k}": v for k, v in result.get("assessment", {}).items()})
    meta = {k: result[k] for k in ("digest", "version", "seconds", "cpu_seconds",
                                   "excitation", "passage_time")}
    meta["records"] = "mseed" if as_mseed else "npz"
    meta["records_sha256"] = records_sha256       # the miniSEED file's, checked on read
    meta["excitations"] = list(velocity)
    npzfile.save(path, dict(fs=result["fs"], receiver_names=np.array(result["receiver_names"]),
                            receiver_xy=result["receiver_xy"], overall_db=result["overall_db"],
                            labels=json.dumps([list(x) for x in item.labels]),
                            events=json.dumps(result["events"]), meta=json.dumps(meta),
                            **arrays), key=item.digest)
    return path


def read_item(out_dir, digest, velocity=False):
    """Read an item's NPZ back into the :func:`run_item` form; None if absent or unverified.

    Unverified: unreadable, of another digest, or contents not matching their checksum
    (:func:`railvib_ros.io.npzfile.load`), or its miniSEED records missing or not matching
    the SHA-256 the NPZ holds of them: such an item is not done and is computed again.

    With ``velocity``, the records come from the NPZ or from the item's miniSEED file
    (None if that is missing or damaged, or ObsPy is not importable to read it).
    """
    try:
        z = npzfile.load(item_path(out_dir, digest), key=digest)
        meta = json.loads(str(z["meta"]))
    except (OSError, npzfile.Unverified, KeyError, ValueError):
        return None
    if meta.get("records") == "mseed":
        # done only when every file of the item verifies: the records too
        try:
            if _file_sha256(records_path(out_dir, digest)) != meta.get("records_sha256"):
                return None
        except OSError:
            return None
    out = dict(meta)
    out["fs"] = float(z["fs"])
    out["receiver_names"] = [str(x) for x in z["receiver_names"]]
    out["receiver_xy"] = z["receiver_xy"]
    out["overall_db"] = z["overall_db"]
    out["events"] = json.loads(str(z["events"]))
    out["bands"] = {k[5:]: z[k] for k in z if k.startswith("band_")}
    out["metrics"] = {k[7:]: z[k] for k in z if k.startswith("metric_")}
    out["assessment"] = {k[7:]: z[k] for k in z if k.startswith("assess_")}
    out["velocity"] = ({k[9:]: z[k] for k in z if k.startswith("velocity_")}
                       if velocity else {})
    if velocity and out.get("records") == "mseed":
        obspy = _obspy()
        if obspy is None:
            return None                  # the records exist but cannot be read here
        try:
            out["velocity"] = _read_mseed(obspy, records_path(out_dir, digest),
                                          out["excitations"], len(out["receiver_names"]))
        except Exception:                # missing or damaged file: not a complete item
            return None
    return out


def write_tables(out_dir, spec, items, failures=None):
    """Write items.parquet, bands.parquet and events.parquet from the items' NPZ files.

    Parameters
    ----------
    out_dir : path-like
    spec : CampaignSpec
    items : list of Item
        The campaign's items, in order; those without a readable NPZ are ``missing`` (or
        ``failed``, with the error, if in ``failures``).
    failures : dict digest → str, optional

    Returns
    -------
    dict
        Counts ``done``, ``failed``, ``missing``.
    """
    import pandas as pd
    from railvib_ros.io.results import BANDS_COLUMNS
    out_dir = Path(out_dir)
    failures = failures or {}
    rows, bands, events = [], [], []
    counts = {"done": 0, "failed": 0, "missing": 0}
    for it in items:
        row = {n: v for n, v in it.labels}
        row["digest"] = it.digest
        res = read_item(out_dir, it.digest)
        if res is None:
            status = "failed" if it.digest in failures else "missing"
            row.update(status=status, seconds=math.nan, cpu_seconds=math.nan,
                       error=failures.get(it.digest, ""))
        else:
            status = "done"
            row.update(status=status, seconds=float(res["seconds"]),
                       cpu_seconds=float(res["cpu_seconds"]), error="",
                       excitation=res["excitation"])
            for j, name in enumerate(res["receiver_names"]):
                row[f"overall_db.{name}"] = float(res["overall_db"][j])
                for k, v in res["metrics"].items():
                    row[f"{k}.{name}"] = float(v[j])
                for k, v in res["assessment"].items():
                    x = v[j].item()
                    row[f"assessment.{k}.{name}"] = _LEVEL_NAMES[x] if k == "level" else x
            b = pd.DataFrame({c: res["bands"][c] for c in BANDS_COLUMNS})
            b.insert(0, "digest", it.digest)
            bands.append(b)
            events.extend(res["events"])
        counts[status] += 1
        rows.append(row)
    _write_with_units(pd.DataFrame(rows), out_dir / "items.parquet")
    empty_b = pd.DataFrame({c: pd.Series(dtype=object if c in ("digest", "excitation",
                                                               "receiver", "window",
                                                               "component")
                                         else float) for c in ("digest",) + BANDS_COLUMNS})
    (pd.concat(bands, ignore_index=True) if bands else empty_b).to_parquet(
        out_dir / "bands.parquet", index=False)
    ev = pd.DataFrame(events, columns=list(EVENT_COLUMNS))
    for c in EVENT_COLUMNS:
        ev[c] = ev[c].astype(_EVENT_TYPES.get(c, float))
    ev.to_parquet(out_dir / "events.parquet", index=False)
    return counts


#: unit of each items.parquet column by its first dotted part (metrics:
#: railvib_ros.analysis.metrics; assessment fields: :data:`ASSESSMENT_FIELDS`); parameters
#: take the schema's unit
_COLUMN_UNITS = {
    "seconds": "s", "cpu_seconds": "s", "overall_db": "dB re 1e-9 m/s",
    "peak_particle_velocity": "m/s", "rms_velocity": "m/s", "max_running_rms": "m/s",
    "max_level": "dB re 1e-9 m/s", "vibration_dose_value": "m s^-1.75",
}
_ASSESSMENT_UNITS = {
    "kb_fmax": "1", "kb_fti_max": "1", "kb_ftm": "1", "kb_ftr": "1", "ppv": "m/s",
    "dominant_frequency": "Hz", "dominant_frequency_fft": "Hz", "din4150_3_line": "m/s",
    "din4150_3_ok": "", "vdb": "dB re 1 uin/s", "vdv_b": "m s^-1.75", "a_w_rms": "m/s^2",
    "fta_ok": "", "level": "",
}


def column_unit(name):
    """Return the unit of an items.parquet column (``""``: none, e.g. text or a flag).

    ``overall_db.<receiver>``, ``<metric>.<receiver>``, ``assessment.<field>.<receiver>``,
    a varied parameter (its schema unit), ``seconds``; KB values are dimensionless ("1").
    """
    head, _, rest = name.partition(".")
    if head == "assessment":
        return _ASSESSMENT_UNITS.get(rest.partition(".")[0], "")
    if head in _COLUMN_UNITS:
        return _COLUMN_UNITS[head]
    from railvib_ros.config import _BY_NAME
    p = _BY_NAME.get(name)
    return p.unit if p is not None else ""


def _write_with_units(df, path):
    """Write ``df`` as Parquet with each column's unit in its field metadata (``unit``)."""
    import pyarrow as pa
    import pyarrow.parquet as pq
    table = pa.Table.from_pandas(df, preserve_index=False)
    fields = [f.with_metadata({"unit": column_unit(f.name)}) for f in table.schema]
    table = table.cast(pa.schema(fields, metadata=table.schema.metadata))
    pq.write_table(table, path)


def write_campaign_yaml(out_dir, spec, items, n_duplicates):
    """Write ``campaign.yaml``: the resolved spec, the software version and the digests."""
    import yaml
    doc = {"campaign_digest": spec.digest, "railvib_ros_version": __version__,
           "items": len(items), "duplicates_dropped": n_duplicates,
           "spec": spec.as_dict(),
           "item_digests": [it.digest for it in items]}
    path = Path(out_dir) / "campaign.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False), encoding="utf-8")
    return path
