"""The minimum-jerk profile (Flash & Hogan 1985), the standard model of a human point-to-point reach.

One place for it: the experts' moves (stack, towel, handover), the towel's
moving hanger and the simulated human's reach all use these two forms.
`min_jerk(s)` is the 0..1 progress of a rest-to-rest move at phase s;
`QuinticSegment` is the general quintic that starts from any velocity and
acceleration (a retargeted reach) and ends at rest.
"""

from __future__ import annotations

import numpy as np

from dpl_data.errors import SceneError


def min_jerk(s: float | np.ndarray) -> float | np.ndarray:
    """Progress 0..1 at phase `s` (clipped to [0, 1]), elementwise for an array: zero velocity and
    acceleration at both ends."""
    # the scalar clamp is 10x faster than np.clip: this runs every physics step of a moving hanger
    s = np.clip(s, 0.0, 1.0) if isinstance(s, np.ndarray) else min(max(float(s), 0.0), 1.0)
    return s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)


class QuinticSegment:
    """p(t) from (p0, v0, a0) at t0 to rest at p1 at t1; minimum jerk when v0 = a0 = 0.

    A retargeted reach starts from the palm's current velocity and acceleration, so the
    path stays smooth (continuous to the second derivative) through the change.
    """

    def __init__(self, t0: float, t1: float, p0: np.ndarray, p1: np.ndarray,
                 v0: np.ndarray | None = None, a0: np.ndarray | None = None) -> None:
        if not t1 > t0:
            raise SceneError(f"minimum-jerk segment needs t1 > t0, got {t0} .. {t1}")
        p0 = np.asarray(p0, dtype=np.float64)
        self.t0, self.t1 = float(t0), float(t1)
        self.p1 = np.asarray(p1, dtype=np.float64)
        v0 = np.zeros_like(p0) if v0 is None else np.asarray(v0, dtype=np.float64)
        a0 = np.zeros_like(p0) if a0 is None else np.asarray(a0, dtype=np.float64)
        span = self.t1 - self.t0
        delta = self.p1 - p0
        c3 = (20 * delta - 12 * v0 * span - 3 * a0 * span**2) / (2 * span**3)
        c4 = (-30 * delta + 16 * v0 * span + 3 * a0 * span**2) / (2 * span**4)
        c5 = (12 * delta - 6 * v0 * span - a0 * span**2) / (2 * span**5)
        self._coef = np.stack([p0, v0, a0 / 2, c3, c4, c5])  # (6, D)

    def state(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position, velocity and acceleration at `t`; at rest before t0 and after t1."""
        if t >= self.t1:
            zero = np.zeros_like(self.p1)
            return self.p1.copy(), zero, zero.copy()
        tau = max(t - self.t0, 0.0)
        c = self._coef
        p = c[0] + tau * (c[1] + tau * (c[2] + tau * (c[3] + tau * (c[4] + tau * c[5]))))
        v = c[1] + tau * (2 * c[2] + tau * (3 * c[3] + tau * (4 * c[4] + tau * 5 * c[5])))
        a = 2 * c[2] + tau * (6 * c[3] + tau * (12 * c[4] + tau * 20 * c[5]))
        if t < self.t0:
            return p, np.zeros_like(p), np.zeros_like(p)
        return p, v, a


class SkewedMinJerk:
    """A rest-to-rest minimum-jerk displacement `delta` from t0 to t1 whose speed peaks before mid-move.

    The progress is min_jerk(w(u)) with u = (t - t0) / (t1 - t0) and the time warp
    w(u) = u + skew u (1 - u): w is monotone for skew in [0, 1), so the path is the same
    straight line, and velocity and acceleration stay zero at both ends. skew 0 is the
    symmetric profile (peak at u = 0.5); skew 0.2 puts the peak at 0.43, 0.4 at 0.37.
    """

    def __init__(self, t0: float, t1: float, delta: np.ndarray, skew: float = 0.0) -> None:
        if not t1 > t0:
            raise SceneError(f"minimum-jerk segment needs t1 > t0, got {t0} .. {t1}")
        if not 0.0 <= skew < 1.0:
            raise SceneError(f"minimum-jerk skew must lie in [0, 1), got {skew}")
        self.t0, self.t1, self.skew = float(t0), float(t1), float(skew)
        self.delta = np.asarray(delta, dtype=np.float64)

    def state(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Displacement, velocity and acceleration at `t`: zero before t0, `delta` at rest after t1."""
        span = self.t1 - self.t0
        u = min(max((float(t) - self.t0) / span, 0.0), 1.0)
        k = self.skew
        w, dw = u + k * u * (1.0 - u), 1.0 + k * (1.0 - 2.0 * u)
        s = min_jerk(w)
        ds = 30.0 * w * w * (1.0 - w) ** 2
        dds = 60.0 * w * (1.0 - w) * (1.0 - 2.0 * w)
        inside = 0.0 < u < 1.0
        velocity = self.delta * (ds * dw / span if inside else 0.0)
        acceleration = self.delta * ((dds * dw * dw - 2.0 * k * ds) / span**2 if inside else 0.0)
        return self.delta * s, velocity, acceleration
