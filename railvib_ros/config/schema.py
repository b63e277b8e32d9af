"""The parameter schema: every scenario parameter, its type, default, unit and valid range.

:data:`PARAMETERS` is the one table of the parameters (:class:`Param` entries built by
``_p``); each entry's ``check(value)`` returns the violated range or None. Also the names the
parameters accept (presets, options), :class:`ConfigError` and the lookup ``_BY_NAME``.
Pure data and value checks: no loading, no cross-checks, no dependencies beyond the
standard library.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Callable, Optional, Tuple

EXCITATIONS = ("smooth", "unevenness", "total")
WINDOWS = ("rectangular", "hann", "tukey")
# Presets of railvib_ros.track.vehicle.VehicleParams.consist (a test checks they match)
CAR_PRESETS = ("coach", "freight_wagon", "locomotive", "emu_motor", "emu_trailer",
               "passenger", "freight")
TRAIN_PRESETS = ("emu8",)
UNEVENNESS_SPECTRA = ("paper", "iso3095", "user")
RECEIVER_COMPONENTS = ("x", "y", "z")
"""Velocity components of a receiver, REP 103 track frame (x along the track, y left, z up)."""


class ConfigError(ValueError):
    """A configuration value is missing, of the wrong type or out of range."""


# --------------------------------------------------------------------------- schema

@dataclasses.dataclass(frozen=True)
class Param:
    """One parameter of the schema.

    Attributes
    ----------
    name : str
        Dotted ROS parameter name, e.g. ``"ground.cs"``.
    type : str
        ``"double"``, ``"int"``, ``"bool"``, ``"string"``, ``"double[]"``, ``"int[]"`` or
        ``"string[]"`` (ROS parameter types).
    default : object
        Default value (the paper's soft-ground passenger case).
    unit : str
        SI unit, ``""`` if dimensionless.
    description : str
        One line, shown by ``ros2 param describe``.
    check : callable or None
        ``check(value) -> str | None`` returning the violated range ("must be > 0") or None;
        for arrays applied to each element.
    valid : str
        Human-readable valid range (for descriptors and documentation).
    read_only : bool
        Must not change while a pass-by is being streamed.
    """

    name: str
    type: str
    default: Any
    unit: str
    description: str
    check: Optional[Callable[[Any], Optional[str]]] = None
    valid: str = ""
    read_only: bool = True


def _positive(v):
    return None if (math.isfinite(v) and v > 0) else "must be finite and > 0"


def _nonneg(v):
    return None if (math.isfinite(v) and v >= 0) else "must be finite and >= 0"


def _finite(v):
    return None if math.isfinite(v) else "must be finite"


def _in_range(lo, hi, lo_open=False, hi_open=False):
    def check(v):
        ok = math.isfinite(v) and (v > lo if lo_open else v >= lo) and (
            v < hi if hi_open else v <= hi)
        if ok:
            return None
        return "must be in %s%g, %g%s" % ("(" if lo_open else "[", lo, hi,
                                          ")" if hi_open else "]")
    return check


def _quarter_hours(v):
    # whole quarter hours keep the 06:00/22:00 boundaries on whole 30 s Takte
    if math.isfinite(v) and -12.0 <= v <= 14.0 and abs(v * 4 - round(v * 4)) < 1e-9:
        return None
    return "must be a whole number of quarter hours in [-12, 14]"


def _one_of(options):
    def check(v):
        return None if v in options else "must be one of %s" % ", ".join(map(repr, options))
    return check


def _traffic_vehicle(v):
    # a single-vehicle preset, one train preset, or car presets joined by "+"
    cars = v.split("+")
    if v in VEHICLE_PRESETS or v in TRAIN_PRESETS or all(c in CAR_PRESETS for c in cars):
        return None
    return "must be %s, %s or car presets (%s) joined by +" % (
        " | ".join(VEHICLE_PRESETS), " | ".join(TRAIN_PRESETS), ", ".join(CAR_PRESETS))


def _ros_name(v):
    # REP 144 / ROS name tokens: alphanumerics and underscores, not starting with a digit.
    ok = bool(v) and (v[0].isalpha() or v[0] == "_") and all(
        c.isalnum() or c == "_" for c in v)
    return None if ok else "must be a ROS name token ([A-Za-z_][A-Za-z0-9_]*)"


def _fault_target(v):
    # a receiver name (a ROS name token) or a station code (SEED, 1-5 of A-Z 0-9)
    if _ros_name(v) is None or _seed_code(5)(v) is None:
        return None
    return "must be a receiver name ([A-Za-z_][A-Za-z0-9_]*) or a station code (1-5 of A-Z, 0-9)"


def _p(name, type_, default, unit, description, check=None, valid="", read_only=True):
    return Param(name, type_, default, unit, description, check, valid, read_only)


# Names the instrument and site parameters accept (railvib_ros.instruments and
# railvib_ros.track.vehicle hold the objects; test_site checks these lists against them).
INSTRUMENT_PRESETS = ("ideal", "geophone_4.5hz", "geophone_10hz", "accelerometer_mems")
DIGITISER_RATES = (250.0, 500.0, 1000.0, 2000.0)
VEHICLE_PRESETS = ("passenger", "freight")
ANALYSER_INPUTS = ("auto", "ideal", "sensors")
FAULT_KINDS = ("dropout", "spike", "dead", "stuck", "hum", "polarity", "misorientation",
               "clock_jump", "gain_drift")


def _iso_utc(v):
    import datetime
    ok = v.endswith("Z")
    if ok:
        try:
            datetime.datetime.fromisoformat(v[:-1])
        except ValueError:
            ok = False
    return None if ok else "must be an ISO 8601 UTC time such as 2026-01-01T00:00:00Z"


def _iso_utc_or_empty(v):
    return None if v == "" else _iso_utc(v)


def _seed_code(n, empty=False, exact=False):
    def check(v):
        ok = (len(v) == n if exact else (0 if empty else 1) <= len(v) <= n) and all(
            c.isdigit() or ("A" <= c <= "Z") for c in v)
        return None if ok else "must be %s%d characters A-Z, 0-9" % (
            "" if exact else ("0-" if empty else "1-"), n)
    return check


#: The schema: every parameter a scenario file may set, with the paper's soft-ground
#: passenger case (Tables 1-3 of Triepaischajonsak & Thompson 2015) as defaults.
PARAMETERS: Tuple[Param, ...] = (
    _p("scenario.name", "string", "soft_passenger", "", "scenario name", None, "any"),
    _p("scenario.description", "string",
       "Paper reference case: soft ground, passenger vehicle, 25 m/s", "", "free text",
       None, "any"),
    # --- ground (Table 1): finite layers top-down, then the half-space
    _p("ground.thickness", "double[]", [3.0], "m",
       "thickness of each finite layer, top down (the half-space follows; [] = homogeneous)",
       _positive, "> 0, finite"),
    _p("ground.cp", "double[]", [240.0, 700.0], "m/s",
       "P-wave speed of each layer then of the half-space", _positive, "> cs"),
    _p("ground.cs", "double[]", [120.0, 350.0], "m/s",
       "S-wave speed of each layer then of the half-space", _positive,
       "(0, cp sqrt(3)/2): Poisson ratio in (-1, 0.5)"),
    _p("ground.density", "double[]", [1800.0, 2000.0], "kg/m^3",
       "density of each layer then of the half-space", _positive, "> 0"),
    _p("ground.loss_factor", "double[]", [0.1, 0.1], "",
       "hysteretic loss factor eta of each layer then of the half-space",
       _in_range(0.0, 1.0, hi_open=True), "[0, 1)"),
    _p("ground.load_diameter", "double", 0.6, "m",
       "diameter of the uniformly loaded disc of each ground load point",
       _in_range(0.0, 10.0, lo_open=True), "(0, 10]"),
    _p("ground.table_max_distance", "double", 100.0, "m",
       "largest source-receiver distance of the mobility table",
       _in_range(1.0, 1000.0), "[1, 1000]"),
    _p("ground.table_step", "double", 0.2, "m", "distance step of the mobility table",
       _in_range(0.01, 5.0), "[0.01, 5]"),
    _p("ground.table_frequency_step", "double", 0.5, "Hz",
       "frequency step of the mobility table (interpolated to the DFT bins)",
       _in_range(0.01, 5.0), "[0.01, 5]"),
    _p("ground.table_max_frequency", "double", 300.0, "Hz",
       "highest frequency of the mobility table; the transfer is tapered to zero above",
       _in_range(10.0, 2000.0), "[10, 2000]"),
    # --- ballast and its coupling to the ground (Table 2, section 4.1)
    _p("ballast.stiffness", "double", 1.89e8, "N/m", "ballast stiffness kb per sleeper",
       _positive, "> 0"),
    _p("ballast.damping", "double", 1.32e5, "N s/m", "ballast damping cb per sleeper",
       _nonneg, ">= 0"),
    _p("ballast.load_offsets", "double[]", [-0.9, -0.3, 0.3, 0.9], "m",
       "lateral offsets y of the equal ground load points under each sleeper",
       _in_range(-5.0, 5.0), "[-5, 5]"),
    _p("ballast.support_band", "double[]", [10.0, 100.0], "Hz",
       "frequency band over which keq, ceq are averaged (linear grid)", _positive,
       "two values, 0 < low < high"),
    _p("ballast.equivalent_stiffness", "double", 0.0, "N/m",
       "equivalent ballast+ground stiffness keq per sleeper; 0 = compute from the ground",
       _nonneg, ">= 0 (0 = from the ground model)"),
    _p("ballast.equivalent_damping", "double", 0.0, "N s/m",
       "equivalent ballast+ground damping ceq per sleeper; 0 = compute from the ground",
       _nonneg, ">= 0 (0 = from the ground model)"),
    # --- track (Table 2)
    _p("track.bending_stiffness", "double", 1.26e7, "N m^2",
       "bending stiffness EI of both rails as one beam", _positive, "> 0"),
    _p("track.rail_mass", "double", 120.0, "kg/m", "mass per length of both rails",
       _positive, "> 0"),
    _p("track.pad_stiffness", "double", 2.1e8, "N/m", "rail pad stiffness kp per sleeper",
       _positive, "> 0"),
    _p("track.pad_damping", "double", 1.84e4, "N s/m", "rail pad damping cp per sleeper",
       _nonneg, ">= 0"),
    _p("track.pad_rotational_stiffness", "double", 3.9375e5, "N m/rad",
       "rail pad rotational stiffness about the transverse axis (not in the paper)",
       _nonneg, ">= 0"),
    _p("track.sleeper_mass", "double", 294.0, "kg", "sleeper mass", _positive, "> 0"),
    _p("track.sleeper_spacing", "double", 0.6, "m", "sleeper spacing",
       _in_range(0.1, 5.0), "[0.1, 5]"),
    _p("track.n_bays", "int", 60, "", "sleeper bays of the circular track",
       _in_range(4, 2000), "[4, 2000]"),
    _p("track.elements_per_bay", "int", 4, "", "beam elements per sleeper bay",
       _in_range(1, 32), "[1, 32]"),
    _p("track.mode_cutoff", "double", 3000.0, "Hz",
       "highest natural frequency of the track modes kept", _in_range(50.0, 1.0e5),
       "[50, 1e5]"),
    _p("track.bay_lengths", "double[]", [], "m",
       "non-uniform bay lengths (n_bays values); [] = uniform sleeper_spacing",
       _in_range(0.1, 5.0), "[] or n_bays values in [0.1, 5]"),
    # --- vehicle (Table 3)
    _p("vehicle.name", "string", "passenger", "", "vehicle name (recorded in outputs)",
       _ros_name, "a name token"),
    _p("vehicle.axle_positions", "double[]", [0.0, 2.6, 7.0, 9.6], "m",
       "axle positions from the leading axle backwards", _in_range(0.0, 1000.0),
       "increasing, first 0, in [0, 1000]"),
    # upper bound: 1 MN (~100 t) per axle, 2.5 times the heaviest heavy-haul axle (40 t)
    _p("vehicle.axle_loads", "double[]", [108.3e3, 108.3e3, 108.3e3, 108.3e3], "N",
       "static load of each axle", _in_range(0.0, 1.0e6), "[0, 1e6], one per axle"),
    _p("vehicle.length", "double", 23.0, "m",
       "vehicle length: band levels are averaged over the passage time length / speed "
       "(the paper's 23 m coach)", _in_range(0.0, 10000.0, lo_open=True), "> axle span"),
    _p("vehicle.wheelset_mass", "double", 1200.0, "kg", "unsprung mass of each wheelset",
       _positive, "> 0"),
    _p("vehicle.contact_stiffness", "double", 2.42e9, "N/m",
       "linearised Hertz contact stiffness kH (both wheels)", _positive, "> 0"),
    _p("vehicle.contact", "string", "linear", "", "wheel/rail contact law",
       _one_of(("linear", "hertz")), "linear | hertz"),
    _p("vehicle.consist", "string[]", [], "",
       "whole train: car presets in order, or one train preset (emu8); [] = the explicit "
       "vehicle.* axles. Given, it replaces vehicle.axle_positions, axle_loads, length, "
       "wheelset_mass and contact_stiffness (vehicle.contact applies to every car)",
       _one_of(CAR_PRESETS + TRAIN_PRESETS),
       "[] or car presets %s, or one of %s" % ("|".join(CAR_PRESETS), "|".join(TRAIN_PRESETS))),
    # --- simulation
    # upper bound: 160 m/s (576 km/h), above the wheel-on-rail record of 574.8 km/h (2007)
    _p("simulation.speed", "double", 25.0, "m/s", "train speed",
       _in_range(0.0, 160.0, lo_open=True), "(0, 160]"),
    _p("simulation.laps", "int", 4, "", "laps of the circular track",
       _in_range(1, 100), "[1, 100]"),
    _p("simulation.sample_rate", "double", 1000.0, "Hz", "output sample rate of forces",
       _in_range(100.0, 100000.0), "[100, 1e5]"),
    # --- unevenness (section 4.4)
    _p("unevenness.seed", "int", 1, "", "random seed of the unevenness phases",
       _in_range(0, 2 ** 31 - 1), "[0, 2^31-1]"),
    _p("unevenness.spectrum", "string", "paper", "",
       "unevenness spectrum: paper (4 + 20 lg(lambda/0.1 m) dB re 1 um, 0.1-31.5 m), "
       "iso3095 (the ISO 3095:2013 limit, 0.04-0.4 m, extended at 20 dB/decade to 31.5 m) "
       "or user (unevenness.wavelengths/levels)",
       _one_of(UNEVENNESS_SPECTRA), "paper | iso3095 | user"),
    _p("unevenness.wavelengths", "double[]", [], "m",
       "wavelengths of the user one-third octave spectrum (unevenness.spectrum: user)",
       _in_range(0.005, 1000.0, lo_open=True), "(0.005, 1000]"),
    _p("unevenness.levels", "double[]", [], "dB re 1 um",
       "band levels of the user spectrum, one per wavelength", _in_range(-100.0, 150.0),
       "[-100, 150]"),
    # --- receivers (virtual geophones on the surface)
    _p("receivers.names", "string[]",
       ["geophone_00m", "geophone_08m", "geophone_16m", "geophone_32m"], "",
       "receiver names", _ros_name, "unique name tokens"),
    _p("receivers.x", "double[]", [0.0, 0.0, 0.0, 0.0], "m",
       "receiver positions along the track (track frame)", _finite, "finite"),
    _p("receivers.y", "double[]", [0.0, 8.0, 16.0, 32.0], "m",
       "receiver offsets from the track centre line (left positive)", _finite, "finite"),
    _p("receivers.z", "double[]", [0.0, 0.0, 0.0, 0.0], "m",
       "receiver heights; only the ground surface (0) is modelled",
       lambda v: None if v == 0.0 else "must be 0.0 (surface receivers only)", "0"),
    _p("receivers.components", "string[]", ["z"], "",
       "velocity components of every receiver (track frame: x along, y left, z up in "
       "messages); [x, y, z] for three-component geophones", _one_of(RECEIVER_COMPONENTS),
       "subset of [x, y, z] in that order, with z"),
    # --- analysis (the paper's §7.2 and §4.3)
    _p("analysis.excitations", "string[]", list(EXCITATIONS), "",
       "excitations computed by predict", _one_of(EXCITATIONS), "smooth|unevenness|total",
       False),
    _p("analysis.smooth_window", "string", "hann", "",
       "window for the smooth-track (quasi-static + sleeper passing) response",
       _one_of(WINDOWS), "rectangular | hann | tukey", False),
    _p("analysis.rough_window", "string", "tukey", "",
       "window for the unevenness and total responses", _one_of(WINDOWS),
       "rectangular | hann | tukey", False),
    _p("analysis.tukey_flat_fraction", "double", 0.6, "",
       "flat fraction of the Tukey window", _in_range(0.0, 1.0), "[0, 1]", False),
    _p("analysis.band_min", "double", 1.0, "Hz", "lowest one-third octave band (nominal)",
       _in_range(0.1, 20000.0), "[0.1, 2e4]", False),
    _p("analysis.band_max", "double", 250.0, "Hz", "highest one-third octave band (nominal)",
       _in_range(0.1, 20000.0), "[0.1, 2e4]", False),
    _p("analysis.averaging", "string", "passage", "",
       "averaging time of band levels: passage (train length / speed) or record",
       _one_of(("passage", "record")), "passage | record", False),
    _p("analysis.reference_velocity", "double", 1.0e-9, "m/s",
       "reference velocity of the levels", _positive, "> 0", False),
    _p("analysis.running_interval", "double", 0.0, "s",
       "interval of running (interim) band levels in the analyser; 0 = off",
       _nonneg, ">= 0", False),
    # --- the analyser's input: the ideal ground velocity or the sensors' data
    _p("analyser.input", "string", "auto", "",
       "what the analyser assesses: ideal (geophones/velocity of the pass-bys), sensors "
       "(every station's sensors/raw, instrument-corrected, events found by the trigger) "
       "or auto (sensors for a site scenario: traffic.* timetable or generator)",
       _one_of(ANALYSER_INPUTS), " | ".join(ANALYSER_INPUTS)),
    _p("analyser.trigger.sta", "double", 0.5, "s",
       "sensors input: short-term average window of the classic STA/LTA trigger",
       _in_range(0.001, 100.0), "[0.001, 100], < lta"),
    _p("analyser.trigger.lta", "double", 10.0, "s",
       "sensors input: long-term average window of the trigger", _in_range(0.002, 3600.0),
       "[0.002, 3600], > sta"),
    _p("analyser.trigger.on", "double", 4.0, "",
       "sensors input: STA/LTA ratio above which an event starts",
       _in_range(1.0, 1000.0, lo_open=True),
       "(1, 1000], > off"),
    _p("analyser.trigger.off", "double", 1.5, "",
       "sensors input: STA/LTA ratio at or below which the event ends",
       _in_range(0.0, 1000.0), "[0, 1000], < on"),
    _p("analyser.trigger.pre", "double", 2.0, "s",
       "sensors input: record kept before the trigger's onset", _in_range(0.0, 600.0),
       "[0, 600]"),
    _p("analyser.trigger.post", "double", 3.0, "s",
       "sensors input: record kept after the trigger's end", _in_range(0.0, 600.0),
       "[0, 600]"),
    _p("analyser.trigger.max_length", "double", 120.0, "s",
       "sensors input: longest event record (a longer one is cut)",
       _in_range(1.0, 3600.0), "[1, 3600], > pre + post"),
    # --- streaming (nodes)
    _p("stream.excitation", "string", "total", "", "excitation streamed by vehicle_track",
       _one_of(EXCITATIONS), "smooth | unevenness | total"),
    _p("stream.block_length", "int", 100, "samples", "samples per force/velocity block",
       _in_range(1, 100000), "[1, 1e5]"),
    _p("stream.real_time_factor", "double", 1.0, "",
       "1.0 = wall-clock pace, 0 = as fast as consumers keep up", _in_range(0.0, 1000.0),
       "[0, 1000]", False),
    _p("stream.passes", "int", 1, "", "pass-bys to stream; 0 = until stopped",
       _in_range(0, 10 ** 9), "[0, 1e9]"),
    _p("stream.pass_interval", "double", 1.0, "s",
       "simulated time between the end of one pass-by and the start of the next",
       _nonneg, ">= 0"),
    _p("stream.publish_clock", "bool", False, "",
       "publish /clock with the simulated time (for use_sim_time consumers)"),
    _p("stream.start_time", "string", "", "",
       "UTC time at which vehicle_track's simulated clock, and so the stamps, start (ISO "
       "8601); '' = the wall clock at its start", _iso_utc_or_empty,
       "'' or YYYY-MM-DDTHH:MM:SS[.ffffff]Z"),
    _p("stream.drop_block", "int", -1, "",
       "fault injection for tests: skip publishing this block sequence number (-1 = off)",
       _in_range(-1, 10 ** 9), "-1 or a block number", False),
    # --- assessment to the standards and alarms (railvib_ros.analysis.assessment)
    _p("assessment.kb_range", "string", "building", "",
       "DIN 45669-1 band limitation of KB: building (1-80 Hz) or rail (4-315 Hz)",
       _one_of(("building", "rail")), "building | rail"),
    _p("assessment.area_category", "int", 4, "",
       "DIN 4150-2 Table 1 row: 1 industrial, 2 commercial, 3 mixed, 4 residential, "
       "5 special", _in_range(1, 5), "1..5", False),
    _p("assessment.period", "string", "day", "",
       "DIN 4150-2 assessment period of the guide values (day 06-22 h, night 22-06 h); "
       "clock: live, the period of the pass-by's start by the stamps' local time of day "
       "(assessment.utc_offset), offline (no stamps) day",
       _one_of(("day", "night", "clock")), "day | night | clock", False),
    _p("assessment.source", "string", "rail", "",
       "DIN 4150-2 source rules: rail (surface, not light rail: A_o = 0.6 at night), "
       "light_rail (also A_u, A_r x 1.5) or general (Table 1 as printed; the Takte in the "
       "day's rest periods weighted in the site's KB_FTr, not for rail and light_rail)",
       _one_of(("rail", "light_rail", "general")), "rail | light_rail | general", False),
    _p("assessment.trains_per_period", "int", 0, "",
       "trains like this pass-by in the period, for KB_FTr (0 = KB_FTr not rated)",
       _in_range(0, 10 ** 6), "[0, 1e6]", False),
    _p("assessment.building_class", "int", 2, "",
       "DIN 4150-3 Table 1 line: 1 commercial/industrial, 2 dwellings, 3 sensitive",
       _in_range(1, 3), "1..3", False),
    _p("assessment.fta_category", "int", 2, "",
       "FTA 2018 Table 6-3 land-use category (1 low-vibration, 2 residential, "
       "3 institutional)", _in_range(1, 3), "1..3", False),
    _p("assessment.fta_events", "string", "frequent", "",
       "FTA event frequency: frequent (> 70/day), occasional (30-70), infrequent (< 30)",
       _one_of(("frequent", "occasional", "infrequent")),
       "frequent | occasional | infrequent", False),
    _p("assessment.alarm_kb_fmax", "double", 0.0, "",
       "WARN when KB_Fmax exceeds this; 0 = the DIN 4150-2 A_u of area and period "
       "(ERROR above A_o)", _in_range(0.0, 100.0), "[0, 100]", False),
    _p("assessment.alarm_kb_fti_night", "double", 0.6, "",
       "WARN at night when a Takt maximum KB_FTi exceeds this (DIN 4150-2: investigate "
       "above 0.6)", _in_range(0.0, 100.0, lo_open=True), "(0, 100]", False),
    _p("assessment.alarm_ppv_fraction", "double", 1.0, "",
       "ERROR when PPV exceeds this fraction of the DIN 4150-3 line at its dominant "
       "frequency", _in_range(0.0, 10.0, lo_open=True), "(0, 10]", False),
    _p("assessment.utc_offset", "double", 0.0, "h",
       "local time of the site minus UTC, for the day/night periods of the stamps (the "
       "stamps count UTC seconds; 0 = UTC; no daylight saving)", _quarter_hours,
       "[-12, 14], whole quarter hours", False),
    # --- local defects (railvib_ros.track.defects): parallel arrays, one entry per defect
    _p("defects.wheel_flat.wheelset", "int[]", [], "",
       "wheelset of each wheel flat (0 = leading axle)", _in_range(0, 10000),
       "an axle index of the vehicle"),
    _p("defects.wheel_flat.length", "double[]", [], "m", "length of each wheel flat",
       _in_range(0.0, 10.0, lo_open=True), "(0, 2 pi R) (rounded), (0, 2 R) (new)"),
    _p("defects.wheel_flat.depth", "double[]", [], "m",
       "depth of each rounded flat; [] or 0.0 = L^2/(16 R); 0.0 for new flats",
       _in_range(0.0, 0.1), "[] or one per flat in [0, 0.1]"),
    _p("defects.wheel_flat.start", "double[]", [], "m",
       "tread distance of each flat's leading edge from the contact at t = 0; [] = 0",
       _in_range(0.0, 100.0), "[] or one per flat in [0, 100]"),
    _p("defects.wheel_flat.shape", "string[]", [], "",
       "shape of each flat: rounded (worn) or new (a chord); [] = rounded",
       _one_of(("rounded", "new")), "[] or one per flat: rounded | new"),
    _p("defects.rail_dip.x", "double[]", [], "m",
       "centre of each rail dip on the straight track (track frame)", _finite,
       "where every axle passes"),
    _p("defects.rail_dip.length", "double[]", [], "m", "length of each rail dip",
       _in_range(0.0, 10.0, lo_open=True), "(0, 10]"),
    _p("defects.rail_dip.depth", "double[]", [], "m", "depth of each rail dip",
       _in_range(0.0, 0.05, lo_open=True), "(0, 0.05]"),
    _p("defects.rail_joint.x", "double[]", [], "m",
       "position of each dipped rail joint (track frame)", _finite, "where every axle passes"),
    _p("defects.rail_joint.gap", "double[]", [], "m", "gap between the rail ends of each joint",
       _in_range(0.0, 0.05, lo_open=True), "(0, 0.05]"),
    _p("defects.rail_joint.dip_angle", "double[]", [], "rad",
       "total dip angle of each joint (V of the sagging rail ends over 0.5 m each)",
       _in_range(0.0, 0.1, lo_open=True), "(0, 0.1]"),
    _p("defects.voided_sleeper.x", "double[]", [], "m",
       "position of each voided sleeper (the nearest straight-track sleeper; track frame)",
       _finite, "half a circumference inside the train centre's run"),
    _p("defects.voided_sleeper.gap", "double[]", [], "m",
       "void between each voided sleeper and its ballast", _in_range(0.0, 0.02, lo_open=True),
       "(0, 0.02]"),
    _p("defects.contact_sample_rate", "double", 20000.0, "Hz",
       "rate of the contact forces when defects are present (impacts); the sleeper forces are "
       "decimated from it to simulation.sample_rate", _in_range(1000.0, 100000.0),
       "[1e3, 1e5], an integer multiple of simulation.sample_rate"),
    # --- instruments and the continuous site (railvib_ros.instruments, railvib_ros.site.world)
    _p("receivers.instrument", "string[]", [], "",
       "sensor preset of each receiver ([] = ideal for all; one value = all receivers)",
       _one_of(INSTRUMENT_PRESETS), " | ".join(INSTRUMENT_PRESETS)),
    _p("digitiser.sample_rate", "double", 1000.0, "Hz",
       "digitiser output rate; simulation.sample_rate must be an integer multiple of it",
       _one_of(DIGITISER_RATES), "250.0 | 500.0 | 1000.0 | 2000.0"),
    _p("digitiser.bits", "int", 24, "", "ADC resolution", _in_range(8, 32), "[8, 32]"),
    _p("digitiser.full_scale", "double", 2.5, "V", "ADC input amplitude of the largest count",
       _in_range(0.0, 1000.0, lo_open=True), "(0, 1000]"),
    _p("digitiser.gain", "double", 1.0, "V/V", "preamplifier gain",
       _in_range(0.0, 1.0e6, lo_open=True), "(0, 1e6]"),
    _p("digitiser.clock_offset", "double", 0.0, "s", "clock reading minus true time at t = 0",
       _in_range(-1.0e6, 1.0e6), "[-1e6, 1e6]"),
    _p("digitiser.drift_ppm", "double", 0.0, "ppm", "clock rate error",
       _in_range(-1.0e4, 1.0e4), "[-1e4, 1e4]"),
    _p("digitiser.jitter", "double", 0.0, "s", "rms timestamp noise of each packet",
       _in_range(0.0, 1.0), "[0, 1]"),
    _p("digitiser.buffer", "double", 100.0, "s",
       "the recorder's store of blocks not yet acknowledged by the monitor (sensors/raw's "
       "history): a link down for longer loses the oldest blocks, reported as missing",
       _in_range(0.0, 3600.0, lo_open=True), "(0, 3600]"),
    _p("site.noise", "string", "none", "",
       "site background ground-velocity spectrum (railvib_ros.instruments.SITE_NOISE)",
       _one_of(("none", "quiet_rural", "busy_urban")), "none | quiet_rural | busy_urban"),
    _p("site.self_noise", "bool", True, "", "add each sensor's self-noise"),
    _p("site.seed", "int", 1, "", "seed of the site noise, self-noise and faults",
       _in_range(0, 2 ** 31 - 1), "[0, 2^31-1]"),
    _p("site.duration", "double", 0.0, "s",
       "length of the live site (instruments node); 0 = until stopped (traffic over a day)",
       _nonneg, ">= 0"),
    _p("site.start_time", "string", "2026-01-01T00:00:00Z", "",
       "UTC time of site time 0 (ISO 8601; the miniSEED time base)", _iso_utc,
       "YYYY-MM-DDTHH:MM:SS[.ffffff]Z"),
    _p("site.network", "string", "RV", "", "SEED network code", _seed_code(2), "1-2 A-Z0-9"),
    _p("site.stations", "string[]", [], "",
       "SEED station code of each receiver ([] = S00, S01, ...)", _seed_code(5),
       "1-5 A-Z0-9, one per receiver"),
    _p("site.location", "string", "", "", "SEED location code of the data channels",
       _seed_code(2, empty=True), "0-2 A-Z0-9"),
    _p("site.channel", "string", "HHZ", "",
       "SEED channel code of the vertical channels; its band and instrument codes (first "
       "two letters) with the orientation code (E/N, or 1/2 off the compass axes) name the "
       "horizontal ones (receivers.components x, y)", _seed_code(3, exact=True), "3 A-Z0-9"),
    _p("site.track_bearing", "double", 90.0, "deg",
       "azimuth of the track's +x direction, clockwise from north (90: x east, y north)",
       _in_range(0.0, 360.0, lo_open=False, hi_open=True), "[0, 360)"),
    _p("das.enabled", "bool", False, "",
       "simulate a DAS fibre along the track (railvib_predict/railvib_site DIR/das.h5, "
       "live das/strain_rate)"),
    _p("das.fibre_x", "double[]", [-500.0, 500.0], "m",
       "fibre polyline vertices, track frame x (at the surface)", _finite,
       "finite, >= 2 vertices, one per das.fibre_y"),
    _p("das.fibre_y", "double[]", [3.0, 3.0], "m",
       "fibre polyline vertices, track frame y (default: parallel to the track 3 m left)",
       _finite, "finite, one per das.fibre_x"),
    _p("das.channel_spacing", "double", 1.0, "m", "channel spacing along the fibre",
       _in_range(0.0, 1.0e3, lo_open=True), "(0, 1e3]"),
    _p("das.gauge_length", "double", 10.0, "m",
       "gauge length: the strain rate is averaged over it", _in_range(0.0, 1.0e3, lo_open=True),
       "(0, 1e3], >= 2 channel spacings, a whole number of them"),
    _p("das.sample_rate", "double", 1000.0, "Hz", "DAS output rate",
       _in_range(0.0, 1.0e5, lo_open=True),
       "(0, 1e5], simulation.sample_rate / an integer"),
    _p("das.coupling", "double", 1.0, "",
       "strain transfer from the ground to the fibre (1 = perfect coupling)",
       _in_range(0.0, 1.0, lo_open=True), "(0, 1]"),
    _p("das.noise_floor", "double", 1.0e-9, "1/s/sqrt(Hz)",
       "interrogator noise: white strain-rate noise density (0 = none)",
       _in_range(0.0, 1.0), "[0, 1]"),
    _p("das.seed", "int", 1, "", "seed of the interrogator noise",
       _in_range(0, 2 ** 31 - 1), "[0, 2^31-1]"),
    _p("das.memory_budget", "double", 4000.0, "MB",
       "largest memory the DAS computation may take (kernel transforms and the record)",
       _in_range(1.0, 1.0e6), "[1, 1e6]"),
    _p("monitor.interval", "double", 60.0, "s",
       "interval of the device's interval values (PPV, frequency, KB_F max, resultant)",
       _in_range(0.001, 3600.0), "[0.001, 3600]"),
    _p("monitor.trigger.kind", "string", "level", "",
       "transient trigger: level (max |v| of the station) or sta_lta (its first vertical)",
       _one_of(("level", "sta_lta")), "level | sta_lta"),
    _p("monitor.trigger.level", "double", 0.5, "mm/s", "level trigger threshold", _positive,
       "> 0"),
    _p("monitor.trigger.sta", "double", 0.5, "s", "STA window of the sta_lta trigger",
       _positive, "> 0, < lta"),
    _p("monitor.trigger.lta", "double", 10.0, "s", "LTA window of the sta_lta trigger",
       _positive, "> sta"),
    _p("monitor.trigger.on", "double", 4.0, "", "STA/LTA ratio that starts a trigger",
       _positive, "> off"),
    _p("monitor.trigger.off", "double", 1.5, "", "STA/LTA ratio that ends a trigger",
       _positive, "< on"),
    _p("monitor.trigger.pre", "double", 2.0, "s", "pre-trigger time of a transient record",
       _nonneg, ">= 0"),
    _p("monitor.trigger.post", "double", 3.0, "s", "post-trigger time of a transient record",
       _nonneg, ">= 0"),
    _p("monitor.trigger.max_length", "double", 60.0, "s",
       "maximum length of a transient record", _in_range(0.0, 3600.0, lo_open=True),
       "(0, 3600], > pre + post"),
    _p("monitor.alarm_levels", "double[]", [1.0, 3.0, 5.0], "mm/s",
       "alarm levels (ascending), raised by a max |v| above them", _positive,
       "> 0, ascending"),
    _p("monitor.alarm_hysteresis", "double", 0.2, "",
       "a level clears below level * (1 - hysteresis)", _in_range(0.0, 1.0, hi_open=True),
       "[0, 1)"),
    _p("monitor.soh_interval", "double", 60.0, "s", "interval of the state-of-health records",
       _in_range(0.001, 86400.0), "[0.001, 86400]"),
    _p("monitor.selftest.current", "double", 1.0e-4, "A",
       "calibration-coil current step of the start-up self-test",
       _in_range(0.0, 0.1, lo_open=True), "(0, 0.1]"),
    _p("traffic.times", "double[]", [], "s",
       "timetable: start of each train's pass-by record in site time", _nonneg,
       ">= 0, non-decreasing"),
    _p("traffic.vehicles", "string[]", [], "",
       "timetable: each train, a vehicle preset, a train preset or car presets joined by +",
       _traffic_vehicle, "%s, %s or car presets %s joined by +" % (
           " | ".join(VEHICLE_PRESETS), " | ".join(TRAIN_PRESETS), "|".join(CAR_PRESETS))),
    _p("traffic.speeds", "double[]", [], "m/s", "timetable: speed of each train",
       _in_range(0.0, 150.0, lo_open=True), "(0, 150]"),
    _p("traffic.wheel_flats", "double[]", [], "m",
       "timetable: length of a rounded wheel flat on the leading wheelset of each train "
       "(0 = none; Hertzian contact then); [] = none", _in_range(0.0, 1.0),
       "[] or one per train in [0, 1]"),
    _p("traffic.mean_headway", "double", 0.0, "s",
       "generator: mean time between trains (0 = use the timetable)", _nonneg, ">= 0"),
    _p("traffic.mix", "string[]", ["passenger", "freight"], "",
       "generator: vehicle presets drawn from", _one_of(VEHICLE_PRESETS),
       " | ".join(VEHICLE_PRESETS)),
    _p("traffic.mix_probabilities", "double[]", [0.5, 0.5], "",
       "generator: probability of each traffic.mix entry", _in_range(0.0, 1.0),
       "[0, 1], one per mix entry, sum 1"),
    _p("traffic.speed_mean", "double", 25.0, "m/s", "generator: mean train speed",
       _in_range(0.0, 150.0, lo_open=True), "(0, 150]"),
    _p("traffic.speed_std", "double", 0.0, "m/s",
       "generator: standard deviation of the speed (clipped to speed_range)", _nonneg, ">= 0"),
    _p("traffic.speed_range", "double[]", [10.0, 60.0], "m/s",
       "generator: lowest and highest speed", _in_range(0.0, 150.0, lo_open=True),
       "[low, high] in (0, 150]"),
    _p("traffic.seed", "int", 1, "", "generator seed (times, mix, speeds, unevenness seeds)",
       _in_range(0, 2 ** 31 - 1), "[0, 2^31-1]"),
    _p("faults.kinds", "string[]", [], "", "fault kind of each scheduled fault",
       _one_of(FAULT_KINDS), " | ".join(FAULT_KINDS)),
    _p("faults.receivers", "string[]", [], "",
       "what each fault acts on: a receiver (receivers.names) or a station (site.stations: "
       "every channel of its receivers)", _fault_target, "a receiver name or a station code"),
    _p("faults.starts", "double[]", [], "s", "site time each fault starts", _nonneg, ">= 0"),
    _p("faults.durations", "double[]", [], "s", "duration of each fault",
       _positive, "> 0"),
    _p("faults.amplitudes", "double[]", [], "",
       "spike: fraction of full scale; hum: V; misorientation: degrees; clock_jump: s (the "
       "step of the recorder's clock); gain_drift: relative sensitivity change at the "
       "window's end; others: unused",
       _finite, "finite"),
)

_BY_NAME = {p.name: p for p in PARAMETERS}
# parameters that do not change a result (besides stream.*): see Scenario.physics_digest
_NOT_PHYSICS = frozenset({"analysis.running_interval", "digitiser.buffer", "scenario.name",
                          "vehicle.name"})
