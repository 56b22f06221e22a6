#!/usr/bin/env bash
# `dynfly bench` end to end with its plots: two one-trial cells, then every file the command
# promises must be there, and every plot must be a PNG image of a plausible size (the plots
# come from scripts/plot_bench.py through Debian's python3-matplotlib, which
# scripts/setup.sh installs). Usage: bench_plots.sh DYNFLY OUT_DIR
set -euo pipefail
dynfly=$1
out=$2
rm -rf "$out"
log=$("$dynfly" bench paper_scene1 --trials 1 --planners dynipc-oracle,ipc --jobs 2 --out "$out")
echo "$log"
if grep -q "^plots: .*failed" <<<"$log"; then
  echo "bench_plots: the plot script failed" >&2
  exit 1
fi
for f in results.json trials.csv trajectories.csv success_rate.png timings.png trajectories_paper_scene1.png; do
  [ -s "$out/$f" ] || { echo "bench_plots: $out/$f is missing or empty" >&2; exit 1; }
done
for f in success_rate.png timings.png trajectories_paper_scene1.png; do
  # The 8-byte PNG signature, then at least a few kilobytes of image.
  sig=$(head -c 8 "$out/$f" | od -An -tx1 | tr -d ' \n')
  [ "$sig" = "89504e470d0a1a0a" ] || { echo "bench_plots: $out/$f is not a PNG (signature $sig)" >&2; exit 1; }
  size=$(stat -c %s "$out/$f")
  ((size > 4000)) || { echo "bench_plots: $out/$f has only $size bytes" >&2; exit 1; }
done
# One row per trial in trials.csv (a header and two trials).
rows=$(wc -l <"$out/trials.csv")
((rows == 3)) || { echo "bench_plots: trials.csv has $rows lines, expected 3" >&2; exit 1; }
# The machine block names the commit the binary was built from (read at build time, so a
# rebuild after a commit says the new one).
src=$(cd "$(dirname "$0")/../.." && pwd)
if want=$(git -C "$src" describe --always --dirty --abbrev=7 2>/dev/null); then
  got=$(grep -o '"commit": *"[^"]*"' "$out/results.json" | sed 's/.*: *"\(.*\)"/\1/')
  [ "$got" = "$want" ] || { echo "bench_plots: results.json names commit '$got', the build is of '$want'" >&2; exit 1; }
fi
echo "bench_plots: ok"
