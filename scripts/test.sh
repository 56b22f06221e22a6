#!/usr/bin/env bash
# Sets up, builds and runs every test: the Release build (unit tests, benchmark smoke run,
# install-and-consume test), then the same unit tests under AddressSanitizer and
# UndefinedBehaviorSanitizer.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
bash "$root/scripts/setup.sh"
jobs=$(nproc)

echo "== Release build and tests"
dir=$(bash "$root/scripts/build.sh" release)
ctest --test-dir "$dir" --output-on-failure -j"$jobs"

echo "== ASan + UBSan build and tests"
dir=$(bash "$root/scripts/build.sh" asan)
ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
  ctest --test-dir "$dir" --output-on-failure -j"$jobs" -E benchmarks_smoke
