"""How far the measured pose the policy is fed trails the pose it predicted for that moment, in closed loop.

    python pose_lag.py SNAP --position D --command-hz 70 [--weights ema] [--trials 1]

At each inference after the first, |measured y - predicted y| [cm], where predicted is the pose of t+T from the
inference before (the one the model was trained to be fed next); printed as the median and the 90th percentile
over the trial, and over the inferences while the hand travels (predicted y moving > 1 cm per inference).
"""

from pathlib import Path
from typing import Annotated

import numpy as np
import typer

from teleop.scenes import make_scene
from train.eval.policy_controller import DEFAULT_CAMERA_FPS, PolicyController
from train.eval.trial import TrialSpec, run_trial

TRAVEL_CM = 1.0


def main(snap: Annotated[Path, typer.Argument()], position: str = "D", command_hz: float = 70.0,
         weights: str = "ema", trials: int = 1) -> None:
    controller = PolicyController.from_run(snap, "qdm", weights=weights)
    policy, step = controller.policy, controller.policy.step
    pairs: list[tuple[float, float]] = []  # (measured y, predicted y) at each inference

    def recording(obs):
        rows = step(obs)
        if recording.last is not None:
            pairs.append((float(obs["obs/ee_pos"][1]), recording.last))
        recording.last = float(rows[-1][0])
        return rows

    policy.step = recording
    scene = make_scene("stack")
    fps = min(DEFAULT_CAMERA_FPS["qdm"], command_hz)
    for seed in range(trials):
        recording.last = None
        result = run_trial(scene, controller, TrialSpec("stack", position, "neutral", seed, command_hz, fps))
        print(f"trial {seed}: {'success' if result.success else 'failure'}")
    scene.close()
    measured, predicted = np.array(pairs).T
    lag = np.abs(measured - predicted) * 100
    travel = np.r_[False, np.abs(np.diff(predicted)) * 100 > TRAVEL_CM]
    print(f"{position} at {command_hz:g} Hz, {len(lag)} inferences: |measured - predicted| y median "
          f"{np.median(lag):.2f} cm, 90th percentile {np.percentile(lag, 90):.2f}; while travelling "
          f"({travel.sum()}): median {np.median(lag[travel]):.2f}, "
          f"90th percentile {np.percentile(lag[travel], 90):.2f}")


if __name__ == "__main__":
    typer.run(main)
