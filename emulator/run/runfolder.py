"""The run folder (docs/design.md, "The run folder"): names, and turning what the processes recorded into files.

Everything here runs after the real-time part (or after a crash of one process), reading the
shared-memory rings and the frame log, so nothing measured is lost and the loops never write
files.
"""

from __future__ import annotations

import contextlib
import json
import math
import shutil
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import yaml

from emulator.run.outdir import OutputError
from emulator.run.scenario import Scenario
from telemetry.signals import stored_name, units

INT_COLUMNS = {
    "k", "speed_raw", "angle_raw", "id_raw", "iq_raw", "cmd_seq", "late", "drive_state", "missed_periods",
    "overruns", "rx_frames", "rx_bad", "tx_dropped", "faults_injected",
}  # fmt: skip


def make_run_dir(base: str | Path, sc: Scenario) -> Path:
    """runs/<YYYYmmdd-HHMMSS>-<scenario>-<controller>/ (a suffix keeps two runs in one second
    apart, two processes included). Raises OutputError."""
    stamp = time.strftime("%Y%m%d-%H%M%S")
    name = f"{stamp}-{_slug(sc.name)}-{sc.controller.name}"
    base = Path(base)
    if base.exists() and not base.is_dir():
        raise OutputError(f"--out {base}: is a file, not a folder")
    try:
        base.mkdir(parents=True, exist_ok=True)
        for i in range(1000):
            d = base / (name if i == 0 else f"{name}-{i}")
            try:
                d.mkdir()
                return d
            except FileExistsError:
                continue
    except OSError as exc:
        raise OutputError(f"--out {base}: cannot make the run folder there: {exc.strerror}") from None
    raise OutputError(f"--out {base}: 1000 run folders named {name} exist")


def discard_run_dir(d: Path) -> None:
    """Remove a run folder that could not be started (nothing half-written is left)."""
    shutil.rmtree(d, ignore_errors=True)


@contextlib.contextmanager
def artifact(path: Path, problems: list[str]) -> Iterator[None]:
    """Write one file of the run folder: an OS error (ENOSPC, EIO, EROFS…) removes what was
    half-written and is noted in ``problems``; the other files are still tried."""
    try:
        yield
    except OSError as exc:
        with contextlib.suppress(OSError):
            path.unlink(missing_ok=True)
        problems.append(f"{path.name}: {exc.strerror or exc}")


def _slug(s: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in s) or "scenario"


def write_scenario(path: Path, sc: Scenario) -> None:
    path.write_text(
        "# fully resolved scenario: every default filled in\n"
        + yaml.safe_dump(sc.resolved_dict(), sort_keys=False, allow_unicode=True),
        encoding="utf-8",
    )


def merge_signals(
    plant_cols: list[str], plant_rows: np.ndarray, ctrl_cols: list[str], ctrl_rows: np.ndarray
) -> dict[str, np.ndarray]:
    """One row per plant tick; the controller's columns joined on k (NaN where it did not answer)."""
    n = len(plant_rows)
    out: dict[str, np.ndarray] = {c: plant_rows[:, i] for i, c in enumerate(plant_cols)}
    k_ctrl = ctrl_rows[:, ctrl_cols.index("k")].astype(np.int64) if len(ctrl_rows) else np.zeros(0, np.int64)
    keep = (k_ctrl >= 0) & (k_ctrl < n)
    k_ctrl = k_ctrl[keep]
    processed = np.zeros(n, dtype=bool)
    processed[k_ctrl] = True
    out["ctrl_processed"] = processed
    for i, c in enumerate(ctrl_cols):
        if c in ("k", "t"):
            continue
        col = np.full(n, np.nan)
        col[k_ctrl] = ctrl_rows[keep, i]
        out[stored_name(c)] = col
    return out


def write_signals(path: Path, sig: dict[str, np.ndarray]) -> None:
    """signals.parquet: SI floats, raw bus integers as int64 (ctrl columns may be NaN: float)."""
    arrays = {}
    for c, v in sig.items():
        if c in INT_COLUMNS:
            arrays[c] = pa.array(np.asarray(v).astype(np.int64))
        elif v.dtype == bool:
            arrays[c] = pa.array(v)
        else:
            arrays[c] = pa.array(np.asarray(v, dtype=np.float64))
    table = pa.table(arrays)
    meta = {b"units": json.dumps({c: u for c, u in units().items() if c in sig}).encode()}
    table = table.replace_schema_metadata(meta)
    pq.write_table(table, path)


def controller_timing(sig: dict[str, np.ndarray], Ts: float) -> dict[str, np.ndarray]:
    """Controller lateness (reception of y_k after the plant's tick start) and misses, from both records."""
    t_start = sig["t_start_us"]
    recv = sig["ctrl_t_recv_us"]
    send = sig["ctrl_t_send_us"]
    ok = sig["ctrl_processed"] & np.isfinite(recv)
    lateness = (recv - t_start)[ok]
    exec_us = sig["ctrl_exec_us"][ok]
    nxt = np.append(t_start[1:], t_start[-1] + Ts * 1e6) if len(t_start) else t_start
    miss = (send > nxt)[ok]
    return {"lateness_us": lateness, "exec_us": exec_us, "deadline_miss": miss}


def json_default(o: Any) -> Any:
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.floating):
        v = float(o)
        return v if math.isfinite(v) else None
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.bool_):
        return bool(o)
    raise TypeError(type(o))


def write_json(path: Path, data: Any) -> None:
    path.write_text(json.dumps(data, indent=2, default=json_default, allow_nan=False) + "\n", encoding="utf-8")
