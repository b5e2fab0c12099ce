"""Measured cost of each fixed-point controller: operations per step, struct bytes, µs per step.

Nothing here is an estimate:

* **operations** are counted while the real ``step`` code runs, by giving it instrumented
  integers: every int32 value (inputs, states, constants, table entries) is replaced by
  :class:`CountingInt`, an ``int`` subclass whose operators count themselves by kind, and every
  lookup table by a :class:`CountingTable`. Kinds: ``mul``; ``add`` (add, sub, negate);
  ``shift``; ``logic`` (and/or/xor); ``compare`` (<, <=, ==, truth tests, abs); ``table``
  (indexed lookups; the GL MACs, firmware_model/mac.py, count one mul and one add per tap); ``clz``
  (``bit_length``, one CLZ/NORM instruction). Configuration branches (ESO on/off) are not counted.
* **bytes** are measured on the live objects: state = the int32 fields of the C struct
  (controller + ESO), buffers = ring buffers, params = scalar constants, tables = const arrays,
  all at 4 bytes per int32.
* **µs per step** is ``time.perf_counter_ns`` around each ``step`` call (plain ints), over
  ``steps`` samples replayed from a closed-loop run, GC disabled, minus the timer's own cost;
  the median and the 99th percentile are reported.

The input sequence is the benchmark scenario on a simple mechanical plant (J dω/dt = Kt·iq −
Bω − T_L, ideal current loop, one sample of delay): a 73.3 rad/s step at k = 0 and the 1.2 N·m
load from k = steps/2, closed around the controller's float twin and quantised to the bus formats.
"""

from __future__ import annotations

import gc
import statistics
import time
from collections import deque

from firmware_model import fixedpoint, smc_fixed
from firmware_model.factory import make_controller
from firmware_model.mac import mac
from firmware_model.params import CONTROLLER_NAMES
from firmware_model.qformats import Table

KINDS = ("mul", "add", "shift", "logic", "compare", "table", "clz")

DEFAULT_MOTOR = {"R": 0.9, "L": 8.5e-3, "psi_f": 0.175, "p": 4, "J": 2.8e-4, "B": 1.5e-4}

_COUNTS = dict.fromkeys(KINDS, 0)


def _binop(kind: str, op):
    def f(self, other):
        _COUNTS[kind] += 1
        r = op(int(self), int(other))
        return CountingInt(r)

    return f


def _rbinop(kind: str, op):
    def f(self, other):
        _COUNTS[kind] += 1
        return CountingInt(op(int(other), int(self)))

    return f


def _cmp(op):
    def f(self, other):
        _COUNTS["compare"] += 1
        return op(int(self), int(other))

    return f


class CountingInt(int):
    """An int that counts every operation performed on it (see module docstring for the kinds)."""

    __slots__ = ()

    __add__ = _binop("add", int.__add__)
    __radd__ = _rbinop("add", int.__add__)
    __sub__ = _binop("add", int.__sub__)
    __rsub__ = _rbinop("add", int.__sub__)
    __mul__ = _binop("mul", int.__mul__)
    __rmul__ = _rbinop("mul", int.__mul__)
    __rshift__ = _binop("shift", int.__rshift__)
    __rrshift__ = _rbinop("shift", int.__rshift__)
    __lshift__ = _binop("shift", int.__lshift__)
    __rlshift__ = _rbinop("shift", int.__lshift__)
    __and__ = _binop("logic", int.__and__)
    __rand__ = _rbinop("logic", int.__and__)
    __or__ = _binop("logic", int.__or__)
    __ror__ = _rbinop("logic", int.__or__)
    __xor__ = _binop("logic", int.__xor__)
    __rxor__ = _rbinop("logic", int.__xor__)
    __lt__ = _cmp(int.__lt__)
    __le__ = _cmp(int.__le__)
    __gt__ = _cmp(int.__gt__)
    __ge__ = _cmp(int.__ge__)
    __eq__ = _cmp(int.__eq__)
    __ne__ = _cmp(int.__ne__)
    __hash__ = int.__hash__

    def __neg__(self):
        _COUNTS["add"] += 1
        return CountingInt(-int(self))

    def __abs__(self):
        _COUNTS["compare"] += 1
        return CountingInt(abs(int(self)))

    def __bool__(self):
        _COUNTS["compare"] += 1
        return int(self) != 0

    def bit_length(self):
        _COUNTS["clz"] += 1
        return CountingInt(int.bit_length(int(self)))


class CountingTable(tuple):
    """A const table whose indexed lookups are counted (iteration, as in a MAC loop, is not)."""

    __slots__ = ()

    def __getitem__(self, i):
        _COUNTS["table"] += 1
        return tuple.__getitem__(self, i)


def _wrap(v):
    """Instrumented copy of a value: ints → CountingInt, Tables → CountingTable, recursively."""
    if isinstance(v, bool) or v is None:
        return v
    if isinstance(v, int):
        return CountingInt(v)
    if isinstance(v, Table):
        return CountingTable(CountingInt(x) for x in v)
    if isinstance(v, deque):
        return deque((_wrap(x) for x in v), maxlen=v.maxlen)
    if isinstance(v, tuple):
        return tuple(_wrap(x) for x in v)
    return v


def _counting_mac(weights, window) -> CountingInt:
    """The MAC unit, counted: one multiply and one add per tap (the accumulator's)."""
    _COUNTS["mul"] += len(weights)
    _COUNTS["add"] += len(weights)
    return CountingInt(mac(weights, window))


def _state_names(obj) -> tuple[str, ...]:
    return tuple(obj.STATE_FIELDS) + tuple(getattr(obj, "BUFFER_FIELDS", ()))


def _instrument_state(ctrl) -> None:
    for obj in (ctrl, ctrl.eso):
        if obj is None:
            continue
        for name in _state_names(obj):
            setattr(obj, name, _wrap(getattr(obj, name)))


def _instrument_consts(ctrl) -> None:
    ctrl._k = _wrap(ctrl._k)
    ctrl._kd = _wrap(ctrl._kd)
    ctrl.imax = _wrap(ctrl.imax)
    ctrl.nimax = _wrap(ctrl.nimax)
    ctrl.imax_x = _wrap(ctrl.imax_x)
    if ctrl.eso is not None:
        ctrl.eso._k = _wrap(ctrl.eso._k)


def _words(v) -> int:
    """int32 words held by a constant item (Table or scalar), recursively."""
    if isinstance(v, bool):
        return 1
    if isinstance(v, int):
        return 1
    if isinstance(v, (tuple, list, deque)):
        return sum(_words(x) for x in v)
    return 0


def _split_words(k) -> tuple[int, int]:
    """(scalar words, table words) of a constants tuple."""
    scal = tab = 0
    for v in k:
        if isinstance(v, Table):
            tab += len(v)
        elif isinstance(v, tuple):
            s, t = _split_words(v)
            scal += s
            tab += t
        else:
            scal += 1
    return scal, tab


def input_sequence(
    name: str,
    steps: int,
    controller_cfg: dict | None = None,
    motor_cfg: dict | None = None,
    Ts: float = 1e-4,
    i_max: float = 10.0,
    w_ref: float = 73.3,
    t_load: float = 1.2,
) -> list[tuple[int, int, int]]:
    """(wref_q16, w_q16, iq_q16) per tick of the benchmark scenario closed around the float twin."""
    m = dict(motor_cfg or DEFAULT_MOTOR)
    ctrl = make_controller(name, controller_cfg, m, Ts, i_max, arithmetic="float")
    kt = 1.5 * m["p"] * m["psi_f"]
    w = 0.0
    applied = 0.0
    seq = []
    wr = round(w_ref * 65536.0)
    h = Ts / 10.0
    for k in range(steps):
        tl = t_load if k >= steps // 2 else 0.0
        wq = round(w * 65536.0)
        iqq = round(applied * 2048.0) << 5  # ADC Q11, converted to Q16 by << 5 (interfaces.md)
        u = ctrl.step(wr / 65536.0, wq / 65536.0, iqq / 65536.0)
        seq.append((wr, wq, iqq))
        for _ in range(10):
            w += h * (kt * applied - m["B"] * w - tl) / m["J"]
        applied = u
    return seq


def timer_overhead_ns(n: int = 20000) -> float:
    """Median cost of one back-to-back ``perf_counter_ns`` pair [ns] (subtracted from step times)."""
    pc = time.perf_counter_ns
    d = []
    for _ in range(n):
        t0 = pc()
        d.append(pc() - t0)
    return statistics.median(d)


def time_steps(ctrl, seq: list[tuple[int, int, int]], repeats: int = 3) -> dict:
    """Per-call ``step`` times over ``seq`` (``repeats`` passes, reset before each, GC off).

    Returns {"us_median", "us_p99", "us_max", "timer_overhead_ns", "n"} (overhead subtracted).
    """
    overhead = timer_overhead_ns()
    pc = time.perf_counter_ns
    times: list[int] = []
    gc_was = gc.isenabled()
    gc.disable()
    try:
        for _ in range(repeats):
            ctrl.reset()
            st = ctrl.step
            for a, b, c in seq:
                t0 = pc()
                st(a, b, c)
                times.append(pc() - t0)
    finally:
        if gc_was:
            gc.enable()
    times.sort()
    return {
        "us_median": max(0.0, statistics.median(times) - overhead) / 1000.0,
        "us_p99": max(0.0, times[int(0.99 * (len(times) - 1))] - overhead) / 1000.0,
        "us_max": max(0.0, times[-1] - overhead) / 1000.0,
        "timer_overhead_ns": overhead,
        "n": len(times),
    }


def count_ops(ctrl, seq: list[tuple[int, int, int]]) -> tuple[dict, dict, int]:
    """Run ``ctrl`` (instrumented in place) over ``seq``: (mean ops per step by kind, max per
    step by kind, largest bit length seen in any state field)."""
    _instrument_consts(ctrl)
    saved_seed = fixedpoint.RSQRT_SEED
    fixedpoint.RSQRT_SEED = _wrap(saved_seed)
    smc_fixed.mac = _counting_mac
    total = dict.fromkeys(KINDS, 0)
    peak = dict.fromkeys(KINDS, 0)
    max_bits = 0
    try:
        for a, b, c in seq:
            _instrument_state(ctrl)
            for kind in KINDS:
                _COUNTS[kind] = 0
            ctrl.step(CountingInt(a), CountingInt(b), CountingInt(c))
            for kind in KINDS:
                total[kind] += _COUNTS[kind]
                peak[kind] = max(peak[kind], _COUNTS[kind])
            for obj in (ctrl, ctrl.eso):
                if obj is None:
                    continue
                for nm in obj.STATE_FIELDS:
                    max_bits = max(max_bits, int(getattr(obj, nm)).bit_length())
    finally:
        fixedpoint.RSQRT_SEED = saved_seed
        smc_fixed.mac = mac
    n = max(1, len(seq))
    return {k: total[k] / n for k in KINDS}, peak, max_bits


def struct_bytes(ctrl) -> dict:
    """Bytes of the controller as C data (int32 = 4 B, a long accumulator 8 B): state, buffers,
    scalar params, tables; ``law_state_bytes`` = the law's own states (LAW_STATES) and buffers,
    what the paper's Table "tab: complexity" calls extra states and memory."""
    state_words = len(ctrl.STATE_FIELDS) + len(ctrl.STATE_INT64)
    law_words = len(ctrl.LAW_STATES) + sum(1 for f in ctrl.LAW_STATES if f in ctrl.STATE_INT64)
    buf_words = sum(len(getattr(ctrl, nm)) for nm in ctrl.BUFFER_FIELDS)
    scal, tab = _split_words(ctrl._k)
    scal += 2 + len(ctrl._kd)  # imax, −imax, the ė constants
    if ctrl.eso is not None:  # the two long accumulators take two words each
        state_words += len(ctrl.eso.STATE_FIELDS) + len(ctrl.eso.STATE_INT64)
        s2, t2 = _split_words(ctrl.eso._k)
        scal += s2
        tab += t2
    if ctrl.name == "super_twisting":
        tab += len(fixedpoint.RSQRT_SEED)  # isqrt's seed table
    return {
        "state_bytes": 4 * state_words,
        "buffer_bytes": 4 * buf_words,
        "param_bytes": 4 * scal,
        "table_bytes": 4 * tab,
        "law_state_bytes": 4 * (law_words + buf_words),
        "law_states": len(ctrl.LAW_STATES),
    }


def measure(
    name: str,
    steps: int = 5000,
    controller_cfg: dict | None = None,
    motor_cfg: dict | None = None,
    Ts: float = 1e-4,
    i_max: float = 10.0,
    count_steps: int | None = None,
    repeats: int = 3,
) -> dict:
    """Measured figures of controller ``name`` (see module docstring); ``steps`` ≥ 10.

    Operations are counted over the first ``count_steps`` samples (default: all, at most 2000:
    the counts are means of a deterministic code path, instrumented integers are ~100× slower).
    Returns {"name", "steps", "ops": {kind: mean per step}, "ops_max": {kind: max per step},
    "ops_total", "state_bytes", "buffer_bytes", "param_bytes", "table_bytes", "us_median",
    "us_p99", "us_max", "timer_overhead_ns", "sat_count", "max_state_bits"}.
    """
    if name not in CONTROLLER_NAMES:
        raise ValueError(f"unknown controller {name!r}; allowed: {', '.join(CONTROLLER_NAMES)}")
    if isinstance(steps, bool) or not isinstance(steps, int) or steps < 10:
        raise ValueError(f"steps must be an integer >= 10, got {steps!r}")
    m = dict(motor_cfg or DEFAULT_MOTOR)
    seq = input_sequence(name, steps, controller_cfg, m, Ts, i_max)
    n_count = min(steps, count_steps or 2000)
    ops, peak, max_bits = count_ops(make_controller(name, controller_cfg, m, Ts, i_max), seq[:n_count])
    plain = make_controller(name, controller_cfg, m, Ts, i_max)
    out = {"name": name, "steps": steps, "ops": ops, "ops_max": peak, "ops_total": sum(ops.values())}
    out.update(struct_bytes(plain))
    out.update(time_steps(plain, seq, repeats))
    out["sat_count"] = plain.sat_count
    out["max_state_bits"] = max_bits
    return out


def format_table(results: list[dict]) -> str:
    """A fixed-width text table of ``measure`` results (one row per controller)."""
    head = (
        f"{'controller':<15}" + "".join(f"{k:>8}" for k in KINDS) + f"{'total':>8}"
        f"{'state B':>9}{'buf B':>7}{'param B':>9}{'table B':>9}{'µs med':>8}{'µs p99':>8}"
    )
    lines = [
        "fixed-point operations per step (mean over the run), C-struct bytes (int32 = 4 B), "
        "time per step (median, p99)",
        head,
        "-" * len(head),
    ]
    for r in results:
        lines.append(
            f"{r['name']:<15}"
            + "".join(f"{r['ops'][k]:>8.1f}" for k in KINDS)
            + f"{r['ops_total']:>8.1f}{r['state_bytes']:>9}{r['buffer_bytes']:>7}"
            f"{r['param_bytes']:>9}{r['table_bytes']:>9}{r['us_median']:>8.2f}{r['us_p99']:>8.2f}"
        )
    if results:
        lines.append(
            f"steps per controller: {results[0]['steps']}; timer overhead subtracted: "
            f"{results[0]['timer_overhead_ns']:.0f} ns"
        )
    return "\n".join(lines)


#: The paper's Table "tab: complexity" (extra states, multiplications per step, memory) and Table
#: "tab:complexity_bar" (relative cost normalised to CSMC), as printed.
PAPER_COMPLEXITY: dict[str, dict[str, str | float]] = {
    "conventional": {"states": "0", "mul": "~12", "memory": "Low", "relative": 1.0},
    "integral": {"states": "1 (integral)", "mul": "~15", "memory": "Low–Med", "relative": 1.2},
    "terminal": {"states": "0", "mul": "~18", "memory": "Low", "relative": 1.3},
    "fractional": {"states": "2 (FO buffers)", "mul": ">50", "memory": "High", "relative": 3.0},
    "adaptive": {"states": "1 (adaptive gain)", "mul": "~25", "memory": "Medium", "relative": 1.6},
    "super_twisting": {"states": "1 (aux. η)", "mul": "~22", "memory": "Medium", "relative": 1.5},
}
NOT_PRINTED: dict[str, str | float] = {"states": "—", "mul": "—", "memory": "—", "relative": "—"}
ESO_MULTIPLIES = 5  # Ts·d̂, χTs·u, L1·ε, L2·ε, d̂/χ (the paper counts the law without its observer)


def memory_class(law_bytes: int) -> str:
    """The paper's memory classes applied to the law's own RAM: ≤ 8 B Low, ≤ 64 B Medium, else High."""
    if law_bytes <= 8:
        return "Low"
    return "Medium" if law_bytes <= 64 else "High"


def format_paper_table(results: dict[str, list[dict]]) -> str:
    """The paper's complexity tables beside ours as a Markdown table, one row per controller and
    gain set (``results``: set name → measure() results of the six controllers, the ESO on)."""
    from firmware_model.laws import PAPER_NAMES

    lines = [
        "| controller | gains | extra states: paper / ours | multiplications: paper / ours | "
        "memory: paper / ours (law RAM) | relative cost: paper / ours µs / ours ops |",
        "|---|---|---|---|---|---|",
    ]
    for gains, rows in results.items():
        base = next((r for r in rows if r["name"] == "conventional"), rows[0])
        for r in rows:
            pp = PAPER_COMPLEXITY.get(r["name"], NOT_PRINTED)  # a law the paper does not have
            mul = r["ops"]["mul"] - ESO_MULTIPLIES
            buf = f" + {r['buffer_bytes'] // 4}-sample buffer" if r["buffer_bytes"] else ""
            mem = f"{memory_class(r['law_state_bytes'])} ({r['law_state_bytes']} B)"
            rel_us = r["us_median"] / base["us_median"] if base["us_median"] else float("nan")
            rel_ops = r["ops_total"] / base["ops_total"] if base["ops_total"] else float("nan")
            paper_rel = f"{pp['relative']:.1f}×" if isinstance(pp["relative"], float) else pp["relative"]
            lines.append(
                f"| {PAPER_NAMES[r['name']]} | {gains} | {pp['states']} / {r['law_states']}{buf} | "
                f"{pp['mul']} / {mul:.1f} | {pp['memory']} / {mem} | "
                f"{paper_rel} / {rel_us:.2f}× / {rel_ops:.2f}× |"
            )
    lines += [
        "",
        "Paper: Tables tab: complexity and tab:complexity_bar as printed. Ours, measured: multiplications "
        "per step of the law without the ESO's 5 (the paper counts the law); extra states = the law's own "
        "state variables; memory = their RAM and buffers (≤ 8 B Low, ≤ 64 B Medium, else High); relative "
        "cost = µs per step and operations per step over CSMC's, the ESO included.",
    ]
    return "\n".join(lines)


if __name__ == "__main__":  # pragma: no cover
    print(format_table([measure(n) for n in CONTROLLER_NAMES]))
