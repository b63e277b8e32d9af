"""Benchmark of the message build that ``pip install .`` runs (setup.py drives CMake).

Run ``python3 bench/bench_build.py`` in a venv that has the message generators (the ``test``
extra installs them, with cmake and a C++ compiler on the machine), or ``--quick`` (one
message, for CI). Printed, all in the same run so that ratios survive a noisy machine:

* the reference: CMakeLists.txt with every generator, as colcon builds it (C and C++
  typesupports);
* the wheel's build, ``-DRAILVIB_ROS_PYTHON_ONLY=ON`` (the C typesupports and the Python
  extensions only, what rclpy loads);

each as CMake configure, build (``--jobs``, default one per core, as setup.py) and install:
wall time, the CPU time of the compilers and generators (children of this process), and the
number of compiled sources; then the ratios, and the load average before and after.
The pip overhead around it (the isolated build environment, setuptools) is not included:
docs/install.md gives the whole ``pip install`` figures.
"""

import argparse
import os
import re
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
QUICK_MSG = 'SleeperForces.msg'   # one message that needs no other of this package


def _prefix():
    """Return the prefix holding the ROS generators' ament index (this venv), or exit."""
    marker = Path('share/ament_index/resource_index/packages/rosidl_default_generators')
    if not (Path(sys.prefix) / marker).is_file():
        raise SystemExit(f'bench_build: no ROS message generators under {sys.prefix} '
                         "(install the test extra: pip install '.[ros,test]')")
    if not shutil.which('cmake'):
        raise SystemExit('bench_build: cmake not found')
    return sys.prefix


def _source(dest, quick):
    """Copy what CMakeLists.txt reads to ``dest`` (one message with ``quick``)."""
    dest.mkdir(parents=True)
    for name in ('CMakeLists.txt', 'package.xml', 'pyproject.toml'):
        shutil.copy2(REPO / name, dest / name)
    ignore = shutil.ignore_patterns('__pycache__', '*.pyc', '*.so')
    for name in ('scripts', 'config', 'railvib_ros'):
        shutil.copytree(REPO / name, dest / name, ignore=ignore)
    (dest / 'msg').mkdir()
    for msg in sorted((REPO / 'msg').glob('*.msg')):
        if not quick or msg.name == QUICK_MSG:
            shutil.copy2(msg, dest / 'msg' / msg.name)
    return dest


def _phase(cmd, env, log):
    """Run one phase; return (wall s, children CPU s)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    with open(log, 'ab') as fh:
        done = subprocess.run([str(c) for c in cmd], env=env, stdout=fh,
                              stderr=subprocess.STDOUT)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode:
        tail = '\n'.join(Path(log).read_text(errors='replace').splitlines()[-30:])
        raise SystemExit(f'{tail}\nbench_build: {" ".join(map(str, cmd))} failed')
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def build(work, name, python_only, jobs, quick):
    """Configure, build and install one variant in ``work/name``; return the figures."""
    prefix = _prefix()
    env = dict(os.environ, AMENT_PREFIX_PATH=prefix, CMAKE_PREFIX_PATH=prefix)
    env.pop('PYTHONSAFEPATH', None)  # the rosidl generator scripts run as plain scripts
    root = work / name
    src = _source(root / 'src', quick)
    bld, inst, log = root / 'build', root / 'install', root / 'log.txt'
    out = {}
    out['configure'] = _phase(
        ['cmake', '-S', src, '-B', bld, '-DCMAKE_BUILD_TYPE=Release',
         f'-DCMAKE_INSTALL_PREFIX={inst}', '-DBUILD_TESTING=OFF',
         f'-DRAILVIB_ROS_PYTHON_ONLY={"ON" if python_only else "OFF"}',
         f'-DPython3_EXECUTABLE={sys.executable}'], env, log)
    out['build'] = _phase(['cmake', '--build', bld, '--parallel', str(jobs)], env, log)
    out['install'] = _phase(['cmake', '--install', bld], env, log)
    text = log.read_text(errors='replace')
    out['sources'] = len(re.findall(r'Building (?:C|CXX) object', text))
    out['libraries'] = len(list((inst / 'lib').glob('lib*.so')))
    return out


def _report(name, r):
    total_w = sum(r[p][0] for p in ('configure', 'build', 'install'))
    total_c = sum(r[p][1] for p in ('configure', 'build', 'install'))
    print(f'{name:<28} configure {r["configure"][0]:6.1f} s  build {r["build"][0]:6.1f} s  '
          f'install {r["install"][0]:4.1f} s  = {total_w:6.1f} s wall, {total_c:6.1f} s CPU; '
          f'{r["sources"]} sources compiled, {r["libraries"]} libraries')
    return total_w, total_c


def main(argv=None):
    """Build both variants and print the figures; return 0."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n', 1)[0])
    ap.add_argument('--jobs', type=int, default=max(1, os.cpu_count() or 1),
                    help='parallel build jobs (default: one per core, as setup.py)')
    ap.add_argument('--quick', action='store_true', help=f'one message ({QUICK_MSG})')
    args = ap.parse_args(argv)
    if args.jobs < 1:
        ap.error(f'--jobs = {args.jobs}: must be >= 1')
    _prefix()
    print(f'load average before: {" ".join(f"{x:.2f}" for x in os.getloadavg())}; '
          f'{os.cpu_count()} cores, --jobs {args.jobs}'
          f'{", quick: " + QUICK_MSG if args.quick else ", all messages"}')
    with tempfile.TemporaryDirectory(prefix='railvib_bench_build_') as tmp:
        work = Path(tmp)
        ref = build(work, 'all', False, args.jobs, args.quick)
        new = build(work, 'python_only', True, args.jobs, args.quick)
    rw, rc = _report('all generators (colcon)', ref)
    nw, nc = _report('python-only (the wheel)', new)
    print(f'python-only / all: {nw / rw:.2f} wall, {nc / rc:.2f} CPU, '
          f'{new["sources"]} / {ref["sources"]} sources')
    print(f'load average after: {" ".join(f"{x:.2f}" for x in os.getloadavg())}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
