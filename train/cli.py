"""`dpl train MODEL`: parse options into a model config and TrainOptions, run the trainer, show progress.

`dpl train qdm` with no other argument trains on the model's task dataset
(`data/stack`, or `$DPL_DATA/stack`) into `runs/qdm-<timestamp>/`. Also runs as
`python -m train MODEL ...`, which is what `torchrun --nproc-per-node 2 -m train`
starts for data-parallel training.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Annotated, Any

import typer

from dpl_data.data_root import data_root, runs_root
from train.errors import TrainError

app = typer.Typer(help="Train a model (qdm, lstm, ...) on a dataset into a run directory.",
                  no_args_is_help=True, add_completion=False, pretty_exceptions_enable=False)

@app.callback()
def models() -> None:
    """One command per model; each takes the same training options and its own model flags."""


DataOpt = Annotated[Path | None, typer.Option("--data", help="dataset directory (default: data/<task>)")]
EpochsOpt = Annotated[int | None, typer.Option("--epochs", help="epochs (default: the paper's)")]
QuickOpt = Annotated[bool, typer.Option("--quick", help="a short run that finishes in minutes on 2 cores")]
OutOpt = Annotated[Path | None, typer.Option("--out", help="run directory (default: runs/<model>-<timestamp>)")]
ResumeOpt = Annotated[bool, typer.Option("--resume", help="continue --out (or the latest run) from checkpoint.pt")]
BatchOpt = Annotated[int | None, typer.Option("--batch-size", help="samples per step")]
LrOpt = Annotated[float | None, typer.Option("--lr", help="Adam learning rate")]
SeedOpt = Annotated[int, typer.Option("--seed", help="initialization, shuffling and noise")]
EveryOpt = Annotated[int, typer.Option("--checkpoint-every", help="epochs between checkpoint.pt writes")]
DeviceOpt = Annotated[str, typer.Option("--device", help="auto | cpu | cuda")]
ThreadsOpt = Annotated[int | None, typer.Option("--threads", help="torch CPU threads (default: the model's)")]
PrecisionOpt = Annotated[str, typer.Option("--precision", help="fp32 | bf16 (bfloat16 autocast of the forward pass)")]
EmaOpt = Annotated[float, typer.Option("--ema", help="also keep a moving average of the weights, decay per step "
                                                     "(e.g. 0.999), as ema.pt (`dpl eval --weights ema`); 0: none")]
ScheduleOpt = Annotated[str, typer.Option("--lr-schedule", help="constant (the papers') | cosine (from --lr at "
                                                                "epoch 1 towards 0 at the last epoch)")]


def run_training(model: str, config_values: dict[str, Any], data: Path | None, epochs: int | None, quick: bool,
                 out: Path | None, resume: bool, batch_size: int | None, lr: float | None, seed: int,
                 checkpoint_every: int, device: str, threads: int | None = None, precision: str = "fp32",
                 compile_parts: bool = False, ema: float = 0.0, lr_schedule: str = "constant") -> None:
    """The shared body of every `dpl train MODEL` command."""
    from train.models import model_spec
    from train.run_dir import latest_run, new_run_path
    from train.trainer import TrainOptions, check_ema, check_lr_schedule, check_precision

    spec = model_spec(model)
    check_precision(precision)
    check_ema(ema)
    check_lr_schedule(lr_schedule)
    data = data if data is not None else data_root() / spec.task
    if not (data / "dataset.json").is_file():
        raise TrainError(f"{data}: no dataset; record one with `dpl record --task {spec.task}` "
                         f"or give --data DIR")
    if epochs is None:
        epochs = spec.quick.get("epochs", spec.epochs) if quick else spec.epochs
    if epochs < 1 or checkpoint_every < 1:
        raise TrainError(f"--epochs and --checkpoint-every must be >= 1, got {epochs} and {checkpoint_every}")
    if out is None:
        out = latest_run(runs_root(), model) if resume else new_run_path(runs_root(), model)
    if quick:  # a model's --quick may also shrink its config and raise its learning rate (ssarnn does)
        config_values = {**config_values, **spec.quick.get("config", {})}
        lr = lr or spec.quick.get("learning_rate")
    config = spec.config(**config_values)
    options = TrainOptions(data=data, out=out, epochs=epochs, batch_size=batch_size or spec.batch_size,
                           learning_rate=lr or spec.learning_rate, seed=seed, checkpoint_every=checkpoint_every,
                           device=device, resume=resume, threads=threads, precision=precision,
                           compile=compile_parts, ema=ema, lr_schedule=lr_schedule)
    if options.batch_size < 1 or not options.learning_rate > 0:
        raise TrainError(f"--batch-size must be >= 1 and --lr > 0, "
                         f"got {options.batch_size} and {options.learning_rate}")
    _train_with_progress(spec, config, options)


def _train_with_progress(spec: Any, config: Any, options: Any) -> None:
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    from train.trainer import train

    console = Console(stderr=True)
    quiet = int(os.environ.get("RANK", "0")) != 0 or not sys.stderr.isatty()
    if int(os.environ.get("RANK", "0")) == 0:  # say what runs where before the first (possibly long) epoch
        typer.echo(f"training {spec.name} on {options.data} into {options.out}: {options.epochs} epochs"
                   f"{' (resuming)' if options.resume else ''}")
    columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(),
               TextColumn("{task.fields[losses]}"))
    with Progress(*columns, console=console, disable=quiet, transient=False) as bar:
        task = bar.add_task(f"{spec.name}", total=options.epochs, losses="")

        def progress(epoch: int, total: int, row: dict[str, float]) -> None:
            shown = {k: v for k, v in row.items() if k.endswith("loss")}
            bar.update(task, completed=epoch, losses="  ".join(f"{k} {v:.4g}" for k, v in shown.items()))

        result = train(spec, config, options, progress)
    if int(os.environ.get("RANK", "0")) == 0:
        last = result.rows[-1] if result.rows else {}
        summary = "  ".join(f"{k} {v:.4g}" for k, v in last.items() if k.endswith("loss"))
        typer.echo(f"{result.run}: {result.epochs} epochs, best {result.best:.4g}; last {summary}")


@app.command()
def qdm(data: DataOpt = None, epochs: EpochsOpt = None, quick: QuickOpt = False, out: OutOpt = None,
        resume: ResumeOpt = False, batch_size: BatchOpt = None, lr: LrOpt = None, seed: SeedOpt = 0,
        checkpoint_every: EveryOpt = 50, device: DeviceOpt = "auto", threads: ThreadsOpt = None,
        precision: PrecisionOpt = "fp32", ema: EmaOpt = 0.0, lr_schedule: ScheduleOpt = "constant",
        hierarchy: Annotated[bool, typer.Option("--hierarchy/--no-hierarchy", help="ablation: one LSTM")] = True,
        softmax: Annotated[bool, typer.Option("--softmax/--no-softmax",
                                              help="ablation: regress each pose value (MSE)")] = True,
        horizon: Annotated[int, typer.Option("--horizon", help="T: steps predicted per input")] = 3,
        bins: Annotated[int, typer.Option("--bins", help="softmax transformation bins N")] = 2000,
        sigma_bins: Annotated[float, typer.Option("--sigma-bins", help="its Gaussian width, in bins")] = 4.0,
        points: Annotated[int, typer.Option("--points", help="attention points")] = 5,
        temperature: Annotated[float, typer.Option("--temperature",
                                                   help="spatial softmax temperature (smaller: sharper)")] = 0.01,
        camera: Annotated[str, typer.Option("--camera", help="camera stream")] = "head",
        pose_noise: Annotated[float, typer.Option("--pose-noise",
                                                  help="input pose noise std, normalized [0, 1] units")] = 0.0,
        image_noise: Annotated[float, typer.Option("--image-noise",
                                                   help="input image noise std, 0..255 pixel units")] = 0.0,
        image_weight: Annotated[float, typer.Option(
            "--image-weight", help="ours, not the paper's: weight of a points-to-image reconstruction")] = 0.0,
        image_decoder: Annotated[str, typer.Option(
            "--image-decoder", help="how the reconstruction draws the points: heatmap (convolutions) or "
                                    "linear (one layer)")] = "heatmap",
        point_noise: Annotated[float, typer.Option(
            "--point-noise", help="ours: noise std on the attention points the LSTM reads, normalized [0, 1]")] = 0.0,
        decode: Annotated[str, typer.Option(
            "--decode", help="pose distribution to value: mode (the paper's peak), mean, or fit (for a wide "
            "--sigma-bins)")] = "mode",
        shift: Annotated[float, typer.Option(
            "--shift", help="ours: move each training episode along Y by up to this many metres, poses and "
                            "points")] = 0.0,
        input_ratio: Annotated[float, typer.Option(
            "--input-ratio", help="ours, 1 in the paper: share of the true pose in each training input, "
                                  "the rest the model's own prediction")] = 1.0) -> None:
    """QDM-RNN (paper 000) on a stack dataset: attention points, hierarchical LSTM, softmax transformation."""
    run_training("qdm", {"hierarchy": hierarchy, "softmax": softmax, "horizon": horizon, "bins": bins,
                         "sigma_bins": sigma_bins, "points": points, "temperature": temperature, "camera": camera,
                         "pose_noise": pose_noise, "image_noise": image_noise, "image_weight": image_weight,
                         "image_decoder": image_decoder, "input_ratio": input_ratio,
                         "point_noise": point_noise, "decode": decode, "shift_m": shift},
                 data, epochs, quick, out, resume, batch_size, lr, seed, checkpoint_every, device, threads,
                 precision, ema=ema, lr_schedule=lr_schedule)


@app.command()
def lstm(data: DataOpt = None, epochs: EpochsOpt = None, quick: QuickOpt = False, out: OutOpt = None,
         resume: ResumeOpt = False, batch_size: BatchOpt = None, lr: LrOpt = None, seed: SeedOpt = 0,
         checkpoint_every: EveryOpt = 10, device: DeviceOpt = "auto", threads: ThreadsOpt = None,
         precision: PrecisionOpt = "fp32", ema: EmaOpt = 0.0, lr_schedule: ScheduleOpt = "constant",
         nx: Annotated[int, typer.Option("--nx", help="input window, frames")] = 10,
         ny: Annotated[int, typer.Option("--ny", help="output window, frames (<= nx)")] = 10,
         hidden: Annotated[int, typer.Option("--hidden", help="LSTM units")] = 50,
         stride: Annotated[int, typer.Option("--stride", help="frames between window starts")] = 1,
         filter_sigma: Annotated[float, typer.Option("--filter-sigma",
                                                     help="Gaussian filter over time, seconds (0: none)")] = 0.2,
         input_noise: Annotated[float, typer.Option("--input-noise",
                                                    help="input noise std, normalized [0, 1] units")] = 0.0) -> None:
    """Handover LSTM-RNN (paper 002): human palm and elbow windows in, robot joint windows out."""
    run_training("lstm", {"nx": nx, "ny": ny, "hidden": hidden, "stride": stride, "filter_sigma_s": filter_sigma,
                          "input_noise": input_noise},
                 data, epochs, quick, out, resume, batch_size, lr, seed, checkpoint_every, device, threads,
                 precision, ema=ema, lr_schedule=lr_schedule)


@app.command()
def promp(data: DataOpt = None, out: OutOpt = None,
          weights: Annotated[int, typer.Option("--weights", help="basis functions per dimension")] = 10,
          samples: Annotated[int, typer.Option("--samples", help="phase points per demonstration")] = 100) -> None:
    """Interaction ProMP (paper 002's baseline): fitted in closed form, conditioned on the human's motion."""
    from train.baselines.promp import PrompConfig, train_promp
    from train.run_dir import new_run_path

    data = data if data is not None else data_root() / "handover"
    if not (data / "dataset.json").is_file():
        raise TrainError(f"{data}: no dataset; record one with `dpl record --task handover` or give --data DIR")
    run = train_promp(data, out or new_run_path(runs_root(), "promp"),
                      PrompConfig(weights_per_dim=weights, samples=samples))
    typer.echo(f"{run}: fitted; {(run / 'metrics.csv').read_text().splitlines()[-1]}")


import train.ssarnn_cli  # noqa: E402, F401  registers `ssarnn` (its own module: Table I and its loss weights)
