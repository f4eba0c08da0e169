"""The references every success rate stands beside: its floor and its ceiling, none of them trained.

- `none`: the robot holds its start pose (a scene that is solved by doing nothing has no floor).
- `replay-mean`: the mean of the training demonstrations' commands, played open loop.
- `replay-nearest`: the training demonstration recorded nearest the trial's position (by the
  position value), played open loop: what a policy that only memorised its data would do.
- `expert`: the scripted demonstrator reading the true state (the ceiling).

Replays send one recorded command per command step, so at 70 Hz a 10 Hz demonstration
plays seven times faster, exactly like a policy trained on it (paper 000).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from augment.resample import resample_to
from dpl_data.dataset import open_dataset
from teleop.scenes import Command, Scene
from train.eval.errors import EvalError
from train.eval.trial import TrialSpec

BASELINES = ("none", "replay-mean", "replay-nearest", "expert")
REPLAY_STREAMS = ("action/joints", "action/gripper")
GRIPPER_CLOSED_ABOVE = 0.5  # the mean of open (0) and closed (1) commands: closed where most demonstrations close


@dataclass(frozen=True)
class Demonstration:
    """One recorded command sequence: joints (T, J) [rad], gripper (T,) 0..1, at rate_hz [Hz]."""

    position: str
    position_value: float
    joints: np.ndarray
    gripper: np.ndarray
    rate_hz: float


def load_demonstrations(data: Path, split: str = "train") -> tuple[str, list[Demonstration]]:
    """The task and the command sequences of a dataset's `split` episodes (recorded at speed 1)."""
    dataset = open_dataset(data)
    demos = []
    for entry in dataset.episodes:
        if entry.get("split", "train") != split or float(entry.get("speed", 1.0)) != 1.0:
            continue
        with dataset.open_episode(entry) as episode:
            missing = [name for name in REPLAY_STREAMS if name not in episode]
            if missing:
                raise EvalError(f"{dataset.episode_path(entry)}: no {', '.join(missing)} to replay")
            demos.append(Demonstration(str(entry["position"]), float(entry["position_value"]),
                                       np.asarray(episode["action/joints"], np.float64),
                                       np.asarray(episode["action/gripper"], np.float64).reshape(-1),
                                       float(dataset.rate_hz)))
    if not demos:
        raise EvalError(f"{data}: no {split} episodes at speed 1 to replay")
    return dataset.task, demos


def mean_demonstration(demos: list[Demonstration]) -> Demonstration:
    """The frame-wise mean of demonstrations resampled to their median length (gripper: majority closed)."""
    length = int(np.median([len(d.joints) for d in demos]))
    joints = np.mean([resample_to(d.joints, length) for d in demos], axis=0)
    gripper = np.mean([resample_to(d.gripper, length) for d in demos], axis=0)
    gripper = (gripper > GRIPPER_CLOSED_ABOVE).astype(np.float64)
    return Demonstration("mean", float(np.mean([d.position_value for d in demos])), joints, gripper,
                         demos[0].rate_hz)


def nearest_demonstrations(demos: list[Demonstration], position_value: float) -> list[Demonstration]:
    """Every demonstration recorded at the smallest distance from `position_value` [m]."""
    distance = np.array([abs(d.position_value - position_value) for d in demos])
    return [d for d, gap in zip(demos, distance, strict=True) if gap <= distance.min() + 1e-9]


class HoldStill:
    """Sends nothing: the servos keep the pose the reset left."""

    name = "none"
    needs_images = False

    def time_scale(self, scene: Scene, command_hz: float) -> float:
        return 1.0

    def start(self, scene: Scene, spec: TrialSpec) -> None:
        return None

    def act(self, obs: dict[str, np.ndarray], t: float, new_frame: bool) -> Command | None:
        return None


class ScriptedExpert:
    """The scene's expert at its own timing, whatever the command rate (it is time-based)."""

    name = "expert"
    needs_images = False

    def time_scale(self, scene: Scene, command_hz: float) -> float:
        return 1.0

    def start(self, scene: Scene, spec: TrialSpec) -> None:
        self.expert = scene.expert()

    def act(self, obs: dict[str, np.ndarray], t: float, new_frame: bool) -> Command | None:
        return self.expert.act(obs, t)


class Replay:
    """Plays a demonstration open loop, one recorded command per command step (then holds its last).

    mode "mean" plays the mean demonstration; "nearest" the one recorded nearest the trial's
    position (several equally near: the trial's seed picks one, so trials differ as with a person).
    """

    needs_images = False

    def __init__(self, demos: list[Demonstration], mode: str) -> None:
        if mode not in ("mean", "nearest"):
            raise EvalError(f"replay mode must be mean or nearest, got {mode!r}")
        self.name = f"replay-{mode}"
        self.demos, self.mode = demos, mode
        self.mean = mean_demonstration(demos) if mode == "mean" else None
        self.playing: Demonstration = self.mean or demos[0]
        self.step = 0

    def time_scale(self, scene: Scene, command_hz: float) -> float:
        return command_hz / self.demos[0].rate_hz

    def start(self, scene: Scene, spec: TrialSpec) -> None:
        if self.mean is None:
            candidates = nearest_demonstrations(self.demos, scene.position_value)
            self.playing = candidates[spec.seed % len(candidates)]
        self.step = 0

    def act(self, obs: dict[str, np.ndarray], t: float, new_frame: bool) -> Command | None:
        k = min(self.step, len(self.playing.joints) - 1)
        self.step += 1
        return Command(joints=self.playing.joints[k], gripper=float(np.clip(self.playing.gripper[k], 0.0, 1.0)))


def make_baseline(name: str, data: Path | None) -> tuple[object, str | None]:
    """The baseline controller `name` and the task its data was recorded for (None for none/expert)."""
    if name not in BASELINES:
        raise EvalError(f"unknown baseline {name!r}; baselines: {', '.join(BASELINES)}")
    if name == "none":
        return HoldStill(), None
    if name == "expert":
        return ScriptedExpert(), None
    if data is None:
        raise EvalError(f"--baseline {name} replays demonstrations: give --data DIR")
    task, demos = load_demonstrations(data)
    return Replay(demos, name.removeprefix("replay-")), task
