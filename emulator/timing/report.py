"""What ``pmsm-hil timing`` writes: timing.json, timing-report.md and PNG histograms in the
cyclictest/OSADL style (log-scale counts against latency, one trace per CPU and loop, one per
bus mode)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from emulator.analysis.timing_stats import json_safe
from emulator.run.runfolder import write_json


def _dense(hist: dict[str, Any]) -> tuple[Any, int]:
    """(counts per 1 µs bin, NaN where empty, so a log plot leaves a gap; overflow count) of a
    timing_stats histogram."""
    import numpy as np

    lo, hi = hist.get("range_us") or (0, 1000)
    counts = np.full(int(hi - lo), np.nan)
    for b, c in hist.get("bins") or []:
        counts[int(b) - int(lo)] = c
    return counts, int(hist.get("overflow") or 0)


def _plot(traces: list[tuple[str, dict[str, Any]]], title: str, xlabel: str, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, ax = plt.subplots(figsize=(9, 4.8), dpi=110)
    right = 10
    for label, hist in traces:
        counts, over = _dense(hist)
        filled = np.flatnonzero(np.isfinite(counts))
        if not len(filled):
            continue
        right = max(right, int(filled[-1]) + 1)
        ax.step(np.arange(len(counts)), counts, where="post", lw=1.0, label=f"{label} (≥ 1 ms: {over})")
    ax.set_yscale("log")
    ax.set_xlim(-0.02 * right, right * 1.05)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("count (log)")
    ax.set_title(title)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def figures(out: Path, data: dict[str, Any]) -> list[Path]:
    st = data["stages"]
    paths = []
    floor = st.get("floor", {}).get("runs", [])
    if floor:
        traces = [(f"CPU {r['cpu']} {r['shape']}, others {r['load']}", r["lateness_us"]["histogram"]) for r in floor]
        paths.append(_plot(traces, f"floor: lateness of a pinned {data['period_us']:g} µs loop",
                           "lateness after the deadline [µs] (1 µs bins)", out / "floor-histogram.png"))  # fmt: skip
    bus = st.get("bus", {}).get("runs", [])
    if bus:
        traces = [(f"{r['mode']} ({r['interface']}/{r['channel']})", r["rtt_us"]["histogram"]) for r in bus]
        paths.append(_plot(traces, "bus: round trip send → answer between two processes",
                           "round trip [µs] (1 µs bins)", out / "bus-histogram.png"))  # fmt: skip
    return paths


def _pct(x: Any) -> str:
    return "–" if x is None else f"{100.0 * x:.3g} %"


def _us(x: Any) -> str:
    return "–" if x is None else f"{x:.1f}"


def markdown(data: dict[str, Any], pngs: list[Path]) -> str:
    st = data["stages"]
    md = [f"# pmsm-hil timing: is this machine and bus fit for a {data['period_us']:g} µs loop?", "",
          f"Run {data['started']} by `{data['command']}`: {data['seconds']:g} s per measurement, CPUs "
          f"{', '.join(map(str, data['cpus']))}. **{'Every stage is within its limit' if data['ok'] else 'A stage is beyond its limit'}.**",
          ""]  # fmt: skip
    for name in ("machine", "floor", "bus", "pair"):
        if name in st:
            md.append(f"- **{name}**: {st[name]['verdict']}")
    if data.get("unfinished"):
        md.append(f"- **unfinished**: {data['unfinished']} (the stages above were measured; the rest were not)")
    md += ["", "## 1. Machine", "", "| finding | value | | fix |", "|---|---|---|---|"]
    for f in st["machine"]["findings"]:
        md.append(f"| {f['name']} | {f['value']} | {f['status']} | {f['fix']} |")
    if "floor" not in st:
        return "\n".join([*md, ""])
    md += ["", "## 2. Floor", "",
           f"A pinned loop on absolute {data['period_us']:g} µs deadlines: `spin` busy-waits throughout at SCHED_OTHER "
           "(the project's floor: at SCHED_FIFO a spin is throttled by the kernel's RT limit where one is set), "
           "`plant` busy-waits through every period at SCHED_FIFO 80 (the plant's loop), `controller` sleeps "
           f"until {st['floor']['duty_us'][0]:g} µs before each boundary and polls at SCHED_FIFO 80 (the controller's). "
           "`duty`: the other CPUs run the other node's duty (beside the plant's CPU the controller's: awake "
           f"{st['floor']['duty_us'][0]:g} µs before each boundary, busy {st['floor']['duty_us'][1]:g} µs after it; "
           "beside the others the plant's spin). A period is missed when the loop is already past the next deadline. "
           + _knobs_line(data), "",
           "| CPU | loop | others | missed | p50 µs | p99 µs | p99.9 µs | max µs | longest loss (periods) | policy |",
           "|---:|---|---|---:|---:|---:|---:|---:|---:|---|"]  # fmt: skip
    for r in st["floor"]["runs"]:
        lat = r["lateness_us"]
        md.append(f"| {r['cpu']} | {r['shape']} | {r['load']} | {r['miss_rate_pct']:.3g} % | {_us(lat['p50'])} | "
                  f"{_us(lat['p99'])} | {_us(lat['p99.9'])} | {_us(lat['max'])} | {r['longest_loss_periods']} | "
                  f"{(r.get('sched') or {}).get('policy', '–')} |")  # fmt: skip
    if "bus" not in st:
        return "\n".join([*md, ""])
    b = st["bus"]
    md += ["", "## 3. Bus", "",
           f"A ping-pong between two processes on `{b['interface']}` / `{b['channel']}`: `paced` at the loop's rate "
           "(late slots skipped, as the plant does), `flood` the next ping as soon as the answer is back.", "",
           "| mode | sent | answered | lost | later than a period | p50 µs | p99 µs | max µs | frames/s | load on 1 Mbit/s CAN |",
           "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]  # fmt: skip
    for r in b["runs"]:
        s = max(1, r["sent"])
        md.append(f"| {r['mode']} | {r['sent']} | {r['answered']} | {100 * r['lost'] / s:.3g} % | "
                  f"{100 * r['late'] / s:.3g} % | {_us(r['rtt_us']['p50'])} | {_us(r['rtt_us']['p99'])} | "
                  f"{_us(r['rtt_us']['max'])} | {r['frames_per_s']:.0f} | {r['bus_load_1mbit_pct']:.0f} % |")  # fmt: skip
    if "pair" in st:
        p = st["pair"]
        md += ["", "## 4. The pair", "", f"`{p['run_dir']}`: {p['status']}.", "",
               f"The plant's loop: {p.get('plant_shape') or '–'}.", "",
               "| figure | rate | floor of its CPU (spin beside the duty) | ratio | limit | its own loop's floor | ratio |",
               "|---|---:|---:|---:|---:|---:|---:|",
               f"| plant overruns (CPU {p['plant_cpu']}) | {_pct(p['overrun_rate'])} | "
               f"{_pct(floor_of(st['floor'], p['plant_cpu']))} | {_ratio(p['overrun_floor_ratio'])} | {p['limit_ratio']:g}× | "
               f"{_pct(floor_of(st['floor'], p['plant_cpu'], 'plant'))} | {_ratio(p.get('overrun_own_shape_ratio'))} |",
               f"| late commands (CPU {p['controller_cpu']}) | {_pct(p['late_command_rate'])} | "
               f"{_pct(floor_of(st['floor'], p['controller_cpu']))} | {_ratio(p['late_floor_ratio'])} | {p['limit_ratio']:g}× | "
               f"{_pct(floor_of(st['floor'], p['controller_cpu'], 'controller'))} | {_ratio(p.get('late_own_shape_ratio'))} |"]  # fmt: skip
    md += ["", "## Histograms", ""] + [f"![{p.stem}]({p.name})" for p in pngs] + [""]
    return "\n".join(md)


def floor_of(floor: dict[str, Any], cpu: Any, shape: str = "spin") -> float | None:
    """The miss rate of loop `shape` beside the duty on ``cpu``; the bare spin's is the floor a
    pair's rate is judged against, the node's own shape shows what that loop alone can hold."""
    for r in floor.get("runs", []):
        if r["cpu"] == cpu and r["shape"] == shape and r["load"] == "duty":
            return r["miss_rate"]
    return None


def _knobs_line(data: dict[str, Any]) -> str:
    """What the kernel knobs were during the floors and the pair."""
    held = data.get("kernel_knobs") or {}
    if not held:
        return "No kernel knob was held (one CPU)."
    parts = [f"`{Path(k['file']).name}` {k['before']} → {k['set_to']}" + ("" if k["in_force"] else f" not set: {k['reason']}")
             for k in held.values()]  # fmt: skip
    return "Held for the floors and the pair, as a run holds them, and put back after: " + "; ".join(parts) + "."


def _ratio(x: Any) -> str:
    return "–" if x is None else f"{x:.2f}×"


def write_outputs(out: Path, data: dict[str, Any]) -> None:
    out.mkdir(parents=True, exist_ok=True)
    pngs = figures(out, data)
    write_json(out / "timing.json", json_safe(data))
    (out / "timing-report.md").write_text(markdown(data, pngs), encoding="utf-8")
