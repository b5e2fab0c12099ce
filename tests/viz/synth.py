"""Synthetic but known telemetry for the viz tests: row values are a pure function of k.

Run as a script it is the *writer process*: it attaches an existing ring and writes rows, paced at
`--rate` rows per second (0 = as fast as possible), then optionally marks the ring closed.

    python tests/viz/synth.py --ring NAME --kind plant|ctrl --rows N [--rate 10000] [--close]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

# Plant ring columns (telemetry/signals.py declares them all), a subset in another order, then two more.
INTERFACE_PLANT_COLUMNS = [
    "k", "t", "w", "theta", "i_d", "i_q", "iq_cmd", "u_d", "u_q", "u_mag", "u_limit", "T_L", "T_e",
    "w_meas", "i_d_meas", "i_q_meas", "speed_raw", "angle_raw", "id_raw", "iq_raw", "cmd_seq", "late",
    "drive_state", "lateness_us", "exec_us", "missed_periods", "rx_frames", "rx_bad", "tx_dropped",
    "faults_injected",
]
PLANT_COLUMNS = [*INTERFACE_PLANT_COLUMNS, "overruns", "t_start_us"]
# Controller ring as firmware_model/node.py builds it (base, TELEMETRY_FIELDS, timing), plus one
# field the viz does not know.
CTRL_COLUMNS = [
    "k", "t", "w_ref", "iq_ref", "iqref_raw", "w_raw", "iq_raw_used", "iq_seq_used",
    "e", "s", "eso_w", "eso_d", "integ", "u1", "gain", "iq_ff", "iq_unsat", "mystery_gain",
    "sat_count", "t_recv_us", "t_send_us", "exec_us", "feedback_timeouts", "rx_bad",
]
J = 2.8e-4  # inertia written to the synthetic scenario.yaml [kg·m²]
TS = 1e-4
LOAD_STEPS = ((5000, 1.5), (15000, 0.75))  # (k, new T_L [N·m]) from T_L = 0
WATCHDOG_K = 12000  # drive_state 2 (running) -> 3 (safe) here
FAULT_EVERY = 4000  # faults_injected = k // FAULT_EVERY


def t_l(k: int) -> float:
    """Load torque [N·m] at tick k."""
    v = 0.0
    for k0, tl in LOAD_STEPS:
        if k >= k0:
            v = tl
    return v


def plant_row(k: int) -> tuple[float, ...]:
    """The plant row at tick k, without k (the ring's write_row(k, values) layout)."""
    t = k * TS
    w = 73.3 * (1.0 - math.exp(-t / 0.02)) + 0.01 * math.sin(3.0 * k)
    iq = 10.0 * math.exp(-t / 0.02) + t_l(k) / 0.9
    return (
        t, w, (w * t) % (2 * math.pi), 0.01 * math.cos(k), iq, iq + 0.05 * math.sin(k),
        50 * math.sin(0.01 * k), 120 * math.cos(0.01 * k), 130.0 + math.sin(k), 173.2, t_l(k),
        0.9 * iq, w + 0.001 * (k % 7), 0.01 * math.cos(k) + 2**-11, iq - 2**-11,
        float(round(w * 65536)), float(k % 65536), float(k % 100 - 50), float(round(iq * 2048)),
        float(k - 1), float(k % 97 == 0), 2.0 if k < WATCHDOG_K else 3.0, 3.0 + (k % 13),
        20.0 + (k % 11), float(k // 1000), float(k + 1), float(k // 5000), float(k // 3000),
        float(k // FAULT_EVERY), float(k // 2500), 1e6 * t + 3.0 + (k % 13),
    )


def ctrl_row(k: int) -> tuple[float, ...]:
    """The controller row at tick k, without k. t_send_us is after t_(k+1) when k % 251 == 0."""
    t = k * TS
    w_ref = 73.3 if k >= 100 else 0.0
    w = 73.3 * (1.0 - math.exp(-t / 0.02))
    e = w_ref - w
    iq = 10.0 * math.tanh(e)
    recv = 1e6 * t + 5.0 + (k % 17)
    send = recv + (120.0 if k % 251 == 0 else 12.0 + (k % 5))
    return (
        t, w_ref, iq, float(round(iq * 65536)), float(round(w * 65536)), float(k % 300),
        float(k - 1), e, e + 0.1 * math.sin(k), 73.3 * (1.0 - math.exp(-t / 0.021)),
        -1.5 / J * (k >= 5000) + 0.5 * math.sin(0.001 * k), 0.01 * k, 0.2 * math.sin(0.3 * k),
        100.0 + 0.01 * k, 0.3 * math.cos(0.001 * k), iq * 1.1, 1.0 + 0.001 * k,
        float(k // 700), recv, send, send - recv, float(k // 9000), float(k // 6000),
    )


def expected(kind: str, n: int, start: int = 0) -> np.ndarray:
    """Rows start..start+n-1 of `kind` ('plant' or 'ctrl') as the ring holds them (k first)."""
    f = plant_row if kind == "plant" else ctrl_row
    return np.array([(float(k), *f(k)) for k in range(start, start + n)], dtype=np.float64)


def expected_events(n: int) -> list[tuple[int, str]]:
    """(k, text) of every event the viz must log for plant rows 0..n-1, sorted by k."""
    ev = [(0, "drive state: 2 running")]
    prev = 0.0
    for k, tl in LOAD_STEPS:
        if k < n:
            ev.append((k, f"load step: T_L {prev:.4g} → {tl:.4g} N·m"))
        prev = tl
    if n > WATCHDOG_K:
        ev.append((WATCHDOG_K, "drive state: 2 running → 3 safe"))
    ev += [(k, f"fault injected (total {k // FAULT_EVERY})") for k in range(FAULT_EVERY, n, FAULT_EVERY)]
    return sorted(ev)


def columns(kind: str) -> list[str]:
    return PLANT_COLUMNS if kind == "plant" else CTRL_COLUMNS


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--ring", required=True)
    p.add_argument("--kind", choices=("plant", "ctrl"), required=True)
    p.add_argument("--rows", type=int, required=True)
    p.add_argument("--rate", type=float, default=0.0, help="rows/s, 0 = unpaced")
    p.add_argument("--close", action="store_true", help="close_writer() at the end")
    a = p.parse_args(argv)
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
    from telemetry.ring import TelemetryRing

    ring = TelemetryRing.attach(a.ring)
    f = plant_row if a.kind == "plant" else ctrl_row
    write = ring.write_row
    t0 = time.monotonic()
    for k in range(a.rows):
        if a.rate > 0 and k % 50 == 0:
            due = t0 + k / a.rate
            while time.monotonic() < due:
                time.sleep(0.001)
        write(k, f(k))
    if a.close:
        ring.close_writer()
    ring.close()
    print(f"synth: wrote {a.rows} rows to {a.ring}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
