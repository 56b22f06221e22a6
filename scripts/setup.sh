#!/usr/bin/env bash
# Installs every Debian package dynfly needs to build, test and benchmark, and the viewer's npm
# packages (viewer/package-lock.json) with `npm ci`.
# Idempotent: prints nothing and touches nothing when everything is already installed.
set -euo pipefail

packages=(
  build-essential cmake ninja-build ccache pkg-config
  libeigen3-dev libyaml-cpp-dev libembree-dev libcli11-dev nlohmann-json3-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  python3-cvxopt python3-numpy python3-matplotlib
  chromium
)
# Node.js and npm build and test the viewer; Node.js 18 or later (every package in
# viewer/package-lock.json says so; Debian 12's nodejs is 18.19). Debian's packages only when
# the machine has none.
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

# The viewer's npm packages, exactly as locked; again only when the lock file changed or a
# package is missing (dev and optional ones included whatever npm's configuration says:
# esbuild's native binary is an optional dependency).
node_major=$(node -p 'process.versions.node.split(".")[0]')
if ((node_major < 18)); then
  echo "setup: Node.js $(node --version) is too old for the viewer (18 or later)" >&2
  exit 1
fi
viewer=$(cd "$(dirname "$0")/.." && pwd)/viewer
stamp=$viewer/node_modules/.package-lock.json
need_ci=0
[ -f "$stamp" ] && [ ! "$viewer/package-lock.json" -nt "$stamp" ] || need_ci=1
for p in three esbuild playwright-core; do [ -f "$viewer/node_modules/$p/package.json" ] || need_ci=1; done
if ((need_ci)); then
  echo "setup: npm ci in viewer/"
  (cd "$viewer" && npm ci --include=dev --include=optional --engine-strict --no-audit --no-fund --loglevel=error >/dev/null)
fi
