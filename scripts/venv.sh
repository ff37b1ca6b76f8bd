#!/usr/bin/env bash
# Creates (or updates) the project's Python virtual environment in .venv with
# everything in python/requirements-dev.txt. Idempotent and quick when
# nothing changed. Prints the interpreter's path on its last line.
# Usage: bash scripts/venv.sh
set -euo pipefail
cd "$(dirname "$0")/.."
py=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  "$py" -m venv .venv
fi
stamp=.venv/.requirements-dev.sha256
want=$(sha256sum python/requirements-dev.txt | cut -d' ' -f1)
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
  .venv/bin/python -m pip install --quiet --disable-pip-version-check --upgrade pip
  .venv/bin/python -m pip install --quiet --disable-pip-version-check -r python/requirements-dev.txt
  echo "$want" > "$stamp"
fi
echo "$(pwd)/.venv/bin/python"
