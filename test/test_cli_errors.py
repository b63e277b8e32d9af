"""Command-line and parameter errors: one line, status 2, naming the file or parameter.

Also the bounds no railway reaches and the trans-Rayleigh warning (issue 13, item 9).
"""

import math
import shutil
import subprocess
import sys
import types
from pathlib import Path

import pytest

from railvib_ros.config import ConfigError, load_scenario
from railvib_ros.ground.rayleigh import rayleigh_speed

BIN = Path(sys.executable).parent


def _exe(name):
    path = BIN / name
    return str(path) if path.exists() else shutil.which(name)


def _one_line_error(r, *words):
    """Status 2, one non-empty line on stderr naming ``words``, no traceback."""
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert r.returncode == 2, r.stdout + r.stderr
    assert len(lines) == 1, r.stderr
    assert "Traceback" not in r.stdout + r.stderr
    for w in words:
        assert w in lines[0], lines[0]


@pytest.fixture
def binary_file(tmp_path):
    f = tmp_path / "scenario.yaml"
    f.write_bytes(bytes(range(256)) * 4)            # not UTF-8
    return f


@pytest.mark.parametrize("what", ["directory", "binary"])
def test_predict_bad_scenario_file_is_one_line_status_2(tmp_path, binary_file, what):
    """railvib_predict DIR / a binary file (observed: IsADirectoryError, UnicodeDecodeError)."""
    src = tmp_path if what == "directory" else binary_file
    r = subprocess.run([_exe("railvib_predict"), str(src), "--out", str(tmp_path / "o"),
                        "--quiet"], capture_output=True, text=True, timeout=120)
    _one_line_error(r, str(src))


@pytest.mark.parametrize("args, words", [
    (["--params-file", "{dir}"], ["{dir}", "directory"]),
    (["--params-file", "{bin}"], ["{bin}", "UTF-8"]),
    # observed: silently ignored, status 0, the file's 25 m/s used
    (["--ros-args", "-p", "simulation.speed:=abc"], ["simulation.speed", "'abc'"]),
    (["--ros-args", "-p", "simulation.speed:=40"], ["simulation.speed", "40.0"]),
    # observed: -5 stopped at once with tracebacks, nan meant no limit
    (["--timeout", "-5"], ["--timeout"]), (["--timeout", "nan"], ["--timeout"]),
    (["--timeout", "inf"], ["--timeout"]), (["--timeout", "abc"], ["--timeout"]),
])
def test_launch_bad_arguments_are_one_line_status_2(tmp_path, binary_file, args, words):
    """Before any node starts: one line naming the file, the parameter or the option."""
    sub = {"{dir}": str(tmp_path), "{bin}": str(binary_file)}
    args = [sub.get(a, a) for a in args]
    words = [sub.get(w, w) for w in words]
    r = subprocess.run([_exe("railvib_launch"), *args], capture_output=True, text=True,
                       timeout=60)
    _one_line_error(r, *words)
    assert "started" not in r.stdout                     # no node was started


@pytest.mark.requires_ros
def test_node_rejects_an_override_of_the_wrong_type_as_ros_typing_does(ros_env):
    """vehicle_track -p simulation.speed:=abc: configuration error, status 2, one line."""
    r = subprocess.run([_exe("vehicle_track"), "--ros-args", "-p", "simulation.speed:=abc"],
                       env=ros_env, capture_output=True, text=True, timeout=60)
    out = r.stdout + r.stderr
    assert r.returncode == 2, out
    assert "Traceback" not in out
    assert "simulation.speed = 'abc': must be a double" in out


@pytest.mark.parametrize("name, value", [
    # 1e12 N per axle published 264 dB; the bound is 1 MN (~100 t), 2.5 x heavy haul
    ("vehicle.axle_loads", [1.0e12, 108.3e3, 108.3e3, 108.3e3]),
    ("vehicle.axle_loads", [1.0e6 + 1.0, 108.3e3, 108.3e3, 108.3e3]),
    # 160 m/s is above the wheel-on-rail speed record, 574.8 km/h = 159.7 m/s
    ("simulation.speed", 161.0),
])
def test_loads_and_speeds_no_railway_reaches_are_refused(name, value):
    with pytest.raises(ConfigError, match=name.replace(".", r"\.")):
        load_scenario(None, {name: value})
    load_scenario(None, {"simulation.speed": 159.7})       # the record itself is allowed


def test_rayleigh_speed_of_a_poisson_solid():
    """ν = 1/4 (cp = √3 cs): c_R = cs √(2 − 2/√3) exactly (Rayleigh 1885)."""
    cs = 120.0
    assert rayleigh_speed(math.sqrt(3.0) * cs, cs) == pytest.approx(
        cs * math.sqrt(2.0 - 2.0 / math.sqrt(3.0)), rel=1e-12)
    # Viktorov's approximation c_R/cs = (0.87 + 1.12 ν)/(1 + ν) is within 0.5 %
    for nu in (0.0, 0.2, 0.33, 0.45):
        cp = cs * math.sqrt((2 - 2 * nu) / (1 - 2 * nu))
        assert rayleigh_speed(cp, cs) == pytest.approx(
            cs * (0.87 + 1.12 * nu) / (1 + nu), rel=5e-3)


def test_trans_rayleigh_train_is_warned_in_the_result_metadata(tmp_path):
    """Soft ground (top layer cs 120 m/s, ν 1/3): c_R ≈ 112 m/s; 120 m/s warns, 25 does not."""
    from railvib_ros.io.results import write_config
    assert load_scenario(None).warnings == ()
    scn = load_scenario(None, {"simulation.speed": 120.0})
    assert len(scn.warnings) == 1 and "Rayleigh" in scn.warnings[0]
    c_r = rayleigh_speed(240.0, 120.0)
    assert f"{c_r:.1f} m/s" in scn.warnings[0]
    pred = types.SimpleNamespace(version="x", digest="d", scenario=scn)
    text = write_config(pred, tmp_path / "config.yaml").read_text()
    assert "# warning: simulation.speed = 120 m/s exceeds" in text
