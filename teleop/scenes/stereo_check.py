"""How well the towel scene's stereo head is rectified, measured on the projected cloth vertices.

Paper 001's disparity loss (eq. 6-7) pulls the left and right attention points to
the same row, which only makes sense if a scene point lies on the same row in
both images. This module projects the towel's flex vertices (`data.flexvert_xpos`)
into both cameras with each camera's pose and fovy (MuJoCo's pinhole: square
pixels, principal point at the image centre) and reports per hanging position:
the vertical offset between the two images, the columns the pair overlaps at the
towel (image width minus the mean horizontal disparity) and the fraction of the
vertices inside each image. `python -m teleop.scenes.stereo_check OUT.png` draws
the pair side by side with corresponding vertices joined by horizontal lines.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from teleop.scenes.towel import TowelScene


def project_to_pixels(scene: TowelScene, camera: str, points: np.ndarray) -> np.ndarray:
    """(N, 3) world points [m] -> (N, 2) pixel coordinates (u across, v down) in `camera`'s stored image.

    Pixel (0, 0) is the centre of the top-left pixel; points behind the camera come out as NaN.
    """
    model, data = scene.model, scene.data
    cam = model.camera(camera).id
    height, width = scene.cameras[camera].store
    rotation = data.cam_xmat[cam].reshape(3, 3)  # columns: camera x right, y up, z back
    local = (np.asarray(points, dtype=np.float64) - data.cam_xpos[cam]) @ rotation
    depth = -local[:, 2]
    focal = 0.5 * height / np.tan(np.deg2rad(model.cam_fovy[cam]) / 2)  # [px], fovy spans the height
    with np.errstate(divide="ignore", invalid="ignore"):
        u = (width - 1) / 2 + focal * local[:, 0] / depth
        v = (height - 1) / 2 - focal * local[:, 1] / depth
    pixels = np.stack([u, v], axis=1)
    pixels[depth <= 0] = np.nan
    return pixels


@dataclass(frozen=True)
class StereoAlignment:
    """One hanging position: vertical offsets [px] (left v minus right v) of the cloth vertices,
    the overlap [columns] at the towel, and the fraction of vertices inside each image."""

    position: str
    mean_abs_vertical_px: float
    max_abs_vertical_px: float
    overlap_px: float
    inside_left: float
    inside_right: float


def _inside(pixels: np.ndarray, height: int, width: int) -> float:
    u, v = pixels[:, 0], pixels[:, 1]
    return float(np.mean((u >= -0.5) & (u <= width - 0.5) & (v >= -0.5) & (v <= height - 0.5)))


def measure_alignment(scene: TowelScene, positions: str = "ABCDE") -> list[StereoAlignment]:
    """Reset `scene` to each position (the cloth at rest) and measure the pair on its vertices."""
    height, width = scene.cameras["left"].store
    results = []
    for position in positions:
        scene.reset(position, seed=0)
        vertices = scene.towel_vertices()
        left, right = project_to_pixels(scene, "left", vertices), project_to_pixels(scene, "right", vertices)
        vertical = np.abs(left[:, 1] - right[:, 1])
        disparity = float(np.mean(left[:, 0] - right[:, 0]))
        results.append(StereoAlignment(position, float(vertical.mean()), float(vertical.max()), width - disparity,
                                       _inside(left, height, width), _inside(right, height, width)))
    return results


def draw_pair(scene: TowelScene, out: Path, positions: str = "ACE", vertices: tuple[int, ...] = (0, 8, 31, 54, 62)
              ) -> None:
    """A PNG: for each position, left and right images side by side, a few corresponding vertices
    marked in both and joined by a line (horizontal when the rows agree), the overlap columns shaded."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    height, width = scene.cameras["left"].store
    figure, axes = plt.subplots(len(positions), 1, figsize=(7, 3.6 * len(positions)), squeeze=False)
    for axis, position in zip(axes[:, 0], positions, strict=True):
        obs = scene.reset(position, seed=0)
        pair = np.concatenate([obs["obs/images/left"], obs["obs/images/right"]], axis=1)
        axis.imshow(pair, interpolation="nearest", extent=(-0.5, 2 * width - 0.5, height - 0.5, -0.5))
        points = scene.towel_vertices()[list(vertices)]
        left, right = project_to_pixels(scene, "left", points), project_to_pixels(scene, "right", points)
        overlap = next(a.overlap_px for a in measure_alignment(scene, position))
        scene.reset(position, seed=0)
        axis.axvspan(width - overlap - 0.5, width - 0.5, color="yellow", alpha=0.12)
        axis.axvspan(width - 0.5, width + overlap - 0.5, color="yellow", alpha=0.12)
        for k, (a, b) in enumerate(zip(left, right, strict=True)):
            colour = plt.cm.tab10(k)
            axis.plot([a[0], b[0] + width], [a[1], b[1]], "-", color=colour, lw=0.8)
            axis.plot([a[0], b[0] + width], [a[1], b[1]], "o", color=colour, ms=4, mfc="none")
        axis.axvline(width - 0.5, color="white", lw=1)
        axis.set_title(f"position {position}: left | right  (overlap {overlap:.1f} columns shaded; "
                       f"lines join the same towel vertex)", fontsize=8)
        axis.set_xticks([0, width - 1, width, 2 * width - 1])
    figure.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(out, dpi=110)
    plt.close(figure)


def main(argv: list[str]) -> int:
    scene = TowelScene()
    for a in measure_alignment(scene):
        print(f"{a.position}: vertical offset mean {a.mean_abs_vertical_px:.2f} px (max {a.max_abs_vertical_px:.2f}), "
              f"overlap {a.overlap_px:.1f} columns, inside left {a.inside_left:.0%} right {a.inside_right:.0%}")
    if argv:
        draw_pair(scene, Path(argv[0]))
        print(f"wrote {argv[0]}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
