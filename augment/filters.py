"""A Gaussian filter over time for the continuous streams (paper 002, Sec. II-D).

Paper 002 smooths its normalized features with a Gaussian of sigma = 0.2 and
does not say in what unit. Here sigma is in seconds of episode time
(`--filter-sigma 0.2` is 10 frames at the handover's 50 Hz), so the same
value means the same smoothing at any rate. Whether the data is normalized
first does not matter: the kernel's weights sum to 1 and min-max scaling is
affine, so filtering and scaling commute. The ends are padded with the edge
value (scipy's mode="nearest"), so a filtered episode starts and ends where the
original did, roughly. Images, steps (grippers), quaternions and time are left
alone (see stream_kinds).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from augment.stream_kinds import StreamKind, kind_of

TRUNCATE_SIGMAS = 4.0  # the kernel reaches 4 sigma either side (scipy's default)


def gaussian_filter_stream(values: np.ndarray, sigma_frames: float) -> np.ndarray:
    """(T, D) -> (T, D) of the same dtype, smoothed along time with sigma in frames (> 0)."""
    from scipy.ndimage import gaussian_filter1d  # 0.4 s to import: only workers that filter pay it

    smoothed = gaussian_filter1d(values.astype(np.float64), sigma_frames, axis=0, mode="nearest",
                                 truncate=TRUNCATE_SIGMAS)
    return smoothed.astype(values.dtype)


def filter_episode(streams: Mapping[str, np.ndarray], sigma_s: float, rate_hz: float) -> dict[str, np.ndarray]:
    """Every continuous stream smoothed with sigma `sigma_s` [s] at `rate_hz`; the others as they are."""
    if not (np.isfinite(sigma_s) and sigma_s > 0):
        return dict(streams)
    sigma_frames = sigma_s * rate_hz
    return {name: gaussian_filter_stream(values, sigma_frames) if kind_of(name) is StreamKind.CONTINUOUS else values
            for name, values in streams.items()}
