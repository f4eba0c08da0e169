"""`dpl reproduce ssarnn`: paper 001 (Stochastic SARNN) from nothing into OUT/REPORT.md.

Ten scripted towel grasps at each of A, C and E (paper 001, Sec. IV-A), the
stereo overlap calibrated into the manifest (`dpl calibrate-stereo`), models
1 to 6 of Table I trained on them, then closed-loop trials at 10 Hz: the
static towel at A-E (B and D untrained; Table II) and the towel moved during
the reach from A to E and from E to A (Table III), beside the references.
"""

from __future__ import annotations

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
from train.ssarnn_cli import TABLE_I, resolve_table_row

TRAINING_POSITIONS = ("A", "C", "E")
POSITIONS = ("A", "B", "C", "D", "E")
PAPER_EPISODES = 10  # per training position, paper 001, Sec. IV-A
PAPER_EPOCHS = 4000  # paper 001, Sec. IV-B
PAPER_TRIALS = 20  # paper 001, Sec. V-A: 20 per position (static) and per direction (moving)
QUICK_EPISODES, QUICK_EPOCHS = 1, 2
QUICK_POSITIONS = ("C", "D")
HZ = 10.0  # commands and camera, paper 001, Sec. IV-A
MOVING = ("move-A-E", "move-E-A")

RUNS = tuple(RunPlan(f"model-{n}", "ssarnn", resolve_table_row(n, None, None, None), PAPER_EPOCHS) for n in TABLE_I)
CONTROLLERS = (*(plan.name for plan in RUNS), *REFERENCES)
STATIC = tuple(Column(name, ("neutral",), HZ, HZ) for name in CONTROLLERS)
DYNAMIC = tuple(Column(name, MOVING, HZ, HZ) for name in CONTROLLERS)

# Paper 001, Table II (successes of 20 per position, static) and Table III (of 20 per direction, moving).
PAPER_STATIC = {1: (18, 19, 19, 18, 12), 2: (2, 1, 0, 1, 3), 3: (0, 0, 0, 0, 0), 4: (0, 0, 0, 0, 0),
                5: (16, 18, 15, 15, 13), 6: (17, 19, 19, 18, 12)}
PAPER_STATIC_RATE = {1: 86, 2: 7, 3: 0, 4: 0, 5: 77, 6: 86}
PAPER_MOVING = {1: (5, 1), 2: (0, 3), 3: (0, 0), 4: (0, 0), 5: (7, 0), 6: (15, 13)}
PAPER_MOVING_RATE = {1: 15.0, 2: 7.5, 3: 0.0, 4: 0.0, 5: 17.5, 6: 70.0}
PAPER_NOTES = """Paper 001 ran a real humanoid (AIREC-Basic, ZED 2 stereo head) on a real towel with 30 teleoperated
demonstrations; it reports models 3 and 4 as 0 successes in both conditions (Table III lists no trials for
them)."""


def paper_columns() -> tuple[list[PaperColumn], list[PaperColumn]]:
    """Tables II and III as [%] per row, each beside our column of the same model."""
    static = [PaperColumn(f"model {n}", {**{p: 100 * k / PAPER_TRIALS for p, k in zip(POSITIONS, counts,
                                                                                       strict=True)},
                                         "Ave.": PAPER_STATIC_RATE[n]}, (f"model-{n}", ("neutral",), HZ))
              for n, counts in PAPER_STATIC.items()]
    moving = [PaperColumn(f"model {n}", {"A→E": 100 * a_e / PAPER_TRIALS, "E→A": 100 * e_a / PAPER_TRIALS,
                                         "Ave.": PAPER_MOVING_RATE[n]}, (f"model-{n}", MOVING, HZ))
              for n, (a_e, e_a) in PAPER_MOVING.items()]
    return static, moving


def calibrate(data: Path, recorded: bool, say: Say) -> None:
    """The stereo overlap into the manifest, as `dpl calibrate-stereo` does (again when episodes were added)."""
    from augment.stereo import calibrate_stereo, store_stereo
    from dpl_data.dataset import open_dataset

    dataset = open_dataset(data)
    if not recorded and (dataset.manifest.get("stereo") or {}).get("overlap_px") is not None:
        return
    calibration = calibrate_stereo(dataset)
    store_stereo(dataset, calibration)
    say(f"stereo overlap {calibration.overlap_px} of {calibration.width_px} columns, stored in {data}")


def reproduce_ssarnn(options: ReproduceOptions, say: Say = print) -> Path:
    """Record, calibrate, train and evaluate paper 001's experiment into `options.out`; returns the report."""
    stages = Stages()
    open_out(options)
    data = options.out / "data" / "towel"
    episodes = QUICK_EPISODES if options.quick else PAPER_EPISODES
    with stages.stage("record"):
        recorded = scripted_dataset(data, "towel", episodes, TRAINING_POSITIONS, say)
        calibrate(data, recorded, say)
    epochs = options.epochs_asked(QUICK_EPOCHS, PAPER_EPOCHS)
    runs = {}
    with stages.stage("train"):
        for plan in RUNS:
            runs[plan.name] = train_run(plan, data, options, epochs or 0, say)
    trials = options.trials_per_cell(1, PAPER_TRIALS)
    positions = QUICK_POSITIONS if options.quick else POSITIONS
    named = {name: ControllerRecipe(run=run, model="ssarnn", label=name) for name, run in runs.items()}
    named.update(reference_recipes(data))
    with stages.stage("evaluate"):
        static = evaluate_columns("towel", STATIC, named, positions, trials, options, say)
        moving = evaluate_columns("towel", DYNAMIC, named, positions, trials, options, say)
    paper_static, paper_moving = paper_columns()
    sections = [f"# Reproduction of paper 001 (Stochastic SARNN){' --quick' if options.quick else ''}\n",
                f"Data: scripted grasps at each of {', '.join(TRAINING_POSITIONS)}: {episodes}; commands and camera "
                f"at {HZ:g} Hz; trials per cell: {trials}, seeds 0..{trials - 1}.\n",
                "## Training (models of Table I)\n", training_table(RUNS, runs, epochs),
                "## Static towel (Table II) [%]\n", to_markdown(static),
                "## Moving towel (Table III) [%]\n", to_markdown(moving),
                "## The paper's numbers beside ours\n", "### Table II, static\n",
                beside_paper(static, paper_static, POSITIONS), "### Table III, moving\n",
                beside_paper(moving, paper_moving, ("A→E", "E→A")), PAPER_NOTES + "\n",
                "## Pictures\n", picture_links(options.out, [*STATIC, *DYNAMIC]), stages.line() + "\n"]
    return write_report(options.out, sections)

