"""The Examples sections of the public entry points run and print what they show (doctest).

One module per line in ``MODULES``; each listed module must hold at least one example.
"""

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
    "railvib_ros.track.params",
    "railvib_ros.track.layout",
    "railvib_ros.track.model",
    "railvib_ros.track.vehicle",
    "railvib_ros.track.unevenness",
    "railvib_ros.track.defects",
    "railvib_ros.analysis._common",
    "railvib_ros.analysis.weighting",
    "railvib_ros.analysis.din4150_2",
    "railvib_ros.analysis.din4150_3",
    "railvib_ros.analysis.fta",
    "railvib_ros.analysis.bs6472",
    "railvib_ros.analysis.assessment",
    "railvib_ros.io.cache",
    "railvib_ros.ground.table",
    "railvib_ros.ground.layered",
    "railvib_ros.chain.prediction",
    "railvib_ros.chain.line_array",
    "railvib_ros.chain.coupling",
]

FLAGS = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE


@pytest.mark.parametrize("name", MODULES)
def test_examples_run(name):
    module = importlib.import_module(name)
    tests = [t for t in doctest.DocTestFinder().find(module) if t.examples]
    assert tests, f"{name} has no Examples"
    report = []
    runner = doctest.DocTestRunner(optionflags=FLAGS)
    for test in tests:
        runner.run(test, out=report.append)
    result = runner.summarize(verbose=False)
    assert result.failed == 0, "".join(report)
