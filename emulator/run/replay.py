"""`pmsm-hil replay RUN_DIR`: lockstep replay of a real-time run, compared bit for bit."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from emulator.run.lockstep import ReplayRecord, compare_runs, lockstep_signals
from emulator.run.scenario import ScenarioError, load_scenario

COMPARED = ["w", "theta", "i_d", "i_q", "iq_cmd", "u_d", "u_q", "speed_raw", "id_raw", "iq_raw", "iqref_raw"]


NEEDED = ["k", "late", *COMPARED, *ReplayRecord.COLUMNS]


def _check_signals(path: Path) -> None:
    """A signals.parquet a replay can use, or ScenarioError with one line (empty, truncated, not
    Parquet, columns missing: a damaged or foreign file)."""
    import pyarrow as pa

    try:
        names = pq.read_schema(path).names
        rows = pq.ParquetFile(path).metadata.num_rows
    except (OSError, pa.ArrowException) as exc:
        raise ScenarioError(f"{path}: cannot be read as Parquet ({str(exc).splitlines()[0]}): the run folder is "
                            "damaged") from None  # fmt: skip
    missing = [c for c in dict.fromkeys(NEEDED) if c not in names]
    if missing:
        raise ScenarioError(f"{path}: lacks the columns {', '.join(missing)}: not the signals of a pmsm-hil run")
    if rows == 0:
        raise ScenarioError(f"{path}: holds no ticks: nothing to replay")


def _check_whole(run_dir: Path, n_expected: int) -> None:
    """signals.parquet holds the ticks 0, 1, … the run recorded, as many as its timing.json says:
    a file cut short (or from another run) would replay "bit-exact" over what is left."""
    import json

    k = pq.read_table(run_dir / "signals.parquet", columns=["k"]).column("k").to_numpy()
    if not np.array_equal(k, np.arange(len(k))):
        raise ScenarioError(f"{run_dir / 'signals.parquet'}: its ticks are not 0, 1, … in order: the run folder is damaged")
    try:
        ticks = json.loads((run_dir / "timing.json").read_text())["ticks"]
    except (OSError, ValueError, KeyError, TypeError):
        raise ScenarioError(f"{run_dir / 'timing.json'}: missing or unreadable: how many ticks the run had is not known") from None
    if ticks != len(k) or len(k) > n_expected:
        raise ScenarioError(f"{run_dir / 'signals.parquet'}: holds {len(k)} ticks, but timing.json says the run had "
                            f"{ticks} (its scenario {n_expected}): the run folder is damaged or mixed")  # fmt: skip


def replay_signals(run_dir: Path) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """(recorded signals, replayed signals) of a run folder."""
    run_dir = Path(run_dir)
    path = run_dir / "signals.parquet"
    if not path.exists():
        raise ScenarioError(f"{run_dir}: not a run folder (no signals.parquet)")
    if not path.is_file():  # a FIFO or a device would block or never end
        raise ScenarioError(f"{path}: not a regular file: the run folder is damaged")
    _check_signals(path)
    sc = load_scenario(run_dir / "scenario.yaml")
    _check_whole(run_dir, sc.n_ticks)
    rec = ReplayRecord.from_signals(path)
    replayed = lockstep_signals(sc, replay=rec)
    recorded = {c: np.asarray(v) for c, v in pq.read_table(run_dir / "signals.parquet").to_pydict().items()}
    return recorded, replayed


def replay_run(run_dir: Path) -> int:
    recorded, replayed = replay_signals(run_dir)
    diff = compare_runs(recorded, replayed, COMPARED)
    n = len(recorded["k"])
    late = int(np.sum(np.asarray(recorded["late"]) > 0))
    bad = {c: d for c, d in diff.items() if d}
    print(f"replayed {n} ticks ({late} held a stale command) in lockstep")
    if bad:
        print("NOT bit-exact: ticks differing per column: " + ", ".join(f"{c} {d}" for c, d in bad.items()))
        return 1
    print(f"bit-exact: every command and state of the {len(COMPARED)} compared signals matches")
    return 0
