"""QDM-RNN training: the loss falls, resume continues exactly, the ablations train, DDP matches one process."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from tests.train_datasets import record_stack
from train.models import model_spec
from train.models.qdm import QDMConfig
from train.trainer import TrainOptions, train

SMALL = {"bins": 200, "modality_hidden": 16, "union_hidden": 8}  # the paper's structure, smaller layers


@pytest.fixture(scope="module")
def stack_data(tmp_path_factory) -> Path:
    """Three 2-second stack episodes at A, C, E; C is the validation split."""
    root = tmp_path_factory.mktemp("qdm") / "stack"
    record_stack(root, ["A", "C", "E"], steps=20, valid=["C"])
    return root


def _train(data: Path, out: Path, epochs: int, resume: bool = False, ema: float = 0.0, every: int = 2,
           **config) -> list[dict[str, float]]:
    spec = model_spec("qdm")
    options = TrainOptions(data=data, out=out, epochs=epochs, batch_size=2, learning_rate=3e-3, seed=1,
                           checkpoint_every=every, device="cpu", resume=resume, ema=ema)
    return train(spec, QDMConfig(**{**SMALL, **config}), options).rows


def _losses(rows: list[dict[str, float]]) -> list[list[float]]:
    return [[v for k, v in row.items() if k != "seconds"] for row in rows]


def test_qdm_loss_falls_and_the_run_directory_holds_every_file(stack_data, tmp_path):
    rows = _train(stack_data, tmp_path / "run", epochs=6)
    assert rows[-1]["train_loss"] < rows[0]["train_loss"]
    assert rows[-1]["valid_loss"] < rows[0]["valid_loss"]
    names = {p.name for p in (tmp_path / "run").iterdir()}
    assert {"config.json", "normalization.json", "checkpoint.pt", "best.pt", "metrics.csv", "loss.png"} <= names
    config = json.loads((tmp_path / "run" / "config.json").read_text())
    assert config["model"] == "qdm" and config["config"]["bins"] == 200 and config["config"]["horizon"] == 3
    normalization = json.loads((tmp_path / "run" / "normalization.json").read_text())
    assert normalization["pose"]["names"] == ["y", "z", "gripper"] and normalization["image_hw"] == [40, 65]
    with (tmp_path / "run" / "metrics.csv").open() as handle:
        assert [int(r["epoch"]) for r in csv.DictReader(handle)] == [1, 2, 3, 4, 5, 6]


def test_resume_continues_exactly_the_loss_curve_of_an_uninterrupted_run(stack_data, tmp_path):
    noisy = {"pose_noise": 0.01, "image_noise": 4.0}  # the noise generator must be restored too
    straight = _train(stack_data, tmp_path / "straight", epochs=4, **noisy)
    _train(stack_data, tmp_path / "split", epochs=2, **noisy)
    resumed = _train(stack_data, tmp_path / "split", epochs=4, resume=True)  # config comes from the run
    assert _losses(resumed) == _losses(straight)
    with (tmp_path / "split" / "metrics.csv").open() as handle:
        assert [int(r["epoch"]) for r in csv.DictReader(handle)] == [1, 2, 3, 4]


def test_ema_is_the_moving_average_of_the_weights_after_each_step_and_resume_continues_it(stack_data, tmp_path):
    from train.run_dir import load_checkpoint

    decay = 0.6  # one Adam step per epoch: two training episodes in a batch of 2
    _train(stack_data, tmp_path / "straight", epochs=3, ema=decay, every=1)
    weights = []
    for epoch in (1, 2, 3):  # the same run one epoch at a time, reading each step's weights
        _train(stack_data, tmp_path / "split", epochs=epoch, resume=epoch > 1, ema=decay, every=1)
        weights.append(load_checkpoint(tmp_path / "split" / "checkpoint.pt", "qdm")["network"])
    expected = {}
    for name, first in weights[0].items():  # the average starts at the first step's weights
        if first.is_floating_point():
            expected[name] = decay * (decay * first + (1 - decay) * weights[1][name]) + (1 - decay) * weights[2][name]
    for run in ("straight", "split"):
        ema = load_checkpoint(tmp_path / run / "ema.pt", "qdm")
        assert ema["epoch"] == 3
        for name, value in expected.items():
            assert torch.allclose(ema["network"][name], value, atol=1e-6), (run, name)
    moved = [n for n in expected if not torch.allclose(expected[n], weights[2][n], atol=1e-6)]
    assert len(moved) > len(expected) // 2  # the average is not the last weights
    _train(stack_data, tmp_path / "plain", epochs=3, every=1)  # the average leaves training as it was
    assert not (tmp_path / "plain" / "ema.pt").exists()
    plain = load_checkpoint(tmp_path / "plain" / "checkpoint.pt", "qdm")["network"]
    assert all(torch.equal(plain[n], weights[2][n]) for n in plain)


def test_the_opt_in_reconstruction_decodes_half_size_grey_frames_and_its_loss_falls(stack_data, tmp_path):
    from train.models.qdm import reconstruction_target

    rows = _train(stack_data, tmp_path / "run", epochs=6, image_weight=1.0, temperature=0.1)
    assert rows[-1]["train_image"] < rows[0]["train_image"]
    assert "train_image" not in _train(stack_data, tmp_path / "plain", epochs=1)[0]  # the paper's loss has none
    spec = model_spec("qdm")
    network = spec.build(QDMConfig(image_weight=1.0), {"pose": {"low": [0, 0, 0], "high": [1, 1, 1]},
                                                       "image_hw": [40, 65]})
    assert network.image_decoder(torch.rand(2, 7, 10)).shape == (2, 7, 20 * 32)  # heatmap, the default
    linear = spec.build(QDMConfig(image_weight=1.0, image_decoder="linear"), {"pose": {"low": [0, 0, 0],
                        "high": [1, 1, 1]}, "image_hw": [40, 65]})
    assert linear.image_decoder.out_features == 20 * 32
    frames = torch.zeros(1, 1, 3, 40, 64)  # 2x2 pixels per grey pixel
    frames[..., :, :2] = 1.0  # the two left columns white: one left half-size column at 1, the rest 0
    target = reconstruction_target(frames, (20, 32)).reshape(20, 32)
    assert torch.allclose(target[:, 0], torch.ones(20)) and float(target[:, 2:].abs().max()) == 0.0


def test_the_heatmap_decoder_draws_the_same_thing_wherever_the_point_is():
    """Why it is the default: moving a point by whole pixels moves what it draws by as many, away from the
    borders, so the cheapest way to draw cups that stand elsewhere is a point that moves with them."""
    from train.models.qdm import HeatmapDecoder

    torch.manual_seed(0)
    decoder = HeatmapDecoder(points=1, size=(20, 32), sigma=0.05)
    with torch.no_grad():
        decoder.background.uniform_()  # a background must not move with the point
        point = torch.tensor([[0.3, 0.4]])  # pixel (9.3, 7.6) of 32 x 20
        moved = point + torch.tensor([[5 / 31, 3 / 19]])  # 5 pixels right, 3 down
        drawn = (decoder(point) - decoder.background).reshape(20, 32)
        drawn_moved = (decoder(moved) - decoder.background).reshape(20, 32)
    inner = drawn[3:12, 4:20]  # the point's neighbourhood, 3 pixels (the convolutions' reach) off the borders
    assert float(inner.abs().max()) > 1e-3
    assert torch.allclose(drawn_moved[6:15, 9:25], inner, atol=1e-5)
    assert not torch.allclose(drawn_moved[3:12, 4:20], inner, atol=1e-3)


def test_input_ratio_feeds_the_models_own_predictions_in_place_of_the_true_poses(stack_data, tmp_path):
    from train.models.qdm import QDMRNN

    torch.manual_seed(0)
    images, poses = torch.rand(2, 6, 3, 40, 65), torch.rand(2, 5, 3)
    moved = poses.clone()
    moved[:, 1:] += 0.3  # every pose after the first
    for softmax in (True, False):
        own = QDMRNN(QDMConfig(**SMALL, softmax=softmax, input_ratio=0.0)).eval()
        half = QDMRNN(QDMConfig(**SMALL, softmax=softmax, input_ratio=0.5)).eval()
        half.load_state_dict(own.state_dict())
        with torch.no_grad():  # ratio 0: only the first true pose goes in, the rest are its predictions
            assert torch.equal(own(images, poses)[2], own(images, moved)[2])
            assert not torch.allclose(half(images, poses)[2], half(images, moved)[2])
    rows = _train(stack_data, tmp_path / "run", epochs=6, input_ratio=0.5)
    assert rows[-1]["train_loss"] < rows[0]["train_loss"]


@pytest.mark.parametrize("ablation", [{"hierarchy": False}, {"softmax": False}, {"horizon": 1}])
def test_each_ablation_trains_and_its_loss_falls(stack_data, tmp_path, ablation):
    rows = _train(stack_data, tmp_path / "run", epochs=4, **ablation)
    assert rows[-1]["train_loss"] < rows[0]["train_loss"]


def test_the_ablations_change_the_network_as_paper_000_describes():
    spec, normalization = model_spec("qdm"), {"pose": {"low": [0, 0, 0], "high": [1, 1, 1]}}
    full = spec.build(QDMConfig(), normalization)
    assert full.pose_head.out_features == 3 * 3 * 2000  # T x (y, z, gripper) x N = 18,000 (paper 000)
    assert spec.build(QDMConfig(softmax=False), normalization).pose_head.out_features == 9
    assert spec.build(QDMConfig(horizon=1), normalization).pose_head.out_features == 3 * 2000
    flat = spec.build(QDMConfig(hierarchy=False), normalization)
    assert not hasattr(flat.rnn, "union") and flat.rnn.cell.hidden_size == 100


@pytest.mark.slow  # two torchrun processes: about 30 s on the shared 2-core machine
def test_two_ddp_processes_match_one_process_up_to_floating_point(stack_data, tmp_path):
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    command = [sys.executable, "-m", "torch.distributed.run", "--nproc-per-node", "2", "--master-port", "29517",
               "-m", "train", "qdm", "--data", str(stack_data), "--out", str(tmp_path / "two"), "--epochs", "2",
               "--batch-size", "2", "--lr", "3e-3", "--seed", "1", "--checkpoint-every", "2", "--device", "cpu",
               "--bins", "200"]
    one = _cli_one_process(stack_data, tmp_path / "one_cli")
    done = subprocess.run(command, env=env, capture_output=True, text=True, timeout=240)
    assert done.returncode == 0, done.stderr[-2000:]
    two = _read_metrics(tmp_path / "two" / "metrics.csv")
    assert len(two) == len(one) == 2
    for a, b in zip(_losses(one), _losses(two), strict=True):
        assert b == pytest.approx(a, rel=1e-3, abs=1e-5)  # Adam rescales tiny gradient differences
    weights_one = torch.load(tmp_path / "one_cli" / "checkpoint.pt", weights_only=True)["network"]
    weights_two = torch.load(tmp_path / "two" / "checkpoint.pt", weights_only=True)["network"]
    # Adam's first steps move a weight by about lr (3e-3) whatever its gradient's size, so where a gradient is
    # near zero, sums in another order can move it differently by a fraction of lr (seen: 2.6e-4). The point
    # CNN's last bias shifts a whole map, which the spatial softmax ignores: its gradient is rounding noise
    # only, and Adam made that 1.2e-3 apart on an AMD EPYC.
    assert "encoder.convs.4.bias" in weights_one
    for name, tensor in weights_one.items():
        if name != "encoder.convs.4.bias":
            torch.testing.assert_close(weights_two[name], tensor, rtol=1e-3, atol=1e-3)


def _cli_one_process(data: Path, out: Path) -> list[dict[str, float]]:
    """What the torchrun command line trains (the CLI's hidden sizes), in this process."""
    spec = model_spec("qdm")
    options = TrainOptions(data=data, out=out, epochs=2, batch_size=2, learning_rate=3e-3, seed=1,
                           checkpoint_every=2, device="cpu")
    return train(spec, QDMConfig(bins=200), options).rows


def _read_metrics(path: Path) -> list[dict[str, float]]:
    with path.open() as handle:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(handle)]


def test_one_qdm_step_at_60x45_costs_what_paper_000_reports_within_5_percent():
    from train.report import PAPER_FLOPS, parameter_groups, step_cost

    row = step_cost(QDMConfig(), 45, 60)
    assert row.step_flops == pytest.approx(PAPER_FLOPS[(45, 60)], rel=0.05)
    assert row.by_module["encoder"] > 0.9 * row.step_flops  # the CNN is the cost, as the paper's scaling shows
    assert parameter_groups(QDMConfig())["pose_head"] == 50 * 18_000 + 18_000


def test_input_noise_changes_the_inputs_reproducibly_per_seed_and_never_in_evaluation(stack_data):
    from dpl_data.dataset import Dataset

    spec = model_spec("qdm")
    config = QDMConfig(**SMALL, pose_noise=0.05, image_noise=10.0)
    samples = spec.load_samples(Dataset(stack_data), config, "train")
    torch.manual_seed(0)
    network = spec.build(config, spec.fit_normalization(samples, config))
    batch = spec.collate(samples, config)
    clean = spec.losses(network, batch, config, None)["loss"]
    noisy = spec.losses(network, batch, config, 7)["loss"]
    assert not torch.equal(clean, noisy)
    assert torch.equal(noisy, spec.losses(network, batch, config, 7)["loss"])
    assert torch.equal(clean, spec.losses(network, batch, QDMConfig(**SMALL), 7)["loss"])  # no noise asked: none


def test_point_noise_reaches_what_the_lstm_reads_and_not_the_points_the_losses_compare(stack_data):
    from dpl_data.dataset import Dataset
    from train.models.qdm import QDMRNN

    torch.manual_seed(0)
    network = QDMRNN(QDMConfig(**SMALL)).eval()
    images, poses = torch.rand(1, 6, 3, 40, 65), torch.rand(1, 5, 3)
    noise = 0.1 * torch.randn(1, 5, 10)
    with torch.no_grad():
        clean, noisy = network(images, poses), network(images, poses, noise)
    assert torch.equal(clean[0], noisy[0])  # the encoded points, the losses' targets: untouched
    assert not torch.allclose(clean[1], noisy[1]) and not torch.allclose(clean[2], noisy[2])
    spec, config = model_spec("qdm"), QDMConfig(**SMALL, point_noise=0.1)
    samples = spec.load_samples(Dataset(stack_data), config, "train")
    network = spec.build(config, spec.fit_normalization(samples, config))
    batch = spec.collate(samples, config)
    noisy = spec.losses(network, batch, config, 7)["loss"]
    assert torch.equal(noisy, spec.losses(network, batch, config, 7)["loss"])  # the same per seed
    assert not torch.equal(noisy, spec.losses(network, batch, config, None)["loss"])  # none in evaluation


def test_the_shift_moves_poses_and_targets_along_y_and_the_points_x_by_the_cameras_ratio(stack_data):
    from dpl_data.dataset import Dataset
    from train.models.qdm_spec import _cup_points, _shift, _shift_profile

    spec, config = model_spec("qdm"), QDMConfig(**SMALL, shift_m=0.1)
    samples = spec.load_samples(Dataset(stack_data), config, "train")
    network = spec.build(config, spec.fit_normalization(samples, config))
    batch = spec.collate(samples, config)
    low, high = network.pose_low[0], network.pose_high[0]
    dy = _shift(batch, 7 + 3, 0.1, low, high)
    assert bool((dy.abs() <= 0.1).all()) and float(dy.abs().max()) > 0.001
    for b, sample in enumerate(samples):  # every moved pose stays inside the bins' range
        moved = sample["pose"][:, 0] + float(dy[b])
        assert moved.min() >= float(low) - 1e-6 and moved.max() <= float(high) + 1e-6
    seen = {}
    original = network.forward

    def spy(images, poses, point_noise=None):
        seen["poses"], seen["noise"] = poses, point_noise
        seen["outputs"] = original(images, poses, point_noise)
        return seen["outputs"]

    network.forward = spy
    points_loss = spec.losses(network, batch, config, 7)["points"]
    encoded, decoded, _ = seen["outputs"]
    mask = batch["mask"]
    for target, moves in ((encoded[:, 1:] + seen["noise"], True), (encoded[:, 1:], False)):
        # the points the LSTM must predict are the moved scene's: compared with the unmoved ones it would
        # have to undo a shift it cannot see
        error = ((((decoded - target) ** 2).mean(-1) * mask).sum(1) / mask.sum(1))
        assert torch.allclose(error, points_loss, rtol=1e-5) == moves
    span = float(high - low)
    clean_y = (batch["poses"][..., 0] - low) / span
    on_inputs, _ = _shift_profile(batch, config.horizon)
    assert torch.allclose(seen["poses"][..., 0] - clean_y, (dy / span)[:, None] * on_inputs, atol=1e-5)
    assert bool((on_inputs[:, 0] == 0).all())  # the start at home does not move
    assert float(on_inputs.max()) > 0.5 and bool((on_inputs >= 0).all() and (on_inputs <= 1).all())
    assert torch.equal(seen["noise"][..., 1::2], torch.zeros_like(seen["noise"][..., 1::2]))  # y of the points
    share = seen["noise"][:, 0, 0::2] / (1.21 * dy)[:, None]  # each point's share of the stack's move
    assert torch.allclose(share, share[:1].expand_as(share), atol=1e-5)  # one share per point, any episode
    assert bool((share >= -1e-6).all() and (share <= 1 + 1e-6).all())
    assert torch.allclose(share[0], _cup_points(network.encoder, batch, config.points, 1.21), atol=1e-5)
    spec.losses(network, batch, config, None)
    assert seen["noise"] is None  # nothing moves in evaluation


def test_the_shift_moves_only_the_points_that_follow_the_cups_from_position_to_position():
    from train.models.qdm_spec import _cup_points

    class Encoder(torch.nn.Module):  # frame k (its pixels' value) shows the stack at y[k]
        def forward(self, frames):
            at = y[(frames[:, 0, 0, 0] * 255).round().long()]
            x = torch.stack([0.587 + 1.21 * at,  # on the cups
                             torch.full_like(at, 0.5),  # on the table
                             0.3 + 0.605 * at,  # half-way: gets half the move
                             0.7 - 0.3 * at], -1)  # against the stack (a cup hides it): not moved
            return torch.stack([x, torch.full_like(x, 0.4)], -1)  # (E, K, 2)

    y = torch.tensor([-0.2, 0.0, 0.2])
    frames = torch.arange(3, dtype=torch.uint8)[:, None, None, None].expand(3, 4, 5, 3)
    batch = {"reference_images": frames, "reference_y": y}
    assert torch.allclose(_cup_points(Encoder(), batch, 4, 1.21), torch.tensor([1.0, 0.0, 0.5, 0.0]), atol=1e-5)
    one_place = {"reference_images": frames, "reference_y": torch.full((3,), 0.1)}  # cannot tell: all move
    assert torch.equal(_cup_points(Encoder(), one_place, 4, 1.21), torch.ones(4))


def test_the_shift_leaves_home_where_it_is_and_ramps_over_the_legs_from_and_to_it():
    from train.models.qdm_spec import _shift_profile

    # one step per input (T = 1): out from home (y 0) to the cups (y 1) by t = 3, grasp at 5..6, released
    # at 7, over the cups until t = 8, back home at t = 10, then padding
    y = torch.tensor([0.0, 0.4, 0.8, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.5, 0.0, 0.0, 0.0])
    closure = torch.tensor([0, 0, 0, 0, 0, 0.45, 0.45, 0, 0, 0, 0, 0, 0])
    sequence = torch.stack([y, torch.zeros_like(y), closure], -1)[None]  # (1, 13, 3)
    mask = torch.tensor([[1.0] * 10 + [0.0] * 2])
    batch = {"poses": sequence[:, :12], "targets": sequence[:, 1:, None], "mask": mask}
    on_inputs, on_targets = _shift_profile(batch, horizon=1)
    expected = torch.tensor([0, 1 / 3, 2 / 3, 1, 1, 1, 1, 1, 1, 0.5, 0.0, 0.0])  # times 0..11
    assert torch.allclose(on_inputs[0], expected, atol=1e-6)
    assert torch.allclose(on_targets[0, :, 0], torch.cat([expected[1:], torch.zeros(1)]), atol=1e-6)


def test_the_mean_decode_lands_between_two_modes_where_the_mode_picks_one():
    from train.models.qdm import QDMRNN

    values = torch.tensor([[0.2, 0.5, 0.5], [0.6, 0.5, 0.5]])  # two poses that differ in y only
    target = QDMRNN(QDMConfig(**SMALL)).transform.encode(values)  # (2, 3, N)
    logits = torch.log(0.5 * target[0] + 0.5 * target[1] + 1e-12)  # half the mass at each
    logits[0, 40] += 0.05  # the mode decides for the first (bin 40 of 200 is 0.2), barely
    mode = QDMRNN(QDMConfig(**SMALL)).decode_poses(logits)
    mean = QDMRNN(QDMConfig(**SMALL, decode="mean")).decode_poses(logits)
    assert abs(float(mode[0]) - 0.2) < 0.01
    assert abs(float(mean[0]) - 0.4) < 0.01
    assert torch.allclose(mode[1:], mean[1:], atol=0.01) and abs(float(mean[1]) - 0.5) < 0.01


def test_the_fit_decode_is_the_transforms_fit_of_the_softmax():
    from train.models.qdm import QDMRNN

    network = QDMRNN(QDMConfig(**SMALL, sigma_bins=50.0, decode="fit"))
    logits = torch.randn(4, 3, 200)
    expected = network.transform.decode_fit(torch.softmax(logits, dim=-1))
    assert torch.equal(network.decode_poses(logits), expected)


def test_a_decode_that_is_not_mode_mean_or_fit_is_refused():
    from train.errors import TrainError

    with pytest.raises(TrainError, match="decode=median"):
        QDMConfig(decode="median")


@pytest.mark.slow
def test_the_qdm_encoder_can_learn_where_the_cups_are_when_asked_directly(tmp_path):
    """The full-size qdm runs ignore their camera (docs/results/qdm): not for want of capacity. With the
    stack's position as the target, the encoder's points move onto the cups (x ordered A < C < E, as the
    cups stand in the head camera's image) within 150 Adam steps at the default temperature."""
    from dpl_data.dataset import open_dataset
    from train.models.qdm import PointEncoder

    record_stack(tmp_path / "stack", ["A", "C", "E"], steps=2)
    dataset = open_dataset(tmp_path / "stack")
    frames, targets = [], []
    for entry in dataset.episodes:
        with dataset.open_episode(entry) as episode:
            frames.append(torch.from_numpy(episode.frames("head")[()][:1]))
        targets.append(float(entry["position_value"]))
    images = torch.cat(frames).permute(0, 3, 1, 2).float() / 255.0
    torch.manual_seed(0)
    encoder, head = PointEncoder(5, QDMConfig().temperature), torch.nn.Linear(10, 1)
    optimizer = torch.optim.Adam([*encoder.parameters(), *head.parameters()], lr=1e-3)
    for _ in range(150):
        loss = ((head(encoder(images).flatten(1))[:, 0] - torch.tensor(targets)) ** 2).mean()
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    with torch.no_grad():
        x = encoder(images)[:, :, 0]  # (3 positions, 5 points)
    assert loss.item() < 1e-4
    moved = [k for k in range(5) if x[0, k] + 0.1 < x[1, k] and x[1, k] + 0.1 < x[2, k]]
    assert moved, x  # at least one point follows the cups from A through C to E
