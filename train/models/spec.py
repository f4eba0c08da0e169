"""What every trainable model provides, so that one trainer, one run directory and one policy serve them all.

A model is a module under `train/models/` with a config dataclass, a network, a
loss and a policy adapter; its `ModelSpec` ties them together. The trainer only
sees samples (one per episode for full-sequence models, one per window for the
window models), `collate`, and per-sample losses.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
import torch
from torch import nn


class Policy(Protocol):
    """The protocol every model's policy offers (the evaluator and the script device run any of them).

    `step(obs)` takes one observation dict keyed by episode stream names and
    returns (H, D) commands for the next H steps, denormalized, in the units of
    `names`; the recurrent state is kept between calls until `reset()`.
    """

    names: list[str]
    horizon: int

    def reset(self) -> None: ...

    def step(self, obs: dict[str, Any]) -> Any: ...


Sample = dict[str, Any]
Batch = dict[str, torch.Tensor]

RANGE_MARGIN = 0.05  # of the training range, on each side: a policy may go a little past the demonstrations
MIN_SPAN = 1e-3  # a dimension that never moved still gets a range this wide


def sample_draws(batch: Batch, seed: int, shape: tuple[int, ...],
                 draw: Callable[..., torch.Tensor] = torch.randn) -> torch.Tensor:
    """(B, *shape) random draws, each from its own generator seeded by (seed, sample index), so a sample's
    draws are the same on any rank and in any batch. `draw` is torch.randn (Gaussian) or torch.rand."""
    return torch.stack([draw(shape, generator=torch.Generator().manual_seed(seed * 100_003 + int(i)))
                        for i in batch["index"]])


def sample_noise(batch: Batch, seed: int, shape: tuple[int, ...], std: float) -> torch.Tensor:
    """(B, *shape) Gaussian noise of std `std`, per sample as `sample_draws`."""
    return sample_draws(batch, seed, shape) * std


def padded_range(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) float64 (D,) of `values` (N, D), widened by RANGE_MARGIN and floored at MIN_SPAN."""
    low, high = values.min(0).astype(np.float64), values.max(0).astype(np.float64)
    span = np.maximum(high - low, MIN_SPAN)
    return low - RANGE_MARGIN * span, high + RANGE_MARGIN * span


@dataclass(frozen=True)
class ModelSpec:
    """The pieces of one model.

    name: the CLI's and the run directory's name (`qdm`). task: its default dataset (`data/<task>`).
    config: the dataclass of its hyper-parameters (saved as config.json).
    required_streams: what a dataset must hold, checked before loading.
    load_samples(dataset, config, split) -> list of samples of that manifest split.
    fit_normalization(samples, config) -> a JSON-able dict, saved as normalization.json.
    build(config, normalization) -> the network.
    collate(samples, config) -> a batch of tensors (CPU); it holds "index" (B,) the samples' ids.
    losses(network, batch, config, noise_seed) -> dict of (B,) per-sample losses, "loss" the total;
        noise_seed is None for evaluation, else inputs get the config's training noise.
    make_policy(network, config, normalization) -> a Policy.
    epochs: the paper's default; quick: config and trainer overrides for `--quick`.
    cpu_threads: torch threads on the CPU (None: torch's default); small networks run faster on one
        thread than on several that wait for each other (measured 40x on the lstm under load).
    compile_parts(network): torch.compile of the network's heavy parts, for `--compile` (None: the model has none).
    """

    name: str
    task: str
    config: type
    required_streams: Callable[[Any], Sequence[str]]
    load_samples: Callable[..., list[Sample]]
    fit_normalization: Callable[[list[Sample], Any], dict[str, Any]]
    build: Callable[[Any, dict[str, Any]], nn.Module]
    collate: Callable[[list[Sample], Any], Batch]
    losses: Callable[..., dict[str, torch.Tensor]]
    make_policy: Callable[[nn.Module, Any, dict[str, Any]], Policy]
    epochs: int = 1000
    batch_size: int = 8
    learning_rate: float = 1e-3
    quick: dict[str, Any] = field(default_factory=dict)
    cpu_threads: int | None = None
    compile_parts: Callable[[nn.Module], None] | None = None
