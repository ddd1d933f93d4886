#!/usr/bin/env bash
# SPDX-License-Identifier: MIT
# Builds the libFuzzer targets (clang, ASan + UBSan, tests/fuzz) and runs each for a given time
# on a copy of its seed corpus (tests/fuzz/corpus/<target>). Fails on any finding: a crash, a
# sanitizer report, a leak, a timeout (10 s per input) or an out-of-memory (2 GB). Prints each
# target's executions and coverage, and writes them to BUILD/fuzz_stats.tsv.
# Usage: scripts/fuzz.sh [seconds per target, default 60] [build dir, default build-fuzz]
# NKD_FUZZ_RUNS=N stops a target after N executions if that comes first.
set -euo pipefail
cd "$(dirname "$0")/.."
secs=${1:-60}
b=${2:-build-fuzz}
targets=(gltf npy tree model)
# clang and its libFuzzer / sanitizer runtimes, from Debian, when missing.
if ! command -v clang++ >/dev/null || ! dpkg-query -W -f='${Status}' libclang-rt-14-dev 2>/dev/null | grep -q "ok installed"; then
  sudo_cmd=""; [ "$(id -u)" -ne 0 ] && sudo_cmd="sudo"
  echo "fuzz: installing clang libclang-rt-14-dev" >&2
  $sudo_cmd apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo_cmd apt-get install -y -qq clang libclang-rt-14-dev >/dev/null
fi
CC=clang CXX=clang++ cmake -S . -B "$b" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DNKD_FUZZ=ON -DNKD_BUILD_TESTS=OFF \
  -DNKD_BUILD_BENCH=OFF -DNKD_BUILD_TRAINER=OFF -DNKD_WITH_EMBREE=OFF -DNKD_WITH_FLANN=OFF >/dev/null
cmake --build "$b" -j "$(nproc)" --target "${targets[@]/#/nkd_fuzz_}" >/dev/null
b=$(cd "$b" && pwd)
printf "target\tseconds\texecutions\tcoverage_edges\tfeatures\tcorpus\n" > "$b/fuzz_stats.tsv"
status=0
for t in "${targets[@]}"; do
  work=$(mktemp -d)
  cp -r "tests/fuzz/corpus/$t/." "$work/"
  log="$b/fuzz_$t.log"
  echo "fuzz: $t for ${secs}s" >&2
  if ! (cd "$b" && TMPDIR="$work.tmp" && mkdir -p "$TMPDIR" && export TMPDIR && "./bin/nkd_fuzz_$t" -max_total_time="$secs" -runs="${NKD_FUZZ_RUNS:--1}" -timeout=10 -rss_limit_mb=2048 -max_len=65536 \
        -print_final_stats=1 -artifact_prefix="$b/crash_${t}_" "$work" > "$log" 2>&1); then
    echo "fuzz: $t FOUND A PROBLEM (log $log):" >&2
    grep -E "ERROR|SUMMARY|runtime error|==[0-9]+==" "$log" | head -20 >&2 || tail -30 "$log" >&2
    status=1
  fi
  execs=$(grep -oE "stat::number_of_executed_units: *[0-9]+" "$log" | grep -oE "[0-9]+$" || echo 0)
  last=$(grep -E "^#[0-9]+" "$log" | tail -1)
  cov=$(echo "$last" | grep -oE "cov: [0-9]+" | grep -oE "[0-9]+" || echo 0)
  ft=$(echo "$last" | grep -oE "ft: [0-9]+" | grep -oE "[0-9]+" || echo 0)
  corp=$(echo "$last" | grep -oE "corp: [0-9]+" | grep -oE "[0-9]+" || echo 0)
  printf "%s\t%s\t%s\t%s\t%s\t%s\n" "$t" "$secs" "$execs" "$cov" "$ft" "$corp" >> "$b/fuzz_stats.tsv"
  echo "fuzz: $t: $execs executions, coverage $cov edges, $ft features, corpus $corp" >&2
  rm -rf "$work" "$work.tmp"
done
cat "$b/fuzz_stats.tsv"
exit $status
