"""The scene protocol every task shares: reset, command, advance, observe, success (and why not), expert.

Physics time belongs to the scene (its MJCF timestep); the command rate and the
camera frame rate belong to the run: a caller alternates `command()` and
`advance(1 / rate)` and calls `observe()` whenever its camera ticks.

Observations are dicts keyed by the episode stream names of DESIGN.md
(`obs/joints`, `obs/gripper`, `obs/ee_pos`, `obs/images/<camera>`, ...), so a
recorder can hand them to `EpisodeWriter` unchanged.
"""

from __future__ import annotations

import json
from abc import ABC, abstractmethod
from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

import cv2
import mujoco
import numpy as np

from dpl_data.errors import SceneError
from teleop.scenes.command import CameraSpec, Command, Expert
from teleop.scenes.perturbations import PERTURBATIONS, Perturbations

__all__ = ["PERTURBATIONS", "CameraSpec", "Command", "Expert", "Scene"]


class Scene(Perturbations, ABC):
    """Base of the task scenes: owns the MuJoCo model, data, renderers and perturbations.

    Subclasses build the model, set the class attributes below and implement
    `_reset_state`, `_apply_command`, `_servo_targets`, `_observe_state`,
    `failure` (success is its absence) and `expert`. Hook `_before_step(t)` drives kinematic objects (a
    moving hanger, a human arm) while `_step_hook_active()` says so; without
    it `advance` steps MuJoCo in one call. `_after_advance()` runs once per
    `advance` (checks that need no physics-step resolution).

    Time: `advance` keeps a cumulative target (the command time since reset)
    and steps to the whole physics step nearest it, so any command rate keeps
    time over an episode (70 x 1/70 s = 1 s within one physics step).

    Actions: after `command`, `action()` gives the three action streams of
    the episode contract, whichever part the command held: `action/joints`
    (the arm target, from IK for an ee command), `action/ee_pos` (the
    commanded point, or forward kinematics of a joint command) and
    `action/gripper` (the last gripper command).
    """

    name: str = ""
    joint_names: tuple[str, ...] = ()
    positions: Mapping[str, float] = MappingProxyType({})  # label -> value [m]; read-only, one per class
    training_positions: tuple[str, ...] = ()  # the paper's demonstration positions
    default_rate_hz: float = 10.0
    backdrop_geoms: tuple[str, ...] = ("backdrop",)
    ee_site: str = ""  # the MJCF site that obs/ee_pos and action/ee_pos give
    initial_gripper: float = 0.0  # the gripper command a reset leaves (0 open, 1 closed)

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        # A plain dict on the class would be shared and changeable by every instance.
        if not isinstance(cls.positions, MappingProxyType):
            cls.positions = MappingProxyType(dict(cls.positions))

    def __init__(self, model: mujoco.MjModel, cameras: tuple[CameraSpec, ...]) -> None:
        self.model = model
        self.data = mujoco.MjData(model)
        self.cameras = {spec.name: spec for spec in cameras}
        for spec in cameras:
            if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, spec.name) < 0:
                raise SceneError(f"{self.name}: camera {spec.name!r} is not in the model")
        model.light_castshadow[:] = 0  # shadows off: cheaper, and what DESIGN.md fixes
        height = max(spec.render[0] for spec in cameras) if cameras else 1
        width = max(spec.render[1] for spec in cameras) if cameras else 1
        model.vis.global_.offheight = max(model.vis.global_.offheight, height)
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
        self._renderers: dict[tuple[int, int], mujoco.Renderer] = {}
        self._keep_compiled()
        self._fk_data = mujoco.MjData(model)
        self._fk_qpos = np.array([model.jnt_qposadr[model.joint(n).id] for n in self.joint_names], dtype=int)
        self._fk_site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, self.ee_site) if self.ee_site else -1
        self._target_time = 0.0  # command time since reset [s]
        self._steps_done = 0  # physics steps since reset
        self._gripper = self.initial_gripper
        self._action: dict[str, np.ndarray] = {}
        self.position_label = ""
        self.position_value = 0.0
        self.seed = 0
        self.rng = np.random.default_rng(0)

    # --- the protocol -------------------------------------------------------------

    def reset(self, position: str | float = "C", seed: int = 0, images: bool = True) -> dict[str, np.ndarray]:
        """Start a trial at a labelled position (A–E) or a free value [m]; returns the first obs
        (with images only if `images`, so that it has the streams of every later frame)."""
        self.position_label, self.position_value = self.resolve_position(position)
        self.seed = int(seed)
        self.rng = np.random.default_rng(self.seed)
        mujoco.mj_resetData(self.model, self.data)
        self._restore_compiled()
        self._reset_state(self.position_value, self.rng)
        mujoco.mj_forward(self.model, self.data)
        self._target_time, self._steps_done = 0.0, 0
        self._gripper = self.initial_gripper
        self._action = self._action_streams(self._servo_targets(), None)
        return self.observe(images=images)

    def command(self, action: Command) -> None:
        """Set the command the robot follows until the next one."""
        if not isinstance(action, Command):
            raise SceneError(f"{self.name}: command() takes a Command, got {type(action).__name__}")
        self._apply_command(action)
        if action.gripper is not None:
            self._gripper = action.gripper
        ee = None if action.joints is not None or action.ee_pos is None else self._ee_target(action.ee_pos)
        self._action = self._action_streams(self._servo_targets(), ee)

    def action(self) -> dict[str, np.ndarray]:
        """The action streams of the last command (float32): action/joints, action/ee_pos, action/gripper."""
        return {key: value.copy() for key, value in self._action.items()}

    def advance(self, seconds: float) -> None:
        """Simulate `seconds` of physics: up to the whole physics step nearest the cumulative target time."""
        try:
            seconds = float(seconds)
        except (TypeError, ValueError) as exc:
            raise SceneError(f"{self.name}: advance() needs seconds as a number, got {seconds!r}") from exc
        if not np.isfinite(seconds) or seconds < 0:
            raise SceneError(f"{self.name}: advance() needs finite seconds >= 0, got {seconds}")
        self._target_time += seconds
        target_steps = int(round(self._target_time / self.model.opt.timestep))
        steps = target_steps - self._steps_done
        if steps <= 0:
            return
        if self._step_hook_active():
            for _ in range(steps):
                self._before_step(self.data.time)
                mujoco.mj_step(self.model, self.data)
        else:
            mujoco.mj_step(self.model, self.data, nstep=steps)
        self._steps_done = target_steps
        self._after_advance()

    @property
    def time(self) -> float:
        """Physics time since reset [s]."""
        return float(self.data.time)

    def observe(self, images: bool = True) -> dict[str, np.ndarray]:
        """Streams keyed by episode names; images only when asked (rendering costs)."""
        # mj_step leaves positions from before its integration; bring kinematics,
        # cameras and flex vertices up to the current state so obs and images agree.
        mujoco.mj_fwdKinematics(self.model, self.data)
        obs = {key: np.asarray(value, dtype=np.float32) for key, value in self._observe_state().items()}
        if images:
            for camera in self.cameras:
                obs[f"obs/images/{camera}"] = self.render(camera)
        return obs

    def success(self) -> bool:
        """Whether the task is done by the paper's criterion."""
        return not self.failure()

    @abstractmethod
    def failure(self) -> str:
        """Why the task is not done, as "what: figures (limit)" (the part before ":" names the kind); "" when done.

        One method for both answers, so that the verdict and its reason cannot disagree.
        """

    @abstractmethod
    def expert(self) -> Expert:
        """A scripted demonstrator for the trial set up by the last `reset`."""

    # --- kinematics and stream labels -------------------------------------------

    def forward_kinematics(self, joints: np.ndarray) -> np.ndarray:
        """Where the ee site is (3,) [m] with the arm at `joints` (J,) [rad]; the simulation is untouched."""
        joints = np.asarray(joints, dtype=np.float64).reshape(-1)
        if joints.shape != (len(self.joint_names),):
            raise SceneError(f"{self.name}: forward kinematics needs {len(self.joint_names)} joint values "
                             f"({', '.join(self.joint_names)}), got {joints.shape[0]}")
        if self._fk_site < 0:
            raise SceneError(f"{self.name}: no ee site to compute forward kinematics for")
        self._fk_data.qpos[self._fk_qpos] = joints
        mujoco.mj_kinematics(self.model, self._fk_data)
        return self._fk_data.site_xpos[self._fk_site].copy()

    def stream_names(self) -> dict[str, list[str]]:
        """Per-dimension labels of the joint streams (the writer's `names`): the scene's joint names."""
        return {"obs/joints": list(self.joint_names), "action/joints": list(self.joint_names)}

    def _action_streams(self, joints: np.ndarray, ee: np.ndarray | None) -> dict[str, np.ndarray]:
        joints = np.asarray(joints, dtype=np.float64)
        return {"action/joints": joints.astype(np.float32),
                "action/ee_pos": (self.forward_kinematics(joints) if ee is None else ee).astype(np.float32),
                "action/gripper": np.array([self._gripper], dtype=np.float32)}

    def _ee_target(self, ee_pos: np.ndarray) -> np.ndarray:
        """The ee point (3,) [m] an ee command asks for, as the scene reads it (a planar arm fills x)."""
        return np.asarray(ee_pos, dtype=np.float64)

    # --- rendering ----------------------------------------------------------------

    def render(self, camera: str) -> np.ndarray:
        """RGB uint8 (H, W, 3) at the camera's stored size, with visual noise if set."""
        spec = self.cameras.get(camera)
        if spec is None:
            raise SceneError(f"{self.name}: no camera {camera!r}; cameras: {', '.join(self.cameras)}")
        renderer = self._renderers.get(spec.render)
        if renderer is None:
            renderer = mujoco.Renderer(self.model, *spec.render)
            renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
            self._renderers[spec.render] = renderer
        renderer.update_scene(self.data, camera=camera)
        image = renderer.render()
        if spec.store != spec.render:
            image = cv2.resize(image, (spec.store[1], spec.store[0]), interpolation=cv2.INTER_AREA)
        return self._add_visual_noise(image)

    def camera_info(self, camera: str) -> dict[str, Any]:
        """Intrinsics and extrinsics to store as image attributes: fovy [deg], pos [m], quat (wxyz)."""
        cam_id = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
        if cam_id < 0:
            raise SceneError(f"{self.name}: no camera {camera!r}; cameras: {', '.join(self.cameras)}")
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, self.data.cam_xmat[cam_id])
        return {
            "fovy": float(self.model.cam_fovy[cam_id]),
            "pos": self.data.cam_xpos[cam_id].astype(float).tolist(),
            "quat": quat.tolist(),
        }

    def close(self) -> None:
        """Free the GL contexts."""
        for renderer in self._renderers.values():
            renderer.close()
        self._renderers.clear()

    def __enter__(self) -> Scene:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- positions and parameters -------------------------------------------------

    def resolve_position(self, position: str | float) -> tuple[str, float]:
        """('C', 0.0) from 'C'; ('', 0.03) from 0.03 [m]."""
        if isinstance(position, str):
            if position not in self.positions:
                raise SceneError(
                    f"{self.name}: unknown position {position!r}; positions: {', '.join(self.positions)}"
                )
            return position, float(self.positions[position])
        value = float(position)
        if not np.isfinite(value):
            raise SceneError(f"{self.name}: position must be finite, got {position}")
        return "", value

    def params(self) -> dict[str, Any]:
        """The scene parameters needed to replay a trial (stored as the episode's `scene` attribute)."""
        return {"name": self.name, "position": self.position_label, "position_value": self.position_value,
                "seed": self.seed, "timestep": float(self.model.opt.timestep),
                "cameras": {c: {"render": list(s.render), "store": list(s.store)} for c, s in self.cameras.items()}}

    def params_json(self) -> str:
        return json.dumps(self.params(), sort_keys=True)

    # --- what subclasses provide --------------------------------------------------

    @abstractmethod
    def _reset_state(self, position: float, rng: np.random.Generator) -> None:
        """Place robot and objects for a trial at `position` [m]; `rng` gives trial variation."""

    @abstractmethod
    def _apply_command(self, action: Command) -> None:
        """Turn a command into actuator targets (IK for ee_pos commands)."""

    @abstractmethod
    def _servo_targets(self) -> np.ndarray:
        """The joint targets (J,) [rad] the arm's servos hold now (after a command, its IK solution)."""

    @abstractmethod
    def _observe_state(self) -> dict[str, np.ndarray]:
        """Numeric streams: obs/joints, obs/gripper, obs/ee_pos (and obs/human/* for handover)."""

    def _step_hook_active(self) -> bool:
        """Whether `_before_step` must run at every physics step now (default: if a subclass defines it)."""
        return type(self)._before_step is not Scene._before_step

    def _before_step(self, t: float) -> None:
        """Called before each physics step with the physics time [s] while `_step_hook_active()`."""
        return None

    def _after_advance(self) -> None:
        """Called once at the end of each `advance` that stepped; default: nothing."""
        return None
