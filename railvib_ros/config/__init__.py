"""Scenario configuration: one parameter schema, one loader, one error format.

A scenario is a ROS 2 parameters YAML file (``/**: ros__parameters:`` and/or per-node
sections ``node_name: ros__parameters:``) whose nested keys are the dotted parameter names
of :data:`PARAMETERS`. The same table declares the ROS parameters of every node, so a node
and :func:`railvib_ros.chain.prediction.predict` read one file the same way.

Rules (checked before any work starts, each error naming the parameter, its value and the
valid range):

* unknown keys are errors (a misspelt ``ballast.stifness`` must not silently become the
  default);
* types are strict as in ROS: a ``double`` must be written ``1000.0``, not ``1000``;
* every value is range-checked, and cross-checks tie parameters together (``0 < cs < cp``,
  Poisson's ratio in (-1, 0.5), receivers inside the mobility-table range, ...).

Units are SI throughout; the track frame is REP 103 (x along the track in the direction of
travel, y to the left, z up, origin on the centre line at mid-section).

The package: :mod:`~railvib_ros.config.schema` (the parameter table and value checks),
:mod:`~railvib_ros.config.records` (:class:`Scenario` and its parts),
:mod:`~railvib_ros.config.checks` (the cross-checks) and, here, the loading and rendering
(YAML in and out, the parameter reference); every name is re-exported here.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Mapping, Optional, Sequence, Union

from railvib_ros.config.checks import (_DEFECT_ARRAYS, _check_defects,  # noqa: F401
                                       _cross_check, _cross_check_site, _defects_from_values,
                                       _vehicle_of)
from railvib_ros.config.records import (AnalysisSpec, AssessmentSpec, BallastSpec,  # noqa: F401
                                        GroundSpec, Receivers, Scenario, StreamSpec,
                                        _digest, _FrozenDict)
from railvib_ros.config.schema import (_BY_NAME, _NOT_PHYSICS, CAR_PRESETS,  # noqa: F401
                                       DIGITISER_RATES, EXCITATIONS, FAULT_KINDS,
                                       INSTRUMENT_PRESETS, PARAMETERS, RECEIVER_COMPONENTS,
                                       TRAIN_PRESETS, UNEVENNESS_SPECTRA, VEHICLE_PRESETS,
                                       WINDOWS, ConfigError, Param, _finite, _in_range,
                                       _iso_utc, _nonneg, _one_of, _p, _positive,
                                       _quarter_hours, _ros_name, _seed_code,
                                       _traffic_vehicle)

__all__ = [
    "ConfigError", "Param", "PARAMETERS", "Scenario", "load_scenario",
    "scenario_from_parameters", "builtin_scenarios", "builtin_path", "flatten_ros_yaml",
    "load_yaml_text", "check_yaml_size",
]


# --------------------------------------------------------------------------- loading

ScenarioSource = Union[None, str, Path, Mapping[str, Any]]


def builtin_scenarios():
    """Return the names of the scenario files shipped with the package."""
    return sorted(p.stem for p in _config_dirs_files())


def builtin_path(name="soft_passenger"):
    """Return the path of a shipped scenario file by name (``"soft_passenger"``)."""
    for p in _config_dirs_files():
        if p.stem == name:
            return p
    raise ConfigError("scenario %r is not a built-in scenario; valid: %s"
                      % (name, ", ".join(builtin_scenarios()) or "(none installed)"))


def _config_dirs_files():
    dirs = []
    try:
        from importlib import resources
        dirs.append(Path(str(resources.files("railvib_ros") / "scenarios")))
    except (ImportError, TypeError, ModuleNotFoundError):
        pass
    import sys
    dirs.append(Path(sys.prefix) / "share" / "railvib_ros" / "config")
    dirs.append(Path(__file__).resolve().parents[2] / "config")  # source tree
    for d in dirs:
        if d.is_dir():
            files = sorted(d.glob("*.yaml"))
            if files:
                return files
    return []


def load_scenario(source: ScenarioSource = None, overrides: Optional[Mapping] = None):
    """Load, validate and return a :class:`Scenario`.

    Parameters
    ----------
    source : None, str, Path or mapping
        ``None`` → the built-in default (``soft_passenger``); a path to a ROS parameters
        YAML file; the name of a built-in scenario; or a mapping already parsed from YAML
        (nested or with dotted keys).
    overrides : mapping, optional
        Dotted parameter names → values applied on top (validated the same way).

    Raises
    ------
    ConfigError
        Naming the parameter, its value and the valid range.

    Examples
    --------
    >>> from railvib_ros.config import load_scenario
    >>> load_scenario("soft_passenger", {"simulation.speed": 30.0}).values["simulation.speed"]
    30.0
    >>> load_scenario(None, {"simulation.speed": -1.0})
    Traceback (most recent call last):
        ...
    railvib_ros.config.schema.ConfigError: simulation.speed = -1.0 m/s: must be in (0, 160]
    """
    if source is None:
        source = builtin_path("soft_passenger")
    if isinstance(source, Mapping):
        values = flatten_ros_yaml(source)
    else:
        path = Path(source)
        if not path.exists() and not path.suffix and "/" not in str(source):
            path = builtin_path(str(source))
        if not path.exists():
            raise ConfigError("scenario file %s does not exist (built-in scenarios: %s)"
                              % (path, ", ".join(builtin_scenarios())))
        import yaml
        from railvib_ros.config import _yaml
        if path.is_dir():
            raise ConfigError("scenario file %s is a directory: give a ROS parameters YAML "
                              "file" % path)
        try:
            with open(path, encoding="utf-8") as f:
                doc = _yaml.load(f)    # numbers as YAML 1.2, as ROS reads the file
        except yaml.YAMLError as exc:
            raise ConfigError("scenario file %s is not valid YAML: %s"
                              % (path, str(exc).replace("\n", " ")))
        except UnicodeDecodeError:
            raise ConfigError("scenario file %s is not UTF-8 text (a binary file?)" % path)
        except OSError as exc:
            raise ConfigError("scenario file %s cannot be read: %s" % (path, exc.strerror))
        values = flatten_ros_yaml(check_yaml_size(doc or {}, f"scenario file {path}"),
                                  origin=str(path))
    if overrides:
        values.update(_check_override_keys(overrides))
    return scenario_from_parameters(values)


#: the most YAML nodes a document may expand to (aliases counted at every use): a ROS
#: parameters file of this package has ~300, a campaign spec a few hundred
YAML_MAX_NODES = 100_000
#: the largest YAML text read from a message (PassBy.config_yaml is ~10 kB)
YAML_MAX_BYTES = 1 << 20


def check_yaml_size(doc, what, max_nodes=YAML_MAX_NODES):
    """Raise ConfigError if ``doc`` expands to more than ``max_nodes`` nodes; return it.

    Counts every mapping key, value and list item, an aliased part at each of its uses, and
    stops at the bound: an alias bomb (a few hundred bytes that expand to 10^9 nodes) is
    refused in microseconds, before anything walks it.
    """
    n = 0
    todo = [doc]
    while todo:
        x = todo.pop()
        n += 1
        if n > max_nodes:
            raise ConfigError(f"{what}: expands to more than {max_nodes} YAML nodes (aliases "
                              "counted at every use): refused")
        if isinstance(x, dict):
            todo.extend(x.keys())
            todo.extend(x.values())
        elif isinstance(x, (list, tuple)):
            todo.extend(x)
    return doc


def load_yaml_text(text, what, max_bytes=YAML_MAX_BYTES, max_nodes=YAML_MAX_NODES):
    """Parse YAML ``text`` (e.g. a PassBy's ``config_yaml``) within bounds; return it.

    Raises ConfigError naming ``what`` if the text is longer than ``max_bytes``, is not
    YAML, or expands to more than ``max_nodes`` nodes (:func:`check_yaml_size`).
    """
    import yaml
    if len(text) > max_bytes:
        raise ConfigError(f"{what}: {len(text)} bytes, more than {max_bytes}: refused")
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f"{what} is not valid YAML: {str(exc).splitlines()[0]}") from None
    except RecursionError:
        raise ConfigError(f"{what}: nested too deeply: refused") from None
    return check_yaml_size(doc, what, max_nodes)


def flatten_ros_yaml(doc, origin="<mapping>"):
    """Flatten a ROS 2 parameters document into ``{dotted name: value}``.

    Accepts ``{node: {"ros__parameters": {...}}}`` (any node names, ``/**`` included,
    merged in file order) or a bare nested/dotted mapping of parameters.
    """
    if not isinstance(doc, Mapping):
        raise ConfigError("%s: top level must be a mapping of node names" % origin)
    sections = [v["ros__parameters"] for v in doc.values()
                if isinstance(v, Mapping) and "ros__parameters" in v]
    if not sections:
        sections = [doc]
    out = {}
    for sec in sections:
        if not isinstance(sec, Mapping):
            raise ConfigError("%s: ros__parameters must be a mapping" % origin)
        _flatten(sec, "", out)
    return out


def _flatten(d, prefix, out):
    for k, v in d.items():
        name = prefix + str(k)
        if isinstance(v, Mapping):
            _flatten(v, name + ".", out)
        else:
            out[name] = v


def _check_override_keys(overrides):
    flat = {}
    _flatten(overrides, "", flat)
    return flat


# Parameters that belong to ROS itself or to rclpy; accepted and ignored.
_ROS_OWN = {"use_sim_time", "qos_overrides", "start_type_description_service"}


def scenario_from_parameters(values: Mapping[str, Any]) -> Scenario:
    """Validate ``{dotted name: value}`` (missing names take defaults) into a Scenario."""
    unknown = sorted(k for k in values if k not in _BY_NAME
                     and k.split(".")[0] not in _ROS_OWN)
    if unknown:
        raise ConfigError("unknown parameter %r; valid parameters: %s"
                          % (unknown[0], ", ".join(_near(unknown[0]))))
    v = {}
    for p in PARAMETERS:
        v[p.name] = _coerce(p, values[p.name]) if p.name in values else _copy(p.default)
    _cross_check(v)
    return _build(v)


def _near(name):
    import difflib
    close = difflib.get_close_matches(name, list(_BY_NAME), n=3, cutoff=0.6)
    section = name.split(".")[0]
    same = [n for n in _BY_NAME if n.startswith(section + ".")]
    return close or same or list(_BY_NAME)


def _copy(x):
    return list(x) if isinstance(x, list) else x


def _fmt(v, unit):
    return ("%r %s" % (v, unit)).strip()


def _coerce(p, value):
    """Check type (strict, as ROS) and range of one value; return it normalised."""
    base, is_array = p.type.rstrip("[]"), p.type.endswith("[]")
    where = p.name

    def scalar(x, name):
        if base == "double":
            if isinstance(x, bool) or not isinstance(x, float):
                hint = " (write %r.0)" % x if isinstance(x, int) and not isinstance(
                    x, bool) else ""
                raise ConfigError("%s = %r: must be a double%s" % (name, x, hint))
        elif base == "int":
            if isinstance(x, bool) or not isinstance(x, int):
                raise ConfigError("%s = %r: must be an integer" % (name, x))
        elif base == "bool":
            if not isinstance(x, bool):
                raise ConfigError("%s = %r: must be true or false" % (name, x))
        elif base == "string":
            if not isinstance(x, str):
                raise ConfigError("%s = %r: must be a string" % (name, x))
        if p.check is not None:
            err = p.check(x)
            if err:
                raise ConfigError("%s = %s: %s" % (name, _fmt(x, p.unit), err))
        return x

    if is_array:
        if not isinstance(value, (list, tuple)):
            raise ConfigError("%s = %r: must be a list of %s" % (where, value, base))
        return [scalar(x, "%s[%d]" % (where, i)) for i, x in enumerate(value)]
    return scalar(value, where)


def _build(v) -> Scenario:
    t = lambda key: tuple(float(x) for x in v[key])  # noqa: E731
    ground = GroundSpec(t("ground.thickness"), t("ground.cp"), t("ground.cs"),
                        t("ground.density"), t("ground.loss_factor"),
                        v["ground.load_diameter"], v["ground.table_max_distance"],
                        v["ground.table_step"], v["ground.table_frequency_step"],
                        v["ground.table_max_frequency"])
    ballast = BallastSpec(v["ballast.stiffness"], v["ballast.damping"],
                          t("ballast.load_offsets"), t("ballast.support_band"),
                          v["ballast.equivalent_stiffness"], v["ballast.equivalent_damping"])
    track = {k.split(".", 1)[1]: (tuple(val) if isinstance(val, list) else val)
             for k, val in v.items() if k.startswith("track.")}
    vehicle = {k.split(".", 1)[1]: (tuple(val) if isinstance(val, list) else val)
               for k, val in v.items() if k.startswith("vehicle.")}
    table = None
    if v["unevenness.spectrum"] == "user":
        table = (t("unevenness.wavelengths"), t("unevenness.levels"))
    receivers = Receivers(tuple(v["receivers.names"]), t("receivers.x"), t("receivers.y"),
                          t("receivers.z"), tuple(v["receivers.components"]))
    analysis = AnalysisSpec(tuple(v["analysis.excitations"]), v["analysis.smooth_window"],
                            v["analysis.rough_window"], v["analysis.tukey_flat_fraction"],
                            v["analysis.band_min"], v["analysis.band_max"],
                            v["analysis.averaging"], v["analysis.reference_velocity"],
                            v["analysis.running_interval"])
    stream = StreamSpec(v["stream.excitation"], v["stream.block_length"],
                        v["stream.real_time_factor"], v["stream.passes"],
                        v["stream.pass_interval"], v["stream.publish_clock"],
                        v["stream.drop_block"], v["stream.start_time"])
    return Scenario(values=_FrozenDict(v), name=v["scenario.name"], ground=ground,
                    ballast=ballast, track=_FrozenDict(track), vehicle=_FrozenDict(vehicle),
                    speed=v["simulation.speed"], laps=v["simulation.laps"],
                    sample_rate=v["simulation.sample_rate"],
                    unevenness_seed=v["unevenness.seed"], unevenness_table=table,
                    receivers=receivers, analysis=analysis, stream=stream,
                    unevenness_spectrum=v["unevenness.spectrum"])


def to_yaml(values, node="/**"):
    """Render ``{dotted name: value}`` as a ROS 2 parameters YAML document."""
    import yaml
    nested: dict = {}
    for name in sorted(values):
        d = nested
        parts = name.split(".")
        for part in parts[:-1]:
            d = d.setdefault(part, {})
        val = values[name]
        d[parts[-1]] = list(val) if isinstance(val, (list, tuple)) else val
    return yaml.dump({node: {"ros__parameters": nested}}, Dumper=_RosDumper, sort_keys=True,
                     default_flow_style=None, width=99)


def _ros_dumper():
    import yaml

    class RosDumper(yaml.SafeDumper):
        """SafeDumper that quotes the strings YAML 1.1 parsers (rcl's) read as booleans.

        PyYAML leaves ``y`` and ``n`` unquoted; rcl reads them as booleans, so a string
        array such as ``receivers.components: [x, y, z]`` would not parse.
        """

    def represent_str(dumper, value):
        style = "'" if value.lower() in _YAML11_BOOLS else None
        return dumper.represent_scalar("tag:yaml.org,2002:str", value, style=style)
    RosDumper.add_representer(str, represent_str)
    return RosDumper


_YAML11_BOOLS = {"y", "n", "yes", "no", "on", "off", "true", "false"}
_RosDumper = _ros_dumper()


def parameter_descriptor_fields(p: Param):
    """Return ``(description, additional_constraints)`` strings for a ROS descriptor."""
    unit = " [%s]" % p.unit if p.unit else ""
    return p.description + unit, "valid: %s" % p.valid if p.valid else ""


def parameters_for(prefixes: Sequence[str]):
    """Return the schema entries whose names start with one of ``prefixes``."""
    return tuple(p for p in PARAMETERS if any(p.name.startswith(x) for x in prefixes))


def parameters_markdown():
    """Return the parameter reference (docs/parameters.md) as a markdown table."""
    lines = ["# Parameters", "",
             "Generated from `railvib_ros.config.PARAMETERS` by "
             "`python -m railvib_ros.config > docs/parameters.md`; defaults are the paper's",
             "soft-ground passenger case (`config/soft_passenger.yaml`). Floats must be "
             "written as floats (`1000.0`).", "",
             "| parameter | type | default | unit | valid | description |",
             "|---|---|---|---|---|---|"]
    for p in PARAMETERS:
        default = json.dumps(p.default) if not isinstance(p.default, str) else p.default
        note = "" if p.read_only else " (changeable at run time)"
        lines.append("| `%s` | %s | `%s` | %s | %s | %s%s |" % (
            p.name, p.type, default, p.unit, p.valid.replace("|", "\\|"),
            p.description.replace("|", "\\|"), note))
    return "\n".join(lines) + "\n"
