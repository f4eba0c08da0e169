"""Hierarchical LSTM (paper 000, Sec. III-A): one LSTM per modality and a union LSTM above them.

At each step every modality LSTM reads its own input together with the union
LSTM's previous output; the union LSTM reads the modality LSTMs' new outputs.
So the modality LSTMs can follow fast, modality-specific changes while the union
carries the slower state they share. `FlatLSTM` is the ablation without the
hierarchy (paper 000, Table I "w/o Hierarchical RNN"): one LSTM over all inputs.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

State = list[tuple[torch.Tensor, torch.Tensor]]


class HierarchicalLSTM(nn.Module):
    """One step: list of (B, input_m) -> list of (B, hidden_m) outputs, with the state kept by the caller.

    input_sizes: per modality; hidden_sizes: per modality (paper 000: 50 each);
    union_size: hidden units of the union LSTM (paper 000: 20).
    """

    def __init__(self, input_sizes: Sequence[int], hidden_sizes: Sequence[int], union_size: int) -> None:
        super().__init__()
        if len(input_sizes) != len(hidden_sizes) or not input_sizes:
            raise ValueError(f"one hidden size per modality: {list(input_sizes)} vs {list(hidden_sizes)}")
        self.hidden_sizes, self.union_size = list(hidden_sizes), int(union_size)
        pairs = zip(input_sizes, hidden_sizes, strict=True)
        self.modalities = nn.ModuleList(nn.LSTMCell(i + union_size, h) for i, h in pairs)
        self.union = nn.LSTMCell(sum(hidden_sizes), union_size)

    def initial_state(self, batch: int, device: torch.device | None = None) -> State:
        """Zero (h, c) for each modality, then the union's."""
        sizes = [*self.hidden_sizes, self.union_size]
        return [(torch.zeros(batch, s, device=device), torch.zeros(batch, s, device=device)) for s in sizes]

    def forward(self, inputs: Sequence[torch.Tensor], state: State) -> tuple[list[torch.Tensor], State]:
        union_h = state[-1][0]
        new_state: State = []
        for cell, x, hc in zip(self.modalities, inputs, state[:-1], strict=True):
            new_state.append(cell(torch.cat([x, union_h], dim=-1), hc))
        new_state.append(self.union(torch.cat([h for h, _ in new_state], dim=-1), state[-1]))
        return [h for h, _ in new_state[:-1]], new_state


class FlatLSTM(nn.Module):
    """The same step interface with one LSTM of `hidden` units over the concatenated inputs.

    Every modality's output is that one hidden state.
    """

    def __init__(self, input_sizes: Sequence[int], hidden: int) -> None:
        super().__init__()
        self.count, self.hidden = len(input_sizes), int(hidden)
        self.cell = nn.LSTMCell(sum(input_sizes), hidden)

    def initial_state(self, batch: int, device: torch.device | None = None) -> State:
        return [(torch.zeros(batch, self.hidden, device=device), torch.zeros(batch, self.hidden, device=device))]

    def forward(self, inputs: Sequence[torch.Tensor], state: State) -> tuple[list[torch.Tensor], State]:
        h, c = self.cell(torch.cat(list(inputs), dim=-1), state[0])
        return [h] * self.count, [(h, c)]
