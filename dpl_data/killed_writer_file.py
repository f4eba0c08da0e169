"""Opening the file of a killed SWMR writer for salvage, without HDF5's retry loop on damaged metadata.

Why: a killed SWMR writer leaves its "open for writing" flag set, so the file
opens only as a SWMR reader, and a SWMR reader retries every metadata read
that fails its checksum (100 times, backing off) because a live writer may be
half-way through updating it. On a damaged file that turned one `dpl repair`
into minutes per object. Nobody writes a killed writer's file, so one attempt
is right; HDF5 has the setting (H5Pset_metadata_read_attempts) but h5py does
not wrap it, so it is called through ctypes on the HDF5 library h5py loaded.
Where that library cannot be found (not Linux, an unusual build), the file is
opened with HDF5's default attempts.
"""

from __future__ import annotations

import ctypes
import functools
import os
from collections.abc import Callable
from pathlib import Path

import h5py

METADATA_READ_ATTEMPTS = 1


@functools.cache
def _set_read_attempts() -> Callable[[int, int], int] | None:
    """H5Pset_metadata_read_attempts of the HDF5 library loaded in this process, or None."""
    try:
        with open("/proc/self/maps") as maps:
            paths = {line.split()[-1] for line in maps if "/libhdf5" in line}
    except OSError:
        return None
    for path in sorted(paths):
        if "libhdf5_hl" in path or ".so" not in path:
            continue
        try:
            function = ctypes.CDLL(path).H5Pset_metadata_read_attempts
        except (OSError, AttributeError):
            continue
        function.argtypes, function.restype = [ctypes.c_int64, ctypes.c_uint], ctypes.c_int
        return function
    return None


def open_killed_writer_file(path: str | os.PathLike[str]) -> h5py.File:
    """The file as a SWMR reader that reads each piece of metadata once (OSError etc. if it cannot)."""
    set_attempts = _set_read_attempts()
    if set_attempts is None:
        return h5py.File(path, "r", swmr=True, libver="latest")
    fapl = h5py.h5p.create(h5py.h5p.FILE_ACCESS)
    fapl.set_fclose_degree(h5py.h5f.CLOSE_STRONG)
    fapl.set_libver_bounds(h5py.h5f.LIBVER_LATEST, h5py.h5f.LIBVER_LATEST)
    if set_attempts(fapl.id, METADATA_READ_ATTEMPTS) < 0:
        return h5py.File(path, "r", swmr=True, libver="latest")
    return h5py.File(h5py.h5f.open(os.fsencode(Path(path)), h5py.h5f.ACC_RDONLY | h5py.h5f.ACC_SWMR_READ,
                                   fapl=fapl))
