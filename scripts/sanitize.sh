#!/usr/bin/env bash
# SPDX-License-Identifier: MIT
# Builds the C++ test suites and the nkd binary with AddressSanitizer and UBSan (NKD_SANITIZE,
# leak detection on) and runs every ctest entry but the Python one (label python: it runs the
# system's pyopencl, none of this build); any report fails the run. The OpenCL suites run too
# (PoCL's CPU device works under ASan here). Usage: scripts/sanitize.sh [build dir, default build-asan]
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)
b=${1:-build-asan}
# -O1 -g1 (ASan's recommended level, line tables for the reports' stack traces): half the compile
# time of -O2 -g under the sanitizers, which keeps CI under its 40 minutes.
cmake -S . -B "$b" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -g1 -DNDEBUG" \
  -DCMAKE_C_FLAGS_RELWITHDEBINFO="-O1 -g1 -DNDEBUG" -DNKD_SANITIZE=ON -DNKD_BUILD_BENCH=OFF >/dev/null
cmake --build "$b" -j "$(nproc)"
cd "$b"
echo "sanitize: excluded (label python):" >&2
ctest -N -L python | grep -E "Test +#" | sed 's/^/  /' >&2 || true
# use_sigaltstack=0: LLVM (inside PoCL) installs its own alternate signal stack on the thread that
# first starts the OpenCL runtime (nkd starts it on a helper thread while the input loads), and
# ASan's teardown of that thread then fails to unmap it ("unable to unmap", a CHECK failure).
# The suppressions are PoCL's and LLVM's own allocations when they compile a kernel (lsan.supp).
export ASAN_OPTIONS=detect_leaks=1:abort_on_error=0:strict_string_checks=1:use_sigaltstack=0
export LSAN_OPTIONS="suppressions=$root/scripts/lsan.supp:print_suppressions=0"
export UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
log=$(mktemp)
trap 'rm -f "$log"' EXIT
if ctest --output-on-failure -j "$(nproc)" -LE python --timeout 1800 2>&1 | tee "$log"; then exit 0; fi
# LeakSanitizer's own tracer now and then crashes at a test's exit (it stops every thread with
# ptrace while PoCL's worker threads are exiting): "LeakSanitizer has encountered a fatal error",
# with no report and the test's own checks passed. Only when that is the whole story do the failed
# tests run once more; any sanitizer report or failed check fails the run at once.
if grep -q "LeakSanitizer has encountered a fatal error" "$log" &&
   ! grep -qE "ERROR: (AddressSanitizer|LeakSanitizer): |runtime error: |\[  FAILED  \]" "$log"; then
  echo "sanitize: LeakSanitizer's tracer crashed (no report); the failed tests once more:" >&2
  ctest --rerun-failed --output-on-failure --timeout 1800
else
  exit 1
fi
