#!/usr/bin/env bash
# SPDX-License-Identifier: MIT
# Runs the Python bindings' pytest suite with the virtual environment scripts/setup.sh made in
# BUILD/venv. Exit code 77 (ctest: skipped) when that environment is missing, with the reason.
set -euo pipefail
build=${1:?usage: python_tests.sh BUILD_DIR}
root="$(cd "$(dirname "$0")/.." && pwd)"
py="$build/venv/bin/python3"
if ! "$py" -c "import numpy, pyopencl, pytest" 2>/dev/null; then
  echo "python tests skipped: $py lacks numpy/pyopencl/pytest (run scripts/setup.sh with PyPI reachable)" >&2
  exit 77
fi
cd "$root/bindings/python"
PYTHONPATH=. NKD_BIN="$build/bin" exec "$py" -m pytest -q -p no:cacheprovider tests
