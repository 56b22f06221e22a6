#!/usr/bin/env bash
# Configures and builds one flavour: build.sh release|asan. Prints the build folder.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
flavour=${1:-release}
case "$flavour" in
  release) dir="$root/build"; flags=(-DCMAKE_BUILD_TYPE=Release) ;;
  # -O1 -g1: sanitizer builds keep line tables for their reports and compile much faster than -O2 -g.
  # No benchmark targets: their smoke runs belong to the Release build.
  asan) dir="$root/build-asan"; flags=(-DCMAKE_BUILD_TYPE=RelWithDebInfo "-DCMAKE_CXX_FLAGS_RELWITHDEBINFO=-O1 -g1 -DNDEBUG" -DDYNFLY_SANITIZE=ON -DDYNFLY_BUILD_BENCHMARKS=OFF) ;;
  *) echo "build.sh: unknown flavour '$flavour' (release or asan)" >&2; exit 2 ;;
esac
export CCACHE_DIR=${CCACHE_DIR:-$root/.cache/ccache}
cmake -S "$root" -B "$dir" -G Ninja -DDYNFLY_VIEWER=ON "${flags[@]}" >/dev/null
cmake --build "$dir" -- -j"$(nproc)" >&2
echo "$dir"
