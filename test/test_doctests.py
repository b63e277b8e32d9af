"""The Examples sections of the public entry points run as written (doctest).

One module per line in :data:`MODULES`; each must hold at least one example and none may
fail. Examples are small (a second at most per module), so that they stay run.
"""

import doctest
import importlib

import pytest

MODULES = [
    "railvib_ros.analysis._common",
    "railvib_ros.analysis.weighting",
    "railvib_ros.analysis.din4150_2",
    "railvib_ros.analysis.din4150_3",
    "railvib_ros.analysis.fta",
    "railvib_ros.analysis.bs6472",
    "railvib_ros.analysis.assessment",
]


@pytest.mark.parametrize("name", MODULES)
def test_examples_run(name):
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0, f"{name} has no examples"
    assert result.failed == 0, f"{result.failed} of {result.attempted} examples of {name} failed"
