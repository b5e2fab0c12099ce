"""A small full `pmsm-hil bench` (every stage, few draws and trials, short runs): its report's
sections and files, the held-out split stated and disjoint, the Pareto fronts and intervals in
results.json and in their PNGs, and report.html as a reader's browser shows it (Debian's headless
Chromium through its chromedriver: every figure loaded, every table there)."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import pytest

from tests.conftest import cli

CHROMIUM, DRIVER = shutil.which("chromium"), shutil.which("chromedriver")


@pytest.fixture(scope="module")
def bench(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("bench") / "full"
    p = cli("bench", "--controllers", "conventional,fractional,super_twisting", "--duration", "0.3", "--reps", "2",
            "--population", "4", "--generations", "2", "--no-recording", "--out", str(out), "--quiet", timeout=900)  # fmt: skip
    assert p.returncode == 0, p.stderr
    return out


def test_every_section_is_generated_and_the_split_is_disjoint(bench):
    md = (bench / "report.md").read_text()
    for heading in ("## Summary", "## Assumptions and readings", "## Why our numbers differ", "## Findings",
                    "## The paper's claims, computed", "## Held-out evaluation", "## Trade-offs",
                    "### What the laws' i_q* is made of", "## Robustness", "## Experiments", "### FOSMC memory",
                    "## Cost per step"):
        assert heading in md, heading
    data = json.loads((bench / "results.json").read_text())
    st = data["study"]
    assert data["schema"] == "pmsm-hil/bench/2"
    assert st["split"]["disjoint"] and st["training"] == ["paper_nodist", "paper_dist"]
    assert {h["name"] for h in st["heldout_scenarios"]} == {s.split("/")[0] for s in st["split"]["heldout"]}
    assert len(data["heldout_runs"]) == 5 * 2 * 2 * 3  # scenarios × draws × gain sets × laws
    iae = [a for a in st["heldout_summary"] if a["metric"] == "full_run.IAE_rpm"]
    assert iae and all(c["lo"] <= c["mean"] <= c["hi"] for a in iae for c in a["laws"].values())
    assert {f["controller"] for f in st["pareto"]} == {"conventional", "fractional", "super_twisting"}
    assert all(f["front"] and len(f["anchors"]) == 2 for f in st["pareto"])
    assert {"units_rpm", "eso_off", "eso_bw", "memory", "robustness"} <= set(data["experiments"])
    rob = data["experiments"]["robustness"]
    assert len(rob) == 5 * 3 * 2 * 3 and all(r["command"].startswith("pmsm-hil run ") for r in rob)
    assert all(r["share.linear"] + r["share.switching"] + r["share.nonlinear"] + r["share.fractional"]
               == pytest.approx(1.0) for r in data["runs"] if "share.linear" in r)  # fmt: skip
    for png in ("pareto.png", "fosmc_memory.png", "heldout_full_run_IAE_rpm.png", "sliding_paper_dist.png",
                "robustness.png"):
        assert (bench / png).stat().st_size > 10_000, png


@pytest.mark.skipif(CHROMIUM is None and not os.environ.get("CI"), reason="Debian's chromium is not installed here")
def test_report_html_renders_in_headless_chromium_with_every_figure_and_table(bench):
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    assert CHROMIUM and DRIVER, "CI installs Debian's chromium and chromium-driver (.ci/run)"
    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--no-first-run",
              "--disable-background-networking", "--disable-component-update", "--disable-sync",
              f"--user-data-dir={bench / 'chromium-profile'}"):  # fmt: skip
        opts.add_argument(a)
    driver = webdriver.Chrome(service=Service(executable_path=DRIVER), options=opts)
    try:
        driver.get((bench / "report.html").as_uri())
        imgs = driver.execute_script(
            "return Array.from(document.images).map(i => [i.alt, i.complete, i.naturalWidth, i.naturalHeight]);")
        tables = driver.execute_script("return document.querySelectorAll('table').length;")
        heads = driver.execute_script("return Array.from(document.querySelectorAll('h2')).map(h => h.textContent);")
    finally:
        driver.quit()
    md = (bench / "report.md").read_text()
    assert len(imgs) == md.count("![") >= 15
    assert all(ok and w > 300 and h > 200 for _, ok, w, h in imgs), [i for i in imgs if not (i[1] and i[2] > 300)]
    n_tables = sum(1 for block in md.split("\n\n") if block.lstrip().startswith("|") and "\n|---" in block)
    assert tables == n_tables > 20
    assert "Summary: which law is better, at what, and how sure" in heads and "Held-out evaluation" in heads
