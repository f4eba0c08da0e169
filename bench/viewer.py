"""What the viewer and the live stream add to one recorded frame, against the frame itself, in the same run.

A session of `--seconds` paced at the task's rate (sleeping to each
deadline, as an interactive recording does), each tick: the keyboard's `read`,
command, advance one period, observe with images (the reference "tick"), the
viewer's `show` (the overview re-rendered as the viewer decides), and the live
stream's `publish` to a WebSocket client subscribed to every channel (so images
are JPEG-encoded). Printed: the mean per frame [ms] of each part, the viewer's
worst frame, one overview render on its own, the ratio of the whole frame to the
reference tick, and the share of the period the additions take. Goal: viewer +
live + keyboard within half the period at the task's rate, on average.

Usage: python bench/viewer.py [--scenes towel,stack,handover] [--seconds 3]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from statistics import mean

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")

from websockets.sync.client import connect  # noqa: E402

from teleop.devices import make_device  # noqa: E402
from teleop.live import LiveStream  # noqa: E402
from teleop.scenes import SCENES, make_scene  # noqa: E402
from teleop.viewer import Hud, Viewer  # noqa: E402

PERIOD_SHARE_GOAL = 0.5
HUD = Hud(episode=1, episodes=1, time_s=0.0, state="recording", device="bench", missed_deadlines=0, successes=0)


def paced_session(parts: dict, rate_hz: float, frames: int) -> dict[str, list[float]]:
    """Run the callables of `parts` in order once per tick at `rate_hz`; their wall times [s] per tick."""
    times: dict[str, list[float]] = {name: [] for name in parts}
    deadline = time.perf_counter()
    for _ in range(frames):
        for name, work in parts.items():
            start = time.perf_counter()
            work()
            times[name].append(time.perf_counter() - start)
        deadline += 1.0 / rate_hz
        time.sleep(max(0.0, deadline - time.perf_counter()))
    return times


def subscribed_client(live: LiveStream, ws) -> None:
    """Subscribe `ws` to every channel `live` advertises."""
    ws.recv(timeout=5)  # serverInfo
    channels = json.loads(ws.recv(timeout=5))["channels"]
    ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": k, "channelId": c["id"]}
                                                             for k, c in enumerate(channels)]}))
    time.sleep(0.3)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", default=",".join(SCENES))
    parser.add_argument("--seconds", type=float, default=3.0, help="session length per scene [s]")
    args = parser.parse_args()
    missed = []
    print(f"{'scene':<9}{'rate':>6}{'tick':>8}{'keys':>7}{'viewer':>8}{'worst':>8}{'overview':>10}{'live':>7}"
          f"{'ratio':>7}{'of period':>11}")
    for name in args.scenes.split(","):
        scene = make_scene(name)
        rate = scene.default_rate_hz
        position = "C" if "C" in scene.positions else next(iter(scene.positions))
        frame = {"obs": scene.reset(position, 0), "command": None}
        keyboard = make_device("keyboard")
        keyboard.connect(scene, rate)
        keyboard.begin_episode(frame["obs"])
        viewer = Viewer(scene, list(scene.cameras))
        live = LiveStream(port=0)
        live.start({stream: {"shape": list(v.shape), "dtype": str(v.dtype), "names": [], "unit": ""}
                    for stream, v in frame["obs"].items()})

        def keys(frame=frame, keyboard=keyboard):
            frame["command"] = keyboard.read(frame["obs"])

        def tick(frame=frame, scene=scene, rate=rate):
            scene.command(frame["command"])
            scene.advance(1.0 / rate)
            frame["obs"] = scene.observe(images=True)

        with connect(live.url, subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"], open_timeout=5,
                     max_size=None) as ws:
            subscribed_client(live, ws)
            times = paced_session({"keys": keys, "tick": tick,
                                   "viewer": lambda frame=frame, viewer=viewer: viewer.show(frame["obs"], HUD),
                                   "live": lambda frame=frame, live=live: live.publish(frame["obs"], 0.0)},
                                  rate, max(2, int(round(args.seconds * rate))))
        start = time.perf_counter()
        viewer.render_overview()
        overview_ms = 1e3 * (time.perf_counter() - start)
        live.close()
        viewer.close()
        keyboard.close()
        scene.close()
        times = {part: values[1:] for part, values in times.items()}  # the first frame creates GL contexts
        ms = {part: 1e3 * mean(values) for part, values in times.items()}
        added = ms["keys"] + ms["viewer"] + ms["live"]
        share = added / (1e3 / rate)
        print(f"{name:<9}{rate:>4g}Hz{ms['tick']:>6.1f}ms{ms['keys']:>5.2f}ms{ms['viewer']:>6.1f}ms"
              f"{1e3 * max(times['viewer']):>6.1f}ms{overview_ms:>8.1f}ms{ms['live']:>5.1f}ms"
              f"{(ms['tick'] + added) / ms['tick']:>6.2f}x{100 * share:>10.0f}%")
        if share > PERIOD_SHARE_GOAL:
            missed.append(f"{name}: viewer + live + keys take {100 * share:.0f} % of the {1e3 / rate:g} ms period")
    print("means per frame after the first (which creates the GL contexts); worst = the viewer's slowest frame; "
          "overview = one overview render alone; "
          "ratio = (tick + keys + viewer + live) / tick; of period = (keys + viewer + live) / (1 / rate)")
    print("goals met" if not missed else "goals missed: " + "; ".join(missed))
    return 0


if __name__ == "__main__":
    sys.exit(main())
