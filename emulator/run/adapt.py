"""The one adapter from a scenario to the parameters of each block.

A scenario (emulator/run/scenario.py) is what a user writes; the blocks take their own frozen
parameters and never read a scenario: the plant's physics (:class:`~emulator.physics.params.PlantParams`,
quantised to the feedback frames' scales read from the DBC), the plant node
(:class:`~emulator.nodes.plant.PlantNodeConfig`), the controller node
(:class:`~firmware_model.node.ControllerNodeConfig`) and each node's fault injector.
"""

from __future__ import annotations

from typing import Any

from canbus import frames
from emulator.nodes.plant import PlantNodeConfig
from emulator.physics.params import DriveParams, LoadParams, MotorParams, PlantParams, SensorParams
from emulator.run.scenario import Scenario
from firmware_model.node import ControllerNodeConfig

ROLES = ("plant", "controller")


def _signal(spec: frames.FrameSpec, name: str) -> tuple[float, tuple[int, int], int]:
    """(LSB, raw range, bits) of one signal of a frame, from the DBC."""
    i = spec.index(name)
    return spec.scales[i], (spec.raw_min[i], spec.raw_max[i]), 8 * spec.sizes[i]


def plant_params(sc: Scenario) -> PlantParams:
    """The physics of the scenario's plant; its sensors quantise to the feedback frames' signals."""
    m, d, load, s = sc.motor, sc.drive, sc.load, sc.sensors
    speed_lsb, speed_range, _ = _signal(frames.SPEED_FEEDBACK, "Speed")
    current_lsb, current_range, _ = _signal(frames.CURRENT_FEEDBACK, "Iq")
    if _signal(frames.CURRENT_FEEDBACK, "Id")[:2] != (current_lsb, current_range):
        raise frames.DbcLayoutError("CurrentFeedback.Id and .Iq must share one scale and range (one ADC)")
    _, _, angle_bits = _signal(frames.SPEED_FEEDBACK, "Angle")
    return PlantParams(
        motor=MotorParams(R=m.R, L=m.L, psi_f=m.psi_f, p=m.p, J=m.J, B=m.B),
        drive=DriveParams(Vdc=d.Vdc, i_max=d.i_max, current_bandwidth_hz=d.current_bandwidth_hz),
        load=LoadParams(
            steps=tuple((st.t, st.torque * load.scale) for st in load.steps),
            ramps=tuple((r.t_start, r.t_end, r.torque_start * load.scale, r.torque_end * load.scale) for r in load.ramps),
            coulomb=load.coulomb,
        ),
        sensors=SensorParams(
            encoder_bits=s.encoder_bits, speed_from_encoder=s.speed_from_encoder,
            speed_noise_std=s.speed_noise_std, current_noise_std=s.current_noise_std, seed=s.seed,
            speed_lsb=speed_lsb, speed_range=speed_range, current_lsb=current_lsb,
            current_range=current_range, angle_bits=angle_bits,
        ),
        Ts=sc.control_period,
        n_ticks=sc.n_ticks,
    )


def plant_node_config(sc: Scenario) -> PlantNodeConfig:
    """The plant node: its physics and its drive's watchdog."""
    return PlantNodeConfig(
        plant=plant_params(sc),
        watchdog_ticks=sc.drive.watchdog_ticks,
        disable_after_ticks=sc.drive.disable_after_ticks,
    )


def controller_node_config(sc: Scenario, *, with_stall: bool = True) -> ControllerNodeConfig:
    """The controller node: its law, gains, model of the motor (``controller.motor``, else the
    plant's), reference, and an injected stall
    (a wall-clock fault: ``with_stall=False`` in lockstep, where there is nothing to wait for)."""
    stall = sc.faults.controller_stall
    return ControllerNodeConfig(
        controller=sc.controller.name,
        controller_cfg=sc.controller.firmware_cfg(),
        motor=sc.design_motor.model_dump(),
        Ts=sc.control_period,
        i_max=sc.drive.i_max,
        reference=tuple((st.t, st.w) for st in sc.reference.steps),
        reference_rate=sc.reference.rate,
        stall=(stall.at_s, stall.duration_ms * 1e-3) if (stall and with_stall) else None,
    )


def faults_active(sc: Scenario) -> bool:
    """True when the scenario injects bus faults (then every transmitted frame is logged as sent;
    otherwise the plant's feedback frames are rebuilt from the telemetry after the run)."""
    f = sc.faults
    return bool(f.drop_probability or f.corrupt_probability or (f.extra_delay_ticks and f.delay_probability))


def injector_config(sc: Scenario, role: str) -> dict[str, Any] | None:
    """What emulator.run.node_process.make_injector needs for ``role``'s transmissions (JSON), or None without faults."""
    if role not in ROLES:
        raise ValueError(f"role must be one of {', '.join(ROLES)}, got {role!r}")
    if not faults_active(sc):
        return None
    cfg = sc.faults.model_dump(mode="json")
    cfg.pop("controller_stall", None)  # a real stall of the controller process, not a bus fault
    seed = cfg.pop("seed")
    if cfg.get("frames") is None:
        cfg.pop("frames", None)
    return {"faults": cfg, "seed": seed + ROLES.index(role)}


def load_steps(sc: Scenario) -> list[tuple[float, float]]:
    """(t [s], new torque [N·m]) of each load step, for the metrics (dip and recovery)."""
    return [(st.t, st.torque * sc.load.scale) for st in sc.load.steps]
