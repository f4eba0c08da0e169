"""`--lr-schedule cosine`: the rate each epoch is trained with, an interrupted run resumed onto the same curve,
and resumes that would bend the curve refused in one line."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import pytest
import torch

from dpl_data.cli import main
from tests.conftest import tree_hashes
from tests.train_datasets import record_dataset
from train.models import model_spec
from train.run_dir import load_checkpoint, save_checkpoint
from train.trainer import TrainOptions, train


@pytest.fixture(scope="module")
def handover(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("schedule") / "handover"
    record_dataset(root, "handover", ["1", "3"], steps=40, images=False)
    return root


class Killed(Exception):
    pass


def _train(data: Path, out: Path, epochs: int, schedule: str, resume: bool = False,
           kill_after: int | None = None) -> list[dict[str, float]]:
    spec = model_spec("lstm")
    options = TrainOptions(data=data, out=out, epochs=epochs, batch_size=16, learning_rate=2e-3, seed=3,
                           checkpoint_every=2, device="cpu", resume=resume, lr_schedule=schedule)

    def progress(epoch: int, total: int, row: dict[str, float]) -> None:
        if epoch == kill_after:  # after the epoch's checkpoint: what a killed process leaves
            raise Killed

    return train(spec, spec.config(nx=5, ny=5, hidden=8), options, progress).rows


def _csv(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as handle:
        return list(csv.DictReader(handle))


def test_cosine_trains_each_epoch_at_half_a_cosine_from_lr_to_near_zero_and_constant_keeps_lr(handover, tmp_path):
    cosine = _train(handover, tmp_path / "cosine", epochs=5, schedule="cosine")
    expected = [2e-3 * 0.5 * (1 + math.cos(math.pi * (e - 1) / 5)) for e in range(1, 6)]
    assert [r["lr"] for r in cosine] == pytest.approx(expected, rel=1e-12)
    assert cosine[-1]["lr"] < cosine[0]["lr"] / 10
    assert [float(r["lr"]) for r in _csv(tmp_path / "cosine" / "metrics.csv")] == pytest.approx(expected)
    constant = _train(handover, tmp_path / "constant", epochs=3, schedule="constant")
    assert [r["lr"] for r in constant] == [2e-3] * 3
    # the schedule changes training, not only the column: epoch 1 agrees, epoch 2 (a lower rate) does not
    assert constant[0]["train_loss"] == cosine[0]["train_loss"]
    assert constant[1]["train_loss"] != cosine[1]["train_loss"]


def test_a_cosine_run_killed_mid_way_resumes_onto_the_curve_of_an_uninterrupted_one(handover, tmp_path):
    straight = _train(handover, tmp_path / "straight", epochs=4, schedule="cosine")
    with pytest.raises(Killed):
        _train(handover, tmp_path / "split", epochs=4, schedule="cosine", kill_after=2)
    resumed = _train(handover, tmp_path / "split", epochs=4, schedule="cosine", resume=True)
    drop = "seconds"
    assert [{k: v for k, v in r.items() if k != drop} for r in resumed] == \
        [{k: v for k, v in r.items() if k != drop} for r in straight]


def _one_line_error(capsys, argv: list[str], *expected: str) -> None:
    code = main(argv)
    err = capsys.readouterr().err.strip()
    assert code == 2, err
    assert len(err.splitlines()) == 1 and err.startswith("dpl: error: "), err
    for text in expected:
        assert text in err, err


def test_resuming_with_another_schedule_length_or_rate_is_refused_and_nothing_is_written(handover, tmp_path,
                                                                                         capsys):
    run = tmp_path / "run"
    base = ["train", "lstm", "--data", str(handover), "--out", str(run), "--checkpoint-every", "1"]
    assert main([*base, "--epochs", "2", "--lr-schedule", "cosine", "--lr", "0.002"]) == 0
    before = tree_hashes(run)
    _one_line_error(capsys, [*base, "--resume", "--epochs", "4", "--lr-schedule", "cosine", "--lr", "0.002"],
                    "checkpoint.pt", "cosine over 2 epochs", "--epochs 2", "not 4")
    _one_line_error(capsys, [*base, "--resume", "--epochs", "2", "--lr-schedule", "cosine"], "--lr 0.002")
    _one_line_error(capsys, [*base, "--resume", "--epochs", "4"], "trained with --lr-schedule cosine",
                    "not constant")
    assert tree_hashes(run) == before
    _one_line_error(capsys, [*base[:-2], "--out", str(tmp_path / "new"), "--lr-schedule", "linear"],
                    "unknown --lr-schedule 'linear'", "constant, cosine")
    assert not (tmp_path / "new").exists()


def test_a_run_from_before_the_lr_column_resumes_with_its_columns_in_line(handover, tmp_path):
    run = tmp_path / "old"
    _train(handover, run, epochs=2, schedule="constant")
    checkpoint = load_checkpoint(run / "checkpoint.pt", "lstm")  # as such a run left it: no lr, no schedule
    checkpoint["metrics"] = [{k: v for k, v in row.items() if k != "lr"} for row in checkpoint["metrics"]]
    del checkpoint["lr_schedule"]
    save_checkpoint(run / "checkpoint.pt", checkpoint)
    _train(handover, run, epochs=3, schedule="constant", resume=True)
    rows = _csv(run / "metrics.csv")
    assert "lr" not in rows[0] and [int(r["epoch"]) for r in rows] == [1, 2, 3]
    assert all(None not in r and all(v != "" for v in r.values()) for r in rows)  # no value under another name
    assert float(rows[2]["train_loss"]) > 0 and torch.isfinite(torch.tensor(float(rows[2]["seconds"])))
