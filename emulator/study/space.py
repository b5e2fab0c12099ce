"""What a tune searches: each numeric parameter of a law over its allowed range (laws.py), in
log space where that range spans decades, narrowed to the windows the paper states for its design
(0.5 < α < 1 for TSMC, α, β in 0.6–0.9 for FOSMC). Readings, switches and integer options (the
FOSMC memory length) are not searched: they keep the start set's values.

A range that starts at 0 (a boundary layer, a filter, a gain that may vanish) is searched in log
space from hi·1e-6, or from a tenth of the paper's or the start's value where that is lower, so
that the space holds both: 0 itself stands for "off", which that floor is in effect.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from firmware_model.laws import law_params, reaching_problems, validate_params

LOG_FLOOR = 1e-6  # a range [0, hi] is searched over [hi·LOG_FLOOR, hi]
DECADES = 100.0  # a range with hi/lo ≥ this is searched in log space

#: the paper's design windows ("Parameter Selection and Tuning Guidelines"), as search boxes
PAPER_WINDOWS: dict[tuple[str, str], tuple[float, float]] = {
    ("terminal", "alpha"): (0.5, 0.95),
    ("fractional", "alpha"): (0.6, 0.9),
    ("fractional", "beta"): (0.6, 0.9),
}


@dataclass(frozen=True)
class Dim:
    name: str
    lo: float
    hi: float
    log: bool

    def clamp(self, v: float) -> float:
        return min(max(float(v), self.lo), self.hi)


def searchable(controller: str) -> list[str]:
    """The parameters of a law a tune can search (numbers that are not integers)."""
    return [n for n, p in law_params(controller).items() if p.kind in ("gain", "option") and not p.integer]


def search_space(controller: str, names: list[str] | None = None, keep: tuple[dict[str, Any], ...] = ()) -> list[Dim]:
    """The dimensions of a tune of ``controller``: ``names`` (default every searchable one); a
    range from 0 reaches down to a tenth of each positive value of the gain sets ``keep`` (the
    paper's, the start's)."""
    allowed = searchable(controller)
    names = list(names or allowed)
    bad = [n for n in names if n not in allowed]
    if bad:
        raise ValueError(f"--params: {bad[0]!r} is not a searchable parameter of {controller}; "
                         f"allowed: {', '.join(allowed)}")  # fmt: skip
    spec = law_params(controller)
    dims = []
    for n in names:
        p = spec[n]
        lo, hi = PAPER_WINDOWS.get((controller, n), (p.lo, p.hi))
        if lo <= 0.0:
            held = [float(g[n]) / 10.0 for g in keep if isinstance(g.get(n), (int, float)) and 0.0 < g[n] <= hi]
            dims.append(Dim(n, min([hi * LOG_FLOOR, *held]), hi, True))
        else:
            dims.append(Dim(n, lo, hi, hi / lo >= DECADES))
    return dims


def distributions(dims: list[Dim]) -> dict[str, Any]:
    """The dimensions as Optuna distributions."""
    from optuna.distributions import FloatDistribution

    return {d.name: FloatDistribution(d.lo, d.hi, log=d.log) for d in dims}


def gains_of(controller: str, start: dict[str, Any], params: dict[str, float]) -> dict[str, Any]:
    """The complete, validated gains: ``start`` with the searched ``params`` put in."""
    return validate_params(controller, {**start, **params})


def infeasible(controller: str, gains: dict[str, Any]) -> list[str]:
    """The paper's design conditions these gains break (a trial that breaks one is pruned)."""
    return reaching_problems(controller, gains)
