"""One closed-loop trial: a controller drives a scene under a condition, commands and camera on their own clocks.

Paper 000's loop: commands go out at `command_hz`, a new camera frame arrives
only every 1 / `camera_fps` s (between frames the controller sees the last
frame again), and the controller decides what to do with them (a multi-step
policy infers every H commands). A controller trained on 10 Hz demonstrations
and commanded at 70 Hz plays the motion seven times faster: its `time_scale`
(command_hz / demonstration rate) shortens the trial and brings the
condition's events forward by the same factor.

Success is the scene's own criterion at the end of the trial. The task time
is the first check (one per camera frame) from which success held to the end.
`first_success_s` is the first check at which it held at all: a trial that
built the stack and then knocked it over has one, and fails.
Trials are independent: each one resets the scene with its own seed.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from teleop.scenes import Command, Scene
from train.eval.conditions import condition_for
from train.eval.errors import EvalError

TRIAL_SLACK = 1.15  # a trial lasts its demonstration (scaled) plus 15 %: a slow but right policy still finishes
HANDOVER_ARRIVED_M = 0.10  # the hand counts as arrived within this of the point where the palm stops (= success radius)


@dataclass(frozen=True)
class TrialSpec:
    """One trial: where, under what, with which seed and clocks.

    command_hz: commands per second. camera_fps: new frames per second (capped at command_hz).
    speed: the handover human's time scale (None: the scene's default).
    hold_after_demo: from the end of the demonstration's duration (scaled) to the end of the trial the
    controller is not asked and the robot holds its last command, as an operator stops a policy that has
    played out the length it was trained on (the trial's 15 % slack is then only a check that nothing falls).
    """

    task: str
    position: str
    condition: str = "neutral"
    seed: int = 0
    command_hz: float = 10.0
    camera_fps: float = 10.0
    speed: float | None = None
    hold_after_demo: bool = False

    def __post_init__(self) -> None:
        if not (np.isfinite(self.command_hz) and self.command_hz > 0):
            raise EvalError(f"--command-hz must be > 0, got {self.command_hz}")
        if not (np.isfinite(self.camera_fps) and self.camera_fps > 0):
            raise EvalError(f"--camera-fps must be > 0, got {self.camera_fps}")


@dataclass
class TrialResult:
    """What a trial measured. ee_path: (N, 3) [m], one row per command step (and the first obs).

    task_time_s: None when it failed. first_success_s: the first check at which the scene's criterion held,
    even if it was lost later (None if it never held). For the handover: hand-to-palm distance at the handover
    moment [m] and the arrival lead [s] (robot arrival minus palm stop; negative = early). failure: the
    scene's reason at the end, "" for a success.
    """

    spec: TrialSpec
    controller: str
    success: bool
    task_time_s: float | None
    duration_s: float
    ee_path: np.ndarray
    handover_distance_m: float | None = None
    arrival_lead_s: float | None = None
    hidden: np.ndarray | None = None  # (N, S) the controller's recurrent state per inference, if it has one
    wall_s: float = 0.0
    policy_s: float = 0.0
    first_success_s: float | None = None
    failure: str = ""
    extras: dict = field(default_factory=dict)


class TrialController(Protocol):
    """What drives a trial: the references (baselines.py) and trained policies (policy_controller.py)."""

    name: str
    needs_images: bool

    def time_scale(self, scene: Scene, command_hz: float) -> float:
        """How many times faster than the demonstrations this controller plays at `command_hz`."""
        ...

    def start(self, scene: Scene, spec: TrialSpec) -> None:
        """Prepare for a trial of a scene just reset."""
        ...

    def act(self, obs: dict[str, np.ndarray], t: float, new_frame: bool) -> Command | None:
        """The command to send at command time `t` [s]; obs holds the latest camera frame."""
        ...


def run_trial(scene: Scene, controller: TrialController, spec: TrialSpec) -> TrialResult:
    """Reset `scene` for `spec`, apply its condition, run `controller` to the end and judge it."""
    started = time.perf_counter()
    condition = condition_for(spec.task, spec.condition)
    position = condition.start or spec.position
    reset_params = {} if spec.speed is None else {"speed": spec.speed}
    obs = scene.reset(position, spec.seed, images=controller.needs_images, **reset_params)
    for event in condition.at_reset:
        scene.perturb(event.kind, **event.params)
    if condition.at_reset and controller.needs_images:
        obs = scene.observe(images=True)  # the first frame already shows the changed scene
    demo_s = scene.expert().duration_s
    scale = controller.time_scale(scene, spec.command_hz)
    steps = int(round(demo_s / scale * TRIAL_SLACK * spec.command_hz))
    acting_s = demo_s / scale if spec.hold_after_demo else np.inf
    events = sorted(condition.events_for(position), key=lambda e: e.at_s)
    controller.start(scene, spec)
    period, frame_period = 1.0 / spec.command_hz, 1.0 / min(spec.camera_fps, spec.command_hz)
    next_frame, checks, ee = frame_period, [], [obs["obs/ee_pos"].copy()]
    policy_s, state = 0.0, obs
    for k in range(steps):
        t = k * period
        while events and events[0].at_s / scale <= t + 1e-9:
            event = events.pop(0)
            scene.perturb(event.kind, **event.params)
        new_frame = k == 0
        if k > 0:
            new_frame = t + 1e-9 >= next_frame
            if new_frame:
                next_frame += frame_period
            obs = {**obs, **state}  # between frames the images stay the last frame's
            if new_frame and controller.needs_images:
                for camera in scene.cameras:
                    obs[f"obs/images/{camera}"] = scene.render(camera)
        tick = time.perf_counter()
        command = controller.act(obs, t, new_frame) if t < acting_s else None
        policy_s += time.perf_counter() - tick
        if command is not None:
            scene.command(command)
        scene.advance(period)
        state = scene.observe(images=False)
        ee.append(state["obs/ee_pos"].copy())
        if new_frame:
            checks.append((t + period, scene.success()))
    failure = scene.failure()
    success = not failure
    result = TrialResult(spec, controller.name, success, _task_time(checks, success), steps * period,
                         np.asarray(ee, dtype=np.float32), policy_s=policy_s,
                         first_success_s=next((t for t, held in checks if held), None), failure=failure)
    if spec.task == "handover":
        result.handover_distance_m = scene.handover_distance()
        result.arrival_lead_s = _arrival_lead(np.asarray(ee[1:]), scene, period)
        result.extras["palm_end"] = np.asarray(scene.reach.end, dtype=float).tolist()
    hidden = getattr(controller, "hidden_states", None)
    if hidden:
        result.hidden = np.asarray(hidden, dtype=np.float32)
    snapshots = getattr(controller, "snapshots", None)
    if snapshots:
        result.extras["snapshots"] = list(snapshots)
    result.wall_s = time.perf_counter() - started
    return result


def _task_time(checks: list[tuple[float, bool]], success: bool) -> float | None:
    """The first check time [s] from which every check to the end was a success."""
    if not success:
        return None
    time_s = checks[-1][0] if checks else None
    for t, ok in reversed(checks):
        if not ok:
            break
        time_s = t
    return time_s


def _arrival_lead(ee: np.ndarray, scene: Scene, period: float) -> float | None:
    """When the hand first came within HANDOVER_ARRIVED_M of the palm's stop point, minus the palm's stop [s]."""
    reach = getattr(scene, "reach", None)
    if reach is None or len(ee) == 0:
        return None
    near = np.flatnonzero(np.linalg.norm(ee - np.asarray(reach.end, dtype=np.float32), axis=1) <= HANDOVER_ARRIVED_M)
    if near.size == 0:
        return None
    return float((near[0] + 1) * period - scene.handover_time())
