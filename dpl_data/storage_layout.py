"""How each stream is laid out in HDF5: chunk shape and compression, chosen from bench/io.py.

Measured there (README, "Benchmarks"): LZF made reads about twice as slow and
writes no faster, so images are stored uncompressed; chunks of 16 frames read
faster than one-frame chunks (fewer chunk lookups) while a viewer reading
frame k still touches only 16 frames (200 KB for stereo 64x64). DESIGN.md
allows lzf or gzip per camera for datasets where disk matters more than speed.
Numeric streams are tiny; large chunks keep the per-chunk overhead negligible.
"""

from __future__ import annotations

from dpl_data.schema import StreamSpec

NUMERIC_CHUNK_FRAMES = 1024
IMAGE_CHUNK_FRAMES = 16
IMAGE_COMPRESSION: str | None = None


def layout_for(spec: StreamSpec, frame_shape: tuple[int, ...]) -> tuple[tuple[int, ...], str | None]:
    """(chunks, compression) for a stream whose frames have `frame_shape`."""
    if spec.image:
        return (IMAGE_CHUNK_FRAMES, *frame_shape), IMAGE_COMPRESSION
    return (NUMERIC_CHUNK_FRAMES, *frame_shape), None
