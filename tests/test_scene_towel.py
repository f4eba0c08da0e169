"""The towel scene of paper 001: model, observations, commands, perturbations, expert."""

from __future__ import annotations

import json

import numpy as np
import pytest

from augment.stereo import match_pair
from dpl_data.errors import SceneError
from teleop.scenes import Command, make_scene
from teleop.scenes.rollout import expert_episode
from teleop.scenes.towel import BAR_CENTRE_Y_M, LIFT_CLEAR_M, POSITIONS_M, TowelScene

PAPER_OVERLAP_COLUMNS = 41  # paper 001, Sec. III-F


@pytest.fixture(scope="module")
def scene() -> TowelScene:
    built = make_scene("towel")
    yield built
    built.close()


def stereo_overlap_columns(left: np.ndarray, right: np.ndarray, min_columns: int = 16) -> int:
    """Paper 001's method (Fig. 2), as `dpl calibrate-stereo` runs it: horizontal shifts only."""
    return match_pair(left, right, min_columns, max_vertical_px=0).overlap_px


def run_expert(scene: TowelScene, position: str, seed: int, images: bool = False,
               move: str | None = None, steps: int | None = None) -> list[np.ndarray]:
    """The standard episode loop; returns the joint observations."""

    def start_moving(step: int) -> None:
        if move is not None and step == 0:
            scene.move_object(direction=move, start_s=2.0, duration_s=6.0)

    return [frame.obs["obs/joints"] for frame in expert_episode(scene, position, seed, images=images, frames=steps,
                                                                on_step=start_moving)]


def test_scene_has_eight_arm_joints_a_gripper_and_a_64px_stereo_pair(scene: TowelScene) -> None:
    assert len(scene.joint_names) == 8
    assert set(scene.cameras) == {"left", "right"}
    assert all(spec.render == (64, 64) and spec.store == (64, 64) for spec in scene.cameras.values())
    assert scene.default_rate_hz == 10.0
    info = scene.camera_info("left"), scene.camera_info("right")
    baseline = np.linalg.norm(np.subtract(info[0]["pos"], info[1]["pos"]))
    assert baseline == pytest.approx(0.12, abs=1e-6)


def test_positions_a_to_e_are_evenly_spaced_along_the_bar(scene: TowelScene) -> None:
    values = [POSITIONS_M[label] for label in "ABCDE"]
    assert list(scene.positions) == list("ABCDE")
    assert np.allclose(np.diff(values), values[1] - values[0]) and values[1] - values[0] > 0.05


@pytest.mark.parametrize("label", list("ABCDE"))
def test_reset_hangs_the_towel_at_the_position(scene: TowelScene, label: str) -> None:
    scene.reset(label, 0)
    edge = scene.towel_bottom_edge()
    assert scene.hanger_position == pytest.approx(POSITIONS_M[label])
    assert edge[1] == pytest.approx(BAR_CENTRE_Y_M - POSITIONS_M[label], abs=0.015)  # bar runs to the robot's -y
    assert 0.85 < edge[2] < 0.93  # 24 cm of cloth below the clip rail at 1.15 m
    assert not scene.success()
    assert scene.failure() == "nothing grasped: no cloth within 3.5 cm of the grasp point"


def test_observation_streams_have_episode_names_shapes_and_dtypes(scene: TowelScene) -> None:
    obs = scene.reset("C", 0)
    assert obs["obs/joints"].shape == (8,) and obs["obs/joints"].dtype == np.float32
    assert obs["obs/gripper"].shape == (1,) and obs["obs/gripper"][0] == pytest.approx(0.0, abs=0.02)
    assert obs["obs/ee_pos"].shape == (3,)
    for camera in ("left", "right"):
        image = obs[f"obs/images/{camera}"]
        assert image.shape == (64, 64, 3) and image.dtype == np.uint8 and image.std() > 10
    assert set(scene.observe(images=False)) == {"obs/joints", "obs/gripper", "obs/ee_pos"}


def test_stereo_views_share_41_columns_by_the_papers_mse_method(scene: TowelScene) -> None:
    obs = scene.reset("C", 0)
    overlap = stereo_overlap_columns(obs["obs/images/left"], obs["obs/images/right"])
    assert abs(overlap - PAPER_OVERLAP_COLUMNS) <= 3, overlap


def test_same_seed_and_commands_give_the_same_trajectory(scene: TowelScene) -> None:
    first = run_expert(scene, "B", 7, steps=40)
    towel_first = scene.towel_vertices()
    second = run_expert(scene, "B", 7, steps=40)
    assert np.array_equal(np.stack(first), np.stack(second))
    assert np.array_equal(towel_first, scene.towel_vertices())
    other = run_expert(scene, "B", 8, steps=40)
    assert not np.array_equal(np.stack(first), np.stack(other))  # the seed varies the demonstration


def test_joint_command_is_tracked_by_the_position_servos(scene: TowelScene) -> None:
    scene.reset("C", 0)
    target = scene.home_joints + np.array([0.2, -0.2, 0.1, 0.1, 0.3, -0.2, 0.2, 0.1])
    for _ in range(15):
        scene.command(Command(joints=target))
        scene.advance(0.1)
    assert np.max(np.abs(scene.observe(images=False)["obs/joints"] - target)) < 0.02


def test_ee_pos_command_reaches_the_point_by_inverse_kinematics(scene: TowelScene) -> None:
    scene.reset("C", 0)
    target = np.array([0.30, 0.15, 0.85])
    for _ in range(20):
        scene.command(Command(ee_pos=target, gripper=0.0))
        scene.advance(0.1)
    assert np.linalg.norm(scene.observe(images=False)["obs/ee_pos"] - target) < 0.005


def test_gripper_closes_fully_in_air_and_that_is_no_success(scene: TowelScene) -> None:
    scene.reset("C", 0)
    scene.command(Command(gripper=1.0))
    scene.advance(1.0)
    assert scene.observe(images=False)["obs/gripper"][0] > 0.95
    assert not scene.success()


def test_expert_pinches_the_towel_and_lifts_it_clear_at_c(scene: TowelScene) -> None:
    run_expert(scene, "C", 0, images=True)
    grasped = scene.grasped_vertices()
    assert scene.success()
    assert scene.failure() == ""
    assert grasped.size >= 2
    rise = scene.towel_vertices()[grasped, 2] - scene._rest_vertices[grasped, 2]
    assert rise.mean() > LIFT_CLEAR_M
    assert 0.7 < scene.observe(images=False)["obs/gripper"][0] < 0.99  # stopped by the cloth, not shut


def test_reaching_and_lifting_with_open_fingers_is_no_success(scene: TowelScene) -> None:
    obs = scene.reset("C", 0)
    expert = scene.expert()
    for k in range(expert.steps):
        command = expert.act(obs, k / expert.rate_hz)
        scene.command(Command(joints=command.joints, gripper=0.0))
        scene.advance(1 / expert.rate_hz)
        obs = scene.observe(images=False)
    assert obs["obs/ee_pos"][2] > scene._rest_vertices[:, 2].min() + 0.1  # the hand did rise past the edge
    assert not scene.success()
    assert scene.failure().split(":")[0] in ("nothing grasped", "not pinched", "not lifted clear")


def test_expert_follows_a_towel_moving_from_e_to_a(scene: TowelScene) -> None:
    run_expert(scene, "E", 5, move="E_to_A")
    assert scene.hanger_position == pytest.approx(POSITIONS_M["A"], abs=0.003)
    assert scene.success()


def test_move_object_carries_the_hanging_towel_from_a_to_e(scene: TowelScene) -> None:
    scene.reset("A", 0)
    start = scene.towel_bottom_edge()
    scene.move_object(direction="A_to_E", start_s=0.5, duration_s=2.0)
    scene.advance(0.4)
    assert scene.towel_bottom_edge()[1] == pytest.approx(start[1], abs=1e-3)  # waits for start_s
    scene.advance(3.6)
    end = scene.towel_bottom_edge()
    assert scene.hanger_position == pytest.approx(POSITIONS_M["E"], abs=0.003)
    assert start[1] - end[1] == pytest.approx(POSITIONS_M["E"] - POSITIONS_M["A"], abs=0.015)
    assert scene.params()["move_object"]["to_m"] == POSITIONS_M["E"]


def test_black_background_darkens_both_views(scene: TowelScene) -> None:
    before = scene.reset("C", 0)
    scene.perturb("background", rgb=(0.0, 0.0, 0.0))
    after = scene.observe(images=True)
    for camera in ("left", "right"):
        key = f"obs/images/{camera}"
        assert after[key].mean() < before[key].mean() - 40
    assert scene.reset("C", 0)["obs/images/left"].mean() == pytest.approx(before["obs/images/left"].mean())


def test_obstacle_blocks_the_arm(scene: TowelScene) -> None:
    scene.reset("C", 0)
    hand = scene.grasp_point
    scene.perturb("obstacle", pos=tuple(hand + [0.10, 0.0, 0.0]), size=(0.02, 0.15, 0.25))
    for _ in range(20):
        scene.command(Command(ee_pos=hand + [0.2, 0.0, 0.0]))
        scene.advance(0.1)
    assert scene.grasp_point[0] < hand[0] + 0.08  # stopped by the wall, 12 cm short of the target
    obstacle = scene.model.geom("obstacle").id
    assert np.any(scene.data.contact.geom[: scene.data.ncon] == obstacle)
    assert scene.params()["obstacle"]["size"] == [0.02, 0.15, 0.25]
    scene.reset("C", 0)
    assert scene.model.geom_contype[obstacle] == 0 and scene.params()["obstacle"] is None


@pytest.mark.parametrize(
    "call",
    [
        lambda s: s.reset("F", 0),
        lambda s: s.reset(0.5, 0),
        lambda s: s.command(Command(joints=np.zeros(9))),
        lambda s: s.command(Command(ee_pos=np.zeros(2))),
        lambda s: s.move_object(direction="B_to_D"),
        lambda s: s.move_object(),
        lambda s: s.move_object(to="C", duration_s=0.0),
        lambda s: s.add_obstacle(size=(0.0, 0.1, 0.1)),
        lambda s: s.render("top"),
    ],
)
def test_bad_input_raises_scene_error(scene: TowelScene, call) -> None:
    scene.reset("C", 0)
    with pytest.raises(SceneError):
        call(scene)


def test_bad_timestep_raises_scene_error() -> None:
    with pytest.raises(SceneError, match="timestep"):
        TowelScene(timestep=0.05)


def test_params_describe_the_trial_for_replay(scene: TowelScene) -> None:
    scene.reset("D", 11)
    params = scene.params()
    assert params["name"] == "towel" and params["position"] == "D" and params["seed"] == 11
    assert params["position_value"] == POSITIONS_M["D"] and params["towel_grid"] == [7, 9]
    assert params["move_object"] is None
    scene.perturb("move_object", to="B", duration_s=2.0)
    assert json.loads(scene.params_json())["move_object"]["to_m"] == POSITIONS_M["B"]


@pytest.mark.slow
@pytest.mark.parametrize("label", list("ABCDE"))
def test_expert_succeeds_in_95_percent_of_trials_at_each_position(scene: TowelScene, label: str) -> None:
    trials = 20
    successes = 0
    for seed in range(trials):
        run_expert(scene, label, seed)
        successes += scene.success()
    print(f"towel expert at {label}: {successes}/{trials}")
    assert successes / trials >= 0.95, f"{label}: {successes}/{trials}"


@pytest.mark.slow
@pytest.mark.parametrize("direction", ["A_to_E", "E_to_A"])
def test_expert_follows_the_moving_towel_in_90_percent_of_trials(scene: TowelScene, direction: str) -> None:
    trials = 20
    successes = 0
    for seed in range(trials):
        run_expert(scene, direction[0], 100 + seed, move=direction)
        successes += scene.success()
    print(f"towel expert, hanger moving {direction}: {successes}/{trials}")
    assert successes / trials >= 0.90, f"{direction}: {successes}/{trials}"
