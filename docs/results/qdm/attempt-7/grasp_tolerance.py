"""How far off along Y may a stacking motion be and still stack? A position's own recorded poses, moved
along Y by dy over the whole episode, played open loop as qdm would play them (attempt 4's PoseReplay,
one recorded step per command), at 70 Hz. Tells what an interpolating model must reach at B and D.

    python docs/results/qdm/attempt-7/grasp_tolerance.py DATA [--position C] [--trials 2]
        [--offsets-cm 0,1,2,3,4]

DATA: a stack dataset with an episode at --position; prints one line per offset, plus and minus.
"""

from __future__ import annotations

import argparse
import importlib.util
from pathlib import Path

from teleop.scenes import make_scene
from train.eval.trial import TrialSpec, run_trial

_spec = importlib.util.spec_from_file_location("blend_replay", Path(__file__).parents[1] / "attempt-4" /
                                               "blend_replay.py")
blend_replay = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(blend_replay)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("data", type=Path)
    parser.add_argument("--position", default="C")
    parser.add_argument("--trials", type=int, default=2)
    parser.add_argument("--command-hz", type=float, default=70.0)
    parser.add_argument("--offsets-cm", default="0,1,2,3,4")
    args = parser.parse_args()
    poses = blend_replay.recorded_poses(args.data)[args.position]
    scene = make_scene("stack")
    offsets = sorted({s * float(o) for o in args.offsets_cm.split(",") for s in (1, -1)})
    for cm in offsets:
        played = blend_replay.shifted(poses, cm / 100)
        results = [run_trial(scene, blend_replay.PoseReplay(f"{cm:+.1f} cm", played),
                             TrialSpec("stack", args.position, seed=seed, command_hz=args.command_hz,
                                       camera_fps=args.command_hz))
                   for seed in range(args.trials)]
        wins = sum(r.success for r in results)
        print(f"{args.position}'s own poses moved {cm:+.1f} cm in y: {wins}/{len(results)} stacked")


if __name__ == "__main__":
    main()
