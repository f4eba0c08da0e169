"""Recorder cost against the bare scene loop, per-frame observe cost, and real-time jitter, in the same run.

1. Per scene: wall time of one scripted episode recorded by `teleop.recorder.record`
   (writer, manifest, fsync and all) against the same episode run by the bare
   scene loop (`expert_episode` with images, nothing written); rounds alternate
   the two so load on the machine hits both alike. Goal: at most 1.1x. The
   process's CPU time is printed too: other processes on a shared machine
   distort it far less than wall time (it leaves out waiting for the disk).
2. Per scene: the cost of one `observe()` with and without images (and, for
   the stack, with the paper's full 650x400 render).
3. Jitter of the real-time loop (`RateClock`) at 10 Hz and 70 Hz: idle ticks,
   and a real-time handover recording without images (the jitter) and with the
   camera every frame (whether the machine keeps up: deadlines are absolute, so
   a loop slower than the rate falls further behind). Goal: p99 lateness under
   2 ms on an idle machine; the load average is printed with the figures.

Usage: python bench/record.py [--scenes towel,stack,handover] [--rounds 2] [--seconds 3]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path
from statistics import median

os.environ.setdefault("MUJOCO_GL", "egl")

from teleop.devices.script import ScriptDevice  # noqa: E402
from teleop.rate_clock import RateClock  # noqa: E402
from teleop.recorder import RecordConfig, record  # noqa: E402
from teleop.scenes import SCENES, make_scene  # noqa: E402
from teleop.scenes.rollout import expert_episode  # noqa: E402
from teleop.scenes.stack import PAPER_RENDER_HW  # noqa: E402

RATIO_GOAL = 1.1
JITTER_GOAL_MS = 2.0


def bare_episode_s(scene, position: str) -> tuple[float, float]:
    """(wall, CPU) seconds of one expert episode in the bare loop."""
    start, cpu = time.perf_counter(), time.process_time()
    for _ in expert_episode(scene, position, 0, images=True):
        pass
    return time.perf_counter() - start, time.process_time() - cpu


def recorded_episode_s(scene, position: str, folder: Path) -> tuple[float, float, bool]:
    """(wall, CPU) seconds of one recorded expert episode, and whether it succeeded."""
    config = RecordConfig(task=scene.name, dataset_dir=folder, episodes=1, positions=(position,))
    start, cpu = time.perf_counter(), time.process_time()
    report = record(config, ScriptDevice(), scene=scene)
    return time.perf_counter() - start, time.process_time() - cpu, report.successes == 1


def observe_ms(scene, images: bool, calls: int = 40) -> float:
    scene.observe(images=images)  # first render builds the GL context
    start = time.perf_counter()
    for _ in range(calls):
        scene.observe(images=images)
    return (time.perf_counter() - start) / calls * 1e3


def idle_jitter(rate_hz: float, seconds: float):
    clock = RateClock(rate_hz)
    for tick in range(int(seconds * rate_hz)):
        clock.wait(tick)
    return clock.lateness()


def realtime_recording_jitter(rate_hz: float, seconds: float, folder: Path, images: bool):
    scene = make_scene("handover")
    config = RecordConfig(task="handover", dataset_dir=folder, episodes=1, rate_hz=rate_hz, episode_time_s=seconds,
                          realtime=True, images=images)
    report = record(config, ScriptDevice(), scene=scene)
    scene.close()
    return report.lateness


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", default=",".join(SCENES))
    parser.add_argument("--rounds", type=int, default=2, help="alternating rounds of bare loop and recorder")
    parser.add_argument("--seconds", type=float, default=3.0, help="duration of each jitter measurement")
    args = parser.parse_args()
    load = os.getloadavg()
    print(f"load average at start {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} on {os.cpu_count()} cores")
    missed = []
    with tempfile.TemporaryDirectory() as tmp:
        print("\nrecorder against the bare scene loop, one scripted episode with images")
        for name in args.scenes.split(","):
            scene = make_scene(name)
            position = scene.training_positions[1]
            bare, recorded, bare_cpu, recorded_cpu, ok = [], [], [], [], True
            scene.reset(position, 0, images=True)  # builds the GL context before anything is timed
            for round_ in range(args.rounds):
                order = (0, 1) if round_ % 2 == 0 else (1, 0)  # alternate which goes first
                for which in order:
                    if which == 0:
                        wall, cpu = bare_episode_s(scene, position)
                        bare.append(wall)
                        bare_cpu.append(cpu)
                    else:
                        wall, cpu, success = recorded_episode_s(scene, position, Path(tmp) / f"{name}{round_}")
                        recorded.append(wall)
                        recorded_cpu.append(cpu)
                        ok &= success
            ratio = median(recorded) / median(bare)
            cpu_ratio = median(recorded_cpu) / median(bare_cpu)
            print(f"  {name:<8} bare {median(bare):6.2f} s  recorder {median(recorded):6.2f} s  "
                  f"ratio {ratio:4.2f}  (CPU time: {median(bare_cpu):5.2f} s, {median(recorded_cpu):5.2f} s, "
                  f"ratio {cpu_ratio:4.2f})  success {ok}")
            if ratio > RATIO_GOAL:
                missed.append(f"{name} recorder ratio {ratio:.2f} > {RATIO_GOAL}")
            print(f"           observe: {observe_ms(scene, False):6.3f} ms without images, "
                  f"{observe_ms(scene, True):6.2f} ms with images")
            scene.close()
            if name == "stack":
                paper = make_scene("stack", render_size=PAPER_RENDER_HW)
                paper.reset("C", 0, images=False)
                print(f"           observe with the paper's {PAPER_RENDER_HW[1]}x{PAPER_RENDER_HW[0]} render: "
                      f"{observe_ms(paper, True):6.2f} ms")
                paper.close()

        print(f"\nreal-time loop lateness ({args.seconds:g} s each)")
        for rate in (10.0, 70.0):
            idle = idle_jitter(rate, args.seconds)
            busy = realtime_recording_jitter(rate, args.seconds, Path(tmp) / f"rt{rate:g}", images=False)
            full = realtime_recording_jitter(rate, args.seconds, Path(tmp) / f"rti{rate:g}", images=True)
            print(f"  {rate:4.0f} Hz idle ticks:                 {idle.line()}")
            print(f"  {rate:4.0f} Hz handover recording:         {busy.line()}")
            print(f"  {rate:4.0f} Hz same, camera every frame:   {full.line()}")
            for label, lateness in (("idle", idle), ("recording", busy)):
                if lateness.p99_ms > JITTER_GOAL_MS:
                    missed.append(f"{rate:g} Hz {label} p99 {lateness.p99_ms:.2f} ms > {JITTER_GOAL_MS} ms")
    load = os.getloadavg()
    print(f"\nload average at the end {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")
    print("goals met" if not missed else "goals missed: " + "; ".join(missed))
    return 0


if __name__ == "__main__":
    sys.exit(main())
