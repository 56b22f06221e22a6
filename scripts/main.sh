#!/usr/bin/env bash
# Sets up, builds (Release) and runs the main job on its embedded default: one closed-loop
# flight of the built-in scene paper_scene1 (dynipc, seed 1) into out/run.
# Extra arguments go to `dynfly run` (e.g. paper_scene2 --seed 3 --out out/scene2).
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
bash "$root/scripts/setup.sh"
dir=$(bash "$root/scripts/build.sh" release)
if (($#)); then
  "$dir/apps/dynfly" run "$@"
else
  "$dir/apps/dynfly" run paper_scene1 --out "$root/out/run"
fi
