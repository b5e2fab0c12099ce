"""The plant: PMSM + servo drive + inverter limit + load + sensors, one tick at a time.

Each tick follows motulator's "compute output, then update": :meth:`Plant.sample` gives the
sensor readings y_k = S(x_k) (raw bus integers), :meth:`Plant.advance` integrates
x_k → x_(k+1) with the current command and load torque held over the tick. No wall clock and
no bus in here: the plant node (emulator/nodes/plant.py) runs the same object paced and in lockstep.
"""

from __future__ import annotations

import numpy as np

from emulator.physics import kernel
from emulator.physics.drive import current_loop_gains, voltage_limit
from emulator.physics.load import load_torque_table
from emulator.physics.params import PlantParams
from emulator.physics.sensors import Sensors

COULOMB_SMOOTHING_RAD_S = 0.01  # ω_c of Tc·tanh(ω/ω_c)


class Plant:
    """State x_k and the per-tick step of one run's motor and drive."""

    def __init__(self, params: PlantParams, *, compiled: bool = True) -> None:
        self.params = params
        self.Ts = params.Ts
        self.n_ticks = params.n_ticks
        m, d = params.motor, params.drive
        g = current_loop_gains(m, d, self.Ts)
        self.gains = g
        P = np.zeros(kernel.N_PARAMS)
        P[kernel.P_R] = m.R
        P[kernel.P_L] = m.L
        P[kernel.P_PSI] = m.psi_f
        P[kernel.P_P] = m.p
        P[kernel.P_J] = m.J
        P[kernel.P_B] = m.B
        P[kernel.P_TC] = params.load.coulomb
        P[kernel.P_WC] = COULOMB_SMOOTHING_RAD_S
        P[kernel.P_KP] = g.kp
        P[kernel.P_KI] = g.ki_per_sample
        P[kernel.P_VMAX] = voltage_limit(d)
        P[kernel.P_H] = self.Ts / params.substeps
        P[kernel.P_NSUB] = params.substeps
        P[kernel.P_IMAX] = d.i_max
        self.P = P
        self.x = np.zeros(kernel.N_STATE)
        self.out = np.zeros(kernel.N_OUT)
        self.T_L = load_torque_table(params.load, self.n_ticks, self.Ts).tolist()
        self.sensors = Sensors(params.sensors, self.n_ticks, self.Ts)
        self._tick = kernel.tick if compiled else kernel.tick_py
        self._tick_sense = kernel.tick_sense if compiled else kernel.tick_sense_py
        self.compiled = compiled
        # y_k of the state now, computed by the previous tick's call (here: of x_0)
        self.y = np.zeros(4, dtype=np.int64)
        self.phys = np.zeros(kernel.N_PHYS)  # telemetry of the last advance(): kernel.PHYS_COLUMNS
        self._n_noise = len(self.sensors.nw)
        self._sense_now(0)
        self.v_limit = float(P[kernel.P_VMAX])
        self.clamp_count = 0  # ticks whose current command the drive clamped to ±i_max
        self.vlimit_count = 0  # ticks spent at the inverter voltage limit

    def set_substeps(self, n: int) -> None:
        """Change the RK4 substep count (tests compare 10 µs against 1 µs)."""
        self.P[kernel.P_H] = self.Ts / n
        self.P[kernel.P_NSUB] = n

    def sample(self, k: int) -> tuple[int, int, int, int]:
        """Sensor readings y_k as raw frame integers (speed, angle, i_d, i_q: counts of the frames' signals).

        Normally computed at the end of the previous :meth:`advance` (same compiled call); a
        sample of another tick, or of a state changed from outside, is computed afresh.
        """
        if k != self._y_k:
            self._sense_now(k)
        return tuple(self.y.tolist())

    def _sense_now(self, k: int) -> None:
        """y_k of the current state, by the compiled or the interpreted sensor model."""
        s = self.sensors
        sense = kernel.sense if self.compiled else kernel.sense_py
        self.y[:] = sense(self.x, s.S, k, s.nw, s.nd, s.nq, s.st)
        self._y_k = k

    def advance(self, k: int, iq_cmd: float, enabled: bool = True) -> int:
        """Integrate x_k → x_(k+1) with iq_cmd [A] and T_L(t_k) held over the tick.

        Leaves the tick's telemetry in :attr:`phys` (kernel.PHYS_COLUMNS) and returns its flags
        (1 voltage-limited, 2 current command clamped).
        """
        s = self.sensors
        k1 = k + 1 if k + 1 < self._n_noise else k  # noise index of the next sample (last tick: reuse)
        flags = self._tick_sense(
            self.x, self.P, iq_cmd, self.T_L[k], enabled, self.out, s.S, k1, s.nw, s.nd, s.nq, s.st, self.y, self.phys
        )
        self._y_k = k + 1
        if flags:
            if flags & 2:
                self.clamp_count += 1
            if flags & 1:
                self.vlimit_count += 1
        return flags

    @property
    def state(self) -> tuple[float, float, float, float]:
        """(i_d A, i_q A, ω rad/s, θ rad) — x_k before advance, x_(k+1) after."""
        x = self.x
        return float(x[0]), float(x[1]), float(x[2]), float(x[3])
