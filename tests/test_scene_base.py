"""What every scene gets from the base: the registry, Command checks, perturbations, camera info."""

from __future__ import annotations

import numpy as np
import pytest

from dpl_data.errors import SceneError
from teleop.scenes import SCENES, Command, make_scene
from teleop.scenes.scene import PERTURBATIONS


@pytest.fixture(scope="module")
def scene():
    scene = make_scene("handover")  # the quickest to build and render
    yield scene
    scene.close()


def test_registry_lists_the_three_papers_scenes():
    assert SCENES == ("towel", "stack", "handover")
    with pytest.raises(SceneError, match="towel, stack, handover"):
        make_scene("kitchen")


@pytest.mark.parametrize("bad", [{"gripper": 1.5}, {"gripper": -0.1}, {"joints": [0.0, np.nan]},
                                 {"ee_pos": [0.0, np.inf, 0.0]}])
def test_commands_out_of_range_or_not_finite_are_refused(bad):
    with pytest.raises(SceneError):
        Command(**bad)


def test_visual_noise_is_seeded_and_visible(scene):
    scene.reset("1", seed=4)
    clean = scene.render("scene").astype(float)
    scene.perturb("visual_noise", std=12.0, seed=9)
    noisy = scene.render("scene").astype(float)
    assert 8.0 < np.std(noisy - clean) < 14.0  # clipping at 0 and 255 trims a little
    scene.perturb("visual_noise", std=12.0, seed=9)
    np.testing.assert_array_equal(scene.render("scene"), noisy.astype(np.uint8))
    scene.reset("1", seed=4)  # reset clears perturbations
    np.testing.assert_array_equal(scene.render("scene"), clean.astype(np.uint8))


def test_lighting_scale_darkens_and_reset_restores(scene):
    scene.reset("1", seed=0)
    bright = scene.render("scene").mean()
    scene.perturb("lighting", scale=0.3)
    assert scene.render("scene").mean() < bright - 10
    scene.reset("1", seed=0)
    assert abs(scene.render("scene").mean() - bright) < 1e-6


def test_unknown_perturbation_names_the_choices(scene):
    with pytest.raises(SceneError, match=", ".join(PERTURBATIONS)):
        scene.perturb("earthquake")
    with pytest.raises(SceneError, match="rgb"):
        scene.perturb("background", rgb=(2.0, 0.0, 0.0))


def test_camera_info_gives_fovy_position_and_unit_quaternion(scene):
    scene.reset("1", seed=0)
    info = scene.camera_info("scene")
    assert 10.0 < info["fovy"] < 120.0
    assert len(info["pos"]) == 3 and abs(np.linalg.norm(info["quat"]) - 1.0) < 1e-9
    with pytest.raises(SceneError, match="cameras: scene"):
        scene.render("left")


def test_observation_keys_are_episode_stream_names(scene):
    from dpl_data.schema import spec_for

    obs = scene.reset("2", seed=1)
    for name, value in obs.items():
        spec = spec_for(name)  # raises for a name outside the episode contract
        assert value.dtype == spec.dtype


def test_reset_switches_an_enabled_obstacle_off_again():
    scene = make_scene("towel")
    scene.reset("C", seed=0)
    compiled = [array.copy() for array in scene._contact_arrays()]
    scene.perturb("obstacle")
    body = scene.model.geom_bodyid[scene._obstacle]
    assert scene.model.geom_contype[scene._obstacle] == 1 and scene.model.body_contype[body] == 1
    scene.reset("C", seed=0)
    for array, before in zip(scene._contact_arrays(), compiled, strict=True):
        np.testing.assert_array_equal(array, before)
    assert scene.model.geom_rgba[scene._obstacle, 3] == 0.0
    scene.close()
