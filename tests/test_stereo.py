"""Stereo overlap calibration (paper 001, Fig. 2): known shifts exactly, the towel cameras within 2 px."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from augment.stereo import StereoError, calibrate_stereo, match_pair, sample_frames, store_stereo
from dpl_data.cli import main
from dpl_data.dataset import Dataset

WIDTH = 64


def textured_scene(rng: np.random.Generator, height: int, width: int) -> np.ndarray:
    """A random texture with some smoothness, like a rendered scene (not white noise)."""
    coarse = rng.integers(0, 256, (height // 4 + 2, width // 4 + 2, 3)).astype(np.float64)
    fine = np.kron(coarse, np.ones((4, 4, 1)))[:height, :width]
    return np.clip(fine + rng.normal(0, 12, fine.shape), 0, 255).astype(np.uint8)


def stereo_pair(overlap: int, vertical: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Two 64x64 crops of one wide scene: the right one starts 64 - overlap columns further and
    `vertical` rows lower (left row y + vertical shows what right row y shows)."""
    rng = np.random.default_rng(seed)
    scene = textured_scene(rng, 64 + 8, 2 * WIDTH)
    shift = WIDTH - overlap
    left = scene[4:68, :WIDTH]
    right = scene[4 + vertical:68 + vertical, shift:shift + WIDTH]
    return left, right


@pytest.mark.parametrize(("overlap", "vertical"), [(41, 0), (30, 2), (57, -3), (16, 1)])
def test_a_known_synthetic_shift_is_recovered_exactly(overlap: int, vertical: int) -> None:
    left, right = stereo_pair(overlap, vertical, seed=overlap)
    match = match_pair(left, right)
    assert (match.overlap_px, match.vertical_offset_px) == (overlap, vertical)
    assert match.mse == 0.0


def stereo_dataset(root: Path, pairs: list[tuple[np.ndarray, np.ndarray]], cameras=("left", "right")) -> Dataset:
    dataset = Dataset.create(root, "towel", 10.0)
    for left, right in pairs:
        writer = dataset.new_episode({})
        writer.append_block({"time": np.array([0.0]), "obs/joints": np.zeros((1, 2), np.float32),
                             f"obs/images/{cameras[0]}": left[None], f"obs/images/{cameras[1]}": right[None]})
        writer.finish(success=True)
    return Dataset(root)


def test_calibration_takes_the_median_over_frames_and_stores_it(tmp_path: Path) -> None:
    pairs = [stereo_pair(41, 1, seed=s) for s in range(4)] + [stereo_pair(45, 1, seed=9)]
    dataset = stereo_dataset(tmp_path / "ds", pairs)
    calibration = calibrate_stereo(dataset, frames=10)
    assert calibration.frames == 5 and calibration.overlap_px == 41 and calibration.vertical_offset_px == 1
    assert calibration.min_overlap_px == 41 and calibration.max_overlap_px == 45
    assert calibration.spread_px == pytest.approx(np.std([41, 41, 41, 41, 45]))
    store_stereo(dataset, calibration)
    stored = Dataset(dataset.root).manifest["stereo"]
    assert stored["overlap_px"] == 41 and stored["vertical_offset_px"] == 1 and stored["width_px"] == 64


def test_the_cli_prints_and_stores_the_overlap(tmp_path: Path, capsys) -> None:
    dataset = stereo_dataset(tmp_path / "ds", [stereo_pair(38, 0, seed=s) for s in range(2)])
    assert main(["calibrate-stereo", str(dataset.root)]) == 0
    assert "overlap 38 of 64 columns" in capsys.readouterr().out
    assert json.loads((dataset.root / "dataset.json").read_text())["stereo"]["overlap_px"] == 38


def test_a_mono_dataset_is_refused_with_the_cameras_it_has(tmp_path: Path) -> None:
    left, right = stereo_pair(40, 0)
    dataset = stereo_dataset(tmp_path / "ds", [(left, right)], cameras=("head", "wrist"))
    with pytest.raises(StereoError, match="has head, wrist"):
        calibrate_stereo(dataset)


def test_frames_are_sampled_evenly_over_all_episodes() -> None:
    assert sample_frames([10, 10], 4) == [(0, 0), (0, 6), (1, 3), (1, 9)]
    assert sample_frames([3], 10) == [(0, 0), (0, 1), (0, 2)]


def geometric_overlap(scene, width: int = WIDTH) -> float:
    """Columns shared at the towel's depth by the camera geometry: width minus the median horizontal
    disparity of the towel's vertices projected into both cameras (pinhole, MuJoCo's fovy)."""
    columns = []
    for camera in ("left", "right"):
        cam = scene.model.camera(camera).id
        rotation = scene.data.cam_xmat[cam].reshape(3, 3)
        local = (scene.towel_vertices() - scene.data.cam_xpos[cam]) @ rotation  # x right, y up, z back
        focal = (width / 2) / np.tan(np.radians(scene.model.cam_fovy[cam]) / 2)
        columns.append(width / 2 + focal * local[:, 0] / -local[:, 2])
    return float(width - np.median(columns[0] - columns[1]))


def test_the_towel_cameras_overlap_agrees_with_their_geometry_within_2_px(tmp_path: Path) -> None:
    from teleop.scenes import make_scene

    scene = make_scene("towel")
    try:
        pairs, geometry = [], []
        for position in "ACE":
            obs = scene.reset(position, 0)
            pairs.append((obs["obs/images/left"], obs["obs/images/right"]))
            geometry.append(geometric_overlap(scene))
    finally:
        scene.close()
    calibration = calibrate_stereo(stereo_dataset(tmp_path / "towel", pairs))
    assert abs(calibration.overlap_px - np.median(geometry)) <= 2, (calibration, geometry)
    assert all(abs(match_pair(*pair).overlap_px - g) <= 2 for pair, g in zip(pairs, geometry, strict=True))
