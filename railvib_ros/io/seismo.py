"""Seismology formats of a site: miniSEED, StationXML, events CSV (ObsPy, ``seismo`` extra).

The StationXML response of each channel is a serialisation of its
:class:`railvib_ros.instruments.Response` stage chain: stage 1 the sensor's poles and zeros
(``LAPLACE (RADIANS/SECOND)``, A0 at the normalisation frequency, M/S → V), stage 2 the
digitiser's gain (V → COUNTS, a digital stage without coefficients), stage 3 (when the
digitiser decimates) the FIR (COUNTS → COUNTS, decimation factor, delay = correction: the
recorder corrects its linear-phase delay). The instrument sensitivity is the product the
stages give at the normalisation frequency.

Files (:func:`write_site`):

* ``data.mseed``: counts (int32, Steim-2), one trace per contiguous run of delivered samples
  (a dropout is a gap), starttime = the recorder's clock reading of the first sample;
* ``truth.mseed``: the ground velocity before the transducer, m/s (float64), location ``GT``,
  at the model rate, true time;
* ``stations.xml``: network, stations (local track-frame position in the description: the
  site has no geodetic coordinates, latitude/longitude are 0), channels with their azimuth
  (degrees clockwise from north) and dip (degrees down from the horizontal, SEED: −90 =
  vertical up, the Z channel; 0 = horizontal) and the full response; the three channels of
  a triaxial sensor in one station;
* ``truth.csv``: per train and receiver the standards' assessment of the ground truth
  (:mod:`railvib_ros.analysis.exceedance`: KB_Fmax, PPV and its frequency, VdB, the alarm level);
* ``events.csv``: the ground truth, a row per fact and channel, columns
  :data:`EVENT_COLUMNS` (the first six as before: old readers keep working):

  ``kind``
      ``train``, ``impact``, ``clipped`` or a fault kind
      (:data:`railvib_ros.instruments.FAULT_KINDS`: ``dropout``, ``spike``, ``dead``,
      ``stuck``, ``hum``, ``polarity``, ``misorientation``, ``clock_jump``, ``gain_drift``);
  ``start``, ``end``
      ISO 8601 UTC, µs; site (true) time, except ``clipped`` rows: the recorder's stamps;
  ``station``
      station code; ``vehicle``, ``speed_m_s``: the train's (train and impact rows);
  ``channel``
      SEED id ``NET.STA.LOC.CHA`` of the channel the row is about;
  ``amplitude``, ``unit``
      a fault's amplitude and its unit (``fraction of full scale`` spike, ``V`` hum,
      ``deg`` misorientation, ``s`` clock_jump, ``relative`` gain_drift); empty otherwise;
  ``detail``
      free text: hum's frequency, the count a stuck channel holds, a dead one's noise.

miniSEED quality flags of ``data.mseed`` (what the recorder knows; fixed header, per
record, :func:`data_flags` per trace, read back by ``obspy.io.mseed.util.get_flags``): *amplifier
saturation* and *digitizer clipping* on the records holding a clipped sample; *missing/padded
data present* on the records either side of a dropout; *clock locked* on every record but
those while a clock fault (``clock_jump``) acts; blockette 1001's *timing quality* per trace
(:func:`timing_quality`: 100 while locked). A constant clock offset or drift
(``digitiser.clock_offset``, ``drift_ppm``) is an error the recorder does not know of: it
leaves the flags alone (a monitor has to find it). A live recording (:func:`write_live`,
``railvib_record --mseed``) carries the same flags, from what each SensorRaw block tells
(``valid``, ``clipped``, ``clock_state``, ``timing_quality``).
"""

from __future__ import annotations

import csv
import os
from pathlib import Path

import numpy as np

__all__ = ["require_obspy", "inventory", "data_stream", "truth_stream", "write_site",
           "response_from_message", "write_live", "EVENT_COLUMNS", "data_flags",
           "timing_quality", "block_start", "live_trace"]

#: the columns of events.csv, in order (the module's description)
EVENT_COLUMNS = ("kind", "start", "end", "station", "vehicle", "speed_m_s", "channel",
                 "amplitude", "unit", "detail")


def require_obspy():
    """Import and return :mod:`obspy`, or raise ImportError naming the extra."""
    try:
        import obspy
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError("the seismology formats need ObsPy: pip install "
                          "'railvib_ros[seismo]'") from exc
    return obspy


def _obspy_response(resp, input_rate):
    from obspy.core.inventory.response import (CoefficientsTypeResponseStage,
                                               FIRResponseStage, InstrumentSensitivity,
                                               PolesZerosResponseStage, Response)
    from railvib_ros import instruments as ins
    stages = []
    rate = float(input_rate)
    for i, st in enumerate(resp.stages, start=1):
        if isinstance(st, ins.PolesZerosStage):
            stages.append(PolesZerosResponseStage(
                i, st.stage_gain, st.normalization_frequency, st.input_units,
                st.output_units, pz_transfer_function_type="LAPLACE (RADIANS/SECOND)",
                normalization_frequency=st.normalization_frequency,
                zeros=list(st.zeros), poles=list(st.poles),
                normalization_factor=st.normalization_factor))
        elif isinstance(st, ins.GainStage):
            stages.append(CoefficientsTypeResponseStage(
                i, st.stage_gain, resp.sensitivity_frequency, st.input_units,
                st.output_units, cf_transfer_function_type="DIGITAL", numerator=[],
                denominator=[], decimation_input_sample_rate=rate, decimation_factor=1,
                decimation_offset=0, decimation_delay=0.0, decimation_correction=0.0))
        else:
            stages.append(FIRResponseStage(
                i, st.stage_gain, resp.sensitivity_frequency, st.input_units,
                st.output_units, symmetry="NONE", coefficients=list(st.coefficients),
                decimation_input_sample_rate=st.input_rate,
                decimation_factor=st.decimation_factor, decimation_offset=0,
                decimation_delay=st.delay, decimation_correction=st.delay))
            rate = st.input_rate / st.decimation_factor
    sens = InstrumentSensitivity(resp.sensitivity, resp.sensitivity_frequency, "M/S",
                                 "COUNTS", input_units_description="velocity in m/s",
                                 output_units_description="digital counts")
    return Response(instrument_sensitivity=sens, response_stages=stages)


def inventory(record):
    """Return the ObsPy ``Inventory`` of a :class:`railvib_ros.site.world.SiteRecord`."""
    entries = [(ch.seed_id, ch.receiver,
                f"receiver {ch.receiver}: x = {ch.x:g} m, y = {ch.y:g} m (track frame); "
                f"component {ch.component}; sensor {ch.sensor!r}", ch.digitiser.sample_rate,
                ch.response, record.fs, ch.azimuth, ch.dip)
               for ch in record.channels]
    return _inventory(entries, record.start_time,
                      f"railvib_ros virtual site {record.scenario.name}")


def _inventory(entries, start_time, description):
    """Return the Inventory of channel entries (one Station per station code).

    Entries: ``(seed id, receiver, description, rate, Response, model rate[, azimuth,
    dip])``, azimuth and dip in degrees, SEED convention (default 0, −90: vertical, up).

    The channels of one station (a triaxial sensor's three) share one ``Station``.
    """
    require_obspy()
    from obspy import UTCDateTime
    from obspy.core.inventory import Channel, Inventory, Network, Site, Station
    start = UTCDateTime(start_time)
    stations = {}
    for sid, receiver, desc, rate, resp, model_rate, *orient in entries:
        azimuth, dip = orient or (0.0, -90.0)
        net, sta, loc, cha_code = sid.split(".")
        cha = Channel(cha_code, loc, latitude=0.0, longitude=0.0, elevation=0.0,
                      depth=0.0, azimuth=float(azimuth), dip=float(dip), sample_rate=rate,
                      start_date=start, response=_obspy_response(resp, model_rate),
                      description=desc[:250])
        if sta in stations:
            stations[sta].channels.append(cha)
            continue
        stations[sta] = Station(sta, latitude=0.0, longitude=0.0, elevation=0.0,
                                channels=[cha], start_date=start,
                                site=Site(name=receiver, description=desc[:250]))
    stations = list(stations.values())
    network = Network(entries[0][0].split(".")[0], stations=stations, start_date=start,
                      description=description)
    return Inventory(networks=[network], source="railvib_ros")


def response_from_message(r):
    """Return ``(Response, model rate)`` from a ``railvib_ros/ChannelResponse`` message."""
    from railvib_ros import instruments as ins
    pz = ins.PolesZerosStage(
        tuple(complex(a, b) for a, b in zip(r.zeros_real, r.zeros_imag)),
        tuple(complex(a, b) for a, b in zip(r.poles_real, r.poles_imag)),
        float(r.normalization_factor), float(r.normalization_frequency),
        float(r.sensor_gain))
    stages = [pz, ins.GainStage(float(r.digitiser_gain))]
    q = int(r.decimation_factor)
    model_rate = float(r.sample_rate) * q
    if q > 1:
        h = tuple(float(x) for x in r.fir_coefficients)
        stages.append(ins.FIRStage(h, model_rate, q, (len(h) - 1) / 2.0 / model_rate))
    return ins.Response(tuple(stages), float(r.sensitivity_frequency)), model_rate


def write_live(out_dir, infos, raw):
    """Write a live recording as ``DIR/data.mseed`` and ``DIR/stations.xml``; return paths.

    Parameters
    ----------
    infos : railvib_ros/SensorInfo message, or a sequence of them
        One per station (each recorder publishes its own channels); a channel described
        twice takes its last description.
    raw : sequence of railvib_ros/SensorRaw messages
        Of any stations, in any order: each station's blocks (the same ``channel_ids``)
        are placed by their ``first_sample``; a trace per contiguous run of delivered
        samples, starting at the recorder's stamp of its block plus its offset in the block.
        The quality flags the blocks tell (:func:`data_flags`): saturation where
        ``clipped``, missing/padded data either side of a run; "clock locked" and
        blockette 1001's timing quality from each block's ``clock_state`` and
        ``timing_quality`` (none where ``CLOCK_UNKNOWN``). A run is cut where the clock's
        state or quality changes from one block to the next (a trace has one, as
        :func:`data_stream`'s), the new trace starting at its block's stamp (a clock jump's
        step is there).
    """
    require_obspy()
    from obspy import Stream, UTCDateTime
    infos = [infos] if hasattr(infos, "channels") else list(infos)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    groups = {}
    for m in raw:
        groups.setdefault(tuple(m.channel_ids), []).append(m)
    st = Stream()
    for ids, msgs in sorted(groups.items()):
        msgs = sorted(msgs, key=lambda m: m.first_sample)
        n_ch = len(ids)
        fs = float(msgs[0].sample_rate)
        total = max(m.first_sample + m.n_samples for m in msgs)
        counts = np.zeros((total, n_ch), dtype=np.int32)
        valid = np.zeros((total, n_ch), dtype=bool)
        clipped = np.zeros((total, n_ch), dtype=bool)
        t_first = np.full(total, np.nan)
        clock = np.zeros((total, 2), dtype=np.int64)       # (clock_state, timing_quality)
        for m in msgs:
            a, n = m.first_sample, m.n_samples
            counts[a:a + n] = np.asarray(m.counts, dtype=np.int32).reshape(n, n_ch)
            valid[a:a + n] = np.frombuffer(bytes(m.valid), dtype=np.uint8).reshape(
                n, n_ch).astype(bool)
            if len(m.clipped) == n * n_ch:
                clipped[a:a + n] = np.frombuffer(bytes(m.clipped), dtype=np.uint8).reshape(
                    n, n_ch).astype(bool)
            t_first[a:a + n] = block_start(m) + np.arange(n) / fs
            clock[a:a + n] = (int(getattr(m, "clock_state", 0)),
                              int(getattr(m, "timing_quality", 0)))
        cut = np.flatnonzero(np.any(np.diff(clock, axis=0) != 0, axis=1)) + 1
        for c, sid in enumerate(ids):
            for a0, b0 in _runs(valid[:, c]):
                inner = [int(k) for k in cut if a0 < k < b0]
                for a, b in zip([a0, *inner], [*inner, b0]):
                    st.append(_live_flagged(sid, counts[a:b, c], fs, float(t_first[a]),
                                            clipped[a:b, c], a > 0 and not valid[a - 1, c],
                                            b < total and not valid[b, c], clock[a]))
    paths = [out / "data.mseed", out / "stations.xml"]
    import tempfile
    with tempfile.TemporaryDirectory(dir=out, prefix=".railvib_record-") as tmp:
        _write_flagged(st, paths[0], tmp)
    described = {}
    for info in infos:
        for r in info.channels:
            described[r.channel_id] = r
    entries = []
    for r in described.values():
        resp, model_rate = response_from_message(r)
        entries.append((r.channel_id, r.receiver_name, f"receiver {r.receiver_name}; "
                        f"sensor {r.sensor}", float(r.sample_rate), resp, model_rate,
                        float(r.azimuth), float(r.dip)))
    info = infos[0]
    start = UTCDateTime(info.header.stamp.sec + 1e-9 * info.header.stamp.nanosec)
    _inventory(entries, str(start), f"railvib_ros live site {info.config_digest}").write(
        str(paths[1]), format="STATIONXML", validate=False)
    return paths


def _live_flagged(sid, counts, fs, t0, clipped, gap_before, gap_after, clock):
    """Return the live trace of one run with its flags (:func:`write_live`).

    ``clock``: the run's ``(clock_state, timing_quality)`` (SensorRaw's constants: 0
    unknown, 1 locked, 2 unlocked).
    """
    from obspy.core import AttribDict
    tr = live_trace(sid, counts, fs, t0)
    stamps = tr.stats.starttime.timestamp + np.arange(counts.size) / fs
    state, quality = int(clock[0]), int(clock[1])
    tr.stats.railvib_flags = _quality(stamps, clipped, gap_before, gap_after,
                                      None if state == 0 else state == 1)
    if state != 0:
        tr.stats.mseed = AttribDict(blkt1001=AttribDict(timing_quality=quality))
    return tr


def block_start(m):
    """Seconds since 1970 (UTC) of a SensorRaw block's first sample: the recorder's stamp."""
    return m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec


def live_trace(seed_id, counts, fs, t0):
    """Return the int32 ObsPy Trace of ``counts`` of channel ``seed_id`` from ``t0`` (s).

    The one mapping of live counts to traces: :func:`write_live` and the SeedLink server
    (:mod:`railvib_ros.io.seedlink`) both use it, so they serve the same samples and times.
    """
    from obspy import Trace, UTCDateTime
    net, sta, loc, cha = seed_id.split(".")
    tr = Trace(np.ascontiguousarray(counts, dtype=np.int32))
    tr.stats.network, tr.stats.station = net, sta
    tr.stats.location, tr.stats.channel = loc, cha
    tr.stats.sampling_rate = fs
    tr.stats.starttime = UTCDateTime(float(t0))
    return tr


def _runs(mask):
    """(start, stop) index pairs of the True runs of a 1-D boolean mask."""
    m = np.concatenate([[False], mask, [False]]).astype(np.int8)
    d = np.diff(m)
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


def timing_quality(error):
    """Return blockette 1001's timing quality (0 ... 100 %) of a clock ``error`` s off.

    SEED leaves the scale to the vendor; here 100 − 20·lg(|error|/1 µs), within [0, 100]:
    100 within a µs (a locked GPS clock), 40 at 1 ms, 0 from 0.1 s.
    """
    e = max(abs(float(error)), 1e-6)
    return int(round(min(100.0, max(0.0, 100.0 - 20.0 * np.log10(e / 1e-6)))))


def _stamps(record, c):
    """Return the recorder's stamps of channel ``c``: its clock plus the clock jumps acting."""
    from railvib_ros import instruments as ins
    d = record.digitised
    return d.clock_times + ins.clock_steps(record.faults, d.true_times, c)


def _clock_faults(record, c):
    """Return (n,) bool: whether a clock fault acts on channel ``c``'s recorder."""
    from railvib_ros import instruments as ins
    return ins.clock_unlocked(record.faults, record.digitised.true_times, c)


def data_stream(record):
    """Return the ObsPy ``Stream`` of counts: one trace per contiguous run of samples.

    A run ends at a dropout and where a clock fault starts or ends (the stamps step);
    each trace's ``stats.mseed.blkt1001.timing_quality`` is :func:`timing_quality` of the
    clock jump acting on it (100 without).
    """
    require_obspy()
    from obspy import Stream, Trace, UTCDateTime
    from obspy.core import AttribDict
    start = UTCDateTime(record.start_time)
    d = record.digitised
    st = Stream()
    for c, ch in enumerate(record.channels):
        from railvib_ros import instruments as ins
        step = ins.clock_steps(record.faults, d.true_times, c)   # exact: no round-off
        stamps, unlocked = d.clock_times + step, _clock_faults(record, c)
        for a0, b0 in _runs(record.valid[:, c]):
            cut = np.flatnonzero((np.diff(step[a0:b0]) != 0)
                                 | (np.diff(unlocked[a0:b0]) != 0)) + 1 + a0
            for a, b in zip([a0, *cut], [*cut, b0]):
                tr = Trace(np.ascontiguousarray(d.counts[a:b, c], dtype=np.int32))
                tr.stats.network, tr.stats.station = ch.network, ch.station
                tr.stats.location, tr.stats.channel = ch.location, ch.channel
                tr.stats.sampling_rate = d.fs
                tr.stats.starttime = start + float(stamps[a])
                tq = timing_quality(step[a]) if unlocked[a] else 100
                tr.stats.mseed = AttribDict(blkt1001=AttribDict(timing_quality=tq))
                tr.stats.railvib_samples = (c, int(a), int(b))    # for _write_data
                st.append(tr)
    return st


def _quality(stamps, clipped, gap_before, gap_after, locked):
    """Return the fixed-header flags of one trace (``set_flags_in_fixed_headers``' form).

    ``stamps`` (n,) s since the epoch, ``clipped`` (n,) bool; ``gap_before``/``gap_after``:
    samples are missing just before / after it; ``locked``: the clock's state (None:
    unknown, no flag written). See :func:`data_flags`.
    """
    from obspy import UTCDateTime
    clip = []
    for i, j in _runs(clipped):
        if clip and stamps[i] - clip[-1][1] <= 1.0:       # within a record: one window
            clip[-1][1] = stamps[j - 1]
        else:
            clip.append([stamps[i], stamps[j - 1]])
    clip = [(UTCDateTime(float(x)), UTCDateTime(float(y))) for x, y in clip]
    padded = [(UTCDateTime(float(stamps[i])),) * 2
              for i, on in ((0, gap_before), (len(stamps) - 1, gap_after)) if on]
    qual = {}
    if clip:
        qual = {"amplifier_sat_detected": {"DURATION": clip},
                "digitizer_clipping_detected": {"DURATION": clip}}
    if padded:
        qual["missing_padded_data_present"] = {"DURATION": padded}
    flags = {} if locked is None else {"io_clock_flags": {"clock_locked": bool(locked)}}
    if qual:
        flags["data_qual_flags"] = qual
    return flags


def data_flags(record, c, a, b):
    """Return the fixed-header flags of samples [a, b) of channel ``c`` (one trace).

    In ``obspy.io.mseed.util.set_flags_in_fixed_headers``' form, windows in the
    recorder's stamps (UTCDateTime); a record overlapping a window gets the flag:
    ``data_qual_flags`` ``amplifier_sat_detected`` and ``digitizer_clipping_detected`` over
    the runs of clipped samples (runs within 1 s joined), ``missing_padded_data_present`` on
    the first sample after and the last before a dropout; ``io_clock_flags``
    ``clock_locked`` unless a clock fault acts (a trace never straddles one's edge).
    """
    from obspy import UTCDateTime
    t0 = UTCDateTime(record.start_time).timestamp
    valid = record.valid[:, c]
    return _quality(t0 + _stamps(record, c)[a:b], record.digitised.clipped[a:b, c],
                    a > 0 and not valid[a - 1], b < valid.size and not valid[b],
                    not _clock_faults(record, c)[a])


def _write_flagged(stream, path, tmp):
    """Write ``stream`` (Steim-2, 4096-byte records), each trace with its quality flags.

    A trace's ``stats.railvib_flags`` (:func:`_quality`) set in its records by
    ``set_flags_in_fixed_headers``, trace by trace (two traces of a channel may overlap in
    time, after a clock jump: a time window alone could not tell their records apart).
    """
    from obspy.io.mseed.util import set_flags_in_fixed_headers
    part = Path(tmp) / "trace.mseed"
    with open(path, "wb") as out:
        for tr in stream:
            flags = tr.stats.pop("railvib_flags", {})
            tr.write(str(part), format="MSEED", encoding="STEIM2", reclen=4096)
            if flags:
                set_flags_in_fixed_headers(str(part), {"...": flags})
            out.write(part.read_bytes())
    if part.exists():
        part.unlink()


def _write_data(record, path, tmp):
    """Write data.mseed with each trace's quality flags (:func:`data_flags`)."""
    st = data_stream(record)
    for tr in st:
        c, a, b = tr.stats.pop("railvib_samples")
        tr.stats.railvib_flags = data_flags(record, c, a, b)
    _write_flagged(st, path, tmp)


def truth_stream(record):
    """Return the ObsPy ``Stream`` of the ground truth velocity (m/s), location ``GT``."""
    require_obspy()
    from obspy import Stream, Trace, UTCDateTime
    start = UTCDateTime(record.start_time)
    st = Stream()
    for c, ch in enumerate(record.channels):
        tr = Trace(np.ascontiguousarray(record.truth[:, c], dtype=np.float64))
        tr.stats.network, tr.stats.station = ch.network, ch.station
        tr.stats.location, tr.stats.channel = "GT", ch.channel
        tr.stats.sampling_rate = record.fs
        tr.stats.starttime = start
        st.append(tr)
    return st


SITE_FILES = ("data.mseed", "truth.mseed", "stations.xml", "events.csv", "truth.csv")


def write_site(record, out_dir):
    """Write data.mseed, truth.mseed, stations.xml, events.csv, truth.csv; return their paths.

    All five are written into a temporary directory inside ``out_dir`` first; only when
    every one is complete are the old ones removed and the new ones renamed into place. A
    run killed while writing leaves the old set as it was (and a hidden ``.railvib_site-*``
    directory), never a new data.mseed beside the old truth.
    """
    import shutil
    import tempfile
    require_obspy()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=".railvib_site-", dir=out))
    try:
        new = [tmp / name for name in SITE_FILES]
        _write_data(record, new[0], tmp)
        truth_stream(record).write(str(new[1]), format="MSEED", encoding="FLOAT64",
                                   reclen=4096)
        inventory(record).write(str(new[2]), format="STATIONXML", validate=False)
        with open(new[3], "w", newline="", encoding="utf-8") as f:
            w = csv.DictWriter(f, fieldnames=list(EVENT_COLUMNS))
            w.writeheader()
            for row in record.events():
                w.writerow(row)
        from railvib_ros.analysis.exceedance import TRUTH_COLUMNS, train_assessments
        with open(new[4], "w", newline="", encoding="utf-8") as f:
            w = csv.DictWriter(f, fieldnames=list(TRUTH_COLUMNS))
            w.writeheader()
            for row in train_assessments(record):
                w.writerow(row)
        paths = [out / name for name in SITE_FILES]
        for p in paths:                       # the old set goes only now, all of it
            if p.exists() or p.is_symlink():
                p.unlink()
        for src, dst in zip(new, paths):
            os.replace(src, dst)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return paths


#: the most bytes railvib_site may hold for a site: it computes the whole record in
#: memory (model-rate truth, counts, flags and two time bases per channel, ~48 bytes per
#: sample and channel with the intermediate arrays)
SITE_BYTES_PER_SAMPLE = 48


def check_site_memory(scenario, duration, limit=None):
    """Raise ValueError (naming ``--duration``) if a site would not fit in memory.

    The estimate: ``duration`` × the model rate × channels × :data:`SITE_BYTES_PER_SAMPLE`;
    ``limit`` bytes default half the machine's physical memory.
    """
    if limit is None:
        try:
            limit = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE") // 2
        except (ValueError, OSError, AttributeError):
            limit = 4 << 30
    n_ch = len(scenario.receivers.names) * len(scenario.receivers.components)
    need = float(duration) * scenario.sample_rate * n_ch * SITE_BYTES_PER_SAMPLE
    if need > limit:
        longest = limit / (scenario.sample_rate * n_ch * SITE_BYTES_PER_SAMPLE)
        raise ValueError(f"--duration = {duration:g} s needs about {need / 2**30:.3g} GiB "
                         f"in memory, more than the {limit / 2**30:.3g} GiB allowed (half "
                         f"this machine's memory): at most {longest:.0f} s with "
                         f"{n_ch} channels at {scenario.sample_rate:g} Hz")
