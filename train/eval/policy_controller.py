"""A trained run as a trial controller: inference every H commands, or ACT-style temporal ensembling.

Multi-timestep prediction (paper 000): the policy sees the latest camera frame,
returns the commands of the next H steps, and they go out one per command
period before it is asked again (at 70 Hz with H = 3, inference at 23 Hz).

`--ensemble` (ACT, Zhao et al. 2023): the policy is asked at every command
step, and the command sent at step t is the weighted mean of every prediction
made for t, weights exp(-m i) with i = 0 the oldest (m = 0.01 as in ACT).
"""

from __future__ import annotations

from collections import deque
from pathlib import Path

import numpy as np

from teleop.scenes import Command, Scene
from train.eval.errors import EvalError
from train.eval.trial import TrialSpec
from train.models.spec import Policy
from train.policy import load_policy, lower_hidden_state
from train.policy_rollout import to_command

ENSEMBLE_M = 0.01  # ACT's temporal-ensembling weight decay
GRIPPER_CLOSED_ABOVE = {"stack": 0.2, "towel": 0.5, "handover": 0.5}  # stack: holding a cup reads ~0.45
DEMO_RATE_HZ = {"stack": 10.0, "towel": 10.0, "handover": 50.0}  # the rate each task's demonstrations have
DEFAULT_COMMAND_HZ = {"qdm": 70.0, "ssarnn": 10.0, "lstm": 50.0, "promp": 50.0}  # papers 000, 001, 002
DEFAULT_CAMERA_FPS = {"qdm": 35.0, "ssarnn": 10.0, "lstm": 50.0, "promp": 50.0}
IMAGE_MODELS = ("qdm", "ssarnn")  # the models that read camera frames (a render each)
SNAPSHOT_EVERY = 12  # inferences between the frames kept with their attention points (for the picture)
SNAPSHOTS = 6  # frames kept per trial
MODEL_TASK = {"qdm": "stack", "ssarnn": "towel", "lstm": "handover", "promp": "handover"}


def controller_name(model: str, ensemble: bool, input_ratio: float = 1.0) -> str:
    """A trained run's name in the tables."""
    return f"{model}{'+ensemble' if ensemble else ''}{f'+input-ratio-{input_ratio:g}' if input_ratio != 1 else ''}"


class PolicyController:
    """Drives a trial with a policy (`from_run`: `load_policy(run)`); keeps the lower LSTMs' hidden state
    after every inference (`hidden_states`, for the PCA picture)."""

    def __init__(self, policy: Policy, model: str, ensemble: bool = False, input_ratio: float = 1.0) -> None:
        self.policy, self.model, self.ensemble = policy, model, ensemble
        if input_ratio != 1.0:
            if not hasattr(policy, "input_ratio"):
                raise EvalError(f"--input-ratio: a {model} policy is fed its measured state only (qdm takes it)")
            policy.input_ratio = input_ratio
        self.task = MODEL_TASK[model]
        self.name = controller_name(model, ensemble, input_ratio)
        self.needs_images = model in IMAGE_MODELS
        self.threshold = GRIPPER_CLOSED_ABOVE[self.task]
        self.hidden_states: list[np.ndarray] = []
        self.snapshots: list[tuple[int, np.ndarray, np.ndarray]] = []  # (inference, frame, points (K, 2) in [0, 1])
        self.inferences = 0

    @classmethod
    def from_run(cls, run: Path, model: str, ensemble: bool = False, weights: str = "best",
                 input_ratio: float = 1.0) -> PolicyController:
        return cls(load_policy(run, weights), model, ensemble, input_ratio)

    def time_scale(self, scene: Scene, command_hz: float) -> float:
        return command_hz / DEMO_RATE_HZ[self.task]

    def start(self, scene: Scene, spec: TrialSpec) -> None:
        self.policy.reset()
        self.plan: deque[np.ndarray] = deque()
        self.predictions: dict[int, list[np.ndarray]] = {}
        self.step = 0
        self.hidden_states = []
        self.snapshots = []
        self.inferences = 0

    def act(self, obs: dict[str, np.ndarray], t: float, new_frame: bool) -> Command | None:
        if self.ensemble:
            row = self._ensembled(obs)
        else:
            if not self.plan:
                self.plan.extend(self._infer(obs))
            row = self.plan.popleft()
        self.step += 1
        return to_command(self.policy.names, row, self.threshold)

    def _infer(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        self.inferences += 1
        rows = np.asarray(self.policy.step(obs), dtype=np.float64).reshape(-1, len(self.policy.names))
        hidden = lower_hidden_state(self.policy)
        if hidden is not None:
            self.hidden_states.append(hidden)
        if (self.inferences - 1) % SNAPSHOT_EVERY == 0 and len(self.snapshots) < SNAPSHOTS:
            self._snapshot(obs)
        return rows

    def _snapshot(self, obs: dict[str, np.ndarray]) -> None:
        """Keep the frame the policy saw and the attention points it put on it (qdm: (K, 2); ssarnn: the
        encoder's points of the first camera)."""
        points = getattr(self.policy, "points", None)
        if isinstance(points, dict):
            points = points.get("encoder")
            points = None if points is None else points[0]
        cameras = sorted(key for key in obs if key.startswith("obs/images/"))
        if points is not None and cameras:
            frame, points = np.array(obs[cameras[0]]), np.asarray(points, np.float32).reshape(-1, 2)
            self.snapshots.append((self.inferences, frame, points))

    def _ensembled(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        for offset, row in enumerate(self._infer(obs)):
            self.predictions.setdefault(self.step + offset, []).append(row)
        rows = np.asarray(self.predictions.pop(self.step))
        weights = np.exp(-ENSEMBLE_M * np.arange(len(rows)))
        return (weights[:, None] * rows).sum(axis=0) / weights.sum()
