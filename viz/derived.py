"""Signals the viz process derives from ring rows: events (text log) and bus rates.

Both are stateful over successive batches of rows from one ring, so that a change that falls on a
batch boundary is found exactly once.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from canbus.frames import NodeState
from viz.entities import ESO_DISTURBANCE, Series

__all__ = ["BITS_PER_FRAME", "BusRates", "Event", "EventDetector", "Rate", "RowDerived"]

DRIVE_STATES = {m.value: m.name.lower() for m in NodeState}
BITS_PER_FRAME = 111
"""Classical CAN, 11-bit ID, 8 data bytes: 44 frame bits + 64 data bits + 3 IFS, without stuff bits
(worst case with stuffing: 135)."""
NOMINAL_BITRATE = 1_000_000.0


@dataclass(frozen=True)
class Event:
    """One text-log line at tick `k` (time `t` in s)."""

    k: int
    t: float
    text: str
    level: str  # rerun TextLog level: INFO, WARN, ERROR


class EventDetector:
    """Load steps (T_L changes), drive-state changes (watchdog trips) and injected faults."""

    def __init__(self, columns: tuple[str, ...] | list[str]) -> None:
        """`columns` of the ring whose rows are fed (must include ``k`` and ``t``)."""
        cols = list(columns)
        self._ik, self._it = cols.index("k"), cols.index("t")
        self._watch = {name: cols.index(name) for name in ("T_L", "drive_state", "faults_injected")
                       if name in cols}
        self._last: dict[str, float] = {}

    def feed(self, rows: np.ndarray) -> list[Event]:
        """Events in `rows` (float64, one row per tick, in order), oldest first."""
        if rows.shape[0] == 0 or not self._watch:
            return []
        out: list[Event] = []
        for name, j in self._watch.items():
            x = rows[:, j]
            if name in self._last:
                prev = np.concatenate(([self._last[name]], x[:-1]))
            else:  # first row: the initial state is worth a line, an initial T_L or count is not
                prev = np.concatenate(([x[0]], x[:-1]))
                if name == "drive_state":
                    out.append(self._event(rows, 0, f"drive state: {self._state(x[0])}", "INFO"))
                elif name == "faults_injected" and x[0] > 0:
                    out.append(self._event(rows, 0, f"fault injected (total {int(x[0])})", "WARN"))
            self._last[name] = float(x[-1])
            for i in np.flatnonzero(x != prev):
                a, b = prev[i], x[i]
                if name == "T_L":
                    out.append(self._event(rows, i, f"load step: T_L {a:.4g} → {b:.4g} N·m", "INFO"))
                elif name == "drive_state":
                    level = "ERROR" if int(b) == NodeState.FAULT else "WARN" if int(b) == NodeState.SAFE else "INFO"
                    text = f"drive state: {self._state(a)} → {self._state(b)}"
                    out.append(self._event(rows, i, text, level))
                elif b > a:
                    n = int(b - a)
                    what = "fault injected" if n == 1 else f"{n} faults injected"
                    out.append(self._event(rows, i, f"{what} (total {int(b)})", "WARN"))
        out.sort(key=lambda e: e.k)
        return out

    def _event(self, rows: np.ndarray, i: int, text: str, level: str) -> Event:
        return Event(int(rows[i, self._ik]), float(rows[i, self._it]), text, level)

    @staticmethod
    def _state(v: float) -> str:
        return f"{int(v)} {DRIVE_STATES.get(int(v), '?')}"


@dataclass(frozen=True)
class Rate:
    """One derived sample: entity `path`, legend `label`, at tick `k` / time `t`, `value`."""

    path: str
    label: str
    k: int
    t: float
    value: float


_FRAME_COUNTER = re.compile(r"^(rx|tx)_(frames|0x[0-9a-fA-F]+)$")


class BusRates:
    """Frames/s from cumulative frame counters, one sample per batch, and the bus load estimate.

    Counters are columns named ``rx_frames``, ``tx_frames``, ``rx_0x100``, ``tx_0x110`` ...
    (cumulative). For the plant ring, whose per-tick transmissions (SpeedFeedback and
    CurrentFeedback every tick, PlantStatus at 10 Hz) are not counted in the ring unless a
    ``tx_frames`` column exists, the plant's transmit rate is taken as 2 frames per tick + 10/s
    minus the ``tx_dropped`` rate. Bus load = all frames/s × `BITS_PER_FRAME` / 1 Mbit/s.
    """

    def __init__(self, columns: tuple[str, ...] | list[str], role: str) -> None:
        """`columns` of the ring; `role` 'plant', 'ctrl' or 'other' (entity paths and the tx estimate)."""
        cols = list(columns)
        self._ik, self._it = cols.index("k"), cols.index("t")
        self._role = role
        self._counters = {c: cols.index(c) for c in cols if _FRAME_COUNTER.match(c)}
        self._dropped = cols.index("tx_dropped") if "tx_dropped" in cols else None
        self._prev: tuple[float, float, np.ndarray] | None = None  # (t, k, counter values) at last batch end
        self._series = self._declare()

    @property
    def active(self) -> bool:
        """True if this ring has any frame counter (otherwise `feed` returns nothing)."""
        return bool(self._counters) or self._role == "plant"

    def series(self) -> list[Series]:
        """The series `feed` produces, in its order (each `Rate` of a feed is one row of each)."""
        return list(self._series)

    def _declare(self) -> list[Series]:
        if not self.active:
            return []
        who = self._role
        out = [Series(name, f"/bus/rate/{who}/{name}", f"{who} {name.replace('_', ' ')} [frames/s]")
               for name in self._counters]
        if who == "plant" and "tx_frames" not in self._counters:
            out.append(Series("tx_estimate", "/bus/rate/plant/tx_estimate",
                              "plant tx, estimated 2/tick + 10 Hz [frames/s]"))
        out.append(Series("load", f"/bus/load/{who}", f"bus load seen by {who}, 111 bit/frame at 1 Mbit/s [%]"))
        return out

    def feed(self, rows: np.ndarray) -> list[Rate]:
        """Rates over the interval since the previous batch's last row (or this batch's first row)."""
        if rows.shape[0] == 0 or not self.active:
            return []
        idx = list(self._counters.values())
        if self._dropped is not None:
            idx.append(self._dropped)
        last = rows[-1]
        if self._prev is None:
            if rows.shape[0] < 2:
                self._prev = (float(last[self._it]), float(last[self._ik]), last[idx].copy())
                return []
            first = rows[0]
            self._prev = (float(first[self._it]), float(first[self._ik]), first[idx].copy())
        t0, k0, v0 = self._prev
        t1, k1 = float(last[self._it]), float(last[self._ik])
        v1 = last[idx].copy()
        self._prev = (t1, k1, v1)
        dt = t1 - t0
        if dt <= 0:
            return []
        rates = (v1 - v0) / dt
        totals = [n for n in self._counters if n in ("rx_frames", "tx_frames")]
        summed = set(totals) if totals else set(self._counters)  # totals, else the per-ID counters
        values = [float(r) for r in rates[: len(self._counters)]]
        total = sum(v for v, name in zip(values, self._counters, strict=True) if name in summed)
        if self._role == "plant" and "tx_frames" not in self._counters:
            tick_rate = (k1 - k0) / dt
            dropped = float(rates[-1]) if self._dropped is not None else 0.0
            values.append(2.0 * tick_rate + 10.0 - dropped)  # tx_estimate
            total += values[-1]
        values.append(100.0 * total * BITS_PER_FRAME / NOMINAL_BITRATE)  # the bus load
        return [Rate(s.path, s.label, int(k1), t1, v) for s, v in zip(self._series, values, strict=True)]


class RowDerived:
    """Series computed row by row from a ring's columns (every row, like the raw ones).

    Controller ring: ``t_recv_us``/``t_send_us`` (µs since T0, 0 = no clock, as in lockstep) become
    the reception and send times after the start of the plant's tick k, and the cumulative count of
    commands sent after the start of its tick k+1 (deadline misses, as the run folder counts them)
    if the ring has no ``deadline_miss`` column. The plant's tick starts come from its ring
    (``compute(..., starts_us=...)``); a plant that skipped periods starts tick k later than
    T0 + k·Ts. Without them t_k = k·Ts and t_k + Ts stand in. With the inertia J [kg·m²] of the
    run, the ESO's raw disturbance estimate d̂ [rad/s²] becomes T̂_L = −J·d̂ [N·m] (the ESO lumps
    viscous friction in, so this is load plus B·ω).
    """

    def __init__(self, role: str, columns: tuple[str, ...] | list[str], *, inertia: float | None = None,
                 ts: float = 1e-4) -> None:
        cols = list(columns)
        ix = {c: i for i, c in enumerate(cols)}
        self._misses = 0.0
        self.needs_plant_starts = False
        self.items: list[tuple[Series, Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]]] = []
        if role != "ctrl":
            return
        period_us = ts * 1e6

        def since_start(j: int) -> Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]:
            def f(c: np.ndarray, start: np.ndarray, _next: np.ndarray) -> np.ndarray:
                return np.where(c[j] != 0.0, c[j] - start, np.nan)
            return f

        if "t_recv_us" in ix:
            self.needs_plant_starts = True
            self.items.append((Series("t_recv_us", "/timing/ctrl/rx_after_tk_us",
                                      "y_k received after the plant's tick k started [µs]", "spiky"),
                               since_start(ix["t_recv_us"])))
        if "t_send_us" in ix:
            self.needs_plant_starts = True
            send = since_start(ix["t_send_us"])
            self.items.append((Series("t_send_us", "/timing/ctrl/send_after_tk_us",
                                      f"u_k sent after the plant's tick k started [µs] (period {period_us:g})",
                                      "spiky"), send))
            if "deadline_miss" not in ix:
                j_send = ix["t_send_us"]

                def misses(c: np.ndarray, _start: np.ndarray, nxt: np.ndarray) -> np.ndarray:
                    late = (c[j_send] != 0.0) & (c[j_send] > nxt)
                    out = self._misses + np.cumsum(late)
                    if len(out):
                        self._misses = float(out[-1])
                    return out.astype(np.float64)
                self.items.append((Series("t_send_us", "/timing/misses/ctrl/deadline_misses",
                                          "deadline misses, u_k sent after the plant's tick k+1 started "
                                          "[cumulative]", "step", integer=True), misses))
        self._it = ix["t"]
        self._period_us = period_us
        if inertia is not None and ESO_DISTURBANCE in ix:
            j_raw, J = ix[ESO_DISTURBANCE], float(inertia)
            self.items.append((Series(ESO_DISTURBANCE, "/load/eso", "T̂_L = −J·d̂, ESO (load + friction) [N·m]"),
                               lambda c, _s, _n: -J * c[j_raw]))

    def compute(self, cols: np.ndarray, starts_us: np.ndarray | None = None,
                next_starts_us: np.ndarray | None = None) -> list[tuple[Series, np.ndarray]]:
        """`cols`: the batch by column (ncols, n); `starts_us`, `next_starts_us`: the plant's start of
        tick k and of tick k+1 for each row [µs since T0] (None: k·Ts; NaN or None for tick k+1:
        tick k's start + Ts). Returns (series, values) for each derived series."""
        if self.items and self.needs_plant_starts:
            if starts_us is None:
                starts_us = 1e6 * cols[self._it]
            after = starts_us + self._period_us
            next_starts_us = after if next_starts_us is None else np.where(np.isnan(next_starts_us), after,
                                                                            next_starts_us)
        else:
            starts_us = next_starts_us = np.empty(0)
        return [(s, np.ascontiguousarray(f(cols, starts_us, next_starts_us), dtype=np.float64))
                for s, f in self.items]
