"""Training and inference speed of the models, each figure against a reference measured in the same run.

1. qdm training frames/s at paper 000's configuration (3 sequences of 450 steps,
   65 x 40 images, T = 3, so 151 frames each through the CNN per step; N = 2000)
   with the CNN over all frames of the batch in one call, against the same model
   with the CNN run frame by frame.
2. Achieved FLOP/s of that training step (forward + backward, counted by
   torch.utils.flop_counter) over the FLOP/s of a plain torch matmul measured
   here (goal: at least 50 %).
3. Policy step latency at batch 1 on one CPU thread for qdm and lstm; qdm's
   against its FLOP limit (its step FLOPs at the one-thread matmul rate; goal
   at most 1.5 ms and within 2x of that limit) and against the 23 Hz of
   inference a 70 Hz command rate with T = 3 needs.

Usage: python bench/train.py [--device cpu|cuda] [--repeats 3] [--steps 450]
(runs unchanged on a GPU machine with --device cuda: parts 1 and 2 run there,
part 3 stays on one CPU thread, as a robot's controller would run it).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path
from statistics import median

# Run as `python bench/train.py`, this file would shadow the `train` package: drop its folder from the path.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

import numpy as np  # noqa: E402
import torch  # noqa: E402
from torch.utils.flop_counter import FlopCounterMode  # noqa: E402

from train.models.lstm import LSTMConfig  # noqa: E402
from train.models.lstm_spec import LSTMPolicy  # noqa: E402
from train.models.lstm_spec import build as build_lstm  # noqa: E402
from train.models.qdm import QDMConfig, qdm_losses  # noqa: E402
from train.models.qdm_spec import QDMPolicy  # noqa: E402
from train.models.qdm_spec import build as build_qdm  # noqa: E402

PAPER_EPISODES, PAPER_STEPS, IMAGE_HW = 3, 450, (40, 65)  # paper 000, Sec. IV-C
UNIT = {"pose": {"low": [0.0, 0.0, 0.0], "high": [1.0, 1.0, 1.0]}, "image_hw": list(IMAGE_HW)}
FLOP_GOAL, LATENCY_GOAL_S, INFERENCE_HZ_NEEDED = 0.5, 1.5e-3, 70 / 3


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize()


def _timed(fn, device: torch.device, repeats: int) -> float:
    fn()  # warm-up
    _sync(device)
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        _sync(device)
        times.append(time.perf_counter() - start)
    return median(times)


def paper_batch(device: torch.device, length: int = PAPER_STEPS, horizon: int = 3):
    """Random inputs of paper 000's size: images (B, S+1, 3, H, W), poses (B, S, 3), targets, mask."""
    steps = (length - 1) // horizon
    g = torch.Generator().manual_seed(0)
    images = torch.rand(PAPER_EPISODES, steps + 1, 3, *IMAGE_HW, generator=g).to(device)
    poses = torch.rand(PAPER_EPISODES, steps, 3, generator=g).to(device)
    targets = torch.rand(PAPER_EPISODES, steps, horizon, 3, generator=g).to(device)
    return images, poses, targets, torch.ones(PAPER_EPISODES, steps, device=device)


class FrameByFrame(torch.nn.Module):
    """The same encoder, called once per frame."""

    def __init__(self, encoder: torch.nn.Module) -> None:
        super().__init__()
        self.inner = encoder

    def forward(self, flat: torch.Tensor) -> torch.Tensor:
        return torch.cat([self.inner(flat[k:k + 1]) for k in range(flat.shape[0])])


def frame_by_frame_forward(network, images: torch.Tensor, poses: torch.Tensor):
    """The reference: the same network with its encoder called once per frame."""
    encoder = network.encoder
    network.encoder = FrameByFrame(encoder)
    try:
        return network(images, poses)
    finally:
        network.encoder = encoder


def bench_training(device: torch.device, repeats: int, length: int) -> None:
    network = build_qdm(QDMConfig(), UNIT).to(device)
    optimizer = torch.optim.Adam(network.parameters(), lr=1e-3)
    images, poses, targets, mask = paper_batch(device, length)
    frames = images.shape[0] * images.shape[1]

    def step(forward) -> None:
        losses = qdm_losses(network, forward(images, poses), targets, mask)
        optimizer.zero_grad(set_to_none=True)
        losses["loss"].sum().backward()
        optimizer.step()

    batched = _timed(lambda: step(network), device, repeats)
    single = _timed(lambda: step(lambda i, p: frame_by_frame_forward(network, i, p)), device, max(1, repeats // 2))
    print(f"qdm training step ({PAPER_EPISODES} x {length} steps, {frames} frames, N = 2000) on {device}:")
    print(f"  CNN over all frames in one call: {frames / batched:8.0f} frames/s ({batched * 1e3:.0f} ms/step)")
    print(f"  CNN frame by frame (reference):  {frames / single:8.0f} frames/s ({single * 1e3:.0f} ms/step)")
    print(f"  ratio: {single / batched:.2f}x")

    counter = FlopCounterMode(display=False)
    with counter:
        step(network)
    flops = counter.get_total_flops()
    size = 2048 if device.type == "cuda" else 1024
    a, b = torch.rand(size, size, device=device), torch.rand(size, size, device=device)
    matmul = _timed(lambda: a @ b, device, max(repeats, 5))
    matmul_rate = 2 * size**3 / matmul
    achieved = flops / batched
    print(f"  FLOPs per step (forward + backward): {flops / 1e9:.2f} G; achieved {achieved / 1e9:.1f} GFLOP/s")
    print(f"  torch matmul {size}x{size}: {matmul_rate / 1e9:.1f} GFLOP/s; achieved / matmul = "
          f"{achieved / matmul_rate:.2f} (goal >= {FLOP_GOAL})")


def _latency(policy, obs: dict, repeats: int) -> float:
    policy.reset()
    for _ in range(20):
        policy.step(obs)
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        policy.step(obs)
        times.append(time.perf_counter() - start)
    return median(times)


def bench_policies(repeats: int) -> None:
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        qdm = QDMPolicy(build_qdm(QDMConfig(), UNIT).eval(), QDMConfig(), UNIT)
        rng = np.random.default_rng(0)
        obs = {"obs/images/head": rng.integers(0, 255, (*IMAGE_HW, 3), dtype=np.uint8),
               "obs/ee_pos": np.array([0.0, 0.1, 0.2], np.float32), "obs/gripper": np.array([0.3], np.float32)}
        qdm_s = _latency(qdm, obs, repeats * 100)
        counter = FlopCounterMode(display=False)
        with counter:
            qdm.step(obs)
        size = 256
        a, b = torch.rand(size, size), torch.rand(size, size)
        matmul_rate = 2 * size**3 / _timed(lambda: a @ b, torch.device("cpu"), 50)
        limit = counter.get_total_flops() / matmul_rate
        lstm_norm = {"ranges": {"inputs": {"low": [0.0] * 6, "high": [1.0] * 6},
                                "targets": {"low": [0.0] * 7, "high": [1.0] * 7}}}
        lstm = LSTMPolicy(build_lstm(LSTMConfig(), lstm_norm).eval(), LSTMConfig(), lstm_norm)
        lstm_s = _latency(lstm, {"obs/human/palm": np.zeros(3), "obs/human/elbow": np.zeros(3)}, repeats * 100)
    finally:
        torch.set_num_threads(threads)
    print("policy step at batch 1, one CPU thread:")
    print(f"  qdm:  {qdm_s * 1e3:.2f} ms (goal <= {LATENCY_GOAL_S * 1e3:.1f} ms); FLOP limit "
          f"{limit * 1e3:.2f} ms ({counter.get_total_flops() / 1e6:.1f} MFLOP at {matmul_rate / 1e9:.1f} GFLOP/s "
          f"one-thread matmul {size}x{size}), {qdm_s / limit:.2f}x of it; "
          f"{1 / qdm_s:.0f} Hz = {1 / qdm_s / INFERENCE_HZ_NEEDED:.0f}x the 23 Hz needed")
    print(f"  lstm: {lstm_s * 1e3:.2f} ms ({1 / lstm_s:.0f} Hz; paper 002 ran at 50 Hz)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--device", default="cpu", choices=("cpu", "cuda"))
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--steps", type=int, default=PAPER_STEPS, help="steps per sequence (paper: 450)")
    args = parser.parse_args()
    print(f"load: {os.getloadavg()[0]:.2f} (1-min average), torch threads {torch.get_num_threads()}")
    bench_training(torch.device(args.device), args.repeats, args.steps)
    bench_policies(args.repeats)


if __name__ == "__main__":
    main()
