"""A trained run on disk: config.json, normalization.json, checkpoint.pt (last), best.pt, metrics.csv, loss.png,
and ema.pt (the weights' moving average) for a run trained with --ema.

Checkpoints are written atomically (temp file, fsync, rename), so a killed
trainer leaves the previous one intact. They are untrusted when read: loaded
with `torch.load(weights_only=True)` (tensors and plain containers only, no
code) and their tensor shapes checked against the network that config.json
builds before any is copied in.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Mapping
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import torch
from torch import nn

from dpl_data.dataset import write_json_atomic
from train.errors import RunError

CONFIG = "config.json"
NORMALIZATION = "normalization.json"
CHECKPOINT = "checkpoint.pt"
BEST = "best.pt"
EMA = "ema.pt"
METRICS = "metrics.csv"
LOSS_PLOT = "loss.png"
RUN_FORMAT = 1


def new_run_path(runs_root: Path, model: str) -> Path:
    """runs/<model>-<UTC timestamp>, with a suffix if that exists already."""
    stamp = datetime.now(timezone.utc).strftime("%Y%m%d-%H%M%S")
    path = runs_root / f"{model}-{stamp}"
    suffix = 1
    while path.exists():
        path, suffix = runs_root / f"{model}-{stamp}-{suffix}", suffix + 1
    return path


def latest_run(runs_root: Path, model: str) -> Path:
    """The newest runs/<model>-* directory that holds a config.json (for `--resume` without `--out`)."""
    runs = sorted(p for p in runs_root.glob(f"{model}-*") if (p / CONFIG).is_file())
    if not runs:
        raise RunError(f"{runs_root}: no {model} run to resume; give --out RUN")
    return runs[-1]


def write_run_files(run: Path, model: str, config: Mapping[str, Any], training: Mapping[str, Any],
                    normalization: Mapping[str, Any]) -> None:
    run.mkdir(parents=True, exist_ok=True)
    write_json_atomic(run / NORMALIZATION, dict(normalization))
    write_json_atomic(run / CONFIG, {"dpl_run": RUN_FORMAT, "model": model, "config": dict(config),
                                     "training": dict(training)})


def read_run(run: Path, model: str | None = None) -> dict[str, Any]:
    """config.json and normalization.json of `run`; `model` (if given) must be the run's model."""
    path = run / CONFIG
    if not path.is_file():
        raise RunError(f"{run}: not a run directory (no {CONFIG})")
    try:
        content = json.loads(path.read_text())
        normalization = json.loads((run / NORMALIZATION).read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise RunError(f"{run}: unreadable {CONFIG} or {NORMALIZATION} ({exc.__class__.__name__})") from exc
    if not isinstance(content, dict) or content.get("dpl_run") != RUN_FORMAT or not isinstance(
            content.get("config"), dict):
        raise RunError(f"{path}: not a dpl run config (dpl_run != {RUN_FORMAT})")
    if model is not None and content.get("model") != model:
        raise RunError(f"{run}: holds a {content.get('model')!r} run, not {model!r}")
    content["normalization"] = normalization
    return content


def save_checkpoint(path: Path, content: Mapping[str, Any]) -> None:
    """torch.save to a temp file beside `path`, fsync, rename: readers see the old file or the new one."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix="." + path.name, suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as handle:
            torch.save(dict(content), handle)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def load_checkpoint(path: Path, model: str) -> dict[str, Any]:
    """Load an untrusted checkpoint (weights_only) and check that it is one of `model`."""
    if not path.is_file():
        raise RunError(f"{path}: no such checkpoint")
    try:
        content = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # pickle, zip and torch errors alike: the file is not what it claims
        raise RunError(f"{path}: not a readable checkpoint (truncated or corrupt: {exc.__class__.__name__})") from exc
    if not isinstance(content, dict) or content.get("format") != RUN_FORMAT or not isinstance(
            content.get("network"), Mapping):
        raise RunError(f"{path}: not a dpl checkpoint")
    if content.get("model") != model:
        raise RunError(f"{path}: a {content.get('model')!r} checkpoint, not {model!r}")
    return content


def load_network_state(network: nn.Module, state: Mapping[str, Any], path: Path) -> None:
    """Copy `state` into `network` after checking that names and shapes match exactly."""
    expected = network.state_dict()
    missing = sorted(set(expected) - set(state))
    extra = sorted(set(state) - set(expected))
    if missing or extra:
        raise RunError(f"{path}: tensors do not match config.json (missing {missing[:3]}, unexpected {extra[:3]})")
    for name, tensor in expected.items():
        found = state[name]
        if not isinstance(found, torch.Tensor) or tuple(found.shape) != tuple(tensor.shape):
            shape = tuple(found.shape) if isinstance(found, torch.Tensor) else type(found).__name__
            raise RunError(f"{path}: {name} has shape {shape}, config.json makes {tuple(tensor.shape)}")
    network.load_state_dict(dict(state))
