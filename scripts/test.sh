#!/usr/bin/env bash
# SPDX-License-Identifier: MIT
# Sets everything up (scripts/setup.sh) and runs every test: the GoogleTest suites and the Python
# bindings' pytest suite, all through ctest; then installs into a prefix and builds the stand-alone
# consumer in examples/consumer against it.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh build
(cd build && ctest --output-on-failure -j "$(nproc)" --timeout 900)
# Installed and consumed as another CMake project would (find_package(nkd), examples/consumer).
scripts/test_install.sh build
