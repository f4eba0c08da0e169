"""Stochastic SARNN (paper 001): the NLL, the overlap restriction, the disparity loss, Table I's models, the policy."""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from dpl_data.dataset import Dataset
from tests.train_datasets import record_dataset
from train.errors import TrainError
from train.models import model_spec
from train.models.ssarnn import SSARNNConfig, StochasticSARNN, disparity_losses, gaussian_nll
from train.policy import load_policy
from train.ssarnn_cli import TABLE_I, resolve_table_row
from train.ssarnn_pictures import point_distance
from train.trainer import TrainOptions, train

SMALL = {"channels": (4, 8), "point_hidden": 16, "joint_hidden": 16, "union_hidden": 8}  # the structure, smaller


@pytest.fixture(scope="module")
def towel_data(tmp_path_factory) -> Path:
    """Two 2-second towel expert episodes (A and E, 21 frames of 64 x 64 stereo) written with dpl_data."""
    root = tmp_path_factory.mktemp("ssarnn") / "towel"
    record_dataset(root, "towel", ["A", "E"], steps=20)
    return root


def _config(model: int, **extra) -> SSARNNConfig:
    return SSARNNConfig(**resolve_table_row(model, None, None, None), **{**SMALL, **extra})


def _train(data: Path, out: Path, config: SSARNNConfig, epochs: int, lr: float = 3e-3,
           precision: str = "fp32", compile_parts: bool = False) -> list[dict[str, float]]:
    options = TrainOptions(data=data, out=out, epochs=epochs, batch_size=2, learning_rate=lr, seed=0,
                           checkpoint_every=epochs, device="cpu", threads=1, precision=precision,
                           compile=compile_parts)
    return train(model_spec("ssarnn"), config, options).rows


def test_gaussian_nll_matches_a_hand_computation() -> None:
    mean, var, target = torch.tensor([0.2, -0.5]), torch.tensor([0.5, 2.0]), torch.tensor([0.7, -0.5])
    hand = [0.5 * math.log(2 * math.pi * 0.5) + 0.5**2 / (2 * 0.5), 0.5 * math.log(2 * math.pi * 2.0) + 0.0]
    assert gaussian_nll(mean, torch.log(var), target).tolist() == pytest.approx(hand, rel=1e-6)


def test_nll_is_least_at_the_variance_of_the_errors() -> None:
    """d NLL / d var = 0 at var = (y - mean)^2: the variance head learns the squared error."""
    log_vars = torch.linspace(-4, 2, 601)
    nll = gaussian_nll(torch.zeros(601), log_vars, torch.full((601,), 0.3))
    assert math.exp(float(log_vars[nll.argmin()])) == pytest.approx(0.09, rel=0.02)


def test_points_cannot_leave_the_overlap_columns() -> None:
    """A bright spot far outside the overlap and decoder logits pushed to +-50 still give points inside it."""
    torch.manual_seed(0)
    network = StochasticSARNN(SSARNNConfig(**SMALL), (64, 64), overlap_px=41)
    images = torch.rand(3, 2, 3, 64, 64) * 0.1
    images[:, 0, :, :, :10] = 1.0  # left image: bright in its leftmost columns (outside its overlap)
    images[:, 1, :, :, -10:] = 1.0  # right image: bright in its rightmost columns
    encoded, _ = network.encoder(images)
    with torch.no_grad():
        for sign in (50.0, -50.0):
            network.point_head.bias.fill_(sign)
            out, _ = network.step(images, torch.zeros(3, 9), network.initial_state(3))
            for points in (network.windows.to_image(encoded), network.windows.to_image(out["decoded"])):
                columns = points[..., 0] * 63
                assert columns[:, 0].min() >= 23 - 1e-4 and columns[:, 0].max() <= 63 + 1e-4  # left: right 41
                assert columns[:, 1].min() >= -1e-4 and columns[:, 1].max() <= 40 + 1e-4  # right: left 41


def test_disparity_loss_is_zero_for_identical_point_sets_and_the_mse_otherwise() -> None:
    points = torch.rand(2, 5, 1, 4, 2).expand(2, 5, 2, 4, 2).clone()  # (B, S, left/right, K, 2)
    mask = torch.ones(2, 5)
    loss_x, loss_y = disparity_losses(points, mask)
    assert loss_x.tolist() == [0.0, 0.0] and loss_y.tolist() == [0.0, 0.0]
    points[:, :, 1, :, 0] += 0.1
    loss_x, loss_y = disparity_losses(points, mask)
    assert loss_x.tolist() == pytest.approx([0.01, 0.01], rel=1e-4) and loss_y.tolist() == [0.0, 0.0]


def test_model_1_is_sarnn_with_one_camera_and_no_variance_head() -> None:
    config = _config(1)
    network = StochasticSARNN(config, (64, 64), overlap_px=41)
    assert config.cameras == ("left",) and network.var_head is None and not config.disparity
    assert model_spec("ssarnn").required_streams(config) == ["obs/images/left", "obs/joints", "obs/gripper"]
    out = network(torch.rand(1, 3, 1, 3, 64, 64), torch.zeros(1, 3, 9))
    assert out["log_var"] is None and out["images"].shape == (1, 2, 1, 3, 64, 64)
    assert out["encoded"].shape == (1, 3, 1, 5, 2)
    six = StochasticSARNN(_config(6), (64, 64), overlap_px=41)
    assert six.var_head is not None and six.cams == 2


def test_table_i_rows_and_refused_combinations() -> None:
    assert {m: tuple(resolve_table_row(m, None, None, None).values()) for m in TABLE_I} == TABLE_I
    assert resolve_table_row(6, None, False, None) == {"camera": "stereo", "variance": False, "disparity": True}
    with pytest.raises(TrainError, match="two cameras"):
        SSARNNConfig(camera="mono", disparity=True)
    with pytest.raises(TrainError, match="1..6"):
        resolve_table_row(7, None, None, None)


def test_frame_by_frame_reference_computes_the_same_outputs() -> None:
    torch.manual_seed(0)
    network = StochasticSARNN(SSARNNConfig(**SMALL), (64, 64), overlap_px=41)
    images, joints = torch.rand(2, 4, 2, 3, 64, 64), torch.rand(2, 4, 9) * 2 - 1
    batched, single = network(images, joints), network(images, joints, frame_by_frame=True)
    for key in batched:
        assert torch.allclose(batched[key], single[key], atol=1e-5), key


def test_cnn_chunks_compute_the_outputs_and_gradients_of_one_call() -> None:
    # in float64, so that summing in another order cannot hide (or fake) a difference
    default = torch.get_default_dtype()
    torch.set_default_dtype(torch.float64)
    try:
        images, joints = torch.rand(2, 5, 2, 3, 64, 64), torch.rand(2, 5, 9) * 2 - 1
        runs = []
        for chunk in (0, 3):  # 10 frames in calls of 3: the last chunk is short
            torch.manual_seed(0)
            network = StochasticSARNN(SSARNNConfig(**SMALL, cnn_chunk=chunk), (64, 64), overlap_px=41)
            outputs = network(images, joints)
            sum(value.sum() for value in outputs.values() if value is not None).backward()
            runs.append((outputs, [p.grad.clone() for p in network.parameters()]))
    finally:
        torch.set_default_dtype(default)
    (whole, whole_grads), (chunked, chunked_grads) = runs
    for key in whole:
        assert whole[key] is None or torch.allclose(whole[key], chunked[key], rtol=1e-9, atol=1e-12), key
    assert all(torch.allclose(a, b, rtol=1e-9, atol=1e-12) for a, b in zip(whole_grads, chunked_grads, strict=True))


@pytest.mark.parametrize("model", sorted(TABLE_I))
def test_each_table_i_model_trains_and_its_loss_falls(towel_data, tmp_path, model) -> None:
    rows = _train(towel_data, tmp_path / "run", _config(model), epochs=4)
    assert rows[-1]["train_loss"] < rows[0]["train_loss"]
    assert rows[-1]["train_joint_error"] < rows[0]["train_joint_error"]
    assert ("train_disparity" in rows[0]) == (model in (5, 6))


def test_overlap_comes_from_the_manifest_else_the_paper(towel_data, tmp_path) -> None:
    spec, dataset = model_spec("ssarnn"), Dataset(towel_data)
    samples = spec.load_samples(dataset, _config(6), "train")
    assert spec.fit_normalization(samples, _config(6))["stereo"]["overlap_px"] == 41  # no calibration: paper 001
    copy = tmp_path / "towel"
    shutil.copytree(towel_data, copy)
    Dataset(copy).update(stereo={"overlap_px": 38})
    normalization = spec.fit_normalization(spec.load_samples(Dataset(copy), _config(6), "train"), _config(6))
    assert normalization["stereo"] == {"overlap_px": 38, "source": "dataset.json stereo.overlap_px"}
    forced = spec.load_samples(Dataset(copy), _config(6, overlap_px=30), "train")
    assert spec.fit_normalization(forced, _config(6))["stereo"]["overlap_px"] == 30


def test_policy_returns_mean_joints_and_exposes_variance_points_and_images(towel_data, tmp_path) -> None:
    _train(towel_data, tmp_path / "run", _config(6), epochs=1)
    policy = load_policy(tmp_path / "run")
    with Dataset(towel_data).open_episode(0) as episode:
        obs = {name: episode[name][3] for name in ("obs/joints", "obs/gripper")}
        obs.update({f"obs/images/{c}": episode.frames(c)[3] for c in ("left", "right")})
    policy.reset()
    command = policy.step(obs)
    assert command.shape == (1, 9) and len(policy.names) == 9 and policy.names[-1] == "gripper"
    assert policy.variance.shape == (9,) and np.all(policy.variance > 0)
    assert policy.points["encoder"].shape == (2, 5, 2) and policy.points["decoder"].shape == (2, 5, 2)
    assert policy.predicted_images.shape == (2, 64, 64, 3) and policy.predicted_images.dtype == np.uint8
    left_columns = policy.points["decoder"][0, :, 0] * 63
    assert left_columns.min() >= 23 - 1e-3


def test_dpl_train_ssarnn_without_a_dataset_says_how_to_record_one(tmp_path) -> None:
    env = {"DPL_DATA": str(tmp_path / "data"), "PATH": str(Path(sys.executable).parent)}
    result = subprocess.run([sys.executable, "-m", "dpl_data.cli", "train", "ssarnn"], capture_output=True,
                            text=True, env=env, cwd=tmp_path)
    assert result.returncode == 2
    assert "dpl record --task towel" in result.stderr and "Traceback" not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1


def test_bf16_trains_in_bfloat16_and_its_loss_falls(towel_data, tmp_path) -> None:
    """--precision bf16: the same run's losses move off float32's (the forward pass really is bfloat16) but stay
    within 2 %, the loss falls, and config.json records the precision."""
    fp32 = _train(towel_data, tmp_path / "fp32", _config(6), epochs=3)
    bf16 = _train(towel_data, tmp_path / "bf16", _config(6), epochs=3, precision="bf16")
    assert bf16[0]["train_loss"] != fp32[0]["train_loss"]
    assert bf16[0]["train_loss"] == pytest.approx(fp32[0]["train_loss"], rel=0.02)
    assert bf16[-1]["train_loss"] < bf16[0]["train_loss"]
    assert bf16[-1]["train_joint_error"] < bf16[0]["train_joint_error"]
    assert json.loads((tmp_path / "bf16" / "config.json").read_text())["training"]["precision"] == "bf16"


def test_compiled_cnns_train_as_eager_does_and_save_the_same_weights(towel_data, tmp_path) -> None:
    """--compile: the same losses epoch by epoch (to float32 rounding), a checkpoint whose keys are the eager
    network's, which loads into an eager policy."""
    eager = _train(towel_data, tmp_path / "eager", _config(6), epochs=2)
    compiled = _train(towel_data, tmp_path / "compiled", _config(6), epochs=2, compile_parts=True)
    for a, b in zip(eager, compiled, strict=True):
        assert b["train_loss"] == pytest.approx(a["train_loss"], rel=1e-4, abs=1e-5)
        assert b["train_joint_error"] == pytest.approx(a["train_joint_error"], rel=1e-4)
    assert compiled[-1]["train_loss"] < compiled[0]["train_loss"]
    weights = [torch.load(tmp_path / run / "checkpoint.pt", weights_only=False)["network"]
               for run in ("eager", "compiled")]
    assert list(weights[0]) == list(weights[1])
    # the attention-point CNN's last bias shifts a whole map, which its spatial softmax ignores: its gradient is
    # rounding noise, and Adam turns noise into steps of the learning rate, so it is not compared
    trained = [k for k in weights[0] if k != "encoder.points.4.bias"]
    assert all(torch.allclose(weights[0][k], weights[1][k], atol=1e-4) for k in trained)
    assert load_policy(tmp_path / "compiled") is not None
    assert json.loads((tmp_path / "compiled" / "config.json").read_text())["training"]["compile"] is True


def test_compile_is_refused_for_a_model_without_a_compiled_path_before_anything_is_written(tmp_path) -> None:
    options = TrainOptions(data=tmp_path / "stack", out=tmp_path / "run", epochs=1, device="cpu", compile=True)
    with pytest.raises(TrainError, match="^--compile: qdm has no compiled path"):
        train(model_spec("qdm"), model_spec("qdm").config(), options)
    assert not (tmp_path / "run").exists()


def test_dpl_train_refuses_an_unknown_precision_in_one_line(towel_data, tmp_path) -> None:
    result = subprocess.run([sys.executable, "-m", "dpl_data.cli", "train", "ssarnn", "--data", str(towel_data),
                             "--out", str(tmp_path / "run"), "--model", "1", "--precision", "fp16"],
                            capture_output=True, text=True)
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert result.stderr.strip().splitlines() == ["dpl: error: unknown precision 'fp16'; precisions: fp32, bf16"]
    assert not (tmp_path / "run").exists()


@pytest.mark.slow
@pytest.mark.parametrize("precision", ["fp32", "bf16"])
def test_overfit_on_one_episode_reaches_a_small_joint_error(towel_data, tmp_path, precision) -> None:
    """Model 6 on episode A alone: the joint error falls below 0.05 in normalized [-1, 1] units (2.5 % of
    the range), in float32 and with bfloat16 autocast."""
    spec, dataset = model_spec("ssarnn"), Dataset(towel_data)
    config = SSARNNConfig(**SMALL)
    samples = spec.load_samples(dataset, config, "train")[:1]
    network = spec.build(config, spec.fit_normalization(samples, config))
    optimizer = torch.optim.Adam(network.parameters(), lr=3e-3)
    batch = spec.collate(samples, config)
    for _ in range(300):
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=precision == "bf16"):
            losses = spec.losses(network, batch, config, None)
        optimizer.zero_grad()
        losses["loss"].sum().backward()
        optimizer.step()
    assert float(spec.losses(network, batch, config, None)["joint_error"]) < 0.05


def test_point_distance_is_zero_for_the_same_scene_points_and_measured_across_the_window() -> None:
    """Table IV's distance: a point at column 30 of the left image (window column 7) and column 7 of the right
    one are the same point; moving the right one 4 columns away gives 4/40 of the window."""
    left = np.array([[[30 / 63, 0.5]] * 5])
    right = np.array([[[7 / 63, 0.5]] * 5])
    starts = np.array([23, 0])
    assert point_distance(left, right, starts, 41, 64)[0] == pytest.approx(0.0, abs=1e-9)
    right[..., 0] += 4 / 63
    assert point_distance(left, right, starts, 41, 64)[0] == pytest.approx(4 / 40)


def test_ssarnn_losses_report_every_term(towel_data) -> None:
    spec = model_spec("ssarnn")
    config = _config(6)
    samples = spec.load_samples(Dataset(towel_data), config, "train")
    network = spec.build(config, spec.fit_normalization(samples, config))
    losses = spec.losses(network, spec.collate(samples, config), config, None)
    assert set(losses) == {"loss", "image", "points", "joints", "disparity", "joint_error"}
    total = (0.1 * losses["image"] + 0.1 * losses["points"] + losses["joints"] + losses["disparity"])
    assert torch.allclose(losses["loss"], total)
    assert json.loads(json.dumps(config.__dict__))["channels"] == [4, 8]  # config.json round trip
    assert SSARNNConfig(**json.loads(json.dumps(config.__dict__))).channels == (4, 8)


def test_quick_trains_a_half_width_cnn_at_a_higher_learning_rate(towel_data, tmp_path) -> None:
    from typer.testing import CliRunner

    from train.cli import app

    out = tmp_path / "quick"
    result = CliRunner().invoke(app, ["ssarnn", "--data", str(towel_data), "--quick", "--epochs", "1",
                                      "--out", str(out), "--threads", "1", "--model", "5"])
    assert result.exit_code == 0, result.output
    stored = json.loads((out / "config.json").read_text())
    assert stored["config"]["channels"] == [8, 16] and stored["training"]["learning_rate"] == 1e-3
    assert (stored["config"]["camera"], stored["config"]["variance"], stored["config"]["disparity"]) == (
        "stereo", False, True)
