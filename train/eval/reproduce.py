"""What every `dpl reproduce PAPER` shares: the output folder, scripted data, runs, evaluation, the report.

A reproduction is record -> (augment) -> train -> evaluate -> REPORT.md into
one folder OUT (data/, runs/, eval/, REPORT.md). The paper modules
(reproduce_qdm.py, reproduce_ssarnn.py, reproduce_lstm.py) say what to record,
train and evaluate and which numbers the paper printed; this module does it.

`--resume` makes every step reuse what OUT already holds: a dataset keeps its
finished episodes and gets only the missing ones, a run with a checkpoint.pt
is continued to the epochs asked. `--no-train` evaluates the runs as they
stand (hand-trained with `dpl train ... --out OUT/runs/NAME` is fine), after
checking that each run's config is the one its name promises. Runs are found
by name, so other files in OUT/runs (logs, snapshot folders) do not matter.
"""

from __future__ import annotations

import csv
import io
import os
import shutil
import time
from collections import Counter
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from train.eval.errors import EvalError
from train.eval.runner import ControllerRecipe
from train.eval.table import cells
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


@dataclass(frozen=True)
class Column:
    """One evaluate() call: a controller under `conditions` at one command rate [Hz] / camera rate [fps]."""

    controller: str
    conditions: tuple[str, ...]
    command_hz: float
    camera_fps: float


@dataclass(frozen=True)
class PaperColumn:
    """A column of a paper's success table [%] per row, and our trials it stands beside.

    ours: controller label, the conditions whose trials count (a moving-towel column takes both
    directions, each its own row), command rate [Hz].
    """

    label: str
    rates: dict[str, float]
    ours: tuple[str, tuple[str, ...], float]


@dataclass
class Stages:
    """Wall time of each stage [s], in order (for the report's timing line)."""

    seconds: dict[str, float] = field(default_factory=dict)

    @contextmanager
    def stage(self, name: str) -> Iterator[None]:
        began = time.perf_counter()
        try:
            yield
        finally:
            self.seconds[name] = self.seconds.get(name, 0.0) + time.perf_counter() - began

    def line(self) -> str:
        parts = [f"{name} {_duration(s)}" for name, s in self.seconds.items()]
        return f"Wall time: {', '.join(parts)}; total {_duration(sum(self.seconds.values()))}."


def _duration(seconds: float) -> str:
    return f"{seconds:.0f} s" if seconds < 120 else f"{seconds / 60:.1f} min"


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
    """`run` is a `plan.model` run whose config has `plan.config`'s values (a hand-trained run must match)."""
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
    say(f"{'continuing' if resume else 'training'} {plan.name} to {epochs} epochs in {run}")
    if train is not None:
        train(run, resume)
    else:
        from train.cli import run_training

        run_training(plan.model, dict(plan.config), data, epochs, False, run, resume, None, None, 0,
                     min(epochs, 50), "auto")
    return run


@dataclass(frozen=True)
class TrainingSummary:
    """What metrics.csv says about a run: the epochs it reached and its last training loss."""

    epochs: int
    last_loss: float | None


def training_summary(metrics_csv: str) -> TrainingSummary:
    """Rows of metrics.csv (one per finished epoch) and the last row's train_loss."""
    rows = list(csv.DictReader(io.StringIO(metrics_csv)))
    if not rows:
        return TrainingSummary(0, None)
    try:
        loss = float(rows[-1]["train_loss"])
    except (KeyError, TypeError, ValueError):
        loss = None
    return TrainingSummary(len(rows), loss)


def run_summary(run: Path) -> TrainingSummary:
    path = run / "metrics.csv"
    return training_summary(path.read_text(encoding="utf-8")) if path.is_file() else TrainingSummary(0, None)


def training_table(plans: Sequence[RunPlan], runs: dict[str, Path], asked: int | None) -> str:
    """Markdown: per run its flags, the epochs reached (metrics.csv rows) beside the paper's, its last loss."""
    lines = ["| run | config | epochs reached | epochs asked | paper's epochs | last training loss |",
             "|---|---|---|---|---|---|"]
    for plan in plans:
        summary = run_summary(runs[plan.name])
        flags = ", ".join(f"{k}={v}" for k, v in plan.config.items()) or "the paper's"
        loss = "–" if summary.last_loss is None else f"{summary.last_loss:.4g}"
        shown = "–" if plan.paper_epochs is None else asked or "– (as they stand)"  # ProMP has no epochs
        lines.append(f"| {plan.name} | {flags} | {summary.epochs} | {shown} | {plan.paper_epochs or '–'} | {loss} |")
    return "\n".join(lines) + "\n"


def reference_recipes(data: Path) -> dict[str, ControllerRecipe]:
    """The floor-to-ceiling references; the replays play `data`'s training split."""
    return {name: ControllerRecipe(baseline=name, data=data if name.startswith("replay") else None)
            for name in REFERENCES}


def eval_dir(out: Path, column: Column) -> Path:
    conditions = "+".join(column.conditions)
    return out / "eval" / f"{column.controller}-{column.command_hz:g}hz-{conditions}"


def evaluate_columns(task: str, columns: Sequence[Column], recipes: dict[str, ControllerRecipe],
                     positions: Sequence[str], trials: int, options: ReproduceOptions,
                     say: Say) -> list[TrialResult]:
    """Every column's trials (each written into its own OUT/eval/... folder), results in column order."""
    from train.eval.evaluate import EvalOptions, evaluate

    results: list[TrialResult] = []
    for column in columns:
        out = eval_dir(options.out, column)
        say(f"evaluating {column.controller} at {column.command_hz:g} Hz: {', '.join(column.conditions)} "
            f"into {out}")
        results += evaluate(EvalOptions(task=task, recipe=recipes[column.controller], out=out,
                                        positions=tuple(positions), conditions=column.conditions, trials=trials,
                                        command_hz=column.command_hz, camera_fps=column.camera_fps,
                                        workers=options.workers))
    return results


def beside_paper(results: Sequence[TrialResult], paper: Sequence[PaperColumn], rows: Sequence[str]) -> str:
    """Markdown: for each paper column, the paper's success [%] and ours [%] (k/n) per row, then Ave."""
    all_cells = cells(results)
    heads = []
    for column in paper:
        controller, conditions, hz = column.ours
        heads += [f"{column.label}: paper", f"ours: {controller} ({', '.join(conditions)}, {hz:g} Hz)"]
    lines = ["| Pos. | " + " | ".join(heads) + " |", "|---" * (len(heads) + 1) + "|"]
    for row in [*rows, "Ave."]:
        values = []
        for column in paper:
            controller, conditions, hz = column.ours
            present = [c for c in all_cells if c.column[0] == controller and c.column[1] in conditions
                       and c.column[2] == hz and (c.row == row or (row == "Ave." and c.row in rows))]
            trials = sum(len(c.results) for c in present)
            successes = sum(c.successes for c in present)
            values += [_percent(column.rates.get(row)),
                       f"{100 * successes / trials:.0f} ({successes}/{trials})" if trials else ""]
        lines.append(f"| {row} | " + " | ".join(values) + " |")
    return "\n".join(lines) + "\n"


def _percent(value: float | None) -> str:
    return "" if value is None else f"{value:g}"


def picture_links(out: Path, columns: Sequence[Column]) -> str:
    """Markdown list of the pictures each evaluation drew, as paths relative to OUT."""
    lines = []
    for column in columns:
        folder = eval_dir(out, column)
        found = [name for name in PICTURES if (folder / name).is_file()]
        if found:
            links = ", ".join(f"[{name.removesuffix('.png')}]({(folder / name).relative_to(out).as_posix()})"
                              for name in found)
            lines.append(f"- {column.controller} at {column.command_hz:g} Hz ({', '.join(column.conditions)}): "
                         f"{links}")
    return "\n".join(lines) + "\n"


def write_report(out: Path, sections: Sequence[str]) -> Path:
    """OUT/REPORT.md, written whole (temporary name, then rename)."""
    report = out / "REPORT.md"
    partial = out / ".REPORT.md.partial"
    partial.write_text("\n".join(sections), encoding="utf-8")
    os.replace(partial, report)
    return report
