"""Verdicts on the paper's claims, in one place: the tolerances within which two values count as
equal, and what *agree*, *disagree*, *tie*, *unreachable* and *n/a* mean for a ranking ("law X is
best at metric m"), a quoted value, a zero, a bound and a comparison of two groups of laws.

Ranking: let v* be the best value. X *ties* when it is within the tolerance of v* and at least one
other law is too; X *agrees* when it is best and every other law is beyond the tolerance; X
*disagrees* when it is beyond the tolerance from v*. The tolerance is 2 % of |v*| with an absolute
floor per metric kind (:data:`TOLERANCES`). With repetitions (Monte-Carlo) the statistical
verdict replaces the tolerance by 95 % confidence intervals: X ties when its interval overlaps the
best law's. A claim naming a group ("CSMC and ISMC are cheapest") holds when each named law is
best against the laws not named; its verdict combines the members' (:func:`combine`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from enum import StrEnum


class Verdict(StrEnum):
    AGREE = "agree"
    DISAGREE = "disagree"
    TIE = "tie"
    UNREACHABLE = "unreachable"  # the printed value is below the physical lower bound
    NA = "n/a"  # not measured, not computable here


REL_TOL = 0.02  # a ranking's relative tolerance: 2 % of |v*|
VALUE_REL_TOL = 0.10  # a quoted value: ours agrees within 10 % of it


@dataclass(frozen=True)
class Tolerance:
    """How close two values of one metric kind must be to count as equal: ``rel`` · |reference|,
    at least ``floor`` [``unit``]."""

    kind: str
    unit: str
    rel: float
    floor: float
    basis: str  # why the floor is what it is

    def width(self, reference: float) -> float:
        """The tolerance around ``reference`` [unit]."""
        return max(self.rel * abs(reference), self.floor) if math.isfinite(reference) else math.inf

    def floor_rules(self, reference: float) -> bool:
        """Whether the absolute floor, not the relative part, sets the width at ``reference``."""
        return self.floor > self.rel * abs(reference)

    def describe(self, reference: float) -> str:
        """The width at ``reference`` as the report says it: "within 2 %" or "within 0.1 ms"."""
        if self.floor_rules(reference):
            return f"within {self.floor_text()}"
        return f"within {100 * self.rel:g} %"

    def floor_text(self) -> str:
        """The absolute floor with its unit (a time in ms); "none" without one."""
        if not self.floor:
            return "none"
        return f"{self.floor * 1e3:g} ms" if self.unit == "s" else f"{self.floor:g} {self.unit}"


#: metric kind → its tolerance (the table the report prints: :func:`tolerance_markdown`)
TOLERANCES: dict[str, Tolerance] = {
    "time": Tolerance("time", "s", REL_TOL, 1e-4, "one control period (10 kHz): a time is known to a sample"),
    "overshoot": Tolerance(
        "overshoot",
        "percentage points",
        REL_TOL,
        0.05,
        "0.35 r/min on the 700 r/min step; the paper calls 0.003 % and 0.0005 % zero",
    ),
    "speed error": Tolerance(
        "speed error",
        "r/min",
        REL_TOL,
        0.05,
        "five units of the last digit the paper prints speed errors with (0.01 r/min)",
    ),
    "index": Tolerance(
        "index", "r/min units", REL_TOL, 0.0, "none: an integral of the error has no resolution"
    ),
    "current": Tolerance(
        "current", "A (A/s)", REL_TOL, 0.0, "none: a chattering figure is compared relatively"
    ),
    "cost": Tolerance("cost", "operations per step (×)", REL_TOL, 0.0, "none: counted exactly"),
}

_INDEX_NAMES = ("ISE", "IAE", "ITSE", "ITAE")


def kind_of(metric: str) -> str:
    """The tolerance kind of a metric name: a results row's key ("full_run.ISE_rpm",
    "rise_time_s", "chatter.run.hf_rms_A", "load_step1.exc_pos_rpm", "ops_total") or a short name
    ("ISE", "rise", "settling", "overshoot", "ess", "relative_cost")."""
    last = metric.rsplit(".", 1)[-1]
    if any(metric == i or f"{i}_" in last for i in _INDEX_NAMES):
        return "index"
    if last.endswith("_A") or last.endswith("_A_per_s"):
        return "current"
    if last.startswith("ops") or "cost" in last:
        return "cost"
    if last.endswith("_s") or last in ("rise", "settling", "recovery"):
        return "time"
    if "overshoot" in last:
        return "overshoot"
    if last.endswith("_rpm") or last in ("ess", "excursion"):
        return "speed error"
    raise ValueError(f"no tolerance kind for metric {metric!r}")


def tolerance_of(metric: str) -> Tolerance:
    """The tolerance of ``metric`` (see :func:`kind_of`)."""
    return TOLERANCES[kind_of(metric)]


def tolerance_markdown() -> str:
    """The tolerance table as Markdown: kind, relative part, absolute floor, why."""
    lines = ["| metric kind | relative | absolute floor | why the floor |", "|---|---:|---:|---|"]
    for t in TOLERANCES.values():
        lines.append(f"| {t.kind} | {100 * t.rel:g} % of the best | {t.floor_text()} | {t.basis} |")
    lines += [
        "",
        f"A quoted value agrees when ours is within {100 * VALUE_REL_TOL:g} % of it (at least the "
        "floor of its kind); a printed value below the physical bound is *unreachable*. With "
        "repetitions a law ties when its 95 % interval overlaps the best law's.",
    ]
    return "\n".join(lines)


def combine(verdicts: Iterable[Verdict]) -> Verdict:
    """One verdict for several checks of one claim: n/a parts are left out; unreachable, then
    disagree, then tie wins over agree; n/a when nothing was computable."""
    vs = [v for v in verdicts if v != Verdict.NA]
    for v in (Verdict.UNREACHABLE, Verdict.DISAGREE, Verdict.TIE, Verdict.AGREE):
        if v in vs:
            return v
    return Verdict.NA


@dataclass(frozen=True)
class Ranked:
    """A ranking claim's verdict: ``best`` the laws at v*, ``within`` the laws counted equal to v*
    (best first), ``rival`` the law the margin is measured to (the best when X is behind, the
    runner-up when X agrees), ``gap`` |v_X − v_rival| [the metric's unit], ``tolerance`` how
    equal was judged ("within 2 %", "within 0.1 ms", "with overlapping 95 % intervals"),
    ``parts`` the members' verdicts of a group claim."""

    verdict: Verdict
    named: tuple[str, ...]
    best: tuple[str, ...] = ()
    within: tuple[str, ...] = ()
    best_value: float | None = None
    rival: str | None = None
    gap: float | None = None
    relative: bool = True  # the gap is shown relative to |v*| (else in the unit)
    unit: str = ""
    tolerance: str = ""
    largest: bool = False  # the claim is about the largest value ("highest", not "best")
    missing: tuple[str, ...] = ()  # laws without a value (the verdict is n/a)
    why: str = ""
    parts: tuple[Ranked, ...] = field(default=())


def _known(v: float | None) -> bool:
    return v is not None and not math.isnan(v)


def _gap_text(r: Ranked) -> str:
    if r.gap is None:
        return ""
    if not math.isfinite(r.gap):
        return "∞"
    if r.relative and r.best_value:
        p = 100.0 * r.gap / abs(r.best_value)
        return f"{p:.0f} %" if p >= 10 else f"{p:.1f} %"
    if r.unit == "s":
        return f"{r.gap * 1e3:.3g} ms"
    return f"{r.gap:.3g} {r.unit}".rstrip()


def describe(r: Ranked, names: Mapping[str, str] | None = None) -> str:
    """A ranking verdict as a table cell: "agree (12 % ahead of ISMC)", "disagree (best: ISMC,
    56 % ahead)", "tie (ISMC, TSMC within 2 %)", "n/a (why)"."""
    nm = names or {}

    def n(c: str) -> str:
        return nm.get(c, c)

    if r.parts:
        return (
            f"{r.verdict} ("
            + "; ".join(f"{', '.join(n(c) for c in p.named)}: {describe(p, nm)}" for p in r.parts)
            + ")"
        )
    if r.missing:
        return f"n/a (no value for {', '.join(n(c) for c in r.missing)})"
    if r.why:
        return f"{r.verdict} ({r.why})"
    if r.verdict == Verdict.NA:
        return "n/a"
    if r.verdict == Verdict.TIE:
        return f"tie ({', '.join(n(c) for c in r.within)} {r.tolerance})"
    if r.verdict == Verdict.AGREE:
        return f"agree ({_gap_text(r)} ahead of {n(r.rival)})" if r.rival else "agree"
    top = "highest" if r.largest else "best"
    return f"disagree ({top}: {', '.join(n(c) for c in r.best)}, {_gap_text(r)} ahead)"


def _rank_one(
    vals: dict[str, float],
    x: str,
    largest: bool,
    width: float,
    tol_text: str,
    unit: str,
    relative: bool,
    within_fn: Callable[[str, str], bool] | None = None,
) -> Ranked:
    sign = -1.0 if largest else 1.0
    order = sorted(vals, key=lambda c: (sign * vals[c], c))
    v_star = vals[order[0]]
    best = tuple(c for c in order if vals[c] == v_star)

    def gap(c: str) -> float:
        return 0.0 if vals[c] == v_star else abs(vals[c] - v_star)

    def close(c: str) -> bool:
        if within_fn is not None:
            return within_fn(c, order[0])
        if not math.isfinite(v_star):
            return vals[c] == v_star
        return gap(c) <= width * (1.0 + 1e-12)

    within = tuple(c for c in order if close(c))
    common = dict(
        named=(x,),
        best=best,
        within=within,
        best_value=v_star,
        unit=unit,
        tolerance=tol_text,
        largest=largest,
        relative=relative and math.isfinite(v_star) and v_star != 0.0,
    )
    if x not in within:
        return Ranked(Verdict.DISAGREE, rival=order[0], gap=gap(x), **common)
    if len(within) > 1:
        return Ranked(Verdict.TIE, **common)
    runner = order[1]
    return Ranked(Verdict.AGREE, rival=runner, gap=gap(runner), **common)


def _group(named: str | Sequence[str]) -> tuple[str, ...]:
    return (named,) if isinstance(named, str) else tuple(named)


def _by_member(
    vals: Mapping[str, object], group: tuple[str, ...], one: Callable[[dict, str], Ranked]
) -> Ranked:
    """A group claim: each member ranked against the laws not named, the verdicts combined."""
    parts = tuple(one({c: v for c, v in vals.items() if c == m or c not in group}, m) for m in group)
    return Ranked(combine(p.verdict for p in parts), named=group, parts=parts)


def rank_verdict(
    values: Mapping[str, float | None],
    named: str | Sequence[str],
    metric: str,
    *,
    largest: bool = False,
    tolerance: Tolerance | None = None,
) -> Ranked:
    """Whether ``named`` is best at ``metric`` among ``values`` (law → value; None or NaN: not
    measured, left out; +inf: never, e.g. a time never reached). Best = smallest, or largest
    with ``largest``. The tolerance is the metric's (:func:`tolerance_of`) unless given."""
    tol = tolerance or tolerance_of(metric)
    vals = {c: float(v) for c, v in values.items() if _known(v)}
    group = _group(named)
    missing = [c for c in group if c not in vals]
    if missing:
        return Ranked(Verdict.NA, named=group, missing=tuple(missing))
    if len(vals) < 2:
        return Ranked(Verdict.NA, named=group, why="fewer than two laws measured")
    if len(group) > 1:
        return _by_member(
            vals, group, lambda v, m: rank_verdict(v, m, metric, largest=largest, tolerance=tol)
        )
    x = group[0]
    sign = -1.0 if largest else 1.0
    v_star = min(sign * v for v in vals.values()) * sign
    return _rank_one(
        vals,
        x,
        largest,
        tol.width(v_star),
        tol.describe(v_star),
        tol.unit,
        relative=not tol.floor_rules(v_star),
    )


def second_verdict(
    values: Mapping[str, float | None], named: str, metric: str, *, largest: bool = False
) -> Ranked:
    """Whether ``named`` is second best at ``metric``: best among the laws other than the best
    one (a tie with the best counts as a tie); *disagree* when it is first by more than the
    tolerance, or behind the runner-up by more."""
    vals = {c: float(v) for c, v in values.items() if _known(v)}
    if named not in vals:
        return Ranked(Verdict.NA, named=(named,), missing=(named,))
    if len(vals) < 3:
        return Ranked(Verdict.NA, named=(named,), why="fewer than three laws measured")
    first = rank_verdict(vals, named, metric, largest=largest)
    if first.best != (named,) or first.verdict == Verdict.TIE:
        top = first.best[0] if named not in first.best else next(c for c in first.within if c != named)
        return rank_verdict({c: v for c, v in vals.items() if c != top}, named, metric, largest=largest)
    return Ranked(
        Verdict.DISAGREE,
        named=(named,),
        best=first.best,
        within=first.within,
        best_value=first.best_value,
        rival=first.rival,
        gap=first.gap,
        unit=first.unit,
        tolerance=first.tolerance,
        why="first by more than the tolerance, not second",
    )


def rank_verdict_ci(
    stats: Mapping[str, tuple[float, float, float] | None],
    named: str | Sequence[str],
    *,
    largest: bool = False,
) -> Ranked:
    """The statistical verdict of a ranking from repetitions: ``stats`` law → (mean, ci_low,
    ci_high) of its 95 % interval (None: not measured). Best = the best mean; X ties when its
    interval overlaps the best law's (and, X best, when another law's overlaps X's); X agrees when
    it is best and no other interval overlaps; X disagrees when its interval misses the best's."""
    st = {
        c: (float(m), float(lo), float(hi))
        for c, s in stats.items()
        if s is not None
        for m, lo, hi in [s]
        if _known(m) and _known(lo) and _known(hi)
    }
    group = _group(named)
    missing = [c for c in group if c not in st]
    if missing:
        return Ranked(Verdict.NA, named=group, missing=tuple(missing))
    if len(st) < 2:
        return Ranked(Verdict.NA, named=group, why="fewer than two laws measured")
    if len(group) > 1:
        return _by_member(st, group, lambda s, m: rank_verdict_ci(s, m, largest=largest))

    def overlap(c: str, best: str) -> bool:
        return st[c][1] <= st[best][2] and st[best][1] <= st[c][2]

    means = {c: s[0] for c, s in st.items()}
    return _rank_one(
        means, group[0], largest, 0.0, "with overlapping 95 % intervals", "", relative=True, within_fn=overlap
    )


@dataclass(frozen=True)
class Checked:
    """A value, zero, bound or group claim's verdict: ``ours`` the value judged, ``target`` what
    it was judged against (the printed value, the limit), ``width`` the tolerance used."""

    verdict: Verdict
    ours: float | None = None
    target: float | None = None
    width: float | None = None
    why: str = ""


def _num(v: float | None, unit: str = "") -> str:
    if v is None:
        return "–"
    if not math.isfinite(v):
        return "never" if v > 0 else "−∞"
    return f"{v:.4g} {unit}".rstrip()


def value_verdict(
    ours: float | None,
    printed: float,
    *,
    rel: float = VALUE_REL_TOL,
    floor: float = 0.0,
    bound: float | None = None,
    unit: str = "",
) -> Checked:
    """A quoted value: *unreachable* when ``printed`` is below the physical lower ``bound``;
    else ours agrees when |ours − printed| ≤ max(rel·|printed|, floor) [unit]; n/a without ours."""
    p = float(printed)
    if bound is not None and p < bound:
        return Checked(
            Verdict.UNREACHABLE,
            ours,
            p,
            None,
            f"printed {printed} {unit} is below the physical bound {_num(bound, unit)}".replace("  ", " "),
        )
    if not _known(ours):
        return Checked(Verdict.NA, None, p, None, "not measured")
    w = max(rel * abs(p), floor)
    off = abs(ours - p)
    rel_txt = f" ({100 * off / abs(p):.0f} % off)" if p and math.isfinite(off) else ""
    verdict = Verdict.AGREE if off <= w * (1.0 + 1e-12) else Verdict.DISAGREE
    return Checked(
        verdict, ours, p, w, f"{_num(ours, unit)} vs {printed} {unit}".replace("  ", " ") + rel_txt
    )


def zero_verdict(value: float | None, metric: str, *, expect_zero: bool = True) -> Checked:
    """Whether ``value`` is zero: |value| within the floor of the metric's kind (a kind without a
    floor has none: only exactly 0 is zero). ``expect_zero=False`` checks the claim "not zero"
    (a bias, a residual error)."""
    tol = tolerance_of(metric)
    if not _known(value):
        return Checked(Verdict.NA, None, 0.0, tol.floor, "not measured")
    is_zero = abs(value) <= tol.floor
    ok = is_zero == expect_zero
    rel = "≤" if is_zero else ">"
    return Checked(
        Verdict.AGREE if ok else Verdict.DISAGREE,
        value,
        0.0,
        tol.floor,
        f"|{_num(value)}| {rel} {tol.floor:g} {tol.unit}",
    )


def bound_verdict(value: float | None, limit: float, metric: str, *, below: bool = True) -> Checked:
    """The claim "value ≤ limit" (``below``) or "value ≥ limit": agree beyond the tolerance of the
    metric's kind on the claimed side of the limit, disagree beyond it on the other, tie within."""
    tol = tolerance_of(metric)
    if not _known(value):
        return Checked(Verdict.NA, None, limit, None, "not measured")
    w = tol.width(limit)
    d = (limit - value) if below else (value - limit)  # > 0: on the claimed side
    verdict = Verdict.AGREE if d > w else Verdict.DISAGREE if d < -w else Verdict.TIE
    rel = "≤" if below else "≥"
    return Checked(
        verdict, value, limit, w, f"{_num(value)} against {rel} {_num(limit)} {tol.unit} (± {w:.3g})"
    )


def groups_verdict(
    values: Mapping[str, float | None],
    better: Sequence[str],
    worse: Sequence[str],
    metric: str,
    *,
    largest: bool = False,
    names: Mapping[str, str] | None = None,
) -> Checked:
    """The claim "every law of ``better`` has a smaller value than every law of ``worse``" (a
    larger one with ``largest``): the worst of ``better`` against the best of ``worse``, agree
    beyond the tolerance of the better of the two, disagree beyond it the other way, tie within."""
    tol = tolerance_of(metric)
    nm = names or {}
    missing = [c for c in (*better, *worse) if not _known(values.get(c))]
    if missing:
        return Checked(Verdict.NA, why=f"no value for {', '.join(nm.get(c, c) for c in missing)}")
    sign = -1.0 if largest else 1.0
    ca = max(better, key=lambda c: sign * float(values[c]))  # the worst of the better group
    cb = min(worse, key=lambda c: sign * float(values[c]))  # the best of the worse group
    a, b = float(values[ca]), float(values[cb])
    w = tol.width(min(sign * a, sign * b) * sign)
    d = sign * (b - a)  # > 0: better group ahead
    verdict = Verdict.AGREE if d > w else Verdict.DISAGREE if d < -w else Verdict.TIE
    rel = ">" if largest else "<"
    return Checked(
        verdict,
        a,
        b,
        w,
        f"{nm.get(ca, ca)} {_num(a)} {rel} {nm.get(cb, cb)} {_num(b)} {tol.unit} (± {w:.3g})",
    )
