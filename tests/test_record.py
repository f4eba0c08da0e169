"""The recorder and `dpl record`: scripted and interactive sessions, appending, refusals, signals, SIGKILL."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from dpl_data.cli import main
from dpl_data.dataset import Dataset
from dpl_data.episode_reader import read_episode
from teleop.devices import make_device
from teleop.devices.device import Device, Event
from teleop.devices.script import ScriptDevice
from teleop.recorder import RecordConfig, RecorderError, positions_from_text, record
from tests.conftest import tree_hashes

HANDOVER_JOINTS = ["s0", "s1", "e0", "e1", "w0", "w1", "w2"]


def test_script_is_a_registered_device_that_no_person_drives() -> None:
    device = make_device("script")
    assert isinstance(device, ScriptDevice) and not device.interactive


def test_positions_text_gives_labels_and_free_values() -> None:
    assert positions_from_text("A,C,E") == ("A", "C", "E")
    assert positions_from_text("1, 3") == ("1", "3")
    assert positions_from_text("0.05,-0.1") == (0.05, -0.1)
    with pytest.raises(RecorderError, match="empty entry"):
        positions_from_text("A,,E")


def test_a_scripted_session_writes_successful_episodes_with_every_stream(tmp_path: Path, handover) -> None:
    config = RecordConfig(task="handover", dataset_dir=tmp_path / "ds", episodes=3, seed=5)
    report = record(config, make_device("script"), scene=handover)
    assert len(report.saved) == 3 and report.successes == 3 and report.episodes_in_dataset == 3
    assert report.lateness is None  # a script runs as fast as it can
    dataset = Dataset(tmp_path / "ds")
    assert (dataset.task, dataset.rate_hz) == ("handover", 50.0)
    for k, entry in enumerate(dataset.episodes):
        with dataset.open_episode(entry) as episode:
            attrs = episode.attrs
            assert attrs["position"] == "123"[k] and attrs["seed"] == 5 + k and attrs["device"] == "script"
            assert attrs["success"] and json.loads(attrs["scene"])["seed"] == 5 + k
            assert {"action/joints", "action/ee_pos", "action/gripper", "obs/images/scene"} <= set(episode.streams)
            assert episode.streams["obs/joints"].names == HANDOVER_JOINTS
            assert episode.streams["action/joints"].names == HANDOVER_JOINTS
            np.testing.assert_allclose(episode["time"], np.arange(episode.length) / 50.0)
            assert 120 <= episode.length <= 140  # the expert's demonstration at 50 Hz
            assert episode.stream_attrs("obs/images/scene")["fovy"] > 0


def test_recording_again_appends_new_trials_and_leaves_finished_episodes_untouched(tmp_path: Path, handover) -> None:
    config = RecordConfig(task="handover", dataset_dir=tmp_path / "ds", episodes=2, episode_time_s=0.3, images=False)
    record(config, make_device("script"), scene=handover)
    before = tree_hashes(tmp_path / "ds" / "episodes")
    report = record(config, make_device("script"), scene=handover)
    assert report.episodes_in_dataset == 4
    after = tree_hashes(tmp_path / "ds" / "episodes")
    assert {path: after[path] for path in before} == before
    seeds = [entry["seed"] for entry in Dataset(tmp_path / "ds").episodes]
    assert seeds == [0, 1, 2, 3]  # appended episodes are new trials, not repeats


class FakeViewer:
    """The viewer's interface (teleop/viewer.py): show() draws and returns the keys pressed."""

    def __init__(self, keys: list[tuple[tuple[int, str, int], Event]]) -> None:
        self.keys, self.states = keys, []

    def show(self, obs, hud) -> list[Event]:
        """Press the next key once the HUD shows (episode, state, frame)."""
        assert hud.device == "fake" and hud.episodes == 3
        if not self.states or self.states[-1] != (hud.episode, hud.state):
            self.states.append((hud.episode, hud.state))
        if self.keys and self.keys[0][0] == (hud.episode, hud.state, hud.frame):
            return [self.keys.pop(0)[1]]
        return []

    def close(self) -> None:
        pass


class FakeLive:
    def __init__(self) -> None:
        self.specs, self.published = None, []

    def start(self, streams) -> None:
        assert self.specs is None
        self.specs = dict(streams)

    def publish(self, obs, t: float) -> None:
        self.published.append((t, sorted(obs)))


class HoldingDevice(Device):
    """A person who holds still: never a command, so the robot keeps its reset pose."""

    name = "fake"
    interactive = True

    def connect(self, scene, rate_hz: float) -> None:
        self.rate_hz = rate_hz

    def read(self, obs):
        return None


def test_a_person_starts_saves_rerecords_and_stops_with_keys(tmp_path: Path, handover) -> None:
    keys = [((1, "waiting", 0), Event.START), ((1, "recording", 4), Event.RERECORD),
            ((1, "waiting", 0), Event.START), ((1, "recording", 3), Event.SAVE),
            ((2, "waiting", 0), Event.START), ((3, "waiting", 0), Event.STOP)]
    viewer, live = FakeViewer(keys), FakeLive()
    config = RecordConfig(task="handover", dataset_dir=tmp_path / "ds", episodes=3, episode_time_s=0.2, images=False)
    started = time.perf_counter()
    report = record(config, HoldingDevice(), scene=handover, viewer=viewer, live=live)
    wall = time.perf_counter() - started
    assert not keys, f"keys never seen: {keys}"
    assert [p.name for p in report.saved] == ["episode_000000.h5", "episode_000001.h5"]
    assert report.discarded == 1 and report.stopped_by == "stop key"
    lengths = [entry["length"] for entry in Dataset(tmp_path / "ds").episodes]
    assert lengths == [3, 10]  # saved early after 3 frames; then the whole 0.2 s at 50 Hz
    assert (1, "discarded") in viewer.states and (2, "saved") in viewer.states
    assert report.lateness is not None and report.lateness.ticks >= 17
    # a person's session keeps wall-clock time: every tick but the first of each of the 3 stretches waits 1/50 s
    assert wall >= (4 + 3 + 10 - 3) / 50
    assert live.specs["obs/joints"]["names"] == HANDOVER_JOINTS and live.specs["obs/joints"]["unit"] == "rad"
    assert len(live.published) == 4 + 3 + 10 and "action/joints" in live.published[0][1]
    assert not list((tmp_path / "ds" / "episodes").glob(".*partial"))


def run_dpl(*args: str, env_extra: dict[str, str] | None = None) -> subprocess.Popen:
    env = {**os.environ, "DISPLAY": "", "WAYLAND_DISPLAY": "", **(env_extra or {})}
    return subprocess.Popen([sys.executable, "-c", "import sys; from dpl_data.cli import main; sys.exit(main())",
                             *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)


def wait_for(predicate, timeout: float = 60.0) -> None:
    end = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > end:
            raise AssertionError("timed out")
        time.sleep(0.05)


def partial_with_frames(episodes: Path, frames: int = 10) -> bool:
    """Whether the partial episode holds `frames` frames that repair can salvage, read as repair reads it
    (SWMR, while the writer is still writing). Its file size is no proxy: a fresh file passes 20 kB before
    its first flush, which made this test fail under load."""
    from dpl_data.repair import _consistent_prefix, _open_partial

    partials = list(episodes.glob(".*.h5.partial"))
    if not partials:
        return False
    try:
        file = _open_partial(partials[0])
        if file is None:
            return False
        with file:
            return _consistent_prefix(file)[0] >= frames
    except OSError:  # caught mid-flush: ask again
        return False


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_sigterm_or_ctrl_c_discards_the_episode_in_progress_and_keeps_the_finished_ones(tmp_path: Path,
                                                                                       sig: signal.Signals) -> None:
    root = tmp_path / "ds"
    child = run_dpl("record", "--task", "handover", "--episodes", "5", "--episode-time", "0.8", "--realtime",
                    "--out", str(root))
    wait_for(lambda: (root / "episodes" / "episode_000000.h5").exists()
             and bool(list((root / "episodes").glob(".*.h5.partial"))))
    child.send_signal(sig)
    out, err = child.communicate(timeout=30)
    assert child.returncode == 0, err
    assert f"stopped by {sig.name}: the episode in progress was discarded" in out
    assert "missed deadlines" in out  # the real-time report
    assert not list((root / "episodes").glob(".*partial"))
    dataset = Dataset(root)
    assert [entry["length"] for entry in dataset.episodes] == [40] * len(dataset.episodes)


def test_sigkill_leaves_one_partial_that_repair_salvages_then_recording_appends(tmp_path: Path) -> None:
    root = tmp_path / "data" / "handover"
    env = {"DPL_DATA": str(tmp_path / "data")}
    child = run_dpl("record", "--task", "handover", "--episodes", "5", "--episode-time", "1.6", "--realtime",
                    env_extra=env)
    wait_for(lambda: (root / "episodes" / "episode_000000.h5").exists())
    first = tree_hashes(root / "episodes" / "episode_000000.h5")
    wait_for(lambda: partial_with_frames(root / "episodes"))  # the writer flushes at least once a second
    child.kill()
    child.communicate(timeout=30)
    partials = list((root / "episodes").glob(".*.h5.partial"))
    assert len(partials) == 1
    assert tree_hashes(root / "episodes" / "episode_000000.h5") == first

    refused = run_dpl("record", "--task", "handover", env_extra=env)
    _, err = refused.communicate(timeout=60)
    assert refused.returncode == 2 and err.count("\n") == 1 and "dpl repair" in err

    assert main(["repair", str(root)]) == 0
    salvaged = sorted(p.name for p in (root / "episodes").glob("episode_*.h5"))
    assert len(salvaged) == 2 and not list((root / "episodes").glob(".*partial"))
    with read_episode(root / "episodes" / salvaged[1]) as episode:
        assert episode.length >= 10 and not episode.attrs["success"]  # the frames flushed before the kill

    again = run_dpl("record", "--task", "handover", "--episodes", "1", "--episode-time", "0.2", env_extra=env)
    out, err = again.communicate(timeout=60)
    assert again.returncode == 0, err
    assert "device auto: script" in err and "no display: recording headless" in err  # no display, no joystick
    assert len(Dataset(root).episodes) == 3 and tree_hashes(root / "episodes" / "episode_000000.h5") == first


@pytest.mark.parametrize("args, message", [
    (["--task", "kitchen"], "unknown task 'kitchen'"),
    (["--task", "handover", "--positions", "1,9"], "unknown position '9'"),
    (["--task", "handover", "--episodes", "0"], "--episodes must be >= 1"),
    (["--task", "handover", "--hz", "-5"], "--hz must be > 0"),
    (["--task", "handover", "--device", "telepathy"], "unknown device 'telepathy'"),
])
def test_bad_options_are_one_line_and_write_nothing(tmp_path: Path, capsys, args, message: str) -> None:
    out = tmp_path / "ds"
    assert main(["record", *args, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err
    assert not out.exists()


def test_another_task_or_rate_is_refused_and_the_dataset_is_unchanged(tmp_path: Path, capsys, handover) -> None:
    root = tmp_path / "ds"
    record(RecordConfig(task="handover", dataset_dir=root, episodes=1, episode_time_s=0.1, images=False),
           make_device("script"), scene=handover)
    before = tree_hashes(root)
    assert main(["record", "--task", "towel", "--out", str(root)]) == 2
    assert "holds task 'handover', not 'towel'" in capsys.readouterr().err
    assert main(["record", "--task", "handover", "--hz", "20", "--out", str(root)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "recorded at 50 Hz, not 20 Hz" in err
    assert tree_hashes(root) == before


# --- slow: the acceptance run for each task -------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize("task", ["towel", "stack", "handover"])
def test_dpl_record_with_the_script_writes_three_successful_episodes(tmp_path: Path, capsys, task: str) -> None:
    root = tmp_path / task
    assert main(["record", "--task", task, "--device", "script", "--episodes", "3", "--headless",
                 "--out", str(root)]) == 0
    assert "3 successful" in capsys.readouterr().out
    dataset = Dataset(root)
    assert len(dataset.episodes) == 3 and all(entry["success"] for entry in dataset.episodes)
    assert {"action/joints", "action/ee_pos", "action/gripper"} <= set(dataset.manifest["streams"])


def test_a_recording_with_other_streams_is_refused_before_its_episode_file_exists(tmp_path: Path, handover) -> None:
    root = tmp_path / "ds"
    config = RecordConfig(task="handover", dataset_dir=root, episodes=1, episode_time_s=0.1, images=False)
    record(config, make_device("script"), scene=handover)
    before = tree_hashes(root)
    with_images = RecordConfig(task="handover", dataset_dir=root, episodes=1, episode_time_s=0.1, images=True)
    with pytest.raises(RecorderError, match=r"other streams .*obs/images/scene"):
        record(with_images, make_device("script"), scene=handover)
    assert tree_hashes(root) == before


def test_the_reset_time_pauses_between_episodes_with_the_viewer_live(tmp_path: Path, handover) -> None:
    shown: list[str] = []

    class CountingViewer:
        def show(self, obs, hud):
            shown.append(hud.state)
            return []

    config = RecordConfig(task="handover", dataset_dir=tmp_path / "ds", episodes=2, episode_time_s=0.04,
                          reset_time_s=0.4, images=False)
    report = record(config, make_device("script"), scene=handover, viewer=CountingViewer())
    assert len(report.saved) == 2 and report.wall_s >= 0.4
    assert shown.count("saved") >= 5  # the pause keeps drawing at the tick rate (about 20 times), not once
