"""flake8 over the package, the tests and the benchmarks (configuration: setup.cfg)."""

import subprocess
import sys
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]
LINTED = ('railvib_ros', 'test', 'bench')


def test_flake8():
    """No flake8 error in railvib_ros/, test/ and bench/ (generated railvib_ros/msg excluded)."""
    targets = [name for name in LINTED if (REPO_ROOT / name).is_dir()]
    assert 'railvib_ros' in targets
    result = subprocess.run([sys.executable, '-m', 'flake8', *targets], cwd=REPO_ROOT,
                            capture_output=True, text=True)
    assert result.returncode == 0, f'flake8 found errors:\n{result.stdout}{result.stderr}'
