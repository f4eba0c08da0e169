"""Stochastic SARNN on a towel dataset: episodes as sequences, joint normalization, the overlap, the policy.

One sample is one whole episode (full-sequence BPTT, as paper 001 trains its
200-step demonstrations). Joints are paper 001's 9 values, `obs/joints` (8 arm
joints [rad]) and `obs/gripper` (0 open .. 1 closed), mapped to [-1, 1] (the
range of the tanh mean) from the training data's range widened by a margin.

The overlap width comes from the dataset manifest's `stereo.overlap_px`
(written by `dpl calibrate-stereo`); `overlap_px` in the config overrides it,
and without either the paper's 41 columns are used. Which one was used is
stored in normalization.json (`stereo.source`) and said by `dpl train ssarnn`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from torch import nn

from dpl_data.dataset import Dataset
from train.errors import TrainError
from train.models.spec import Batch, ModelSpec, Sample, padded_range, sample_noise
from train.models.ssarnn import PAPER_OVERLAP_PX, SSARNNConfig, StochasticSARNN, ssarnn_losses


def required_streams(config: SSARNNConfig) -> list[str]:
    return [*(f"obs/images/{c}" for c in config.cameras), "obs/joints", "obs/gripper"]


def manifest_overlap(dataset: Dataset) -> int | None:
    """`stereo.overlap_px` of the manifest, or None when `dpl calibrate-stereo` has not run."""
    value = (dataset.manifest.get("stereo") or {}).get("overlap_px")
    if value is None:
        return None
    if not isinstance(value, int) or value < 2:
        raise TrainError(f"{dataset.root / 'dataset.json'}: stereo.overlap_px must be an integer >= 2, got {value!r}")
    return value


def resolve_overlap(config: SSARNNConfig, dataset: Dataset) -> tuple[int, str]:
    """(overlap columns, where they came from): the config's, else the manifest's, else the paper's."""
    if config.overlap_px is not None:
        return config.overlap_px, "--overlap-px"
    found = manifest_overlap(dataset)
    if found is not None:
        return found, "dataset.json stereo.overlap_px"
    return PAPER_OVERLAP_PX, "paper 001 (the dataset has no stereo.overlap_px; run `dpl calibrate-stereo`)"


def load_samples(dataset: Dataset, config: SSARNNConfig, split: str) -> list[Sample]:
    overlap, source = resolve_overlap(config, dataset)
    names = list(dataset.manifest["streams"]["obs/joints"].get("names") or [])
    samples = []
    for index, entry in enumerate(dataset.episodes):
        if entry.get("split", "train") != split:
            continue
        with dataset.open_episode(entry) as episode:
            if episode.length < 2:
                continue  # no step to predict
            images = np.stack([np.asarray(episode.frames(c)[()]) for c in config.cameras], axis=1)  # (T, C, H, W, 3)
            joints = np.concatenate([episode["obs/joints"], episode["obs/gripper"]], axis=-1).astype(np.float32)
        if joints.shape[1] != 9:
            raise TrainError(f"{dataset.episode_path(entry)}: ssarnn needs 8 arm joints + gripper, "
                             f"got {joints.shape[1]} values")
        samples.append({"index": index, "file": entry["file"], "images": images, "joints": joints,
                        "overlap_px": overlap, "overlap_source": source, "joint_names": names})
    return samples


def fit_normalization(samples: list[Sample], config: SSARNNConfig) -> dict[str, Any]:
    joints = np.concatenate([s["joints"] for s in samples])
    low, high = padded_range(joints)
    image_hw = list(samples[0]["images"].shape[2:4])
    if any(list(s["images"].shape[2:4]) != image_hw for s in samples):
        raise TrainError("ssarnn: camera frames differ in size between episodes")
    names = samples[0]["joint_names"] or [f"joint{i}" for i in range(8)]
    return {"joints": {"names": [*names, "gripper"], "low": low.tolist(), "high": high.tolist()},
            "image_hw": image_hw,
            "stereo": {"overlap_px": samples[0]["overlap_px"], "source": samples[0]["overlap_source"]}}


def build(config: SSARNNConfig, normalization: dict[str, Any]) -> nn.Module:
    network = StochasticSARNN(config, tuple(normalization["image_hw"]), int(normalization["stereo"]["overlap_px"]))
    network.register_buffer("joint_low", torch.tensor(normalization["joints"]["low"], dtype=torch.float32))
    network.register_buffer("joint_high", torch.tensor(normalization["joints"]["high"], dtype=torch.float32))
    return network


def collate(samples: list[Sample], config: SSARNNConfig) -> Batch:
    """Pad episodes to the longest: uint8 images (B, T, C, H, W, 3), joints (B, T, 9), mask (B, T-1)."""
    frames = max(len(s["joints"]) for s in samples)
    shape = samples[0]["images"].shape[1:]
    images = torch.zeros(len(samples), frames, *shape, dtype=torch.uint8)
    joints = torch.zeros(len(samples), frames, 9)
    mask = torch.zeros(len(samples), frames - 1)
    for b, sample in enumerate(samples):
        n = len(sample["joints"])
        images[b, :n] = torch.from_numpy(sample["images"])
        joints[b, :n] = torch.from_numpy(sample["joints"])
        mask[b, : n - 1] = 1.0
    return {"images": images, "joints": joints, "mask": mask, "index": torch.tensor([s["index"] for s in samples])}


def normalize_joints(network: nn.Module, joints: torch.Tensor) -> torch.Tensor:
    """Joints in their units -> [-1, 1] over the training range (with margins)."""
    return 2 * (joints - network.joint_low) / (network.joint_high - network.joint_low) - 1


def denormalize_joints(network: nn.Module, values: torch.Tensor) -> torch.Tensor:
    return (values + 1) / 2 * (network.joint_high - network.joint_low) + network.joint_low


def network_inputs(module: nn.Module, batch: Batch) -> tuple[torch.Tensor, torch.Tensor]:
    """(images (B, T, C, 3, H, W) in [0, 1], joints (B, T, 9) normalized) from a collated batch."""
    images = batch["images"].permute(0, 1, 2, 5, 3, 4).float() / 255.0
    return images, normalize_joints(module, batch["joints"])


def losses(network: nn.Module, batch: Batch, config: SSARNNConfig, noise_seed: int | None) -> dict[str, torch.Tensor]:
    module = getattr(network, "module", network)  # unwrap DistributedDataParallel
    images, joints = network_inputs(module, batch)
    inputs, joint_inputs = images, joints
    if noise_seed is not None and config.image_noise > 0:
        noise = sample_noise(batch, noise_seed, tuple(images.shape[1:]), config.image_noise / 255.0)
        inputs = (images + noise.to(images.device)).clamp(0, 1)
    if noise_seed is not None and config.joint_noise > 0:
        joint_inputs = joints + sample_noise(batch, noise_seed + 1, tuple(joints.shape[1:]), config.joint_noise).to(
            joints.device)
    outputs = network(inputs, joint_inputs)
    return ssarnn_losses(module, outputs, images, joints, batch["mask"])


class SSARNNPolicy:
    """Frame t's images and joints in, the mean joints of t+1 out; variance, points and images kept for pictures.

    After each `step`: `variance` (9,) in the joints' squared units (None without variance prediction),
    `points` {"encoder", "decoder": (C, K, 2) image coordinates in [0, 1] (x across, y down)} and
    `predicted_images` (C, H, W, 3) uint8 of t+1.
    """

    def __init__(self, network: StochasticSARNN, config: SSARNNConfig, normalization: dict[str, Any]) -> None:
        self.network, self.config = network.eval(), config
        self.names, self.horizon = list(normalization["joints"]["names"]), 1
        self.image_hw = tuple(normalization["image_hw"])
        self.variance: np.ndarray | None = None
        self.points: dict[str, np.ndarray] = {}
        self.predicted_images: np.ndarray | None = None
        self.reset()

    def reset(self) -> None:
        self.state = self.network.initial_state(1)

    def step(self, obs: dict[str, Any]) -> np.ndarray:
        """obs: obs/images/<left|right> (H, W, 3) uint8, obs/joints (8,), obs/gripper (1,) -> (1, 9) mean joints."""
        frames = []
        for camera in self.config.cameras:
            image = np.asarray(obs[f"obs/images/{camera}"])
            if image.shape[:2] != self.image_hw:
                raise TrainError(f"ssarnn policy: {camera} frames of {image.shape[:2]}, trained on {self.image_hw}")
            frames.append(torch.from_numpy(np.ascontiguousarray(image)).permute(2, 0, 1).float() / 255.0)
        net = self.network
        joints = torch.from_numpy(np.concatenate([obs["obs/joints"], obs["obs/gripper"]]).astype(np.float32))
        out, self.state = net.step(torch.stack(frames)[None], normalize_joints(net, joints)[None], self.state)
        half_span = (net.joint_high - net.joint_low) / 2
        self.variance = None if out["log_var"] is None else (torch.exp(out["log_var"][0]) * half_span ** 2).numpy()
        self.points = {"encoder": net.windows.to_image(out["encoded"][0]).numpy(),
                       "decoder": net.windows.to_image(out["decoded"][0]).numpy()}
        self.predicted_images = (out["images"][0].permute(0, 2, 3, 1) * 255).round().to(torch.uint8).numpy()
        return denormalize_joints(net, out["mean"]).numpy()  # (1, 9): H = 1 step


def make_policy(network: nn.Module, config: SSARNNConfig, normalization: dict[str, Any]) -> SSARNNPolicy:
    return SSARNNPolicy(network, config, normalization)


SPEC = ModelSpec(
    name="ssarnn", task="towel", config=SSARNNConfig, required_streams=required_streams, load_samples=load_samples,
    fit_normalization=fit_normalization, build=build, collate=collate, losses=losses, make_policy=make_policy,
    epochs=4000, batch_size=7, learning_rate=1e-4,  # paper 001, Sec. IV-B
    # --quick: 5 epochs of a half-width CNN at lr 1e-3
    quick={"epochs": 5, "config": {"channels": (8, 16)}, "learning_rate": 1e-3},
    compile_parts=StochasticSARNN.compile_parts,
)

__all__ = ["SPEC", "SSARNNPolicy"]
