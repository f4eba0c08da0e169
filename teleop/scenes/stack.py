"""Sport Stacking 3-cup pyramid (paper 000, QDM-RNN): pick three nested cups, build a pyramid.

A planar three-joint arm (revolute joints about X) moves its hand in the Y-Z
plane at x = 0, as paper 000's robot, whose hand was commanded in the YZ plane;
its wrist keeps the two-finger gripper pointing down, the fingers close along X
on a cup's wall and hold it by friction. Three hollow cups (cup.py) stand nested
mouth down on one of five start spots A-E, 10 cm apart along Y. Paper 000
(Sec. IV-C, Fig. 2(C)) spaced its training spots A, C and E 10 cm apart, with B
and D halfway between: here they are twice as far apart (docs/results/qdm/attempt-3;
at the paper's spacing qdm fails at B and D as here, attempt-5). The task: take
them one by one, place the first left, the second right beside it, and the third
on top, bridging the two.

The pyramid is built left of (towards -Y from) the start spot, so the motion at
every position is the same motion shifted along Y, and intermediate positions
interpolate trained ones (paper 000 trains on A, C, E and tests B, D).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from dpl_data.errors import SceneError
from teleop.scenes.cup import CUP_HEIGHT_M, CUP_MOUTH_RADIUS_M, NEST_PITCH_M, add_cup
from teleop.scenes.scene import CameraSpec, Command, Expert, Scene

XML_PATH = Path(__file__).parent / "stack.xml"

PAPER_RENDER_HW = (400, 650)  # paper 000: camera images 650 x 400 pixels (render_size=PAPER_RENDER_HW)
HEAD_RENDER_HW = (160, 260)  # default: 4x the stored size, area-resampled down (cost: README, Scenes)
HEAD_STORE_HW = (40, 65)  # paper 000: resized to 65 x 40 for training
PLANE_X_M = 0.0  # the hand's plane; x of ee commands is ignored
SHOULDER_YZ_M = np.array([-0.09, 0.56])  # stack.xml, body upper_arm
UPPER_ARM_M = 0.28  # stack.xml, shoulder to elbow
FOREARM_M = 0.28  # stack.xml, elbow to wrist
HAND_M = 0.16  # stack.xml, wrist to the grip site between the pads
FINGER_TRAVEL_M = 0.04  # stack.xml, finger slide range: 0 open .. 0.04 closed
HOME_EE_YZ_M = np.array([-0.09, 0.27])  # hand above the middle of the workspace
CUP_RGBA = (0.85, 0.12, 0.1, 1.0)  # red sport-stacking cups, apart from table and backdrop
NEST_GAP_M = 0.0003  # cups start this much above their nested rest and settle
SETTLE_S = 0.4  # physics settled at reset before the first observation
START_JITTER_M = 0.002  # human placement of the stack: +-2 mm along Y
START_YAW_JITTER_RAD = math.radians(4.0)

# Success thresholds (see StackScene.failure).
TILT_KNOCKED_DEG = 20.0  # any cup tipped past this at any time: knocked over
TILT_UPRIGHT_DEG = 10.0  # every cup this upright at the end
RIM_ON_TABLE_M = 0.008  # a base cup's rim at most this above the table
BASE_SPACING_M = (0.07, 0.105)  # centre distance of the base cups: touching .. still bridgeable
BASE_ALIGN_X_M = 0.02  # base cups side by side along Y: |dx| at most this
TOP_CENTRE_M = 0.018  # top cup's centre within this of the base cups' midpoint (y and x)
TOP_RIM_MIN_M = CUP_HEIGHT_M - 0.01  # top cup's rim at least this high: resting on the others
AT_REST_MPS = 0.05  # every cup slower than this: the pyramid stands, it is not falling


class StackScene(Scene):
    """Three nested cups at a start spot A-E (y = -0.2 .. 0.2 m) and an arm in the Y-Z plane.

    Parameters: `render_size` and `store_size` (H, W) of the head camera
    (default 160 x 260 rendered and area-resampled to 40 x 65 stored, as paper
    000 stores them; `render_size=PAPER_RENDER_HW` renders the paper's 400 x 650); `timestep` [s]
    of the physics (default 0.001: at 2 ms a held cup creeps down the fingers).

    Commands: `Command(ee_pos=(y, z))` or `(x, y, z)` with x ignored (the plane
    is x = 0; analytic IK, unreachable targets are clamped to the reach),
    or `Command(joints=(shoulder, elbow, wrist))` [rad] (wins over ee_pos);
    `gripper` 0 open .. 1 closed. `obs/gripper` is the measured finger closure
    (about 0.45 when holding a cup). Success: see `failure`.
    """

    name = "stack"
    joint_names = ("shoulder", "elbow", "wrist")
    positions = {"A": -0.2, "B": -0.1, "C": 0.0, "D": 0.1, "E": 0.2}  # 2x paper 000's spacing (see above)
    training_positions = ("A", "C", "E")  # paper 000 trains on A, C, E and tests B, D
    default_rate_hz = 10.0  # paper 000: demonstrations at 10 Hz
    ee_site = "grip"
    cup_names = ("cup_bottom", "cup_middle", "cup_top")  # nested order at the start

    def __init__(self, render_size: tuple[int, int] = HEAD_RENDER_HW, store_size: tuple[int, int] = HEAD_STORE_HW,
                 timestep: float = 0.001) -> None:
        render_size = _check_size("render_size", render_size)
        store_size = _check_size("store_size", store_size)
        if not (np.isfinite(timestep) and 0.0002 <= timestep <= 0.005):
            raise SceneError(f"stack: timestep must lie in [0.0002, 0.005] s, got {timestep}")
        spec = mujoco.MjSpec.from_file(str(XML_PATH))
        spec.option.timestep = float(timestep)
        for k, name in enumerate(self.cup_names):
            add_cup(spec.worldbody, name, np.array([0.0, 0.3 * k, 0.0]), CUP_RGBA)
        super().__init__(spec.compile(), (CameraSpec("head", render_size, store_size),))
        m = self.model
        self._joint_qpos = np.array([m.jnt_qposadr[m.joint(n).id] for n in self.joint_names])
        self._joint_range = np.array([m.jnt_range[m.joint(n).id] for n in self.joint_names])
        self._finger_qpos = np.array([m.jnt_qposadr[m.joint(n).id] for n in ("finger_left", "finger_right")])
        self._arm_act = np.array([m.actuator(n).id for n in self.joint_names])
        self._finger_act = np.array([m.actuator(n).id for n in ("finger_left", "finger_right")])
        self._grip_site = m.site("grip").id
        self._cup_bodies = np.array([m.body(n).id for n in self.cup_names])
        self._cup_qpos = np.array([m.jnt_qposadr[m.joint(f"{n}/free").id] for n in self.cup_names])
        self._cup_qvel = np.array([m.jnt_dofadr[m.joint(f"{n}/free").id] for n in self.cup_names])
        self._finger_bodies = {m.body("finger_left").id, m.body("finger_right").id}
        self._obstacle = m.geom("obstacle").id
        self._obstacle_rgba = m.geom_rgba[self._obstacle].copy()
        self._render_size, self._store_size = render_size, store_size
        self.start_spot = np.zeros(2)  # (x, y) [m] of the cups not yet picked
        self._min_cos_tilt = 1.0
        self._gripper_cmd = 0.0

    # --- the protocol -------------------------------------------------------------

    def _reset_state(self, position: float, rng: np.random.Generator) -> None:
        q = self.inverse_kinematics(HOME_EE_YZ_M)
        self.data.qpos[self._joint_qpos] = q
        self.data.ctrl[self._arm_act] = q
        self.data.ctrl[self._finger_act] = 0.0
        self._gripper_cmd = 0.0
        y = position + rng.uniform(-START_JITTER_M, START_JITTER_M)
        yaw = rng.uniform(-START_YAW_JITTER_RAD, START_YAW_JITTER_RAD)
        quat = np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])
        for k, adr in enumerate(self._cup_qpos):
            self.data.qpos[adr:adr + 3] = (PLANE_X_M, y, k * (NEST_PITCH_M + NEST_GAP_M))
            self.data.qpos[adr + 3:adr + 7] = quat
        self.start_spot = np.array([PLANE_X_M, y])
        mujoco.mj_forward(self.model, self.data)
        for _ in range(int(round(SETTLE_S / self.model.opt.timestep))):
            mujoco.mj_step(self.model, self.data)
        self.data.time = 0.0
        self._min_cos_tilt = float(np.min(self.data.xmat[self._cup_bodies, 8]))

    def _apply_command(self, action: Command) -> None:
        if action.joints is not None:
            if action.joints.shape != (3,):
                raise SceneError(f"stack: joints command needs 3 values {self.joint_names}, "
                                 f"got {action.joints.shape[0]}")
            q = np.clip(action.joints, self._joint_range[:, 0], self._joint_range[:, 1])
            self.data.ctrl[self._arm_act] = q
        elif action.ee_pos is not None:
            if action.ee_pos.shape not in ((2,), (3,)):
                raise SceneError(f"stack: ee_pos command needs (y, z) or (x, y, z) [m], "
                                 f"got {action.ee_pos.shape[0]} values")
            self.data.ctrl[self._arm_act] = self.inverse_kinematics(action.ee_pos[-2:])
        if action.gripper is not None:
            self._gripper_cmd = action.gripper
            self.data.ctrl[self._finger_act] = action.gripper * FINGER_TRAVEL_M

    def _servo_targets(self) -> np.ndarray:
        return self.data.ctrl[self._arm_act].copy()

    def _ee_target(self, ee_pos: np.ndarray) -> np.ndarray:
        return np.array([PLANE_X_M, *ee_pos[-2:]])  # the plane's x, whatever x was asked

    def _observe_state(self) -> dict[str, np.ndarray]:
        closure = float(np.mean(self.data.qpos[self._finger_qpos])) / FINGER_TRAVEL_M
        return {"obs/joints": self.data.qpos[self._joint_qpos].copy(),
                "obs/gripper": np.array([min(max(closure, 0.0), 1.0)]),
                "obs/ee_pos": self.data.site_xpos[self._grip_site].copy()}

    def _after_advance(self) -> None:
        # Tilt tracking for "nothing knocked over", at the command rate: the smallest cos(tilt) seen.
        # (Per physics step in Python it cost about 8 % of the physics; a cup falls over in far
        # longer than one command period, so the check misses nothing.)
        cos_tilt = float(np.min(self.data.xmat[self._cup_bodies, 8]))
        if cos_tilt < self._min_cos_tilt:
            self._min_cos_tilt = cos_tilt

    def failure(self) -> str:
        """Why the pyramid does not stand after the robot let go ("" when it does), the first check that fails.

        Thresholds: no cup ever tipped past 20 deg (checked after every advance);
        at the end every cup upright within 10 deg and slower than 0.05 m/s; no
        finger touching a cup; two cups with rims within 8 mm of the table,
        centres 7.0-10.5 cm apart along Y and within 2 cm in X; the third with
        its rim at least 8.5 cm high (on the others), its centre within 1.8 cm
        of their midpoint in Y and X.
        """
        knocked = self.max_tilt_deg()
        if knocked > TILT_KNOCKED_DEG:
            return f"knocked over: a cup tipped {knocked:.0f} deg (limit {TILT_KNOCKED_DEG:.0f})"
        tilt = np.degrees(np.arccos(np.clip(self.data.xmat[self._cup_bodies, 8], -1, 1))).max()
        if tilt > TILT_UPRIGHT_DEG:
            return f"a cup leans: {tilt:.0f} deg at the end (limit {TILT_UPRIGHT_DEG:.0f})"
        speed = max(np.linalg.norm(self.data.qvel[adr:adr + 3]) for adr in self._cup_qvel)
        if speed > AT_REST_MPS:
            return f"a cup moves: {speed:.3f} m/s at the end (limit {AT_REST_MPS:.3f})"  # 0.05 would hide the side
        if self._fingers_touch_cup():
            return "not let go: a finger touches a cup"
        rims = self.data.xpos[self._cup_bodies]
        order = np.argsort(rims[:, 2])
        left, right = sorted((rims[order[0]], rims[order[1]]), key=lambda p: p[1])
        top = rims[order[2]]
        base_rim = max(left[2], right[2])
        if base_rim > RIM_ON_TABLE_M:
            return (f"no base pair: the second-lowest rim {100 * base_rim:.1f} cm above the table "
                    f"(limit {100 * RIM_ON_TABLE_M:.1f})")
        spacing = right[1] - left[1]
        if not BASE_SPACING_M[0] <= spacing <= BASE_SPACING_M[1]:
            return (f"base cups spaced wrong: {100 * spacing:.1f} cm apart "
                    f"({100 * BASE_SPACING_M[0]:.1f}-{100 * BASE_SPACING_M[1]:.1f})")
        apart_x = abs(right[0] - left[0])
        if apart_x > BASE_ALIGN_X_M:
            return (f"base cups not side by side: {100 * apart_x:.1f} cm apart in x "
                    f"(limit {100 * BASE_ALIGN_X_M:.1f})")
        if top[2] < TOP_RIM_MIN_M:
            return f"top cup not on the others: its rim {100 * top[2]:.1f} cm high (at least {100 * TOP_RIM_MIN_M:.1f})"
        middle = (left + right) / 2
        off = float(np.abs(top[:2] - middle[:2]).max())
        if off > TOP_CENTRE_M:
            return f"top cup off-centre: {100 * off:.1f} cm from the base cups' middle (limit {100 * TOP_CENTRE_M:.1f})"
        return ""

    def expert(self) -> Expert:
        from teleop.scenes.stack_expert import StackExpert

        return StackExpert(self, np.random.default_rng([self.seed, 1]))

    # --- the arm ------------------------------------------------------------------

    def inverse_kinematics(self, ee_yz: np.ndarray) -> np.ndarray:
        """Joint angles [rad] putting the grip site at (y, z) [m], hand pointing down, elbow out to -Y.

        Targets out of reach are moved onto the edge of the reach along the
        line from the shoulder.
        """
        wrist = np.asarray(ee_yz, dtype=np.float64) + (0.0, HAND_M)
        offset = wrist - SHOULDER_YZ_M
        reach = float(np.hypot(*offset))
        lo, hi = abs(UPPER_ARM_M - FOREARM_M) + 0.08, UPPER_ARM_M + FOREARM_M - 0.005
        if reach < 1e-9:
            offset, reach = np.array([0.0, -lo]), lo
        if not lo <= reach <= hi:
            offset = offset * (min(max(reach, lo), hi) / reach)
            reach = float(np.hypot(*offset))
        cos_elbow = (reach**2 - UPPER_ARM_M**2 - FOREARM_M**2) / (2 * UPPER_ARM_M * FOREARM_M)
        elbow = math.acos(min(max(cos_elbow, -1.0), 1.0))
        direction = math.atan2(offset[0], -offset[1])  # 0 = straight down, + towards +Y
        shoulder = direction - math.atan2(FOREARM_M * math.sin(elbow), UPPER_ARM_M + FOREARM_M * math.cos(elbow))
        q = np.array([shoulder, elbow, -(shoulder + elbow)])
        return np.clip(q, self._joint_range[:, 0], self._joint_range[:, 1])

    # --- state the expert and the tests read --------------------------------------

    def cup_pose(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """(rim centre (3,) [m], rotation (3, 3)) of cup `name` (one of `cup_names`)."""
        if name not in self.cup_names:
            raise SceneError(f"stack: no cup {name!r}; cups: {', '.join(self.cup_names)}")
        body = self._cup_bodies[self.cup_names.index(name)]
        return self.data.xpos[body].copy(), self.data.xmat[body].reshape(3, 3).copy()

    def cup_top(self, name: str) -> np.ndarray:
        """Centre of the closed top (3,) [m] of cup `name`."""
        rim, rot = self.cup_pose(name)
        return rim + rot[:, 2] * CUP_HEIGHT_M

    def max_tilt_deg(self) -> float:
        """The largest tilt of any cup from upright since reset [deg]."""
        return float(np.degrees(np.arccos(min(max(self._min_cos_tilt, -1.0), 1.0))))

    def _fingers_touch_cup(self, cups: set[int] | None = None) -> bool:
        """Whether a finger touches any of the cup bodies `cups` (default: all three)."""
        cups = set(self._cup_bodies.tolist()) if cups is None else cups
        for contact in self.data.contact[: self.data.ncon]:
            bodies = {int(self.model.geom_bodyid[contact.geom1]), int(self.model.geom_bodyid[contact.geom2])}
            if bodies & self._finger_bodies and bodies & cups:
                return True
        return False

    # --- perturbations ------------------------------------------------------------

    def move_object(self, position: str | float = "A", to: str | float | None = None) -> None:
        """Move the cups still on the start spot to `position` (label A-E or y [m]), as paper 000 Fig. 3(D);
        `to` is the same argument under the name every scene's move_object takes.

        Cups already picked or placed stay. The new spot must be clear of them
        (centres at least one mouth width plus 1 cm apart along the table).
        """
        _, y = self.resolve_position(position if to is None else to)
        on_spot = []
        for k, body in enumerate(self._cup_bodies):
            rim = self.data.xpos[body]
            held = self._fingers_touch_cup({int(body)})
            if not held and np.hypot(*(rim[:2] - self.start_spot)) < 0.015:
                on_spot.append(k)
        if not on_spot:
            raise SceneError("stack: move_object found no cup left on the start spot")
        clearance = 2 * CUP_MOUTH_RADIUS_M + 0.01
        for k, body in enumerate(self._cup_bodies):
            rim = self.data.xpos[body]
            if k not in on_spot and np.hypot(rim[0] - self.start_spot[0], rim[1] - y) < clearance:
                raise SceneError(f"stack: move_object to y = {y:.3f} m would hit {self.cup_names[k]} "
                                 f"at y = {rim[1]:.3f} m; choose a spot at least {clearance:.3f} m away")
        shift = y - self.start_spot[1]
        for k in on_spot:
            self.data.qpos[self._cup_qpos[k] + 1] += shift
            self.data.qvel[self._cup_qvel[k]:self._cup_qvel[k] + 6] = 0.0
        self.start_spot = np.array([self.start_spot[0], y])
        mujoco.mj_forward(self.model, self.data)

    def add_obstacle(self, x: float = 0.1, y: float = 0.1,
                     size: tuple[float, float, float] = (0.02, 0.02, 0.05)) -> None:
        """Show a blue box obstacle standing on the table at (x, y) [m], half sizes `size` [m].

        The default stands behind the cups' line (x = 0.1), in view and clear of the hand.
        """
        half = np.asarray(size, dtype=np.float64)
        if half.shape != (3,) or not np.all(np.isfinite(half)) or np.any(half <= 0) or np.any(half > 0.2):
            raise SceneError(f"stack: obstacle size must be 3 half sizes in (0, 0.2] m, got {list(size)}")
        if not (np.isfinite(x) and np.isfinite(y) and abs(x) <= 0.3 and abs(y + 0.1) <= 0.6):
            raise SceneError(f"stack: obstacle must stand on the table (|x| <= 0.3, -0.7 <= y <= 0.5), "
                             f"got x = {x}, y = {y}")
        g = self._obstacle
        self._resize_box(g, half)
        self.data.mocap_pos[self.model.body_mocapid[self.model.geom_bodyid[g]]] = (x, y, half[2])
        self.model.geom_rgba[g] = (*self._obstacle_rgba[:3], 1.0)
        self._set_collisions(g, 1, 3)
        mujoco.mj_forward(self.model, self.data)

    def params(self) -> dict[str, Any]:
        """Base parameters plus the constructor's, so `make_scene("stack", ...)` rebuilds this scene."""
        params = super().params()
        params.update({"render_size": list(self._render_size), "store_size": list(self._store_size)})
        return params


def _check_size(label: str, size: tuple[int, int]) -> tuple[int, int]:
    values = tuple(size)
    if len(values) != 2 or not all(isinstance(v, (int, np.integer)) and 16 <= v <= 4096 for v in values):
        raise SceneError(f"stack: {label} must be (height, width) in whole pixels 16..4096, got {size}")
    return int(values[0]), int(values[1])
