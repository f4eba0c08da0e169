"""Side check of attempt 6: does the softmax transformation's width decide whether a net interpolates?

The smallest version of qdm's problem at B and D. A cue c (where the cups stand: A = 0, C = 0.5,
E = 1) maps to a target y = 0.2 + 0.6 c (where the hand must go, normalized to [0, 1]). A small MLP
learns the three trained pairs, with y as the package's `SoftmaxTransform` distribution over 2000
bins (cross-entropy; decoded by the paper's peak window, "mode", and for the wider Gaussians also by
`decode_fit`, "fit"), or as one regressed value (MSE, the "without softmax" ablation). Then it is
asked at the untrained cues B = 0.25 and D = 0.75 (truth 0.35, 0.65).

A second table anneals the width: the same net trained at 500 bins, then on at ever narrower
widths (STEPS steps each), to see whether a net that learned to interpolate keeps it when its
targets sharpen.

A and C are 600 bins apart here, B 300 from each: the stack run's y range is 0.63 m, so A and C
(20 cm) are 633 bins apart there.

    python docs/results/qdm/attempt-6/sigma_toy.py OUT    # OUT/sigma_toy.md and OUT/sigma_toy.png
"""

from __future__ import annotations

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import torch  # noqa: E402
from torch import nn  # noqa: E402

from train.layers.softmax_transform import SoftmaxTransform  # noqa: E402

BINS, STEPS, SEEDS = 2000, 3000, 3
PANELS: list[tuple[float | None, str]] = [(4.0, "mode"), (16.0, "mode"), (50.0, "mode"), (150.0, "mode"),
                                         (150.0, "fit"), (500.0, "mode"), (500.0, "fit"), (None, "regression")]
ANNEALED = [(500.0, 250.0, 150.0), (500.0, 150.0, 50.0, 16.0, 4.0)]  # widths in training order
TRAINED = torch.tensor([[0.0], [0.5], [1.0]])
UNTRAINED = torch.tensor([[0.25], [0.75]])


def truth(cue: torch.Tensor) -> torch.Tensor:
    return 0.2 + 0.6 * cue


def train_net(sigma: float | tuple[float, ...] | None, seed: int):
    """Train on A, C, E (STEPS steps per width of a tuple, in order; None: regression); return a function
    from (n, 1) cues and a decode to (n,) values, decoded at the last width."""
    torch.manual_seed(seed)
    net = nn.Sequential(nn.Linear(1, 64), nn.Tanh(), nn.Linear(64, 64), nn.Tanh(), nn.Linear(64, BINS if sigma else 1))
    optimizer = torch.optim.Adam(net.parameters(), lr=1e-3)
    for width in (sigma if isinstance(sigma, tuple) else (sigma,)):
        transform = SoftmaxTransform(torch.zeros(1), torch.ones(1), bins=BINS, sigma_bins=width or 1.0)
        goal = transform.encode(truth(TRAINED))[:, 0] if width else truth(TRAINED)
        for _ in range(STEPS):
            out = net(TRAINED)
            loss = -(goal * torch.log_softmax(out, -1)).sum(-1).mean() if width else ((out - goal) ** 2).mean()
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()

    @torch.no_grad()
    def predict(cue: torch.Tensor, decode: str) -> torch.Tensor:
        out = net(cue)
        if not sigma:
            return out[:, 0]
        p = torch.softmax(out, -1)[:, None]
        return (transform.decode_fit(p) if decode == "fit" else transform.decode(p))[:, 0]
    return predict


def row(label: str, decode: str, seed: int, predict) -> str:
    """One table row: the worst error at the trained cues and the decoded B and D."""
    trained_error = (predict(TRAINED, decode) - truth(TRAINED)[:, 0]).abs().max().item()
    b, d = predict(UNTRAINED, decode).tolist()
    return f"| {label} | {decode} | {seed} | {trained_error:.4f} | {b:.3f} | {d:.3f} |"


def main(out: Path) -> None:
    torch.set_num_threads(1)
    out.mkdir(parents=True, exist_ok=True)
    rows = ["| width (bins) | decode | seed | worst error at A, C, E | B (truth 0.350) | D (truth 0.650) |",
            "|---|---|---|---|---|---|"]
    grid = torch.linspace(0, 1, 201)[:, None]
    figure, axes = plt.subplots(2, 4, figsize=(12.0, 6.0), sharex=True, sharey=True)
    nets = {}
    for (sigma, decode), axis in zip(PANELS, axes.flat, strict=True):
        name = f"{sigma:g}" if sigma else "-"
        for seed in range(SEEDS):
            if (sigma, seed) not in nets:  # one net per width and seed, decoded both ways
                nets[sigma, seed] = train_net(sigma, seed)
            predict = nets[sigma, seed]
            rows.append(row(name, decode, seed, predict))
            axis.plot(grid[:, 0], predict(grid, decode), lw=1)
            print(rows[-1], flush=True)
        axis.plot(grid[:, 0], truth(grid)[:, 0], "k:", lw=1)
        axis.plot(TRAINED[:, 0], truth(TRAINED)[:, 0], "ko", ms=4)
        axis.set_title(f"sigma {name} bins, {decode}" if sigma else decode, fontsize=9)
        axis.set_xticks([0, 0.25, 0.5, 0.75, 1.0], list("ABCDE"))
    for axis in axes[:, 0]:
        axis.set_ylabel("decoded target (normalized)")
    figure.suptitle("3 trained cues (dots), truth dotted, one line per seed", fontsize=9)
    figure.tight_layout()
    figure.savefig(out / "sigma_toy.png", dpi=100)
    rows += ["", "Annealed: trained at each width in turn, STEPS steps each, decoded at the last.", "",
             "| widths (bins), in order | decode | seed | worst error at A, C, E | B (truth 0.350) | D (truth 0.650) |",
             "|---|---|---|---|---|---|"]
    for widths in ANNEALED:
        for seed in range(SEEDS):
            predict = train_net(widths, seed)
            for decode in ("mode", "fit"):
                rows.append(row(" > ".join(f"{w:g}" for w in widths), decode, seed, predict))
                print(rows[-1], flush=True)
    (out / "sigma_toy.md").write_text("\n".join(rows) + "\n")


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit("usage: python docs/results/qdm/attempt-6/sigma_toy.py OUT")
    main(Path(sys.argv[1]))
