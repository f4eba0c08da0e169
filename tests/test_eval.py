"""Closed-loop evaluation: conditions, the trial clocks, the references, workers, tables and `dpl eval`.

Fast tests run the handover (about 1 s a trial); the long scenes are in test_eval_slow.py.
"""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from teleop.devices.script import ScriptDevice
from teleop.recorder import RecordConfig, record
from teleop.scenes import Command
from teleop.scenes.perturbations import PERTURBATIONS
from train.eval.baselines import (
    Demonstration,
    HoldStill,
    Replay,
    ScriptedExpert,
    mean_demonstration,
    nearest_demonstrations,
)
from train.eval.conditions import CONDITIONS, TABLES, condition_for
from train.eval.errors import EvalError
from train.eval.policy_controller import ENSEMBLE_M, PolicyController
from train.eval.runner import ControllerRecipe, run_trials
from train.eval.table import to_csv, to_markdown
from train.eval.trajectory_error import TIME_SCALES, offline_errors, trajectory_error
from train.eval.trial import TrialSpec, run_trial


@pytest.fixture(scope="module")
def handover_data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Three scripted handovers (tasks 1, 2, 3, seeds 0-2), numeric streams only."""
    out = tmp_path_factory.mktemp("eval") / "handover"
    record(RecordConfig(task="handover", dataset_dir=out, episodes=3, images=False), ScriptDevice())
    return out


def test_every_scene_has_every_condition_made_of_its_own_perturbations():
    for task, table in TABLES.items():
        assert set(table) == set(CONDITIONS), task
        for condition in table.values():
            for event in (*condition.at_reset, *condition.events):
                assert event.kind in PERTURBATIONS
    with pytest.raises(EvalError, match="conditions: neutral"):
        condition_for("towel", "rain")


def test_black_background_darkens_the_first_frame_and_perturb_retargets_the_reach(handover):
    neutral = run_trial(handover, HoldStill(), TrialSpec("handover", "1", "neutral", seed=1, command_hz=50))
    handover.reset("1", 1, images=True)
    bright = handover.render("scene").mean()
    for event in condition_for("handover", "black-bg").at_reset:
        handover.perturb(event.kind, **event.params)
    assert handover.render("scene").mean() < bright - 5
    moved = run_trial(handover, HoldStill(), TrialSpec("handover", "1", "perturb", seed=1, command_hz=50))
    end_neutral, end_moved = neutral.extras.get("palm_end"), moved.extras.get("palm_end")
    assert np.linalg.norm(np.subtract(end_moved, end_neutral)) > 0.1  # the palm went to task 2 instead of 1


def test_a_trial_depends_only_on_its_spec(handover):
    expert = ScriptedExpert()
    first = run_trial(handover, expert, TrialSpec("handover", "2", seed=3, command_hz=50))
    run_trial(handover, expert, TrialSpec("handover", "3", seed=5, command_hz=50))
    again = run_trial(handover, expert, TrialSpec("handover", "2", seed=3, command_hz=50))
    other = run_trial(handover, expert, TrialSpec("handover", "2", seed=4, command_hz=50))
    assert first.success and again.success
    np.testing.assert_array_equal(first.ee_path, again.ee_path)
    assert not np.array_equal(first.ee_path, other.ee_path)


def test_first_success_is_kept_when_the_criterion_is_lost_before_the_end(handover, monkeypatch):
    """A scene whose criterion holds at the 3rd and 4th checks only: the trial fails, its task time is None,
    and first_success_s is the 3rd check's time (checks come with the camera frames, here every 1/25 s)."""
    calls = []
    monkeypatch.setattr(handover, "success", lambda: calls.append(1) or len(calls) in (3, 4))
    result = run_trial(handover, HoldStill(), TrialSpec("handover", "1", seed=0, command_hz=50, camera_fps=25))
    assert not result.success and result.task_time_s is None
    assert result.first_success_s == pytest.approx(2 / 25 + 1 / 50)  # the check after the frame at t = 0.08 s
    monkeypatch.setattr(handover, "success", lambda: False)
    assert run_trial(handover, HoldStill(), TrialSpec("handover", "1", seed=0, command_hz=50)).first_success_s is None


def test_hold_after_demo_stops_asking_the_controller_when_the_demonstration_would_have_ended(handover):
    """At 50 Hz on a demonstration of D s the controller is asked for the first ceil(50 D) commands only; the
    trial still runs its 15 % slack with the robot holding its last command."""
    asked: list[float] = []
    expert = ScriptedExpert()
    act = expert.act
    expert.act = lambda obs, t, new_frame: asked.append(t) or act(obs, t, new_frame)
    spec = TrialSpec("handover", "1", seed=0, command_hz=50, hold_after_demo=True)
    held = run_trial(handover, expert, spec)
    demo_s = handover.expert().duration_s
    steps = len(held.ee_path) - 1
    assert len(asked) == int(np.ceil(demo_s * 50 - 1e-9)) < steps
    assert held.success  # the expert's handover is done within its own duration
    assert np.ptp(held.ee_path[-5:], axis=0).max() < 2e-3  # holding: the hand has come to rest
    asked.clear()
    run_trial(handover, expert, TrialSpec("handover", "1", seed=0, command_hz=50))
    assert len(asked) == steps


def test_dpl_eval_hold_after_demo_names_its_column(tmp_path):
    done = _dpl("eval", "--baseline", "expert", "--task", "handover", "--positions", "1", "--trials", "1",
                "--hold-after-demo", "--out", str(tmp_path / "eval"), cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert "| Pos. | expert+hold (neutral, 50 Hz) |" in done.stdout
    rows = list(csv.DictReader((tmp_path / "eval" / "results.csv").read_text().splitlines()))
    assert [(r["controller"], r["successes"]) for r in rows] == [("expert+hold", "1")]


def test_a_recipes_name_is_its_controllers_without_building_it(handover_data):
    for recipe in (ControllerRecipe(baseline="expert"), ControllerRecipe(baseline="replay-nearest", data=handover_data),
                   ControllerRecipe(baseline="none", label="idle")):
        assert recipe.name == recipe.build().name


class FramePolicy:
    """A fake policy of horizon 3 that records the frames it saw; row h of call n ends in 0.1 + 0.01 n + 0.001 h."""

    names = ["s0", "s1", "e0", "e1", "w0", "w1", "w2"]
    horizon = 3

    def __init__(self) -> None:
        self.calls: list[float] = []

    def reset(self) -> None:
        self.calls = []

    def step(self, obs):
        self.calls.append(float(obs["obs/images/scene"].mean()))
        n = len(self.calls)
        return np.array([[0.0, 0.0, 0.0, 1.6, 0.0, -1.4, 0.1 + 0.01 * n + 0.001 * h] for h in range(3)])


def test_frames_arrive_at_camera_fps_and_a_three_step_policy_infers_every_third_command(handover):
    controller = PolicyController(FramePolicy(), "lstm")
    controller.needs_images = True
    seen_new: list[bool] = []
    act = controller.act
    controller.act = lambda obs, t, new_frame: seen_new.append(new_frame) or act(obs, t, new_frame)
    result = run_trial(handover, controller, TrialSpec("handover", "1", seed=0, command_hz=60, camera_fps=20))
    steps = len(result.ee_path) - 1
    assert seen_new[:7] == [True, False, False, True, False, False, True]  # 60 Hz commands, 20 fps camera
    assert sum(seen_new) == -(-steps // 3)
    assert controller.inferences == -(-steps // 3)  # 60 / 3 = 20 inferences a second


def test_ensembling_sends_the_act_weighted_mean_of_every_prediction_for_that_step(handover):
    controller = PolicyController(FramePolicy(), "lstm", ensemble=True)
    controller.needs_images = True
    handover.reset("1", 0, images=True)
    controller.start(handover, TrialSpec("handover", "1"))
    obs = handover.observe(images=True)
    sent = [controller.act(obs, k / 50, True).joints[-1] for k in range(3)]
    assert controller.inferences == 3
    w = np.exp(-ENSEMBLE_M * np.arange(3))  # i = 0: the oldest prediction for that step
    assert sent[0] == pytest.approx(0.11)  # step 0: call 1, row 0
    assert sent[1] == pytest.approx((w[0] * 0.111 + w[1] * 0.12) / w[:2].sum())  # call 1 row 1, call 2 row 0
    assert sent[2] == pytest.approx((w[0] * 0.112 + w[1] * 0.121 + w[2] * 0.13) / w.sum())


def _demo(value: float, joints: float, gripper: list[float]) -> Demonstration:
    steps = len(gripper)
    return Demonstration("", value, np.full((steps, 2), joints), np.array(gripper, float), 10.0)


def test_replay_nearest_picks_the_demonstration_recorded_nearest_and_the_seed_breaks_ties():
    demos = [_demo(-0.1, 1.0, [0, 0]), _demo(0.0, 2.0, [0, 0]), _demo(0.0, 3.0, [0, 0]), _demo(0.1, 4.0, [0, 0])]
    assert [d.joints[0, 0] for d in nearest_demonstrations(demos, 0.03)] == [2.0, 3.0]
    assert [d.joints[0, 0] for d in nearest_demonstrations(demos, 0.08)] == [4.0]


def test_replay_mean_is_the_framewise_mean_with_the_gripper_closed_where_most_demonstrations_close():
    mean = mean_demonstration([_demo(0.0, 1.0, [0, 1, 1]), _demo(0.2, 3.0, [0, 0, 1]),
                               _demo(0.4, 5.0, [0, 0, 1])])
    np.testing.assert_allclose(mean.joints, np.full((3, 2), 3.0))
    np.testing.assert_array_equal(mean.gripper, [0, 0, 1])
    assert mean.position_value == pytest.approx(0.2)


def test_replay_plays_one_recorded_command_per_step_then_holds_the_last(handover):
    replay = Replay([_demo(0.38, 0.5, [0, 1])], "nearest")
    replay.demos[0].joints[1] = 0.7
    handover.reset("1", 0, images=False)
    replay.start(handover, TrialSpec("handover", "1"))
    commands = [replay.act({}, 0.0, True) for _ in range(3)]
    assert [c.joints[0] for c in commands] == [0.5, 0.7, 0.7]
    assert [c.gripper for c in commands] == [0.0, 1.0, 1.0]
    assert isinstance(commands[0], Command)


def test_doing_nothing_fails_every_handover_and_the_expert_succeeds(handover):
    for controller, expected in ((HoldStill(), False), (ScriptedExpert(), True)):
        for task in ("1", "2", "3"):
            result = run_trial(handover, controller, TrialSpec("handover", task, seed=7, command_hz=50))
            assert result.success is expected, (controller.name, task)
            assert (result.failure == "") is expected
            if expected:
                assert result.handover_distance_m < 0.10
                assert result.arrival_lead_s is not None and abs(result.arrival_lead_s) < 1.0


def test_two_spawned_workers_give_the_trials_of_one_process_in_order(handover_data):
    specs = [TrialSpec("handover", task, seed=s, command_hz=50) for task in ("1", "3") for s in (0, 1)]
    recipe = ControllerRecipe(baseline="replay-nearest", data=handover_data)
    alone = run_trials(recipe, specs, workers=1)
    pooled = run_trials(recipe, specs, workers=2)
    assert [r.spec for r in pooled] == specs
    for a, b in zip(alone, pooled, strict=True):
        assert a.success == b.success
        np.testing.assert_array_equal(a.ee_path, b.ee_path)


def test_success_table_has_a_column_per_controller_and_condition_and_an_average_row(handover_data):
    specs = [TrialSpec("handover", "1", seed=s, command_hz=50) for s in (0, 1)]
    specs += [TrialSpec("handover", "1", "move-A-E", seed=0, command_hz=50)]
    results = run_trials(ControllerRecipe(baseline="expert"), specs)
    results += run_trials(ControllerRecipe(baseline="none"), specs[:1])
    table = to_markdown(results)
    assert "| Pos. | expert (neutral, 50 Hz) | expert (move-A-E, 50 Hz) | none (neutral, 50 Hz) |" in table
    assert "| 1 | 100 (2/2) |  | 0 (0/1) |" in table
    assert "| 1→3 |  | 100 (1/1) |  |" in table
    assert "| Ave. | 100 (2/2) | 100 (1/1) | 0 (0/1) |" in table
    rows = list(csv.DictReader(to_csv(results).splitlines()))
    assert [(r["controller"], r["condition"], r["position"], r["successes"]) for r in rows] == [
        ("expert", "neutral", "1", "2"), ("expert", "move-A-E", "1→3", "1"), ("none", "neutral", "1", "0")]
    assert float(rows[0]["mean_task_time_s"]) == pytest.approx(np.mean([r.task_time_s for r in results[:2]]))
    assert [r["reached"] for r in rows] == ["2", "1", "0"]
    assert "at some check" not in table  # no trial lost its success: the section is left out
    assert results[-1].failure.startswith("hand too far: ")  # doing nothing leaves the hand at home
    assert "**Why the other trials failed (kind of failure, trials)**" in table
    assert "| 1 |  |  | hand too far 1 |" in table
    results[0].success, results[0].task_time_s = False, None  # as if the expert had undone it before the end
    table = to_markdown(results)
    assert "| 1 | 50 (1/2) |  | 0 (0/1) |" in table
    assert "**Trials that met the criterion at some check, kept or lost by the end (k/n)**" in table
    assert "| 1 | 2/2 |  | 0/1 |" in table
    assert "| 1 | no reason given 1 |  | hand too far 1 |" in table  # a result made without a scene's reason


def _dpl(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "dpl_data.cli", *args], cwd=cwd, capture_output=True,
                          text=True, timeout=300)


def test_dpl_eval_baseline_writes_the_table_and_bad_options_write_nothing(tmp_path, handover_data):
    out = tmp_path / "eval"
    done = _dpl("eval", "--baseline", "replay-nearest", "--data", str(handover_data), "--positions", "2",
                "--trials", "2", "--out", str(out), cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    rows = list(csv.DictReader((out / "results.csv").read_text().splitlines()))
    assert [(r["controller"], r["position"], r["trials"], r["command_hz"]) for r in rows] == [
        ("replay-nearest", "2", "2", "50")]
    assert (out / "trajectories.png").stat().st_size > 10_000
    for args, message in ((["--condition", "rain"], "unknown condition 'rain'"),
                          (["--positions", "Z"], "unknown position 'Z'"),
                          (["--baseline", "replay-mean"], "needs --data DIR"),
                          (["--baseline", "expert", "--task", "stack", "--data", str(handover_data)],
                           "a handover dataset, not stack")):
        if "--baseline" not in args:
            args = ["--baseline", "expert", "--task", "handover", *args]
        bad = _dpl("eval", *args, "--out", str(tmp_path / "bad"), cwd=tmp_path)
        assert bad.returncode == 2, (args, bad.stderr)
        assert message in bad.stderr and len(bad.stderr.strip().splitlines()) == 1, bad.stderr
        assert not (tmp_path / "bad").exists()


def test_trajectory_error_is_eq_3_the_mean_distance_after_resampling_to_100_points():
    t = np.linspace(0, 1, 40)[:, None]
    recorded = np.hstack([t, 2 * t])
    assert trajectory_error(recorded, recorded) == 0.0
    shifted = recorded + [0.3, 0.4]  # 0.5 apart at every point
    assert trajectory_error(recorded, shifted) == pytest.approx(0.5)
    longer = np.hstack([np.linspace(0, 1, 97)[:, None], 2 * np.linspace(0, 1, 97)[:, None]])
    assert trajectory_error(recorded, longer) == pytest.approx(0.0, abs=1e-12)  # same path, other length
    with_tail = np.vstack([shifted[:-3], np.full((3, 2), np.nan)])  # an LSTM's frames without a window
    assert trajectory_error(recorded, with_tail) == pytest.approx(0.5)


def test_offline_errors_at_seven_time_scales_are_zero_for_a_perfect_predictor_and_the_offset_for_a_biased_one(
        handover):
    rng = np.random.default_rng(0)
    episodes = []
    for _ in range(2):
        human = np.cumsum(rng.normal(0, 0.01, (60, 6)), axis=0)
        episodes.append((human, np.hstack([human, np.zeros((60, 1))])))
    rows = offline_errors({"perfect": lambda h: np.hstack([h, np.zeros((len(h), 1))]),
                           "biased": lambda h: np.hstack([h[:, :1] + 0.1, h[:, 1:], np.zeros((len(h), 1))])},
                          episodes, handover.forward_kinematics)
    assert [(r.method, r.scale) for r in rows][:7] == [("perfect", s) for s in TIME_SCALES]
    assert all(r.joint_rad[0] == pytest.approx(0.0, abs=1e-12) and r.ee_cm[0] < 1e-6 for r in rows[:7])
    assert all(r.joint_rad[0] == pytest.approx(0.1) and r.ee_cm[0] > 1.0 for r in rows[7:])  # s0 swings the arm
