"""`evaluate(options)`: every trial of an evaluation, the tables written, the pictures drawn.

One evaluation is one controller (a baseline or a trained run) over positions x
conditions x trials. Trial i of a (position, condition) cell has seed
`seed + i`, so the same cell of two controllers meets the same scenes: their
rows compare trial for trial. Nothing is written unless every option checks out,
and the files appear whole (written to a temporary name, then renamed).
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

from train.eval.conditions import condition_for
from train.eval.errors import EvalError
from train.eval.runner import ControllerRecipe, run_trials
from train.eval.table import to_csv, to_markdown
from train.eval.trial import TrialResult, TrialSpec

TASK_POSITIONS = {"towel": "A,B,C,D,E", "stack": "A,B,C,D,E", "handover": "1,2,3"}
TASK_COMMAND_HZ = {"towel": 10.0, "stack": 70.0, "handover": 50.0}  # papers 001, 000, 002
TASK_CAMERA_FPS = {"towel": 10.0, "stack": 35.0, "handover": 50.0}
MOVE_CONDITIONS = ("move-A-E", "move-E-A")


@dataclass(frozen=True)
class EvalOptions:
    """What to evaluate and where to write it; None rates take the model's (or task's) paper default."""

    task: str
    recipe: ControllerRecipe
    out: Path
    positions: tuple[str, ...]
    conditions: tuple[str, ...]
    trials: int = 10
    command_hz: float | None = None
    camera_fps: float | None = None
    workers: int = 1
    seed: int = 0
    speed: float | None = None
    pictures: bool = True
    hold_after_demo: bool = False


def trial_specs(options: EvalOptions) -> list[TrialSpec]:
    """The trials, cell by cell; a moving condition runs once per trial from its fixed start."""
    from teleop.scenes import scene_class

    if options.trials < 1:
        raise EvalError(f"--trials must be >= 1, got {options.trials}")
    known = scene_class(options.task).positions
    for position in options.positions:
        if position not in known:
            raise EvalError(f"unknown position {position!r} for {options.task}; positions: {', '.join(known)}")
    hz = options.command_hz or TASK_COMMAND_HZ[options.task]
    fps = options.camera_fps or min(TASK_CAMERA_FPS[options.task], hz)
    specs = []
    for name in options.conditions:
        condition = condition_for(options.task, name)
        positions = (condition.start,) if condition.start else options.positions
        for position in positions:
            specs += [TrialSpec(options.task, position, name, options.seed + i, hz, fps, options.speed,
                                options.hold_after_demo) for i in range(options.trials)]
    return specs


def held_name(name: str) -> str:
    """The name of a controller run with `hold_after_demo`: its own column, not the same controller."""
    return f"{name}+hold"


def evaluate(options: EvalOptions, on_done: Callable[[TrialResult], None] | None = None) -> list[TrialResult]:
    """Run the trials and write results.csv, results.md, trials.json and the pictures into `options.out`."""
    specs = trial_specs(options)
    if options.out.exists() and not options.out.is_dir():
        raise EvalError(f"{options.out}: exists and is not a directory")
    recipe = options.recipe
    if options.hold_after_demo:
        recipe = replace(recipe, label=held_name(recipe.name))
    results = run_trials(recipe, specs, options.workers, on_done)
    options.out.mkdir(parents=True, exist_ok=True)
    _write(options.out / "results.csv", to_csv(results))
    _write(options.out / "results.md", to_markdown(results))
    _write(options.out / "trials.json", json.dumps([_trial_record(r) for r in results], indent=1))
    if options.pictures:
        from train.eval.pictures import attention_frames, hidden_state_pca, trajectories

        trajectories(results, options.out / "trajectories.png")
        attention_frames(results, options.out / "attention.png")
        if any(r.hidden is not None for r in results):
            hidden_state_pca(results, options.out / "hidden_pca.png")
    return results


def _trial_record(r: TrialResult) -> dict:
    s = r.spec
    return {"position": s.position, "condition": s.condition, "seed": s.seed, "command_hz": s.command_hz,
            "camera_fps": s.camera_fps, "speed": s.speed, "controller": r.controller, "success": r.success,
            "failure": r.failure,
            "task_time_s": r.task_time_s, "first_success_s": r.first_success_s, "duration_s": r.duration_s,
            "handover_distance_m": r.handover_distance_m, "arrival_lead_s": r.arrival_lead_s,
            "wall_s": round(r.wall_s, 3), "policy_s": round(r.policy_s, 3)}


def _write(path: Path, text: str) -> None:
    partial = path.with_name(f".{path.name}.partial")
    partial.write_text(text, encoding="utf-8")
    os.replace(partial, path)
