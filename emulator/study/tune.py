"""``pmsm-hil tune``: a law's gains tuned for a stated cost, on Optuna, its runs on Dask.

The study is asked and told in fixed-size batches in trial order by this one process; only the
lockstep runs go to the workers. Each ask uses a sampler seeded from (seed, trial number), and a
trial's cost depends on its gains alone (lockstep is deterministic), so the same seed gives the
same study with any number of workers or machines. The study lives in Optuna's storage (an
SQLite file in the output folder by default): a tune that is killed resumes from it, finishing the
batch it was in with the same asks, and reaches the result an uninterrupted tune reaches.

Trial 0 is the start gains (clamped into the search space). A trial whose gains break a design
condition the paper states (firmware_model.laws.reaching_problems) is pruned without a run, the
condition kept in its user attributes.
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import warnings
from pathlib import Path
from typing import Any

from emulator.analysis.timing_stats import json_safe
from emulator.study.jobs import RunJob, run_job
from emulator.study.space import Dim, distributions, gains_of, infeasible, search_space, searchable
from emulator.study.tune_data import Reference, TuneOptions, TuneResult, storage_url

SAMPLERS = ("cmaes", "tpe", "random")
STUDY_PREFIX = "pmsm-hil-tune"


class TuneError(Exception):
    """Bad input to a tune (storage, settings, start gains); ``str()`` is one line."""


# ----------------------------------------------------------------------------------------------
# storage and study


def open_storage(url: str) -> Any:
    """Optuna storage for ``url``: ``sqlite:///…`` or another SQLAlchemy RDB URL, or
    ``journal:PATH`` / a path ending in .log (Optuna's journal file). Raises TuneError."""
    import optuna
    from optuna.storages import JournalStorage, RDBStorage
    from optuna.storages.journal import JournalFileBackend

    try:
        if url.startswith("journal:") or url.endswith((".log", ".journal")):
            path = Path(url.removeprefix("journal:")).expanduser()
            if not path.parent.is_dir():
                raise TuneError(f"--storage {url}: the folder {path.parent} does not exist")
            check_storage_file(url, path, journal=True)
            return JournalStorage(JournalFileBackend(str(path)))
        if url.startswith("sqlite:///"):
            path = Path(url.removeprefix("sqlite:///"))
            if not path.parent.is_dir():
                raise TuneError(f"--storage {url}: the folder {path.parent} does not exist")
            check_storage_file(url, path, journal=False)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return RDBStorage(url, engine_kwargs={"connect_args": {"timeout": 30}} if url.startswith("sqlite") else {})
    except TuneError:
        raise
    except (optuna.exceptions.StorageInternalError, ImportError, ValueError, OSError) as exc:
        raise TuneError(f"--storage {url}: cannot open the study storage ({_first_line(exc)})") from None
    except Exception as exc:  # SQLAlchemy's own errors (bad URL, no server, no driver, a full disk)
        if "disk is full" in str(exc):  # SQLite's SQLITE_FULL: the output contract's, not bad input
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), url.removeprefix("sqlite:///")) from None
        raise TuneError(f"--storage {url}: cannot open the study storage ({type(exc).__name__}: {_first_line(exc)})") from None


OPTUNA_TABLES = frozenset({"studies", "trials", "version_info"})  # what every Optuna RDB storage holds


def check_storage_file(url: str, path: Path, *, journal: bool) -> None:
    """Refuse, without writing to it, a storage file that is not Optuna's: a journal whose first
    line is not a journal record, a file that is not an SQLite database, or an SQLite database
    without Optuna's tables (another program's). A missing or empty file is a new storage."""
    if not path.exists():
        return
    if not path.is_file():
        raise TuneError(f"--storage {url}: {path} is not a regular file")
    if path.stat().st_size == 0:
        return
    kept = "it is left untouched; name a new file or an Optuna storage"
    if journal:
        with path.open("rb") as f:
            first = f.readline(1 << 20)
        try:
            ok = "op_code" in json.loads(first)
        except (ValueError, TypeError, UnicodeDecodeError):
            ok = False
        if not ok:
            raise TuneError(f"--storage {url}: {path} is not an Optuna journal (its first line is no journal record); {kept}")
        return
    import sqlite3

    try:
        con = sqlite3.connect(f"{path.resolve().as_uri()}?mode=ro", uri=True)
        try:
            tables = {r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
        finally:
            con.close()
    except sqlite3.Error as exc:
        raise TuneError(f"--storage {url}: {path} is not an SQLite database ({exc}); {kept}") from None
    if tables and not tables >= OPTUNA_TABLES:
        shown = ", ".join(sorted(tables)[:5]) + (", …" if len(tables) > 5 else "")
        raise TuneError(f"--storage {url}: {path} is another program's SQLite database (tables {shown}), "
                        f"not an Optuna storage; {kept}")  # fmt: skip


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0][:200] if text else type(exc).__name__


def settings_of(opts: TuneOptions, space: list[Dim], start: dict[str, Any]) -> dict[str, Any]:
    """What decides a study's trials; a resumed study must have been made with the same."""
    return {
        "controller": opts.controller,
        "scenarios": [_scenario_key(s) for s in opts.scenarios],
        "duration": opts.duration,
        "cost": opts.cost.as_dict() | {"source": ""},
        "seed": opts.seed,
        "sampler": opts.sampler,
        "batch": opts.batch,
        "space": [[d.name, d.lo, d.hi, d.log] for d in space],
        "start": {k: v for k, v in start.items()},
    }


def _scenario_key(path: str) -> dict[str, str]:
    import hashlib

    p = Path(path)
    return {"name": p.stem, "sha256": hashlib.sha256(p.read_bytes()).hexdigest()[:16]}


def fix_gains(controller: str, start: dict[str, Any], fix: dict[str, Any]) -> dict[str, Any]:
    """The start gains with the ``--fix`` parameters set (they are not searched). Raises TuneError."""
    from firmware_model.laws import law_params, validate_params

    spec = law_params(controller)
    bad = [k for k in fix if k not in spec]
    if bad:
        raise TuneError(f"--fix {bad[0]}: not a parameter of {controller}; allowed: {', '.join(spec)}")
    try:
        return validate_params(controller, {**start, **fix})
    except ValueError as exc:
        raise TuneError(f"--fix: {exc}") from None


def make_sampler(kind: str, seed: int, space: list[Dim], x0: dict[str, float], batch: int) -> Any:
    import optuna

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if kind == "cmaes":
            return optuna.samplers.CmaEsSampler(x0=x0, seed=seed, n_startup_trials=0, popsize=max(2, batch),
                                                warn_independent_sampling=False)  # fmt: skip
        if kind == "tpe":
            return optuna.samplers.TPESampler(seed=seed, n_startup_trials=min(10, 2 * batch), multivariate=True,
                                              warn_independent_sampling=False)  # fmt: skip
        return optuna.samplers.RandomSampler(seed=seed)


def trial_seed(seed: int, number: int) -> int:
    """The sampler seed of trial ``number``: a function of the tune's seed and the trial alone."""
    return (seed * 1_000_003 + number * 7919) % (2**31 - 1)


def batch_end(number: int, batch: int, total: int) -> int:
    """One past the last trial of the batch that holds trial ``number``: trial 0 (the start) is a
    batch of its own, then trials 1…B, B+1…2B, … (cut at ``total``)."""
    if number == 0:
        return min(1, total)
    return min(total, 1 + ((number - 1) // batch + 1) * batch)


# ----------------------------------------------------------------------------------------------
# evaluation


def jobs_for(opts: TuneOptions, gains: dict[str, Any], label: str, signals: bool = False) -> list[RunJob]:
    ov: dict[str, Any] = {"controller.name": opts.controller, "controller.gains": dict(gains)}
    if opts.duration is not None:
        ov["duration"] = opts.duration
    return [RunJob(s, dict(ov), label, signals) for s in opts.scenarios]


def reference(opts: TuneOptions, label: str, gains: dict[str, Any], results: list[dict]) -> Reference:
    rows = [r["metrics"] for r in results]
    cost, terms, _ = opts.cost.of_runs(rows)
    return Reference(label, gains, cost, terms, rows, [r["signals"] for r in results if r["signals"] is not None])


def _trial_attrs(opts: TuneOptions, rows: list[dict]) -> dict[str, Any]:
    cost, terms, diverged = opts.cost.of_runs(rows)
    keep = ("full_run.ISE_rpm", "full_run.IAE_rpm", "overshoot_pct", "iq_tv_steady_A_per_s", "iq_at_limit_s",
            "load_step1.dip_rpm", "in_band")  # fmt: skip
    per = {Path(s).stem: {k: row.get(k) for k in keep} for s, row in zip(opts.scenarios, rows, strict=True)}
    return {"cost": cost, "terms": terms, "diverged": diverged, "scenarios": per}


# ----------------------------------------------------------------------------------------------
# the tune


def tune(opts: TuneOptions) -> TuneResult:
    """Run (or resume) the tune and write its output folder. Raises TuneError for bad input,
    EngineError for an engine that cannot be reached; KeyboardInterrupt leaves the storage
    resumable."""
    import optuna

    from emulator.study.engine import open_engine
    from firmware_model import GainsError, gain_set

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    try:
        start_gains = gain_set(opts.start)[opts.controller]
    except (GainsError, KeyError) as exc:
        raise TuneError(f"--start {opts.start}: {exc if isinstance(exc, GainsError) else f'has no gains for {opts.controller}'}") from None
    start_gains = fix_gains(opts.controller, start_gains, opts.fix)
    paper_gains = gain_set("paper")[opts.controller]
    try:
        names = list(opts.params) or [n for n in searchable(opts.controller) if n not in opts.fix]
        space = search_space(opts.controller, names, keep=(paper_gains, start_gains))
    except ValueError as exc:
        raise TuneError(str(exc)) from None
    dists = distributions(space)
    x0 = {d.name: d.clamp(start_gains[d.name]) for d in space}
    settings = settings_of(opts, space, start_gains)

    claim = claim_storage(storage_url(opts))
    try:
        with open_engine(opts.workers, opts.scheduler) as engine:  # reached before anything is written
            result, study = _tune_on(engine, opts, space, dists, x0, settings, start_gains, paper_gains)
    finally:
        claim.release()
    from emulator.study.tune_report import write_outputs

    write_outputs(result, study, opts, space)
    return result


def claim_storage(url: str) -> Any:
    """One tune per study storage at a time (canbus/claim.py's lock, named after the storage): a
    second tune on it would interleave its trials with the first's and change what a seed gives.
    Raises TuneError naming the holder."""
    from canbus.claim import Claim, ClaimBusyError, PrivateFolderError

    try:
        return Claim("study", url, f"--storage {url}: another pmsm-hil tune (pid {{pid}}) is running this study; one tune "
                     "per storage at a time: wait for it, or give this one its own --out or --storage")  # fmt: skip
    except (ClaimBusyError, PrivateFolderError) as exc:
        raise TuneError(str(exc)) from None


def _tune_on(engine: Any, opts: TuneOptions, space: list[Dim], dists: dict, x0: dict[str, float],
             settings: dict[str, Any], start_gains: dict[str, Any], paper_gains: dict[str, Any]) -> tuple[TuneResult, Any]:  # fmt: skip
    """The tune's references and trials on ``engine``, once its storage is claimed: (result, study)."""
    import optuna
    from tqdm import tqdm

    study = _open_study(opts, space, x0, settings)
    refs = engine.run(run_job, jobs_for(opts, start_gains, "start", True) + jobs_for(opts, paper_gains, "paper", True))
    n_sc = len(opts.scenarios)
    start = reference(opts, "start", start_gains, refs[:n_sc])
    paper = reference(opts, "paper", paper_gains, refs[n_sc:])
    if not study.trials:
        study.enqueue_trial(x0)
    done = sum(1 for t in study.get_trials(deepcopy=False) if t.state.is_finished())
    bar = tqdm(total=opts.trials, initial=min(done, opts.trials), desc=f"tune {opts.controller}", unit="trial",
               disable=not opts.progress, leave=False)  # fmt: skip
    try:
        _run_batches(study, opts, engine, space, dists, x0, start_gains, bar)
    finally:
        bar.close()
    best_t = study.best_trial
    best_gains = gains_of(opts.controller, start_gains, best_t.params)
    best = reference(opts, "tuned", best_gains, engine.run(run_job, jobs_for(opts, best_gains, "tuned", True)))
    trials = study.get_trials(deepcopy=False)
    pruned = sum(1 for t in trials if t.state == optuna.trial.TrialState.PRUNED)
    return TuneResult(opts.out, best, start, paper, best_t.number, len(trials), pruned, engine.where), study


def _open_study(opts: TuneOptions, space: list[Dim], x0: dict[str, float], settings: dict[str, Any]) -> Any:
    """The study in its storage, made or loaded; one made with other settings is refused. The
    output folder is removed again when it was made here and the storage cannot be opened."""
    import optuna

    made_out = not opts.out.exists()
    opts.out.mkdir(parents=True, exist_ok=True)
    study_name = f"{STUDY_PREFIX}-{opts.controller}"
    try:
        storage = open_storage(storage_url(opts))
        study = optuna.create_study(storage=storage, study_name=study_name, direction="minimize", load_if_exists=True,
                                    sampler=make_sampler(opts.sampler, opts.seed, space, x0, opts.batch))  # fmt: skip
        want = json.loads(json.dumps(settings))
        stored = study.user_attrs.get("settings")
        if stored is None:
            study.set_user_attr("settings", want)
        elif stored != want:
            differ = [k for k in want if want[k] != stored.get(k)]
            raise TuneError(f"{storage_url(opts)}: study {study_name!r} was made with other settings "
                            f"({', '.join(differ)} differ); resume it with its own, or use another --out/--storage")  # fmt: skip
    except TuneError:
        if made_out:
            shutil.rmtree(opts.out, ignore_errors=True)
        raise
    return study


def _run_batches(study: Any, opts: TuneOptions, engine: Any, space: list[Dim], dists: dict, x0: dict,
                 start_gains: dict[str, Any], bar: Any) -> None:  # fmt: skip
    """Ask, evaluate and tell batch after batch until ``opts.trials`` trials are finished."""
    from optuna.trial import Trial, TrialState

    def prune_if_infeasible(frozen_or_trial: Any, params: dict[str, float]) -> bool:
        try:
            probs = infeasible(opts.controller, gains_of(opts.controller, start_gains, params))
        except ValueError as exc:  # a cross-parameter rule of the law (adaptive: omega_r <= H)
            probs = [str(exc)]
        if probs:
            trial = frozen_or_trial if isinstance(frozen_or_trial, Trial) else Trial(study, frozen_or_trial._trial_id)
            trial.set_user_attr("pruned_because", probs)
            study.tell(trial, state=TrialState.PRUNED)
            bar.update()
        return bool(probs)

    # a killed tune: a trial asked but not told. One killed within its ask (created, not all its
    # parameters set) finishes that ask with the sampler of its number, on the same stored trials
    # (the later ones of its batch were not asked yet); infeasible ones are pruned, as they were asked
    for t in sorted(study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)), key=lambda t: t.number):
        if set(t.params) != set(dists):
            study.sampler = make_sampler(opts.sampler, trial_seed(opts.seed, t.number), space, x0, opts.batch)
            trial = Trial(study, t._trial_id)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                for name, d in dists.items():
                    trial.suggest_float(name, d.low, d.high, log=d.log)
        frozen = study._storage.get_trial(t._trial_id)
        prune_if_infeasible(frozen, frozen.params)
    while True:
        trials = study.get_trials(deepcopy=False)
        running = [(t.number, t._trial_id, t.params) for t in trials if t.state == TrialState.RUNNING]
        n = len(trials)
        waiting = any(t.state == TrialState.WAITING for t in trials)  # the start, enqueued, not yet asked
        if n >= opts.trials and not running and not waiting:
            return
        end = batch_end(n - 1, opts.batch, opts.trials) if n else 1  # the batch of the last trial asked
        if end <= n:  # it is fully asked: the next batch
            end = batch_end(n, opts.batch, opts.trials)
        if waiting and end <= n:  # --trials 1: the start is the only trial; its ask takes the enqueued one
            end = n + 1
        batch = list(running)
        while n < end:  # the asks of this batch, each with the sampler of its trial number
            study.sampler = make_sampler(opts.sampler, trial_seed(opts.seed, n), space, x0, opts.batch)
            with warnings.catch_warnings():  # cmaes divides by zero on a one-dimensional space, harmlessly
                warnings.simplefilter("ignore", RuntimeWarning)
                trial = study.ask(dists)
            if not prune_if_infeasible(trial, trial.params):
                batch.append((trial.number, trial._trial_id, trial.params))
            n += 1
        if not batch:
            continue
        jobs = [j for _, _, p in batch for j in jobs_for(opts, gains_of(opts.controller, start_gains, p), "trial")]
        results = engine.run(run_job, jobs)
        k = len(opts.scenarios)
        for idx in sorted(range(len(batch)), key=lambda i: batch[i][0]):  # told in trial order
            trial_id = batch[idx][1]
            rows = [r["metrics"] for r in results[idx * k : (idx + 1) * k]]
            attrs = _trial_attrs(opts, rows)
            trial = Trial(study, trial_id)
            for key, value in attrs.items():
                if key != "cost":
                    trial.set_user_attr(key, json_safe(value))
            study.tell(trial, attrs["cost"])
            bar.update()
