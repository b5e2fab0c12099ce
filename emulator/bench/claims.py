"""The paper's claims about its results, as data, each evaluated on our rows of every gain set and
on the paper's own printed numbers.

A claim is what the result paragraphs of each law's section and the sections "Analysis and
Discussion" through "Conclusion" state in words and our rows can check: a ranking (best, worst,
second), a quoted value, a zero or a bias, a bound, "never" (a band not re-entered), or one group
of laws against another. Each has an id, a paraphrase, its section, the scenarios and metrics it
is about, its test, the paper's numbers as printed, a function that evaluates it on the rows of
one gain set, and where the paper's printed numbers can check it, that check. The per-law
time-domain figures are compared value by value in tables.spec_table, not here; the verdicts and
their tolerances are ties'.

Made computable: "most resilient under load" = the smallest largest |e| over the load steps and
the smallest ISE with load; "smooth" and "rippled" = the chattering of iq* (the RMS of iq* minus
its 2 ms running median, in the steady state and over the run); "recovery" = the longest
recovery into the ±2 % band over the load steps (never: longer than any); cost = operations per
step (``ops_total``; the paper's relative cost for its own numbers).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from emulator.bench.paper import (
    BAND_PCT,
    INDICES,
    PAPER_LAWS,
    PRINTED_EXCURSIONS,
    PRINTED_INDICES,
    PRINTED_RELATIVE_COST,
    PRINTED_SPECS,
    QUOTED,
    SECTION,
    STATED_RANKINGS,
    STEP_RPM,
    Printed,
    StatedRanking,
)
from emulator.bench.ties import (
    Checked,
    Ranked,
    Verdict,
    bound_verdict,
    combine,
    describe,
    groups_verdict,
    rank_verdict,
    second_verdict,
    tolerance_of,
    value_verdict,
    zero_verdict,
)
from firmware_model import PAPER_NAMES

NODIST, DIST = "paper_nodist", "paper_dist"
BOTH = (NODIST, DIST)

Rows = Mapping[tuple[str, str], Mapping[str, Any]]  # (scenario, controller) → the results row of one gain set
Cost = Mapping[str, Mapping[str, Any]]  # controller → {"ops_total": operations per step, …}

#: times whose None in a row means "never reached before the end of the run" (ranked as +inf)
NEVER_TIMES = ("rise_time_s", "settling_time_s", "settling_whole_run_s")


def _never(key: str) -> bool:
    return key in NEVER_TIMES or key.endswith(".recovery_s")


def row_value(row: Mapping[str, Any], key: str) -> float | None:
    """``row[key]`` as a float: None when the key is absent (not measured) or its value is None,
    except a time of :data:`NEVER_TIMES` or a recovery, whose None is +inf (never)."""
    if key not in row:
        return None
    v = row[key]
    if v is None:
        return math.inf if _never(key) else None
    v = float(v)
    return None if math.isnan(v) else v


def load_steps(row: Mapping[str, Any]) -> list[int]:
    """The load steps a row measured (1, 2, …)."""
    steps = set()
    for k in row:
        if k.startswith("load_step") and "." in k:
            head = k.split(".", 1)[0][len("load_step") :]
            if head.isdigit():
                steps.add(int(head))
    return sorted(steps)


def largest_excursion(row: Mapping[str, Any]) -> float | None:
    """The largest |e| over every load step's signed excursions [r/min] (None: a step without
    ``exc_pos_rpm``/``exc_neg_rpm``, or no load step)."""
    out: list[float] = []
    steps = load_steps(row)
    for j in steps:
        keys = (f"load_step{j}.exc_pos_rpm", f"load_step{j}.exc_neg_rpm")
        if not all(k in row for k in keys):
            return None
        out += [abs(float(row[k])) for k in keys if row[k] is not None]
    return max(out) if out else None


def longest_recovery(row: Mapping[str, Any]) -> float | None:
    """The longest recovery into the ±2 % band over the load steps [s] (+inf: one never recovers;
    None: not measured)."""
    vals = [row_value(row, f"load_step{j}.recovery_s") for j in load_steps(row)]
    if not vals or any(v is None for v in vals):
        return None
    return max(v for v in vals if v is not None)


@dataclass(frozen=True)
class Measure:
    """A number taken from one results row: ``name`` (its tolerance's metric name, the label of the
    values a verdict used), ``get`` (row → value, None: not measured)."""

    name: str
    get: Callable[[Mapping[str, Any]], float | None]
    needs: str = ""  # the row keys it reads, for "not measured" (default: name)


def key_measure(key: str) -> Measure:
    """A row's key as a measure (:func:`row_value`)."""
    return Measure(key, lambda r: row_value(r, key))


EXCURSION = Measure("load_steps.max_abs_exc_rpm", largest_excursion, "load_step{j}.exc_pos_rpm, exc_neg_rpm")
RECOVERY = Measure("load_steps.max_recovery_s", longest_recovery, "load_step{j}.recovery_s")

#: a ranking's metric name → its measure on a row (whole-run indices: what the paper's tables integrate)
RANK_MEASURE: dict[str, Measure] = {
    **{i: key_measure(f"full_run.{i}_rpm") for i in INDICES},
    "rise": key_measure("rise_time_s"),
    "settling": key_measure("settling_time_s"),
    "overshoot": key_measure("overshoot_pct"),
}


def printed_metric(scenario: str, metric: str) -> dict[str, float | None]:
    """The paper's printed value of a ranking metric per controller (+inf: "never"; None: not printed)."""
    if metric in INDICES:
        i = INDICES.index(metric)
        return {c: v[i] for c, v in PRINTED_INDICES[scenario].items()}
    out: dict[str, float | None] = {}
    for c, spec in PRINTED_SPECS[scenario].items():
        v = spec.get(metric)
        out[c] = math.inf if v == "never" else v if isinstance(v, float) else None
    return out


@dataclass(frozen=True)
class Outcome:
    """A claim evaluated: its verdict, why (the numbers, in words), and the values used
    ("scenario/controller/metric" → value)."""

    verdict: Verdict
    why: str
    values: dict[str, float | None] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        return {"verdict": str(self.verdict), "why": self.why, "values": dict(self.values)}


Evaluate = Callable[[Rows, Cost | None], Outcome]


@dataclass(frozen=True)
class Claim:
    """One claim of the paper: ``test`` is one of best, worst, second, value, zero, nonzero, bound,
    never, compare-groups, all-of, n/a; ``paper`` its numbers as printed; ``evaluate`` (rows of
    one gain set, cost rows or None) → Outcome; ``paper_check`` () → Outcome on the paper's own
    printed numbers, None where they cannot check it."""

    id: str
    text: str
    section: str
    scenarios: tuple[str, ...]
    metrics: tuple[str, ...]
    test: str
    paper: tuple[str, ...]
    evaluate: Evaluate
    paper_check: Callable[[], Outcome] | None = None


class UnavailableError(Exception):
    """A claim's numbers are not in what it was given (the reason is the message)."""


def _name(c: str) -> str:
    return PAPER_NAMES.get(c, c)


def _laws(rows: Rows, scenario: str) -> dict[str, Mapping[str, Any]]:
    return {c: r for (s, c), r in rows.items() if s == scenario}


# where a verdict's values come from: (rows, cost, scenario) → controller → value
Source = Callable[[Rows, Cost | None, str], dict[str, float | None]]


def from_rows(m: Measure) -> Source:
    """A measure of every law's row of one scenario."""

    def get(rows: Rows, cost: Cost | None, scenario: str) -> dict[str, float | None]:
        runs = _laws(rows, scenario)
        if not runs:
            raise UnavailableError(f"no {scenario} run")
        return {c: m.get(r) for c, r in runs.items()}

    return get


def from_cost(rows: Rows, cost: Cost | None, scenario: str) -> dict[str, float | None]:
    """Every law's operations per step (the complexity rows)."""
    if not cost:
        raise UnavailableError("not computed here: needs the complexity rows (ops_total per law)")
    return {c: None if v.get("ops_total") is None else float(v["ops_total"]) for c, v in cost.items()}


def _prefix(scenario: str, many: bool) -> str:
    return f"{scenario}: " if many and scenario else ""


def _scan(
    scenarios: Sequence[str], one: Callable[[str], tuple[Verdict, str, dict[str, float | None]]]
) -> Outcome:
    """A claim over several scenarios: each scenario's verdict, combined."""
    verdicts, whys, values = [], [], {}
    for s in scenarios or ("",):
        try:
            v, why, vals = one(s)
        except UnavailableError as e:
            v, why, vals = Verdict.NA, str(e), {}
        verdicts.append(v)
        whys.append(_prefix(s, len(scenarios) > 1) + why)
        values.update(vals)
    return Outcome(combine(verdicts), "; ".join(whys), values)


def _label(scenario: str, law: str, metric: str) -> str:
    return "/".join(p for p in (scenario, law, metric) if p)


def _rank_claim(
    cid: str,
    text: str,
    section: str,
    scenarios: tuple[str, ...],
    metric: str,
    source: Source,
    named: tuple[str, ...],
    paper: tuple[str, ...],
    printed: Callable[[str], dict] | None = None,
    *,
    largest: bool = False,
    second: bool = False,
) -> Claim:
    """A ranking: ``named`` best (``largest``: largest; ``second``: second best) at ``metric``."""

    def verdict(vals: dict[str, float | None]) -> Ranked:
        if second:
            return second_verdict(vals, named[0], metric, largest=largest)
        return rank_verdict(vals, named, metric, largest=largest)

    def evaluate(rows: Rows, cost: Cost | None) -> Outcome:
        def one(s: str) -> tuple[Verdict, str, dict[str, float | None]]:
            vals = source(rows, cost, s)
            r = verdict(vals)
            return r.verdict, describe(r, PAPER_NAMES), {_label(s, c, metric): v for c, v in vals.items()}

        return _scan(scenarios, one)

    check = None
    if printed is not None:

        def check() -> Outcome:
            def one(s: str) -> tuple[Verdict, str, dict[str, float | None]]:
                vals = printed(s)
                r = verdict(vals)
                return r.verdict, describe(r, PAPER_NAMES), {_label(s, c, metric): v for c, v in vals.items()}

            return _scan(scenarios, one)

    test = "second" if second else "worst" if largest else "best"
    return Claim(cid, text, section, scenarios, (metric,), test, paper, evaluate, check)


def _checks(parts: list[tuple[str, Checked]], values: dict[str, float | None]) -> Outcome:
    reasons = {c.why for _, c in parts}
    if len(parts) > 1 and len(reasons) == 1 and all(c.verdict == Verdict.NA for _, c in parts):
        return Outcome(Verdict.NA, reasons.pop(), values)  # one reason for every part: said once
    why = "; ".join(f"{label}: {c.why}" if label else c.why for label, c in parts)
    return Outcome(combine(c.verdict for _, c in parts), why, values)


def _per_law_claim(
    cid: str,
    text: str,
    section: str,
    scenarios: tuple[str, ...],
    m: Measure,
    laws: tuple[str, ...],
    test: str,
    paper: tuple[str, ...],
    judge: Callable[[float | None], Checked],
    printed: Mapping[tuple[str, str], float | None] | None = None,
) -> Claim:
    """A check of each named law's value in each scenario (``judge``: value → Checked)."""
    many = len(scenarios) * len(laws) > 1

    def run(get: Callable[[str, str], float | None]) -> Outcome:
        parts, values = [], {}
        for s in scenarios:
            for c in laws:
                try:
                    v = get(s, c)
                except UnavailableError as e:
                    parts.append((_label(s, _name(c), "") if many else "", Checked(Verdict.NA, why=str(e))))
                    continue
                values[_label(s, c, m.name)] = v
                chk = (
                    judge(v)
                    if v is not None
                    else Checked(Verdict.NA, why=f"not measured: {m.needs or m.name}")
                )
                parts.append((_label(s, _name(c), "") if many else "", chk))
        return _checks(parts, values)

    def evaluate(rows: Rows, cost: Cost | None) -> Outcome:
        def get(s: str, c: str) -> float | None:
            if (s, c) not in rows:
                raise UnavailableError(f"no {s} run of {_name(c)}")
            return m.get(rows[(s, c)])

        return run(get)

    check = None if printed is None else (lambda: run(lambda s, c: printed.get((s, c))))
    return Claim(cid, text, section, scenarios, (m.name,), test, paper, evaluate, check)


def _zero_claim(
    cid: str,
    text: str,
    section: str,
    scenarios: tuple[str, ...],
    m: Measure,
    laws: tuple[str, ...],
    paper: tuple[str, ...],
    printed: Mapping[tuple[str, str], float | None] | None = None,
    *,
    expect_zero: bool = True,
) -> Claim:
    """Each named law's value is zero (``expect_zero``) or is not (a bias)."""
    return _per_law_claim(
        cid,
        text,
        section,
        scenarios,
        m,
        laws,
        "zero" if expect_zero else "nonzero",
        paper,
        lambda v: zero_verdict(v, m.name, expect_zero=expect_zero),
        printed,
    )


def _bound_claim(
    cid: str,
    text: str,
    section: str,
    scenarios: tuple[str, ...],
    m: Measure,
    laws: tuple[str, ...],
    limit: float,
    paper: tuple[str, ...],
    printed: Mapping[tuple[str, str], float | None] | None = None,
    *,
    below: bool = True,
) -> Claim:
    """Each named law's value is at most (``below``) or at least ``limit``."""
    return _per_law_claim(
        cid,
        text,
        section,
        scenarios,
        m,
        laws,
        "bound",
        paper,
        lambda v: bound_verdict(v, limit, m.name, below=below),
        printed,
    )


def _never_claim(
    cid: str,
    text: str,
    section: str,
    scenario: str,
    key: str,
    law: str,
    paper: tuple[str, ...],
    check: Callable[[], Outcome] | None = None,
) -> Claim:
    """A time that is never reached: the row holds ``key`` and its value is None."""

    def evaluate(rows: Rows, cost: Cost | None) -> Outcome:
        row = rows.get((scenario, law))
        if row is None:
            return Outcome(Verdict.NA, f"no {scenario} run of {_name(law)}")
        if key not in row:
            return Outcome(Verdict.NA, f"not measured: {key}")
        v = row[key]
        if v is None:
            return Outcome(
                Verdict.AGREE,
                "never within the band again before the end of the run",
                {_label(scenario, law, key): math.inf},
            )
        return Outcome(
            Verdict.DISAGREE,
            f"inside the band for good after {float(v):.4g} s",
            {_label(scenario, law, key): float(v)},
        )

    return Claim(cid, text, section, (scenario,), (key,), "never", paper, evaluate, check)


def _groups_claim(
    cid: str,
    text: str,
    section: str,
    scenarios: tuple[str, ...],
    metrics: tuple[str, ...],
    sources: tuple[Source, ...],
    better: tuple[str, ...],
    worse: tuple[str, ...],
    paper: tuple[str, ...],
    printed: Callable[[str], dict] | None = None,
    *,
    largest: bool = False,
    paper_note: str | None = None,
) -> Claim:
    """Every law of ``better`` has a smaller (``largest``: larger) value than every law of ``worse``,
    at every metric and scenario."""

    def judge(get: Callable[[int, str], dict[str, float | None]]) -> Outcome:
        parts, values = [], {}
        many = len(metrics) * max(1, len(scenarios)) > 1
        for k, metric in enumerate(metrics):
            for s in scenarios or ("",):
                label = _label(s, "", metric) if many else ""
                try:
                    vals = get(k, s)
                except UnavailableError as e:
                    parts.append((label, Checked(Verdict.NA, why=str(e))))
                    continue
                values.update({_label(s, c, metric): vals.get(c) for c in (*better, *worse)})
                parts.append(
                    (label, groups_verdict(vals, better, worse, metric, largest=largest, names=PAPER_NAMES))
                )
        return _checks(parts, values)

    def evaluate(rows: Rows, cost: Cost | None) -> Outcome:
        return judge(lambda k, s: sources[k](rows, cost, s))

    check = None
    if printed is not None:

        def check() -> Outcome:
            return judge(lambda k, s: printed(s))

    elif paper_note is not None:

        def check() -> Outcome:
            return Outcome(Verdict.NA, paper_note)

    return Claim(cid, text, section, scenarios, metrics, "compare-groups", paper, evaluate, check)


def _all_of(cid: str, text: str, section: str, parts: tuple[Claim, ...], paper: tuple[str, ...]) -> Claim:
    """A claim that holds when each of its parts does (their verdicts combined)."""

    def join(outcomes: list[tuple[Claim, Outcome]]) -> Outcome:
        values: dict[str, float | None] = {}
        for _, o in outcomes:
            values.update(o.values)
        why = "; ".join(f"{c.text or c.metrics[0]}: {o.why}" for c, o in outcomes)
        return Outcome(combine(o.verdict for _, o in outcomes), why, values)

    def evaluate(rows: Rows, cost: Cost | None) -> Outcome:
        return join([(p, p.evaluate(rows, cost)) for p in parts])

    def check() -> Outcome:
        return join(
            [(p, p.paper_check() if p.paper_check else Outcome(Verdict.NA, "not printed")) for p in parts]
        )

    scen = tuple(dict.fromkeys(s for p in parts for s in p.scenarios))
    metrics = tuple(m for p in parts for m in p.metrics)
    return Claim(cid, text, section, scen, metrics, "all-of", paper, evaluate, check)


def _not_computable(cid: str, text: str, section: str, paper: tuple[str, ...], reason: str) -> Claim:
    def evaluate(rows: Rows, cost: Cost | None) -> Outcome:
        return Outcome(Verdict.NA, reason)

    return Claim(cid, text, section, (), (), "n/a", paper, evaluate, lambda: Outcome(Verdict.NA, reason))


# --- the paper's own numbers -------------------------------------------------------------------


def _spec(scenario: str, law: str, metric: str) -> float | None:
    v = PRINTED_SPECS[scenario][law].get(metric)
    return math.inf if v == "never" else v if isinstance(v, float) else None


def _printed_excursion(law: str) -> float | None:
    exc = PRINTED_EXCURSIONS.get(law)
    return max(abs(x.e_rpm) for x in exc) if exc else None


def _exc_text(law: str) -> str:
    parts = []
    for x in PRINTED_EXCURSIONS[law]:
        when = f" at {x.t_s} s" if x.t_s is not None else f" (load step {x.step})"
        parts.append(f"{x.e_rpm} r/min{when}")
    return f"{_name(law)} " + ", ".join(parts)


def _relative_cost(scenario: str) -> dict[str, float | None]:
    return dict(PRINTED_RELATIVE_COST)


def _ps(scenario: str, law: str, metric: str) -> str:
    """A law's printed value of ``metric`` (an index, "rise", "settling", "overshoot", "ess") with
    its unit: "TSMC 0.0005 %", "CSMC never"."""
    return f"{_name(law)} {_printed_text(scenario, law, metric)}"


def _costs(*laws: str) -> tuple[str, ...]:
    return tuple(f"{_name(c)} {PRINTED_RELATIVE_COST[c]}×" for c in laws)


def _unit(metric: str) -> str:
    return {"rise": " s", "settling": " s", "overshoot": " %", "ess": " r/min"}.get(metric, "")


def _printed_text(scenario: str, law: str, metric: str) -> str:
    v = (
        PRINTED_INDICES[scenario][law][INDICES.index(metric)]
        if metric in INDICES
        else PRINTED_SPECS[scenario][law][metric]
    )
    return "–" if v is None else f"{v}{_unit(metric)}" if isinstance(v, Printed) else str(v)


def _ranking_paper(sr: StatedRanking, scenarios: tuple[str, ...]) -> tuple[str, ...]:
    """The printed numbers a stated ranking is about: the named law's, and the printed best's
    where it is another law."""
    out = []
    for s in scenarios:
        vals = {c: v for c, v in printed_metric(s, sr.metric).items() if v is not None}
        named = [f"{_name(c)} {_printed_text(s, c, sr.metric)}" for c in sr.named]
        if vals:
            top = (max if sr.largest else min)(vals, key=lambda c: vals[c])
            if top not in sr.named:
                named.append(f"printed best {_name(top)} {_printed_text(s, top, sr.metric)}")
        out.append(f"{s}: " + ", ".join(named))
    return tuple(out)


def _stated(sr: StatedRanking) -> Claim:
    scen = BOTH if sr.scenario == "both" else (sr.scenario,)
    m = RANK_MEASURE[sr.metric]
    return _rank_claim(
        sr.id,
        sr.claim,
        sr.section,
        scen,
        m.name,
        from_rows(m),
        sr.named,
        _ranking_paper(sr, scen),
        lambda s: printed_metric(s, sr.metric),
        largest=sr.largest,
    )


def _q(key: str) -> str:
    q = QUOTED[key]
    return f"{q.value} {q.unit}"


BAND_RPM = float(STEP_RPM) * float(BAND_PCT) / 100.0  # ±2 % of the 700 r/min step [r/min]
ESS = key_measure("ess_rpm")
ABS_ESS = Measure(
    "abs.ess_rpm", lambda r: None if row_value(r, "ess_rpm") is None else abs(row_value(r, "ess_rpm"))
)


def _ismc_ratio(rows: Rows, cost: Cost | None) -> Outcome:
    q = QUOTED["ismc_settling_ratio"].value
    a = rows.get((DIST, "integral"), {})
    b = rows.get((NODIST, "integral"), {})
    whole, step = row_value(a, "settling_whole_run_s"), row_value(b, "settling_time_s")
    vals = {
        _label(DIST, "integral", "settling_whole_run_s"): whole,
        _label(NODIST, "integral", "settling_time_s"): step,
    }
    if whole is None or step is None or step <= 0 or not math.isfinite(step):
        return Outcome(Verdict.NA, "not measured: ISMC's settling in both cases", vals)
    c = value_verdict(whole / step, q, unit="×")
    return Outcome(c.verdict, c.why, vals)


def _ismc_ratio_paper() -> Outcome:
    whole, step = _spec(DIST, "integral", "settling"), _spec(NODIST, "integral", "settling")
    c = value_verdict(whole / step, QUOTED["ismc_settling_ratio"].value, unit="×")
    return Outcome(
        c.verdict,
        f"its printed {PRINTED_SPECS[DIST]['integral']['settling']} s / "
        f"{PRINTED_SPECS[NODIST]['integral']['settling']} s: {c.why}",
    )


def _fosmc_settling(rows: Rows, cost: Cost | None) -> Outcome:
    row = rows.get((DIST, "fractional"))
    q = QUOTED["fosmc_settling_dist"].value
    if row is None:
        return Outcome(Verdict.NA, f"no {DIST} run of FOSMC")
    v, b = row_value(row, "settling_time_s"), row_value(row, "settling_time_s.bound")
    c = value_verdict(None if v is None else v * 1e3, q, bound=None if b is None else b * 1e3, unit="ms")
    return Outcome(
        c.verdict,
        c.why,
        {
            _label(DIST, "fractional", "settling_time_s"): v,
            _label(DIST, "fractional", "settling_time_s.bound"): b,
        },
    )


def _fosmc_settling_paper() -> Outcome:
    own = PRINTED_SPECS[DIST]["fractional"]["settling"]
    c = value_verdict(float(own) * 1e3, QUOTED["fosmc_settling_dist"].value, unit="ms")
    return Outcome(c.verdict, f"its FOSMC section prints {own} s: {c.why}")


def _asmc_overshoot(rows: Rows, cost: Cost | None) -> Outcome:
    row = rows.get((DIST, "adaptive"))
    if row is None:
        return Outcome(Verdict.NA, f"no {DIST} run of ASMC")
    key = "overshoot_whole_run_pct"
    v = row_value(row, key)
    c = value_verdict(v, QUOTED["asmc_overshoot_dist"].value, floor=tolerance_of(key).floor, unit="%")
    return Outcome(
        c.verdict, c.why if v is not None else f"not measured: {key}", {_label(DIST, "adaptive", key): v}
    )


def _asmc_overshoot_paper() -> Outcome:
    neg = min(x.e_rpm for x in PRINTED_EXCURSIONS["adaptive"])
    pct = 100.0 * abs(neg) / float(STEP_RPM)
    return Outcome(
        Verdict.NA,
        f"its ASMC section prints no overshoot with load (its no-load one is "
        f"{PRINTED_SPECS[NODIST]['adaptive']['overshoot']} %); its {neg} r/min after the load is "
        f"removed is {pct:.2f} % of the step above it",
    )


def _claims() -> tuple[Claim, ...]:
    s = SECTION
    stated = tuple(_stated(sr) for sr in STATED_RANKINGS)
    ess_printed = {(sc, c): _spec(sc, c, "ess") for sc in BOTH for c in PAPER_LAWS}
    abs_ess_printed = {k: None if v is None else abs(v) for k, v in ess_printed.items()}
    over_printed = {(NODIST, c): _spec(NODIST, c, "overshoot") for c in PAPER_LAWS}
    exc_printed = {(DIST, c): _printed_excursion(c) for c in PAPER_LAWS}
    whole_printed = {(DIST, c): _spec(DIST, c, "settling") for c in PAPER_LAWS}
    recovery_printed = {c: _spec(DIST, c, "settling") for c in PAPER_LAWS}
    band = f"±{BAND_PCT} % of {STEP_RPM} r/min = ±{BAND_RPM:g} r/min"
    exc_limit_1pct = float(STEP_RPM) * float(QUOTED["tsmc_excursions_pct"].value) / 100.0
    chatter = ("chatter.steady.hf_rms_A", "chatter.run.hf_rms_A")
    cheap_note = "the paper's Table tab:complexity_bar, relative cost per update"
    resilient = _all_of(
        "stsmc.dist.most_resilient",
        "STSMC is the most resilient under load (smallest largest |e| over the load "
        "steps, and smallest ISE with load)",
        f"{s['dist']}; {s['quantitative']}",
        (
            _rank_claim(
                "stsmc.dist.smallest_excursion",
                "largest |e| at the load steps",
                "",
                (DIST,),
                EXCURSION.name,
                from_rows(EXCURSION),
                ("super_twisting",),
                (),
                lambda _s: {c: _printed_excursion(c) for c in PAPER_LAWS},
            ),
            _rank_claim(
                "stsmc.dist.smallest_ise",
                "ISE with load",
                "",
                (DIST,),
                RANK_MEASURE["ISE"].name,
                from_rows(RANK_MEASURE["ISE"]),
                ("super_twisting",),
                (),
                lambda _s: printed_metric(DIST, "ISE"),
            ),
        ),
        (_ps(DIST, "super_twisting", "ISE") + " with load", "no STSMC excursion printed"),
    )
    return (
        *stated,
        _zero_claim(
            "csmc_tsmc.nodist.zero_overshoot",
            "CSMC and TSMC reach the step without overshoot",
            f"{s['nodist']}; {s['conventional']}; {s['terminal']}",
            (NODIST,),
            key_measure("overshoot_pct"),
            ("conventional", "terminal"),
            (_ps(NODIST, "conventional", "overshoot"), _ps(NODIST, "terminal", "overshoot")),
            over_printed,
        ),
        _zero_claim(
            "csmc.dist.bias",
            "CSMC keeps a steady-state bias under load",
            f"{s['conventional']}; {s['analysis']}; {s['interpretation']}",
            (DIST,),
            ABS_ESS,
            ("conventional",),
            (_ps(DIST, "conventional", "ess"), f"≈ {_q('csmc_bias_pct')}"),
            abs_ess_printed,
            expect_zero=False,
        ),
        _never_claim(
            "csmc.dist.no_reentry",
            "CSMC does not re-enter the ±2 % band under load",
            f"{s['conventional']}; {s['analysis']}",
            DIST,
            "settling_whole_run_s",
            "conventional",
            ("never re-enters", _ps(DIST, "conventional", "ess")),
            lambda: _checks(
                [
                    (
                        "its bias against the band",
                        bound_verdict(
                            abs(_spec(DIST, "conventional", "ess")), BAND_RPM, "ess_rpm", below=False
                        ),
                    )
                ],
                {},
            ),
        ),
        _zero_claim(
            "ismc.zero_ess",
            "ISMC has zero steady-state error with and without load",
            f"{s['integral']}; {s['analysis']}; {s['quantitative']}",
            BOTH,
            ESS,
            ("integral",),
            ("zero in both cases",),
            ess_printed,
        ),
        Claim(
            "ismc.dist.settling_ratio",
            "ISMC settles about 12.4 times slower with load than without",
            f"{s['integral']}; {s['analysis']}",
            BOTH,
            ("settling_whole_run_s", "settling_time_s"),
            "value",
            (
                _ps(DIST, "integral", "settling"),
                _ps(NODIST, "integral", "settling"),
                _q("ismc_settling_ratio"),
            ),
            _ismc_ratio,
            _ismc_ratio_paper,
        ),
        _rank_claim(
            "ismc.dist.longest_recovery",
            "ISMC needs the longest recovery after the load steps",
            f"{s['quantitative']}; {s['interpretation']}",
            (DIST,),
            RECOVERY.name,
            from_rows(RECOVERY),
            ("integral",),
            (
                _ps(DIST, "integral", "settling") + " (whole-run settling)",
                _ps(DIST, "conventional", "settling"),
            ),
            lambda _s: recovery_printed,
            largest=True,
        ),
        _zero_claim(
            "tsmc.zero_ess",
            "TSMC has zero steady-state error with and without load",
            f"{s['terminal']}; {s['analysis']}",
            BOTH,
            ESS,
            ("terminal",),
            ("zero in both cases",),
            ess_printed,
        ),
        _bound_claim(
            "tsmc.dist.within_band",
            "TSMC stays within the ±2 % band at the load steps",
            s["terminal"],
            (DIST,),
            EXCURSION,
            ("terminal",),
            BAND_RPM,
            (_exc_text("terminal"), band),
            exc_printed,
        ),
        _bound_claim(
            "tsmc.dist.excursions_under_1pct",
            "TSMC's excursions at the load steps stay under 1 %",
            s["analysis"],
            (DIST,),
            EXCURSION,
            ("terminal",),
            exc_limit_1pct,
            (_exc_text("terminal"), f"< {_q('tsmc_excursions_pct')}"),
            exc_printed,
        ),
        _bound_claim(
            "asmc.dist.within_band",
            "ASMC stays within the ±2 % band at the load steps",
            s["adaptive"],
            (DIST,),
            EXCURSION,
            ("adaptive",),
            BAND_RPM,
            (_exc_text("adaptive"), band),
            exc_printed,
        ),
        Claim(
            "asmc.dist.overshoot",
            "ASMC overshoots by only 0.28 % with load",
            s["dist"],
            (DIST,),
            ("overshoot_whole_run_pct",),
            "value",
            (_q("asmc_overshoot_dist"),),
            _asmc_overshoot,
            _asmc_overshoot_paper,
        ),
        _bound_claim(
            "fosmc.dist.within_band",
            "FOSMC stays within the ±2 % band at the load steps",
            s["fractional"],
            (DIST,),
            EXCURSION,
            ("fractional",),
            BAND_RPM,
            (_exc_text("fractional"), band),
            exc_printed,
        ),
        _bound_claim(
            "fosmc.dist.settles_under_50ms",
            "FOSMC settles within 50 ms with load (over the whole run)",
            s["fractional"],
            (DIST,),
            key_measure("settling_whole_run_s"),
            ("fractional",),
            float(QUOTED["fosmc_settling_bound"].value) * 1e-3,
            (_ps(DIST, "fractional", "settling"), f"< {_q('fosmc_settling_bound')}"),
            whole_printed,
        ),
        Claim(
            "fosmc.dist.settling_1p5ms",
            "FOSMC settles in 1.5 ms with load",
            s["dist"],
            (DIST,),
            ("settling_time_s",),
            "value",
            (_q("fosmc_settling_dist"), "its own section: " + _ps(DIST, "fractional", "settling")),
            _fosmc_settling,
            _fosmc_settling_paper,
        ),
        _zero_claim(
            "fosmc.dist.bias",
            "FOSMC keeps a steady-state bias under load",
            f"{s['fractional']}; {s['analysis']}; {s['dist']}; {s['interpretation']}",
            (DIST,),
            ABS_ESS,
            ("fractional",),
            (_ps(DIST, "fractional", "ess"), f"≈ {_q('fosmc_bias_pct')}"),
            abs_ess_printed,
            expect_zero=False,
        ),
        _zero_claim(
            "fosmc.nodist.bias",
            "FOSMC keeps a steady-state bias without load",
            s["nodist"],
            (NODIST,),
            ABS_ESS,
            ("fractional",),
            ("its own section: " + _ps(NODIST, "fractional", "ess"),),
            abs_ess_printed,
            expect_zero=False,
        ),
        _zero_claim(
            "stsmc.zero_ess",
            "STSMC has (near) zero steady-state error with and without load",
            f"{s['super_twisting']}; {s['analysis']}",
            BOTH,
            ESS,
            ("super_twisting",),
            ("≈ 0 in both cases",),
            ess_printed,
        ),
        _groups_claim(
            "stsmc.nodist.overshoot_above_ismc_tsmc",
            "STSMC overshoots more than ISMC and TSMC",
            s["super_twisting"],
            (NODIST,),
            ("overshoot_pct",),
            (from_rows(key_measure("overshoot_pct")),),
            ("super_twisting",),
            ("integral", "terminal"),
            tuple(_ps(NODIST, c, "overshoot") for c in ("super_twisting", "integral", "terminal")),
            lambda _s: {c: v for (_, c), v in over_printed.items()},
            largest=True,
        ),
        _rank_claim(
            "stsmc.nodist.second_iae",
            "STSMC has the second-lowest IAE without load",
            s["nodist"],
            (NODIST,),
            RANK_MEASURE["IAE"].name,
            from_rows(RANK_MEASURE["IAE"]),
            ("super_twisting",),
            (_ps(NODIST, "super_twisting", "IAE"), _ps(NODIST, "adaptive", "IAE")),
            lambda _s: printed_metric(NODIST, "IAE"),
            second=True,
        ),
        resilient,
        _groups_claim(
            "tradeoff.smooth_vs_ripple",
            "STSMC and ASMC actuate smoothly; CSMC and TSMC keep a ripple",
            s["tradeoffs"],
            BOTH,
            chatter,
            tuple(from_rows(key_measure(k)) for k in chatter),
            ("super_twisting", "adaptive"),
            ("conventional", "terminal"),
            ("no number printed",),
            paper_note="the paper prints no chattering figure (its control-effort plots are not included)",
        ),
        _rank_claim(
            "cost.csmc_ismc_cheapest",
            "CSMC and ISMC cost the least per step",
            s["complexity"],
            (),
            "ops_total",
            from_cost,
            ("conventional", "integral"),
            (*_costs("conventional", "integral"), cheap_note),
            _relative_cost,
        ),
        _rank_claim(
            "impl.csmc_tsmc_cheapest",
            "CSMC and TSMC need the least computation",
            s["implementation"],
            (),
            "ops_total",
            from_cost,
            ("conventional", "terminal"),
            _costs("conventional", "terminal", "integral"),
            _relative_cost,
        ),
        _groups_claim(
            "cost.tsmc_above_csmc_ismc",
            "TSMC costs more than CSMC and ISMC",
            s["complexity"],
            (),
            ("ops_total",),
            (from_cost,),
            ("conventional", "integral"),
            ("terminal",),
            _costs("conventional", "integral", "terminal"),
            _relative_cost,
        ),
        _groups_claim(
            "cost.asmc_stsmc_above_baseline",
            "ASMC and STSMC cost more than CSMC, ISMC and TSMC",
            s["complexity"],
            (),
            ("ops_total",),
            (from_cost,),
            ("conventional", "integral", "terminal"),
            ("adaptive", "super_twisting"),
            _costs("adaptive", "super_twisting", "terminal"),
            _relative_cost,
        ),
        _rank_claim(
            "cost.fosmc_costliest",
            "FOSMC costs the most per step",
            f"{s['complexity']}; {s['implementation']}",
            (),
            "ops_total",
            from_cost,
            ("fractional",),
            (*_costs("fractional"), "> 50 multiplications"),
            _relative_cost,
            largest=True,
        ),
        _rank_claim(
            "tradeoff.fosmc_asmc_costliest",
            "FOSMC and ASMC are the costliest laws",
            s["tradeoffs"],
            (),
            "ops_total",
            from_cost,
            ("fractional", "adaptive"),
            _costs("fractional", "adaptive", "super_twisting"),
            _relative_cost,
            largest=True,
        ),
        _not_computable(
            "cost.feasible_100us",
            "STSMC and ASMC fit a 100 µs period on a 100 MHz DSP",
            s["complexity"],
            (f"{_q('dsp_period')} period", f"{_q('dsp_clock')} DSP"),
            "not computable on this machine: needs the MCU build (cycles on the target)",
        ),
    )


CLAIMS: tuple[Claim, ...] = _claims()


def _cost_for(cost: Mapping[str, Any] | None, gains: str) -> Cost | None:
    """The cost rows of one gain set from either shape: {controller: {…}} or {gains: {controller: {…}}}."""
    if not cost:
        return None
    if set(cost) <= set(PAPER_LAWS):
        return cost
    per = cost.get(gains)
    return per if isinstance(per, Mapping) and per else None


def claims_table(
    rows: list[dict[str, Any]], complexity: Mapping[str, Any] | None = None
) -> list[dict[str, Any]]:
    """Every claim, evaluated on the paper's printed numbers and on the rows of every gain set
    present (``complexity``: the cost rows, {controller: {"ops_total": …}} for all sets or
    {gains: {controller: …}}; without them the cost claims are n/a)."""
    by: dict[str, dict[tuple[str, str], dict[str, Any]]] = {}
    for r in rows:
        by.setdefault(r["gains"], {})[(r["scenario"], r["controller"])] = r
    out = []
    for c in CLAIMS:
        out.append(
            {
                "id": c.id,
                "claim": c.text,
                "section": c.section,
                "scenarios": list(c.scenarios),
                "metrics": list(c.metrics),
                "test": c.test,
                "paper": list(c.paper),
                "paper_verdict": c.paper_check().as_dict() if c.paper_check else None,
                "ours": {g: c.evaluate(rs, _cost_for(complexity, g)).as_dict() for g, rs in by.items()},
            }
        )
    return out


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def _verdict_cell(o: Mapping[str, Any] | None) -> str:
    """**verdict** and why (a why that starts with the verdict is not repeated after it)."""
    if o is None:
        return "–"
    v, why = str(o["verdict"]), o["why"]
    if why.startswith(v):
        return f"**{v}**{why[len(v) :]}"
    return f"**{v}**: {why}"


def claims_markdown(table: list[dict[str, Any]]) -> str:
    """The claims table as Markdown: claim (section) | the paper's numbers | the paper's own numbers'
    verdict | ours per gain set, each verdict with why."""
    gsets = list(dict.fromkeys(g for c in table for g in c["ours"]))
    head = (
        "| claim (section) | the paper's numbers | the paper's own numbers | "
        + " | ".join(f"ours, {g}" for g in gsets)
        + " |"
    )
    lines = [head, "|" + "---|" * (3 + len(gsets))]
    for c in table:
        own_txt = _verdict_cell(c["paper_verdict"])
        ours = [_verdict_cell(c["ours"].get(g)) for g in gsets]
        cells = [
            f"{c['claim']} (`{c['id']}`, {c['test']}; {c['section']})",
            "; ".join(c["paper"]),
            own_txt,
            *ours,
        ]
        lines.append("| " + " | ".join(_cell(x) for x in cells) + " |")
    return "\n".join(lines)
