"""Speed change, time warps and the filter: hypothesis properties over random episodes."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from augment.filters import filter_episode
from augment.resample import resample_episode, slerp, speed_positions
from augment.stream_kinds import StreamKind, kind_of
from augment.time_warp import TimeWarp, random_warp
from augment.variant import Variant

RATE_HZ = 10.0
speeds = st.floats(0.1, 8.0, allow_nan=False)


def episode(length: int, seed: int, gripper_levels=(0.0, 0.55, 0.9)) -> dict[str, np.ndarray]:
    """Random streams of every kind; the gripper holds a few measured closures, not just 0 and 1."""
    rng = np.random.default_rng(seed)
    return {
        "time": np.arange(length) / RATE_HZ,
        "obs/joints": rng.normal(size=(length, 3)).astype(np.float32),
        "obs/gripper": rng.choice(np.asarray(gripper_levels, np.float32), size=(length, 1)),
        "action/gripper": rng.choice(np.asarray([0.0, 1.0], np.float32), size=(length, 1)),
        "obs/images/left": rng.integers(0, 256, (length, 4, 5, 3), dtype=np.uint8),
    }


def test_the_grippers_are_steps_and_joints_and_positions_continuous() -> None:
    assert kind_of("obs/gripper") is StreamKind.STEP and kind_of("action/gripper") is StreamKind.STEP
    assert kind_of("obs/joints") is StreamKind.CONTINUOUS and kind_of("obs/human/palm") is StreamKind.CONTINUOUS
    assert kind_of("obs/images/left") is StreamKind.IMAGE and kind_of("time") is StreamKind.TIME


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 60), st.integers(0, 2**16), st.booleans())
def test_speed_one_is_the_identity_bit_for_bit(length: int, seed: int, blend: bool) -> None:
    streams = episode(length, seed)
    streams["time"] = streams["time"] + 0.0123  # a recorded time that k / rate would not give back
    out = resample_episode(streams, speed_positions(length, 1.0), RATE_HZ, image_blend=blend)
    assert set(out) == set(streams)
    for name, values in streams.items():
        assert out[name].dtype == values.dtype and out[name].tobytes() == values.tobytes(), name


@settings(max_examples=80, deadline=None)
@given(st.integers(1, 300), speeds)
def test_length_is_t_over_s_rounded_and_time_strictly_increases_at_the_rate(length: int, speed: float) -> None:
    positions = speed_positions(length, speed)
    assert len(positions) == max(1, int(np.floor(length / speed + 0.5)))
    assert positions[0] == 0 and positions.max() <= length - 1 and np.all(np.diff(positions) >= 0)
    out = resample_episode({"time": np.arange(length) / RATE_HZ,
                            "obs/joints": np.zeros((length, 1), np.float32)}, positions, RATE_HZ)
    assert np.all(np.diff(out["time"]) > 0)
    assert np.allclose(np.diff(out["time"]), 1 / RATE_HZ)


@settings(max_examples=60, deadline=None)
@given(st.integers(2, 80), st.integers(0, 2**16), speeds, st.booleans())
def test_gripper_values_stay_within_the_original_set(length: int, seed: int, speed: float, blend: bool) -> None:
    streams = episode(length, seed)
    out = resample_episode(streams, speed_positions(length, speed), RATE_HZ, image_blend=blend)
    for name in ("obs/gripper", "action/gripper"):
        assert set(np.unique(out[name])) <= set(np.unique(streams[name])), name
    if not blend:  # nearest frame: every image is one of the recorded ones
        recorded = {frame.tobytes() for frame in streams["obs/images/left"]}
        assert all(frame.tobytes() in recorded for frame in out["obs/images/left"])


# Round trip bound: linear interpolation of sin(w k) errs by at most w^2 h^2 / 8 at spacing h (frames).
# Going to s samples the source (spacing 1) and coming back samples the result (spacing s), so
# |back - original| <= w^2 (1 + s^2) / 8.
@settings(max_examples=60, deadline=None)
@given(st.integers(20, 200), st.floats(0.25, 4.0), st.floats(0.01, 0.4), st.floats(0, 6.3))
def test_a_smooth_signal_resampled_to_s_and_back_returns_within_the_interpolation_bound(
        length: int, speed: float, omega: float, phase: float) -> None:
    k = np.arange(length)
    signal = np.sin(omega * k + phase)[:, None]
    streams = {"time": k / RATE_HZ, "obs/joints": signal.astype(np.float64)}
    fast = resample_episode(streams, speed_positions(length, speed), RATE_HZ)
    fast["obs/joints"] = fast["obs/joints"].astype(np.float64)
    back_positions = speed_positions(len(fast["time"]), 1 / speed)
    back = resample_episode(fast, back_positions, RATE_HZ)["obs/joints"][:, 0]
    # compare where the way back reads no frame of `fast` that was held at the episode's end
    last_unclamped = min(len(fast["time"]) - 1, int(np.floor((length - 1) / speed)))
    covered = min(len(back), length, int(np.floor(last_unclamped * speed + 1e-9)) + 1)
    bound = omega**2 * (1 + speed**2) / 8 + 1e-9
    assert np.max(np.abs(back[:covered] - signal[:covered, 0])) <= bound


@settings(max_examples=60, deadline=None)
@given(st.integers(2, 400), st.integers(0, 2**16), st.floats(0.2, 1.0), st.floats(1.0, 3.0))
def test_warps_are_monotone_with_frame_to_frame_speeds_in_range(length: int, seed: int, low: float,
                                                                 high: float) -> None:
    warp = random_warp(length, np.random.default_rng(seed), low, high)
    u = warp.positions()
    steps = np.diff(u)
    assert u[0] == 0.0 and u[-1] <= length - 1
    assert u[-1] > length - 1 - high  # the warp reaches the end, short by less than one output frame
    assert np.all(steps > 0)
    assert np.all((steps >= low - 1e-6) & (steps <= high + 1e-6))
    assert np.all((warp.knot_speeds >= low) & (warp.knot_speeds <= high))


def test_a_warp_is_regenerated_from_its_recorded_knots() -> None:
    warp = random_warp(120, np.random.default_rng(3), 0.5, 1.5)
    again = TimeWarp.from_dict(warp.to_dict())
    assert np.array_equal(again.positions(), warp.positions())


def test_a_constant_warp_is_the_speed_change() -> None:
    warp = TimeWarp(np.array([0.0, 50.0, 99.0]), np.array([2.0, 2.0, 2.0]))
    assert np.allclose(warp.positions(), np.arange(50) * 2.0)


def test_the_filter_smooths_continuous_streams_and_leaves_steps_and_images_alone() -> None:
    streams = episode(200, 0)
    out = filter_episode(streams, sigma_s=0.3, rate_hz=RATE_HZ)
    assert np.std(np.diff(out["obs/joints"], axis=0)) < 0.25 * np.std(np.diff(streams["obs/joints"], axis=0))
    for name in ("time", "obs/gripper", "action/gripper", "obs/images/left"):
        assert out[name] is streams[name], name
    assert out["obs/joints"].dtype == np.float32
    assert np.allclose(out["obs/joints"].mean(axis=0), streams["obs/joints"].mean(axis=0), atol=0.05)


def test_slerp_halfway_between_two_rotations_is_the_half_rotation() -> None:
    angle = np.pi / 2
    q = np.array([[1.0, 0.0, 0.0, 0.0], [np.cos(angle / 2), 0.0, 0.0, np.sin(angle / 2)]])
    out = slerp(q, np.array([0.0, 0.5, 1.0]))
    assert np.array_equal(out[0], q[0]) and np.allclose(out[2], q[1])
    assert np.allclose(out[1], [np.cos(angle / 4), 0.0, 0.0, np.sin(angle / 4)])
    flipped = slerp(np.array([q[0], -q[1]]), np.array([0.5]))  # -q is the same rotation: the short way
    assert np.allclose(np.abs(flipped[0]), np.abs(out[1]))


def test_a_variant_records_what_regenerates_it() -> None:
    warp = random_warp(60, np.random.default_rng(1), 0.6, 1.4)
    variant = Variant("time_warp", warp=warp, warp_seed=(0, 1, 2), warp_range=(0.6, 1.4), filter_sigma_s=0.2)
    streams = episode(60, 5)
    derived, mean_speed = variant.derive(streams, RATE_HZ)
    record = variant.derivation({"file": "episodes/episode_000000.h5"}, mean_speed, len(derived["time"]), 60,
                                RATE_HZ)
    again, _ = Variant.from_derivation(record).derive(streams, RATE_HZ)
    for name in streams:
        assert np.array_equal(again[name], derived[name]), name
    assert variant.source_label() == "augment:time-warp,filter=0.2s"
    assert Variant("speed", speed=0.5).source_label() == "augment:speed=0.5"


def test_image_blend_mixes_the_two_neighbouring_frames() -> None:
    frames = np.stack([np.zeros((2, 2, 3), np.uint8), np.full((2, 2, 3), 200, np.uint8)])
    streams = {"time": np.array([0.0, 0.1]), "obs/images/left": frames}
    positions = np.array([0.0, 0.25, 1.0])
    blended = resample_episode(streams, positions, RATE_HZ, image_blend=True)["obs/images/left"]
    nearest = resample_episode(streams, positions, RATE_HZ)["obs/images/left"]
    assert blended[:, 0, 0, 0].tolist() == [0, 50, 200]
    assert nearest[:, 0, 0, 0].tolist() == [0, 0, 200]


@pytest.mark.parametrize("speed", [0.0, -1.0, float("nan")])
def test_speed_positions_refuse_speeds_that_are_not_positive(speed: float) -> None:
    with pytest.raises(ValueError):
        speed_positions(10, speed)
