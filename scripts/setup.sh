#!/usr/bin/env bash
# SPDX-License-Identifier: MIT
# Idempotent set-up for a fresh Debian 12 machine: system packages, Python side, configured build.
# Usage: scripts/setup.sh [build-dir]   (needs root or sudo for apt-get)
set -euo pipefail
cd "$(dirname "$0")/.."
build=${1:-build}

pkgs=(build-essential cmake pkg-config
      ocl-icd-opencl-dev opencl-headers opencl-clhpp-headers pocl-opencl-icd clinfo
      libembree-dev libflann-dev liblz4-dev libnanoflann-dev libglm-dev
      libtinygltf-dev libstb-dev nlohmann-json3-dev
      libgtest-dev libbenchmark-dev python3 python3-pip python3-venv)
missing=()
for p in "${pkgs[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  sudo_cmd=""; [ "$(id -u)" -ne 0 ] && sudo_cmd="sudo"
  echo "setup: installing ${missing[*]}" >&2
  $sudo_cmd apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo_cmd apt-get install -y -qq "${missing[@]}" >/dev/null
fi

# Python side (bindings, plots) in a venv inside the build folder: numpy, pyopencl, pytest, matplotlib.
if ! "$build/venv/bin/python3" -c "import numpy, pyopencl, pytest, matplotlib" 2>/dev/null; then
  echo "setup: creating $build/venv (numpy pyopencl pytest matplotlib from PyPI)" >&2
  mkdir -p "$build"
  if python3 -m venv "$build/venv" && "$build/venv/bin/pip" install -q numpy pyopencl pytest matplotlib; then :; else
    echo "setup: warning: the Python venv could not be set up; the python tests will be skipped" >&2
  fi
fi

# Referees: scipy's cKDTree (tests and benches), embreex (ray tests), pykdtree (benches only); the
# build tools of the Python package (scikit-build-core, nanobind).
if [ -x "$build/venv/bin/python3" ] && ! "$build/venv/bin/python3" -c "import pykdtree, scipy, embreex, nanobind, scikit_build_core" 2>/dev/null; then
  "$build/venv/bin/pip" install -q pykdtree scipy embreex nanobind scikit-build-core ||
    echo "setup: warning: pykdtree/scipy/embreex/nanobind/scikit-build-core not all installed" >&2
fi

# shellcheck disable=SC2086
cmake -S . -B "$build" -DCMAKE_BUILD_TYPE=Release ${NKD_CMAKE_ARGS:-} >/dev/null
cmake --build "$build" -j "$(nproc)"

# The Python package (pip install .: nkd._nkd over the same library), so that `import nkd` works in
# the venv. Its CMake build is kept in build/python (pyproject.toml), so a re-run rebuilds only
# what changed.
if [ -x "$build/venv/bin/pip" ] && "$build/venv/bin/python3" -c "import nanobind, scikit_build_core" 2>/dev/null; then
  echo "setup: pip install . (the nkd Python package)" >&2
  "$build/venv/bin/pip" install -q --no-build-isolation . ||
    { echo "setup: error: pip install . failed" >&2; exit 1; }
fi
