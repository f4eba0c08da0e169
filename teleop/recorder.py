"""The recorder: a device drives a scene at a fixed rate, and every kept episode becomes a dataset episode.

`record(config, device)` is the library function behind `dpl record`: it
never parses argv or prints; it reports through a `progress` callback that
receives a `Status` (the viewer's HUD fields). The frames come from the one
scene loop (`teleop.scenes.rollout.episode_frames`), so a recorded episode
holds exactly what tests and benches see: observation at k / rate plus the
command sent right after it, with every `action/*` stream.

Timing: with a person at the controls (`device.interactive`) or
`realtime=True`, tick k waits for its wall-clock deadline (`RateClock`) and
the report gives missed deadlines and lateness; a script otherwise runs as
fast as it can. A person starts each episode (START); SAVE ends it early and
keeps it, RERECORD drops it and records that position again, STOP drops the
episode in progress and ends the session.

Interruptions: SIGINT (Ctrl-C) and SIGTERM discard the episode in progress
(an unfinished demonstration is not data) and end the session; finished
episodes are untouched. A SIGKILL leaves that episode's `.partial`, flushed at
least once a second while frames arrive, for `dpl repair`. Any other error
keeps the `.partial` as well.
"""

from __future__ import annotations

import signal
import time
from collections.abc import Callable, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from dpl_data.dataset import Dataset
from dpl_data.episode_writer import EpisodeWriter
from teleop.devices.device import Device, Event
from teleop.rate_clock import Lateness, RateClock
from teleop.recording_target import RecorderError, check_streams, open_dataset, stream_specs
from teleop.scenes import make_scene
from teleop.scenes.rollout import Frame, episode_frames
from teleop.scenes.scene import Scene


@dataclass(frozen=True)
class RecordConfig:
    """What to record. Times in seconds, rates in Hz.

    positions: cycled over the episodes; empty = the paper's training positions.
    rate_hz: None = the scene's demonstration rate. episode_time_s: None = the
    expert's demonstration length for that trial. reset_time_s: wall-clock pause
    after each episode (a person gets ready). seed: episode k of the dataset
    gets seed + k, so appended episodes are new trials.
    """

    task: str
    dataset_dir: Path
    episodes: int = 3
    positions: tuple[str | float, ...] = ()
    seed: int = 0
    rate_hz: float | None = None
    episode_time_s: float | None = None
    reset_time_s: float = 0.0
    realtime: bool = False
    images: bool = True
    scene_params: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.episodes < 1:
            raise RecorderError(f"--episodes must be >= 1, got {self.episodes}")
        for label, value in (("--hz", self.rate_hz), ("--episode-time", self.episode_time_s)):
            if value is not None and not (np.isfinite(value) and value > 0):
                raise RecorderError(f"{label} must be > 0, got {value}")
        if not (np.isfinite(self.reset_time_s) and self.reset_time_s >= 0):
            raise RecorderError(f"--reset-time must be >= 0, got {self.reset_time_s}")


@dataclass
class Status:
    """Where the session stands; the viewer draws it as its HUD (the fields of teleop.viewer.Hud)."""

    episode: int  # 1-based, in this session
    episodes: int
    time_s: float  # episode time
    state: str  # "waiting" | "recording" | "saved" | "discarded" | "stopped"
    device: str
    missed_deadlines: int
    successes: int
    frame: int = 0
    frames: int = 0
    saved: int = 0  # episodes kept so far in this session


@dataclass
class RecordReport:
    """What a session did."""

    dataset: Path
    saved: list[Path] = field(default_factory=list)
    successes: int = 0
    discarded: int = 0
    stopped_by: str = ""  # "", "SIGINT", "SIGTERM" or "stop key"
    lateness: Lateness | None = None
    wall_s: float = 0.0
    episodes_in_dataset: int = 0


class ViewerLike(Protocol):
    def show(self, obs: Mapping[str, np.ndarray], hud: Any) -> list[Event]: ...


class LiveLike(Protocol):
    def start(self, streams: Mapping[str, dict]) -> None: ...
    def publish(self, obs: Mapping[str, np.ndarray], t: float) -> None: ...


@contextmanager
def _signals_stop(stop: dict[str, str]):
    """While recording, SIGINT and SIGTERM ask the loop to stop (it discards the episode in progress)."""
    previous = {}

    def handler(signum: int, _frame: object) -> None:
        stop["by"] = signal.Signals(signum).name

    try:
        for sig in (signal.SIGINT, signal.SIGTERM):
            previous[sig] = signal.signal(sig, handler)
    except ValueError:  # not the main thread: leave signals alone
        pass
    try:
        yield
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)


class _Session:
    """One recording session's state; `record` drives it."""

    def __init__(self, config: RecordConfig, device: Device, scene: Scene, dataset: Dataset, rate_hz: float,
                 viewer: ViewerLike | None, live: LiveLike | None, progress: Callable[[Status], None] | None) -> None:
        self.config, self.device, self.scene, self.dataset = config, device, scene, dataset
        self.rate_hz = rate_hz
        self.viewer, self.live, self.progress = viewer, live, progress
        self.paced = device.interactive or config.realtime
        self.clock = RateClock(rate_hz)
        self.stop: dict[str, str] = {}
        self.report = RecordReport(dataset.root)
        self.status = Status(1, config.episodes, 0.0, "waiting", device.name, 0, 0)
        self._live_started = False

    def events(self, obs: Mapping[str, np.ndarray]) -> list[Event]:
        """The device's events and the viewer's (which also draws the frame and the HUD)."""
        self.status.missed_deadlines = self.clock.missed
        events = list(self.device.events())
        if self.viewer is not None:
            events += list(self.viewer.show(obs, self.status))
        if self.progress is not None:
            self.progress(self.status)
        return events

    def set_state(self, state: str, obs: Mapping[str, np.ndarray]) -> list[Event]:
        self.status.state = state
        return self.events(obs)

    def wait_for_start(self, obs: Mapping[str, np.ndarray]) -> bool:
        """A person starts each episode with START; False when STOP or a signal ends the session instead."""
        self.status.state = "waiting"
        while not self.stop:
            events = self.events(obs)
            if Event.STOP in events:
                self.stop["by"] = "stop key"
            elif Event.START in events:
                return True
            time.sleep(self.clock.period)
        return False

    def pause(self, obs: Mapping[str, np.ndarray]) -> None:
        """The reset time between episodes: the viewer stays live, STOP and signals still count."""
        end = time.perf_counter() + self.config.reset_time_s
        while not self.stop and time.perf_counter() < end:
            if Event.STOP in self.events(obs):
                self.stop["by"] = "stop key"
            time.sleep(min(self.clock.period, max(end - time.perf_counter(), 0.0)))

    def episode(self, position: str | float) -> str:
        """Record one episode; returns "saved", "rerecord" or "stopped"."""
        config, scene = self.config, self.scene
        index = self.dataset.next_index()
        seed = config.seed + index
        obs = scene.reset(position, seed, images=config.images)
        self.status.frame, self.status.frames, self.status.time_s = 0, 0, 0.0
        self.device.begin_episode(obs)
        if self.device.interactive and not self.wait_for_start(obs):
            return "stopped"
        if self.stop:
            return "stopped"
        seconds = config.episode_time_s or getattr(self.device, "episode_time_s", None) or scene.expert().duration_s
        frames = max(1, int(round(seconds * self.rate_hz)))
        self.status.frames, self.status.state = frames, "recording"

        def controller(observation: Mapping[str, np.ndarray], t: float):
            if self.paced:
                self.clock.wait(int(round(t * self.rate_hz)))
            return self.device.read(observation)

        self.clock.restart()
        writer: EpisodeWriter | None = None
        outcome = "saved"
        try:
            for frame in episode_frames(scene, controller, obs, rate_hz=self.rate_hz, frames=frames,
                                        images=config.images):
                if writer is None:
                    writer = self._open_writer(frame, position, seed)
                writer.append(frame.streams, time=frame.time)
                if self.live is not None:
                    self.live.publish(frame.streams, frame.time)
                self.status.frame, self.status.time_s = frame.index + 1, frame.time
                events = self.events(frame.obs)
                if self.stop or Event.STOP in events:
                    self.stop.setdefault("by", "stop key")
                    outcome = "stopped"
                    break
                if Event.RERECORD in events:
                    outcome = "rerecord"
                    break
                if Event.SAVE in events:
                    break
        except BaseException:
            if writer is not None:
                writer.close()  # keeps the flushed .partial for `dpl repair`
            raise
        if outcome != "saved":
            writer.discard()
            self.report.discarded += 1
            self.set_state("discarded", obs)
            return outcome
        success = bool(scene.success())
        path = writer.finish(success=success)
        self.report.saved.append(path)
        self.report.successes += success
        self.status.successes, self.status.saved = self.report.successes, len(self.report.saved)
        self.set_state("saved", self.final_obs())
        return "saved"

    def final_obs(self) -> dict[str, np.ndarray]:
        """The scene after an episode, for the HUD: rendered only when a viewer will show it."""
        return self.scene.observe(images=self.config.images and self.viewer is not None)

    def _open_writer(self, frame: Frame, position: str | float, seed: int) -> EpisodeWriter:
        scene = self.scene
        check_streams(self.dataset, frame.streams)
        if self.live is not None and not self._live_started:
            self.live.start(stream_specs(scene, {"time": np.float64(0.0), **frame.streams}))
            self._live_started = True
        attrs = {"position": scene.position_label, "position_value": scene.position_value, "seed": seed,
                 "device": self.device.name, "source": "record", "speed": 1.0, "scene": scene.params_json()}
        return self.dataset.new_episode(attrs, names=scene.stream_names(),
                                        camera_info={c: scene.camera_info(c) for c in scene.cameras})


def record(config: RecordConfig, device: Device, *, scene: Scene | None = None, viewer: ViewerLike | None = None,
           live: LiveLike | None = None, progress: Callable[[Status], None] | None = None) -> RecordReport:
    """Record `config.episodes` kept episodes with `device` into `config.dataset_dir` (appending).

    scene: an already built scene of the task (default: built here, closed at the end).
    viewer, live: optional collaborators (None = none); `viewer.show(obs, status)` returns key events.
    """
    own_scene = scene is None
    scene = make_scene(config.task, **config.scene_params) if scene is None else scene
    try:
        rate_hz = float(config.rate_hz or scene.default_rate_hz)
        positions = tuple(config.positions) or scene.training_positions
        dataset = open_dataset(config, scene)  # bad options are refused before anything is written
        session = _Session(config, device, scene, dataset, rate_hz, viewer, live, progress)
        started = time.perf_counter()
        device.connect(scene, rate_hz)
        try:
            with _signals_stop(session.stop):
                k = 0
                while k < config.episodes and not session.stop:
                    session.status.episode = k + 1
                    outcome = session.episode(positions[k % len(positions)])
                    if outcome == "saved":
                        k += 1
                        if k < config.episodes and config.reset_time_s > 0:
                            session.pause(session.final_obs())
                    elif outcome == "stopped":
                        break
        finally:
            device.close()
        if session.stop:
            session.status.state = "stopped"
            if progress is not None:
                progress(session.status)
        report = session.report
        report.stopped_by = session.stop.get("by", "")
        report.lateness = session.clock.lateness() if session.paced else None
        report.wall_s = time.perf_counter() - started
        report.episodes_in_dataset = len(Dataset(dataset.root).episodes)
        return report
    finally:
        if own_scene:
            scene.close()


def positions_from_text(text: str) -> tuple[str | float, ...]:
    """'A,C,E' -> ('A', 'C', 'E'); numbers become free positions [m] ('0.05' -> 0.05)."""
    out: list[str | float] = []
    for item in (part.strip() for part in text.split(",")):
        if not item:
            raise RecorderError(f"--positions: empty entry in {text!r}; give labels like A,C,E")
        try:
            out.append(float(item) if item[0] in "+-.0123456789" and not item.isdigit() else item)
        except ValueError:
            out.append(item)
    return tuple(out)

