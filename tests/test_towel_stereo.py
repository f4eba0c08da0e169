"""The towel scene's stereo head is rectified: measured on the projected cloth vertices at A-E.

Paper 001's disparity loss (eq. 6-7) pulls the left and right attention points
to one row, so a towel vertex must lie on (nearly) the same row in both images,
while the pair keeps the paper's 41-of-64-column overlap at the towel (Sec. III-F)
and both cameras see the whole towel wherever it hangs.
"""

from __future__ import annotations

import numpy as np
import pytest

from augment.stereo import match_pair
from teleop.scenes.rollout import expert_rollout
from teleop.scenes.stereo_check import measure_alignment, project_to_pixels
from teleop.scenes.towel import TowelScene

PAPER_OVERLAP_PX = 41  # paper 001, Sec. III-F


@pytest.fixture(scope="module")
def scene() -> TowelScene:
    return TowelScene()


@pytest.fixture(scope="module")
def alignment(scene: TowelScene) -> dict:
    return {a.position: a for a in measure_alignment(scene)}


def test_projection_lands_on_the_rendered_towel(scene: TowelScene) -> None:
    """The pinhole projection agrees with MuJoCo's renderer to within a pixel (the towel is the red blob)."""
    obs = scene.reset("C", seed=0)
    for camera in ("left", "right"):
        image = obs[f"obs/images/{camera}"].astype(int)
        red = (image[..., 0] > 150) & (image[..., 1] < 120) & (image[..., 2] < 100)
        rows, cols = np.nonzero(red)
        projected = project_to_pixels(scene, camera, scene.towel_vertices()).mean(axis=0)
        assert red.sum() > 40
        assert abs(cols.mean() - projected[0]) < 1.0 and abs(rows.mean() - projected[1]) < 1.0


def test_corresponding_towel_vertices_share_a_row(alignment: dict) -> None:
    """Mean vertical offset over A-E at most 0.5 px (it was 1.8-5.2 px with the toe-out about the world
    vertical); what is left is the toe-out's keystone, largest at the outer positions."""
    offsets = [a.mean_abs_vertical_px for a in alignment.values()]
    assert np.mean(offsets) <= 0.5
    assert max(offsets) <= 0.6


def test_overlap_at_the_towel_is_41_columns_at_every_position(alignment: dict) -> None:
    for a in alignment.values():
        assert abs(a.overlap_px - PAPER_OVERLAP_PX) <= 2, a


def test_towel_is_inside_both_images_at_every_position(alignment: dict) -> None:
    for a in alignment.values():
        assert a.inside_left == 1.0 and a.inside_right == 1.0, a


def test_sliding_mse_calibration_finds_the_overlap(scene: TowelScene) -> None:
    """augment's calibration (paper 001, Fig. 2) on rendered pairs: 41 +- 2 columns. Its vertical offset is
    the whole image's (floor and backdrop are keystoned by the toe-out), so it is bounded, not zero."""
    for position in "ACE":
        obs = scene.reset(position, seed=0)
        match = match_pair(obs["obs/images/left"], obs["obs/images/right"])
        assert abs(match.overlap_px - PAPER_OVERLAP_PX) <= 2
        assert abs(match.vertical_offset_px) <= 3


@pytest.mark.parametrize("position", ["A", "E"])
def test_towel_expert_still_succeeds_at_the_outer_positions(scene: TowelScene, position: str) -> None:
    for _ in expert_rollout(scene, position, seed=1):
        pass
    assert scene.success()
