"""Means with 95 % confidence intervals over Monte-Carlo draws, and rankings in which
overlapping intervals are ties.

The interval is Student's t on the draws' mean (t_(0.975, n−1)·s/√n, scipy's quantile); a law
is *tied for best* when its interval overlaps the best mean's interval. With common random
numbers (every law meets the same draws) this is conservative: the paired differences would
separate more laws; the report says so.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

LEVEL = 0.95


def mean_ci(values: Iterable[float | None]) -> dict[str, Any]:
    """{"mean", "lo", "hi", "n", "missing"} of the finite values (None: too few)."""
    from scipy.stats import t as student_t

    given = list(values)
    vals = [float(v) for v in given if v is not None and math.isfinite(float(v))]
    n_all = len(given)
    n = len(vals)
    out: dict[str, Any] = {"n": n, "missing": max(0, n_all - n), "mean": None, "lo": None, "hi": None}
    if n == 0:
        return out
    m = math.fsum(vals) / n
    out["mean"] = m
    if n == 1:
        out["lo"] = out["hi"] = m
        return out
    sd = math.sqrt(math.fsum((v - m) ** 2 for v in vals) / (n - 1))
    half = float(student_t.ppf(0.5 + LEVEL / 2.0, n - 1)) * sd / math.sqrt(n)
    out["lo"], out["hi"] = m - half, m + half
    return out


def ranking(cis: dict[str, dict[str, Any]], largest: bool = False) -> dict[str, Any]:
    """Laws ordered by mean (smallest first, or largest), and the laws tied for best: those whose
    interval overlaps the best law's interval."""
    have = {k: v for k, v in cis.items() if v.get("mean") is not None}
    if not have:
        return {"order": [], "best": [], "tied": []}
    order = sorted(have, key=lambda k: have[k]["mean"], reverse=largest)
    b = have[order[0]]
    tied = [k for k in order if have[k]["lo"] <= b["hi"] and have[k]["hi"] >= b["lo"]]
    return {"order": order, "best": order[0], "tied": tied}
