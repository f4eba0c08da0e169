"""The episode contract in one place: stream names, dtypes, widths, units, attributes, validation.

Every reader and writer (HDF5, MCAP, robomimic) checks data against this module,
so a file that one of them accepts the others accept too. See DESIGN.md,
"Episode file".
"""

from __future__ import annotations

import json
import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from dpl_data.errors import SchemaError

FORMAT_VERSION = 1
IMAGE_PREFIX = "obs/images/"
MAX_IMAGE_SIDE = 4096  # px; larger frames are refused before allocating
_CAMERA_NAME = re.compile(r"^[A-Za-z0-9_\-]{1,64}$")


@dataclass(frozen=True)
class StreamSpec:
    """What a stream must look like.

    width: the fixed size of the second dimension (3 for positions, 1 for the
    gripper) or None where it varies by robot (joints). Images are (T, H, W, 3).
    """

    name: str
    dtype: np.dtype
    unit: str
    width: int | None = None
    image: bool = False
    axis_names: tuple[str, ...] | None = None

    def default_names(self, width: int) -> list[str]:
        """Per-dimension labels when the writer was given none."""
        if self.axis_names is not None and len(self.axis_names) == width:
            return list(self.axis_names)
        if self.image:
            return ["r", "g", "b"]
        stem = self.name.rsplit("/", 1)[-1]
        return [f"{stem}_{i}" for i in range(width)]


_XYZ = ("x", "y", "z")
_F32 = np.dtype(np.float32)

STREAMS: dict[str, StreamSpec] = {
    spec.name: spec
    for spec in (
        StreamSpec("time", np.dtype(np.float64), "s"),
        StreamSpec("obs/joints", _F32, "rad"),
        StreamSpec("obs/gripper", _F32, "1 = closed", width=1, axis_names=("gripper",)),
        StreamSpec("obs/ee_pos", _F32, "m", width=3, axis_names=_XYZ),
        StreamSpec("obs/human/palm", _F32, "m", width=3, axis_names=_XYZ),
        StreamSpec("obs/human/elbow", _F32, "m", width=3, axis_names=_XYZ),
        StreamSpec("action/joints", _F32, "rad"),
        StreamSpec("action/ee_pos", _F32, "m", width=3, axis_names=_XYZ),
        StreamSpec("action/gripper", _F32, "1 = closed", width=1, axis_names=("gripper",)),
    )
}


def stream_difference(expected: object, found: object) -> str | None:
    """'missing [...], extra [...]' between two collections of stream names, or None if they agree."""
    expected, found = set(expected), set(found)  # type: ignore[call-overload]
    if expected == found:
        return None
    return f"missing {sorted(expected - found)}, extra {sorted(found - expected)}"


def image_spec(name: str) -> StreamSpec:
    return StreamSpec(name, np.dtype(np.uint8), "RGB", width=None, image=True)


def is_image(name: str) -> bool:
    return name.startswith(IMAGE_PREFIX)


def camera_of(name: str) -> str:
    """'left' from 'obs/images/left'."""
    return name[len(IMAGE_PREFIX):]


def spec_for(name: str) -> StreamSpec:
    """The spec of a stream name; unknown names are refused with the valid choices."""
    if is_image(name):
        camera = camera_of(name)
        if not _CAMERA_NAME.match(camera):
            raise SchemaError(f"bad camera name {camera!r}: use letters, digits, '_' or '-'")
        return image_spec(name)
    spec = STREAMS.get(name)
    if spec is None:
        choices = ", ".join(sorted(n for n in STREAMS if n != "time"))
        raise SchemaError(f"unknown stream {name!r}; streams: {choices}, obs/images/<camera>")
    return spec


def frame_shape_ok(spec: StreamSpec, shape: tuple[int, ...]) -> str | None:
    """Why a per-frame shape is wrong for `spec`, or None if it fits."""
    if spec.name == "time":
        return None if shape == () else f"time frames are scalars, got shape {shape}"
    if spec.image:
        if len(shape) != 3 or shape[2] != 3:
            return f"images are (H, W, 3) per frame, got {shape}"
        if not (0 < shape[0] <= MAX_IMAGE_SIDE and 0 < shape[1] <= MAX_IMAGE_SIDE):
            return f"image size {shape[0]}x{shape[1]} outside 1..{MAX_IMAGE_SIDE} px"
        return None
    if len(shape) != 1 or shape[0] == 0:
        return f"numeric frames are 1-D vectors, got shape {shape}"
    if spec.width is not None and shape[0] != spec.width:
        return f"expected width {spec.width}, got {shape[0]}"
    return None


def check_layout(name: str, dtype: np.dtype, shape: tuple[int, ...], length: int | None = None) -> StreamSpec:
    """Check a stored stream's dtype (exact), per-frame shape and length without reading its data."""
    spec = spec_for(name)
    if dtype != spec.dtype:
        raise SchemaError(f"{name}: dtype {dtype}, expected {spec.dtype}")
    if len(shape) == 0:
        raise SchemaError(f"{name}: scalar, expected a stream of frames")
    problem = frame_shape_ok(spec, tuple(shape[1:]))
    if problem:
        raise SchemaError(f"{name}: {problem}")
    if length is not None and shape[0] != length:
        raise SchemaError(f"{name}: {shape[0]} frames, but time has {length}")
    return spec


def validate_stream(name: str, array: np.ndarray, length: int | None = None) -> StreamSpec:
    """Check a whole stream (T, ...) as stored in a file: layout, and finite values."""
    spec = check_layout(name, array.dtype, array.shape, length)
    if not spec.image and not np.all(np.isfinite(array)):
        raise SchemaError(f"{name}: holds NaN or Inf")
    return spec


def coerce_frame(name: str, value: Any) -> np.ndarray:
    """One frame as the writer stores it: cast to the schema dtype, checked finite and shaped."""
    spec = spec_for(name)
    array = np.asarray(value)
    if spec.image:
        if array.dtype != np.uint8:
            raise SchemaError(f"{name}: images must be uint8, got {array.dtype}")
    else:
        if array.dtype.kind not in "fiub":
            raise SchemaError(f"{name}: numeric stream got dtype {array.dtype}")
        array = np.asarray(array, dtype=spec.dtype)
        if spec.name != "time":
            array = array.reshape(-1)
        if not np.all(np.isfinite(array)):
            raise SchemaError(f"{name}: NaN or Inf refused")
    problem = frame_shape_ok(spec, tuple(array.shape))
    if problem:
        raise SchemaError(f"{name}: {problem}")
    return array


# --- root attributes ------------------------------------------------------------------

ATTRIBUTE_TYPES: dict[str, type] = {
    "dpl_format": int,
    "task": str,
    "rate_hz": float,
    "position": str,
    "position_value": float,
    "seed": int,
    "device": str,
    "success": bool,
    "speed": float,
    "source": str,
    "created": str,
    "scene": str,
    # JSON object of what made a derived episode, so it can be regenerated (augment/derivation.py
    # documents the keys: kind, parent, speed, warp seed and knots, filter sigma and unit); "{}" if recorded.
    "derivation": str,
}

ATTRIBUTE_DEFAULTS: dict[str, Any] = {
    "dpl_format": FORMAT_VERSION,
    "position": "",
    "position_value": 0.0,
    "seed": 0,
    "device": "",
    "success": False,
    "speed": 1.0,
    "source": "record",
    "scene": "{}",
    "derivation": "{}",
}


def normalize_attributes(attrs: Mapping[str, Any]) -> dict[str, Any]:
    """Fill defaults and check types; `task` and `rate_hz` have no default."""
    out = dict(ATTRIBUTE_DEFAULTS)
    unknown = set(attrs) - set(ATTRIBUTE_TYPES)
    if unknown:
        raise SchemaError(f"unknown episode attribute(s) {sorted(unknown)}; known: {', '.join(ATTRIBUTE_TYPES)}")
    out.update(attrs)
    for key in ("task", "rate_hz", "created"):
        if key not in out:
            raise SchemaError(f"episode attribute {key!r} is required")
    for key, kind in ATTRIBUTE_TYPES.items():
        value = out[key]
        if isinstance(value, np.generic):
            value = value.item()
        if isinstance(value, bytes):
            value = value.decode()
        try:
            out[key] = kind(value) if kind is not bool else bool(value)
        except (TypeError, ValueError) as exc:
            raise SchemaError(f"episode attribute {key!r}: {value!r} is not {kind.__name__}") from exc
    if not np.isfinite(out["rate_hz"]) or out["rate_hz"] <= 0:
        raise SchemaError(f"episode attribute 'rate_hz' must be > 0, got {out['rate_hz']}")
    if not np.isfinite(out["speed"]) or out["speed"] <= 0:
        raise SchemaError(f"episode attribute 'speed' must be > 0, got {out['speed']}")
    try:
        derivation_ok = isinstance(json.loads(out["derivation"]), dict)
    except ValueError:
        derivation_ok = False
    if not derivation_ok:
        raise SchemaError(f"episode attribute 'derivation' must be a JSON object, got {out['derivation'][:60]!r}")
    return out
