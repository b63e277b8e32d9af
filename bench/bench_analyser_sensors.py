"""Benchmark of the analyser's sensors input on site_demo: detection and band error.

Computes ``config/site_demo.yaml`` for ``--duration`` s offline (:func:`railvib_ros.site.world
.run_site`: the counts the recorders deliver and the ground truth before the transducers),
feeds each station's counts to :class:`railvib_ros.stream.monitor.StationMonitor` in
blocks of ``stream.block_length`` (what the analyser node does with ``sensors/raw``) and
reports:

* detection: per station the events and the ground-truth trains they overlap; every train
  must be found at every station exactly once, with no false event (an event overlapping
  no train) — the truth only labels the events;
* the band error: max |L_corrected − L_truth| over the one-third octave bands 8-100 Hz of
  every event (the corrected record and the truth over the same samples, rectangular,
  averaging time = the record), against the raw truth (GT) and against the truth limited
  to the correction's pass band (:func:`truth_in_passband`: the geophone does not record
  the motion below 0.5 Hz, which leaks into a quiet train's 8 Hz band through the
  rectangular window): target ≤ 0.5 dB against the latter;
* the cost: the monitor's CPU time per second of site (one station), and the same work
  done by ObsPy (``classic_sta_lta``, ``trigger_onset``, ``Trace.remove_response`` on
  the same records, as the reference; their events and corrected records must be equal to
  ours), as a ratio.

The machine's load (1-min average) is printed with the figures. ``--quick`` (CI): 80 s,
two trains.
"""

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

CONFIG = Path(__file__).resolve().parents[1] / "config" / "site_demo.yaml"
QUICK = {"traffic.times": [15.0, 50.0], "traffic.vehicles": ["passenger", "freight"],
         "traffic.speeds": [30.0, 22.0], "traffic.wheel_flats": [0.0, 0.0],
         "ground.table_max_distance": 100.0}         # single cars: the default reach


def _monitor(rec, c, spec, block):
    """Return (events, CPU s) of channel ``c``'s station fed in blocks of ``block``."""
    from railvib_ros.stream import monitor as mon
    d = rec.digitised
    ch = rec.channels[c]
    m = mon.StationMonitor(ch.station, [mon.StationChannel(ch.seed_id, ch.receiver,
                                                           ch.component, ch.response)],
                           d.fs, 0, spec)
    t = time.process_time()
    evs = []
    for k, a in enumerate(range(0, d.counts.shape[0], block)):
        evs += m.add(k, a, d.counts[a:a + block, c:c + 1], rec.valid[a:a + block, c:c + 1])[1]
    evs += m.finish()
    return evs, time.process_time() - t


class _Unity:
    """A response of 1 at every frequency (the deconvolution's other steps alone)."""

    @staticmethod
    def response(f):
        return np.ones(np.shape(f), dtype=complex)


def truth_in_passband(truth, fs, start, end):
    """Return the ground truth of samples [start, end) limited to the correction's pass band.

    The truth ``truth`` (n,) m/s through the steps of the instrument correction but the
    division by the response (:func:`railvib_ros.instruments.response.remove_response`
    with a response of 1: the same PAD s on each side, demean, taper, pre-filter
    0.25-0.5 Hz / 0.4-0.45 fs, cut). The geophone does not record the motion below
    0.5 Hz, and in a rectangular window the truth's (a few µm/s) leaks into the 8 Hz band
    of a quiet train (+1.8 dB at 8 m, site_demo's last train; with a Hann window the raw
    and limited truth have the same 8 Hz level).
    """
    from railvib_ros.instruments.response import remove_response
    from railvib_ros.stream import monitor as mon
    pad = int(round(mon.PAD * fs))
    a, b = max(0, start - pad), min(truth.shape[0], end + pad)
    return remove_response(truth[a:b], fs, _Unity(), pre_filt=mon.pre_filter(fs),
                           water_level=None)[start - a:end - a]


def _levels(v, fs, bands, t_rec):
    from railvib_ros.analysis import octave
    return octave.record_band_levels(v, fs, bands, t_rec, window="rectangular").levels[:, 0]


def _obspy_reference(rec, c, spec, events):
    """Run ObsPy's trigger and remove_response on the same counts; return (rel. diff, s)."""
    from obspy import Trace, UTCDateTime
    from obspy.signal.trigger import classic_sta_lta, trigger_onset
    from railvib_ros.io import seismo
    from railvib_ros.stream import monitor as mon
    d = rec.digitised
    ch = rec.channels[c]
    inv = seismo.inventory(rec)
    fs = d.fs
    t = time.process_time()
    x = d.counts[:, c].astype(float)
    cft = classic_sta_lta(x, int(round(spec.sta * fs)), int(round(spec.lta * fs)))
    max_len = int(round(spec.max_length * fs)) - int(round(spec.pre * fs)) \
        - int(round(spec.post * fs)) - 1
    pairs = trigger_onset(cft, spec.on, spec.off, max_len=max_len)
    pad = int(round(mon.PAD * fs))
    recs = []
    for ev in events:
        a, b = max(0, ev.start - pad), min(x.size, ev.end + pad)
        tr = Trace(d.counts[a:b, c].astype(np.int32))
        tr.stats.network, tr.stats.station = ch.network, ch.station
        tr.stats.location, tr.stats.channel = ch.location, ch.channel
        tr.stats.sampling_rate = fs
        tr.stats.starttime = UTCDateTime(rec.start_time) + a / fs
        tr.remove_response(inv, output="VEL", pre_filt=mon.pre_filter(fs),
                           water_level=mon.WATER_LEVEL)
        recs.append(tr.data[ev.start - a:ev.end - a])
    cost = time.process_time() - t
    assert [(e.on, e.off) for e in events] == [tuple(p) for p in np.asarray(pairs).tolist()], \
        "events differ from ObsPy's trigger_onset (merged triggers?)"
    diff = max(float(np.max(np.abs(e.velocity[:, 0] - r)) / np.max(np.abs(r)))
               for e, r in zip(events, recs))
    return diff, cost


def main(argv=None):
    """Run the benchmark; return 0 when every target is met."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="toy size for CI (80 s, 2 trains)")
    ap.add_argument("--duration", type=float, default=600.0, help="site duration, s")
    args = ap.parse_args(argv)
    from railvib_ros.site import world as site
    from railvib_ros.analysis import octave
    from railvib_ros.config import load_scenario
    from railvib_ros.stream import monitor as mon
    scn = load_scenario(CONFIG, QUICK if args.quick else None)
    duration = 80.0 if args.quick else args.duration
    spec = mon.TriggerSpec.from_values(scn.values)
    load0 = os.getloadavg()[0]
    t = time.perf_counter()
    rec = site.run_site(scn, duration)
    t_site = time.perf_counter() - t
    if rec.digitised.fs != rec.fs:
        # the events index the recorder's samples, the truth the model's
        print(f"digitiser.sample_rate = {rec.digitised.fs:g} Hz: must equal the model rate "
              f"{rec.fs:g} Hz for this comparison (no decimation stage)", file=sys.stderr)
        return 2
    bands = octave.third_octave_bands(8.0, 100.0)
    truths = {k: (int(round(tr.time * 1e9)), int(round(end * 1e9)))
              for k, (tr, end) in enumerate(zip(rec.trains, rec.train_ends))}
    ok = True
    worst, worst_raw, cost, ref_cost, ref_diff = 0.0, 0.0, 0.0, 0.0, 0.0
    try:
        import obspy  # noqa: F401
        have_obspy = True
    except ImportError:
        have_obspy = False
    for c, ch in enumerate(rec.channels):
        evs, dt = _monitor(rec, c, spec, scn.stream.block_length)
        cost += dt
        found = [mon.overlapping(e.start_ns, e.end_ns, truths) for e in evs]
        want = [[k] for k in range(len(rec.trains))]
        good = found == want
        ok &= good
        raw, lim = [], []
        for e in evs:
            t_rec = (e.end - e.start) / rec.fs
            lv = _levels(e.velocity[:, 0], rec.fs, bands, t_rec)
            raw.append(lv - _levels(rec.truth[e.start:e.end, c], rec.fs, bands, t_rec))
            lim.append(lv - _levels(truth_in_passband(rec.truth[:, c], rec.fs, e.start,
                                                      e.end), rec.fs, bands, t_rec))
        print(f"{ch.station}: {len(evs)} events, trains {found} "
              f"({'every train once, no false event' if good else 'MISSED/FALSE'})")
        for name, errs in (("GT", raw), ("GT in the pass band", lim)):
            e_all = np.abs(np.array(errs)).reshape(-1, len(bands.nominal))
            if e_all.size:
                k = np.unravel_index(int(np.argmax(e_all)), e_all.shape)
                print(f"  band error 8-100 Hz vs {name}: max {e_all.max():.3f} dB (event "
                      f"{k[0]}, {bands.nominal[k[1]]:g} Hz), mean {e_all.mean():.3f} dB, "
                      f"{int(np.sum(e_all > 0.5))} of {e_all.size} event bands > 0.5 dB")
        worst_raw = max([worst_raw] + [float(np.max(np.abs(x))) for x in raw])
        worst = max([worst] + [float(np.max(np.abs(x))) for x in lim])
        if have_obspy:
            d, rc = _obspy_reference(rec, c, spec, evs)
            ref_diff, ref_cost = max(ref_diff, d), ref_cost + rc
    ok &= worst <= 0.5
    n = len(rec.channels)
    print(f"site_demo {duration:g} s, {len(rec.trains)} trains, {n} stations (run_site "
          f"{t_site:.1f} s); load {load0:.2f} -> {os.getloadavg()[0]:.2f} (1-min average, "
          f"{os.cpu_count()} cores)")
    print(f"band error max vs GT {worst_raw:.3f} dB; vs GT in the correction's pass band "
          f"{worst:.3f} dB (target <= 0.5): {'ok' if worst <= 0.5 else 'FAILED'}")
    print(f"monitor CPU {cost / n / duration * 1e3:.3f} ms per s of site per station "
          f"({duration * n / max(cost, 1e-9):.0f}x real time per station)")
    if have_obspy:
        print(f"ObsPy reference (classic_sta_lta + trigger_onset + remove_response on the "
              f"events): {ref_cost / n / duration * 1e3:.3f} ms per s per station; ratio "
              f"ours/ObsPy {cost / max(ref_cost, 1e-9):.2f}; corrected records equal to "
              f"{ref_diff:.1e} (relative)")
        ok &= ref_diff < 1e-9
    print("all targets met" if ok else "FAILED")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
