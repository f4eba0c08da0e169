"""`dpl reproduce qdm|ssarnn|lstm --quick` end to end (slow: minutes each on 2 cores): the report's structure,
reuse of a finished OUT with `--resume --no-train`, and the refusal of an existing OUT."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from train.eval import reproduce_qdm, reproduce_ssarnn
from train.eval.trajectory_error import TIME_SCALES

pytestmark = pytest.mark.slow


def _dpl(cwd: Path, *args: str, timeout: float = 1800) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "dpl_data.cli", *args], cwd=cwd, capture_output=True, text=True,
                          timeout=timeout)


def _assert_refused(tmp_path: Path, paper: str, out: Path) -> None:
    refused = _dpl(tmp_path, "reproduce", paper, "--quick", "--out", str(out), timeout=120)
    assert refused.returncode == 2 and "exists already" in refused.stderr
    assert len(refused.stderr.strip().splitlines()) == 1


def test_reproduce_qdm_quick_reports_every_run_and_column_and_reevaluates_without_training(tmp_path: Path):
    out = tmp_path / "qdm"
    done = _dpl(tmp_path, "reproduce", "qdm", "--quick", "--out", str(out))
    assert done.returncode == 0, done.stderr
    report = (out / "REPORT.md").read_text()
    for heading in ("## Training", "## Table I: success rate of the stacking task [%]",
                    "## The paper's numbers beside ours (Table I)", "## Pictures", "Wall time: record "):
        assert heading in report
    for plan in reproduce_qdm.RUNS:  # epochs reached, asked, the paper's
        assert f"| {plan.name} | " in report
        assert f"| {reproduce_qdm.QUICK_EPOCHS} | {reproduce_qdm.QUICK_EPOCHS} | 10000 |" in report
    for column in reproduce_qdm.QUICK_TABLE_I:
        assert f"{column.name} (neutral, 70 Hz)" in report
    assert "qdm+input-ratio-0+hold (neutral, 70 Hz)" in report  # fed its own pose, held at the demo's length
    for row in (*reproduce_qdm.QUICK_POSITIONS, "Ave."):
        assert f"| {row} | " in report
    for label in reproduce_qdm.PAPER_TABLE_I:
        assert f"{label}: paper" in report
    assert "| B | 90 | " in report  # the paper's numbers stand where we did not evaluate
    assert "(eval/qdm-70hz-neutral/trajectories.png)" in report
    assert (out / "eval" / "qdm-70hz-neutral" / "hidden_pca.png").is_file()

    metrics = {plan.name: (out / "runs" / plan.name / "metrics.csv").read_bytes() for plan in reproduce_qdm.RUNS}
    (out / "runs" / "qdm.log").write_text("a log beside the runs\n")
    (out / "runs" / "qdm" / "snap").mkdir()
    again = _dpl(tmp_path, "reproduce", "qdm", "--quick", "--out", str(out), "--resume", "--no-train")
    assert again.returncode == 0, again.stderr
    assert "training" not in again.stderr and "continuing" not in again.stderr
    assert {plan.name: (out / "runs" / plan.name / "metrics.csv").read_bytes() for plan in reproduce_qdm.RUNS} == \
        metrics
    assert "– (as they stand)" in (out / "REPORT.md").read_text()
    _assert_refused(tmp_path, "qdm", out)


def test_reproduce_ssarnn_quick_reports_models_1_to_6_static_and_moving(tmp_path: Path):
    out = tmp_path / "ssarnn"
    done = _dpl(tmp_path, "reproduce", "ssarnn", "--quick", "--out", str(out))
    assert done.returncode == 0, done.stderr
    report = (out / "REPORT.md").read_text()
    for heading in ("## Training (models of Table I)", "## Static towel (Table II) [%]",
                    "## Moving towel (Table III) [%]", "### Table II, static", "### Table III, moving",
                    "## Pictures", "Wall time: record "):
        assert heading in report
    for n in range(1, 7):
        assert f"| model-{n} | " in report
        assert f"model-{n} (neutral, 10 Hz)" in report and f"model-{n} (move-A-E, 10 Hz)" in report
        assert f"model {n}: paper" in report
    for name in ("none", "replay-mean", "replay-nearest", "expert"):
        assert f"{name} (neutral, 10 Hz)" in report and f"{name} (move-E-A, 10 Hz)" in report
    for row in (*reproduce_ssarnn.QUICK_POSITIONS, "A→E", "E→A", "Ave."):
        assert f"| {row} | " in report
    assert f"| {reproduce_ssarnn.QUICK_EPOCHS} | {reproduce_ssarnn.QUICK_EPOCHS} | 4000 |" in report
    assert "| E→A | 5 | " in report  # paper 001 Table III, model 1: 1 of 20
    assert '"overlap_px"' in (out / "data" / "towel" / "dataset.json").read_text()
    _assert_refused(tmp_path, "ssarnn", out)


def test_reproduce_lstm_quick_writes_a_report_with_every_table_and_the_papers_numbers(tmp_path: Path):
    out = tmp_path / "repro"
    done = _dpl(tmp_path, "reproduce", "lstm", "--quick", "--out", str(out), timeout=1500)
    assert done.returncode == 0, done.stderr
    report = (out / "REPORT.md").read_text()
    for heading in ("## Training", "## Trajectory error, eq. (3), test split", "### Human at 1x",
                    "### Human at 0.5x", "## The paper's numbers", "Wall time: record "):
        assert heading in report
    for scale in TIME_SCALES:
        assert f"| {scale:g}x |" in report
    for column in ("none (neutral, 50 Hz)", "replay-nearest (neutral, 50 Hz)", "lstm-1speed (neutral, 50 Hz)",
                   "lstm-5speed (neutral, 50 Hz)", "promp (neutral, 50 Hz)", "expert (neutral, 50 Hz)"):
        assert column in report
    assert "| Ave. |" in report and "Mean arrival lead" in report
    assert (out / "runs" / "lstm-5speed" / "best.pt").is_file()
    _assert_refused(tmp_path, "lstm", out)
