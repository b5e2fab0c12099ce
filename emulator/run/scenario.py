"""Scenario files: schema, loading, physical reachability checks.

A scenario is YAML (see scenarios/*.yaml). Loading refuses unknown keys, wrong types and
out-of-range values with one line naming the file, the key path and what is allowed
(:class:`ScenarioError`). Defaults are the paper's motor and test case; the fully resolved
scenario (every default filled in) is what a run writes to its folder as scenario.yaml.

Units are SI throughout (Ω, H, Wb, kg·m², N·m·s, V, A, s, rad/s, N·m) except where a key name
says otherwise (``rpm``, ``_hz``, ``_ms``, ``_us``).
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from emulator.physics.params import RK4_SUBSTEP_S
from firmware_model.laws import CONTROLLER_NAMES, RAD_S_PER_RPM
from firmware_model.params import CHI_RANGE, ESO_BANDWIDTH_RANGE, I_MAX_RANGE_A, chi_of
from firmware_model.yaml_io import YamlFileError, read_yaml_file


class ScenarioError(Exception):
    """A scenario that cannot be run; ``str()`` is the one line shown to the user."""


class _Strict(BaseModel):
    # strict: YAML's own types are the types (``R: true`` is not 1 Ω, ``p: 4.0`` is not 4 pole
    # pairs); an int where a float is wanted is still a number
    model_config = ConfigDict(extra="forbid", strict=True, validate_default=True, allow_inf_nan=False)


Pos = Annotated[float, Field(gt=0)]
NonNeg = Annotated[float, Field(ge=0)]


class MotorConfig(_Strict):
    """Surface PMSM in the dq frame (amplitude-invariant transform)."""

    R: Annotated[float, Field(ge=1e-4, le=100)] = 0.9  # stator resistance [Ω] (≥ 0.1 mΩ: the current loop's discretisation needs R·Ts/L > 0 in doubles)
    L: Annotated[float, Field(gt=0, le=1)] = 8.5e-3  # d = q inductance [H]
    psi_f: Annotated[float, Field(gt=0, le=10)] = 0.175  # PM flux linkage [Wb]
    p: Annotated[int, Field(ge=1, le=64)] = 4  # pole pairs
    J: Annotated[float, Field(gt=0, le=100)] = 2.8e-4  # rotor + load inertia [kg·m²]
    B: Annotated[float, Field(ge=0, le=10)] = 1.5e-4  # viscous friction [N·m·s]

    @property
    def kt(self) -> float:
        """Torque constant 1.5·p·ψf [N·m/A]."""
        return 1.5 * self.p * self.psi_f


class DriveConfig(_Strict):
    """Servo drive: current loop, inverter and watchdog."""

    Vdc: Annotated[float, Field(gt=0, le=2000)] = 300.0  # DC link [V]
    i_max: Annotated[float, Field(ge=I_MAX_RANGE_A[0], le=I_MAX_RANGE_A[1])] = 10.0  # current command clamp [A] (the firmware's range)
    current_bandwidth_hz: Annotated[float, Field(ge=10, le=5000)] = 1000.0  # PI design bandwidth [Hz]
    watchdog_ticks: Annotated[int, Field(ge=1, le=100000)] = 10  # ticks without a valid command → safe
    disable_after_ticks: Annotated[int, Field(ge=1, le=1000000)] = 100  # safe (iq*=0) → disabled
    # The host's policy after a watchdog trip: None = stay safe until re-enabled by hand (RunControl
    # Enable); a number = the host sends the re-enable that many ms after the trip (logged as an event).
    host_reenable_ms: Annotated[float, Field(ge=0, le=60000)] | None = None


class LoadStep(_Strict):
    t: NonNeg  # time the new value applies [s]
    torque: Annotated[float, Field(ge=-1000, le=1000)]  # load torque from then on [N·m]


class LoadRamp(_Strict):
    t_start: NonNeg  # [s]
    t_end: NonNeg  # [s]
    torque_start: Annotated[float, Field(ge=-1000, le=1000)]  # [N·m]
    torque_end: Annotated[float, Field(ge=-1000, le=1000)]  # [N·m]

    @model_validator(mode="after")
    def _ordered(self) -> LoadRamp:
        if self.t_end <= self.t_start:
            raise ValueError("t_end must be after t_start")
        return self


class LoadConfig(_Strict):
    """Load torque T_L(t): piecewise constant steps, plus ramps, plus Coulomb friction."""

    steps: Annotated[list[LoadStep], Field(max_length=100000)] = []
    ramps: Annotated[list[LoadRamp], Field(max_length=100000)] = []
    coulomb: Annotated[float, Field(ge=0, le=100)] = 0.0  # Coulomb friction magnitude [N·m]
    scale: Annotated[float, Field(ge=0, le=100)] = 1.0  # every step's and ramp's torque × this (a sweep's load key)

    @field_validator("steps")
    @classmethod
    def _sorted(cls, v: list[LoadStep]) -> list[LoadStep]:
        if any(b.t < a.t for a, b in itertools.pairwise(v)):
            raise ValueError("steps must be in increasing time order")
        return v


class RefStep(_Strict):
    t: NonNeg  # [s]
    rpm: Annotated[float, Field(ge=-100000, le=100000)] | None = None  # speed from then on [r/min]
    rad_s: Annotated[float, Field(ge=-10000, le=10000)] | None = None  # or in [rad/s]

    @model_validator(mode="after")
    def _one_unit(self) -> RefStep:
        if (self.rpm is None) == (self.rad_s is None):
            raise ValueError("give exactly one of rpm or rad_s")
        return self

    @property
    def w(self) -> float:
        """Reference speed [rad/s]."""
        return self.rad_s if self.rad_s is not None else self.rpm * RAD_S_PER_RPM


class ReferenceConfig(_Strict):
    """Speed reference: piecewise constant, 0 before the first step; with ``rate`` each step
    ramps at that slope instead (the laws' ω̇* feed-forward then sees the slope)."""

    steps: Annotated[list[RefStep], Field(min_length=1, max_length=100000)] = [RefStep(t=0.0, rpm=700.0)]
    rate: Annotated[float, Field(gt=0, le=1e7)] | None = None  # ramp slope [rad/s²]; None = steps

    @field_validator("steps")
    @classmethod
    def _sorted(cls, v: list[RefStep]) -> list[RefStep]:
        for i, (a, b) in enumerate(itertools.pairwise(v)):
            if b.t < a.t:
                raise ValueError(f"steps must be in increasing time order (step {i + 1} at {b.t} s is before {a.t} s)")
        return v


class SensorConfig(_Strict):
    """Encoder and ADCs."""

    encoder_bits: Annotated[int, Field(ge=8, le=16)] = 16  # counts per mechanical revolution = 2^bits
    speed_from_encoder: bool = False  # True: speed = Δangle/Ts of the quantised angle (M method)
    speed_noise_std: Annotated[float, Field(ge=0, le=100)] = 0.0  # [rad/s], Gaussian
    current_noise_std: Annotated[float, Field(ge=0, le=10)] = 0.0  # [A], Gaussian, per phase axis
    seed: Annotated[int, Field(ge=0)] = 1


class EsoConfig(_Strict):
    enabled: bool = True
    bandwidth: Annotated[float, Field(ge=ESO_BANDWIDTH_RANGE[0], le=ESO_BANDWIDTH_RANGE[1])] = 1000.0  # observer bandwidth [rad/s] (the firmware's range)


class ControllerConfig(_Strict):
    name: Literal[CONTROLLER_NAMES] = "super_twisting"  # type: ignore[valid-type] - the firmware's list
    # A gain set (tuned, paper), a gains file (relative to the scenario file), or a mapping of the
    # law's parameters with an optional `base` for the rest (default tuned). The firmware judges
    # names and values; the resolved scenario holds the complete mapping (firmware_model/gain_sets.py).
    gains: str | dict[str, Any] = "tuned"
    eso: EsoConfig = EsoConfig()
    # The motor the firmware is designed for (its χ, its ESO's model, a = B/J): None = the scenario's
    # motor. A robustness sweep varies `motor` and keeps this at the nominal motor.
    motor: MotorConfig | None = None

    def firmware_cfg(self) -> dict[str, Any]:
        """What the firmware's make_controller takes as controller_cfg (name, gains, eso)."""
        return self.model_dump(mode="json", exclude={"motor"})


class StallConfig(_Strict):
    at_s: NonNeg  # controller stops answering at this time [s]
    duration_ms: Annotated[float, Field(gt=0, le=60000)]  # for this long [ms]


class FaultConfig(_Strict):
    """Fault injection (canbus/faults.py); all off by default."""

    drop_probability: Annotated[float, Field(ge=0, le=1)] = 0.0
    extra_delay_ticks: Annotated[int, Field(ge=0, le=1000)] = 0
    delay_probability: Annotated[float, Field(ge=0, le=1)] = 0.0
    corrupt_probability: Annotated[float, Field(ge=0, le=1)] = 0.0
    corrupt_kinds: list[Literal["bad_counter", "wrong_dlc", "unknown_id"]] = [
        "bad_counter",
        "wrong_dlc",
        "unknown_id",
    ]
    controller_stall: StallConfig | None = None
    frames: list[str] | None = None  # frame names the faults apply to (default: every frame of the sender)
    seed: Annotated[int, Field(ge=0)] = 7

    @field_validator("frames")
    @classmethod
    def _known_frames(cls, v: list[str] | None) -> list[str] | None:
        if v is None:
            return v
        from canbus.frames import FRAMES

        bad = [f for f in v if f not in FRAMES]
        if bad:
            raise ValueError(f"unknown frame {bad[0]!r}; allowed: {', '.join(FRAMES)}")
        return v


class BusConfig(_Strict):
    interface: str | None = None  # python-can interface; None = python-can config, then the default
    channel: str | None = None
    bitrate: Annotated[int, Field(ge=10000, le=1000000)] = 1000000  # nominal, for the bus-load report
    fd: bool = False
    data_bitrate: Annotated[int, Field(ge=10000, le=12000000)] = 5000000  # CAN FD data phase


class RealtimeConfig(_Strict):
    cpu: Annotated[int, Field(ge=-1, le=1023)] = -1  # CPU for plant + controller; -1 = last CPU
    sched_fifo: bool = True  # request SCHED_FIFO (granted only with privileges)
    plant_shape: Literal["spin", "sleep"] = "spin"  # spin: the plant busy-waits its whole period (RT throttling lifted for the run; root); sleep: it sleeps until spin_us before each deadline
    spin_us: Annotated[float, Field(ge=0, le=1000)] = 25.0  # the sleep shape's busy-wait before a deadline
    halt_poll_us: Annotated[float, Field(ge=0, le=10000)] = 200.0  # guest halt-polling held for the run where the kernel has it (0: left alone; root; put back after)
    controller_poll_us: Annotated[float, Field(ge=0, le=1000)] = 8.0  # the controller wakes this long before each sample is due and polls (≥ the period: it polls all the time)
    ready_timeout_s: Annotated[float, Field(gt=0, le=3600)] = 120.0  # start-up limit (imports, numba compile)
    rehearse: bool = True  # both nodes step a scratch copy of their per-sample code in the ~50 ms before T0 (warm sample 0)
    isolate: bool = True  # move movable kernel threads and IRQs off the plant's CPU for the run (root; restored after)
    startup_ticks: Annotated[int, Field(ge=0)] = 1000  # reported apart in timing.json


RK4_STABLE_HR_L = 2.5  # h·R/L below RK4's real-axis stability limit 2.785, with a margin
MIN_TICKS = 10  # the shortest run: a start-up rehearsal, a first sample and a last one need a few periods


class Scenario(_Strict):
    name: Annotated[str, Field(min_length=1, max_length=64)] = "scenario"  # part of the run folder's name
    description: Annotated[str, Field(max_length=10000)] = ""
    duration: Annotated[float, Field(gt=0, le=3600)] = 1.0  # [s], at least MIN_TICKS control periods
    control_period: Annotated[float, Field(ge=1e-4, le=1e-2)] = 1e-4  # [s], a multiple of 10 µs
    motor: MotorConfig = MotorConfig()
    drive: DriveConfig = DriveConfig()
    load: LoadConfig = LoadConfig()
    reference: ReferenceConfig = ReferenceConfig()
    sensors: SensorConfig = SensorConfig()
    controller: ControllerConfig = ControllerConfig()
    faults: FaultConfig = FaultConfig()
    bus: BusConfig = BusConfig()
    realtime: RealtimeConfig = RealtimeConfig()
    allow_unreachable: bool = False

    @field_validator("control_period")
    @classmethod
    def _multiple_of_substep(cls, v: float) -> float:
        n = v / RK4_SUBSTEP_S
        if abs(n - round(n)) > 1e-6:
            raise ValueError("must be a multiple of the 10 µs RK4 substep (e.g. 1e-4, 1e-3)")
        return v

    @model_validator(mode="after")
    def _long_enough(self) -> Scenario:
        if self.n_ticks < MIN_TICKS:
            raise ValueError(f"duration: {self.duration:g} s is {self.n_ticks} control periods of "
                             f"{self.control_period:g} s; a run is at least {MIN_TICKS} "
                             f"({MIN_TICKS * self.control_period:g} s)")  # fmt: skip
        return self

    @property
    def design_motor(self) -> MotorConfig:
        """The motor the firmware is designed for: ``controller.motor``, else ``motor``."""
        return self.controller.motor or self.motor

    @model_validator(mode="after")
    def _chi_in_range(self) -> Scenario:
        m = self.design_motor
        key = "controller.motor" if self.controller.motor is not None else "motor"
        x = chi_of(m.p, m.psi_f, m.J)
        lo, hi = CHI_RANGE
        if not lo <= x <= hi:
            j_lo, j_hi = chi_of(m.p, m.psi_f, hi), chi_of(m.p, m.psi_f, lo)  # J = 3pψf/(2χ): the same expression
            raise ValueError(f"{key}.J: χ = 3·p·ψf/(2·J) = {x:.4g} rad/s²/A is outside the firmware's "
                             f"[{lo:g}, {hi:g}]; with p = {m.p}, psi_f = {m.psi_f:g} Wb, J must be in "
                             f"[{j_lo:.3g}, {j_hi:.3g}] kg·m²")  # fmt: skip
        return self

    @model_validator(mode="after")
    def _rk4_stable(self) -> Scenario:
        """The plant's RK4 (10 µs substeps) is stable on the electrical pole −R/L only while
        h·R/L < 2.78; refused beyond 2.5, with the smallest L that works."""
        for key, m in (("motor", self.motor), ("controller.motor", self.controller.motor)):
            if m is not None and RK4_SUBSTEP_S * m.R / m.L > RK4_STABLE_HR_L:
                raise ValueError(f"{key}.L: the electrical time constant L/R = {m.L / m.R:.3g} s is too short for "
                                 f"the plant's {RK4_SUBSTEP_S * 1e6:g} µs RK4 substep (h·R/L = "
                                 f"{RK4_SUBSTEP_S * m.R / m.L:.3g} > {RK4_STABLE_HR_L:g}); with R = {m.R:g} Ω, "
                                 f"L must be ≥ {RK4_SUBSTEP_S * m.R / RK4_STABLE_HR_L:.3g} H")  # fmt: skip
        return self

    @property
    def n_ticks(self) -> int:
        return int(round(self.duration / self.control_period))

    @property
    def substeps(self) -> int:
        return int(round(self.control_period / RK4_SUBSTEP_S))

    def resolved_dict(self) -> dict[str, Any]:
        """Every key, defaults filled in, as plain YAML-able data."""
        return self.model_dump(mode="json")


# ----------------------------------------------------------------------------------------------
# Physical reachability
# ----------------------------------------------------------------------------------------------


def voltage_limited_top_speed(motor: MotorConfig, drive: DriveConfig) -> float:
    """Highest steady no-load speed with i_d = 0 and |u_dq| ≤ Vdc/√3: ≈ Vdc/(√3·p·ψf) [rad/s]."""
    return drive.Vdc / math.sqrt(3.0) / (motor.p * motor.psi_f)


def reachability_problems(sc: Scenario) -> list[str]:
    """Reasons the scenario asks for what the motor and drive cannot do (empty when fine)."""
    problems: list[str] = []
    w_top = voltage_limited_top_speed(sc.motor, sc.drive)
    for i, st in enumerate(sc.reference.steps):
        if abs(st.w) > w_top:
            problems.append(
                f"reference.steps[{i}]: {st.w:.1f} rad/s is above the voltage-limited top speed "
                f"{w_top:.1f} rad/s (Vdc/√3 / (p·ψf)); lower it or set allow_unreachable: true"
            )
    t_max = sc.motor.kt * sc.drive.i_max
    w_ref_max = max((abs(s.w) for s in sc.reference.steps), default=0.0)
    loads = [abs(s.torque) * sc.load.scale for s in sc.load.steps]
    loads += [max(abs(r.torque_start), abs(r.torque_end)) * sc.load.scale for r in sc.load.ramps]
    worst = max(loads, default=0.0) + sc.load.coulomb + sc.motor.B * w_ref_max
    if worst > t_max:
        problems.append(
            f"load: {worst:.3f} N·m (load + friction at the reference speed) exceeds what "
            f"±{sc.drive.i_max:g} A can hold ({t_max:.3f} N·m = 1.5·p·ψf·i_max); "
            "raise drive.i_max or set allow_unreachable: true"
        )
    return problems


# ----------------------------------------------------------------------------------------------
# Loading
# ----------------------------------------------------------------------------------------------

SCENARIO_DIR = Path(__file__).resolve().parents[2] / "scenarios"
MAX_SCENARIO_BYTES = 1 << 20


def resolve_scenario_path(name_or_path: str | Path) -> Path:
    """A path as given, or a bare name looked up in the shipped scenarios/ folder."""
    p = Path(name_or_path)
    if p.exists():
        return p
    for cand in (SCENARIO_DIR / p, SCENARIO_DIR / f"{p}.yaml"):
        if cand.exists():
            return cand
    raise ScenarioError(f"{name_or_path}: no such scenario file (shipped: {', '.join(shipped_scenarios())})")


def shipped_scenarios() -> list[str]:
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.yaml"))


def _allowed_keys(model: type[BaseModel], loc: tuple[Any, ...]) -> list[str] | None:
    """Field names of the sub-model that ``loc`` (minus its last item) points into."""
    cur: Any = model
    for part in loc[:-1]:
        if isinstance(part, int):
            continue
        fields = getattr(cur, "model_fields", None)
        if not fields or part not in fields:
            return None
        ann = fields[part].annotation
        cur = _unwrap_model(ann)
        if cur is None:
            return None
    fields = getattr(cur, "model_fields", None)
    return sorted(fields) if fields else None


def _unwrap_model(ann: Any) -> type[BaseModel] | None:
    if isinstance(ann, type) and issubclass(ann, BaseModel):
        return ann
    for arg in getattr(ann, "__args__", ()) or ():
        m = _unwrap_model(arg)
        if m is not None:
            return m
    return None


def _format_loc(loc: tuple[Any, ...]) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out or "(top level)"


def _one_line(file: str, err: ValidationError) -> str:
    e = err.errors(include_url=False)[0]
    loc = tuple(x for x in e["loc"] if not (isinstance(x, str) and x.startswith("function-")))
    # pydantic puts the tag of a union member ("float", "none") into loc; drop such tags
    loc = tuple(x for x in loc if x not in ("float", "int", "none", "str", "bool", "list[...]"))
    where = _format_loc(loc)
    if e["type"] == "extra_forbidden":
        allowed = _allowed_keys(Scenario, loc)
        hint = f"; allowed: {', '.join(allowed)}" if allowed else ""
        return f"{file}: {where}: unknown key{hint}"
    msg = e["msg"].removeprefix("Value error, ")
    got = e.get("input")
    got_r = repr(got)
    got_s = "" if isinstance(got, dict | list) or got is None else f" (got {got_r[:60]}{'…' if len(got_r) > 60 else ''})"
    more = len(err.errors()) - 1
    tail = f" [+{more} more problem{'s' if more > 1 else ''}]" if more else ""
    if not loc:  # a check across fields: its message names them
        return f"{file}: {msg}{tail}"
    return f"{file}: {where}: {msg}{got_s}{tail}"


def parse_scenario(data: Any, file: str = "<scenario>", base_dir: Path | None = None) -> Scenario:
    """Validate a scenario mapping; raises ScenarioError with one line. ``base_dir``: where a
    gains file named by ``controller.gains`` is looked for (the scenario file's folder)."""
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ScenarioError(f"{file}: (top level): must be a mapping of keys, got {type(data).__name__}")
    try:
        sc = Scenario.model_validate(data)
    except ValidationError as err:
        raise ScenarioError(_one_line(file, err)) from None
    _resolve_controller(sc, file, base_dir)
    if not sc.allow_unreachable:
        problems = reachability_problems(sc)
        if problems:
            raise ScenarioError(f"{file}: {problems[0]}")
    return sc


def _resolve_controller(sc: Scenario, file: str, base_dir: Path | None) -> None:
    """Resolve ``controller.gains`` to the law's complete parameter mapping (with the ``base`` its
    unspecified parameters came from), and configure the firmware once, so that whatever it would
    refuse at start-up is refused here, in one line."""
    from firmware_model import GainsError, make_controller, resolve_gains

    spec = sc.controller.gains
    try:
        gains, _ = resolve_gains(sc.controller.name, spec, base_dir)
    except GainsError as exc:
        raise ScenarioError(f"{file}: controller.gains: {exc}") from None
    base = spec.get("base", "tuned") if isinstance(spec, dict) else spec
    if base not in ("tuned", "paper"):
        base = str((Path(base_dir or ".") / Path(base).expanduser()).resolve())
    sc.controller.gains = {"base": base, **gains}
    try:
        make_controller(sc.controller.name, sc.controller.firmware_cfg(), sc.design_motor.model_dump(),
                        sc.control_period, sc.drive.i_max)  # fmt: skip
    except ValueError as exc:
        raise ScenarioError(f"{file}: controller: {exc}") from None


def load_scenario(path: str | Path, overrides: dict[str, Any] | None = None) -> Scenario:
    """Read and validate a scenario file; ``overrides`` are dotted keys (e.g. {"duration": 2})."""
    p = resolve_scenario_path(path)
    try:
        data = read_yaml_file(p, "scenario", MAX_SCENARIO_BYTES)
    except YamlFileError as exc:
        raise ScenarioError(str(exc)) from None
    if data is None:
        raise ScenarioError(f"{p}: the file is empty; a scenario is a mapping of keys (see scenarios/paper_dist.yaml)")
    if isinstance(data, dict):
        for key, value in (overrides or {}).items():
            _set_dotted(data, key, value)
    return parse_scenario(data, str(p), p.resolve().parent)


def _set_dotted(data: dict[str, Any], key: str, value: Any) -> None:
    """Set a dotted key; setting one gain under a set name or file keeps it as the ``base``."""
    parts = key.split(".")
    cur = data
    for i, part in enumerate(parts[:-1]):
        nxt = cur.get(part)
        if not isinstance(nxt, dict):
            is_gain_set = parts[: i + 1] == ["controller", "gains"] and isinstance(nxt, str)
            nxt = {"base": nxt} if is_gain_set else {}
            cur[part] = nxt
        cur = nxt
    cur[parts[-1]] = value
