"""Bad input of every kind gets one line naming the file and field, exit status 2 (bad input) or
4 (the output path), no traceback, and nothing written — for `check` and `run` alike."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest

from emulator.cli import main

PAPER = "paper_dist"


def _files(tmp_path):
    deep = tmp_path / "deep.yaml"
    deep.write_text("x: " + "[" * 5000 + "]" * 5000 + "\n")
    return {
        "deep": deep,
        "dup": _write(tmp_path / "dup.yaml", "duration: 1\nduration: 3000\n"),
        "dup_nested": _write(tmp_path / "dup2.yaml", "motor:\n  R: 1\n  R: 2\n"),
        "bool_number": _write(tmp_path / "rbool.yaml", "motor:\n  R: true\n"),
        "float_int": _write(tmp_path / "pfloat.yaml", "motor:\n  p: 4.0\n"),
        "long_name": _write(tmp_path / "name.yaml", "name: " + "n" * 5000 + "\n"),
        "unsorted_ref": _write(tmp_path / "uns.yaml", "reference:\n  steps:\n    - {t: 0.5, rpm: 1}\n    - {t: 0.1, rpm: 2}\n"),
        "empty_ref": _write(tmp_path / "er.yaml", "reference:\n  steps: []\n"),
        "empty": _write(tmp_path / "empty.yaml", ""),
        "big": _write(tmp_path / "big.yaml", "description: |\n" + ("  " + "y" * 100 + "\n") * 11000),  # 1.1 MB
        "not_utf8": _write_bytes(tmp_path / "bin.yaml", b"name: \xff\xfe\n"),
        "alias_bomb": _write(tmp_path / "bomb.yaml", ALIAS_BOMB),
    }  # fmt: skip


# 9 levels of 9 aliases each: 9^9 = 387 million strings once expanded, in 331 bytes
ALIAS_BOMB = 'a: &a ["x","x","x","x","x","x","x","x","x"]\n' + "".join(
    f"{n}: &{n} [{','.join([f'*{prev}'] * 9)}]\n" for prev, n in zip("abcdefg", "bcdefgh", strict=True)
) + "name: [*h,*h,*h,*h,*h,*h,*h,*h,*h]\n"
FLOW_BOMB = "{" + ", ".join(ALIAS_BOMB.splitlines()) + "}"  # one line, for --set


def _write(p, text):
    p.write_text(text)
    return p


def _write_bytes(p, data):
    p.write_bytes(data)
    return p


FILE_CASES = {
    "deep": "nested deeper than",
    "dup": "key 'duration' given twice",
    "dup_nested": "key 'R' given twice",
    "bool_number": "motor.R: Input should be a valid number",
    "float_int": "motor.p: Input should be a valid integer",
    "long_name": "name: String should have at most 64 characters",
    "unsorted_ref": "reference.steps: steps must be in increasing time order",
    "empty_ref": "reference.steps: List should have at least 1 item",
    "empty": "the file is empty",
    "big": "a scenario file is at most",
    "not_utf8": "not UTF-8 text",
    "alias_bomb": "aliases expand to more than",
}
SET_CASES = {
    "drive.i_max=500": "drive.i_max: Input should be less than or equal to 100",
    "motor.J=1e-9": "motor.J: χ = 3·p·ψf/(2·J)",
    "controller.eso.bandwidth=0.5": "controller.eso.bandwidth: Input should be greater than or equal to 1",
    "duration=[1,": "not valid YAML",
    "motor={R: 1, R: 2}": "key 'R' given twice",
    "duration=0.0005": "a run is at least 10",
    "controller.gains.k1=true": "must be a finite number",
    "controller.gains=" + FLOW_BOMB: "aliases expand to more than",
    "controller.gains.k1=1" + "0" * 400: "k1' of controller 'super_twisting' must be a finite number",  # OverflowError
    "motor.R=1e-300": "motor.R: Input should be greater than or equal to 0.0001",  # 1 − e^(−R·Ts/L) = 0: ZeroDivisionError
    "motor.L=1e-7": "the electrical time constant L/R = 1.11e-07 s is too short",  # RK4 unstable on −R/L
    "reference.steps=[{t: .inf, rpm: 100}]": "reference.steps[0].t: Input should be a finite number",
}


def _one_line_refusal(capsys, argv, expect_rc, expect_text, out_dir=None) -> str:
    """The one line printed; asserts the status, the text and that ``out_dir`` holds nothing."""
    rc = main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == expect_rc, err
    assert len(err) == 1 and expect_text in err[0], err
    if out_dir is not None:
        assert not out_dir.exists() or not any(out_dir.iterdir()), "something was written"
    return err[0]


@pytest.mark.parametrize("case", sorted(FILE_CASES))
@pytest.mark.parametrize("cmd", ["check", "run"])
def test_a_bad_scenario_file_is_refused_in_one_line(tmp_path, capsys, case, cmd):
    path = _files(tmp_path)[case]
    out = tmp_path / "runs"
    argv = [cmd, str(path)] + (["--lockstep", "--viz", "off", "--out", str(out)] if cmd == "run" else [])
    line = _one_line_refusal(capsys, argv, 2, FILE_CASES[case], out if cmd == "run" else None)
    assert str(path) in line  # the line names the file


@pytest.mark.parametrize("override", sorted(SET_CASES))
@pytest.mark.parametrize("cmd", ["check", "run"])
def test_a_value_the_firmware_would_refuse_is_refused_by_the_schema(tmp_path, capsys, override, cmd):
    out = tmp_path / "runs"
    argv = [cmd, PAPER, "--set", override] + (["--lockstep", "--viz", "off", "--out", str(out)] if cmd == "run" else [])
    line = _one_line_refusal(capsys, argv, 2, SET_CASES[override], out if cmd == "run" else None)
    assert "paper_dist.yaml" in line or line.startswith("pmsm-hil: --set")  # the file, or the flag


def test_a_device_is_not_read(capsys):
    _one_line_refusal(capsys, ["check", "/dev/zero"], 2, "not a regular file")


def test_complexity_needs_steps(capsys):
    _one_line_refusal(capsys, ["complexity", "--steps", "0"], 2, "--steps 0: must be at least 10")


@pytest.mark.parametrize("where", ["file", "proc", "readonly"])
def test_an_output_path_that_cannot_hold_a_run_folder_is_status_4(tmp_path, capsys, where):
    if where == "file":
        out = tmp_path / "a-file"
        out.write_text("x")
        text = "is a file, not a folder"
    elif where == "proc":
        out, text = "/proc/pmsm-hil-runs", "cannot make the run folder there"
    else:
        if os.geteuid() != 0:
            pytest.skip("mounting a read-only tmpfs needs root")
        out = tmp_path / "ro"
        out.mkdir()
        subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1m,ro", "tmpfs", str(out)], check=True)
        text = "Read-only file system"
    try:
        _one_line_refusal(capsys, ["run", PAPER, "--lockstep", "--viz", "off", "--out", str(out)], 4, text)
    finally:
        if where == "readonly":
            subprocess.run(["umount", str(out)], check=False)


@pytest.mark.parametrize("duration", ["0.001", "0.02"])
def test_the_shortest_real_time_runs_complete(tmp_path, duration):
    """A run shorter than the start-up rehearsal: the rehearsal is bounded by the run's length."""
    import json

    from tests.pair.test_pair import channel, run_cli

    # ten ticks: two late commands are 20 % of the run, a fault the verdict may fail; the point
    # here is that the run completes, every tick of it
    rc, out, run_dir = run_cli(tmp_path, PAPER, "--duration", duration, "--viz", "off", "--channel", channel(),
                               "--interface", "unixcan", "--fail-on-faults", "never")  # fmt: skip
    assert rc == 0, out
    verdict = json.loads((run_dir / "timing.json").read_text())["verdict"]
    assert verdict["status"] in ("completed", "completed-with-faults"), verdict
    assert json.loads((run_dir / "timing.json").read_text())["ticks"] == round(float(duration) / 1e-4)


def test_a_full_disk_stops_cleanly_with_what_fits_and_nothing_in_dev_shm(tmp_path):
    """A 3 MB output disk for a 3 s real-time run with its recording (~40 MB): status 4, one line
    naming what was not written, the small files written and readable, no partial file, and
    nothing of the run left in /dev/shm."""
    import json
    import sys

    from tests.pair.test_pair import REPO, channel

    if os.geteuid() != 0:
        pytest.skip("mounting a small tmpfs needs root")
    disk = tmp_path / "disk"
    disk.mkdir()
    subprocess.run(["mount", "-t", "tmpfs", "-o", "size=3m", "tmpfs", str(disk)], check=True)
    try:
        p = subprocess.Popen([sys.executable, "-m", "emulator.cli", "run", PAPER, "--duration", "3", "--viz", "save",
                              "--channel", channel(), "--interface", "unixcan", "--out", str(disk), "--quiet"],
                             cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
        _out, err = p.communicate(timeout=300)
        assert p.returncode == 4, err
        line = err.strip().splitlines()[-1]
        assert "incomplete" in line and "No space left on device" in line and "recording.rrd" in line
        (run_dir,) = list(disk.iterdir())
        written = {f.name for f in run_dir.iterdir()}
        assert written & {"timing.json", "metrics.json", "faults.json"}, written  # the small files fit
        for name in written & {"timing.json", "metrics.json", "faults.json"}:
            json.loads((run_dir / name).read_text())  # and each is whole, not cut off
        for name in {"signals.parquet", "bus.blf", "timing.json", "summary.md"} - written:
            assert name in line  # what is missing is named
        assert "recording.rrd" not in {f.name for f in run_dir.iterdir()}  # no partial recording
        assert not [s for s in Path("/dev/shm").iterdir() if s.name.startswith(f"pmsmhil-{p.pid}-")]
    finally:
        subprocess.run(["umount", str(disk)], check=False)


def test_run_does_not_read_a_device_either(tmp_path, capsys):
    _one_line_refusal(capsys, ["run", "/dev/zero", "--lockstep", "--out", str(tmp_path / "runs")], 2,
                      "not a regular file", tmp_path / "runs")  # fmt: skip


@pytest.fixture(scope="module")
def a_run_folder(tmp_path_factory):
    out = tmp_path_factory.mktemp("rf") / "runs"
    assert main(["run", PAPER, "--lockstep", "--viz", "off", "--duration", "0.01", "--out", str(out), "--quiet"]) == 0
    (run_dir,) = out.iterdir()
    return run_dir


@pytest.mark.parametrize("damage, text", [
    ("empty", "cannot be read as Parquet"),
    ("truncated", "cannot be read as Parquet"),
    ("columnless", "lacks the columns k, late"),
    ("rowless", "holds no ticks"),
    ("missing", "not a run folder (no signals.parquet)"),
    ("last_rows_cut", "holds 50 ticks, but timing.json says the run had 100"),  # replayed "bit-exact" over 50
    ("rows_shuffled", "its ticks are not 0, 1, … in order"),
    ("fifo", "not a regular file"),  # the replay hung reading it
])  # fmt: skip
def test_replay_of_a_damaged_run_folder_is_refused_in_one_line(tmp_path, capsys, a_run_folder, damage, text):
    import shutil

    import pyarrow as pa
    import pyarrow.parquet as pq

    run_dir = tmp_path / "run"
    shutil.copytree(a_run_folder, run_dir)
    sig = run_dir / "signals.parquet"
    if damage == "empty":
        sig.write_bytes(b"")
    elif damage == "truncated":
        sig.write_bytes(sig.read_bytes()[:4000])
    elif damage == "columnless":
        pq.write_table(pa.table({"x": [1, 2]}), sig)
    elif damage == "rowless":
        pq.write_table(pq.read_table(sig).slice(0, 0), sig)
    elif damage == "last_rows_cut":
        pq.write_table(pq.read_table(sig).slice(0, 50), sig)
    elif damage == "rows_shuffled":
        t = pq.read_table(sig)
        pq.write_table(pa.concat_tables([t.slice(50), t.slice(0, 50)]), sig)
    elif damage == "fifo":
        sig.unlink()
        os.mkfifo(sig)
    else:
        sig.unlink()
    _one_line_refusal(capsys, ["replay", str(run_dir)], 2, text)


@pytest.mark.parametrize(("args", "text"), [
    (["--set", "realtime.cpu=99"], "realtime.cpu: CPU 99 is not one this process may run on"),
    (["--interface", "virtual"], "python-can's virtual bus does not cross processes"),
    (["--interface", "unixcan", "--channel", "c" * 300], "must be 1-64 characters"),
])  # fmt: skip
def test_a_real_time_run_refuses_a_cpu_it_cannot_use_and_a_bus_that_cannot_cross_processes(tmp_path, capsys, args, text):
    """Refused at once, before anything is written (a CPU that is not there was ignored; the
    virtual bus waited out the 120 s start-up limit and blamed the machine)."""
    out = tmp_path / "runs"
    _one_line_refusal(capsys, ["run", PAPER, *args, "--viz", "off", "--out", str(out)], 2, text, out)


def test_a_run_whose_telemetry_would_not_fit_in_memory_is_refused(tmp_path, capsys, monkeypatch):
    """The rings are sized for the whole run: a run they would not fit is refused before anything
    is made (a 3600 s run took ~21 GB of /dev/shm on a 24 GB machine). The estimate is checked
    against the segments a run really makes (their sizes in /dev/shm), and the machine's memory
    is stood in for by 1 GB, so the test means the same everywhere."""
    import secrets

    from emulator.run import orchestrator
    from emulator.run.scenario import load_scenario

    sc = load_scenario(PAPER, {"duration": 1.0})
    opts = orchestrator.RunOptions()
    tag = f"pmsmhil-{os.getpid()}-{secrets.token_hex(3)}"
    shared = orchestrator._Shared.create(tag, sc, orchestrator._controller_columns(sc, opts))
    try:
        made = sum(f.stat().st_size for f in Path("/dev/shm").glob(f"{tag}-*"))
    finally:
        shared.close()
    assert made == pytest.approx(orchestrator.shared_bytes(sc, opts), rel=0.01)  # ~5.9 MB a second
    monkeypatch.setattr(orchestrator, "_available_bytes", lambda: 10**9)
    out = tmp_path / "runs"
    _one_line_refusal(capsys, ["run", PAPER, "--lockstep", "--set", "duration=600", "--viz", "off", "--out", str(out)],
                      2, "of shared memory; this machine has 1 GB available", out)  # fmt: skip
