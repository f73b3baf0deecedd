#!/usr/bin/env bash
# Installs the Debian 12 packages maglev-lab needs, and only those that are missing.
# One source of truth for what the project needs: ./lab calls it, and so will the Dockerfile.
#   scripts/install-deps.sh build     compilers, libraries and test tools (default)
#   scripts/install-deps.sh --list    print the build package list and exit
set -euo pipefail

BUILD_PACKAGES=(
  cmake ninja-build g++ pkg-config   # the build
  libeigen3-dev                      # linear algebra of the controller core
  nlohmann-json3-dev                 # experiment documents
  libsundials-dev                    # ARKODE: the simulated rigs
  libgtest-dev libgmock-dev          # unit tests
  libbenchmark-dev                   # benchmarks (bench/)
  libboost1.81-dev libboost-system1.81-dev   # Beast and Asio: the HTTP/WebSocket server
  libsqlite3-dev                     # runs, users and tokens (SQLite C API)
  libsodium-dev                      # argon2id password hashes, random tokens
)

if [[ "${1:-build}" == "--list" ]]; then
  printf '%s\n' "${BUILD_PACKAGES[@]}"
  exit 0
fi

missing=()
for p in "${BUILD_PACKAGES[@]}"; do
  status=$(dpkg-query -W -f='${Status}' "$p" 2>/dev/null || true)
  [[ "$status" == "install ok installed" ]] || missing+=("$p")
done

if ((${#missing[@]} == 0)); then
  exit 0
fi

echo "lab: installing missing Debian packages: ${missing[*]}"
SUDO=()
if [[ $(id -u) -ne 0 ]]; then
  command -v sudo >/dev/null || { echo "lab: need root or sudo to install ${missing[*]}" >&2; exit 1; }
  SUDO=(sudo)
fi
export DEBIAN_FRONTEND=noninteractive
"${SUDO[@]}" apt-get update -qq
"${SUDO[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}"
