"""The pip-installed package: metadata, console scripts, scenario data and ROS pins."""

import importlib.metadata
import importlib.resources
import os
import re
import sys
import tomllib
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((REPO_ROOT / 'pyproject.toml').read_text())

# The console scripts named in issue 2 (and docs/architecture.md, "Entry points").
SCRIPTS = {
    'vehicle_track': 'railvib_ros.nodes.vehicle_track:main',
    'ground_propagation': 'railvib_ros.nodes.ground_propagation:main',
    'analyser': 'railvib_ros.nodes.analyser:main',
    'railvib_launch': 'railvib_ros.nodes.launch:main',
    'railvib_echo': 'railvib_ros.nodes.echo:main',
    'railvib_record': 'railvib_ros.nodes.record:main',
    'railvib_predict': 'railvib_ros.cli.predict:main',
    'railvib_study': 'railvib_ros.cli.study:main',
    'railvib_foxglove': 'railvib_ros.nodes.foxglove:main',
    'railvib_campaign': 'railvib_ros.cli.campaign:main',
    'railvib_site': 'railvib_ros.cli.site:main',
    'railvib_score': 'railvib_ros.cli.score:main',
    'instruments': 'railvib_ros.nodes.instruments:main',  # issue 10
    'railvib_seedlink': 'railvib_ros.nodes.seedlink:main',  # issue 21
    'railvib_hosts': 'railvib_ros.nodes.hosts:main',  # issue 20
    'railvib_mqtt': 'railvib_ros.nodes.mqtt:main',  # issue 21
}


def _pins(requirements):
    """Map ``name -> version`` for the ``name==version`` ROS requirements in the list."""
    pins = {}
    for req in requirements:
        match = re.fullmatch(r'(ros-[a-z0-9-]+)(\[[a-z0-9,]+\])?==([0-9.]+)', req)
        if match:
            pins[match.group(1)] = match.group(3)
    return pins


def test_version_is_one_everywhere():
    """package.xml, pyproject.toml, the installed metadata and __version__ agree."""
    import railvib_ros

    xml_version = ET.parse(REPO_ROOT / 'package.xml').getroot().findtext('version')
    assert xml_version == PYPROJECT['project']['version'] == railvib_ros.__version__
    assert importlib.metadata.version('railvib_ros') == railvib_ros.__version__


def test_package_xml_is_an_interface_package():
    """Format 3, ament_cmake build type, rosidl group and the declared dependencies."""
    root = ET.parse(REPO_ROOT / 'package.xml').getroot()
    assert root.get('format') == '3'
    assert root.findtext('name') == 'railvib_ros'
    assert root.findtext('license') == 'Apache-2.0'
    assert root.findtext('export/build_type') == 'ament_cmake'
    assert root.findtext('member_of_group') == 'rosidl_interface_packages'
    deps = {e.text for e in root if e.tag.endswith('depend')}
    for dep in ('rclpy', 'std_msgs', 'sensor_msgs', 'builtin_interfaces', 'rosgraph_msgs',
                'python3-numpy', 'python3-scipy', 'python3-yaml', 'ament_cmake',
                'ament_cmake_python', 'rosidl_default_generators', 'rosidl_default_runtime'):
        assert dep in deps, dep


def test_console_scripts_installed():
    """The installed distribution declares exactly the console scripts of the issue."""
    assert PYPROJECT['project']['scripts'] == SCRIPTS
    if os.environ.get('RAILVIB_NESTED_COLCON_TEST'):
        pytest.skip('colcon installs lib/railvib_ros/ wrappers instead (test_colcon.py)')
    dist = importlib.metadata.distribution('railvib_ros')
    installed = {ep.name: ep.value for ep in dist.entry_points if ep.group == 'console_scripts'}
    assert installed == SCRIPTS
    bindir = Path(sys.executable).parent
    for name in SCRIPTS:
        assert (bindir / name).is_file(), f'{name} not in {bindir}'


def test_scenarios_are_package_data():
    """Every config/*.yaml is installed as railvib_ros/scenarios/*.yaml."""
    expected = sorted(p.name for p in (REPO_ROOT / 'config').glob('*.yaml'))
    assert 'soft_passenger.yaml' in expected     # the default scenario is part of the layout
    scenarios = importlib.resources.files('railvib_ros') / 'scenarios'
    installed = sorted(p.name for p in scenarios.iterdir() if p.name.endswith('.yaml'))
    assert installed == expected
    for name in expected:
        assert (scenarios / name).read_bytes() == (REPO_ROOT / 'config' / name).read_bytes()


def test_every_module_is_installed():
    """Each railvib_ros/**/*.py of the source tree is in the installed package."""
    import railvib_ros

    installed = Path(railvib_ros.__file__).parent
    source = REPO_ROOT / 'railvib_ros'
    missing = [str(p.relative_to(source)) for p in source.rglob('*.py')
               if '__pycache__' not in p.parts
               and not (installed / p.relative_to(source)).is_file()]
    assert not missing, f'reinstall (pip install --no-deps .); not installed: {missing}'


def test_ros_pins_match_between_build_and_run():
    """Build requirements, the [test] extra and the [ros] extra pin the same ROS release."""
    build = _pins(PYPROJECT['build-system']['requires'])
    extras = PYPROJECT['project']['optional-dependencies']
    test, run = _pins(extras['test']), _pins(extras['ros'])
    assert build == test  # test_colcon builds with the [test] extra's generators
    shared = set(build) & set(run)
    assert {'ros-jazzy-std-msgs', 'ros-rosidl-runtime-c', 'ros-rosidl-generator-py'} <= shared
    assert {name: build[name] for name in shared} == {name: run[name] for name in shared}
    assert run['ros-jazzy-rclpy'] == '7.1.6'


def test_core_imports_without_ros():
    """``import railvib_ros`` pulls in neither rclpy nor the generated messages."""
    import subprocess

    code = ('import sys, railvib_ros; '
            'bad = [m for m in ("rclpy", "railvib_ros.msg") if m in sys.modules]; '
            'sys.exit(str(bad) if bad else 0)')
    result = subprocess.run([sys.executable, '-P', '-c', code], capture_output=True,
                            text=True, cwd=REPO_ROOT)
    assert result.returncode == 0, result.stderr


def _doc_table_names(text, header):
    """First-column names (in backticks) of the markdown table under ``| header |``."""
    lines = text.splitlines()
    start = next(i for i, ln in enumerate(lines) if ln.startswith(f'| {header} |'))
    names = []
    for ln in lines[start + 2:]:
        if not ln.startswith('|'):
            break
        names.append(ln.split('|')[1].strip().strip('`'))
    return names


def test_install_doc_lists_every_console_script_and_extra():
    """docs/install.md names each console script and each extra of pyproject.toml, once."""
    text = (REPO_ROOT / 'docs' / 'install.md').read_text(encoding='utf-8')
    scripts = _doc_table_names(text, 'console script')
    extras = _doc_table_names(text, 'extra')
    assert sorted(scripts) == sorted(PYPROJECT['project']['scripts'])
    assert sorted(extras) == sorted(PYPROJECT['project']['optional-dependencies'])


def test_wheel_carries_only_the_c_typesupports():
    """The pip build generates what Python messages use: no C++ generator or typesupport.

    rclpy and the Fast DDS RMW read the C typesupports; the C++ ones were half of the
    message build (issue 24 item 6; bench/bench_build.py). colcon keeps them
    (test_colcon builds with RAILVIB_ROS_PYTHON_ONLY off).
    """
    files = importlib.metadata.files('railvib_ros') or []
    libs = sorted(Path(str(f)).name for f in files
                  if re.fullmatch(r'librailvib_ros__.*\.so', Path(str(f)).name))
    if not libs and not os.environ.get('CI'):
        pytest.skip('installed without the ROS messages (RAILVIB_ROS_MSGS=0 or no generators)')
    assert libs == [f'librailvib_ros__{t}.so' for t in (
        'rosidl_generator_c', 'rosidl_generator_py', 'rosidl_typesupport_c',
        'rosidl_typesupport_fastrtps_c', 'rosidl_typesupport_introspection_c')]
