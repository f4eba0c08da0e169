"""The simulated human of the handover scene: a right arm that reaches along minimum-jerk paths.

Paper 002 tracks a person's palm and elbow with an RGB-D skeleton tracker; here the person
is kinematic: the palm reaches from rest at the hip to a handover point along minimum-jerk
submovements (Flash & Hogan 1985, the standard model of human point-to-point reaching), and
the elbow follows from two-link inverse kinematics of the person's arm. People differ in arm
lengths and shoulder position, trials in end point and timing; every draw comes from the
generator the caller passes in.

A real reach is not one symmetric min-jerk stroke (a `ReachStyle` per trial, `draw_style`):
its speed peaks before mid-reach, and a primary submovement that stops short is finished by
a smaller corrective one that overlaps it, so the speed profile has a shoulder or a second
peak and the timing along the path differs from trial to trial. `ReachStyle()` is the single
symmetric stroke.

World frame as in handover.xml: x from the robot towards the human, y to the robot's left
(the person's right), z up, metres.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from dpl_data.errors import SceneError
from teleop.scenes.min_jerk import QuinticSegment, SkewedMinJerk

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

# Within one person, per trial (uniform):
# the speed peaks at 37-50 % of each submovement (time-warp skew 0-0.4): aimed reaches spend 50-70 %
# of their time decelerating (MacKenzie et al. 1987; Nagasaki 1989, asymmetric velocity profiles).
SKEW = (0.0, 0.4)
# the primary submovement undershoots by 2-8 % of the distance (Elliott et al. 2001: primary
# movements fall short of the target, then are corrected) with an endpoint scatter of +-1 cm per axis
# (van Beers et al. 2004: endpoint SDs of about 1 cm for reaches of this length);
UNDERSHOOT = (0.02, 0.08)
PRIMARY_SCATTER_M = 0.01
# a corrective submovement takes the last 20-30 % of the reach (0.4-0.6 s at 1x) and starts while
# the primary is 80-100 % through its own duration (overlapping submovements: Flash & Henis 1991,
# Meyer et al. 1988, Novak et al. 2002): its speed peak is a shoulder or a second, smaller peak.
# With the same total duration as before, episodes keep paper 002's ~130 steps.
CORRECTION_SHARE = (0.2, 0.3)
OVERLAP = (0.8, 1.0)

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


@dataclass(frozen=True)
class ReachStyle:
    """How one reach unfolds; the default is a single symmetric minimum-jerk stroke.

    skew: time warp of each submovement (0: speed peak at mid-move); undershoot: share of the
    distance the primary submovement leaves for the correction; scatter_m (3,): the primary's
    endpoint error [m]; correction_share: the corrective submovement's share of the reach's
    duration (0: none); overlap: how far through its own duration the primary is when the
    correction starts.
    """

    skew: float = 0.0
    undershoot: float = 0.0
    scatter_m: tuple[float, float, float] = field(default=(0.0, 0.0, 0.0))
    correction_share: float = 0.0
    overlap: float = 1.0

    def __post_init__(self) -> None:
        if not 0.0 <= self.skew < 1.0 or not 0.0 <= self.undershoot < 1.0 or len(self.scatter_m) != 3:
            raise SceneError(f"reach style: skew and undershoot must lie in [0, 1), scatter 3 values; got {self}")
        if not 0.0 <= self.correction_share < 1.0 or not 1.0 - self.correction_share <= self.overlap <= 1.0:
            raise SceneError(f"reach style: correction_share in [0, 1) and overlap in [1 - share, 1] "
                             f"(the primary ends before the reach does); got {self}")
        if self.correction_share == 0.0 and (self.undershoot or any(self.scatter_m)):
            raise SceneError(f"reach style: a primary that misses needs a correction (correction_share > 0); "
                             f"got {self}")

    def to_json(self) -> dict[str, float | list[float]]:
        values = asdict(self)
        values["scatter_m"] = list(self.scatter_m)
        return values


def draw_style(rng: np.random.Generator) -> ReachStyle:
    """One trial's reach style, drawn from the ranges above (uniform)."""
    return ReachStyle(skew=float(rng.uniform(*SKEW)), undershoot=float(rng.uniform(*UNDERSHOOT)),
                      scatter_m=tuple(float(v) for v in rng.uniform(-PRIMARY_SCATTER_M, PRIMARY_SCATTER_M, 3)),
                      correction_share=float(rng.uniform(*CORRECTION_SHARE)), overlap=float(rng.uniform(*OVERLAP)))


class ReachTrajectory:
    """The palm's path in one trial: rest, a reach of one or two overlapping submovements, rest at
    the handover point.

    The palm is `start` plus the displacements of the submovements (superposition, Flash &
    Henis 1991). The handover moment is the end of the reach, when the palm stops (paper 002's
    "human preferred handover position"); `retarget` changes the end point mid-reach.
    """

    def __init__(self, body: HumanBody, start: np.ndarray, end: np.ndarray, onset_s: float,
                 duration_s: float, style: ReachStyle = ReachStyle()) -> None:
        self.body = body
        self.start = np.asarray(start, dtype=np.float64)
        self.onset_s = float(onset_s)
        self.style = style
        self._build(body.clamp_to_reach(end), float(duration_s))
        self.version = 0  # counts retargets, so that a follower can notice one

    def _build(self, end: np.ndarray, duration_s: float) -> None:
        """The submovements from `start` at onset to `end` (reached) duration_s later."""
        style, t0 = self.style, self.onset_s
        self._end, self._t1 = end, t0 + duration_s
        self._origin = self.start
        if style.correction_share == 0.0:
            self._parts = [SkewedMinJerk(t0, self._t1, end - self.start, style.skew)]
            return
        primary_end = self.body.clamp_to_reach(self.start + (1.0 - style.undershoot) * (end - self.start)
                                               + np.asarray(style.scatter_m))
        correction_s = style.correction_share * duration_s
        primary_s = (duration_s - correction_s) / style.overlap  # <= duration_s, since overlap >= 1 - share
        correction_t0 = t0 + style.overlap * primary_s
        self._parts = [SkewedMinJerk(t0, t0 + primary_s, primary_end - self.start, style.skew),
                       SkewedMinJerk(correction_t0, self._t1, end - primary_end, style.skew)]

    @property
    def end(self) -> np.ndarray:
        """Where the palm stops [m] (3,)."""
        return self._end.copy()

    @property
    def handover_s(self) -> float:
        """When the palm stops [s]."""
        return self._t1

    def state(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The palm's position [m], velocity [m/s] and acceleration [m/s^2] at time `t` (3,) each."""
        p, v, a = self._origin.copy(), np.zeros(3), np.zeros(3)
        for part in self._parts:
            dp, dv, da = part.state(t)
            p, v, a = p + dp, v + dv, a + da
        return p, v, a

    def palm(self, t: float) -> np.ndarray:
        """The palm at time `t` [m] (3,)."""
        return self.state(t)[0]

    def retarget(self, t: float, end: np.ndarray, min_remaining_s: float) -> None:
        """From time `t` on, reach for `end` instead; keep the handover time if at least
        `min_remaining_s` is left, else stop `min_remaining_s` after `t`."""
        end = self.body.clamp_to_reach(end)
        t1 = max(self._t1, t + min_remaining_s)
        if t < self.onset_s:
            self._build(end, t1 - self.onset_s)
        else:  # one smooth quintic from the palm's state now (continuous to the acceleration)
            p, v, a = self.state(t)
            self._origin, self._end, self._t1 = np.zeros(3), end, t1
            self._parts = [QuinticSegment(t, t1, p, end, v, a)]
        self.version += 1
