"""Image sizes from PNG and JPEG headers, read before any decoding: a frame from elsewhere is untrusted.

A few bytes can claim 30000x30000 pixels, and a decoder allocates what the
header claims (cv2.imdecode took 5 GiB and 16 s); OpenCV gives no size without
decoding, so the header is read here and checked against the stream's shape first.
"""

from __future__ import annotations

import struct

_PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def png_size(data: bytes) -> tuple[int, int] | None:
    """(height, width) from a PNG header, to refuse a bomb before decoding it."""
    if len(data) >= 24 and data[:8] == _PNG_MAGIC:
        width, height = struct.unpack(">II", data[16:24])
        return height, width
    return None


# JPEG frame headers (SOF0..SOF15 but DHT, JPG and DAC) carry the image size; the entropy-coded data starts at SOS.
_JPEG_SOF = frozenset(range(0xC0, 0xD0)) - {0xC4, 0xC8, 0xCC}
_JPEG_SOS, _JPEG_STANDALONE = 0xDA, frozenset([0x01, *range(0xD0, 0xDA)])


def jpeg_size(data: bytes) -> tuple[int, int] | None:
    """(height, width) from a JPEG's frame header, found by walking its marker segments; None if not a JPEG.

    Why by hand: OpenCV gives no size without decoding, and a few bytes that
    claim 30000x30000 pixels made cv2.imdecode allocate 5 GiB.
    """
    if data[:2] != b"\xff\xd8":
        return None
    at = 2
    while at + 4 <= len(data):
        if data[at] != 0xFF:
            return None
        marker = data[at + 1]
        if marker == 0xFF:  # fill byte before a marker
            at += 1
            continue
        if marker in _JPEG_STANDALONE:
            at += 2
            continue
        if marker == _JPEG_SOS:
            return None  # image data before any frame header
        (length,) = struct.unpack(">H", data[at + 2:at + 4])
        if marker in _JPEG_SOF:
            if at + 9 > len(data):
                return None
            height, width = struct.unpack(">HH", data[at + 5:at + 9])
            return height, width
        at += 2 + length
    return None
