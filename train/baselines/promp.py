"""Paper 002's baseline: an interaction ProMP over the human's and the robot's dimensions (movement-primitives).

Fit: every training episode, min-max normalized and resampled to `samples`
points of phase 0..1 (paper 002 resamples to T = 100), gives ProMP weights by
ridge regression (`ProMP.weights`); their mean and covariance are the joint
distribution over the 6 human and 7 robot dimensions. Prediction: condition
that distribution on observed human positions (`ProMP.condition_position`, once
per observed point, with the robot dimensions left free by a huge variance)
and read the robot's mean trajectory. The fitted distribution is stored as the
buffers of a module, so it goes through the same run directory, checkpoint
checks and `load_policy` as the networks.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from movement_primitives.promp import ProMP
from torch import nn

from augment.resample import resample_to
from dpl_data.dataset import Dataset, open_dataset
from dpl_data.normalization import MinMax, ranges_from_json, ranges_to_json
from train.errors import RunError, TrainError
from train.models.lstm import INPUT_STREAMS, OUTPUT_STREAMS
from train.models.spec import ModelSpec, Sample
from train.run_dir import BEST, CHECKPOINT, METRICS, RUN_FORMAT, save_checkpoint, write_run_files

HUMAN_DIMS, ROBOT_DIMS = 6, 7
FREE_VARIANCE = 1e6  # conditioning variance of the robot dimensions: not observed


@dataclass
class PrompConfig:
    weights_per_dim: int = 10  # radial basis functions per dimension
    samples: int = 100  # phase points per demonstration (paper 002: trajectories resampled to T = 100)
    observation_std: float = 0.02  # of an observed human position, normalized [0, 1] units
    conditioning_points: int = 20  # observed human points conditioned on, evenly spaced
    regularization: float = 1e-6  # ridge term of the weight fit and added to the weight covariance

    def __post_init__(self) -> None:
        if self.weights_per_dim < 2 or self.samples < 2 or self.conditioning_points < 1 or \
                not self.observation_std > 0 or not self.regularization > 0:
            raise TrainError(f"promp: invalid config {asdict(self)}")


def load_samples(dataset: Dataset, config: PrompConfig, split: str) -> list[Sample]:
    samples = []
    for index, entry in enumerate(dataset.episodes):
        if entry.get("split", "train") == split and int(entry.get("length", 0)) >= 2:
            with dataset.open_episode(entry) as episode:
                human = np.concatenate([episode[n] for n in INPUT_STREAMS], axis=1)
                robot = np.concatenate([episode[n] for n in OUTPUT_STREAMS], axis=1)
            samples.append({"index": index, "human": human, "robot": robot})
    return samples


def fit_normalization(samples: list[Sample], config: PrompConfig) -> dict[str, Any]:
    both = np.concatenate([np.concatenate([s["human"], s["robot"]], axis=1) for s in samples])
    mean_length = float(np.mean([len(s["human"]) for s in samples]))
    return {"ranges": ranges_to_json({"joint": MinMax(both.min(0), both.max(0))}), "mean_length": mean_length,
            "inputs": list(INPUT_STREAMS), "targets": list(OUTPUT_STREAMS)}


class PrompModel(nn.Module):
    """The fitted weight distribution (mean, covariance) and the normalization, as buffers."""

    def __init__(self, config: PrompConfig, normalization: dict[str, Any]) -> None:
        super().__init__()
        self.config = config
        size = (HUMAN_DIMS + ROBOT_DIMS) * config.weights_per_dim
        self.register_buffer("weight_mean", torch.zeros(size, dtype=torch.float64))
        self.register_buffer("weight_cov", torch.zeros(size, size, dtype=torch.float64))
        self.range = ranges_from_json(normalization["ranges"])["joint"]
        self.mean_length = float(normalization["mean_length"])

    def promp(self) -> ProMP:
        return ProMP(HUMAN_DIMS + ROBOT_DIMS, self.config.weights_per_dim).from_weight_distribution(
            self.weight_mean.numpy(), self.weight_cov.numpy())

    def fit(self, samples: list[Sample]) -> None:
        promp = ProMP(HUMAN_DIMS + ROBOT_DIMS, self.config.weights_per_dim)
        grid = np.linspace(0, 1, self.config.samples)
        weights = []
        for s in samples:
            joint = np.asarray(self.range.apply(np.concatenate([s["human"], s["robot"]], axis=1)), np.float64)
            weights.append(promp.weights(grid, resample_to(joint, self.config.samples), self.config.regularization))
        weights = np.stack(weights)
        cov = np.cov(weights, rowvar=False) if len(weights) > 1 else np.zeros((weights.shape[1],) * 2)
        self.weight_mean.copy_(torch.from_numpy(weights.mean(0)))
        self.weight_cov.copy_(torch.from_numpy(cov + self.config.regularization * np.eye(len(cov))))

    def predict(self, human: np.ndarray, phase_end: float = 1.0, out_phase: np.ndarray | None = None) -> np.ndarray:
        """Robot joints [rad] at `out_phase` (default: the observed frames) given human (T, 6) [m] observed
        over phase 0..phase_end."""
        observed = self.range.apply(np.concatenate([human, np.zeros((len(human), ROBOT_DIMS))], axis=1))
        phases = np.linspace(0.0, phase_end, len(human))
        picks = np.unique(np.linspace(0, len(human) - 1, self.config.conditioning_points).round().astype(int))
        variance = np.r_[np.full(HUMAN_DIMS, self.config.observation_std**2), np.full(ROBOT_DIMS, FREE_VARIANCE)]
        promp = self.promp()
        for k in picks:
            promp = promp.condition_position(observed[k], np.diag(variance), t=phases[k], t_max=1.0)
        out_phase = phases if out_phase is None else out_phase
        joint = promp.mean_trajectory(np.clip(out_phase, 0.0, 1.0))
        return self.range.invert(joint)[:, HUMAN_DIMS:]


def train_promp(data: Path, out: Path, config: PrompConfig) -> Path:
    """Fit on the training split of `data`; write the run directory `out` (config, normalization, weights, metrics)."""
    if out.exists() and any(out.iterdir()):
        raise RunError(f"{out}: exists and is not empty; choose another --out")
    dataset = open_dataset(data)
    have = set(dataset.manifest.get("streams", {}))
    missing = [s for s in (*INPUT_STREAMS, *OUTPUT_STREAMS) if s not in have]
    if missing:
        raise TrainError(f"{dataset.root}: lacks the streams promp needs: {', '.join(missing)}")
    samples = load_samples(dataset, config, "train")
    if not samples:
        raise TrainError(f"{dataset.root}: no training episodes for promp")
    normalization = fit_normalization(samples, config)
    model = PrompModel(config, normalization)
    model.fit(samples)
    errors = []
    for s in load_samples(dataset, config, "valid") or samples:
        errors.append(np.sqrt(((model.predict(s["human"]) - s["robot"]) ** 2).sum(-1)).mean())
    write_run_files(out, "promp", asdict(config), {"data": str(data)}, normalization)
    content = {"format": RUN_FORMAT, "model": "promp", "epoch": 1, "network": model.state_dict(),
               "config": asdict(config)}
    save_checkpoint(out / BEST, content)
    save_checkpoint(out / CHECKPOINT, content)
    (out / METRICS).write_text(f"epoch,trajectory_error_rad\n1,{float(np.mean(errors))}\n")
    return out


class PrompPolicy:
    """The ProMP policy: the human's positions so far in, the robot's joints for the next `horizon` steps out.

    The phase is the frame count over the training episodes' mean length (the
    ProMP knows no time); the answer is recomputed from all frames seen so far.
    """

    def __init__(self, model: PrompModel, config: PrompConfig, horizon: int = 10) -> None:
        self.model, self.config, self.horizon = model, config, horizon
        self.names = [f"joint_{i}" for i in range(ROBOT_DIMS)]
        self.reset()

    def reset(self) -> None:
        self.seen: list[np.ndarray] = []

    def step(self, obs: dict[str, Any]) -> np.ndarray:
        self.seen.append(np.concatenate([np.asarray(obs[n], np.float64).reshape(-1) for n in INPUT_STREAMS]))
        span = max(self.model.mean_length - 1, 1.0)
        now = (len(self.seen) - 1) / span
        ahead = now + np.arange(1, self.horizon + 1) / span
        return self.model.predict(np.stack(self.seen), phase_end=min(now, 1.0), out_phase=ahead)


def _not_gradient_trained(*_: Any, **__: Any) -> Any:
    raise TrainError("promp is fitted in closed form (train_promp), not by the gradient trainer")


SPEC = ModelSpec(
    name="promp", task="handover", config=PrompConfig, required_streams=lambda c: [*INPUT_STREAMS, *OUTPUT_STREAMS],
    load_samples=load_samples, fit_normalization=fit_normalization,
    build=lambda config, normalization: PrompModel(config, normalization), collate=_not_gradient_trained,
    losses=_not_gradient_trained, make_policy=lambda model, config, normalization: PrompPolicy(model, config),
    epochs=1,
)
