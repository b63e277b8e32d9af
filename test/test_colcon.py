"""The same tree builds and tests with colcon, over the pip-installed ROS 2 wheels.

A temporary workspace gets a copy of the package; ``colcon build`` then has to produce what
``ros2 run`` and ``ros2 interface`` users rely on: the generated messages inside the
hand-written Python package, executables in lib/railvib_ros/, the scenario files in
share/railvib_ros/config; ``colcon test`` runs the cross-process message test in that
workspace.
"""

import os
import re
import shutil
import subprocess
import sys
import sysconfig
import tomllib
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
COPIED = ('package.xml', 'CMakeLists.txt', 'pyproject.toml', 'setup.py', 'setup.cfg', 'msg',
          'railvib_ros', 'config', 'scripts', 'resource', 'test', 'bench')
MESSAGES = ('SleeperForces', 'GeophoneArray', 'OctaveBands', 'PassBy', 'VibrationMetrics',
            'Assessment')

pytestmark = [
    pytest.mark.requires_ros,
    pytest.mark.slow,
    pytest.mark.colcon,
    pytest.mark.skipif(bool(os.environ.get('RAILVIB_NESTED_COLCON_TEST')),
                       reason='already running inside `colcon test`'),
]


def _colcon_env(ros_env):
    """Environment of a Jazzy workspace whose underlay is this Python environment's prefix."""
    env = dict(ros_env)
    env.pop('PYTHONSAFEPATH', None)  # the rosidl generator scripts run as plain scripts
    env['PATH'] = os.pathsep.join([str(Path(sys.executable).parent), env.get('PATH', '')])
    # Workaround 2 of docs/install.md: the ROS wheels' ament index is in the venv prefix.
    env['AMENT_PREFIX_PATH'] = sys.prefix
    env['CMAKE_PREFIX_PATH'] = sys.prefix
    return env


def _run(cmd, env, cwd, timeout):
    result = subprocess.run([str(c) for c in cmd], env=env, cwd=cwd, capture_output=True,
                            text=True, timeout=timeout)
    assert result.returncode == 0, (
        f'{" ".join(map(str, cmd))} failed ({result.returncode}):\n'
        f'{result.stdout[-6000:]}\n{result.stderr[-4000:]}')
    return result


@pytest.fixture(scope='module')
def workspace(tmp_path_factory):
    """Create a colcon workspace with a copy of this package in src/."""
    ws = tmp_path_factory.mktemp('colcon_ws')
    src = ws / 'src' / 'railvib_ros'
    src.mkdir(parents=True)
    ignore = shutil.ignore_patterns('__pycache__', '*.pyc', '.pytest_cache')
    for name in COPIED:
        path = REPO_ROOT / name
        if path.is_dir():
            shutil.copytree(path, src / name, ignore=ignore)
        elif path.is_file():
            shutil.copy2(path, src / name)
    return ws


@pytest.fixture(scope='module')
def built(workspace, ros_domain_id):
    """Run ``colcon build`` once for the module; return the install prefix of the package."""
    env = _colcon_env(_clean_env(ros_domain_id))
    colcon = Path(sys.executable).parent / 'colcon'
    _run([colcon, '--log-base', 'log', 'build', '--base-paths', 'src',
          '--build-base', 'build', '--install-base', 'install',
          '--event-handlers', 'console_cohesion+',
          '--cmake-args', f'-DPython3_EXECUTABLE={sys.executable}'],
         env, workspace, timeout=900)
    return workspace / 'install' / 'railvib_ros'


def _clean_env(ros_domain_id):
    env = dict(os.environ)
    env.pop('_ROS_WHEELS_BOOTSTRAP_COMPLETE', None)
    env.pop('LD_LIBRARY_PATH', None)
    env['ROS_DOMAIN_ID'] = str(ros_domain_id)
    return env


def _site_packages(prefix):
    base = {'base': str(prefix), 'platbase': str(prefix)}
    purelib = sysconfig.get_path('purelib', vars=base)
    return Path(purelib) / 'railvib_ros'


def test_colcon_install_has_generated_messages(built):
    """railvib_ros/msg and the typesupport modules sit in the hand-written package."""
    package = _site_packages(built)
    init = (package / '__init__.py').read_text()
    assert '__version__' in init  # the hand-written __init__.py, not the empty generated one
    msg_init = (package / 'msg' / '__init__.py').read_text()
    for name in MESSAGES:
        assert f'import {name}' in msg_init, name
    for kind in ('c', 'fastrtps_c', 'introspection_c'):
        assert list(package.glob(f'railvib_ros_s__rosidl_typesupport_{kind}*.so')), kind
        assert (built / 'lib' / f'librailvib_ros__rosidl_typesupport_{kind}.so').is_file()
    # a ROS workspace keeps the C++ typesupports (only the pip wheel drops them: setup.py
    # sets RAILVIB_ROS_PYTHON_ONLY), for C++ nodes of the workspace
    for kind in ('cpp', 'fastrtps_cpp', 'introspection_cpp'):
        assert (built / 'lib' / f'librailvib_ros__rosidl_typesupport_{kind}.so').is_file()
    for name in MESSAGES:
        assert (built / 'share' / 'railvib_ros' / 'msg' / f'{name}.msg').is_file()
    source = REPO_ROOT / 'railvib_ros'
    for path in source.rglob('*.py'):
        if '__pycache__' not in path.parts:
            assert (package / path.relative_to(source)).is_file(), path


def test_colcon_install_has_executables(built):
    """One executable wrapper per console script in lib/railvib_ros/ (for `ros2 run`)."""
    pyproject = tomllib.loads((REPO_ROOT / 'pyproject.toml').read_text())
    scripts = pyproject['project']['scripts']
    libexec = built / 'lib' / 'railvib_ros'
    assert sorted(p.name for p in libexec.iterdir()) == sorted(scripts)
    for name, target in scripts.items():
        wrapper = libexec / name
        assert os.access(wrapper, os.X_OK), name
        module, function = target.split(':')
        assert f'from {module} import {function}' in wrapper.read_text()


def test_colcon_install_has_config(built):
    """share/railvib_ros/config holds the scenario files, and so does railvib_ros/scenarios."""
    expected = sorted(p.name for p in (REPO_ROOT / 'config').glob('*.yaml'))
    assert 'soft_passenger.yaml' in expected     # the default scenario is part of the layout
    share = built / 'share' / 'railvib_ros' / 'config'
    assert sorted(p.name for p in share.glob('*.yaml')) == expected
    scenarios = _site_packages(built) / 'scenarios'
    assert sorted(p.name for p in scenarios.glob('*.yaml')) == expected
    assert (built / 'share' / 'railvib_ros' / 'package.xml').is_file()
    assert (built.parent / 'setup.bash').is_file()


def test_colcon_workspace_runs_messages(built, workspace, ros_domain_id):
    """With install/setup.bash sourced, rclpy uses the workspace's messages."""
    env = _colcon_env(_clean_env(ros_domain_id))
    code = ('import rclpy, railvib_ros; from railvib_ros.msg import SleeperForces; '
            'rclpy.init(); n = rclpy.create_node("colcon_probe"); '
            'n.create_publisher(SleeperForces, "probe", 10); '
            'print(railvib_ros.__file__); n.destroy_node(); rclpy.shutdown()')
    result = _run(['bash', '-c', f'source install/setup.bash && "{sys.executable}" -P -c '
                   f'\'{code}\''], env, workspace, timeout=120)
    assert Path(result.stdout.strip().splitlines()[-1]).is_relative_to(workspace / 'install')


def test_colcon_test_runs_message_tests(built, workspace, ros_domain_id):
    """``colcon test`` runs test_messages.py against the workspace's install tree."""
    env = _colcon_env(_clean_env(ros_domain_id))
    colcon = Path(sys.executable).parent / 'colcon'
    _run([colcon, '--log-base', 'log', 'test', '--base-paths', 'src',
          '--build-base', 'build', '--install-base', 'install',
          '--event-handlers', 'console_cohesion+', '--ctest-args', '-R', 'test_messages'],
         env, workspace, timeout=600)
    result = _run([colcon, '--log-base', 'log', 'test-result', '--test-result-base', 'build',
                   '--verbose'], env, workspace, timeout=60)
    assert '0 errors, 0 failures' in result.stdout, result.stdout
    assert ' 0 tests' not in result.stdout, result.stdout


def test_bench_build_runs_at_toy_size(bench, capsys):
    """bench/bench_build.py --quick: one message, both variants; the wheel's builds less."""
    assert bench('bench_build').main(['--quick', '--jobs', '2']) == 0
    out = capsys.readouterr().out
    libs = [int(n) for n in re.findall(r'(\d+) libraries', out)]
    assert len(libs) == 2 and libs[1] < libs[0], out
