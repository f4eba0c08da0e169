"""The evaluation conditions: one vocabulary for every scene, one table per scene.

A condition is what the papers vary between trials: the background (paper 000's
black background), the lighting, visual noise, an obstacle, a person moving the
object during the motion (paper 000, Fig. 3D: "perturb"), and paper 001's
dynamic towel moved from A to E or E to A while the robot reaches.

Each scene's table maps a condition name onto that scene's perturbations
(`Scene.perturb(kind, **params)`), applied at reset or at a time in the
demonstration's clock. A trial played faster than its demonstrations (paper
000's 70 Hz) meets the same event at the same point of the motion: the runner
divides the event time by its time scale. "move-A-E" / "move-E-A" also fix the
start position (A / E; the handover's tasks 1 / 3, whose regions lie left and
right), so their table rows are the direction, not a position.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from train.eval.errors import EvalError

CONDITIONS = ("neutral", "black-bg", "lighting", "perturb", "noise", "obstacle", "move-A-E", "move-E-A")

BLACK_RGB = (0.0, 0.0, 0.0)  # paper 000, Table I: "Black BG"
DIM_LIGHT_SCALE = 0.5  # every light at half its diffuse and ambient colour
NOISE_STD = 10.0  # grey levels of Gaussian pixel noise (paper 000, Fig. 3E shows visible speckle)


@dataclass(frozen=True)
class Event:
    """A perturbation `kind` with `params`, applied at `at_s` [s of the demonstration's clock]."""

    at_s: float
    kind: str
    params: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Condition:
    """What one condition does in one scene.

    at_reset: perturbations applied right after reset. events: mid-trial perturbations.
    start: the start position the condition fixes (None: the trial's own).
    neighbour: for "perturb", where the object goes from each start position.
    """

    name: str
    at_reset: tuple[Event, ...] = ()
    events: tuple[Event, ...] = ()
    start: str | None = None
    neighbour: dict[str, str] | None = None

    def events_for(self, position: str) -> tuple[Event, ...]:
        """The mid-trial events of a trial that starts at `position` (perturb's target depends on it)."""
        if self.neighbour is None:
            return self.events
        target = self.neighbour.get(position)
        if target is None:
            return ()
        return tuple(Event(e.at_s, e.kind, {**e.params, "to": target}) for e in self.events)


def _visual(kind: str, **params: Any) -> tuple[Event, ...]:
    return (Event(0.0, kind, params),)


_COMMON = {
    "neutral": Condition("neutral"),
    "black-bg": Condition("black-bg", at_reset=_visual("background", rgb=BLACK_RGB)),
    "lighting": Condition("lighting", at_reset=_visual("lighting", scale=DIM_LIGHT_SCALE)),
    "noise": Condition("noise", at_reset=_visual("visual_noise", std=NOISE_STD)),
    "obstacle": Condition("obstacle", at_reset=_visual("obstacle")),
}

# Towel (paper 001, Fig. 3b): the hanger is pushed during the reach, 6 s to 9 s of the 20 s
# demonstration, so the fingers (closing near 11 s) meet a towel that has just arrived and
# still swings; "perturb" pushes it to the next position.
TOWEL_MOVE_START_S = 6.0
TOWEL_MOVE_DURATION_S = 3.0
_TOWEL_MOVE = {"start_s": TOWEL_MOVE_START_S, "duration_s": TOWEL_MOVE_DURATION_S}
TOWEL = {
    **_COMMON,
    "perturb": Condition("perturb", events=(Event(TOWEL_MOVE_START_S, "move_object", dict(_TOWEL_MOVE)),),
                         neighbour={"A": "B", "B": "C", "C": "D", "D": "E", "E": "D"}),
    "move-A-E": Condition("move-A-E", start="A",
                          events=(Event(TOWEL_MOVE_START_S, "move_object", {"to": "E", **_TOWEL_MOVE}),)),
    "move-E-A": Condition("move-E-A", start="E",
                          events=(Event(TOWEL_MOVE_START_S, "move_object", {"to": "A", **_TOWEL_MOVE}),)),
}

# Stack (paper 000, Fig. 3D): the experimenter shifts the cups before the first pick; the
# expert's first grasp closes near 3 s of the 45 s demonstration, so 1.5 s is mid-reach.
STACK_MOVE_AT_S = 1.5
STACK = {
    **_COMMON,
    "perturb": Condition("perturb", events=(Event(STACK_MOVE_AT_S, "move_object"),),
                         neighbour={"A": "B", "B": "C", "C": "B", "D": "C", "E": "D"}),
    "move-A-E": Condition("move-A-E", start="A", events=(Event(STACK_MOVE_AT_S, "move_object", {"to": "E"}),)),
    "move-E-A": Condition("move-E-A", start="E", events=(Event(STACK_MOVE_AT_S, "move_object", {"to": "A"}),)),
}

# Handover (paper 002): the human changes their mind mid-reach (1.0 s of a ~2.5 s reach at 1x).
HANDOVER_RETARGET_AT_S = 1.0
HANDOVER = {
    **_COMMON,
    "perturb": Condition("perturb", events=(Event(HANDOVER_RETARGET_AT_S, "move_object"),),
                         neighbour={"1": "2", "2": "3", "3": "2"}),
    "move-A-E": Condition("move-A-E", start="1",
                          events=(Event(HANDOVER_RETARGET_AT_S, "move_object", {"to": "3"}),)),
    "move-E-A": Condition("move-E-A", start="3",
                          events=(Event(HANDOVER_RETARGET_AT_S, "move_object", {"to": "1"}),)),
}

TABLES: dict[str, dict[str, Condition]] = {"towel": TOWEL, "stack": STACK, "handover": HANDOVER}


def condition_for(task: str, name: str) -> Condition:
    """The condition `name` as scene `task` plays it; a EvalError lists the valid names."""
    table = TABLES.get(task)
    if table is None:
        raise EvalError(f"no conditions for task {task!r}; tasks: {', '.join(TABLES)}")
    condition = table.get(name)
    if condition is None:
        raise EvalError(f"unknown condition {name!r}; conditions: {', '.join(CONDITIONS)}")
    return condition


def parse_conditions(text: str) -> tuple[str, ...]:
    """'neutral,black-bg' -> ('neutral', 'black-bg'), each checked against CONDITIONS."""
    names = tuple(part.strip() for part in text.split(",") if part.strip())
    if not names:
        raise EvalError(f"--condition needs at least one of {', '.join(CONDITIONS)}")
    for name in names:
        if name not in CONDITIONS:
            raise EvalError(f"unknown condition {name!r}; conditions: {', '.join(CONDITIONS)}")
    return names
