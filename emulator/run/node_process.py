"""The entry of every node process: ``python -m emulator.run.node_process KIND --spec FILE``.

KIND is ``plant``, ``controller`` or ``scripted`` (the controller's stand-in for plant-alone runs).
The spec (a JSON file written by the host, emulator/run/orchestrator.py) holds the process's
:class:`~emulator.runtime.runner.NodeSpec` (``io``), the node's configuration (``config``: what
emulator/run/adapt.py made of the scenario, so the process never parses a scenario and the plant
never loads the firmware) and its fault injection (``faults``). The node is built here; its life
is the one runner's (emulator/runtime/runner.py).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from typing import Any

import can
from pydantic import TypeAdapter

from emulator.runtime.runner import NodeSpec, run_node

KINDS = ("plant", "controller", "scripted")


def node_spec_json(kind: str, io: NodeSpec, config: Any, faults: dict[str, Any] | None) -> str:
    """The ``--spec`` of one node process."""
    if kind not in KINDS:
        raise ValueError(f"node kind must be one of {', '.join(KINDS)}, got {kind!r}")
    return json.dumps({"io": dataclasses.asdict(io), "config": dataclasses.asdict(config), "faults": faults})


def builder(kind: str, config: dict[str, Any], faults: dict[str, Any] | None) -> Any:
    """``build(bus, ring=None, trace=None, rehearsal=False)`` for a node of ``kind`` (see runner.Build).

    A rehearsal's node is built without fault injection, bus trace or injected stall.
    """
    if kind == "plant":
        from emulator.nodes.plant import PlantNode, PlantNodeConfig

        plant_cfg = TypeAdapter(PlantNodeConfig).validate_python(config)

        def build_plant(bus: can.BusABC, ring: Any = None, trace: Any = None, rehearsal: bool = False) -> Any:
            injector = None if rehearsal else make_injector(faults)
            return PlantNode(plant_cfg, bus, ring=ring, frame_log=None if rehearsal else trace, injector=injector)

        return build_plant
    if kind == "controller":
        from firmware_model.node import ControllerNode, ControllerNodeConfig

        ctrl_cfg = TypeAdapter(ControllerNodeConfig).validate_python(config)

        def build_controller(bus: can.BusABC, ring: Any = None, trace: Any = None, rehearsal: bool = False) -> Any:
            cfg = dataclasses.replace(ctrl_cfg, stall=None) if rehearsal else ctrl_cfg
            return ControllerNode(cfg, bus, ring=ring, injector=None if rehearsal else make_injector(faults))

        return build_controller
    from emulator.nodes.scripted import ScriptedConfig, ScriptedSource

    scripted_cfg = TypeAdapter(ScriptedConfig).validate_python(config)
    return lambda bus, ring=None, trace=None, rehearsal=False: ScriptedSource(scripted_cfg, bus, ring=ring)


def make_injector(faults: dict[str, Any] | None) -> Any:
    """A :class:`canbus.faults.FaultInjector` from emulator.run.adapt.injector_config's result, or None."""
    if faults is None:
        return None
    from canbus.faults import FaultInjector

    return FaultInjector(faults["faults"], faults["seed"])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="a node process of a pmsm-hil run (started by `pmsm-hil run`)")
    ap.add_argument("kind", choices=KINDS)
    ap.add_argument("--spec", required=True, help="the node's spec: a JSON file written by the host")
    args = ap.parse_args(argv)
    with open(args.spec, encoding="utf-8") as f:
        spec = json.load(f)
    io = NodeSpec(**spec["io"])
    return run_node(io, builder(args.kind, spec["config"], spec["faults"]))


if __name__ == "__main__":
    sys.exit(main())
