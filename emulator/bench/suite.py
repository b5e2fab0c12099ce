"""The benchmark's held-out scenarios: what the tuner never saw, with seeded Monte-Carlo draws.

The shipped ``tuned`` set is tuned on the training scenarios its gains file names (the paper's
two cases, paper_nodist and paper_dist). Every law and gain set is then judged on *held-out*
scenarios — other step sizes, a ramp, the reversed load, a 1 ms control period — each repeated
over seeded draws of a plant the firmware was not designed for (J, R, L, ψf drawn uniformly in
the stated ranges around the nominal motor, the firmware kept at the nominal design through
``controller.motor``) with speed and current sensor noise. Draw r of a scenario uses the same
plant and noise for every law (common random numbers), so differences between laws are not
differences between draws.

Disjointness is checked on content, not names: the signature of a scenario is the hash of its
resolved plant, drive, reference, load, sensors and period (the controller left out), and no
held-out draw may share one with a training scenario.
"""

from __future__ import annotations

import hashlib
import json
import random
from dataclasses import dataclass, field
from typing import Any

#: The ranges of the plant mismatch, as factors of the nominal value (uniform draws).
MISMATCH: dict[str, tuple[float, float]] = {
    "motor.J": (0.7, 1.5),
    "motor.R": (0.8, 1.3),
    "motor.L": (0.8, 1.2),
    "motor.psi_f": (0.9, 1.05),
}
#: The sensor noise of every held-out draw (Gaussian σ): about 0.5 r/min and 20 mA.
NOISE: dict[str, float] = {"sensors.speed_noise_std": 0.05, "sensors.current_noise_std": 0.02}


@dataclass(frozen=True)
class HeldOut:
    """One held-out scenario: a shipped scenario with overrides (dotted keys)."""

    name: str
    description: str
    base: str
    overrides: dict[str, Any] = field(default_factory=dict)


HELDOUT: tuple[HeldOut, ...] = (
    HeldOut("step_300rpm", "0 → 300 r/min step, 0.6 N·m from 0.2 s to 0.5 s", "paper_dist",
            {"reference.steps": [{"t": 0.0, "rpm": 300.0}], "duration": 0.7,
             "load.steps": [{"t": 0.2, "torque": 0.6}, {"t": 0.5, "torque": 0.0}]}),
    HeldOut("step_1500rpm", "0 → 1500 r/min step, 1.2 N·m from 0.2 s to 0.5 s", "paper_dist",
            {"reference.steps": [{"t": 0.0, "rpm": 1500.0}], "duration": 0.7,
             "load.steps": [{"t": 0.2, "torque": 1.2}, {"t": 0.5, "torque": 0.0}]}),
    HeldOut("ramp_700rpm", "0 → 700 r/min as a 2000 rad/s² ramp (37 ms), 1.2 N·m from 0.2 s to 0.5 s",
            "paper_dist", {"reference.rate": 2000.0, "duration": 0.7,
                           "load.steps": [{"t": 0.2, "torque": 1.2}, {"t": 0.5, "torque": 0.0}]}),
    HeldOut("reversed_load", "700 r/min step, +1.2 N·m from 0.2 s, −1.2 N·m from 0.6 s (paper_dist_reversed)",
            "paper_dist_reversed", {"duration": 0.8}),
    HeldOut("period_1ms", "paper_dist at a 1 ms control period (the ESO at 300 rad/s, as speed_loop_1ms)",
            "paper_dist", {"control_period": 1e-3, "controller.eso.bandwidth": 300.0, "duration": 0.8}),
)  # fmt: skip


def draw(seed: int, scenario: str, rep: int, nominal: dict[str, float]) -> dict[str, Any]:
    """The overrides of Monte-Carlo draw ``rep`` of a held-out scenario: the mismatched plant, the
    firmware pinned to the ``nominal`` motor, sensor noise with its own seed. A function of
    (seed, scenario, rep) alone."""
    key = f"{seed}/{scenario}/{rep}".encode()
    rnd = random.Random(int.from_bytes(hashlib.sha256(key).digest()[:8], "little"))
    ov: dict[str, Any] = {"controller.motor": dict(nominal)}
    for k, (lo, hi) in MISMATCH.items():
        ov[k] = nominal[k.split(".", 1)[1]] * rnd.uniform(lo, hi)
    ov.update(NOISE)
    ov["sensors.seed"] = rnd.randrange(1, 2**31)
    return ov


def signature(sc: Any) -> str:
    """The content hash of a resolved scenario's plant, drive, reference, load, sensors and period."""
    d = sc.resolved_dict()
    keep = {k: d[k] for k in ("motor", "drive", "reference", "load", "sensors", "control_period", "duration")}
    return hashlib.sha256(json.dumps(keep, sort_keys=True).encode()).hexdigest()[:16]
