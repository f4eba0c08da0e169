"""Side check of attempt 4: what a qdm that blends two trained motions perfectly would do at B and D.

qdm predicts the recorded hand pose (y, z, measured closure) of the next steps, and the controller
commands it as the hand target (train/policy_rollout.py). This plays, open loop and one recorded
step per command as qdm does, the frame-wise mean of two demonstrations' recorded poses, the
closure closed above the same threshold; and a trained position's motion moved along Y by 10 cm. As a
check of the method it also plays a position's own recorded poses there. Run as

    python docs/results/qdm/attempt-4/blend_replay.py TRAINED UNTRAINED [--trials 3] [--command-hz 70]

with TRAINED the A, C, E dataset and UNTRAINED the B, D one; prints one line per case.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from dpl_data.dataset import open_dataset
from teleop.scenes import Command, make_scene
from train.eval.trial import TrialSpec, run_trial
from train.models.qdm_spec import pose_of
from train.policy_rollout import STACK_GRIP_CLOSED_ABOVE, to_command


def recorded_poses(data: Path) -> dict[str, np.ndarray]:
    """(T, 3) recorded (y, z, closure) per position of a dataset."""
    dataset, poses = open_dataset(data), {}
    for entry in dataset.episodes:
        with dataset.open_episode(entry) as episode:
            poses[str(entry["position"])] = pose_of(episode["obs/ee_pos"][()], episode["obs/gripper"][()])
    return poses


def shifted(poses: np.ndarray, dy: float) -> np.ndarray:
    """A motion moved along Y by dy [m], as the whole scene would be moved."""
    moved = poses.copy()
    moved[:, 0] += dy
    return moved


class PoseReplay:
    """Commands recorded pose k+1 at command step k (then holds the last), as a qdm policy would."""

    needs_images = False

    def __init__(self, name: str, poses: np.ndarray, rate_hz: float = 10.0) -> None:
        self.name, self.poses, self.rate_hz = name, poses, rate_hz
        self.step = 0

    def time_scale(self, scene, command_hz: float) -> float:
        return command_hz / self.rate_hz

    def start(self, scene, spec: TrialSpec) -> None:
        self.step = 0

    def act(self, obs: dict[str, np.ndarray], t: float, new_frame: bool) -> Command | None:
        k = min(self.step + 1, len(self.poses) - 1)
        self.step += 1
        return to_command(["y", "z", "gripper"], self.poses[k], STACK_GRIP_CLOSED_ABOVE)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("trained", type=Path)
    parser.add_argument("untrained", type=Path)
    parser.add_argument("--trials", type=int, default=3)
    parser.add_argument("--command-hz", type=float, default=70.0)
    args = parser.parse_args()
    poses = {**recorded_poses(args.trained), **recorded_poses(args.untrained)}
    length = min(len(p) for p in poses.values())
    cases = [("own", "B", poses["B"]), ("own", "D", poses["D"]),
             ("mean of A and C", "B", (poses["A"][:length] + poses["C"][:length]) / 2),
             ("mean of C and E", "D", (poses["C"][:length] + poses["E"][:length]) / 2),
             ("A's shifted +0.1 m in y", "B", shifted(poses["A"], 0.1)),
             ("C's shifted -0.1 m in y", "B", shifted(poses["C"], -0.1)),
             ("C's shifted +0.1 m in y", "D", shifted(poses["C"], 0.1)),
             ("E's shifted -0.1 m in y", "D", shifted(poses["E"], -0.1))]
    scene = make_scene("stack")
    for label, position, played in cases:
        results = [run_trial(scene, PoseReplay(label, played),
                             TrialSpec("stack", position, seed=seed, command_hz=args.command_hz,
                                       camera_fps=args.command_hz))
                   for seed in range(args.trials)]
        wins = sum(r.success for r in results)
        held = sum(r.first_success_s is not None for r in results)
        print(f"{label} at {position}: {wins}/{len(results)} at the end, {held}/{len(results)} at some check")


if __name__ == "__main__":
    main()
