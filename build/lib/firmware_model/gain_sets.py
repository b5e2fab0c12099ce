"""Gain sets and gain files (configure time).

A *gains file* is YAML with one mapping per controller, parameter name → value (laws.py lists the
names, units and ranges)::

    # any comment: who wrote it, how
    conventional: {eps: 15, k: 5, a: 0.6, b: 0.8, phi: 0.0, units: si}
    super_twisting: {base: paper, k1: 20}

A mapping that leaves parameters out takes them from its ``base``: ``tuned`` (the default),
``paper``, or another gains file (a path relative to the file that names it). Two files ship with
the firmware: ``paper`` (the paper's Table tab:ctrl_tuning_values verbatim, with the most faithful
reading of every ambiguous law) and ``tuned`` (this project's gains for the same laws under the
±10 A and Vdc/√3 limits). The scenario key ``controller.gains`` and the CLI flag ``--gains`` take
a set name, a file, or (the scenario key only) a mapping with an optional ``base``.
"""

from __future__ import annotations

import copy
from functools import lru_cache
from pathlib import Path
from typing import Any

from firmware_model.laws import CONTROLLER_NAMES, law_params, validate_params
from firmware_model.yaml_io import YamlFileError, read_yaml_file

GAINS_DIR = Path(__file__).resolve().parent / "gains"
BUILTIN_SETS: tuple[str, ...] = ("tuned", "paper")
DEFAULT_SET = "tuned"
MAX_BASE_DEPTH = 8
MAX_FILE_BYTES = 1 << 20


class GainsError(ValueError):
    """A gain set that cannot be used; ``str()`` is one line naming the file and field."""


def builtin_path(name: str) -> Path:
    return GAINS_DIR / f"{name}.yaml"


def _source_path(spec: str, base_dir: Path | None) -> Path:
    p = Path(spec).expanduser()
    if not p.is_absolute() and base_dir is not None:
        p = base_dir / p
    return p


@lru_cache(maxsize=64)
def _parsed(path: str, mtime_ns: int, size: int) -> Any:
    """A gains file's YAML, parsed once per version of the file (a run reads the set ~3 times)."""
    return read_yaml_file(path, "gains", MAX_FILE_BYTES)


def read_gains_file(path: str | Path) -> dict[str, dict[str, Any]]:
    """The controller mappings of a gains file, as written (not yet completed or validated)."""
    p = Path(path)
    try:
        st = p.stat()
        data = copy.deepcopy(_parsed(str(p), st.st_mtime_ns, st.st_size))
    except FileNotFoundError:
        raise GainsError(f"{p}: no such gains file (built-in sets: {', '.join(BUILTIN_SETS)})") from None
    except YamlFileError as exc:
        raise GainsError(str(exc)) from None
    if not isinstance(data, dict) or not data:
        raise GainsError(f"{p}: a gains file is a mapping of controller name to its gains, one per controller")
    for name, m in data.items():
        if name not in CONTROLLER_NAMES:
            raise GainsError(f"{p}: unknown controller {name!r}; allowed: {', '.join(CONTROLLER_NAMES)}")
        if not isinstance(m, dict):
            raise GainsError(f"{p}: {name}: must be a mapping of gain name to value")
    return data


def _load_set(name: str, spec: str, base_dir: Path | None, depth: int) -> tuple[dict[str, Any], Path]:
    path = builtin_path(spec) if spec in BUILTIN_SETS else _source_path(spec, base_dir)
    data = read_gains_file(path)
    if name not in data:
        raise GainsError(f"{path}: has no gains for controller {name!r} (it has {', '.join(data)})")
    try:
        return complete(name, data[name], path.parent, depth + 1), path
    except GainsError as exc:
        raise GainsError(f"{path}: {name}: {exc}") from None


def complete(name: str, mapping: dict[str, Any], base_dir: Path | None = None, depth: int = 0) -> dict[str, Any]:
    """``mapping`` with every missing parameter taken from its ``base`` (default ``tuned``),
    validated. A complete mapping never reads its base."""
    if depth > MAX_BASE_DEPTH:
        raise GainsError(f"more than {MAX_BASE_DEPTH} nested bases (a base that names itself?)")
    spec = law_params(name)
    own = {k: v for k, v in mapping.items() if k != "base"}
    base = mapping.get("base", DEFAULT_SET)
    if not isinstance(base, str) or not base:
        raise GainsError(f"base must be a set name ({', '.join(BUILTIN_SETS)}) or a gains file, got {base!r}")
    unknown = [k for k in own if k not in spec]
    if unknown:
        raise GainsError(f"unknown gain {unknown[0]!r} for controller {name!r}; allowed: {', '.join(spec)}")
    complete_already = all(k in own for k in spec)
    full = own if complete_already else {**_load_set(name, base, base_dir, depth)[0], **own}
    try:
        return validate_params(name, full)
    except ValueError as exc:
        raise GainsError(str(exc)) from None


def resolve_gains(name: str, spec: Any = None, base_dir: Path | None = None) -> tuple[dict[str, Any], str]:
    """(complete validated gains of controller ``name``, a label of where they came from).

    spec: None (the default set), a set name, a gains-file path (relative to ``base_dir``), or a
    mapping of parameters with an optional ``base``. Raises GainsError, one line.
    """
    law_params(name)  # unknown controller → ValueError
    if spec is None:
        spec = DEFAULT_SET
    if isinstance(spec, str):
        gains, path = _load_set(name, spec, base_dir, 0)
        return gains, spec if spec in BUILTIN_SETS else str(path)
    if isinstance(spec, dict):
        base = spec.get("base", DEFAULT_SET)
        own = [k for k in spec if k != "base"]
        label = str(base) + (f" with {', '.join(own)} set" if own else "")
        return complete(name, spec, base_dir), label
    raise GainsError(
        f"gains must be a set name ({', '.join(BUILTIN_SETS)}), a gains file or a mapping, got {spec!r}"
    )


def gain_set(spec: str, base_dir: Path | None = None) -> dict[str, dict[str, Any]]:
    """Every controller of a set name or gains file, each completed and validated (controllers a
    file leaves out are left out)."""
    path = builtin_path(spec) if spec in BUILTIN_SETS else _source_path(spec, base_dir)
    data = read_gains_file(path)
    return {name: _load_set(name, spec, base_dir, 0)[0] for name in CONTROLLER_NAMES if name in data}


def format_value(v: Any) -> str:
    """A parameter as YAML text that every YAML reader takes for what it is (1.0e-05, not 1e-05,
    which YAML 1.1 readers take for a string)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (str, int)):
        return str(v)
    text = f"{v:.6g}"
    mantissa, _, exponent = text.partition("e")
    if exponent and "." not in mantissa:
        text = f"{mantissa}.0e{exponent}"
    return text


def write_gains_file(path: str | Path, sets: dict[str, dict[str, Any]], header: str = "") -> Path:
    """Write ``sets`` (controller → complete gains) as a gains file, after validating each;
    ``header`` becomes the leading comment lines. Returns the path."""
    lines = [f"# {ln}".rstrip() for ln in header.splitlines()] if header else []
    for name in CONTROLLER_NAMES:
        if name not in sets:
            continue
        gains = validate_params(name, dict(sets[name]))
        body = ", ".join(f"{k}: {format_value(v)}" for k, v in gains.items())
        lines.append(f"{name}: {{{body}}}")
    p = Path(path)
    tmp = p.with_name(p.name + ".part")
    tmp.write_text("\n".join(lines) + "\n", encoding="utf-8")
    tmp.replace(p)
    return p
