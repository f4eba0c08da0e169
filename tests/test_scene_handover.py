"""The handover scene of paper 002: protocol, human model, expert, perturbations, errors."""

from __future__ import annotations

import numpy as np
import pytest

from dpl_data.errors import SceneError
from teleop.scenes import Command, make_scene
from teleop.scenes.handover import HANDOVER_TOLERANCE_M, HandoverScene
from teleop.scenes.handover_expert import HOLD_S
from teleop.scenes.rollout import expert_episode


@pytest.fixture(scope="module")
def scene() -> HandoverScene:
    with make_scene("handover") as built:
        yield built


def run_expert(scene: HandoverScene, position: str | float, seed: int, speed: float | None = None,
               images: bool = False, steps: int | None = None, on_step=None) -> np.ndarray:
    """The standard episode loop; returns the measured joints (T, 7)."""
    return np.array([frame.obs["obs/joints"] for frame in expert_episode(
        scene, position, seed, images=images, frames=steps, on_step=on_step, speed=speed)])


def test_scene_declares_baxter_arm_three_tasks_and_50_hz(scene: HandoverScene) -> None:
    assert scene.joint_names == ("s0", "s1", "e0", "e1", "w0", "w1", "w2")
    assert list(scene.positions) == ["1", "2", "3"]
    assert scene.positions["1"] > 0 and scene.positions["2"] > 0 > scene.positions["3"]
    assert scene.default_rate_hz == 50.0
    assert scene.cameras["scene"].store == (96, 128)


@pytest.mark.parametrize("position", ["1", "2", "3"])
def test_reset_gives_every_stream_with_its_shape_and_dtype(scene: HandoverScene, position: str) -> None:
    obs = scene.reset(position, seed=4)
    shapes = {"obs/joints": (7,), "obs/gripper": (1,), "obs/ee_pos": (3,), "obs/human/palm": (3,),
              "obs/human/elbow": (3,), "obs/images/scene": (96, 128, 3)}
    assert {key: value.shape for key, value in obs.items()} == shapes
    assert obs["obs/images/scene"].dtype == np.uint8
    assert all(obs[key].dtype == np.float32 for key in shapes if key != "obs/images/scene")
    assert obs["obs/gripper"][0] == pytest.approx(1.0, abs=0.05)  # closed on the baton
    assert obs["obs/human/palm"][1] > 0.1  # every reach starts on the robot's left
    assert scene.params()["position"] == position


def test_task_three_ends_on_the_robots_right_and_one_and_two_on_its_left(scene: HandoverScene) -> None:
    ends = {}
    for task in "123":
        scene.reset(task, seed=0)
        ends[task] = scene.reach.end
    assert ends["1"][1] > 0.2 and ends["2"][1] > 0.0 and ends["3"][1] < -0.05
    assert ends["2"][2] > ends["1"][2] + 0.1  # task 2 is the high one


def test_free_lateral_position_at_a_tasks_y_matches_that_task(scene: HandoverScene) -> None:
    scene.reset("2", seed=8)
    labelled = scene.reach.end
    scene.reset(scene.positions["2"], seed=8)
    assert scene.position_label == ""
    np.testing.assert_allclose(scene.reach.end, labelled)


def test_human_elbow_keeps_the_persons_segment_lengths_and_palm_stops_at_handover(scene: HandoverScene) -> None:
    scene.reset("3", seed=2)
    body = scene.body
    for t in np.linspace(0.0, scene.handover_time(), 12):
        palm = scene.reach.palm(t)
        elbow = body.elbow(palm)
        assert np.linalg.norm(elbow - body.shoulder) == pytest.approx(body.upper_arm_m, abs=1e-6)
        assert np.linalg.norm(palm - elbow) == pytest.approx(body.forearm_m, abs=1e-6)
    t_h = scene.handover_time()
    assert np.linalg.norm(scene.reach.palm(t_h) - scene.reach.palm(t_h - 0.02)) < 1e-4  # at rest
    assert np.linalg.norm(scene.reach.palm(t_h / 2 + 0.5) - scene.reach.palm(t_h / 2 + 0.48)) > 1e-3  # moving


def test_speed_scales_the_humans_timing_and_is_recorded(scene: HandoverScene) -> None:
    scene.reset("1", seed=5, speed=1.0)
    normal = scene.handover_time()
    scene.reset("1", seed=5, speed=0.5)
    assert scene.handover_time() == pytest.approx(2.0 * normal)
    assert scene.params()["speed"] == 0.5
    expert = scene.expert()
    assert expert.steps / expert.rate_hz >= scene.handover_time() + HOLD_S - 0.02


def test_random_speed_setting_draws_a_speed_per_trial_in_range() -> None:
    with HandoverScene(speed=None) as random_speed:
        speeds = set()
        for seed in range(4):
            random_speed.reset("2", seed)
            speeds.add(random_speed.speed)
            assert 0.4 <= random_speed.speed <= 1.6
        assert len(speeds) == 4
        assert random_speed.params()["speed_setting"] == "random"


def test_expert_episode_at_speed_one_lasts_about_130_steps(scene: HandoverScene) -> None:
    lengths = []
    for seed in range(5):
        scene.reset("2", seed)
        lengths.append(scene.expert().steps)
    assert 120 <= min(lengths) and max(lengths) <= 140  # paper 002: ~130 steps at 50 Hz


@pytest.mark.parametrize("position", ["1", "2", "3"])
def test_expert_hands_over_within_tolerance_with_the_baton_held(scene: HandoverScene, position: str) -> None:
    joints = run_expert(scene, position, seed=11)
    assert scene.success()
    assert scene.failure() == ""
    assert scene.handover_distance() < HANDOVER_TOLERANCE_M
    assert np.abs(np.diff(joints, axis=0)).max() < 0.1  # smooth: under 5 rad/s at 50 Hz
    baton = scene.data.xpos[scene.model.body("baton").id]
    assert np.linalg.norm(baton - scene.data.site_xpos[scene.model.site("ee").id]) < 0.015


def test_success_is_false_and_distance_unknown_before_the_palm_stops(scene: HandoverScene) -> None:
    run_expert(scene, "1", seed=3, steps=60)
    assert scene.time < scene.handover_time()
    assert scene.handover_distance() is None
    assert not scene.success()
    assert scene.failure() == "no handover yet: the palm has not stopped"


def test_holding_still_fails_the_handover(scene: HandoverScene) -> None:
    obs = scene.reset("3", seed=1)
    for _ in range(int(np.ceil((scene.handover_time() + 0.1) * 50))):
        scene.command(Command(joints=obs["obs/joints"]))
        scene.advance(0.02)
    assert scene.handover_distance() > 0.3
    assert not scene.success()
    assert scene.failure() == (f"hand too far: {100 * scene.handover_distance():.1f} cm from the palm "
                               "when it stopped (limit 10)")


def test_same_seed_and_commands_give_the_same_trajectory(scene: HandoverScene) -> None:
    first = run_expert(scene, "3", seed=21, steps=50)
    second = run_expert(scene, "3", seed=21, steps=50)
    other = run_expert(scene, "3", seed=22, steps=50)
    np.testing.assert_array_equal(first, second)
    assert np.abs(first - other).max() > 1e-3


def test_ee_pos_command_brings_the_hand_to_the_target(scene: HandoverScene) -> None:
    scene.reset("2", seed=0)
    target = np.array([0.72, 0.20, 1.10])
    for _ in range(60):
        scene.command(Command(ee_pos=target, gripper=1.0))
        scene.advance(0.02)
    assert np.linalg.norm(scene.observe(images=False)["obs/ee_pos"] - target) < 0.01


def test_move_object_retargets_the_reach_and_the_expert_follows(scene: HandoverScene) -> None:
    scene.reset("1", seed=6)
    mid = scene.reach.onset_s + 0.5 * (scene.handover_time() - scene.reach.onset_s)
    mid_step = int(mid * 50)

    def retarget(step: int) -> None:
        if step == mid_step:
            scene.perturb("move_object", task="3")

    run_expert(scene, "1", seed=6, on_step=retarget)
    assert scene.reach.end[1] < -0.05  # now ends on the robot's right
    assert scene.success()


def test_obstacle_on_the_path_collides_with_the_arm(scene: HandoverScene) -> None:
    obstacle = scene.model.geom("obstacle").id
    hits = []

    def count(step: int) -> None:
        if step == 0:
            scene.perturb("obstacle")
        hits.append(sum(obstacle in (c.geom1, c.geom2) for c in scene.data.contact[: scene.data.ncon]))

    run_expert(scene, "1", seed=2, on_step=count)
    assert sum(hits) > 0
    assert scene.model.geom_rgba[obstacle, 3] == 1.0
    scene.reset("1", seed=2)
    assert scene.model.geom_rgba[obstacle, 3] == 0.0 and scene.model.geom_pos[obstacle, 2] < -1


def test_black_background_and_dim_light_change_the_image(scene: HandoverScene) -> None:
    plain = scene.reset("2", seed=0)["obs/images/scene"].astype(float).mean()
    scene.perturb("background", rgb=(0.0, 0.0, 0.0))
    black = scene.render("scene").astype(float).mean()
    scene.reset("2", seed=0)
    scene.perturb("lighting", scale=0.3)
    dim = scene.render("scene").astype(float).mean()
    assert black < plain - 30
    assert dim < plain - 20


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda s: s.reset("4", 0), "positions: 1, 2, 3"),
        (lambda s: s.reset(0.9, 0), "lateral position"),
        (lambda s: s.reset("1", 0, speed=2.0), "speed must lie in"),
        (lambda s: s.command(Command(joints=np.zeros(6))), "needs 7 values"),
        (lambda s: s.perturb("move_object"), "task="),
        (lambda s: s.perturb("move_object", task="9"), "positions: 1, 2, 3"),
        (lambda s: s.perturb("obstacle", size=(0.1, -0.1, 0.1)), "obstacle size"),
        (lambda s: s.perturb("wind"), "choose from"),
    ],
)
def test_bad_input_raises_scene_error_naming_the_choices(scene: HandoverScene, call, message: str) -> None:
    scene.reset("1", 0)
    with pytest.raises(SceneError, match=message):
        call(scene)


def test_bad_constructor_speed_raises_scene_error() -> None:
    with pytest.raises(SceneError, match=r"\[0.4, 1.6\]"):
        HandoverScene(speed=3.0)


@pytest.mark.slow
@pytest.mark.parametrize("position", ["1", "2", "3"])
def test_expert_succeeds_in_95_percent_of_trials_across_speeds(scene: HandoverScene, position: str) -> None:
    speeds = np.linspace(0.4, 1.6, 21)
    outcomes = []
    for seed, speed in enumerate(speeds):
        run_expert(scene, position, seed=100 + seed, speed=float(speed))
        outcomes.append(scene.success())
    print(f"handover expert, task {position}: {sum(outcomes)}/{len(outcomes)}")
    assert np.mean(outcomes) >= 0.95, f"task {position}: {np.mean(outcomes):.2f}"


@pytest.mark.slow
@pytest.mark.parametrize(("start", "new"), [("1", "3"), ("3", "2"), ("2", "1")])
def test_expert_follows_a_mid_reach_retarget_in_90_percent_of_trials(scene: HandoverScene, start: str,
                                                                    new: str) -> None:
    outcomes = []
    for seed, speed in enumerate(np.linspace(0.4, 1.6, 20)):
        scene.reset(start, 200 + seed, speed=float(speed))
        fraction = 0.3 + 0.4 * (seed % 5) / 4  # retarget between 30 % and 70 % of the reach
        when = scene.reach.onset_s + fraction * (scene.handover_time() - scene.reach.onset_s)

        def retarget(step: int, when_step: int = int(round(when * 50))) -> None:
            if step == when_step:
                scene.perturb("move_object", task=new)

        run_expert(scene, start, seed=200 + seed, speed=float(speed), on_step=retarget)
        outcomes.append(scene.success())
    print(f"handover expert, retarget {start} -> {new}: {sum(outcomes)}/{len(outcomes)}")
    assert np.mean(outcomes) >= 0.90, f"{start} -> {new}: {np.mean(outcomes):.2f}"
