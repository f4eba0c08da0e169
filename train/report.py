"""Parameters and FLOPs of QDM-RNN at paper 000's configuration, beside its Table II.

`python -m train.report` prints one row per input size. FLOPs are those of one
inference step (one image and pose in, T poses out) counted by
`torch.utils.flop_counter` (a multiply-add is 2 FLOPs), as the paper's "FLOPs"
of a model at a resolution.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch.utils.flop_counter import FlopCounterMode

from train.models.qdm import QDMConfig
from train.models.qdm_spec import build

PAPER_PARAMETERS = 1.27e6  # paper 000, Table II
PAPER_FLOPS = {(45, 60): 32.4e6, (450, 600): 3.5e9}  # paper 000, Table II, (H, W) from "60 x 45", "600 x 450"
UNIT_NORMALIZATION = {"pose": {"low": [0.0, 0.0, 0.0], "high": [1.0, 1.0, 1.0]}}


@dataclass(frozen=True)
class CostRow:
    height: int
    width: int
    parameters: int
    step_flops: int
    by_module: dict[str, int]
    paper_flops: float | None


def parameter_groups(config: QDMConfig) -> dict[str, int]:
    """Parameters per top-level part of the network."""
    network = build(config, UNIT_NORMALIZATION)
    return {name: sum(p.numel() for p in child.parameters()) for name, child in network.named_children()}


def step_cost(config: QDMConfig, height: int, width: int) -> CostRow:
    """FLOPs of one inference step at (height, width) pixels, by module."""
    network = build(config, UNIT_NORMALIZATION).eval()
    image, pose = torch.rand(1, 3, height, width), torch.rand(1, 3)
    counter = FlopCounterMode(display=False, depth=1)
    with counter:
        network.step(image, pose, network.initial_state(1))
    # step() is not forward(), so the counter names modules by class: the encoder, the LSTMs, the Linear heads
    counts = {name: sum(v.values()) for name, v in counter.get_flop_counts().items()}
    by_module = {"encoder": counts.get("PointEncoder", 0),
                 "rnn": counts.get("HierarchicalLSTM", 0) + counts.get("FlatLSTM", 0),
                 "heads": counts.get("Linear", 0)}
    return CostRow(height, width, sum(p.numel() for p in network.parameters()), counter.get_total_flops(),
                   by_module, PAPER_FLOPS.get((height, width)))


def main() -> None:
    config = QDMConfig()
    groups = parameter_groups(config)
    total = sum(groups.values())
    print(f"parameters: {total:,} (paper 000: {PAPER_PARAMETERS:,.0f}); "
          + ", ".join(f"{k} {v:,}" for k, v in groups.items() if v))
    print("| input (W x H) | FLOPs per step | paper 000 | encoder CNN | LSTMs | heads |")
    print("|---|---|---|---|---|---|")
    for height, width in ((45, 60), (40, 65), (450, 600)):
        row = step_cost(config, height, width)
        paper = f"{row.paper_flops / 1e6:,.1f} M" if row.paper_flops else "-"
        heads = row.by_module["heads"]
        print(f"| {width} x {height} | {row.step_flops / 1e6:,.1f} M | {paper} | "
              f"{row.by_module.get('encoder', 0) / 1e6:,.1f} M | {row.by_module.get('rnn', 0) / 1e6:,.2f} M | "
              f"{heads / 1e6:,.2f} M |")


if __name__ == "__main__":
    main()
