"""The manifest `dataset.json` checked as a whole against one schema, on load, before anyone uses it.

Why here and whole: a manifest may come from elsewhere or be edited by hand,
and every reader of it (`dpl info`, convert, the training loaders) trusts its
fields' types. Checking each field where it is used let a wrong type surface
as an internal error, sometimes after half a table was printed; one check on
load names the field and its value instead. Keys that later steps add at the
top level (`stereo`, `normalization`, ...) or to episode entries are allowed
and left to their owners; the keys below must have the types given.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

from dpl_data.errors import SchemaError
from dpl_data.schema import spec_for

Check = Callable[[Any], str | None]  # the problem with a value, or None if it fits


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def text(value: Any) -> str | None:
    return None if isinstance(value, str) else "must be a string"


def flag(value: Any) -> str | None:
    return None if isinstance(value, bool) else "must be true or false"


def integer(value: Any) -> str | None:
    return None if _is_int(value) else "must be an integer"


def number(value: Any) -> str | None:
    return None if _is_number(value) else "must be a finite number"


def positive_number(value: Any) -> str | None:
    return None if _is_number(value) and value > 0 else "must be a number > 0"


def frame_count(value: Any) -> str | None:
    return None if _is_int(value) and value >= 1 else "must be an integer >= 1 (frames)"


def string_list(value: Any) -> str | None:
    ok = isinstance(value, list) and all(isinstance(v, str) for v in value)
    return None if ok else "must be a list of strings"


def shape(value: Any) -> str | None:
    ok = isinstance(value, list) and all(_is_int(v) and v >= 0 for v in value)
    return None if ok else "must be a list of integers >= 0"


# key -> (check, required)
TOP_LEVEL: dict[str, tuple[Check, bool]] = {
    "task": (text, True),
    "rate_hz": (positive_number, True),
}
STREAM_ENTRY: dict[str, tuple[Check, bool]] = {
    "shape": (shape, True),
    "dtype": (text, True),
    "names": (string_list, False),
    "unit": (text, False),
}
EPISODE_ENTRY: dict[str, tuple[Check, bool]] = {
    "file": (text, True),
    "length": (frame_count, True),
    "position": (text, False),
    "position_value": (number, False),
    "success": (flag, False),
    "speed": (positive_number, False),
    "seed": (integer, False),
    "source": (text, False),
    "split": (text, False),
}


def _check_fields(value: Any, fields: Mapping[str, tuple[Check, bool]], where: str) -> None:
    if not isinstance(value, dict):
        raise SchemaError(f"{where} must be an object, got {type(value).__name__}")
    for key, (check, required) in fields.items():
        if key not in value:
            if required:
                raise SchemaError(f"{where}: '{key}' is missing")
            continue
        problem = check(value[key])
        if problem:
            raise SchemaError(f"{where}.{key} = {_short(value[key])} {problem}")


def _short(value: Any) -> str:
    shown = repr(value)
    return shown if len(shown) <= 40 else shown[:37] + "..."


def check_manifest(manifest: Any, version: int) -> dict[str, Any]:
    """Return `manifest` if it fits the schema of manifest format `version`; else SchemaError naming the field."""
    if not isinstance(manifest, dict):
        raise SchemaError(f"the manifest must be a JSON object, got {type(manifest).__name__}")
    found = manifest.get("dpl_dataset")
    if not _is_int(found) or found != version:
        raise SchemaError(f"not a dpl manifest (dpl_dataset = {_short(found)}, expected {version})")
    _check_fields(manifest, TOP_LEVEL, "manifest")
    streams = manifest.get("streams")
    if not isinstance(streams, dict):
        raise SchemaError(f"streams = {_short(streams)} must be an object (stream name -> layout)")
    for name, entry in streams.items():
        spec_for(name)  # an unknown stream name raises with the valid choices
        _check_fields(entry, STREAM_ENTRY, f"streams[{name!r}]")
    episodes = manifest.get("episodes")
    if not isinstance(episodes, list):
        raise SchemaError(f"episodes = {_short(episodes)} must be a list")
    seen: set[str] = set()
    for index, entry in enumerate(episodes):
        _check_fields(entry, EPISODE_ENTRY, f"episodes[{index}]")
        if entry["file"] in seen:
            raise SchemaError(f"episodes[{index}].file = {entry['file']!r} is listed twice")
        seen.add(entry["file"])
    return manifest
