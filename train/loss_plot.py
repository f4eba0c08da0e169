"""loss.png of a run: training and validation losses over the epochs, log scale."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def plot_losses(rows: Sequence[dict[str, float]], out: Path, title: str) -> Path:
    """One panel per loss term (total first); train solid, valid dashed. Writes `out` atomically."""
    keys = [k[len("train_"):] for k in rows[0] if k.startswith("train_")] if rows else []
    fig, axes = plt.subplots(1, max(len(keys), 1), figsize=(3.6 * max(len(keys), 1), 3.0), squeeze=False)
    epochs = [row["epoch"] for row in rows]
    for ax, key in zip(axes[0], keys, strict=False):
        ax.plot(epochs, [row[f"train_{key}"] for row in rows], label="train")
        valid = [row.get(f"valid_{key}") for row in rows]
        if any(v is not None for v in valid):
            ax.plot(epochs, [float("nan") if v is None else v for v in valid], "--", label="valid")
        ax.set_title(key)
        ax.set_xlabel("epoch")
        if all(row[f"train_{key}"] > 0 for row in rows):
            ax.set_yscale("log")
        ax.grid(alpha=0.3)
    axes[0][0].legend()
    fig.suptitle(title)
    fig.tight_layout()
    tmp = out.with_name("." + out.name + ".tmp.png")
    fig.savefig(tmp, dpi=100)
    plt.close(fig)
    tmp.replace(out)
    return out
