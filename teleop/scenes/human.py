"""The simulated human of the handover scene: a right arm that reaches along minimum-jerk paths.

Paper 002 tracks a person's palm and elbow with an RGB-D skeleton tracker; here the person
is kinematic: the palm follows a minimum-jerk reach (Flash & Hogan 1985, the standard
model of human point-to-point reaching) from rest at the hip to a handover point, and the
elbow follows from two-link inverse kinematics of the person's arm. People differ in arm
lengths and shoulder position, trials in end point and timing; every draw comes from the
generator the caller passes in.

World frame as in handover.xml: x from the robot towards the human, y to the robot's left
(the person's right), z up, metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from teleop.scenes.min_jerk import QuinticSegment

# Where the person stands: the right shoulder [m], world frame. The shoulder sits 1.40 m
# high (an adult of about 1.70 m, Winter 2009 anthropometry: 0.818 x stature) and 1.14 m
# in front of the robot's torso, 0.19 m to the robot's left of the person's midline.
SHOULDER_M = np.array([1.14, 0.19, 1.40])
SHOULDER_SPREAD_M = np.array([0.03, 0.03, 0.04])  # +- uniform, between people
UPPER_ARM_M = 0.30  # shoulder to elbow; Winter 2009: 0.186 x 1.70 m stature = 0.32
FOREARM_M = 0.33  # elbow to palm centre; Winter 2009: (0.146 + 0.108 / 2) x 1.70 m = 0.34
ARM_SPREAD_M = 0.02  # +- uniform on each segment, between people
TORSO_BELOW_SHOULDER_M = 0.22  # torso capsule centre below the shoulder (handover.xml)
TORSO_HALF_WIDTH_M = 0.19  # shoulder to the person's midline

# The palm at rest, relative to the shoulder: arm hanging, hand a little forward.
REST_PALM_FROM_SHOULDER_M = np.array([-0.12, 0.04, -0.52])
REST_SPREAD_M = 0.02  # +- uniform per axis, between trials

MAX_REACH_FRACTION = 0.95  # the palm stops short of a straight arm
ELBOW_HINT = np.array([0.4, 0.5, -0.77])  # the elbow points back, out (person's right), down


@dataclass(frozen=True)
class HumanBody:
    """One person's right arm: shoulder position [m] (3,) and segment lengths [m]."""

    shoulder: np.ndarray
    upper_arm_m: float
    forearm_m: float

    @property
    def reach_m(self) -> float:
        """The farthest the palm may get from the shoulder [m]."""
        return MAX_REACH_FRACTION * (self.upper_arm_m + self.forearm_m)

    @property
    def torso_centre(self) -> np.ndarray:
        """Where the torso capsule of handover.xml goes for this shoulder [m] (3,)."""
        return self.shoulder + np.array([0.0, -TORSO_HALF_WIDTH_M, -TORSO_BELOW_SHOULDER_M])

    def clamp_to_reach(self, point: np.ndarray) -> np.ndarray:
        """`point` pulled towards the shoulder until the palm can get there [m] (3,)."""
        offset = np.asarray(point, dtype=np.float64) - self.shoulder
        distance = float(np.linalg.norm(offset))
        if distance <= self.reach_m:
            return self.shoulder + offset
        return self.shoulder + offset * (self.reach_m / distance)

    def rest_palm(self, rng: np.random.Generator) -> np.ndarray:
        """The palm at rest before the reach, with a little between-trial spread [m] (3,)."""
        return self.shoulder + REST_PALM_FROM_SHOULDER_M + rng.uniform(-REST_SPREAD_M, REST_SPREAD_M, 3)

    def elbow(self, palm: np.ndarray) -> np.ndarray:
        """The elbow for a palm position, by two-link IK with the elbow swung towards ELBOW_HINT [m] (3,)."""
        offset = np.asarray(palm, dtype=np.float64) - self.shoulder
        distance = float(np.linalg.norm(offset))
        axis = offset / max(distance, 1e-9)
        a, b = self.upper_arm_m, self.forearm_m
        distance = float(np.clip(distance, abs(a - b) + 1e-6, a + b - 1e-6))
        along = (a * a - b * b + distance * distance) / (2.0 * distance)
        radius = float(np.sqrt(max(a * a - along * along, 0.0)))
        hint = ELBOW_HINT - axis * float(ELBOW_HINT @ axis)
        hint /= max(float(np.linalg.norm(hint)), 1e-9)
        return self.shoulder + axis * along + hint * radius


def draw_body(rng: np.random.Generator) -> HumanBody:
    """A person: shoulder position and arm lengths drawn around the adult means above."""
    shoulder = SHOULDER_M + rng.uniform(-SHOULDER_SPREAD_M, SHOULDER_SPREAD_M)
    upper = UPPER_ARM_M + rng.uniform(-ARM_SPREAD_M, ARM_SPREAD_M)
    fore = FOREARM_M + rng.uniform(-ARM_SPREAD_M, ARM_SPREAD_M)
    return HumanBody(shoulder=shoulder, upper_arm_m=float(upper), forearm_m=float(fore))


class ReachTrajectory:
    """The palm's path in one trial: rest, a minimum-jerk reach, rest at the handover point.

    The handover moment is the end of the reach, when the palm stops (paper 002's
    "human preferred handover position"); `retarget` changes the end point mid-reach.
    """

    def __init__(self, body: HumanBody, start: np.ndarray, end: np.ndarray, onset_s: float,
                 duration_s: float) -> None:
        self.body = body
        self.start = np.asarray(start, dtype=np.float64)
        self.onset_s = float(onset_s)
        self.segment = QuinticSegment(onset_s, onset_s + duration_s, self.start, body.clamp_to_reach(end))
        self.version = 0  # counts retargets, so that a follower can notice one

    @property
    def end(self) -> np.ndarray:
        """Where the palm stops [m] (3,)."""
        return self.segment.p1.copy()

    @property
    def handover_s(self) -> float:
        """When the palm stops [s]."""
        return self.segment.t1

    def palm(self, t: float) -> np.ndarray:
        """The palm at time `t` [m] (3,)."""
        return self.segment.state(t)[0]

    def retarget(self, t: float, end: np.ndarray, min_remaining_s: float) -> None:
        """From time `t` on, reach for `end` instead; keep the handover time if at least
        `min_remaining_s` is left, else stop `min_remaining_s` after `t`."""
        end = self.body.clamp_to_reach(end)
        t1 = max(self.segment.t1, t + min_remaining_s)
        if t < self.onset_s:
            self.segment = QuinticSegment(self.onset_s, t1, self.start, end)
        else:
            p, v, a = self.segment.state(t)
            self.segment = QuinticSegment(t, t1, p, end, v, a)
        self.version += 1
