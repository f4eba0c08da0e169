"""image_use: a model whose LSTM cannot see its points does the same with any frames; one that can does not.
`--weights last` (image_use and dpl eval) reads checkpoint.pt instead of best.pt."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import torch

from tests.train_datasets import record_stack
from train.eval import image_use as module
from train.eval.image_use import image_use
from train.models import model_spec
from train.models.qdm import QDMConfig
from train.run_dir import load_checkpoint, save_checkpoint
from train.trainer import TrainOptions, train


@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("image_use")
    record_stack(root / "stack", ["A", "C", "E"], steps=20)
    options = TrainOptions(data=root / "stack", out=root / "run", epochs=2, batch_size=3, learning_rate=3e-3,
                           seed=1, checkpoint_every=2, device="cpu")
    # a soft spatial softmax: at random weights its points follow the picture (a sharp one sticks to a pixel)
    train(model_spec("qdm"), QDMConfig(bins=200, modality_hidden=16, union_hidden=8, temperature=1.0), options)
    return root / "run", root / "stack"


def test_swapped_frames_move_the_points_and_the_poses_of_a_model_that_reads_them(trained):
    run, data = trained
    rows = image_use(run, data, steps=4)
    assert [(r.poses_of, r.frames_of) for r in rows[:3]] == [("A", "A"), ("A", "C"), ("A", "E")]
    own = {r.poses_of: r.pose_error for r in rows if r.poses_of == r.frames_of}
    assert all(r.points_moved == 0.0 for r in rows if r.poses_of == r.frames_of)
    swapped = [r for r in rows if r.poses_of != r.frames_of]
    assert len(swapped) == 6 and all(r.points_moved > 0.0 for r in swapped)
    assert any(r.pose_error != own[r.poses_of] for r in swapped)


def test_a_model_blind_to_its_points_gives_the_same_poses_with_any_frames(trained, monkeypatch):
    run, data = trained
    load = module.load_policy

    def blind(path, weights="best"):
        policy = load(path, weights)
        k2 = 2 * policy.network.config.points
        with torch.no_grad():  # LSTM_pt's input weights for the points: the frames reach nothing else
            policy.network.rnn.modalities[0].weight_ih[:, :k2] = 0.0
        return policy

    monkeypatch.setattr(module, "load_policy", blind)
    rows = image_use(run, data, steps=4)
    own = {r.poses_of: r.pose_error for r in rows if r.poses_of == r.frames_of}
    assert all(r.pose_error == own[r.poses_of] for r in rows)
    assert any(r.points_moved > 0.0 for r in rows)  # the points still move; the model ignores them


def test_a_missing_run_is_one_line_and_exit_2(tmp_path):
    done = subprocess.run([sys.executable, "-m", "train.eval.image_use", str(tmp_path / "none"), "--data",
                           str(tmp_path)], capture_output=True, text=True)
    assert done.returncode == 2 and done.stderr.count("\n") == 1 and "not a run directory" in done.stderr


@pytest.fixture()
def blind_last(trained, tmp_path) -> Path:
    """A copy of the run whose checkpoint.pt (not best.pt) has LSTM_pt's point input weights zeroed."""
    run, _ = trained
    copy = tmp_path / "run"
    copy.mkdir()
    for name in ("config.json", "normalization.json", "best.pt"):
        (copy / name).write_bytes((run / name).read_bytes())
    checkpoint = load_checkpoint(run / "checkpoint.pt", "qdm")
    k2 = 2 * checkpoint["config"]["points"]
    checkpoint["network"]["rnn.modalities.0.weight_ih"][:, :k2] = 0.0
    save_checkpoint(copy / "checkpoint.pt", checkpoint)
    return copy


def test_weights_last_measures_the_checkpoint_and_best_the_best_weights(trained, blind_last):
    _, data = trained
    for weights, blind in (("last", True), ("best", False)):
        rows = image_use(blind_last, data, steps=4, weights=weights)
        own = {r.poses_of: r.pose_error for r in rows if r.poses_of == r.frames_of}
        assert all(r.pose_error == own[r.poses_of] for r in rows) == blind


def test_dpl_eval_weights_last_drives_with_the_checkpoint_and_refuses_other_names(blind_last, tmp_path):
    from train.eval.runner import ControllerRecipe

    for weights, zero in (("last", True), ("best", False)):
        policy = ControllerRecipe(run=blind_last, model="qdm", weights=weights).build().policy
        point_inputs = policy.network.rnn.modalities[0].weight_ih[:, :2 * policy.network.config.points]
        assert bool(torch.all(point_inputs == 0)) == zero
    ensembled = ControllerRecipe(run=blind_last, model="qdm", ensemble=True)
    assert ensembled.name == ensembled.build().name == "qdm+ensemble"
    done = subprocess.run([sys.executable, "-m", "dpl_data.cli", "eval", str(blind_last), "--weights", "newest",
                           "--out", str(tmp_path / "eval")], capture_output=True, text=True)
    assert done.returncode == 2 and done.stderr.strip().splitlines() == [
        "dpl: error: --weights must be best, last or ema, got 'newest'"]
    assert not (tmp_path / "eval").exists()


def test_onset_table_puts_each_demonstrations_recorded_y_above_its_predictions(trained):
    from dpl_data.dataset import open_dataset
    from train.eval.image_use import onset_table
    from train.models.qdm_spec import pose_of

    run, data = trained
    rows = image_use(run, data, steps=4)
    dataset = open_dataset(data)
    with dataset.open_episode(dataset.episodes[0]) as episode:  # position A
        poses = pose_of(episode["obs/ee_pos"][()], episode["obs/gripper"][()])
    horizon = 3  # QDMConfig's default T
    assert rows[0].recorded_y == pytest.approx([poses[(s + 1) * horizon, 0] for s in range(4)])
    own = {r.poses_of: r.predicted_y for r in rows if r.poses_of == r.frames_of}
    assert any(r.predicted_y != own[r.poses_of] for r in rows if r.poses_of != r.frames_of)
    lines = onset_table(rows, 3).splitlines()
    assert lines[0] == "| poses of | frames of | step 0 | step 1 | step 2 |"
    assert lines[2] == "| A | (recorded) | " + " | ".join(f"{y:.3f}" for y in rows[0].recorded_y[:3]) + " |"
    assert len(lines) == 2 + 3 + 9  # header, one recorded row per demonstration, nine pairs


def test_first_frame_points_draws_every_trained_and_untrained_first_frame(trained, tmp_path, monkeypatch):
    from train.eval import pictures
    from train.eval.image_use import first_frame_points

    run, data = trained
    out = first_frame_points(run, [data], tmp_path / "points.png")
    assert out.stat().st_size > 5_000
    drawn = []
    monkeypatch.setattr(pictures, "points_strip", lambda shots, title, path: drawn.extend(shots) or path)
    first_frame_points(run, [data, data], tmp_path / "again.png")
    assert [caption for caption, _, _ in drawn] == [f"{p} ({k})" for p in "ACE" for k in ("trained", "untrained")]
    assert all(points.shape == (5, 2) and points.min() >= 0 and points.max() <= 1 for _, _, points in drawn)


def test_also_adds_each_untrained_episode_with_its_own_frames_only(trained):
    run, data = trained
    rows = image_use(run, data, steps=4)
    with_also = image_use(run, data, steps=4, also=(data,))  # the same episodes, as if untrained
    assert with_also[:len(rows)] == rows
    extra = with_also[len(rows):]
    assert [(r.poses_of, r.frames_of) for r in extra] == [("A", "A"), ("C", "C"), ("E", "E")]
    own = {r.poses_of: r for r in rows if r.poses_of == r.frames_of}
    assert all(r == own[r.poses_of] for r in extra)  # the same rollout as the trained pair's own row


def test_free_rollout_reads_only_the_first_recorded_pose_and_feeds_back_its_own(trained):
    from train.eval.image_use import _episodes, _qdm_network, _rollout

    run, data = trained
    network = _qdm_network(run, "best")
    frames, poses = _episodes(data, network.config.camera, "train")["A"]
    moved = poses.copy()
    moved[1:, 0] += 0.05  # every recorded pose after the first, 5 cm along y
    forced, free = _rollout(network, frames, poses, 4), _rollout(network, frames, poses, 4, free=True)
    assert free[2][0] == forced[2][0]  # step 0: both were fed the first recorded pose
    assert free[2][1:] != forced[2][1:]  # after it, the model's own poses instead of the recorded ones
    assert _rollout(network, frames, moved, 4, free=True)[2] == free[2]
    assert _rollout(network, frames, moved, 4)[2] != forced[2]
    rows = image_use(run, data, steps=4, free=True)
    assert rows[0].predicted_y == free[2] and rows[0].pose_error == pytest.approx(free[0])
