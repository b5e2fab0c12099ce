"""The trade-off a law can reach: a Pareto front of tracking against chattering, from Optuna's
NSGA-II on the Dask engine.

One multi-objective study per law over the same search space a tune searches (emulator/study/
space.py: each numeric parameter's allowed range, the paper's windows, the readings and switches
of the start set fixed), with the same pruning of gains that break a condition the paper states.
Objectives, summed over the training scenarios, both minimised:

* tracking: IAE over its physical bound (the time-optimal response at ±Imax; 1 = at the bound);
* chattering: the RMS of i_q* minus its 2 ms running median over the whole run [A]
  (emulator/analysis/chatter.py: the wiggles, transient ringing and steady ripple alike).

The study is asked and told in generations of ``population`` trials in trial order, each ask with
a sampler seeded from (seed, trial number), and the runs go to the engine in job order: the same
seed gives the same front on one worker or many. The paper's and the start set's gains are the
first two trials, so each front is anchored at the points the report also shows.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Any

from emulator.study.jobs import RunJob, run_job
from emulator.study.space import distributions, gains_of, infeasible, search_space, searchable
from emulator.study.tune import trial_seed

TRACKING_KEY = "full_run.IAE_rpm"
CHATTER_KEY = "chatter.run.hf_rms_A"
OBJECTIVES = ("tracking: Σ IAE / its ±Imax bound", "chattering: Σ RMS of iq* − its 2 ms median [A]")


@dataclass(frozen=True)
class ParetoOptions:
    controller: str
    scenarios: tuple[str, ...]  # scenario files (absolute paths) or shipped names
    start: dict[str, Any]  # complete gains: the fixed readings and switches, the start point
    anchors: tuple[dict[str, Any], ...] = ()  # complete gains evaluated first (the paper's)
    population: int = 12
    generations: int = 6
    seed: int = 1
    duration: float | None = None


def objectives(rows: list[dict[str, Any]]) -> tuple[float, float] | None:
    """(tracking, chattering) of one gain set's runs; None when a run diverged or lacks a value."""
    f1 = f2 = 0.0
    for r in rows:
        v, b, c = r.get(TRACKING_KEY), r.get(f"{TRACKING_KEY}.bound"), r.get(CHATTER_KEY)
        if not r.get("finite", True) or v is None or not b or c is None:
            return None
        f1 += float(v) / float(b)
        f2 += float(c)
    return (f1, f2) if math.isfinite(f1) and math.isfinite(f2) else None


class ParetoStudy:
    """One law's study, asked and told a generation at a time (so that several laws' generations
    can share one batch of the engine)."""

    def __init__(self, opts: ParetoOptions) -> None:
        import optuna

        optuna.logging.set_verbosity(optuna.logging.WARNING)
        self.opts = opts
        self.space = search_space(opts.controller, searchable(opts.controller), keep=(opts.start, *opts.anchors))
        self.dists = distributions(self.space)
        self.study = optuna.create_study(directions=["minimize", "minimize"], sampler=self._sampler(0))
        for g in (*opts.anchors, opts.start):
            self.study.enqueue_trial({d.name: d.clamp(g[d.name]) for d in self.space})
        self.points: list[dict[str, Any]] = []
        self.pruned = 0
        self.failed = 0
        self._asked: list[tuple[Any, dict[str, Any]]] = []

    def _sampler(self, number: int) -> Any:
        import optuna

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return optuna.samplers.NSGAIISampler(population_size=self.opts.population,
                                                 seed=trial_seed(self.opts.seed, number))  # fmt: skip

    def ask(self) -> list[RunJob]:
        """The next generation's runs (pruned trials take none)."""
        from optuna.trial import TrialState

        o = self.opts
        self._asked = []
        for _ in range(o.population):
            self.study.sampler = self._sampler(len(self.study.trials))
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                trial = self.study.ask(self.dists)
            try:
                if trial.number <= len(o.anchors):  # an anchor or the start: exactly as given
                    gains = dict((*o.anchors, o.start)[trial.number])
                else:
                    gains = gains_of(o.controller, o.start, trial.params)
                bad = bool(infeasible(o.controller, gains))
            except ValueError:  # a cross-parameter rule of the law (adaptive: omega_r <= H)
                bad = True
            if bad:
                self.study.tell(trial, state=TrialState.PRUNED)
                self.pruned += 1
                continue
            self._asked.append((trial, gains))
        ov_base: dict[str, Any] = {"controller.name": o.controller}
        if o.duration is not None:
            ov_base["duration"] = o.duration
        return [RunJob(s, {**ov_base, "controller.gains": dict(g)}, "pareto") for _, g in self._asked for s in o.scenarios]

    def tell(self, results: list[dict[str, Any]]) -> None:
        """The results of the last :meth:`ask`'s runs, in its order."""
        from optuna.trial import TrialState

        k = len(self.opts.scenarios)
        for i, (trial, gains) in enumerate(self._asked):
            obj = objectives([r["metrics"] for r in results[i * k : (i + 1) * k]])
            if obj is None:
                self.study.tell(trial, state=TrialState.FAIL)
                self.failed += 1
                continue
            self.study.tell(trial, list(obj))
            self.points.append({"trial": trial.number, "tracking": obj[0], "chattering": obj[1], "gains": gains})
        self._asked = []

    def result(self) -> dict[str, Any]:
        """{"trials": every evaluated point, "front": the non-dominated ones (by tracking),
        "anchors": the anchors' and the start's points, "space", "budget"}."""
        o = self.opts
        front_ids = {t.number for t in self.study.best_trials}
        n_anchor = len(o.anchors) + 1
        return {
            "controller": o.controller,
            "trials": self.points,
            "front": sorted((p for p in self.points if p["trial"] in front_ids), key=lambda p: p["tracking"]),
            "anchors": [p for p in self.points if p["trial"] < n_anchor],
            "pruned": self.pruned,
            "failed": self.failed,
            "space": [[d.name, d.lo, d.hi, d.log] for d in self.space],
            "budget": {"population": o.population, "generations": o.generations, "seed": o.seed,
                       "sampler": "NSGA-II (optuna)", "scenarios": [_stem(s) for s in o.scenarios],
                       "duration_s": o.duration},
        }  # fmt: skip


def _stem(path: str) -> str:
    from pathlib import Path

    return Path(path).stem


def pareto_fronts(studies: list[ParetoStudy], engine: Any, bar: Any = None) -> list[dict[str, Any]]:
    """Every study's generations, one engine batch per generation of all the studies together."""
    gens = max((s.opts.generations for s in studies), default=0)
    for g in range(gens):
        live = [s for s in studies if g < s.opts.generations]
        asked = [s.ask() for s in live]
        results = engine.run(run_job, [j for a in asked for j in a], bar)
        i = 0
        for s, a in zip(live, asked, strict=True):
            s.tell(results[i : i + len(a)])
            i += len(a)
    return [s.result() for s in studies]
