"""The benchmark of all six controllers on the paper's cases: indices, tables, plots, one recording.

Every controller runs the same scenario in lockstep (same plant, firmware, codec and bus code as
the real-time pair; no wall clock, so the comparison is exact and repeatable). Writes to OUT
(default runs/compare-<scenario>/): metrics.md (table), metrics.json, compare.png (speed, iq*,
error), comparison.rrd (all six side by side in Rerun), and prints the table.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from tqdm import tqdm

from emulator.config import load_scenario
from emulator.lockstep import lockstep_signals
from emulator.metrics import compute_metrics
from emulator.profiles import load_events
from firmware_model import CONTROLLER_NAMES

ROWS = [  # (label, path into metrics.json, unit)
    ("ISE", ("tracking", "ISE_rpm"), ""), ("IAE", ("tracking", "IAE_rpm"), ""),
    ("ITSE", ("tracking", "ITSE_rpm"), ""), ("ITAE", ("tracking", "ITAE_rpm"), ""),
    ("rise 10-90 %", ("tracking", "rise_time"), "ms"), ("settling 2 %", ("tracking", "settling_time"), "ms"),
    ("overshoot", ("tracking", "overshoot"), "%"), ("ss error", ("full_run", "steady_state_error_rpm"), ""),
    ("peak |iq*|", ("current", "iq_peak"), "A"), ("RMS iq*", ("current", "iq_rms"), "A"),
    ("TV iq*", ("current", "iq_total_variation"), "A"),
]  # fmt: skip


def run_one(scenario: str, name: str, duration: float | None, gains: str = "tuned") -> tuple[dict, dict]:
    ov = {"controller.name": name, "controller.gains": gains}
    if duration:
        ov["duration"] = duration
    sc = load_scenario(scenario, ov)
    sig = lockstep_signals(sc)
    motor = sc.motor.model_dump()
    iq = np.nan_to_num(sig["iq_ref"])
    wref = np.nan_to_num(sig["w_ref"])
    metrics = compute_metrics(sig["t"], wref, sig["w"], iq, load_steps=load_events(sc.load), motor=motor,
                              i_max=sc.drive.i_max)  # fmt: skip
    return sig, metrics


def _get(m: dict, path: tuple[str, ...]) -> str:
    cur: object = m
    for p in path:
        if not isinstance(cur, dict) or p not in cur:
            return "–"
        cur = cur[p]
    v = cur.get("value") if isinstance(cur, dict) else cur
    if v is None:
        return "–"
    unit = cur.get("unit", "") if isinstance(cur, dict) else ""
    if unit == "s":
        return f"{v * 1e3:.3g} ms"
    return f"{v:.4g} {unit}".strip()


def table(results: dict[str, dict]) -> str:
    names = list(results)
    lines = ["| index | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
    for label, path, _unit in ROWS:
        lines.append(f"| {label} | " + " | ".join(_get(results[n], path) for n in names) + " |")
    for i in range(2):
        cells = []
        for n in names:
            ls = results[n].get("load_steps") or []
            if i < len(ls):
                d = ls[i]
                cells.append(f"{_get(d, ('dip_rpm',))} / {_get(d, ('recovery_time',))}")
            else:
                cells.append("–")
        lines.append(f"| load step {i + 1}: dip / recovery | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def plot(path: Path, sigs: dict[str, dict], title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(3, 1, figsize=(11, 9), sharex=True)
    for name, s in sigs.items():
        t = s["t"]
        ax[0].plot(t, s["w"] * 60 / (2 * np.pi), label=name, lw=1)
        ax[1].plot(t, s["iq_ref"], label=name, lw=0.8)
        ax[2].plot(t, (s["w_ref"] - s["w"]) * 60 / (2 * np.pi), label=name, lw=0.8)
    first = next(iter(sigs.values()))
    ax[0].plot(first["t"], first["w_ref"] * 60 / (2 * np.pi), "k--", lw=0.8, label="reference")
    ax[0].set_ylabel("speed [r/min]")
    ax[1].set_ylabel("iq* [A]")
    ax[2].set_ylabel("error [r/min]")
    ax[2].set_ylim(-40, 40)
    ax[2].set_xlabel("t [s]")
    ax[0].legend(ncol=4, fontsize=8)
    ax[0].set_title(title)
    for a in ax:
        a.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper_dist")
    ap.add_argument("--duration", type=float, default=None, help="override the scenario length [s]")
    ap.add_argument("--gains", default="tuned", help="gain set: tuned (default), paper or a gains file")
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--no-recording", action="store_true")
    args = ap.parse_args()
    out = args.out or Path("runs") / f"compare-{Path(args.scenario).stem}-{Path(args.gains).stem}"
    out.mkdir(parents=True, exist_ok=True)
    sigs, results = {}, {}
    for name in tqdm(CONTROLLER_NAMES, desc="controllers"):
        sigs[name], results[name] = run_one(args.scenario, name, args.duration, args.gains)
    md = table(results)
    (out / "metrics.md").write_text(md + "\n")
    (out / "metrics.json").write_text(json.dumps(results, indent=1, default=float) + "\n")
    plot(out / "compare.png", sigs, f"{args.scenario}, {args.gains} gains: six sliding-mode speed controllers (lockstep)")
    if not args.no_recording:
        from viz.multi import write_comparison

        cols = ("t", "k", "w_ref", "w", "iq_ref", "i_q", "T_L", "e", "s")
        write_comparison(out / "comparison.rrd",
                         {n: {c: s[c] for c in cols if c in s} for n, s in sigs.items()},
                         title=f"{args.scenario}: controller comparison")  # fmt: skip
    print(md)
    print(
        f"\nwritten: {out}/metrics.md, metrics.json, compare.png"
        + ("" if args.no_recording else ", comparison.rrd")
    )


if __name__ == "__main__":
    main()
