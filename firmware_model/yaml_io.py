"""Reading the project's YAML files (scenarios, gain files): one loader, one-line errors.

The loader is PyYAML's safe loader with four refusals a configuration file needs: a key given
twice in one mapping (YAML says keys are unique; PyYAML would keep the last silently), nesting
deeper than :data:`MAX_DEPTH` (PyYAML's composer recurses: a deep file would end in a
RecursionError), a document whose aliases expand to more than :data:`MAX_NODES` nodes (an
"alias bomb": 331 bytes of nested anchors expand to 10^9 values, and whatever walks them — the
scenario's validation, a JSON dump — runs out of memory), and a file larger than its kind
allows (read with a bound, so ``/dev/zero`` or a FIFO cannot make it read without end).
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import yaml

MAX_DEPTH = 32  # nesting levels of mappings and lists; a scenario needs 4
MAX_NODES = 100_000  # scalars, lists and mappings of a document with its aliases expanded; a scenario has ~150


class YamlInputError(yaml.YAMLError):
    """A YAML document this project refuses (duplicate key, too deep); ``str()`` is one line."""


class NumberLoader(yaml.SafeLoader):
    """PyYAML's safe loader with YAML 1.2's floats (``1e9`` and ``2E-4`` are numbers, as every
    other YAML tool and a person read them; YAML 1.1, PyYAML's default, wants ``1.0e9``), unique
    keys and bounded nesting."""

    def compose_node(self, parent: Any, index: Any) -> Any:
        depth = getattr(self, "_depth", 0)
        if depth >= MAX_DEPTH:
            mark = self.peek_event().start_mark
            raise YamlInputError(f"line {mark.line + 1}: nested deeper than {MAX_DEPTH} levels")
        self._depth = depth + 1
        try:
            return super().compose_node(parent, index)
        finally:
            self._depth = depth

    def construct_document(self, node: yaml.Node) -> Any:
        expanded = _expanded_size(node)
        if expanded > MAX_NODES:
            raise YamlInputError(
                f"line {node.start_mark.line + 1}: its aliases expand to more than {MAX_NODES} values (an alias bomb?)"
            )
        return super().construct_document(node)

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        seen: set[Any] = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=True)
            if isinstance(key, list | dict):
                raise YamlInputError(f"line {key_node.start_mark.line + 1}: a key must be a scalar")
            if key in seen:
                raise YamlInputError(f"line {key_node.start_mark.line + 1}: key {key!r} given twice")
            seen.add(key)
        return super().construct_mapping(node, deep)


def _expanded_size(root: yaml.Node) -> int:
    """Nodes of ``root`` with every alias expanded, counted without expanding them (an alias is
    the same node object in PyYAML's graph: its size is computed once); stops past MAX_NODES."""
    sizes: dict[int, int] = {}
    stack: list[tuple[yaml.Node, bool]] = [(root, False)]
    while stack:
        node, children_done = stack.pop()
        if id(node) in sizes:
            continue
        if isinstance(node, yaml.SequenceNode):
            kids = list(node.value)
        elif isinstance(node, yaml.MappingNode):
            kids = [n for pair in node.value for n in pair]
        else:
            sizes[id(node)] = 1
            continue
        if children_done:
            sizes[id(node)] = min(MAX_NODES + 1, 1 + sum(sizes.get(id(c), 1) for c in kids))
        else:
            stack.append((node, True))
            stack.extend((c, False) for c in kids if id(c) not in sizes)
    return sizes[id(root)]


NumberLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)?(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789."),
)


class YamlFileError(ValueError):
    """A YAML file that cannot be read; ``str()`` is one line naming the file."""


def load_yaml(text: str) -> Any:
    """Parse YAML text with :class:`NumberLoader` (raises yaml.YAMLError, YamlInputError included)."""
    return yaml.load(text, Loader=NumberLoader)  # a SafeLoader subclass: no arbitrary objects


def yaml_problem(exc: yaml.YAMLError) -> str:
    """One line for a YAML error: where, and what."""
    if isinstance(exc, YamlInputError):
        return str(exc)
    mark = getattr(exc, "problem_mark", None)
    where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
    problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
    return f"{where}not valid YAML: {problem}"


def read_yaml_file(path: str | Path, kind: str, max_bytes: int) -> Any:
    """The parsed content of a YAML file of ``kind`` (e.g. "scenario"), at most ``max_bytes``.
    Raises YamlFileError with one line: missing, a folder, not a regular file, too large,
    unreadable, not UTF-8, not YAML, a duplicate key, too deep."""
    p = Path(path)
    try:
        if not p.is_file() and not p.is_dir() and p.exists():
            raise YamlFileError(f"{p}: not a regular file (a device, FIFO or socket); a {kind} is a YAML text file")
        with p.open("rb") as f:
            raw = f.read(max_bytes + 1)
        if len(raw) > max_bytes:
            raise YamlFileError(f"{p}: a {kind} file is at most {max_bytes} bytes")
        text = raw.decode("utf-8")
    except FileNotFoundError:
        raise YamlFileError(f"{p}: no such {kind} file") from None
    except IsADirectoryError:
        raise YamlFileError(f"{p}: is a folder, not a {kind} file") from None
    except OSError as exc:
        raise YamlFileError(f"{p}: cannot read: {exc.strerror}") from None
    except UnicodeDecodeError as exc:
        raise YamlFileError(f"{p}: not UTF-8 text (byte {exc.start}): a {kind} is a YAML text file") from None
    try:
        return load_yaml(text)
    except yaml.YAMLError as exc:
        raise YamlFileError(f"{p}: {yaml_problem(exc)}") from None
