"""The simulated human's reach: skewed minimum-jerk submovements, the per-trial style, its spread and its seeding."""

from __future__ import annotations

import numpy as np
import pytest

from dpl_data.errors import SceneError
from teleop.scenes.handover import HandoverScene
from teleop.scenes.human import (
    CORRECTION_SHARE,
    OVERLAP,
    SKEW,
    UNDERSHOOT,
    ReachStyle,
    ReachTrajectory,
    draw_body,
    draw_style,
)
from teleop.scenes.min_jerk import QuinticSegment, SkewedMinJerk

DELTA = np.array([0.2, -0.3, 0.1])


def speed_profile(reach: ReachTrajectory, step_s: float = 0.002) -> tuple[np.ndarray, np.ndarray]:
    times = np.arange(reach.onset_s, reach.handover_s + step_s, step_s)
    return times, np.array([np.linalg.norm(reach.state(t)[1]) for t in times])


def test_unskewed_stroke_is_the_quintic_and_derivatives_match_finite_differences() -> None:
    plain, quintic = SkewedMinJerk(0.3, 2.0, DELTA), QuinticSegment(0.3, 2.0, np.zeros(3), DELTA)
    skewed = SkewedMinJerk(0.3, 2.0, DELTA, skew=0.3)
    h = 1e-5
    for t in (0.2, 0.5, 1.1, 1.9, 2.1):
        for got, want in zip(plain.state(t), quintic.state(t), strict=True):
            np.testing.assert_allclose(got, want, atol=1e-12)
        p, v, a = skewed.state(t)
        np.testing.assert_allclose((skewed.state(t + h)[0] - skewed.state(t - h)[0]) / (2 * h), v, atol=1e-6)
        np.testing.assert_allclose((skewed.state(t + h)[1] - skewed.state(t - h)[1]) / (2 * h), a, atol=1e-4)
    np.testing.assert_allclose(skewed.state(2.0)[0], DELTA)


@pytest.mark.parametrize(("skew", "peak"), [(0.0, 0.50), (0.2, 0.43), (0.4, 0.37)])
def test_skew_moves_the_speed_peak_before_mid_move(skew: float, peak: float) -> None:
    stroke = SkewedMinJerk(0.0, 1.0, DELTA, skew)
    times = np.linspace(0.0, 1.0, 2001)
    speeds = [np.linalg.norm(stroke.state(t)[1]) for t in times]
    assert times[int(np.argmax(speeds))] == pytest.approx(peak, abs=0.01)


def test_default_style_is_one_symmetric_stroke_and_a_drawn_one_ends_at_the_same_point_and_time() -> None:
    body = draw_body(np.random.default_rng(0))
    start, end = body.shoulder + np.array([-0.1, 0.0, -0.5]), body.shoulder + np.array([-0.35, 0.05, -0.25])
    regular = ReachTrajectory(body, start, end, 0.3, 1.9)
    quintic = QuinticSegment(0.3, 2.2, start, end)
    for t in np.linspace(0.0, 2.5, 11):
        np.testing.assert_allclose(regular.palm(t), quintic.state(t)[0], atol=1e-12)
    varied = ReachTrajectory(body, start, end, 0.3, 1.9, draw_style(np.random.default_rng(3)))
    assert varied.handover_s == pytest.approx(2.2)
    np.testing.assert_allclose(varied.palm(varied.handover_s), end, atol=1e-12)
    assert np.linalg.norm(varied.state(varied.handover_s - 1e-3)[1]) < 1e-3  # comes to rest
    assert not np.allclose(varied.palm(1.2), regular.palm(1.2), atol=0.01)  # but along another timing


def test_drawn_styles_are_seeded_and_cover_their_ranges() -> None:
    assert draw_style(np.random.default_rng(7)) == draw_style(np.random.default_rng(7))
    styles = [draw_style(np.random.default_rng(seed)) for seed in range(300)]
    for name, (low, high) in (("skew", SKEW), ("undershoot", UNDERSHOOT), ("correction_share", CORRECTION_SHARE),
                              ("overlap", OVERLAP)):
        values = np.array([getattr(s, name) for s in styles])
        assert low <= values.min() < low + 0.05 * (high - low) and high - 0.05 * (high - low) < values.max() <= high
        assert values.std() == pytest.approx((high - low) / np.sqrt(12), rel=0.15)  # uniform


def test_varied_reaches_peak_early_and_often_twice_while_regular_ones_peak_once_at_mid_reach() -> None:
    fractions, peaks = {}, {}
    for varied in (False, True):
        with HandoverScene(varied_reach=varied) as scene:
            fractions[varied], peaks[varied] = [], []
            for seed in range(24):
                scene.reset(str(seed % 3 + 1), seed, images=False)
                times, speeds = speed_profile(scene.reach)
                fractions[varied].append((times[np.argmax(speeds)] - times[0]) / (times[-1] - times[0]))
                inner, low = speeds[1:-1], 0.2 * speeds.max()  # a peak: a maximum above 20 % of the largest
                peaks[varied].append(int(np.sum((inner > speeds[:-2]) & (inner >= speeds[2:]) & (inner > low))))
    assert np.mean(fractions[False]) == pytest.approx(0.5, abs=0.01) and np.std(fractions[False]) < 0.01
    assert 0.30 < np.mean(fractions[True]) < 0.45 and np.std(fractions[True]) > 0.02
    assert set(peaks[False]) == {1}
    assert 0.2 < np.mean(np.array(peaks[True]) == 2) < 0.9 and max(peaks[True]) <= 2


def test_varied_reach_keeps_the_regular_trials_people_end_points_and_timing_and_is_seeded() -> None:
    with HandoverScene(varied_reach=False) as regular, HandoverScene() as varied:
        for seed in (4, 5):
            regular.reset("3", seed, images=False)
            varied.reset("3", seed, images=False)
            np.testing.assert_allclose(varied.reach.end, regular.reach.end)
            assert varied.handover_time() == regular.handover_time()
            np.testing.assert_allclose(varied.body.shoulder, regular.body.shoulder)
            assert varied.params()["human"]["style"] == draw_style(np.random.default_rng([seed, 2])).to_json()
        path = [varied.reach.palm(t) for t in (0.6, 1.0, 1.6)]
        varied.reset("3", 5, images=False)
        np.testing.assert_array_equal(path, [varied.reach.palm(t) for t in (0.6, 1.0, 1.6)])


def test_a_retarget_mid_reach_keeps_the_palm_continuous_to_its_acceleration() -> None:
    with HandoverScene() as scene:
        scene.reset("1", seed=9, images=False)
        t = scene.reach.onset_s + 0.6
        before = scene.reach.state(t)
        scene.reach.retarget(t, scene.reach.end + np.array([0.0, -0.3, 0.05]), min_remaining_s=0.5)
        for got, want in zip(scene.reach.state(t), before, strict=True):
            np.testing.assert_allclose(got, want, atol=1e-9)
        np.testing.assert_allclose(scene.reach.palm(scene.handover_time()), scene.reach.end)


@pytest.mark.parametrize("style", [dict(skew=1.0), dict(undershoot=0.05), dict(correction_share=0.1, overlap=0.5),
                                   dict(scatter_m=(0.0, 0.0))])
def test_bad_styles_raise_scene_error(style: dict) -> None:
    with pytest.raises(SceneError, match="reach style"):
        ReachStyle(**style)
