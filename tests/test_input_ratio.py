"""`dpl eval --input-ratio R`: a qdm policy is fed R x the measured pose + (1 - R) x its own last prediction of it."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.train_datasets import record_stack
from train.eval.errors import EvalError
from train.eval.policy_controller import PolicyController
from train.eval.runner import ControllerRecipe
from train.models import model_spec
from train.models.qdm import QDMConfig
from train.models.qdm_spec import pose_of
from train.policy import load_policy
from train.trainer import TrainOptions, train


@pytest.fixture(scope="module")
def stack_run(tmp_path_factory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("input_ratio")
    record_stack(root / "stack", ["C"], steps=12)
    options = TrainOptions(data=root / "stack", out=root / "run", epochs=2, batch_size=1, learning_rate=3e-3,
                           seed=0, checkpoint_every=2, device="cpu")
    train(model_spec("qdm"), QDMConfig(bins=200, modality_hidden=16, union_hidden=8), options)
    return root / "run", root / "stack"


def _observations(data: Path) -> list[dict[str, np.ndarray]]:
    from dpl_data.dataset import Dataset

    with Dataset(data).open_episode(0) as episode:
        frames, ee, gripper = episode.frames("head")[()], episode["obs/ee_pos"][()], episode["obs/gripper"][()]
    return [{"obs/images/head": frames[i], "obs/ee_pos": ee[i], "obs/gripper": gripper[i]} for i in range(3)]


def _run(policy, observations) -> list[np.ndarray]:
    policy.reset()
    return [policy.step(obs) for obs in observations]


def _moved(obs: dict[str, np.ndarray], dy: float) -> dict[str, np.ndarray]:
    ee = obs["obs/ee_pos"].copy()
    ee[1] += dy
    return {**obs, "obs/ee_pos": ee}


def test_at_ratio_0_the_measured_pose_matters_only_at_the_first_step(stack_run):
    run, data = stack_run
    observations = _observations(data)
    moved = [observations[0], *(_moved(obs, 0.05) for obs in observations[1:])]
    measured, own = load_policy(run), load_policy(run)
    own.input_ratio = 0.0
    assert not np.allclose(_run(measured, observations)[1], _run(measured, moved)[1])  # the paper's: it reads it
    np.testing.assert_array_equal(np.stack(_run(own, observations)), np.stack(_run(own, moved)))
    first = _moved(observations[0], 0.05)
    assert not np.allclose(_run(own, [first])[0], _run(own, observations[:1])[0])  # no prediction yet: measured


def test_a_ratio_between_feeds_the_weighted_mean_of_measured_and_predicted(stack_run):
    run, data = stack_run
    observations = _observations(data)
    mixed = load_policy(run)
    mixed.input_ratio = 0.25
    got = _run(mixed, observations)
    plain = load_policy(run)
    plain.reset()
    expected = [plain.step(observations[0])]
    for obs in observations[1:]:  # the same mix, done outside in physical units: the normalization is affine
        pose = 0.25 * pose_of(obs["obs/ee_pos"], obs["obs/gripper"]) + 0.75 * expected[-1][-1]
        ee = obs["obs/ee_pos"].copy()
        ee[1:3] = pose[:2]
        expected.append(plain.step({**obs, "obs/ee_pos": ee, "obs/gripper": np.array([pose[2]], np.float32)}))
    np.testing.assert_allclose(np.stack(got), np.stack(expected), atol=1e-5)
    mixed.reset()
    assert mixed.predicted is None  # a new trial starts from the measured pose again


def test_the_recipe_names_its_column_and_a_policy_without_the_input_is_refused(stack_run):
    run, _ = stack_run
    recipe = ControllerRecipe(run=run, model="qdm", input_ratio=0.5)
    assert recipe.name == recipe.build().name == "qdm+input-ratio-0.5"
    assert ControllerRecipe(run=run, model="qdm").name == "qdm"

    class Measured:
        names, horizon = ["s0"], 1

    with pytest.raises(EvalError, match="a lstm policy is fed its measured state only"):
        PolicyController(Measured(), "lstm", input_ratio=0.5)


def test_dpl_eval_refuses_a_ratio_outside_0_1_in_one_line_and_writes_nothing(stack_run, tmp_path):
    run, _ = stack_run
    done = subprocess.run([sys.executable, "-m", "dpl_data.cli", "eval", str(run), "--input-ratio", "1.5",
                           "--trials", "1", "--out", str(tmp_path / "eval")], capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 2 and done.stderr.strip() == "dpl: error: --input-ratio must be in [0, 1], got 1.5"
    assert not (tmp_path / "eval").exists()
