"""The viewer draws real scene frames into its (dummy-driver) surface and hands out the session keys."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from teleop.devices import Event, make_device
from teleop.scenes import make_scene
from teleop.viewer import MARGIN_PX, OVERVIEW_HW, Hud, Viewer, ViewerError
from tests.pygame_env import flush_events, post_key, pygame

HUD = Hud(episode=2, episodes=5, time_s=1.5, state="recording", device="keyboard", missed_deadlines=3, successes=1)


@pytest.fixture
def viewer(stack):
    flush_events()
    window = Viewer(stack, ["head"], scale=4)
    yield window
    window.close()


def _pixels(viewer: Viewer) -> np.ndarray:
    """The window as (H, W, 3) RGB."""
    return np.transpose(pygame.surfarray.array3d(viewer.window), (1, 0, 2))


def test_camera_is_drawn_pixel_for_pixel_at_four_times_its_size(stack, viewer):
    obs = stack.reset("C", 0)
    viewer.show(obs, HUD)
    head = obs["obs/images/head"]  # (40, 65, 3)
    panel = _pixels(viewer)[MARGIN_PX:MARGIN_PX + 160, MARGIN_PX:MARGIN_PX + 260]
    upscaled = np.repeat(np.repeat(head, 4, axis=0), 4, axis=1)
    # the camera's label covers the top-left corner; everything below it is the image, unchanged
    assert np.array_equal(panel[24:], upscaled[24:])


def test_overview_camera_and_hud_are_drawn(stack, viewer):
    obs = stack.reset("C", 0)
    viewer.show(obs, HUD)
    pixels = _pixels(viewer)
    width = viewer.size[0]
    overview = pixels[MARGIN_PX:MARGIN_PX + OVERVIEW_HW[0], width - MARGIN_PX - OVERVIEW_HW[1]:width - MARGIN_PX]
    assert overview.std() > 20  # a rendered scene, not a blank panel
    hud = pixels[MARGIN_PX + 160 + MARGIN_PX:, MARGIN_PX:MARGIN_PX + 300]
    recording_red = np.all(np.abs(hud.astype(int) - (230, 60, 50)) < 30, axis=-1)
    white_text = np.all(hud > 200, axis=-1)
    assert recording_red.sum() > 100 and white_text.sum() > 300


def test_a_frame_without_images_keeps_the_last_picture(stack, viewer):
    obs = stack.reset("C", 0)
    viewer.show(obs, HUD)
    before = _pixels(viewer)[MARGIN_PX + 24:MARGIN_PX + 160, MARGIN_PX:MARGIN_PX + 260].copy()
    viewer.show({"obs/joints": obs["obs/joints"]}, HUD)
    after = _pixels(viewer)[MARGIN_PX + 24:MARGIN_PX + 160, MARGIN_PX:MARGIN_PX + 260]
    assert np.array_equal(before, after)


def test_screenshot_is_the_window_as_png(stack, viewer, tmp_path: Path):
    viewer.show(stack.reset("C", 0), HUD)
    path = viewer.save(tmp_path / "shot.png")
    image = cv2.imread(str(path))[..., ::-1]
    assert image.shape == (viewer.size[1], viewer.size[0], 3)
    assert np.array_equal(image, _pixels(viewer))


def test_show_returns_each_session_key_once_even_with_a_keyboard_device(stack, viewer):
    with make_device("keyboard") as keyboard:
        keyboard.connect(stack, 10.0)
        post_key(pygame.K_SPACE)
        post_key(pygame.K_n)
        assert viewer.show(stack.reset("C", 0), HUD) == [Event.START, Event.SAVE]
        assert keyboard.events() == []
        post_key(pygame.K_q)
        assert keyboard.events() == [Event.STOP]
        assert viewer.show({}, HUD) == []


def test_two_towel_cameras_sit_side_by_side():
    flush_events()
    scene = make_scene("towel")
    window = Viewer(scene, ["left", "right"], scale=3)
    obs = scene.reset("C", 0)
    window.show(obs, HUD)
    pixels = _pixels(window)
    left = pixels[MARGIN_PX + 30:MARGIN_PX + 192, MARGIN_PX:MARGIN_PX + 192]
    x = MARGIN_PX + 192 + MARGIN_PX
    right = pixels[MARGIN_PX + 30:MARGIN_PX + 192, x:x + 192]
    assert np.array_equal(left, np.repeat(np.repeat(obs["obs/images/left"], 3, 0), 3, 1)[30:])
    assert np.array_equal(right, np.repeat(np.repeat(obs["obs/images/right"], 3, 0), 3, 1)[30:])
    window.close()
    scene.close()


def test_unknown_camera_or_overview_is_refused(stack):
    with pytest.raises(ViewerError, match="no recorded camera 'left'; cameras: head"):
        Viewer(stack, ["left"])
    with pytest.raises(ViewerError, match="no camera 'sky' for the overview"):
        Viewer(stack, ["head"], overview="sky")


def test_closing_the_window_stops_the_session(stack, viewer):
    pygame.event.post(pygame.event.Event(pygame.QUIT))
    assert viewer.show(stack.reset("C", 0), HUD) == [Event.STOP]
