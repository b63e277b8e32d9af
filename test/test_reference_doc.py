"""docs/reference.md lists each output file's columns as the code writes them."""

from pathlib import Path

import pytest

from railvib_ros.analysis import exceedance
from railvib_ros.campaign import items
from railvib_ros.io import device, results, seismo
from railvib_ros.monitoring import score

DOC = (Path(__file__).resolve().parents[1] / "docs" / "reference.md").read_text()


@pytest.mark.parametrize("columns", [
    results.BANDS_COLUMNS, results.EVENTS_COLUMNS, results.ASSESSMENT_COLUMNS,
    seismo.EVENT_COLUMNS, exceedance.TRUTH_COLUMNS, device.INTERVAL_COLUMNS,
    device.SOH_COLUMNS, device.ALARM_COLUMNS, items.EVENT_COLUMNS, score.COLUMNS,
    score.SCORE_COLUMNS,
], ids=lambda c: c[0] + "…" + c[-1])
def test_columns_listed_as_written(columns):
    assert f"`{','.join(columns)}`" in DOC
