"""A scene's observations go into an episode file unchanged, and out through MCAP again."""

from __future__ import annotations

import numpy as np

from dpl_data.convert import convert
from dpl_data.dataset import Dataset
from dpl_data.episode_reader import read_episode
from teleop.scenes import make_scene
from teleop.scenes.rollout import expert_episode


def test_an_expert_episode_records_reads_back_and_round_trips_through_mcap(tmp_path):
    scene = make_scene("handover")
    dataset = Dataset.create(tmp_path / "ds", task="handover", rate_hz=scene.default_rate_hz)
    frames = [frame.streams for frame in expert_episode(scene, "2", seed=3, images=True, frames=41)]
    writer = dataset.new_episode({"position": "2", "position_value": scene.positions["2"], "seed": 3,
                                  "device": "script", "scene": scene.params_json()},
                                 camera_info={c: scene.camera_info(c) for c in scene.cameras},
                                 names=scene.stream_names())
    for k, obs in enumerate(frames):
        writer.append(obs, time=k / scene.default_rate_hz)
    path = writer.finish(success=False)
    scene.close()

    with read_episode(path) as episode:
        assert episode.length == 41
        assert episode.cameras == ["scene"]
        for name in ("obs/joints", "obs/human/palm", "obs/human/elbow", "obs/ee_pos", "action/joints",
                     "action/ee_pos", "action/gripper"):
            np.testing.assert_array_equal(episode[name], np.stack([f[name] for f in frames]))
        np.testing.assert_array_equal(episode.frames("scene")[40], frames[40]["obs/images/scene"])
        assert episode.stream_attrs("obs/images/scene")["fovy"] > 0
        assert '"name": "handover"' in episode.attrs["scene"]
        assert episode.streams["action/joints"].names == ["s0", "s1", "e0", "e1", "w0", "w1", "w2"]

    convert(dataset.root, "mcap", tmp_path / "mcap")
    convert(tmp_path / "mcap", "hdf5", tmp_path / "back")
    with read_episode(path) as original, Dataset(tmp_path / "back").open_episode(0) as copy:
        for name in original.streams:
            np.testing.assert_array_equal(copy[name], original[name])
