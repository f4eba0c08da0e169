"""The one training loop every model shares: Adam, the manifest's validation split, checkpoints, resume, DDP.

Samples are shuffled and noise is drawn from one seeded `torch.Generator` that
is saved in every checkpoint with the network, the optimizer and the metrics,
so `resume` continues exactly: the same loss curve as an uninterrupted run.

`ema` > 0 keeps an exponential moving average of the weights beside them
(torch's `AveragedModel`, updated after every Adam step) and writes it as ema.pt
with every checkpoint. Its state is part of checkpoint.pt, so a resumed run
continues the same average.

`lr_schedule` "cosine" anneals Adam's learning rate over the run's epochs, from
`learning_rate` at epoch 1 towards 0 at the last (half a cosine, set at the start
of each epoch); "constant" (the default, the papers') keeps it. The rate is a
function of the epoch alone, so a resumed run continues it exactly; the schedule
and its length are stored in every checkpoint, and resuming with another one is
refused rather than silently bending the curve. Each metrics row has its `lr`.

Data parallel: started by `torchrun --nproc-per-node N -m train ...` (the
environment holds WORLD_SIZE), every rank draws the same shuffle and noise seeds,
takes every N-th sample of each batch, and DDP averages the gradients (gloo on
CPU, nccl on CUDA). The loss of a batch is the sum of per-sample losses over the
whole batch's size, so N ranks compute what one process does, up to the order
of floating-point sums. Rank 0 alone writes the run directory.
"""

from __future__ import annotations

import csv
import math
import os
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import torch
import torch.distributed as dist
from torch import nn
from torch.optim.swa_utils import AveragedModel, get_ema_multi_avg_fn

from dpl_data.dataset import open_dataset
from train.errors import RunError, TrainError
from train.loss_plot import plot_losses
from train.models.spec import ModelSpec, Sample
from train.run_dir import (
    BEST,
    CHECKPOINT,
    CONFIG,
    EMA,
    LOSS_PLOT,
    METRICS,
    RUN_FORMAT,
    load_checkpoint,
    load_network_state,
    read_run,
    save_checkpoint,
    write_run_files,
)


@dataclass
class TrainOptions:
    """How to train (the model's own hyper-parameters are its config dataclass).

    epochs: passes over the training samples. batch_size: samples per Adam step.
    checkpoint_every: epochs between checkpoint.pt writes (and one at the end).
    device: "cpu", "cuda" or "auto" (CUDA when present).
    ema: decay of the weights' moving average per Adam step (0: none; 0.999 averages over about 1000 steps).
    lr_schedule: "constant", or "cosine" from learning_rate at epoch 1 towards 0 at epoch `epochs`.
    precision: "fp32", or "bf16" for bfloat16 autocast of the forward pass (weights, Adam and the losses'
    reductions stay float32; on a CPU with AMX the convolutions run about 2.4x faster for ssarnn).
    """

    data: Path
    out: Path
    epochs: int
    batch_size: int = 8
    learning_rate: float = 1e-3
    seed: int = 0
    checkpoint_every: int = 50
    device: str = "auto"
    resume: bool = False
    threads: int | None = None  # torch CPU threads (None: the model's preference, else torch's default)
    precision: str = "fp32"
    compile: bool = False  # the spec's compile_parts (ssarnn: its CNNs through torch.compile)
    ema: float = 0.0
    lr_schedule: str = "constant"
    extra: dict[str, Any] = field(default_factory=dict)


@dataclass
class TrainResult:
    run: Path
    epochs: int
    rows: list[dict[str, float]]
    best: float


Progress = Callable[[int, int, dict[str, float]], None]


def _distributed() -> tuple[int, int]:
    world = int(os.environ.get("WORLD_SIZE", "1"))
    return (int(os.environ.get("RANK", "0")), world) if world > 1 else (0, 1)


def _device(name: str, rank: int) -> torch.device:
    if name == "auto":
        name = "cuda" if torch.cuda.is_available() else "cpu"
    if name == "cuda":
        if not torch.cuda.is_available():
            raise TrainError("--device cuda: no CUDA device is available (use --device cpu)")
        return torch.device("cuda", int(os.environ.get("LOCAL_RANK", rank)) % torch.cuda.device_count())
    if name != "cpu":
        raise TrainError(f"unknown device {name!r}; devices: auto, cpu, cuda")
    return torch.device("cpu")


PRECISIONS = {"fp32": None, "bf16": torch.bfloat16}


def check_precision(name: str) -> None:
    if name not in PRECISIONS:
        raise TrainError(f"unknown precision {name!r}; precisions: {', '.join(PRECISIONS)}")


def check_ema(decay: float) -> None:
    if not 0.0 <= decay < 1.0:
        raise TrainError(f"--ema must be in [0, 1) (0: no moving average), got {decay}")


LR_SCHEDULES = ("constant", "cosine")


def check_lr_schedule(name: str) -> None:
    if name not in LR_SCHEDULES:
        raise TrainError(f"unknown --lr-schedule {name!r}; schedules: {', '.join(LR_SCHEDULES)}")


def learning_rate_at(epoch: int, options: TrainOptions) -> float:
    """Adam's rate during `epoch` (1-based) under the options' schedule."""
    if options.lr_schedule == "constant":
        return options.learning_rate
    return options.learning_rate * 0.5 * (1.0 + math.cos(math.pi * (epoch - 1) / options.epochs))


def _schedule(options: TrainOptions) -> dict[str, Any]:
    """What a checkpoint records of the schedule: enough to refuse a resume that would change it."""
    if options.lr_schedule == "constant":
        return {"lr_schedule": "constant"}
    return {"lr_schedule": options.lr_schedule, "schedule_epochs": options.epochs,
            "schedule_lr": options.learning_rate}


def _check_schedule(checkpoint: dict, path: Path, options: TrainOptions) -> None:
    stored = {k: checkpoint[k] for k in ("lr_schedule", "schedule_epochs", "schedule_lr") if k in checkpoint}
    stored.setdefault("lr_schedule", "constant")  # checkpoints from before schedules
    if stored == _schedule(options):
        return
    if stored["lr_schedule"] == "constant" or options.lr_schedule == "constant":
        raise RunError(f"{path}: trained with --lr-schedule {stored['lr_schedule']}; resume with the same "
                       f"--lr-schedule, not {options.lr_schedule}")
    raise RunError(f"{path}: trained with --lr-schedule {stored['lr_schedule']} over {stored['schedule_epochs']} "
                   f"epochs from --lr {stored['schedule_lr']:g}; resume with --epochs {stored['schedule_epochs']} "
                   f"--lr {stored['schedule_lr']:g}, not {options.epochs} and {options.learning_rate:g}")


def _averaged(network: nn.Module, decay: float) -> AveragedModel | None:
    """The moving average of `network`'s weights and buffers, or None for decay 0."""
    if decay == 0.0:
        return None
    return AveragedModel(network, multi_avg_fn=get_ema_multi_avg_fn(decay), use_buffers=True)


def autocast(device: torch.device, precision: str) -> torch.autocast:
    """The forward pass's arithmetic: autocast to bfloat16 for "bf16", a no-op for "fp32"."""
    dtype = PRECISIONS[precision]
    return torch.autocast(device.type, dtype=dtype or torch.bfloat16, enabled=dtype is not None)


def _to(batch: dict[str, torch.Tensor], device: torch.device) -> dict[str, torch.Tensor]:
    return {k: v.to(device, non_blocking=True) for k, v in batch.items()}


def _check_streams(spec: ModelSpec, dataset: Any, config: Any) -> None:
    have = set(dataset.manifest.get("streams", {}))
    missing = [s for s in spec.required_streams(config) if s not in have]
    if missing:
        raise TrainError(f"{dataset.root}: lacks the streams {spec.name} needs: {', '.join(missing)} "
                         f"(has {', '.join(sorted(have)) or 'none'})")


def _batches(count: int, batch_size: int, generator: torch.Generator, world: int) -> list[torch.Tensor]:
    order = torch.randperm(count, generator=generator)
    chunks = list(torch.tensor_split(order, math.ceil(count / batch_size)))
    if min(len(c) for c in chunks) < world:
        raise TrainError(f"{count} training samples in batches of {batch_size} leave a rank without data "
                         f"on {world} ranks; use a larger --batch-size or fewer ranks")
    return chunks


@torch.no_grad()
def evaluate(spec: ModelSpec, network: nn.Module, samples: list[Sample], config: Any, batch_size: int,
             device: torch.device, precision: str = "fp32") -> dict[str, float]:
    """Mean per-sample losses over `samples`, without noise."""
    network.eval()
    sums: dict[str, float] = {}
    for start in range(0, len(samples), batch_size):
        batch = _to(spec.collate(samples[start:start + batch_size], config), device)
        with autocast(device, precision):
            losses = spec.losses(network, batch, config, None)
        for key, value in losses.items():
            sums[key] = sums.get(key, 0.0) + float(value.sum())
    return {k: v / len(samples) for k, v in sums.items()}


def _start_process(spec: ModelSpec, options: TrainOptions) -> tuple[int, int, torch.device]:
    """(rank, world size, device); joins the process group under torchrun and sets the CPU threads."""
    rank, world = _distributed()
    device = _device(options.device, rank)
    threads = options.threads or spec.cpu_threads
    if device.type == "cpu" and threads:
        torch.set_num_threads(threads)
    if world > 1 and not dist.is_initialized():
        dist.init_process_group("nccl" if device.type == "cuda" else "gloo")
    return rank, world, device


def _open_run(spec: ModelSpec, config: Any, run: Path, resume: bool) -> tuple[Any, dict | None, dict | None]:
    """(config, normalization, checkpoint): the stored ones when resuming, else checks that `run` is free."""
    if resume:
        stored = read_run(run, spec.name)
        return spec.config(**stored["config"]), stored["normalization"], load_checkpoint(run / CHECKPOINT, spec.name)
    if run.exists() and any(run.iterdir()):
        if (run / CONFIG).is_file():
            raise RunError(f"{run}: a run exists already; add --resume to continue it or choose another --out")
        raise RunError(f"{run}: exists and is not empty; choose another --out")
    return config, None, None


def _restore(checkpoint: dict, path: Path, network: nn.Module, optimizer: torch.optim.Optimizer,
             generator: torch.Generator, averaged: AveragedModel | None,
             options: TrainOptions) -> tuple[int, list[dict[str, float]], float]:
    """Load a checkpoint's states; returns (epoch, metric rows, best score)."""
    load_network_state(network, checkpoint["network"], path)
    _check_schedule(checkpoint, path, options)
    decay = options.ema
    stored_decay = float(checkpoint.get("ema_decay", 0.0))
    if "ema" in checkpoint and stored_decay != decay:  # a silent change would mix two averages
        raise RunError(f"{path}: trained with --ema {stored_decay:g}; resume with the same --ema, not {decay:g}")
    try:
        optimizer.load_state_dict(checkpoint["optimizer"])
        generator.set_state(checkpoint["generator"])
        if averaged is not None and "ema" in checkpoint:  # else the average starts from the resumed weights
            averaged.load_state_dict(checkpoint["ema"])
        return int(checkpoint["epoch"]), list(checkpoint["metrics"]), float(checkpoint["best"])
    except (KeyError, ValueError, RuntimeError, TypeError) as exc:
        raise RunError(f"{path}: optimizer, generator or metrics do not fit ({exc.__class__.__name__})") from exc


def _train_epoch(spec: ModelSpec, model: nn.Module, optimizer: torch.optim.Optimizer, generator: torch.Generator,
                 samples: list[Sample], config: Any, options: TrainOptions, device: torch.device, rank: int,
                 world: int, averaged: AveragedModel | None = None) -> dict[str, float]:
    """One pass over `samples`; returns the mean per-sample losses (summed over all ranks)."""
    model.train()
    sums: dict[str, float] = {}
    for chunk in _batches(len(samples), options.batch_size, generator, world):
        noise_seed = int(torch.randint(0, 2**31 - 1, (1,), generator=generator))
        batch = _to(spec.collate([samples[int(i)] for i in chunk[rank::world]], config), device)
        with autocast(device, options.precision):
            losses = spec.losses(model, batch, config, noise_seed)
        optimizer.zero_grad(set_to_none=True)
        (losses["loss"].sum() * (world / len(chunk))).backward()  # DDP averages over ranks: undo it
        optimizer.step()
        if averaged is not None:
            averaged.update_parameters(model.module if world > 1 else model)
        for key, value in losses.items():
            sums[key] = sums.get(key, 0.0) + float(value.detach().sum())
    if world > 1:
        totals = torch.tensor(list(sums.values()), dtype=torch.float64)
        dist.all_reduce(totals)
        sums = dict(zip(sums, totals.tolist(), strict=True))
    return {k: v / len(samples) for k, v in sums.items()}


def train(spec: ModelSpec, config: Any, options: TrainOptions, progress: Progress | None = None) -> TrainResult:
    """Train `spec` with `config` on `options.data` into `options.out` (or continue it with `options.resume`)."""
    # Subnormal floats (softmax tails, decaying Adam moments) make CPU math 4-6x slower: a qdm run went
    # from 3 s to 20-37 s an epoch after ~850 epochs until they were flushed to zero. The flag is the
    # processor's, global to the process, so it is set back to IEEE behaviour afterwards.
    flushing = torch.set_flush_denormal(True)
    try:
        return _train(spec, config, options, progress)
    finally:
        if flushing:
            torch.set_flush_denormal(False)


def _train(spec: ModelSpec, config: Any, options: TrainOptions, progress: Progress | None) -> TrainResult:
    check_precision(options.precision)
    check_ema(options.ema)
    check_lr_schedule(options.lr_schedule)
    if options.compile and spec.compile_parts is None:
        raise TrainError(f"--compile: {spec.name} has no compiled path (ssarnn has)")
    rank, world, device = _start_process(spec, options)
    run = options.out
    config, normalization, checkpoint = _open_run(spec, config, run, options.resume)
    if world > 1:
        dist.barrier()  # every rank has looked at the run directory before rank 0 writes into it
    dataset = open_dataset(options.data)
    _check_streams(spec, dataset, config)
    train_samples = spec.load_samples(dataset, config, "train")
    valid_samples = spec.load_samples(dataset, config, "valid")
    if not train_samples:
        raise TrainError(f"{dataset.root}: no training samples for {spec.name} (split 'train' empty or too short)")
    if normalization is None:
        normalization = spec.fit_normalization(train_samples, config)
        if rank == 0:
            training = {k: str(v) if isinstance(v, Path) else v for k, v in asdict(options).items()}
            write_run_files(run, spec.name, asdict(config), training, normalization)

    torch.manual_seed(options.seed)
    network = spec.build(config, normalization).to(device)
    averaged = _averaged(network, options.ema)  # before compiling: the average is stored, never run in training
    if options.compile:
        spec.compile_parts(network)
    optimizer = torch.optim.Adam(network.parameters(), lr=options.learning_rate)
    generator = torch.Generator().manual_seed(options.seed)
    start_epoch, rows, best = 0, [], math.inf
    if checkpoint is not None:
        start_epoch, rows, best = _restore(checkpoint, run / CHECKPOINT, network, optimizer, generator, averaged,
                                           options)
        if rank == 0:
            _rewrite_metrics(run / METRICS, rows)
    model = nn.parallel.DistributedDataParallel(network) if world > 1 else network

    def save(path: Path, epoch: int, full: bool, weights: nn.Module = network) -> None:
        content: dict[str, Any] = {"format": RUN_FORMAT, "model": spec.name, "epoch": epoch,
                                   "network": weights.state_dict(), "config": asdict(config)}
        if full:
            content.update(optimizer=optimizer.state_dict(), generator=generator.get_state(), metrics=rows,
                           best=best, **_schedule(options))
            if averaged is not None:
                content.update(ema=averaged.state_dict(), ema_decay=options.ema)
        save_checkpoint(path, content)

    for epoch in range(start_epoch + 1, options.epochs + 1):
        began = time.perf_counter()
        if options.lr_schedule != "constant":  # constant: Adam keeps its rate, a resumed one the checkpoint's
            for group in optimizer.param_groups:
                group["lr"] = learning_rate_at(epoch, options)
        lr = optimizer.param_groups[0]["lr"]
        means = _train_epoch(spec, model, optimizer, generator, train_samples, config, options, device, rank, world,
                             averaged)
        row: dict[str, float] = {"epoch": epoch, "lr": lr, **{f"train_{k}": v for k, v in means.items()}}
        if valid_samples:
            valid = evaluate(spec, network, valid_samples, config, options.batch_size, device, options.precision)
            row.update({f"valid_{k}": v for k, v in valid.items()})
        row["seconds"] = time.perf_counter() - began
        rows.append(row)
        score = row.get("valid_loss", row["train_loss"])
        improved, best = score < best, min(best, score)
        if rank == 0:
            _append_metrics(run / METRICS, row)
            if improved:
                save(run / BEST, epoch, full=False)
            if epoch % options.checkpoint_every == 0 or epoch == options.epochs:
                save(run / CHECKPOINT, epoch, full=True)
                if averaged is not None:
                    save(run / EMA, epoch, full=False, weights=averaged.module)
                plot_losses(rows, run / LOSS_PLOT, f"{spec.name}: {run.name}")
        if progress is not None:
            progress(epoch, options.epochs, row)
    if world > 1:
        dist.barrier()
    return TrainResult(run=run, epochs=options.epochs, rows=rows, best=best)


def _append_metrics(path: Path, row: dict[str, float]) -> None:
    new = not path.exists()
    fields = list(row)
    if not new:  # a run resumed from before a column was added keeps its header's columns
        with path.open(newline="") as handle:
            fields = next(csv.reader(handle), fields)
    with path.open("a", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=fields, extrasaction="ignore", restval="")
        if new:
            writer.writeheader()
        writer.writerow(row)


def _rewrite_metrics(path: Path, rows: list[dict[str, float]]) -> None:
    """metrics.csv cut back to the checkpoint's epochs (a killed run may have appended later ones)."""
    tmp = path.with_name("." + path.name + ".tmp")
    with tmp.open("w", newline="") as handle:
        if rows:
            writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(rows)
    tmp.replace(path)
