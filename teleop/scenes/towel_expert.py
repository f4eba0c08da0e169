"""The scripted towel demonstrator: a slow, careful reach under the towel, pinch, lift, hold.

Paper 001 records 200 steps at 10 Hz (20 s) per demonstration and reaches for the
towel around steps 60-110 (Sec. V, Fig. 5). The script follows that timeline:

    wait at home -> approach to a point below the towel's bottom edge -> rise until
    the edge lies between the open fingers -> close -> lift -> hold

It reads the towel's true bottom edge every step, so it follows a towel that the
hanger carries along the bar, and it freezes its target once the fingers close.
The timeline is kept in the paper's 10 Hz steps but read at any time `t`
(step = t x 10 Hz, fractional between steps), so a 70 Hz recorder gets the
same motion.
Trial-to-trial variation (timing, grasp offsets, lift height, a slight hand
wobble) comes from a generator derived from the reset seed, like a person who
never repeats a motion exactly.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING

import numpy as np

from teleop.scenes.min_jerk import min_jerk
from teleop.scenes.scene import Command, Expert

if TYPE_CHECKING:
    from teleop.scenes.towel import TowelScene

RATE_HZ = 10.0  # paper 001, Sec. IV
STEPS = 200  # paper 001, Sec. IV: 200 timesteps per trajectory
BELOW_EDGE_M = 0.07  # approach point: the grasp point this far below the bottom edge
INTO_EDGE_M = 0.022  # pinch point: this far above the bottom edge (the pads are 6 cm long)
GRIPPER_CLOSE_STEPS = 6  # the fingers close over 0.6 s


class TowelExpert(Expert):
    """Pinches the towel's bottom edge from below and lifts it; one instance per trial."""

    rate_hz = RATE_HZ
    duration_s = STEPS / RATE_HZ

    def __init__(self, scene: TowelScene) -> None:
        self.scene = scene
        rng = np.random.default_rng([scene.seed, 1])
        start = int(rng.integers(8, 16))
        self.t_approach = (start, start + int(rng.integers(42, 52)))
        self.t_rise = (self.t_approach[1], int(rng.integers(104, 112)))  # reach ends near step 110 (paper 001)
        close = self.t_rise[1] + int(rng.integers(3, 7))
        self.t_close = (close, close + GRIPPER_CLOSE_STEPS)
        lift = self.t_close[1] + int(rng.integers(3, 7))
        self.t_lift = (lift, lift + int(rng.integers(28, 38)))
        self.offset = np.array([rng.uniform(-0.002, 0.002), rng.uniform(-0.008, 0.008), rng.uniform(-0.004, 0.004)])
        self.lift_m = rng.uniform(0.11, 0.14)
        self.wobble = rng.uniform(0.0005, 0.0015, size=3), rng.uniform(0.3, 0.7, size=3), rng.uniform(0, 6.3, size=3)
        self.home = scene.grasp_point
        self._joints = scene.home_joints.copy()
        self._pinch: np.ndarray | None = None

    def _target(self, step: float) -> tuple[np.ndarray, float]:
        """Grasp-point target [m] and gripper command at `step` (in 10 Hz steps, fractional between them)."""
        edge = self.scene.towel_bottom_edge() + self.offset
        below = edge + [0.0, 0.0, -BELOW_EDGE_M]
        pinch = edge + [0.0, 0.0, INTO_EDGE_M]
        if step < self.t_rise[0]:
            s = min_jerk((step - self.t_approach[0]) / (self.t_approach[1] - self.t_approach[0]))
            return self.home + (below - self.home) * s, 0.0
        if step < self.t_close[0]:
            s = min_jerk((step - self.t_rise[0]) / (self.t_rise[1] - self.t_rise[0]))
            return below + (pinch - below) * s, 0.0
        if self._pinch is None:
            self._pinch = pinch  # from here on the hand holds the cloth: stop following it
        gripper = min(1.0, (step - self.t_close[0] + 1) / GRIPPER_CLOSE_STEPS)
        s = min_jerk((step - self.t_lift[0]) / (self.t_lift[1] - self.t_lift[0]))
        return self._pinch + np.array([0.0, 0.0, self.lift_m * s]), gripper

    def act(self, obs: Mapping[str, np.ndarray], t: float) -> Command:
        """Joint targets (by IK of the grasp-point path at `t` [s]) and the gripper."""
        step = float(t) * RATE_HZ
        if abs(step - round(step)) < 1e-6:  # k / 10 Hz * 10 Hz is k, not k - 1e-15, at phase boundaries
            step = float(round(step))
        target, gripper = self._target(step)
        amplitude, frequency, phase = self.wobble
        target = target + amplitude * np.sin(2 * np.pi * frequency * t + phase)
        self._joints = self.scene.solve_ik(target, seed=self._joints, iterations=15)
        return Command(joints=self._joints, gripper=gripper)
