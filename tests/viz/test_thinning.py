"""Lossless thinning of the recorded series (viz.send.rows_to_send): whatever the batches, the series
read back with latest-at semantics equals every row written, and drawn with straight lines between
the rows kept it is the same curve, because a row is left out only where it equals both neighbours."""

from __future__ import annotations

import itertools

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from viz.rrd_read import latest_at
from viz.send import rows_to_send


def _thin(values: np.ndarray, cuts: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """Send `values` in batches split at `cuts`, as VizSession does; returns (ticks, values) kept."""
    bounds = [0, *sorted(set(c for c in cuts if 0 < c < len(values))), len(values)]
    ticks, kept, prev = [], [], None
    for a, b in itertools.pairwise(bounds):
        batch = values[a:b]
        keep = rows_to_send(batch, prev)
        idx = np.arange(a, b) if keep is None else np.arange(a, b)[keep]
        ticks.append(idx)
        kept.append(values[idx])
        prev = float(batch[-1])
    return np.concatenate(ticks), np.concatenate(kept)


# piecewise-constant stretches (counters, states, flags), ramps and NaN, as the rings hold them
_values = st.lists(
    st.tuples(st.sampled_from([0.0, -0.0, 1.0, -2.5, 7.0, float("nan")]), st.integers(1, 40)), min_size=1, max_size=30
).map(lambda runs: np.concatenate([np.full(n, v) for v, n in runs]))


@settings(max_examples=300, deadline=None)
@given(_values, st.lists(st.integers(0, 1200), max_size=8), st.booleans())
def test_thinned_series_reads_and_draws_as_every_row(values, cuts, ramp):
    if ramp:
        values = values + np.arange(len(values)) * (np.arange(len(values)) % 3 == 0)
    n = len(values)
    ticks, kept = _thin(values, cuts)
    assert np.all(np.diff(ticks) > 0) and ticks[0] == 0 and ticks[-1] == n - 1
    # latest-at: every tick reads what was written, bit for bit (−0.0 stays −0.0, NaN stays NaN)
    np.testing.assert_array_equal(latest_at(ticks, kept, np.arange(n)).view(np.uint64), values.view(np.uint64))
    # drawn: a left-out row lies on the straight line between the kept rows around it (they are equal)
    dropped = np.setdiff1d(np.arange(n), ticks)
    nxt = kept[np.searchsorted(ticks, dropped)]
    np.testing.assert_array_equal(nxt.view(np.uint64), values[dropped].view(np.uint64))


def test_a_constant_series_costs_two_rows_per_batch_and_a_changing_one_every_row():
    ticks, _ = _thin(np.zeros(10_000), [])
    assert ticks.tolist() == [0, 9999]
    ticks, _ = _thin(np.zeros(10_000), [5000])
    assert ticks.tolist() == [0, 4999, 9999]  # the next batch continues the run: its first row is left out
    assert rows_to_send(np.arange(100.0), None) is None  # nothing to leave out
    ticks, _ = _thin(np.r_[np.zeros(3), -np.zeros(3), np.zeros(3)], [])
    assert ticks.tolist() == [0, 2, 3, 5, 6, 8]  # 0.0 and −0.0 are different rows
    step = np.r_[np.zeros(50), np.ones(50)]
    ticks, _ = _thin(step, [])
    assert ticks.tolist() == [0, 49, 50, 99]  # the step keeps both of its corners
