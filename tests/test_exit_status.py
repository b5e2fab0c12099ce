"""One table of exit statuses: every value distinct, the README's status table drawn from it, and no
node status that could be mistaken for one of the command's."""

from __future__ import annotations

import re

from emulator.runtime import exit_status
from emulator.runtime.runner import NODE_EXIT
from tests.conftest import REPO


def _table() -> dict[str, int]:
    return {k: v for k, v in vars(exit_status).items() if k.startswith("EXIT_")}


def test_every_status_has_one_value():
    values = list(_table().values())
    assert len(values) == len(set(values))


def test_the_readme_status_table_uses_the_project_statuses():
    readme = (REPO / "README.md").read_text(encoding="utf-8")
    rows = re.findall(r"^\| (completed|completed-with-faults|failed|interrupted) \| ([0-9 or]+) \|", readme, re.M)
    exits = {int(x) for _, cell in rows for x in re.findall(r"\d+", cell)}
    assert exits == {0, 1, 3, 4, 130}, rows  # 2 (bad input) ends a command before any run
    assert exits <= set(_table().values())


def test_a_node_status_is_never_a_failure_status_of_the_command():
    command = {exit_status.EXIT_FAULTS, exit_status.EXIT_BAD_INPUT, exit_status.EXIT_FAILED, exit_status.EXIT_OUTPUT}
    assert not set(NODE_EXIT.values()) & command
