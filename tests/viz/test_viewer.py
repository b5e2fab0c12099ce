"""Open a recording made by the real pipeline in Rerun's native viewer, headless, and screenshot it.

Uses ../shared/tools/rerun-screenshot.sh (Xvfb + Mesa, installed from apt on first use). Set
VIZ_SCREENSHOT_OUT=/some/file.png to keep the picture.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import synth
from conftest import REPO, popen_py

from telemetry.ring import TelemetryRing

SCRIPT = REPO.parent / "shared" / "tools" / "rerun-screenshot.sh"
ANSI = re.compile(r"\x1b\[[0-9;]*m")


@pytest.mark.viewer
@pytest.mark.skipif(not SCRIPT.is_file(), reason=f"screenshot tool not found at {SCRIPT}")
def test_recording_opens_in_the_native_viewer(new_ring_name, tmp_path: Path) -> None:
    n = 5000  # 0.5 s: enough to see every plot, quick to render in software
    plant, ctrl = new_ring_name("plant"), new_ring_name("ctrl")
    rings = [TelemetryRing.create(plant, synth.PLANT_COLUMNS, n),
             TelemetryRing.create(ctrl, synth.CTRL_COLUMNS, n)]
    run = tmp_path / "run"
    try:
        viz = popen_py("-m", "viz.process", "--run-dir", str(run), "--ring", plant, "--ring", ctrl,
                       "--title", "synthetic run")
        for name, kind in ((plant, "plant"), (ctrl, "ctrl")):
            w = subprocess.run([sys.executable, "tests/viz/synth.py", "--ring", name, "--kind", kind,
                                "--rows", str(n), "--close"], cwd=REPO, capture_output=True, text=True)
            assert w.returncode == 0, w.stderr
        _, err = viz.communicate(timeout=60)
        assert viz.returncode == 0, err
    finally:
        for r in rings:
            r.unlink()
            r.close()
    png = tmp_path / "viewer.png"
    # The tool runs `rerun` from PATH. Put a wrapper first that adds `--port auto`: otherwise, when
    # another viewer (another session on this machine) holds port 9876, the CLI hands the file to
    # that viewer and takes no screenshot.
    wrap = tmp_path / "bin"
    wrap.mkdir()
    real = Path(sys.executable).parent / "rerun"
    (wrap / "rerun").write_text(f'#!/bin/sh\nexec "{real}" --port auto "$@"\n')
    (wrap / "rerun").chmod(0o755)
    env = dict(os.environ, PATH=f"{wrap}{os.pathsep}{os.environ.get('PATH', '')}")
    shot = subprocess.run(["bash", str(SCRIPT), str(run / "recording.rrd"), str(png), "1000x600"], env=env,
                          capture_output=True, text=True, timeout=300)
    log = ANSI.sub("", Path(f"{png}.log").read_text(errors="replace")) if Path(f"{png}.log").exists() else ""
    assert shot.returncode == 0, shot.stderr + log[-2000:]
    errors = [x for x in log.splitlines() if re.search(r"\bERROR\b|panicked", x)]
    assert not errors, "\n".join(errors)
    assert png.is_file() and png.stat().st_size > 10_000
    import matplotlib.image as mpimg

    img = mpimg.imread(png)
    assert img.shape[0] > 400 and img.shape[1] > 700
    assert float(np.std(img[..., :3])) > 0.02  # not a blank window
    keep = os.environ.get("VIZ_SCREENSHOT_OUT")
    if keep:
        shutil.copy(png, keep)
