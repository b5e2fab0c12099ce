"""Open a run's recording in Rerun's native viewer (``pmsm-hil view RUN_DIR``).

    python -m viz.view RUN_DIR|RECORDING.rrd

Without a display ($DISPLAY / $WAYLAND_DISPLAY unset) it prints the command to run where there is
one and returns 2.
"""

from __future__ import annotations

import os
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

__all__ = ["find_recording", "view", "viewer_command"]


def find_recording(run_dir: str | Path) -> Path:
    """``RUN_DIR/recording.rrd`` (or `run_dir` itself if it is an .rrd file). FileNotFoundError if absent."""
    p = Path(run_dir)
    rrd = p if p.suffix == ".rrd" else p / "recording.rrd"
    if not rrd.is_file():
        raise FileNotFoundError(f"no recording at {rrd}")
    return rrd.resolve()


def viewer_command(rrd: str | Path) -> list[str]:
    """The command that opens `rrd` in the viewer (the venv's `rerun` if it is not on PATH)."""
    exe = shutil.which("rerun") or str(Path(sys.executable).with_name("rerun"))
    return [exe, str(rrd)]


def view(run_dir: str | Path) -> int:
    """Open the recording of `run_dir`; returns the viewer's exit code, 2 (bad input) if there is no
    recording or no display."""
    try:
        rrd = find_recording(run_dir)
    except FileNotFoundError as exc:
        print(f"view: {exc}", file=sys.stderr)
        return 2
    cmd = viewer_command(rrd)
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        print(f"view: no display ($DISPLAY is not set); open it on a machine with one:  {shlex.join(cmd)}",
              file=sys.stderr)
        return 2
    return subprocess.call(cmd)


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``python -m viz.view``."""
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1:
        print("usage: python -m viz.view RUN_DIR|RECORDING.rrd", file=sys.stderr)
        return 2
    return view(args[0])


if __name__ == "__main__":
    sys.exit(main())
