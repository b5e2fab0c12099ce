"""The plan of ``pmsm-hil sweep``: its plant keys, ranges and points, and the run of each.

A sweep measures how each controller degrades when the plant is not the one it was designed
for. Grids or seeded Monte-Carlo draws over plant keys only; the firmware keeps its nominal design
(``controller.motor`` is pinned to the scenario's motor), so what changes is the plant the
controller meets: the robustness SMC is credited with, measured. The runs are lockstep runs on
the tune's Dask engine; every row says how to reproduce it with ``pmsm-hil run --lockstep``.
"""

from __future__ import annotations

import itertools
import math
import shlex
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from emulator.study.cases import gains_label
from emulator.study.jobs import RunJob


class SweepError(Exception):
    """Bad input to a sweep; ``str()`` is one line."""


@dataclass(frozen=True)
class SweepKey:
    key: str  # the scenario key
    unit: str
    doc: str
    integer: bool = False


#: The plant keys a sweep may vary (the controller's design stays nominal).
SWEEP_KEYS: dict[str, SweepKey] = {k.key: k for k in (
    SweepKey("motor.R", "Ω", "stator resistance"),
    SweepKey("motor.L", "H", "d = q inductance"),
    SweepKey("motor.psi_f", "Wb", "PM flux linkage (torque constant 1.5·p·ψf)"),
    SweepKey("motor.J", "kg·m²", "rotor + load inertia"),
    SweepKey("motor.B", "N·m·s", "viscous friction"),
    SweepKey("load.scale", "1", "every load step's and ramp's torque × this"),
    SweepKey("load.coulomb", "N·m", "Coulomb friction"),
    SweepKey("sensors.speed_noise_std", "rad/s", "speed sensor noise (Gaussian σ)"),
    SweepKey("sensors.current_noise_std", "A", "current sensor noise (Gaussian σ)"),
    SweepKey("sensors.encoder_bits", "bits", "encoder resolution (speed_from_encoder quantises the speed)", True),
    SweepKey("control_period", "s", "control period (a multiple of 10 µs); the controller is sampled at it", False),
    SweepKey("faults.extra_delay_ticks", "periods", "transport delay of every frame (delay probability 1 "
             "unless the scenario sets one)", True),
)}  # fmt: skip


@dataclass(frozen=True)
class Vary:
    key: str
    lo: float
    hi: float
    n: int | None  # grid points; None = Monte-Carlo only

    def grid(self) -> list[float]:
        vals = [self.lo] if self.n == 1 else list(np.linspace(self.lo, self.hi, int(self.n or 0)))
        if SWEEP_KEYS[self.key].integer:
            vals = list(dict.fromkeys(int(round(v)) for v in vals))
        return [float(v) if not SWEEP_KEYS[self.key].integer else int(v) for v in vals]


def parse_vary(text: str, monte_carlo: bool) -> Vary:
    """``KEY=LO:HI:N`` (``KEY=LO:HI`` with Monte-Carlo). Raises SweepError naming what is allowed."""
    if "=" not in text:
        raise SweepError(f"--vary {text}: expected KEY=LO:HI:N, e.g. --vary motor.J=0.5e-4:8e-4:5")
    key, spec = (x.strip() for x in text.split("=", 1))
    if key not in SWEEP_KEYS:
        raise SweepError(f"--vary {text}: {key!r} is not a plant key a sweep varies; allowed: {', '.join(SWEEP_KEYS)}")
    parts = spec.split(":")
    if len(parts) not in (2, 3) or (len(parts) == 2 and not monte_carlo):
        raise SweepError(f"--vary {text}: expected LO:HI:N (N grid points){' or LO:HI' if monte_carlo else ''}")
    if len(parts) == 3 and monte_carlo:
        raise SweepError(f"--vary {text}: with --monte-carlo the draws are uniform in LO:HI; a grid count N "
                         "means nothing there (give LO:HI, or leave --monte-carlo out for a grid)")  # fmt: skip
    try:
        lo, hi = float(parts[0]), float(parts[1])
        n = int(parts[2]) if len(parts) == 3 else None
    except ValueError:
        raise SweepError(f"--vary {text}: LO and HI are numbers and N an integer") from None
    if not (math.isfinite(lo) and math.isfinite(hi)) or hi < lo:
        raise SweepError(f"--vary {text}: the range is empty (LO must be ≤ HI, both finite)")
    if n is not None and not 1 <= n <= 10000:
        raise SweepError(f"--vary {text}: N must be in [1, 10000]")
    if n is not None and n > 1 and hi == lo:
        raise SweepError(f"--vary {text}: {n} points of an empty range (LO = HI)")
    return Vary(key, lo, hi, n)


def points(varies: list[Vary], monte_carlo: int = 0, seed: int = 1) -> list[dict[str, float | int]]:
    """The plant variations: the grid's Cartesian product, or ``monte_carlo`` seeded uniform draws."""
    if not varies:
        return [{}]
    if monte_carlo:
        rng = np.random.default_rng(seed)
        out = []
        for _ in range(monte_carlo):
            p: dict[str, float | int] = {}
            for v in varies:
                if SWEEP_KEYS[v.key].integer:
                    p[v.key] = int(rng.integers(int(math.ceil(v.lo)), int(math.floor(v.hi)) + 1))
                else:
                    p[v.key] = float(rng.uniform(v.lo, v.hi))
            out.append(p)
        return out
    keys = [v.key for v in varies]
    return [dict(zip(keys, combo, strict=True)) for combo in itertools.product(*(v.grid() for v in varies))]


def plant_overrides(sc: Any, point: dict[str, float | int]) -> dict[str, Any]:
    """The scenario overrides of one point: the varied keys, the firmware pinned to the nominal
    motor, and a transport delay on every frame where one is varied and the scenario has none."""
    ov: dict[str, Any] = {"controller.motor": sc.design_motor.model_dump()}
    ov.update(point)
    if "faults.extra_delay_ticks" in point and sc.faults.delay_probability == 0.0:
        ov["faults.delay_probability"] = 1.0
    return ov


@dataclass
class SweepOptions:
    scenario: str  # resolved path
    controllers: tuple[str, ...]
    gains: tuple[str, ...]  # set names or gains files' absolute paths
    varies: tuple[Vary, ...]
    out: Path
    monte_carlo: int = 0
    seed: int = 1
    workers: int = 0
    scheduler: str | None = None
    duration: float | None = None
    progress: bool = True
    command: str = ""


def run_command(opts: SweepOptions, controller: str, gains: str, ov: dict[str, Any]) -> str:
    """The ``pmsm-hil run --lockstep`` command that reproduces one row."""
    import yaml

    args = ["pmsm-hil", "run", opts.scenario, "--lockstep", "--controller", controller, "--gains", gains]
    if opts.duration is not None:
        args += ["--duration", f"{opts.duration:g}"]
    for k, v in ov.items():
        text = yaml.safe_dump(v, default_flow_style=True, width=10_000).strip().removesuffix("...").strip()
        args += ["--set", f"{k}={text}"]
    return shlex.join(args)


def plan(opts: SweepOptions) -> list[tuple[dict[str, Any], RunJob]]:
    """Every run of the sweep: (its row's identity, its job). Loads each run's scenario first, so
    that a value a scenario refuses is refused before anything runs (SweepError, one line)."""
    from emulator.run.scenario import ScenarioError, load_scenario

    base_ov = {"duration": opts.duration} if opts.duration is not None else {}
    nominal = load_scenario(opts.scenario, base_ov)
    pts = points(list(opts.varies), opts.monte_carlo, opts.seed)
    runs = []
    for i, p in enumerate(pts):
        ov = plant_overrides(nominal, p)
        for g in opts.gains:
            for c in opts.controllers:
                full = {**base_ov, "controller.name": c, "controller.gains": g, **ov}
                try:
                    load_scenario(opts.scenario, full)
                except ScenarioError as exc:
                    shown = ", ".join(f"{k}={v:g}" for k, v in p.items())
                    raise SweepError(f"sweep point {i} ({shown}): {exc}") from None
                ident = {"point": i, "controller": c, "gains": gains_label(g), **p,
                         "command": run_command(opts, c, g, ov)}  # fmt: skip
                runs.append((ident, RunJob(opts.scenario, full, gains_label(g))))
    return runs
