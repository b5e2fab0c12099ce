"""The plant's per-tick kernel: drive current loop, inverter limit and RK4 motor model.

One call advances the plant by one control period Ts (docs/design.md, "The tick contract", step 3): the servo drive
samples its currents at t_k, computes the dq voltages (PI + decoupling + SVPWM limit), holds them
over [t_k, t_(k+1)) and the motor is integrated with RK4 in ``n_sub`` substeps of ``h`` seconds.

Compiled with numba (``njit``); :func:`tick_py` is the same source run by the interpreter, used
by tests to check the compiled kernel and by tools where numba is unwanted.

Model (surface PMSM, amplitude-invariant dq, mechanical speed ω [rad/s], angle θ [rad])::

    L di_d/dt = u_d − R i_d + p ω L i_q
    L di_q/dt = u_q − R i_q − p ω (L i_d + ψf)
    J dω/dt   = 1.5 p ψf i_q − B ω − T_L − Tc·tanh(ω/ω_c)
    dθ/dt     = ω

The Coulomb term uses tanh with ω_c = P_WC (default 0.01 rad/s) so that RK4 stays smooth at
ω = 0; with Tc = 0 it is skipped.

Arrays (float64, preallocated by the caller, updated in place):

* ``x`` state: ``[i_d A, i_q A, ω rad/s, θ rad, I_d V, I_q V]`` (I_* = PI integrator outputs)
* ``P`` parameters: indices ``P_*`` below
* ``out``: ``[u_d V, u_q V, |u| V, T_e N·m, voltage_limited 0/1, command_clamped 0/1]``
"""

from __future__ import annotations

import math

import numpy as np

try:  # numba is a declared dependency; the interpreter fallback keeps tools importable without it
    from numba import njit
except ImportError:  # pragma: no cover
    njit = None

# parameter vector layout
P_R, P_L, P_PSI, P_P, P_J, P_B, P_TC, P_WC, P_KP, P_KI, P_VMAX, P_H, P_NSUB, P_IMAX = range(14)
N_PARAMS = 14
X_ID, X_IQ, X_W, X_TH, X_INT_D, X_INT_Q = range(6)
N_STATE = 6
O_UD, O_UQ, O_UMAG, O_TE, O_VLIM, O_CLAMP = range(6)
N_OUT = 6


def _tick(x, P, iq_cmd, T_L, enabled, out):
    R = P[0]
    L = P[1]
    psi = P[2]
    pp = P[3]
    J = P[4]
    B = P[5]
    Tc = P[6]
    wc = P[7]
    Kp = P[8]
    Ki = P[9]
    vmax = P[10]
    h = P[11]
    nsub = int(P[12])
    imax = P[13]

    i_d = x[0]
    i_q = x[1]
    w = x[2]
    th = x[3]
    kt = 1.5 * pp * psi

    if enabled:
        # --- drive: current command clamp, PI with decoupling, SVPWM voltage limit ---------------
        clamped = 0.0
        iq_ref = iq_cmd
        if iq_ref > imax:
            iq_ref = imax
            clamped = 1.0
        elif iq_ref < -imax:
            iq_ref = -imax
            clamped = 1.0
        e_d = -i_d  # i_d* = 0
        e_q = iq_ref - i_q
        we = pp * w
        u_d = Kp * e_d + x[4] - we * L * i_q
        u_q = Kp * e_q + x[5] + we * (L * i_d + psi)
        mag = math.sqrt(u_d * u_d + u_q * u_q)
        limited = 0.0
        if mag > vmax:
            s = vmax / mag
            u_d *= s
            u_q *= s
            mag = vmax
            limited = 1.0
        # conditional integration: while limited, integrate only towards smaller |I|
        if limited == 0.0 or e_d * x[4] < 0.0:
            x[4] += Ki * e_d
        if limited == 0.0 or e_q * x[5] < 0.0:
            x[5] += Ki * e_q
    else:
        # inverter gates off: no current can flow while the back-EMF stays below the DC link
        clamped = 0.0
        limited = 0.0
        i_d = 0.0
        i_q = 0.0
        u_d = 0.0
        u_q = pp * w * psi  # terminal voltage = back-EMF
        mag = abs(u_q)
        x[4] = 0.0
        x[5] = 0.0

    out[0] = u_d
    out[1] = u_q
    out[2] = mag
    out[3] = kt * i_q
    out[4] = limited
    out[5] = clamped

    # --- motor: RK4, inputs held over the tick ----------------------------------------------------
    a = R / L
    ud_l = u_d / L
    uq_l = u_q / L
    pe_l = pp * psi / L
    ktj = kt / J
    bj = B / J
    tlj = T_L / J
    tcj = Tc / J
    h2 = 0.5 * h
    h6 = h / 6.0
    # gates off: no current can flow, so the electrical derivatives are held at zero (el = 0) and
    # the same RK4 integrates the mechanics alone
    el = 1.0 if enabled else 0.0
    for _ in range(nsub):
        # stage 1
        k1d = (ud_l - a * i_d + pp * w * i_q) * el
        k1q = (uq_l - a * i_q - pp * w * i_d - pe_l * w) * el
        k1w = ktj * i_q - bj * w - tlj
        if tcj != 0.0:
            k1w -= tcj * math.tanh(w / wc)
        # stage 2
        d2 = i_d + h2 * k1d
        q2 = i_q + h2 * k1q
        w2 = w + h2 * k1w
        k2d = (ud_l - a * d2 + pp * w2 * q2) * el
        k2q = (uq_l - a * q2 - pp * w2 * d2 - pe_l * w2) * el
        k2w = ktj * q2 - bj * w2 - tlj
        if tcj != 0.0:
            k2w -= tcj * math.tanh(w2 / wc)
        # stage 3
        d3 = i_d + h2 * k2d
        q3 = i_q + h2 * k2q
        w3 = w + h2 * k2w
        k3d = (ud_l - a * d3 + pp * w3 * q3) * el
        k3q = (uq_l - a * q3 - pp * w3 * d3 - pe_l * w3) * el
        k3w = ktj * q3 - bj * w3 - tlj
        if tcj != 0.0:
            k3w -= tcj * math.tanh(w3 / wc)
        # stage 4
        d4 = i_d + h * k3d
        q4 = i_q + h * k3q
        w4 = w + h * k3w
        k4d = (ud_l - a * d4 + pp * w4 * q4) * el
        k4q = (uq_l - a * q4 - pp * w4 * d4 - pe_l * w4) * el
        k4w = ktj * q4 - bj * w4 - tlj
        if tcj != 0.0:
            k4w -= tcj * math.tanh(w4 / wc)
        th += h6 * (w + 2.0 * w2 + 2.0 * w3 + w4)  # dθ/dt = ω, its stage values are ω1..ω4
        i_d += h6 * (k1d + 2.0 * k2d + 2.0 * k3d + k4d)
        i_q += h6 * (k1q + 2.0 * k2q + 2.0 * k3q + k4q)
        w += h6 * (k1w + 2.0 * k2w + 2.0 * k3w + k4w)

    x[0] = i_d
    x[1] = i_q
    x[2] = w
    x[3] = th


tick_py = _tick
"""Interpreter version of the kernel (same source)."""

tick = njit(cache=True, nogil=True, fastmath=False)(_tick) if njit is not None else _tick
"""Compiled kernel: ``tick(x, P, iq_cmd, T_L, enabled, out)``; see the module docstring."""


def warm_up() -> None:
    """Compile (or load from cache) the kernel before a run's real-time loop starts."""
    x = np.zeros(N_STATE)
    P = np.zeros(N_PARAMS)
    P[P_L] = P[P_J] = P[P_WC] = P[P_VMAX] = 1.0
    P[P_H] = 1e-5
    P[P_NSUB] = 1.0
    P[P_IMAX] = 1.0
    tick(x, P, 0.0, 0.0, True, np.zeros(N_OUT))
    z = np.zeros(1)
    S = np.zeros(N_SENSOR_PARAMS)
    S[S_COUNTS] = 65536.0
    S[S_TS] = 1e-4
    S[S_SPEED_SCALE] = S[S_SPEED_LSB] = S[S_CURRENT_SCALE] = S[S_CURRENT_LSB] = 1.0
    S[S_SPEED_MIN] = S[S_CURRENT_MIN] = -1.0
    S[S_SPEED_MAX] = S[S_CURRENT_MAX] = 1.0
    sense(x, S, 0, z, z, z, np.zeros(4, dtype=np.int64))
    tick_sense(
        x, P, 0.0, 0.0, True, np.zeros(N_OUT), S, 0, z, z, z,
        np.zeros(4, dtype=np.int64), np.zeros(4, dtype=np.int64), np.zeros(N_PHYS),
    )  # fmt: skip


# --- sensors -------------------------------------------------------------------------------------
# S (float64): [encoder counts per rev, shift to the angle signal, speed_from_encoder 0/1, Ts s,
#   use noise 0/1, speed counts per rad/s, rad/s per speed count, speed raw min, max,
#   current counts per A, A per current count, current raw min, max] (sensors.Sensors fills it)
# st (int64, updated in place): [last encoder count, has last 0/1, ADC clips, speed clips]
(S_COUNTS, S_SHIFT, S_FROM_ENC, S_TS, S_NOISE, S_SPEED_SCALE, S_SPEED_LSB, S_SPEED_MIN, S_SPEED_MAX,
 S_CURRENT_SCALE, S_CURRENT_LSB, S_CURRENT_MIN, S_CURRENT_MAX) = range(13)  # fmt: skip
N_SENSOR_PARAMS = 13


def _sense(x, S, k, noise_w, noise_d, noise_q, st):
    """Raw frame integers (speed, angle, i_d, i_q, in counts of the frames' signals) of state x at tick k.

    Same arithmetic as :meth:`emulator.physics.sensors.Sensors.sample` (Python's round-half-even
    and floor modulo), which tests compare it with.
    """
    two_pi = 2.0 * math.pi
    counts = int(S[S_COUNTS])
    count = int((x[3] % two_pi) * counts / two_pi) % counts
    angle_raw = count << int(S[S_SHIFT])
    if S[S_FROM_ENC] != 0.0:
        dc = 0
        if st[1] != 0:
            dc = (count - st[0] + counts // 2) % counts - counts // 2
        w_meas = dc * two_pi / counts / S[S_TS]
        st[0] = count
        st[1] = 1
    else:
        w_meas = x[2]
    i_d = x[0]
    i_q = x[1]
    if S[S_NOISE] != 0.0:
        w_meas += noise_w[k]
        i_d += noise_d[k]
        i_q += noise_q[k]
    speed_raw = round(w_meas * S[S_SPEED_SCALE])
    if speed_raw > S[S_SPEED_MAX] or speed_raw < S[S_SPEED_MIN]:
        speed_raw = int(S[S_SPEED_MAX]) if speed_raw > 0 else int(S[S_SPEED_MIN])
        st[3] += 1
    id_raw = round(i_d * S[S_CURRENT_SCALE])
    iq_raw = round(i_q * S[S_CURRENT_SCALE])
    if id_raw > S[S_CURRENT_MAX] or id_raw < S[S_CURRENT_MIN]:
        id_raw = int(S[S_CURRENT_MAX]) if id_raw > 0 else int(S[S_CURRENT_MIN])
        st[2] += 1
    if iq_raw > S[S_CURRENT_MAX] or iq_raw < S[S_CURRENT_MIN]:
        iq_raw = int(S[S_CURRENT_MAX]) if iq_raw > 0 else int(S[S_CURRENT_MIN])
        st[2] += 1
    return speed_raw, angle_raw, id_raw, iq_raw


sense_py = _sense
sense = njit(cache=True, nogil=True)(_sense) if njit is not None else _sense
"""Compiled sensor model: ``sense(x, S, k, noise_w, noise_d, noise_q, st)``."""


# telemetry of one tick, written by tick_sense into ``phys`` (float64[N_PHYS]): the state x_k and
# the sample y_k the tick started from, and the voltages and torque it held/produced over it
PHYS_COLUMNS = (
    "w", "theta", "i_d", "i_q", "u_d", "u_q", "u_mag", "T_e",
    "w_meas", "i_d_meas", "i_q_meas", "speed_raw", "angle_raw", "id_raw", "iq_raw",
)  # fmt: skip
N_PHYS = len(PHYS_COLUMNS)


def _tick_sense(x, P, iq_cmd, T_L, enabled, out, S, k_next, noise_w, noise_d, noise_q, st, y, phys):
    """One tick (:func:`tick`), then the sensor readings of the new state for tick k_next
    (:func:`sense`) into ``y`` (int64[4]): one call into compiled code per tick instead of two.

    ``phys`` receives the tick's telemetry (see PHYS_COLUMNS: x_k, the y_k held in ``y`` on entry,
    and ``out``). Returns the tick's flags: 1 voltage-limited, 2 current command clamped.
    """
    phys[0] = x[2]
    phys[1] = x[3]
    phys[2] = x[0]
    phys[3] = x[1]
    phys[8] = y[0] * S[S_SPEED_LSB]
    phys[9] = y[2] * S[S_CURRENT_LSB]
    phys[10] = y[3] * S[S_CURRENT_LSB]
    phys[11] = y[0]
    phys[12] = y[1]
    phys[13] = y[2]
    phys[14] = y[3]
    tick(x, P, iq_cmd, T_L, enabled, out)
    phys[4] = out[0]
    phys[5] = out[1]
    phys[6] = out[2]
    phys[7] = out[3]
    s0, s1, s2, s3 = sense(x, S, k_next, noise_w, noise_d, noise_q, st)
    y[0] = s0
    y[1] = s1
    y[2] = s2
    y[3] = s3
    return (1 if out[4] != 0.0 else 0) | (2 if out[5] != 0.0 else 0)


def _tick_sense_py(x, P, iq_cmd, T_L, enabled, out, S, k_next, noise_w, noise_d, noise_q, st, y, phys):
    phys[:4] = x[2], x[3], x[0], x[1]
    phys[8:11] = y[0] * S[S_SPEED_LSB], y[2] * S[S_CURRENT_LSB], y[3] * S[S_CURRENT_LSB]
    phys[11:15] = y
    tick_py(x, P, iq_cmd, T_L, enabled, out)
    phys[4:8] = out[:4]
    y[:] = sense_py(x, S, k_next, noise_w, noise_d, noise_q, st)
    return (1 if out[4] != 0.0 else 0) | (2 if out[5] != 0.0 else 0)


tick_sense = njit(cache=True, nogil=True)(_tick_sense) if njit is not None else _tick_sense_py
tick_sense_py = _tick_sense_py
