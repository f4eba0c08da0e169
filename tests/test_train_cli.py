"""`dpl train`: bad input gets one line on stderr and exit code 2, and nothing is written."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from dpl_data.cli import main
from dpl_data.synthetic import make_synthetic_dataset
from tests.conftest import tree_hashes
from tests.train_datasets import record_dataset


def _one_line_error(capsys, argv: list[str], *expected: str) -> str:
    code = main(argv)
    err = capsys.readouterr().err.strip()
    assert code == 2, err
    assert len(err.splitlines()) == 1 and err.startswith("dpl: error: "), err
    for text in expected:
        assert text in err
    return err


@pytest.fixture(scope="module")
def lstm_run(tmp_path_factory) -> tuple[Path, Path]:
    """A one-epoch lstm run on two short handover trials."""
    root = tmp_path_factory.mktemp("cli")
    record_dataset(root / "handover", "handover", ["1", "3"], steps=40, images=False)
    assert main(["train", "lstm", "--data", str(root / "handover"), "--out", str(root / "run"), "--epochs", "1",
                 "--device", "cpu"]) == 0
    return root / "handover", root / "run"


def test_dpl_train_qdm_without_a_dataset_says_how_to_record_one(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("DPL_DATA", raising=False)
    _one_line_error(capsys, ["train", "qdm"], "data/stack", "dpl record --task stack")
    _one_line_error(capsys, ["train", "lstm"], "data/handover", "dpl record --task handover")
    assert list(tmp_path.iterdir()) == []  # no runs/ made


def test_an_unknown_model_is_refused_with_one_line(capsys):
    _one_line_error(capsys, ["train", "sarnn"], "sarnn")


def test_a_dataset_without_the_streams_a_model_needs_is_refused_and_nothing_is_written(capsys, tmp_path):
    dataset = make_synthetic_dataset(tmp_path / "synthetic", episodes=1, frames=12)  # stereo cameras, no head
    before = tree_hashes(dataset.root)
    _one_line_error(capsys, ["train", "qdm", "--data", str(dataset.root), "--out", str(tmp_path / "run")],
                    "lacks the streams qdm needs", "obs/images/head")
    _one_line_error(capsys, ["train", "lstm", "--data", str(dataset.root), "--out", str(tmp_path / "run")],
                    "obs/human/palm")
    assert not (tmp_path / "run").exists() and tree_hashes(dataset.root) == before


def test_resuming_a_run_directory_of_another_model_is_refused(capsys, lstm_run):
    data, run = lstm_run
    before = tree_hashes(run)
    _one_line_error(capsys, ["train", "qdm", "--data", str(data), "--out", str(run), "--resume"],
                    "holds a 'lstm' run, not 'qdm'")
    assert tree_hashes(run) == before


def test_a_fresh_run_into_an_existing_run_directory_is_refused(capsys, lstm_run):
    data, run = lstm_run
    _one_line_error(capsys, ["train", "lstm", "--data", str(data), "--out", str(run)], "--resume")


def test_a_corrupt_checkpoint_is_refused_with_one_line(capsys, lstm_run, tmp_path):
    data, run = lstm_run
    broken = tmp_path / "broken"
    broken.mkdir()
    for name in ("config.json", "normalization.json"):
        (broken / name).write_bytes((run / name).read_bytes())
    (broken / "checkpoint.pt").write_bytes((run / "checkpoint.pt").read_bytes()[:300])  # truncated
    _one_line_error(capsys, ["train", "lstm", "--data", str(data), "--out", str(broken), "--resume",
                             "--epochs", "2"], "checkpoint.pt", "truncated or corrupt")
    (broken / "checkpoint.pt").write_bytes(b"import os; os.system('echo pwned')")  # not even a zip
    _one_line_error(capsys, ["train", "lstm", "--data", str(data), "--out", str(broken), "--resume",
                             "--epochs", "2"], "truncated or corrupt")


def test_a_checkpoint_whose_shapes_differ_from_its_config_is_refused(capsys, lstm_run, tmp_path):
    data, run = lstm_run
    other = tmp_path / "other"
    other.mkdir()
    for name in ("normalization.json", "checkpoint.pt"):
        (other / name).write_bytes((run / name).read_bytes())
    config = json.loads((run / "config.json").read_text())
    config["config"]["hidden"] = 40
    (other / "config.json").write_text(json.dumps(config))
    _one_line_error(capsys, ["train", "lstm", "--data", str(data), "--out", str(other), "--resume",
                             "--epochs", "2"], "has shape", "config.json makes")


def test_resume_extends_a_finished_run_by_the_epochs_asked_for(capsys, lstm_run, tmp_path):
    data, run = lstm_run
    copy = tmp_path / "copy"
    copy.mkdir()
    for path in run.iterdir():
        (copy / path.name).write_bytes(path.read_bytes())
    assert main(["train", "lstm", "--data", str(data), "--out", str(copy), "--resume", "--epochs", "2"]) == 0
    assert (copy / "metrics.csv").read_text().count("\n") == 3  # header + epochs 1 and 2


@pytest.mark.skipif(__import__("torch").cuda.is_available(), reason="a CUDA device is present")
def test_asking_for_cuda_without_a_gpu_is_one_line(capsys, lstm_run, tmp_path):
    data, _ = lstm_run
    _one_line_error(capsys, ["train", "lstm", "--data", str(data), "--out", str(tmp_path / "r"), "--device", "cuda"],
                    "no CUDA device")


def test_an_ema_decay_outside_0_to_1_is_one_line_and_writes_nothing(capsys, lstm_run, tmp_path):
    data, _ = lstm_run
    _one_line_error(capsys, ["train", "lstm", "--data", str(data), "--out", str(tmp_path / "r"), "--ema", "1.5"],
                    "--ema must be in [0, 1)", "got 1.5")
    assert not (tmp_path / "r").exists()


def test_resuming_with_another_ema_decay_is_refused_and_evaluating_ema_needs_one(capsys, lstm_run, tmp_path):
    data, plain = lstm_run
    run = tmp_path / "ema"
    assert main(["train", "lstm", "--data", str(data), "--out", str(run), "--epochs", "1", "--ema", "0.99"]) == 0
    assert (run / "ema.pt").is_file()
    before = tree_hashes(run)
    _one_line_error(capsys, ["train", "lstm", "--data", str(data), "--out", str(run), "--resume", "--epochs", "2",
                             "--ema", "0.9"], "trained with --ema 0.99", "not 0.9")
    assert tree_hashes(run) == before
    _one_line_error(capsys, ["eval", str(plain), "--weights", "ema", "--trials", "1", "--out", str(tmp_path / "ev")],
                    "no ema.pt", "without --ema")
    assert not (tmp_path / "ev").exists()
