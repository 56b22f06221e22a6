#!/usr/bin/env bash
# Sets up, builds (Release) and runs the main job on its embedded default:
# a recording of the built-in scene paper_scene1 into out/paper_scene1.
# Extra arguments go to `dynfly record` (e.g. forest_dynamic --duration 30).
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
bash "$root/scripts/setup.sh"
dir=$(bash "$root/scripts/build.sh" release)
if (($#)); then
  "$dir/apps/dynfly" record "$@"
else
  "$dir/apps/dynfly" record paper_scene1 --out "$root/out/paper_scene1"
fi
