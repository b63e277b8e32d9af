"""bench/bench_track.py runs at toy size and its equality check passes (keeps it from rotting)."""

import subprocess
import sys
from pathlib import Path

BENCH = Path(__file__).resolve().parents[1] / "bench" / "bench_track.py"


def test_bench_track_quick_runs_and_agrees_with_the_numpy_twin(tmp_path):
    """--quick: the compiled (or default) step loop equals the numpy twin to rounding."""
    out = subprocess.run([sys.executable, str(BENCH), "--quick"], capture_output=True,
                         text=True, timeout=600, cwd=tmp_path)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "equality check: OK" in out.stdout
    for figure in ("warm wall time", "reference (numpy twin", "fresh process"):
        assert figure in out.stdout
