"""`dpl reproduce lstm --quick` end to end (slow: a few minutes on 2 cores): the report's structure."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from train.eval.trajectory_error import TIME_SCALES

pytestmark = pytest.mark.slow


def test_reproduce_lstm_quick_writes_a_report_with_every_table_and_the_papers_numbers(tmp_path: Path):
    out = tmp_path / "repro"
    done = subprocess.run([sys.executable, "-m", "dpl_data.cli", "reproduce", "lstm", "--quick", "--out", str(out)],
                          cwd=tmp_path, capture_output=True, text=True, timeout=1500)
    assert done.returncode == 0, done.stderr
    report = (out / "REPORT.md").read_text()
    for heading in ("## Trajectory error, eq. (3), test split", "### Human at 1x", "### Human at 0.5x",
                    "## The paper's numbers"):
        assert heading in report
    for scale in TIME_SCALES:
        assert f"| {scale:g}x |" in report
    for column in ("none (neutral, 50 Hz)", "replay-nearest (neutral, 50 Hz)", "lstm 1-speed (neutral, 50 Hz)",
                   "lstm 5-speed (neutral, 50 Hz)", "promp (neutral, 50 Hz)", "expert (neutral, 50 Hz)"):
        assert column in report
    assert "| Ave. |" in report and "Mean arrival lead" in report
    assert (out / "runs" / "lstm-5speed" / "best.pt").is_file()
    refused = subprocess.run([sys.executable, "-m", "dpl_data.cli", "reproduce", "lstm", "--quick", "--out", str(out)],
                             cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert refused.returncode == 2 and "exists already" in refused.stderr
