"""Stochastic SARNN training throughput: batched CNN against frame by frame, and FLOP/s against matmul, same run.

The model is paper 001's model 6 at its default size (64 x 64 stereo, 5 points
per image, CNN widths 16 and 32), trained on random images and joints in
batches of 7 sequences (paper 001, Sec. IV-B) of `--frames` time steps (200 in
the paper's episodes). Two ways to run the same network, each in its own
spawned process so that its peak memory (max RSS) is its own:

- batched: the encoder CNN takes every frame of the batch in one call and the
  decoder every step in one call (what training uses);
- frame by frame: the CNNs run inside the time loop, one frame per call (the
  reference; the outputs are the same, tests/test_train_ssarnn.py checks).

For each: training frames/s (forward, backward and Adam step; a frame is one
stereo pair of one sequence), peak RSS, and the achieved FLOP/s (FLOPs of one
step counted by torch.utils.flop_counter) over the FLOP/s of a 1024 x 1024
float32 matmul measured in the same process with the same threads.

Goals (issue 9): batched at least 1.5x the frames/s of frame by frame at no
more memory; achieved FLOP/s at least 70 % of matmul's.

Usage: python bench/train_ssarnn.py [--frames 200] [--steps 3] [--threads N]
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import resource
import sys
import time
from pathlib import Path

# Run as `python bench/train_ssarnn.py`, this file's folder must not shadow the repository's packages.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

BATCH = 7  # paper 001, Sec. IV-B
IMAGE_HW = (64, 64)  # paper 001, Sec. IV-A


def matmul_flops(threads: int, size: int = 1024, seconds: float = 2.0) -> float:
    import torch

    torch.set_num_threads(threads)
    a, b = torch.rand(size, size), torch.rand(size, size)
    torch.mm(a, b)
    count, began = 0, time.perf_counter()
    while time.perf_counter() - began < seconds:
        torch.mm(a, b)
        count += 1
    return 2 * size**3 * count / (time.perf_counter() - began)


def _measure(frame_by_frame: bool, frames: int, steps: int, threads: int, queue: multiprocessing.Queue) -> None:
    import torch
    from torch.utils.flop_counter import FlopCounterMode

    from train.models.ssarnn import SSARNNConfig, StochasticSARNN, ssarnn_losses

    torch.set_num_threads(threads)
    torch.manual_seed(0)
    network = StochasticSARNN(SSARNNConfig(), IMAGE_HW, overlap_px=41)
    optimizer = torch.optim.Adam(network.parameters(), lr=1e-4)
    images = torch.rand(BATCH, frames, 2, 3, *IMAGE_HW)
    joints = torch.rand(BATCH, frames, 9) * 2 - 1
    mask = torch.ones(BATCH, frames - 1)

    def step() -> None:
        outputs = network(images, joints, frame_by_frame=frame_by_frame)
        loss = ssarnn_losses(network, outputs, images, joints, mask)["loss"].sum()
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()

    with FlopCounterMode(display=False) as counter:
        step()  # also the warm-up
    began = time.perf_counter()
    for _ in range(steps):
        step()
    seconds = time.perf_counter() - began
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    queue.put({"frames_per_s": BATCH * frames * steps / seconds, "peak_mb": peak_mb,
               "flops_per_s": counter.get_total_flops() * steps / seconds, "matmul": matmul_flops(threads)})


def run(frame_by_frame: bool, frames: int, steps: int, threads: int) -> dict[str, float]:
    context = multiprocessing.get_context("spawn")
    queue = context.Queue()
    process = context.Process(target=_measure, args=(frame_by_frame, frames, steps, threads, queue))
    process.start()
    result = queue.get()
    process.join()
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=200, help="time steps per sequence")
    parser.add_argument("--steps", type=int, default=3, help="timed training steps per variant")
    parser.add_argument("--threads", type=int, default=os.cpu_count() or 1)
    args = parser.parse_args()
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores; batch {BATCH} x {args.frames} frames "
          f"of 64x64 stereo, {args.steps} timed steps, {args.threads} threads")
    batched = run(False, args.frames, args.steps, args.threads)
    single = run(True, args.frames, args.steps, args.threads)
    for name, r in (("batched CNN", batched), ("frame by frame", single)):
        print(f"{name:>15}: {r['frames_per_s']:7.1f} frames/s  peak RSS {r['peak_mb']:7.0f} MB  "
              f"{r['flops_per_s'] / 1e9:6.2f} GFLOP/s = {r['flops_per_s'] / r['matmul']:5.1%} of matmul "
              f"({r['matmul'] / 1e9:.1f} GFLOP/s)")
    print(f"throughput ratio batched / frame by frame: {batched['frames_per_s'] / single['frames_per_s']:.2f}x "
          f"(goal >= 1.5x); memory ratio {batched['peak_mb'] / single['peak_mb']:.2f}x (goal <= 1.0x)")


if __name__ == "__main__":
    main()
