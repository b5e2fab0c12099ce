"""The layout's promises, checked on the code itself: the rooms import each other only downward, no
two files import each other in a loop, the plant's physics loads nothing of the firmware (and the
plant process nothing of the controllers), the controllers nothing of the emulator or the bus."""

from __future__ import annotations

import ast
import graphlib
import json
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import REPO

PACKAGES = ("emulator", "firmware_model", "canbus", "telemetry", "viz")

# The rooms, bottom up: a module may import its own room's modules and those of lower rooms only.
LAYERS: tuple[tuple[str, ...], ...] = (
    ("canbus", "emulator.physics", "firmware_model"),  # the bus; the plant's physics; the controllers
    ("telemetry",),  # the telemetry rings and the one declaration of every signal
    ("emulator.runtime",),  # pacing, process set-up, shared memory, the node runner
    ("emulator.nodes", "firmware_model.node"),  # the bus nodes
    ("emulator.analysis", "viz"),  # record math: metrics, timing statistics, summaries; Rerun
    ("emulator.run",),  # scenarios, the host, lockstep, replay, the run folder, the verdict
    ("emulator.study", "emulator.timing"),  # many lockstep cases on Dask: tune, sweep, Pareto; the timing check and its probes
    ("emulator.bench",),  # the paper's benchmark and the studies that judge it
    ("emulator.cli", "emulator"),  # the command line (and the package's face)
)


def _modules() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for path in (REPO / pkg).rglob("*.py"):
            parts = path.relative_to(REPO).with_suffix("").parts
            name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
            out[name] = path
    return out


def _imports(name: str, path: Path, known: set[str]) -> set[str]:
    """The project modules ``name`` imports anywhere in its file (top level or inside functions)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join([*package.split(".")[: len(package.split(".")) - node.level + 1], *(base and [base])])
            targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in known else base for a in node.names]
        else:
            continue
        for t in targets:
            while t and t not in known:  # a name from a module: the module
                t = t.rpartition(".")[0]
            if t and t != name and not name.startswith(t + "."):  # its own packages are not imports
                found.add(t)
    return found


def _graph() -> dict[str, set[str]]:
    mods = _modules()
    return {name: _imports(name, path, set(mods)) for name, path in mods.items()}


def _layer(name: str) -> int:
    best = max((p for layer in LAYERS for p in layer if name == p or name.startswith(p + ".")), key=len)
    return next(i for i, layer in enumerate(LAYERS) if best in layer)


def test_no_file_imports_another_in_a_loop():
    graph = _graph()
    try:
        list(graphlib.TopologicalSorter(graph).static_order())
    except graphlib.CycleError as exc:
        pytest.fail(f"import cycle: {' -> '.join(exc.args[1])}")


def test_rooms_import_only_downward():
    up = sorted(
        f"{a} -> {b}" for a, targets in _graph().items() for b in targets
        if b not in PACKAGES and _layer(b) > _layer(a)
    )  # fmt: skip
    assert up == []


def test_the_nodes_know_no_viewer_and_the_record_math_no_bus():
    """Rerun is a consumer at the top: no node, runtime or firmware module imports viz/; the
    analysis of a record imports neither the runtime nor the bus."""
    graph = _graph()
    below_viz = ("firmware_model", "emulator.runtime", "emulator.nodes", "telemetry", "canbus")
    assert sorted(f"{a} -> {b}" for a, bs in graph.items() if a.startswith(below_viz)
                  for b in bs if b == "viz" or b.startswith("viz.")) == []  # fmt: skip
    assert sorted(f"{a} -> {b}" for a, bs in graph.items() if a.startswith("emulator.analysis")
                  for b in bs if b.startswith(("emulator.runtime", "canbus"))) == []  # fmt: skip


def _loaded_by(code: str) -> list[str]:
    """The project modules in sys.modules after a fresh interpreter runs ``code``."""
    probe = f"{code}\nimport json, sys\nprint(json.dumps(sorted(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, cwd=REPO, check=True).stdout
    return [m for m in json.loads(out.splitlines()[-1]) if m.split(".")[0] in (*PACKAGES, "can")]


def test_the_plants_physics_loads_nothing_else_of_the_project():
    loaded = _loaded_by("import emulator.physics.plant, emulator.physics.kernel, emulator.physics.sensors")
    assert [m for m in loaded if not m.startswith("emulator.physics")] == ["emulator"]


def test_the_plant_process_loads_no_controller():
    """What `python -m emulator.run.node_process plant` imports to build its node from its spec."""
    import dataclasses

    from emulator.run import adapt
    from emulator.run.scenario import load_scenario

    cfg = json.dumps(dataclasses.asdict(adapt.plant_node_config(load_scenario("paper_dist"))))
    loaded = _loaded_by(f"import json\nfrom emulator.run.node_process import builder\nbuilder('plant', json.loads({cfg!r}), None)")
    assert "emulator.nodes.plant" in loaded and "emulator.runtime.runner" in loaded
    assert [m for m in loaded if m.startswith("firmware_model") or m == "emulator.run.scenario"] == []


def test_the_controllers_load_nothing_of_the_emulator_or_the_bus():
    loaded = _loaded_by(
        "from firmware_model import make_controller\n"
        "c = make_controller('super_twisting', {'gains': 'paper'}, "
        "dict(R=0.9, L=8.5e-3, psi_f=0.175, p=4, J=2.8e-4, B=1.5e-4), 1e-4, 10.0)\n"
        "c.step(1 << 16, 0, 0)"
    )
    assert [m for m in loaded if m.split(".")[0] != "firmware_model"] == []
