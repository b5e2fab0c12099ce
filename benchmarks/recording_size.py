"""Recording size and viz CPU time of two checkouts, side by side on the same 5 s run.

    .venv/bin/python benchmarks/recording_size.py --before /work/old [--runs 3] [--duration 5]

Runs ``pmsm-hil run paper_dist --duration D`` alternately from the checkout at ``--before`` (with
this venv, its own code first on PYTHONPATH) and from this checkout, `--runs` times each. Per run it
reads recording.rrd and signals.parquet sizes and the viz process's CPU time (``cpu_s`` of its
``viz: done`` line in viz.log, imports included); it prints each run, then the medians and the
ratios after/before. Make a ``--before`` checkout with ``git worktree add /work/old <rev>``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parents[1]


def one_run(tree: Path, duration: float, out: Path) -> dict[str, float]:
    """One run of paper_dist from the checkout `tree`; its sizes [bytes] and the viz CPU [s]."""
    env = dict(os.environ, PYTHONPATH=str(tree))
    cmd = [sys.executable, "-c", "import sys; from emulator.cli import main; sys.exit(main())",
           "run", "paper_dist", "--duration", str(duration), "--out", str(out), "--quiet"]
    subprocess.run(cmd, cwd=tree, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=False)
    run_dir = max(out.iterdir(), key=lambda p: p.stat().st_mtime)
    done = next(line for line in (run_dir / "viz.log").read_text().splitlines() if line.startswith("viz: done "))
    stats = json.loads(done[len("viz: done "):])
    return {"rrd": (run_dir / "recording.rrd").stat().st_size, "parquet": (run_dir / "signals.parquet").stat().st_size,
            "viz_cpu_s": float(stats["cpu_s"])}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--before", type=Path, required=True, help="checkout of the code to compare against")
    ap.add_argument("--runs", type=int, default=3, help="runs per checkout (default 3)")
    ap.add_argument("--duration", type=float, default=5.0, help="run length [s] (default 5)")
    args = ap.parse_args()
    if not (args.before / "emulator" / "cli.py").is_file():
        raise SystemExit(f"--before {args.before}: not a pmsm-hil checkout (no emulator/cli.py)")
    trees = {"before": args.before.resolve(), "after": HERE}
    res: dict[str, list[dict[str, float]]] = {"before": [], "after": []}
    print(f"{'run':>3} {'code':>6} {'rrd MB':>8} {'parquet MB':>11} {'rrd/parquet':>12} {'viz CPU s':>10}")
    with tempfile.TemporaryDirectory(prefix="recsize-") as tmp:
        for i in range(args.runs):
            for name, tree in trees.items():
                r = one_run(tree, args.duration, Path(tmp) / f"{name}{i}")
                res[name].append(r)
                print(f"{i:>3} {name:>6} {r['rrd'] / 1e6:8.2f} {r['parquet'] / 1e6:11.2f} "
                      f"{r['rrd'] / r['parquet']:12.2f} {r['viz_cpu_s']:10.2f}", flush=True)
    med = {n: {k: statistics.median(r[k] for r in rs) for k in ("rrd", "parquet", "viz_cpu_s")} for n, rs in res.items()}
    for n, m in med.items():
        print(f"median {n:>6}: recording {m['rrd'] / 1e6:.2f} MB = {m['rrd'] / m['parquet']:.2f}x signals.parquet, "
              f"viz CPU {m['viz_cpu_s']:.2f} s ({m['viz_cpu_s'] / args.duration:.3f} s per run second)")
    print(f"after/before: recording {med['after']['rrd'] / med['before']['rrd']:.3f}x, "
          f"viz CPU {med['after']['viz_cpu_s'] / med['before']['viz_cpu_s']:.3f}x")


if __name__ == "__main__":
    main()
