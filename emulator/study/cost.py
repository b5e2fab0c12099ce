"""The tuning cost: a weighted sum of named terms over the scenarios' runs, stated, not hidden.

Each term is a number per run from the run's metrics row (emulator/study/cases.py); the cost is
Σ_scenarios Σ_terms weight·term. The indices are normalised by their physical bounds (what ±Imax
allows at best: emulator/analysis/metrics.py), so 1.0 means "at the bound"; the penalties are in
the units named below. A run that diverges (a term needed by a non-zero weight is missing or not
finite) costs :data:`DIVERGED_COST` instead: a number an optimiser can learn from, far above any
run that holds.

A cost file is YAML::

    # what this cost is for
    weights: {ise: 1, iae: 1, overshoot: 2, chatter: 1, limit: 0.1}
    overshoot_allowance_pct: 2     # overshoot below this is free
    chatter_scale_A_per_s: 1000    # chatter = steady-state TV of iq* [A/s] / this

Terms not named weigh 0; a term or key that is not known is refused.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from firmware_model.yaml_io import YamlFileError, read_yaml_file

DIVERGED_COST = 1.0e6
MAX_COST_FILE_BYTES = 1 << 16

#: term → what it is (units); the order of the report's columns.
TERMS: dict[str, str] = {
    "ise": "ISE / its bound (whole run, r/min)",
    "iae": "IAE / its bound (whole run, r/min)",
    "itse": "ITSE / its bound (whole run, r/min)",
    "itae": "ITAE / its bound (whole run, r/min)",
    "overshoot": "overshoot above the allowance [%]",
    "chatter": "steady-state total variation of iq* [A/s] / chatter_scale_A_per_s",
    "limit": "time iq* sits at ±Imax beyond the fastest rise ±Imax allows [ms]",
    "settling": "settling time / its bound (2 % band, the step's)",
}

_OPTIONS = {"overshoot_allowance_pct": (0.0, 100.0), "chatter_scale_A_per_s": (1e-6, 1e12)}


class CostError(ValueError):
    """A cost that cannot be used; ``str()`` is one line naming the file and the field."""


@dataclass(frozen=True)
class Cost:
    name: str
    weights: dict[str, float]
    overshoot_allowance_pct: float = 2.0
    chatter_scale_A_per_s: float = 1000.0  # noqa: N815 - the unit in the name, as in the cost file
    source: str = ""  # the file it came from, or "built-in"

    def describe(self) -> str:
        """The cost as one formula line (the report and the gains file's header print it)."""
        parts = [f"{w:g}·{t}" for t, w in self.weights.items() if w]
        return (f"Σ over scenarios of {' + '.join(parts)} (overshoot allowance {self.overshoot_allowance_pct:g} %, "
                f"chatter scale {self.chatter_scale_A_per_s:g} A/s)")  # fmt: skip

    def as_dict(self) -> dict[str, Any]:
        return {"name": self.name, "weights": dict(self.weights), "source": self.source,
                "overshoot_allowance_pct": self.overshoot_allowance_pct,
                "chatter_scale_A_per_s": self.chatter_scale_A_per_s}  # fmt: skip

    def terms(self, row: dict[str, Any]) -> dict[str, float]:
        """Every term of one run's metrics row (NaN where the run gives no value)."""

        def ratio(key: str) -> float:
            v, b = row.get(key), row.get(f"{key}.bound")
            return float(v) / float(b) if v is not None and b else math.nan

        def num(key: str) -> float:
            v = row.get(key)
            return math.nan if v is None else float(v)

        rise_bound = num("rise_time_s.bound")
        return {
            "ise": ratio("full_run.ISE_rpm"),
            "iae": ratio("full_run.IAE_rpm"),
            "itse": ratio("full_run.ITSE_rpm"),
            "itae": ratio("full_run.ITAE_rpm"),
            "overshoot": max(0.0, num("overshoot_pct") - self.overshoot_allowance_pct),
            "chatter": num("iq_tv_steady_A_per_s") / self.chatter_scale_A_per_s,
            "limit": max(0.0, num("iq_at_limit_s") - (0.0 if math.isnan(rise_bound) else rise_bound)) * 1e3,
            "settling": ratio("settling_time_s"),
        }

    def of_runs(self, rows: list[dict[str, Any]]) -> tuple[float, dict[str, float], bool]:
        """(cost, each weighted term summed over the runs, diverged) of one gain set's runs."""
        total = 0.0
        summed = {t: 0.0 for t, w in self.weights.items() if w}
        diverged = False
        for row in rows:
            terms = self.terms(row)
            for t in summed:
                v = self.weights[t] * terms[t]
                if not math.isfinite(v) or not row.get("finite", True):
                    diverged = True
                    continue
                summed[t] += v
                total += v
        return (DIVERGED_COST if diverged else total), summed, diverged


def _weights(d: dict[str, Any], where: str) -> dict[str, float]:
    out = {}
    for k, v in d.items():
        if k not in TERMS:
            raise CostError(f"{where}: unknown term {k!r}; allowed: {', '.join(TERMS)}")
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
            raise CostError(f"{where}.{k}: a weight is a finite number ≥ 0, got {v!r}")
        out[k] = float(v)
    if not any(out.values()):
        raise CostError(f"{where}: at least one weight must be > 0")
    return out


BUILTIN_COSTS: dict[str, Cost] = {
    # the paper's protocol: its integral indices (ISE and IAE, each against what ±Imax allows),
    # overshoot beyond 2 %, chattering and time at the current limit as penalties
    "paper": Cost("paper", {"ise": 1.0, "iae": 1.0, "overshoot": 2.0, "chatter": 1.0, "limit": 0.1}, source="built-in"),
    # the same, chattering weighing ten times as much (a smoother iq* for a little tracking)
    "smooth": Cost("smooth", {"ise": 1.0, "iae": 1.0, "overshoot": 2.0, "chatter": 10.0, "limit": 0.1},
                   chatter_scale_A_per_s=100.0, source="built-in"),
}
DEFAULT_COST = "paper"


def load_cost(spec: str | None) -> Cost:
    """A built-in cost by name, or a cost file. Raises CostError (one line)."""
    spec = spec or DEFAULT_COST
    if spec in BUILTIN_COSTS:
        return BUILTIN_COSTS[spec]
    p = Path(spec).expanduser()
    if not p.exists():
        raise CostError(f"--cost {spec}: neither a built-in cost ({', '.join(BUILTIN_COSTS)}) nor a file")
    try:
        data = read_yaml_file(p, "cost", MAX_COST_FILE_BYTES)
    except YamlFileError as exc:
        raise CostError(str(exc)) from None
    if not isinstance(data, dict) or "weights" not in data:
        raise CostError(f"{p}: a cost file is a mapping with `weights: {{term: weight}}`; terms: {', '.join(TERMS)}")
    extra = [k for k in data if k not in ("weights", *_OPTIONS)]
    if extra:
        raise CostError(f"{p}: unknown key {extra[0]!r}; allowed: weights, {', '.join(_OPTIONS)}")
    if not isinstance(data["weights"], dict):
        raise CostError(f"{p}: weights: a mapping of term to weight; terms: {', '.join(TERMS)}")
    opts: dict[str, float] = {}
    for k, (lo, hi) in _OPTIONS.items():
        if k in data:
            v = data[k]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not lo <= v <= hi:
                raise CostError(f"{p}: {k}: a number in [{lo:g}, {hi:g}], got {v!r}")
            opts[k] = float(v)
    return Cost(p.stem, _weights(data["weights"], f"{p}: weights"), source=str(p.resolve()), **opts)
