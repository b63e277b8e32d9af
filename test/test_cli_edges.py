"""The edges of every console script: --help/--version, bad input as one line, clean stops.

Issue 24 item 4 and issue 26 section 4. Every console script answers ``--help`` and
``--version`` with status 0 and starts nothing (a node that ignored them ran on domain 0
until killed: the timeout catches that). Each bad input below was a traceback with status
1 (or a node running forever); it must be one line on stderr naming what is wrong, and
status 2, before any work.
"""

import os
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = sorted(tomllib.loads((REPO_ROOT / "pyproject.toml").read_text())["project"]["scripts"])
NODES = ("vehicle_track", "ground_propagation", "analyser", "instruments")
ROS_CLIS = ("railvib_launch", "railvib_echo", "railvib_record", "railvib_foxglove")


def _exe(name):
    return str(Path(sys.executable).parent / name)


def _run(args, env, timeout=60, **kwargs):
    return subprocess.run([_exe(args[0]), *args[1:]], env=env, capture_output=True,
                          text=True, timeout=timeout, **kwargs)


def _one_line_status_2(r, *words):
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert r.returncode == 2, (r.returncode, r.stderr)
    assert "Traceback" not in r.stderr, r.stderr
    assert len(lines) == 1, r.stderr
    for w in words:
        assert w in lines[0], (w, lines[0])
    return lines[0]


@pytest.fixture
def env(ros_env, tmp_path):
    # a node that wrongly starts must not meet anybody: this test's own domain
    return dict(ros_env, HOME=str(tmp_path / "home"))


@pytest.mark.parametrize("name", SCRIPTS)
def test_every_console_script_answers_help_and_version(name, env):
    import railvib_ros
    # a started node would run until killed: the timeout is the failure
    h = _run([name, "--help"], env, timeout=30)
    assert h.returncode == 0, h.stderr
    assert "usage:" in h.stdout.lower() and name in h.stdout
    v = _run([name, "--version"], env, timeout=30)
    assert v.returncode == 0, v.stderr
    assert v.stdout.strip() == f"{name} (railvib_ros) {railvib_ros.__version__}"


@pytest.mark.requires_ros
@pytest.mark.parametrize("name", NODES + ROS_CLIS)
def test_bad_ros_args_is_one_line_and_status_2(name, env):
    args = [name, *(["x"] if name == "railvib_echo" else []), "--ros-args", "--bogus"]
    _one_line_status_2(_run(args, env), "--bogus")


@pytest.mark.requires_ros
@pytest.mark.parametrize("name", NODES + ("railvib_launch",))
def test_missing_params_file_is_one_line_and_status_2(name, env):
    r = _run([name, "--ros-args", "--params-file", "/nonexistent.yaml"], env)
    _one_line_status_2(r, "/nonexistent.yaml")


@pytest.mark.parametrize("name", ("railvib_predict", "railvib_site"))
def test_broken_set_value_is_one_line_and_status_2(name, env, tmp_path):
    r = _run([name, "--out", str(tmp_path / "o"), "--set", "simulation.speed=["], env)
    _one_line_status_2(r, "simulation.speed=[")
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("name", ("railvib_predict", "railvib_site", "railvib_campaign"))
def test_out_at_an_existing_file_is_one_line_and_status_2(name, env, tmp_path):
    f = tmp_path / "a_file"
    f.write_text("keep me\n")
    args = [name, "--out", str(f)]
    if name == "railvib_campaign":
        spec = tmp_path / "spec.yaml"
        spec.write_text("grid:\n  simulation.speed: [20.0]\n")
        args = [name, str(spec), "--out", str(f)]
    _one_line_status_2(_run(args, env), str(f))
    assert f.read_text() == "keep me\n"


@pytest.mark.requires_ros
def test_record_to_an_impossible_path_is_one_line_and_status_2(env):
    r = _run(["railvib_record", "-o", "/proc/x", "--duration", "1"], env)
    _one_line_status_2(r, "/proc/x")


def test_random_bytes_campaign_spec_is_one_line_and_status_2(env, tmp_path):
    spec = tmp_path / "spec.yaml"
    spec.write_bytes(bytes(range(256)) * 4)
    r = _run(["railvib_campaign", str(spec), "--out", str(tmp_path / "c")], env)
    _one_line_status_2(r, str(spec))


def test_campaign_spec_numbers_are_yaml_1_2(tmp_path):
    # the README's spec: PyYAML (YAML 1.1) read 1.0e8 as the string '1.0e8'; ROS (YAML 1.2)
    # reads a float
    from railvib_ros.campaign import items as campaign
    spec = tmp_path / "spec.yaml"
    spec.write_text("random:\n  n: 2\n  seed: 7\n"
                    "  track.pad_stiffness: {loguniform: [1.0e8, 4.0e8]}\n")
    s = campaign.load_spec(spec)
    items, _ = campaign.expand(s)
    vals = [dict(it.labels)["track.pad_stiffness"] for it in items]
    assert all(1.0e8 <= v <= 4.0e8 for v in vals), vals


@pytest.mark.parametrize("text, value", [
    # YAML 1.2 core schema (10.3.2) and rcl's parser agree on these; YAML 1.1 does not
    ("1.0e8", 1.0e8), ("1e8", 1.0e8), ("-2.5E-3", -2.5e-3), ("0777", 777),
    ("1_000", "1_000"), ("1:30", "1:30"), ("25", 25), ("25.0", 25.0), (".5", 0.5),
    ("[1.0e8, 2e-3]", [1.0e8, 2e-3]), ("abc", "abc"), ("true", True),
])
def test_values_are_read_with_yaml_1_2_numbers(text, value):
    from railvib_ros.cli.predict import parse_overrides
    got = parse_overrides([f"x={text}"])["x"]
    assert got == value and type(got) is type(value)


def test_parameter_files_are_read_with_yaml_1_2_numbers(tmp_path):
    from railvib_ros import config
    f = tmp_path / "s.yaml"
    f.write_text("/**:\n  ros__parameters:\n    track:\n      pad_stiffness: 2.0e8\n")
    assert config.load_scenario(str(f)).values["track.pad_stiffness"] == 2.0e8


@pytest.mark.requires_ros
@pytest.mark.signals
@pytest.mark.slow
@pytest.mark.parametrize("delay", [0.0, 0.4, 1.5, 4.0])
def test_sigterm_to_the_launchers_process_group_is_clean(delay, env):
    # the launcher and its nodes in one new process group, as a shell job or a service
    # manager has them; SIGTERM to the whole group at moments from the nodes' interpreter
    # start-up (observed: killed, status -15, the launcher's status 1) to the running
    # stream (observed: "OSError: Signal 15 ignored due to race condition"). From the
    # launcher's first line on: before it, its own interpreter is still starting
    # (the one window out of its reach, railvib_ros.nodes.launch)
    p = subprocess.Popen([_exe("railvib_launch"), "--passes", "0", "--real-time-factor", "1"],
                         env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                         start_new_session=True)
    first = p.stdout.readline()
    time.sleep(delay)
    os.killpg(p.pid, signal.SIGTERM)
    try:
        out, _ = p.communicate(timeout=30)
        out = first + out
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        out, _ = p.communicate()
        pytest.fail(f"not stopped 30 s after SIGTERM:\n{out}")
    assert p.returncode == 0, out
    assert "Traceback" not in out and "OSError" not in out, out
    assert "race condition" not in out, out


_RACE = """
import os, signal, sys
# both pending at once, as when the group's SIGTERM meets the launcher's SIGINT while the
# main thread is in C code: CPython then runs their handlers in signal-number order
# (blocked from the start: every thread started later inherits the mask)
signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
from railvib_ros.nodes import _run
stop = _run._StopFlag()
signal.signal(signal.SIGINT, stop)
signal.signal(signal.SIGTERM, stop)
os.kill(os.getpid(), signal.SIGTERM)
os.kill(os.getpid(), signal.SIGINT)
try:
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT, signal.SIGTERM})
    for _ in range(1000):
        pass
except KeyboardInterrupt:
    print("stopped", stop.signum)
stop.watchdog.disarm()
"""


@pytest.mark.requires_ros
@pytest.mark.signals
def test_a_node_stopped_by_two_signals_at_once_prints_nothing(env):
    # observed: "OSError: Signal 15 ignored due to race condition" (the SIGINT handler set
    # SIGTERM to SIG_IGN while SIGTERM was pending)
    r = subprocess.run([sys.executable, "-c", _RACE], env=env, capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["stopped", str(int(signal.SIGINT))]
    assert "race condition" not in r.stderr and "OSError" not in r.stderr, r.stderr


@pytest.mark.signals
def test_a_node_starting_up_survives_the_groups_sigterm(env):
    # a node's interpreter is still starting when the process group gets SIGTERM: it
    # must take the stop from its first statement on, not die of it (observed: status
    # -15, the launcher's status 1); SIGTERM is ignored until the node's code takes it
    from railvib_ros.nodes import launch
    code = "import time; time.sleep(1.0); print('alive')"
    p = subprocess.Popen([sys.executable, "-c", code], env=env, stdout=subprocess.PIPE,
                         text=True, preexec_fn=launch._child_setup)
    p.send_signal(signal.SIGTERM)
    out, _ = p.communicate(timeout=30)
    assert p.returncode == 0 and out.strip() == "alive"


@pytest.mark.requires_ros
def test_record_takes_every_topic_of_the_graph(env, tmp_path):
    # observed: "unknown topic(s) ['assessment', '/diagnostics']", though both are in the
    # README's topic table; --domain-id as railvib_launch has it
    from rosbags.rosbag2 import Reader
    bag = tmp_path / "bag"
    r = _run(["railvib_record", "-o", str(bag), "--duration", "1.5", "--domain-id",
              env["ROS_DOMAIN_ID"], "--topics", "assessment", "/diagnostics",
              "analyser/counters", "/site_a/pass_by"], env)
    assert r.returncode == 0, r.stderr
    with Reader(bag) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
    assert types == {"/assessment": "railvib_ros/msg/Assessment",
                     "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
                     "/analyser/counters": "std_msgs/msg/String",
                     "/site_a/pass_by": "railvib_ros/msg/PassBy"}
    bad = _run(["railvib_record", "-o", str(tmp_path / "b2"), "--topics", "no_such"], env)
    _one_line_status_2(bad, "no_such")
    _one_line_status_2(_run(["railvib_echo", "x", "--domain-id", "300"], env), "300")
