#!/usr/bin/env bash
# Installs every Debian package dynfly needs to build, test and benchmark, and the viewer's npm
# packages (viewer/package-lock.json) with `npm ci`.
# Idempotent: prints nothing and touches nothing when everything is already installed.
set -euo pipefail

packages=(
  build-essential cmake ninja-build ccache pkg-config
  libeigen3-dev libyaml-cpp-dev libembree-dev libcli11-dev nlohmann-json3-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  python3-cvxopt
  chromium
)
# Node.js and npm build the viewer; any recent Node.js (18 or later) does. Debian's packages
# only when the machine has none.
if ! command -v node >/dev/null || ! command -v npm >/dev/null; then packages+=(nodejs npm); fi

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if ((${#missing[@]})); then
  echo "setup: installing ${missing[*]}"
  sudo_cmd=()
  if [ "$(id -u)" -ne 0 ]; then sudo_cmd=(sudo); fi
  export DEBIAN_FRONTEND=noninteractive
  "${sudo_cmd[@]}" apt-get update -qq
  "${sudo_cmd[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

# The viewer's npm packages, exactly as locked; again only when the lock file changed.
viewer=$(cd "$(dirname "$0")/.." && pwd)/viewer
stamp=$viewer/node_modules/.package-lock.json
if [ ! -f "$stamp" ] || [ "$viewer/package-lock.json" -nt "$stamp" ]; then
  echo "setup: npm ci in viewer/"
  (cd "$viewer" && npm ci --no-audit --no-fund --loglevel=error >/dev/null)
fi
