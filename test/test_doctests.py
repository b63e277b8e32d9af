"""The Examples sections of the public entry points run as written (doctest)."""

import doctest
import importlib

import pytest

MODULES = [
    "railvib_ros.util.lazy",
    "railvib_ros.config",
    "railvib_ros.ground.rayleigh",
    "railvib_ros.instruments.transducers",
    "railvib_ros.site.traffic",
    "railvib_ros.campaign.items",
    "railvib_ros.monitoring.score",
    "railvib_ros.monitoring.device",
]


@pytest.mark.parametrize("name", MODULES)
def test_examples_run(name):
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0, f"{name} has no example"
    assert result.failed == 0
