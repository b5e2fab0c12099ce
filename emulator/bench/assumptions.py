"""The report's "Assumptions and readings" section: every assumption, reading and convention the
benchmark's numbers rest on, each with its alternative and where it matters, generated from the
resolved scenarios, the gain sets and the tuned set's protocol (nothing here is a finished
sentence with a number in it: every number is computed from the inputs).

Each item is a dict ``{"topic", "reading", "alternative", "matters"}`` (what we assume or read;
the other reading; where the choice shows in the results). The paper ("Sliding-Mode Control
Strategies for PMSM: Benchmarking and Comparative Simulation Study") is cited by section and
table name.
"""

from __future__ import annotations

import math
import re
import shlex
from collections.abc import Callable
from pathlib import Path
from typing import Any

from emulator.analysis.metrics import BAND, CONVENTIONS, STEADY_WINDOW_S, BoundTrajectory
from emulator.physics.params import RK4_SUBSTEP_S
from emulator.run.scenario import EsoConfig, Scenario, voltage_limited_top_speed
from firmware_model.laws import LAWS, PAPER_NAMES, RPM_PER_RAD_S, law_params, reaching_problems
from firmware_model.params import ESO_INPUTS, resolve
from firmware_model.qformats import LONG_GUARD, Q_A, Q_I, Q_W
from firmware_model.smc_float import gl_weights

Item = dict[str, str]
#: the options the tuned set may switch on that the paper's reading has off (laws.py kinds option/switch)
OPTION_NAMES: tuple[str, ...] = ("phi", "anti_windup", "e_int", "tau_d")
#: the gains (where their unit is 1/s) whose product with Ts is the phase [rad] one sample costs at that corner
CORNER_GAINS: tuple[str, ...] = ("c", "lam", "w")


# ----------------------------------------------------------------------------------------------
# small helpers


def _n(x: float, digits: int = 4) -> str:
    """A number with ``digits`` significant digits, no trailing zeros."""
    return f"{x:.{digits}g}"


def _ms(seconds: float) -> str:
    """A time [s] as ms (or µs below 0.1 ms)."""
    if abs(seconds) >= 1.0:
        return f"{seconds:.3g} s"
    return f"{seconds * 1e6:.3g} µs" if abs(seconds) < 1e-4 else f"{seconds * 1e3:.3g} ms"


def _law(name: str) -> str:
    return PAPER_NAMES.get(name, name)


def _item(topic: str, reading: str, alternative: str, matters: str) -> Item:
    return {"topic": topic, "reading": reading, "alternative": alternative, "matters": matters}


def _grouped(scenarios: dict[str, Scenario], text: Callable[[Scenario], str]) -> str:
    """``text(scenario)`` once when every scenario gives the same, else per group of scenarios."""
    groups: dict[str, list[str]] = {}
    for label, sc in scenarios.items():
        groups.setdefault(text(sc), []).append(label)
    if len(groups) == 1:
        return next(iter(groups))
    return "; ".join(f"{', '.join(labels)}: {t}" for t, labels in groups.items())


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return _n(v)
    return str(v)


def _off(v: Any) -> bool:
    """An option at its as-printed value (0, false)."""
    return v is False or (not isinstance(v, bool) and isinstance(v, (int, float)) and v == 0)


def _laws_in(gain_sets: dict[str, dict[str, dict]]) -> list[str]:
    """The controllers any set has, in the laws table's order."""
    return [c for c in LAWS if any(c in s for s in gain_sets.values())]


def _per_set(gain_sets: dict[str, dict[str, dict]], controller: str, param: str) -> str:
    """``param`` of ``controller`` in each set, as "v (set), …", sets with equal values joined."""
    groups: dict[str, list[str]] = {}
    for label, s in gain_sets.items():
        if controller in s and param in s[controller]:
            groups.setdefault(_value(s[controller][param]), []).append(label)
    return ", ".join(f"{v} ({' and '.join(labels)})" for v, labels in groups.items())


def _first_step(sc: Scenario) -> tuple[float, float | None, float]:
    """(target [rad/s], the number as written in r/min or None, time [s]) of the first reference step."""
    st = sc.reference.steps[0]
    return st.w, st.rpm, st.t


def _bound_rise(sc: Scenario) -> float | None:
    """The time-optimal 10–90 % rise [s] of the first step at ±Imax (metrics.BoundTrajectory)."""
    target, _, t_step = _first_step(sc)
    load0 = 0.0
    for s in sc.load.steps:
        if s.t <= t_step:
            load0 = s.torque * sc.load.scale
    m = sc.motor
    bt = BoundTrajectory(0.0, target, kt=m.kt, i_max=sc.drive.i_max, J=m.J, B=m.B, T_L0=load0)
    t10, t90 = bt.time_to(0.1 * target), bt.time_to(0.9 * target)
    return None if t10 is None or t90 is None else t90 - t10


# ----------------------------------------------------------------------------------------------
# the topics


def reference_item(scenarios: dict[str, Scenario]) -> Item:
    """The speed reference: 700 r/min rather than the printed 700 rad/s, with the back-EMF that
    the printed number would need against Vdc/√3 and the voltage-limited top speed."""

    def reading(sc: Scenario) -> str:
        w, rpm, t = _first_step(sc)
        num = rpm if rpm is not None else w * RPM_PER_RAD_S
        return f"a step 0 → {_n(num)} r/min ({_n(w)} rad/s) at t = {_n(t)} s"

    def alternative(sc: Scenario) -> str:
        w, rpm, _ = _first_step(sc)
        num = rpm if rpm is not None else w * RPM_PER_RAD_S
        m, d = sc.motor, sc.drive
        emf = m.p * num * m.psi_f
        vmax = d.Vdc / math.sqrt(3.0)
        top = voltage_limited_top_speed(m, d)
        return (f"{_n(num)} rad/s: its back-EMF p·ω·ψf = {_n(m.p)}·{_n(num)}·{_n(m.psi_f)} = {_n(emf)} V is "
                f"{_n(emf / vmax, 3)}× the inverter's Vdc/√3 = {_n(vmax)} V; the voltage-limited top speed "
                f"Vdc/(√3·p·ψf) is {_n(top)} rad/s ({_n(top * RPM_PER_RAD_S)} r/min), so the printed "
                "number is unreachable")  # fmt: skip

    def matters(sc: Scenario) -> str:
        w, _, _ = _first_step(sc)
        m, d = sc.motor, sc.drive
        emf = m.p * w * m.psi_f
        vmax = d.Vdc / math.sqrt(3.0)
        rise = _bound_rise(sc)
        tail = (
            f"; the fastest 10–90 % rise ±{_n(d.i_max)} A allows for this step is {_ms(rise)}" if rise else ""
        )
        return (
            f"every index: ISE and ITSE scale with the step squared, IAE and ITAE with the step; at "
            f"{_n(w)} rad/s the back-EMF is {_n(emf)} V, {_n(100 * emf / vmax, 3)} % of Vdc/√3{tail}"
        )

    return _item(
        "Speed reference",
        _grouped(scenarios, reading) + '. The paper prints the reference as rad/s in section "PMSM System '
        'and Objectives" (Modeling Assumptions) and as r/min in "Step Response without Load Disturbance"; '
        "we take r/min, the reachable reading",
        _grouped(scenarios, alternative),
        _grouped(scenarios, matters),
    )


def units_item(gain_sets: dict[str, dict[str, dict]]) -> Item:
    """The units the laws are evaluated in (each law's ``units`` reading) and those of the indices."""
    with_units, without = [], []
    choices: tuple[str, ...] = ()
    doc = ""
    for c in _laws_in(gain_sets):
        spec = law_params(c)
        if "units" in spec:
            choices, doc = spec["units"].choices, spec["units"].doc
            with_units.append(f"{_law(c)}: {_per_set(gain_sets, c, 'units')}")
        else:
            without.append(_law(c))
    in_use = {v for s in gain_sets.values() for g in s.values() for k, v in g.items() if k == "units"}
    others = [ch for ch in choices if ch not in in_use] or list(choices)
    reading = "; ".join(with_units)
    if without:
        reading += f"; {', '.join(without)}: rad/s (no units reading)"
    reading += (f". Indices are reported in r/min units ({CONVENTIONS['error']}), the paper's tables "
                "(tab:perf_idx_nodist, tab:perf_idx_dist) read as r/min units")  # fmt: skip
    exps = []
    for c in _laws_in(gain_sets):
        spec = law_params(c)
        if "units" not in spec:
            continue
        names = [p for p in ("a", "b", "alpha") if p in spec]
        for label, s in gain_sets.items():
            if c in s and names:
                exps.append(
                    f"{_law(c)} {label}: " + ", ".join(f"{spec[p].symbol} = {_n(s[c][p])}" for p in names)
                )
    return _item(
        "Units of the laws' power terms",
        reading,
        f"{' or '.join(others)} ({doc})",
        "every power-law term |x|^p: read in r/min it is (60/2π)^p times its rad/s value before the result is "
        "converted back, and the branch point |s| = 1 of the CSMC/ISMC reaching law moves to 1 r/min"
        + (f" (exponents: {'; '.join(exps)})" if exps else "")
        + '; the law-implied times of "Why our numbers differ" are shown in both readings',
    )


def plant_item(scenarios: dict[str, Scenario]) -> Item:
    """The plant: motor, drive (current loop, voltage and current limits), integration, load."""

    def reading(sc: Scenario) -> str:
        m, d = sc.motor, sc.drive
        chi = 1.5 * m.p * m.psi_f / m.J
        tau = 1.0 / (2.0 * math.pi * d.current_bandwidth_hz)
        return (f"surface PMSM in dq: R = {_n(m.R)} Ω, L = {_n(m.L)} H, ψf = {_n(m.psi_f)} Wb, p = {m.p}, "
                f"J = {_n(m.J)} kg·m², B = {_n(m.B)} N·m·s (Kt = 1.5·p·ψf = {_n(m.kt)} N·m/A, "
                f"χ = {_n(chi)} rad/s² per A); the drive's PI current loop, pole-matched to "
                f"{_n(d.current_bandwidth_hz)} Hz (first order, τ = {_ms(tau)}); the inverter limit "
                f"|u_dq| ≤ Vdc/√3 = {_n(d.Vdc / math.sqrt(3.0))} V; i_q* clamped to ±{_n(d.i_max)} A; RK4 in "
                f"{sc.substeps} substeps of {_ms(RK4_SUBSTEP_S)} per control period {_ms(sc.control_period)}")  # fmt: skip

    def matters(sc: Scenario) -> str:
        d = sc.drive
        tau = 1.0 / (2.0 * math.pi * d.current_bandwidth_hz)
        rise = _bound_rise(sc)
        part = (
            f"the time-optimal rise {_ms(rise)} is {_n(rise / tau, 3)} current-loop time constants; "
            if rise
            else ""
        )
        return (
            f"{part}the current loop's lag and the ±{_n(d.i_max)} A clamp shape every fast transient; the "
            "voltage limit binds only where L·di/dt plus the back-EMF reach Vdc/√3"
        )

    return _item(
        "Plant, drive and solver",
        _grouped(scenarios, reading)
        + " (the motor of Table tab:pmsm_params; a fixed-step RK solver at 10 µs as "
        'in section "Simulation")',
        "the paper draws an inverter in its closed-loop figure but states no current-loop design, inverter "
        "model or clamp implementation: an ideal current source (i_q = i_q*, no voltage limit) is the other reading",
        _grouped(scenarios, matters),
    )


def eso_item(scenarios: dict[str, Scenario]) -> Item:
    """The ESO: form, poles, gains, bandwidth, input, enabled."""
    scenario_sets_input = "input" in EsoConfig.model_fields

    def reading(sc: Scenario) -> str:
        d = resolve(sc.controller.name, sc.controller.firmware_cfg(), sc.design_motor.model_dump(),
                    sc.control_period, sc.drive.i_max)  # fmt: skip
        l1, l2 = d.eso_gains
        pole = math.exp(-d.eso_bandwidth * d.Ts)
        state = "enabled" if d.eso_enabled else "disabled (d̂ = 0, no feed-forward)"
        where = ("set by controller.eso.input" if scenario_sets_input
                 else "fixed by ESO_DEFAULTS in firmware_model/params.py; the scenario schema has no key for it")  # fmt: skip
        return (f"{state}: a linear extended state observer of ω and the lumped disturbance d (ω̇ = χ·i_q + d), "
                f"Euler form, both error poles at z = exp(−ω_o·Ts) = {_n(pole)} with ω_o = "
                f"{_n(d.eso_bandwidth)} rad/s (L1 = {_n(l1)}, L2 = {_n(l2)} 1/s); its current input is the "
                f"{d.eso_input} i_q{'' if d.eso_input == 'measured' else '*'} ({where}); every law adds "
                "iq_ff = −d̂/χ")  # fmt: skip

    def alternative(sc: Scenario) -> str:
        d = resolve(sc.controller.name, sc.controller.firmware_cfg(), sc.design_motor.model_dump(),
                    sc.control_period, sc.drive.i_max)  # fmt: skip
        other = [i for i in ESO_INPUTS if i != d.eso_input]
        return (f"input {' or '.join(other)} (the last i_q* command); another bandwidth; no observer "
                "(eso.enabled: false). The paper names an ESO for feed-forward \"in all cases\" (section "
                "\"Simulation\") but gives neither its form, gains nor bandwidth")  # fmt: skip

    def matters(sc: Scenario) -> str:
        bw = sc.controller.eso.bandwidth
        return (
            f"load-step dips and recoveries, the steady-state error under load, STSMC's u_eq (T̂_L from d̂); "
            f"the observer's time constant 1/ω_o = {_ms(1.0 / bw)}"
        )

    return _item("Extended state observer", _grouped(scenarios, reading), _grouped(scenarios, alternative),
                 _grouped(scenarios, matters))  # fmt: skip


def delay_item(scenarios: dict[str, Scenario], gain_sets: dict[str, dict[str, dict]]) -> Item:
    """The one-sample computation delay of the tick contract, and the phase it costs each set."""
    ts = {sc.control_period for sc in scenarios.values()}
    Ts = min(ts) if ts else 1e-4
    lags = []
    for label, s in gain_sets.items():
        worst = max(((float(g[p]) * Ts, c, p) for c, g in s.items() for p in CORNER_GAINS
                     if p in law_params(c) and law_params(c)[p].unit == "1/s"), default=None)  # fmt: skip
        if worst:
            x, c, p = worst
            lags.append(f"{label}: {_law(c)} {law_params(c)[p].symbol}·Ts = {_n(x, 3)} rad")

    def reading(sc: Scenario) -> str:
        return (
            f"one control period ({_ms(sc.control_period)}): the command computed from sample k is applied "
            "from tick k + 1 on (docs/design.md §2, the tick contract), the same in real time and lockstep"
        )

    return _item(
        "Computation delay",
        _grouped(scenarios, reading),
        "no delay (a controller evaluated inside the plant's solver step); the paper does not say",
        "the phase margin of the fast laws: one sample costs ω·Ts rad at frequency ω; the largest surface "
        "corner × Ts per set — " + "; ".join(lags),
    )


def fixed_point_item(scenarios: dict[str, Scenario], gain_sets: dict[str, dict[str, dict]]) -> Item:
    """The integer firmware: Q formats, long integrators, the smallest per-sample increments."""
    sc = next(iter(scenarios.values()), None)
    q_long = Q_I + LONG_GUARD
    incs = []
    if sc is not None:
        m = sc.design_motor
        chi = 1.5 * m.p * m.psi_f / m.J
        for label, s in gain_sets.items():
            g = s.get("terminal")
            if g:
                inc = float(g["k"]) * sc.control_period / chi
                incs.append(f"{label}: TSMC k·Ts/χ = {_n(inc, 3)} A per sample = {_n(inc * 2**Q_I, 3)} LSB of "
                            f"Q{Q_I}, {_n(inc * 2**q_long, 3)} LSB of Q{q_long}")  # fmt: skip
    return _item(
        "Fixed-point firmware",
        f"the laws and the ESO run in integers (firmware_model/QFORMATS.md): ω, e in Q{Q_W} rad/s, currents in "
        f"Q{Q_I} A, ė and d̂ in Q{Q_A} rad/s², integrators as Q{q_long} int64 accumulators; a float twin of every "
        "law (firmware_model/smc_float.py) agrees step by step within the bound stated in QFORMATS.md",
        'floating point throughout (the paper\'s MATLAB/Simulink, section "Simulation")',
        "small gains: "
        + ("; ".join(incs) if incs else "none given")
        + "; arithmetic saturations are counted "
        "per run (results' `saturations`)",
    )


def memory_item(scenarios: dict[str, Scenario], gain_sets: dict[str, dict[str, dict]]) -> Item:
    """FOSMC's Grünwald–Letnikov memory N against the run, and what truncation does to D^(−α)."""
    sc = next(iter(scenarios.values()), None)
    if sc is None or not any("fractional" in s for s in gain_sets.values()):
        return _item("FOSMC Grünwald–Letnikov memory", "no fractional law in the gain sets", "–", "–")
    Ts, dur = sc.control_period, sc.duration
    n_run = max(2, round(dur / Ts))
    parts, effects = [], []
    for label, s in gain_sets.items():
        g = s.get("fractional")
        if not g:
            continue
        mem = int(g["memory"])
        cover = "the whole run" if mem >= n_run else f"{_n(100 * mem / n_run, 3)} % of the run"
        parts.append(f"{label}: N = {mem} samples = {_ms(mem * Ts)}, {cover} ({_n(dur)} s = {n_run} samples)")
        w = gl_weights(-float(g["alpha"]), n_run)
        full = math.fsum(w)
        share = math.fsum(w[:mem]) / full
        tenth = math.fsum(w[: max(1, mem // 10)]) / full
        effects.append(f"{label} (α = {_n(g['alpha'])}): {_n(100 * share, 3)} % with N, {_n(100 * tenth, 3)} % "
                       f"with N/10 = {max(1, mem // 10)}")  # fmt: skip
    doc = law_params("fractional")["memory"].doc
    return _item(
        "FOSMC Grünwald–Letnikov memory",
        "; ".join(parts) + f" ({doc})",
        "the paper's sums run from t0 (section FOSMC): a memory shorter than the run truncates them, one "
        "multiply–accumulate per sample of memory per sum and step",
        "the fractional integral's low-frequency gain, so FOSMC's steady state and its indices: a constant "
        "error's D^(−α) reaches, at the run's end, this share of its full-history value — "
        + "; ".join(effects),
    )


def load_item(scenarios: dict[str, Scenario]) -> Item:
    """The load profile of each scenario."""

    def reading(sc: Scenario) -> str:
        steps = sc.load.steps
        if not steps:
            return "no load torque"
        return ", ".join(f"T_L = {_n(st.torque * sc.load.scale)} N·m from {_n(st.t)} s" for st in steps)

    def alternative(sc: Scenario) -> str:
        steps = sc.load.steps
        if len(steps) < 2:
            return "–"
        first, last = steps[0].torque * sc.load.scale, steps[-1].torque * sc.load.scale
        times = ", ".join(_n(st.t) for st in steps)
        return (
            f'the paper gives the instants ({times} s, its benchmark pipeline figure in section "Simulation") '
            f'and the rated load (section "PMSM System and Objectives") only: the load reversed to '
            f"{_n(-first)} N·m at {_n(steps[-1].t)} s instead of {_n(last)} N·m is the other reading"
        )

    return _item("Load profile", _grouped(scenarios, reading), _grouped(scenarios, alternative),
                 "the load-step dips, recoveries and steady-state errors, and every whole-run index of the "
                 "disturbed case")  # fmt: skip


def readings_items(gain_sets: dict[str, dict[str, dict]]) -> list[Item]:
    """One item per parameter of kind ``reading`` of every law: in use per set, the alternatives, its doc."""
    out = []
    for c in _laws_in(gain_sets):
        for p in LAWS[c]:
            if p.kind != "reading":
                continue
            used = {s[c][p.name] for s in gain_sets.values() if c in s}
            alts = [ch for ch in p.choices if ch not in used] or [
                ch for ch in p.choices if ch != p.choices[0]
            ]
            first = (
                "the first choice, the most faithful reading"
                if p.choices[0] in used
                else "not the first choice"
            )
            out.append(_item(
                f"{_law(c)} reading `{p.name}` ({p.symbol})",
                f"{_per_set(gain_sets, c, p.name)}; {first}",
                ", ".join(alts),
                f"{_law(c)}'s law (section {_law(c)}): {p.doc}",
            ))  # fmt: skip
    return out


def options_items(gain_sets: dict[str, dict[str, dict]], reference: str = "paper") -> list[Item]:
    """The options another set switches on that the reference set (the paper's reading) has off."""
    ref = gain_sets.get(reference) or next(iter(gain_sets.values()), {})
    ref_label = reference if reference in gain_sets else next(iter(gain_sets), "")
    out = []
    for opt in OPTION_NAMES:
        on: list[str] = []
        off_laws: list[str] = []
        docs: dict[str, list[str]] = {}
        for c in _laws_in(gain_sets):
            spec = law_params(c)
            if opt not in spec:
                continue
            docs.setdefault(spec[opt].doc, []).append(_law(c))
            if c in ref and _off(ref[c][opt]):
                off_laws.append(_law(c))
            for label, s in gain_sets.items():
                if label != ref_label and c in s and c in ref and _off(ref[c][opt]) and not _off(s[c][opt]):
                    unit = spec[opt].unit
                    u = f" {unit}" if unit and not unit.startswith("unit") else ""
                    on.append(f"{_law(c)} {_value(s[c][opt])}{u} ({label})")
        if not off_laws and not on:
            continue
        out.append(_item(
            f"Option `{opt}`",
            f"off in the {ref_label} set ({', '.join(off_laws) or 'none'}); on: {', '.join(on) or 'nowhere'}",
            "off, as the paper prints the laws" if on else "on (a project option)",
            next(iter(docs)) if len(docs) == 1 else "; ".join(f"{', '.join(cs)}: {d}" for d, cs in docs.items()),
        ))  # fmt: skip
    return out


def metrics_item() -> Item:
    """The metrics' conventions (emulator/analysis/metrics.py CONVENTIONS)."""
    keys = ("error", "windows", "rise", "settling", "overshoot", "steady_state", "integration")
    return _item(
        "Metrics",
        "; ".join(f"{k}: {CONVENTIONS[k]}" for k in keys if k in CONVENTIONS)
        + f" (band {_n(100 * BAND)} %, steady-state window {_ms(STEADY_WINDOW_S)}); the bound: {CONVENTIONS['bound']}",
        "the paper states the 2 % band (each law's section) but not the rise levels, the integration window "
        "or the time origin of ITSE/ITAE",
        "every index and time; the whole-run indices (full_run) are the ones set beside the paper's tables",
    )


def _group_controllers(per: dict[str, str]) -> str:
    groups: dict[str, list[str]] = {}
    for c, text in per.items():
        groups.setdefault(text, []).append(_law(c))
    if len(groups) == 1:
        return f"all {len(per)} laws: {next(iter(groups))}"
    return "; ".join(f"{', '.join(cs)}: {t}" for t, cs in groups.items())


def protocol_item(protocol: dict | None, training: list[str], gain_sets: dict[str, dict[str, dict]]) -> Item:
    """The tuned set's protocol: tuner, sampler, budget, seed, cost, constraints, training scenarios."""
    from emulator.study.cost import TERMS
    from emulator.study.space import PAPER_WINDOWS, searchable

    if not protocol or not protocol.get("controllers"):
        return _item("Tuning protocol of the tuned set", "none given: the tuned set's provenance is not stated "
                     "in this report", "–", "every number of the tuned set")  # fmt: skip
    ctl = protocol["controllers"]
    settings = {c: (f"sampler {p.get('sampler')}, {p.get('trials')} trials, seed {p.get('seed')}, batch "
                    f"{p.get('batch')}, start {p.get('start')}, cost {p.get('cost')}, scenarios "
                    f"{', '.join(p.get('scenarios') or [])}") for c, p in ctl.items()}  # fmt: skip
    fixes = {c: ", ".join(f"{k} = {_value(v)}" for k, v in (p.get("fix") or {}).items()) or "none"
             for c, p in ctl.items()}  # fmt: skip
    searched = {}
    for c, p in ctl.items():
        if c in LAWS:
            names = p.get("params") or [n for n in searchable(c) if n not in (p.get("fix") or {})]
            searched[c] = ", ".join(names)
    results = ", ".join(f"{_law(c)} {_n(p['best_cost'])} (start {_n(p['start_cost'])})"
                        for c, p in ctl.items() if p.get("best_cost") is not None)  # fmt: skip
    terms = re.findall(r"[\d.]+·(\w+)", protocol.get("cost_formula") or "")
    term_text = "; ".join(f"{t} = {TERMS[t]}" for t in terms if t in TERMS)
    windows = ", ".join(f"{_law(c)} {law_params(c)[p].symbol} ∈ [{_n(lo)}, {_n(hi)}]"
                        for (c, p), (lo, hi) in PAPER_WINDOWS.items())  # fmt: skip
    conditions = " ".join((reaching_problems.__doc__ or "").split())
    conditions = conditions.split(":", 1)[1].strip().rstrip(".") if ":" in conditions else conditions
    held = []
    for label, s in gain_sets.items():
        broken = {c: reaching_problems(c, g) for c, g in s.items()}
        bad = [f"{_law(c)}: {'; '.join(v)}" for c, v in broken.items() if v]
        held.append(f"{label}: {'all hold' if not bad else ', '.join(bad)}")
    tuned_on = sorted({s for p in ctl.values() for s in (p.get("scenarios") or [])})
    agree = (
        ""
        if not training or sorted(training) == tuned_on
        else (
            f" (the training scenarios given, {', '.join(training)}, differ from the protocol's {', '.join(tuned_on)})"
        )
    )
    return _item(
        "Tuning protocol of the tuned set",
        f"pmsm-hil tune on Optuna {protocol.get('optuna') or '?'} ({protocol.get('engine') or '?'}); "
        f"{_group_controllers(settings)}; fixed (--fix): {_group_controllers(fixes)}; searched: "
        f"{'; '.join(f'{_law(c)} {v}' for c, v in searched.items())}; cost '{protocol.get('cost')}' = "
        f"{protocol.get('cost_formula') or '?'} ({term_text}); best cost {results}{agree}",
        "the paper's gains (Table tab:ctrl_tuning_values), chosen by the guidelines of section \"Parameter "
        'Selection and Tuning Guidelines" with no stated cost, budget or search',
        f"every tuned-set number. Trials that break a design condition the paper states are pruned "
        f"(firmware_model.laws.reaching_problems: {conditions}); the search windows {windows} "
        f"(emulator/study/space.py); the conditions in the sets: {'; '.join(held)}",
    )


def heldout_item(training: list[str], heldout: list[dict], hashes: dict[str, str] | None) -> Item:
    """The held-out scenarios and whether they are disjoint from the training ones."""
    names = [h["name"] for h in heldout]
    if not heldout:
        return _item(
            "Held-out scenarios",
            f"none: the tuned set is measured only on {', '.join(training) or 'its training scenarios'}, the "
            "scenarios it was tuned on, so its indices are in-sample",
            "scenarios the tune did not see (another load, reference or plant)",
            "how far the tuned set's numbers carry beyond its training cost",
        )
    shared = sorted(set(names) & set(training))
    same_content: list[str] = []
    if hashes:
        for h in names:
            for t in training:
                if h != t and h in hashes and t in hashes and hashes[h] == hashes[t]:
                    same_content.append(f"{h} = {t}")
    verdict = ("disjoint from the training scenarios by name" if not shared
               else f"NOT disjoint: {', '.join(shared)} are also training scenarios")  # fmt: skip
    if hashes:
        checked = [n for n in names if n in hashes]
        verdict += (f"; by content hash: {'identical to a training scenario: ' + ', '.join(same_content) if same_content else 'disjoint'}"
                    f" ({len(checked)} of {len(names)} hashed)")  # fmt: skip
    listed = "; ".join(f"{h['name']} ({h.get('description') or 'no description'})" for h in heldout)
    return _item(
        "Held-out scenarios",
        f"{listed}: {verdict}; training: {', '.join(training) or 'none given'}",
        "measuring the tuned set on its training scenarios only (in-sample)",
        "whether the tuned set's advantage is a property of the gains or of the scenarios they were fitted to",
    )


def assumptions(
    scenarios: dict[str, Scenario],
    gain_sets: dict[str, dict[str, dict]],
    *,
    training: list[str],
    heldout: list[dict],
    protocol: dict | None,
    hashes: dict[str, str] | None = None,
) -> list[Item]:
    """Every assumption and reading of the benchmark, generated from its inputs.

    scenarios: label → resolved Scenario (the plant, drive, reference, ESO of the runs); gain_sets:
    label (paper, tuned, …) → controller → complete gains; training: the tuned set's tuning
    scenarios; heldout: [{"name", "description"}] of scenarios the tune did not see; protocol: the
    tuned set's protocol (:func:`tuned_protocol`) or None; hashes: scenario name → content hash.
    Returns items {"topic", "reading", "alternative", "matters"}.
    """
    items = [
        reference_item(scenarios),
        units_item(gain_sets),
        plant_item(scenarios),
        load_item(scenarios),
        eso_item(scenarios),
        delay_item(scenarios, gain_sets),
        fixed_point_item(scenarios, gain_sets),
        memory_item(scenarios, gain_sets),
        *readings_items(gain_sets),
        *options_items(gain_sets),
        metrics_item(),
        protocol_item(protocol, training, gain_sets),
        heldout_item(training, heldout, hashes),
    ]
    return items


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def assumptions_markdown(items: list[Item]) -> str:
    """The section as Markdown: one table row per item."""
    lines = [
        "## Assumptions and readings",
        "",
        "What the numbers of this report rest on, each beside its alternative, generated from the scenarios, "
        "gain sets and tuning protocol of this run.",
        "",
        "| topic | we assume / read | the alternative | where it matters |",
        "|---|---|---|---|",
    ]
    for it in items:
        lines.append(f"| {_cell(it['topic'])} | {_cell(it['reading'])} | {_cell(it['alternative'])} | "
                     f"{_cell(it['matters'])} |")  # fmt: skip
    return "\n".join(lines) + "\n"


# ----------------------------------------------------------------------------------------------
# the tuned set's protocol, from its gains file's header

_TUNE = re.compile(r"^tune (\w+): (.*?) -> cost (\S+) \(start (\S+), paper (\S+)\)\s*$")
_HEAD = re.compile(r"Optuna ([^,]+), sampler (\w+), (.*?)\) on\s*$")
_SCEN = re.compile(r"^(.*), minimising the cost (['\"])(.*)\2:\s*$")
_INT_FLAGS = ("trials", "seed", "batch")


def _flag_value(text: str) -> Any:
    from firmware_model.yaml_io import load_yaml

    try:
        return load_yaml(text)
    except Exception:  # a value YAML cannot read stays the text it is
        return text


def parse_tune_command(command: str) -> dict[str, Any]:
    """The options of one ``pmsm-hil tune NAME --flag value …`` command line."""
    tokens = shlex.split(command)
    out: dict[str, Any] = {"command": command, "fix": {}, "params": []}
    rest = tokens[2:] if tokens[:2] == ["pmsm-hil", "tune"] else tokens
    if rest and not rest[0].startswith("--"):
        out["controller"] = rest[0]
        rest = rest[1:]
    i = 0
    while i < len(rest):
        flag = rest[i].removeprefix("--")
        val = rest[i + 1] if i + 1 < len(rest) and not rest[i + 1].startswith("--") else ""
        i += 2 if val else 1
        if flag == "fix":
            k, _, v = val.partition("=")
            out["fix"][k.strip()] = _flag_value(v)
        elif flag in ("scenarios", "params"):
            out[flag] = [s for s in val.split(",") if s]
        elif flag in _INT_FLAGS:
            out[flag] = int(val)
        elif flag == "duration":
            out[flag] = float(val)
        else:
            out[flag] = val
    return out


def tuned_protocol(path: Path) -> dict[str, Any]:
    """The tuning protocol written in the header comments of a gains file made by ``pmsm-hil tune``
    (emulator/study/tune_report.py header_lines and tune_line): {"path", "optuna", "sampler",
    "engine", "scenarios", "cost", "cost_formula", "controllers": {name: {"command", "trials",
    "seed", "sampler", "start", "cost", "scenarios", "batch", "params", "fix", "best_cost",
    "start_cost", "paper_cost", …}}}. Fields the header lacks are None (controllers: empty)."""
    text = Path(path).read_text(encoding="utf-8")
    comments = [ln[1:].strip() for ln in text.splitlines() if ln.startswith("#")]
    out: dict[str, Any] = {"path": path.name, "optuna": None, "sampler": None, "engine": None, "scenarios": [],
                           "cost": None, "cost_formula": None, "controllers": {}}  # fmt: skip
    for line in comments:
        if m := _TUNE.match(line):
            entry = parse_tune_command(m.group(2))
            entry.update(
                best_cost=float(m.group(3)), start_cost=float(m.group(4)), paper_cost=float(m.group(5))
            )
            out["controllers"][m.group(1)] = entry
        elif m := _HEAD.search(line):
            out["optuna"], out["sampler"], out["engine"] = m.group(1), m.group(2), m.group(3)
        elif m := _SCEN.match(line):
            out["scenarios"] = [s.strip() for s in m.group(1).split(",") if s.strip()]
            out["cost"] = m.group(3)
        elif line.startswith("Σ"):
            out["cost_formula"] = line
    return out
