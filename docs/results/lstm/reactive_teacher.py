"""Side check: does a teacher that reacts to the palm, as a person would, let the LSTM beat ProMP?

The scene's teacher (teleop/scenes/handover_expert.py) plans with the true end point and handover
time from the reach's onset on, which a causal learner can only guess until the palm stops; the
README took that foresight to be the likelier reason ProMP wins eq. (3). The teacher here does not
know either: it sees the palm PERCEPTION_DELAY_S late, fits one minimum-jerk stroke to what it has
seen (`predict_stop`), and steers a smooth joint path at that prediction, re-planning as it moves.
It replaces the scene's expert in this process only (recording and the closed-loop "expert" column),
and the whole `dpl reproduce lstm` pipeline runs on it. It is not a teacher of `dpl record`.

Usage:
    python docs/results/lstm/reactive_teacher.py OUT      # reproduce into OUT (resumes), then the phases
    python docs/results/lstm/reactive_teacher.py OUT --phases-only   # any reproduce OUT, e.g. the scene's
    ... [--picture PNG]    # also both teachers' hand and palm paths, tasks 1-3 (reactive_teacher.png)
Prints, for the test split at 1x, eq. (3)'s mean joint distance [rad] in ten phase bins of the reach
(100 resampled points, 10 per bin) for lstm-1speed, lstm-5speed and promp.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Mapping
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[3]))

from teleop.scenes.handover import HandoverScene  # noqa: E402
from teleop.scenes.handover_expert import (  # noqa: E402
    HAND_JITTER_M,
    HAND_OFFSET_M,
    HOLD_S,
    LEAD_S,
    LOOKAHEAD_S,
    MIN_REPLAN_S,
    REACTION_S,
)
from teleop.scenes.min_jerk import QuinticSegment, min_jerk  # noqa: E402
from teleop.scenes.scene import Command, Expert  # noqa: E402

PERCEPTION_DELAY_S = (0.08, 0.14)  # the teacher sees the palm this late (uniform) [s]: visuomotor delay
ONSET_M = 0.01  # the teacher notices the reach once the palm has moved this far from where it rested [m]
PRIOR_END_M = np.array([0.79, 0.12, 1.13])  # where handovers happen, the teacher's guess before it has seen
PRIOR_WEIGHT = 2.0  # of that guess, in units of sum(progress^2) of the seen samples (a few samples' worth)
FIT_DURATIONS_S = np.geomspace(0.8, 6.0, 48)  # minimum-jerk reach durations the fit tries (0.4x .. 1.6x)
FIT_ONSET_BACK_S = np.linspace(0.0, 0.9, 31)  # and onsets this long before the teacher noticed the reach
REPLAN_M, REPLAN_S = 0.003, 0.02  # re-plan when the predicted stop moves by this much or this late
WORKSPACE_M = (np.array([0.60, -0.30, 0.90]), np.array([0.95, 0.50, 1.35]))  # predictions clipped to this box


def predict_stop(times: np.ndarray, palms: np.ndarray, noticed_s: float) -> tuple[np.ndarray, float]:
    """Where and when a reach seen so far will stop: the best single minimum-jerk stroke.

    `palms` (K, 3) at `times` (K,) [s], the first one the palm at rest; `noticed_s` when it had
    moved ONSET_M. Each (onset, duration) of the grid gets the end point of least squares
    (pulled towards PRIOR_END_M by PRIOR_WEIGHT); the pair with the least residual wins.
    Returns the end point [m] (3,) and the stop time [s].
    """
    rest = palms[0]
    moved = palms - rest  # (K, 3)
    onsets = noticed_s - FIT_ONSET_BACK_S  # (O,)
    phase = (times[None, None, :] - onsets[:, None, None]) / FIT_DURATIONS_S[None, :, None]  # (O, D, K)
    progress = min_jerk(phase)
    prior = PRIOR_END_M - rest
    numerator = progress @ moved + PRIOR_WEIGHT * prior  # (O, D, 3)
    denominator = (progress * progress).sum(-1, keepdims=True) + PRIOR_WEIGHT
    delta = numerator / denominator
    residual = (((moved[None, None] - progress[..., None] * delta[:, :, None]) ** 2).sum((-1, -2))
                + PRIOR_WEIGHT * ((delta - prior) ** 2).sum(-1))
    o, d = np.unravel_index(int(np.argmin(residual)), residual.shape)
    end = np.clip(rest + delta[o, d], *WORKSPACE_M)
    return end, float(onsets[o] + FIT_DURATIONS_S[d])


class ReactiveHandoverExpert(Expert):
    """A teacher who, like a person, does not know where the palm will stop: it sees the palm
    PERCEPTION_DELAY_S late, fits a minimum-jerk reach to what it has seen (predict_stop), and
    steers its joint path towards that prediction, re-planning smoothly as the prediction moves.

    Its path depends on the human's motion so far and on nothing else, so a causal learner can
    in principle match it; the foresighted HandoverExpert plans with the true end point and
    handover time from the onset on.
    """

    def __init__(self, scene: HandoverScene, rng: np.random.Generator) -> None:
        self.scene = scene
        self.rate_hz = float(scene.default_rate_hz)
        rng.uniform(*REACTION_S)  # drawn as HandoverExpert does, so lead and jitter are the same draws
        self.lead_s = float(rng.uniform(*LEAD_S))
        self.jitter_m = rng.uniform(-HAND_JITTER_M, HAND_JITTER_M, 3)
        self.delay_s = float(rng.uniform(*PERCEPTION_DELAY_S))
        reach = scene.reach
        self.duration_s = math.ceil((reach.handover_s + HOLD_S) * self.rate_hz) / self.rate_hz
        self._q_goal = scene.joint_positions()
        self._segment = QuinticSegment(0.0, 1e-6, self._q_goal, self._q_goal)  # hold the start pose
        self._times: list[float] = []
        self._palms: list[np.ndarray] = []
        self._noticed_s: float | None = None
        self._planned: tuple[np.ndarray, float] | None = None

    def _seen(self, now: float) -> tuple[np.ndarray, np.ndarray]:
        """The palm samples the teacher has seen by `now`: those at least delay_s old."""
        times = np.asarray(self._times)
        keep = times <= now - self.delay_s + 1e-9
        return times[keep], np.asarray(self._palms)[keep]

    def act(self, obs: Mapping[str, np.ndarray], t: float) -> Command:
        now = float(t)
        self._times.append(now)
        self._palms.append(np.asarray(obs["obs/human/palm"], dtype=np.float64).copy())
        times, palms = self._seen(now)
        if self._noticed_s is None and len(times) and np.linalg.norm(palms[-1] - palms[0]) >= ONSET_M:
            self._noticed_s = float(times[-1])
        if self._noticed_s is not None:
            end, stop_s = predict_stop(times, palms, self._noticed_s)
            if self._planned is None or np.linalg.norm(end - self._planned[0]) > REPLAN_M or \
                    abs(stop_s - self._planned[1]) > REPLAN_S:
                self._planned = (end, stop_s)
                self._q_goal = self.scene.solve_ik(end + HAND_OFFSET_M + self.jitter_m, q_init=self._q_goal)
                q, v, a = self._segment.state(now)
                t1 = max(stop_s - self.lead_s, now + MIN_REPLAN_S)
                self._segment = QuinticSegment(now, t1, q, self._q_goal, v, a)
        target = self._segment.state(now + LOOKAHEAD_S)[0]
        return Command(joints=target, gripper=1.0)


def phase_table(out: Path) -> str:
    from train.eval.trajectory_error import held_out_episodes, point_distances, run_predictor

    episodes = held_out_episodes(out / "data" / "handover")
    lines = ["| method | mean | " + " | ".join(f"{k / 10:.1f}-{(k + 1) / 10:.1f}" for k in range(10)) + " |",
             "|---" * 12 + "|"]
    for name in ("lstm-1speed", "lstm-5speed", "promp"):
        predict = run_predictor(out / "runs" / name)[1]
        distances = np.mean([point_distances(joints, np.asarray(predict(human), np.float64))
                             for human, joints in episodes], axis=0)  # (100,)
        bins = distances.reshape(10, 10).mean(1)
        lines.append(f"| {name} | {distances.mean():.3f} | " + " | ".join(f"{b:.3f}" for b in bins) + " |")
    return "\n".join(lines)


def teachers_picture(path: Path, seed: int = 5) -> None:
    """The palm and the hand over time, x, y, z, tasks 1-3 at 1x: the scene's teacher above, this one below."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from teleop.scenes.handover_expert import HandoverExpert
    from teleop.scenes.rollout import expert_episode

    scene = HandoverScene()
    figure, axes = plt.subplots(2, 3, figsize=(13, 6.5), sharex=True)
    try:
        for row, teacher in enumerate((HandoverExpert, ReactiveHandoverExpert)):
            scene.expert = lambda teacher=teacher: teacher(scene, np.random.default_rng([scene.seed, 1]))
            for task, colour in zip("123", ("tab:red", "tab:green", "tab:blue"), strict=True):
                frames = list(expert_episode(scene, task, seed))
                t = np.array([f.time for f in frames])
                hand = np.array([f.obs["obs/ee_pos"] for f in frames])
                palm = np.array([f.obs["obs/human/palm"] for f in frames])
                for k in range(3):
                    axes[row, k].plot(t, palm[:, k], "--", color=colour, lw=1)
                    axes[row, k].plot(t, hand[:, k], color=colour, lw=1.6, label=f"task {task}" if k == 0 else None)
                    axes[row, k].axvline(scene.handover_time(), color=colour, lw=0.6, alpha=0.6)
            name = ("the scene's teacher (knows end and time)", "reactive teacher (sees the palm late)")[row]
            for k, axis in enumerate("xyz"):
                axes[row, k].set_title(f"{name}: {axis} [m]", fontsize=9)
        axes[0, 0].legend(fontsize=8)
        for k in range(3):
            axes[1, k].set_xlabel("time [s]  (solid: robot hand, dashed: palm, line: palm stops)", fontsize=8)
        figure.tight_layout()
        figure.savefig(path, dpi=80)
    finally:
        plt.close(figure)
        scene.close()


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("out", type=Path)
    parser.add_argument("--phases-only", action="store_true", help="only the phase table of an existing OUT")
    parser.add_argument("--picture", type=Path, help="also draw both teachers' paths into this PNG")
    args = parser.parse_args()
    if args.picture:
        teachers_picture(args.picture)
    if not args.phases_only:
        from train.eval.reproduce import ReproduceOptions
        from train.eval.reproduce_lstm import reproduce_lstm

        HandoverScene.expert = lambda scene: ReactiveHandoverExpert(scene, np.random.default_rng([scene.seed, 1]))
        print(reproduce_lstm(ReproduceOptions(out=args.out, resume=args.out.exists())))
    print(phase_table(args.out))


if __name__ == "__main__":
    main()
