"""`dpl eval RUN` or `dpl eval --baseline NAME [--data DIR]`: closed-loop trials into a success table.

Parses options into EvalOptions and calls `evaluate`; prints the markdown
table and where the files went. Defaults are the papers': the model's command
and camera rates (qdm 70 Hz / 35 fps, ssarnn 10 Hz, lstm 50 Hz), A–E (tasks
1–3 for the handover), 10 trials, the neutral condition.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer

from dpl_data.data_root import runs_root
from train.eval.errors import EvalError

app = typer.Typer(add_completion=False, pretty_exceptions_enable=False)


@app.command()
def eval_command(
    run: Annotated[Path | None, typer.Argument(help="a trained run directory (or give --baseline)")] = None,
    baseline: Annotated[str | None, typer.Option(help="none | replay-mean | replay-nearest | expert")] = None,
    data: Annotated[Path | None, typer.Option(help="dataset the replays play (its training split)")] = None,
    task: Annotated[str | None, typer.Option(help="towel | stack | handover (default: the data's or run's)")] = None,
    positions: Annotated[str | None, typer.Option(help="e.g. A,B,C,D,E (default: all of the task's)")] = None,
    trials: Annotated[int, typer.Option(help="trials per position and condition")] = 10,
    command_hz: Annotated[float | None, typer.Option("--command-hz", help="commands per second")] = None,
    camera_fps: Annotated[float | None, typer.Option("--camera-fps", help="new camera frames per second")] = None,
    condition: Annotated[str, typer.Option(help="comma list of neutral, black-bg, lighting, perturb, noise, "
                                                "obstacle, move-A-E, move-E-A")] = "neutral",
    ensemble: Annotated[bool, typer.Option(help="ACT-style temporal ensembling instead of every-H inference")] = False,
    weights: Annotated[str, typer.Option(help="best (best.pt) | last (checkpoint.pt, e.g. of a run still "
                                              "training) | ema (ema.pt, of a run trained with --ema)")] = "best",
    hold_after_demo: Annotated[bool, typer.Option(
        "--hold-after-demo", help="stop asking the controller once the demonstration's duration has passed; "
                                  "the robot holds its last command (column name +hold)")] = False,
    input_ratio: Annotated[float, typer.Option(
        "--input-ratio", help="qdm: share of the measured pose in the pose the policy is fed, the rest its own "
                              "last prediction (1: the paper's; column name +input-ratio-R)")] = 1.0,
    workers: Annotated[int, typer.Option(help="worker processes (spawned)")] = 1,
    seed: Annotated[int, typer.Option(help="trial i of each cell gets seed + i")] = 0,
    speed: Annotated[float | None, typer.Option(help="handover: the human's time scale 0.4..1.6")] = None,
    out: Annotated[Path | None, typer.Option(help="output directory (default: RUN/eval or runs/eval-NAME)")] = None,
    trajectory_error: Annotated[bool, typer.Option("--trajectory-error", help="handover: paper 002's eq. (3) "
                                                   "error on --data's test split at 0.4x-1.6x instead of "
                                                   "closed-loop trials")] = False,
    promp: Annotated[list[Path] | None, typer.Option(help="with --trajectory-error: ProMP (or other) runs "
                                                        "to compare")] = None,
) -> None:
    """Run closed-loop trials of a trained run or a reference and write the success table."""
    from train.eval.conditions import parse_conditions
    from train.eval.evaluate import TASK_POSITIONS, EvalOptions, evaluate
    from train.eval.runner import ControllerRecipe

    if trajectory_error:
        _offline(run, [*(promp or [])], data, out)
        return
    names = parse_conditions(condition)
    if (run is None) == (baseline is None):
        raise EvalError("give a run directory or --baseline NAME (none, replay-mean, replay-nearest, expert)")
    if run is not None:
        recipe, run_task, command_hz, camera_fps = _run_recipe(run, ensemble, command_hz, camera_fps, weights,
                                                               input_ratio)
        task = task or run_task
        out = out or run / "eval"
    else:
        recipe = ControllerRecipe(baseline=baseline, data=data)
        task = _data_task(baseline, data, task)
        out = out or runs_root() / f"eval-{baseline}-{task}"
    if task not in TASK_POSITIONS:
        raise EvalError(f"unknown task {task!r}; tasks: {', '.join(TASK_POSITIONS)}")
    chosen = tuple(p.strip() for p in (positions or TASK_POSITIONS[task]).split(",") if p.strip())
    options = EvalOptions(task=task, recipe=recipe, out=out, positions=chosen, conditions=names, trials=trials,
                          command_hz=command_hz, camera_fps=camera_fps, workers=workers, seed=seed, speed=speed,
                          hold_after_demo=hold_after_demo)
    results = _with_progress(options, evaluate)
    from train.eval.table import to_markdown

    typer.echo(to_markdown(results))
    typer.echo(f"wrote results.csv, results.md, trials.json and pictures into {out}")


def _offline(run: Path | None, others: list[Path], data: Path | None, out: Path | None) -> None:
    """Eq. (3) errors of `run` and `others` on the test split of `data`, written and printed."""
    from teleop.scenes import make_scene
    from train.eval.trajectory_error import held_out_episodes, offline_errors, run_predictor, to_markdown

    if run is None or data is None:
        raise EvalError("--trajectory-error needs a run (lstm or promp) and --data DIR with a test split")
    episodes = held_out_episodes(data)
    predictors = dict(run_predictor(path) for path in (run, *others))
    scene = make_scene("handover")
    try:
        rows = offline_errors(predictors, episodes, scene.forward_kinematics)
    finally:
        scene.close()
    out = out or run / "eval"
    out.mkdir(parents=True, exist_ok=True)
    table = to_markdown(rows)
    (out / "trajectory_error.md").write_text(table, encoding="utf-8")
    typer.echo(table)
    typer.echo(f"wrote trajectory_error.md into {out} ({len(episodes)} test episodes)")


def _run_recipe(run: Path, ensemble: bool, command_hz: float | None, camera_fps: float | None,
                weights: str = "best", input_ratio: float = 1.0) -> tuple[object, str, float | None, float | None]:
    from train.eval.policy_controller import DEFAULT_CAMERA_FPS, DEFAULT_COMMAND_HZ, MODEL_TASK
    from train.eval.runner import ControllerRecipe
    from train.policy import WEIGHTS
    from train.run_dir import read_run

    if weights not in WEIGHTS:  # before anything is written (load_policy checks again in each worker)
        raise EvalError(f"--weights must be best, last or ema, got {weights!r}")
    model = str(read_run(run)["model"])
    if model not in MODEL_TASK:
        raise EvalError(f"{run}: a {model!r} run; dpl eval runs {', '.join(MODEL_TASK)}")
    if not 0 <= input_ratio <= 1:
        raise EvalError(f"--input-ratio must be in [0, 1], got {input_ratio:g}")
    if input_ratio != 1 and model != "qdm":
        raise EvalError(f"{run}: --input-ratio is for qdm runs; a {model} policy is fed its measured state only")
    hz = command_hz or DEFAULT_COMMAND_HZ[model]
    fps = camera_fps or min(DEFAULT_CAMERA_FPS[model], hz)
    recipe = ControllerRecipe(run=run, model=model, ensemble=ensemble, weights=weights, input_ratio=input_ratio)
    return recipe, MODEL_TASK[model], hz, fps


def _data_task(baseline: str | None, data: Path | None, task: str | None) -> str:
    """The task of --data (which --task, if given, must match), or --task alone for none/expert."""
    if data is None:
        if task is None or str(baseline).startswith("replay"):
            raise EvalError(f"--baseline {baseline} needs --data DIR" + ("" if str(baseline).startswith("replay")
                                                                          else " or --task"))
        return task
    from dpl_data.dataset import open_dataset

    data_task = open_dataset(data).task
    if task is not None and task != data_task:
        raise EvalError(f"{data}: a {data_task} dataset, not {task}")
    return data_task


def _with_progress(options: object, evaluate: object) -> list:
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from train.eval.evaluate import trial_specs

    total = len(trial_specs(options))
    err = Console(stderr=True, highlight=False)
    with Progress(TextColumn("trials"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(), console=err,
                  transient=True, disable=not sys.stderr.isatty()) as bar:
        job = bar.add_task("", total=total)
        return evaluate(options, on_done=lambda _: bar.advance(job))


reproduce_app = typer.Typer(add_completion=False, pretty_exceptions_enable=False)


REPRODUCTIONS = {"qdm": "train.eval.reproduce_qdm:reproduce_qdm",  # paper 000
                 "ssarnn": "train.eval.reproduce_ssarnn:reproduce_ssarnn",  # paper 001
                 "lstm": "train.eval.reproduce_lstm:reproduce_lstm"}  # paper 002


@reproduce_app.command()
def reproduce_command(
    paper: Annotated[str, typer.Argument(help="qdm (paper 000) | ssarnn (paper 001) | lstm (paper 002)")],
    quick: Annotated[bool, typer.Option(help="a few episodes and epochs: minutes on 2 cores")] = False,
    out: Annotated[Path | None, typer.Option(help="output directory (default: runs/reproduce-PAPER[-quick])")] = None,
    epochs: Annotated[int | None, typer.Option(help="epochs of every trained run (default: the paper's)")] = None,
    trials: Annotated[int | None, typer.Option(help="trials per cell (default: the paper's)")] = None,
    workers: Annotated[int, typer.Option(help="trial worker processes (spawned)")] = 1,
    resume: Annotated[bool, typer.Option(help="reuse OUT: keep its datasets, continue its runs")] = False,
    no_train: Annotated[bool, typer.Option("--no-train", help="evaluate OUT's runs as they stand "
                                                              "(implies --resume)")] = False,
) -> None:
    """Record, augment, train and evaluate one paper's experiment from nothing into REPORT.md."""
    import importlib

    from train.eval.reproduce import ReproduceOptions

    if paper not in REPRODUCTIONS:
        raise EvalError(f"dpl reproduce {paper}: unknown paper; choose {', '.join(REPRODUCTIONS)}")
    options = ReproduceOptions(out=out or runs_root() / f"reproduce-{paper}{'-quick' if quick else ''}",
                               quick=quick, epochs=epochs, trials=trials, workers=workers, resume=resume,
                               no_train=no_train)
    module, function = REPRODUCTIONS[paper].split(":")
    reproduce = getattr(importlib.import_module(module), function)
    report = reproduce(options, say=lambda line: typer.echo(line, err=True))
    typer.echo(f"wrote {report}")
