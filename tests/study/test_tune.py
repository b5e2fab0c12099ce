"""``pmsm-hil tune`` as a real command: reproducible with any number of workers, resumable after a
kill, its gains loadable, its bad input refused in one line with nothing written."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.conftest import REPO, assert_refused, cli

SMALL = ("tune", "conventional", "--params", "eps,k", "--scenarios", "paper_nodist", "--duration", "0.15",
         "--trials", "9", "--batch", "4", "--seed", "5", "--quiet")  # fmt: skip


def _trials(out: Path) -> list[tuple]:
    data = json.loads((out / "study.json").read_text())
    return [(t["number"], t["state"], t["cost"], tuple(sorted(t["params"].items()))) for t in data["trials"]]


@pytest.fixture(scope="module")
def one_worker(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("tune1") / "out"
    p = cli(*SMALL, "--workers", "1", "--out", str(out), timeout=300)
    assert p.returncode == 0, p.stderr
    return out


def test_the_same_seed_gives_the_same_study_with_one_and_two_workers(one_worker, tmp_path):
    out2 = tmp_path / "out2"
    p = cli(*SMALL, "--workers", "2", "--out", str(out2), timeout=300)
    assert p.returncode == 0, p.stderr
    assert (one_worker / "gains.yaml").read_bytes() == (out2 / "gains.yaml").read_bytes()
    assert _trials(one_worker) == _trials(out2)
    assert len(_trials(out2)) == 9
    # and another seed gives another study: the seed is what decides
    out3 = tmp_path / "out3"
    p = cli(*[a if a != "5" else "6" for a in SMALL], "--workers", "2", "--out", str(out3), timeout=300)
    assert p.returncode == 0, p.stderr
    assert _trials(out3)[1:] != _trials(out2)[1:]


def test_the_best_is_the_least_cost_and_beats_the_paper(one_worker):
    data = json.loads((one_worker / "study.json").read_text())
    done = [t for t in data["trials"] if t["state"] == "COMPLETE"]
    best = min(done, key=lambda t: t["cost"])
    assert data["best_trial"] == best["number"] and data["best"]["cost"] == pytest.approx(best["cost"])
    assert data["best"]["cost"] <= data["start"]["cost"] and data["best"]["cost"] < data["paper"]["cost"]
    assert data["start"]["gains"] == data["paper"]["gains"]  # the default start is the paper's table
    # trial 0 is the start set itself (eps and k are inside their search ranges)
    assert done[0]["number"] == 0 and done[0]["cost"] == pytest.approx(data["start"]["cost"])
    for f in ("report.md", "cost_per_trial.png", "response.png", "study.db"):
        assert (one_worker / f).stat().st_size > 0, f


def test_the_gains_file_loads_with_gains_and_names_its_command(one_worker):
    text = (one_worker / "gains.yaml").read_text()
    assert "# tune conventional: pmsm-hil tune conventional --trials 9 --seed 5" in text
    p = cli("check", "paper_nodist", "--controller", "conventional", "--gains", str(one_worker / "gains.yaml"))
    assert p.returncode == 0, p.stderr
    best = json.loads((one_worker / "study.json").read_text())["best"]["gains"]
    assert f"{best['k']:.6g}"[:5] in p.stdout


def _children(pid: int) -> set[int]:
    kids: set[int] = set()
    for task in Path(f"/proc/{pid}/task").iterdir():
        try:
            kids |= {int(x) for x in (task / "children").read_text().split()}
        except OSError:
            pass
    return kids


def _finished(db: Path) -> int:
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    try:
        s = optuna.load_study(study_name="pmsm-hil-tune-conventional", storage=f"sqlite:///{db}")
    except Exception:  # not made yet
        return 0
    return sum(1 for t in s.get_trials(deepcopy=False) if t.state.is_finished())


def test_a_killed_tune_resumes_to_the_uninterrupted_result(one_worker, tmp_path):
    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "emulator.cli", *SMALL, "--workers", "2", "--out", str(out)]
    proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 240
    while _finished(out / "study.db") < 3 and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert proc.poll() is None, "the tune ended before it could be killed"
    workers = _children(proc.pid)
    proc.send_signal(signal.SIGKILL)
    proc.wait(10)
    killed_at = _finished(out / "study.db")
    assert 3 <= killed_at < 9
    assert not (out / "gains.yaml").exists()
    # its worker processes die with it (a zombie is dead: where PID 1 does not reap, it stays one)
    def alive(pid: int) -> bool:
        try:
            return b"zombie" not in Path(f"/proc/{pid}/status").read_bytes().lower()
        except OSError:
            return False

    t0 = time.monotonic()
    while any(alive(w) for w in workers) and time.monotonic() - t0 < 20:
        time.sleep(0.1)
    left = [w for w in workers if alive(w)]
    for w in left:
        os.kill(w, signal.SIGKILL)
    assert not left, f"worker processes outlived the killed tune: {left}"
    p = cli(*SMALL, "--workers", "2", "--out", str(out), timeout=300)
    assert p.returncode == 0, p.stderr
    assert (out / "gains.yaml").read_bytes() == (one_worker / "gains.yaml").read_bytes()
    assert _trials(out) == _trials(one_worker)


def test_a_study_resumed_with_other_settings_is_refused(one_worker, tmp_path):
    import shutil

    out = tmp_path / "copy"
    shutil.copytree(one_worker, out)
    before = sorted(p.name for p in out.iterdir())
    p = cli(*[a if a != "5" else "7" for a in SMALL], "--out", str(out))
    assert p.returncode == 2 and "other settings" in p.stderr and "seed" in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1
    assert sorted(x.name for x in out.iterdir()) == before


@pytest.mark.parametrize("extra, word", [
    (("--cost", "COSTFILE"), "unknown term 'wobble'"),
    (("--scheduler", "tcp://127.0.0.1:9"), "cannot reach the Dask scheduler"),
    (("--scheduler", "nonsense"), "expected an address"),
    (("--storage", "sqlite:////nonexistent-dir/x.db"), "does not exist"),
    (("--storage", "nosuchdb://x/y"), "cannot open the study storage"),
    (("--params", "eps,lam"), "not a searchable parameter"),
    (("--start", "/nonexistent/gains.yaml"), "nor a gains file"),
    (("--trials", "0"), "--trials"),
    (("--fix", "wobble=1"), "not a parameter of conventional"),
    (("--fix", "a=7"), "outside"),
    (("--scenarios", "nope"), "no such scenario"),
])  # fmt: skip
def test_bad_input_is_one_line_and_writes_nothing(tmp_path, extra, word):
    cost = tmp_path / "cost.yaml"
    cost.write_text("weights: {iae: 1, wobble: 2}\n")
    extra = tuple(str(cost) if a == "COSTFILE" else a for a in extra)
    out = tmp_path / "out"
    args = list(SMALL)
    for flag in ("--params", "--scenarios", "--trials"):
        if flag in extra and flag in args:
            i = args.index(flag)
            del args[i : i + 2]
    p = cli(*args, *extra, "--out", str(out), timeout=120)
    assert_refused(p, word, out)


def test_a_journal_storage_holds_the_study_optuna_reads(tmp_path):
    import optuna

    journal = tmp_path / "study.log"
    p = cli("tune", "conventional", "--params", "eps", "--scenarios", "paper_nodist", "--duration", "0.1",
            "--trials", "3", "--batch", "2", "--workers", "1", "--quiet", "--storage", f"journal:{journal}",
            "--out", str(tmp_path / "out"), timeout=300)  # fmt: skip
    assert p.returncode == 0, p.stderr
    assert not (tmp_path / "out" / "study.db").exists()
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    study = optuna.load_study(study_name="pmsm-hil-tune-conventional",
                              storage=JournalStorage(JournalFileBackend(str(journal))))  # fmt: skip
    data = json.loads((tmp_path / "out" / "study.json").read_text())
    assert [t.value for t in study.trials] == [t["cost"] for t in data["trials"]]


def test_a_tune_killed_within_an_ask_finishes_that_ask(one_worker, tmp_path):
    """A kill between the creation of a trial and its parameters (inside Optuna's ask) leaves a
    RUNNING trial without them: the resume completes that ask as it would have gone."""
    import optuna

    out = tmp_path / "cut"
    short = [a if a != "9" else "5" for a in SMALL]  # trials 0 and 1–4: two whole batches
    assert cli(*short, "--workers", "1", "--out", str(out), timeout=300).returncode == 0
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.load_study(study_name="pmsm-hil-tune-conventional", storage=f"sqlite:///{out / 'study.db'}")
    study._storage.create_new_trial(study._study_id)  # trial 5, created, killed before its parameters
    p = cli(*SMALL, "--workers", "1", "--out", str(out), timeout=300)
    assert p.returncode == 0, p.stderr
    assert _trials(out) == _trials(one_worker)
    assert (out / "gains.yaml").read_bytes() == (one_worker / "gains.yaml").read_bytes()


def test_one_trial_is_the_start_itself(tmp_path):
    """--trials 1: the study's only trial is the start (enqueued), and the best is its cost (a
    study of one trial ended in Optuna's "Record does not exist")."""
    out = tmp_path / "out"
    p = cli("tune", "conventional", "--params", "eps,k", "--scenarios", "paper_nodist", "--duration", "0.05",
            "--trials", "1", "--workers", "1", "--quiet", "--out", str(out), timeout=300)  # fmt: skip
    assert p.returncode == 0, p.stderr
    (trial,) = _trials(out)
    assert trial[0] == 0 and trial[1] == "COMPLETE"
    data = json.loads((out / "study.json").read_text())
    assert trial[2] == pytest.approx(data["start"]["cost"])


def test_an_empty_storage_is_refused(tmp_path):
    out = tmp_path / "out"
    assert_refused(cli("tune", "conventional", "--storage", "", "--out", str(out)), "--storage ''", out)
