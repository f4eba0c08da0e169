"""How each stream is resampled and filtered: decided here, in one place.

- time: regenerated at the dataset's rate, never interpolated.
- continuous (joints, positions): linear interpolation in time; Gaussian filtering.
- step (the grippers): piecewise constant, the nearest sample. Not "binary": the
  stack's and the towel's `obs/gripper` is the measured finger closure, about 0.5
  to 0.9 while holding, so no threshold is applied; the property kept is that
  every resampled value is one the episode held. Never filtered (a filter would
  invent closures between open and holding).
- quaternion (w, x, y, z): spherical linear interpolation; never filtered. No
  stream of today's schema is one; QUATERNION_STREAMS lists them when one is added.
- image: the nearest frame, or a linear blend of the two neighbours with
  `image_blend`; never filtered.
"""

from __future__ import annotations

from enum import Enum

from dpl_data.schema import is_image, spec_for


class StreamKind(Enum):
    TIME = "time"
    CONTINUOUS = "continuous"
    STEP = "step"
    QUATERNION = "quaternion"
    IMAGE = "image"


STEP_STREAMS = frozenset({"obs/gripper", "action/gripper"})
QUATERNION_STREAMS: frozenset[str] = frozenset()


def kind_of(name: str) -> StreamKind:
    """The kind of a schema stream name (unknown names are refused by the schema)."""
    if name == "time":
        return StreamKind.TIME
    if is_image(name):
        spec_for(name)  # checks the camera name
        return StreamKind.IMAGE
    spec_for(name)
    if name in STEP_STREAMS:
        return StreamKind.STEP
    if name in QUATERNION_STREAMS:
        return StreamKind.QUATERNION
    return StreamKind.CONTINUOUS
