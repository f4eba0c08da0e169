"""The scripted demonstrator of the stack scene: paper 000's slow, careful 45 s pyramid at 10 Hz.

Like the paper's teleoperated demonstrations, the hand passes through
checkpoints: up to a travel height, over the target, down to it; grasp or
release; up again. Each leg is a minimum-jerk move whose goal is read from the
cups' true poses at every step, so a stack moved mid-episode (paper 000,
Fig. 3(D)) is followed. Between trials the timing of every leg and the grasp and
placement offsets vary by a few percent and millimetres (seeded).

Time-based: `act(obs, t)` commands the plan LOOKAHEAD_S (one 10 Hz step)
ahead of `t`, so a 70 Hz caller gets the 10 Hz motion. A grasp does not end
on the clock alone: the lift waits until the measured finger closure
(`obs/gripper`) has stopped changing, so the hand never rises with the
fingers still closing, whatever the command rate or speed.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from teleop.scenes.cup import CUP_HEIGHT_M
from teleop.scenes.min_jerk import min_jerk
from teleop.scenes.scene import Command, Expert

if TYPE_CHECKING:
    from teleop.scenes.stack import StackScene

DEMO_RATE_HZ = 10.0  # paper 000: demonstrations sampled at 10 Hz
DEMO_STEPS = 450  # paper 000: 45 s, 450 time steps
TRAVEL_Z_M = 0.25  # grip height for moves along Y: a held cup's rim 16 cm up, the fingers over a 17 cm stack
GRIP_BELOW_TOP_M = 0.008  # pad centre below a cup's top: pads 4-12 mm below it, on the 14 mm upright band (cup.py)
LEFT_OF_STACK_M = 0.173  # first cup's centre left (-Y) of the start spot
BASE_SPACING_M = 0.078  # centre distance of the base cups: 8 mm between their mouths
PLACE_DROP_M = 0.003  # release a cup with its rim this high above its support
HORIZONTAL_SPEED_MPS = 0.12  # mean speed of a leg along Y
VERTICAL_SPEED_MPS = 0.08  # mean speed of a leg along Z
LEG_MIN_S = 0.6  # [s] even a short move takes this long (reaction and settling)
CLOSE_S = 1.0  # [s] the fingers close (about 0.12 s at 170 mm/s) and the grip settles
OPEN_S = 0.8  # [s]
END_HOLD_S = 1.2  # at least this long at rest at the end of the episode
TIMING_JITTER = 0.1  # each leg's duration times U(0.9, 1.1)
PICK_JITTER_M = 0.0015  # +- human aim at a cup along Y
PLACE_JITTER_M = 0.002  # +- human aim at a placement along Y
HEIGHT_JITTER_M = 0.005  # +- travel height
REPLAN_JUMP_M = 0.01  # a goal moving this much in one step: the cups were moved, start the leg afresh
REPLAN_MIN_S = 1.2  # a fresh leg takes at least this long
LOOKAHEAD_S = 1.0 / DEMO_RATE_HZ  # command where the grip should be one demonstration step from now
CLOSED_RATE_PER_S = 0.1  # closure changing slower than this (of full travel per s): the fingers are shut


@dataclass
class _Leg:
    """A min-jerk move of the grip to `goal()` (y, z) [m] in `duration` [s] with the gripper at `gripper`.

    `nominal` is where the leg ends if nothing moves; it sizes the duration.
    """

    goal: Callable[[], np.ndarray]
    nominal: np.ndarray
    gripper: float
    duration: float = 0.0
    on_end: Callable[[], None] | None = None
    grasp: bool = False  # ends only once the measured closure has settled


class StackExpert(Expert):
    """Pick the top cup, place left; pick, place right beside it; pick the last, place it on top."""

    rate_hz = DEMO_RATE_HZ
    duration_s = DEMO_STEPS / DEMO_RATE_HZ

    def __init__(self, scene: StackScene, rng: np.random.Generator) -> None:
        self.scene = scene
        self.rng = rng
        self._travel_z = TRAVEL_Z_M + rng.uniform(-HEIGHT_JITTER_M, HEIGHT_JITTER_M)
        self._pick_dy = rng.uniform(-PICK_JITTER_M, PICK_JITTER_M, 3)
        self._place_dy = rng.uniform(-PLACE_JITTER_M, PLACE_JITTER_M, 3)
        self._hold_offset = np.zeros(2)  # grip minus the held cup's rim centre (y, z) [m]
        self._home = scene.data.site_xpos[scene.model.site("grip").id][1:].astype(np.float64)
        self._legs = self._plan()
        self._ends = np.cumsum([leg.duration for leg in self._legs])
        self._leg = 0
        self._leg_from = self._home.copy()
        self._target = self._home.copy()
        self._target_t = 0.0  # the plan time of the last target
        self._last_goal: np.ndarray | None = None
        self._closure: tuple[float, float] | None = None  # (t [s], measured closure) at the last call

    def act(self, obs: Mapping[str, np.ndarray], t: float) -> Command:
        """The grip target (x, y, z) [m] and gripper at `t` [s], from the plan and the cups' true poses."""
        closure_rate = self._closure_rate(obs, float(t))
        t = float(t) + LOOKAHEAD_S  # where the grip should be one demonstration step from now
        while self._leg < len(self._legs) - 1 and t > self._ends[self._leg] + 1e-9:
            finished = self._legs[self._leg]
            if finished.grasp and (closure_rate is None or closure_rate > CLOSED_RATE_PER_S):
                self._ends[self._leg:] += t - self._ends[self._leg]  # hold the grasp, later legs later
                break
            if finished.on_end is not None:
                finished.on_end()
            self._leg += 1
            self._leg_from = self._target.copy()
            self._last_goal = None
        leg = self._legs[self._leg]
        goal = leg.goal()
        if self._last_goal is not None and np.linalg.norm(goal - self._last_goal) > REPLAN_JUMP_M:
            self._replan(t)
        self._last_goal = goal
        phase = (t - (self._ends[self._leg] - leg.duration)) / leg.duration
        self._target = self._leg_from + min_jerk(phase) * (goal - self._leg_from)
        self._target_t = t
        x = self.scene.start_spot[0]
        return Command(ee_pos=np.array([x, *self._target]), gripper=leg.gripper)

    def _closure_rate(self, obs: Mapping[str, np.ndarray], t: float) -> float | None:
        """How fast the measured finger closure changes [1/s] since the last call; None at the first."""
        closure = float(np.asarray(obs["obs/gripper"]).reshape(-1)[0])
        last, self._closure = self._closure, (t, closure)
        if last is None or t <= last[0]:
            return None
        return abs(closure - last[1]) / (t - last[0])

    def _replan(self, t: float) -> None:
        """The goal jumped (the cups were moved): start this leg afresh from here, later legs later."""
        leg = self._legs[self._leg]
        start = self._target_t  # where the last target was commanded
        leg.duration = max(self._ends[self._leg] - start, REPLAN_MIN_S)
        self._ends[self._leg:] += start + leg.duration - self._ends[self._leg]
        self._leg_from = self._target.copy()

    # --- the plan -----------------------------------------------------------------

    def _plan(self) -> list[_Leg]:
        bottom, middle, top = self.scene.cup_names  # nested order; picked from the top
        spot_y = self.scene.start_spot[1]
        tops = {name: self.scene.cup_top(name)[2] for name in self.scene.cup_names}
        left_y = spot_y - LEFT_OF_STACK_M
        places = ((top, self._left_spot, left_y, 0.0),
                  (middle, self._right_spot, left_y + BASE_SPACING_M, 0.0),
                  (bottom, self._top_spot, left_y + BASE_SPACING_M / 2, CUP_HEIGHT_M))
        legs: list[_Leg] = []
        for k, (cup, spot, nominal_y, nominal_support) in enumerate(places):
            legs += self._pick(cup, self._pick_dy[k], np.array([spot_y, tops[cup] - GRIP_BELOW_TOP_M]))
            nominal = np.array([nominal_y, nominal_support + PLACE_DROP_M + CUP_HEIGHT_M - GRIP_BELOW_TOP_M])
            legs += self._place(spot, self._place_dy[k], nominal)
        legs.append(_Leg(lambda: self._home.copy(), self._home.copy(), 0.0))
        return self._timed(legs)

    def _pick(self, cup: str, dy: float, nominal: np.ndarray) -> list[_Leg]:
        def over() -> np.ndarray:
            return np.array([self.scene.cup_top(cup)[1] + dy, self._travel_z])

        def down() -> np.ndarray:
            top = self.scene.cup_top(cup)
            return np.array([top[1] + dy, top[2] - GRIP_BELOW_TOP_M])

        def lifted() -> None:
            # Measured up here, where the cup has settled in the fingers (it slips a few mm on the way).
            rim, _ = self.scene.cup_pose(cup)
            self._hold_offset = self._target - rim[1:]

        up = np.array([nominal[0], TRAVEL_Z_M])
        return [_Leg(over, up, 0.0), _Leg(down, nominal, 0.0),
                _Leg(self._stay, nominal, 1.0, CLOSE_S, grasp=True), _Leg(self._up, up, 1.0, on_end=lifted)]

    def _place(self, spot: Callable[[], np.ndarray], dy: float, nominal: np.ndarray) -> list[_Leg]:
        def over() -> np.ndarray:
            return np.array([spot()[0] + dy + self._hold_offset[0], self._travel_z])

        def down() -> np.ndarray:
            y, support_z = spot()
            return np.array([y + dy + self._hold_offset[0], support_z + PLACE_DROP_M + self._hold_offset[1]])

        up = np.array([nominal[0], TRAVEL_Z_M])
        return [_Leg(over, up, 1.0), _Leg(down, nominal, 1.0),
                _Leg(self._stay, nominal, 0.0, OPEN_S), _Leg(self._up, up, 0.0)]

    def _stay(self) -> np.ndarray:
        return self._target.copy()

    def _up(self) -> np.ndarray:
        return np.array([self._target[0], self._travel_z])

    def _left_spot(self) -> np.ndarray:
        """(y of the centre, z of the support) [m] for the first cup: left of the start spot, on the table."""
        return np.array([self.scene.start_spot[1] - LEFT_OF_STACK_M, 0.0])

    def _right_spot(self) -> np.ndarray:
        left, _ = self.scene.cup_pose(self.scene.cup_names[2])
        return np.array([left[1] + BASE_SPACING_M, 0.0])

    def _top_spot(self) -> np.ndarray:
        left, right = (self.scene.cup_top(name) for name in self.scene.cup_names[2:0:-1])
        return np.array([(left[1] + right[1]) / 2, max(left[2], right[2])])

    def _timed(self, legs: list[_Leg]) -> list[_Leg]:
        """Size each move by its nominal path and speed, jitter every leg, and fit the 45 s episode."""
        position = self._home.copy()
        for leg in legs:
            if leg.duration == 0.0:
                dy, dz = np.abs(leg.nominal - position)
                leg.duration = LEG_MIN_S + max(dy / HORIZONTAL_SPEED_MPS, dz / VERTICAL_SPEED_MPS)
            position = leg.nominal
            leg.duration *= self.rng.uniform(1 - TIMING_JITTER, 1 + TIMING_JITTER)
        budget = self.steps / self.rate_hz - END_HOLD_S - self.rng.uniform(0.0, 0.5)
        scale = budget / sum(leg.duration for leg in legs)
        for leg in legs:
            leg.duration *= scale
        return legs
