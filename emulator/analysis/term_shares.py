"""How much of a law's i_q* each kind of term makes: does a tuned sliding-mode law still slide?

The fixed-point firmware's inputs of a run (per answered sample: ω*, the measured speed and the
current it used, the bus integers) are replayed open loop through the law's float twin
(firmware_model/smc_float.py, equal to the firmware within a few LSB per step), which reports its
output by kind of term (``TERM_KINDS``: linear, fractional, nonlinear, switching; the ESO's and
the reference's feed-forward apart) and whether its switching function sat inside its boundary
layer, where sat(s/φ) is a linear gain. For STSMC, whose i_q* is the integral of u, the terms are
u's increments per sample.

Shares [0, 1]: RMS of each kind over the samples, over the sum of the four RMS values. The layer
share is the fraction of samples with the switching function inside its layer (0 for a law
without one). A law whose switching share is near 0, or whose layer share is near 1, acts as a
linear (or smooth nonlinear) law with the ESO's feed-forward: what a reader must know before
crediting the result to sliding mode.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

Q16 = 2.0**-16  # the bus integers of speed and current are Q16 rad/s and Q16 A


def term_shares(sig: dict[str, np.ndarray], name: str, controller_cfg: dict[str, Any], motor: dict[str, float],
                Ts: float, i_max: float) -> dict[str, float]:  # fmt: skip
    """{"share.linear", "share.fractional", "share.nonlinear", "share.switching", "share.layer"}
    of one run's signals (the columns of signals.parquet: w_ref [rad/s], w_raw, iq_raw_used,
    ctrl_processed). ``controller_cfg`` is the firmware's (name, gains, eso)."""
    from firmware_model import make_controller
    from firmware_model.smc_float import TERM_KINDS

    twin = make_controller(name, controller_cfg, motor, Ts, i_max, arithmetic="float")
    done = np.asarray(sig["ctrl_processed"]) > 0
    wref = np.rint(np.asarray(sig["w_ref"])[done] * 65536.0) * Q16
    w = np.asarray(sig["w_raw"])[done] * Q16
    iq = np.asarray(sig["iq_raw_used"])[done] * Q16
    sums = dict.fromkeys(TERM_KINDS, 0.0)
    layer = 0
    n = len(w)
    for a, b, c in zip(wref.tolist(), w.tolist(), iq.tolist(), strict=True):
        twin.step(a, b, c)
        for k, v in twin.terms.items():
            sums[k] += v * v
        layer += bool(twin.in_layer)
    rms = {k: math.sqrt(v / n) if n else 0.0 for k, v in sums.items()}
    total = sum(rms.values())
    out = {f"share.{k}": (v / total if total > 0.0 else 0.0) for k, v in rms.items()}
    out["share.layer"] = layer / n if n else 0.0
    return out
