"""Shared test fixtures: the installed package, ROS isolation and the ``requires_ros`` marker.

* Tests run against the installed ``railvib_ros`` (with its generated messages).  Importing the
  source tree instead is a usage error (override: ``RAILVIB_TEST_SOURCE_TREE=1``).
* ``@pytest.mark.requires_ros``: the test needs rclpy.  It is skipped only when rclpy is not
  installed at all; with ``CI=true`` it is never skipped but fails.  A broken rclpy
  installation is not "absent": the test runs and fails with the import error.
* Each test process claims its own ``ROS_DOMAIN_ID`` (a lock file per domain id, so concurrent
  pytest runs and xdist workers on one machine never share a domain) and exports it, so the
  node processes the tests spawn inherit it.  Fixtures: ``ros_domain_id``, ``ros_env``.
* The benches (``bench/*.py``, scripts, not a package) are run at toy size by the tests so
  they cannot rot: fixture ``bench``, ``bench(name)`` → the script loaded as a module.
* The on-disk cache (ground tables, supports) is a temporary directory of the test run,
  exported as ``RAILVIB_CACHE_DIR`` (the node processes inherit it) and removed at the end:
  the user's ``~/.cache/railvib_ros`` (or own ``RAILVIB_CACHE_DIR``) is left alone.
  ``RAILVIB_TEST_CACHE_DIR=DIR`` keeps a test cache in DIR across runs instead (faster).
"""

import fcntl
import importlib.util
import os
import tempfile
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
IN_CI = os.environ.get('CI', '').strip().lower() in ('1', 'true', 'yes')
ROS_AVAILABLE = importlib.util.find_spec('rclpy') is not None

# Domain ids 1..100: 0 is everybody's default, and ids above 101 may collide with the
# ephemeral port range on Linux (ROS 2 "ROS_DOMAIN_ID" documentation).
_DOMAIN_IDS = range(1, 101)
_domain_lock = None  # the open lock file of the claimed domain id, held for the session


def _claim_domain_id():
    """Claim a domain id no other live process on this machine holds; return it."""
    global _domain_lock
    lock_dir = Path(tempfile.gettempdir()) / 'railvib_ros_domain_ids'
    lock_dir.mkdir(exist_ok=True)
    ids = list(_DOMAIN_IDS)
    start = os.getpid() % len(ids)
    for domain_id in ids[start:] + ids[:start]:
        handle = open(lock_dir / f'{domain_id}.lock', 'w')
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        handle.write(f'{os.getpid()}\n')
        handle.flush()
        _domain_lock = handle
        return domain_id
    raise RuntimeError(f'all ROS domain ids {ids[0]}..{ids[-1]} are held by other test runs')


def subprocess_env(env=None):
    """Return a copy of ``env`` (default ``os.environ``) fit for spawning another interpreter.

    The ROS wheels' bootstrapper marks an interpreter it has re-executed with
    ``_ROS_WHEELS_BOOTSTRAP_COMPLETE`` and its own ``LD_LIBRARY_PATH``; a child running a
    different environment's Python must bootstrap itself, so both are removed.
    """
    env = dict(os.environ if env is None else env)
    env.pop('_ROS_WHEELS_BOOTSTRAP_COMPLETE', None)
    env.pop('LD_LIBRARY_PATH', None)
    return env


def pytest_configure(config):
    """Check that the installed package is tested, and claim this run's ROS domain id."""
    spec = importlib.util.find_spec('railvib_ros')
    origin = Path(spec.origin).resolve() if spec and spec.origin else None
    if origin is None:
        raise pytest.UsageError(
            'railvib_ros is not installed: run `pip install ".[ros,test]"` first')
    if (REPO_ROOT / 'railvib_ros') in origin.parents and \
            not os.environ.get('RAILVIB_TEST_SOURCE_TREE'):
        raise pytest.UsageError(
            f'railvib_ros is imported from the source tree ({origin}), which has no generated '
            'messages: install it (`pip install ".[ros,test]"`) and run `pytest`, not '
            '`python -m pytest` (that puts the current directory first on sys.path); '
            'RAILVIB_TEST_SOURCE_TREE=1 allows it for a quick run of ROS-free tests')
    # every process its own domain id: the run's, and each pytest-xdist worker's
    os.environ['ROS_DOMAIN_ID'] = str(_claim_domain_id())
    if os.environ.get('PYTEST_XDIST_WORKER') and os.environ.get(_SESSION_ENV):
        return      # a worker: the key and the cache of the run that started it
    # one graph key for the session (docs/security.md): graphs started by the tests, their
    # listeners and the recorders share it, so the tests' own publishers are insiders; a
    # test of an outsider uses a plain rclpy node
    from railvib_ros.stream import integrity
    global _key_dir
    _key_dir = tempfile.mkdtemp(prefix='railvib_test_key_')
    os.environ[integrity.KEY_ENV] = str(integrity.create_key_file(_key_dir))
    _use_test_cache()
    os.environ[_SESSION_ENV] = str(os.getpid())


_test_cache = None  # the temporary cache directory of this run (removed at its end)
_key_dir = None     # the directory of this run's graph key (removed at its end)
# set by the run for the pytest-xdist workers it starts: they share its key and cache
_SESSION_ENV = '_RAILVIB_TEST_SESSION'


def _use_test_cache():
    """Point ``RAILVIB_CACHE_DIR`` at this run's cache (temporary, or RAILVIB_TEST_CACHE_DIR)."""
    global _test_cache
    keep = os.environ.get('RAILVIB_TEST_CACHE_DIR', '').strip()
    if keep:
        os.environ['RAILVIB_CACHE_DIR'] = keep
        return
    _test_cache = tempfile.mkdtemp(prefix='railvib_test_cache_')
    os.environ['RAILVIB_CACHE_DIR'] = _test_cache


def pytest_unconfigure(config):
    """Remove this run's temporary cache and the session's graph key."""
    import shutil
    if _test_cache is not None:
        shutil.rmtree(_test_cache, ignore_errors=True)
    if _key_dir is not None:
        shutil.rmtree(_key_dir, ignore_errors=True)


def pytest_report_header(config):
    """Show what is tested: the installed package, rclpy and the ROS domain id."""
    import railvib_ros
    return [f'railvib_ros {railvib_ros.__version__} from {Path(railvib_ros.__file__).parent}',
            f'rclpy installed: {ROS_AVAILABLE}; CI: {IN_CI}; '
            f'ROS_DOMAIN_ID={os.environ.get("ROS_DOMAIN_ID")}']


def pytest_runtest_setup(item):
    """Skip (locally) or fail (in CI) ``requires_ros`` tests when rclpy is absent."""
    if item.get_closest_marker('requires_ros') is None or ROS_AVAILABLE:
        return
    text = 'rclpy is not installed (pip install ".[ros]")'
    if IN_CI:
        pytest.fail(f'{text}, but CI=true requires the ROS tests to run', pytrace=False)
    pytest.skip(text)


@pytest.fixture(scope='session')
def ros_domain_id():
    """Return the ROS domain id of this test process (also exported as ``ROS_DOMAIN_ID``)."""
    return int(os.environ['ROS_DOMAIN_ID'])


@pytest.fixture
def ros_env(ros_domain_id):
    """Return an environment for spawning ROS node processes in this test's domain.

    ``PYTHONSAFEPATH=1`` keeps a child's current or script directory off ``sys.path``, so a
    child started in the repository still imports the installed package.
    """
    env = subprocess_env()
    env['ROS_DOMAIN_ID'] = str(ros_domain_id)
    env['PYTHONSAFEPATH'] = '1'
    env['PYTHONUNBUFFERED'] = '1'
    return env


@pytest.fixture
def bench():
    """Return ``load(name)``: ``bench/<name>.py`` loaded as a module (call its ``main``)."""
    def load(name):
        spec = importlib.util.spec_from_file_location(name, REPO_ROOT / 'bench' / f'{name}.py')
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        return mod
    return load
