"""Servo drive design: current-loop PI gains from a bandwidth, inverter voltage limit.

The continuous design is the usual pole-zero cancellation, Kp = L·ω_bw, Ki = R·ω_bw, which makes
each decoupled axis a first-order loop of bandwidth ω_bw. The drive runs it at the control period
Ts (10 kHz by default), where ω_bw·Ts = 0.63 is not small: discretising Kp, Ki naively would move
the closed-loop pole to 1 − ω_bw·Ts·(…) and the bandwidth to ~1.5 kHz. The drive therefore uses
the pole-matched discrete equivalent (exact for the ZOH-sampled R-L axis)::

    a   = exp(−R·Ts/L)                    plant pole of one axis
    Kp  = R·(1 − exp(−ω_bw·Ts)) / (1 − a)   → L·ω_bw as Ts → 0
    KiT = Kp·(1 − a) = R·(1 − exp(−ω_bw·Ts)) → R·ω_bw·Ts as Ts → 0  (integrator gain per sample)

so that the sampled closed loop has its pole exactly at exp(−ω_bw·Ts): the current step response
is i(t_k) = i*(1 − exp(−ω_bw·t_k)) at the samples (tests/plant/test_plant_physics.py checks it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from emulator.physics.params import DriveParams, MotorParams


@dataclass(frozen=True)
class CurrentLoopGains:
    kp: float  # proportional gain [V/A]
    ki_per_sample: float  # integrator increment per sample per ampere of error [V/A]
    bandwidth_rad_s: float  # design bandwidth ω_bw [rad/s]
    kp_continuous: float  # L·ω_bw [V/A], for reference
    ki_continuous: float  # R·ω_bw [V/(A·s)], for reference


def current_loop_gains(motor: MotorParams, drive: DriveParams, Ts: float) -> CurrentLoopGains:
    """Pole-matched PI gains for a current loop of ``drive.current_bandwidth_hz`` sampled at Ts [s]."""
    w_bw = 2.0 * math.pi * drive.current_bandwidth_hz
    a = math.exp(-motor.R * Ts / motor.L)
    pole = math.exp(-w_bw * Ts)
    kp = motor.R * (1.0 - pole) / (1.0 - a)
    return CurrentLoopGains(
        kp=kp,
        ki_per_sample=kp * (1.0 - a),
        bandwidth_rad_s=w_bw,
        kp_continuous=motor.L * w_bw,
        ki_continuous=motor.R * w_bw,
    )


def voltage_limit(drive: DriveParams) -> float:
    """Largest |u_dq| an averaged SVPWM inverter can make without overmodulation: Vdc/√3 [V]."""
    return drive.Vdc / math.sqrt(3.0)
