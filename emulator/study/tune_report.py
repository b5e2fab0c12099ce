"""What a tune writes: gains.yaml (loadable with ``--gains``), study.json, report.md and its PNGs
(the cost of every trial with the best so far, the parameters' importances, the tuned response
against the start's and the paper's)."""

from __future__ import annotations

import math
import re
import time
from pathlib import Path
from typing import Any

from emulator.analysis.timing_stats import json_safe
from emulator.study.cost import TERMS
from emulator.study.space import Dim
from emulator.study.tune_data import Reference, TuneOptions, TuneResult, storage_url
from firmware_model.laws import RPM_PER_RAD_S

TUNE_LINE = re.compile(r"^tune (\w+): ")


def tune_line(result: TuneResult, opts: TuneOptions) -> str:
    """The gains file's header line of one controller: its command and its figures."""
    return (f"tune {opts.controller}: {opts.command} -> cost {result.best.cost:.4g} "
            f"(start {result.start.cost:.4g}, paper {result.paper.cost:.4g})")  # fmt: skip


def header_lines(opts: TuneOptions) -> list[str]:
    import optuna

    return [
        f"Gains found by pmsm-hil tune (Optuna {optuna.__version__}, sampler {opts.sampler}, lockstep runs on Dask) on",
        f"{', '.join(Path(s).stem for s in opts.scenarios)}, minimising the cost {opts.cost.name!r}:",
        f"  {opts.cost.describe()}",
        "(emulator/study/cost.py). Each controller's command and its cost beside the start's and the paper's:",
    ]


def write_gains(result: TuneResult, opts: TuneOptions, path: Path) -> Path:
    from firmware_model import write_gains_file

    lines = [*header_lines(opts), tune_line(result, opts)]
    return write_gains_file(path, {opts.controller: result.best.gains}, "\n".join(lines))


def check_merge_into(path: Path) -> None:
    """Refuse, before the first trial, a ``--merge-into`` file the tune could not merge into: a
    folder that does not exist or cannot be written, a file that is not a gains file. Raises
    ValueError with the line for the user."""
    import os

    from firmware_model.gain_sets import read_gains_file
    from firmware_model.laws import validate_params

    parent = path.absolute().parent
    if not parent.is_dir():
        raise ValueError(f"--merge-into {path}: the folder {parent} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ValueError(f"--merge-into {path}: the folder {parent} is not writable")
    if path.exists():
        if not path.is_file():
            raise ValueError(f"--merge-into {path}: not a regular file")
        try:
            for name, m in read_gains_file(path).items():
                validate_params(name, {k: v for k, v in m.items() if k != "base"})
        except (ValueError, OSError) as exc:
            raise ValueError(f"--merge-into {path}: not a gains file this tune can merge into ({exc})") from None


def merge_gains(result: TuneResult, opts: TuneOptions, path: Path) -> Path:
    """Put the tuned controller into the gains file ``path`` (made if missing): its mapping and
    its header line replaced, the other controllers and their lines kept."""
    from firmware_model import write_gains_file
    from firmware_model.gain_sets import read_gains_file
    from firmware_model.laws import validate_params

    sets: dict[str, dict[str, Any]] = {}
    tune_lines: dict[str, str] = {}
    if path.exists():
        for name, m in read_gains_file(path).items():
            sets[name] = validate_params(name, {k: v for k, v in m.items() if k != "base"})
        for raw in path.read_text(encoding="utf-8").splitlines():
            text = raw.removeprefix("#").strip()
            m = TUNE_LINE.match(text)
            if raw.startswith("#") and m:
                tune_lines[m.group(1)] = text
    sets[opts.controller] = result.best.gains
    tune_lines[opts.controller] = tune_line(result, opts)
    from firmware_model.laws import CONTROLLER_NAMES

    ordered = [tune_lines[n] for n in CONTROLLER_NAMES if n in tune_lines]
    return write_gains_file(path, sets, "\n".join([*header_lines(opts), *ordered]))


def _fig_cost(study: Any, result: TuneResult, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from optuna.trial import TrialState

    done = [t for t in study.get_trials(deepcopy=False) if t.state == TrialState.COMPLETE]
    xs = [t.number for t in done]
    ys = [t.value for t in done]
    best, run = [], math.inf
    for y in ys:
        run = min(run, y)
        best.append(run)
    fig, ax = plt.subplots(figsize=(8, 4.5), dpi=110)
    ax.scatter(xs, ys, s=10, color="0.55", label="trial")
    ax.step(xs, best, where="post", color="C0", lw=2, label="best so far")
    if result.start.gains != result.paper.gains:
        ax.axhline(result.start.cost, color="C1", ls="--", label=f"start ({result.start.cost:.3g})")
    ax.axhline(result.paper.cost, color="C3", ls=":", label=f"paper{' = start' if result.start.gains == result.paper.gains else ''} ({result.paper.cost:.3g})")
    ax.set_yscale("log")
    ax.set_xlabel("trial")
    ax.set_ylabel("cost")
    ax.set_title("cost per trial")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def importances(study: Any) -> dict[str, float]:
    """Each searched parameter's importance to the cost (Optuna's PED-ANOVA: no extra library)."""
    import optuna
    from optuna.importance import PedAnovaImportanceEvaluator

    done = [t for t in study.get_trials(deepcopy=False) if t.state == optuna.trial.TrialState.COMPLETE]
    if len(done) < 4:
        return {}
    try:
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return dict(optuna.importance.get_param_importances(study, evaluator=PedAnovaImportanceEvaluator()))
    except (ValueError, RuntimeError, ZeroDivisionError):
        return {}


def _fig_importance(imp: dict[str, float], path: Path) -> Path | None:
    if not imp:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(imp)[::-1]
    fig, ax = plt.subplots(figsize=(7, 0.4 * len(names) + 1.2), dpi=110)
    ax.barh(names, [imp[n] for n in names], color="C0")
    ax.set_xlabel("importance to the cost (PED-ANOVA)")
    ax.set_title("which gains matter")
    ax.grid(True, axis="x", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def _fig_response(result: TuneResult, opts: TuneOptions, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    same = result.start.gains == result.paper.gains  # the default start: one line for both
    refs = [(result.paper, "C3", ":"), *([] if same else [(result.start, "C1", "--")]), (result.best, "C0", "-")]
    n = len(opts.scenarios)
    fig, axes = plt.subplots(2, n, figsize=(6.5 * n, 6.5), dpi=110, squeeze=False, sharex="col")
    for j, scen in enumerate(opts.scenarios):
        name = Path(scen).stem
        for ref, color, ls in refs:
            sig = ref.signals[j]
            label = f"{'paper = start' if same and ref is result.paper else ref.label} (cost {ref.cost:.3g})"
            axes[0][j].plot(sig["t"], sig["w"] * RPM_PER_RAD_S, color=color, ls=ls, lw=1.2, label=label)
            axes[1][j].plot(sig["t"], sig["iq_ref"], color=color, ls=ls, lw=1.0, label=label)
        sig = result.best.signals[j]
        axes[0][j].plot(sig["t"], sig["w_ref"] * RPM_PER_RAD_S, color="k", lw=0.8, alpha=0.6, label="reference")
        axes[0][j].set_title(f"{name}: speed")
        axes[0][j].set_ylabel("ω [r/min]")
        axes[1][j].set_title(f"{name}: iq*")
        axes[1][j].set_ylabel("iq* [A]")
        axes[1][j].set_xlabel("t [s]")
        for ax in axes[:, j]:
            ax.grid(True, alpha=0.3)
        axes[0][j].legend(loc="lower right", fontsize=8)
    fig.suptitle(f"{opts.controller}: the tuned gains against the start's and the paper's")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def _ref_json(ref: Reference) -> dict[str, Any]:
    return {"label": ref.label, "gains": ref.gains, "cost": ref.cost, "terms": ref.terms,
            "scenarios": [{k: row.get(k) for k in ("scenario", "full_run.ISE_rpm", "full_run.IAE_rpm",
                           "overshoot_pct", "iq_tv_steady_A_per_s", "iq_at_limit_s", "in_band")}
                          for row in ref.rows]}  # fmt: skip


def study_json(result: TuneResult, study: Any, opts: TuneOptions, space: list[Dim]) -> dict[str, Any]:
    trials = [
        {"number": t.number, "state": t.state.name, "cost": t.value, "params": t.params,
         **{k: t.user_attrs[k] for k in ("terms", "diverged", "scenarios", "pruned_because") if k in t.user_attrs}}
        for t in study.get_trials(deepcopy=False)
    ]  # fmt: skip
    return json_safe({
        "command": opts.command,
        "settings": study.user_attrs.get("settings"),
        "space": [{"name": d.name, "lo": d.lo, "hi": d.hi, "log": d.log} for d in space],
        "engine": result.where,
        "best_trial": result.best_trial,
        "best": _ref_json(result.best),
        "start": _ref_json(result.start),
        "paper": _ref_json(result.paper),
        "trials": trials,
    })


def _terms_table(refs: list[Reference], opts: TuneOptions) -> list[str]:
    used = [t for t, w in opts.cost.weights.items() if w]
    lines = ["| gains | cost | " + " | ".join(f"{t}" for t in used) + " |",
             "|---|---:|" + "---:|" * len(used)]  # fmt: skip
    for r in refs:
        lines.append(f"| {r.label} | {r.cost:.4g} | " + " | ".join(f"{r.terms.get(t, math.nan):.4g}" for t in used) + " |")
    lines.append("")
    lines.append("Terms (weighted, summed over the scenarios): " + "; ".join(f"**{t}** = {TERMS[t]}" for t in used) + ".")
    return lines


def _metrics_table(refs: list[Reference], opts: TuneOptions) -> list[str]:
    cols = [("full_run.ISE_rpm", "ISE (r/min)²·s", "{:.1f}"), ("full_run.IAE_rpm", "IAE r/min·s", "{:.3f}"),
            ("overshoot_pct", "overshoot %", "{:.2f}"), ("load_step1.dip_rpm", "load dip r/min", "{:.1f}"),
            ("iq_tv_steady_A_per_s", "steady TV iq* A/s", "{:.3g}"), ("iq_at_limit_s", "at ±Imax s", "{:.4f}"),
            ("in_band", "holds ±2 %", "{}")]  # fmt: skip
    lines = ["| scenario | gains | " + " | ".join(c[1] for c in cols) + " |", "|---|---|" + "---:|" * len(cols)]
    for j, scen in enumerate(opts.scenarios):
        for r in refs:
            row = r.rows[j]
            cells = []
            for key, _, fmt in cols:
                v = row.get(key)
                cells.append("–" if v is None else fmt.format(v))
            lines.append(f"| {Path(scen).stem} | {r.label} | " + " | ".join(cells) + " |")
    return lines


def _gains_table(refs: list[Reference], space: list[Dim]) -> list[str]:
    from emulator.analysis.numbers import sig as fmt_num

    searched = {d.name: d for d in space}
    names = list(refs[0].gains)
    lines = ["| parameter | searched over | " + " | ".join(r.label for r in refs) + " |",
             "|---|---|" + "---:|" * len(refs)]  # fmt: skip
    for n in names:
        d = searched.get(n)
        over = f"[{d.lo:.3g}, {d.hi:.3g}]{' log' if d.log else ''}" if d else "fixed (start's)"
        vals = [fmt_num(r.gains[n]) if isinstance(r.gains[n], float) else str(r.gains[n]) for r in refs]
        lines.append(f"| {n} | {over} | " + " | ".join(vals) + " |")
    return lines


def write_outputs(result: TuneResult, study: Any, opts: TuneOptions, space: list[Dim]) -> None:
    """gains.yaml, study.json, report.md and the figures into ``opts.out``."""
    from optuna.trial import TrialState

    from emulator.run.runfolder import write_json

    out = opts.out
    write_gains(result, opts, out / "gains.yaml")
    write_json(out / "study.json", study_json(result, study, opts, space))
    imp = importances(study)
    figs = [_fig_cost(study, result, out / "cost_per_trial.png"), _fig_importance(imp, out / "importances.png"),
            _fig_response(result, opts, out / "response.png")]  # fmt: skip
    refs = [result.paper, result.start, result.best]
    trials = study.get_trials(deepcopy=False)
    reasons: dict[str, int] = {}
    for t in trials:
        if t.state == TrialState.PRUNED:
            for r in t.user_attrs.get("pruned_because", []):
                key = re.sub(r"\(.*\)", "", r).strip()
                reasons[key] = reasons.get(key, 0) + 1
    md = [
        f"# pmsm-hil tune: {opts.controller}",
        "",
        f"Generated {time.strftime('%Y-%m-%d %H:%M:%S %Z')} by `{opts.command}`, on {result.where}.",
        f"{result.trials} trials ({result.pruned} pruned for breaking a stated design condition), "
        f"{opts.sampler} sampler, batches of {opts.batch}, seed {opts.seed}; the study is in `{storage_url(opts)}`.",
        "",
        f"**Best: trial {result.best_trial}, cost {result.best.cost:.4g}** against the start "
        f"({Path(opts.start).stem if '/' in opts.start else opts.start}) {result.start.cost:.4g} and the paper's "
        f"table {result.paper.cost:.4g}. `gains.yaml` holds it (`pmsm-hil run … --gains {out / 'gains.yaml'}`).",
        "",
        f"Cost `{opts.cost.name}`: {opts.cost.describe()}.",
        "",
        *_terms_table(refs, opts),
        "",
        "## The runs",
        "",
        *_metrics_table(refs, opts),
        "",
        "## The gains",
        "",
        *_gains_table(refs, space),
        "",
    ]
    if reasons:
        md += ["Pruned trials, by the condition they broke: " + "; ".join(f"{k}: {v}" for k, v in reasons.items()) + ".", ""]
    if imp:
        md += ["Importance of each searched parameter (PED-ANOVA): " + ", ".join(f"{k} {v:.2f}" for k, v in imp.items()) + ".", ""]
    md += ["## Figures", ""] + [f"![{p.stem}]({p.name})" for p in figs if p is not None] + [""]
    (out / "report.md").write_text("\n".join(md), encoding="utf-8")
