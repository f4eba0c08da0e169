"""`dpl train ssarnn`: Stochastic SARNN (paper 001) with the flags of its Table I and every loss weight.

`--model N` picks a row of Table I (1 = SARNN, mono, no variance ... 6 = the
proposed model, the default); `--camera`, `--variance/--no-variance` and
`--disparity/--no-disparity` given as well override that row. The command
registers itself on `dpl train`'s app; train/cli.py imports this module.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from dpl_data.data_root import data_root
from train.cli import (
    BatchOpt,
    DataOpt,
    DeviceOpt,
    EmaOpt,
    EpochsOpt,
    EveryOpt,
    LrOpt,
    OutOpt,
    PrecisionOpt,
    QuickOpt,
    ResumeOpt,
    ScheduleOpt,
    SeedOpt,
    ThreadsOpt,
    app,
    run_training,
)
from train.errors import TrainError

# paper 001, Table I: model -> (camera, variance prediction, disparity constraint); model 1 is SARNN
TABLE_I = {1: ("mono", False, False), 2: ("mono", True, False), 3: ("stereo", False, False),
           4: ("stereo", True, False), 5: ("stereo", False, True), 6: ("stereo", True, True)}



def resolve_table_row(model: int, camera: str | None, variance: bool | None,
                      disparity: bool | None) -> dict[str, object]:
    """The config keys of Table I's row `model`, with the flags that were given on top."""
    if model not in TABLE_I:
        raise TrainError(f"--model must be one of 1..6 (paper 001, Table I), got {model}")
    row_camera, row_variance, row_disparity = TABLE_I[model]
    camera = row_camera if camera is None else camera
    if camera not in ("mono", "stereo"):
        raise TrainError(f"--camera must be mono or stereo, got {camera!r}")
    disparity = (row_disparity and camera == "stereo") if disparity is None else disparity
    return {"camera": camera, "variance": row_variance if variance is None else variance, "disparity": disparity}


def _say_overlap_source(data: Path | None, overlap_px: int | None) -> None:
    """One line on stderr when the dataset has no calibrated overlap and the paper's 41 columns stand in."""
    manifest = (data if data is not None else data_root() / "towel") / "dataset.json"
    if overlap_px is not None or not manifest.is_file():
        return
    try:
        stereo = json.loads(manifest.read_text()).get("stereo") or {}
    except (OSError, ValueError):
        return  # the trainer reports an unreadable manifest itself
    if stereo.get("overlap_px") is None:
        typer.echo(f"{manifest}: no stereo.overlap_px (run `dpl calibrate-stereo`); using paper 001's 41 columns",
                   err=True)


@app.command()
def ssarnn(data: DataOpt = None, epochs: EpochsOpt = None, quick: QuickOpt = False, out: OutOpt = None,
           resume: ResumeOpt = False, batch_size: BatchOpt = None, lr: LrOpt = None, seed: SeedOpt = 0,
           checkpoint_every: EveryOpt = 50, device: DeviceOpt = "auto", threads: ThreadsOpt = None,
           precision: PrecisionOpt = "fp32", ema: EmaOpt = 0.0, lr_schedule: ScheduleOpt = "constant",
           compile_parts: Annotated[bool, typer.Option(
               "--compile", help="the CNNs through torch.compile (2-core CPU: 0.98-1.36x the frames/s)")] = False,
           model: Annotated[int, typer.Option("--model", help="paper 001 Table I row: 1 SARNN (mono) .. "
                                                               "6 proposed (stereo, variance, disparity)")] = 6,
           camera: Annotated[str | None, typer.Option("--camera", help="mono | stereo (default: the row's)")] = None,
           variance: Annotated[bool | None, typer.Option("--variance/--no-variance",
                                                         help="predict joint variance, Gaussian NLL (eq. 4)")] = None,
           disparity: Annotated[bool | None, typer.Option("--disparity/--no-disparity",
                                                          help="stereo disparity losses (eq. 6-11)")] = None,
           overlap_px: Annotated[int | None, typer.Option(
               "--overlap-px", help="overlap columns (default: the manifest's stereo.overlap_px, else 41)")] = None,
           points: Annotated[int, typer.Option("--points", help="attention points per image")] = 5,
           alpha_image: Annotated[float, typer.Option("--alpha-image", help="alpha_I, image MSE (eq. 1)")] = 0.1,
           alpha_point: Annotated[float, typer.Option("--alpha-point", help="alpha_P, points (eq. 2-3)")] = 0.1,
           alpha_joint: Annotated[float, typer.Option("--alpha-joint", help="alpha_J, joints (eq. 4)")] = 1.0,
           alpha_x: Annotated[float, typer.Option("--alpha-x", help="alpha_x, disparity in x (eq. 8-9)")] = 0.1,
           alpha_y: Annotated[float, typer.Option("--alpha-y", help="alpha_y, disparity in y (eq. 6-7)")] = 0.1,
           image_noise: Annotated[float, typer.Option("--image-noise",
                                                      help="input image noise std, 0..255 pixel units")] = 0.0,
           joint_noise: Annotated[float, typer.Option("--joint-noise",
                                                      help="input joint noise std, normalized units")] = 0.0,
           ) -> None:
    """Stochastic SARNN (paper 001) on a towel dataset: stereo attention, variance prediction, disparity loss."""
    values = resolve_table_row(model, camera, variance, disparity)
    if values["camera"] == "stereo":
        _say_overlap_source(data, overlap_px)
    values.update(overlap_px=overlap_px, points=points, alpha_image=alpha_image, alpha_point=alpha_point,
                  alpha_joint=alpha_joint, alpha_x=alpha_x, alpha_y=alpha_y, image_noise=image_noise,
                  joint_noise=joint_noise)
    run_training("ssarnn", values, data, epochs, quick, out, resume, batch_size, lr, seed, checkpoint_every, device,
                 threads, precision, compile_parts, ema, lr_schedule)
