"""The handover LSTM-RNN (paper 002): an LSTM of 50 units and a fully connected layer over sliding windows.

In: a window of n_x frames of the human's palm and elbow positions (6 values,
min-max normalized to [0, 1]); out: n_y frames of the robot's 7 joints,
normalized likewise, one fully connected layer on each of the LSTM's last n_y
outputs (Fig. 2). Loss: paper 002's eq. (1), the RMSE over the joint dimensions
of each output frame, averaged over the window.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from train.errors import TrainError

INPUT_STREAMS = ("obs/human/palm", "obs/human/elbow")  # paper 002, Table I
OUTPUT_STREAMS = ("obs/joints",)


@dataclass
class LSTMConfig:
    """Hyper-parameters; the defaults are paper 002's (Sec. III-B) unless noted."""

    nx: int = 10  # input window, frames (20 ms each)
    ny: int = 10  # output window, frames; 10-5 and 5-5 are the paper's other options
    hidden: int = 50
    stride: int = 1  # between window starts
    filter_sigma_s: float = 0.2  # Gaussian filter over time [s] (paper 002's sigma = 0.2; unit ours, as augment's)
    input_noise: float = 0.0  # training noise on the inputs: std in normalized [0, 1] units

    def __post_init__(self) -> None:
        if not (1 <= self.ny <= self.nx and self.hidden >= 1 and self.stride >= 1):
            raise TrainError(f"lstm: need 1 <= ny <= nx, hidden >= 1, stride >= 1; got nx={self.nx}, ny={self.ny}, "
                             f"hidden={self.hidden}, stride={self.stride}")
        if self.filter_sigma_s < 0 or self.input_noise < 0:
            raise TrainError(f"lstm: filter_sigma_s and input_noise must be >= 0, got {self.filter_sigma_s} "
                             f"and {self.input_noise}")


class HandoverLSTM(nn.Module):
    """(B, n_x, inputs) -> (B, n_y, outputs), all normalized."""

    def __init__(self, config: LSTMConfig, inputs: int, outputs: int) -> None:
        super().__init__()
        self.config = config
        self.lstm = nn.LSTM(inputs, config.hidden, batch_first=True)
        self.output = nn.Linear(config.hidden, outputs)

    def forward(self, windows: torch.Tensor) -> torch.Tensor:
        hidden, _ = self.lstm(windows)
        return self.output(hidden[:, -self.config.ny:])


def rmse_loss(predicted: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Paper 002, eq. (1), per sample (B,): sqrt(mean over the P dimensions of the squared error), mean over frames."""
    return ((predicted - target) ** 2).mean(-1).clamp_min(1e-12).sqrt().mean(-1)
