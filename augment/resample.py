"""Resampling an episode along a new time axis: speed change and the core of time-warping.

An augmented episode of L frames is described by its source positions
u (L,) float64: output frame k shows the source episode at fractional frame
u[k] (0 <= u[k] <= T - 1), and is stored at the dataset's own rate, so its
time is time[0] + k / rate_hz. Frames are taken as uniformly spaced at that
rate (what the recorder writes). A speed s plays the episode s times as fast:
u[k] = k * s and L = round(T / s) (half up), the last positions held at the
final frame where k * s passes T - 1. Speed 1.0 gives u = 0, 1, ..., T - 1 and
returns every stream, time included, bit for bit.

How each stream is interpolated is `stream_kinds.kind_of`'s decision.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from augment.stream_kinds import StreamKind, kind_of


class ResampleError(ValueError):
    """Positions outside the episode (a bug in the caller, not bad user input)."""


def speed_positions(length: int, speed: float) -> np.ndarray:
    """Source positions (L,) float64 for playing `length` frames at `speed` (> 0); L = round(length / speed)."""
    if not (np.isfinite(speed) and speed > 0):
        raise ResampleError(f"speed must be > 0, got {speed}")
    frames = max(1, int(np.floor(length / speed + 0.5)))
    return np.minimum(np.arange(frames, dtype=np.float64) * speed, float(length - 1))


def _neighbours(positions: np.ndarray, length: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Indices i0, i1 = i0 + 1 (clipped) and the fraction f in [0, 1) of each position between them."""
    if positions.size and (positions.min() < 0 or positions.max() > length - 1):
        raise ResampleError(f"positions {positions.min()}..{positions.max()} outside 0..{length - 1}")
    i0 = np.floor(positions).astype(np.int64)
    i0 = np.minimum(i0, length - 1)
    i1 = np.minimum(i0 + 1, length - 1)
    return i0, i1, positions - i0


def nearest_index(positions: np.ndarray, length: int) -> np.ndarray:
    """The nearest source frame of each position (halves round up)."""
    return np.minimum(np.floor(positions + 0.5).astype(np.int64), length - 1)


def interpolate_linear(values: np.ndarray, positions: np.ndarray) -> np.ndarray:
    """(T, ...) -> (L, ...) of the same dtype; exact where a position is a whole frame."""
    i0, i1, f = _neighbours(positions, len(values))
    f = f.reshape(-1, *([1] * (values.ndim - 1)))
    mixed = values[i0] * (1.0 - f) + values[i1] * f  # float64: x * 1.0 + y * 0.0 == x exactly
    return mixed.astype(values.dtype)


def resample_to(values: np.ndarray, points: int) -> np.ndarray:
    """(T, ...) -> (points, ...): linear over the whole trajectory, first and last frames kept."""
    return interpolate_linear(values, np.linspace(0.0, len(values) - 1.0, points))


def blend_images(frames: np.ndarray, positions: np.ndarray) -> np.ndarray:
    """(T, H, W, 3) uint8 -> (L, H, W, 3): the two neighbouring frames mixed linearly, rounded."""
    i0, i1, f = _neighbours(positions, len(frames))
    out = np.empty((len(positions), *frames.shape[1:]), np.uint8)
    for k in range(len(positions)):  # one frame at a time: a float copy of a whole video is large
        if f[k] == 0.0:
            out[k] = frames[i0[k]]
        else:
            mixed = frames[i0[k]].astype(np.float32) * np.float32(1 - f[k]) + frames[i1[k]] * np.float32(f[k])
            out[k] = np.clip(np.rint(mixed), 0, 255)
    return out


def slerp(quaternions: np.ndarray, positions: np.ndarray) -> np.ndarray:
    """(T, 4) unit quaternions -> (L, 4) by spherical linear interpolation along the shorter arc."""
    i0, i1, f = _neighbours(positions, len(quaternions))
    q0 = quaternions[i0].astype(np.float64)
    q1 = quaternions[i1].astype(np.float64)
    dot = np.sum(q0 * q1, axis=1)
    q1 = np.where(dot[:, None] < 0, -q1, q1)  # q and -q are one rotation: take the short way
    dot = np.clip(np.abs(dot), -1.0, 1.0)
    theta = np.arccos(dot)
    small = theta < 1e-6
    sin_theta = np.where(small, 1.0, np.sin(theta))
    w0 = np.where(small, 1.0 - f, np.sin((1.0 - f) * theta) / sin_theta)
    w1 = np.where(small, f, np.sin(f * theta) / sin_theta)
    out = w0[:, None] * q0 + w1[:, None] * q1
    out /= np.linalg.norm(out, axis=1, keepdims=True)
    out = np.where((f == 0.0)[:, None], quaternions[i0], out)  # whole frames stay bit for bit
    return out.astype(quaternions.dtype)


def resample_stream(name: str, values: np.ndarray, positions: np.ndarray, image_blend: bool = False) -> np.ndarray:
    """One stream (T, ...) at the source positions, by its kind (time is not resampled here)."""
    kind = kind_of(name)
    if kind is StreamKind.CONTINUOUS:
        return interpolate_linear(values, positions)
    if kind is StreamKind.QUATERNION:
        return slerp(values, positions)
    if kind is StreamKind.IMAGE and image_blend:
        return blend_images(values, positions)
    if kind in (StreamKind.STEP, StreamKind.IMAGE):
        return values[nearest_index(positions, len(values))]
    raise ResampleError(f"{name}: time is regenerated, not resampled")


def resample_episode(streams: Mapping[str, np.ndarray], positions: np.ndarray, rate_hz: float,
                     image_blend: bool = False) -> dict[str, np.ndarray]:
    """Every stream of an episode (name -> (T, ...)) at `positions`; time regenerated at `rate_hz`.

    Where the positions are exactly 0, 1, ..., T - 1 the recorded time is kept,
    so the identity resampling changes no bit.
    """
    time = streams["time"]
    length = len(time)
    if np.array_equal(positions, np.arange(length)):
        new_time = time.copy()
    else:
        new_time = time[0] + np.arange(len(positions), dtype=np.float64) / rate_hz
    out = {"time": new_time}
    for name, values in streams.items():
        if name != "time":
            out[name] = resample_stream(name, values, positions, image_blend)
    return out
