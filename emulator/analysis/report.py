"""summary.md (one screen for a person) and the end-of-run console print.

Inputs are the dicts written to the run folder: ``metrics`` from
:func:`emulator.analysis.metrics.compute_metrics`, ``timing`` = {process name:
:func:`emulator.analysis.timing_stats.timing_stats` result}, ``faults`` (any nested dict of counters /
event lists: rendered generically), and
``extra`` with optional keys ``run_id``, ``run_dir``, ``mode``, ``duration_s``, ``Ts_us``,
``floor`` (:func:`emulator.timing.floor.busy_loop_floor` result), ``bus_load`` (dict), ``notes``
(list of str); other keys are listed as they are. Missing pieces are left out, never an error.

Timing is judged against the floor: ``× floor`` = the process's overrun rate (ticks whose work
ended after the next deadline) / the floor's miss rate (periods the bare loop lost); for a loop
that does no work the two measures coincide.
"""

from __future__ import annotations

import math
from typing import Any

_MS = 1e3
_HEAD_KEYS = ("run_id", "mode", "status", "lockstep", "duration_s", "ticks", "wall_s", "Ts_us")


# ---------------------------------------------------------------------------------------------
# number formatting


def _g(x: Any, digits: int = 4) -> str:
    if x is None:
        return "–"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, int):
        return str(x)
    if isinstance(x, float):
        if not math.isfinite(x):
            return "–"
        if x == 0:
            return "0"
        if 10 ** (digits - 1) <= abs(x) < 1e9:
            return f"{x:.0f}"  # 1500, not 1.5e+03
        if abs(x) >= 1e-3:
            return f"{x:.{digits}g}"
        return f"{x:.{digits - 1}e}"
    return str(x)


def _v(q: dict | None) -> Any:
    return None if not isinstance(q, dict) else q.get("value")


def _ms(q: dict | None, key: str = "value") -> str:
    x = None if not isinstance(q, dict) else q.get(key)
    return "–" if x is None else f"{x * _MS:.3g} ms"


def _pct(x: float | None) -> str:
    if x is None:
        return "–"
    return f"{100 * x:.3g} %"


def _ratio(a: float | None, b: float | None) -> str:
    if a is None or b is None:
        return "–"
    if b == 0:
        return "–" if a == 0 else "∞"
    return f"{a / b:.3g}×"


# ---------------------------------------------------------------------------------------------
# sections


_INDEX_ROWS = (("ISE", "ISE"), ("IAE", "IAE"), ("ITSE", "ITSE"), ("ITAE", "ITAE"))


def _metrics_rows(m: dict) -> list[list[str]]:
    """[index, value, value (rad/s), bound, ratio] rows of the step-response table."""
    tr = m.get("tracking", {})
    rows: list[list[str]] = []
    for label, key in _INDEX_ROWS:
        a, b = tr.get(f"{key}_rpm"), tr.get(f"{key}_rad_s")
        if a is None:
            continue
        rows.append(
            [
                label,
                f"{_g(a['value'])} {a['unit']}",
                f"{_g(_v(b))} {b['unit'] if b else ''}",
                _g(a.get("bound")),
                _g(a.get("ratio"), 3),
            ]
        )
    for label, key in (("rise 10–90 %", "rise_time"), ("settling 2 %", "settling_time")):
        q = tr.get(key)
        if q is not None:
            val = _ms(q) if q.get("value") is not None else "not reached"
            rows.append([label, val, "", _ms(q, "bound"), _g(q.get("ratio"), 3)])
    if "overshoot" in tr:
        rows.append(["overshoot", f"{_g(_v(tr['overshoot']), 3)} %", "", "0 %", ""])
    fr = m.get("full_run", {})
    if "steady_state_error_rpm" in fr:
        rows.append(
            [
                "steady-state error (last 50 ms)",
                f"{_g(_v(fr['steady_state_error_rpm']), 3)} r/min",
                f"{_g(_v(fr.get('steady_state_error_rad_s')), 3)} rad/s",
                "",
                "",
            ]
        )
    cur = m.get("current", {})
    if cur:
        peak, rms = _g(_v(cur.get("iq_peak")), 3), _g(_v(cur.get("iq_rms")), 3)
        rows.append(["peak / RMS \\|iq*\\|", f"{peak} / {rms} A", "", "", ""])
        rows.append(
            [
                "total variation iq* (chattering)",
                f"{_g(_v(cur.get('iq_total_variation')))} A",
                f"{_g(_v(cur.get('iq_total_variation_rate')))} A/s "
                f"(last 50 ms {_g(_v(cur.get('iq_total_variation_rate_steady')))} A/s)",
                "",
                "",
            ]
        )
    return rows


def _step_caption(m: dict) -> str:
    st, bd = m.get("step", {}), m.get("bound", {})
    size = _v(st.get("step_size_rpm"))
    if size is None:
        return ""
    imax = _v(bd.get("i_max"))
    acc = _v(bd.get("initial_acceleration"))
    return (
        f"Step of {size:.4g} r/min at t = {_g(_v(st.get('t_step')))} s; bound = time-optimal "
        f"response at ±{_g(imax)} A ({_g(acc)} rad/s² at the start), which no controller beats; "
        f"bound in the unit of the value column; ratio = value / bound."
    )


def _load_rows(m: dict) -> list[list[str]]:
    rows = []
    for s in m.get("load_steps", []):
        if "dip_rpm" not in s:
            rows.append(
                [f"{_g(_v(s.get('t')))} s", f"{_g(_v(s.get('delta_torque')))}", "outside record", "", "", ""]
            )
            continue
        rec = s.get("recovery_time")
        rows.append(
            [
                f"{_g(_v(s['t']))} s",
                f"{_g(_v(s['delta_torque']), 3)} N·m",
                f"{_g(_v(s['dip_rpm']), 3)} r/min ({_g(_v(s['dip_pct_of_ref']), 3)} %)",
                _ms(s.get("time_of_dip")),
                _ms(rec) if _v(rec) is not None else "not recovered",
                f"±{_g(_v(s.get('band_rad_s')), 3)} rad/s",
            ]
        )
    return rows


def _floor_rate(extra: dict) -> float | None:
    fl = extra.get("floor") if isinstance(extra, dict) else None
    return fl.get("miss_rate") if isinstance(fl, dict) else None


def _timing_rows(timing: dict, extra: dict) -> list[list[str]]:
    fr = _floor_rate(extra)
    rows = []
    for name, s in timing.items():
        st = s.get("steady", {})
        la, ex = st.get("lateness_us", {}), st.get("exec_us", {})
        late = st.get("late_commands")
        late_s = "–" if late is None else f"{late} ({_pct(st.get('late_command_rate'))})"
        sc = s.get("sched", {}) or {}
        sched = sc.get("policy", "?")
        if sc.get("priority"):
            sched += f" {sc['priority']}"
        if sc.get("cpu_affinity") is not None:
            sched += " CPU " + ",".join(map(str, sc["cpu_affinity"]))
        if "gc_enabled" in sc:
            sched += ", GC " + ("on" if sc["gc_enabled"] else "off")
        rows.append(
            [
                name,
                str(st.get("ticks", "–")),
                " / ".join(_g(la.get(k), 3) for k in ("p50", "p99", "p99.9", "max")),
                " / ".join(_g(ex.get(k), 3) for k in ("p50", "p99", "max")),
                f"{st.get('overruns', '–')} ({_pct(st.get('overrun_rate'))})",
                _ratio(st.get("overrun_rate"), fr),
                f"{st.get('skipped_periods', '–')}",
                late_s,
                str(st.get("longest_miss_run", "–")),
                sched,
            ]
        )
    fl = extra.get("floor") if isinstance(extra, dict) else None
    if isinstance(fl, dict):
        la = fl.get("lateness_us", {})
        rows.append(
            [
                "floor (bare loop)",
                str(fl.get("ticks", "–")),
                " / ".join(_g(la.get(k), 3) for k in ("p50", "p99", "p99.9", "max")),
                "–",
                f"{fl.get('missed_periods', '–')} lost ({_pct(fl.get('miss_rate'))})",
                "1×",
                str(fl.get("missed_periods", "–")),
                "–",
                str(fl.get("longest_loss_periods", "–")),
                "CPU " + ("any" if fl.get("cpu") is None else str(fl["cpu"])),
            ]
        )
    return rows


def _startup_lines(timing: dict) -> list[str]:
    out = []
    for name, s in timing.items():
        su = s.get("startup", {})
        if su.get("ticks"):
            la = su.get("lateness_us", {})
            out.append(
                f"{name} start-up ({su['ticks']} ticks): lateness p99 {_g(la.get('p99'), 3)} / max "
                f"{_g(la.get('max'), 3)} µs, overruns {su.get('overruns')}, skipped "
                f"{su.get('skipped_periods')}"
            )
    return out


def _flat(d: Any, prefix: str = "", max_items: int = 6) -> list[str]:
    """Generic 'key: value' lines of a nested dict (lists: length and first items)."""
    lines: list[str] = []
    if isinstance(d, dict):
        scalars = [(k, v) for k, v in d.items() if not isinstance(v, (dict, list, tuple))]
        if scalars:
            lines.append((f"{prefix}: " if prefix else "") + ", ".join(f"{k} {_g(v)}" for k, v in scalars))
        for k, v in d.items():
            if isinstance(v, (dict, list, tuple)):
                lines += _flat(v, f"{prefix}.{k}" if prefix else str(k), max_items)
    elif isinstance(d, (list, tuple)):
        head = ", ".join(_short(x) for x in d[:max_items])
        more = f", … ({len(d)} in all)" if len(d) > max_items else ""
        lines.append(f"{prefix}: {len(d)} — {head}{more}" if d else f"{prefix}: none")
    else:
        lines.append(f"{prefix}: {_g(d)}")
    return lines


def _short(x: Any) -> str:
    if isinstance(x, dict):
        return "{" + ", ".join(f"{k} {_g(v)}" for k, v in list(x.items())[:4]) + "}"
    if isinstance(x, (list, tuple)):
        return "[" + ", ".join(_g(v) for v in x[:4]) + "]"
    return _g(x)


def _bus(extra: dict) -> dict:
    """Bus information: ``extra["bus"]`` (any dict, e.g. {"choice", "load"}) and/or ``extra["bus_load"]``."""
    bus = dict(extra.get("bus") or {})
    if extra.get("bus_load"):
        bus["load"] = extra["bus_load"]
    return bus


def _table(header: list[str], rows: list[list[str]], align: str) -> list[str]:
    out = [
        "| " + " | ".join(header) + " |",
        "|" + "|".join("---:" if a == "r" else "---" for a in align) + "|",
    ]
    out += ["| " + " | ".join(c.replace("|", "\\|") if "\\|" not in c else c for c in r) + " |" for r in rows]
    return out


# ---------------------------------------------------------------------------------------------
# public


def format_summary_md(
    scenario_name: str, controller: str, metrics: dict, timing: dict[str, dict], faults: dict, extra: dict
) -> str:
    """summary.md: metrics with bounds, timing per process beside the floor, faults, bus load."""
    extra = extra or {}
    out = [f"# {scenario_name} — {controller}", ""]
    head = [f"{k} {_g(extra[k])}" for k in _HEAD_KEYS if k in extra]
    if head:
        out += [" · ".join(head), ""]

    if metrics and "error" in metrics:
        out += ["## Step response", "", f"not computed: {metrics['error']}", ""]
    elif metrics:
        out += ["## Step response", "", _step_caption(metrics), ""]
        out += _table(["index", "value", "value (rad/s)", "bound", "ratio"], _metrics_rows(metrics), "lrrrr")
        lr = _load_rows(metrics)
        if lr:
            out += [
                "",
                "Load steps (dip = largest speed deviation; recovery = back in the ±2 % band for good):",
                "",
            ]
            out += _table(["t", "ΔT_L", "dip", "at", "recovery", "band"], lr, "rrrrrr")
        out.append("")

    if timing or extra.get("floor"):
        out += ["## Timing (steady part; µs)", ""]
        out += _table(
            [
                "process",
                "ticks",
                "lateness p50/p99/p99.9/max",
                "exec p50/p99/max",
                "overruns",
                "× floor",
                "skipped",
                "late cmds",
                "longest miss run",
                "sched",
            ],
            _timing_rows(timing or {}, extra),
            "lrrrrrrrrl",
        )
        su = _startup_lines(timing or {})
        if su:
            out += [""] + [f"- {x}" for x in su]
        out.append("")

    fl = _flat(faults) if faults else []
    out += ["## Faults and watchdog", ""] + ([f"- {x}" for x in fl] if fl else ["- none"]) + [""]

    bus = _bus(extra)
    if bus:
        out += ["## Bus and bus load", ""] + [f"- {x}" for x in _flat(bus)] + [""]

    known = {*_HEAD_KEYS, "floor", "bus_load", "bus", "notes", "run_dir"}
    rest = {k: v for k, v in extra.items() if k not in known}
    notes = list(extra.get("notes", []))
    if notes or rest:
        out += ["## Notes", ""] + [f"- {x}" for x in notes] + [f"- {x}" for x in _flat(rest)] + [""]
    return "\n".join(out)


def format_console_summary(
    scenario_name: str, controller: str, metrics: dict, timing: dict[str, dict], faults: dict, extra: dict,
    *, verbose: bool = False,
) -> str:
    """End-of-run print: the verdict first, then the indices beside their bounds, timing beside
    the floor, the faults the verdict names (``verbose``: every counter) and the bus; about 10
    lines on a clean run."""
    extra = extra or {}
    verdict = (faults or {}).get("status") or {}
    status = str(extra.get("status", ""))
    if verdict.get("status") and not status.startswith("failed: not written"):
        status = verdict["status"]  # its reasons follow on the faults line
    lines = [f"status: {status}"] if status else []
    head = f"{scenario_name} / {controller}"
    if "ticks" in extra:
        head += f" · {extra['ticks']} ticks" + (" in lockstep" if extra.get("lockstep") else " in real time")
    lines.append(head + (f"  ({extra['run_id']})" if "run_id" in extra else ""))
    lines += _console_indices(metrics, verbose)
    lines += _console_timing(timing, extra, verbose)
    named = list(verdict.get("reasons") or [])
    if verbose:
        fl = [x for x in _flat({k: v for k, v in (faults or {}).items() if k != "status"})]
        lines += [f"  faults: {x}" for x in fl] or ["  faults: none"]
    else:
        lines.append("  faults: " + ("; ".join(named) + " (every counter: summary.md, --verbose)" if named else "none"))
    bus = _bus(extra)
    if bus:
        flat = _flat(bus)
        lines += [f"  bus: {x}" for x in (flat if verbose else _console_bus(bus))]
    if "run_dir" in extra:
        lines.append(f"  -> {extra['run_dir']}")
    return "\n".join(lines)


def _console_indices(metrics: dict, verbose: bool) -> list[str]:
    if not metrics:
        return []
    if "error" in metrics:
        return [f"  metrics not computed: {metrics['error']}"]
    tr, fr, cur = metrics.get("tracking", {}), metrics.get("full_run", {}), metrics.get("current", {})
    idx = []
    for label, key in _INDEX_ROWS:
        q = tr.get(f"{key}_rpm")
        if q:
            idx.append(f"{label} {_g(q['value'], 3)} ({_g(q.get('ratio'), 3)}× bound)")
    rt, stl = tr.get("rise_time", {}), tr.get("settling_time", {})
    out = [
        "  " + " | ".join(idx) + "   [r/min units]",
        f"  rise {_ms(rt)} (bound {_ms(rt, 'bound')}) | settling 2 % {_ms(stl)} (bound {_ms(stl, 'bound')}) | "
        f"overshoot {_g(_v(tr.get('overshoot')), 3)} % | ss error {_g(_v(fr.get('steady_state_error_rpm')), 3)} r/min",
        f"  |iq*| peak {_g(_v(cur.get('iq_peak')), 3)} A, RMS {_g(_v(cur.get('iq_rms')), 3)} A, "
        f"TV {_g(_v(cur.get('iq_total_variation')), 4)} A ({_g(_v(cur.get('iq_total_variation_rate')), 3)} A/s)",
    ]
    rows = _load_rows(metrics)
    for row in rows if verbose else rows[:2]:
        out.append(f"  load step at {row[0]} {row[1]}: dip {row[2]} at {row[3]}, recovery {row[4]}")
    if not verbose and len(rows) > 2:
        out.append(f"  … {len(rows) - 2} more load steps in summary.md")
    return out


def _console_timing(timing: dict, extra: dict, verbose: bool) -> list[str]:
    out = []
    rows = _timing_rows(timing or {}, extra)
    for row in rows:
        name = row[0]
        if name.startswith("floor"):
            fl = extra["floor"]
            out.append(f"  floor (bare loop): {fl.get('missed_periods')} of {fl.get('periods')} periods "
                       f"lost ({_pct(fl.get('miss_rate'))}), lateness p50/p99/p99.9/max {row[2]} µs")  # fmt: skip
        elif verbose:
            out.append(f"  {name}: lateness {row[2]} µs, exec {row[3]} µs")
            out.append(f"      overruns {row[4]} = {row[5]} floor, skipped {row[6]}, late cmds {row[7]}, "
                       f"longest miss run {row[8]} [{row[9]}]")  # fmt: skip
        else:
            beside = f" = {row[5]} floor" if _floor_rate(extra) is not None else ""
            out.append(f"  {name}: overruns {row[4]}{beside}, skipped {row[6]}, late cmds {row[7]}; "
                       f"lateness p99 {row[2].split(' / ')[1]} µs")  # fmt: skip
    if timing and _floor_rate(extra) is None:
        out.append("  (no floor measured: timing not judged)" if verbose else
                   "  (no floor measured in a run: `pmsm-hil timing --pair SCENARIO` sets the pair beside one)")  # fmt: skip
    return out


def _console_bus(bus: dict) -> list[str]:
    """One line: the bus used and its frame rate (a load beyond the bus's is a warning of its own)."""
    choice, load = bus.get("choice") or {}, bus.get("load") or {}
    where = f"{choice.get('interface', '?')}/{choice.get('channel', '?')}" if choice else "?"
    rate = load.get("frames_per_s")
    return [where + (f", {_g(rate, 5)} frames/s" if rate is not None else "")]
