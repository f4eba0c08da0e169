"""How each stream is laid out in HDF5: chunk shape and compression, chosen from bench/io.py.

Measured there (see README, "Benchmarks"): LZF barely shrinks rendered frames
while making reads several times slower, so images are stored uncompressed,
one frame per chunk (a viewer reading frame k touches one chunk). Numeric
streams are tiny; large chunks keep the per-chunk overhead negligible.
"""

from __future__ import annotations

from dpl_data.schema import StreamSpec

NUMERIC_CHUNK_FRAMES = 1024
IMAGE_CHUNK_FRAMES = 1
IMAGE_COMPRESSION: str | None = None


def layout_for(spec: StreamSpec, frame_shape: tuple[int, ...]) -> tuple[tuple[int, ...], str | None]:
    """(chunks, compression) for a stream whose frames have `frame_shape`."""
    if spec.image:
        return (IMAGE_CHUNK_FRAMES, *frame_shape), IMAGE_COMPRESSION
    return (NUMERIC_CHUNK_FRAMES, *frame_shape), None
