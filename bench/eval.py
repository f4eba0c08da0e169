"""Evaluation throughput: trials per second with 1 and 2 spawned workers, and the controller's share of a trial.

1. The same trials (handover by default, replaying the expert's commands or any
   baseline) run in this process, then in 1 and 2 spawned worker processes;
   the ratio of 2 workers against 1 is the figure (goal: at least 1.8x on two
   free cores). Worker start-up (importing MuJoCo and torch, building the
   scene) is timed apart, since a long evaluation pays it once.
2. The controller's share of a trial's wall time: the time inside
   `controller.act` (the policy's inference for a run) over the trial's wall
   time, for the baseline and, with --run, for a trained policy.

The load average is printed beside the figures: on a shared machine another
process's work lands in our wall time.

Usage: python bench/eval.py [--task handover] [--baseline expert] [--trials 12] [--run RUN]
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

from train.eval.evaluate import TASK_COMMAND_HZ, TASK_POSITIONS  # noqa: E402
from train.eval.runner import ControllerRecipe, run_trials  # noqa: E402
from train.eval.trial import TrialSpec  # noqa: E402

SPEEDUP_GOAL = 1.8


def specs_for(task: str, trials: int, command_hz: float) -> list[TrialSpec]:
    positions = TASK_POSITIONS[task].split(",")
    return [TrialSpec(task, positions[i % len(positions)], seed=i, command_hz=command_hz,
                      camera_fps=min(command_hz, 35.0)) for i in range(trials)]


def timed(recipe: ControllerRecipe, specs: list[TrialSpec], workers: int) -> tuple[float, list]:
    """Wall seconds of running every spec, worker start-up included, and the results."""
    start = time.perf_counter()
    results = run_trials(recipe, specs, workers)
    return time.perf_counter() - start, results


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="handover")
    parser.add_argument("--baseline", default="expert")
    parser.add_argument("--data", type=Path, default=None)
    parser.add_argument("--trials", type=int, default=12)
    parser.add_argument("--run", type=Path, default=None, help="a trained run: its policy's share of a trial")
    args = parser.parse_args()
    recipe = ControllerRecipe(baseline=args.baseline, data=args.data)
    specs = specs_for(args.task, args.trials, TASK_COMMAND_HZ[args.task])
    print(f"load average before: {os.getloadavg()[0]:.2f}; {args.trials} {args.task} trials of {args.baseline}")
    startup = {}  # start-up plus one trial per worker: what every evaluation pays before its trials
    for workers in (1, 2):
        startup[workers], _ = timed(recipe, specs[:workers], workers)
    rows = []
    for workers in (1, 2):
        wall, results = timed(recipe, specs, workers)
        rows.append((workers, wall, len(specs) / wall, sum(r.success for r in results)))
    print("| workers | wall [s] | trials/s | ratio to 1 worker | successes | start-up + one trial per worker [s] |")
    print("|---|---|---|---|---|---|")
    for workers, wall, rate, successes in rows:
        print(f"| {workers} | {wall:.1f} | {rate:.2f} | {rate / rows[0][2]:.2f} | {successes}/{len(specs)} "
              f"| {startup[workers]:.1f} |")
    print(f"goal: 2 workers at least {SPEEDUP_GOAL}x one; load average after: {os.getloadavg()[0]:.2f}")
    shares = [("baseline " + args.baseline, recipe, specs)]
    if args.run is not None:
        from train.eval.policy_controller import DEFAULT_CAMERA_FPS, DEFAULT_COMMAND_HZ, MODEL_TASK
        from train.run_dir import read_run

        model = str(read_run(args.run)["model"])
        hz, fps = DEFAULT_COMMAND_HZ[model], DEFAULT_CAMERA_FPS[model]
        positions = TASK_POSITIONS[MODEL_TASK[model]].split(",")
        run_specs = [TrialSpec(MODEL_TASK[model], positions[i % len(positions)], seed=i, command_hz=hz,
                               camera_fps=min(fps, hz)) for i in range(max(3, args.trials // 4))]
        shares.append((f"policy {model} ({args.run.name})", ControllerRecipe(run=args.run, model=model), run_specs))
    print("\n| controller | trials | mean trial wall [s] | inside act() [s] | share of the trial |")
    print("|---|---|---|---|---|")
    for label, controller, trial_specs in shares:
        results = run_trials(controller, trial_specs, 1)
        wall = sum(r.wall_s for r in results) / len(results)
        inside = sum(r.policy_s for r in results) / len(results)
        print(f"| {label} | {len(results)} | {wall:.3f} | {inside:.3f} | {inside / wall:.0%} |")


if __name__ == "__main__":
    main()
