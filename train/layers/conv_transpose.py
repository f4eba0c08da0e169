"""A stride-1 transposed convolution computed as the convolution it equals, for speed on CPU.

With stride 1 (no dilation, groups or output padding), a transposed
convolution is the convolution with the kernel flipped in both spatial
directions, input and output channels swapped, and padding k - 1 - p. PyTorch's
CPU transposed convolution takes a slower path than its convolution (oneDNN):
measured at 32 images of 64 x 64 (forward + backward, one thread), 5 -> 32
channels 37 ms as a transposed convolution against 17 ms as a convolution in
channels-last memory. The module is an `nn.ConvTranspose2d` (same parameters,
names, shapes and initialization), so checkpoints of either load into the other.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn


class ConvTranspose2dAsConv(nn.ConvTranspose2d):
    """`nn.ConvTranspose2d(in, out, kernel_size, padding=p)` with stride 1, run as a convolution."""

    def __init__(self, in_channels: int, out_channels: int, kernel_size: int, padding: int = 0) -> None:
        super().__init__(in_channels, out_channels, kernel_size, padding=padding)
        if any(k - 1 - p < 0 for k, p in zip(self.kernel_size, self.padding, strict=True)):
            raise ValueError(f"padding {padding} is larger than kernel_size - 1 = {kernel_size - 1}")

    def forward(self, x: torch.Tensor, output_size: list[int] | None = None) -> torch.Tensor:
        weight = self.weight.transpose(0, 1).flip(2, 3)  # (in, out, kh, kw) -> (out, in, kh, kw), flipped
        padding = tuple(k - 1 - p for k, p in zip(self.kernel_size, self.padding, strict=True))
        return F.conv2d(x, weight, self.bias, padding=padding)
