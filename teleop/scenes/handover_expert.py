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
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from teleop.scenes.human import QuinticSegment
from teleop.scenes.scene import Command, Expert

if TYPE_CHECKING:
    from teleop.scenes.handover import HandoverScene

HOLD_S = 0.4  # rest after the handover; 2.2 s reach + 0.4 s = 130 steps at 50 Hz (paper 002, Sec. III-A)
REACTION_S = (0.0, 0.06)  # the teacher starts this long after the human (uniform) [s]
LEAD_S = (0.06, 0.14)  # and arrives this long before the palm stops (uniform) [s]
HAND_OFFSET_M = np.array([-0.04, 0.0, 0.0])  # baton just in front of the palm, towards the robot
HAND_JITTER_M = 0.01  # +- uniform per axis on the teacher's aim point
MIN_REPLAN_S = 0.25  # shortest re-planned motion [s]


class ArmIK:
    """Damped least-squares IK for a site: position first, a hand orientation second.

    The orientation asked for is the hand pointing along `approach` (horizontal) with its
    fingers' closing axis horizontal, so the baton stays upright; a null-space pull towards
    `posture` picks among the arm's redundant solutions (7 joints, 6 constraints).
    Works on its own MjData, so solving never disturbs the simulation.
    """

    def __init__(self, model: mujoco.MjModel, site: str, joints: Sequence[str],
                 orientation_weight_m: float = 0.25, damping: float = 0.02) -> None:
        self.model = model
        self.data = mujoco.MjData(model)
        self.site_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site)
        ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name) for name in joints]
        self.qpos_adr = model.jnt_qposadr[ids]
        self.dof_adr = model.jnt_dofadr[ids]
        self.lower, self.upper = model.jnt_range[ids, 0], model.jnt_range[ids, 1]
        self.orientation_weight_m = orientation_weight_m
        self.damping = damping

    def site_pose(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Site position [m] (3,) and rotation matrix (3, 3) at arm joints `q`."""
        self.data.qpos[self.qpos_adr] = q
        mujoco.mj_kinematics(self.model, self.data)
        return self.data.site_xpos[self.site_id].copy(), self.data.site_xmat[self.site_id].reshape(3, 3).copy()

    def solve(self, target: np.ndarray, approach: np.ndarray | None, q_init: np.ndarray,
              posture: np.ndarray, iterations: int = 150, tolerance_m: float = 2e-4) -> np.ndarray:
        """Joint angles [rad] (J,) that put the site at `target` [m]; `approach` None: position only."""
        q = np.clip(np.asarray(q_init, dtype=np.float64).copy(), self.lower, self.upper)
        rot_goal = None if approach is None else _hand_rotation(approach)
        jac_p = np.zeros((3, self.model.nv))
        jac_r = np.zeros((3, self.model.nv))
        for _ in range(iterations):
            pos, rot = self.site_pose(q)
            error = [np.asarray(target) - pos]
            mujoco.mj_comPos(self.model, self.data)
            mujoco.mj_jacSite(self.model, self.data, jac_p, jac_r, self.site_id)
            rows = [jac_p[:, self.dof_adr]]
            if rot_goal is not None:
                error.append(self.orientation_weight_m * _rotation_error(rot_goal, rot))
                rows.append(self.orientation_weight_m * jac_r[:, self.dof_adr])
            if np.linalg.norm(error[0]) < tolerance_m and (len(error) == 1 or np.linalg.norm(error[1]) < 1e-3):
                break
            e, jac = np.concatenate(error), np.vstack(rows)
            gram = jac @ jac.T + self.damping**2 * np.eye(len(e))
            step = jac.T @ np.linalg.solve(gram, e)
            null = np.eye(len(q)) - jac.T @ np.linalg.solve(gram, jac)
            step += null @ (0.1 * (posture - q))
            q = np.clip(q + step, self.lower, self.upper)
        return q


def _hand_rotation(approach: np.ndarray) -> np.ndarray:
    """Hand frame whose x points along `approach` (made horizontal) and z points up."""
    x = np.array([approach[0], approach[1], 0.0])
    x /= max(float(np.linalg.norm(x)), 1e-9)
    z = np.array([0.0, 0.0, 1.0])
    return np.column_stack([x, np.cross(z, x), z])


def _rotation_error(goal: np.ndarray, current: np.ndarray) -> np.ndarray:
    """Rotation vector (3,) [rad] that turns `current` into `goal`, world frame."""
    quat_goal, quat_now, diff = np.zeros(4), np.zeros(4), np.zeros(3)
    mujoco.mju_mat2Quat(quat_goal, goal.reshape(-1))
    mujoco.mju_mat2Quat(quat_now, current.reshape(-1))
    mujoco.mju_subQuat(diff, quat_goal, quat_now)  # in the current frame
    return current @ diff


class HandoverExpert(Expert):
    """Joint-space teacher for one trial; `steps` covers the human's reach plus HOLD_S."""

    def __init__(self, scene: HandoverScene, rng: np.random.Generator) -> None:
        self.scene = scene
        self.rate_hz = float(scene.default_rate_hz)
        self.reaction_s = float(rng.uniform(*REACTION_S))
        self.lead_s = float(rng.uniform(*LEAD_S))
        self.jitter_m = rng.uniform(-HAND_JITTER_M, HAND_JITTER_M, 3)
        reach = scene.reach
        self.steps = int(math.ceil((reach.handover_s + HOLD_S) * self.rate_hz))
        self._q_goal = scene.joint_positions()
        self._version = reach.version
        self._segment = self._plan(reach.onset_s + self.reaction_s, self._q_goal, None, None)

    def _plan(self, t0: float, q0: np.ndarray, v0: np.ndarray | None, a0: np.ndarray | None) -> QuinticSegment:
        reach = self.scene.reach
        goal = reach.end + HAND_OFFSET_M + self.jitter_m
        self._q_goal = self.scene.solve_ik(goal, q_init=self._q_goal)
        t1 = max(reach.handover_s - self.lead_s, t0 + MIN_REPLAN_S)
        return QuinticSegment(t0, t1, q0, self._q_goal, v0, a0)

    def act(self, obs: Mapping[str, np.ndarray]) -> Command:
        """The joint target for the next command period: the planned path one period ahead."""
        now = self.scene.time
        reach = self.scene.reach
        if reach.version != self._version:  # the human changed target: re-plan smoothly
            self._version = reach.version
            q, v, a = self._segment.state(now)
            self._segment = self._plan(max(now, self._segment.t0), q, v, a)
        target = self._segment.state(now + 1.0 / self.rate_hz)[0]
        return Command(joints=target, gripper=1.0)
