"""The load torque T_L(t_k) sampled at the ticks.

T_L is an input held over a tick (docs/design.md, "The tick contract"), so it is tabulated once
per run: the real-time loop only indexes the table.
"""

from __future__ import annotations

import numpy as np

from emulator.physics.params import LoadParams


def load_torque_table(load: LoadParams, n_ticks: int, Ts: float) -> np.ndarray:
    """T_L at t_k = k·Ts for k = 0…n_ticks [N·m] (steps and ramps add; Coulomb friction is in the kernel)."""
    t = np.arange(n_ticks + 1) * Ts
    tl = np.zeros_like(t)
    for t_step, torque in load.steps:  # piecewise constant: each step sets the value from its time on
        tl[t >= t_step - 1e-12] = torque
    for t_start, t_end, torque_start, torque_end in load.ramps:
        inside = (t >= t_start) & (t < t_end)
        frac = (t[inside] - t_start) / (t_end - t_start)
        tl[inside] += torque_start + frac * (torque_end - torque_start)
    return tl
