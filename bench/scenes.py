"""Scene speed against the bare MuJoCo loop (mj_step and Renderer on the same model), in the same run.

For each scene: physics steps/s through `Scene.advance` vs a bare `mj_step`
loop; rendered frames/s through `Scene.render` (which includes resizing to the
stored size) vs a bare `Renderer.render`; and the time for one whole expert
episode with images every command step vs the bare loop doing the same number
of physics steps and renders. Goals: dpl's overhead at most 15 %, one towel
episode (200 steps, stereo) under 10 s.

Usage: python bench/scenes.py [--scenes towel,stack,handover] [--seconds 2]
"""

from __future__ import annotations

import argparse
import os
import sys
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402

from teleop.scenes import SCENES, make_scene  # noqa: E402

OVERHEAD_GOAL = 0.15
TOWEL_EPISODE_GOAL_S = 10.0


def bare_steps_per_s(model: mujoco.MjModel, seconds: float) -> float:
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        for _ in range(50):
            mujoco.mj_step(model, data)
        steps += 50
    return steps / (time.perf_counter() - start)


def dpl_steps_per_s(scene, seconds: float) -> float:
    dt = scene.model.opt.timestep
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        scene.advance(50 * dt)
        steps += 50
    return steps / (time.perf_counter() - start)


def bare_frames_per_s(model: mujoco.MjModel, data: mujoco.MjData, camera: str, size: tuple[int, int],
                      seconds: float) -> float:
    renderer = mujoco.Renderer(model, *size)
    renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
    frames, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        renderer.update_scene(data, camera=camera)
        renderer.render()
        frames += 1
    elapsed = time.perf_counter() - start
    renderer.close()
    return frames / elapsed


def dpl_frames_per_s(scene, camera: str, seconds: float) -> float:
    frames, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        scene.render(camera)
        frames += 1
    return frames / (time.perf_counter() - start)


def expert_episode(scene, position: str) -> tuple[float, int, bool]:
    """Seconds for one expert episode with images every step; physics steps taken; success."""
    start = time.perf_counter()
    obs = scene.reset(position, seed=0)
    expert = scene.expert()
    for _ in range(expert.steps):
        scene.command(expert.act(obs))
        scene.advance(1.0 / expert.rate_hz)
        obs = scene.observe(images=True)
    elapsed = time.perf_counter() - start
    steps = int(round(scene.time / scene.model.opt.timestep))
    return elapsed, steps, scene.success()


def bare_episode(model: mujoco.MjModel, steps: int, renders: int, cameras: dict) -> float:
    """The bare loop doing the same physics steps and renders as an expert episode."""
    data = mujoco.MjData(model)
    renderers = {name: mujoco.Renderer(model, *spec.render) for name, spec in cameras.items()}
    for renderer in renderers.values():
        renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
    per_render = max(1, steps // max(renders, 1))
    start = time.perf_counter()
    mujoco.mj_forward(model, data)
    done = 0
    for _ in range(renders):
        for _ in range(per_render):
            mujoco.mj_step(model, data)
        done += per_render
        for name, renderer in renderers.items():
            renderer.update_scene(data, camera=name)
            renderer.render()
    for _ in range(max(0, steps - done)):
        mujoco.mj_step(model, data)
    elapsed = time.perf_counter() - start
    for renderer in renderers.values():
        renderer.close()
    return elapsed


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", default=",".join(SCENES))
    parser.add_argument("--seconds", type=float, default=2.0, help="duration of each rate measurement")
    args = parser.parse_args()
    missed = []
    for name in args.scenes.split(","):
        scene = make_scene(name)
        position = "C" if "C" in scene.positions else next(iter(scene.positions))
        scene.reset(position, seed=0)
        print(f"\n{name}: timestep {scene.model.opt.timestep * 1e3:.1f} ms, cameras "
              + ", ".join(f"{c} {s.render[1]}x{s.render[0]}->{s.store[1]}x{s.store[0]}" for c, s in scene.cameras.items()))
        bare = bare_steps_per_s(scene.model, args.seconds)
        ours = dpl_steps_per_s(scene, args.seconds)
        print(f"  physics     bare {bare:9.0f} steps/s   dpl {ours:9.0f} steps/s   ratio {ours / bare:5.2f}")
        for camera, spec in scene.cameras.items():
            bare_fps = bare_frames_per_s(scene.model, scene.data, camera, spec.render, args.seconds)
            dpl_fps = dpl_frames_per_s(scene, camera, args.seconds)
            print(f"  render {camera:<5} bare {bare_fps:7.0f} frames/s  dpl {dpl_fps:7.0f} frames/s  "
                  f"ratio {dpl_fps / bare_fps:5.2f}")
        elapsed, steps, ok = expert_episode(scene, position)
        expert = scene.expert()
        reference = bare_episode(scene.model, steps, expert.steps, scene.cameras)
        overhead = elapsed / reference - 1.0
        print(f"  expert episode at {position}: {expert.steps} commands, {steps} physics steps, images every step: "
              f"{elapsed:.2f} s (bare loop {reference:.2f} s, overhead {overhead * 100:+.0f} %), success {ok}")
        if overhead > OVERHEAD_GOAL:
            missed.append(f"{name} episode overhead {overhead * 100:.0f} % > {OVERHEAD_GOAL * 100:.0f} %")
        if name == "towel" and elapsed > TOWEL_EPISODE_GOAL_S:
            missed.append(f"towel episode {elapsed:.1f} s > {TOWEL_EPISODE_GOAL_S} s")
        scene.close()
    print("\n" + ("goals met" if not missed else "goals missed: " + "; ".join(missed)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
