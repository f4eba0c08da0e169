"""Many trials, in this process or in worker processes started with spawn.

A fork after MuJoCo has rendered once hangs (DESIGN.md), so workers are
spawned; each builds its scene and controller once from a picklable
`ControllerRecipe` and then runs whole trials. A trial depends only on its
`TrialSpec` (the seed goes to the scene's reset), so the results are the same
for any number of workers, returned in the order of the specs.
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

from teleop.scenes import Scene, make_scene
from train.eval.errors import EvalError
from train.eval.trial import TrialController, TrialResult, TrialSpec, run_trial


@dataclass(frozen=True)
class ControllerRecipe:
    """How to build a controller in any process: a baseline (name, data) or a run (path, model)."""

    baseline: str | None = None
    data: Path | None = None
    run: Path | None = None
    model: str | None = None
    ensemble: bool = False
    weights: str = "best"  # a run's best.pt, or "last": its checkpoint.pt (a run still training)
    input_ratio: float = 1.0  # share of the measured pose in the pose a qdm policy is fed (QDMPolicy)
    label: str | None = None  # the controller's name in the tables (default: the baseline's or the model's)

    @property
    def name(self) -> str:
        """The controller's name in the tables, without building it."""
        if self.label or self.baseline:
            return self.label or self.baseline
        from train.eval.policy_controller import controller_name

        return controller_name(str(self.model), self.ensemble, self.input_ratio)

    def build(self) -> TrialController:
        if self.baseline is not None:
            from train.eval.baselines import make_baseline

            controller = make_baseline(self.baseline, self.data)[0]
        elif self.run is None or self.model is None:
            raise EvalError("a controller needs a baseline or a run")
        else:
            from train.eval.policy_controller import PolicyController

            controller = PolicyController.from_run(self.run, self.model, self.ensemble, self.weights,
                                                   self.input_ratio)
        if self.label is not None:
            controller.name = self.label
        return controller


_worker: dict[str, object] = {}  # per worker process: its controller and its scenes by task


def _init_worker(recipe: ControllerRecipe, threads: int) -> None:
    import torch

    torch.set_num_threads(threads)  # small networks: one thread each beats several that wait for each other
    _worker["controller"] = recipe.build()
    _worker["scenes"] = {}


def _scene(task: str) -> Scene:
    scenes: dict[str, Scene] = _worker["scenes"]  # type: ignore[assignment]
    if task not in scenes:
        scenes[task] = make_scene(task)
    return scenes[task]


def _run_one(spec: TrialSpec) -> TrialResult:
    return run_trial(_scene(spec.task), _worker["controller"], spec)  # type: ignore[arg-type]


def run_trials(recipe: ControllerRecipe, specs: Sequence[TrialSpec], workers: int = 1,
               on_done: Callable[[TrialResult], None] | None = None, threads: int = 1) -> list[TrialResult]:
    """Run every spec; `on_done` is called as each trial finishes (progress bars)."""
    if workers < 1:
        raise EvalError(f"--workers must be >= 1, got {workers}")
    if workers == 1:
        _init_worker(recipe, threads)
        results = []
        for spec in specs:
            results.append(_run_one(spec))
            if on_done is not None:
                on_done(results[-1])
        return results
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(workers, mp_context=context, initializer=_init_worker,
                             initargs=(recipe, threads)) as pool:
        futures = [pool.submit(_run_one, spec) for spec in specs]
        results = []
        for future in futures:
            results.append(future.result())
            if on_done is not None:
                on_done(results[-1])
    return results
