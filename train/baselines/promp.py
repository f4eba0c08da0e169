"""Paper 002's baseline: an interaction ProMP over the human's and the robot's dimensions (movement-primitives).

Fit: every training episode, min-max normalized and resampled to `samples`
points of phase 0..1 (paper 002 resamples to T = 100), gives ProMP weights by
ridge regression (`ProMP.weights`); their mean and covariance are the joint
distribution over the 6 human and 7 robot dimensions. Prediction: condition
that distribution on observed human positions (Gaussian conditioning on all
observed points at once, eqs. (5), (6) of Paraschos et al. as
`ProMP.condition_position` does one point at a time; numpy's solve took
113 ms with torch loaded, so the algebra is torch's) and read the robot's
mean trajectory at the phases asked for. The fitted distribution is stored as
the buffers of a module, so it goes through the same run directory,
checkpoint checks and `load_policy` as the networks.

The basis is evaluated point by point (`ProMP._rbfs_1d_point`): the library's
sequence functions (`mean_trajectory`, `trajectory_from_weights`) rescale the
query times so that the last one is phase 1, which turned a look-ahead over
phases 0.05..0.12 into 0.42..1.0 and sent the closed-loop arm far past the
handover point.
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
SPEED_CANDIDATES = np.round(np.arange(0.4, 1.61, 0.1), 2)  # the human time scales the phase estimate tries
# (paper 002's test scales 0.4x-1.6x, Table III, in steps of 0.1)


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

    def basis(self, phases: np.ndarray) -> np.ndarray:
        """(N,) phases in [0, 1] -> (N, K) the library's normalized radial basis at exactly those phases."""
        promp = ProMP(1, self.config.weights_per_dim)
        return np.stack([promp._rbfs_1d_point(float(t)) for t in np.clip(phases, 0.0, 1.0)])

    def trajectory(self, weights: np.ndarray, phases: np.ndarray) -> np.ndarray:
        """(N, 13) normalized human + robot positions of weight vector `weights` at `phases`."""
        k = self.config.weights_per_dim
        return self.basis(phases) @ weights.reshape(HUMAN_DIMS + ROBOT_DIMS, k).T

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

    def _picks(self, frames: int) -> np.ndarray:
        """The `conditioning_points` evenly spaced frames of `frames` that conditioning observes."""
        return np.unique(np.linspace(0, frames - 1, self.config.conditioning_points).round().astype(int))

    def _observed(self, human: np.ndarray, picks: np.ndarray) -> torch.Tensor:
        """The normalized human positions of frames `picks` of human (T, 6) [m], dimension by dimension (6 P,),
        as the library orders the weights."""
        observed = self.range.apply(np.concatenate([human[picks], np.zeros((len(picks), ROBOT_DIMS))], axis=1))
        return torch.from_numpy(np.asarray(observed[:, :HUMAN_DIMS], np.float64).T.reshape(-1))

    def _observation_model(self, phases: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        """Observed points at `phases` (..., P) as (H, S): the map from the human weights to them (..., 6 P, 6 K)
        and their covariance under the prior with the observation noise (..., 6 P, 6 P); leading dimensions
        batch (estimate_speed's candidates). In torch (float64): it keeps to the threads it is given, where
        numpy's BLAS on this shared machine took from 0.05 to 60 ms for the same product."""
        basis = torch.from_numpy(self.basis(phases.reshape(-1)).reshape(*phases.shape, -1))  # (..., P, K)
        eye = torch.eye(HUMAN_DIMS, dtype=torch.float64)
        points, k = basis.shape[-2:]
        H = torch.einsum("ij,...pk->...ipjk", eye, basis).reshape(*basis.shape[:-2], HUMAN_DIMS * points,
                                                                  HUMAN_DIMS * k)  # kron(eye, basis)
        human_w = self._human_weights()
        S = H @ self.weight_cov[human_w, human_w] @ H.transpose(-1, -2)
        return H, S + self.config.observation_std**2 * torch.eye(S.shape[-1], dtype=torch.float64)

    def _human_weights(self) -> slice:
        return slice(0, HUMAN_DIMS * self.config.weights_per_dim)  # dimension by dimension, the human first

    def conditioned_weights(self, human: np.ndarray, phases: np.ndarray) -> np.ndarray:
        """The weight mean given human positions (T, 6) [m] observed at `phases` (T,) (the robot's dimensions
        are not observed)."""
        picks = self._picks(len(human))
        H, S = self._observation_model(phases[picks])
        human_w = self._human_weights()
        gain = self.weight_cov[:, human_w] @ H.T  # (13 K, 6 P)
        residual = self._observed(human, picks) - H @ self.weight_mean[human_w]
        correction = torch.cholesky_solve(residual[:, None], torch.linalg.cholesky(S))[:, 0]
        return (self.weight_mean + gain @ correction).numpy()

    def estimate_speed(self, human: np.ndarray) -> float:
        """The human's time scale (of SPEED_CANDIDATES) under which frames (T, 6) [m], one every 1/50 s from
        the start, are most likely under the prior: frame i is at phase i * speed / (mean_length - 1).
        All candidates in one batch of torch calls (a loop of 13 cost 13 ms a frame)."""
        span = max(self.mean_length - 1, 1.0)
        picks = self._picks(len(human))
        H, S = self._observation_model(picks[None, :] * SPEED_CANDIDATES[:, None] / span)  # (C, 6P, 6K), (C, 6P, 6P)
        factor = torch.linalg.cholesky(S)
        residual = (self._observed(human, picks) - H @ self.weight_mean[self._human_weights()])[..., None]
        mahalanobis = (residual * torch.cholesky_solve(residual, factor)).sum((1, 2))
        log_likelihood = -0.5 * mahalanobis - torch.log(torch.diagonal(factor, dim1=1, dim2=2)).sum(1)
        return float(SPEED_CANDIDATES[int(torch.argmax(log_likelihood))])

    def predict(self, human: np.ndarray, phase_end: float = 1.0, out_phase: np.ndarray | None = None) -> np.ndarray:
        """Robot joints [rad] at `out_phase` (default: the observed frames) given human (T, 6) [m] observed
        over phase 0..phase_end."""
        phases = np.linspace(0.0, phase_end, len(human))
        weights = self.conditioned_weights(human, phases)
        out_phase = phases if out_phase is None else np.asarray(out_phase, np.float64)
        return self.range.invert(self.trajectory(weights, out_phase))[:, HUMAN_DIMS:]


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
    """The ProMP policy: one human frame per step in (50 Hz, every frame), the robot's joints for the next
    `horizon` frames out (default 1: the answer is recomputed each frame from all the frames seen so far).

    The ProMP knows phase, not time. Frame i is at phase i * speed / (mean_length - 1), with the human's
    speed estimated each frame as the most likely of SPEED_CANDIDATES given the frames seen (the phase
    estimate of paper 002's baseline, Maeda et al.); past phase 1 the robot holds the end. So `step` must
    see every frame, as the demonstrations had them: with a horizon of H > 1 the closed loop shows it
    only every H-th frame and the phase runs H times too slowly.
    """

    def __init__(self, model: PrompModel, config: PrompConfig, horizon: int = 1) -> None:
        self.model, self.config, self.horizon = model, config, horizon
        self.names = [f"joint_{i}" for i in range(ROBOT_DIMS)]
        self.reset()

    def reset(self) -> None:
        self.seen: list[np.ndarray] = []
        self.speed = 1.0  # the last estimate of the human's time scale

    def step(self, obs: dict[str, Any]) -> np.ndarray:
        """obs: obs/human/palm (3,), obs/human/elbow (3,) [m] -> (horizon, 7) joints [rad] for the next frames."""
        self.seen.append(np.concatenate([np.asarray(obs[n], np.float64).reshape(-1) for n in INPUT_STREAMS]))
        human = np.stack(self.seen)
        self.speed = self.model.estimate_speed(human)
        per_frame = self.speed / max(self.model.mean_length - 1, 1.0)
        now = (len(human) - 1) * per_frame
        return self.model.predict(human, phase_end=now, out_phase=now + np.arange(1, self.horizon + 1) * per_frame)


def _not_gradient_trained(*_: Any, **__: Any) -> Any:
    raise TrainError("promp is fitted in closed form (train_promp), not by the gradient trainer")


SPEC = ModelSpec(
    name="promp", task="handover", config=PrompConfig, required_streams=lambda c: [*INPUT_STREAMS, *OUTPUT_STREAMS],
    load_samples=load_samples, fit_normalization=fit_normalization,
    build=lambda config, normalization: PrompModel(config, normalization), collate=_not_gradient_trained,
    losses=_not_gradient_trained, make_policy=lambda model, config, normalization: PrompPolicy(model, config),
    epochs=1,
)
