"""What the paper prints, as data: its two index tables, the time-domain figures of its text, the
signed load-step excursions it quotes, the other numbers its discussion quotes, the rankings it
states, and its relative-cost table (the source of each is named beside it).

"Sliding-Mode Control Strategies for PMSM: Benchmarking and Comparative Simulation Study":
Table tab:perf_idx_nodist and tab:perf_idx_dist (section "Step Response with Load Disturbance"),
the figures in each controller's section, the rankings in "Analysis and Discussion", "Step Response
with/without Load Disturbance" and "Quantitative Performance Analysis", Table tab:complexity_bar.
Its speed unit is read as r/min (700 rad/s is unreachable with Vdc = 300 V; 700 r/min is the
reachable reading), so its indices are taken in r/min units. Times in seconds unless a quote says
otherwise.

Every number is a :class:`Printed`: a float that keeps the digits the paper prints, so a report
shows 1015.72 (not 1016) and 0.070 (not 0.07), and two printed values can be compared at the
precision they were printed with.
"""

from __future__ import annotations

from dataclasses import dataclass
from decimal import ROUND_HALF_UP, Decimal

from firmware_model.laws import CONTROLLER_NAMES


class Printed(float):
    """A number as the paper prints it: its float value, and its ``text`` (the paper's digits,
    sign included: "1015.72", "0.070", "+4.70"). ``str()`` and an empty format spec give the text."""

    __slots__ = ("text",)
    text: str

    def __new__(cls, text: str) -> Printed:
        obj = super().__new__(cls, Decimal(text))
        object.__setattr__(obj, "text", text)
        return obj

    def __setattr__(self, name: str, value: object) -> None:
        raise AttributeError("a Printed value is immutable")

    def __reduce__(self) -> tuple[type, tuple[str]]:
        return (Printed, (self.text,))

    def __str__(self) -> str:
        return self.text

    def __repr__(self) -> str:
        return f"Printed({self.text!r})"

    def __format__(self, spec: str) -> str:
        return self.text if not spec else float.__format__(self, spec)

    @property
    def value(self) -> float:
        """The number as a plain float."""
        return float(self)

    @property
    def decimals(self) -> int:
        """Digits printed after the decimal point ("1015.72" → 2, "0.070" → 3, "10" → 0)."""
        exp = Decimal(self.text).as_tuple().exponent
        return max(0, -exp) if isinstance(exp, int) else 0

    @property
    def resolution(self) -> float:
        """One unit of the last printed digit ("0.070" → 0.001)."""
        return 10.0**-self.decimals

    def at(self, decimals: int) -> Decimal:
        """The printed number rounded (half up) to ``decimals`` digits after the point."""
        return Decimal(self.text).quantize(Decimal(1).scaleb(-decimals), rounding=ROUND_HALF_UP)


def same_at_printed_precision(a: Printed, b: Printed) -> bool:
    """Whether two printed numbers agree once both are rounded to the coarser of their two printed
    precisions (0.632 and 0.63 agree: 0.632 → 0.63; 0.632 and 0.64 do not)."""
    d = min(a.decimals, b.decimals)
    return a.at(d) == b.at(d)


def _p(*texts: str) -> tuple[Printed, ...]:
    return tuple(Printed(t) for t in texts)


#: The order the paper's tables list the controllers in, with the names they print.
TABLE_ORDER: tuple[tuple[str, str], ...] = (
    ("conventional", "Conventional"),
    ("fractional", "Fractional"),
    ("terminal", "Terminal"),
    ("integral", "Integral"),
    ("adaptive", "Adaptive"),
    ("super_twisting", "Super-twisting"),
)
INDICES: tuple[str, ...] = ("ISE", "IAE", "ITSE", "ITAE")

#: The paper's section titles, as its claims are cited.
SECTION = {
    "conventional": "Conventional Sliding-Mode Control",
    "integral": "Integral Sliding Mode Control",
    "terminal": "Terminal Sliding-Mode Control",
    "adaptive": "Adaptive Sliding-Mode Control (ASMC)",
    "fractional": "Fractional-Order Sliding-Mode Control (FOSMC)",
    "super_twisting": "Super-Twisting Sliding-Mode Control (STSMC)",
    "analysis": "Analysis and Discussion",
    "dist": "Step Response with Load Disturbance",
    "nodist": "Step Response without Load Disturbance",
    "interpretation": "Comparative Interpretation of SMC Variants",
    "quantitative": "Quantitative Performance Analysis",
    "implementation": "Implementation and Practical Insights",
    "tradeoffs": "Design Trade-offs and Research Implications",
    "complexity": "Algorithmic and Computational Complexity Analysis",
    "conclusion": "Conclusion",
}

#: The step of both cases [r/min] and the band its settling and its load-step claims use [% of it].
STEP_RPM = Printed("700")
BAND_PCT = Printed("2")

#: Table tab:perf_idx_nodist and tab:perf_idx_dist: ISE, IAE, ITSE, ITAE [r/min units], as printed.
PRINTED_INDICES: dict[str, dict[str, tuple[Printed, ...]]] = {
    "paper_nodist": {
        "conventional": _p("1015.72", "3.15", "2.30", "0.02"),
        "fractional": _p("235.43", "11.26", "60.38", "5.47"),
        "terminal": _p("749.25", "2.09", "1.10", "0.012"),
        "integral": _p("947.00", "4.22", "3.73", "0.070"),
        "adaptive": _p("149.02", "0.85", "0.106", "0.067"),
        "super_twisting": _p("125.60", "1.32", "0.632", "0.432"),
    },
    "paper_dist": {
        "conventional": _p("1214.01", "15.67", "122.20", "7.57"),
        "fractional": _p("235.43", "11.26", "60.38", "5.47"),
        "terminal": _p("768.74", "6.01", "13.30", "2.42"),
        "integral": _p("960.88", "5.30", "11.15", "0.60"),
        "adaptive": _p("150.79", "1.93", "1.21", "0.76"),
        "super_twisting": _p("125.60", "1.32", "0.63", "0.43"),
    },
}

#: The laws the paper compares (those its tables print), in the firmware's order: the benchmark's
#: laws. A law added to the firmware runs everywhere else, not here: it has no printed numbers.
PAPER_LAWS: tuple[str, ...] = tuple(n for n in CONTROLLER_NAMES if n in PRINTED_INDICES["paper_dist"])

#: The time-domain figures of each controller's section: rise (10–90 %) and settling (2 %) [s],
#: overshoot [%], steady-state error [r/min] ("0" where the text says zero or ≈ 0, None where it
#: gives nothing; settling "never": the text says the band is not re-entered). With load the
#: text's overshoot and settling are over the whole run (before the load the run is the no-load run).
def _spec(rise: str, settling: str, overshoot: str | None, ess: str) -> dict[str, Printed | str | None]:
    """One law's figures from its section's text (settling "never", overshoot None: as the text has it)."""
    return {"rise": Printed(rise), "settling": settling if settling == "never" else Printed(settling),
            "overshoot": None if overshoot is None else Printed(overshoot), "ess": Printed(ess)}  # fmt: skip


PRINTED_SPECS: dict[str, dict[str, dict[str, Printed | str | None]]] = {
    "paper_nodist": {
        "conventional": _spec("0.01025", "0.02035", "0.003", "0"),
        "integral": _spec("0.00621", "0.05066", "10.82", "0"),
        "terminal": _spec("0.00628", "0.01047", "0.0005", "0"),
        "adaptive": _spec("0.00133", "0.00237", "0.283", "0"),
        "fractional": _spec("0.0058", "0.0448", "5.09", "0"),
        "super_twisting": _spec("0.00239", "0.02423", "12.99", "0"),
    },
    "paper_dist": {
        "conventional": _spec("0.01025", "never", "2.28", "+15.97"),
        "integral": _spec("0.00621", "0.62865", "10.82", "0"),
        "terminal": _spec("0.00612", "0.00975", "1.44", "0"),
        "adaptive": _spec("0.00133", "0.00237", None, "1.47"),
        "fractional": _spec("0.0058", "0.0448", None, "-2.76"),
        "super_twisting": _spec("0.00239", "0.02423", None, "0"),
    },
}


@dataclass(frozen=True)
class Excursion:
    """One signed excursion the text quotes after load step ``step`` (1: 1.2 N·m applied at
    0.2 s, 2: removed at 0.6 s) of the paper_dist case: ``e_rpm`` of e = ω* − ω [r/min] with its
    printed sign, and ``t_s`` the time the text gives for it [s from the start of the run] (None:
    the text names only the load step)."""

    step: int
    e_rpm: Printed
    t_s: Printed | None = None


#: The signed excursions the TSMC, ASMC and FOSMC sections quote under load. The signs are read
#: as of e = ω* − ω, the paper's error: a load applied pulls the speed down (e > 0), a load
#: removed lets it rise (e < 0), which is what each law's first quoted excursion shows.
def _exc(step: int, e_rpm: str, t_s: str | None = None) -> Excursion:
    return Excursion(step, Printed(e_rpm), None if t_s is None else Printed(t_s))


PRINTED_EXCURSIONS: dict[str, tuple[Excursion, ...]] = {
    "terminal": (_exc(1, "+4.70", "0.219"), _exc(2, "-5.19", "0.650")),
    "adaptive": (_exc(1, "+1.52"), _exc(2, "-2.19")),
    "fractional": (_exc(1, "+3.15"), _exc(1, "-2.39"), _exc(2, "+6.72"), _exc(2, "-1.98")),
}


@dataclass(frozen=True)
class Quote:
    """A number the discussion quotes outside the per-law figures: its value as printed, the unit
    it is printed in, and its section."""

    value: Printed
    unit: str
    section: str


#: The discussion's other numbers, by what they are about.
QUOTED: dict[str, Quote] = {
    "fosmc_settling_dist": Quote(Printed("1.5"), "ms", SECTION["dist"]),
    "asmc_overshoot_dist": Quote(Printed("0.28"), "%", SECTION["dist"]),
    "ismc_settling_ratio": Quote(Printed("12.4"), "×", SECTION["integral"]),
    "stsmc_rise": Quote(Printed("2.4"), "ms", SECTION["analysis"]),
    "tsmc_settling": Quote(Printed("10"), "ms", SECTION["analysis"]),
    "stsmc_overshoot": Quote(Printed("13"), "%", SECTION["analysis"]),
    "tsmc_excursions_pct": Quote(Printed("1"), "% of the step", SECTION["analysis"]),
    "csmc_bias_pct": Quote(Printed("2.3"), "% of the step", SECTION["analysis"]),
    "fosmc_bias_pct": Quote(Printed("0.4"), "% of the step", SECTION["analysis"]),
    "fosmc_settling_bound": Quote(Printed("50"), "ms", SECTION["fractional"]),
    "dsp_period": Quote(Printed("100"), "µs", SECTION["complexity"]),
    "dsp_clock": Quote(Printed("100"), "MHz", SECTION["complexity"]),
}

#: Table tab:complexity_bar: relative cost per control update, normalised to CSMC [×].
PRINTED_RELATIVE_COST: dict[str, Printed] = {
    "conventional": Printed("1.0"),
    "integral": Printed("1.2"),
    "terminal": Printed("1.3"),
    "adaptive": Printed("1.6"),
    "super_twisting": Printed("1.5"),
    "fractional": Printed("3.0"),
}


@dataclass(frozen=True)
class StatedRanking:
    """A ranking the paper states in words: ``named`` is best at ``metric`` (an index, "rise",
    "settling" or "overshoot") in ``scenario`` ("both": each case); best = the smallest value, or
    the largest with ``largest``. ``claim`` paraphrases it; ``section`` cites it."""

    id: str
    claim: str
    scenario: str
    metric: str
    named: tuple[str, ...]
    section: str
    largest: bool = False


STATED_RANKINGS: tuple[StatedRanking, ...] = (
    StatedRanking("rank.dist.stsmc_ise", "STSMC has the lowest ISE with load", "paper_dist", "ISE",
                  ("super_twisting",), SECTION["dist"]),
    StatedRanking("rank.dist.stsmc_itse", "STSMC has the lowest ITSE with load", "paper_dist", "ITSE",
                  ("super_twisting",), SECTION["dist"]),
    StatedRanking("rank.dist.asmc_iae", "ASMC has the lowest IAE with load", "paper_dist", "IAE",
                  ("adaptive",), SECTION["dist"]),
    StatedRanking("rank.nodist.stsmc_ise", "STSMC has the lowest ISE without load", "paper_nodist", "ISE",
                  ("super_twisting",), SECTION["nodist"]),
    StatedRanking("rank.nodist.asmc_iae", "ASMC has the lowest IAE without load", "paper_nodist", "IAE",
                  ("adaptive",), SECTION["nodist"]),
    StatedRanking("rank.nodist.asmc_itse", "ASMC has the lowest ITSE without load", "paper_nodist", "ITSE",
                  ("adaptive",), SECTION["nodist"]),
    StatedRanking("rank.nodist.asmc_itae", "ASMC has the lowest ITAE without load", "paper_nodist", "ITAE",
                  ("adaptive",), SECTION["nodist"]),
    StatedRanking("rank.nodist.fosmc_rise", "FOSMC rises fastest (and gives the fastest transient)",
                  "paper_nodist", "rise", ("fractional",), f"{SECTION['nodist']}; {SECTION['conclusion']}"),
    StatedRanking("rank.both.stsmc_ise", "STSMC has the lowest ISE in both cases", "both", "ISE",
                  ("super_twisting",), f"{SECTION['quantitative']}; {SECTION['interpretation']}"),
    StatedRanking("rank.both.stsmc_itse", "STSMC has the lowest ITSE in both cases", "both", "ITSE",
                  ("super_twisting",), SECTION["quantitative"]),
    StatedRanking("rank.both.asmc_iae", "ASMC has the smallest IAE (both cases)", "both", "IAE",
                  ("adaptive",), SECTION["quantitative"]),
    StatedRanking("rank.both.asmc_itae", "ASMC has the smallest ITAE (both cases)", "both", "ITAE",
                  ("adaptive",), SECTION["quantitative"]),
    StatedRanking("rank.nodist.stsmc_rise", "STSMC rises quickest (about 2.4 ms)", "paper_nodist", "rise",
                  ("super_twisting",), SECTION["analysis"]),
    StatedRanking("rank.nodist.tsmc_settling", "TSMC settles fastest (about 10 ms)", "paper_nodist",
                  "settling", ("terminal",), SECTION["analysis"]),
    StatedRanking("rank.nodist.stsmc_overshoot", "STSMC has the highest overshoot (about 13 %)",
                  "paper_nodist", "overshoot", ("super_twisting",), SECTION["analysis"], largest=True),
)  # fmt: skip
