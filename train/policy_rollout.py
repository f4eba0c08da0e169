"""Run a policy in a scene: observe every H-th command step, then send the H commands it predicted.

This is the closed loop of paper 000 with multi-timestep prediction: at a
command rate `rate_hz` the policy is asked once per H commands (inference at
rate_hz / H), and each answer's rows are sent one per command period. Commands
are mapped from the policy's `names`: (y, z) to an end-effector target, joint
names to joint targets, `gripper` (the measured closure the model predicts) to
closed when above `gripper_closed_above`.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from teleop.scenes import Command, Scene
from train.models.spec import Policy

STACK_GRIP_CLOSED_ABOVE = 0.2  # measured closure while holding a cup is about 0.45 (teleop/scenes/stack.py)


def to_command(names: list[str], row: np.ndarray, gripper_closed_above: float) -> Command:
    """One row of a policy's (H, D) output as a scene Command."""
    values = dict(zip(names, row.tolist(), strict=True))
    gripper = None
    if "gripper" in values:
        gripper = 1.0 if values.pop("gripper") > gripper_closed_above else 0.0
    if set(values) == {"y", "z"}:
        return Command(ee_pos=np.array([0.0, values["y"], values["z"]]), gripper=gripper)
    return Command(joints=np.array(list(values.values())), gripper=gripper)


def policy_rollout(scene: Scene, policy: Policy, position: str | float, seed: int, steps: int,
                   rate_hz: float, gripper_closed_above: float = STACK_GRIP_CLOSED_ABOVE,
                   **reset_params) -> Iterator[dict[str, np.ndarray]]:
    """Yield the first observation, then one after each of `steps` command periods of 1 / rate_hz [s]."""
    obs = scene.reset(position, seed, **reset_params)
    policy.reset()
    yield obs
    plan: list[np.ndarray] = []
    for _ in range(steps):
        if not plan:
            plan = list(policy.step(obs))
        scene.command(to_command(policy.names, plan.pop(0), gripper_closed_above))
        scene.advance(1.0 / rate_hz)
        obs = scene.observe(images=not plan)  # render only when the policy looks next
        yield obs
