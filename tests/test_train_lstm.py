"""The handover LSTM-RNN: the loss falls, one episode is overfit, windows average into a trajectory."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from dpl_data.dataset import Dataset, write_json_atomic
from tests.train_datasets import record_dataset
from train.models import model_spec
from train.models.lstm import LSTMConfig
from train.models.lstm_spec import average_windows, episode_features, predict_trajectory
from train.policy import load_policy
from train.trainer import TrainOptions, train

OVERFIT_RMSE = 0.03  # normalized [0, 1] units; measured 0.012 after 40 epochs


@pytest.fixture(scope="module")
def handover_data(tmp_path_factory) -> Path:
    """One whole expert trial of each task (133 frames at 50 Hz); task 2's second trial is the validation split."""
    root = tmp_path_factory.mktemp("lstm") / "handover"
    record_dataset(root, "handover", ["1", "2", "3", "2"], steps=None, images=False)
    dataset = Dataset(root)
    manifest = dataset.manifest
    manifest["episodes"][3]["split"] = "valid"
    write_json_atomic(root / "dataset.json", manifest)
    return root


def _train(data: Path, out: Path, epochs: int, **config) -> list[dict[str, float]]:
    options = TrainOptions(data=data, out=out, epochs=epochs, batch_size=32, learning_rate=3e-3, seed=0,
                           checkpoint_every=epochs, device="cpu")
    return train(model_spec("lstm"), LSTMConfig(**config), options).rows


def test_lstm_loss_falls_on_train_and_validation_windows(handover_data, tmp_path):
    rows = _train(handover_data, tmp_path / "run", epochs=4)
    assert rows[-1]["train_loss"] < 0.5 * rows[0]["train_loss"]
    assert rows[-1]["valid_loss"] < rows[0]["valid_loss"]


def test_training_flushes_subnormals_and_gives_the_process_back_its_ieee_floats(handover_data, tmp_path):
    import torch

    subnormal = torch.tensor(1e-40)  # below float32's smallest normal, 1.18e-38
    seen = []
    options = TrainOptions(data=handover_data, out=tmp_path / "run", epochs=1, batch_size=32, learning_rate=3e-3,
                           seed=0, checkpoint_every=1, device="cpu")
    train(model_spec("lstm"), LSTMConfig(), options, lambda *_: seen.append(float(subnormal * 1.0)))
    assert seen == [0.0]  # flushed while training (4-6x faster CPU math once weights decay)
    assert float(subnormal * 1.0) > 0.0  # and gradual underflow is back for everything after


@pytest.mark.parametrize(("nx", "ny"), [(10, 5), (5, 5)])
def test_the_papers_other_window_lengths_train(handover_data, tmp_path, nx, ny):
    rows = _train(handover_data, tmp_path / "run", epochs=2, nx=nx, ny=ny)
    assert rows[-1]["train_loss"] < rows[0]["train_loss"]
    assert load_policy(tmp_path / "run").step({"obs/human/palm": np.zeros(3), "obs/human/elbow": np.zeros(3)}
                                              ).shape == (1, 7)  # the newest frame's joints, whatever n_y


def test_one_episode_overfits_and_its_averaged_trajectory_follows_the_joints(tmp_path, handover_data):
    one = tmp_path / "one"
    record_dataset(one, "handover", ["3"], steps=None, images=False, seed=7)
    rows = _train(one, tmp_path / "run", epochs=40)
    assert rows[-1]["train_loss"] < OVERFIT_RMSE
    policy = load_policy(tmp_path / "run")
    config = LSTMConfig()
    with Dataset(one).open_episode(0) as episode:
        human, joints = episode_features(episode, config, 50.0)
    trajectory = predict_trajectory(policy.network, human, config)
    error = np.sqrt(((trajectory - joints) ** 2).sum(-1)).mean()  # paper 002, eq. (3) [rad]
    print(f"overfit rmse {rows[-1]['train_loss']:.4f}; trajectory error {error:.4f} rad")
    assert error < 0.05  # measured 0.009 rad


def test_overlapping_windows_average_frame_by_frame():
    truth = np.arange(12, dtype=np.float32).reshape(6, 2)
    starts = np.arange(3)
    windows = np.stack([truth[t:t + 4] for t in starts])  # windows that agree give the truth back
    np.testing.assert_allclose(average_windows(windows, starts, 6), truth)
    shifted = windows + np.arange(3, dtype=np.float32)[:, None, None]  # window k off by k
    averaged = average_windows(shifted, starts, 6)
    assert averaged[0].tolist() == (truth[0] + 0).tolist()  # only window 0 covers frame 0
    assert averaged[2].tolist() == (truth[2] + 1).tolist()  # windows 0, 1, 2: mean offset 1
    assert averaged[5].tolist() == (truth[5] + 2).tolist()


def test_the_policy_sees_every_frame_and_answers_the_joints_of_the_newest(handover_data, tmp_path):
    # A window's outputs are the joints of its own frames; before, the 10 rows went out as the next 10
    # commands, so the closed loop showed the policy every 10th frame and sent it the past.
    from train.eval.policy_controller import PolicyController
    from train.eval.trial import TrialSpec

    _train(handover_data, tmp_path / "run", epochs=1)
    policy = load_policy(tmp_path / "run")
    with Dataset(handover_data).open_episode(0) as episode:
        palm, elbow = episode["obs/human/palm"], episode["obs/human/elbow"]
    controller = PolicyController(policy, "lstm")
    controller.start(None, TrialSpec("handover", "1", command_hz=50.0, camera_fps=50.0))
    for t in range(15):
        command = controller.act({"obs/human/palm": palm[t], "obs/human/elbow": elbow[t]}, t / 50.0, True)
    assert controller.inferences == 15 and policy.horizon == 1
    human = np.concatenate([palm, elbow], axis=1)[5:15]
    expected = predict_trajectory(policy.network, human, LSTMConfig())  # the same window, offline
    np.testing.assert_allclose(command.joints, expected[-1], atol=1e-5)
