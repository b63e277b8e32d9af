"""The cross-checks: rules that tie parameters together, run before any work starts.

``_cross_check(values)`` takes the complete, individually checked ``{dotted name: value}``
and raises :class:`~railvib_ros.config.schema.ConfigError` naming every parameter involved
(array lengths, ``0 < cs < cp``, receivers inside the mobility table, defects, the site's
instruments, digitiser, traffic and faults). It returns nothing and changes nothing.
"""

from __future__ import annotations

import math

from railvib_ros.config.schema import (CAR_PRESETS, EXCITATIONS, RECEIVER_COMPONENTS,
                                       TRAIN_PRESETS, ConfigError)


def _cross_check(v):
    """Check the rules that tie parameters together, naming every parameter involved."""
    n = len(v["ground.thickness"])
    for key in ("ground.cp", "ground.cs", "ground.density", "ground.loss_factor"):
        if len(v[key]) != n + 1:
            raise ConfigError(
                "%s has %d values: must have len(ground.thickness) + 1 = %d (each layer, "
                "then the half-space)" % (key, len(v[key]), n + 1))
    for i in range(n + 1):
        cp, cs = v["ground.cp"][i], v["ground.cs"][i]
        if not cs < cp:
            raise ConfigError("ground.cs[%d] = %r m/s must be < ground.cp[%d] = %r m/s"
                              % (i, cs, i, cp))
        nu = (cp ** 2 - 2 * cs ** 2) / (2 * (cp ** 2 - cs ** 2))
        if not -1.0 < nu < 0.5:
            raise ConfigError(
                "ground.cp[%d] = %r m/s, ground.cs[%d] = %r m/s give Poisson's ratio %.4f: "
                "must be in (-1, 0.5), i.e. cp > sqrt(4/3) cs = %.1f m/s"
                % (i, cp, i, cs, nu, math.sqrt(4.0 / 3.0) * cs))
    if v["ground.table_step"] > v["ground.table_max_distance"]:
        raise ConfigError("ground.table_step = %r m must be <= ground.table_max_distance = "
                          "%r m" % (v["ground.table_step"], v["ground.table_max_distance"]))
    if not v["ballast.load_offsets"]:
        raise ConfigError("ballast.load_offsets = []: must list at least one offset")
    band = v["ballast.support_band"]
    if len(band) != 2 or not band[0] < band[1]:
        raise ConfigError("ballast.support_band = %r Hz: must be [low, high] with "
                          "0 < low < high" % (band,))
    if (v["ballast.equivalent_stiffness"] > 0) != (v["ballast.equivalent_damping"] > 0):
        raise ConfigError(
            "ballast.equivalent_stiffness = %r N/m and ballast.equivalent_damping = %r N s/m:"
            " give both (> 0) or neither (0 = computed from the ground)"
            % (v["ballast.equivalent_stiffness"], v["ballast.equivalent_damping"]))
    bays = v["track.bay_lengths"]
    if bays and len(bays) != v["track.n_bays"]:
        raise ConfigError("track.bay_lengths has %d values: must be [] or track.n_bays = %d"
                          % (len(bays), v["track.n_bays"]))
    pos, loads = v["vehicle.axle_positions"], v["vehicle.axle_loads"]
    if not pos:
        raise ConfigError("vehicle.axle_positions = []: must list at least one axle")
    if pos[0] != 0.0 or any(b <= a for a, b in zip(pos, pos[1:])):
        raise ConfigError("vehicle.axle_positions = %r m: must start at 0.0 and increase"
                          % (pos,))
    if not v["vehicle.length"] > pos[-1]:
        raise ConfigError("vehicle.length = %r m: must exceed the axle span "
                          "vehicle.axle_positions[-1] = %r m" % (v["vehicle.length"], pos[-1]))
    if len(loads) != len(pos):
        raise ConfigError("vehicle.axle_loads has %d values: must have one per axle (%d, "
                          "vehicle.axle_positions)" % (len(loads), len(pos)))
    consist = v["vehicle.consist"]
    trains = [c for c in consist if c in TRAIN_PRESETS]
    if trains and len(consist) > 1:
        raise ConfigError("vehicle.consist = %r: a train preset (%s) must be given alone, "
                          "else list car presets (%s)" % (consist, trains[0],
                                                          ", ".join(CAR_PRESETS)))
    wl, lv = v["unevenness.wavelengths"], v["unevenness.levels"]
    if len(wl) != len(lv):
        raise ConfigError("unevenness.levels has %d values: must have one per "
                          "unevenness.wavelengths (%d)" % (len(lv), len(wl)))
    spectrum = v["unevenness.spectrum"]
    if spectrum == "user" and not wl:
        raise ConfigError("unevenness.spectrum = 'user' with unevenness.wavelengths = []: "
                          "give the table (wavelengths and levels)")
    if spectrum != "user" and (wl or lv):
        raise ConfigError("unevenness.wavelengths/levels given with unevenness.spectrum = %r:"
                          " set unevenness.spectrum: user to use the table" % spectrum)
    if len(wl) != len(lv):
        raise ConfigError("unevenness.levels has %d values: must have one per "
                          "unevenness.wavelengths (%d)" % (len(lv), len(wl)))
    if wl and any(b <= a for a, b in zip(wl, wl[1:])) and any(
            b >= a for a, b in zip(wl, wl[1:])):
        raise ConfigError("unevenness.wavelengths = %r m: must be monotonic" % (wl,))
    names = v["receivers.names"]
    if not names:
        raise ConfigError("receivers.names = []: must list at least one receiver")
    if len(set(names)) != len(names):
        dup = [n for n in names if names.count(n) > 1][0]
        raise ConfigError("receivers.names: %r appears twice; names must be unique" % dup)
    comps = list(v["receivers.components"])
    if "z" not in comps or comps != [c for c in RECEIVER_COMPONENTS if c in comps]:
        raise ConfigError("receivers.components = %r: must be a subset of %r in that order "
                          "and contain 'z' (the default analysis is vertical)"
                          % (comps, list(RECEIVER_COMPONENTS)))
    for key in ("receivers.x", "receivers.y", "receivers.z"):
        if len(v[key]) != len(names):
            raise ConfigError("%s has %d values: must have one per receiver (%d, "
                              "receivers.names)" % (key, len(v[key]), len(names)))
    # Every load point of the straight (unwrapped) track must lie inside the table.
    n_sl = (v["simulation.laps"] + 1) * v["track.n_bays"]
    spacing = v["track.sleeper_spacing"]
    half = (sum(bays) * (v["simulation.laps"] + 1) if bays else n_sl * spacing) / 2.0
    offsets = v["ballast.load_offsets"]
    rmax = v["ground.table_max_distance"]
    for i, (x, y) in enumerate(zip(v["receivers.x"], v["receivers.y"])):
        far = max(math.hypot(max(abs(x - half), abs(x + half)), y - o) for o in offsets)
        if far > rmax:
            raise ConfigError(
                "receivers.x[%d] = %r m, receivers.y[%d] = %r m: the farthest load point of "
                "the %.1f m straight track is %.1f m away, beyond ground.table_max_distance ="
                " %r m (increase it, or move the receiver closer)"
                % (i, x, i, y, 2 * half, far, rmax))
    if not v["analysis.band_min"] < v["analysis.band_max"]:
        raise ConfigError("analysis.band_min = %r Hz must be < analysis.band_max = %r Hz"
                          % (v["analysis.band_min"], v["analysis.band_max"]))
    nyq = v["simulation.sample_rate"] / 2.0
    if v["analysis.band_max"] * 10 ** 0.05 > nyq:
        raise ConfigError(
            "analysis.band_max = %r Hz: its upper band edge %.1f Hz must be below the Nyquist"
            " frequency simulation.sample_rate/2 = %r Hz"
            % (v["analysis.band_max"], v["analysis.band_max"] * 10 ** 0.05, nyq))
    if v["ground.table_max_frequency"] < v["analysis.band_max"] * 10 ** 0.05:
        raise ConfigError(
            "ground.table_max_frequency = %r Hz must cover the upper edge %.1f Hz of "
            "analysis.band_max = %r Hz" % (v["ground.table_max_frequency"],
                                           v["analysis.band_max"] * 10 ** 0.05,
                                           v["analysis.band_max"]))
    if not v["analysis.excitations"]:
        raise ConfigError("analysis.excitations = []: must list at least one of %s"
                          % ", ".join(EXCITATIONS))
    # the assessment's weighting filters need fs > 2 x their low-pass corner (KB: DIN
    # 45669-1 puts it at f_o / 0.8: 100 Hz building, 393.75 Hz rail; Wb at 100 Hz)
    f_upper = {"building": 100.0, "rail": 393.75}[v["assessment.kb_range"]]
    if v["simulation.sample_rate"] <= 2.0 * max(f_upper, 100.0):
        raise ConfigError(
            "simulation.sample_rate = %r Hz must be > %g Hz for the assessment "
            "(assessment.kb_range = %r: KB low-pass corner %g Hz, Wb 100 Hz)"
            % (v["simulation.sample_rate"], 2.0 * max(f_upper, 100.0),
               v["assessment.kb_range"], f_upper))
    _check_defects(v)
    _cross_check_site(v)
    _cross_check_trigger(v)
    from railvib_ros.chain.das import check_das
    check_das(v)


_DEFECT_ARRAYS = {
    "wheel_flat": (("wheelset", "length"), ("depth", "start", "shape")),
    "rail_dip": (("x", "length", "depth"), ()),
    "rail_joint": (("x", "gap", "dip_angle"), ()),
    "voided_sleeper": (("x", "gap"), ()),
}


def _defects_from_values(v):
    """Build the defect objects of ``defects.*`` (lengths already cross-checked)."""
    from railvib_ros.track import defects as d
    out = []
    pre = "defects.wheel_flat."
    for i, (ws, length) in enumerate(zip(v[pre + "wheelset"], v[pre + "length"])):
        depth = v[pre + "depth"][i] if v[pre + "depth"] else 0.0
        start = v[pre + "start"][i] if v[pre + "start"] else 0.0
        shape = v[pre + "shape"][i] if v[pre + "shape"] else "rounded"
        out.append(d.WheelFlat(ws, length, depth or None, start, shape))
    dips = [v["defects.rail_dip." + k] for k in ("x", "length", "depth")]
    out.extend(d.RailDip(x, length, depth) for x, length, depth in zip(*dips))
    joints = [v["defects.rail_joint." + k] for k in ("x", "gap", "dip_angle")]
    out.extend(d.RailJoint(x, gap, angle) for x, gap, angle in zip(*joints))
    voids = [v["defects.voided_sleeper." + k] for k in ("x", "gap")]
    out.extend(d.VoidedSleeper(x, gap) for x, gap in zip(*voids))
    return tuple(out)


def _check_defects(v):
    """Cross-check the ``defects.*`` arrays and where the defects sit (before any work)."""
    for kind, (required, optional) in _DEFECT_ARRAYS.items():
        names = ["defects.%s.%s" % (kind, k) for k in required]
        n = len(v[names[0]])
        for name in names[1:]:
            if len(v[name]) != n:
                raise ConfigError("%s has %d values: must have one per %s (%d)"
                                  % (name, len(v[name]), names[0], n))
        for k in optional:
            name = "defects.%s.%s" % (kind, k)
            if v[name] and len(v[name]) != n:
                raise ConfigError("%s has %d values: must be [] or one per %s (%d)"
                                  % (name, len(v[name]), names[0], n))
    try:
        found = _defects_from_values(v)
    except ValueError as exc:
        raise ConfigError("defects.%s" % exc) from None
    if not found:
        return
    from railvib_ros.track import defects as d
    bays = v["track.bay_lengths"]
    circ = sum(bays) if bays else v["track.n_bays"] * v["track.sleeper_spacing"]
    laps = v["simulation.laps"]
    for x in v["defects.voided_sleeper.x"]:
        lo, hi = -0.5 * (laps - 1) * circ, 0.5 * (laps - 1) * circ
        if not lo <= x < hi:
            raise ConfigError("defects.voided_sleeper.x = %r m must be in [%.4g, %.4g) m: half "
                              "a circumference inside both ends of the train centre's run "
                              "(simulation.laps = %d)" % (x, lo, hi, laps))
    impacts = [x for x in found if not isinstance(x, d.VoidedSleeper)]
    if impacts and v["vehicle.contact"] != "hertz":
        raise ConfigError("vehicle.contact = %r: defects need 'hertz' (loss of contact at an "
                          "impact)" % v["vehicle.contact"])
    rate, fs = v["defects.contact_sample_rate"], v["simulation.sample_rate"]
    q = round(rate / fs)
    if q < 1 or abs(q * fs - rate) > 1e-9 * rate:
        raise ConfigError("defects.contact_sample_rate = %r Hz must be an integer multiple of "
                          "simulation.sample_rate = %r Hz" % (rate, fs))
    # the axles of the train (a consist's, else the explicit ones); the circle and the laps
    # as configured (the run may size them up for a long train: a wider valid range)
    vehicle = _vehicle_of(v)
    try:
        d.check_defects(found, vehicle.n_axles, vehicle.wheel_radii, vehicle.span,
                        v["simulation.speed"], laps, circ)
    except ValueError as exc:
        raise ConfigError("defects.%s" % exc) from None


def _vehicle_of(v):
    """Return the VehicleParams of validated values ``v`` (as :meth:`Scenario.vehicle_params`)."""
    from railvib_ros.track.vehicle import VehicleParams
    cars = list(v.get("vehicle.consist") or ())
    if cars:
        return VehicleParams.consist(cars[0] if cars[0] in TRAIN_PRESETS else cars,
                                     name=v["vehicle.name"], contact=v["vehicle.contact"])
    return VehicleParams(name=v["vehicle.name"],
                         axle_positions=tuple(v["vehicle.axle_positions"]),
                         axle_loads=tuple(v["vehicle.axle_loads"]),
                         wheelset_mass=v["vehicle.wheelset_mass"],
                         contact_stiffness=v["vehicle.contact_stiffness"],
                         contact=v["vehicle.contact"], length=v["vehicle.length"])


def _cross_check_trigger(v):
    """Check the triggers (analyser's, monitor's) and the monitor's alarm levels.

    sta < lta, off < on, max_length > pre + post; alarm levels ascending.
    """
    for p in ("analyser.trigger.", "monitor.trigger."):
        t = {k: v[p + k] for k in ("sta", "lta", "on", "off", "pre", "post", "max_length")}
        if t["sta"] >= t["lta"]:
            raise ConfigError("%ssta = %r s: must be < %slta = %r s"
                              % (p, t["sta"], p, t["lta"]))
        if t["off"] >= t["on"]:
            raise ConfigError("%soff = %r: must be < %son = %r" % (p, t["off"], p, t["on"]))
        if t["max_length"] <= t["pre"] + t["post"]:
            raise ConfigError("%smax_length = %r s: must be > %spre + post = %r s"
                              % (p, t["max_length"], p, t["pre"] + t["post"]))
    levels = list(v["monitor.alarm_levels"])
    if any(b <= a for a, b in zip(levels, levels[1:])):
        raise ConfigError("monitor.alarm_levels = %r mm/s: must be ascending" % (levels,))


def _cross_check_site(v):
    """Instruments, digitiser, traffic and faults (railvib_ros.site.world)."""
    names = v["receivers.names"]
    for key in ("receivers.instrument", "site.stations"):
        if len(v[key]) not in ((0, 1, len(names)) if key == "receivers.instrument"
                               else (0, len(names))):
            raise ConfigError("%s has %d values: must be [], %sone per receiver (%d, "
                              "receivers.names)" % (key, len(v[key]), "one value or "
                                                    if key == "receivers.instrument" else "",
                                                    len(names)))
    # the digitiser's rate rules bind a scenario that runs a site (instruments, traffic or
    # faults configured); a pass-by scenario (railvib_predict, a campaign at another model
    # rate) never builds a digitiser, and railvib_site / the instruments node check the rate
    # again (instruments.Digitiser.check_input_rate) before any work
    uses_site = bool(v["receivers.instrument"] or v["traffic.times"] or v["faults.kinds"]
                     or v["traffic.mean_headway"] > 0 or v["site.duration"] > 0)
    rate, model = v["digitiser.sample_rate"], v["simulation.sample_rate"]
    q = model / rate
    if uses_site and (q < 1 or abs(q - round(q)) > 1e-9):
        raise ConfigError("digitiser.sample_rate = %r Hz: simulation.sample_rate = %r Hz must "
                          "be an integer multiple of it" % (rate, model))
    top = v["analysis.band_max"] * 10 ** 0.05
    if uses_site and top > 0.4 * rate:
        raise ConfigError("digitiser.sample_rate = %r Hz: its pass band (0.4 x rate = %g Hz)"
                          " must cover the upper edge %.1f Hz of analysis.band_max = %r Hz"
                          % (rate, 0.4 * rate, top, v["analysis.band_max"]))
    n = len(v["traffic.times"])
    if len(v["traffic.wheel_flats"]) not in (0, n):
        raise ConfigError("traffic.wheel_flats has %d values: must be [] or one per "
                          "traffic.times (%d)" % (len(v["traffic.wheel_flats"]), n))
    for key in ("traffic.vehicles", "traffic.speeds"):
        if len(v[key]) != n:
            raise ConfigError("%s has %d values: must have one per traffic.times (%d)"
                              % (key, len(v[key]), n))
    t = v["traffic.times"]
    if any(b < a for a, b in zip(t, t[1:])):
        raise ConfigError("traffic.times = %r s: must be non-decreasing" % (t,))
    mix, prob = v["traffic.mix"], v["traffic.mix_probabilities"]
    if len(prob) != len(mix) or not mix:
        raise ConfigError("traffic.mix_probabilities has %d values: must have one per "
                          "traffic.mix (%d, at least one)" % (len(prob), len(mix)))
    if abs(sum(prob) - 1.0) > 1e-6:
        raise ConfigError("traffic.mix_probabilities = %r: must sum to 1" % (prob,))
    lo_hi = v["traffic.speed_range"]
    if len(lo_hi) != 2 or not lo_hi[0] <= lo_hi[1]:
        raise ConfigError("traffic.speed_range = %r m/s: must be [low, high], low <= high"
                          % (lo_hi,))
    n = len(v["faults.kinds"])
    for key in ("faults.receivers", "faults.starts", "faults.durations", "faults.amplitudes"):
        if len(v[key]) != n:
            raise ConfigError("%s has %d values: must have one per faults.kinds (%d)"
                              % (key, len(v[key]), n))
    stations = list(v["site.stations"]) or ["S%02d" % i for i in range(len(names))]
    for i, r in enumerate(v["faults.receivers"]):
        if r not in names and r not in stations:
            raise ConfigError("faults.receivers[%d] = %r: must be one of receivers.names (%s) "
                              "or a station of site.stations (%s)"
                              % (i, r, ", ".join(names), ", ".join(sorted(set(stations)))))
    # amplitudes whose range the kind fixes (the other kinds' are checked where used)
    bounds = {"gain_drift": (-1.0, 1.0e3, "a relative sensitivity change, > -1 (the gain "
                             "stays positive)"),
              "clock_jump": (-1.0e6, 1.0e6, "s, |step| <= 1e6")}
    for i, (k, a) in enumerate(zip(v["faults.kinds"], v["faults.amplitudes"])):
        if k in bounds:
            lo, hi, what = bounds[k]
            if not (lo < a <= hi if k == "gain_drift" else lo <= a <= hi):
                raise ConfigError("faults.amplitudes[%d] = %r for a %s: must be %s"
                                  % (i, a, k, what))
