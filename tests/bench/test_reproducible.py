"""The same seed gives the same numbers on one worker or two, bit for bit: the held-out draws and
a Pareto study run on two local Dask clusters."""

from __future__ import annotations

import json

from emulator.bench.heldout import heldout_jobs
from emulator.run.scenario import load_scenario, resolve_scenario_path
from emulator.study.engine import open_engine
from emulator.study.jobs import run_job
from emulator.study.pareto import ParetoOptions, ParetoStudy, pareto_fronts
from firmware_model import gain_set


def _study() -> ParetoStudy:
    g = gain_set("tuned")["conventional"]
    return ParetoStudy(ParetoOptions("conventional", (str(resolve_scenario_path("paper_dist")),), g,
                                     anchors=(gain_set("paper")["conventional"],), population=4, generations=2, seed=5,
                                     duration=0.05))  # fmt: skip


def _run(workers: int) -> str:
    nominal = load_scenario("paper_dist").motor.model_dump()
    jobs = heldout_jobs(("conventional", "super_twisting"), ("tuned",), 2, 3, nominal, duration=0.05)
    with open_engine(workers) as engine:
        rows = [r["metrics"] for r in engine.run(run_job, jobs)]
        fronts = pareto_fronts([_study()], engine)
    return json.dumps({"rows": rows, "fronts": fronts}, sort_keys=True, default=float)


def test_the_same_seed_gives_the_same_numbers_on_one_worker_or_two():
    one, two = _run(1), _run(2)
    assert one == two
    data = json.loads(one)
    assert len(data["rows"]) == 2 * 2 * 5
    f = data["fronts"][0]
    assert len(f["trials"]) + f["pruned"] + f["failed"] == 8 and len(f["trials"]) >= 4 and f["front"]
