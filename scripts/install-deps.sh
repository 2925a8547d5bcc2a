#!/usr/bin/env bash
# Installs every Debian package densesfm needs. Idempotent: when all packages are
# present it only runs dpkg queries and exits within a second.
#   scripts/install-deps.sh            core build + test dependencies
#   scripts/install-deps.sh --torch    also LibTorch (optional learned plug-ins)
#   scripts/install-deps.sh --extra    also clang/libFuzzer (reliability tests)
# It also installs the report's pinned npm packages (three.js, inlined into report.html at build time).
set -euo pipefail

packages=(
  build-essential cmake ninja-build pkg-config git ca-certificates
  libeigen3-dev libceres-dev libopencv-dev libopencv-contrib-dev
  libsqlite3-dev sqlite3 libcli11-dev libspdlog-dev libfmt-dev nlohmann-json3-dev
  libgtest-dev libgmock-dev libbenchmark-dev libtbb-dev libnanoflann-dev libcgal-dev colmap
  zlib1g-dev libexiv2-dev chromium libjpeg-turbo-progs python3
  slurm-wlm munge
)
for arg in "$@"; do
  case "$arg" in
    --torch) packages+=(libtorch-dev) ;;
    --extra) packages+=(clang libclang-rt-14-dev) ;;
    *) echo "install-deps.sh: unknown option '$arg'" >&2; exit 2 ;;
  esac
done

# npm may come with a nodejs package from another source; only ask Debian for it when absent.
if ! command -v npm >/dev/null 2>&1; then packages+=(nodejs npm); fi

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "install-deps.sh: installing ${#missing[@]} package(s): ${missing[*]}"
  SUDO=""
  if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
  export DEBIAN_FRONTEND=noninteractive
  $SUDO apt-get update -qq
  $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

# The report's web dependencies, exactly as locked; skipped when already present.
web_dir="$(cd "$(dirname "$0")/.." && pwd)/src/densesfm/report/web"
if [ -f "$web_dir/package-lock.json" ] && [ ! -f "$web_dir/node_modules/three/build/three.min.js" ]; then
  echo "install-deps.sh: npm ci in src/densesfm/report/web"
  (cd "$web_dir" && npm ci --no-audit --no-fund --ignore-scripts --loglevel=error)
fi
