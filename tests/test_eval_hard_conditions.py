"""The hard conditions are hard (slow): open-loop replays fail where the issue says, the expert still succeeds.

- Towel at the untrained positions B and D: replaying the nearest training
  demonstration (recorded at A, C or E, 7 cm away) fails in most trials.
- Moving towel (pushed 6-9 s, during the reach): replaying any static
  demonstration fails in at least 80 % of the trials in each direction, the
  expert succeeds in at least 90 %.
- Handover: a replay at speed 1.0 also "succeeds" for a slow human, but its hand
  arrives far earlier than the palm; the arrival lead beside success shows it.
"""

from __future__ import annotations

import numpy as np
import pytest

from teleop.scenes import make_scene
from teleop.scenes.rollout import expert_episode
from train.eval.baselines import Demonstration, Replay, ScriptedExpert
from train.eval.trial import TrialSpec, run_trial

pytestmark = pytest.mark.slow


def _demonstrations(scene, positions: str, seed: int = 100) -> list[Demonstration]:
    """Expert episodes at `positions` as replayable command sequences (what `dpl record` stores)."""
    demos = []
    for k, position in enumerate(positions):
        frames = list(expert_episode(scene, position, seed=seed + k))
        demos.append(Demonstration(position, scene.positions[position],
                                   np.array([f.action["action/joints"] for f in frames], float),
                                   np.array([f.action["action/gripper"][0] for f in frames], float),
                                   scene.default_rate_hz))
    return demos


@pytest.fixture(scope="module")
def towel():
    scene = make_scene("towel")
    yield scene, _demonstrations(scene, "ACE")
    scene.close()


def test_replaying_the_nearest_towel_demonstration_fails_at_b_and_d_while_the_expert_succeeds(towel):
    scene, demos = towel
    for position in "BD":
        replayed = [run_trial(scene, Replay(demos, "nearest"), TrialSpec("towel", position, seed=s)).success
                    for s in range(5)]
        expert = [run_trial(scene, ScriptedExpert(), TrialSpec("towel", position, seed=s)).success
                  for s in range(3)]
        assert sum(replayed) <= 1, (position, replayed)
        assert all(expert), (position, expert)


def test_a_towel_moved_during_the_reach_defeats_every_static_replay_but_not_the_expert(towel):
    scene, demos = towel
    for condition, start in (("move-A-E", "A"), ("move-E-A", "E")):
        replayed = [run_trial(scene, Replay(demos, "nearest"), TrialSpec("towel", start, condition, seed=s)).success
                    for s in range(5)]
        expert = [run_trial(scene, ScriptedExpert(), TrialSpec("towel", start, condition, seed=s)).success
                  for s in range(5)]
        assert sum(replayed) <= 1, (condition, replayed)  # at least 80 % fail
        assert sum(expert) >= 5, (condition, expert)  # at least 90 % succeed (5 of 5 here)


def test_a_full_speed_replay_for_a_slow_human_arrives_early_and_the_arrival_lead_says_so():
    scene = make_scene("handover")
    try:
        demos = _demonstrations(scene, "123")
        replay = [run_trial(scene, Replay(demos, "nearest"), TrialSpec("handover", task, seed=s, command_hz=50,
                                                                       speed=0.5))
                  for task in "123" for s in range(2)]
        expert = [run_trial(scene, ScriptedExpert(), TrialSpec("handover", task, seed=s, command_hz=50, speed=0.5))
                  for task in "123" for s in range(2)]
    finally:
        scene.close()
    assert sum(r.success for r in replay) >= 4  # success alone cannot tell them apart
    assert all(r.success for r in expert)
    replay_lead = np.mean([r.arrival_lead_s for r in replay])
    expert_lead = np.mean([r.arrival_lead_s for r in expert])
    assert replay_lead < expert_lead - 1.0, (replay_lead, expert_lead)


def test_a_stack_demonstration_played_seven_times_faster_still_stacks_at_its_own_position_but_not_between():
    """Paper 000 plays 10 Hz demonstrations at 70 Hz. The gripper must close within the 0.19 s that a
    1.3 s grasp dwell shrinks to (at 48 mm/s it took 0.4 s and every fast replay dropped the stack);
    between the trained positions the replay misses the cups, so B and D stay a test of the model."""
    scene = make_scene("stack")
    demos = _demonstrations(scene, "ACE")
    spec = dict(command_hz=70.0, camera_fps=35.0)
    own = [run_trial(scene, Replay(demos, "nearest"), TrialSpec("stack", p, seed=s, **spec)).success
           for p in "ACE" for s in range(2)]
    between = [run_trial(scene, Replay(demos, "nearest"), TrialSpec("stack", p, seed=s, **spec)).success
               for p in "BD" for s in range(2)]
    scene.close()
    assert all(own), own
    assert not any(between), between
