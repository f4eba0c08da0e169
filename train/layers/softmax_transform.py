"""Softmax transformation (paper 000, Sec. III-B): a value in [low, high] to a distribution over N bins and back.

Bins: N centres spaced evenly from `low` to `high`, both edges included, so one
bin is (high - low) / (N - 1) wide.

Encoding: a Gaussian over the bin centres around the value, normalized to sum 1.
Its width `sigma_bins` is the Gaussian's standard deviation in bins. Paper 000
gives sigma = 0.25 without a unit; read as a fraction of the range it spreads one
value over half of it, read as bins it is almost one-hot and gives the
cross-entropy no gradient towards the neighbours. We take 4 bins by default
(0.2 % of the range at N = 2000), wide enough for neighbouring bins to share the
target and narrow enough to keep two modes apart. That has a cost: with three
trained layouts a narrow Gaussian makes the net a lookup table that snaps any
untrained input to a trained target, where from about 150 bins it interpolates,
learning precision more slowly (docs/results/qdm/attempt-6).

Decoding: the mean of the bin centres weighted by the distribution over a window
centred on its most probable bin and symmetric about it (at most 3 sigma each
side, cut to what fits inside the bins). At the edges the window shrinks to the
edge bin, so the truncated Gaussian does not pull the value inwards, and a
distribution with two modes decodes to one of them, not to a value between.
The symmetric window lies between the peak bin and the true value, hence
decode(encode(x)) is within half a bin of x everywhere in [low, high].

`decode_fit` is for wide Gaussians (hundreds of bins), whose flat tops make the
peak bin, and with it the window, jump with small changes of the logits: the bin
centre whose encoding is nearest the distribution in cross-entropy. It reads all
the mass, and the encoding's truncation at the edges is in the fit, so it is not
pulled inwards there; a distribution with two modes decodes between them.
"""

from __future__ import annotations

import torch
from torch import nn

DEFAULT_SIGMA_BINS = 4.0
WINDOW_SIGMAS = 3.0


class SoftmaxTransform(nn.Module):
    """Per-dimension transformation of (..., D) values to (..., D, N) distributions and back.

    low, high: (D,) value ranges (in the values' own unit); values outside are clipped.
    bins: N per dimension (paper 000: 2000). sigma_bins: Gaussian std in bins.
    """

    def __init__(self, low: torch.Tensor, high: torch.Tensor, bins: int = 2000,
                 sigma_bins: float = DEFAULT_SIGMA_BINS) -> None:
        super().__init__()
        low, high = torch.as_tensor(low, dtype=torch.float32), torch.as_tensor(high, dtype=torch.float32)
        if low.ndim != 1 or low.shape != high.shape or not bool(torch.all(high > low)):
            raise ValueError(f"low and high must be (D,) with high > low, got {low.tolist()} and {high.tolist()}")
        if bins < 2 or not sigma_bins > 0:
            raise ValueError(f"need bins >= 2 and sigma_bins > 0, got {bins} and {sigma_bins}")
        self.bins, self.sigma_bins = int(bins), float(sigma_bins)
        self.register_buffer("low", low, persistent=False)
        self.register_buffer("high", high, persistent=False)
        steps = torch.linspace(0.0, 1.0, self.bins)
        self.register_buffer("centres", low[:, None] + (high - low)[:, None] * steps, persistent=False)  # (D, N)
        self._log_z_cache: torch.Tensor | None = None  # decode_fit's, built on first use (an N x N pass)

    @property
    def bin_width(self) -> torch.Tensor:
        """(D,) the spacing of the bin centres, in the values' unit."""
        return (self.high - self.low) / (self.bins - 1)

    def encode(self, values: torch.Tensor) -> torch.Tensor:
        """(..., D) values -> (..., D, N) target distributions (each sums to 1)."""
        values = torch.maximum(torch.minimum(values, self.high), self.low)
        offset = (values[..., None] - self.centres) / self.bin_width[:, None]  # in bins
        return torch.softmax(-0.5 * (offset / self.sigma_bins) ** 2, dim=-1)

    def decode(self, distribution: torch.Tensor) -> torch.Tensor:
        """(..., D, N) distributions (probabilities) -> (..., D) values."""
        peak = distribution.argmax(dim=-1, keepdim=True)  # (..., D, 1)
        index = torch.arange(self.bins, device=distribution.device)
        reach = torch.minimum(peak, self.bins - 1 - peak).clamp(max=int(WINDOW_SIGMAS * self.sigma_bins))
        window = ((index - peak).abs() <= reach).to(distribution.dtype)
        weights = distribution * window
        return (weights * self.centres).sum(-1) / weights.sum(-1).clamp_min(1e-30)

    def _log_z(self, like: torch.Tensor) -> torch.Tensor:
        """(N,) float64 log of the encoding's normalizer at each bin centre, computed once (an N x N pass)."""
        if self._log_z_cache is None or self._log_z_cache.device != like.device:
            index = torch.arange(self.bins, device=like.device, dtype=torch.float64)
            self._log_z_cache = torch.logsumexp(-0.5 * ((index[:, None] - index) / self.sigma_bins) ** 2, dim=-1)
        return self._log_z_cache

    def decode_fit(self, distribution: torch.Tensor) -> torch.Tensor:
        """(..., D, N) distributions -> (..., D) values: argmin over bin centres c of CE(p, encode(c)).

        With offsets u in bins, CE = sum_i p_i (u_i - c)^2 / (2 s^2) + log Z(c), whose c-dependent part
        is (c^2 - 2 c m) / (2 s^2) + log Z(c), m the distribution's mean bin: one pass over N candidates.
        """
        # float64: neighbouring candidates differ by about 1 / (2 s^2) in a cost of order N^2 / (2 s^2)
        p = distribution.double()
        index = torch.arange(self.bins, device=p.device, dtype=p.dtype)
        mean_bin = (p * index).sum(-1, keepdim=True) / p.sum(-1, keepdim=True)
        cost = (index ** 2 - 2 * index * mean_bin) / (2 * self.sigma_bins ** 2) + self._log_z(p)
        best = cost.argmin(dim=-1, keepdim=True)  # (..., D, 1)
        return torch.gather(self.centres.expand(*distribution.shape), -1, best)[..., 0]
