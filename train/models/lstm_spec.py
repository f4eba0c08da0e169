"""The handover LSTM-RNN on a handover dataset: filtered, normalized sliding windows; the trajectory; the policy.

Each episode's palm, elbow and joints are smoothed by a Gaussian over time
(augment.filters) and cut into windows (dpl_data.windows); one sample is one
window. Min-max ranges (dpl_data.normalization) come from the training windows,
which cover every training frame; scaling and filtering commute, so the order
does not matter. Offline, the overlapping output windows of an episode are
averaged into one trajectory (paper 002, Sec. III-C).
"""

from __future__ import annotations

from collections import deque
from typing import Any

import numpy as np
import torch
from torch import nn

from augment.filters import gaussian_filter_stream
from dpl_data.dataset import Dataset
from dpl_data.normalization import MinMax, ranges_from_json, ranges_to_json
from dpl_data.windows import make_windows
from train.models.lstm import INPUT_STREAMS, OUTPUT_STREAMS, HandoverLSTM, LSTMConfig, rmse_loss
from train.models.spec import Batch, ModelSpec, Sample, sample_noise


def required_streams(config: LSTMConfig) -> list[str]:
    return [*INPUT_STREAMS, *OUTPUT_STREAMS]


def episode_features(episode: Any, config: LSTMConfig, rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """((T, 6) human palm + elbow, (T, 7) joints), raw units, filtered over time."""
    human = np.concatenate([episode[name] for name in INPUT_STREAMS], axis=1)
    joints = np.concatenate([episode[name] for name in OUTPUT_STREAMS], axis=1)
    if config.filter_sigma_s > 0:
        sigma = config.filter_sigma_s * rate_hz
        human, joints = gaussian_filter_stream(human, sigma), gaussian_filter_stream(joints, sigma)
    return human, joints


def load_samples(dataset: Dataset, config: LSTMConfig, split: str) -> list[Sample]:
    samples: list[Sample] = []
    for index, entry in enumerate(dataset.episodes):
        if entry.get("split", "train") != split or int(entry.get("length", 0)) < config.nx:
            continue
        with dataset.open_episode(entry) as episode:
            human, joints = episode_features(episode, config, dataset.rate_hz)
        windows = make_windows([human], [joints], config.nx, config.ny, config.stride, episode_ids=[index])
        samples.extend({"index": index * 100_000 + int(t), "episode": index, "start": int(t),
                        "inputs": windows.inputs[k], "targets": windows.targets[k]}
                       for k, t in enumerate(windows.start))
    return samples


def fit_normalization(samples: list[Sample], config: LSTMConfig) -> dict[str, Any]:
    inputs = np.concatenate([s["inputs"] for s in samples])
    targets = np.concatenate([s["targets"] for s in samples])
    ranges = {"inputs": MinMax(inputs.min(0), inputs.max(0)), "targets": MinMax(targets.min(0), targets.max(0))}
    return {"ranges": ranges_to_json(ranges), "inputs": list(INPUT_STREAMS), "targets": list(OUTPUT_STREAMS)}


class _Normalized(nn.Module):
    """The network with its min-max ranges as buffers, so losses and policy scale the same way."""

    def __init__(self, config: LSTMConfig, normalization: dict[str, Any]) -> None:
        super().__init__()
        ranges = ranges_from_json(normalization["ranges"])
        for name in ("inputs", "targets"):
            self.register_buffer(f"{name}_scale", torch.tensor(ranges[name].scale, dtype=torch.float32))
            self.register_buffer(f"{name}_offset", torch.tensor(ranges[name].offset, dtype=torch.float32))
        self.network = HandoverLSTM(config, ranges["inputs"].width, ranges["targets"].width)
        self.config = config

    def forward(self, windows: torch.Tensor) -> torch.Tensor:
        return self.network(windows)


def build(config: LSTMConfig, normalization: dict[str, Any]) -> nn.Module:
    return _Normalized(config, normalization)


def collate(samples: list[Sample], config: LSTMConfig) -> Batch:
    return {"inputs": torch.from_numpy(np.stack([s["inputs"] for s in samples])),
            "targets": torch.from_numpy(np.stack([s["targets"] for s in samples])),
            "index": torch.tensor([s["index"] for s in samples])}


def losses(network: nn.Module, batch: Batch, config: LSTMConfig, noise_seed: int | None) -> dict[str, torch.Tensor]:
    module = getattr(network, "module", network)
    inputs = batch["inputs"] * module.inputs_scale + module.inputs_offset
    targets = batch["targets"] * module.targets_scale + module.targets_offset
    if noise_seed is not None and config.input_noise > 0:
        noise = sample_noise(batch, noise_seed, tuple(inputs.shape[1:]), config.input_noise)
        inputs = inputs + noise.to(inputs.device)
    loss = rmse_loss(network(inputs), targets)
    return {"loss": loss}


@torch.no_grad()
def predict_trajectory(network: nn.Module, human: np.ndarray, config: LSTMConfig) -> np.ndarray:
    """(T, 6) raw human positions -> (T, 7) joints [rad]: every stride-1 window predicted, overlaps averaged.

    With n_y < n_x the last n_x - n_y frames have no window and are NaN.
    """
    module = getattr(network, "module", network)
    x = (torch.from_numpy(human.astype(np.float32)) * module.inputs_scale + module.inputs_offset).numpy()
    windows = make_windows([x], [x], config.nx, config.ny)
    predicted = module(torch.from_numpy(windows.inputs)).numpy()  # (N, ny, 7) normalized
    return _denormalize(module, average_windows(predicted, windows.start, len(human)))


def _denormalize(module: nn.Module, values: np.ndarray) -> np.ndarray:
    return (values - module.targets_offset.numpy()) / module.targets_scale.numpy()


def average_windows(windows: np.ndarray, starts: np.ndarray, length: int, offset: int = 0) -> np.ndarray:
    """(N, ny, D) windows starting at frames `starts` (+ offset) -> (length, D) mean of all windows over each frame.

    Frames no window covers are NaN.
    """
    total = np.zeros((length, windows.shape[-1]))
    count = np.zeros((length, 1))
    for window, start in zip(windows, starts, strict=True):
        first = int(start) + offset
        total[first:first + len(window)] += window
        count[first:first + len(window)] += 1
    with np.errstate(invalid="ignore"):
        return (total / count).astype(np.float32)


class LSTMPolicy:
    """The lstm policy: the human's palm and elbow every frame in (50 Hz), the robot's joints for that frame out.

    Its state is the last n_x human frames (the first frame repeated until there are n_x). A window's n_y
    outputs are the joints of its own last n_y frames (paper 002's windows cover the same frames), so only
    the last row is about now: the horizon is 1, and the policy sees every frame as in training (paper 002
    generates a new sequence every 20 ms). A 10-row plan had fed it every 10th frame and sent the joints of
    the past 10 frames as the next 10 commands. Online the inputs are not filtered (the offline Gaussian
    looks into the future).
    """

    horizon = 1

    def __init__(self, network: nn.Module, config: LSTMConfig, normalization: dict[str, Any]) -> None:
        self.network, self.config = network.eval(), config
        self.names = [f"joint_{i}" for i in range(network.targets_scale.numel())]
        self.reset()

    def reset(self) -> None:
        self.window: deque[np.ndarray] = deque(maxlen=self.config.nx)

    @torch.no_grad()
    def step(self, obs: dict[str, Any]) -> np.ndarray:
        """obs: obs/human/palm (3,), obs/human/elbow (3,) -> (1, 7) joints [rad] of this frame."""
        frame = np.concatenate([np.asarray(obs[name], np.float32).reshape(-1) for name in INPUT_STREAMS])
        while len(self.window) < self.config.nx - 1:
            self.window.append(frame)
        self.window.append(frame)
        net = self.network
        x = torch.from_numpy(np.stack(self.window))[None] * net.inputs_scale + net.inputs_offset
        return _denormalize(net, net(x)[0, -1:].numpy())


def make_policy(network: nn.Module, config: LSTMConfig, normalization: dict[str, Any]) -> LSTMPolicy:
    return LSTMPolicy(network, config, normalization)


SPEC = ModelSpec(
    name="lstm", task="handover", config=LSTMConfig, required_streams=required_streams, load_samples=load_samples,
    fit_normalization=fit_normalization, build=build, collate=collate, losses=losses, make_policy=make_policy,
    epochs=100, batch_size=64, learning_rate=1e-3, quick={"epochs": 5}, cpu_threads=1,
)
