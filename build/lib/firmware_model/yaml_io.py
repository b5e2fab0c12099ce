"""Reading the project's YAML files (scenarios, gain files): one loader, one-line errors."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import yaml


class NumberLoader(yaml.SafeLoader):
    """PyYAML's safe loader with YAML 1.2's floats: ``1e9`` and ``2E-4`` are numbers, as every
    other YAML tool and a person read them (YAML 1.1, PyYAML's default, wants ``1.0e9``)."""


NumberLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)?(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789."),
)


class YamlFileError(ValueError):
    """A YAML file that cannot be read; ``str()`` is one line naming the file."""


def load_yaml(text: str) -> Any:
    """Parse YAML text with :class:`NumberLoader` (raises yaml.YAMLError)."""
    return yaml.load(text, Loader=NumberLoader)  # a SafeLoader subclass: no arbitrary objects


def read_yaml_file(path: str | Path, kind: str, max_bytes: int) -> Any:
    """The parsed content of a YAML file of ``kind`` (e.g. "scenario"), at most ``max_bytes``.
    Raises YamlFileError with one line: missing, a folder, too large, unreadable, not UTF-8, not YAML."""
    p = Path(path)
    try:
        if p.stat().st_size > max_bytes:
            raise YamlFileError(f"{p}: a {kind} file is at most {max_bytes} bytes")
        text = p.read_text(encoding="utf-8")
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
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise YamlFileError(f"{p}: {where}not valid YAML: {problem}") from None
