"""A writer SIGKILLed at random frames loses no finished episode, and repair salvages the partial one."""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from dpl_data.dataset import Dataset
from dpl_data.episode_reader import read_episode
from dpl_data.repair import repair_dataset

FRAMES = 40
KILLS = 12

CHILD = textwrap.dedent(f"""
    import sys
    import numpy as np
    from dpl_data.dataset import Dataset

    def frame(e, i):
        return {{"obs/joints": np.float32([e + 0.001 * i + k for k in range(4)]),
                 "obs/gripper": np.float32([i % 2]),
                 "obs/images/head": np.full((16, 16, 3), (7 * e + i) % 256, np.uint8)}}

    dataset = Dataset(sys.argv[1])
    e = 0
    while True:
        writer = dataset.new_episode({{"seed": e}}, block_frames=8, flush_interval_s=0.05)
        for i in range({FRAMES}):
            writer.append(frame(e, i), time=0.1 * i)
            print("frame", e, i, writer.flushed_frames, flush=True)
        writer.finish(success=True)
        print("done", e, flush=True)
        e += 1
""")


def expected(e: int, i: int) -> dict[str, np.ndarray]:
    return {"obs/joints": np.float32([e + 0.001 * i + k for k in range(4)]),
            "obs/gripper": np.float32([i % 2]),
            "obs/images/head": np.full((16, 16, 3), (7 * e + i) % 256, np.uint8)}


def check_frames(path, seed: int, length: int | None = None) -> int:
    with read_episode(path) as episode:
        n = episode.length if length is None else length
        assert episode.length == n
        for name in ("obs/joints", "obs/gripper", "obs/images/head"):
            values = episode[name]
            for i in range(n):
                np.testing.assert_array_equal(values[i], expected(seed, i)[name])
        np.testing.assert_array_equal(episode["time"], 0.1 * np.arange(n))
        return n


@pytest.mark.parametrize("trial", range(KILLS))
def test_sigkill_at_a_random_frame_loses_no_finished_episode(tmp_path, trial):
    rng = np.random.default_rng(1000 + trial)
    kill_after = int(rng.integers(1, 2 * FRAMES + FRAMES // 2))  # lines of output before the kill
    dataset = Dataset.create(tmp_path / "ds", "towel", 10.0)
    child = subprocess.Popen([sys.executable, "-c", CHILD, str(dataset.root)], stdout=subprocess.PIPE, text=True)
    done, current, flushed, lines = [], 0, 0, 0
    assert child.stdout is not None
    for line in child.stdout:
        words = line.split()
        if words[0] == "done":
            done.append(int(words[1]))
            current, flushed = int(words[1]) + 1, 0
        else:
            current, flushed = int(words[1]), int(words[3])
        lines += 1
        if lines >= kill_after:
            child.send_signal(signal.SIGKILL)
            break
    child.wait(timeout=30)
    assert child.returncode == -signal.SIGKILL

    manifest_files = {e["file"] for e in Dataset(dataset.root).episodes}
    for seed in done:
        path = dataset.root / "episodes" / f"episode_{seed:06d}.h5"
        assert check_frames(path, seed) == FRAMES
        assert f"episodes/{path.name}" in manifest_files

    report = repair_dataset(dataset.root)
    repaired = Dataset(dataset.root)
    assert not repaired.partials()
    finished = {e["file"]: e for e in repaired.episodes}
    for seed in done:
        assert finished[f"episodes/episode_{seed:06d}.h5"]["success"] is True
    if report.salvaged:
        (_, episode_file, frames), = report.salvaged
        assert frames >= flushed  # everything flushed before the kill survives
        check_frames(dataset.root / episode_file, current, frames)
        entry = finished[episode_file]
        assert entry["success"] is False and entry["source"] == "repair"
    else:
        assert flushed == 0 or f"episodes/episode_{current:06d}.h5" in finished


def test_a_writer_killed_before_its_first_frame_leaves_a_partial_that_repair_drops(tmp_path):
    """The one moment a writer is not in SWMR mode: the file holds no frame, so dropping it loses nothing."""
    dataset = Dataset.create(tmp_path / "ds", "towel", 10.0)
    code = textwrap.dedent("""
        import os, signal, sys
        from dpl_data.dataset import Dataset
        writer = Dataset(sys.argv[1]).new_episode({"seed": 0})
        os.kill(os.getpid(), signal.SIGKILL)
    """)
    subprocess.run([sys.executable, "-c", code, str(dataset.root)])
    assert len(Dataset(dataset.root).partials()) == 1
    report = repair_dataset(dataset.root)
    assert report.salvaged == [] and [why for _, why in report.dropped] == ["no complete frames to salvage"]
    assert not Dataset(dataset.root).partials() and Dataset(dataset.root).episodes == []
