"""The interaction ProMP baseline: conditioning on the human's motion predicts the robot's better than the prior."""

from __future__ import annotations

import numpy as np
import pytest

from dpl_data.dataset import Dataset
from tests.train_datasets import record_dataset
from train.baselines.promp import PrompConfig, train_promp
from train.policy import load_policy


@pytest.fixture(scope="module")
def promp_run(tmp_path_factory):
    root = tmp_path_factory.mktemp("promp")
    record_dataset(root / "handover", "handover", ["1", "2", "3", "1", "2", "3"], steps=None, images=False)
    record_dataset(root / "held_out", "handover", ["1", "3"], steps=None, images=False, seed=50)
    return train_promp(root / "handover", root / "run", PrompConfig()), root / "held_out"


def _trajectory_error(predicted: np.ndarray, truth: np.ndarray) -> float:
    return float(np.sqrt(((predicted - truth) ** 2).sum(-1)).mean())  # paper 002, eq. (3) [rad]


def test_conditioning_on_the_human_beats_the_unconditioned_mean_on_held_out_trials(promp_run):
    run, held_out = promp_run
    policy = load_policy(run)
    model = policy.model
    for entry in Dataset(held_out).episodes:
        with Dataset(held_out).open_episode(entry) as episode:
            human = np.concatenate([episode["obs/human/palm"], episode["obs/human/elbow"]], axis=1)
            joints = episode["obs/joints"]
        conditioned = _trajectory_error(model.predict(human), joints)
        prior = model.range.invert(model.promp().mean_trajectory(np.linspace(0, 1, len(joints))))[:, 6:]
        unconditioned = _trajectory_error(prior, joints)
        print(f"task {entry['position']}: conditioned {conditioned:.3f} rad, prior {unconditioned:.3f} rad")
        assert conditioned < 0.5 * unconditioned  # measured 0.083 vs 0.282 (task 1), 0.094 vs 0.233 (task 3)


def test_the_promp_policy_answers_the_next_steps_from_the_frames_seen(promp_run):
    run, held_out = promp_run
    policy = load_policy(run)
    with Dataset(held_out).open_episode(0) as episode:
        palm, elbow = episode["obs/human/palm"], episode["obs/human/elbow"]
    policy.reset()
    for t in range(12):
        out = policy.step({"obs/human/palm": palm[t], "obs/human/elbow": elbow[t]})
    assert out.shape == (policy.horizon, 7) and np.all(np.isfinite(out))
