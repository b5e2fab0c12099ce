"""Speed reference generator (runtime): integer tick comparisons only.

``ReferenceGenerator(steps, Ts)`` holds a piecewise-constant ω_ref: ``steps`` is a list of
(t_s, w_rad_s); ω_ref = 0 before the first step time; each step time is rounded to a tick
k_i = round(t_i/Ts) once, at construction. ``at(k)`` returns ω_ref(k) in Q16 rad/s from integer
comparisons (and, with ``rate``, one multiply).

``slope(k)`` is the reference's derivative ω̇* in Q12 rad/s² (the laws' ω̇* terms): 0 for pure
steps (the Dirac of a step cannot be applied by a sampled controller) and the ramp's slope while
a ramp-limited reference (``rate`` [rad/s²]: each step ramps at that slope from wherever the
previous ramp had got to) is still moving. ω̈* is 0 (piecewise-constant slopes).
"""

from __future__ import annotations

from bisect import bisect_right

from firmware_model.params import reference_segments


class ReferenceGenerator:
    """ω_ref(k) as Q16 rad/s from a list of (t_s, w_rad_s) steps; ``rate`` [rad/s²] optional."""

    def __init__(self, steps: list[tuple[float, float]], Ts: float, rate: float | None = None) -> None:
        self.ticks, self.starts, self.targets, self.rate_q16, self.slope_q12 = reference_segments(steps, Ts, rate)
        self._i = -1  # cursor: index of the segment of the last query (-1: before the first)

    def _segment(self, k: int) -> int:
        ticks = self.ticks
        i = self._i
        n = len(ticks)
        # fast path for monotonically increasing k: stay or move forward by one
        if (i < 0 or ticks[i] <= k) and (i + 1 >= n or k < ticks[i + 1]):
            return i
        if i + 2 <= n and ticks[i + 1] <= k and (i + 2 >= n or k < ticks[i + 2]):
            self._i = i + 1
            return i + 1
        i = bisect_right(ticks, k) - 1  # random access (integer comparisons)
        self._i = i
        return i

    def at(self, k: int) -> int:
        """ω_ref at tick k, Q16 rad/s."""
        i = self._segment(k)
        if i < 0:
            return 0
        tgt = self.targets[i]
        r = self.rate_q16
        if r == 0:
            return tgt
        v0 = self.starts[i]
        moved = (k - self.ticks[i]) * r
        if tgt >= v0:
            v = v0 + moved
            return tgt if v > tgt else v
        v = v0 - moved
        return tgt if v < tgt else v

    def slope(self, k: int) -> int:
        """ω̇* at tick k, Q12 rad/s²: ±the ramp's slope while it is still moving, else 0."""
        s = self.slope_q12
        if s == 0:
            return 0
        i = self._segment(k)
        if i < 0:
            return 0
        tgt = self.targets[i]
        v = self.at(k)
        if v == tgt:
            return 0
        return s if tgt > v else -s
