"""What every `dpl reproduce PAPER` shares: the output folder, scripted data, runs, evaluation.

A reproduction is record -> (augment) -> train -> evaluate -> REPORT.md into
one folder OUT (data/, runs/, eval/, REPORT.md). The paper modules
(reproduce_qdm.py, reproduce_ssarnn.py, reproduce_lstm.py) say what to record,
train and evaluate and which numbers the paper printed; this module does it, and
reproduce_report.py builds the report's pieces.

`--resume` makes every step reuse what OUT already holds: a dataset keeps its
finished episodes and gets only the missing ones, a run with a checkpoint.pt
is continued to the epochs asked. `--no-train` evaluates the runs as they
stand (hand-trained with `dpl train ... --out OUT/runs/NAME` is fine), after
checking that each run's config is the one its name promises. Runs are found
by name, so other files in OUT/runs (logs, snapshot folders) do not matter.
"""

from __future__ import annotations

import os
import shutil
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from train.eval.errors import EvalError
from train.eval.evaluate import held_name
from train.eval.runner import ControllerRecipe
from train.eval.trial import TrialResult

Say = Callable[[str], None]
PICTURES = ("trajectories.png", "hidden_pca.png", "attention.png")  # what evaluate() draws
REFERENCES = ("none", "replay-mean", "replay-nearest", "expert")  # floor .. ceiling


@dataclass(frozen=True)
class ReproduceOptions:
    """The command line of `dpl reproduce PAPER`; None means the paper's (or --quick's) value."""

    out: Path
    quick: bool = False
    epochs: int | None = None
    trials: int | None = None
    workers: int = 1
    resume: bool = False
    no_train: bool = False

    def __post_init__(self) -> None:
        for name in ("epochs", "trials"):
            value = getattr(self, name)
            if value is not None and value < 1:
                raise EvalError(f"--{name} must be >= 1, got {value}")
        if self.workers < 1:
            raise EvalError(f"--workers must be >= 1, got {self.workers}")

    def epochs_asked(self, quick: int, paper: int) -> int | None:
        """The epochs every run trains to: --epochs, else --quick's or the paper's; None with --no-train
        (the runs are evaluated as they stand)."""
        return None if self.no_train else self.epochs or (quick if self.quick else paper)

    def trials_per_cell(self, quick: int, paper: int) -> int:
        """--trials, else --quick's or the paper's."""
        return self.trials or (quick if self.quick else paper)

    @property
    def reuse(self) -> bool:
        """Whether OUT may exist (--resume, or --no-train, which implies it)."""
        return self.resume or self.no_train


@dataclass(frozen=True)
class RunPlan:
    """One trained run: OUT/runs/<name>, its model, the config keys that make it what it is."""

    name: str
    model: str
    config: dict[str, Any]
    paper_epochs: int | None  # None: fitted in closed form (ProMP)
    batch_size: int | None = None  # None: the model's default
    lr_schedule: str = "constant"  # `dpl train --lr-schedule`


@dataclass(frozen=True)
class Column:
    """One evaluate() call: a controller under `conditions` at one command rate [Hz] / camera rate [fps];
    `hold_after_demo` stops asking it at the demonstration's length (`dpl eval --hold-after-demo`)."""

    controller: str
    conditions: tuple[str, ...]
    command_hz: float
    camera_fps: float
    hold_after_demo: bool = False

    @property
    def name(self) -> str:
        """The controller's name in the tables, as evaluate() gives it."""
        return held_name(self.controller) if self.hold_after_demo else self.controller


def open_out(options: ReproduceOptions) -> None:
    """Refuse an existing OUT unless --resume or --no-train; create it."""
    if options.out.exists() and not options.reuse:
        raise EvalError(f"{options.out}: exists already; choose another --out or add --resume")
    if options.out.exists() and not options.out.is_dir():
        raise EvalError(f"{options.out}: exists and is not a directory")
    options.out.mkdir(parents=True, exist_ok=True)


def missing_positions(have: Sequence[str], per_position: int, positions: Sequence[str]) -> list[str]:
    """The positions still to record so that each of `positions` has `per_position` episodes."""
    count = Counter(have)
    return [p for p in positions for _ in range(max(0, per_position - count[p]))]


def scripted_dataset(data: Path, task: str, per_position: int, positions: Sequence[str], say: Say,
                     images: bool = True) -> bool:
    """Record scripted-expert episodes into `data` until every position has `per_position` (True: recorded any)."""
    from dpl_data.dataset import open_dataset
    from teleop.devices.script import ScriptDevice
    from teleop.recorder import RecordConfig, record

    have = [str(e["position"]) for e in open_dataset(data).episodes] if (data / "dataset.json").is_file() else []
    todo = missing_positions(have, per_position, positions)
    if not todo:
        say(f"{data}: keeps its {len(have)} episodes")
        return False
    say(f"recording {len(todo)} scripted {task} episodes into {data}")
    record(RecordConfig(task=task, dataset_dir=data, episodes=len(todo), positions=tuple(todo), images=images),
           ScriptDevice())
    return True


def derived_dataset(target: Path, make: Callable[[Path], object], say: Say) -> None:
    """Make a derived dataset (augmentation) under a temporary name and rename it: it exists whole or not at all."""
    if (target / "dataset.json").is_file():
        say(f"{target}: kept")
        return
    if target.exists():
        raise EvalError(f"{target}: exists without a dataset.json; remove it to make it afresh")
    partial = target.with_name(f".{target.name}.partial")
    shutil.rmtree(partial, ignore_errors=True)  # our own leftover of a killed run
    make(partial)
    os.replace(partial, target)


def check_run(run: Path, plan: RunPlan) -> None:
    """`run` is a `plan.model` run whose config has `plan.config`'s values and batch size (a hand-trained run must
    match)."""
    from train.errors import RunError
    from train.run_dir import read_run

    try:
        stored = read_run(run, plan.model)
    except RunError as exc:
        raise EvalError(str(exc)) from exc
    for key, value in plan.config.items():
        if stored["config"].get(key) != value:
            raise EvalError(f"{run / 'config.json'}: {key} = {stored['config'].get(key)!r}, but {plan.name} "
                            f"needs {value!r}")
    training = stored.get("training") or {}
    batch_size = training.get("batch_size")
    if plan.batch_size is not None and batch_size != plan.batch_size:
        raise EvalError(f"{run / 'config.json'}: batch_size = {batch_size!r}, but {plan.name} needs {plan.batch_size}")
    schedule = training.get("lr_schedule", "constant")  # runs from before schedules had a constant rate
    if schedule != plan.lr_schedule:
        raise EvalError(f"{run / 'config.json'}: lr_schedule = {schedule!r}, but {plan.name} needs "
                        f"{plan.lr_schedule!r}")


def train_run(plan: RunPlan, data: Path, options: ReproduceOptions, epochs: int, say: Say,
              train: Callable[[Path, bool], None] | None = None) -> Path:
    """OUT/runs/<plan.name> trained to `epochs` (continued with --resume, as it stands with --no-train)."""
    from train.run_dir import BEST, CHECKPOINT

    run = options.out / "runs" / plan.name
    if options.no_train:
        if not (run / BEST).is_file():
            raise EvalError(f"{run}: no {BEST} to evaluate (--no-train evaluates trained runs only)")
        check_run(run, plan)
        return run
    resume = options.resume and (run / CHECKPOINT).is_file()
    if resume:
        check_run(run, plan)
    elif run.exists() and any(run.iterdir()):
        raise EvalError(f"{run}: exists without a {CHECKPOINT} to continue; remove it to train it afresh")
    goal = f" to {epochs} epochs" if plan.paper_epochs else ""  # ProMP is fitted in closed form
    say(f"{'continuing' if resume else 'training'} {plan.name}{goal} in {run}")
    if train is not None:
        train(run, resume)
    else:
        from train.cli import run_training

        run_training(plan.model, dict(plan.config), data, epochs, False, run, resume, plan.batch_size, None, 0,
                     min(epochs, 50), "auto", lr_schedule=plan.lr_schedule)
    return run


def reference_recipes(data: Path) -> dict[str, ControllerRecipe]:
    """The floor-to-ceiling references; the replays play `data`'s training split."""
    return {name: ControllerRecipe(baseline=name, data=data if name.startswith("replay") else None)
            for name in REFERENCES}


def eval_dir(out: Path, column: Column) -> Path:
    conditions = "+".join(column.conditions)
    return out / "eval" / f"{column.name}-{column.command_hz:g}hz-{conditions}"


def evaluate_columns(task: str, columns: Sequence[Column], recipes: dict[str, ControllerRecipe],
                     positions: Sequence[str], trials: int, options: ReproduceOptions,
                     say: Say) -> list[TrialResult]:
    """Every column's trials (each written into its own OUT/eval/... folder), results in column order."""
    from train.eval.evaluate import EvalOptions, evaluate

    results: list[TrialResult] = []
    for column in columns:
        out = eval_dir(options.out, column)
        say(f"evaluating {column.name} at {column.command_hz:g} Hz: {', '.join(column.conditions)} into {out}")
        results += evaluate(EvalOptions(task=task, recipe=recipes[column.controller], out=out,
                                        positions=tuple(positions), conditions=column.conditions, trials=trials,
                                        command_hz=column.command_hz, camera_fps=column.camera_fps,
                                        workers=options.workers, hold_after_demo=column.hold_after_demo))
    return results
