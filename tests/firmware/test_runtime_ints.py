"""The per-sample path is integers only: an AST scan of the runtime modules, and the types of
every state field after 1000 closed-loop steps."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from firmware_model import CONTROLLER_NAMES, make_controller
from tests.firmware.plant_sim import IMAX, MOTOR, TS, closed_loop

PKG = Path(__file__).resolve().parents[2] / "firmware_model"
RUNTIME_MODULES = ["fixedpoint.py", "eso.py", "smc_fixed.py", "reference.py", "qformats.py"]
BANNED_MODULES = {"math", "cmath", "numpy", "fractions", "decimal", "statistics", "random"}
BANNED_CALLS = {"float", "round", "divmod", "pow", "complex"}
BANNED_OPS = (ast.Div, ast.FloorDiv, ast.Mod, ast.Pow)


def violations(source: str, filename: str = "<src>", allowed: frozenset[str] = frozenset()) -> list[str]:
    """Every float, division, power, banned import (but ``allowed``) or call in ``source``."""
    banned = BANNED_MODULES - allowed
    out = []
    for node in ast.walk(ast.parse(source, filename)):
        where = f"{filename}:{getattr(node, 'lineno', '?')}"
        if isinstance(node, ast.Constant) and isinstance(node.value, (float, complex)):
            out.append(f"{where}: float literal {node.value!r}")
        elif isinstance(node, (ast.BinOp, ast.AugAssign)) and isinstance(node.op, BANNED_OPS):
            out.append(f"{where}: operator {type(node.op).__name__}")
        elif isinstance(node, ast.Import):
            out += [f"{where}: import {a.name}" for a in node.names if a.name.split(".")[0] in banned]
        elif isinstance(node, ast.ImportFrom) and (node.module or "").split(".")[0] in banned:
            out.append(f"{where}: from {node.module} import")
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id in BANNED_CALLS:
            out.append(f"{where}: call {node.func.id}()")
    return out


def test_scanner_catches_each_kind_of_violation():
    bad = "import math\nfrom numpy import sqrt\nx = 1.5\ny = a / b\ny //= 2\nz = a % 3\nw = a ** 2\nv = round(a)\n"
    kinds = " ".join(violations(bad))
    for what in ("import math", "from numpy", "float literal", "Div", "FloorDiv", "Mod", "Pow", "round"):
        assert what in kinds


@pytest.mark.parametrize("module", RUNTIME_MODULES)
def test_runtime_module_is_integer_only(module):
    path = PKG / module
    assert violations(path.read_text(), str(path)) == []


def test_the_mac_unit_is_integer_only_and_exact_at_its_limits():
    """mac.py runs the GL MAC loop as an int64 numpy dot product: no float in it, and exact (no
    wrap) for the block format's worst case: N = 10000 taps of |w| < 2^30 on |e| ≤ 2^26 − 1 with
    Σ|w|·2^26 ≤ 2^62 (tables.block_weights)."""
    import random

    from firmware_model.mac import SampleRing, mac, weight_vector

    path = PKG / "mac.py"
    assert violations(path.read_text(), str(path), allowed=frozenset({"numpy"})) == []
    rnd = random.Random(3)
    n = 10000
    w = [rnd.choice((-1, 1)) * ((1 << 36) // n) for _ in range(n)]  # Σ|w| = 2^36
    e = [rnd.choice((-1, 1)) * ((1 << 26) - 1) for _ in range(n)]
    ring = SampleRing(n)
    for x in reversed(e):  # newest first in the window: e[0] is pushed last
        ring.push(x)
    assert list(ring) == e
    exact = sum(a * b for a, b in zip(w, e, strict=True))
    worst = sum(abs(a) * abs(b) for a, b in zip(w, e, strict=True))
    assert worst < 1 << 62
    assert mac(weight_vector(w), ring.window()) == exact
    assert mac(weight_vector([abs(a) for a in w]), weight_vector([abs(b) for b in e])) == worst


@pytest.mark.parametrize("gains", ["paper", "tuned"])
@pytest.mark.parametrize("eso", [True, False])
@pytest.mark.parametrize("name", CONTROLLER_NAMES)
def test_every_state_field_is_int_after_1000_steps(name, eso, gains):
    ctrl = make_controller(name, {"eso": {"enabled": eso}, "gains": gains}, MOTOR, TS, IMAX)
    run = closed_loop(ctrl, fixed=True, n=1000, load=(500, 1000))
    assert all(type(u) is float for u in run["us"])  # (the harness scaled them)
    for obj in (ctrl, ctrl.eso):
        if obj is None:
            continue
        wide = getattr(obj, "STATE_INT64", ())  # long accumulators (int64)
        for field in obj.STATE_FIELDS:
            v = getattr(obj, field)
            bits = 63 if field in wide else 31
            assert type(v) is int, f"{name}.{field} is {type(v).__name__}"
            assert -(1 << bits) <= v < 1 << bits, f"{name}.{field} = {v} outside its int{bits + 1} range"
    for buf in ctrl.BUFFER_FIELDS:
        assert all(type(v) is int and -(1 << 31) <= v < 1 << 31 for v in getattr(ctrl, buf))
    out = ctrl.step(*run["seq"][-1])
    assert type(out) is int
    assert all(type(v) is int for v in ctrl.telemetry())
    assert ctrl.sat_count == 0  # the benchmark run never saturates with either gain set
