"""`dpl reproduce qdm`: paper 000 (QDM-RNN) from nothing into OUT/REPORT.md.

One scripted stacking demonstration at each of A, C and E (paper 000,
Sec. IV-C: "a single trajectory per position"), the model and its three
ablations of Table I (without the hierarchical RNN, without the softmax
transformation, without multi-timestep prediction: T = 1) trained on them,
then closed-loop trials over A-E (B and D untrained) at the paper's rates:
10 Hz ("Slow") and 70 Hz commands with the camera at 35 fps ("Fast", "Black
BG", and the unseen environments of Fig. 3), the model with ACT-style temporal
ensembling where the paper ran ACT, and the references (floor to ceiling)
under every condition of the table.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from train.eval.reproduce import (
    REFERENCES,
    Column,
    ReproduceOptions,
    RunPlan,
    Say,
    evaluate_columns,
    open_out,
    reference_recipes,
    scripted_dataset,
    train_run,
)
from train.eval.reproduce_report import (
    PaperColumn,
    Stages,
    beside_paper,
    picture_links,
    training_table,
    write_report,
)
from train.eval.runner import ControllerRecipe
from train.eval.table import to_markdown

TRAINING_POSITIONS = ("A", "C", "E")
POSITIONS = ("A", "B", "C", "D", "E")
PAPER_EPOCHS = 10_000  # paper 000, Sec. IV-C
PAPER_TRIALS = 10  # paper 000, Sec. V-A: "10 trials per condition"
QUICK_EPOCHS = 10
QUICK_POSITIONS = ("C", "D")  # one trained, one untrained
SLOW, FAST, FAST_FPS = 10.0, 70.0, 35.0  # [Hz], [Hz], camera [fps]: paper 000, Sec. IV-B

# The paper's model as it stacked best here (attempt 13, docs/results/qdm: 41-50 of 50 over A-E in each of ten
# snapshots from 8000 to 10,000 epochs, 50/50 at 10,000, fed its own pose): noise on the input pose against the
# copycat shortcut, the points drawn back into the frame, the paper's sigma as a fraction of the range (500 of
# 2000 bins) read by the fit, each episode shifted along y by up to 10 cm, one episode per Adam step, and Adam's
# rate annealed to 0 over the run (at a constant rate attempt 11's snapshots swung between 0 and 39 of 50). With
# the paper's values alone (the defaults of `dpl train qdm`) it copied its pose history and failed every trial.
# Each ablation changes one flag of it. Every run is judged by its weights at the last epoch, as attempt 13 was.
RECIPE = {"pose_noise": 0.02, "image_weight": 10.0, "sigma_bins": 500.0, "decode": "fit", "shift_m": 0.1}
RECIPE_BATCH = 1
SCHEDULE = "cosine"
RUNS = tuple(RunPlan(name, "qdm", {**RECIPE, **change}, PAPER_EPOCHS, RECIPE_BATCH, SCHEDULE) for name, change in (
    ("qdm", {"hierarchy": True, "softmax": True, "horizon": 3}), ("qdm-no-hierarchy", {"hierarchy": False}),
    ("qdm-no-softmax", {"softmax": False}), ("qdm-horizon1", {"horizon": 1})))
ENSEMBLE = "qdm+ensemble"  # ACT-style temporal ensembling of the paper's model (Table I's ACT columns)
# Ours, not the paper's: fed its own last predicted pose instead of the measured one, which trails the commands at
# 70 Hz, and stopped at the demonstration's length (docs/results/qdm/attempt-13: 50/50 there, 11/50 fed the
# measured pose).
OWN_POSE = "qdm+input-ratio-0"
UNSEEN = ("lighting", "perturb", "noise", "obstacle")  # Fig. 3 (C)-(E) and the obstacle: no numbers in the paper

# The evaluations: Table I (Slow, Fast, Black BG; the ablations at 70 Hz) and the unseen environments.
TABLE_I = (
    Column("qdm", ("neutral",), SLOW, SLOW), Column("qdm", ("neutral", "black-bg"), FAST, FAST_FPS),
    Column(ENSEMBLE, ("neutral",), SLOW, SLOW), Column(ENSEMBLE, ("neutral", "black-bg"), FAST, FAST_FPS),
    Column(OWN_POSE, ("neutral",), FAST, FAST_FPS, hold_after_demo=True),
    *(Column(plan.name, ("neutral",), FAST, FAST_FPS) for plan in RUNS[1:]),
    *(Column(name, ("neutral",), SLOW, SLOW) for name in REFERENCES),
    *(Column(name, ("neutral", "black-bg"), FAST, FAST_FPS) for name in REFERENCES),
)
UNSEEN_TABLE = tuple(Column(name, UNSEEN, FAST, FAST_FPS) for name in ("qdm", ENSEMBLE, *REFERENCES))
QUICK_TABLE_I = tuple(replace(c, conditions=("neutral",)) for c in TABLE_I if c.command_hz == FAST)

# Paper 000, Table I [%] per position (real robot, 10 trials each).
PAPER_TABLE_I = {
    "QDM-RNN Slow (10Hz)": ({"A": 90, "B": 90, "C": 100, "D": 100, "E": 100, "Ave.": 96}, ("qdm", ("neutral",), SLOW)),
    "QDM-RNN Fast (70Hz)": ({"A": 90, "B": 100, "C": 90, "D": 90, "E": 100, "Ave.": 94}, ("qdm", ("neutral",), FAST)),
    "QDM-RNN Black BG": ({"A": 90, "B": 70, "C": 100, "D": 100, "E": 100, "Ave.": 92}, ("qdm", ("black-bg",), FAST)),
    "ACT Slow (10Hz)": ({"A": 60, "B": 100, "C": 80, "D": 50, "E": 60, "Ave.": 70}, (ENSEMBLE, ("neutral",), SLOW)),
    "ACT Fast (70Hz)": ({"A": 70, "B": 80, "C": 90, "D": 70, "E": 50, "Ave.": 72}, (ENSEMBLE, ("neutral",), FAST)),
    "ACT Black BG": ({"A": 0, "B": 0, "C": 0, "D": 0, "E": 0, "Ave.": 0}, (ENSEMBLE, ("black-bg",), FAST)),
    "w/o Hierarchical RNN": ({"A": 70, "B": 80, "C": 30, "D": 90, "E": 40, "Ave.": 62},
                             ("qdm-no-hierarchy", ("neutral",), FAST)),
    "w/o Softmax Transformation": ({"A": 100, "B": 70, "C": 10, "D": 100, "E": 90, "Ave.": 74},
                                   ("qdm-no-softmax", ("neutral",), FAST)),
    "w/o multi-timestep Prediction": ({"A": 0, "B": 0, "C": 0, "D": 0, "E": 0, "Ave.": 0},
                                      ("qdm-horizon1", ("neutral",), FAST)),
}
PAPER_NOTES = """Paper 000 ran a real robot with one human demonstration per position; ACT is a separate
transformer model there, here the ACT columns stand beside our model with ACT's temporal ensembling. Table III:
mean task time in high-speed mode 8.5 s (QDM-RNN), 9.4 s (ACT). The unseen environments (lighting, perturbation,
visual noise, obstacle) are shown in Fig. 3 without success rates."""


def recipes(runs: dict[str, Path], data: Path) -> dict[str, ControllerRecipe]:
    named = {name: ControllerRecipe(run=run, model="qdm", weights="last", label=name) for name, run in runs.items()}
    named[ENSEMBLE] = ControllerRecipe(run=runs["qdm"], model="qdm", ensemble=True, weights="last", label=ENSEMBLE)
    named[OWN_POSE] = ControllerRecipe(run=runs["qdm"], model="qdm", weights="last", input_ratio=0.0)
    return {**named, **reference_recipes(data)}


def reproduce_qdm(options: ReproduceOptions, say: Say = print) -> Path:
    """Record, train and evaluate paper 000's experiment into `options.out`; returns the report's path."""
    stages = Stages()
    open_out(options)
    data = options.out / "data" / "stack"
    with stages.stage("record"):
        scripted_dataset(data, "stack", 1, TRAINING_POSITIONS, say)
    epochs = options.epochs_asked(QUICK_EPOCHS, PAPER_EPOCHS)
    runs = {}
    with stages.stage("train"):
        for plan in RUNS:
            runs[plan.name] = train_run(plan, data, options, epochs or 0, say)
    trials = options.trials_per_cell(1, PAPER_TRIALS)
    positions = QUICK_POSITIONS if options.quick else POSITIONS
    tables = {"Table I: success rate of the stacking task [%]": QUICK_TABLE_I if options.quick else TABLE_I}
    if not options.quick:
        tables["Unseen environments at 70 Hz (paper 000, Fig. 3) [%]"] = UNSEEN_TABLE
    named = recipes(runs, data)
    results = {}
    with stages.stage("evaluate"):
        for title, columns in tables.items():
            results[title] = evaluate_columns("stack", columns, named, positions, trials, options, say)
    sections = [f"# Reproduction of paper 000 (QDM-RNN){' --quick' if options.quick else ''}\n",
                f"Data: one scripted demonstration at each of {', '.join(TRAINING_POSITIONS)} ({data.name}); "
                f"trials at {', '.join(positions)}, {trials} per cell, seeds 0..{trials - 1}.\n",
                "## Training\n", training_table(RUNS, runs, epochs)]
    for title, table in results.items():
        sections += [f"## {title}\n", to_markdown(table)]
    paper_columns = [PaperColumn(label, rates, ours) for label, (rates, ours) in PAPER_TABLE_I.items()]
    first = next(iter(tables))
    sections += ["## The paper's numbers beside ours (Table I)\n", "### QDM-RNN and ACT\n",
                 beside_paper(results[first], paper_columns[:6], POSITIONS), "### Ablations at 70 Hz\n",
                 beside_paper(results[first], paper_columns[6:], POSITIONS), PAPER_NOTES + "\n",
                 "## Pictures\n", picture_links(options.out, [c for cs in tables.values() for c in cs]),
                 stages.line() + "\n"]
    return write_report(options.out, sections)
