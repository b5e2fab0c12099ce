"""Parameters of the plant's physics: frozen, SI units, nothing but numbers.

The model, the drive, the load and the sensors are built from these alone, so this package
imports nothing of the rest of the project. ``emulator.run.adapt`` fills them from a scenario
and from the DBC (the sensors quantise to the scales of the feedback frames).
"""

from __future__ import annotations

from dataclasses import dataclass

RK4_SUBSTEP_S = 10e-6  # [s] the plant's integration step: the control period is a multiple of it


@dataclass(frozen=True, slots=True)
class MotorParams:
    """Surface PMSM in the dq frame (amplitude-invariant transform)."""

    R: float  # stator resistance [Ω]
    L: float  # d = q inductance [H]
    psi_f: float  # permanent-magnet flux linkage [Wb]
    p: int  # pole pairs
    J: float  # rotor + load inertia [kg·m²]
    B: float  # viscous friction [N·m·s]

    @property
    def kt(self) -> float:
        """Torque constant 1.5·p·ψf [N·m/A]."""
        return 1.5 * self.p * self.psi_f


@dataclass(frozen=True, slots=True)
class DriveParams:
    """Servo drive: DC link, current clamp and the current loop's design bandwidth."""

    Vdc: float  # DC-link voltage [V]
    i_max: float  # current command clamp [A]
    current_bandwidth_hz: float  # PI design bandwidth [Hz]


@dataclass(frozen=True, slots=True)
class LoadParams:
    """Load torque T_L(t): steps, plus ramps, plus Coulomb friction (in the kernel)."""

    steps: tuple[tuple[float, float], ...] = ()  # (t [s], torque from then on [N·m]), in time order
    ramps: tuple[tuple[float, float, float, float], ...] = ()  # (t_start, t_end [s], torque_start, torque_end [N·m])
    coulomb: float = 0.0  # Coulomb friction magnitude [N·m]


@dataclass(frozen=True, slots=True)
class SensorParams:
    """Encoder and ADCs, quantised to the raw integers of the feedback frames."""

    encoder_bits: int  # counts per mechanical revolution = 2^bits
    speed_from_encoder: bool  # True: speed = Δangle/Ts of the quantised angle (M method)
    speed_noise_std: float  # [rad/s], Gaussian
    current_noise_std: float  # [A], Gaussian, per axis
    seed: int  # of the noise drawn once per run
    speed_lsb: float  # [rad/s] per count of the speed signal
    speed_range: tuple[int, int]  # raw limits of the speed signal (clipped, counted)
    current_lsb: float  # [A] per count of the current signals
    current_range: tuple[int, int]  # raw limits of the current signals (the ADC clips, counted)
    angle_bits: int  # bits of the angle signal: one revolution is 2^angle_bits counts


@dataclass(frozen=True, slots=True)
class PlantParams:
    """Everything one run's plant is built from."""

    motor: MotorParams
    drive: DriveParams
    load: LoadParams
    sensors: SensorParams
    Ts: float  # control period [s], a multiple of RK4_SUBSTEP_S
    n_ticks: int  # ticks of the run

    @property
    def substeps(self) -> int:
        """RK4 substeps per tick."""
        return int(round(self.Ts / RK4_SUBSTEP_S))
