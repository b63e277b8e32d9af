"""Docstring conventions (numpydoc, checked by pydocstyle) over the package, tests, benchmarks.

The package and bench/ follow the numpy convention of setup.cfg [pydocstyle].  Test modules,
classes and functions may go without a docstring (their names say what they test), but the
docstrings they do have follow the same convention.
"""

from pathlib import Path

from pydocstyle import check
from pydocstyle.config import ConfigurationParser
from pydocstyle.violations import conventions

REPO_ROOT = Path(__file__).resolve().parents[1]
PACKAGE_CODES = set(conventions.numpy) - {'D105'}  # as setup.cfg [pydocstyle]
TEST_CODES = PACKAGE_CODES - {'D100', 'D101', 'D102', 'D103'}
# As the pydocstyle command does: a property's docstring may describe it (no D401); check()
# applies no property decorators unless given.
PROPERTY_DECORATORS = set(ConfigurationParser.DEFAULT_PROPERTY_DECORATORS.split(','))


def _python_files(folder):
    """Python files under ``folder``, except caches and the generated messages."""
    root = REPO_ROOT / folder
    skipped = {'__pycache__', 'msg', 'build', 'install', 'log'}
    return sorted(str(p) for p in root.rglob('*.py')
                  if not skipped.intersection(p.relative_to(root).parts[:-1]))


def _violations(files, codes):
    # check() yields the violations, and the exception for a file it could not parse.
    return [repr(e) if isinstance(e, Exception) else str(e)
            for e in check(files, select=sorted(codes),
                           property_decorators=PROPERTY_DECORATORS)]


def test_pep257_package_and_bench():
    """Docstrings of railvib_ros/ and bench/ follow the numpy convention."""
    files = _python_files('railvib_ros') + _python_files('bench')
    assert files
    errors = _violations(files, PACKAGE_CODES)
    assert not errors, '\n'.join(errors)


def test_pep257_tests():
    """Docstrings of test/ follow the numpy convention (missing ones allowed)."""
    files = _python_files('test')
    assert files
    errors = _violations(files, TEST_CODES)
    assert not errors, '\n'.join(errors)
