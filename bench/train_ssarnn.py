"""Stochastic SARNN training throughput: batched CNN against frame by frame, and FLOP/s against matmul, same run.

The model is paper 001's model 6 at its default size (64 x 64 stereo, 5 points
per image, CNN widths 16 and 32), trained on random images and joints in
batches of 7 sequences (paper 001, Sec. IV-B) of `--frames` time steps (200 in
the paper's episodes). Two ways to run the same network, each in its own
spawned process so that its peak memory (max RSS) is its own:

- batched: only the LSTM cells run inside the time loop; the CNNs, heatmaps and
  decoder take every frame of the batch in calls of `cnn_chunk` frames (what
  training uses);
- frame by frame: the CNNs run inside the time loop, one time step (7 frames) per call (the
  reference; the outputs are the same, tests/test_train_ssarnn.py checks).

For each: training frames/s (forward, backward and Adam step; a frame is one
stereo pair of one sequence), peak RSS, and the achieved FLOP/s (FLOPs of one
step counted by torch.utils.flop_counter) over the FLOP/s of a 1024 x 1024
float32 matmul measured in the same process with the same threads; also frames
per CPU-second (user + system time of all threads), which a loaded machine
disturbs less than the wall clock. With
`--repeats N` the two variants alternate N times and each keeps its best run,
so that a burst of load on the shared machine hits both alike.

The images are laid out as training gives them (uint8 frames (H, W, 3) permuted
to (3, H, W), i.e. channels-last in memory). `--keep-freed-memory` starts the
processes with glibc told to keep freed memory instead of returning it to the
kernel (MALLOC_MMAP_THRESHOLD_, MALLOC_TRIM_THRESHOLD_), which spares the page
faults of re-touching every step's feature maps. `--profile` prints where one
batched step spends its time instead (torch.profiler; forward by part of the
network, backward by operation). `--precision bf16` runs the forward pass
under bfloat16 autocast, as `dpl train ssarnn --precision bf16` does, and adds
a bfloat16 matmul reference beside the float32 one. `--compile` runs the
CNN parts (attention-point CNN with its softmax, feature CNN, decoder) through
`torch.compile` in both variants; their FLOPs are counted on an eager step
before, since the counter does not see inside compiled code.

Goals (issue 9): batched at least 1.5x the frames/s of frame by frame at no
more memory; achieved FLOP/s at least 70 % of matmul's.

Usage: python bench/train_ssarnn.py [--frames 200] [--steps 3] [--threads N] [--repeats 1]
                                   [--precision fp32|bf16] [--keep-freed-memory] [--compile] [--profile]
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
KEEP_FREED_MEMORY = {"MALLOC_MMAP_THRESHOLD_": str(2**40), "MALLOC_TRIM_THRESHOLD_": str(2**40)}


def matmul_flops(threads: int, size: int = 1024, seconds: float = 2.0, dtype: str = "fp32") -> float:
    import torch

    from train.trainer import PRECISIONS

    torch.set_num_threads(threads)
    a, b = (torch.rand(size, size, dtype=PRECISIONS[dtype] or torch.float32) for _ in range(2))
    torch.mm(a, b)
    count, began = 0, time.perf_counter()
    while time.perf_counter() - began < seconds:
        torch.mm(a, b)
        count += 1
    return 2 * size**3 * count / (time.perf_counter() - began)


def _problem(frames: int):
    """The network, its optimizer and one batch of random data: images (B, T, 2, 3, H, W), joints, mask."""
    import torch

    from train.models.ssarnn import SSARNNConfig, StochasticSARNN

    torch.manual_seed(0)
    network = StochasticSARNN(SSARNNConfig(), IMAGE_HW, overlap_px=41)
    optimizer = torch.optim.Adam(network.parameters(), lr=1e-4)
    images = torch.rand(BATCH, frames, 2, *IMAGE_HW, 3).permute(0, 1, 2, 5, 3, 4)  # as ssarnn_spec lays them out
    joints = torch.rand(BATCH, frames, 9) * 2 - 1
    return network, optimizer, images, joints, torch.ones(BATCH, frames - 1)


def _training_step(frame_by_frame: bool, frames: int, precision: str = "fp32"):
    import torch
    from torch.autograd.profiler import record_function

    from train.models.ssarnn import ssarnn_losses
    from train.trainer import autocast

    network, optimizer, images, joints, mask = _problem(frames)

    def step() -> None:  # the labels are for --profile and cost nothing without a profiler
        with autocast(torch.device("cpu"), precision):  # the trainer's
            outputs = network(images, joints, frame_by_frame=frame_by_frame)
            with record_function("losses"):
                loss = ssarnn_losses(network, outputs, images, joints, mask)["loss"].sum()
        optimizer.zero_grad(set_to_none=True)
        with record_function("backward"):
            loss.backward()
        with record_function("adam"):
            optimizer.step()

    return network, step


def _measure(frame_by_frame: bool, frames: int, steps: int, threads: int, precision: str, compile_cnns: bool,
             queue: multiprocessing.Queue) -> None:
    import torch
    from torch.utils.flop_counter import FlopCounterMode

    torch.set_num_threads(threads)
    network, step = _training_step(frame_by_frame, frames, precision)
    with FlopCounterMode(display=False) as counter:
        step()  # also the warm-up
    compile_s = 0.0
    if compile_cnns:
        network.compile_parts()  # what `dpl train ssarnn --compile` runs
        began = time.perf_counter()
        step()  # compiles (the last, shorter chunk compiles a second shape)
        compile_s = time.perf_counter() - began
    began, cpu_began = time.perf_counter(), time.process_time()
    for _ in range(steps):
        step()
    seconds, cpu_seconds = time.perf_counter() - began, time.process_time() - cpu_began
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    queue.put({"frames_per_s": BATCH * frames * steps / seconds, "peak_mb": peak_mb,
               "frames_per_cpu_s": BATCH * frames * steps / cpu_seconds,
               "flops_per_s": counter.get_total_flops() * steps / seconds, "matmul": matmul_flops(threads),
               "compile_s": compile_s,
               "matmul_bf16": matmul_flops(threads, dtype="bf16") if precision == "bf16" else None})


def run(frame_by_frame: bool, frames: int, steps: int, threads: int, precision: str = "fp32",
        compile_cnns: bool = False) -> dict[str, float]:
    context = multiprocessing.get_context("spawn")
    queue = context.Queue()
    process = context.Process(target=_measure,
                              args=(frame_by_frame, frames, steps, threads, precision, compile_cnns, queue))
    process.start()
    result = queue.get()
    process.join()
    return result


def _label(module, label: str) -> None:
    """Wrap each call of `module` in a profiler range named `label`."""
    from torch.autograd.profiler import record_function

    scope = {}
    module.register_forward_pre_hook(lambda m, i: scope.update(r=record_function(label).__enter__()))
    module.register_forward_hook(lambda m, i, o: scope["r"].__exit__(None, None, None))


def profile(frames: int, threads: int, precision: str = "fp32") -> list[tuple[str, float]]:
    """(part, seconds) of one batched training step: forward by part of the network, backward by operation."""
    import torch
    from torch.autograd.profiler import record_function
    from torch.profiler import ProfilerActivity
    from torch.profiler import profile as torch_profile

    torch.set_num_threads(threads)
    network, step = _training_step(False, frames, precision)
    modules = {"encoder.points": "points CNN", "encoder.features": "features CNN", "decoder.heatmap": "heatmaps",
               "decoder": "decoder", "rnn": "LSTM cells"}
    for name, label in modules.items():
        _label(network.get_submodule(name), label)
    attend = network.encoder.attend

    def labelled_attend(images):
        with record_function("attend"):
            return attend(images)

    network.encoder.attend = labelled_attend
    # the decoder's convolutions run as convolutions with (out, in) weights: each layer has its own shape
    a, b = network.config.channels
    k = network.config.points
    layers = {(a, 3): f"encoder conv 3->{a} (both CNNs)", (b, a): f"encoder conv {a}->{b} (both CNNs)",
              (k, b): f"encoder conv {b}->{k} (both CNNs)", (b, k): f"decoder conv {k}->{b}",
              (a, b): f"decoder conv {b}->{a}", (3, a): f"decoder conv {a}->3"}
    step()  # warm-up
    with torch_profile(activities=[ProfilerActivity.CPU], record_shapes=True) as prof:
        with record_function("step"):
            step()
    spent: dict[str, float] = {}
    for e in prof.key_averages(group_by_input_shape=True):
        spent[e.key] = spent.get(e.key, 0.0) + e.cpu_time_total / 1e6
        if e.key == "aten::convolution_backward" and tuple(e.input_shapes[2][:2]) in layers:
            label = f"backward: {layers[tuple(e.input_shapes[2][:2])]}"
            spent[label] = spent.get(label, 0.0) + e.self_cpu_time_total / 1e6
    leaky = spent.get("aten::leaky_relu_backward", 0.0)
    convs = {label: seconds for label, seconds in spent.items() if label.startswith("backward: ")}
    rows = [("forward: attention-point CNN", spent["points CNN"]),
            ("forward: spatial softmax (points of the maps)", spent["attend"] - spent["points CNN"]),
            ("forward: LSTM cells (the time loop)", spent["LSTM cells"]),
            ("forward: feature CNN", spent["features CNN"]),
            ("forward: heatmaps", spent["heatmaps"]),
            ("forward: decoder (heatmaps x features, 3 convolutions)", spent["decoder"] - spent["heatmaps"]),
            ("forward: rest (heads, stacking, copies)", spent["step"] - spent["losses"] - spent["backward"]
             - spent["adam"] - spent["attend"] - spent["LSTM cells"] - spent["features CNN"] - spent["decoder"]),
            ("losses", spent["losses"]),
            *sorted(convs.items(), key=lambda kv: -kv[1]),
            ("backward: LeakyReLU", leaky),
            ("backward: rest (softmax, heatmaps, LSTM, losses, ...)", spent["backward"] - sum(convs.values()) - leaky),
            ("Adam", spent["adam"]), ("whole step", spent["step"])]
    return rows


def bf16_reference(r: dict[str, float]) -> str:
    if r["matmul_bf16"] is None:
        return ""
    return f"= {r['flops_per_s'] / r['matmul_bf16']:5.1%} of bf16 matmul ({r['matmul_bf16'] / 1e9:.1f} GFLOP/s)  "


def compile_note(r: dict[str, float]) -> str:
    return f"compiled in {r['compile_s']:.0f} s  " if r["compile_s"] else ""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=200, help="time steps per sequence")
    parser.add_argument("--steps", type=int, default=3, help="timed training steps per variant")
    parser.add_argument("--threads", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--repeats", type=int, default=1, help="alternating runs per variant; the best is kept")
    parser.add_argument("--precision", choices=("fp32", "bf16"), default="fp32",
                        help="bf16: bfloat16 autocast of the forward pass")
    parser.add_argument("--keep-freed-memory", action="store_true", help="glibc keeps freed memory (no trimming)")
    parser.add_argument("--compile", action="store_true", help="the CNN parts through torch.compile")
    parser.add_argument("--profile", action="store_true", help="where one batched step spends its time")
    args = parser.parse_args()
    if args.keep_freed_memory:
        os.environ.update(KEEP_FREED_MEMORY)  # the spawned processes start with it
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores; batch {BATCH} x {args.frames} frames "
          f"of 64x64 stereo, {args.steps} timed steps, {args.threads} threads, {args.precision}"
          f"{', freed memory kept' if args.keep_freed_memory else ''}{', CNNs compiled' if args.compile else ''}")
    if args.profile:
        rows = profile(args.frames, args.threads, args.precision)
        for label, seconds in rows:
            print(f"{label:>58}: {seconds * 1e3:9.1f} ms  {seconds / rows[-1][1]:6.1%}")
        return
    runs: dict[str, list[dict[str, float]]] = {"batched CNN": [], "frame by frame": []}
    for _ in range(args.repeats):
        runs["batched CNN"].append(run(False, args.frames, args.steps, args.threads, args.precision, args.compile))
        runs["frame by frame"].append(run(True, args.frames, args.steps, args.threads, args.precision, args.compile))
    best = {name: max(results, key=lambda r: r["frames_per_s"]) for name, results in runs.items()}
    for name, r in best.items():
        spread = ", ".join(f"{x['frames_per_s']:.1f}" for x in runs[name])
        print(f"{name:>15}: {r['frames_per_s']:7.1f} frames/s  peak RSS {r['peak_mb']:7.0f} MB  "
              f"{r['flops_per_s'] / 1e9:6.2f} GFLOP/s = {r['flops_per_s'] / r['matmul']:5.1%} of matmul "
              f"({r['matmul'] / 1e9:.1f} GFLOP/s)  {bf16_reference(r)}{r['frames_per_cpu_s']:.1f} frames per CPU-s  "
              f"{compile_note(r)}[runs: {spread} frames/s]")
    batched, single = best["batched CNN"], best["frame by frame"]
    print(f"throughput ratio batched / frame by frame: {batched['frames_per_s'] / single['frames_per_s']:.2f}x "
          f"(goal >= 1.5x); memory ratio {batched['peak_mb'] / single['peak_mb']:.2f}x (goal <= 1.0x); "
          f"load average {os.getloadavg()[0]:.2f} at the end")


if __name__ == "__main__":
    main()
