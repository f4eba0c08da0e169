"""Towel grasping of paper 001 (Stochastic SARNN): pinch a hanging towel and lift it.

The robot is a fixed torso with a stereo head and a left arm of 8 joints plus a
parallel gripper (9 joint values, as the paper's AIREC-Basic arm + gripper).
The towel is a MuJoCo `flexcomp` grid of 7 x 9 vertices (9 cm x 24 cm) whose
top row is pinned to a hanger; the hanger is a trolley that slides along a
horizontal bar in front of the robot, driven by a stiff position actuator, so a
moving hanger drags the cloth with real inertia. The cloth hangs flat and
free below its pinned top edge, like laundry clipped to a line.

How the towel is grasped: the gripper comes from below with its fingers pointing
up and open across the cloth (one finger in front of it, one behind), rises
until the bottom edge lies between the finger pads, closes, and lifts. Because
the top stays clipped to the hanger, "lifted clear" means the grasped lower part
is raised well above where it hung while the cloth folds below the clip.

Success (paper 001: "pinched and lifted the cloth between its grippers"): both
finger pads touch the cloth, and the cloth vertices within `GRASP_RADIUS_M` of
the grasp point are on average at least `LIFT_CLEAR_M` (5 cm) above their
hanging height.

Positions A-E (paper 001, Fig. 3a: left to right, A, C, E trained) are the
hanger's offsets along the bar in m, increasing to the robot's right.
The dynamic condition (paper 001, Fig. 3b) is `move_object(direction="A_to_E")`
or `"E_to_A"` (or `to=` a label or value), with `start_s` and `duration_s`.

The stereo head (left/right, 64 x 64) has a 12 cm baseline along the head's
horizontal axis; both cameras share the head's pitch and each is turned outward
about the head's own vertical axis (not the world's), so the rows of the two
images stay level with each other: a towel vertex lies on average 0.35 px apart
vertically in the two images over A-E (what remains is the keystone of the toe-out),
and about 41 of 64 columns overlap at the towel, as in paper 001, Sec. III-F.
tests/test_towel_stereo.py measures both on the projected cloth vertices.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from dpl_data.errors import SceneError
from teleop.scenes.arm_ik import ArmIK
from teleop.scenes.min_jerk import min_jerk
from teleop.scenes.scene import CameraSpec, Command, Expert, Scene

MODEL_PATH = Path(__file__).parent / "towel.xml"

POSITION_SPACING_M = 0.07  # spacing of the hanging positions along the bar (our choice, fits the arm's reach)
POSITIONS_M = {label: (i - 2) * POSITION_SPACING_M for i, label in enumerate("ABCDE")}
TRAINING_POSITIONS = ("A", "C", "E")  # paper 001, Sec. IV: demonstrations at A, C and E
BAR_CENTRE_Y_M = 0.12  # world y of position C (in front of the left shoulder)

IMAGE_SIZE = (64, 64)  # paper 001, Sec. IV: stereo images of 64 x 64 x 3
STEREO_BASELINE_M = 0.12  # ZED 2 baseline (Stereolabs data sheet)
# The three below are chosen together (a search over the projected towel vertices at A-E):
# the wide field (the ZED 2 sees 110 deg across) keeps the towel inside both images at A
# and E although each camera is turned outward; the toe-out then gives the 41-column overlap.
CAMERA_FOVY_DEG = 105.0
CAMERA_TOE_OUT_RAD = 0.304  # each camera turned outward about the head's vertical: 41 of 64 columns overlap
HEAD_LOOK_AT = np.array([0.40, 0.09, 1.00])  # world point the head faces: the towel's middle, a little right of C
OVERVIEW_POS, OVERVIEW_LOOK_AT = np.array([1.0, 0.8, 1.45]), np.array([0.25, 0.08, 0.95])  # checking only

ARM_JOINTS = ("shoulder_yaw", "shoulder_pitch", "shoulder_roll", "upper_arm_yaw",
              "elbow_pitch", "forearm_yaw", "wrist_pitch", "wrist_roll")
FINGER_TRAVEL_M = 0.032  # each finger's stroke; open gap between pads 66 mm
HOME_EE_M = np.array([0.16, 0.22, 0.80])  # grasp point at rest: low in front of the shoulder, fingers up
GRASP_ROT = np.diag([-1.0, 1.0, -1.0])  # pinch frame: fingers up (site -z = world +z), opening along world x

TOWEL_GRID = (7, 9)  # vertices across x down (issue: "e.g. 7x9 vertices")
# towel.xml spaces the columns 1.5 cm apart: 9 cm across. At 18 cm a demonstration replayed open
# loop still pinched the towel 7 cm (one position) away, so B and D were solved by replaying A, C
# or E (issue 10); at 9 cm that replay misses (tests/test_eval_hard_conditions.py).
GRASP_RADIUS_M = 0.035  # cloth vertices this close to the grasp point count as grasped
LIFT_CLEAR_M = 0.05  # grasped cloth must rise this far above where it hung (issue: "e.g. 5 cm")
SETTLE_S = 6.0  # the cloth settles under gravity once, at construction (the 9 cm towel still swayed 2.6 mm after 3 s)

MOVE_DIRECTIONS = {"A_to_E": ("A", "E"), "E_to_A": ("E", "A")}


def _look_rotation(direction: np.ndarray) -> np.ndarray:
    """Camera frame (columns x right, y up, z back) looking along `direction`, horizon level."""
    forward = direction / np.linalg.norm(direction)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    return np.column_stack([right, up, -forward])


def _quat(rotation: np.ndarray) -> np.ndarray:
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, rotation.reshape(-1))
    return quat


def _rot_y(angle: float) -> np.ndarray:
    """Rotation by `angle` [rad] about y: in a camera frame, a turn about the camera's own vertical."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def build_model(timestep: float) -> mujoco.MjModel:
    """Compile towel.xml with the stereo head aimed at the towel and the given timestep [s]."""
    spec = mujoco.MjSpec.from_file(str(MODEL_PATH))
    spec.option.timestep = timestep
    head = spec.body("head")
    view = HEAD_LOOK_AT - np.asarray(head.pos)
    yaw = float(np.arctan2(view[1], view[0]))
    head_frame = _look_rotation(view)  # pitched down at the towel, its x axis (the baseline) level
    for name, side in (("left", 1.0), ("right", -1.0)):
        camera = spec.camera(name)
        camera.pos = [0.065 * np.cos(yaw) - side * STEREO_BASELINE_M / 2 * np.sin(yaw),
                      0.065 * np.sin(yaw) + side * STEREO_BASELINE_M / 2 * np.cos(yaw), 0.0]
        camera.fovy = CAMERA_FOVY_DEG
        # toe-out about the head's vertical: a turn about the world vertical combined with
        # the pitch would tilt the two images' rows against each other (1.8-5.2 px before)
        camera.quat = _quat(head_frame @ _rot_y(side * CAMERA_TOE_OUT_RAD))
    spec.camera("overview").pos = OVERVIEW_POS
    spec.camera("overview").quat = _quat(_look_rotation(OVERVIEW_LOOK_AT - OVERVIEW_POS))
    return spec.compile()


class TowelScene(Scene):
    """Pinch and lift a towel hanging at one of five positions on a bar; the hanger can move.

    timestep: physics step [s]; 4 ms keeps the cloth stable and an episode fast.

    Commands: `joints` (8,) [rad] go straight to the arm's position servos; `ee_pos` (3,) [m]
    is solved by `solve_ik` with the gripper held in the pinch orientation (fingers up,
    opening across the cloth); `gripper` 0 open .. 1 closed drives both fingers.
    """

    name = "towel"
    joint_names = ARM_JOINTS
    positions = POSITIONS_M
    training_positions = TRAINING_POSITIONS
    default_rate_hz = 10.0  # paper 001, Sec. IV: 10 Hz
    backdrop_geoms = ("backdrop", "floor")
    ee_site = "grasp"

    def __init__(self, timestep: float = 0.004) -> None:
        if not np.isfinite(timestep) or not 0.0005 <= timestep <= 0.01:
            raise SceneError(f"towel: timestep must lie in [0.0005, 0.01] s, got {timestep}")
        model = build_model(timestep)
        cameras = tuple(CameraSpec(name, IMAGE_SIZE, IMAGE_SIZE) for name in ("left", "right"))
        super().__init__(model, cameras)
        m = self.model
        self._arm_qpos = np.array([m.jnt_qposadr[m.joint(j).id] for j in ARM_JOINTS])
        self._arm_dof = np.array([m.jnt_dofadr[m.joint(j).id] for j in ARM_JOINTS])
        self._arm_act = np.array([m.actuator(j).id for j in ARM_JOINTS])
        self._arm_range = np.array([m.jnt_range[m.joint(j).id] for j in ARM_JOINTS])
        self._finger_qpos = np.array([m.jnt_qposadr[m.joint(f).id] for f in ("finger_a", "finger_b")])
        self._finger_act = np.array([m.actuator(f).id for f in ("finger_a", "finger_b")])
        self._hanger_qpos = m.jnt_qposadr[m.joint("hanger_slide").id]
        self._hanger_act = m.actuator("hanger_drive").id
        self._site = m.site("grasp").id
        self._pads = (m.geom("finger_a_pad").id, m.geom("finger_b_pad").id)
        self._towel = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_FLEX, "towel")
        if m.flex_vertnum[self._towel] != TOWEL_GRID[0] * TOWEL_GRID[1]:
            raise SceneError(f"towel: towel.xml's grid has {m.flex_vertnum[self._towel]} vertices, "
                             f"TOWEL_GRID expects {TOWEL_GRID[0] * TOWEL_GRID[1]}")
        self._obstacle = m.geom("obstacle").id
        self._ik_data = mujoco.MjData(m)  # for the cloth's rest shape
        # position first; one radian of hand orientation weighs as 0.3 m
        self._ik = ArmIK(m, "grasp", ARM_JOINTS, orientation_weight_m=0.3, damping=0.03)
        home_seed = np.array([0, -0.3, 0, 0, -1.3, 0, -1.6, 0.0])
        self.home_joints = self._ik.solve(HOME_EE_M, GRASP_ROT, home_seed, posture=home_seed, iterations=40,
                                          tolerance_m=1e-6, tolerance_rad=1e-5)
        self._settled_qpos, self._settled_qvel = self._settle()
        self._rest_vertices = self._vertices_at(self._settled_qpos)
        self._motion: tuple[float, float, float, float] | None = None  # start_s, duration_s, from_m, to_m
        self._obstacle_params: dict[str, Any] | None = None
        self._arm_target = self.home_joints.copy()

    # --- model set-up -------------------------------------------------------------

    def _settle(self) -> tuple[np.ndarray, np.ndarray]:
        """Let the cloth hang still under gravity once; every reset starts from this state."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        d.qpos[self._arm_qpos] = self.home_joints
        d.ctrl[self._arm_act] = self.home_joints
        for _ in range(int(round(SETTLE_S / m.opt.timestep))):
            mujoco.mj_step(m, d)
        qpos, qvel = d.qpos.copy(), d.qvel.copy()
        qvel[:] = 0.0
        return qpos, qvel

    def _vertices_at(self, qpos: np.ndarray) -> np.ndarray:
        self._ik_data.qpos[:] = qpos
        mujoco.mj_kinematics(self.model, self._ik_data)
        mujoco.mj_flex(self.model, self._ik_data)
        return self._ik_data.flexvert_xpos.copy()

    # --- the protocol -------------------------------------------------------------

    def _reset_state(self, position: float, rng: np.random.Generator) -> None:
        if abs(position) > self.model.jnt_range[self.model.joint("hanger_slide").id][1]:
            raise SceneError(f"towel: position {position} m is off the bar; use A-E or |value| <= 0.3")
        d = self.data
        d.qpos[:] = self._settled_qpos
        d.qvel[:] = self._settled_qvel
        d.qpos[self._hanger_qpos] = position
        d.ctrl[:] = 0.0
        d.ctrl[self._arm_act] = self.home_joints
        d.ctrl[self._hanger_act] = position
        self._arm_target = self.home_joints.copy()
        self._motion = None
        self._obstacle_params = None  # the base reset has switched its contacts off again

    def _apply_command(self, action: Command) -> None:
        if action.joints is not None:
            if action.joints.shape != (len(ARM_JOINTS),):
                raise SceneError(f"towel: joints command needs {len(ARM_JOINTS)} values "
                                 f"({', '.join(ARM_JOINTS)}), got {action.joints.shape[0]}")
            self._arm_target = np.clip(action.joints, self._arm_range[:, 0], self._arm_range[:, 1])
        elif action.ee_pos is not None:
            if action.ee_pos.shape != (3,):
                raise SceneError(f"towel: ee_pos command needs 3 values (x, y, z), got {action.ee_pos.shape[0]}")
            self._arm_target = self.solve_ik(action.ee_pos, GRASP_ROT, seed=self._arm_target)
        self.data.ctrl[self._arm_act] = self._arm_target
        if action.gripper is not None:
            self.data.ctrl[self._finger_act] = action.gripper * FINGER_TRAVEL_M

    def _servo_targets(self) -> np.ndarray:
        return self._arm_target.copy()

    def _observe_state(self) -> dict[str, np.ndarray]:
        d = self.data
        closed = np.clip(d.qpos[self._finger_qpos].mean() / FINGER_TRAVEL_M, 0.0, 1.0)
        return {"obs/joints": d.qpos[self._arm_qpos].copy(),
                "obs/gripper": np.array([closed]),
                "obs/ee_pos": d.site_xpos[self._site].copy()}

    def _step_hook_active(self) -> bool:
        return self._motion is not None  # the hanger is driven step by step only while it moves

    def _before_step(self, t: float) -> None:
        start, duration, source, target = self._motion
        s = min_jerk((t - start) / duration)  # a person pushing the hanger
        self.data.ctrl[self._hanger_act] = source + (target - source) * s

    def failure(self) -> str:
        """Why the cloth is not pinched and lifted clear ("" when it is); see the module's "Success"."""
        grasped = self.grasped_vertices()
        if grasped.size == 0:
            return f"nothing grasped: no cloth within {100 * GRASP_RADIUS_M:.1f} cm of the grasp point"
        touching = sum(self.pad_touches_towel(pad) for pad in self._pads)
        if touching < len(self._pads):
            return f"not pinched: {touching} of {len(self._pads)} finger pads touch the cloth"
        rise = float((self.data.flexvert_xpos[grasped, 2] - self._rest_vertices[grasped, 2]).mean())
        if rise < LIFT_CLEAR_M:
            return f"not lifted clear: the grasped cloth rose {100 * rise:.1f} cm (at least {100 * LIFT_CLEAR_M:.1f})"
        return ""

    def expert(self) -> Expert:
        from teleop.scenes.towel_expert import TowelExpert

        return TowelExpert(self)

    # --- true state the expert and the tests read ------------------------------------

    @property
    def grasp_point(self) -> np.ndarray:
        """World position [m] of the point between the finger pads."""
        return self.data.site_xpos[self._site].copy()

    @property
    def hanger_position(self) -> float:
        """The hanger's offset along the bar [m] (positions A-E are values of it)."""
        return float(self.data.qpos[self._hanger_qpos])

    def towel_vertices(self) -> np.ndarray:
        """(63, 3) world positions of the cloth vertices [m]."""
        return self.data.flexvert_xpos.copy()

    def towel_bottom_edge(self) -> np.ndarray:
        """World position [m] of the middle of the towel's free bottom edge, where the expert pinches."""
        columns, rows = TOWEL_GRID
        middle = [(columns // 2 + k) * rows for k in (-1, 0, 1)]  # vertex id = column * rows + row
        return self.data.flexvert_xpos[middle].mean(axis=0)

    def grasped_vertices(self) -> np.ndarray:
        """Ids of the cloth vertices near the grasp point."""
        distance = np.linalg.norm(self.data.flexvert_xpos - self.grasp_point, axis=1)
        return np.flatnonzero(distance <= GRASP_RADIUS_M)

    def pad_touches_towel(self, pad: int) -> bool:
        contacts = self.data.contact
        n = self.data.ncon
        geoms, flexes = contacts.geom[:n], contacts.flex[:n]
        return bool(np.any(((geoms[:, 0] == pad) & (flexes[:, 1] == self._towel))
                           | ((geoms[:, 1] == pad) & (flexes[:, 0] == self._towel))))

    # --- inverse kinematics -------------------------------------------------------------

    def solve_ik(self, position: np.ndarray, rotation: np.ndarray = GRASP_ROT,
                 seed: np.ndarray | None = None, iterations: int = 40) -> np.ndarray:
        """Arm joints [rad] that put the grasp point at `position` [m] with gripper frame `rotation`.

        The shared damped-least-squares solver (arm_ik.py), with a pull toward the
        home posture so the redundant 8-joint arm keeps a natural elbow.
        """
        q_init = self.home_joints if seed is None else seed
        return self._ik.solve(position, rotation, q_init, posture=self.home_joints, iterations=iterations,
                              tolerance_m=1e-5, tolerance_rad=1e-4)

    # --- perturbations and parameters ---------------------------------------------------

    def move_object(self, direction: str | None = None, to: str | float | None = None,
                    start_s: float | None = None, duration_s: float = 6.0) -> None:
        """Carry the hanger along the bar: direction "A_to_E" / "E_to_A", or `to` a position.

        The hanger leaves its current place at `start_s` [s after reset; default now] and
        arrives after `duration_s` [s] on a minimum-jerk profile.
        """
        if (direction is None) == (to is None):
            raise SceneError("towel: move_object needs exactly one of direction (A_to_E, E_to_A) or to")
        if direction is not None:
            if direction not in MOVE_DIRECTIONS:
                raise SceneError(f"towel: unknown direction {direction!r}; choose from {', '.join(MOVE_DIRECTIONS)}")
            target = self.positions[MOVE_DIRECTIONS[direction][1]]
        else:
            target = self.resolve_position(to)[1]
            if abs(target) > 0.3:
                raise SceneError(f"towel: move target {target} m is off the bar; use A-E or |value| <= 0.3")
        start = self.time if start_s is None else float(start_s)
        if not np.isfinite(start) or start < 0 or not np.isfinite(duration_s) or duration_s <= 0:
            raise SceneError(f"towel: need start_s >= 0 and duration_s > 0, got {start_s}, {duration_s}")
        source = float(self.data.ctrl[self._hanger_act])
        self._motion = (start, float(duration_s), source, float(target))

    def add_obstacle(self, pos: tuple[float, float, float] = (0.25, 0.15, 0.85),
                     size: tuple[float, float, float] = (0.03, 0.03, 0.03)) -> None:
        """Enable a solid box [m] (centre, half-sizes) in the arm's path; off again at reset."""
        pos_arr, size_arr = np.asarray(pos, dtype=float), np.asarray(size, dtype=float)
        if pos_arr.shape != (3,) or size_arr.shape != (3,) or np.any(size_arr <= 0) or np.any(size_arr > 0.3):
            raise SceneError(f"towel: obstacle needs pos (3,) and size (3,) in (0, 0.3] m, got {pos}, {size}")
        self.model.geom_pos[self._obstacle] = pos_arr
        self._resize_box(self._obstacle, size_arr)
        self.model.geom_rgba[self._obstacle, 3] = 1.0
        self._set_collisions(self._obstacle, 1, 1)
        self._obstacle_params = {"pos": pos_arr.tolist(), "size": size_arr.tolist()}

    def params(self) -> dict[str, Any]:
        params = super().params()
        start, duration, source, target = self._motion if self._motion else (None, None, None, None)
        params.update({
            "towel_grid": list(TOWEL_GRID),
            "positions": dict(self.positions),
            "move_object": None if self._motion is None else
            {"start_s": start, "duration_s": duration, "from_m": source, "to_m": target},
            "obstacle": self._obstacle_params,
            "success": {"lift_clear_m": LIFT_CLEAR_M, "grasp_radius_m": GRASP_RADIUS_M},
        })
        return params
