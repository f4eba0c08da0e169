"""Spatial softmax and its inverse: CNN feature maps to attention points and back to heatmaps.

Points are image coordinates normalized to [0, 1]: x across the width (0 = left
column's centre, 1 = right column's centre), y down the height. A point is the
expectation of the pixel grid under a softmax over one feature map, so a map with
one strong blob puts its point on the blob (SA-RNN, paper 000's encoder).
"""

from __future__ import annotations

import torch
from torch import nn


def pixel_grid(height: int, width: int, device: torch.device | None = None,
               dtype: torch.dtype = torch.float32) -> tuple[torch.Tensor, torch.Tensor]:
    """(x (W,), y (H,)): the normalized [0, 1] coordinates of the pixel centres."""
    x = torch.linspace(0.0, 1.0, width, device=device, dtype=dtype)
    y = torch.linspace(0.0, 1.0, height, device=device, dtype=dtype)
    return x, y


class SpatialSoftmax(nn.Module):
    """(B, K, H, W) feature maps -> (B, K, 2) attention points (x, y) in [0, 1].

    temperature: divides the maps before the softmax; smaller is sharper (the
    point follows the strongest pixel), larger averages over the whole map.
    """

    def __init__(self, temperature: float = 0.01) -> None:
        super().__init__()
        if not temperature > 0:
            raise ValueError(f"temperature must be > 0, got {temperature}")
        self.temperature = float(temperature)

    def forward(self, maps: torch.Tensor) -> torch.Tensor:
        batch, channels, height, width = maps.shape
        weights = torch.softmax(maps.reshape(batch, channels, height * width) / self.temperature, dim=-1)
        weights = weights.reshape(batch, channels, height, width)
        x, y = pixel_grid(height, width, maps.device, maps.dtype)
        point_x = (weights.sum(dim=2) * x).sum(dim=-1)  # marginal over rows, then expectation
        point_y = (weights.sum(dim=3) * y).sum(dim=-1)
        return torch.stack([point_x, point_y], dim=-1)


class InverseSpatialSoftmax(nn.Module):
    """(B, K, 2) points (x, y) in [0, 1] -> (B, K, H, W) Gaussian heatmaps peaking (at 1) on them.

    sigma: the Gaussian's standard deviation in normalized image units (0.1 is a
    tenth of the image's width across and of its height down).
    """

    def __init__(self, height: int, width: int, sigma: float = 0.1) -> None:
        super().__init__()
        if height < 1 or width < 1 or not sigma > 0:
            raise ValueError(f"need height, width >= 1 and sigma > 0, got {height}, {width}, {sigma}")
        self.height, self.width, self.sigma = int(height), int(width), float(sigma)

    def forward(self, points: torch.Tensor) -> torch.Tensor:
        x, y = pixel_grid(self.height, self.width, points.device, points.dtype)
        dx = (x[None, None, None, :] - points[..., 0, None, None]) ** 2  # (B, K, 1, W)
        dy = (y[None, None, :, None] - points[..., 1, None, None]) ** 2  # (B, K, H, 1)
        return torch.exp(-(dx + dy) / (2 * self.sigma ** 2))
