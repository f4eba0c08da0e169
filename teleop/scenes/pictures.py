"""Pictures of a scene: each camera at the start of an expert episode and at its end (success).

`python -m teleop.scenes.pictures docs` writes `docs/scene_<name>.png` for every
scene: what the README shows, and what a person checks before trusting a scene.
A scene may have an "overview" camera outside its recorded cameras; it is
rendered larger, for people.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from teleop.scenes import SCENES, make_scene  # noqa: E402
from teleop.scenes.rollout import expert_episode  # noqa: E402
from teleop.scenes.scene import Scene  # noqa: E402

OVERVIEW = "overview"
OVERVIEW_SIZE = (360, 480)  # (H, W) px


def _overview(scene: Scene) -> np.ndarray | None:
    if mujoco.mj_name2id(scene.model, mujoco.mjtObj.mjOBJ_CAMERA, OVERVIEW) < 0:
        return None
    scene.model.vis.global_.offheight = max(scene.model.vis.global_.offheight, OVERVIEW_SIZE[0])
    scene.model.vis.global_.offwidth = max(scene.model.vis.global_.offwidth, OVERVIEW_SIZE[1])
    with mujoco.Renderer(scene.model, *OVERVIEW_SIZE) as renderer:
        renderer.update_scene(scene.data, camera=OVERVIEW)
        return renderer.render()


def scene_picture(name: str, out: Path, position: str | None = None, seed: int = 0) -> tuple[Path, bool]:
    """Write the start/end picture of scene `name`; returns the path and whether the expert succeeded."""
    scene = make_scene(name)
    position = position or ("C" if "C" in scene.positions else next(iter(scene.positions)))
    shots = {}
    for _ in expert_episode(scene, position, seed, images=False):
        if not shots:
            shots["start"] = ({c: scene.render(c) for c in scene.cameras}, _overview(scene))
    expert = scene.expert()
    success = scene.success()
    shots["end"] = ({c: scene.render(c) for c in scene.cameras}, _overview(scene))
    scene.close()

    has_overview = shots["start"][1] is not None
    columns = len(scene.cameras) + int(has_overview)
    fig, axes = plt.subplots(2, columns, figsize=(3.2 * columns, 6.0), squeeze=False)
    for row, (label, (images, overview)) in enumerate(shots.items()):
        panels = list(images.items()) + ([(OVERVIEW, overview)] if has_overview else [])
        for col, (camera, image) in enumerate(panels):
            ax = axes[row, col]
            ax.imshow(image, interpolation="nearest")
            ax.set_xticks([])
            ax.set_yticks([])
            size = f"{image.shape[1]}x{image.shape[0]}"
            ax.set_title(f"{camera} ({size})" if row == 0 else "", fontsize=9)
            if col == 0:
                tag = "success" if (label == "end" and success) else label
                ax.set_ylabel(tag, fontsize=10)
    fig.suptitle(f"{name}, position {position}, seed {seed}: start and end of the scripted expert\n"
                 f"{expert.steps} steps at {expert.rate_hz:g} Hz, success={success}", fontsize=9)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out, success


def main(argv: list[str]) -> int:
    folder = Path(argv[0]) if argv else Path("docs")
    names = argv[1].split(",") if len(argv) > 1 else list(SCENES)
    for name in names:
        path, success = scene_picture(name, folder / f"scene_{name}.png")
        print(f"{path}: success={success}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
