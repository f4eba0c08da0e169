"""What varies between the handover trials, and where the eq. (3) errors of ProMP and the LSTMs come from.

1. The trials (every speed-1 episode of the dataset): per task the spread of the point where the palm
   stops, the reach's amplitude, the episode length, the human's onset, where in the reach the palm's
   peak speed falls and how many speed peaks a reach has, and the forearm length (elbow to palm, one
   person's arm) as the between-people spread.
2. The errors (the test split, the runs of a `dpl reproduce lstm` OUT): eq. (3) in joint space per method
   by time scale and by task, along the trajectory (10 bins of the 100 resampled points, as paper 002's
   Fig. 7), two floors of ProMP (its basis alone: each test robot trajectory fitted by its own
   weights; ProMP on its own training episodes), and the teacher's own floor: the scripted teacher's
   plan against the plan of the same teacher with its random reaction, lead and aim jitter at their
   means, on the same human (what no predictor of the robot from the human can remove).

3. With --picture PNG: the palm's speed over 12 trials (seeds 0-11, tasks 1-3) for the regular human
   (`varied_reach=False`, one symmetric min-jerk stroke) beside the varied one.

Usage: python -m bench.handover_variability OUT [--picture PNG]
(OUT holds data/handover and runs/{lstm-1speed,lstm-5speed,promp})
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import numpy as np

from augment.resample import interpolate_linear, speed_positions
from dpl_data.dataset import open_dataset
from train.eval.trajectory_error import (
    HUMAN_STREAMS,
    TIME_SCALES,
    point_distances,
    run_predictor,
    trajectory_error,
)
from train.policy import load_policy

RATE_HZ = 50.0
MOVING_M_S = 0.05  # the palm counts as moving above this speed
PEAK_SHARE = 0.2  # a speed maximum counts as a peak above this share of the reach's largest


def episodes(data: Path, split: str | None) -> list[dict]:
    dataset = open_dataset(data)
    out = []
    for entry in dataset.episodes:
        if float(entry.get("speed", 1.0)) != 1.0 or (split and entry.get("split", "train") != split):
            continue
        with dataset.open_episode(entry) as episode:
            human = np.concatenate([np.asarray(episode[n], np.float64) for n in HUMAN_STREAMS], axis=1)
            out.append({"task": str(entry["position"]), "human": human,
                        "joints": np.asarray(episode["obs/joints"], np.float64)})
    return out


def reach_profile(palm: np.ndarray) -> tuple[float, float, float, int]:
    """(onset [s], stop [s], peak-speed time as a fraction of onset..stop, number of speed peaks)."""
    speed = np.linalg.norm(np.diff(palm, axis=0), axis=1) * RATE_HZ
    moving = np.flatnonzero(speed > MOVING_M_S)
    onset, stop = moving[0], moving[-1] + 1
    peak = int(np.argmax(speed))
    inner = speed[onset:stop]
    maxima = np.flatnonzero((inner[1:-1] > inner[:-2]) & (inner[1:-1] >= inner[2:]) &
                            (inner[1:-1] > PEAK_SHARE * inner.max()))
    return onset / RATE_HZ, stop / RATE_HZ, (peak - onset) / max(stop - onset, 1), len(maxima)


def describe_trials(trials: list[dict]) -> None:
    print("## the trials (speed-1 episodes)\n")
    print("| task | n | end point std x / y / z [cm] | reach amplitude [cm] | frames | onset [s] | "
          "peak-speed fraction | reaches with 2+ speed peaks | forearm [cm] |")
    print("|---|---|---|---|---|---|---|---|---|")
    for task in sorted({t["task"] for t in trials}):
        group = [t for t in trials if t["task"] == task]
        ends = np.stack([t["human"][-1, :3] for t in group])
        amplitude = [np.linalg.norm(t["human"][-1, :3] - t["human"][0, :3]) for t in group]
        frames = [len(t["human"]) for t in group]
        profiles = np.array([reach_profile(t["human"][:, :3]) for t in group])
        forearm = [np.linalg.norm(t["human"][-1, :3] - t["human"][-1, 3:]) for t in group]
        std = 100 * ends.std(0)
        cells = [f"{std[0]:.1f} / {std[1]:.1f} / {std[2]:.1f}", _mean_std(100 * np.array(amplitude), 0),
                 _mean_std(frames, 0), _mean_std(profiles[:, 0], 2), _mean_std(profiles[:, 2], 2),
                 f"{100 * np.mean(profiles[:, 3] >= 2):.0f} %", _mean_std(100 * np.array(forearm), 1)]
        print(f"| {task} | {len(group)} | " + " | ".join(cells) + " |")
    print()


def _mean_std(values, digits: int) -> str:
    return f"{np.mean(values):.{digits}f} ± {np.std(values):.{digits}f}"


def along_trajectory(recorded: np.ndarray, generated: np.ndarray, bins: int = 10) -> np.ndarray:
    """The per-point distances of eq. (3) averaged in `bins` bins of the 100 resampled points."""
    return point_distances(recorded, generated).reshape(bins, -1).mean(1)


def describe_errors(out: Path, test: list[dict], train: list[dict]) -> None:
    predictors = {name: run_predictor(out / "runs" / name)[1] for name in ("lstm-1speed", "lstm-5speed", "promp")}
    tasks = sorted({t["task"] for t in test})
    print("## eq. (3) joint error [rad] on the test split, by time scale and task\n")
    print("| method | scale | all | " + " | ".join(f"task {k}" for k in tasks) + " |")
    print("|---" * (3 + len(tasks)) + "|")
    profiles = {}
    for name, predict in predictors.items():
        for scale in TIME_SCALES:
            errors, bins = {k: [] for k in tasks}, []
            for t in test:
                positions = speed_positions(len(t["human"]), scale)
                human, joints = interpolate_linear(t["human"], positions), interpolate_linear(t["joints"], positions)
                generated = np.asarray(predict(human), np.float64)
                errors[t["task"]].append(trajectory_error(joints, generated))
                bins.append(along_trajectory(joints, generated))
            if scale == 1.0:
                profiles[name] = np.mean(bins, axis=0)
            every = [e for k in tasks for e in errors[k]]
            print(f"| {name} | {scale:g}x | {np.mean(every):.3f} | " +
                  " | ".join(f"{np.mean(errors[k]):.3f}" for k in tasks) + " |")
    print("\n## along the trajectory at 1x: joint error [rad] in 10 bins of the 100 points\n")
    print("| method | " + " | ".join(f"{10 * i}-{10 * i + 10} %" for i in range(10)) + " |")
    print("|---" * 11 + "|")
    for name, profile in profiles.items():
        print(f"| {name} | " + " | ".join(f"{v:.3f}" for v in profile) + " |")
    promp = predictors["promp"]
    model = load_policy(out / "runs" / "promp").model
    print("\n## ProMP's floors [rad]\n")
    print(f"- basis alone (each test robot trajectory fitted by its own 10 weights per joint): "
          f"{np.mean([basis_error(model, t) for t in test]):.4f}")
    for name, trials in (("on its own training episodes", train), ("the test split", test)):
        print(f"- {name}: {np.mean([trajectory_error(t['joints'], promp(t['human'])) for t in trials]):.4f}")


def basis_error(model, trial: dict) -> float:
    """Eq. (3) of the robot trajectory against its own least-squares fit in ProMP's basis (normalized units)."""
    joint = np.concatenate([trial["human"], trial["joints"]], axis=1)
    normalized = np.asarray(model.range.apply(joint), np.float64)
    phases = np.linspace(0, 1, len(joint))
    basis = model.basis(phases)
    weights, *_ = np.linalg.lstsq(basis, normalized, rcond=None)
    fitted = model.range.invert(basis @ weights)[:, 6:]
    return trajectory_error(trial["joints"], fitted)


def teacher_floor(data: Path, split: str) -> float:
    """Mean eq. (3) [rad] between the teacher's planned joints and the mean teacher's, on the same trials."""
    from teleop.scenes import make_scene
    from teleop.scenes.handover_expert import LEAD_S, REACTION_S

    dataset, scene, errors = open_dataset(data), make_scene("handover"), []
    try:
        for entry in dataset.episodes:
            if entry.get("split", "train") != split or float(entry.get("speed", 1.0)) != 1.0:
                continue
            with dataset.open_episode(entry) as episode:
                seed, frames = int(episode.attrs["seed"]), int(entry["length"])
            scene.reset(str(entry["position"]), seed, images=False)
            times = np.arange(frames) / RATE_HZ
            actual = scene.expert()
            mean = scene.expert()
            mean.reaction_s, mean.lead_s, mean.jitter_m = np.mean(REACTION_S), np.mean(LEAD_S), np.zeros(3)
            mean._q_goal = scene.joint_positions()
            mean._segment = mean._plan(scene.reach.onset_s + mean.reaction_s, scene.joint_positions(), None, None)
            plans = [np.stack([e._segment.state(t)[0] for t in times]) for e in (actual, mean)]
            errors.append(trajectory_error(*plans))
    finally:
        scene.close()
    return float(np.mean(errors))


def speed_picture(path: Path, trials: int = 12) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from teleop.scenes import make_scene

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.5), sharey=True)
    for ax, varied in zip(axes, (False, True), strict=True):
        scene = make_scene("handover", varied_reach=varied)
        for seed in range(trials):
            scene.reset(str(seed % 3 + 1), seed, images=False)
            times = np.arange(0.0, scene.handover_time() + 0.4, 1 / RATE_HZ)
            ax.plot(times, [np.linalg.norm(scene.reach.state(t)[1]) for t in times], lw=1)
        scene.close()
        ax.set_title("varied reach (draw_style)" if varied else "regular reach (one min-jerk stroke)")
        ax.set_xlabel("time [s]")
    axes[0].set_ylabel("palm speed [m/s]")
    fig.tight_layout()
    fig.savefig(path, dpi=80)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path, help="a dpl reproduce lstm OUT")
    parser.add_argument("--picture", type=Path, help="write the palm speed profiles to this PNG")
    args = parser.parse_args()
    if args.picture:
        speed_picture(args.picture)
    data = args.out / "data" / "handover"
    describe_trials(episodes(data, None))
    if (args.out / "runs" / "promp").is_dir():
        describe_errors(args.out, episodes(data, "test"), episodes(data, "train"))
    print(f"- the teacher's own floor on the test split: {teacher_floor(data, 'test'):.4f}")
    print(f"\nload average {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
