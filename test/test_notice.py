"""A step that takes more than 2 s says what it is doing (issue 24 item 7); a fast one is quiet."""

import io
import time

from railvib_ros.util import notice as _notice
from railvib_ros.io import cache


def test_a_slow_step_says_what_it_does_and_when_it_is_done():
    out = io.StringIO()
    with _notice.slow_step("computing a thing", after=0.05, stream=out):
        time.sleep(0.3)
    lines = out.getvalue().splitlines()
    assert lines[0] == "railvib_ros: computing a thing ..."
    assert lines[1].startswith("railvib_ros: computing a thing: done in ")
    assert float(lines[1].split("done in ")[1].rstrip(" s")) >= 0.3 - 0.01
    assert len(lines) == 2


def test_a_fast_step_is_silent():
    out = io.StringIO()
    with _notice.slow_step("computing a thing", after=0.5, stream=out):
        pass
    time.sleep(0.6)          # the timer would have fired by now
    assert out.getvalue() == ""


def test_the_default_threshold_is_two_seconds():
    assert _notice.AFTER == 2.0


def test_a_slow_cache_miss_names_what_it_computes(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(_notice, "AFTER", 0.05)
    arrays, hit = cache.load_or_compute("k" * 16, lambda: time.sleep(0.3) or {"a": [1.0]},
                                        directory=tmp_path, what="computing the table")
    err = capsys.readouterr().err
    assert not hit
    assert f"railvib_ros: computing the table; cached in {tmp_path} afterwards ..." in err
    # a hit is quiet
    cache.load_or_compute("k" * 16, lambda: {"a": [2.0]}, directory=tmp_path, what="x")
    assert capsys.readouterr().err == ""
