"""The dataset's exclusive lock, waited for with a timeout: how two writers share one dataset directory.

Why wait: two recorders appending to one dataset each hold the lock for
milliseconds (to pick an episode number, or to rewrite the manifest); refusing
at once made one of them fail whenever the other was inside. flock has no
timeout of its own, so the wait polls; a timeout means a stuck process, and the
error names the lock file.
"""

from __future__ import annotations

import fcntl
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from dpl_data.errors import DatasetError

LOCK_TIMEOUT_S = 30.0  # how long a writer waits for another one's lock before giving up
LOCK_POLL_S = 0.01


@contextmanager
def hold_lock(root: Path, name: str, timeout_s: float = LOCK_TIMEOUT_S) -> Iterator[None]:
    """Hold an exclusive flock on `root/name` (created if absent), waiting up to `timeout_s` [s] for it."""
    try:
        handle = open(root / name, "a")
    except OSError as exc:
        raise DatasetError(f"{root}: cannot write the dataset ({exc.strerror or exc})") from exc
    try:
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError as exc:
                if time.monotonic() >= deadline:
                    raise DatasetError(f"{root}: another process has held {name} for over {timeout_s:g} s; "
                                       "is a writer stuck?") from exc
                time.sleep(LOCK_POLL_S)
        yield
    finally:
        handle.close()
