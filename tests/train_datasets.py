"""Tiny recorded datasets for the training tests: a few seconds of each scene's expert, written with dpl_data."""

from __future__ import annotations

from pathlib import Path

from dpl_data.dataset import Dataset, write_json_atomic
from teleop.scenes import make_scene
from teleop.scenes.rollout import expert_rollout

STACK_TEST_RENDER = (80, 130)  # rendered smaller than the paper's 400 x 650 to keep fixtures cheap; stored 40 x 65


def record_dataset(root: Path, task: str, positions: list[str], steps: int, seed: int = 0,
                   images: bool = True, valid: list[str] = (), **scene_params) -> Dataset:
    """One expert episode of `steps` command steps per position; positions in `valid` get split 'valid'."""
    scene = make_scene(task, **scene_params)
    dataset = Dataset.create(root, task=task, rate_hz=scene.default_rate_hz)
    for k, position in enumerate(positions):
        frames = list(expert_rollout(scene, position, seed=seed + k, images=images, steps=steps))
        writer = dataset.new_episode({"position": position, "position_value": float(scene.positions[position]),
                                      "seed": seed + k, "device": "script", "scene": scene.params_json()},
                                     camera_info={c: scene.camera_info(c) for c in scene.cameras} if images else None)
        for t, obs in enumerate(frames):
            writer.append({k_: v for k_, v in obs.items() if images or not k_.startswith("obs/images/")},
                          time=t / scene.default_rate_hz)
        writer.finish(success=False)
    scene.close()
    if valid:  # a hand-made split (assign_splits draws by fraction)
        manifest = Dataset(root).manifest
        for entry in manifest["episodes"]:
            if entry["position"] in valid:
                entry["split"] = "valid"
        write_json_atomic(Path(root) / "dataset.json", manifest)
    return Dataset(root)


def record_stack(root: Path, positions: list[str], steps: int, seed: int = 0, valid: list[str] = ()) -> Dataset:
    return record_dataset(root, "stack", positions, steps, seed, valid=valid, render_size=STACK_TEST_RENDER)
