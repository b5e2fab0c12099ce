"""The data of a tune: its options, the cost of a fixed gain set, its result, where its study is."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from emulator.study.cost import Cost

DEFAULT_BATCH = 8


@dataclass
class TuneOptions:
    controller: str
    scenarios: tuple[str, ...]  # resolved scenario file paths
    cost: Cost
    out: Path
    trials: int = 40
    seed: int = 1
    sampler: str = "cmaes"
    start: str = "paper"  # a set name or a gains file's absolute path
    params: tuple[str, ...] = ()  # () = every searchable parameter not in ``fix``
    fix: dict[str, Any] = field(default_factory=dict)  # parameters set on the start gains, not searched
    batch: int = DEFAULT_BATCH
    workers: int = 0
    scheduler: str | None = None
    storage: str | None = None
    duration: float | None = None
    progress: bool = True
    command: str = ""  # the reproducing command line (no engine or output flags)


@dataclass
class Reference:
    """The cost of one fixed gain set (the start, the paper's, the best) on the tune's scenarios."""

    label: str
    gains: dict[str, Any]
    cost: float
    terms: dict[str, float]
    rows: list[dict[str, Any]]
    signals: list[dict[str, Any]] = field(default_factory=list)


@dataclass
class TuneResult:
    out: Path
    best: Reference
    start: Reference
    paper: Reference
    best_trial: int
    trials: int
    pruned: int
    where: str


def storage_url(opts: TuneOptions) -> str:
    """The study's storage URL: ``--storage``, else the SQLite file study.db in the output folder."""
    return opts.storage or f"sqlite:///{(opts.out / 'study.db').resolve()}"
