"""The ``pmsm-hil`` console script: the command line, interruptible from its first instruction.

Loading the command line takes a few hundred milliseconds (numpy, pydantic, the firmware's
tables). A Ctrl-C, SIGTERM or SIGHUP in that time would print a KeyboardInterrupt traceback from
the middle of an import; here it ends the command at once with one line and status 130 (nothing
has been started or written yet). Once :mod:`emulator.cli` is loaded, its own handling takes over:
its verbs clean up after themselves and then exit 130 the same way. What this cannot cover is the
interpreter's own start-up before this module's first line (~10 ms: site-packages, codecs).
"""

import _signal  # the C module: ``signal`` would first load enum, a few milliseconds of its own
import os
import sys

EXIT_INTERRUPTED = 130  # emulator.runtime.exit_status.EXIT_INTERRUPTED (not imported: this module loads first)


def _before_loaded(_signum: int, _frame: object) -> None:
    os.write(2, b"pmsm-hil: interrupted\n")
    os._exit(EXIT_INTERRUPTED)


def main() -> int:
    """Install the early handlers, load the command line, hand over to it."""
    early = (_signal.SIGINT, _signal.SIGTERM, _signal.SIGHUP)
    previous = {s: _signal.signal(s, _before_loaded) for s in early}
    from emulator.cli import main as cli_main

    for s, h in previous.items():
        _signal.signal(s, h)
    return cli_main()


if __name__ == "__main__":
    sys.exit(main())
