"""Two processes recording into one dataset: every episode either of them finished is in the manifest.

Before the lock waited, one writer's lock attempt was refused at once whenever
the other held it, and a refused manifest update inside finish() reported a
committed episode as failed.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap
import time
import warnings

import numpy as np
import pytest

from dpl_data.dataset import Dataset
from dpl_data.errors import DplWarning

EPISODES_EACH = 12

WRITER = textwrap.dedent(f"""
    import sys, time, warnings
    from pathlib import Path
    import numpy as np
    from dpl_data.dataset import Dataset
    from dpl_data.errors import DplWarning

    warnings.simplefilter("error", DplWarning)  # a finished episode left out of the manifest fails the writer
    root, who, timeout = Path(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3])
    while not (root / "go").exists():  # start both writers at the same moment
        time.sleep(0.001)
    dataset = Dataset(root)
    dataset.lock_timeout_s = timeout
    for e in range({EPISODES_EACH}):
        writer = dataset.new_episode({{"seed": 1000 * who + e}})
        for i in range(2):
            writer.append({{"obs/joints": np.float32([who, e, i]), "obs/images/head": np.zeros((8, 8, 3), np.uint8)}},
                          time=0.1 * i)
        print(writer.finish(success=True).name, flush=True)
""")


def run_two_writers(root, timeout: float) -> list[subprocess.CompletedProcess]:
    children = [subprocess.Popen([sys.executable, "-c", WRITER, str(root), str(who), str(timeout)],
                                 stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for who in (1, 2)]
    time.sleep(0.5)  # both imported and waiting
    (root / "go").touch()
    results = []
    for child in children:
        out, err = child.communicate(timeout=120)
        results.append(subprocess.CompletedProcess(child.args, child.returncode, out, err))
    (root / "go").unlink()
    return results


def test_two_processes_writing_one_dataset_leave_every_episode_in_the_manifest(tmp_path):
    dataset = Dataset.create(tmp_path / "ds", "towel", 10.0)
    results = run_two_writers(dataset.root, timeout=30.0)
    for result in results:
        assert result.returncode == 0, result.stderr
    finished = sorted(name for result in results for name in result.stdout.split())
    files = sorted(p.name for p in (dataset.root / "episodes").glob("episode_*.h5"))
    manifest = Dataset(dataset.root).episodes
    assert len(finished) == len(set(finished)) == 2 * EPISODES_EACH
    assert files == finished
    assert sorted(e["file"].removeprefix("episodes/") for e in manifest) == files
    assert sorted(e["seed"] for e in manifest) == sorted(1000 * w + e for w in (1, 2) for e in range(EPISODES_EACH))
    assert not Dataset(dataset.root).partials()


def test_a_manifest_update_that_times_out_still_returns_the_committed_episode(tmp_path):
    """finish() after the rename never raises: it warns, and dpl repair enters the episode."""
    from dpl_data.repair import repair_dataset

    dataset = Dataset.create(tmp_path / "ds", "towel", 10.0)
    writer = dataset.new_episode({"seed": 5})
    writer.append({"obs/joints": np.float32([1, 2])}, time=0.0)
    dataset.lock_timeout_s = 0.05
    with Dataset(dataset.root).lock(), warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        path = writer.finish(success=True)
    assert path.is_file() and path.name == "episode_000000.h5"
    assert [w.category for w in caught] == [DplWarning] and "dpl repair" in str(caught[0].message)
    assert "held .lock" in writer.manifest_error
    assert Dataset(dataset.root).episodes == []
    repair_dataset(dataset.root)
    assert [e["seed"] for e in Dataset(dataset.root).episodes] == [5]


def test_an_episode_that_does_not_fit_the_dataset_is_refused_before_it_is_committed(tmp_path):
    dataset = Dataset.create(tmp_path / "ds", "towel", 10.0)
    first = dataset.new_episode({})
    first.append({"obs/joints": np.float32([1, 2])}, time=0.0)
    first.finish()
    other = dataset.new_episode({})
    other.append({"obs/joints": np.float32([1, 2, 3])}, time=0.0)
    with pytest.raises(Exception, match="shape"):
        other.finish()
    assert sorted(p.name for p in (dataset.root / "episodes").iterdir()) == [
        ".episode_000001.h5.partial", "episode_000000.h5"]
