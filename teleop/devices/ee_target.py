"""From "right, forward, up" on the screen to an end-effector target in the world.

A person pushing a key or a stick means a direction in the picture they look
at, not a world axis: the stack's head camera looks along -X, so "right" is +Y;
the towel's head looks along +X, so "right" is -Y. `ViewFrame` takes those
directions from the scene's recorded cameras (their mean image x axis made
level, their mean viewing direction made level, and world up: a stereo head's
toed-out pair averages to the head's own view), and `EeTarget` integrates a
velocity given in them into a target position that starts where the hand is.

The stack's hand lives in the Y-Z plane (x is ignored by its IK), so its frame
locks world x: forward and back do nothing there, right and up stay exact.
"""

from __future__ import annotations

from abc import abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np

from teleop.devices.device import Device, DeviceError, Event
from teleop.devices.pygame_events import shared_pump

if TYPE_CHECKING:
    from teleop.scenes.scene import Command, Scene

LOCKED_WORLD_AXES: dict[str, tuple[int, ...]] = {"stack": (0,)}  # scene -> world axes its ee command ignores
_UP = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class ViewFrame:
    """World unit vectors (3,) of the screen's right, forward (into the picture) and up."""

    right: np.ndarray
    forward: np.ndarray
    up: np.ndarray
    locked: tuple[int, ...] = ()

    def to_world(self, velocity: np.ndarray) -> np.ndarray:
        """(right, forward, up) components (3,) -> a world vector (3,) with the locked axes zeroed."""
        world = velocity[0] * self.right + velocity[1] * self.forward + velocity[2] * self.up
        world[list(self.locked)] = 0.0
        return world


def _level(vector: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    flat = np.array([vector[0], vector[1], 0.0])
    norm = np.linalg.norm(flat)
    return flat / norm if norm > 1e-6 else fallback


def view_frame(scene: Scene) -> ViewFrame:
    """The frame of the scene's recorded cameras (call after `reset`: it reads their poses)."""
    if not scene.cameras:
        raise DeviceError(f"{scene.name}: has no camera to steer by")
    model, data = scene.model, scene.data
    cameras = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, name) for name in scene.cameras]
    mujoco.mj_kinematics(model, data)  # cam_xmat is only filled by a forward pass
    # A stereo head's cameras are toed out symmetrically: their mean axes are the head's own view.
    axes = np.mean([data.cam_xmat[camera].reshape(3, 3) for camera in cameras], axis=0)  # right, up, backwards
    forward = _level(-axes[:, 2], np.array([1.0, 0.0, 0.0]))
    right = _level(axes[:, 0], np.cross(forward, _UP))
    locked = LOCKED_WORLD_AXES.get(scene.name, ())
    if locked:  # keep in-plane motion exact: drop the locked components and renormalise
        right = right.copy()
        right[list(locked)] = 0.0
        right = right / np.linalg.norm(right) if np.linalg.norm(right) > 1e-6 else right
    return ViewFrame(right, forward, _UP.copy(), locked)


class EeTarget:
    """An end-effector target [m] moved by velocities; it stays within `max_lead_m` of the hand.

    The leash keeps a target pushed past the arm's reach (or into the table) from
    running away, so letting go stops the hand where it is.
    """

    def __init__(self, frame: ViewFrame, max_lead_m: float) -> None:
        self.frame = frame
        self.max_lead_m = float(max_lead_m)
        self.position = np.zeros(3)

    def start(self, obs: Mapping[str, np.ndarray]) -> None:
        """Begin at the measured hand position `obs/ee_pos` (3,) [m]."""
        self.position = np.asarray(obs["obs/ee_pos"], dtype=np.float64).reshape(3).copy()

    def step(self, velocity: np.ndarray, dt: float, hand: np.ndarray | None = None) -> np.ndarray:
        """Move by `velocity` (right, forward, up) [m/s] for `dt` [s]; returns the new target (3,) [m]."""
        self.position = self.position + self.frame.to_world(np.asarray(velocity, dtype=np.float64)) * dt
        if hand is not None:
            hand = np.asarray(hand, dtype=np.float64).reshape(3)
            lead = self.position - hand
            for axis in self.frame.locked:
                lead[axis] = 0.0
            distance = float(np.linalg.norm(lead))
            if distance > self.max_lead_m:
                self.position = self.position - lead * (1.0 - self.max_lead_m / distance)
        return self.position.copy()


class HandSteeringDevice(Device):
    """What the keyboard and the joystick share: a velocity in the view frame drives an `EeTarget`.

    Subclasses set `max_lead_m` and implement `velocity()` [m/s] (right, forward,
    up); `_gripper` holds the current gripper command (0 open, 1 closed), and
    `_subscription` their handle on the shared pygame event pump.
    """

    max_lead_m: float

    def __init__(self) -> None:
        self._subscription: Any = None
        self._target: EeTarget | None = None
        self._gripper = 0.0
        self._dt = 0.1

    def _attach(self, scene: Scene, rate_hz: float, subscription: Any) -> None:
        self._scene = scene
        self._dt = 1.0 / float(rate_hz)
        self._subscription = subscription

    def begin_episode(self, obs: Mapping[str, np.ndarray]) -> None:
        self._target = EeTarget(view_frame(self._scene), self.max_lead_m)
        self._target.start(obs)
        # the gripper starts as observed, so a hand that holds something (the handover's baton) keeps holding it
        self._gripper = 1.0 if float(np.asarray(obs["obs/gripper"]).reshape(-1)[0]) > 0.5 else 0.0

    @abstractmethod
    def velocity(self) -> np.ndarray:
        """(right, forward, up) [m/s] the person asks for now."""

    def _command(self, obs: Mapping[str, np.ndarray]) -> Command:
        """The target moved by this tick's velocity (leashed to the measured hand), with the gripper."""
        from teleop.scenes.scene import Command

        target = self._target.step(self.velocity(), self._dt, obs.get("obs/ee_pos"))
        return Command(ee_pos=target, gripper=self._gripper)

    def events(self) -> list[Event]:
        return shared_pump().take_session_events()

    def close(self) -> None:
        if self._subscription is not None:
            self._subscription.close()
            self._subscription = None
