"""Feature maps in channels-last memory, where oneDNN's few-channel convolutions run fastest on CPU."""

from __future__ import annotations

import torch


def channels_last(images: torch.Tensor) -> torch.Tensor:
    """(N, ch, H, W) in channels-last memory (a no-op when it already is): oneDNN's convolutions run
    forward and backward 1.4-1.7x faster than in the default layout (measured: qdm's 40 x 65 frames,
    ssarnn's 64 x 64)."""
    return images.contiguous(memory_format=torch.channels_last)
