"""The resolved scenario as YAML for people: every key, and the controller's gains annotated with
their symbol, unit, meaning and allowed values (``pmsm-hil check``). Comments only: the text is
still the YAML that ``pmsm-hil run`` would read."""

from __future__ import annotations

import yaml

from emulator.run.scenario import Scenario
from firmware_model import PAPER_NAMES, law_params


def gain_comment(controller: str, name: str) -> str:
    """``symbol [unit] — doc; allowed …`` of one parameter of ``controller``'s law."""
    if name == "base":
        return "the set or file the parameters not given came from"
    p = law_params(controller)[name]
    head = p.symbol if p.symbol != p.name else ""
    if p.unit and p.unit != "1":
        head += f" [{p.unit}]"
    table = "a gain of the paper's table; " if p.kind == "gain" else ""
    return f"{head.strip()} — {p.doc}; {table}{p.allowed()}".lstrip(" —")


def annotated_scenario(sc: Scenario) -> str:
    """The resolved scenario as YAML, each gain followed by a comment with its unit and range."""
    text = yaml.safe_dump(sc.resolved_dict(), sort_keys=False, allow_unicode=True, width=100)
    name = sc.controller.name
    out: list[str] = []
    in_gains = False
    for line in text.splitlines():
        stripped = line.strip()
        if line.startswith("  gains:"):
            in_gains = True
            out.append(f"{line}  # {PAPER_NAMES[name]} law parameters (firmware_model/laws.py)")
            continue
        if in_gains and line.startswith("    ") and ":" in stripped:
            key = stripped.split(":", 1)[0]
            out.append(f"{line}  # {gain_comment(name, key)}")
            continue
        in_gains = False
        out.append(line)
    return "\n".join(out) + "\n"
