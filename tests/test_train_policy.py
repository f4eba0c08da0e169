"""load_policy: a trained qdm run drives the stack scene; the protocol is the same for every model."""

from __future__ import annotations

import numpy as np
import pytest

from dpl_data.dataset import Dataset
from teleop.scenes import make_scene
from tests.train_datasets import STACK_TEST_RENDER, record_stack
from train.models import model_spec
from train.models.qdm import QDMConfig
from train.policy import load_policy
from train.policy_rollout import policy_rollout
from train.trainer import TrainOptions, train

REPLAY_STEPS = 45  # 4.5 s at 10 Hz: the approach to the stack and the descent to the first cup
REPLAY_MEAN_ERROR_MM = 5.0  # measured 0.6 mm (README); the bound leaves room for other machines and seeds


@pytest.mark.slow
def test_an_overfit_qdm_policy_replays_its_training_episode_in_the_stack_scene_at_10_hz(tmp_path):
    data = tmp_path / "stack"
    record_stack(data, ["C"], steps=REPLAY_STEPS, seed=5)
    options = TrainOptions(data=data, out=tmp_path / "run", epochs=200, batch_size=1, learning_rate=3e-3,
                           seed=0, checkpoint_every=200, device="cpu")
    rows = train(model_spec("qdm"), QDMConfig(bins=500), options).rows
    with Dataset(data).open_episode(0) as episode:
        recorded = episode["obs/ee_pos"][:, 1:]
    policy = load_policy(tmp_path / "run")
    assert policy.horizon == 3 and policy.names == ["y", "z", "gripper"]
    scene = make_scene("stack", render_size=STACK_TEST_RENDER)
    replayed = np.stack([obs["obs/ee_pos"][1:] for obs in
                         policy_rollout(scene, policy, "C", seed=5, steps=REPLAY_STEPS, rate_hz=10.0)])
    scene.close()
    error_mm = 1000 * np.linalg.norm(replayed - recorded, axis=1)
    print(f"final train pose error {rows[-1]['train_pose_error']:.4f} (normalized); "
          f"replay ee error mean {error_mm.mean():.1f} mm, max {error_mm.max():.1f} mm")
    assert error_mm.mean() < REPLAY_MEAN_ERROR_MM
