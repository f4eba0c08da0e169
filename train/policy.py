"""`load_policy(run)`: any trained run as a policy with `.reset()` and `.step(obs) -> (H, D)` commands.

The run directory says which model it holds; its ModelSpec rebuilds the
network from config.json and normalization.json, the weights come from best.pt
(or checkpoint.pt) loaded as untrusted data, and the model's adapter turns
observations into denormalized commands. The evaluator and the recorder's
script device use this one entry point for every model.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from train.errors import RunError
from train.models import model_spec
from train.models.spec import Policy
from train.run_dir import BEST, CHECKPOINT, EMA, load_checkpoint, load_network_state, read_run

WEIGHTS = {"best": BEST, "last": CHECKPOINT, "ema": EMA}  # load_policy's weights= names and the files they read


def load_policy(run: str | os.PathLike[str], weights: str = "best") -> Policy:
    """The policy of `run` with its best weights (`weights="last"`: checkpoint.pt, "ema": ema.pt), on the CPU,
    in eval mode."""
    run = Path(run)
    stored = read_run(run)
    spec = model_spec(str(stored["model"]))
    try:
        config = spec.config(**stored["config"])
    except TypeError as exc:
        raise RunError(f"{run / 'config.json'}: does not fit the {spec.name} config ({exc})") from exc
    path = run / WEIGHTS.get(weights, "")
    if weights not in WEIGHTS:
        raise RunError(f"weights must be 'best', 'last' or 'ema', got {weights!r}")
    if weights == "ema" and not path.is_file():
        raise RunError(f"{run}: no {EMA}; the run was trained without --ema")
    network = spec.build(config, stored["normalization"])
    if network.state_dict():
        load_network_state(network, load_checkpoint(path, spec.name)["network"], path)
    network.eval()
    return spec.make_policy(network, config, stored["normalization"])


def lower_hidden_state(policy: Policy) -> np.ndarray | None:
    """The hidden states h of the lower (per-modality) LSTMs after the last `step`, concatenated (S,).

    For a policy whose `state` is the hierarchical LSTM's list of (h, c) per LSTM, the union LSTM
    last (qdm, ssarnn); None for a policy without one (lstm, promp) or before the first step.
    The evaluator projects these onto two PCA dimensions (paper 000 Fig. 5, paper 001 Fig. 5).
    """
    state = getattr(policy, "state", None)
    if not isinstance(state, list | tuple) or len(state) < 2:
        return None
    lower = [hc[0] for hc in state[:-1] if isinstance(hc, tuple | list) and len(hc) == 2]
    if not lower:
        return None
    return np.concatenate([np.asarray(h.detach().cpu().numpy(), np.float32).reshape(-1) for h in lower])
