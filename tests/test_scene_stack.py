"""The stack scene (paper 000): nested cups, a Y-Z arm, friction grasps, the pyramid, perturbations."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from dpl_data.errors import SceneError
from teleop.scenes import Command, make_scene
from teleop.scenes.cup import CUP_HEIGHT_M, NEST_PITCH_M
from teleop.scenes.rollout import expert_episode
from teleop.scenes.stack import PAPER_RENDER_HW, StackScene

LABELS = ("A", "B", "C", "D", "E")


@pytest.fixture(scope="module")
def scene() -> StackScene:
    built = make_scene("stack")
    yield built
    built.close()


def run_expert(scene: StackScene, position: str | float, seed: int, steps: int | None = None,
               images: bool = False, before_step=None) -> list[np.ndarray]:
    """The standard episode loop; returns obs/joints of each frame."""
    rollout = expert_episode(scene, position, seed, images=images, frames=steps, on_step=before_step)
    return [frame.obs["obs/joints"] for frame in rollout]


def place_cup(scene: StackScene, name: str, xyz: tuple[float, float, float], tilt_deg: float = 0.0) -> None:
    adr = scene._cup_qpos[scene.cup_names.index(name)]
    scene.data.qpos[adr:adr + 3] = xyz
    half = math.radians(tilt_deg) / 2
    scene.data.qpos[adr + 3:adr + 7] = (math.cos(half), math.sin(half), 0.0, 0.0)


def build_pyramid_by_hand(scene: StackScene, centre: float = -0.13) -> None:
    bottom, middle, top = scene.cup_names
    place_cup(scene, top, (0.0, centre - 0.039, 0.0003))
    place_cup(scene, middle, (0.0, centre + 0.039, 0.0003))
    place_cup(scene, bottom, (0.0, centre, CUP_HEIGHT_M + 0.001))
    scene.data.qvel[:] = 0.0
    mujoco.mj_forward(scene.model, scene.data)


# --- building and observing ---------------------------------------------------------


def test_scene_has_paper_camera_sizes_positions_and_arm_joints(scene: StackScene) -> None:
    assert scene.cameras["head"].render == (160, 260)  # 4x the stored size, area-resampled
    assert scene.cameras["head"].store == (40, 65)
    assert PAPER_RENDER_HW == (400, 650)
    assert scene.joint_names == ("shoulder", "elbow", "wrist")
    values = [scene.positions[label] for label in LABELS]
    assert np.allclose(np.diff(values), 0.1)
    assert scene.default_rate_hz == 10.0


def test_camera_sizes_are_constructor_parameters() -> None:
    small = make_scene("stack", render_size=(80, 130), store_size=(20, 32))
    try:
        assert small.reset("C", 0)["obs/images/head"].shape == (20, 32, 3)
        assert small.params()["render_size"] == [80, 130]
    finally:
        small.close()


@pytest.mark.parametrize("label", LABELS)
def test_reset_stands_three_nested_upright_cups_at_the_position(scene: StackScene, label: str) -> None:
    scene.reset(label, 3)
    rims = np.array([scene.cup_pose(name)[0] for name in scene.cup_names])
    assert np.all(np.abs(rims[:, 1] - scene.positions[label]) < 0.0025)
    assert np.allclose(np.diff(rims[:, 2]), NEST_PITCH_M, atol=0.0005)
    assert abs(rims[0, 2]) < 0.001
    assert scene.max_tilt_deg() < 1.0
    assert not scene.success()
    assert scene.failure().startswith("no base pair: the second-lowest rim 4.1 cm above the table")


def test_observation_streams_have_episode_names_shapes_and_dtypes(scene: StackScene) -> None:
    obs = scene.reset("B", 0)
    assert obs["obs/joints"].shape == (3,) and obs["obs/joints"].dtype == np.float32
    assert obs["obs/gripper"].shape == (1,) and obs["obs/gripper"][0] == 0.0
    assert obs["obs/ee_pos"].shape == (3,) and obs["obs/ee_pos"].dtype == np.float32
    image = obs["obs/images/head"]
    assert image.shape == (40, 65, 3) and image.dtype == np.uint8
    assert set(scene.observe(images=False)) == {"obs/joints", "obs/gripper", "obs/ee_pos"}


def test_cups_stand_out_from_table_and_backdrop_in_the_stored_image(scene: StackScene) -> None:
    image = scene.reset("C", 0)["obs/images/head"].astype(int)
    red = (image[..., 0] > 120) & (image[..., 1] < 70) & (image[..., 2] < 70)
    assert 15 <= red.sum() <= 200  # the stack covers some tens of the 2600 pixels


# --- commanding the arm ------------------------------------------------------------------


@pytest.mark.parametrize("target", [(-0.3, 0.12), (0.0, 0.0, 0.2), (0.3, 0.05, 0.15)])
def test_ee_pos_command_puts_the_grip_there_in_the_plane(scene: StackScene, target: tuple[float, ...]) -> None:
    scene.reset("E", 0)
    scene.command(Command(ee_pos=np.array(target)))
    scene.advance(1.0)
    ee = scene.observe(images=False)["obs/ee_pos"]
    assert abs(ee[0]) < 1e-6  # the plane's x, whatever x was asked
    assert np.allclose(ee[1:], target[-2:], atol=0.002)


def test_joint_command_is_followed_and_keeps_the_hand_pointing_down(scene: StackScene) -> None:
    scene.reset("C", 0)
    q = scene.inverse_kinematics(np.array([0.1, 0.2]))
    scene.command(Command(joints=q, gripper=1.0))
    scene.advance(1.5)
    obs = scene.observe(images=False)
    assert np.allclose(obs["obs/joints"], q, atol=0.005)
    assert np.allclose(obs["obs/ee_pos"][1:], (0.1, 0.2), atol=0.003)
    assert abs(float(np.sum(obs["obs/joints"]))) < 0.01  # wrist undoes shoulder + elbow
    assert obs["obs/gripper"][0] > 0.95  # closed on nothing


def test_same_seed_and_commands_give_identical_trajectories(scene: StackScene) -> None:
    first = np.array(run_expert(scene, "D", 7, steps=45))
    second = np.array(run_expert(scene, "D", 7, steps=45))
    other = np.array(run_expert(scene, "D", 8, steps=45))
    assert np.array_equal(first, second)
    assert not np.array_equal(first, other)


def test_expert_lifts_the_top_cup_off_the_stack_by_friction(scene: StackScene) -> None:
    obs = scene.reset("E", 1)
    expert = scene.expert()
    for k in range(int(expert._ends[3] * expert.rate_hz) + 5):  # legs: over, down, close, lift
        scene.command(expert.act(obs, k / expert.rate_hz))
        scene.advance(1 / expert.rate_hz)
        obs = scene.observe(images=False)
    bottom, middle, top = scene.cup_names
    assert scene.cup_pose(top)[0][2] > 0.14  # lifted from 0.078 m
    assert abs(scene.cup_pose(middle)[0][2] - NEST_PITCH_M) < 0.001  # the others stay nested
    assert abs(scene.cup_pose(bottom)[0][2]) < 0.001
    assert scene._fingers_touch_cup()
    assert 0.3 < scene.observe(images=False)["obs/gripper"][0] < 0.7  # fingers stopped by the wall


def test_expert_plans_paper_000_length_and_varies_its_timing_between_trials(scene: StackScene) -> None:
    scene.reset("C", 0)
    first = scene.expert()
    scene.reset("C", 1)
    second = scene.expert()
    assert (first.steps, first.rate_hz) == (450, 10.0)
    assert first._ends[-1] < 45.0 - 1.0
    assert not np.allclose(first._ends, second._ends)


# --- success ---------------------------------------------------------------------------


def test_a_pyramid_standing_free_is_a_success(scene: StackScene) -> None:
    scene.reset("C", 0)
    build_pyramid_by_hand(scene)
    scene.advance(1.0)
    assert scene.success()
    assert scene.failure() == ""


def test_a_pyramid_with_a_cup_knocked_over_on_the_way_is_a_failure(scene: StackScene) -> None:
    scene.reset("C", 0)
    place_cup(scene, scene.cup_names[0], (0.0, 0.2, 0.05), tilt_deg=60)
    scene.advance(0.01)
    build_pyramid_by_hand(scene)
    scene.advance(1.0)
    assert scene.max_tilt_deg() > 20
    assert not scene.success()
    assert scene.failure() == "knocked over: a cup tipped 60 deg (limit 20)"


def test_base_cups_too_far_apart_to_bridge_are_a_failure(scene: StackScene) -> None:
    scene.reset("C", 0)
    bottom, middle, top = scene.cup_names
    place_cup(scene, top, (0.0, -0.25, 0.0003))
    place_cup(scene, middle, (0.0, -0.1, 0.0003))
    place_cup(scene, bottom, (0.0, 0.1, 0.0003))
    scene.advance(0.5)
    assert not scene.success()
    assert scene.failure().startswith("base cups spaced wrong: ")
    assert scene.failure().endswith(" cm apart (7.0-10.5)")


@pytest.mark.parametrize(("offset_m", "failure"), [
    (0.015, ""), (0.020, "top cup off-centre: 2.0 cm from the base cups' middle (limit 1.8)")])
def test_a_top_cup_resting_off_centre_fails_by_the_limit(scene: StackScene, offset_m: float, failure: str) -> None:
    scene.reset("C", 0)
    build_pyramid_by_hand(scene)
    place_cup(scene, scene.cup_names[0], (0.0, -0.13 + offset_m, CUP_HEIGHT_M + 0.001))
    mujoco.mj_forward(scene.model, scene.data)
    scene.advance(1.0)
    assert scene.failure() == failure
    assert scene.success() == (failure == "")


# --- perturbations ----------------------------------------------------------------------


def test_black_background_and_dim_light_darken_the_image(scene: StackScene) -> None:
    plain = scene.reset("C", 0)["obs/images/head"].mean()
    scene.perturb("background", rgb=(0.0, 0.0, 0.0))
    black = scene.render("head").mean()
    scene.reset("C", 0)
    scene.perturb("lighting", scale=0.3)
    dim = scene.render("head").mean()
    assert black < plain - 20
    assert dim < plain - 20


def test_move_object_carries_the_remaining_stack_to_the_new_spot(scene: StackScene) -> None:
    scene.reset("C", 0)
    scene.perturb("move_object", position="A")
    rims = np.array([scene.cup_pose(name)[0] for name in scene.cup_names])
    assert np.allclose(rims[:, 1], -0.2, atol=0.0025)
    assert np.allclose(np.diff(rims[:, 2]), NEST_PITCH_M, atol=0.0005)
    assert scene.start_spot[1] == pytest.approx(-0.2)
    scene.advance(0.5)
    assert scene.max_tilt_deg() < 1.0


def test_move_object_refuses_a_spot_taken_by_a_placed_cup(scene: StackScene) -> None:
    scene.reset("C", 0)
    place_cup(scene, scene.cup_names[2], (0.0, -0.17, 0.0003))
    mujoco.mj_forward(scene.model, scene.data)
    with pytest.raises(SceneError, match="would hit cup_top"):
        scene.move_object(position="A")


def test_obstacle_shows_in_the_image_and_stops_the_hand(scene: StackScene) -> None:
    before = scene.reset("C", 0)["obs/images/head"].astype(int)
    scene.perturb("obstacle", x=0.0, y=-0.15, size=(0.07, 0.07, 0.06))  # wider than the open hand
    after = scene.render("head").astype(int)
    assert np.abs(after - before).sum(axis=2).astype(bool).sum() > 20
    scene.command(Command(ee_pos=(-0.15, 0.05)))
    scene.advance(1.5)
    assert scene.observe(images=False)["obs/ee_pos"][2] > 0.09  # held up by the 12 cm box, not at 5 cm
    scene.reset("C", 0)  # and gone again
    scene.command(Command(ee_pos=(-0.15, 0.05)))
    scene.advance(1.5)
    assert scene.observe(images=False)["obs/ee_pos"][2] < 0.06


# --- bad input ------------------------------------------------------------------------------


@pytest.mark.parametrize("call, match", [
    (lambda s: s.reset("F", 0), "unknown position 'F'"),
    (lambda s: s.command(Command(ee_pos=np.zeros(4))), "ee_pos command needs"),
    (lambda s: s.command(Command(joints=np.zeros(2))), "joints command needs 3 values"),
    (lambda s: s.add_obstacle(size=(0.1, -0.1, 0.1)), "obstacle size"),
    (lambda s: s.add_obstacle(x=2.0), "obstacle must stand on the table"),
    (lambda s: s.move_object(position="Q"), "unknown position 'Q'"),
    (lambda s: s.cup_pose("mug"), "no cup 'mug'"),
    (lambda s: s.render("wrist"), "no camera 'wrist'"),
])
def test_bad_input_raises_scene_error_naming_it(scene: StackScene, call, match: str) -> None:
    scene.reset("C", 0)
    with pytest.raises(SceneError, match=match):
        call(scene)


@pytest.mark.parametrize("kwargs", [{"render_size": (400,)}, {"store_size": (0, 65)}, {"timestep": 0.05}])
def test_bad_constructor_parameters_raise_scene_error(kwargs: dict) -> None:
    with pytest.raises(SceneError):
        make_scene("stack", **kwargs)


# --- the expert over whole episodes (slow) --------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize("label", LABELS)
def test_expert_builds_the_pyramid_in_at_least_95_percent_of_trials(scene: StackScene, label: str) -> None:
    successes = 0
    for seed in range(20):
        run_expert(scene, label, seed)
        successes += scene.success()
    print(f"stack expert at {label}: {successes}/20")
    assert successes >= 19, f"{label}: {successes}/20"


@pytest.mark.slow
def test_expert_follows_the_stack_moved_from_c_to_a_mid_reach(scene: StackScene) -> None:
    successes = 0
    for seed in range(20):
        def move(step: int) -> None:
            if step == 15:  # 1.5 s in: the hand is on its way to C at travel height
                scene.perturb("move_object", position="A")
        run_expert(scene, "C", 100 + seed, before_step=move)
        successes += scene.success()
    print(f"stack expert, stack moved C -> A: {successes}/20")
    assert successes >= 18, f"{successes}/20"


@pytest.mark.slow
def test_expert_succeeds_with_images_every_step_and_black_background(scene: StackScene) -> None:
    def darken(step: int) -> None:
        if step == 0:
            scene.perturb("background", rgb=(0.0, 0.0, 0.0))
    run_expert(scene, "B", 5, images=True, before_step=darken)
    assert scene.success()
