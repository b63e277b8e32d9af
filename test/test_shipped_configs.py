"""Every shipped scenario runs as a user would run it: railvib_predict, and railvib_site briefly.

The README promises each file of ``config/`` as a working case; a file that validates but
fails in the chain (e.g. a mode cut-off too high for the step an excitation picks) is only
found by running it. Each run is checked against what the file asks for, not against the
code's own numbers: one band level per band and receiver, finite, and the impact rows of
events.csv only where the file has impact defects.
"""

import csv
import math

import pytest

from railvib_ros import config
from railvib_ros.cli import predict as cli
from railvib_ros.analysis.octave import third_octave_bands

pytestmark = pytest.mark.slow

SCENARIOS = config.builtin_scenarios()
SITES = [n for n in SCENARIOS if n.startswith("site_")]
# Kept brief where one file dominates the run: emu8's 987 load points need ground mobilities
# at ~4000 exact distances per receiver (~45 s of CPU on a cold cache for its four); its
# farthest receiver alone still checks the train, the sized circle and the 300 m ground
# reach the file sets.
OVERRIDES = {
    "soft_emu8": {"receivers.names": ["geophone_32m"], "receivers.x": [0.0],
                  "receivers.y": [32.0], "receivers.z": [0.0]},
}


def _set_args(overrides):
    args = []
    for key, value in overrides.items():
        args += ["--set", f"{key}=[{', '.join(str(v) for v in value)}]"]
    return args


def test_the_shipped_configs_are_found():
    # the list below must not be empty by accident (a broken package-data install)
    assert {"soft_passenger", "soft_passenger_wheel_flat", "site_demo"} <= set(SCENARIOS)


@pytest.mark.parametrize("name", SCENARIOS)
def test_railvib_predict_runs_every_shipped_config(name, tmp_path, capsys):
    overrides = OVERRIDES.get(name, {})
    scn = config.load_scenario(name, overrides)
    out = tmp_path / "out"
    argv = [name, "--out", str(out), "--no-plots", "--quiet"] + _set_args(overrides)
    assert cli.main(argv) == 0, capsys.readouterr().err
    err = capsys.readouterr().err
    assert "error" not in err.lower(), err
    # the summary line names every file it wrote, and only those (issue 24 item 9)
    summary = [ln for ln in err.splitlines() if ln.startswith("railvib_predict: ")][-1]
    named = summary.split(f"-> {out}: ", 1)[1].split(";")[0].split(", ")
    assert named[-1] == "0 plots", summary
    assert sorted(named[:-1]) == sorted(p.name for p in out.iterdir()), summary
    with open(out / "bands.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    # the file's bands, IEC 61260-1 nominal centres from analysis.band_min to band_max
    a = scn.analysis
    want_bands = {float(f) for f in third_octave_bands(a.band_min, a.band_max).nominal}
    excitations = {r["excitation"] for r in rows}
    assert excitations == {"smooth", "unevenness", "total"}
    receivers = {r["receiver"] for r in rows}
    assert receivers == set(scn.receivers.names)
    per = {}
    for r in rows:
        per.setdefault((r["excitation"], r["receiver"], r["component"]), []).append(r)
    for key, v in per.items():
        assert {float(r["band_hz"]) for r in v} == want_bands, key
        assert len(v) == len(want_bands), key
    levels = [float(r["level_db"]) for r in rows]
    assert all(math.isfinite(x) for x in levels)
    with open(out / "events.csv", newline="") as fh:
        events = list(csv.DictReader(fh))
    impact_defects = [d for d in scn.defects() if type(d).__name__ != "VoidedSleeper"]
    if not impact_defects:
        assert events == []
    else:
        assert events, "a scenario with impact defects has impacts in events.csv"


@pytest.mark.parametrize("name", SITES)
def test_railvib_site_runs_every_shipped_site_briefly(name, tmp_path, capsys):
    from railvib_ros.cli import site
    pytest.importorskip("obspy")
    scn = config.load_scenario(name)
    first = min(scn.values["traffic.times"] or [0.0])
    duration = first + 20.0          # up to the first train, and that train's record
    out = tmp_path / "site"
    assert site.main([name, "--duration", str(duration), "--out", str(out), "--quiet"]) == 0, \
        capsys.readouterr().err
    import obspy
    st = obspy.read(str(out / "data.mseed"))
    stations = {tr.stats.station for tr in st}
    assert stations == set(scn.values["site.stations"])
    # the data span the requested duration (less one sample), every channel
    for tr in st.merge():
        assert tr.stats.endtime - tr.stats.starttime == pytest.approx(
            duration - tr.stats.delta, abs=2 * tr.stats.delta)
