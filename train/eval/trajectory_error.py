"""Paper 002's offline measure: the trajectory error of eq. (3) on held-out handovers at seven time scales.

err(γ, γ~) = 1/T Σ_t ‖γ(t) − γ~(t)‖: the mean over time of the Euclidean
distance between the recorded and the generated robot trajectory, both
resampled to 100 points (paper 002), in joint space [rad] and in end-effector
space [cm] (forward kinematics of the handover arm). Each test episode is
played at the time scales 0.4x-1.6x of Table III (resampled as `dpl augment
--speeds` does), the model sees the human's palm and elbow and generates the
joints; the LSTM and the ProMP baseline answer the same episodes.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from augment.resample import interpolate_linear, resample_to, speed_positions
from train.eval.errors import EvalError

TIME_SCALES = (0.4, 0.6, 0.8, 1.0, 1.2, 1.4, 1.6)  # paper 002, Sec. II-D and Table III
RESAMPLED_POINTS = 100  # paper 002: trajectories resampled to 100 points before eq. (3)
HUMAN_STREAMS = ("obs/human/palm", "obs/human/elbow")

Predictor = Callable[[np.ndarray], np.ndarray]  # human (T, 6) [m] -> joints (T, 7) [rad]


@dataclass(frozen=True)
class ErrorRow:
    """Mean and standard deviation over the test episodes at one time scale."""

    method: str
    scale: float
    episodes: int
    joint_rad: tuple[float, float]
    ee_cm: tuple[float, float]


def resampled(values: np.ndarray, points: int = RESAMPLED_POINTS) -> np.ndarray:
    """(T, D) -> (points, D), linear in time over the whole trajectory."""
    return resample_to(values, points)


def point_distances(recorded: np.ndarray, generated: np.ndarray, points: int = RESAMPLED_POINTS) -> np.ndarray:
    """(points,) the distances inside eq. (3) between two (T, D) trajectories resampled to `points`.

    Rows where the generated trajectory is not finite (an LSTM's last n_x - n_y frames) are left out first.
    """
    keep = np.all(np.isfinite(generated), axis=1)
    if keep.sum() < 2:
        raise EvalError("a generated trajectory has fewer than two finite frames")
    if len(recorded) == len(generated):  # frame for frame: compare the frames that have a prediction
        recorded = recorded[keep]
    a, b = resampled(recorded, points), resampled(generated[keep], points)
    return np.linalg.norm(a - b, axis=1)


def trajectory_error(recorded: np.ndarray, generated: np.ndarray, points: int = RESAMPLED_POINTS) -> float:
    """Eq. (3) of paper 002 between two (T, D) trajectories (any lengths): the mean of `point_distances`."""
    return float(np.mean(point_distances(recorded, generated, points)))


def held_out_episodes(data: Path, split: str = "test") -> list[tuple[np.ndarray, np.ndarray]]:
    """(human (T, 6) [m], joints (T, 7) [rad]) of the dataset's `split` episodes recorded at speed 1."""
    from dpl_data.dataset import open_dataset

    dataset = open_dataset(data)
    episodes = []
    for entry in dataset.episodes:
        if entry.get("split", "train") != split or float(entry.get("speed", 1.0)) != 1.0:
            continue
        with dataset.open_episode(entry) as episode:
            human = np.concatenate([np.asarray(episode[n], np.float64) for n in HUMAN_STREAMS], axis=1)
            episodes.append((human, np.asarray(episode["obs/joints"], np.float64)))
    if not episodes:
        raise EvalError(f"{data}: no {split} episodes; give the dataset a test split (Dataset.assign_splits)")
    return episodes


def offline_errors(predictors: dict[str, Predictor], episodes: Sequence[tuple[np.ndarray, np.ndarray]],
                   forward_kinematics: Callable[[np.ndarray], np.ndarray],
                   scales: Sequence[float] = TIME_SCALES) -> list[ErrorRow]:
    """Every method's eq. (3) error at every time scale, mean ± std over the episodes."""
    rows = []
    for method, predict in predictors.items():
        for scale in scales:
            joint_errors, ee_errors = [], []
            for human, joints in episodes:
                positions = speed_positions(len(human), scale)
                human_s, joints_s = interpolate_linear(human, positions), interpolate_linear(joints, positions)
                generated = np.asarray(predict(human_s), np.float64)
                joint_errors.append(trajectory_error(joints_s, generated))
                keep = np.all(np.isfinite(generated), axis=1)
                ee_rec = np.array([forward_kinematics(q) for q in joints_s[keep]])
                ee_gen = np.array([forward_kinematics(q) for q in generated[keep]])
                ee_errors.append(100.0 * trajectory_error(ee_rec, ee_gen))
            rows.append(ErrorRow(method, scale, len(episodes), _mean_std(joint_errors), _mean_std(ee_errors)))
    return rows


def _mean_std(values: list[float]) -> tuple[float, float]:
    return float(np.mean(values)), float(np.std(values))


def run_predictor(run: Path) -> tuple[str, Predictor]:
    """The offline predictor of a trained lstm or promp run: human (T, 6) -> joints (T, 7)."""
    from train.models.lstm_spec import predict_trajectory
    from train.policy import load_policy
    from train.run_dir import read_run

    model = str(read_run(run)["model"])
    policy = load_policy(run)
    if model == "lstm":
        return model, lambda human: predict_trajectory(policy.network, human, policy.config)
    if model == "promp":
        return model, lambda human: policy.model.predict(human)
    raise EvalError(f"{run}: a {model!r} run; the trajectory error compares lstm and promp runs")


def to_markdown(rows: Sequence[ErrorRow]) -> str:
    """Table III's layout turned around: one row per time scale, joint [rad] and ee [cm] per method."""
    methods = list(dict.fromkeys(r.method for r in rows))
    by_key = {(r.method, r.scale): r for r in rows}
    scales = list(dict.fromkeys(r.scale for r in rows))
    heads = [f"{m} joints [rad]" for m in methods] + [f"{m} ee [cm]" for m in methods]
    lines = ["| time scale | " + " | ".join(heads) + " |", "|---" * (len(heads) + 1) + "|"]
    for scale in scales:
        joint = [f"{by_key[(m, scale)].joint_rad[0]:.3f} ± {by_key[(m, scale)].joint_rad[1]:.3f}" for m in methods]
        ee = [f"{by_key[(m, scale)].ee_cm[0]:.1f} ± {by_key[(m, scale)].ee_cm[1]:.1f}" for m in methods]
        lines.append(f"| {scale:g}x | " + " | ".join(joint + ee) + " |")
    return "\n".join(lines) + "\n"
