"""Reader process for the ring tests: attach, poll read_since until closed and drained, save rows.

    python tests/viz/ring_reader.py RING OUT.npy [--sleep-ms 0] [--start-delay-s 0]

Prints "attached", then one JSON line: {"rows": n, "lost": m, "reads": r, "closed": true, "cursor": c}.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from telemetry.ring import TelemetryRing


def main() -> int:
    name, out = sys.argv[1], sys.argv[2]
    sleep_s = float(sys.argv[sys.argv.index("--sleep-ms") + 1]) / 1e3 if "--sleep-ms" in sys.argv else 0.0
    if "--start-delay-s" in sys.argv:
        time.sleep(float(sys.argv[sys.argv.index("--start-delay-s") + 1]))
    ring = TelemetryRing.attach(name)
    print("attached", flush=True)
    cursor, lost, reads, parts = 0, 0, 0, []
    while True:
        closed = ring.closed
        cursor, rows, n_lost = ring.read_since(cursor)
        reads += 1
        lost += n_lost
        if len(rows):
            parts.append(rows)
        if closed and cursor == ring.count:
            break
        if sleep_s:
            time.sleep(sleep_s)
    allrows = np.concatenate(parts) if parts else np.empty((0, ring.ncols))
    np.save(out, allrows)
    print(json.dumps({"rows": len(allrows), "lost": lost, "reads": reads, "closed": ring.closed,
                      "cursor": cursor}))
    ring.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
