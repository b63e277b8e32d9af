"""Campaigns on Dask (railvib_campaign): items, outputs, resume, lost workers, bad input.

The items are cheap on purpose (one excitation, two laps, two receivers, 500 Hz, ground to
100 Hz: ~0.5 s each once the ground response is cached) so that the module runs in well
under a minute; the physics is that of ``railvib_predict``, which is the reference.
"""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

pytest.importorskip("distributed")
pd = pytest.importorskip("pandas")

from railvib_ros.campaign import items as campaign  # noqa: E402
from railvib_ros.campaign.runner import local_cluster, run_campaign  # noqa: E402
from railvib_ros.cli.campaign import main  # noqa: E402

BASE = {
    "analysis.excitations": ["total"], "analysis.band_max": 63.0,
    "simulation.laps": 2, "simulation.sample_rate": 500.0, "track.n_bays": 40,
    "ground.table_max_frequency": 100.0,
    "receivers.names": ["g00", "g08"], "receivers.x": [0.0, 0.0],
    "receivers.y": [0.0, 8.0], "receivers.z": [0.0, 0.0],
}
SPEC = {
    "grid": {"unevenness.seed": {"range": [1, 4]}, "track.pad_stiffness": [1.0e8, 2.1e8]},
    "random": {"n": 2, "seed": 7, "simulation.speed": {"uniform": [20.0, 40.0]}},
}


@pytest.fixture(scope="module")
def base_file(tmp_path_factory):
    """Write the cheap base scenario as a ROS parameters file (what a user would write)."""
    from railvib_ros.config import load_scenario
    path = tmp_path_factory.mktemp("base") / "cheap.yaml"
    path.write_text(load_scenario("soft_passenger", BASE).to_yaml(), encoding="utf-8")
    return str(path)


@pytest.fixture(scope="module")
def spec(base_file):
    """Parse the 12-item spec: 3 seeds x 2 pad stiffnesses (grid) x 2 random speeds."""
    return campaign.load_spec(dict(SPEC, base=base_file))


@pytest.fixture(scope="module")
def client2():
    """Start a LocalCluster of 2 worker processes, shared by the module's tests."""
    from distributed import Client
    cluster = local_cluster(2)
    client = Client(cluster)
    yield client
    client.close()
    cluster.close()


def _run(client, spec, out, **kw):
    items, _ = campaign.expand(spec)
    stats = run_campaign(client, spec, items, out, **kw)
    campaign.write_tables(out, spec, items, stats["failures"])
    return items, stats


@pytest.fixture(scope="module")
def done2(client2, spec, tmp_path_factory):
    """Run the 12-item campaign once on 2 workers."""
    out = tmp_path_factory.mktemp("c2")
    items, stats = _run(client2, spec, out)
    return out, items, stats


def test_spec_expands_to_the_full_factorial_with_seeded_draws(spec):
    """3 x 2 grid points x 2 draws = 12 items; draws = numpy's default_rng(7), in order."""
    items, dup = campaign.expand(spec)
    assert len(items) == 12 and dup == 0
    speeds = np.random.default_rng(7).uniform(20.0, 40.0, 2)   # the documented generator
    got = {(d["unevenness.seed"], d["track.pad_stiffness"], d["simulation.speed"])
           for d in (dict(it.labels) for it in items)}
    want = {(s, k, float(v)) for s in (1, 2, 3) for k in (1.0e8, 2.1e8) for v in speeds}
    assert got == want
    assert len({it.geometry for it in items}) == 1    # one ground response for all


def _assessment_columns_equal(row, ev, names):
    """Check that the ``assessment.<field>.<receiver>`` columns of a row equal an Evaluation."""
    r = ev.assessment
    want = {"kb_fmax": r.kb_fmax, "kb_fti_max": np.max(r.kb_fti, axis=0), "kb_ftm": r.kb_ftm,
            "kb_ftr": ev.kb_ftr, "ppv": r.ppv, "dominant_frequency": r.dominant_frequency,
            "dominant_frequency_fft": r.dominant_frequency_fft,
            "din4150_3_line": r.din4150_3_line, "vdb": r.vdb, "vdv_b": r.vdv_b,
            "a_w_rms": r.a_w_rms}
    assert {f"assessment.{k}.{n}" for k in campaign.ASSESSMENT_FIELDS for n in names} \
        <= set(row.index)
    for j, name in enumerate(names):
        for k, x in want.items():
            # the velocities differ by ~1e-10 of the peak (thread count, see above); the
            # metrics are smooth in them (filters, maxima, rms), so 1e-6 is ample
            assert row[f"assessment.{k}.{name}"] == pytest.approx(float(x[j]), rel=1e-6,
                                                                  nan_ok=True), k
        assert bool(row[f"assessment.din4150_3_ok.{name}"]) == bool(r.din4150_3_ok[j])
        assert bool(row[f"assessment.fta_ok.{name}"]) == bool(ev.fta_ok[j])
        assert row[f"assessment.level.{name}"] == ("OK", "WARN", "ERROR")[ev.level[j]]


def test_items_parquet_has_no_index_column_and_says_each_unit(done2):
    """An outside reader (pyarrow, no pandas metadata) sees no stray index and every unit.

    The units are those documented for the metrics and ASSESSMENT_FIELDS (SI; KB values
    dimensionless "1"); text and flag columns carry an empty unit.
    """
    import pyarrow.parquet as pq
    out, items, _ = done2
    schema = pq.read_schema(out / "items.parquet")
    names = schema.names
    assert not [n for n in names if n == "index" or n.startswith("__index_level")], names
    assert pq.read_table(out / "items.parquet").num_rows == len(items)
    want = {"overall_db": "dB re 1e-9 m/s", "peak_particle_velocity": "m/s",
            "rms_velocity": "m/s", "max_running_rms": "m/s", "max_level": "dB re 1e-9 m/s",
            "vibration_dose_value": "m s^-1.75", "seconds": "s", "cpu_seconds": "s",
            "assessment.kb_fmax": "1", "assessment.ppv": "m/s",
            "assessment.dominant_frequency": "Hz", "assessment.din4150_3_line": "m/s",
            "assessment.vdv_b": "m s^-1.75", "assessment.a_w_rms": "m/s^2",
            "assessment.vdb": "dB re 1 uin/s", "assessment.level": "",
            "assessment.fta_ok": "", "status": "", "digest": "",
            "simulation.speed": "m/s", "track.pad_stiffness": "N/m"}
    seen = set()
    for name in names:
        meta = schema.field(name).metadata or {}
        assert b"unit" in meta, name
        for key, unit in want.items():
            if name == key or name.startswith(key + "."):
                assert meta[b"unit"].decode() == unit, name
                seen.add(key)
    assert seen == set(want), set(want) - seen


def test_twelve_items_on_two_workers_equal_predict(done2, spec):
    """12 rows, labels, unique digests; two items drawn at random equal railvib_predict."""
    out, items, stats = done2
    assert stats["computed"] == 12 and not stats["failures"]
    tab = pd.read_parquet(out / "items.parquet")
    assert len(tab) == 12 and set(tab["status"]) == {"done"}
    for name in spec.axes:
        assert name in tab.columns
    assert tab["digest"].is_unique
    for it, (_, row) in zip(items, tab.iterrows()):
        for name, value in it.labels:
            assert row[name] == value
    bands = pd.read_parquet(out / "bands.parquet")
    from railvib_ros.analysis import assessment
    from railvib_ros.chain import prediction
    from railvib_ros.io.results import BANDS_COLUMNS
    assert list(bands.columns) == ["digest", *BANDS_COLUMNS]
    rng = np.random.default_rng()
    for k in rng.choice(len(items), 2, replace=False):
        it = items[k]
        pred = prediction.predict(spec.base, dict(it.labels))    # the independent route
        assert pred.digest == it.digest
        mine = bands[bands["digest"] == it.digest]
        ref = list(pred.rows())
        assert len(mine) == len(ref)
        # same computation in another process, through NPZ and parquet (float64 kept)
        np.testing.assert_allclose(mine["level_db"], [r[4] for r in ref], rtol=0, atol=1e-6)
        got = campaign.read_item(out, it.digest, velocity=True)["velocity"]["total"]
        # Dask workers run BLAS/OpenMP single-threaded, this process may not: sums in
        # another order, rounding ~1e-10 of the peak (bit-identity between workers is
        # tested below)
        v = pred.velocity["total"]
        np.testing.assert_allclose(got, v, rtol=0, atol=1e-9 * np.max(np.abs(v)))
        row = tab[tab["digest"] == it.digest].iloc[0]
        lv = pred.bands["total"].levels
        overall = 10 * np.log10(np.sum(10 ** (lv / 10), axis=0))   # energy sum of the bands
        for j, name in enumerate(pred.receivers.names):
            assert row[f"overall_db.{name}"] == pytest.approx(overall[j], abs=1e-6)
            ppv = np.max(np.abs(v[:, j]))                            # PPV by definition
            assert row[f"peak_particle_velocity.{name}"] == pytest.approx(ppv, rel=1e-9)
        # the assessment metrics: assessment.evaluate of predict's velocity, here
        ev = assessment.evaluate(v, pred.fs, pred.scenario.assessment)
        _assessment_columns_equal(row, ev, pred.receivers.names)
    ev = pd.read_parquet(out / "events.parquet")
    assert list(ev.columns) == list(campaign.EVENT_COLUMNS)


def test_resume_computes_only_missing_items(done2, client2, spec):
    """A second run computes 0 items; deleting 3 items' outputs recomputes exactly 3."""
    out, items, _ = done2
    _, stats = _run(client2, spec, out)
    assert stats["computed"] == 0 and stats["skipped"] == 12
    for it in items[3:6]:
        campaign.item_path(out, it.digest).unlink()
    _, stats = _run(client2, spec, out)
    assert stats["computed"] == 3 and stats["skipped"] == 9
    assert set(pd.read_parquet(out / "items.parquet")["status"]) == {"done"}


def test_killed_worker_loses_no_item(client2, spec, tmp_path):
    """SIGKILL one worker process after the first result: every item still finishes."""
    pids = list(client2.run(os.getpid).values())
    killed = []

    def kill_one(item):
        if not killed:
            os.kill(pids[0], signal.SIGKILL)
            killed.append(item)

    items, stats = _run(client2, spec, tmp_path, on_result=kill_one, retries=2)
    assert killed and stats["computed"] == 12 and not stats["failures"]
    tab = pd.read_parquet(tmp_path / "items.parquet")
    assert set(tab["status"]) == {"done"} and len(tab) == 12


def test_same_results_for_one_and_two_workers(done2, spec, tmp_path):
    """Bit-identical tables and records with 1 worker as with 2 (only timings differ).

    Half of the items (every other one, so that both workers' items are among them) are
    recomputed on one worker.
    """
    from distributed import Client
    out2, items, _ = done2
    some = items[::2]
    cluster = local_cluster(1)
    try:
        with Client(cluster) as client:
            stats = run_campaign(client, spec, some, tmp_path)
    finally:
        cluster.close()
    assert stats["computed"] == len(some)
    campaign.write_tables(tmp_path, spec, some)
    a = pd.read_parquet(out2 / "items.parquet").drop(columns=["seconds", "cpu_seconds"])
    a = a[a["digest"].isin([it.digest for it in some])].reset_index(drop=True)
    b = pd.read_parquet(tmp_path / "items.parquet").drop(columns=["seconds", "cpu_seconds"])
    pd.testing.assert_frame_equal(a, b, check_exact=True)
    ba = pd.read_parquet(out2 / "bands.parquet")
    ba = ba[ba["digest"].isin([it.digest for it in some])].reset_index(drop=True)
    pd.testing.assert_frame_equal(ba, pd.read_parquet(tmp_path / "bands.parquet"),
                                  check_exact=True)
    for it in some:
        v1 = campaign.read_item(out2, it.digest, velocity=True)["velocity"]["total"]
        v2 = campaign.read_item(tmp_path, it.digest, velocity=True)["velocity"]["total"]
        assert np.array_equal(v1, v2)


@pytest.mark.parametrize("change, needle", [
    ({"grid": {"simulation.sped": [20.0]}}, "unknown parameter 'simulation.sped'"),
    ({"grid": {"simulation.speed": []}}, "grid.simulation.speed"),
    ({"grid": {"simulation.speed": {"range": [30.0, 20.0, 5.0]}}}, "empty"),
    ({"random": {"n": 3, "simulation.speed": {"uniform": [40.0, 20.0]}}}, "low < high"),
    ({"random": {"n": 3, "simulation.speed": {"normal": [30.0, 0.0]}}}, "deviation"),
    ({"random": {"n": 3, "simulation.speed": {"loguniform": [0.0, 20.0]}}}, "low must be > 0"),
    ({"random": {"n": 3, "simulation.speed": {"gauss": [1.0, 2.0]}}}, "unknown distribution"),
    ({"random": {"n": 0, "simulation.speed": {"uniform": [20.0, 40.0]}}}, "random.n"),
    ({"grid": {"simulation.speed": [20.0, -5.0]}}, "simulation.speed"),
])
def test_bad_spec_is_one_line_before_any_work(tmp_path, capsys, change, needle):
    """Unknown parameter, empty axis, invalid distribution, invalid value: status 2, one line."""
    doc = {"base": "soft_passenger", **change}
    spec = tmp_path / "spec.yaml"
    spec.write_text(yaml.safe_dump(doc))
    out = tmp_path / "out"
    assert main([str(spec), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0], err
    assert not out.exists()          # nothing started, nothing written


def test_unreachable_scheduler_is_one_line(tmp_path, capsys):
    """A scheduler address nobody listens on: status 2, one line, no item file."""
    import socket
    with socket.socket() as s:          # a free port on loopback, closed again
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    spec = tmp_path / "spec.yaml"
    spec.write_text(yaml.safe_dump({"base": "soft_passenger",
                                    "grid": {"simulation.speed": [20.0]}}))
    code = main([str(spec), "--out", str(tmp_path / "out"), "--quiet",
                 "--scheduler", f"tcp://127.0.0.1:{port}"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "cannot connect" in err[0], err
    assert not (tmp_path / "out" / "items").exists()


def test_ctrl_c_keeps_finished_items(base_file, tmp_path):
    """SIGINT mid-campaign: one line, status 130, finished items tabled.

    Started with SIGINT ignored (as a background job is): the CLI must reset it.
    """
    spec = tmp_path / "spec.yaml"
    spec.write_text(yaml.safe_dump(dict(SPEC, base=base_file)))
    out = tmp_path / "out"
    exe = Path(sys.executable).parent / "railvib_campaign"
    env = dict(os.environ)
    env.pop("_ROS_WHEELS_BOOTSTRAP_COMPLETE", None)
    proc = subprocess.Popen([str(exe), str(spec), "--out", str(out), "--workers", "1",
                             "--quiet"], stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    t_end = time.monotonic() + 120
    while time.monotonic() < t_end and proc.poll() is None:
        if any((out / "items").glob("*.npz")):
            break
        time.sleep(0.1)
    assert proc.poll() is None, proc.communicate()
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    # the first run's one-off notices (numba compiling the kernel) aside
    lines = [x for x in err.strip().splitlines()
             if x.strip() and not x.startswith("railvib_ros: ")]
    assert proc.returncode == 130, err
    assert "Traceback" not in err and len(lines) == 1 and "interrupted" in lines[0], err
    tab = pd.read_parquet(out / "items.parquet")
    n_done = int((tab["status"] == "done").sum())
    assert 1 <= n_done < 12 and len(tab) == 12


def test_events_of_a_prediction_become_ground_truth_rows(spec, tmp_path):
    """Prediction.events (by excitation, dataclass records) → events.parquet rows, typed."""
    import dataclasses

    @dataclasses.dataclass(frozen=True)
    class Event:                       # the fields of railvib_ros.track.defects.Event
        time: float
        position: float
        wheelset: int
        kind: str
        defect: int
        peak_force: float = float("nan")

    items, _ = campaign.expand(spec)
    it = items[0]
    res = campaign.run_item(it.values, velocity=False)
    assert res["events"] == []          # this model reports no events: an empty table
    evs = {"total": [Event(1.25, -3.0, 0, "wheel_flat", 0, 2.0e5),
                     Event(1.5, 3.0, 1, "rail_dip", 1)]}
    res["events"] = campaign._events_rows(evs, it.digest)
    campaign.write_item(tmp_path, it, res)
    counts = campaign.write_tables(tmp_path, spec, [it])
    assert counts == {"done": 1, "failed": 0, "missing": 0}
    ev = pd.read_parquet(tmp_path / "events.parquet")
    assert list(ev.columns) == list(campaign.EVENT_COLUMNS) and len(ev) == 2
    assert list(ev["kind"]) == ["wheel_flat", "rail_dip"] and list(ev["wheelset"]) == [0, 1]
    assert set(ev["digest"]) == {it.digest} and set(ev["excitation"]) == {"total"}
    assert ev["peak_force"].iloc[0] == 2.0e5 and np.isnan(ev["peak_force"].iloc[1])
    assert np.isnan(ev["static_load"]).all()     # a field this record does not have


FLAT = {"vehicle.contact": "hertz", "defects.wheel_flat.wheelset": [0],
        "defects.wheel_flat.length": [0.05],
        "defects.wheel_flat.depth": [0.0], "defects.wheel_flat.start": [0.0],
        "defects.wheel_flat.shape": ["rounded"], "defects.contact_sample_rate": 5000.0}


def test_a_defect_axis_gives_its_impacts_as_ground_truth(client2, base_file, tmp_path):
    """A 2-item grid over the wheel flat's length: events.parquet holds the impacts.

    Independent checks: the flat's centre meets the rail once per wheel revolution, so
    successive events are 2πR/v apart (kinematics); the flat's depth L²/(16R) grows with
    its length, and the peak contact force with it; the rows equal ``predict``'s events.
    """
    from railvib_ros.chain import prediction
    from railvib_ros.config import load_scenario
    base = tmp_path / "flat.yaml"
    base.write_text(load_scenario(base_file, FLAT).to_yaml(), encoding="utf-8")
    lengths = [[0.03], [0.06]]
    spec = campaign.load_spec({"base": str(base),
                               "grid": {"defects.wheel_flat.length": lengths}})
    items, stats = _run(client2, spec, tmp_path / "out")
    assert stats["computed"] == 2 and not stats["failures"]
    tab = pd.read_parquet(tmp_path / "out" / "items.parquet")
    assert [list(x) for x in tab["defects.wheel_flat.length"]] == lengths
    ev = pd.read_parquet(tmp_path / "out" / "events.parquet")
    assert list(ev.columns) == list(campaign.EVENT_COLUMNS)
    assert set(ev["digest"]) == {it.digest for it in items}
    assert set(ev["kind"]) == {"wheel_flat"} and set(ev["wheelset"]) == {0}
    peaks = []
    for it in items:
        mine = ev[ev["digest"] == it.digest]
        scn = load_scenario(str(base), dict(it.labels))
        r, v = 0.46, scn.values["simulation.speed"]       # the consist's new wheel
        assert scn.vehicle_params().wheel_radius == pytest.approx(r)
        for e in mine["excitation"].unique():
            t = np.sort(mine[mine["excitation"] == e]["time"].to_numpy())
            assert len(t) >= 2
            # event times are kinematic (no integration): rounding only
            np.testing.assert_allclose(np.diff(t), 2 * np.pi * r / v, rtol=1e-9)
        assert (mine["peak_force"] > mine["static_load"]).all()     # an impact, not rolling
        assert (mine["contact_lost"] == (mine["min_force"] <= 0.0)).all()
        peaks.append(mine["peak_force"].max())
        pred = prediction.predict(str(base), dict(it.labels), velocity=False)
        ref = [x for evs in pred.events.values() for x in evs]
        assert len(ref) == len(mine)
        np.testing.assert_allclose(np.sort(mine["time"]), np.sort([x.time for x in ref]),
                                   rtol=0, atol=1e-12)
        # same integration in another process: forces agree to rounding (1e-9 relative)
        np.testing.assert_allclose(np.sort(mine["peak_force"]),
                                   np.sort([x.peak_force for x in ref]), rtol=1e-9)
    assert peaks[1] > peaks[0]          # the longer (deeper) flat strikes harder


def test_records_as_miniseed_are_the_npz_ones_bit_for_bit(spec, tmp_path):
    """With ObsPy, the sensor records go to FLOAT64 miniSEED: lossless, read by ObsPy itself."""
    obspy = pytest.importorskip("obspy")
    items, _ = campaign.expand(spec)
    it = items[0]
    res = campaign.run_item(it.values)
    campaign.write_item(tmp_path / "npz", it, res, records="npz")
    campaign.write_item(tmp_path / "mseed", it, res, records="mseed")
    assert not campaign.records_path(tmp_path / "npz", it.digest).exists()
    with np.load(campaign.item_path(tmp_path / "mseed", it.digest)) as z:
        assert not [k for k in z.files if k.startswith("velocity_")]
    a = campaign.read_item(tmp_path / "npz", it.digest, velocity=True)
    b = campaign.read_item(tmp_path / "mseed", it.digest, velocity=True)
    assert np.array_equal(a["velocity"]["total"], b["velocity"]["total"])
    assert np.array_equal(b["velocity"]["total"], res["velocity"]["total"])
    # the file as any seismologist's tool sees it: one trace per receiver, at fs
    st = obspy.read(str(campaign.records_path(tmp_path / "mseed", it.digest)))
    v = res["velocity"]["total"]
    assert len(st) == v.shape[1]
    for j, tr in enumerate(sorted(st, key=lambda t: t.stats.station)):
        assert tr.stats.sampling_rate == res["fs"] and tr.stats.station == f"R{j:03d}"
        assert np.array_equal(tr.data, v[:, j])
    campaign.records_path(tmp_path / "mseed", it.digest).unlink()
    assert campaign.read_item(tmp_path / "mseed", it.digest, velocity=True) is None


def test_without_obspy_the_records_stay_in_the_npz(spec, tmp_path, monkeypatch):
    """Without ObsPy, ``auto`` keeps the records in the NPZ; ``mseed`` is refused."""
    monkeypatch.setattr(campaign, "_obspy", lambda: None)
    items, _ = campaign.expand(spec)
    it = items[0]
    res = campaign.run_item(it.values)
    campaign.write_item(tmp_path, it, res)
    assert not campaign.records_path(tmp_path, it.digest).exists()
    with np.load(campaign.item_path(tmp_path, it.digest)) as z:
        assert np.array_equal(z["velocity_total"], res["velocity"]["total"])
    with pytest.raises(ValueError, match="ObsPy"):
        campaign.write_item(tmp_path / "m", it, res, records="mseed")


def test_a_damaged_item_file_is_not_done(spec, tmp_path):
    """An item NPZ whose contents no longer match their checksum is not done (recomputed).

    Rewritten with one level changed and the stored digest and checksum kept (as an
    accident, or a partial copy, would leave it); and an NPZ of another item's digest
    renamed to this one. Both read back as absent, so the item is computed again.
    """
    from railvib_ros.io import npzfile
    items, _ = campaign.expand(spec)
    a, b = items[0], items[1]
    res = campaign.run_item(a.values, velocity=False)
    path = campaign.write_item(tmp_path, a, res)
    assert campaign.read_item(tmp_path, a.digest) is not None
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["overall_db"] = arrays["overall_db"] + 0.1
    with open(path, "wb") as fh:
        np.savez(fh, **arrays)          # digest and checksum fields kept as they were
    assert campaign.read_item(tmp_path, a.digest) is None
    with pytest.raises(npzfile.Unverified, match="checksum"):
        npzfile.load(path, a.digest)
    campaign.write_item(tmp_path, b, res)
    campaign.item_path(tmp_path, b.digest).replace(path)
    assert campaign.read_item(tmp_path, a.digest) is None


@pytest.mark.parametrize("damage", ["deleted", "truncated", "rewritten"])
def test_an_item_whose_records_file_is_damaged_is_not_done(spec, tmp_path, damage):
    """``items/<digest>.mseed`` deleted, truncated or rewritten: the item is not done.

    Observed: "19 already done", exit 0, two items without records. The NPZ holds the
    SHA-256 of the records file; the done check (read_item without velocity) compares it.
    """
    pytest.importorskip("obspy")
    items, _ = campaign.expand(spec)
    it = items[0]
    res = campaign.run_item(it.values)
    campaign.write_item(tmp_path, it, res, records="mseed")
    assert campaign.read_item(tmp_path, it.digest) is not None
    rec = campaign.records_path(tmp_path, it.digest)
    data = rec.read_bytes()
    if damage == "deleted":
        rec.unlink()
    elif damage == "truncated":
        rec.write_bytes(data[:len(data) // 2])
    else:
        rec.write_bytes(data[:-1] + bytes([data[-1] ^ 1]))
    assert campaign.read_item(tmp_path, it.digest) is None
    assert campaign.read_item(tmp_path, it.digest, velocity=True) is None


def test_local_workers_keep_the_allocator_and_run_no_profiler(client2):
    """The LocalCluster's workers: no Dask profiler, and glibc's heap left as it is.

    Also after the killed-worker test, whose worker the nanny restarted.

    Dask's defaults (``distributed.yaml``: profile enabled, MALLOC_TRIM_THRESHOLD_=65536)
    are what ``WORKER_CONFIG`` undoes; the driver's own environment, if it sets the
    variable, still wins (Dask's rule), so the expectation follows it.
    """
    def settings():            # local: pickled by value (the test module is not importable)
        import os

        import dask
        return (os.environ.get("MALLOC_TRIM_THRESHOLD_"),
                dask.config.get("distributed.worker.profile.enabled"))
    expected = (os.environ.get("MALLOC_TRIM_THRESHOLD_"), False)
    assert set(client2.run(settings).values()) == {expected}


def test_an_item_runs_in_the_calling_thread(spec, monkeypatch):
    """run_item starts no thread: a worker of one thread then uses one core."""
    import threading
    from railvib_ros.util import parallel as _parallel
    started = []
    real = threading.Thread.start

    def start(self):
        started.append(self.name)
        return real(self)
    monkeypatch.setattr(threading.Thread, "start", start)
    items, _ = campaign.expand(spec)
    campaign.run_item(items[0].values)
    assert not [n for n in started if n == _parallel._THREAD_NAME]


@pytest.mark.slow
def test_bench_campaign_runs_at_toy_size(bench):
    """bench/bench_campaign.py --quick (so the benchmark cannot rot): results equal, none lost."""
    assert bench("bench_campaign").main(["--quick"]) == 0


def test_distributed_sync_cancel_race_is_not_shown_other_errors_are():
    """Only distributed's NameError in ``sync.<locals>.cancel`` (its Ctrl-C race) is hidden.

    Seen in a full run: a SIGINT that lands before ``sync``'s coroutine made its future
    makes tornado log that traceback beside the CLI's one line.
    """
    import logging
    from railvib_ros.campaign.runner import DropSyncCancelRace

    def record_of(filename, name):
        scope = {}
        exec(compile(f"def {name}():\n    return future\n", filename, "exec"), scope)
        try:
            scope[name]()
        except NameError:
            return logging.LogRecord("tornado.application", logging.ERROR, filename, 1,
                                     "Exception in callback", None, sys.exc_info())
    race = record_of(os.path.join("site-packages", "distributed", "utils.py"), "cancel")
    elsewhere = record_of(os.path.join("site-packages", "distributed", "client.py"), "cancel")
    other_name = record_of(os.path.join("site-packages", "distributed", "utils.py"), "wait")
    plain = logging.LogRecord("tornado.application", logging.ERROR, "x.py", 1, "boom", None,
                              None)
    keep = DropSyncCancelRace().filter
    assert not keep(race)
    assert keep(elsewhere) and keep(other_name) and keep(plain)
