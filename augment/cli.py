"""`dpl augment` and `dpl calibrate-stereo`: thin Typer commands over augment.job and augment.stereo.

Each is a one-command Typer app, registered as an entry point in the group
`dpl.commands`, so `dpl augment --speeds 0.5,1.5` runs it directly.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

from augment.job import augment_dataset, default_output
from augment.options import AugmentOptions, parse_speeds
from augment.stereo import DEFAULT_MAX_VERTICAL_PX, DEFAULT_SAMPLE_FRAMES, calibrate_stereo, store_stereo
from dpl_data.data_root import dataset_or_latest
from dpl_data.dataset import open_dataset

augment_app = typer.Typer(add_completion=False, pretty_exceptions_enable=False)
calibrate_stereo_app = typer.Typer(add_completion=False, pretty_exceptions_enable=False)

DatasetArgument = Annotated[Path | None, typer.Argument(help="a dataset directory (default: the one written last "
                                                             "under ./data or $DPL_DATA)")]


def _announce(path: Path, picked: bool) -> None:
    if picked:
        typer.echo(f"dataset: {path} (the one written last under the data root)")


@augment_app.command()
def augment(
    dataset: DatasetArgument = None,
    speeds: Annotated[str | None, typer.Option(help="speed factors, e.g. 0.5,1.5 (paper 002: "
                                                    "0.5,0.75,1.0,1.25,1.5)")] = None,
    time_warp: Annotated[int, typer.Option("--time-warp", help="random smooth time warps per episode")] = 0,
    min_speed: Annotated[float, typer.Option(help="slowest local speed of a time warp")] = 0.5,
    max_speed: Annotated[float, typer.Option(help="fastest local speed of a time warp")] = 1.5,
    seed: Annotated[int, typer.Option(help="seed of the time warps")] = 0,
    filter_sigma: Annotated[float | None, typer.Option(help="Gaussian filter sigma in seconds over the "
                                                            "continuous streams")] = None,
    image_blend: Annotated[bool, typer.Option("--image-blend", help="blend neighbouring frames "
                                                                    "instead of taking the nearest")] = False,
    no_original: Annotated[bool, typer.Option("--no-original", help="leave the originals out")] = False,
    out: Annotated[Path | None, typer.Option(help="output dataset (default: <dataset>-aug beside it)")] = None,
    workers: Annotated[int, typer.Option(help="worker processes")] = 1,
) -> None:
    """Resample every episode to each speed (and random time warps) into a new dataset."""
    path, picked = dataset_or_latest(dataset)
    options = AugmentOptions(speeds=parse_speeds(speeds) if speeds is not None else (), time_warps=time_warp,
                             min_speed=min_speed, max_speed=max_speed, seed=seed, filter_sigma_s=filter_sigma,
                             image_blend=image_blend, include_original=not no_original, workers=workers)
    source = open_dataset(path)
    _announce(path, picked)
    target = out if out is not None else default_output(source.root)
    columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn())
    with Progress(*columns, transient=True, console=Console(stderr=True), disable=not sys.stderr.isatty()) as bar:
        task = bar.add_task(f"augmenting {source.root.name}", total=None)
        report = augment_dataset(source, target, options,
                                 progress=lambda done, total: bar.update(task, completed=done, total=total))
    typer.echo(f"wrote {report.out}: {report.originals} original and {report.derived} derived episodes, "
               f"{report.frames} frames")


@calibrate_stereo_app.command(name="calibrate-stereo")
def calibrate(
    dataset: DatasetArgument = None,
    left: Annotated[str, typer.Option(help="left camera")] = "left",
    right: Annotated[str, typer.Option(help="right camera")] = "right",
    frames: Annotated[int, typer.Option(help="frames sampled over the episodes")] = DEFAULT_SAMPLE_FRAMES,
    max_vertical: Annotated[int, typer.Option(help="largest vertical offset searched, in px")] =
        DEFAULT_MAX_VERTICAL_PX,
) -> None:
    """Find the columns the stereo cameras share (paper 001, Fig. 2) and store them in the manifest."""
    path, picked = dataset_or_latest(dataset)
    source = open_dataset(path)
    _announce(path, picked)
    calibration = calibrate_stereo(source, left, right, frames, max_vertical_px=max_vertical)
    store_stereo(source, calibration)
    typer.echo(f"stereo {left}/{right}: overlap {calibration.overlap_px} of {calibration.width_px} columns "
               f"(spread {calibration.spread_px:.2f} px, {calibration.min_overlap_px}..{calibration.max_overlap_px}), "
               f"vertical offset {calibration.vertical_offset_px} px, over {calibration.frames} frames; "
               f"stored in {source.root / 'dataset.json'}")
