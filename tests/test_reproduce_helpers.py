"""The pure parts of `dpl reproduce`: what to record, epochs reached, the report's tables, reuse checks."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from train.eval import reproduce_qdm
from train.eval.errors import EvalError
from train.eval.reproduce import (
    Column,
    ReproduceOptions,
    RunPlan,
    eval_dir,
    missing_positions,
    open_out,
    train_run,
)
from train.eval.reproduce_report import (
    PaperColumn,
    Stages,
    beside_paper,
    picture_links,
    training_summary,
    training_table,
)
from train.eval.trial import TrialResult, TrialSpec
from train.run_dir import write_run_files


def _trial(controller: str, position: str, success: bool, condition: str = "neutral", hz: float = 70.0,
           task: str = "stack") -> TrialResult:
    spec = TrialSpec(task, position, condition, 0, hz, min(hz, 35.0))
    return TrialResult(spec, controller, success, 5.0 if success else None, 7.0, np.zeros((2, 3), np.float32))


def test_missing_positions_records_only_what_each_position_lacks():
    assert missing_positions([], 2, ("A", "C", "E")) == ["A", "A", "C", "C", "E", "E"]
    assert missing_positions(["A", "C", "A", "E", "C"], 2, ("A", "C", "E")) == ["E"]
    assert missing_positions(["A", "C", "E", "A"], 1, ("A", "C", "E")) == []


def test_training_summary_counts_metric_rows_and_reads_the_last_training_loss():
    text = "epoch,train_loss,train_pose,seconds\n1,7.5,7.4,3.1\n2,6.25,6.2,3.0\n3,5.5,5.4,3.2\n"
    summary = training_summary(text)
    assert summary.epochs == 3 and summary.last_loss == pytest.approx(5.5)
    assert training_summary("").epochs == 0
    assert training_summary("epoch,trajectory_error_rad\n1,0.04\n").last_loss is None  # promp: no train_loss


def test_training_table_shows_epochs_reached_beside_the_papers(tmp_path: Path):
    run = tmp_path / "qdm"
    run.mkdir()
    (run / "metrics.csv").write_text("epoch,train_loss\n1,8.0\n2,7.25\n")
    table = training_table([RunPlan("qdm", "qdm", {"horizon": 1}, 10_000)], {"qdm": run}, 5)
    assert "| qdm | horizon=1 | 2 | 5 | 10000 | 7.25 |" in table
    promp = tmp_path / "promp"
    promp.mkdir()
    (promp / "metrics.csv").write_text("epoch,trajectory_error_rad\n1,0.04\n")
    table = training_table([RunPlan("promp", "promp", {}, None)], {"promp": promp}, None)
    assert "| promp | the paper's | fitted (closed form) | – | – | – |" in table  # no epochs


def test_beside_paper_puts_our_rate_and_counts_next_to_the_papers():
    results = [_trial("qdm", "C", True), _trial("qdm", "C", False), _trial("qdm", "D", True),
               _trial("qdm", "D", True, condition="black-bg")]
    paper = [PaperColumn("QDM-RNN Fast (70Hz)", {"A": 90, "C": 90, "D": 90, "Ave.": 94}, ("qdm", ("neutral",), 70.0))]
    table = beside_paper(results, paper, ("A", "C", "D"))
    assert "| A | 90 |  |" in table  # not evaluated: blank
    assert "| C | 90 | 50 (1/2) |" in table
    assert "| D | 90 | 100 (1/1) |" in table  # the black-bg trial is another column
    assert "| Ave. | 94 | 67 (2/3) |" in table


def test_beside_paper_pools_both_moving_directions_into_one_column():
    results = [_trial("model-6", "A", True, "move-A-E", 10.0, "towel"),
               _trial("model-6", "E", False, "move-E-A", 10.0, "towel")]
    paper = [PaperColumn("model 6", {"A→E": 75, "E→A": 65, "Ave.": 70}, ("model-6", ("move-A-E", "move-E-A"), 10.0))]
    table = beside_paper(results, paper, ("A→E", "E→A"))
    assert "| A→E | 75 | 100 (1/1) |" in table and "| E→A | 65 | 0 (0/1) |" in table
    assert "| Ave. | 70 | 50 (1/2) |" in table


def test_an_existing_out_is_refused_without_resume(tmp_path: Path):
    with pytest.raises(EvalError, match="exists already"):
        open_out(ReproduceOptions(out=tmp_path))
    open_out(ReproduceOptions(out=tmp_path, no_train=True))  # --no-train implies reuse
    with pytest.raises(EvalError, match="--epochs must be >= 1"):
        ReproduceOptions(out=tmp_path, epochs=0)


def _hand_trained(run: Path, config: dict, best: bool = True) -> None:
    write_run_files(run, "qdm", config, {"epochs": 10_000}, {})
    (run / "metrics.csv").write_text("epoch,train_loss\n1,8.0\n")
    (run / "snap").mkdir()  # the lead's snapshot folder: must not matter
    if best:
        (run / "best.pt").write_bytes(b"")


def test_no_train_takes_a_hand_trained_run_whose_config_matches_its_name(tmp_path: Path):
    plan = RunPlan("qdm-horizon1", "qdm", {"horizon": 1}, 10_000)
    options = ReproduceOptions(out=tmp_path, no_train=True)
    _hand_trained(tmp_path / "runs" / "qdm-horizon1", {"horizon": 1, "hierarchy": True})
    (tmp_path / "runs" / "qdm-horizon1.log").write_text("training ...")

    def never(run: Path, resume: bool) -> None:
        raise AssertionError("--no-train trained")

    assert train_run(plan, tmp_path, options, 0, lambda _: None, never) == tmp_path / "runs" / "qdm-horizon1"
    wrong = RunPlan("qdm-horizon1", "qdm", {"horizon": 3}, 10_000)
    with pytest.raises(EvalError, match="horizon = 1, but qdm-horizon1 needs 3"):
        train_run(wrong, tmp_path, options, 0, lambda _: None, never)


def test_a_hand_trained_run_must_have_the_plans_batch_size(tmp_path: Path):
    plan = RunPlan("qdm", "qdm", {"horizon": 3}, 10_000, batch_size=1)
    options = ReproduceOptions(out=tmp_path, no_train=True)
    run = tmp_path / "runs" / "qdm"
    write_run_files(run, "qdm", {"horizon": 3}, {"epochs": 10_000, "batch_size": 8}, {})
    (run / "best.pt").write_bytes(b"")
    with pytest.raises(EvalError, match="batch_size = 8, but qdm needs 1"):
        train_run(plan, tmp_path, options, 0, lambda _: None, lambda run, resume: None)
    write_run_files(run, "qdm", {"horizon": 3}, {"epochs": 10_000, "batch_size": 1}, {})
    assert train_run(plan, tmp_path, options, 0, lambda _: None, lambda run, resume: None) == run
    (run / "metrics.csv").write_text("epoch,train_loss\n1,8.0\n")
    assert "| qdm | horizon=3, batch_size=1 | 1 |" in training_table([plan], {"qdm": run}, None)


def test_the_qdm_ablations_each_change_one_flag_of_the_models_recipe():
    model, *ablations = reproduce_qdm.RUNS
    assert model.config["sigma_bins"] == 500.0 and model.config["pose_noise"] > 0  # attempt 13's, not the defaults
    assert model.config["shift_m"] == 0.1 and model.lr_schedule == "cosine"
    for plan in ablations:
        changed = {k for k in model.config if plan.config.get(k, model.config[k]) != model.config[k]}
        assert len(changed) == 1 and plan.batch_size == model.batch_size == 1, plan.name
        assert plan.lr_schedule == model.lr_schedule, plan.name


def test_a_hand_trained_run_must_have_the_plans_learning_rate_schedule(tmp_path: Path):
    plan = RunPlan("qdm", "qdm", {"horizon": 3}, 10_000, lr_schedule="cosine")
    options = ReproduceOptions(out=tmp_path, no_train=True)
    run = tmp_path / "runs" / "qdm"
    _hand_trained(run, {"horizon": 3})  # no lr_schedule stored: a run from before schedules, at a constant rate
    with pytest.raises(EvalError, match="lr_schedule = 'constant', but qdm needs 'cosine'"):
        train_run(plan, tmp_path, options, 0, lambda _: None, lambda run, resume: None)
    write_run_files(run, "qdm", {"horizon": 3}, {"epochs": 10_000, "lr_schedule": "cosine"}, {})
    assert train_run(plan, tmp_path, options, 0, lambda _: None, lambda run, resume: None) == run
    (run / "metrics.csv").write_text("epoch,train_loss\n1,8.0\n")
    assert "| qdm | horizon=3, lr_schedule=cosine | 1 |" in training_table([plan], {"qdm": run}, None)


def test_resume_continues_a_checkpointed_run_and_refuses_one_without_a_checkpoint(tmp_path: Path):
    plan = RunPlan("qdm", "qdm", {"horizon": 3}, 10_000)
    run = tmp_path / "runs" / "qdm"
    _hand_trained(run, {"horizon": 3})
    calls = []
    options = ReproduceOptions(out=tmp_path, resume=True)
    with pytest.raises(EvalError, match="without a checkpoint.pt"):
        train_run(plan, tmp_path, options, 5, lambda _: None, lambda r, resume: calls.append(resume))
    (run / "checkpoint.pt").write_bytes(b"")
    train_run(plan, tmp_path, options, 5, lambda _: None, lambda r, resume: calls.append(resume))
    assert calls == [True]
    fresh = RunPlan("qdm-no-softmax", "qdm", {"softmax": False}, 10_000)
    train_run(fresh, tmp_path, options, 5, lambda _: None, lambda r, resume: calls.append(resume))
    assert calls == [True, False]


def test_picture_links_are_relative_to_out_and_only_name_drawn_pictures(tmp_path: Path):
    column = Column("qdm", ("neutral", "black-bg"), 70.0, 35.0)
    folder = eval_dir(tmp_path, column)
    folder.mkdir(parents=True)
    (folder / "trajectories.png").write_bytes(b"png")
    links = picture_links(tmp_path, [column, Column("none", ("neutral",), 70.0, 35.0)])
    assert links == ("- qdm at 70 Hz (neutral, black-bg): "
                     "[trajectories](eval/qdm-70hz-neutral+black-bg/trajectories.png)\n")


def test_a_held_column_has_its_own_folder_and_the_name_evaluate_gives_its_results(tmp_path: Path):
    held = Column("qdm+input-ratio-0", ("neutral",), 70.0, 35.0, hold_after_demo=True)
    assert held.name == "qdm+input-ratio-0+hold" and Column("qdm", ("neutral",), 70.0, 35.0).name == "qdm"
    assert eval_dir(tmp_path, held) == tmp_path / "eval" / "qdm+input-ratio-0+hold-70hz-neutral"
    assert reproduce_qdm.recipes({"qdm": tmp_path}, tmp_path)["qdm+input-ratio-0"].input_ratio == 0.0


def test_stages_line_names_every_stage_and_the_total():
    stages = Stages({"record": 37.0, "train": 150.0})
    assert stages.line() == "Wall time: record 37 s, train 2.5 min; total 3.1 min."
