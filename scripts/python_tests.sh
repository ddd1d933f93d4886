#!/usr/bin/env bash
# SPDX-License-Identifier: MIT
# Runs the Python package's pytest suite against the package installed in BUILD/venv (scripts/setup.sh
# runs `pip install .` there), from outside the source tree so that `import nkd` is the installed
# copy. Exit code 77 (ctest: skipped) when that environment is missing, with the reason.
set -euo pipefail
build=$(cd "${1:?usage: python_tests.sh BUILD_DIR}" && pwd)
root="$(cd "$(dirname "$0")/.." && pwd)"
py="$build/venv/bin/python3"
if ! "$py" -c "import numpy, pyopencl, pytest" 2>/dev/null; then
  echo "python tests skipped: $py lacks numpy/pyopencl/pytest (run scripts/setup.sh with PyPI reachable)" >&2
  exit 77
fi
if ! (cd / && "$py" -c "import nkd._nkd") 2>/dev/null; then
  echo "python tests: the nkd package is not installed in $build/venv (scripts/setup.sh runs pip install .)" >&2
  exit 1
fi
cd "$build"
NKD_BIN="$build/bin" exec "$py" -m pytest -q -p no:cacheprovider "$root/bindings/python/tests"
