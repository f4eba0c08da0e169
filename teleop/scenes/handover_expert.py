"""The handover teacher: a reactive robot motion that meets the human's palm where it stops.

Paper 002's demonstrations come from a teacher who guides Baxter's arm kinesthetically
while a collaborator reaches out: the robot starts moving as the human starts, and its
hand arrives at the palm when the palm stops. This script does the same in joint space:
it solves inverse kinematics once for the point where the palm will stop (the script may
read the true state: it is the teacher, not the learner), and follows a quintic
(minimum-jerk) joint path from the start pose to that solution, timed by the human's
reach. If the human changes target mid-reach (the `move_object` perturbation) it re-plans
from its current joint position, velocity and acceleration, so the path stays smooth.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import TYPE_CHECKING

import numpy as np

from teleop.scenes.min_jerk import QuinticSegment
from teleop.scenes.scene import Command, Expert

if TYPE_CHECKING:
    from teleop.scenes.handover import HandoverScene

HOLD_S = 0.4  # rest after the handover; 2.2 s reach + 0.4 s = 130 steps at 50 Hz (paper 002, Sec. III-A)
REACTION_S = (0.0, 0.06)  # the teacher starts this long after the human (uniform) [s]
LEAD_S = (0.06, 0.14)  # and arrives this long before the palm stops (uniform) [s]
HAND_OFFSET_M = np.array([-0.04, 0.0, 0.0])  # baton just in front of the palm, towards the robot
HAND_JITTER_M = 0.01  # +- uniform per axis on the teacher's aim point
MIN_REPLAN_S = 0.25  # shortest re-planned motion [s]
LOOKAHEAD_S = 0.02  # command the path this far ahead: one step of the paper's 50 Hz (servo lag)


def hand_rotation(approach: np.ndarray) -> np.ndarray:
    """Hand frame whose x points along `approach` (made horizontal) and z points up."""
    x = np.array([approach[0], approach[1], 0.0])
    x /= max(float(np.linalg.norm(x)), 1e-9)
    z = np.array([0.0, 0.0, 1.0])
    return np.column_stack([x, np.cross(z, x), z])


class HandoverExpert(Expert):
    """Joint-space teacher for one trial; `duration_s` covers the human's reach plus HOLD_S."""

    def __init__(self, scene: HandoverScene, rng: np.random.Generator) -> None:
        self.scene = scene
        self.rate_hz = float(scene.default_rate_hz)
        self.reaction_s = float(rng.uniform(*REACTION_S))
        self.lead_s = float(rng.uniform(*LEAD_S))
        self.jitter_m = rng.uniform(-HAND_JITTER_M, HAND_JITTER_M, 3)
        reach = scene.reach
        # whole demonstration steps at 50 Hz, so the paper's episode length stays a count of its steps
        self.duration_s = math.ceil((reach.handover_s + HOLD_S) * self.rate_hz) / self.rate_hz
        self._q_goal = scene.joint_positions()
        self._version = reach.version
        self._segment = self._plan(reach.onset_s + self.reaction_s, self._q_goal, None, None)

    def _plan(self, t0: float, q0: np.ndarray, v0: np.ndarray | None, a0: np.ndarray | None) -> QuinticSegment:
        reach = self.scene.reach
        goal = reach.end + HAND_OFFSET_M + self.jitter_m
        self._q_goal = self.scene.solve_ik(goal, q_init=self._q_goal)
        t1 = max(reach.handover_s - self.lead_s, t0 + MIN_REPLAN_S)
        return QuinticSegment(t0, t1, q0, self._q_goal, v0, a0)

    def act(self, obs: Mapping[str, np.ndarray], t: float) -> Command:
        """The joint target: the planned path LOOKAHEAD_S ahead of `t` [s]."""
        now = float(t)
        reach = self.scene.reach
        if reach.version != self._version:  # the human changed target: re-plan smoothly
            self._version = reach.version
            q, v, a = self._segment.state(now)
            self._segment = self._plan(max(now, self._segment.t0), q, v, a)
        target = self._segment.state(now + LOOKAHEAD_S)[0]
        return Command(joints=target, gripper=1.0)
