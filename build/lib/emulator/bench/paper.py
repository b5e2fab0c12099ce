"""What the paper prints, as data: its two index tables, the time-domain figures of its text, the
rankings it states, and its complexity table (the source of each is named beside it).

"Sliding-Mode Control Strategies for PMSM: Benchmarking and Comparative Simulation Study":
Table tab:perf_idx_nodist and tab:perf_idx_dist (section "Step Response with Load Disturbance"),
the figures in each controller's section, the rankings in "Step Response with/without Load
Disturbance" and "Quantitative Performance Analysis". Its speed unit is read as r/min (700 rad/s is
unreachable with Vdc = 300 V; 700 r/min is the reachable reading), so its indices are taken in
r/min units. Times in seconds.
"""

from __future__ import annotations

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

#: Table tab:perf_idx_nodist and tab:perf_idx_dist: ISE, IAE, ITSE, ITAE [r/min units].
PRINTED_INDICES: dict[str, dict[str, tuple[float, float, float, float]]] = {
    "paper_nodist": {
        "conventional": (1015.72, 3.15, 2.30, 0.02),
        "fractional": (235.43, 11.26, 60.38, 5.47),
        "terminal": (749.25, 2.09, 1.10, 0.012),
        "integral": (947.00, 4.22, 3.73, 0.070),
        "adaptive": (149.02, 0.85, 0.106, 0.067),
        "super_twisting": (125.60, 1.32, 0.632, 0.432),
    },
    "paper_dist": {
        "conventional": (1214.01, 15.67, 122.20, 7.57),
        "fractional": (235.43, 11.26, 60.38, 5.47),
        "terminal": (768.74, 6.01, 13.30, 2.42),
        "integral": (960.88, 5.30, 11.15, 0.60),
        "adaptive": (150.79, 1.93, 1.21, 0.76),
        "super_twisting": (125.60, 1.32, 0.63, 0.43),
    },
}

#: The time-domain figures of each controller's section: rise (10–90 %), settling (2 %) [s],
#: overshoot [%], steady-state error [r/min] (None where the text gives none; "never" settling:
#: the text says the band is not re-entered). Load-step excursions [r/min] where the text gives them.
PRINTED_SPECS: dict[str, dict[str, dict[str, float | str | None]]] = {
    "paper_nodist": {
        "conventional": {"rise": 0.01025, "settling": 0.02035, "overshoot": 0.003, "ess": 0.0},
        "integral": {"rise": 0.00621, "settling": 0.05066, "overshoot": 10.82, "ess": 0.0},
        "terminal": {"rise": 0.00628, "settling": 0.01047, "overshoot": 0.0005, "ess": 0.0},
        "adaptive": {"rise": 0.00133, "settling": 0.00237, "overshoot": 0.283, "ess": 0.0},
        "fractional": {"rise": 0.0058, "settling": 0.0448, "overshoot": 5.09, "ess": 0.0},
        "super_twisting": {"rise": 0.00239, "settling": 0.02423, "overshoot": 12.99, "ess": 0.0},
    },
    "paper_dist": {
        "conventional": {"rise": 0.01025, "settling": "never", "overshoot": 2.28, "ess": 15.97},
        "integral": {"rise": 0.00621, "settling": 0.62865, "overshoot": 10.82, "ess": 0.0},
        "terminal": {"rise": 0.00612, "settling": 0.00975, "overshoot": 1.44, "ess": 0.0,
                     "dip_0.2": 4.70, "dip_0.6": 5.19},
        "adaptive": {"rise": 0.00133, "settling": 0.00237, "overshoot": None, "ess": 1.47,
                     "dip_0.2": 1.52, "dip_0.6": 2.19},
        "fractional": {"rise": 0.0058, "settling": 0.0448, "overshoot": None, "ess": -2.76,
                       "dip_0.2": 3.15, "dip_0.6": 6.72},
        "super_twisting": {"rise": 0.00239, "settling": 0.02423, "overshoot": None, "ess": 0.0},
    },
}  # fmt: skip

#: Rankings the paper states in words: (claim as printed, scenario or "both", metric, the
#: controllers it names as best, its section). A metric is an index or "rise", "settling",
#: "overshoot"; "best" means the smallest value.
STATED_RANKINGS: tuple[tuple[str, str, str, tuple[str, ...], str], ...] = (
    ("STSMC consistently achieves the lowest ISE", "paper_dist", "ISE", ("super_twisting",),
     "Step Response with Load Disturbance"),
    ("... and ITSE values", "paper_dist", "ITSE", ("super_twisting",), "Step Response with Load Disturbance"),
    ("ASMC ... offering the lowest IAE", "paper_dist", "IAE", ("adaptive",), "Step Response with Load Disturbance"),
    ("STSMC again shows the lowest ISE", "paper_nodist", "ISE", ("super_twisting",),
     "Step Response without Load Disturbance"),
    ("ASMC exhibits the best values in IAE", "paper_nodist", "IAE", ("adaptive",),
     "Step Response without Load Disturbance"),
    ("... ITSE", "paper_nodist", "ITSE", ("adaptive",), "Step Response without Load Disturbance"),
    ("... and ITAE", "paper_nodist", "ITAE", ("adaptive",), "Step Response without Load Disturbance"),
    ("STSMC achieved the lowest ISE and ITSE in both scenarios (ISE)", "both", "ISE", ("super_twisting",),
     "Quantitative Performance Analysis"),
    ("... (ITSE)", "both", "ITSE", ("super_twisting",), "Quantitative Performance Analysis"),
    ("ASMC provided the smallest IAE and ITAE (IAE)", "both", "IAE", ("adaptive",),
     "Quantitative Performance Analysis"),
    ("... (ITAE)", "both", "ITAE", ("adaptive",), "Quantitative Performance Analysis"),
    ("STSMC achieves the quickest rise (~2.4 ms)", "paper_nodist", "rise", ("super_twisting",),
     "Analysis and Discussion"),
    ("TSMC ... the fastest settling among SMCs (~10 ms)", "paper_nodist", "settling", ("terminal",),
     "Analysis and Discussion"),
    ("STSMC ... the highest overshoot (~13 %)", "paper_nodist", "-overshoot", ("super_twisting",),
     "Analysis and Discussion"),
)  # fmt: skip
