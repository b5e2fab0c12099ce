#!/usr/bin/env bash
# Set up everything on a fresh machine: a virtualenv in .venv with the project (editable) and its
# dev tools. Idempotent: it reinstalls only when pyproject.toml changed.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
    "$PY" -m venv .venv
fi
stamp=.venv/.pmsm-hil-installed
want=$(sha256sum pyproject.toml | cut -d' ' -f1)
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
    .venv/bin/pip install -q --upgrade pip
    .venv/bin/pip install -q -e '.[dev]'
    echo "$want" > "$stamp"
fi
# python-can's own back-to-back bus suite (test/ of its source distribution, not in the wheel):
# tests/canbus/test_back2back.py runs it against this project's buses. Fetched from PyPI once per
# python-can version, kept as the package pycan_suite.
pycan=$(.venv/bin/python -c "import can; print(can.__version__)")
suite=.venv/python-can-suite/$pycan
if [ ! -f "$suite/pycan_suite/back2back_test.py" ]; then
    tmp=$(mktemp -d)
    .venv/bin/pip download -q --no-deps --no-binary :all: -d "$tmp" "python-can==$pycan"
    tar -xzf "$tmp"/python_can-"$pycan".tar.gz -C "$tmp"
    mkdir -p "$suite"
    rm -rf "$suite/pycan_suite"
    cp -r "$tmp/python_can-$pycan/test" "$suite/pycan_suite"
    rm -rf "$tmp"
fi
