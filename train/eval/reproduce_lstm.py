"""`dpl reproduce lstm`: paper 002 (handover LSTM-RNN) from nothing into OUT/REPORT.md.

Record scripted handovers (30 per task; --quick: 4), hold out a test split,
augment the 5-speed training set (speeds 0.6, 0.8, 1.2, 1.4 beside the
originals, paper 002 Sec. II-D), train the 1-speed and the 5-speed LSTM and
the ProMP baseline, then measure: eq. (3) errors at the seven time scales on
the test split, and closed-loop handovers of every model beside the floor
(doing nothing), replay-nearest and the expert at 1.0x and 0.5x, with the
hand-to-palm distance and the arrival lead.
"""

from __future__ import annotations

from pathlib import Path

from train.eval.reproduce import (
    Column,
    ReproduceOptions,
    RunPlan,
    Say,
    derived_dataset,
    eval_dir,
    open_out,
    scripted_dataset,
    train_run,
)
from train.eval.reproduce_report import (
    Stages,
    picture_links,
    training_table,
    write_report,
)

PAPER_002 = """Paper 002 (real Baxter, human demonstrations): Table III joint errors 1.5-12 x 10^-2 rad per joint
for both LSTMs against 5.0-24 x 10^-2 for the baseline [3]; Table II hand-to-palm distances 3.8-9.5 cm on its
successful tasks; 5.9 +- 2.4 cm mean end-effector error."""
FIVE_SPEEDS = (0.6, 0.8, 1.2, 1.4)  # with the originals: paper 002's 5-speed training set
TASKS = ("1", "2", "3")
PAPER_EPISODES, QUICK_EPISODES = 30, 4  # per task
PAPER_EPOCHS, QUICK_EPOCHS = 100, 5  # the lstm spec's default (paper 002: "converged at around 10K iterations")
PAPER_TRIALS = 10
HUMAN_SPEEDS = (1.0, 0.5)
HZ = 50.0  # commands and observations, paper 002
RUNS = (RunPlan("lstm-1speed", "lstm", {}, PAPER_EPOCHS), RunPlan("lstm-5speed", "lstm", {}, PAPER_EPOCHS),
        RunPlan("promp", "promp", {}, None))
CLOSED_LOOP = ("none", "replay-nearest", "lstm-1speed", "lstm-5speed", "promp", "expert")


def reproduce_lstm(options: ReproduceOptions, say: Say = print) -> Path:
    """Run the whole pipeline into `options.out` and return the report's path."""
    from augment.job import augment_dataset
    from augment.options import AugmentOptions
    from dpl_data.dataset import open_dataset
    from train.baselines.promp import PrompConfig, train_promp
    from train.eval.evaluate import EvalOptions, evaluate
    from train.eval.runner import ControllerRecipe
    from train.eval.table import to_markdown

    stages = Stages()
    open_out(options)
    episodes = QUICK_EPISODES if options.quick else PAPER_EPISODES
    data, five = options.out / "data" / "handover", options.out / "data" / "handover-5speed"
    with stages.stage("record"):
        if scripted_dataset(data, "handover", episodes, TASKS, say, images=False):
            open_dataset(data).assign_splits(valid=0.1, test=0.25, seed=0)
    with stages.stage("augment"):
        say(f"augmenting the 5-speed set into {five}")
        derived_dataset(five, lambda to: augment_dataset(open_dataset(data), to, AugmentOptions(speeds=FIVE_SPEEDS)),
                        say)
    epochs = options.epochs_asked(QUICK_EPOCHS, PAPER_EPOCHS)
    sources = {"lstm-1speed": data, "lstm-5speed": five, "promp": data}
    runs = {}
    with stages.stage("train"):
        for plan in RUNS:
            fit = None
            if plan.model == "promp":  # fitted in closed form: no epochs, nothing to continue
                def fit(run: Path, resume: bool) -> None:
                    if not resume:
                        train_promp(data, run, PrompConfig())
            runs[plan.name] = train_run(plan, sources[plan.name], options, epochs or 0, say, fit)
    trials = options.trials_per_cell(2, PAPER_TRIALS)
    sections = [f"# Reproduction of paper 002 (handover LSTM-RNN){' --quick' if options.quick else ''}\n",
                f"{episodes * len(TASKS)} scripted handovers (tasks 1-3), test split 25 %.\n",
                "## Training\n", training_table(RUNS, runs, epochs),
                "## Trajectory error, eq. (3), test split\n"]
    with stages.stage("evaluate"):
        sections.append(_offline_table([runs["lstm-1speed"], runs["lstm-5speed"], runs["promp"]], data))
        sections.append("\n## Closed-loop handovers\n")
        columns = []
        for speed in HUMAN_SPEEDS:
            results = []
            for name in CLOSED_LOOP:
                recipe = (ControllerRecipe(baseline=name, data=data if name.startswith("replay") else None)
                          if name in ("none", "replay-nearest", "expert")
                          else ControllerRecipe(run=runs[name], model=name.split("-")[0], label=name))
                column = Column(name, (f"neutral-{speed:g}x",), HZ, HZ)
                columns.append(column)
                say(f"closed-loop trials at {speed:g}x: {name}")
                results += evaluate(EvalOptions(task="handover", recipe=recipe, out=eval_dir(options.out, column),
                                                positions=TASKS, conditions=("neutral",), trials=trials,
                                                command_hz=HZ, camera_fps=HZ, speed=speed,
                                                workers=options.workers))
            sections += [f"### Human at {speed:g}x\n", to_markdown(results)]
    sections += ["\n## The paper's numbers\n", PAPER_002 + "\n", "## Pictures\n", picture_links(options.out, columns),
                 stages.line() + "\n"]
    return write_report(options.out, sections)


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
