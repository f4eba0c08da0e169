"""QDM-RNN on a stack dataset: episodes as training sequences, the pose normalization, the policy.

One sample is one whole episode (full-sequence BPTT). Poses are paper 000's
(y, z, gripper): `obs/ee_pos` components 1 and 2 (the arm's plane is x = 0, see
teleop/scenes/stack.py) and `obs/gripper`, normalized to [0, 1] with the
training data's range widened by a margin, so that the softmax transformation's
bins cover every pose the robot met.

`shift_m` (ours, off by default) moves each training episode along Y, as if the
stack had stood elsewhere: y of the input and target poses by one draw from
U(-shift_m, shift_m) per episode, kept inside the normalization's range, and
the x of the attention points the LSTM reads, and of those it must predict, by
`shift_point_x_per_m` times as much, only for the points that follow the cups
(`_cup_points`): those on the table or the robot stay, as they do at B and D.
Home stays where it is: the poses' shift ramps in until the hand is over the
first grasp and out after it leaves the last one (`_shift_profile`). The
stack's motion at every position is the same motion moved along Y (a trained
motion moved 10 cm stacks at B and D: docs/results/qdm/attempt-4), and so is
what the camera sees: the encoder's cup points of a trained qdm lie at x =
0.345, 0.466, 0.586, 0.707, 0.828 at A..E, 1.21 per metre. A model trained so
has seen the cups between A and C with a motion between them (as a fine-tune
it did not learn to use that: attempt 4).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from torch import nn

from dpl_data.dataset import Dataset
from train.errors import TrainError
from train.models.qdm import QDMRNN, QDMConfig, qdm_losses
from train.models.spec import Batch, ModelSpec, Sample, padded_range, sample_draws, sample_noise
from train.policy_rollout import STACK_GRIP_CLOSED_ABOVE

POSE_NAMES = ["y", "z", "gripper"]
PLANE_AXES = slice(1, 3)  # obs/ee_pos (x, y, z): the stack arm moves in the Y-Z plane


def required_streams(config: QDMConfig) -> list[str]:
    return [f"obs/images/{config.camera}", "obs/ee_pos", "obs/gripper"]


def pose_of(ee_pos: np.ndarray, gripper: np.ndarray) -> np.ndarray:
    """(T, 3) paper-000 poses (y, z [m], gripper) from obs/ee_pos (T, 3) and obs/gripper (T, 1)."""
    return np.concatenate([ee_pos[..., PLANE_AXES], gripper], axis=-1).astype(np.float32)


def load_samples(dataset: Dataset, config: QDMConfig, split: str) -> list[Sample]:
    samples, first_frames, stack_y = [], [], []
    for index, entry in enumerate(dataset.episodes):
        if entry.get("split", "train") != split:
            continue
        with dataset.open_episode(entry) as episode:
            if episode.length < config.horizon + 1:
                continue  # too short for one step of T
            images = np.asarray(episode.frames(config.camera)[()])
            pose = pose_of(episode["obs/ee_pos"], episode["obs/gripper"])
        samples.append({"index": index, "file": entry["file"], "images": images, "pose": pose})
        if entry.get("position_value") is not None:  # the stack's recorded Y [m]
            first_frames.append(images[0])
            stack_y.append(float(entry["position_value"]))
    # the first frames and stack Y of the split: the shift reads from them which points follow the cups
    reference = {"frames": np.stack(first_frames) if first_frames else np.zeros((0, 1, 1, 3), np.uint8),
                 "y": np.array(stack_y, np.float32)}
    for sample in samples:
        sample["reference"] = reference  # one object shared by every sample (`_cup_points`)
    return samples


def fit_normalization(samples: list[Sample], config: QDMConfig) -> dict[str, Any]:
    poses = np.concatenate([s["pose"] for s in samples])
    low, high = padded_range(poses)
    image_hw = list(samples[0]["images"].shape[1:3])
    if any(list(s["images"].shape[1:3]) != image_hw for s in samples):
        raise TrainError(f"qdm: camera {config.camera!r} frames differ in size between episodes")
    return {"pose": {"names": POSE_NAMES, "low": low.tolist(), "high": high.tolist(), "unit": ["m", "m", "1"]},
            "image_hw": image_hw}


def build(config: QDMConfig, normalization: dict[str, Any]) -> nn.Module:
    hw = normalization.get("image_hw")  # only the reconstruction (image_weight > 0) needs the frame size
    network = QDMRNN(config, None if hw is None else tuple(hw))
    network.register_buffer("pose_low", torch.tensor(normalization["pose"]["low"], dtype=torch.float32))
    network.register_buffer("pose_high", torch.tensor(normalization["pose"]["high"], dtype=torch.float32))
    return network


def _split_sequence(sample: Sample, horizon: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Frames 0, T, .., S*T; input poses at 0, T, .., (S-1)*T; targets (S, T, 3) poses t+1..t+T."""
    steps = (len(sample["pose"]) - 1) // horizon
    frames = sample["images"][: steps * horizon + 1: horizon]
    poses = sample["pose"][: (steps - 1) * horizon + 1: horizon]
    targets = sample["pose"][1: steps * horizon + 1].reshape(steps, horizon, -1)
    return frames, poses, targets


def collate(samples: list[Sample], config: QDMConfig) -> Batch:
    """Pad the episodes' sequences to the longest: uint8 images (B, S+1, H, W, 3), poses, targets, mask (B, S)."""
    parts = [_split_sequence(s, config.horizon) for s in samples]
    steps = max(len(p[1]) for p in parts)
    height, width = samples[0]["images"].shape[1:3]
    images = torch.zeros(len(samples), steps + 1, height, width, 3, dtype=torch.uint8)
    poses = torch.zeros(len(samples), steps, 3)
    targets = torch.zeros(len(samples), steps, config.horizon, 3)
    mask = torch.zeros(len(samples), steps)
    for b, (frames, pose, target) in enumerate(parts):
        n = len(pose)
        images[b, : n + 1] = torch.from_numpy(frames)
        poses[b, :n], targets[b, :n], mask[b, :n] = torch.from_numpy(pose), torch.from_numpy(target), 1.0
    reference = samples[0]["reference"]
    return {"images": images, "poses": poses, "targets": targets, "mask": mask,
            "index": torch.tensor([s["index"] for s in samples]),
            "reference_images": torch.from_numpy(reference["frames"]), "reference_y": torch.from_numpy(reference["y"])}


def _shift(batch: Batch, seed: int, shift_m: float, low: torch.Tensor, high: torch.Tensor) -> torch.Tensor:
    """(B,) shifts along Y [m] per sample from (seed, sample index), each one keeping that episode's
    poses inside [low, high], the bins' range (so a motion at the edge moves inward only)."""
    draws = sample_draws(batch, seed, (), torch.rand)
    valid = batch["mask"] > 0
    y = batch["targets"][..., 0]  # (B, S, T) [m]; the inputs are among them, except the first pose
    y_min = torch.where(valid[..., None], y, torch.inf).amin((1, 2)).minimum(batch["poses"][:, 0, 0])
    y_max = torch.where(valid[..., None], y, -torch.inf).amax((1, 2)).maximum(batch["poses"][:, 0, 0])
    lowest = torch.clamp(low - y_min, max=0.0).clamp(min=-shift_m)
    highest = torch.clamp(high - y_max, min=0.0).clamp(max=shift_m)
    return lowest + draws.to(y.device) * (highest - lowest)


SPREAD_M = 0.01  # recorded positions spread less than this along Y cannot tell which points follow the cups


def _cup_points(encoder: nn.Module, batch: Batch, points: int, x_per_m: float) -> torch.Tensor:
    """(K,) in [0, 1]: how far each attention point's x follows the stack, as a share of `x_per_m`.

    The least-squares slope of each point's x in the recorded first frames over their stack's Y: a point on
    the cups moves x_per_m per metre and gets 1, one on the table, the robot or the wall stays and gets 0.
    A shifted episode moves only the first, as the camera would see the stack moved and nothing else; with
    every point moved, the LSTM could read the shift from the points that never move at B or D. With the
    recorded positions less than SPREAD_M apart it cannot tell, and every point moves.
    """
    y = batch["reference_y"].to(torch.float32)
    if len(y) < 2 or float(y.max() - y.min()) < SPREAD_M:
        return torch.ones(points, device=y.device)
    frames = batch["reference_images"].permute(0, 3, 1, 2).float() / 255.0
    with torch.no_grad():
        x = encoder(frames)[..., 0]  # (E, K)
    dy = y - y.mean()
    slope = ((x - x.mean(0)) * dy[:, None]).sum(0) / (dy ** 2).sum()
    return (slope / x_per_m).clamp(0.0, 1.0)


ARRIVED_M = 0.005  # the hand is over a grasp within this along Y


def _shift_profile(batch: Batch, horizon: int) -> tuple[torch.Tensor, torch.Tensor]:
    """How much of the shift each step gets: (B, S) for the inputs, (B, S, T) for the targets.

    Home does not move with the cups, so neither do the legs from and to it: the shift ramps in
    linearly until the hand is over the first grasp (the closure first above the stack's closed
    threshold) and out from where it leaves the last one to the episode's last valid step.
    """
    targets, mask = batch["targets"], batch["mask"]
    batch_size, steps = mask.shape
    sequence = torch.cat([batch["poses"][:, :1], targets.flatten(1, 2)], 1)  # (B, S*T+1, 3): times 0..S*T
    times = torch.arange(steps * horizon + 1, dtype=torch.float32, device=mask.device)
    end = mask.sum(1) * horizon  # the last valid time of each sample
    closed = (sequence[..., 2] > STACK_GRIP_CLOSED_ABOVE) & (times[None] <= end[:, None])
    first = torch.where(closed, times, torch.inf).amin(1).clamp_max(steps * horizon)  # (B,) first grasp
    last = torch.where(closed, times, -torch.inf).amax(1).clamp_min(0)  # last time closed
    y = sequence[..., 0]
    y_first = y.gather(1, first.long()[:, None])
    y_last = y.gather(1, last.long()[:, None])
    # the first leg ends where the hand is over the first grasp; the last begins where it leaves the last
    over_first = ((y - y_first).abs() < ARRIVED_M) & (times[None] <= first[:, None])
    over_last = ((y - y_last).abs() < ARRIVED_M) & (times[None] >= last[:, None]) & (times[None] <= end[:, None])
    arrive = torch.where(over_first, times, torch.inf).amin(1).clamp_min(1.0)
    leave = torch.where(over_last, times, -torch.inf).amax(1)
    ramp_in = (times[None] / arrive[:, None]).clamp(max=1.0)
    ramp_out = ((end[:, None] - times[None]) / (end - leave).clamp_min(1.0)[:, None]).clamp(0.0, 1.0)
    weight = torch.where(times[None] > leave[:, None], ramp_out, ramp_in)
    across = (times[None] / end.clamp_min(1.0)[:, None]).clamp(max=1.0)
    weight = torch.where(closed.any(1)[:, None], weight, across)  # never grasps: ramps in over the episode
    return weight[:, : steps * horizon: horizon], weight[:, 1:].reshape(batch_size, steps, horizon)


def losses(network: nn.Module, batch: Batch, config: QDMConfig, noise_seed: int | None) -> dict[str, torch.Tensor]:
    module = getattr(network, "module", network)  # unwrap DistributedDataParallel for its buffers
    images = clean = batch["images"].permute(0, 1, 4, 2, 3).float() / 255.0
    span = module.pose_high - module.pose_low
    poses = (batch["poses"] - module.pose_low) / span
    targets = (batch["targets"] - module.pose_low) / span
    if noise_seed is not None and config.image_noise > 0:
        noise = sample_noise(batch, noise_seed, tuple(images.shape[1:]), config.image_noise / 255.0)
        images = (images + noise.to(images.device)).clamp(0, 1)
    if noise_seed is not None and config.pose_noise > 0:
        poses = poses + sample_noise(batch, noise_seed + 1, tuple(poses.shape[1:]), config.pose_noise).to(poses.device)
    point_noise = moved = None
    if noise_seed is not None and config.point_noise > 0:
        shape = (1, 2 * config.points)  # one offset per episode: the LSTM cannot average it away over steps
        point_noise = sample_noise(batch, noise_seed + 2, shape, config.point_noise).to(poses.device)
    if noise_seed is not None and config.shift_m > 0:
        dy = _shift(batch, noise_seed + 3, config.shift_m, module.pose_low[0], module.pose_high[0])
        on_inputs, on_targets = _shift_profile(batch, config.horizon)
        poses[..., 0] += (dy / span[0])[:, None] * on_inputs
        targets[..., 0] += (dy / span[0])[:, None, None] * on_targets
        moved = torch.zeros(len(dy), 1, 2 * config.points, device=poses.device)
        follows = _cup_points(module.encoder, batch, config.points, config.shift_point_x_per_m)  # (K,)
        moved[..., 0::2] = (config.shift_point_x_per_m * dy)[:, None, None] * follows  # x of (x, y) pairs
        point_noise = moved if point_noise is None else point_noise + moved
    outputs = network(images, poses, point_noise)  # through the DDP wrapper when there is one: it syncs the gradients
    # the scene moved, so the next frame's points the LSTM must predict moved too (noise is not a move)
    return qdm_losses(module, outputs, targets, batch["mask"], clean, point_shift=moved)  # frames without noise


class QDMPolicy:
    """The qdm policy: one camera frame and pose in, the poses of the next T steps out.

    `input_ratio` (1: the paper's, the measured pose) is the share of the measured pose in the pose it is fed;
    the rest is its own last prediction of that pose (t+T of the step before), as eipl's `input_param` mixes
    them in online generation. At 70 Hz the arm trails its commands, so the measured pose is behind the one
    the model was trained to see next.
    """

    def __init__(self, network: QDMRNN, config: QDMConfig, normalization: dict[str, Any]) -> None:
        self.network, self.config = network.eval(), config
        self.names, self.horizon = list(POSE_NAMES), config.horizon
        self.image_hw = tuple(normalization["image_hw"])
        self.points: np.ndarray | None = None  # the last attention points at t+T (K, 2), for pictures
        self.input_ratio = 1.0
        self.reset()

    def reset(self) -> None:
        self.state = self.network.initial_state(1)
        self.predicted: torch.Tensor | None = None  # the last step's pose of t+T, normalized

    def step(self, obs: dict[str, Any]) -> np.ndarray:
        """obs: obs/images/<camera> (H, W, 3) uint8, obs/ee_pos (3,), obs/gripper (1,) -> (T, 3) (y, z, gripper)."""
        image = np.asarray(obs[f"obs/images/{self.config.camera}"])
        if image.shape[:2] != self.image_hw:
            raise TrainError(f"qdm policy: frames of {image.shape[:2]}, trained on {self.image_hw}")
        net = self.network
        pose = torch.from_numpy(pose_of(np.asarray(obs["obs/ee_pos"]), np.asarray(obs["obs/gripper"])))
        pose = (pose - net.pose_low) / (net.pose_high - net.pose_low)
        if self.predicted is not None and self.input_ratio < 1:
            pose = self.input_ratio * pose + (1 - self.input_ratio) * self.predicted
        frame = torch.from_numpy(np.ascontiguousarray(image)).permute(2, 0, 1)[None].float() / 255.0
        poses, points, self.state = net.step(frame, pose[None], self.state)
        self.points = points[0].numpy()
        self.predicted = poses[0, -1]
        return (poses[0] * (net.pose_high - net.pose_low) + net.pose_low).numpy()


def make_policy(network: nn.Module, config: QDMConfig, normalization: dict[str, Any]) -> QDMPolicy:
    return QDMPolicy(network, config, normalization)


SPEC = ModelSpec(
    name="qdm", task="stack", config=QDMConfig, required_streams=required_streams, load_samples=load_samples,
    fit_normalization=fit_normalization, build=build, collate=collate, losses=losses,
    make_policy=make_policy, epochs=10_000, batch_size=8, learning_rate=1e-3,
    quick={"epochs": 50},  # about 1 s an epoch at the paper size on 2 idle cores
)

__all__ = ["SPEC", "QDMPolicy"]
