"""The interaction ProMP baseline: conditioning on the human's motion predicts the robot's better than the prior,
offline and fed frame by frame in closed loop."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from dpl_data.dataset import Dataset
from tests.train_datasets import record_dataset
from train.baselines.promp import ROBOT_DIMS, SPEED_CANDIDATES, PrompConfig, train_promp
from train.policy import load_policy

HELD_OUT_SEED = 50


@pytest.fixture(autouse=True)
def one_torch_thread():
    """One torch thread, as dpl eval's trial workers run (two threads waited on each other 5x longer here)."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture(scope="module")
def promp_run(tmp_path_factory):
    root = tmp_path_factory.mktemp("promp")
    record_dataset(root / "handover", "handover", ["1", "2", "3", "1", "2", "3"], steps=None, images=False)
    record_dataset(root / "held_out", "handover", ["1", "3"], steps=None, images=False, seed=HELD_OUT_SEED)
    return train_promp(root / "handover", root / "run", PrompConfig()), root / "held_out"


def _held_out(held_out, index: int) -> tuple[np.ndarray, np.ndarray]:
    with Dataset(held_out).open_episode(index) as episode:
        human = np.concatenate([episode["obs/human/palm"], episode["obs/human/elbow"]], axis=1)
        return human, np.asarray(episode["obs/joints"])


def _trajectory_error(predicted: np.ndarray, truth: np.ndarray) -> float:
    return float(np.sqrt(((predicted - truth) ** 2).sum(-1)).mean())  # paper 002, eq. (3) [rad]


def test_conditioning_on_the_human_beats_the_unconditioned_mean_on_held_out_trials(promp_run):
    run, held_out = promp_run
    model = load_policy(run).model
    for index, task in enumerate(["1", "3"]):
        human, joints = _held_out(held_out, index)
        conditioned = _trajectory_error(model.predict(human), joints)
        prior = model.range.invert(model.trajectory(model.weight_mean.numpy(), np.linspace(0, 1, len(joints))))
        unconditioned = _trajectory_error(prior[:, 6:], joints)
        print(f"task {task}: conditioned {conditioned:.3f} rad, prior {unconditioned:.3f} rad")
        assert conditioned < 0.5 * unconditioned  # measured 0.083 vs 0.282 (task 1), 0.094 vs 0.233 (task 3)


def test_conditioning_all_points_at_once_equals_the_library_point_by_point(promp_run):
    run, held_out = promp_run
    model = load_policy(run).model
    human, _ = _held_out(held_out, 0)
    phases = np.linspace(0, 1, len(human))
    picks = np.unique(np.linspace(0, len(human) - 1, model.config.conditioning_points).round().astype(int))
    observed = model.range.apply(np.concatenate([human, np.zeros((len(human), ROBOT_DIMS))], axis=1))
    unobserved = np.r_[np.full(6, model.config.observation_std**2), np.full(ROBOT_DIMS, 1e6)]
    promp = model.promp()
    for k in picks:  # movement-primitives' own conditioning, the robot dimensions left free
        promp = promp.condition_position(observed[k], np.diag(unobserved), t=phases[k], t_max=1.0)
    library = model.range.invert(promp.mean_trajectory(phases.copy()))[:, 6:]
    np.testing.assert_allclose(model.predict(human), library, atol=1e-5)  # measured 1.2e-7 rad


def test_a_few_phases_read_the_same_joints_as_the_whole_trajectory_there(promp_run):
    # movement-primitives' mean_trajectory rescales its query times to end at phase 1: phases 0.3..0.38
    # were read at 0.79..1.0, and the closed-loop arm ended 60-100 cm from the palm.
    run, held_out = promp_run
    model = load_policy(run).model
    human, _ = _held_out(held_out, 0)
    whole = model.predict(human)
    phases = np.linspace(0, 1, len(human))
    np.testing.assert_allclose(model.predict(human, out_phase=phases[40:50]), whole[40:50], atol=1e-6)


def test_the_closed_loop_controller_follows_the_held_out_demonstration_frame_by_frame(promp_run):
    # The trial loop's controller, fed the recorded human at 50 Hz: before, the policy's 10-row plan showed it
    # only every 10th frame (its frame-count phase ran 10x too slowly), read at rescaled phases.
    from train.eval.policy_controller import PolicyController
    from train.eval.trial import TrialSpec

    run, held_out = promp_run
    controller = PolicyController(load_policy(run), "promp")
    errors = {}
    for index, task in enumerate(["1", "3"]):
        human, joints = _held_out(held_out, index)
        controller.start(None, TrialSpec("handover", task, command_hz=50.0, camera_fps=50.0))
        commands = np.stack([controller.act({"obs/human/palm": h[:3], "obs/human/elbow": h[3:]}, t / 50.0, True)
                             .joints for t, h in enumerate(human)])
        errors[task] = _trajectory_error(commands[:-1], joints[1:])  # the command sent at t is for frame t + 1
        print(f"task {task}: closed-loop commands {errors[task]:.3f} rad from the demonstration")
    assert max(errors.values()) < 0.2  # measured 0.135 (task 1), 0.097 (task 3); before 1.59 and 3.93


def test_the_phase_estimate_finds_the_speed_of_a_held_out_human_played_slower_or_faster(promp_run):
    from augment.resample import interpolate_linear, speed_positions

    run, held_out = promp_run
    model = load_policy(run).model
    human, _ = _held_out(held_out, 0)
    estimates = {}  # speed -> (half way, at the end)
    for speed in (0.5, 1.0, 1.5):
        played = interpolate_linear(human, speed_positions(len(human), speed))
        estimates[speed] = [model.estimate_speed(played[:n]) for n in (len(played) // 2, len(played))]
    print(f"estimated (half way, at the end): {estimates}")
    # relative to the 1x estimate: this person's reach is not the mean training episode's length; and the
    # estimate is one of SPEED_CANDIDATES, so it cannot pass their largest
    for speed in (0.5, 1.5):
        for estimate, at_one in zip(estimates[speed], estimates[1.0], strict=True):
            expected = min(at_one * speed, float(SPEED_CANDIDATES.max()))
            assert abs(estimate - expected) <= 0.15 * expected
    # measured with the varied reach: 1x 1.4 (its early speed peak reads as fast), 0.5x 0.7, 1.5x 1.6 (the
    # largest candidate); with the regular reach 1x 1.1-1.2, 0.5x 0.6, 1.5x 1.6


@pytest.mark.slow
def test_the_promp_policy_hands_over_in_closed_loop_at_held_out_trials(promp_run):
    from teleop.scenes import make_scene
    from train.eval.policy_controller import PolicyController
    from train.eval.trial import TrialSpec, run_trial

    run, _ = promp_run
    scene = make_scene("handover")
    controller = PolicyController(load_policy(run), "promp")
    distances = []
    for task, speed in (("1", 1.0), ("2", 1.0), ("3", 1.0), ("1", 0.5), ("3", 1.5)):
        result = run_trial(scene, controller, TrialSpec("handover", task, seed=HELD_OUT_SEED, command_hz=50.0,
                                                        camera_fps=50.0, speed=speed))
        print(f"task {task} at {speed}x: success {result.success}, hand-to-palm "
              f"{100 * result.handover_distance_m:.1f} cm, lead {result.arrival_lead_s}")
        distances.append(result.handover_distance_m)
        assert result.success  # the scene's 10 cm
    assert np.mean(distances) < 0.08  # measured 4.8, 0.9, 4.3, 4.8, 5.2 cm (the expert: 4.3); before: 91 at task 1
