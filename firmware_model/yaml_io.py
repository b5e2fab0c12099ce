"""Reading the project's YAML files (scenarios, gain files): one loader, one-line errors.

The loader is PyYAML's safe loader with three refusals a configuration file needs: a key given
twice in one mapping (YAML says keys are unique; PyYAML would keep the last silently), nesting
deeper than :data:`MAX_DEPTH` (PyYAML's composer recurses: a deep file would end in a
RecursionError), and a file larger than its kind allows (read with a bound, so ``/dev/zero`` or
a FIFO cannot make it read without end).
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import yaml

MAX_DEPTH = 32  # nesting levels of mappings and lists; a scenario needs 4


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
