"""The one inverse-kinematics solver of the scenes: damped least squares for a site, with posture.

The towel's 8-joint arm and the handover's 7-joint arm are redundant, so a
solution needs a choice among many: position first, a hand orientation second
(weighted, in metres per radian), and a pull towards a natural `posture` in the
Jacobian's null space so that the elbow stays where a person would put it.
The stack's planar 3-joint arm has a closed form (stack.py) and needs none.

Why not mink (a QP per iteration): the experts solve IK at every command step,
up to 70 times a second of episode, and this solver warm-started from the last
solution converges in a few iterations of two 6x6 solves.
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np

from dpl_data.errors import SceneError


class ArmIK:
    """IK for `site` over `joints` of `model`, on its own MjData (solving never disturbs the simulation).

    orientation_weight_m: how many metres of position error one radian of orientation error is worth.
    damping: the damped-least-squares lambda (larger: smaller, safer steps near singularities).
    posture_gain: fraction of the way to `posture` per iteration, in the null space.
    """

    def __init__(self, model: mujoco.MjModel, site: str, joints: Sequence[str], orientation_weight_m: float = 0.25,
                 damping: float = 0.02, posture_gain: float = 0.1) -> None:
        self.model = model
        self.data = mujoco.MjData(model)
        self.site_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site)
        if self.site_id < 0:
            raise SceneError(f"IK: no site {site!r} in the model")
        ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name) for name in joints]
        if min(ids) < 0:
            raise SceneError(f"IK: joints {list(joints)} are not all in the model")
        self.qpos_adr = model.jnt_qposadr[ids]
        self.dof_adr = model.jnt_dofadr[ids]
        self.lower, self.upper = model.jnt_range[ids, 0], model.jnt_range[ids, 1]
        self.orientation_weight_m = orientation_weight_m
        self.damping = damping
        self.posture_gain = posture_gain
        self._jac_p = np.zeros((3, model.nv))
        self._jac_r = np.zeros((3, model.nv))

    def site_pose(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Site position [m] (3,) and rotation matrix (3, 3) at arm joints `q` [rad]."""
        self.data.qpos[self.qpos_adr] = q
        mujoco.mj_kinematics(self.model, self.data)
        return self.data.site_xpos[self.site_id].copy(), self.data.site_xmat[self.site_id].reshape(3, 3).copy()

    def solve(self, target: np.ndarray, rotation: np.ndarray | None, q_init: np.ndarray, posture: np.ndarray,
              iterations: int = 150, tolerance_m: float = 2e-4, tolerance_rad: float = 1e-3) -> np.ndarray:
        """Joint angles [rad] (J,) putting the site at `target` [m] with frame `rotation` (3, 3), or
        position only when `rotation` is None; stops early within both tolerances."""
        q = np.clip(np.asarray(q_init, dtype=np.float64).copy(), self.lower, self.upper)
        posture = np.asarray(posture, dtype=np.float64)
        target = np.asarray(target, dtype=np.float64)
        weight = self.orientation_weight_m
        for _ in range(iterations):
            pos, rot = self.site_pose(q)
            position_error = target - pos
            rotation_error = None if rotation is None else rotation_vector(rotation, rot)
            if np.linalg.norm(position_error) < tolerance_m and (
                    rotation_error is None or np.linalg.norm(rotation_error) < tolerance_rad):
                break
            mujoco.mj_comPos(self.model, self.data)
            mujoco.mj_jacSite(self.model, self.data, self._jac_p, self._jac_r, self.site_id)
            if rotation_error is None:
                error, jac = position_error, self._jac_p[:, self.dof_adr]
            else:
                error = np.concatenate([position_error, weight * rotation_error])
                jac = np.vstack([self._jac_p[:, self.dof_adr], weight * self._jac_r[:, self.dof_adr]])
            # J^T (J J^T + l^2 I)^-1, and the null-space projector of the same damped inverse
            inverse = np.linalg.solve(jac @ jac.T + self.damping**2 * np.eye(len(error)), jac).T
            step = inverse @ error + (np.eye(len(q)) - inverse @ jac) @ (self.posture_gain * (posture - q))
            q = np.clip(q + step, self.lower, self.upper)
        return q


def rotation_vector(goal: np.ndarray, current: np.ndarray) -> np.ndarray:
    """Rotation vector (3,) [rad] that turns frame `current` (3, 3) into `goal` (3, 3), world frame."""
    quat_goal, quat_now, diff = np.zeros(4), np.zeros(4), np.zeros(3)
    mujoco.mju_mat2Quat(quat_goal, np.ascontiguousarray(goal).reshape(-1))
    mujoco.mju_mat2Quat(quat_now, np.ascontiguousarray(current).reshape(-1))
    mujoco.mju_subQuat(diff, quat_goal, quat_now)  # in the current frame
    return current @ diff
