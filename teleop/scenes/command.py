"""What a scene takes and who produces it: `Command` (one command for the robot), `CameraSpec`, `Expert`.

Kept apart from the scene base so that devices and policies can build
commands without importing MuJoCo.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from dpl_data.errors import SceneError


@dataclass(frozen=True)
class Command:
    """One command for the robot; a device fills whichever parts it produces.

    joints: (J,) target joint positions [rad], gripper excluded.
    ee_pos: (3,) target end-effector position [m], world frame.
    gripper: 0 = open, 1 = closed.
    """

    joints: np.ndarray | None = None
    ee_pos: np.ndarray | None = None
    gripper: float | None = None

    def __post_init__(self) -> None:
        for name in ("joints", "ee_pos"):
            value = getattr(self, name)
            if value is not None:
                try:
                    array = np.asarray(value, dtype=np.float64).reshape(-1)
                except (TypeError, ValueError) as exc:
                    raise SceneError(f"command {name} must be numbers [rad or m], got {value!r}") from exc
                if not np.all(np.isfinite(array)):
                    raise SceneError(f"command {name} holds NaN or Inf: {array}")
                object.__setattr__(self, name, array)
        if self.gripper is not None:
            try:
                gripper = float(self.gripper)
            except (TypeError, ValueError) as exc:
                raise SceneError(f"command gripper must be a number in [0, 1], got {self.gripper!r}") from exc
            if not np.isfinite(gripper) or not 0.0 <= gripper <= 1.0:
                raise SceneError(f"command gripper must lie in [0, 1], got {self.gripper}")
            object.__setattr__(self, "gripper", gripper)


@dataclass(frozen=True)
class CameraSpec:
    """A named MJCF camera: rendered at `render` (H, W), stored at `store` (H, W)."""

    name: str
    render: tuple[int, int]
    store: tuple[int, int]


class Expert(ABC):
    """A scripted demonstrator: slow, careful, with small seeded variation between trials.

    Time-based: `act(obs, t)` gives the command to send at command time `t` [s]
    since `Scene.reset`, so the same motion comes out at any command rate
    (10 Hz demonstrations, a 70 Hz oracle). Calls come in increasing `t`,
    starting at 0 right after the reset; the expert may read the scene's true
    state (it is a script).

    rate_hz: the paper's demonstration rate [Hz]; duration_s: the demonstration's length [s].
    """

    rate_hz: float
    duration_s: float

    @property
    def steps(self) -> int:
        """Command steps of the demonstration at its own rate."""
        return int(round(self.duration_s * self.rate_hz))

    def frames(self, rate_hz: float) -> int:
        """Command steps of the demonstration at `rate_hz` [Hz]."""
        return int(round(self.duration_s * rate_hz))

    @abstractmethod
    def act(self, obs: Mapping[str, np.ndarray], t: float) -> Command:
        """The command to send at time `t` [s] after reset, given the observation `obs` taken then."""
