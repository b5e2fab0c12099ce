"""Every exit status of the project's processes, in one table.

The command's statuses (``pmsm-hil`` and its verbs; the README's status table; a run's verdict in
emulator/run/verdict.py) and a node process's own (emulator/runtime/runner.py), which the host
reads from its children and never passes on as the command's.
"""

from __future__ import annotations

EXIT_COMPLETED = 0  # every tick ran, nothing went wrong (a node: it ran to its end or was stopped)
EXIT_FAULTS = 1  # every tick ran, with a fault beyond its threshold
EXIT_BAD_INPUT = 2  # bad input: one line, nothing written, nothing run
EXIT_FAILED = 3  # a node died or stopped before the last tick
EXIT_OUTPUT = 4  # the output folder could not be made or written whole
EXIT_HOST_LOST = 5  # a node process whose host vanished (its status only, never the command's)
EXIT_INTERRUPTED = 130  # Ctrl-C, SIGTERM or SIGHUP (128 + SIGINT, as a shell reports it)
