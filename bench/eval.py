"""Evaluation throughput: trials per second with 1 and 2 workers, and the controller's share of a trial.

1. The same trials (handover by default, any baseline) run in this process
   (1 worker) and in 2 spawned worker processes; the figure is the steady
   rate, counted from when each worker's first trial came back (worker
   start-up, importing MuJoCo and torch and building the scene, is paid once
   per evaluation), and its ratio 2 workers / 1 (goal: at least 1.8x on two
   free cores).
2. The controller's share of a trial's wall time: the time inside
   `controller.act` (the policy's inference for a run) over the trial's wall
   time, for the baseline and, with --run, for a trained policy.

The load average is printed beside the figures: on a shared machine another
process's work lands in our wall time.

Usage: python -m bench.eval [--task handover] [--baseline expert] [--trials 24] [--run RUN]
(as a module: `python bench/eval.py` would put bench/ first on the path, where bench/augment.py hides the
augment package that the lstm and ssarnn models import.)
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


def timed(recipe: ControllerRecipe, specs: list[TrialSpec], workers: int) -> tuple[float, float, list]:
    """(wall seconds of the whole call, start-up included; steady trials/s after the first `workers`
    trials came back, i.e. without the workers' start-up; the results)."""
    start = time.perf_counter()
    done: list[float] = []
    results = run_trials(recipe, specs, workers, on_done=lambda _: done.append(time.perf_counter()))
    steady = (len(done) - workers) / (done[-1] - done[workers - 1]) if len(done) > workers else float("nan")
    return time.perf_counter() - start, steady, results


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="handover")
    parser.add_argument("--baseline", default="expert")
    parser.add_argument("--data", type=Path, default=None)
    parser.add_argument("--trials", type=int, default=24)
    parser.add_argument("--run", type=Path, default=None, help="a trained run: its policy's share of a trial")
    args = parser.parse_args()
    recipe = ControllerRecipe(baseline=args.baseline, data=args.data)
    specs = specs_for(args.task, args.trials, TASK_COMMAND_HZ[args.task])
    print(f"load average before: {os.getloadavg()[0]:.2f}; {args.trials} {args.task} trials of {args.baseline}")
    rows = []
    for workers in (1, 2):
        wall, steady, results = timed(recipe, specs, workers)
        rows.append((workers, wall, steady, sum(r.success for r in results)))
    print("| workers | wall of the call [s] | steady trials/s | ratio to 1 worker | successes |")
    print("|---|---|---|---|---|")
    for workers, wall, steady, successes in rows:
        print(f"| {workers} | {wall:.1f} | {steady:.2f} | {steady / rows[0][2]:.2f} | {successes}/{len(specs)} |")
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
