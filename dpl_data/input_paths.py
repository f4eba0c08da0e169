"""What kind of thing a path names, checked before anything opens it: every command's inputs and outputs.

Why one place: opening a FIFO blocks until someone writes to it (`dpl info
pipe.h5` hung), a directory where a file belongs fails deep inside h5py or
json, and a dangling symlink as an output makes the writer create a file
wherever the link points. `stat` answers all three without opening anything.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

from dpl_data.errors import DplError

FILE, DIRECTORY, MISSING = "file", "directory", "missing"
_SPECIAL = ((stat.S_ISFIFO, "a FIFO"), (stat.S_ISSOCK, "a socket"), (stat.S_ISCHR, "a character device"),
            (stat.S_ISBLK, "a block device"))


def path_kind(path: str | os.PathLike[str]) -> str:
    """"file", "directory" or "missing" (a dangling symlink is missing); DplError for anything else."""
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        return MISSING
    except NotADirectoryError:
        return MISSING  # a parent is a file: nothing can be found below it
    except OSError as exc:
        raise DplError(f"{path}: {exc.strerror or exc}") from exc
    if stat.S_ISREG(mode):
        return FILE
    if stat.S_ISDIR(mode):
        return DIRECTORY
    what = next((name for test, name in _SPECIAL if test(mode)), "a special file")
    raise DplError(f"{path}: not a regular file or directory ({what}); refused rather than opened")


def require_file(path: str | os.PathLike[str], expected: str = "a file",
                 error: type[DplError] = DplError) -> Path:
    """`path` if it is a regular file (or a symlink to one); else `error` saying what it is instead."""
    kind = _kind(path, error)
    if kind == MISSING:
        raise error(f"{path}: no such file")
    if kind == DIRECTORY:
        raise error(f"{path}: is a directory, expected {expected}")
    return Path(path)


def require_directory(path: str | os.PathLike[str], expected: str = "a directory",
                      error: type[DplError] = DplError) -> Path:
    """`path` if it is a directory (or a symlink to one); else `error`."""
    kind = _kind(path, error)
    if kind == MISSING:
        raise error(f"{path}: no such directory")
    if kind == FILE:
        raise error(f"{path}: is a file, expected {expected}")
    return Path(path)


def require_new_output(path: str | os.PathLike[str], error: type[DplError] = DplError) -> Path:
    """An output path must not be a symlink (dangling or not): we write our own files, never through a link."""
    path = Path(path)
    if path.is_symlink():
        raise error(f"{path}: is a symlink; give a plain path for the output")
    return path


def _kind(path: str | os.PathLike[str], error: type[DplError]) -> str:
    try:
        return path_kind(path)
    except DplError as exc:
        raise error(str(exc)) from exc
