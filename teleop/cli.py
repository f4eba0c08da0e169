"""`dpl record`: the thin Typer command over `teleop.recorder.record`.

It parses options into a `RecordConfig`, picks the device, the data root and
whether a window can open, and draws a rich progress bar from the recorder's
callback. The viewer and the live stream are imported only when asked for.
"""

from __future__ import annotations

import importlib
import sys
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from dpl_data.data_root import data_root
from dpl_data.errors import DplError
from teleop.devices.auto import choose_device, display_available
from teleop.recorder import RecordConfig, Status, positions_from_text, record
from teleop.recording_target import RecorderError, preflight

app = typer.Typer(add_completion=False, pretty_exceptions_enable=False)
TASKS = ("towel", "stack", "handover")


def _optional(module: str, what: str) -> Any:
    """Import a collaborator module only when asked for; its absence is one line."""
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise DplError(f"{what} needs {module}, which is not installed here ({exc}); run without it") from exc


def _build_device(name: str, **options: Any) -> Any:
    """The device with the options given on the command line; one it does not take is refused in one line."""
    from teleop.devices import make_device

    given = {key: value for key, value in options.items() if value is not None}
    try:
        return make_device(name, **given)
    except TypeError as exc:  # an option the device's constructor does not take
        raise RecorderError(f"the {name} device takes none of {', '.join('--' + k for k in given)} ({exc})") from exc


@app.command()
def record_command(
    task: Annotated[str, typer.Option("--task", help="towel | stack | handover")],
    device: Annotated[str, typer.Option(help="auto | keyboard | joystick | leader | script")] = "auto",
    episodes: Annotated[int, typer.Option(help="episodes to keep")] = 3,
    positions: Annotated[str | None, typer.Option(help="cycled, e.g. A,C,E (default: the paper's "
                                                       "training positions)")] = None,
    hz: Annotated[float | None, typer.Option("--hz", help="command rate (default: the task's "
                                                          "demonstration rate)")] = None,
    out: Annotated[Path | None, typer.Option(help="dataset directory (default: $DPL_DATA/TASK or "
                                                  "./data/TASK)")] = None,
    seed: Annotated[int, typer.Option(help="episode k of the dataset gets seed + k")] = 0,
    episode_time: Annotated[float | None, typer.Option(help="seconds per episode (default: the "
                                                            "expert's demonstration)")] = None,
    reset_time: Annotated[float, typer.Option(help="seconds of pause after each episode")] = 0.0,
    headless: Annotated[bool, typer.Option(help="no window")] = False,
    realtime: Annotated[bool, typer.Option(help="pace a script at wall-clock rate too")] = False,
    live: Annotated[bool, typer.Option(help="stream cameras and joints to Foxglove while recording")] = False,
    port: Annotated[str | None, typer.Option(help="the leader arm's serial port")] = None,
    mapping: Annotated[Path | None, typer.Option(help="keyboard or joystick mapping file (TOML)")] = None,
    calibration: Annotated[Path | None, typer.Option(help="the leader arm's calibration file (JSON)")] = None,
) -> None:
    """Record demonstrations into a dataset (appends to an existing one of the same task and rate)."""
    if task not in TASKS:
        raise RecorderError(f"unknown task {task!r}; tasks: {', '.join(TASKS)}")
    config = RecordConfig(task=task, dataset_dir=out or data_root() / task, episodes=episodes,
                          positions=positions_from_text(positions) if positions else (), seed=seed, rate_hz=hz,
                          episode_time_s=episode_time, reset_time_s=reset_time, realtime=realtime)
    from teleop.scenes import make_scene

    err = Console(stderr=True, highlight=False)
    scene = make_scene(task)
    chosen = viewer = stream = None
    try:
        preflight(config, scene)  # bad options end here, in one line, before anything is written or said
        if device == "auto":
            device, reason = choose_device()
            err.print(f"device auto: {device} ({reason})")
        chosen = _build_device(device, port=port, mapping=mapping, calibration=calibration)
        if not headless and not display_available():
            err.print("no display: recording headless")
            headless = True
        if not headless:
            viewer = _optional("teleop.viewer", "the viewer window").Viewer(scene, tuple(scene.cameras))
        if live:
            stream = _optional("teleop.live", "--live").LiveStream()
        with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                      console=err, transient=True, disable=not sys.stderr.isatty()) as bar:
            total = bar.add_task("", total=config.episodes)

            def progress(status: Status) -> None:
                bar.update(total, completed=status.saved,
                           description=f"episode {status.episode}/{status.episodes} {status.state} "
                                       f"frame {status.frame}/{status.frames}, {status.successes} successful")

            report = record(config, chosen, scene=scene, viewer=viewer, live=stream, progress=progress)
    finally:
        for part in (viewer, stream, chosen):  # a device's close is safe twice (the recorder closes it too)
            if part is not None:
                part.close()
        scene.close()
    saved = len(report.saved)
    typer.echo(f"recorded {saved} episode{'s' * (saved != 1)} ({report.successes} successful, "
               f"{report.discarded} discarded) into {report.dataset}: {report.episodes_in_dataset} in the dataset, "
               f"{report.wall_s:.1f} s")
    if report.lateness is not None:
        typer.echo(f"timing at {config.rate_hz or scene.default_rate_hz:g} Hz: {report.lateness.line()}")
    if report.stopped_by:
        typer.echo(f"stopped by {report.stopped_by}: the episode in progress was discarded")
