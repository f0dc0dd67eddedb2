#!/usr/bin/env bash
# Creates (or refreshes) the Python environment of the station's Python roles and tests:
# a venv with requirements-test.txt from PyPI and this package. Idempotent: a venv whose stamp
# matches the requirements and the package metadata is left as it is.
#
#   clients/python/venv.sh [VENV_DIR]     (default: <repo>/target/venv)
#
# Prints the venv's python on its last line.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
repo="$(cd "$here/../.." && pwd)"
venv="${1:-$repo/target/venv}"
python="${SRS_BASE_PYTHON:-python3}"
stamp_src="$({ cat "$here/requirements-test.txt"; cat "$here/pyproject.toml" 2>/dev/null || true; } | sha256sum | cut -d' ' -f1)"
if [[ -x "$venv/bin/python" && -f "$venv/.srs-stamp" && "$(cat "$venv/.srs-stamp")" == "$stamp_src" ]]; then
    echo "$venv/bin/python"
    exit 0
fi
mkdir -p "$(dirname "$venv")"
"$python" -m venv "$venv"
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check -r "$here/requirements-test.txt"
if [[ -f "$here/pyproject.toml" ]]; then
    # Editable: the roles and tests run the checkout's code, not a copy of it.
    "$venv/bin/python" -m pip install --quiet --disable-pip-version-check -e "$here"
fi
echo "$stamp_src" > "$venv/.srs-stamp"
echo "$venv/bin/python"
