"""Side check of attempt 10: what the stack looks like at the end of closed-loop trials, success or not.

`dpl eval` judges a trial by the scene's criterion and says why it failed; this script reruns the same
trials (same seeds, 70 Hz commands, 35 fps camera) and draws the head camera's view of each trial's last
state at twice the head camera's render size (8x the stored size), with the verdict, so that a success
can be seen to be a pyramid.

    python docs/results/qdm/attempt-10/end_frames.py SNAP OUT.png [--positions B,D] [--seeds 0,2] [--weights ema]

SNAP: a qdm run directory (its checkpoint.pt is read, or with --weights ema its ema.pt: attempt 11).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import mujoco  # noqa: E402

from teleop.scenes import make_scene  # noqa: E402
from train.eval.runner import ControllerRecipe  # noqa: E402
from train.eval.trial import TrialSpec, run_trial  # noqa: E402

VIEW_HW = (320, 520)  # twice the head camera's render size


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("run", type=Path)
    parser.add_argument("out", type=Path)
    parser.add_argument("--positions", default="B,D")
    parser.add_argument("--seeds", default="0,2")
    parser.add_argument("--weights", default="last")
    args = parser.parse_args()
    positions, seeds = args.positions.split(","), [int(s) for s in args.seeds.split(",")]
    controller = ControllerRecipe(run=args.run, model="qdm", weights=args.weights).build()
    scene = make_scene("stack")
    renderer = mujoco.Renderer(scene.model, *VIEW_HW)
    figure, axes = plt.subplots(len(positions), len(seeds), figsize=(3.2 * len(seeds), 2.3 * len(positions)),
                                squeeze=False)
    for row, position in enumerate(positions):
        for column, seed in enumerate(seeds):
            spec = TrialSpec("stack", position, seed=seed, command_hz=70.0, camera_fps=35.0)
            result = run_trial(scene, controller, spec)
            renderer.update_scene(scene.data, camera="head")
            axis = axes[row][column]
            axis.imshow(renderer.render())
            axis.set_axis_off()
            verdict = "stacked" if result.success else result.failure.split(":")[0]
            axis.set_title(f"{position}, seed {seed}: {verdict}", fontsize=8)
            print(f"{position} seed {seed}: {'success' if result.success else result.failure}")
    figure.tight_layout()
    figure.savefig(args.out, dpi=110)


if __name__ == "__main__":
    main()
