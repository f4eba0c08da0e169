"""Human-robot handover (paper 002): a Baxter-like arm meets a reaching human's palm.

The robot (Baxter's left arm, seven joints s0 s1 e0 e1 w0 w1 w2, see handover.xml) holds a
baton in a closed two-finger gripper; a kinematic human (human.py) reaches with the right
hand from rest to a handover point along a minimum-jerk path. The learner of paper 002
sees the palm and elbow (`obs/human/palm`, `obs/human/elbow`, (3,) m, world frame) at
50 Hz and commands the seven joint angles (`Command(joints=(7,))`).

Tasks (`positions`, label -> lateral y of the handover region's centre [m]; paper 002,
Sec. III-A and Fig. 3): "1" and "2" end on the robot's left (low and wide, high and
central), "3" starts on the robot's left, like every reach, and ends on its right. A
float position is a free lateral y in [-0.20, 0.42] m, with x and z interpolated between
the task centres.

Constructor parameters: `speed` (float in [0.4, 1.6], default 1.0, paper 002's test
time scales; None draws one per trial, uniform) scales the human's whole timing by
1/speed (`reset(..., speed=s)` overrides it for one trial); `image_size` (H, W) of the
one camera "scene" (default 96 x 128; paper 002 itself uses skeleton tracking, the
camera is for viewing episodes); `varied_reach` (default True): each reach gets its own
style (human.draw_style: a skewed speed profile, an undershooting primary submovement and
a corrective one); False gives every trial one symmetric minimum-jerk stroke, the human
of the first reproduction (docs/results/lstm before the variability study).

Variation, all from the reset seed: between people the shoulder position (+-3 cm, +-4
cm in height) and arm segment lengths (+-2 cm); between trials the end point within the
region (+-3 cm in x, +-4 cm in y and z), the rest pose (+-2 cm), the onset (0.2-0.4 s)
and the reach duration (1.8-2.0 s), both divided by the speed, and the reach style (from
default_rng([seed, 2]), so the draws above are those of a regular reach's trial).

Success: at the handover moment, when the palm stops (`handover_time()`), the robot's
hand (the gripper centre, `obs/ee_pos`) is within HANDOVER_TOLERANCE_M = 0.10 m of the
palm and the baton is still in the gripper. Paper 002 reports 5.9 +- 2.4 cm mean
end-effector error and about 5 cm at the trajectory's end (Fig. 7), and 3.8-9.5 cm
hand-to-hand distances for its successful tasks (Table II); 10 cm is a hand's reach.

Other streams: `obs/ee_pos` is the gripper centre [m]; `obs/gripper` is the finger
closure, 0 open .. 1 closed on the baton (the gripper stays closed unless commanded
open). The human's geoms do not collide: it is paper 002's tracked skeleton, an input.

Perturbations: "move_object" (task= label or y= [m]) retargets the human's reach to
another region from now on (smoothly, keeping the handover time if at least 0.5 s /
speed is left); "obstacle" (pos=, size= half sizes [m], default 6 cm) brings a green
box that collides with the arm and the baton, by default half way between the hand and
the point where the palm stops. The expert does not avoid it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from dpl_data.errors import SceneError
from teleop.scenes.arm_ik import ArmIK
from teleop.scenes.handover_expert import HandoverExpert, hand_rotation
from teleop.scenes.human import HumanBody, ReachStyle, ReachTrajectory, draw_body, draw_style
from teleop.scenes.scene import CameraSpec, Command, Expert, Scene

MODEL_PATH = Path(__file__).parent / "handover.xml"
JOINTS = ("s0", "s1", "e0", "e1", "w0", "w1", "w2")  # Baxter's left arm, paper 002 Table III
FINGERS = ("finger_left", "finger_right")
RATE_HZ = 50.0  # paper 002, Sec. II-C: recorded at 50 Hz, 20 ms steps
SPEED_RANGE = (0.4, 1.6)  # paper 002, Sec. II-D: test time scales 0.4x .. 1.6x
HANDOVER_TOLERANCE_M = 0.10  # paper 002: 5.9 cm mean end-effector error, ~5 cm at the end (Fig. 7)
BATON_HELD_M = 0.04  # the baton counts as held while its centre is this near the gripper centre

# Handover region centres for the palm [m], world frame; y is the label's value.
TASK_CENTRES_M = {"1": (0.78, 0.38, 1.05), "2": (0.78, 0.12, 1.22), "3": (0.80, -0.15, 1.12)}
REGION_HALF_M = np.array([0.03, 0.04, 0.04])  # end point spread within a region (uniform)
LATERAL_RANGE_M = (-0.20, 0.42)  # free positions: the human and the robot both reach these
ONSET_S = (0.2, 0.4)  # the human starts reaching (at speed 1) [s]
REACH_S = (1.8, 2.0)  # reach duration at speed 1 [s]: 0.3 + 1.9 + 0.4 hold = 2.6 s = 130 steps
MIN_CORRECTION_S = 0.5  # a retargeted reach lasts at least this long (at speed 1) [s]

# Start pose: the baton held in front of the robot's left side, hand pointing at the human.
HOME_Q = np.array([-0.25, -0.25, -0.10, 1.65, 0.0, -1.40, 0.10])  # [rad]
FINGER_CLOSED_Q = 0.045  # finger travel when fully closed [m] (handover.xml)
FINGER_HOLD_Q = 0.025  # travel at which the fingers touch the 4 cm baton [m]
SETTLE_S = 0.2  # physics run at reset so that the grip is loaded before time 0 [s]


class HandoverScene(Scene):
    """The handover task of paper 002; see the module docstring for parameters and criteria."""

    name = "handover"
    joint_names = JOINTS
    positions = {label: centre[1] for label, centre in TASK_CENTRES_M.items()}
    training_positions = ("1", "2", "3")  # paper 002 trains on every task
    default_rate_hz = RATE_HZ
    backdrop_geoms = ("backdrop", "backdrop_side")
    ee_site = "ee"
    initial_gripper = 1.0  # the baton is held from the start

    def __init__(self, speed: float | None = 1.0, image_size: tuple[int, int] = (96, 128),
                 varied_reach: bool = True) -> None:
        self.speed_setting = None if speed is None else _check_speed(speed)
        self.varied_reach = bool(varied_reach)
        size = tuple(int(v) for v in image_size)
        if len(size) != 2 or min(size) < 8:
            raise SceneError(f"handover: image_size must be (height, width) >= 8, got {image_size}")
        model = mujoco.MjModel.from_xml_path(str(MODEL_PATH))
        super().__init__(model, (CameraSpec("scene", size, size),))
        self._ik = ArmIK(model, "ee", JOINTS)
        self._arm_q = model.jnt_qposadr[[model.joint(j).id for j in JOINTS]]
        self._finger_q = model.jnt_qposadr[[model.joint(f).id for f in FINGERS]]
        self._arm_ctrl = np.array([model.actuator(j).id for j in JOINTS])
        self._finger_ctrl = np.array([model.actuator(f).id for f in FINGERS])
        self._ee = model.site("ee").id
        self._baton = model.body("baton").id
        self._baton_q = model.jnt_qposadr[model.joint("baton").id]
        self._mount = model.body("arm_mount").id
        self._obstacle = model.geom("obstacle").id
        self._obstacle_parked = (model.geom_pos[self._obstacle].copy(), model.geom_size[self._obstacle].copy())
        self._mocap = {part: model.body_mocapid[model.body(f"human_{part}").id]
                       for part in ("torso", "upper_arm", "forearm", "palm")}
        self.speed = 1.0
        self.body: HumanBody | None = None
        self.reach: ReachTrajectory | None = None
        self._handover: tuple[float, bool] | None = None  # (hand-palm distance [m], baton held)
        self._speed_override: float | None = None
        self.reset("1", 0, images=False)  # a valid trial from the start, so observe() works before any reset

    # --- the protocol -------------------------------------------------------------

    def reset(self, position: str | float = "1", seed: int = 0, images: bool = True,
              speed: float | None = None) -> dict[str, np.ndarray]:
        """Start a trial of task `position` ("1", "2", "3" or a lateral y [m]); `speed` overrides
        the constructor's for this trial."""
        self._speed_override = None if speed is None else _check_speed(speed)
        return super().reset(position, seed, images)

    def resolve_position(self, position: str | float) -> tuple[str, float]:
        label, value = super().resolve_position(position)
        if not label and not LATERAL_RANGE_M[0] <= value <= LATERAL_RANGE_M[1]:
            raise SceneError(f"handover: lateral position {value} m outside {LATERAL_RANGE_M}; "
                             f"or use a task: {', '.join(self.positions)}")
        return label, value

    def failure(self) -> str:
        """Why it is no handover ("" when the hand was within HANDOVER_TOLERANCE_M of the palm, baton held,
        when the palm stopped)."""
        if self._handover is None:
            return "no handover yet: the palm has not stopped"
        distance, held = self._handover
        if not held:
            return "baton lost: not in the gripper when the palm stopped"
        if distance > HANDOVER_TOLERANCE_M:
            return (f"hand too far: {100 * distance:.1f} cm from the palm when it stopped "
                    f"(limit {100 * HANDOVER_TOLERANCE_M:.0f})")
        return ""

    def expert(self) -> Expert:
        """The teacher for this trial; its variation comes from default_rng([seed, 1])."""
        return HandoverExpert(self, np.random.default_rng([self.seed, 1]))

    def handover_time(self) -> float:
        """When the human's palm stops, the handover moment [s] (later if retargeted late)."""
        return self.reach.handover_s

    def handover_distance(self) -> float | None:
        """Hand-to-palm distance at the handover moment [m]; None before it."""
        return None if self._handover is None else self._handover[0]

    def joint_positions(self) -> np.ndarray:
        """The arm's joint angles now [rad] (7,)."""
        return self.data.qpos[self._arm_q].copy()

    def solve_ik(self, target: np.ndarray, q_init: np.ndarray | None = None) -> np.ndarray:
        """Arm joints [rad] (7,) that put the gripper centre at `target` [m], hand pointing away
        from the shoulder (horizontally) and the baton upright."""
        target = np.asarray(target, dtype=np.float64)
        approach = target - self.data.xpos[self._mount]
        q_init = HOME_Q if q_init is None else q_init
        return self._ik.solve(target, hand_rotation(approach), q_init, posture=HOME_Q)

    def params(self) -> dict[str, Any]:
        """Base parameters plus the trial's speed and the drawn person and reach."""
        params = super().params()
        params.update({
            "speed": self.speed,
            "speed_setting": "random" if self.speed_setting is None else self.speed_setting,
            "image_size": list(self.cameras["scene"].store),
            "varied_reach": self.varied_reach,
        })
        if self.reach is not None:
            params["human"] = {
                "shoulder": self.body.shoulder.tolist(), "upper_arm_m": self.body.upper_arm_m,
                "forearm_m": self.body.forearm_m, "onset_s": self.reach.onset_s,
                "handover_s": self.reach.handover_s, "end": self.reach.end.tolist(),
                "style": self.reach.style.to_json(),
            }
        return params

    # --- perturbations ------------------------------------------------------------

    def move_object(self, task: str | None = None, y: float | None = None, to: str | float | None = None) -> None:
        """Retarget the human's reach from now on: to task `task` or to lateral `y` [m] (`to`: either,
        under the name every scene's move_object takes).

        The palm bends smoothly towards the new point; the handover time stays unless
        less than MIN_CORRECTION_S / speed is left, then it moves to now + that.
        """
        if to is not None and task is None and y is None:
            task, y = (to, None) if isinstance(to, str) else (None, float(to))
        if (task is None) == (y is None):
            raise SceneError(f"handover: move_object takes task= ({', '.join(self.positions)}) or y=, not both")
        if self._handover is not None:
            raise SceneError(f"handover: the human handed over at {self.reach.handover_s:.2f} s; too late to retarget")
        position = task if task is not None else float(y)
        _, value = self.resolve_position(position)
        end = _region_centre(value) + self._region_offset
        self.reach.retarget(self.time, end, MIN_CORRECTION_S / self.speed)

    def add_obstacle(self, pos: tuple[float, float, float] | None = None,
                     size: tuple[float, float, float] = (0.06, 0.06, 0.06)) -> None:
        """Show a box of half sizes `size` [m] at `pos` [m] that collides with the arm and baton.

        Default `pos`: half way between the hand now and the point where the palm stops.
        """
        size = np.asarray(size, dtype=np.float64)
        if size.shape != (3,) or not np.all(np.isfinite(size)) or np.any(size <= 0) or np.any(size > 0.5):
            raise SceneError(f"handover: obstacle size must be 3 half sizes in (0, 0.5] m, got {size.tolist()}")
        if pos is None:
            pos = 0.5 * (self.data.site_xpos[self._ee] + self.reach.end)
        pos = np.asarray(pos, dtype=np.float64)
        if pos.shape != (3,) or not np.all(np.isfinite(pos)):
            raise SceneError(f"handover: obstacle pos must be 3 finite values [m], got {pos.tolist()}")
        self._set_obstacle(pos, size, visible=True)

    # --- what the base asks for ---------------------------------------------------

    def _reset_state(self, position: float, rng: np.random.Generator) -> None:
        drawn_speed = rng.uniform(*SPEED_RANGE)  # drawn always, so fixed speeds keep the same stream
        self.body = draw_body(rng)
        self._region_offset = rng.uniform(-REGION_HALF_M, REGION_HALF_M)
        rest = self.body.rest_palm(rng)
        onset, duration = rng.uniform(*ONSET_S), rng.uniform(*REACH_S)
        speed = self._speed_override if self._speed_override is not None else self.speed_setting
        self.speed = float(drawn_speed if speed is None else speed)
        end = _region_centre(position) + self._region_offset
        style = draw_style(np.random.default_rng([self.seed, 2])) if self.varied_reach else ReachStyle()
        self.reach = ReachTrajectory(self.body, rest, end, onset / self.speed, duration / self.speed, style)
        self._handover = None
        self._size_human(self.body)
        self._set_obstacle(*self._obstacle_parked, visible=False)
        self.data.qpos[self._arm_q] = HOME_Q
        self.data.ctrl[self._arm_ctrl] = HOME_Q
        self.data.qpos[self._finger_q] = FINGER_HOLD_Q
        self.data.ctrl[self._finger_ctrl] = FINGER_CLOSED_Q
        mujoco.mj_kinematics(self.model, self.data)
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, self.data.site_xmat[self._ee])
        self.data.qpos[self._baton_q:self._baton_q + 3] = self.data.site_xpos[self._ee]
        self.data.qpos[self._baton_q + 3:self._baton_q + 7] = quat
        self._pose_human(0.0)
        for _ in range(int(round(SETTLE_S / self.model.opt.timestep))):
            mujoco.mj_step(self.model, self.data)
        self.data.time = 0.0

    def _apply_command(self, action: Command) -> None:
        if action.joints is not None:
            if action.joints.shape != (len(JOINTS),):
                raise SceneError(f"handover: joints command needs {len(JOINTS)} values ({', '.join(JOINTS)}), "
                                 f"got {action.joints.shape[0]}")
            self.data.ctrl[self._arm_ctrl] = action.joints
        elif action.ee_pos is not None:
            if action.ee_pos.shape != (3,):
                raise SceneError(f"handover: ee_pos command needs 3 values (x, y, z), got {action.ee_pos.shape[0]}")
            self.data.ctrl[self._arm_ctrl] = self.solve_ik(action.ee_pos, q_init=self.data.ctrl[self._arm_ctrl])
        if action.gripper is not None:
            self.data.ctrl[self._finger_ctrl] = action.gripper * FINGER_CLOSED_Q
        lower, upper = self.model.actuator_ctrlrange[self._arm_ctrl].T
        self.data.ctrl[self._arm_ctrl] = np.clip(self.data.ctrl[self._arm_ctrl], lower, upper)

    def _servo_targets(self) -> np.ndarray:
        return self.data.ctrl[self._arm_ctrl].copy()

    def _observe_state(self) -> dict[str, np.ndarray]:
        self._pose_human(self.time)
        mujoco.mj_kinematics(self.model, self.data)  # positions at this instant, not one step ago
        palm = self.reach.palm(self.time)
        closure = float(np.mean(self.data.qpos[self._finger_q])) / FINGER_HOLD_Q
        return {
            "obs/joints": self.data.qpos[self._arm_q].copy(),
            "obs/gripper": np.array([np.clip(closure, 0.0, 1.0)]),
            "obs/ee_pos": self.data.site_xpos[self._ee].copy(),
            "obs/human/palm": palm,
            "obs/human/elbow": self.body.elbow(palm),
        }

    def _step_hook_active(self) -> bool:
        return self._handover is None  # until the handover moment is recorded

    def _before_step(self, t: float) -> None:
        # The human's geoms never collide, so its mocap pose matters only when observed
        # (_observe_state poses it) and at the handover moment: no per-step posing.
        if self._handover is None and t >= self.reach.handover_s:
            self._pose_human(t)
            mujoco.mj_kinematics(self.model, self.data)
            hand = self.data.site_xpos[self._ee]
            distance = float(np.linalg.norm(hand - self.reach.palm(t)))
            held = float(np.linalg.norm(self.data.xpos[self._baton] - hand)) <= BATON_HELD_M
            self._handover = (distance, held)

    # --- helpers ------------------------------------------------------------------

    def _pose_human(self, t: float) -> None:
        """Put the mocap bodies of the human where its trajectory says at time `t`."""
        palm = self.reach.palm(t)
        elbow = self.body.elbow(palm)
        self.data.mocap_pos[self._mocap["torso"]] = self.body.torso_centre
        for part, start, end in (("upper_arm", self.body.shoulder, elbow), ("forearm", elbow, palm)):
            self.data.mocap_pos[self._mocap[part]] = start
            mujoco.mju_quatZ2Vec(self.data.mocap_quat[self._mocap[part]], end - start)
        self.data.mocap_pos[self._mocap["palm"]] = palm
        mujoco.mju_quatZ2Vec(self.data.mocap_quat[self._mocap["palm"]], palm - elbow)

    def _size_human(self, body: HumanBody) -> None:
        """Fit the arm capsules to this person's segment lengths."""
        for name, length in (("human_upper_arm", body.upper_arm_m), ("human_forearm", body.forearm_m - 0.06)):
            geom = self.model.geom(name).id
            half = 0.5 * length
            self.model.geom_size[geom, 1] = half
            self.model.geom_pos[geom] = (0.0, 0.0, half)
            self.model.geom_rbound[geom] = half + self.model.geom_size[geom, 0]
            self.model.geom_aabb[geom, 3:] = (self.model.geom_size[geom, 0],) * 2 + (self.model.geom_rbound[geom],)
            self.model.geom_aabb[geom, :3] = 0.0

    def _set_obstacle(self, pos: np.ndarray, size: np.ndarray, visible: bool) -> None:
        geom = self._obstacle
        self.model.geom_pos[geom] = pos
        self._resize_box(geom, size)
        self.model.geom_rgba[geom, 3] = 1.0 if visible else 0.0


def _check_speed(speed: float) -> float:
    try:
        value = float(speed)
    except (TypeError, ValueError):
        value = float("nan")
    if not SPEED_RANGE[0] <= value <= SPEED_RANGE[1]:
        raise SceneError(f"handover: speed must lie in [{SPEED_RANGE[0]}, {SPEED_RANGE[1]}], got {speed}")
    return value


def _region_centre(lateral_y: float) -> np.ndarray:
    """The palm's handover point for a lateral y [m]: x and z interpolated between the task centres."""
    centres = sorted(TASK_CENTRES_M.values(), key=lambda c: c[1])
    ys = [c[1] for c in centres]
    return np.array([np.interp(lateral_y, ys, [c[0] for c in centres]), lateral_y,
                     np.interp(lateral_y, ys, [c[2] for c in centres])])
