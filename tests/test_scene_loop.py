"""The scene loop every caller shares: cumulative time, time-based experts, one stream set, derived actions."""

from __future__ import annotations

import numpy as np
import pytest

import teleop.scenes.stack_expert as stack_expert
from dpl_data.errors import DplError, SceneError
from teleop.scenes import SCENES, Command, make_scene
from teleop.scenes.rollout import episode_frames, expert_episode
from teleop.scenes.stack import StackScene


@pytest.fixture(scope="module")
def scenes():
    built = {name: make_scene(name) for name in SCENES}
    yield built
    for scene in built.values():
        scene.close()


@pytest.mark.parametrize("name", SCENES)
def test_seventy_commands_of_one_seventieth_second_advance_one_second(scenes, name: str) -> None:
    scene = scenes[name]
    scene.reset(scene.training_positions[0], 0, images=False)
    for _ in range(70):
        scene.advance(1 / 70)
    assert abs(scene.time - 1.0) <= scene.model.opt.timestep / 2
    for _ in range(7 * 3):  # 3 s more at 7 Hz: the error does not grow
        scene.advance(1 / 7)
    assert abs(scene.time - 4.0) <= scene.model.opt.timestep / 2


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -0.1, "soon"])
def test_advance_refuses_nan_inf_negative_and_text_with_a_scene_error(scenes, bad) -> None:
    scene = scenes["handover"]
    scene.reset("1", 0, images=False)
    with pytest.raises(SceneError, match="advance"):
        scene.advance(bad)
    assert scene.time == 0.0


@pytest.mark.parametrize("bad", [{"gripper": "x"}, {"gripper": [0.1, 0.2]}, {"joints": ["a"]},
                                 {"ee_pos": {"x": 1}}, {"joints": [[1.0], ["b"]]}])
def test_commands_of_the_wrong_type_raise_a_dpl_error(bad) -> None:
    with pytest.raises(SceneError) as caught:
        Command(**bad)
    assert isinstance(caught.value, DplError)


@pytest.mark.parametrize("name", SCENES)
def test_positions_are_read_only_so_no_instance_changes_them_for_all(scenes, name: str) -> None:
    scene = scenes[name]
    label = next(iter(scene.positions))
    before = dict(type(scene).positions)
    with pytest.raises(TypeError):
        scene.positions[label] = 99.0
    assert dict(type(scene).positions) == before
    assert set(scene.training_positions) <= set(scene.positions)


@pytest.mark.parametrize("name, images", [("handover", True), ("handover", False), ("stack", False)])
def test_every_frame_of_an_episode_has_the_same_streams(scenes, name: str, images: bool) -> None:
    scene = scenes[name]
    keys = {frozenset(frame.streams) for frame in expert_episode(scene, scene.training_positions[1], 2,
                                                                 images=images, frames=12)}
    assert len(keys) == 1
    streams = set(next(iter(keys)))
    assert {"action/joints", "action/ee_pos", "action/gripper"} <= streams
    assert any(s.startswith("obs/images/") for s in streams) == images


def test_frame_k_holds_the_observation_at_k_over_rate_and_the_command_sent_after_it(scenes) -> None:
    scene = scenes["handover"]
    frames = list(expert_episode(scene, "2", 4, frames=20))
    assert [f.time for f in frames] == pytest.approx([k / 50 for k in range(20)])
    for frame in frames:
        np.testing.assert_array_equal(frame.action["action/joints"], frame.command.joints.astype(np.float32))
    np.testing.assert_allclose(frames[0].obs["obs/joints"], scene.reset("2", 4, images=False)["obs/joints"])


def test_an_ee_command_records_its_ik_joints_and_a_joint_command_its_fk_point(scenes) -> None:
    scene = scenes["stack"]
    scene.reset("C", 0, images=False)
    scene.command(Command(ee_pos=(0.5, -0.05, 0.2), gripper=1.0))  # x is ignored: the arm's plane is x = 0
    action = scene.action()
    np.testing.assert_allclose(action["action/ee_pos"], (0.0, -0.05, 0.2), atol=1e-7)
    np.testing.assert_allclose(action["action/joints"], scene.inverse_kinematics(np.array([-0.05, 0.2])), atol=1e-6)
    np.testing.assert_allclose(scene.forward_kinematics(action["action/joints"]), (0.0, -0.05, 0.2), atol=1e-4)
    assert action["action/gripper"][0] == 1.0

    towel = scenes["towel"]
    towel.reset("C", 0, images=False)
    q = towel.home_joints + 0.1
    towel.command(Command(joints=q))
    action = towel.action()
    np.testing.assert_allclose(action["action/joints"], q, atol=1e-6)
    np.testing.assert_allclose(action["action/ee_pos"], towel.forward_kinematics(q), atol=1e-6)
    assert action["action/gripper"][0] == 0.0  # no gripper in the command: the last one (open at reset)
    towel.advance(2.0)
    np.testing.assert_allclose(towel.observe(images=False)["obs/ee_pos"], action["action/ee_pos"], atol=0.01)


def test_joint_streams_are_labelled_with_the_scenes_joint_names(scenes) -> None:
    names = scenes["stack"].stream_names()
    assert names == {"obs/joints": ["shoulder", "elbow", "wrist"], "action/joints": ["shoulder", "elbow", "wrist"]}


def test_a_controller_returning_none_holds_the_last_command(scenes) -> None:
    scene = scenes["handover"]
    obs = scene.reset("1", 0, images=False)
    first = Command(joints=np.array(obs["obs/joints"]) + 0.05)
    frames = list(episode_frames(scene, lambda o, t: first if t == 0 else None, obs, rate_hz=50, frames=5,
                                 images=False))
    for frame in frames:
        np.testing.assert_allclose(frame.action["action/joints"], first.joints, atol=1e-6)


def test_the_expert_makes_the_same_motion_at_50_and_70_hz(scenes) -> None:
    scene = scenes["handover"]
    at_50 = {round(f.time, 6): f.obs["obs/ee_pos"] for f in expert_episode(scene, "3", 7, rate_hz=50)}
    at_70 = {round(f.time, 6): f.obs["obs/ee_pos"] for f in expert_episode(scene, "3", 7, rate_hz=70)}
    common = sorted(set(at_50) & set(at_70))
    assert len(common) >= 20  # every 0.1 s
    gap = max(np.linalg.norm(at_50[t] - at_70[t]) for t in common)
    assert gap < 0.01  # [m]; the hand moves about 0.5 m


def test_the_stack_expert_lifts_only_once_the_measured_closure_has_settled(monkeypatch) -> None:
    monkeypatch.setattr(stack_expert, "CLOSE_S", 0.02)  # far shorter than the ~0.15 s the fingers need
    scene = StackScene(timestep=0.002, render_size=(16, 26), store_size=(16, 26))
    try:
        obs = scene.reset("C", 0, images=False)
        expert = scene.expert()
        nominal_close = expert._ends[2] - expert._ends[1]
        closures, heights = [], []
        for frame in episode_frames(scene, expert.act, obs, rate_hz=10, frames=int(expert._ends[3] * 10) + 20,
                                    images=False):
            closures.append(float(frame.obs["obs/gripper"][0]))
            heights.append(float(frame.action["action/ee_pos"][2]))
        held = expert._ends[2] - expert._ends[1]
        assert nominal_close < 0.05 and held > 0.15  # the grasp leg waited for the fingers
        closing = int(np.argmax(np.array(closures) > 0.05))
        rise = closing + 1 + int(np.argmax(np.diff(heights[closing:]) > 1e-4))  # first frame the target goes up
        assert closures[rise] > 0.3 and abs(closures[rise] - closures[rise - 1]) < 0.02
        assert scene.cup_pose(scene.cup_names[2])[0][2] > 0.12  # and the top cup came up with the hand
    finally:
        scene.close()


def test_episode_frames_refuses_a_rate_that_is_not_positive(scenes) -> None:
    scene = scenes["handover"]
    obs = scene.reset("1", 0, images=False)
    with pytest.raises(SceneError, match="rate"):
        next(episode_frames(scene, lambda o, t: None, obs, rate_hz=0.0, frames=3, images=False))


# --- slow: whole episodes at the oracle's rate ---------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize("label", ["A", "B", "C", "D", "E"])
def test_stack_expert_succeeds_at_every_position_with_70_hz_commands(scenes, label: str) -> None:
    scene = scenes["stack"]
    successes = 0
    for seed in range(4):
        for _ in expert_episode(scene, label, seed, rate_hz=70):
            pass
        successes += scene.success()
    print(f"stack expert at {label}, 70 Hz commands: {successes}/4")
    assert successes == 4


def test_expert_rollout_yields_the_first_observation_and_one_after_each_step(scenes) -> None:
    from teleop.scenes.rollout import expert_rollout

    scene = scenes["handover"]
    observations = list(expert_rollout(scene, "1", 0, steps=5))
    frames = list(expert_episode(scene, "1", 0, frames=5))
    assert len(observations) == 6
    for obs, frame in zip(observations, frames, strict=False):
        np.testing.assert_array_equal(obs["obs/joints"], frame.obs["obs/joints"])
    assert abs(scene.time - 5 / 50) < 1e-9


@pytest.mark.slow
@pytest.mark.parametrize("name", ["towel", "handover"])
def test_towel_and_handover_experts_succeed_with_70_hz_commands(scenes, name: str) -> None:
    scene = scenes[name]
    successes = 0
    for seed in range(3):
        for position in scene.training_positions:
            for _ in expert_episode(scene, position, seed, rate_hz=70):
                pass
            successes += scene.success()
    print(f"{name} expert, 70 Hz commands: {successes}/9")
    assert successes == 9
