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
* ``events.csv``: ``kind,start,end,station,vehicle,speed_m_s`` (ISO 8601 UTC).
"""

from __future__ import annotations

import csv
import os
from pathlib import Path

import numpy as np

__all__ = ["require_obspy", "inventory", "data_stream", "truth_stream", "write_site",
           "response_from_message", "write_live", "block_start", "live_trace"]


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
    """Return the ObsPy ``Inventory`` of a :class:`railvib_ros.site.SiteRecord`."""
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
        t_first = np.full(total, np.nan)
        for m in msgs:
            a, n = m.first_sample, m.n_samples
            counts[a:a + n] = np.asarray(m.counts, dtype=np.int32).reshape(n, n_ch)
            valid[a:a + n] = np.frombuffer(bytes(m.valid), dtype=np.uint8).reshape(
                n, n_ch).astype(bool)
            t_first[a:a + n] = block_start(m) + np.arange(n) / fs
        for c, sid in enumerate(ids):
            for a, b in _runs(valid[:, c]):
                st.append(live_trace(sid, counts[a:b, c], fs, float(t_first[a])))
    paths = [out / "data.mseed", out / "stations.xml"]
    st.write(str(paths[0]), format="MSEED", encoding="STEIM2", reclen=4096)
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


def data_stream(record):
    """Return the ObsPy ``Stream`` of counts: one trace per contiguous run of samples."""
    require_obspy()
    from obspy import Stream, Trace, UTCDateTime
    start = UTCDateTime(record.start_time)
    d = record.digitised
    st = Stream()
    for c, ch in enumerate(record.channels):
        for a, b in _runs(record.valid[:, c]):
            tr = Trace(np.ascontiguousarray(d.counts[a:b, c], dtype=np.int32))
            tr.stats.network, tr.stats.station = ch.network, ch.station
            tr.stats.location, tr.stats.channel = ch.location, ch.channel
            tr.stats.sampling_rate = d.fs
            tr.stats.starttime = start + float(d.clock_times[a])
            st.append(tr)
    return st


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


SITE_FILES = ("data.mseed", "truth.mseed", "stations.xml", "events.csv")


def write_site(record, out_dir):
    """Write data.mseed, truth.mseed, stations.xml and events.csv; return their paths.

    All four are written into a temporary directory inside ``out_dir`` first; only when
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
        data_stream(record).write(str(new[0]), format="MSEED", encoding="STEIM2",
                                  reclen=4096)
        truth_stream(record).write(str(new[1]), format="MSEED", encoding="FLOAT64",
                                   reclen=4096)
        inventory(record).write(str(new[2]), format="STATIONXML", validate=False)
        with open(new[3], "w", newline="", encoding="utf-8") as f:
            w = csv.DictWriter(f, fieldnames=["kind", "start", "end", "station", "vehicle",
                                              "speed_m_s"])
            w.writeheader()
            for row in record.events():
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
