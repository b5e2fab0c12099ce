"""A Dask cluster started by hand (``dask scheduler`` and two ``dask worker`` processes) runs a
tune and a sweep through ``--scheduler`` with the results of the embedded LocalCluster."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from tests.conftest import cli

pytestmark = pytest.mark.slow

TUNE = ("tune", "integral", "--params", "lam,k", "--scenarios", "paper_nodist", "--duration", "0.12",
        "--trials", "6", "--batch", "3", "--seed", "2", "--quiet")  # fmt: skip
SWEEP = ("sweep", "paper_dist", "--controllers", "adaptive,terminal", "--vary", "motor.R=0.6:1.4:2",
         "--duration", "0.25", "--quiet")  # fmt: skip


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    d = tmp_path_factory.mktemp("dask")
    file = d / "scheduler.json"
    dask = Path(sys.executable).with_name("dask")
    common = {"cwd": d, "stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
    procs = [subprocess.Popen([str(dask), "scheduler", "--scheduler-file", str(file), "--port", "0",
                               "--no-dashboard", "--host", "127.0.0.1"], **common)]  # fmt: skip
    try:
        t0 = time.monotonic()
        while not file.exists() and time.monotonic() - t0 < 60:
            time.sleep(0.1)
        assert file.exists(), "dask scheduler did not start"
        for _ in range(2):
            procs.append(subprocess.Popen([str(dask), "worker", "--scheduler-file", str(file), "--nthreads", "1",
                                           "--no-dashboard", "--nworkers", "1"], **common))  # fmt: skip
        address = json.loads(file.read_text())["address"]
        from distributed import Client

        with Client(address, timeout=30) as c:
            c.wait_for_workers(2, timeout=60)
        yield address
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            try:
                p.wait(20)
            except subprocess.TimeoutExpired:
                p.kill()


def test_a_tune_on_the_cluster_equals_the_local_one(cluster, tmp_path):
    local, remote = tmp_path / "local", tmp_path / "remote"
    assert cli(*TUNE, "--workers", "2", "--out", str(local), timeout=300).returncode == 0
    p = cli(*TUNE, "--scheduler", cluster, "--out", str(remote), timeout=300)
    assert p.returncode == 0, p.stderr
    assert f"the Dask cluster at {cluster}" in p.stdout
    assert (local / "gains.yaml").read_bytes() == (remote / "gains.yaml").read_bytes()
    trials = [json.loads((x / "study.json").read_text())["trials"] for x in (local, remote)]
    assert [(t["params"], t["cost"]) for t in trials[0]] == [(t["params"], t["cost"]) for t in trials[1]]


def test_a_sweep_on_the_cluster_equals_the_local_one(cluster, tmp_path):
    local, remote = tmp_path / "local", tmp_path / "remote"
    assert cli(*SWEEP, "--workers", "2", "--out", str(local), timeout=300).returncode == 0
    p = cli(*SWEEP, "--scheduler", cluster, "--out", str(remote), timeout=300)
    assert p.returncode == 0, p.stderr
    a, b = (pq.read_table(x / "results.parquet").drop_columns(["command"]).to_pylist() for x in (local, remote))
    assert a == b and len(a) == 4

