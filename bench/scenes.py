"""Scene speed against the bare MuJoCo loop (mj_step and Renderer on the same model), in the same run.

For each scene: physics steps/s through `Scene.advance` vs a bare `mj_step`
loop; rendered frames/s through `Scene.render` (which includes resizing to the
stored size) vs a bare `Renderer.render`; and the time for one whole expert
episode with images every command step vs the bare loop doing the same number
of physics steps and renders, replaying the controls the expert episode applied
(so both simulate the same contacts). Goals: dpl's overhead at most 15 %, one towel
episode (200 steps, stereo) under 10 s.

Usage: python bench/scenes.py [--scenes towel,stack,handover] [--seconds 2]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from statistics import median

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from teleop.scenes import SCENES, make_scene  # noqa: E402
from teleop.scenes.rollout import expert_episode  # noqa: E402

OVERHEAD_GOAL = 0.15
TOWEL_EPISODE_GOAL_S = 10.0


def copy_state(model: mujoco.MjModel, source: mujoco.MjData) -> mujoco.MjData:
    """A bare MjData in the scene's current state, so both loops simulate the same contacts."""
    data = mujoco.MjData(model)
    mujoco.mj_copyData(data, model, source)
    return data


def bare_steps_per_s(model: mujoco.MjModel, data: mujoco.MjData, seconds: float) -> float:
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


def bare_frames_per_s(renderer: mujoco.Renderer, data: mujoco.MjData, camera: str, seconds: float) -> float:
    frames, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        renderer.update_scene(data, camera=camera)
        renderer.render()
        frames += 1
    return frames / (time.perf_counter() - start)


def dpl_frames_per_s(scene, camera: str, seconds: float) -> float:
    frames, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        scene.render(camera)
        frames += 1
    return frames / (time.perf_counter() - start)


def timed_expert_episode(scene, position: str) -> tuple[float, float, list[tuple[np.ndarray, ...]], bool]:
    """Wall and CPU seconds for one expert episode with images every step, the controls it applied, and success.

    The controls (ctrl and mocap poses after each command step) let the bare loop
    replay the same motion, with the same contacts, without any dpl code.
    """
    start, cpu = time.perf_counter(), time.process_time()
    controls = []
    for _ in expert_episode(scene, position, seed=0, images=True):
        # after the command, before the advance: what the bare loop applies for this period
        controls.append((scene.data.ctrl.copy(), scene.data.mocap_pos.copy(), scene.data.mocap_quat.copy()))
    elapsed, cpu = time.perf_counter() - start, time.process_time() - cpu
    return elapsed, cpu, controls, scene.success()


def bare_episode(model: mujoco.MjModel, start: mujoco.MjData, controls: list, steps_per_command: int,
                 cameras: dict) -> tuple[float, float]:
    """The bare loop replaying an expert episode's controls: same physics steps and renders, no dpl code.
    Returns wall and CPU seconds."""
    data = copy_state(model, start)
    renderers = {name: mujoco.Renderer(model, *spec.render) for name, spec in cameras.items()}
    for renderer in renderers.values():
        renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
    begin, cpu = time.perf_counter(), time.process_time()
    for ctrl, mocap_pos, mocap_quat in controls:
        data.ctrl[:] = ctrl
        data.mocap_pos[:] = mocap_pos
        data.mocap_quat[:] = mocap_quat
        for _ in range(steps_per_command):
            mujoco.mj_step(model, data)
        for name, renderer in renderers.items():
            renderer.update_scene(data, camera=name)
            renderer.render()
    elapsed, cpu = time.perf_counter() - begin, time.process_time() - cpu
    for renderer in renderers.values():
        renderer.close()
    return elapsed, cpu


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", default=",".join(SCENES))
    parser.add_argument("--seconds", type=float, default=2.0, help="duration of each rate measurement")
    parser.add_argument("--episode-rounds", type=int, default=2, help="alternating rounds of whole episodes")
    args = parser.parse_args()
    missed = []
    for name in args.scenes.split(","):
        scene = make_scene(name)
        position = "C" if "C" in scene.positions else next(iter(scene.positions))
        scene.reset(position, seed=0)
        start_state = copy_state(scene.model, scene.data)
        sizes = ", ".join(f"{c} {s.render[1]}x{s.render[0]}->{s.store[1]}x{s.store[0]}"
                          for c, s in scene.cameras.items())
        print(f"\n{name}: timestep {scene.model.opt.timestep * 1e3:.1f} ms, cameras {sizes}")
        # Rates alternate bare and dpl in short rounds (median of each), so that load
        # on the machine hits both alike.
        rounds, chunk = 5, args.seconds / 5
        bare_data = copy_state(scene.model, start_state)
        steps = [(bare_steps_per_s(scene.model, bare_data, chunk), dpl_steps_per_s(scene, chunk))
                 for _ in range(rounds)]
        bare, ours = median(p[0] for p in steps), median(p[1] for p in steps)
        print(f"  physics     bare {bare:9.0f} steps/s   dpl {ours:9.0f} steps/s   ratio {ours / bare:5.2f}")
        if ours / bare < 1 - OVERHEAD_GOAL:
            missed.append(f"{name} physics ratio {ours / bare:.2f}")
        for camera, spec in scene.cameras.items():
            renderer = mujoco.Renderer(scene.model, *spec.render)
            renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
            pairs = [(bare_frames_per_s(renderer, scene.data, camera, chunk),
                      dpl_frames_per_s(scene, camera, chunk)) for _ in range(rounds)]
            renderer.close()
            bare_fps, dpl_fps = median(p[0] for p in pairs), median(p[1] for p in pairs)
            print(f"  render {camera:<5} bare {bare_fps:7.0f} frames/s  dpl {dpl_fps:7.0f} frames/s  "
                  f"ratio {dpl_fps / bare_fps:5.2f}")
            if dpl_fps / bare_fps < 1 - OVERHEAD_GOAL:
                missed.append(f"{name} render {camera} ratio {dpl_fps / bare_fps:.2f}")
        # Episodes alternate too (dpl, bare, bare, dpl, ...): one episode is long enough for the load to
        # change. The bare loop replays the controls of the first dpl episode (the same seed every time).
        per_command = int(round(1.0 / scene.expert().rate_hz / scene.model.opt.timestep))
        runs, references, ok = [], [], True
        controls: list = []
        for round_ in range(args.episode_rounds):
            for which in (("dpl", "bare") if round_ % 2 == 0 else ("bare", "dpl")):
                if which == "dpl":
                    seconds, cpu, controls, success = timed_expert_episode(scene, position)
                    runs.append((seconds, cpu))
                    ok &= success
                else:
                    references.append(bare_episode(scene.model, start_state, controls, per_command, scene.cameras))
        elapsed, reference = median(r[0] for r in runs), median(r[0] for r in references)
        cpu_overhead = median(r[1] for r in runs) / median(r[1] for r in references) - 1.0
        overhead = elapsed / reference - 1.0
        print(f"  expert episode at {position}: {len(controls)} commands, {len(controls) * per_command} physics "
              f"steps, images every step: {elapsed:.2f} s (bare replay {reference:.2f} s, "
              f"overhead {overhead * 100:+.0f} %; in CPU time {cpu_overhead * 100:+.0f} %), success {ok}")
        if overhead > OVERHEAD_GOAL:
            missed.append(f"{name} episode overhead {overhead * 100:.0f} % > {OVERHEAD_GOAL * 100:.0f} %")
        if name == "towel" and elapsed > TOWEL_EPISODE_GOAL_S:
            missed.append(f"towel episode {elapsed:.1f} s > {TOWEL_EPISODE_GOAL_S} s")
        scene.close()
    print("\n" + ("goals met" if not missed else "goals missed: " + "; ".join(missed)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
