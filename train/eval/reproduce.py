"""`reproduce_lstm(out, quick)`: paper 002's pipeline from nothing, into `out/REPORT.md`.

Record scripted handovers (30 per task; --quick: 4), hold out a test split,
augment the 5-speed training set (speeds 0.6, 0.8, 1.2, 1.4 beside the
originals, paper 002 Sec. II-D), train the 1-speed and the 5-speed LSTM and
the ProMP baseline, then measure: eq. (3) errors at the seven time scales on
the test split, and closed-loop handovers of every model beside the floor
(doing nothing), replay-nearest and the expert at 1.0x and 0.5x, with the
hand-to-palm distance and the arrival lead. The report puts the paper's
numbers beside ours. qdm and ssarnn are not reproduced yet.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from train.eval.errors import EvalError

PAPER_002 = """Paper 002 (real Baxter, human demonstrations): Table III joint errors 1.5-12 x 10^-2 rad per joint
for both LSTMs against 5.0-24 x 10^-2 for the baseline [3]; Table II hand-to-palm distances 3.8-9.5 cm on its
successful tasks; 5.9 +- 2.4 cm mean end-effector error."""
FIVE_SPEEDS = (0.6, 0.8, 1.2, 1.4)  # with the originals: paper 002's 5-speed training set


def reproduce_lstm(out: Path, quick: bool, say: Callable[[str], None] = print) -> Path:
    """Run the whole pipeline into `out` (which must not exist) and return the report's path."""
    from augment.job import augment_dataset
    from augment.options import AugmentOptions
    from dpl_data.dataset import open_dataset
    from teleop.devices.script import ScriptDevice
    from teleop.recorder import RecordConfig, record
    from train.baselines.promp import PrompConfig, train_promp
    from train.cli import run_training
    from train.eval.evaluate import EvalOptions, evaluate
    from train.eval.runner import ControllerRecipe
    from train.eval.table import to_markdown

    if out.exists():
        raise EvalError(f"{out}: exists already; choose another --out")
    episodes, epochs, trials = (12, 5, 2) if quick else (90, None, 10)
    data = out / "data" / "handover"
    say(f"recording {episodes} scripted handovers into {data}")
    record(RecordConfig(task="handover", dataset_dir=data, episodes=episodes, positions=("1", "2", "3"),
                        images=False), ScriptDevice())
    open_dataset(data).assign_splits(valid=0.1, test=0.25, seed=0)
    five = out / "data" / "handover-5speed"
    say(f"augmenting the 5-speed set into {five}")
    augment_dataset(open_dataset(data), five, AugmentOptions(speeds=FIVE_SPEEDS))
    runs = {"lstm 1-speed": (out / "runs" / "lstm-1speed", data),
            "lstm 5-speed": (out / "runs" / "lstm-5speed", five), "promp": (out / "runs" / "promp", data)}
    for name, (run, source) in runs.items():
        say(f"training {name} into {run}")
        if name == "promp":
            train_promp(source, run, PrompConfig())  # fitted in closed form, no epochs
        else:
            run_training("lstm", {}, source, epochs, quick, run, False, None, None, 0, 10, "cpu")
    sections = [f"# Reproduction of paper 002 (handover LSTM-RNN){' --quick' if quick else ''}\n",
                f"{episodes} scripted handovers (tasks 1-3), test split 25 %, "
                f"lstm epochs: {epochs or 'the paper default'}.\n", "## Trajectory error, eq. (3), test split\n",
                _offline_table([runs["lstm 1-speed"][0], runs["lstm 5-speed"][0], runs["promp"][0]], data),
                "\n## Closed-loop handovers\n"]
    for speed in (1.0, 0.5):
        results = []
        for recipe in (ControllerRecipe(baseline="none"), ControllerRecipe(baseline="replay-nearest", data=data),
                       ControllerRecipe(run=runs["lstm 1-speed"][0], model="lstm", label="lstm 1-speed"),
                       ControllerRecipe(run=runs["lstm 5-speed"][0], model="lstm", label="lstm 5-speed"),
                       ControllerRecipe(run=runs["promp"][0], model="promp"), ControllerRecipe(baseline="expert")):
            say(f"closed-loop trials at {speed}x: {recipe.baseline or recipe.run.name}")
            tag = recipe.baseline or recipe.run.name
            results += evaluate(EvalOptions(task="handover", recipe=recipe, out=out / "eval" / f"{tag}-{speed:g}x",
                                            positions=("1", "2", "3"), conditions=("neutral",), trials=trials,
                                            command_hz=50.0, camera_fps=50.0, speed=speed))
        sections.append(f"### Human at {speed:g}x\n")
        sections.append(to_markdown(results))
    sections += ["\n## The paper's numbers\n", PAPER_002 + "\n"]
    report = out / "REPORT.md"
    report.write_text("\n".join(sections), encoding="utf-8")
    return report


def _offline_table(runs: list[Path], data: Path) -> str:
    from teleop.scenes import make_scene
    from train.eval.trajectory_error import held_out_episodes, offline_errors, run_predictor, to_markdown

    predictors = {}
    for run in runs:
        predictors[run.name] = run_predictor(run)[1]
    scene = make_scene("handover")
    try:
        return to_markdown(offline_errors(predictors, held_out_episodes(data), scene.forward_kinematics))
    finally:
        scene.close()
